//! The arguments of `kappa analyze` and the settings they make.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use super::args::{
    DisplayArgs, ReadArgs, SigmaArg, gap_factor, model, non_negative, positive, probability,
    sigma_km_or_auto,
};
use crate::commands::analyze::Settings;
use crate::commands::batch::{BatchSettings, Selection};
use crate::dynamics::local::LocalFrame;
use crate::ephemeris::GapFactor;
use crate::error::Error;
use crate::inverse::{AnalyzeSettings, Empirical, Mode};

/// Analysis modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    /// Smoothing about a fitted orbit of the model, burns fitted with the orbit.
    #[value(alias = "reference")]
    ReferenceOrbit,
    /// The generic smoothing fit alone, burns from the series, O(N).
    Generic,
}

/// A list of burn frames.
#[derive(Debug, Clone)]
pub struct BurnFrames(pub Vec<LocalFrame>);

/// `--burn-frames`: rtn, vnc, inertial, comma-separated, each once.
fn burn_frames(text: &str) -> Result<BurnFrames, String> {
    let mut out = Vec::new();
    for word in text.split(',').map(str::trim) {
        let f = match word.to_ascii_lowercase().as_str() {
            "rtn" => LocalFrame::Rtn,
            "vnc" => LocalFrame::Vnc,
            "inertial" => LocalFrame::Inertial,
            _ => {
                return Err(format!(
                    "`{word}`: expected rtn, vnc or inertial (comma-separated, each once)"
                ));
            }
        };
        if out.contains(&f) {
            return Err(format!("`{word}` is listed twice"));
        }
        out.push(f);
    }
    Ok(BurnFrames(out))
}

/// A list of candidate forces.
#[derive(Debug, Clone)]
pub struct Candidates(pub Vec<Empirical>);

/// `--candidates`: a list of candidate forces, each once, or `none`.
fn candidates(text: &str) -> Result<Candidates, String> {
    crate::inverse::parse_candidates(text)
        .map(Candidates)
        .map_err(|e| e.to_string())
}

#[derive(Args)]
pub struct AnalyzeArgs {
    /// Input ephemerides (CSV, CCSDS OEM KVN/XML, SP3; `-`: standard input, once). Several
    /// files make a batch (see --out).
    #[arg(required = true, num_args = 1..)]
    pub files: Vec<PathBuf>,
    /// Output directory. One file and one object: accel.csv, curvature.csv, report.json,
    /// accel_rtn.svg, curvature.svg, report.html, residual.svg, manoeuvres.svg (and with
    /// --plot-format png the plots' PNGs), created, or replaced whole when it holds only a
    /// previous run's outputs (anything else in it is refused before the analysis). A batch
    /// (several files, several --object, --all-objects or --resume): DIR/<object>/ with those
    /// and object.json for every object, and DIR/summary.csv, DIR/summary.json and
    /// DIR/index.html.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Only these objects (ids or names, each in some file); one is required when a file
    /// holds several, unless --all-objects.
    #[arg(long, value_name = "ID", num_args = 1.., action = clap::ArgAction::Append)]
    pub object: Vec<String>,
    /// Every object of every file (a batch).
    #[arg(long, conflicts_with = "object")]
    pub all_objects: bool,
    /// Objects analysed at once in a batch (default: the machine's cores); in a single
    /// analysis, the threads it uses.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub jobs: Option<u32>,
    /// In a batch, skip objects whose folder is complete and whose object.json matches the
    /// input's bytes, the object and every setting (a batch even with one file and object).
    #[arg(long)]
    pub resume: bool,
    /// Known forces: two-body, j2, zonal:N, field:N, sun, moon, and srp / drag (their
    /// area-to-mass then estimated in every fit), comma-separated; or auto: the model the
    /// file declares (kappa simulate's `known` comment), else from the orbit: LEO (perigee
    /// below 2000 km) field:40,sun,moon,tides; GEO (period 23-25 h, e < 0.1) field:8,sun,moon;
    /// MEO and the rest field:12,sun,moon.
    #[arg(long, value_name = "MODEL", default_value = "auto", value_parser = model)]
    pub model: String,
    /// Gravity-field file (GMAT .cof or ICGEM .gfc) for j2, zonal:N and field:N of --model
    /// (N up to the file's degree); default: the built-in fields (EGM2008 to degree 8 as
    /// typed in, JGM-3 to 70).
    #[arg(long, value_name = "FILE")]
    pub gravity: Option<std::path::PathBuf>,
    /// Evaluate the known model whole at every step (default: a field's degrees above 8 and
    /// the Sun's and Moon's positions tabulated along the observed path, the same to 5e-13
    /// km/s^2 within 1 km of it; ISS OEM with the default model: 7.4 s CPU against 31.4, the
    /// reboost's start 4e-5 s apart).
    #[arg(long)]
    pub exact_field: bool,
    /// Position noise, km (1 sigma per coordinate), or `auto` to estimate it.
    #[arg(long, value_name = "X|auto", default_value = "auto", value_parser = sigma_km_or_auto)]
    pub sigma_km: SigmaArg,
    /// Probability of reporting a manoeuvre in an arc without one.
    #[arg(long, value_name = "P", default_value_t = 1e-3, value_parser = probability)]
    pub false_alarm: f64,
    /// The model-error floor K (reference-orbit mode): a burn is a manoeuvre only when its
    /// delta-V exceeds K times what the known model's own error level (the raw estimate's
    /// scatter beyond its sigma, in the burn's direction) gives over max(duration, raw
    /// window). Zero against a complete model; 0 turns it off.
    #[arg(long, value_name = "K", default_value_t = 8.0, value_parser = non_negative)]
    pub model_floor: f64,
    /// Fit every burn with a constant acceleration: no mass-flow term (by default each
    /// resolved burn's local fit also tries one, a0 / (1 - beta t), kept when beta > 0 and
    /// beta / sigma > sqrt(2), Akaike's criterion; report.json then gives its
    /// mass_flow_per_s and isp_s).
    #[arg(long)]
    pub no_mass_flow: bool,
    /// The frames a burn's acceleration may be fixed in, tried by each burn's local fit (the
    /// smallest residual keeps its frame); the first is the frame of detection and
    /// confirmation. rtn, vnc (along the velocity), inertial.
    #[arg(long, value_name = "LIST", default_value = "rtn,vnc,inertial", value_parser = burn_frames)]
    pub burn_frames: BurnFrames,
    /// Candidate forces for attribution (constant-rtn, once-per-rev-rtn, srp, drag), or `none`.
    #[arg(
        long,
        value_name = "LIST",
        default_value = "constant-rtn,once-per-rev-rtn,srp,drag",
        value_parser = candidates
    )]
    pub candidates: Candidates,
    /// Significance level at which a candidate force is retained.
    #[arg(long, value_name = "P", default_value_t = 1e-3, value_parser = probability)]
    pub attribution_level: f64,
    /// Batch segment length, s (default: max(6 h, 3 orbital periods)).
    #[arg(long, value_name = "S", value_parser = positive)]
    pub segment_s: Option<f64>,
    /// A gap longer than this many median steps splits the arc.
    #[arg(long, default_value = "10", value_name = "FACTOR", value_parser = gap_factor)]
    pub gap_factor: GapFactor,
    /// reference-orbit: smoothing about a fitted orbit of the model and burns fitted with
    /// the orbit (the most precise). generic: the generic smoothing fit alone and burns from
    /// the series, O(N), for long inputs or a first look.
    #[arg(long, value_name = "MODE", default_value = "reference-orbit")]
    pub mode: ModeArg,
    /// No progress display on stderr (it is also off when stderr is not a terminal); the
    /// summary and the warnings still print.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub read: ReadArgs,
    #[command(flatten)]
    pub display: DisplayArgs,
}

