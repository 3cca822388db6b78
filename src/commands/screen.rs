//! `kappa screen`: thrust-feasibility screening of candidate trajectories (ephemerides and
//! control scenarios, or folders of them) against one propulsion capability: one verdict
//! per candidate, a JSON report and a CSV table, best margin first.

use std::fmt;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::{Messages, guard_outputs};
use crate::dynamics::{self, Dynamics, GravityField, ModelChoice};
use crate::ephemeris::{GapFactor, IngestError};
use crate::error::Error;
use crate::feasibility::{self, Candidate, Capability, Method, ScreenSettings, Verdict};
use crate::inverse::model::AnalysisModel;
use crate::load::{self, LoadOptions};
use crate::output::{self, OutputError};
use crate::report::provenance::{InputRecord, Provenance};

/// How the required control of an ephemeris candidate is estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Estimate {
    /// The full `analyze` estimate: fitted burns, attributed forces, smoothed remainder.
    Best,
    /// The per-sample reference-orbit smoothing: faster and noisier.
    Raw,
}

/// Overrides of a capability file's numbers.
#[derive(Debug, Clone, Copy, Default)]
pub struct CapabilityOverrides {
    pub max_thrust_n: Option<f64>,
    pub mass_kg: Option<f64>,
    pub isp_s: Option<f64>,
    pub dv_budget_km_s: Option<f64>,
}

/// Settings of `screen`.
#[derive(Debug, Clone)]
pub struct Settings {
    /// Candidate files or folders of them.
    pub candidates: Vec<PathBuf>,
    pub capability: PathBuf,
    pub overrides: CapabilityOverrides,
    /// Known forces for ephemeris candidates (gravity and third bodies only), or `auto`
    /// ([`dynamics::auto`], resolved per object of each file). Default `zonal:6`.
    pub model: String,
    /// A gravity-field file for `j2`, `zonal:N`, `field:N` (N up to its degree). Default
    /// none: the built-in fields.
    pub gravity: Option<PathBuf>,
    pub screen: ScreenSettings,
    pub estimate: Estimate,
    /// How to read ephemeris candidates, and which object.
    pub load: LoadOptions,
    pub gap_factor: GapFactor,
    /// The JSON report, the CSV table and the page (report.html: verdicts, worst intervals,
    /// each candidate's demand against the capability over time).
    pub out: Option<PathBuf>,
    pub csv: Option<PathBuf>,
    pub html: Option<PathBuf>,
    /// The page's acceleration unit (auto: by the largest demand or capability).
    pub units: crate::report::AccelUnit,
    /// The command line, for the report's provenance.
    pub command_line: Vec<String>,
    /// Candidate files screened at once (at least 1). Default: the machine's cores.
    pub jobs: Option<usize>,
}

/// One candidate's outcome.
#[derive(Debug, Clone)]
pub struct Row {
    pub name: String,
    pub path: PathBuf,
    pub sha256: String,
    pub kind: Option<feasibility::CandidateKind>,
    pub outcome: Result<Verdict, String>,
    /// How Clarabel ended when the candidate failed in the cone program.
    pub solver_status: Option<feasibility::ClarabelStatus>,
    /// The model of an ephemeris candidate under `--model auto`.
    pub model_choice: Option<ModelChoice>,
}

/// What `screen` did.
#[derive(Debug, Clone)]
pub struct ScreenRun {
    pub capability: Capability,
    /// Feasible first, then infeasible, then errors; each by margin, largest first.
    pub rows: Vec<Row>,
    /// What `--out` holds (made whether or not it is written).
    pub report: serde_json::Value,
    pub elapsed_s: f64,
    pub to_stdout: bool,
    pub messages: Messages,
}

impl ScreenRun {
    /// The exit code `kappa screen` gives: 0 when every candidate is feasible, 1 when some
    /// are not, 2 when one could not be screened.
    pub fn exit_code(&self) -> u8 {
        if self.rows.iter().any(|r| r.outcome.is_err()) {
            2
        } else if self
            .rows
            .iter()
            .any(|r| matches!(&r.outcome, Ok(v) if !v.feasible))
        {
            1
        } else {
            0
        }
    }
}

