//! `kappa analyze FILE --out DIR`, and the batch `kappa analyze FILE... [--all-objects |
//! --object ID...] --out DIR [--jobs N] [--resume]`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use kappa::commands::analyze::{self, Settings};
use kappa::commands::batch::{self, BatchSettings, Selection};
use kappa::dynamics::local::LocalFrame;
use kappa::ephemeris::GapFactor;
use kappa::inverse::Empirical;
use kappa::inverse::{AnalyzeSettings, Mode, Observer};

use crate::args::{
    ReadArgs, SigmaArg, gap_factor, model, non_negative, positive, probability, sigma_km_or_auto,
};
use crate::{Outcome, tell};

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
pub struct BurnFrames(Vec<LocalFrame>);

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
pub struct Candidates(Vec<Empirical>);

/// `--candidates`: a list of candidate forces, each once, or `none`.
fn candidates(text: &str) -> Result<Candidates, String> {
    kappa::inverse::parse_candidates(text)
        .map(Candidates)
        .map_err(|e| e.to_string())
}

#[derive(Args)]
pub struct AnalyzeArgs {
    /// Input ephemerides (CSV, CCSDS OEM KVN/XML, SP3; `-`: standard input, once). Several
    /// files make a batch (see --out).
    #[arg(required = true, num_args = 1..)]
    files: Vec<PathBuf>,
    /// Output directory. One file and one object: accel.csv, curvature.csv, report.json,
    /// accel_rtn.svg, curvature.svg, created, or replaced whole when it holds only a previous
    /// run's outputs (anything else in it is refused before the analysis). A batch (several
    /// files, several --object, --all-objects or --resume): DIR/<object>/ with those five
    /// and object.json for every object, and DIR/summary.csv and DIR/summary.json.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Only these objects (ids or names, each in some file); one is required when a file
    /// holds several, unless --all-objects.
    #[arg(long, value_name = "ID", num_args = 1.., action = clap::ArgAction::Append)]
    object: Vec<String>,
    /// Every object of every file (a batch).
    #[arg(long, conflicts_with = "object")]
    all_objects: bool,
    /// Objects analysed at once in a batch (default: the machine's cores); in a single
    /// analysis, the threads it uses.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    jobs: Option<u32>,
    /// In a batch, skip objects whose folder is complete and whose object.json matches the
    /// input's bytes, the object and every setting (a batch even with one file and object).
    #[arg(long)]
    resume: bool,
    /// Known forces: two-body, j2, zonal:N, field:N, sun, moon, and srp / drag (their
    /// area-to-mass then estimated in every fit), comma-separated; or auto: the model the
    /// file declares (kappa simulate's `known` comment), else from the orbit: LEO (perigee
    /// below 2000 km) field:40,sun,moon,tides; GEO (period 23-25 h, e < 0.1) field:8,sun,moon;
    /// MEO and the rest field:12,sun,moon.
    #[arg(long, value_name = "MODEL", default_value = "auto", value_parser = model)]
    model: String,
    /// Gravity-field file (GMAT .cof or ICGEM .gfc) for j2, zonal:N and field:N of --model
    /// (N up to the file's degree); default: the built-in fields (EGM2008 to degree 8 as
    /// typed in, JGM-3 to 70).
    #[arg(long, value_name = "FILE")]
    gravity: Option<std::path::PathBuf>,
    /// Evaluate the known model whole at every step (default: a field's degrees above 8 and
    /// the Sun's and Moon's positions tabulated along the observed path, the same to 5e-13
    /// km/s^2 within 1 km of it; ISS OEM with the default model: 237.5 s CPU against 355.7).
    #[arg(long)]
    exact_field: bool,
    /// Position noise, km (1 sigma per coordinate), or `auto` to estimate it.
    #[arg(long, value_name = "X|auto", default_value = "auto", value_parser = sigma_km_or_auto)]
    sigma_km: SigmaArg,
    /// Probability of reporting a manoeuvre in an arc without one.
    #[arg(long, value_name = "P", default_value_t = 1e-3, value_parser = probability)]
    false_alarm: f64,
    /// The model-error floor K (reference-orbit mode): a burn is a manoeuvre only when its
    /// delta-V exceeds K times what the known model's own error level (the raw estimate's
    /// scatter beyond its sigma, in the burn's direction) gives over max(duration, raw
    /// window). Zero against a complete model; 0 turns it off.
    #[arg(long, value_name = "K", default_value_t = 8.0, value_parser = non_negative)]
    model_floor: f64,
    /// Fit every burn with a constant acceleration: no mass-flow term (by default each
    /// resolved burn's local fit also tries one, a0 / (1 - beta t), kept when beta > 0 and
    /// beta / sigma > sqrt(2), Akaike's criterion; report.json then gives its
    /// mass_flow_per_s and isp_s).
    #[arg(long)]
    no_mass_flow: bool,
    /// The frames a burn's acceleration may be fixed in, tried by each burn's local fit (the
    /// smallest residual keeps its frame); the first is the frame of detection and
    /// confirmation. rtn, vnc (along the velocity), inertial.
    #[arg(long, value_name = "LIST", default_value = "rtn,vnc,inertial", value_parser = burn_frames)]
    burn_frames: BurnFrames,
    /// Candidate forces for attribution (constant-rtn, once-per-rev-rtn, srp, drag), or `none`.
    #[arg(
        long,
        value_name = "LIST",
        default_value = "constant-rtn,once-per-rev-rtn,srp,drag",
        value_parser = candidates
    )]
    candidates: Candidates,
    /// Significance level at which a candidate force is retained.
    #[arg(long, value_name = "P", default_value_t = 1e-3, value_parser = probability)]
    attribution_level: f64,
    /// Batch segment length, s (default: max(6 h, 3 orbital periods)).
    #[arg(long, value_name = "S", value_parser = positive)]
    segment_s: Option<f64>,
    /// A gap longer than this many median steps splits the arc.
    #[arg(long, default_value = "10", value_name = "FACTOR", value_parser = gap_factor)]
    gap_factor: GapFactor,
    /// reference-orbit: smoothing about a fitted orbit of the model and burns fitted with
    /// the orbit (the most precise). generic: the generic smoothing fit alone and burns from
    /// the series, O(N), for long inputs or a first look.
    #[arg(long, value_name = "MODE", default_value = "reference-orbit")]
    mode: ModeArg,
    /// No progress display on stderr (it is also off when stderr is not a terminal); the
    /// summary and the warnings still print.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    read: ReadArgs,
}

