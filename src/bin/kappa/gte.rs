//! `kappa gte --radius-km R --family circle|conic|log-spiral`.

use std::process::ExitCode;

use clap::error::ErrorKind;
use clap::{Args, ValueEnum};
use kappa::commands::gte::{self, Settings};
use kappa::fundamental::gte::Target;

use crate::args::{finite, non_negative, positive};
use crate::{Outcome, usage};

/// Target families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FamilyArg {
    Circle,
    Conic,
    LogSpiral,
}

#[derive(Args)]
pub struct GteArgs {
    /// Radius of the departure circle, km.
    #[arg(long, value_name = "KM", value_parser = positive)]
    radius_km: f64,
    /// Target family.
    #[arg(long, value_name = "FAMILY")]
    family: FamilyArg,
    /// Conic eccentricity.
    #[arg(long, value_name = "E", value_parser = non_negative)]
    e: Option<f64>,
    /// Conic true anomaly at the meeting point, deg (0: periapsis).
    #[arg(long, value_name = "DEG", default_value_t = 0.0, value_parser = finite)]
    nu_deg: f64,
    /// Logarithmic spiral growth b (r = c e^(b theta)).
    #[arg(long, value_name = "B", value_parser = finite)]
    b: Option<f64>,
    /// Gravitational parameter, km^3/s^2 (default: EGM2008 Earth).
    #[arg(long, value_name = "MU", value_parser = positive)]
    mu: Option<f64>,
    /// JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &GteArgs) -> Outcome {
    let need = |x: Option<f64>, flag: &str| {
        x.ok_or_else(|| {
            usage(
                ErrorKind::MissingRequiredArgument,
                format!("the {:?} family needs {flag}", a.family),
            )
        })
    };
    let target = match a.family {
        FamilyArg::Circle => Target::Circle,
        FamilyArg::Conic => Target::Conic {
            e: need(a.e, "--e")?,
            nu_deg: a.nu_deg,
        },
        FamilyArg::LogSpiral => Target::LogSpiral {
            b: need(a.b, "--b")?,
        },
    };
    let done = gte::run(&Settings {
        radius_km: a.radius_km,
        target,
        mu_km3_s2: a.mu.unwrap_or(kappa::dynamics::MU_EARTH),
    })?;
    if a.json {
        println!("{}", done.json());
    } else {
        print!("{done}");
    }
    Ok(ExitCode::SUCCESS)
}