/// Something to tell the caller how far the batch is.
pub trait Progress: Sync {
    /// The number of candidate files, once the folders are expanded.
    fn total(&self, _files: usize) {}
    /// A candidate file is being screened.
    fn started(&self, _file: &Path) {}
    /// A candidate file is done.
    fn finished(&self, _file: &Path) {}
}

/// No progress reports.
pub struct Silent;
impl Progress for Silent {}

/// The capability file with the overrides, and the sha256 of its text.
fn capability(s: &Settings) -> Result<(Capability, String), Error> {
    let text = crate::input::read_input_text(&s.capability, "a propulsion capability (TOML)")?;
    let sha = output::sha256_hex(text.as_bytes());
    let mut cap = Capability::parse(&s.capability, &text).map_err(IngestError::from)?;
    let o = &s.overrides;
    let bad = |quantity: &'static str, value: f64, expected: &'static str| {
        Error::from(feasibility::FeasibilityError::Override {
            quantity,
            value,
            expected,
        })
    };
    let check = |q: &'static str, v: f64, zero_ok: bool| {
        if v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0)) {
            Ok(v)
        } else {
            Err(bad(
                q,
                v,
                if zero_ok {
                    "a finite value >= 0"
                } else {
                    "a finite value > 0"
                },
            ))
        }
    };
    if let Some(v) = o.max_thrust_n {
        cap.max_thrust_n = check("max_thrust_n", v, true)?;
    }
    if let Some(v) = o.mass_kg {
        cap.mass_kg = check("mass_kg", v, false)?;
    }
    if let Some(v) = o.isp_s {
        cap.isp_s = check("isp_s", v, false)?;
    }
    if let Some(v) = o.dv_budget_km_s {
        cap.dv_budget_km_s = Some(check("dv_budget_km_s", v, true)?);
    }
    if !(cap.max_thrust_n > 0.0 || cap.sail.is_some() || cap.tether.is_some()) {
        return Err(bad(
            "max_thrust_n",
            cap.max_thrust_n,
            "a thrust > 0, or a [sail] or [tether] in the capability",
        ));
    }
    Ok((cap, sha))
}