/// The progress of the analysis on stderr: the elapsed time, the stage, and with several
/// arcs a bar over them with an ETA.
struct Progress(indicatif::ProgressBar);

impl Observer for Progress {
    fn stage(&self, name: &str) {
        self.0.set_message(name.to_string());
    }
    fn arc(&self, index: usize, count: usize) {
        if count > 1 && self.0.length() != Some(count as u64) {
            self.0.set_length(count as u64);
            self.0.set_style(
                indicatif::ProgressStyle::with_template(
                    "{spinner} analyze [{elapsed_precise}] [{bar:25}] arc {pos}/{len}, ETA {eta}: {wide_msg}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
        }
        self.0.set_position(index as u64);
    }
}

pub fn run(a: &AnalyzeArgs) -> Outcome {
    let mode = match a.mode {
        ModeArg::ReferenceOrbit => Mode::ReferenceOrbit,
        ModeArg::Generic => Mode::Generic,
    };
    let mut analysis = match mode {
        Mode::Generic => AnalyzeSettings::generic(),
        Mode::ReferenceOrbit => AnalyzeSettings::default(),
    };
    analysis.fit.sigma_km = match a.sigma_km {
        SigmaArg::Auto => None,
        SigmaArg::Km(x) => Some(x),
    };
    analysis.detect.false_alarm = a.false_alarm;
    analysis.detect.model_floor = a.model_floor;
    analysis.attribution_level = a.attribution_level;
    analysis.candidates = a.candidates.0.clone();
    analysis.segment_s = a.segment_s;
    analysis.tabulate_field = !a.exact_field;
    analysis.mass_flow = !a.no_mass_flow;
    analysis.burn_frame = a.burn_frames.0[0];
    analysis.burn_frames = a.burn_frames.0.clone();
    let batch = a.files.len() > 1 || a.all_objects || a.object.len() > 1 || a.resume;
    let settings = Settings {
        input: a.files[0].clone(),
        out: a.out.clone(),
        load: a.read.load(a.object.first().cloned())?,
        gap_factor: a.gap_factor,
        model: a.model.clone(),
        gravity: a.gravity.clone(),
        mode,
        analysis,
        command_line: crate::command_line(),
    };
    if batch {
        return run_batch(a, settings);
    }
    if let Some(n) = a.jobs {
        // The analysis' own threads; the global pool starts only here.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(n as usize)
            .build_global();
    }
    let bar = crate::progress_bar(a.quiet, "{spinner} analyze [{elapsed_precise}] {wide_msg}");
    let result = analyze::run(&settings, &Progress(bar.clone()));
    bar.finish_and_clear();
    let done = result?;
    tell(&done.messages);
    print!("{done}");
    Ok(ExitCode::SUCCESS)
}

/// The progress of a batch: a bar over objects with an ETA.
struct BatchProgress(indicatif::ProgressBar);

impl Observer for BatchProgress {
    fn arc(&self, done: usize, count: usize) {
        self.0.set_length(count as u64);
        self.0.set_position(done as u64);
    }
}

/// Warnings of one file beyond this many are counted, not printed (all are in
/// summary.json).
const WARNINGS_SHOWN: usize = 5;

fn run_batch(a: &AnalyzeArgs, settings: Settings) -> Outcome {
    let selection = if a.all_objects {
        Selection::All
    } else if a.object.is_empty() {
        Selection::Single
    } else {
        Selection::Only(a.object.clone())
    };
    let jobs = a.jobs.map(|n| n as usize).unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let bs = BatchSettings {
        files: a.files.clone(),
        selection,
        out: a.out.clone(),
        jobs,
        resume: a.resume,
        analyze: Settings {
            load: kappa::load::LoadOptions {
                object: None,
                ..settings.load.clone()
            },
            ..settings
        },
    };
    let bar = crate::progress_bar(
        a.quiet,
        "{spinner} analyze [{elapsed_precise}] [{bar:25}] {pos}/{len} objects, ETA {eta}",
    );
    let result = batch::run(&bs, &BatchProgress(bar.clone()));
    bar.finish_and_clear();
    let done = match result {
        Ok(d) => d,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    for (file, m) in &done.messages {
        for w in m.warnings.iter().take(WARNINGS_SHOWN) {
            eprintln!("warning: {w}");
        }
        if m.warnings.len() > WARNINGS_SHOWN {
            eprintln!(
                "warning: {file}: {} more warnings (all in {})",
                m.warnings.len() - WARNINGS_SHOWN,
                done.out.join(batch::SUMMARY_OUTPUTS[1]).display()
            );
        }
        for n in &m.notes {
            eprintln!("note: {n}");
        }
    }
    print!("{}", batch::Table(&done));
    Ok(if done.failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
