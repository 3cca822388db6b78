//! The `kappa` command: parses arguments, builds a validated run configuration, calls the
//! library and maps results to exit codes (0 success, 2 error; `screen` will add 1 for
//! "some candidates infeasible").

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use hifitime::Epoch;
use serde::Serialize;

use kappa::ephemeris::IngestError;
use kappa::ephemeris::{self, Ephemeris, Format, ReadOptions, VelocityUnits, time};
use kappa::error::Error;
use kappa::frames::EopTable;
use kappa::input::{InputError, InputErrorKind};
use kappa::report;

mod screen_cli;
mod template_cli;

#[derive(Parser)]
#[command(
    name = "kappa",
    version,
    about = "Orbit determination and inverse dynamics from curvature (Garber 2012)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Summarise an ephemeris: objects, spans, steps, gaps, frame, centre, time scale, radii.
    Inspect(InspectArgs),
    /// Convert an ephemeris to CSV or CCSDS OEM (KVN), optionally to an inertial frame.
    Convert(ConvertArgs),
    /// Recover the hidden acceleration of an ephemeris, detect manoeuvres, attribute the rest.
    Analyze(AnalyzeArgs),
    /// Smoothing fit: r, v, a and jerk with 1-sigma at every sample.
    Fit(FitArgs),
    /// Curvature history: kappa, tau, rho, Frenet frame, speed rate, alpha, with 1-sigma.
    Curvature(CurvatureArgs),
    /// Curvature templates: fit a curve family or a profile, show one, match a library.
    Template(template_cli::TemplateArgs),
    /// Thrust-feasibility screening of candidate trajectories (a cone program per sample).
    Screen(screen_cli::ScreenArgs),
    /// Simulate a scenario: an ephemeris (optionally noisy) and the truth of its hidden forces.
    Simulate(SimulateArgs),
    /// Forward control with the fundamental equation: integrate a + u with u = A^+ (b - A a).
    Control(ControlArgs),
    /// Generalized Transfer Equation: the speed and delta-V to leave a circle on a target curve.
    Gte(GteArgs),
}

#[derive(Args)]
struct SimulateArgs {
    /// Scenario file (TOML; see `kappa::simulate` docs and fixtures/scenarios/).
    scenario: PathBuf,
    /// Output ephemeris (kappa CSV).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Truth file: the hidden acceleration t,ax,ay,az (km/s^2) at every output time.
    #[arg(long, value_name = "FILE")]
    truth: Option<PathBuf>,
    /// Gaussian noise on each position coordinate, km (1 sigma).
    #[arg(long, value_name = "SIGMA", default_value_t = 0.0)]
    noise_km: f64,
    /// Gaussian noise on each velocity coordinate, km/s (1 sigma); implies --velocities.
    #[arg(long, value_name = "SIGMA", default_value_t = 0.0)]
    noise_km_s: f64,
    /// Seed of the noise generator (ChaCha8), recorded in the output header.
    #[arg(long, value_name = "N", default_value_t = 1)]
    seed: u64,
    /// Write velocities even when the output is noisy.
    #[arg(long)]
    velocities: bool,
}

/// Options of the smoothing fit.
#[derive(Args, Clone)]
pub(crate) struct FitOptions {
    /// Only this object (id or name); required when the file holds several.
    #[arg(long, value_name = "ID")]
    object: Option<String>,
    /// Known dynamics for the reference-orbit mode (two-body, j2, zonal:N, field:N, sun, moon;
    /// comma-separated): fit an orbit of this model, smooth only the residual.
    #[arg(long, value_name = "MODEL")]
    model: Option<String>,
    /// Position noise, km (1 sigma per coordinate, 1e-12 to 1000); default: estimated from
    /// the data.
    #[arg(long, value_name = "X", value_parser = sigma_km_arg)]
    sigma_km: Option<f64>,
    /// Smoothing weight criterion: ubre (default, with the noise level) or gcv.
    #[arg(long, value_name = "CRITERION", default_value = "ubre")]
    smoothing: String,
    /// A gap longer than this many median steps splits the arc.
    #[arg(long, default_value = "10", value_name = "FACTOR", value_parser = gap_factor_arg)]
    gap_factor: ephemeris::GapFactor,
    #[command(flatten)]
    read: ReadArgs,
}

#[derive(Args)]
struct AnalyzeArgs {
    /// Input ephemeris (CSV, CCSDS OEM KVN/XML, SP3).
    file: PathBuf,
    /// Output directory: accel.csv, curvature.csv, report.json, accel_rtn.svg, curvature.svg.
    /// Created, or replaced whole when it holds only a previous run's outputs (anything else
    /// in it is refused before the analysis).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Only this object (id or name); required when the file holds several.
    #[arg(long, value_name = "ID")]
    object: Option<String>,
    /// Known forces: two-body, j2, zonal:N, field:N, sun, moon, and srp / drag (their
    /// area-to-mass then estimated in every fit), comma-separated.
    #[arg(long, value_name = "MODEL", default_value = "zonal:6")]
    model: String,
    /// Position noise, km (1 sigma per coordinate), or `auto` to estimate it.
    #[arg(long, value_name = "X|auto", default_value = "auto")]
    sigma_km: String,
    /// Probability of reporting a manoeuvre in an arc without one.
    #[arg(long, value_name = "P", default_value_t = 1e-3)]
    false_alarm: f64,
    /// Candidate forces for attribution (constant-rtn, once-per-rev-rtn, srp, drag), or `none`.
    #[arg(
        long,
        value_name = "LIST",
        default_value = "constant-rtn,once-per-rev-rtn,srp,drag"
    )]
    candidates: String,
    /// Significance level at which a candidate force is retained.
    #[arg(long, value_name = "P", default_value_t = 1e-3)]
    attribution_level: f64,
    /// Batch segment length, s (default: max(6 h, 3 orbital periods)).
    #[arg(long, value_name = "S")]
    segment_s: Option<f64>,
    /// A gap longer than this many median steps splits the arc.
    #[arg(long, default_value = "10", value_name = "FACTOR", value_parser = gap_factor_arg)]
    gap_factor: ephemeris::GapFactor,
    /// reference-orbit: smoothing about a fitted orbit of the model and burns fitted with
    /// the orbit (the most precise). generic: the generic smoothing fit alone and burns from
    /// the series, O(N), for long inputs or a first look.
    #[arg(long, value_name = "MODE", default_value = "reference-orbit", value_parser = ["reference-orbit", "reference", "generic"])]
    mode: String,
    #[command(flatten)]
    read: ReadArgs,
}

#[derive(Args)]
struct FitArgs {
    /// Input ephemeris.
    file: PathBuf,
    /// Output table (CSV).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    #[command(flatten)]
    fit: FitOptions,
}

#[derive(Args)]
struct CurvatureArgs {
    /// Input ephemeris.
    file: PathBuf,
    /// Output table (CSV).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Also write an SVG plot of curvature and radius of curvature versus time.
    #[arg(long, value_name = "PATH.svg")]
    plot: Option<PathBuf>,
    #[command(flatten)]
    fit: FitOptions,
}

