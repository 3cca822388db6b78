//! `kappa curvature FILE --out curvature.csv [--plot PATH.svg]`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use kappa::commands::curvature::{self, Settings};

use crate::args::FitOptions;
use crate::{Outcome, summary, tell};

#[derive(Args)]
pub struct CurvatureArgs {
    /// Input ephemeris (`-`: standard input).
    file: PathBuf,
    /// Output table (CSV; `-`: standard output).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Also write an SVG plot of curvature and radius of curvature versus time.
    #[arg(long, value_name = "PATH.svg")]
    plot: Option<PathBuf>,
    #[command(flatten)]
    fit: FitOptions,
}

pub fn run(a: &CurvatureArgs) -> Outcome {
    let done = curvature::run(&Settings {
        input: a.fit.input(a.file.clone())?,
        out: a.out.clone(),
        plot: a.plot.clone(),
    })?;
    tell(&done.messages);
    summary(done.to_stdout, &done);
    Ok(ExitCode::SUCCESS)
}
