//! The arguments of `kappa screen` and the settings they make.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use super::args::{ReadArgs, gap_factor, model, non_negative, positive};
use crate::commands::screen::{CapabilityOverrides, Estimate, Settings};
use crate::ephemeris::GapFactor;
use crate::error::Error;
use crate::feasibility::{Method, ScreenSettings};

/// Solution methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// The closed form where it is exact, else the cone program.
    Auto,
    /// Always the cone program.
    Cone,
    /// The closed form (an error where it does not apply).
    ClosedForm,
}

/// How an ephemeris candidate's required control is estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum EstimateArg {
    /// The full `kappa analyze` estimate: fitted burns, attributed forces, smoothed remainder.
    Best,
    /// The per-sample reference-orbit smoothing, faster and noisier.
    Raw,
}

/// `--confidence`: a one-sided confidence in (0.5, 1).
fn confidence(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(c) if c > 0.5 && c < 1.0 => Ok(c),
        _ => Err(format!("`{text}`: expected a probability in (0.5, 1)")),
    }
}

/// `--block`: at least 1 sample.
fn block(text: &str) -> Result<usize, String> {
    match text.trim().parse::<usize>() {
        Ok(b) if b >= 1 => Ok(b),
        _ => Err(format!("`{text}`: expected a block of at least 1 sample")),
    }
}

#[derive(Args)]
pub struct ScreenArgs {
    /// Candidate trajectories: ephemeris files (the required control is the hidden
    /// acceleration against --model), `kappa control` scenarios (.toml: the control their
    /// constraint rows demand), or directories of them.
    #[arg(required = true, value_name = "CANDIDATES")]
    pub candidates: Vec<PathBuf>,
    /// Propulsion capability (TOML: max_thrust_n, mass_kg, isp_s, [dv_budget_km_s],
    /// [sail], [tether], [per_axis]).
    #[arg(long, value_name = "FILE")]
    pub capability: PathBuf,
    /// Known forces for ephemeris candidates, as in `kappa analyze` (gravity and third
    /// bodies, or auto, chosen per object; the required control is everything else).
    #[arg(long, default_value = "zonal:6", value_name = "MODEL", value_parser = model)]
    pub model: String,
    /// Gravity-field file (GMAT .cof or ICGEM .gfc) for j2, zonal:N and field:N of --model
    /// (N up to the file's degree); default: the built-in fields.
    #[arg(long, value_name = "FILE")]
    pub gravity: Option<PathBuf>,
    /// JSON report.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// CSV table, one row per candidate.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// The page (one self-contained HTML file): the verdict per candidate, its worst
    /// interval, and the demand against the capability over time (the tightest 40).
    #[arg(long, value_name = "FILE")]
    pub html: Option<PathBuf>,
    /// Acceleration unit of the page's plots: auto, km/s2, m/s2, um/s2, nm/s2 (auto: the
    /// finest in which the demand and the capability stay below 1e4).
    #[arg(long, value_name = "UNIT", default_value = "auto", value_parser = super::args::accel_unit)]
    pub units: crate::report::AccelUnit,
    /// Uncertainty-aware check: demand |u| + z sigma <= u_max at this one-sided confidence
    /// (e.g. 0.95), sigma the 1-sigma of the required control from the fit.
    #[arg(long, value_name = "P", value_parser = confidence)]
    pub confidence: Option<f64>,
    /// How to solve.
    #[arg(long, default_value = "auto", value_name = "METHOD")]
    pub method: MethodArg,
    /// Samples per clarabel program.
    #[arg(long, default_value_t = 64, value_name = "N", value_parser = block)]
    pub block: usize,
    /// Override the capability's max_thrust_n (N).
    #[arg(long, value_name = "N", value_parser = non_negative)]
    pub max_thrust_n: Option<f64>,
    /// Override the capability's mass_kg.
    #[arg(long, value_name = "KG", value_parser = positive)]
    pub mass_kg: Option<f64>,
    /// Override the capability's isp_s.
    #[arg(long, value_name = "S", value_parser = positive)]
    pub isp_s: Option<f64>,
    /// Override the capability's dv_budget_km_s.
    #[arg(long, value_name = "KM_S", value_parser = non_negative)]
    pub dv_budget_km_s: Option<f64>,
    /// Ephemeris candidates: how the required control is estimated.
    #[arg(long, default_value = "best", value_name = "ESTIMATE")]
    pub estimate: EstimateArg,
    /// An ephemeris object to screen (default: every object of each file).
    #[arg(long, value_name = "ID")]
    pub object: Option<String>,
    /// A gap is a step longer than this many median steps (ephemeris candidates).
    #[arg(long, default_value = "10", value_name = "FACTOR", value_parser = gap_factor)]
    pub gap_factor: GapFactor,
    /// Candidate files screened at once (default: the machine's cores).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub jobs: Option<u32>,
    /// No progress display on stderr (it is also off when stderr is not a terminal).
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub read: ReadArgs,
}

impl ScreenArgs {
    /// The settings of `screen` (the EOP table read now); `command_line` for the report's
    /// provenance.
    pub fn settings(&self, command_line: Vec<String>) -> Result<Settings, Error> {
        Ok(Settings {
            candidates: self.candidates.clone(),
            capability: self.capability.clone(),
            overrides: CapabilityOverrides {
                max_thrust_n: self.max_thrust_n,
                mass_kg: self.mass_kg,
                isp_s: self.isp_s,
                dv_budget_km_s: self.dv_budget_km_s,
            },
            model: self.model.clone(),
            gravity: self.gravity.clone(),
            screen: ScreenSettings {
                confidence: self.confidence,
                method: match self.method {
                    MethodArg::Auto => Method::Auto,
                    MethodArg::Cone => Method::Cone,
                    MethodArg::ClosedForm => Method::ClosedForm,
                },
                block: self.block,
                ..Default::default()
            },
            estimate: match self.estimate {
                EstimateArg::Best => Estimate::Best,
                EstimateArg::Raw => Estimate::Raw,
            },
            load: self.read.load(self.object.clone())?,
            gap_factor: self.gap_factor,
            out: self.out.clone(),
            csv: self.csv.clone(),
            html: self.html.clone(),
            units: self.units,
            command_line,
            jobs: self.jobs.map(|n| n as usize),
        })
    }
}
