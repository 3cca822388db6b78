//! `kappa simulate SCENARIO.toml --out ephem.csv [--truth truth.csv]` (the arguments:
//! [`kappa::cli::simulate`]).

use std::process::ExitCode;

pub use kappa::cli::simulate::SimulateArgs;
use kappa::commands::simulate;

use crate::Outcome;

pub fn run(a: &SimulateArgs) -> Outcome {
    let done = simulate::run(&a.settings())?;
    // The summary goes to stderr: stdout may be the ephemeris.
    eprint!("{done}");
    Ok(ExitCode::SUCCESS)
}
