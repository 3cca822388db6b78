//! `kappa fit FILE --out fit.csv` (the arguments: [`kappa::cli::fit`]).

use std::process::ExitCode;

pub use kappa::cli::fit::FitArgs;
use kappa::commands::fit;

use crate::{Outcome, summary, tell};

pub fn run(a: &FitArgs) -> Outcome {
    let done = fit::run(&a.settings()?)?;
    tell(&done.messages);
    summary(done.to_stdout, &done);
    Ok(ExitCode::SUCCESS)
}
