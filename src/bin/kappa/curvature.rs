//! `kappa curvature FILE --out curvature.csv [--plot PATH.svg]` (the arguments:
//! [`kappa::cli::fit`]).

use std::process::ExitCode;

pub use kappa::cli::fit::CurvatureArgs;
use kappa::commands::curvature;

use crate::{Outcome, summary, tell};

pub fn run(a: &CurvatureArgs) -> Outcome {
    let done = curvature::run(&a.settings()?)?;
    tell(&done.messages);
    summary(done.to_stdout, &done);
    Ok(ExitCode::SUCCESS)
}