#[derive(Args)]
struct ControlArgs {
    /// Scenario file (TOML, as for simulate, with [[constraint]] tables).
    scenario: PathBuf,
    /// Controlled trajectory (kappa CSV).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Control history: t,ux,uy,uz,ur,ut,un,u,dv,rank,residual.
    #[arg(long, value_name = "FILE")]
    control: PathBuf,
    /// Directory for control.svg and curvature.svg (and moon.svg, the distance from the
    /// Moon, when the scenario has a [moon]).
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
    /// Write the trajectory as observed: Gaussian noise of this 1-sigma (km) on each position
    /// coordinate, velocities left out (the control history stays exact).
    #[arg(long, value_name = "SIGMA", default_value_t = 0.0)]
    noise_km: f64,
    /// Seed of the noise generator (ChaCha8).
    #[arg(long, value_name = "N", default_value_t = 1)]
    seed: u64,
}

#[derive(Args)]
struct GteArgs {
    /// Radius of the departure circle, km.
    #[arg(long, value_name = "KM")]
    radius_km: f64,
    /// Target family: circle, conic, log-spiral.
    #[arg(long, value_name = "FAMILY")]
    family: String,
    /// Conic eccentricity.
    #[arg(long, value_name = "E")]
    e: Option<f64>,
    /// Conic true anomaly at the meeting point, deg (0: periapsis).
    #[arg(long, value_name = "DEG", default_value_t = 0.0)]
    nu_deg: f64,
    /// Logarithmic spiral growth b (r = c e^(b theta)).
    #[arg(long, value_name = "B")]
    b: Option<f64>,
    /// Gravitational parameter, km^3/s^2 (default: EGM2008 Earth).
    #[arg(long, value_name = "MU")]
    mu: Option<f64>,
    /// JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// How to read an input file.
#[derive(Args, Clone)]
struct ReadArgs {
    /// Force the input format instead of detecting it: csv, oem, oem-xml, sp3.
    #[arg(long, value_name = "FORMAT")]
    format: Option<String>,
    /// CSV: epoch of t = 0, e.g. "2024-03-01T00:00:00 UTC" (overrides a `# epoch:` comment).
    #[arg(long, value_name = "EPOCH")]
    epoch: Option<String>,
    /// CSV field delimiter (one character; `tab` for a tab).
    #[arg(long, value_name = "CHAR", default_value = ",")]
    delimiter: String,
    /// CSV: frame name when the file does not declare one (e.g. EME2000, ITRF).
    #[arg(long, value_name = "NAME")]
    frame: Option<String>,
    /// CSV: centre when the file does not declare one (default EARTH).
    #[arg(long, value_name = "NAME")]
    center: Option<String>,
    /// Sort samples by epoch instead of rejecting out-of-order epochs.
    #[arg(long)]
    sort: bool,
    /// Keep the first sample at a repeated epoch instead of rejecting the file.
    #[arg(long)]
    dedupe: bool,
    /// SP3 velocity units (dm/s is the standard; some producers write m/s).
    #[arg(long, value_name = "UNITS")]
    velocity_units: Option<String>,
    /// IERS finals2000A file for Earth orientation (UT1-UTC, polar motion).
    #[arg(long, value_name = "FILE")]
    eop: Option<PathBuf>,
}

#[derive(Args)]
struct InspectArgs {
    /// Ephemeris files.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Machine-readable JSON on stdout instead of the text summary.
    #[arg(long)]
    json: bool,
    /// A gap is a step longer than this many median steps.
    #[arg(long, default_value = "10", value_name = "FACTOR", value_parser = gap_factor_arg)]
    gap_factor: ephemeris::GapFactor,
    #[command(flatten)]
    read: ReadArgs,
}

#[derive(Args)]
struct ConvertArgs {
    /// Input ephemeris.
    input: PathBuf,
    /// Output file; the format follows --to, else the extension (.csv, or .oem/.kvn).
    output: PathBuf,
    /// Only this object (id or name).
    #[arg(long, value_name = "ID")]
    object: Option<String>,
    /// Output format: csv or oem.
    #[arg(long, value_name = "FORMAT")]
    to: Option<String>,
    /// Rotate Earth-fixed input to the inertial GCRF (use --eop for full accuracy).
    #[arg(long)]
    inertial: bool,
    /// Give a positions-only input (an SP3 without velocity records) the velocities of the
    /// smoothing fit of its positions (in the input's frame; a header comment gives their
    /// largest 1-sigma). OEM needs velocities; this is how to write one from such a file.
    #[arg(long)]
    velocities_from_fit: bool,
    /// A gap longer than this many median steps splits the arcs fitted for
    /// --velocities-from-fit.
    #[arg(long, default_value = "10", value_name = "FACTOR", value_parser = gap_factor_arg)]
    gap_factor: ephemeris::GapFactor,
    #[command(flatten)]
    read: ReadArgs,
}

/// `--gap-factor`: a gap is a step longer than this many median steps, so it is finite and
/// at least 1 (below 1 every step would be a gap; NaN would switch splitting off).
pub(crate) fn gap_factor_arg(text: &str) -> Result<ephemeris::GapFactor, String> {
    text.trim()
        .parse::<f64>()
        .ok()
        .and_then(|x| ephemeris::GapFactor::new(x).ok())
        .ok_or_else(|| format!("`{text}`: expected a finite factor >= 1 (median steps)"))
}

/// A finite number > 0.
pub(crate) fn positive_arg(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!("`{text}`: expected a finite number > 0")),
    }
}

/// The domain of a position noise sigma, km: above 1 nm (the resolution of an f64 at an
/// orbit's radius, 7000 km x 2.2e-16 = 1.6e-12 km) and at most 1000 km (beyond, the noise
/// outgrows the orbit; and its square stays far from overflow).
const SIGMA_KM_RANGE: (f64, f64) = (1e-12, 1e3);

/// `--sigma-km`: a position noise within [`SIGMA_KM_RANGE`].
pub(crate) fn sigma_km_arg(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(x) if x >= SIGMA_KM_RANGE.0 && x <= SIGMA_KM_RANGE.1 => Ok(x),
        _ => Err(format!(
            "`{text}`: expected a noise level in km between {:e} and {:e}",
            SIGMA_KM_RANGE.0, SIGMA_KM_RANGE.1
        )),
    }
}

/// Errors of the command line itself (bad flag values), reported like input errors.
fn usage(flag: &str, text: &str, expected: &str) -> Error {
    Error::Ingest(IngestError::Input(Box::new(InputError::new(
        InputErrorKind::Malformed,
        format!("command line: {flag}"),
        0,
        None,
        text,
        expected,
    ))))
}

