//! The `kappa` command: parses arguments, builds a validated run configuration, calls the
//! library and maps results to exit codes (0 success, 2 error; `screen` will add 1 for
//! "some candidates infeasible").

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use hifitime::Epoch;
use serde::Serialize;

use kappa::ephemeris::{self, Ephemeris, Format, ReadOptions, VelocityUnits, time};
use kappa::error::{Error, IngestError, InputError, InputErrorKind};
use kappa::frames::EopTable;
use kappa::report;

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
    /// (reserved) Recover hidden perturbations from an ephemeris.
    Analyze(Reserved),
    /// Smoothing fit: r, v, a and jerk with 1-sigma at every sample.
    Fit(FitArgs),
    /// Curvature history: kappa, tau, rho, Frenet frame, speed rate, alpha, with 1-sigma.
    Curvature(CurvatureArgs),
    /// (reserved) Curvature templates.
    Template(Reserved),
    /// (reserved) Thrust-feasibility screening.
    Screen(Reserved),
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
struct FitOptions {
    /// Only this object (id or name); required when the file holds several.
    #[arg(long, value_name = "ID")]
    object: Option<String>,
    /// Known dynamics for the reference-orbit mode (two-body, j2, zonal:N, field:N, sun, moon;
    /// comma-separated): fit an orbit of this model, smooth only the residual.
    #[arg(long, value_name = "MODEL")]
    model: Option<String>,
    /// Position noise, km (1 sigma per coordinate); default: estimated from the data.
    #[arg(long, value_name = "X")]
    sigma_km: Option<f64>,
    /// Smoothing weight criterion: ubre (default, with the noise level) or gcv.
    #[arg(long, value_name = "CRITERION", default_value = "ubre")]
    smoothing: String,
    /// A gap longer than this many median steps splits the arc.
    #[arg(long, default_value_t = 10.0, value_name = "FACTOR")]
    gap_factor: f64,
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
    /// Directory for control.svg and curvature.svg.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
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

#[derive(Args)]
struct Reserved {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    rest: Vec<String>,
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
    #[arg(long, default_value_t = 10.0, value_name = "FACTOR")]
    gap_factor: f64,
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
    #[command(flatten)]
    read: ReadArgs,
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

fn summarise(e: &Ephemeris, gap_factor: f64) -> ObjectSummary {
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
        start_epoch: format!("{} {scale}", time::format_calendar(e.epoch(0), 3)),
        stop_epoch: format!("{} {scale}", time::format_calendar(e.epoch(e.len() - 1), 3)),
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
    let mut summaries = Vec::new();
    for path in &args.files {
        let bytes = std::fs::read(path).map_err(|source| IngestError::Io {
            path: path.clone(),
            source,
        })?;
        let loaded = ephemeris::read_bytes(path, &bytes, &options)?;
        summaries.push(FileSummary {
            file: path.display().to_string(),
            sha256: report::sha256_hex(&bytes),
            format: loaded.format,
            objects: loaded
                .ephemerides
                .iter()
                .map(|e| summarise(e, args.gap_factor))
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
    report::guard_inputs(&args.output, std::slice::from_ref(&args.input))?;
    let loaded = ephemeris::read(&args.input, &options)?;
    warn_all(&loaded.warnings);
    let mut chosen = ephemeris::select(loaded, args.object.as_deref(), &args.input)?;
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
            let now = Epoch::now()
                .map(|e| {
                    time::format_calendar(
                        e.to_time_scale(hifitime::TimeScale::UTC)
                            .round(hifitime::Unit::Second * 1),
                        0,
                    )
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
    report::guard_inputs(&args.out, &inputs)?;
    if let Some(t) = &args.truth {
        report::guard_inputs(t, &inputs)?;
        if t == &args.out {
            return Err(usage(
                "--truth",
                &t.display().to_string(),
                "a path different from --out",
            ));
        }
    }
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

/// Reads the input, picks one object, splits it into arcs and fits each arc.
fn fit_arcs(file: &Path, o: &FitOptions) -> Result<Vec<kappa::fit::SmoothTrajectory>, Error> {
    let known = match &o.model {
        Some(spec) => Some(kappa::dynamics::Dynamics::new(
            kappa::dynamics::parse_gravity_models(spec)
                .map_err(|e| usage("--model", &e.text, &e.to_string()))?,
        )),
        None => None,
    };
    let options = o.read.options()?;
    let loaded = ephemeris::read(file, &options)?;
    warn_all(&loaded.warnings);
    let mut chosen = ephemeris::select(loaded, o.object.as_deref(), file)?;
    // The reference orbit is integrated in the GCRF: Earth-fixed input is rotated first.
    if known.is_some()
        && chosen
            .iter()
            .any(|e| e.frame.kind == ephemeris::FrameKind::EarthFixed)
    {
        let eop = o.read.eop()?;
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
    let names: Vec<String> = chosen.iter().map(|e| e.object.clone()).collect();
    if names.iter().any(|n| n != &names[0]) {
        let mut uniq = names.clone();
        uniq.dedup();
        return Err(Error::Ingest(IngestError::ObjectRequired {
            path: file.to_path_buf(),
            available: uniq.join(", "),
        }));
    }
    let smoothing = match o.smoothing.as_str() {
        "ubre" => kappa::fit::Smoothing::Ubre,
        "gcv" => kappa::fit::Smoothing::Gcv,
        other => return Err(usage("--smoothing", other, "ubre or gcv")),
    };
    if let Some(s) = o.sigma_km
        && !(s.is_finite() && s > 0.0)
    {
        return Err(usage(
            "--sigma-km",
            &s.to_string(),
            "a positive noise level in km",
        ));
    }
    let settings = kappa::fit::FitSettings {
        sigma_km: o.sigma_km,
        smoothing,
        ..Default::default()
    };
    let mut fits = Vec::new();
    for e in chosen.drain(..) {
        let (arcs, gaps) = e.split_arcs(o.gap_factor);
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
    }
    if fits.is_empty() {
        return Err(Error::Fit(kappa::fit::FitError::TooFewSamples {
            object: names[0].clone(),
            found: 0,
            needed: kappa::fit::MIN_SAMPLES,
        }));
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
    Ok(fits)
}

fn fit(args: &FitArgs) -> Result<(), Error> {
    report::guard_inputs(&args.out, std::slice::from_ref(&args.file))?;
    let fits = fit_arcs(&args.file, &args.fit)?;
    let out = &args.out;
    report::write_atomic(out, |f| report::tables::write_fit(f, &fits, out))?;
    println!("wrote {}", out.display());
    Ok(())
}

fn curvature(args: &CurvatureArgs) -> Result<(), Error> {
    let inputs = [args.file.clone()];
    report::guard_inputs(&args.out, &inputs)?;
    if let Some(p) = &args.plot {
        report::guard_inputs(p, &inputs)?;
    }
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
        let svg = report::plot::curvature_svg(&hist, p)?;
        files.push((
            p.clone(),
            Box::new(move |f| {
                use std::io::Write;
                f.write_all(svg.as_bytes())
                    .map_err(|source| kappa::error::OutputError::Io {
                        path: p.clone(),
                        source,
                    })
            }),
        ));
    }
    report::write_atomic_all(files)?;
    let flagged = hist
        .iter()
        .flat_map(|h| &h.samples)
        .filter(|s| s.flag_speed || s.flag_straight)
        .count();
    println!(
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
    report::guard_inputs(&args.out, &inputs)?;
    report::guard_inputs(&args.control, &inputs)?;
    let text = std::fs::read_to_string(&args.scenario).map_err(|source| IngestError::Io {
        path: args.scenario.clone(),
        source,
    })?;
    let run = kappa::simulate::run_controlled(&args.scenario, &text)?;
    let e = &run.ephemeris;
    let mut files: Vec<(PathBuf, report::Filler<'_>)> = Vec::new();
    let (out, ctl) = (args.out.clone(), args.control.clone());
    let eph = std::slice::from_ref(e);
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
        std::fs::create_dir_all(dir).map_err(|source| kappa::error::OutputError::Io {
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
        let samples: Vec<kappa::curvature::CurvatureSample> = (0..e.len())
            .map(|k| {
                let kin = kappa::curvature::Kinematics {
                    r: e.positions[k],
                    v: vel[k],
                    a: run.acceleration[k],
                    j: nalgebra::Vector3::zeros(),
                };
                kappa::curvature::sample(t[k], &kin, None, None)
            })
            .collect();
        let hist = vec![kappa::curvature::CurvatureHistory {
            object: e.object.clone(),
            frame: e.frame.name.clone(),
            samples,
            planar: false,
            mean_h: None,
        }];
        let kpath = dir.join("curvature.svg");
        let ksvg = report::plot::curvature_svg(&hist, &kpath)?;
        for (p, text) in [(cpath, svg), (kpath, ksvg)] {
            files.push((
                p.clone(),
                Box::new(move |f| {
                    use std::io::Write;
                    f.write_all(text.as_bytes())
                        .map_err(|source| kappa::error::OutputError::Io {
                            path: p.clone(),
                            source,
                        })
                }),
            ));
        }
    }
    report::write_atomic_all(files)?;
    let worst = run.residual.iter().copied().fold(0.0, f64::max);
    println!(
        "wrote {} and {}: {} states, delta-V {:.6} km/s, largest constraint residual {:.3e}",
        args.out.display(),
        args.control.display(),
        e.len(),
        run.delta_v_km_s.last().copied().unwrap_or(0.0),
        worst
    );
    Ok(())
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

fn reserved(name: &'static str) -> Result<(), Error> {
    Err(Error::Reserved { command: name })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Inspect(a) => inspect(a),
        Command::Convert(a) => convert(a),
        Command::Analyze(_) => reserved("analyze"),
        Command::Fit(a) => fit(a),
        Command::Curvature(a) => curvature(a),
        Command::Template(_) => reserved("template"),
        Command::Screen(_) => reserved("screen"),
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
