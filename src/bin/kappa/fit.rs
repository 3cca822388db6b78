//! `kappa fit FILE --out fit.csv`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use kappa::commands::fit::{self, Settings};

use crate::args::FitOptions;
use crate::{Outcome, summary, tell};

#[derive(Args)]
pub struct FitArgs {
    /// Input ephemeris (`-`: standard input).
    file: PathBuf,
    /// Output table (CSV; `-`: standard output).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    #[command(flatten)]
    fit: FitOptions,
}

pub fn run(a: &FitArgs) -> Outcome {
    let done = fit::run(&Settings {
        input: a.fit.input(a.file.clone())?,
        out: a.out.clone(),
    })?;
    tell(&done.messages);
    summary(done.to_stdout, &done);
    Ok(ExitCode::SUCCESS)
}
