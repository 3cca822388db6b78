//! `kappa screen`: arguments, candidate loading, the batch, the table and the reports.

use std::path::{Path, PathBuf};

use clap::Args;
use kappa::ephemeris::IngestError;
use kappa::error::Error;
use kappa::feasibility::{self, Candidate, Capability, Method, ScreenSettings, Verdict};
use kappa::report;
use rayon::prelude::*;

use super::{ReadArgs, analysis_model, guard_outputs, load_objects, say, usage};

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
    /// bodies; the required control is everything else).
    #[arg(long, default_value = "zonal:6", value_name = "MODEL")]
    model: String,
    /// JSON report.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// CSV table, one row per candidate.
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Uncertainty-aware check: demand |u| + z sigma <= u_max at this one-sided confidence
    /// (e.g. 0.95), sigma the 1-sigma of the required control from the fit.
    #[arg(long, value_name = "P")]
    confidence: Option<f64>,
    /// auto (closed form where exact, else the cone program), cone, or closed-form.
    #[arg(long, default_value = "auto", value_name = "METHOD")]
    method: String,
    /// Samples per clarabel program.
    #[arg(long, default_value_t = 64, value_name = "N")]
    block: usize,
    /// Override the capability's max_thrust_n (N).
    #[arg(long, value_name = "N")]
    max_thrust_n: Option<f64>,
    /// Override the capability's mass_kg.
    #[arg(long, value_name = "KG")]
    mass_kg: Option<f64>,
    /// Override the capability's isp_s.
    #[arg(long, value_name = "S")]
    isp_s: Option<f64>,
    /// Override the capability's dv_budget_km_s.
    #[arg(long, value_name = "KM_S")]
    dv_budget_km_s: Option<f64>,
    /// Ephemeris candidates: the required control is `best` (the full `kappa analyze`
    /// estimate: fitted burns, attributed forces, smoothed remainder) or `raw` (the
    /// per-sample reference-orbit smoothing, faster and noisier).
    #[arg(long, default_value = "best", value_name = "ESTIMATE")]
    estimate: String,
    /// An ephemeris object to screen (default: every object of each file).
    #[arg(long, value_name = "ID")]
    object: Option<String>,
    /// A gap is a step longer than this many median steps (ephemeris candidates).
    #[arg(long, default_value = "10", value_name = "FACTOR", value_parser = super::gap_factor_arg)]
    gap_factor: kappa::ephemeris::GapFactor,
    #[command(flatten)]
    read: ReadArgs,
}

/// One candidate's outcome.
struct Row {
    name: String,
    path: PathBuf,
    sha256: String,
    kind: Option<feasibility::CandidateKind>,
    outcome: Result<Verdict, String>,
}

/// Expands directories (their regular, non-hidden files, sorted) and checks files exist.
fn expand(paths: &[PathBuf]) -> Result<Vec<PathBuf>, Error> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|source| IngestError::Io {
                    path: p.clone(),
                    source,
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    f.is_file()
                        && !f
                            .file_name()
                            .and_then(|n| n.to_str())
                            .is_some_and(|n| n.starts_with('.'))
                })
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(usage(
                    "CANDIDATES",
                    &p.display().to_string(),
                    "a directory holding candidate files",
                ));
            }
            out.extend(files);
        } else if p.is_file() {
            out.push(p.clone());
        } else {
            return Err(IngestError::Io {
                path: p.clone(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
            }
            .into());
        }
    }
    Ok(out)
}

fn is_scenario(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"))
}

/// The candidates of one file.
fn load(
    file: &Path,
    args: &ScreenArgs,
    known: &kappa::dynamics::Dynamics,
    settings: &ScreenSettings,
) -> Result<(Vec<Candidate>, String), Error> {
    if is_scenario(file) {
        let bytes = kappa::input::read_input(file)?;
        let sha = report::sha256_hex(&bytes);
        let text = String::from_utf8_lossy(&bytes);
        let run = kappa::simulate::run_controlled(file, &text)?;
        let name = file
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("scenario");
        let c = Candidate::from_controlled(name, &run, &settings.tolerance)?;
        return Ok((vec![c], sha));
    }
    let (objects, sha) = load_objects(file, args.object.as_deref(), &args.read, true)?;
    let mut names: Vec<String> = objects.iter().map(|e| e.object.clone()).collect();
    names.dedup();
    let mut out = Vec::new();
    let analyze = kappa::inverse::AnalyzeSettings::default();
    for name in names {
        let mut arcs = Vec::new();
        for e in objects.iter().filter(|e| e.object == name) {
            let (parts, _gaps) = e.split_arcs(args.gap_factor);
            arcs.extend(
                parts
                    .into_iter()
                    .filter(|a| a.len() >= kappa::fit::MIN_SAMPLES),
            );
        }
        if arcs.is_empty() {
            return Err(Error::Fit(kappa::fit::FitError::TooFewSamples {
                object: name,
                found: 0,
                needed: kappa::fit::MIN_SAMPLES,
            }));
        }
        let stem = file.file_stem().and_then(|s| s.to_str()).unwrap_or("");
        let label = if objects.len() > 1 || args.object.is_some() {
            format!("{stem}:{name}")
        } else {
            stem.to_string()
        };
        if args.estimate == "raw" {
            let evidence: Vec<kappa::inverse::Evidence> = arcs
                .iter()
                .map(|a| kappa::inverse::raw_estimate(a, known, &analyze))
                .collect::<Result<_, _>>()?;
            let pairs: Vec<_> = arcs.iter().zip(&evidence).collect();
            out.push(Candidate::from_evidence(&label, &pairs));
        } else {
            let analyses: Vec<kappa::inverse::ArcAnalysis> = arcs
                .iter()
                .map(|a| kappa::inverse::analyze_arc(a, known, &analyze, &kappa::inverse::Quiet))
                .collect::<Result<_, _>>()?;
            let pairs: Vec<_> = arcs.iter().zip(&analyses).collect();
            out.push(Candidate::from_analysis(&label, &pairs));
        }
    }
    Ok((out, sha))
}