impl ReadArgs {
    fn options(&self) -> Result<ReadOptions, Error> {
        let mut o = ReadOptions::default();
        if let Some(f) = &self.format {
            o.format = Some(
                Format::from_name(f)
                    .ok_or_else(|| usage("--format", f, "csv, oem, oem-xml or sp3"))?,
            );
        }
        if let Some(e) = &self.epoch {
            o.epoch = Some(time::parse_epoch_with_scale(e).ok_or_else(|| {
                usage(
                    "--epoch",
                    e,
                    "an ISO 8601 epoch with a time scale, e.g. \"2024-03-01T00:00:00 UTC\"",
                )
            })?);
        }
        o.delimiter = match self.delimiter.as_str() {
            "tab" | "\\t" => b'\t',
            d if d.len() == 1 && d.is_ascii() => d.as_bytes()[0],
            d => return Err(usage("--delimiter", d, "one ASCII character, or `tab`")),
        };
        o.frame = self.frame.clone();
        o.center = self.center.clone();
        o.sort = self.sort;
        o.dedupe = self.dedupe;
        if let Some(u) = &self.velocity_units {
            o.velocity_units = Some(
                VelocityUnits::from_name(u)
                    .ok_or_else(|| usage("--velocity-units", u, "dm/s, m/s or km/s"))?,
            );
        }
        Ok(o)
    }

    fn eop(&self) -> Result<Option<EopTable>, Error> {
        match &self.eop {
            Some(p) => Ok(Some(EopTable::read(p)?)),
            None => Ok(None),
        }
    }
}

/// Set when an output goes to standard output: the summary lines then go to stderr.
static DATA_ON_STDOUT: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Prints a summary line on stdout, or on stderr when stdout carries an output (`-`).
macro_rules! say {
    ($($arg:tt)*) => {
        if $crate::DATA_ON_STDOUT.load(std::sync::atomic::Ordering::Relaxed) {
            eprintln!($($arg)*);
        } else {
            println!($($arg)*);
        }
    };
}
pub(crate) use say;

/// Checks a run's outputs before any work: none is an input, none is a folder or lacks its
/// folder, no two reach one destination. Notes an output on stdout for [`say`].
pub(crate) fn guard_outputs(outputs: &[&Path], inputs: &[PathBuf]) -> Result<(), Error> {
    for o in outputs {
        report::guard_inputs(o, inputs)?;
    }
    report::check_distinct(outputs)?;
    if outputs.iter().any(|o| kappa::output::is_std_stream(o)) {
        DATA_ON_STDOUT.store(true, std::sync::atomic::Ordering::Relaxed);
    }
    Ok(())
}

fn warn_all(warnings: &[String]) {
    for w in warnings {
        eprintln!("warning: {w}");
    }
}

#[derive(Serialize)]
struct ObjectSummary {
    object: String,
    alias: Option<String>,
    frame: String,
    frame_kind: ephemeris::FrameKind,
    center: String,
    time_scale: String,
    start_epoch: String,
    stop_epoch: String,
    span_s: f64,
    samples: usize,
    step: Option<ephemeris::StepStats>,
    gaps: Vec<ephemeris::Gap>,
    arcs: usize,
    velocities: bool,
    accelerations: bool,
    covariances: usize,
    radius_min_km: f64,
    radius_max_km: f64,
    metadata: Vec<(String, String)>,
}

#[derive(Serialize)]
struct FileSummary {
    file: String,
    sha256: String,
    format: Format,
    objects: Vec<ObjectSummary>,
    warnings: Vec<String>,
}

fn summarise(e: &Ephemeris, gap_factor: ephemeris::GapFactor) -> ObjectSummary {
    let (rmin, rmax) = e.radius_range_km().unwrap_or((0.0, 0.0));
    let gaps = e.gaps(gap_factor);
    let scale = time::scale_name(e.time_scale());
    ObjectSummary {
        object: e.object.clone(),
        alias: e.object_alias.clone(),
        frame: e.frame.name.clone(),
        frame_kind: e.frame.kind,
        center: e.center.clone(),
        time_scale: scale.to_string(),
        start_epoch: format!("{} {scale}", e.epoch_text(0, 3)),
        stop_epoch: format!("{} {scale}", e.epoch_text(e.len() - 1, 3)),
        span_s: (e.offsets_ns[e.len() - 1] - e.offsets_ns[0]) as f64 / 1e9,
        samples: e.len(),
        step: e.step_stats(),
        arcs: gaps.len() + 1,
        gaps,
        velocities: e.velocities.is_some(),
        accelerations: e.accelerations.is_some(),
        covariances: e.covariances.len(),
        radius_min_km: rmin,
        radius_max_km: rmax,
        metadata: e.metadata.clone(),
    }
}

fn inspect(args: &InspectArgs) -> Result<(), Error> {
    let options = args.read.options()?;
    if args
        .files
        .iter()
        .filter(|f| kappa::input::is_stdin(f))
        .count()
        > 1
    {
        return Err(usage("FILE", "-", "standard input (`-`) at most once"));
    }
    let gap_factor = args.gap_factor;
    let mut summaries = Vec::new();
    for path in &args.files {
        let bytes = kappa::input::read_input(path)?;
        let shown = kappa::input::shown(path);
        let loaded = ephemeris::read_bytes(&shown, &bytes, &options)?;
        summaries.push(FileSummary {
            file: shown.display().to_string(),
            sha256: report::sha256_hex(&bytes),
            format: loaded.format,
            objects: loaded
                .ephemerides
                .iter()
                .map(|e| summarise(e, gap_factor))
                .collect(),
            warnings: loaded.warnings,
        });
    }
    for s in &summaries {
        warn_all(&s.warnings);
    }
    if args.json {
        let text = serde_json::to_string_pretty(&summaries).expect("summary serialises");
        println!("{text}");
        return Ok(());
    }
    for s in &summaries {
        print_summary(s);
    }
    Ok(())
}

fn print_summary(s: &FileSummary) {
    println!(
        "{} ({}, {} object{})",
        s.file,
        s.format.name(),
        s.objects.len(),
        if s.objects.len() == 1 { "" } else { "s" }
    );
    let Some(first) = s.objects.first() else {
        return;
    };
    let uniform = s.objects.iter().all(|o| {
        o.frame == first.frame && o.center == first.center && o.time_scale == first.time_scale
    });
    if uniform {
        println!(
            "  frame {} ({}), centre {}, time scale {}",
            first.frame,
            first.frame_kind_name(),
            first.center,
            first.time_scale
        );
    }
    println!(
        "  {:<14} {:>7} {:<27} {:<27} {:>21} {:>5} {:>3} {:>21}",
        "object", "samples", "start", "stop", "step min/med/max s", "gaps", "v/a", "radius km"
    );
    for o in &s.objects {
        let step = o
            .step
            .map(|st| {
                format!(
                    "{}/{}/{}",
                    short(st.min_s),
                    short(st.median_s),
                    short(st.max_s)
                )
            })
            .unwrap_or_else(|| "-".into());
        let va = format!(
            "{}{}",
            if o.velocities { "v" } else { "-" },
            if o.accelerations { "a" } else { "-" }
        );
        println!(
            "  {:<14} {:>7} {:<27} {:<27} {:>21} {:>5} {:>3} {:>21}",
            o.object,
            o.samples,
            o.start_epoch,
            o.stop_epoch,
            step,
            o.gaps.len(),
            va,
            format!("{:.1}-{:.1}", o.radius_min_km, o.radius_max_km)
        );
        if !uniform {
            println!(
                "    frame {} ({}), centre {}, time scale {}",
                o.frame,
                o.frame_kind_name(),
                o.center,
                o.time_scale
            );
        }
        for g in o.gaps.iter().take(5) {
            println!(
                "    gap of {} s after t = {} s (sample {}): arc split there",
                short(g.duration_s),
                short(g.start_s),
                g.after
            );
        }
        if o.gaps.len() > 5 {
            println!("    ... {} more gaps", o.gaps.len() - 5);
        }
        if o.covariances > 0 {
            println!("    {} covariance matrices", o.covariances);
        }
    }
}

