//! The arguments of `kappa simulate` and the settings they make.

use std::path::PathBuf;

use clap::Args;

use super::args::non_negative;
use crate::commands::simulate::Settings;
use crate::simulate::Noise;

#[derive(Args)]
pub struct SimulateArgs {
    /// Scenario file (TOML; see `kappa::simulate` docs and fixtures/scenarios/; `-`:
    /// standard input).
    pub scenario: PathBuf,
    /// Output ephemeris (kappa CSV; `-`: standard output).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Truth file: the hidden acceleration t,ax,ay,az (km/s^2) at every output time, and
    /// the true burns (thrust arcs, windowed constant accelerations) as `# burns: N` and
    /// `# burn K: start_s=.. stop_s=.. delta_v_km_s=.. frame=.. direction=..` comment lines
    /// (what `kappa score` compares with).
    #[arg(long, value_name = "FILE")]
    pub truth: Option<PathBuf>,
    /// Gaussian noise on each position coordinate, km (1 sigma).
    #[arg(long, value_name = "SIGMA", default_value_t = 0.0, value_parser = non_negative)]
    pub noise_km: f64,
    /// Gaussian noise on each velocity coordinate, km/s (1 sigma); implies --velocities.
    #[arg(long, value_name = "SIGMA", default_value_t = 0.0, value_parser = non_negative)]
    pub noise_km_s: f64,
    /// Seed of the noise generator (ChaCha8), recorded in the output header.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub seed: u64,
    /// Write velocities even when the output is noisy.
    #[arg(long)]
    pub velocities: bool,
    /// Gravity-field file (GMAT .cof or ICGEM .gfc) for j2, zonal:N and field:N of the
    /// scenario's known and hidden lists (N up to the file's degree); default: the built-in
    /// fields. Recorded in the outputs' comments.
    #[arg(long, value_name = "FILE")]
    pub gravity: Option<PathBuf>,
}

impl SimulateArgs {
    /// The settings of `simulate` (`--noise-km-s` implies `--velocities`).
    pub fn settings(&self) -> Settings {
        Settings {
            scenario: self.scenario.clone(),
            out: self.out.clone(),
            truth: self.truth.clone(),
            noise: Noise {
                sigma_km: self.noise_km,
                sigma_km_s: self.noise_km_s,
                seed: self.seed,
                velocities: self.velocities || self.noise_km_s > 0.0,
            },
            gravity: self.gravity.clone(),
        }
    }
}
