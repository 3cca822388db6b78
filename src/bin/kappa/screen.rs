//! `kappa screen CANDIDATES... --capability FILE`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use kappa::commands::screen::{self, CapabilityOverrides, Estimate, Settings};
use kappa::ephemeris::GapFactor;
use kappa::feasibility::{Method, ScreenSettings};

use crate::args::{ReadArgs, gap_factor, model, non_negative, positive};
use crate::{Outcome, summary, tell};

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
    candidates: Vec<PathBuf>,
    /// Propulsion capability (TOML: max_thrust_n, mass_kg, isp_s, [dv_budget_km_s],
    /// [sail], [tether], [per_axis]).
    #[arg(long, value_name = "FILE")]
    capability: PathBuf,
    /// Known forces for ephemeris candidates, as in `kappa analyze` (gravity and third
    /// bodies, or auto, chosen per object; the required control is everything else).
    #[arg(long, default_value = "zonal:6", value_name = "MODEL", value_parser = model)]
    model: String,
    /// Gravity-field file (GMAT .cof or ICGEM .gfc) for j2, zonal:N and field:N of --model
    /// (N up to the file's degree); default: the built-in fields.
    #[arg(long, value_name = "FILE")]
    gravity: Option<PathBuf>,
    /// JSON report.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// CSV table, one row per candidate.
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Uncertainty-aware check: demand |u| + z sigma <= u_max at this one-sided confidence
    /// (e.g. 0.95), sigma the 1-sigma of the required control from the fit.
    #[arg(long, value_name = "P", value_parser = confidence)]
    confidence: Option<f64>,
    /// How to solve.
    #[arg(long, default_value = "auto", value_name = "METHOD")]
    method: MethodArg,
    /// Samples per clarabel program.
    #[arg(long, default_value_t = 64, value_name = "N", value_parser = block)]
    block: usize,
    /// Override the capability's max_thrust_n (N).
    #[arg(long, value_name = "N", value_parser = non_negative)]
    max_thrust_n: Option<f64>,
    /// Override the capability's mass_kg.
    #[arg(long, value_name = "KG", value_parser = positive)]
    mass_kg: Option<f64>,
    /// Override the capability's isp_s.
    #[arg(long, value_name = "S", value_parser = positive)]
    isp_s: Option<f64>,
    /// Override the capability's dv_budget_km_s.
    #[arg(long, value_name = "KM_S", value_parser = non_negative)]
    dv_budget_km_s: Option<f64>,
    /// Ephemeris candidates: how the required control is estimated.
    #[arg(long, default_value = "best", value_name = "ESTIMATE")]
    estimate: EstimateArg,
    /// An ephemeris object to screen (default: every object of each file).
    #[arg(long, value_name = "ID")]
    object: Option<String>,
    /// A gap is a step longer than this many median steps (ephemeris candidates).
    #[arg(long, default_value = "10", value_name = "FACTOR", value_parser = gap_factor)]
    gap_factor: GapFactor,
    /// No progress display on stderr (it is also off when stderr is not a terminal).
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    read: ReadArgs,
}

/// A bar over the candidate files.
struct Bar(indicatif::ProgressBar);

impl screen::Progress for Bar {
    fn total(&self, files: usize) {
        self.0.set_length(files as u64);
    }
    fn started(&self, file: &Path) {
        self.0.set_message(file.display().to_string());
    }
    fn finished(&self, _file: &Path) {
        self.0.inc(1);
    }
}

pub fn run(a: &ScreenArgs) -> Outcome {
    let settings = Settings {
        candidates: a.candidates.clone(),
        capability: a.capability.clone(),
        overrides: CapabilityOverrides {
            max_thrust_n: a.max_thrust_n,
            mass_kg: a.mass_kg,
            isp_s: a.isp_s,
            dv_budget_km_s: a.dv_budget_km_s,
        },
        model: a.model.clone(),
        gravity: a.gravity.clone(),
        screen: ScreenSettings {
            confidence: a.confidence,
            method: match a.method {
                MethodArg::Auto => Method::Auto,
                MethodArg::Cone => Method::Cone,
                MethodArg::ClosedForm => Method::ClosedForm,
            },
            block: a.block,
            ..Default::default()
        },
        estimate: match a.estimate {
            EstimateArg::Best => Estimate::Best,
            EstimateArg::Raw => Estimate::Raw,
        },
        load: a.read.load(a.object.clone())?,
        gap_factor: a.gap_factor,
        out: a.out.clone(),
        csv: a.csv.clone(),
        command_line: crate::command_line(),
    };
    let bar = crate::progress_bar(
        a.quiet,
        "screen [{elapsed_precise}] [{bar:30}] {pos}/{len}, ETA {eta}: {wide_msg}",
    );
    let result = screen::run(&settings, &Bar(bar.clone()));
    bar.finish_and_clear();
    let done = result?;
    for w in &done.messages.warnings {
        eprintln!("error: {w}");
    }
    tell(&kappa::commands::Messages {
        warnings: Vec::new(),
        notes: done.messages.notes.clone(),
    });
    summary(done.to_stdout, &done);
    Ok(ExitCode::from(done.exit_code()))
}