/// Expands directories (their regular, non-hidden files, sorted) and checks files exist.
pub fn expand(paths: &[PathBuf]) -> Result<Vec<PathBuf>, Error> {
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
                return Err(feasibility::FeasibilityError::EmptyFolder { path: p.clone() }.into());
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

/// A candidate and the model it was estimated with, under `auto`.
type ChosenCandidate = (Candidate, Option<ModelChoice>);

/// The candidates of one file, each with its model choice under `auto`: the model is
/// `known` when given, else resolved per object with `field`.
fn load_candidates(
    file: &Path,
    s: &Settings,
    known: Option<&Dynamics>,
    field: Option<&GravityField>,
) -> Result<(Vec<ChosenCandidate>, String), Error> {
    if is_scenario(file) {
        let text = crate::input::read_input_text(file, "a control scenario (TOML)")?;
        let sha = output::sha256_hex(text.as_bytes());
        let run = crate::control::run_controlled(file, &text)?;
        let name = file
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("scenario");
        let c = Candidate::from_controlled(name, &run, &s.screen.tolerance)?;
        return Ok((vec![(c, None)], sha));
    }
    let options = LoadOptions {
        to_inertial: true,
        ..s.load.clone()
    };
    let loaded = load::objects(file, &options)?;
    let objects = loaded.ephemerides;
    let mut names: Vec<String> = objects.iter().map(|e| e.object.clone()).collect();
    names.dedup();
    let mut out = Vec::new();
    let analyze = crate::inverse::AnalyzeSettings::default();
    for name in names {
        let mut arcs = Vec::new();
        for e in objects.iter().filter(|e| e.object == name) {
            let (parts, _gaps) = e.split_arcs(s.gap_factor);
            arcs.extend(
                parts
                    .into_iter()
                    .filter(|a| a.len() >= crate::fit::MIN_SAMPLES),
            );
        }
        if arcs.is_empty() {
            return Err(Error::Fit(crate::fit::FitError::TooFewSamples {
                object: name,
                found: 0,
                needed: crate::fit::MIN_SAMPLES,
            }));
        }
        let (choice, resolved) = match known {
            Some(_) => (None, None),
            None => {
                let (c, m) = super::analyze::choose_model(&s.model, &arcs[0], field)?;
                (Some(c), Some(m.known))
            }
        };
        let known = resolved
            .as_ref()
            .or(known)
            .expect("a model given or resolved");
        let stem = file.file_stem().and_then(|s| s.to_str()).unwrap_or("");
        let label = if objects.len() > 1 || s.load.object.is_some() {
            format!("{stem}:{name}")
        } else {
            stem.to_string()
        };
        match s.estimate {
            Estimate::Raw => {
                let evidence: Vec<crate::inverse::Evidence> = arcs
                    .iter()
                    .map(|a| crate::inverse::raw_estimate(a, known, &analyze))
                    .collect::<Result<_, _>>()?;
                let pairs: Vec<_> = arcs.iter().zip(&evidence).collect();
                out.push((Candidate::from_evidence(&label, &pairs), choice));
            }
            Estimate::Best => {
                let analyses: Vec<crate::inverse::ArcAnalysis> = arcs
                    .iter()
                    .map(|a| {
                        crate::inverse::analyze_arc(a, known, &analyze, &crate::inverse::Quiet)
                    })
                    .collect::<Result<_, _>>()?;
                let pairs: Vec<_> = arcs.iter().zip(&analyses).collect();
                out.push((Candidate::from_analysis(&label, &pairs), choice));
            }
        }
    }
    Ok((out, loaded.sha256))
}

/// Screens every candidate (in parallel), sorts the rows and writes the report and the
/// table. A candidate that fails is a row with its error, not a failed run.
pub fn run(s: &Settings, progress: &dyn Progress) -> Result<ScreenRun, Error> {
    let (cap, cap_sha) = capability(s)?;
    s.screen.z()?;
    if s.screen.block == 0 {
        return Err(feasibility::FeasibilityError::Override {
            quantity: "block",
            value: 0.0,
            expected: "a block of at least 1 sample",
        }
        .into());
    }
    s.screen.clarabel.validate()?;
    if s.jobs == Some(0) {
        return Err(feasibility::FeasibilityError::Override {
            quantity: "jobs",
            value: 0.0,
            expected: "at least 1 candidate file at once",
        }
        .into());
    }
    let field = super::read_gravity(s.gravity.as_deref())?;
    let model = if dynamics::auto::is_auto(&s.model) {
        None
    } else {
        Some(AnalysisModel::parse_with(&s.model, field.as_ref())?)
    };
    if model.as_ref().is_some_and(|m| !m.forced.is_empty()) {
        return Err(feasibility::FeasibilityError::EstimatedForceInModel {
            spec: s.model.clone(),
        }
        .into());
    }
    let outputs: Vec<&Path> = [&s.out, &s.csv, &s.html]
        .into_iter()
        .flatten()
        .map(PathBuf::as_path)
        .collect();
    output::check_distinct(&outputs)?;
    let files = expand(&s.candidates)?;
    let mut inputs: Vec<PathBuf> = files.clone();
    inputs.push(s.capability.clone());
    inputs.extend(s.gravity.clone());
    let to_stdout = guard_outputs(&outputs, &inputs)?;
    progress.total(files.len());
    let started = std::time::Instant::now();
    let known = model.as_ref().map(|m| &m.known);
    let screen_all = || -> Vec<Vec<Row>> {
        files
            .par_iter()
            .map(|f| {
                progress.started(f);
                let rows = match load_candidates(f, s, known, field.as_ref()) {
                    Ok((cands, sha)) => cands
                        .into_iter()
                        .map(|(c, choice)| Row {
                            name: c.name.clone(),
                            path: f.clone(),
                            sha256: sha.clone(),
                            kind: Some(c.kind),
                            model_choice: choice,
                            ..screened(feasibility::screen(&c, &cap, &s.screen))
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
                        solver_status: None,
                        model_choice: None,
                    }],
                };
                progress.finished(f);
                rows
            })
            .collect()
    };
    // `jobs`: the candidates' threads (default: rayon's global pool, the machine's cores).
    let per_file = match s.jobs {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|_| feasibility::FeasibilityError::Override {
                quantity: "jobs",
                value: n as f64,
                expected: "a number of threads the system can start",
            })?
            .install(screen_all),
        None => screen_all(),
    };
    let elapsed_s = started.elapsed().as_secs_f64();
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
    let messages = Messages {
        warnings: rows
            .iter()
            .filter_map(|r| match &r.outcome {
                Err(e) => Some(format!("{}: {e}", r.path.display())),
                Ok(_) => None,
            })
            .collect(),
        notes: rows
            .iter()
            .filter_map(|r| {
                r.model_choice
                    .as_ref()
                    .map(|c| format!("{}: {}", r.name, c.describe()))
            })
            .collect(),
    };
    let report = report_json(s, field.as_ref(), &cap, &cap_sha, &rows, elapsed_s);
    let mut files_out: Vec<(PathBuf, output::Filler<'_>)> = Vec::new();
    if let Some(path) = &s.out {
        let text = serde_json::to_string_pretty(&report).expect("plain data") + "\n";
        files_out.push(output::text_file(path, text));
    }
    if let Some(path) = &s.csv {
        files_out.push(output::text_file(path, table_csv(&rows)));
    }
    if let Some(path) = &s.html {
        files_out.push(output::text_file(
            path,
            page(&report, &rows, s.units, path)?,
        ));
    }
    output::write_atomic_all(files_out)?;
    Ok(ScreenRun {
        capability: cap,
        rows,
        report,
        elapsed_s,
        to_stdout,
        messages,
    })
}

/// Most candidates the page plots (the tightest first).
pub const PAGE_PLOTS: usize = 40;

/// The page of a screening: `report` and per candidate, the tightest first (up to
/// [`PAGE_PLOTS`]), its demand against its capability.
fn page(
    report: &serde_json::Value,
    rows: &[Row],
    units: crate::report::AccelUnit,
    path: &Path,
) -> Result<String, Error> {
    let mut screened: Vec<(&Row, &Verdict)> = rows
        .iter()
        .filter_map(|r| r.outcome.as_ref().ok().map(|v| (r, v)))
        .collect();
    screened.sort_by(|a, b| {
        let m = |v: &Verdict| v.margin.unwrap_or(f64::NEG_INFINITY);
        m(a.1).total_cmp(&m(b.1))
    });
    let extent = screened
        .iter()
        .flat_map(|(_, v)| v.demand_km_s2.iter().chain(&v.available_km_s2))
        .filter(|x| x.is_finite())
        .fold(f64::NAN, |a, &b| a.max(b));
    let unit = units.settle(extent);
    let more = screened.len().saturating_sub(PAGE_PLOTS);
    let plots: Vec<(String, String)> = screened
        .par_iter()
        .take(PAGE_PLOTS)
        .map(|(r, v)| {
            let shaded: Vec<(f64, f64, String)> = v
                .infeasible_intervals
                .iter()
                .map(|i| (i.start_s, i.stop_s, String::new()))
                .collect();
            let title = format!(
                "{}: {} (worst ratio {})",
                r.name,
                verdict_word(r),
                v.worst_ratio
                    .map_or("infinite: direction".to_string(), |w| format!("{w:.4}"))
            );
            let svg = crate::report::plot::demand_svg(
                &title,
                crate::report::plot::TimeAxis { origin: v.origin },
                unit,
                &v.t_s,
                &v.demand_km_s2,
                &v.available_km_s2,
                &v.ratio,
                &shaded,
                path,
            )?;
            Ok((format!("{} ({})", r.name, r.path.display()), svg))
        })
        .collect::<Result<_, OutputError>>()?;
    Ok(crate::report::html::screen_html(report, &plots, more))
}

/// A row's outcome and solver status from a screening (name, path, hash and kind to fill).
fn screened(result: Result<Verdict, feasibility::FeasibilityError>) -> Row {
    let solver_status = match &result {
        Err(feasibility::FeasibilityError::Solver { status, .. }) => Some(*status),
        _ => None,
    };
    Row {
        name: String::new(),
        path: PathBuf::new(),
        sha256: String::new(),
        kind: None,
        outcome: result.map_err(|e| e.to_string()),
        solver_status,
        model_choice: None,
    }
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
pub fn table_csv(rows: &[Row]) -> String {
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

/// The JSON report.
pub fn report_json(
    s: &Settings,
    field: Option<&GravityField>,
    cap: &Capability,
    cap_sha: &str,
    rows: &[Row],
    elapsed_s: f64,
) -> serde_json::Value {
    let settings = &s.screen;
    use serde_json::json;
    // The one provenance record; its inputs are also the report's `inputs` (as before).
    let mut provenance = Provenance::new("screen", &s.command_line);
    let mut seen = std::collections::BTreeSet::new();
    for r in rows {
        if seen.insert(r.path.clone()) {
            provenance = provenance.input(InputRecord::new(&r.path, &r.sha256, "candidate"));
        }
    }
    provenance = provenance.input(InputRecord::new(&s.capability, cap_sha, "capability"));
    if let Some(r) = field.and_then(crate::report::gravity_input) {
        provenance = provenance.input(r);
    }
    let inputs = &provenance.inputs;
    let candidates: Vec<serde_json::Value> = rows
        .iter()
        .map(|r| {
            let mut v = match &r.outcome {
                Ok(v) => serde_json::to_value(v).expect("plain data"),
                Err(e) => json!({"error": e}),
            };
            if let Some(status) = r.solver_status {
                v["clarabel_status"] = json!(status.name());
            }
            v["name"] = json!(r.name);
            v["path"] = json!(r.path.display().to_string());
            v["sha256"] = json!(r.sha256);
            v["kind"] = json!(r.kind);
            v["verdict"] = json!(verdict_word(r));
            if let Some(c) = &r.model_choice {
                v["model_choice"] = json!(c);
            }
            v
        })
        .collect();
    let count = |w: &str| rows.iter().filter(|r| verdict_word(r) == w).count();
    json!({
        "tool": provenance.tool.name,
        "version": provenance.tool.version,
        "command": "screen",
        "provenance": provenance,
        "inputs": inputs,
        "capability": cap,
        "settings": {
            "model": s.model,
            "gravity": crate::report::gravity_json(field),
            "confidence": settings.confidence,
            "method": settings.method,
            "block": settings.block,
            "gap_factor": s.gap_factor,
            "limit_safety": feasibility::program::LIMIT_SAFETY,
            "check_tolerance": feasibility::program::CHECK_TOLERANCE,
            "clarabel": settings.clarabel,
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

/// The console table of `kappa screen`.
impl fmt::Display for ScreenRun {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (rows, cap) = (&self.rows, &self.capability);
        writeln!(
            f,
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
        )?;
        let w = rows
            .iter()
            .map(|r| r.name.chars().count())
            .fold(9, usize::max);
        writeln!(
            f,
            "{:<w$} {:<10} {:>9} {:>11} {:>12} {:>12} {:>9}",
            "candidate", "verdict", "margin", "worst ratio", "at t (s)", "dV (km/s)", "intervals"
        )?;
        for r in rows {
            match &r.outcome {
                Ok(v) => writeln!(
                    f,
                    "{:<w$} {:<10} {:>9} {:>11} {:>12.1} {:>12.6} {:>9}",
                    r.name,
                    verdict_word(r),
                    v.margin.map_or("-".into(), |m| format!("{m:.4}")),
                    v.worst_ratio
                        .map_or("direction".into(), |w| format!("{w:.4}")),
                    v.worst_t_s,
                    v.delta_v_km_s,
                    v.infeasible_intervals.len()
                )?,
                Err(_) => writeln!(f, "{:<w$} {:<10} (see the error above)", r.name, "error")?,
            }
        }
        let feasible = rows
            .iter()
            .filter(|r| verdict_word(r) == "feasible")
            .count();
        writeln!(f, "{feasible} of {} candidates feasible", rows.len())
    }
}