fn method_flag(text: &str) -> Result<Method, Error> {
    match text {
        "auto" => Ok(Method::Auto),
        "cone" => Ok(Method::Cone),
        "closed-form" => Ok(Method::ClosedForm),
        t => Err(usage("--method", t, "auto, cone or closed-form")),
    }
}

/// The capability file with the flags' overrides, and the sha256 of its bytes.
fn capability(args: &ScreenArgs) -> Result<(Capability, String), Error> {
    let text = kappa::input::read_input_text(&args.capability, "a propulsion capability (TOML)")?;
    let sha = report::sha256_hex(text.as_bytes());
    let mut cap = Capability::parse(&args.capability, &text)
        .map_err(|e| Error::Ingest(IngestError::Input(Box::new(e))))?;
    let positive = |flag: &str, v: f64, zero_ok: bool| {
        if v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0)) {
            Ok(v)
        } else {
            Err(usage(
                flag,
                &v.to_string(),
                if zero_ok {
                    "a value >= 0"
                } else {
                    "a value > 0"
                },
            ))
        }
    };
    if let Some(v) = args.max_thrust_n {
        cap.max_thrust_n = positive("--max-thrust-n", v, true)?;
    }
    if let Some(v) = args.mass_kg {
        cap.mass_kg = positive("--mass-kg", v, false)?;
    }
    if let Some(v) = args.isp_s {
        cap.isp_s = positive("--isp-s", v, false)?;
    }
    if let Some(v) = args.dv_budget_km_s {
        cap.dv_budget_km_s = Some(positive("--dv-budget-km-s", v, true)?);
    }
    if !(cap.max_thrust_n > 0.0 || cap.sail.is_some() || cap.tether.is_some()) {
        return Err(usage(
            "--max-thrust-n",
            "0",
            "a thrust > 0, or a [sail] or [tether] in the capability",
        ));
    }
    Ok((cap, sha))
}