impl ObjectSummary {
    fn frame_kind_name(&self) -> String {
        self.frame_kind.to_string()
    }
}

fn short(x: f64) -> String {
    if (x - x.round()).abs() < 1e-9 {
        format!("{x:.0}")
    } else {
        format!("{x:.3}")
    }
}

fn convert(args: &ConvertArgs) -> Result<(), Error> {
    let options = args.read.options()?;
    guard_outputs(&[&args.output], std::slice::from_ref(&args.input))?;
    let loaded = ephemeris::read(&args.input, &options)?;
    warn_all(&loaded.warnings);
    let mut chosen = ephemeris::select(loaded, args.object.as_deref(), &args.input)?;
    if args.velocities_from_fit {
        let settings = kappa::fit::FitSettings::default();
        let mut out = Vec::with_capacity(chosen.len());
        for e in &chosen {
            let (with, note) =
                kappa::fit::velocities::with_fitted_velocities(e, args.gap_factor, &settings)?;
            if let Some(n) = note {
                eprintln!(
                    "note: {}: velocities from the smoothing fit ({} arc{}), largest 1-sigma {:.3e} km/s",
                    e.object,
                    n.arcs,
                    if n.arcs == 1 { "" } else { "s" },
                    n.max_sigma_km_s
                );
            }
            out.push(with);
        }
        chosen = out;
    }
    if args.inertial {
        let eop = args.read.eop()?;
        let mut out = Vec::with_capacity(chosen.len());
        for e in &chosen {
            let (i, note) = e.to_inertial(eop.as_ref())?;
            warn_all(&note.warnings);
            out.push(i);
        }
        chosen = out;
    }
    let to = match &args.to {
        Some(t) => t.to_ascii_lowercase(),
        None => match args
            .output
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("csv") => "csv".into(),
            Some("oem") | Some("kvn") => "oem".into(),
            other => {
                return Err(usage(
                    "OUT",
                    other.unwrap_or(""),
                    "an output name ending .csv, .oem or .kvn, or --to csv|oem",
                ));
            }
        },
    };
    let path: &Path = &args.output;
    match to.as_str() {
        "csv" => report::write_atomic(path, |f| ephemeris::csv::write(f, &chosen, path))?,
        "oem" => {
            // The clock, on the UTC calendar of kappa's leap-second table, to the second.
            let now = Epoch::now()
                .map(|e| {
                    let tai = time::to_tai(e).round(hifitime::Unit::Second * 1);
                    time::format_calendar_in(tai, hifitime::TimeScale::UTC, 0)
                })
                .unwrap_or_default();
            report::write_atomic(path, |f| ephemeris::oem::write(f, &chosen, path, &now))?
        }
        other => return Err(usage("--to", other, "csv or oem")),
    }
    eprintln!(
        "wrote {} ({} object{})",
        path.display(),
        chosen.len(),
        if chosen.len() == 1 { "" } else { "s" }
    );
    Ok(())
}

fn simulate(args: &SimulateArgs) -> Result<(), Error> {
    for (flag, v) in [
        ("--noise-km", args.noise_km),
        ("--noise-km-s", args.noise_km_s),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(usage(flag, &v.to_string(), "a finite noise sigma >= 0"));
        }
    }
    let inputs = [args.scenario.clone()];
    let mut outputs = vec![args.out.as_path()];
    outputs.extend(args.truth.as_deref());
    guard_outputs(&outputs, &inputs)?;
    let prepared = kappa::simulate::Scenario::read(&args.scenario)?;
    let noise = kappa::simulate::Noise {
        sigma_km: args.noise_km,
        sigma_km_s: args.noise_km_s,
        seed: args.seed,
        velocities: args.velocities || args.noise_km_s > 0.0,
    };
    let sim = kappa::simulate::run(&prepared, &noise, &args.scenario)?;
    let out = args.out.clone();
    let mut files: Vec<(PathBuf, report::Filler<'_>)> = Vec::new();
    let eph = std::slice::from_ref(&sim.ephemeris);
    files.push((
        out.clone(),
        Box::new(|f| ephemeris::csv::write(f, eph, &out)),
    ));
    if let Some(t) = &args.truth {
        let sim_ref = &sim;
        files.push((
            t.clone(),
            Box::new(move |f| kappa::simulate::write_truth(f, sim_ref, t)),
        ));
    }
    report::write_atomic_all(files)?;
    eprintln!(
        "wrote {} ({} samples{}); {} integrator steps, {} stops at discontinuities",
        args.out.display(),
        sim.ephemeris.len(),
        args.truth
            .as_ref()
            .map(|t| format!(", truth {}", t.display()))
            .unwrap_or_default(),
        sim.trajectory.steps,
        sim.trajectory.stops
    );
    Ok(())
}

/// Reads the input and picks the object (all objects without `object`), rotated to the
/// GCRF when `inertial` and the file is Earth-fixed; with the sha256 of the file's bytes.
fn load_objects(
    file: &Path,
    object: Option<&str>,
    read: &ReadArgs,
    inertial: bool,
) -> Result<(Vec<Ephemeris>, String), Error> {
    let options = read.options()?;
    let bytes = kappa::input::read_input(file)?;
    let loaded = ephemeris::read_bytes(&kappa::input::shown(file), &bytes, &options)?;
    let sha256 = report::sha256_hex(&bytes);
    drop(bytes);
    warn_all(&loaded.warnings);
    let mut chosen = ephemeris::select(loaded, object, file)?;
    // The reference orbit is integrated in the GCRF: Earth-fixed input is rotated first.
    if inertial
        && chosen
            .iter()
            .any(|e| e.frame.kind == ephemeris::FrameKind::EarthFixed)
    {
        let eop = read.eop()?;
        let mut rotated = Vec::with_capacity(chosen.len());
        for e in &chosen {
            let (i, note) = e.to_inertial(eop.as_ref())?;
            warn_all(&note.warnings);
            eprintln!(
                "note: {}: {} rotated from {} to GCRF for the reference orbit",
                file.display(),
                e.object,
                e.frame.name
            );
            rotated.push(i);
        }
        chosen = rotated;
    }
    Ok((chosen, sha256))
}

