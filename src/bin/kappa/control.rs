//! `kappa control SCENARIO.toml --out trajectory.csv --control control.csv [--plot DIR]`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use kappa::cli::args::DisplayArgs;
use kappa::commands::control::{self, Settings};

use crate::args::non_negative;
use crate::{Outcome, summary};

#[derive(Args)]
pub struct ControlArgs {
    /// Scenario file (TOML, as for simulate, with [[constraint]] tables; `-`: standard
    /// input).
    scenario: PathBuf,
    /// Controlled trajectory (kappa CSV; `-`: standard output).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Control history: t,ux,uy,uz,ur,ut,un,u,dv,rank,residual.
    #[arg(long, value_name = "FILE")]
    control: PathBuf,
    /// Directory for control.svg and curvature.svg (and moon.svg, the distance from the
    /// Moon, when the scenario has a [moon]); with --plot-format png their PNGs too.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
    /// Write the trajectory as observed: Gaussian noise of this 1-sigma (km) on each position
    /// coordinate, velocities left out (the control history stays exact).
    #[arg(long, value_name = "SIGMA", default_value_t = 0.0, value_parser = non_negative)]
    noise_km: f64,
    /// Seed of the noise generator (ChaCha8).
    #[arg(long, value_name = "N", default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    display: DisplayArgs,
}

pub fn run(a: &ControlArgs) -> Outcome {
    let done = control::run(&Settings {
        scenario: a.scenario.clone(),
        out: a.out.clone(),
        control: a.control.clone(),
        plot: a.plot.clone(),
        noise_km: a.noise_km,
        seed: a.seed,
        display: a.display.display(),
    })?;
    summary(done.to_stdout, &done);
    Ok(ExitCode::SUCCESS)
}
