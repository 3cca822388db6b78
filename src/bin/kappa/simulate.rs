//! `kappa simulate SCENARIO.toml --out ephem.csv [--truth truth.csv]`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use kappa::commands::simulate::{self, Settings};
use kappa::simulate::Noise;

use crate::Outcome;
use crate::args::non_negative;

#[derive(Args)]
pub struct SimulateArgs {
    /// Scenario file (TOML; see `kappa::simulate` docs and fixtures/scenarios/; `-`:
    /// standard input).
    scenario: PathBuf,
    /// Output ephemeris (kappa CSV; `-`: standard output).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Truth file: the hidden acceleration t,ax,ay,az (km/s^2) at every output time, and
    /// the true burns (thrust arcs, windowed constant accelerations) as `# burns: N` and
    /// `# burn K: start_s=.. stop_s=.. delta_v_km_s=.. frame=.. direction=..` comment lines
    /// (what `kappa score` compares with).
    #[arg(long, value_name = "FILE")]
    truth: Option<PathBuf>,
    /// Gaussian noise on each position coordinate, km (1 sigma).
    #[arg(long, value_name = "SIGMA", default_value_t = 0.0, value_parser = non_negative)]
    noise_km: f64,
    /// Gaussian noise on each velocity coordinate, km/s (1 sigma); implies --velocities.
    #[arg(long, value_name = "SIGMA", default_value_t = 0.0, value_parser = non_negative)]
    noise_km_s: f64,
    /// Seed of the noise generator (ChaCha8), recorded in the output header.
    #[arg(long, value_name = "N", default_value_t = 1)]
    seed: u64,
    /// Write velocities even when the output is noisy.
    #[arg(long)]
    velocities: bool,
    /// Gravity-field file (GMAT .cof or ICGEM .gfc) for j2, zonal:N and field:N of the
    /// scenario's known and hidden lists (N up to the file's degree); default: the built-in
    /// fields. Recorded in the outputs' comments.
    #[arg(long, value_name = "FILE")]
    gravity: Option<PathBuf>,
}

pub fn run(a: &SimulateArgs) -> Outcome {
    let done = simulate::run(&Settings {
        scenario: a.scenario.clone(),
        out: a.out.clone(),
        truth: a.truth.clone(),
        noise: Noise {
            sigma_km: a.noise_km,
            sigma_km_s: a.noise_km_s,
            seed: a.seed,
            velocities: a.velocities || a.noise_km_s > 0.0,
        },
        gravity: a.gravity.clone(),
    })?;
    // The summary goes to stderr: stdout may be the ephemeris.
    eprint!("{done}");
    Ok(ExitCode::SUCCESS)
}