/// Runs `kappa screen`; the exit code is 0 when every candidate is feasible, 1 when some
/// are not, 2 on any error.
pub fn run(args: &ScreenArgs) -> Result<u8, Error> {
    let (cap, cap_sha) = capability(args)?;
    let settings = ScreenSettings {
        confidence: args.confidence,
        method: method_flag(&args.method)?,
        block: args.block,
        ..Default::default()
    };
    if settings.block == 0 {
        return Err(usage("--block", "0", "a block of at least 1 sample"));
    }
    if let Some(c) = args.confidence
        && !(c > 0.5 && c < 1.0)
    {
        return Err(usage(
            "--confidence",
            &c.to_string(),
            "a probability in (0.5, 1)",
        ));
    }
    let (known, forced) = analysis_model(&args.model)?;
    if !forced.is_empty() {
        return Err(usage(
            "--model",
            &args.model,
            "known forces only (gravity, sun, moon): srp and drag are estimated by analyze, and the screen's required control is everything the model leaves out",
        ));
    }
    if !matches!(args.estimate.as_str(), "best" | "raw") {
        return Err(usage("--estimate", &args.estimate, "best or raw"));
    }
    let outputs: Vec<&Path> = [&args.out, &args.csv]
        .into_iter()
        .flatten()
        .map(PathBuf::as_path)
        .collect();
    report::check_distinct(&outputs)?;
    let files = expand(&args.candidates)?;
    let mut inputs: Vec<PathBuf> = files.clone();
    inputs.push(args.capability.clone());
    guard_outputs(&outputs, &inputs)?;
    let bar = indicatif::ProgressBar::new(files.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {wide_msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix("screen");
    let started = std::time::Instant::now();
    let per_file: Vec<Vec<Row>> = files
        .par_iter()
        .map(|f| {
            bar.set_message(f.display().to_string());
            let rows = match load(f, args, &known, &settings) {
                Ok((cands, sha)) => cands
                    .iter()
                    .map(|c| Row {
                        name: c.name.clone(),
                        path: f.clone(),
                        sha256: sha.clone(),
                        kind: Some(c.kind),
                        outcome: feasibility::screen(c, &cap, &settings).map_err(|e| e.to_string()),
                    })
                    .collect(),
                Err(e) => vec![Row {
                    name: f
                        .file_stem()
                        .and_then(|s| s.to_str())
                        .unwrap_or("")
                        .to_string(),
                    path: f.clone(),
                    sha256: String::new(),
                    kind: None,
                    outcome: Err(e.to_string()),
                }],
            };
            bar.inc(1);
            rows
        })
        .collect();
    bar.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    let mut rows: Vec<Row> = per_file.into_iter().flatten().collect();
    // Feasible first, then infeasible, then errors; each by margin, largest first.
    let key = |r: &Row| match &r.outcome {
        Ok(v) if v.feasible => (0, -v.margin.unwrap_or(f64::NEG_INFINITY)),
        Ok(v) => (1, -v.margin.unwrap_or(f64::NEG_INFINITY)),
        Err(_) => (2, 0.0),
    };
    rows.sort_by(|a, b| {
        let (ka, kb) = (key(a), key(b));
        ka.0.cmp(&kb.0)
            .then(ka.1.total_cmp(&kb.1))
            .then(a.name.cmp(&b.name))
    });
    for r in &rows {
        if let Err(e) = &r.outcome {
            eprintln!("error: {}: {e}", r.path.display());
        }
    }
    let mut files_out: Vec<(PathBuf, report::Filler<'_>)> = Vec::new();
    if let Some(path) = &args.out {
        let json = report_json(args, &cap, &cap_sha, &settings, &rows, elapsed);
        let text = serde_json::to_string_pretty(&json).expect("plain data") + "\n";
        files_out.push(report::text_file(path, text));
    }
    if let Some(path) = &args.csv {
        files_out.push(report::text_file(path, table_csv(&rows)));
    }
    report::write_atomic_all(files_out)?;
    print_table(&rows, &cap);
    let errors = rows.iter().filter(|r| r.outcome.is_err()).count();
    let infeasible = rows
        .iter()
        .filter(|r| matches!(&r.outcome, Ok(v) if !v.feasible))
        .count();
    Ok(if errors > 0 {
        2
    } else if infeasible > 0 {
        1
    } else {
        0
    })
}

fn verdict_word(r: &Row) -> &'static str {
    match &r.outcome {
        Ok(v) if v.feasible => "feasible",
        Ok(_) => "infeasible",
        Err(_) => "error",
    }
}

fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{v:.6e}"))
}

/// The CSV table: one row per candidate.
fn table_csv(rows: &[Row]) -> String {
    // RFC 4180 through the csv crate: names, paths and error messages may hold commas,
    // quotes and line ends.
    let mut w = csv::Writer::from_writer(Vec::new());
    let header = [
        "candidate",
        "path",
        "kind",
        "verdict",
        "margin",
        "worst_ratio",
        "worst_t_s",
        "worst_epoch",
        "delta_v_km_s",
        "dv_budget_km_s",
        "dv_margin_km_s",
        "infeasible_intervals",
        "infeasible_s",
        "samples",
        "method",
        "error",
    ];
    let record = |w: &mut csv::Writer<Vec<u8>>, fields: &[String]| {
        w.write_record(fields).expect("writing to memory");
    };
    record(&mut w, &header.map(String::from));
    for r in rows {
        let kind = match r.kind {
            Some(feasibility::CandidateKind::Ephemeris) => "ephemeris",
            Some(feasibility::CandidateKind::Scenario) => "scenario",
            None => "",
        };
        let fields: Vec<String> = match &r.outcome {
            Ok(v) => {
                let infeasible_s: f64 = v
                    .infeasible_intervals
                    .iter()
                    .map(|i| i.stop_s - i.start_s)
                    .sum();
                vec![
                    opt(v.margin),
                    opt(v.worst_ratio),
                    format!("{:.3}", v.worst_t_s),
                    v.worst_epoch.clone(),
                    format!("{:.9e}", v.delta_v_km_s),
                    opt(v.dv_budget_km_s),
                    opt(v.dv_margin_km_s),
                    v.infeasible_intervals.len().to_string(),
                    format!("{infeasible_s:.3}"),
                    v.samples.to_string(),
                    method_name(v.method).into(),
                    String::new(),
                ]
            }
            Err(e) => {
                let mut f = vec![String::new(); 11];
                f.push(e.clone());
                f
            }
        };
        let mut line = vec![
            r.name.clone(),
            r.path.display().to_string(),
            kind.to_string(),
            verdict_word(r).to_string(),
        ];
        line.extend(fields);
        record(&mut w, &line);
    }
    let bytes = w.into_inner().expect("writing to memory");
    String::from_utf8(bytes).expect("UTF-8 fields give UTF-8 CSV")
}

fn method_name(m: Method) -> &'static str {
    match m {
        Method::Auto => "auto",
        Method::Cone => "cone",
        Method::ClosedForm => "closed-form",
    }
}