/// Reads the input, picks one object (rotated to the GCRF when `inertial` and the file is
/// Earth-fixed), and splits it into arcs of at least the fit's minimum length. Also returns
/// the sha256 of the file's bytes, for reports.
fn load_arcs(
    file: &Path,
    object: Option<&str>,
    read: &ReadArgs,
    gap_factor: ephemeris::GapFactor,
    inertial: bool,
) -> Result<(Vec<Ephemeris>, String), Error> {
    let (mut chosen, sha256) = load_objects(file, object, read, inertial)?;
    let names: Vec<String> = chosen.iter().map(|e| e.object.clone()).collect();
    if names.iter().any(|n| n != &names[0]) {
        let mut uniq = names.clone();
        uniq.dedup();
        return Err(Error::Ingest(IngestError::ObjectRequired {
            path: file.to_path_buf(),
            available: uniq.join(", "),
        }));
    }
    let mut arcs_out = Vec::new();
    for e in chosen.drain(..) {
        let (arcs, gaps) = e.split_arcs(gap_factor);
        for g in &gaps {
            eprintln!(
                "warning: {}: gap of {:.3} s after t = {:.3} s: arcs fitted separately",
                file.display(),
                g.duration_s,
                g.start_s
            );
        }
        for arc in arcs {
            if arc.len() < kappa::fit::MIN_SAMPLES {
                eprintln!(
                    "warning: {}: arc of {} samples from t = {:.3} s skipped (the fit needs {})",
                    file.display(),
                    arc.len(),
                    arc.t_s(0),
                    kappa::fit::MIN_SAMPLES
                );
                continue;
            }
            arcs_out.push(arc);
        }
    }
    if arcs_out.is_empty() {
        return Err(Error::Fit(kappa::fit::FitError::TooFewSamples {
            object: names[0].clone(),
            found: 0,
            needed: kappa::fit::MIN_SAMPLES,
        }));
    }
    Ok((arcs_out, sha256))
}

/// Reads the input, picks one object, splits it into arcs and fits each arc.
pub(crate) fn fit_arcs(
    file: &Path,
    o: &FitOptions,
) -> Result<Vec<kappa::fit::SmoothTrajectory>, Error> {
    fit_arcs_in(file, o, o.model.is_some()).map(|(fits, _)| fits)
}

/// [`fit_arcs`], with Earth-fixed inputs taken to an inertial frame first when `inertial`
/// (always so in the reference-orbit mode, whose dynamics are inertial), and the input's
/// sha256.
pub(crate) fn fit_arcs_in(
    file: &Path,
    o: &FitOptions,
    inertial: bool,
) -> Result<(Vec<kappa::fit::SmoothTrajectory>, String), Error> {
    let known = match &o.model {
        Some(spec) => Some(kappa::dynamics::Dynamics::new(
            kappa::dynamics::parse_gravity_models(spec)
                .map_err(|e| usage("--model", &e.text, &e.to_string()))?,
        )),
        None => None,
    };
    let (mut chosen, sha256) = load_arcs(
        file,
        o.object.as_deref(),
        &o.read,
        o.gap_factor,
        inertial || known.is_some(),
    )?;
    let smoothing = match o.smoothing.as_str() {
        "ubre" => kappa::fit::Smoothing::Ubre,
        "gcv" => kappa::fit::Smoothing::Gcv,
        other => return Err(usage("--smoothing", other, "ubre or gcv")),
    };
    let settings = kappa::fit::FitSettings {
        sigma_km: o.sigma_km,
        smoothing,
        ..Default::default()
    };
    let mut fits = Vec::new();
    for arc in chosen.drain(..) {
        match &known {
            Some(models) => fits.extend(kappa::fit::reference::fit_segments(
                &arc,
                models,
                &settings,
                &kappa::fit::reference::ReferenceSettings::default(),
            )?),
            None => fits.push(kappa::fit::fit_generic(&arc, &settings)?),
        }
    }
    for f in &fits {
        if let Some(r) = &f.reference {
            eprintln!(
                "reference orbit {}: model {}, {} Gauss-Newton iterations, RMS position residual {:.3e} km",
                f.object, r.model, r.iterations, r.rms_residual_km
            );
        }
        eprintln!(
            "fit {}: noise {:.3e} km ({}), residual {:.3e} km, log10 lambda {:.2} ({}), dof {:.1}, {} outliers",
            f.object,
            f.noise.sigma_km,
            f.noise.method,
            f.noise.residual_sigma_km,
            f.log10_lambda,
            f.lambda_choice,
            f.effective_dof,
            f.outliers.len()
        );
    }
    Ok((fits, sha256))
}

fn fit(args: &FitArgs) -> Result<(), Error> {
    guard_outputs(&[&args.out], std::slice::from_ref(&args.file))?;
    let fits = fit_arcs(&args.file, &args.fit)?;
    let out = &args.out;
    report::write_atomic(out, |f| report::tables::write_fit(f, &fits, out))?;
    say!("wrote {}", out.display());
    Ok(())
}