impl AnalyzeArgs {
    /// Whether these arguments ask for a batch: several files, several `--object`,
    /// `--all-objects` or `--resume`.
    pub fn is_batch(&self) -> bool {
        self.files.len() > 1 || self.all_objects || self.object.len() > 1 || self.resume
    }

    /// The settings of one analysis: the first file, the first `--object`, the EOP table
    /// read now; `command_line` for the report's provenance.
    pub fn settings(&self, command_line: Vec<String>) -> Result<Settings, Error> {
        let mode = match self.mode {
            ModeArg::ReferenceOrbit => Mode::ReferenceOrbit,
            ModeArg::Generic => Mode::Generic,
        };
        let mut analysis = match mode {
            Mode::Generic => AnalyzeSettings::generic(),
            Mode::ReferenceOrbit => AnalyzeSettings::default(),
        };
        analysis.fit.sigma_km = match self.sigma_km {
            SigmaArg::Auto => None,
            SigmaArg::Km(x) => Some(x),
        };
        analysis.detect.false_alarm = self.false_alarm;
        analysis.detect.model_floor = self.model_floor;
        analysis.attribution_level = self.attribution_level;
        analysis.candidates = self.candidates.0.clone();
        analysis.segment_s = self.segment_s;
        analysis.tabulate_field = !self.exact_field;
        analysis.mass_flow = !self.no_mass_flow;
        analysis.burn_frame = self.burn_frames.0[0];
        analysis.burn_frames = self.burn_frames.0.clone();
        Ok(Settings {
            input: self.files[0].clone(),
            out: self.out.clone(),
            load: self.read.load(self.object.first().cloned())?,
            gap_factor: self.gap_factor,
            model: self.model.clone(),
            gravity: self.gravity.clone(),
            mode,
            analysis,
            command_line,
            display: self.display.display(),
        })
    }

    /// The batch of these arguments, each object analysed with `settings` (from
    /// [`AnalyzeArgs::settings`]); `--jobs` by default the machine's cores.
    pub fn batch_settings(&self, settings: Settings) -> BatchSettings {
        let selection = if self.all_objects {
            Selection::All
        } else if self.object.is_empty() {
            Selection::Single
        } else {
            Selection::Only(self.object.clone())
        };
        let jobs = self.jobs.map(|n| n as usize).unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        });
        BatchSettings {
            files: self.files.clone(),
            selection,
            out: self.out.clone(),
            jobs,
            resume: self.resume,
            analyze: Settings {
                load: crate::load::LoadOptions {
                    object: None,
                    ..settings.load.clone()
                },
                ..settings
            },
        }
    }
}