fn report_json(
    args: &ScreenArgs,
    cap: &Capability,
    cap_sha: &str,
    settings: &ScreenSettings,
    rows: &[Row],
    elapsed_s: f64,
) -> serde_json::Value {
    use serde_json::json;
    let mut inputs: Vec<serde_json::Value> = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for r in rows {
        if seen.insert(r.path.clone()) {
            inputs.push(json!({"path": r.path.display().to_string(), "sha256": r.sha256, "role": "candidate"}));
        }
    }
    inputs.push(json!({"path": args.capability.display().to_string(), "sha256": cap_sha, "role": "capability"}));
    let candidates: Vec<serde_json::Value> = rows
        .iter()
        .map(|r| {
            let mut v = match &r.outcome {
                Ok(v) => serde_json::to_value(v).expect("plain data"),
                Err(e) => json!({"error": e}),
            };
            v["name"] = json!(r.name);
            v["path"] = json!(r.path.display().to_string());
            v["sha256"] = json!(r.sha256);
            v["kind"] = json!(r.kind);
            v["verdict"] = json!(verdict_word(r));
            v
        })
        .collect();
    let count = |w: &str| rows.iter().filter(|r| verdict_word(r) == w).count();
    json!({
        "tool": "kappa",
        "version": env!("CARGO_PKG_VERSION"),
        "command": "screen",
        "inputs": inputs,
        "capability": cap,
        "settings": {
            "model": args.model,
            "confidence": settings.confidence,
            "method": settings.method,
            "block": settings.block,
            "gap_factor": args.gap_factor,
            "limit_safety": feasibility::program::LIMIT_SAFETY,
            "check_tolerance": feasibility::program::CHECK_TOLERANCE,
            "mass_model": if cap.engine_only() {
                "limits at m0 exp(-dV_min(t) / (g0 Isp)), dV_min the minimum-norm control's delta-V (an upper bound on the mass)"
            } else {
                "limits at the initial mass (a sail or tether may fly without propellant)"
            },
            "sail_model": "inner convex approximation: cone about the anti-Sun line, |u| <= (1 + rho) P A cos^2(cone) / m, zero in umbra",
            "tether_model": "perpendicular to the IGRF-13 tilted dipole field, |u| <= I L |B| / m",
        },
        "elapsed_s": elapsed_s,
        "summary": {
            "candidates": rows.len(),
            "feasible": count("feasible"),
            "infeasible": count("infeasible"),
            "errors": count("error"),
        },
        "candidates": candidates,
    })
}

fn print_table(rows: &[Row], cap: &Capability) {
    say!(
        "capability: {} N, {} kg, Isp {} s{}{}{}{}",
        cap.max_thrust_n,
        cap.mass_kg,
        cap.isp_s,
        cap.dv_budget_km_s
            .map_or(String::new(), |b| format!(", budget {b} km/s")),
        if cap.sail.is_some() { ", sail" } else { "" },
        if cap.tether.is_some() { ", tether" } else { "" },
        if cap.per_axis.is_some() {
            ", per-axis limits"
        } else {
            ""
        },
    );
    let w = rows
        .iter()
        .map(|r| r.name.chars().count())
        .fold(9, usize::max);
    say!(
        "{:<w$} {:<10} {:>9} {:>11} {:>12} {:>12} {:>9}",
        "candidate",
        "verdict",
        "margin",
        "worst ratio",
        "at t (s)",
        "dV (km/s)",
        "intervals"
    );
    for r in rows {
        match &r.outcome {
            Ok(v) => say!(
                "{:<w$} {:<10} {:>9} {:>11} {:>12.1} {:>12.6} {:>9}",
                r.name,
                verdict_word(r),
                v.margin.map_or("-".into(), |m| format!("{m:.4}")),
                v.worst_ratio
                    .map_or("direction".into(), |w| format!("{w:.4}")),
                v.worst_t_s,
                v.delta_v_km_s,
                v.infeasible_intervals.len()
            ),
            Err(_) => say!("{:<w$} {:<10} (see the error above)", r.name, "error"),
        }
    }
    let feasible = rows
        .iter()
        .filter(|r| verdict_word(r) == "feasible")
        .count();
    say!("{feasible} of {} candidates feasible", rows.len());
}