fn curvature(args: &CurvatureArgs) -> Result<(), Error> {
    let inputs = [args.file.clone()];
    let mut outputs = vec![args.out.as_path()];
    outputs.extend(args.plot.as_deref());
    guard_outputs(&outputs, &inputs)?;
    let fits = fit_arcs(&args.file, &args.fit)?;
    let hist: Vec<kappa::curvature::CurvatureHistory> =
        fits.iter().map(kappa::curvature::history).collect();
    let origin = fits[0].origin;
    let out = args.out.clone();
    let mut files: Vec<(PathBuf, report::Filler<'_>)> = Vec::new();
    let h = &hist;
    files.push((
        out.clone(),
        Box::new(move |f| report::tables::write_curvature(f, h, origin, &out)),
    ));
    if let Some(p) = &args.plot {
        files.push(report::text_file(p, report::plot::curvature_svg(&hist, p)?));
    }
    report::write_atomic_all(files)?;
    let flagged = hist
        .iter()
        .flat_map(|h| &h.samples)
        .filter(|s| s.flag_speed || s.flag_straight)
        .count();
    say!(
        "wrote {}{}; {} samples, {} flagged undefined",
        args.out.display(),
        args.plot
            .as_ref()
            .map(|p| format!(" and {}", p.display()))
            .unwrap_or_default(),
        hist.iter().map(|h| h.samples.len()).sum::<usize>(),
        flagged
    );
    Ok(())
}

fn control(args: &ControlArgs) -> Result<(), Error> {
    let inputs = [args.scenario.clone()];
    if !(args.noise_km >= 0.0 && args.noise_km.is_finite()) {
        return Err(usage(
            "--noise-km",
            &args.noise_km.to_string(),
            "a 1-sigma >= 0 km",
        ));
    }
    let mut outputs = vec![args.out.clone(), args.control.clone()];
    if let Some(dir) = &args.plot {
        match std::fs::metadata(dir) {
            // An existing plot folder: its files must not clash with the other outputs. (A
            // folder still to be created holds no other output: those need their folder.)
            Ok(m) if m.is_dir() => outputs.extend(
                ["control.svg", "curvature.svg", "moon.svg"]
                    .iter()
                    .map(|n| dir.join(n)),
            ),
            Ok(_) => {
                return Err(kappa::output::OutputError::NotAFolder { path: dir.clone() }.into());
            }
            Err(_) => {}
        }
    }
    guard_outputs(
        &outputs.iter().map(PathBuf::as_path).collect::<Vec<_>>(),
        &inputs,
    )?;
    let text = kappa::input::read_input_text(&args.scenario, "a control scenario (TOML)")?;
    let run = kappa::simulate::run_controlled(&args.scenario, &text)?;
    let e = &run.ephemeris;
    let (out, ctl) = (args.out.clone(), args.control.clone());
    let written = kappa::simulate::observed(e, args.noise_km, args.seed)?;
    let eph = std::slice::from_ref(&written);
    let mut files: Vec<(PathBuf, report::Filler<'_>)> = Vec::new();
    files.push((
        out.clone(),
        Box::new(move |f| ephemeris::csv::write(f, eph, &out)),
    ));
    let run_ref = &run;
    files.push((
        ctl.clone(),
        Box::new(move |f| kappa::simulate::write_control(f, run_ref, &ctl)),
    ));
    if let Some(dir) = &args.plot {
        std::fs::create_dir_all(dir).map_err(|source| kappa::output::OutputError::Io {
            path: dir.clone(),
            source,
        })?;
        let t = e.times_s();
        let comp = |k: usize| run.control.iter().map(|u| u[k]).collect::<Vec<f64>>();
        let norm: Vec<f64> = run.control.iter().map(|u| u.norm()).collect();
        let cpath = dir.join("control.svg");
        let svg = report::plot::series_svg(
            "control acceleration",
            "km/s^2",
            &t,
            &[
                ("ux", comp(0)),
                ("uy", comp(1)),
                ("uz", comp(2)),
                ("|u|", norm),
            ],
            &cpath,
        )?;
        let vel = e.velocities.as_ref().expect("velocities");
        let mut samples: Vec<kappa::curvature::CurvatureSample> = (0..e.len())
            .map(|k| {
                let kin = kappa::curvature::Kinematics {
                    r: e.positions[k],
                    v: vel[k],
                    a: run.natural[k] + run.control[k],
                    j: nalgebra::Vector3::zeros(),
                };
                kappa::curvature::sample(t[k], &kin, None, None)
            })
            .collect();
        let kin: Vec<_> = (0..e.len())
            .map(|k| (e.positions[k], vel[k], run.natural[k] + run.control[k]))
            .collect();
        kappa::curvature::accumulate_path(&mut samples, &kin, None);
        let hist = vec![kappa::curvature::CurvatureHistory {
            object: e.object.clone(),
            frame: e.frame.name.clone(),
            samples,
            planar: false,
            mean_h: None,
        }];
        let kpath = dir.join("curvature.svg");
        let ksvg = report::plot::curvature_svg(&hist, &kpath)?;
        files.push(report::text_file(&cpath, svg));
        files.push(report::text_file(&kpath, ksvg));
        // With a Moon, the distance from it (the paper's Fig. 10 shows the lunar altitude).
        if let Some(m) = run.moon {
            let d: Vec<f64> = (0..e.len())
                .map(|k| (e.positions[k] - m.state(t[k]).0).norm())
                .collect();
            let mpath = dir.join("moon.svg");
            let msvg = report::plot::series_svg(
                "distance from the Moon's centre",
                "km",
                &t,
                &[("|r - r_moon|", d)],
                &mpath,
            )?;
            files.push(report::text_file(&mpath, msvg));
        }
    }
    report::write_atomic_all(files)?;
    let worst = run.residual.iter().copied().fold(0.0, f64::max);
    say!(
        "wrote {} and {}: {} states, delta-V {:.6} km/s, largest constraint residual {:.3e}",
        args.out.display(),
        args.control.display(),
        e.len(),
        run.delta_v_km_s.last().copied().unwrap_or(0.0),
        worst
    );
    for ph in &run.phases {
        say!("  {ph}");
    }
    for note in &run.notes {
        say!("  {note}");
    }
    for d in &run.drift {
        say!("  {d}");
    }
    Ok(())
}

/// Parses an analysis model: gravity and third bodies are known; `srp` and `drag` are
/// estimated.
fn analysis_model(
    spec: &str,
) -> Result<
    (
        kappa::dynamics::Dynamics,
        Vec<kappa::inverse::batch::Empirical>,
    ),
    Error,
> {
    use kappa::inverse::batch::Empirical;
    let mut gravity = Vec::new();
    let mut forced = Vec::new();
    for raw in spec.split(',').map(str::trim).filter(|x| !x.is_empty()) {
        let m = match raw.to_ascii_lowercase().as_str() {
            "srp" => Empirical::Srp,
            "drag" => Empirical::Drag,
            _ => {
                gravity.push(raw);
                continue;
            }
        };
        if forced.contains(&m) {
            return Err(usage(
                "--model",
                raw,
                &format!(
                    "`{raw}` once: it is estimated in every fit, and twice would count it twice"
                ),
            ));
        }
        forced.push(m);
    }
    let models = kappa::dynamics::parse_gravity_models(&gravity.join(","))
        .map_err(|e| usage("--model", &e.text, &format!("{e} (or srp, drag)")))?;
    Ok((kappa::dynamics::Dynamics::new(models), forced))
}

fn candidates_flag(text: &str) -> Result<Vec<kappa::inverse::batch::Empirical>, Error> {
    use kappa::inverse::batch::Empirical;
    if text.trim() == "none" {
        return Ok(Vec::new());
    }
    let mut out: Vec<Empirical> = Vec::new();
    for c in text.split(',').map(str::trim).filter(|x| !x.is_empty()) {
        let m = Empirical::ALL
            .into_iter()
            .find(|m| m.name() == c)
            .ok_or_else(|| {
                usage(
                    "--candidates",
                    c,
                    "constant-rtn, once-per-rev-rtn, srp, drag (comma-separated) or none",
                )
            })?;
        if out.contains(&m) {
            return Err(usage("--candidates", c, "each candidate force once"));
        }
        out.push(m);
    }
    Ok(out)
}

struct Progress(indicatif::ProgressBar);

impl kappa::inverse::Observer for Progress {
    fn stage(&self, name: &str) {
        self.0.set_message(name.to_string());
    }
}

fn analyze(args: &AnalyzeArgs) -> Result<(), Error> {
    use kappa::inverse::{self, AnalyzeSettings};
    let (known, forced) = analysis_model(&args.model)?;
    let sigma_km = match args.sigma_km.trim() {
        "auto" => None,
        t => Some(sigma_km_arg(t).map_err(|e| usage("--sigma-km", t, &format!("{e}, or auto")))?),
    };
    for (flag, p) in [
        ("--false-alarm", args.false_alarm),
        ("--attribution-level", args.attribution_level),
    ] {
        if !(p > 0.0 && p < 1.0) {
            return Err(usage(flag, &p.to_string(), "a probability between 0 and 1"));
        }
    }
    if let Some(l) = args.segment_s
        && !(l.is_finite() && l > 0.0)
    {
        return Err(usage(
            "--segment-s",
            &l.to_string(),
            "a positive length in s",
        ));
    }
    let names = [
        "accel.csv",
        "curvature.csv",
        "report.json",
        "accel_rtn.svg",
        "curvature.svg",
    ];
    let out_dir = report::OutputDir::prepare(&args.out, &names)?;
    let paths: Vec<PathBuf> = names.iter().map(|n| out_dir.file(n)).collect();
    let inputs = [args.file.clone()];
    for p in &paths {
        report::guard_inputs(p, &inputs)?;
    }
    let (arcs, input_sha256) = load_arcs(
        &args.file,
        args.object.as_deref(),
        &args.read,
        args.gap_factor,
        true,
    )?;
    let generic = args.mode == "generic";
    let mut settings = if generic {
        AnalyzeSettings::generic()
    } else {
        AnalyzeSettings::default()
    };
    settings.fit.sigma_km = sigma_km;
    settings.detect.false_alarm = args.false_alarm;
    settings.attribution_level = args.attribution_level;
    settings.candidates = candidates_flag(&args.candidates)?;
    settings.segment_s = args.segment_s;
    settings.forced = forced;
    let bar = indicatif::ProgressBar::new_spinner();
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let mut results = Vec::with_capacity(arcs.len());
    for (k, arc) in arcs.iter().enumerate() {
        bar.set_prefix(format!("arc {}/{}", k + 1, arcs.len()));
        let progress = Progress(bar.clone());
        results.push(if generic {
            inverse::analyze_generic(arc, &known, &settings, &progress)?
        } else {
            inverse::analyze_arc(arc, &known, &settings, &progress)?
        });
    }
    bar.finish_and_clear();
    // Manoeuvre numbering across arcs.
    let mut offsets = Vec::with_capacity(results.len());
    let mut count = 0;
    for r in &results {
        offsets.push(count);
        count += r.manoeuvres.len();
    }
    let report_json = analysis_report(args, &known, &settings, &arcs, &results, &input_sha256);
    let hist: Vec<kappa::curvature::CurvatureHistory> =
        results.iter().map(|r| r.curvature.clone()).collect();
    let accel_svg = report::plot::band_panels_svg(
        &format!(
            "hidden acceleration of {} (RTN, km/s^2; blue: estimate and 1-sigma, grey: raw, orange: manoeuvres)",
            arcs[0].object
        ),
        &["radial", "along-track (transverse)", "cross-track (normal)"]
            .iter()
            .enumerate()
            .map(|(j, label)| report::plot::BandPanel {
                label: label.to_string(),
                arcs: results
                    .iter()
                    .map(|r| {
                        r.samples
                            .iter()
                            .map(|s| (s.t_s, s.rtn[j], s.sigma_rtn[j], s.raw_rtn[j]))
                            .collect()
                    })
                    .collect(),
            })
            .collect::<Vec<_>>(),
        &results
            .iter()
            .flat_map(|r| r.manoeuvres.iter().map(|m| (m.start_s, m.stop_s)))
            .collect::<Vec<_>>(),
        &paths[3],
    )?;
    let curvature_svg = report::plot::curvature_svg(&hist, &paths[4])?;
    let origin = arcs[0].origin;
    let (r, o, h) = (&results, &offsets, &hist);
    let (p0, p1) = (&paths[0], &paths[1]);
    let text = |k: usize, t: String| report::text_file(&paths[k], t).1;
    let files: Vec<(&str, report::Filler<'_>)> = vec![
        (
            names[0],
            Box::new(move |f| report::tables::write_accel(f, r, o, p0)),
        ),
        (
            names[1],
            Box::new(move |f| report::tables::write_curvature(f, h, origin, p1)),
        ),
        (
            names[2],
            text(
                2,
                serde_json::to_string_pretty(&report_json).expect("JSON of plain data") + "\n",
            ),
        ),
        (names[3], text(3, accel_svg)),
        (names[4], text(4, curvature_svg)),
    ];
    out_dir.write(files)?;
    print_analysis(args, &known, &arcs, &results);
    Ok(())
}

fn analysis_report(
    args: &AnalyzeArgs,
    known: &kappa::dynamics::Dynamics,
    settings: &kappa::inverse::AnalyzeSettings,
    arcs: &[Ephemeris],
    results: &[kappa::inverse::ArcAnalysis],
    input_sha256: &str,
) -> serde_json::Value {
    use serde_json::json;
    let e0 = &arcs[0];
    let mut manoeuvres = Vec::new();
    let mut attribution = Vec::new();
    let mut arc_list = Vec::new();
    for (k, (arc, r)) in arcs.iter().zip(results).enumerate() {
        for m in &r.manoeuvres {
            let mut v = serde_json::to_value(m).expect("plain data");
            v["arc"] = json!(k);
            manoeuvres.push(v);
        }
        for a in &r.attribution {
            let mut v = serde_json::to_value(a).expect("plain data");
            v["arc"] = json!(k);
            attribution.push(v);
        }
        arc_list.push(json!({
            "index": k,
            "samples": arc.len(),
            "start_s": arc.t_s(0),
            "stop_s": arc.t_s(arc.len() - 1),
            "start_epoch": time::format_epoch(arc.epoch(0)),
            "frame": arc.frame.name,
            "noise": r.noise,
            "raw_window_s": r.window_s,
            "batch_segments_s": r.segments_s,
            "detection": r.detection.iter().map(|d| json!({
                "scale": d.scale,
                "independent_tests": d.tests,
                "per_test_level": d.per_test_level,
                "threshold": d.threshold,
                "gaussian_threshold": d.gaussian_threshold,
                "tail_threshold": d.tail_threshold,
                "candidates": d.candidates,
            })).collect::<Vec<_>>(),
            "residual": r.residual,
        }));
    }
    json!({
        "tool": {"name": "kappa", "version": env!("CARGO_PKG_VERSION")},
        "command": "analyze",
        "inputs": [{
            "path": args.file.display().to_string(),
            "sha256": input_sha256,
            "format": e0.source.format.name(),
            "object": e0.object,
        }],
        "eop": args.read.eop.as_ref().map(|p| p.display().to_string()),
        "model": known.name(),
        "model_spec": args.model,
        "mode": results[0].mode.name(),
        "frame": {
            "analysis": e0.frame.name,
            "axes": "accel.csv a* are in the analysis frame's inertial axes; a_r, a_t, a_n in RTN of the fitted state",
        },
        "time_base": {
            "t": if e0.native_time { "the input's t column" } else { "seconds from the first epoch" },
            "origin": time::format_epoch(e0.origin),
        },
        "units": {"acceleration": "km/s^2", "time": "s", "delta_v": "km/s"},
        "settings": settings,
        "noise": results.iter().map(|r| &r.noise).collect::<Vec<_>>(),
        "manoeuvres": manoeuvres,
        "attribution": attribution,
        "residual": results.iter().map(|r| &r.residual).collect::<Vec<_>>(),
        "arcs": arc_list,
        "outputs": ["accel.csv", "curvature.csv", "report.json", "accel_rtn.svg", "curvature.svg"],
    })
}

fn print_analysis(
    args: &AnalyzeArgs,
    known: &kappa::dynamics::Dynamics,
    arcs: &[Ephemeris],
    results: &[kappa::inverse::ArcAnalysis],
) {
    let e0 = &arcs[0];
    let n: usize = arcs.iter().map(|a| a.len()).sum();
    println!(
        "kappa analyze {}: {} ({} samples, {} arc{}, {}, {})",
        args.file.display(),
        e0.object,
        n,
        arcs.len(),
        if arcs.len() == 1 { "" } else { "s" },
        e0.frame.name,
        time::scale_name(e0.time_scale())
    );
    println!(
        "{} mode; known model {}; noise {:.3e} km ({}); raw estimate window {:.0} s",
        results[0].mode.name(),
        known.name(),
        results[0].noise.sigma_km,
        results[0].noise.method,
        results[0].window_s
    );
    let total: usize = results.iter().map(|r| r.manoeuvres.len()).sum();
    println!(
        "manoeuvres: {total} at false-alarm rate {:e} per arc",
        args.false_alarm
    );
    if total > 0 {
        println!(
            "  {:>2} {:>3} {:<29} {:>14} {:>24} {:>22} {:>26} {:>9}",
            "#", "arc", "start epoch", "duration s", "|a| km/s^2", "dv m/s", "direction RTN", "p"
        );
    }
    let mut k = 0;
    for (arc, r) in results.iter().enumerate() {
        for m in &r.manoeuvres {
            println!(
                "  {:>2} {:>3} {:<29} {:>14} {:>24} {:>22} {:>26} {:>9}",
                k,
                arc,
                m.start_epoch,
                format!("{:.1}±{:.1}", m.duration_s, m.sigma_duration_s),
                format!(
                    "{:.5e}±{:.1e}",
                    m.mean_accel_km_s2, m.sigma_mean_accel_km_s2
                ),
                format!(
                    "{:.4}±{:.4}",
                    m.delta_v_km_s * 1e3,
                    m.sigma_delta_v_km_s * 1e3
                ),
                format!(
                    "({:+.3} {:+.3} {:+.3})",
                    m.direction_rtn[0], m.direction_rtn[1], m.direction_rtn[2]
                ),
                if m.p_value < 1e-16 {
                    "<1e-16".to_string()
                } else {
                    format!("{:.1e}", m.p_value)
                }
            );
            k += 1;
        }
    }
    for (arc, r) in results.iter().enumerate() {
        let tested: Vec<String> = r
            .attribution
            .iter()
            .map(|a| {
                format!(
                    "{} {} (p {:.1e})",
                    a.model,
                    if a.retained { "RETAINED" } else { "no" },
                    a.p_value
                )
            })
            .collect();
        if !tested.is_empty() {
            println!("attribution arc {arc}: {}", tested.join(", "));
        }
        for a in r.attribution.iter().filter(|a| a.retained) {
            for p in &a.parameters {
                println!(
                    "  {} {} = {:.4e} ± {:.1e} {}",
                    a.model, p.name, p.value, p.sigma, p.unit
                );
            }
        }
        let s = &r.residual;
        println!(
            "residual arc {arc}: position RMS {:.3e} km; hidden accel outside manoeuvres RMS RTN ({:.2e}, {:.2e}, {:.2e}) km/s^2, rms(a/sigma) ({:.2}, {:.2}, {:.2})",
            s.position_rms_km,
            s.accel_rms_rtn_km_s2[0],
            s.accel_rms_rtn_km_s2[1],
            s.accel_rms_rtn_km_s2[2],
            s.accel_rms_over_sigma_rtn[0],
            s.accel_rms_over_sigma_rtn[1],
            s.accel_rms_over_sigma_rtn[2]
        );
    }
    println!(
        "wrote {}/{{accel.csv, curvature.csv, report.json, accel_rtn.svg, curvature.svg}}",
        args.out.display()
    );
}

fn gte(args: &GteArgs) -> Result<(), Error> {
    use kappa::fundamental::gte::{Target, from_circle};
    let need = |x: Option<f64>, flag: &str| {
        x.ok_or_else(|| usage(flag, "(missing)", "a value for this family"))
    };
    let target = match args.family.as_str() {
        "circle" => Target::Circle,
        "conic" => Target::Conic {
            e: need(args.e, "--e")?,
            nu_deg: args.nu_deg,
        },
        "log-spiral" => Target::LogSpiral {
            b: need(args.b, "--b")?,
        },
        other => return Err(usage("--family", other, "circle, conic or log-spiral")),
    };
    let mu = args.mu.unwrap_or(kappa::dynamics::MU_EARTH);
    let t = from_circle(mu, args.radius_km, &target).map_err(|e| {
        usage(
            "kappa gte",
            &e.to_string(),
            "valid departure and target parameters",
        )
    })?;
    if args.json {
        println!("{}", serde_json::json!({ "target": target, "transfer": t }));
    } else {
        println!(
            "departure circle r = {} km: v0 = {:.6} km/s, |a| = {:.6e} km/s^2, kappa0 = {:.6e} 1/km",
            t.radius_km, t.speed_0_km_s, t.accel_km_s2, t.kappa_0_1_km
        );
        println!(
            "target {}: kappa_f = {:.6e} 1/km, flight-path angle {:.4} deg",
            args.family, t.kappa_f_1_km, t.gamma_f_deg
        );
        println!(
            "speed needed v_f = {:.6} km/s; speed change {:.6} km/s; vector delta-V {:.6} km/s",
            t.speed_f_km_s, t.speed_change_km_s, t.delta_v_km_s
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, so printing into a closed pipe (`kappa ... | head`) would panic in
    // println!. The default action ends the process quietly, as for other Unix tools; output
    // files are written before the summary, each complete or not at all.
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to its default before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Inspect(a) => inspect(a),
        Command::Convert(a) => convert(a),
        Command::Analyze(a) => analyze(a),
        Command::Fit(a) => fit(a),
        Command::Curvature(a) => curvature(a),
        Command::Template(a) => template_cli::run(a),
        Command::Screen(a) => match screen_cli::run(a) {
            Ok(code) => return ExitCode::from(code),
            Err(e) => Err(e),
        },
        Command::Simulate(a) => simulate(a),
        Command::Control(a) => control(a),
        Command::Gte(a) => gte(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
