//! `kappa gte --radius-km R [--from circle|conic|log-spiral|curve ...] --family
//! circle|conic|log-spiral|curve`.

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
    /// Any curve, by --kappa and --gamma-deg at the meeting point.
    Curve,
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
    /// Curvature of a `curve` target at the meeting point, 1/km (>= 0: toward the centre).
    #[arg(long, value_name = "K", value_parser = non_negative)]
    kappa: Option<f64>,
    /// Flight-path angle of a `curve` target there, deg (in (-90, 90)).
    #[arg(long, value_name = "DEG", value_parser = finite)]
    gamma_deg: Option<f64>,
    /// The departure curve, flown at the speed its own curvature needs (default: the
    /// circle of --radius-km); its numbers by --from-e, --from-nu-deg, --from-b,
    /// --from-kappa, --from-gamma-deg.
    #[arg(long, value_name = "FAMILY", default_value = "circle")]
    from: FamilyArg,
    /// Departure conic's eccentricity.
    #[arg(long, value_name = "E", value_parser = non_negative)]
    from_e: Option<f64>,
    /// Departure conic's true anomaly at the point, deg.
    #[arg(long, value_name = "DEG", default_value_t = 0.0, value_parser = finite)]
    from_nu_deg: f64,
    /// Departure spiral's growth b.
    #[arg(long, value_name = "B", value_parser = finite)]
    from_b: Option<f64>,
    /// Departure curve's curvature, 1/km.
    #[arg(long, value_name = "K", value_parser = non_negative)]
    from_kappa: Option<f64>,
    /// Departure curve's flight-path angle, deg.
    #[arg(long, value_name = "DEG", value_parser = finite)]
    from_gamma_deg: Option<f64>,
    /// Gravitational parameter, km^3/s^2 (default: EGM2008 Earth).
    #[arg(long, value_name = "MU", value_parser = positive)]
    mu: Option<f64>,
    /// JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &GteArgs) -> Outcome {
    // A family's curve from its numbers (`prefix` names the flags in messages).
    #[allow(clippy::too_many_arguments)]
    fn curve(
        family: FamilyArg,
        prefix: &str,
        e: Option<f64>,
        nu_deg: f64,
        b: Option<f64>,
        kappa: Option<f64>,
        gamma_deg: Option<f64>,
    ) -> Result<Target, crate::Failure> {
        let need = |x: Option<f64>, flag: &str| {
            x.ok_or_else(|| {
                usage(
                    ErrorKind::MissingRequiredArgument,
                    format!(
                        "the {} family needs --{prefix}{flag}",
                        family
                            .to_possible_value()
                            .map(|v| v.get_name().to_string())
                            .unwrap_or_default()
                    ),
                )
            })
        };
        Ok(match family {
            FamilyArg::Circle => Target::Circle,
            FamilyArg::Conic => Target::Conic {
                e: need(e, "e")?,
                nu_deg,
            },
            FamilyArg::LogSpiral => Target::LogSpiral { b: need(b, "b")? },
            FamilyArg::Curve => Target::Curve {
                kappa_1_km: need(kappa, "kappa")?,
                gamma_deg: need(gamma_deg, "gamma-deg")?,
            },
        })
    }
    let target = curve(a.family, "", a.e, a.nu_deg, a.b, a.kappa, a.gamma_deg)?;
    let from = curve(
        a.from,
        "from-",
        a.from_e,
        a.from_nu_deg,
        a.from_b,
        a.from_kappa,
        a.from_gamma_deg,
    )?;
    let done = gte::run(&Settings {
        radius_km: a.radius_km,
        from,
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
