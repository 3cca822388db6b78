//! `kappa analyze FILE... [--all-objects | --object ID...] --out DIR`: every selected object
//! of every file analysed on its own, in parallel, each into `DIR/<object>/` (the six
//! outputs of a single analysis and `object.json`, its summary rows and the hash of what
//! produced them), and one `DIR/summary.csv` and `DIR/summary.json` over all.
//!
//! An object that fails does not stop the others: its row says `error` and why. What is
//! refused before any work: a file that holds several objects when none was asked for, an
//! asked-for object that no file holds, two files read from standard input. A file that
//! cannot be read is a row of its own; when no file can be read the run is an error.
//!
//! With `resume`, an object whose folder holds all its outputs and an `object.json` whose
//! key matches (the same kappa version, input bytes, object and settings) is not analysed
//! again: its rows are taken from that file (with the file and folder as given now).
//! `object.json` is one of the folder's set, swapped in with the outputs or not at all.
//!
//! Folder names: the object's name, with characters other than ASCII letters, digits, `.`,
//! `-` and `_` replaced by `_`; `<file stem>.<object>` where two objects would share one;
//! then `-2`, `-3`, ... where names still meet ignoring case or are a summary's name.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::analyze::{self, AnalyzeRun, Settings};
use crate::error::Error;
use crate::fit;
use crate::inverse::{Observer, Quiet};
use crate::load::{self, Loaded};
use crate::output;
use crate::report::analysis::OUTPUTS;

/// The files of an object's folder in a batch: the analysis' and `object.json`.
pub const OBJECT_OUTPUTS: [&str; 9] = [
    OUTPUTS[0],
    OUTPUTS[1],
    OUTPUTS[2],
    OUTPUTS[3],
    OUTPUTS[4],
    OUTPUTS[5],
    OUTPUTS[6],
    OUTPUTS[7],
    OBJECT_STAMP,
];

/// The object's summary rows and the key of what produced them.
pub const OBJECT_STAMP: &str = "object.json";

/// The summaries of a batch, in `DIR`.
pub const SUMMARY_OUTPUTS: [&str; 3] = ["summary.csv", "summary.json", "index.html"];

/// Which objects of each file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Selection {
    /// Every object of every file.
    All,
    /// The objects with these ids or names (each must be in some file).
    Only(Vec<String>),
    /// The only object of each file (a file with several is refused).
    Single,
}

/// Settings of a batch analysis.
#[derive(Debug, Clone)]
pub struct BatchSettings {
    pub files: Vec<PathBuf>,
    pub selection: Selection,
    /// The batch folder: object folders and the summaries.
    pub out: PathBuf,
    /// Objects analysed at once (at least 1).
    pub jobs: usize,
    /// Skip objects whose folder is complete and whose key matches.
    pub resume: bool,
    /// The analysis of each object (`input`, `out` and `load.object` are set per object).
    pub analyze: Settings,
}

/// Whether an object's analysis succeeded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    Ok,
    Error,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Error => "error",
        }
    }
}

/// One row of the summary: an arc of an object, or an object (or file) that failed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryRow {
    /// The input as given.
    pub file: String,
    /// The object (empty when the file could not be read).
    pub object: String,
    /// The object's folder under the batch folder (empty on a read failure).
    pub folder: String,
    /// The arc's index within the object (none for a failure).
    pub arc: Option<usize>,
    pub samples: usize,
    /// First and last epoch, ISO 8601 with the time scale.
    pub start_epoch: String,
    pub stop_epoch: String,
    pub span_s: f64,
    /// The known model used, and why it was chosen.
    pub model: String,
    pub model_reason: String,
    /// Manoeuvres found in the arc.
    pub manoeuvres: usize,
    /// The largest delta-V among them, m/s, and its start epoch.
    pub largest_dv_m_s: Option<f64>,
    pub largest_dv_epoch: Option<String>,
    /// The candidate forces retained.
    pub retained: Vec<String>,
    /// rms(a / sigma) outside manoeuvres, RTN.
    pub rms_a_over_sigma_rtn: Option<[f64; 3]>,
    pub status: Status,
    /// The error, on a failure.
    pub message: String,
    /// What the analysis warned of (the model's adequacy, the frame's rotation).
    pub warnings: Vec<String>,
    /// Taken from a previous run (`--resume`).
    pub resumed: bool,
}

/// What an object's `object.json` holds.
#[derive(Debug, Serialize, Deserialize)]
struct Stamp {
    key: String,
    rows: Vec<SummaryRow>,
}

/// What a batch did.
pub struct BatchRun {
    pub out: PathBuf,
    pub rows: Vec<SummaryRow>,
    /// Per file, its reader's warnings and notes (once per file, not per object).
    pub messages: Vec<(String, super::Messages)>,
    /// Objects analysed, resumed and failed.
    pub analysed: usize,
    pub resumed: usize,
    pub failed: usize,
}

/// Errors that stop a batch before its work.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    #[error("{}: holds several objects ({available}); pass --object ID... or --all-objects", path.display())]
    SeveralObjects { path: PathBuf, available: String },
    #[error("no file holds object `{object}`; the files hold: {available}")]
    NoSuchObject { object: String, available: String },
    #[error("standard input (`-`) is named {0} times; it can be read once")]
    StdinTwice(usize),
    #[error("--jobs must be at least 1")]
    NoJobs,
    #[error("no input could be read; the first: {0}")]
    NothingRead(Box<Error>),
    #[error("{}: the batch folder is not a folder", .0.display())]
    NotAFolder(PathBuf),
    #[error("{}: a folder where the batch writes its summary", .0.display())]
    SummaryIsFolder(PathBuf),
    #[error("{} and {} are the same file; name it once", first.display(), again.display())]
    FileTwice { first: PathBuf, again: PathBuf },
    #[error("the thread pool could not start: {0}")]
    Pool(String),
    /// Reading the gravity file or the model list, preparing the batch folder.
    #[error(transparent)]
    Run(#[from] Error),
}

/// One object to analyse.
struct Job {
    file: usize,
    shown: String,
    object: String,
    folder: String,
    loaded: Loaded,
    key: String,
}

/// Runs the batch: reads every file, selects the objects, analyses them `jobs` at a time
/// (`progress.arc(done, total)` after each) and writes the summaries.
pub fn run(s: &BatchSettings, progress: &dyn Observer) -> Result<BatchRun, BatchError> {
    if s.jobs == 0 {
        return Err(BatchError::NoJobs);
    }
    let stdin = s.files.iter().filter(|f| crate::input::is_stdin(f)).count();
    if stdin > 1 {
        return Err(BatchError::StdinTwice(stdin));
    }
    // One file named twice would be two jobs on the same objects.
    let mut seen: Vec<(PathBuf, &PathBuf)> = Vec::new();
    for f in s.files.iter().filter(|f| !crate::input::is_stdin(f)) {
        if let Ok(c) = std::fs::canonicalize(f) {
            if let Some((_, first)) = seen.iter().find(|(x, _)| *x == c) {
                return Err(BatchError::FileTwice {
                    first: (*first).clone(),
                    again: f.clone(),
                });
            }
            seen.push((c, f));
        }
    }
    // The summaries never over an input.
    let mut inputs = s.files.clone();
    inputs.extend(s.analyze.gravity.clone());
    inputs.extend(s.analyze.load.eop.as_ref().map(|e| e.path.clone()));
    for n in SUMMARY_OUTPUTS {
        let p = s.out.join(n);
        output::guard_inputs(&p, &inputs).map_err(Error::from)?;
        if p.is_dir() {
            return Err(BatchError::SummaryIsFolder(p));
        }
    }
    let field = super::read_gravity(s.analyze.gravity.as_deref()).map_err(Error::from)?;
    analyze::check_model(&s.analyze.model, field.as_ref())?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(s.jobs)
        .build()
        .map_err(|e| BatchError::Pool(e.to_string()))?;
    pool.install(|| run_in_pool(s, field.as_ref(), progress))
}

fn run_in_pool(
    s: &BatchSettings,
    field: Option<&crate::dynamics::GravityField>,
    progress: &dyn Observer,
) -> Result<BatchRun, BatchError> {
    // Every file read (in the file's frames: rotations are per object, in the jobs).
    let options = load::LoadOptions {
        object: None,
        to_inertial: false,
        ..s.analyze.load.clone()
    };
    let reads: Vec<Result<Loaded, Error>> = s
        .files
        .par_iter()
        .map(|f| load::read(f, &options).map_err(Error::from))
        .collect();
    if reads.iter().all(|r| r.is_err()) {
        let first = reads.into_iter().find_map(|r| r.err()).expect("a file");
        return Err(BatchError::NothingRead(Box::new(first)));
    }
    // The selection, checked whole before any work.
    let names: Vec<Vec<String>> = reads
        .iter()
        .map(|r| r.as_ref().map(load::object_names).unwrap_or_default())
        .collect();
    match &s.selection {
        Selection::Single => {
            for (r, n) in reads.iter().zip(&names) {
                if let (Ok(l), true) = (r, n.len() > 1) {
                    return Err(BatchError::SeveralObjects {
                        path: l.path.clone(),
                        available: n.join(", "),
                    });
                }
            }
        }
        Selection::Only(ids) => {
            for id in ids {
                let held = reads
                    .iter()
                    .flatten()
                    .any(|l| l.ephemerides.iter().any(|e| e.is_named(id)));
                if !held {
                    let mut all: Vec<String> = names.iter().flatten().cloned().collect();
                    all.dedup();
                    return Err(BatchError::NoSuchObject {
                        object: id.clone(),
                        available: all.join(", "),
                    });
                }
            }
        }
        Selection::All => {}
    }
    if s.out.exists() && !s.out.is_dir() {
        return Err(BatchError::NotAFolder(s.out.clone()));
    }
    std::fs::create_dir_all(&s.out).map_err(|e| {
        Error::from(output::OutputError::Io {
            path: s.out.clone(),
            source: e,
        })
    })?;
    // Each row keyed by (file, object's place among the jobs, arc) for the summary's order.
    let mut rows: Vec<((usize, usize, usize), SummaryRow)> = Vec::new();
    let mut unreadable = 0;
    let mut messages = Vec::new();
    let mut jobs: Vec<Job> = Vec::new();
    for (k, r) in reads.into_iter().enumerate() {
        let shown = crate::input::shown(&s.files[k]).display().to_string();
        let mut loaded = match r {
            Ok(l) => l,
            Err(e) => {
                unreadable += 1;
                rows.push(((k, 0, 0), failure(&shown, "", "", &e.to_string())));
                continue;
            }
        };
        // The file's messages are told once, not with its first object.
        messages.push((
            shown.clone(),
            super::Messages {
                warnings: std::mem::take(&mut loaded.warnings),
                notes: std::mem::take(&mut loaded.notes),
            },
        ));
        for object in load::by_object(loaded) {
            let e0 = &object.ephemerides[0];
            let wanted = match &s.selection {
                Selection::All | Selection::Single => true,
                Selection::Only(ids) => ids.iter().any(|id| e0.is_named(id)),
            };
            if !wanted {
                continue;
            }
            let name = e0.object.clone();
            let key = stamp_key(s, field, &object.sha256, &name);
            jobs.push(Job {
                file: k,
                shown: shown.clone(),
                folder: String::new(),
                object: name,
                loaded: object,
                key,
            });
        }
    }
    assign_folders(&mut jobs, &s.files);
    let total = jobs.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    progress.arc(0, total.max(1));
    let outcomes: Vec<((usize, usize), Vec<SummaryRow>, bool)> = jobs
        .into_par_iter()
        .enumerate()
        .map(|(order, job)| {
            let file = job.file;
            let (job_rows, resumed) = run_job(s, field, job);
            let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress.arc(n, total.max(1));
            ((file, order), job_rows, resumed)
        })
        .collect();
    let (mut analysed, mut resumed, mut failed) = (0, 0, unreadable);
    for ((file, order), job_rows, was_resumed) in outcomes {
        if job_rows.iter().any(|r| r.status == Status::Error) {
            failed += 1;
        } else if was_resumed {
            resumed += 1;
        } else {
            analysed += 1;
        }
        for (i, r) in job_rows.into_iter().enumerate() {
            rows.push(((file, order, i), r));
        }
    }
    rows.sort_by_key(|(key, _)| *key);
    let rows: Vec<SummaryRow> = rows.into_iter().map(|(_, r)| r).collect();
    write_summaries(&s.out, &rows, &messages).map_err(Error::from)?;
    Ok(BatchRun {
        out: s.out.clone(),
        rows,
        messages,
        analysed,
        resumed,
        failed,
    })
}

/// What a caught panic's payload says, as a failure's message: "internal error (please
/// report it): ...".
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    let what = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown".into());
    format!("internal error (please report it): {what}")
}

/// A failure's row.
fn failure(file: &str, object: &str, folder: &str, message: &str) -> SummaryRow {
    SummaryRow {
        file: file.to_string(),
        object: object.to_string(),
        folder: folder.to_string(),
        arc: None,
        samples: 0,
        start_epoch: String::new(),
        stop_epoch: String::new(),
        span_s: 0.0,
        model: String::new(),
        model_reason: String::new(),
        manoeuvres: 0,
        largest_dv_m_s: None,
        largest_dv_epoch: None,
        retained: Vec::new(),
        rms_a_over_sigma_rtn: None,
        status: Status::Error,
        message: message.to_string(),
        warnings: Vec::new(),
        resumed: false,
    }
}

fn assign_folders(jobs: &mut [Job], files: &[PathBuf]) {
    let objects: Vec<(usize, &str)> = jobs.iter().map(|j| (j.file, j.object.as_str())).collect();
    let names = folder_names(&objects, files);
    for (j, name) in jobs.iter_mut().zip(names) {
        j.folder = name;
    }
}

/// The folders of a batch's objects, each `(index into files, object name)` in the batch's
/// order: the sanitised object name, or `<file stem>.<object>` where two objects share one;
/// then made unique ignoring case (a case-insensitive file system would merge them) and never
/// a summary's name, by `-2`, `-3`, ... where they still meet.
pub fn folder_names(objects: &[(usize, &str)], files: &[PathBuf]) -> Vec<String> {
    let plain: Vec<String> = objects.iter().map(|(_, o)| sanitise(o)).collect();
    let mut count: HashMap<String, usize> = HashMap::new();
    for p in &plain {
        *count.entry(p.to_ascii_lowercase()).or_default() += 1;
    }
    let mut taken: std::collections::HashSet<String> = SUMMARY_OUTPUTS
        .iter()
        .map(|n| n.to_ascii_lowercase())
        .collect();
    let mut out = Vec::with_capacity(objects.len());
    for ((file, _), p) in objects.iter().zip(&plain) {
        let base = if count[&p.to_ascii_lowercase()] > 1 {
            let stem = files[*file]
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "stdin".into());
            format!("{}.{p}", sanitise(&stem))
        } else {
            p.clone()
        };
        let mut name = base.clone();
        let mut k = 1;
        while !taken.insert(name.to_ascii_lowercase()) {
            k += 1;
            name = format!("{base}-{k}");
        }
        out.push(name);
    }
    out
}

/// `name` as a folder name: ASCII letters, digits, `.`, `-`, `_`; never empty, `.` or `..`.
pub fn sanitise(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() || s.chars().all(|c| c == '.') {
        format!("_{s}")
    } else {
        s
    }
}

/// The key of an object's result: kappa's version, the input's bytes, the object and every
/// setting that shapes the analysis (not the output folder or the command line).
fn stamp_key(
    s: &BatchSettings,
    field: Option<&crate::dynamics::GravityField>,
    input_sha256: &str,
    object: &str,
) -> String {
    let a = &s.analyze;
    let settings = serde_json::to_string(&a.analysis).unwrap_or_default();
    let text = format!(
        "kappa {}\ninput {input_sha256}\nobject {object}\nmodel {}\ngravity {:?}\nmode {:?}\ngap {:?}\nread {:?}\neop {:?}\ndisplay {:?}\nanalysis {settings}\n",
        env!("CARGO_PKG_VERSION"),
        a.model,
        field.map(|f| (f.name().to_string(), f.sha256().map(str::to_string))),
        a.mode,
        a.gap_factor,
        a.load.read,
        a.load.eop.as_ref().map(|e| e.sha256.clone()),
        a.display,
    );
    output::sha256_hex(text.as_bytes())
}

/// Analyses one object (or takes its previous result): its rows, and whether resumed.
fn run_job(
    s: &BatchSettings,
    field: Option<&crate::dynamics::GravityField>,
    job: Job,
) -> (Vec<SummaryRow>, bool) {
    let folder = s.out.join(&job.folder);
    if s.resume
        && let Some(rows) = previous(&folder, &job.key)
    {
        let rows = rows
            .into_iter()
            .map(|r| SummaryRow {
                file: job.shown.clone(),
                folder: job.folder.clone(),
                resumed: true,
                ..r
            })
            .collect();
        return (rows, true);
    }
    let (shown, object, name) = (job.shown.clone(), job.object.clone(), job.folder.clone());
    let attempt = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        analyse(s, field, job, &folder)
    }));
    let rows = match attempt {
        Ok(Ok(rows)) => rows,
        Ok(Err(e)) => vec![failure(&shown, &object, &name, &e.to_string())],
        Err(p) => vec![failure(&shown, &object, &name, &panic_message(&*p))],
    };
    (rows, false)
}

/// The rows of a previous run in `folder` when it is complete and its key is `key`.
fn previous(folder: &Path, key: &str) -> Option<Vec<SummaryRow>> {
    if !OBJECT_OUTPUTS.iter().all(|n| folder.join(n).is_file()) {
        return None;
    }
    let text = std::fs::read_to_string(folder.join(OBJECT_STAMP)).ok()?;
    let stamp: Stamp = serde_json::from_str(&text).ok()?;
    (stamp.key == key).then_some(stamp.rows)
}

fn analyse(
    s: &BatchSettings,
    field: Option<&crate::dynamics::GravityField>,
    job: Job,
    folder: &Path,
) -> Result<Vec<SummaryRow>, Error> {
    let settings = Settings {
        input: s.files[job.file].clone(),
        out: folder.to_path_buf(),
        load: load::LoadOptions {
            object: Some(job.object.clone()),
            ..s.analyze.load.clone()
        },
        ..s.analyze.clone()
    };
    let mut names = OBJECT_OUTPUTS.to_vec();
    names.extend(crate::report::PNG_OUTPUTS);
    let out_dir = analyze::prepare_out(&settings, &names)?;
    let loaded = load::to_inertial(job.loaded, settings.load.eop.as_ref())?;
    let loaded = load::split(loaded, settings.gap_factor, fit::MIN_SAMPLES)?;
    let (shown, name, key) = (job.shown.clone(), job.folder.clone(), job.key.clone());
    // The stamp is one of the set, so that it is swapped in with the outputs or not at all.
    let stamp = move |run: &AnalyzeRun| {
        let stamp = Stamp {
            key: key.clone(),
            rows: rows_of(run, &shown, &name),
        };
        vec![(
            OBJECT_STAMP,
            serde_json::to_string_pretty(&stamp).expect("JSON of plain data") + "\n",
        )]
    };
    let done = analyze::analyze_loaded(&settings, field, loaded, &out_dir, &Quiet, &stamp)?;
    Ok(rows_of(&done, &job.shown, &job.folder))
}

/// The summary rows of one object's analysis: one per arc.
pub fn rows_of(done: &AnalyzeRun, file: &str, folder: &str) -> Vec<SummaryRow> {
    done.arcs
        .iter()
        .zip(&done.results)
        .enumerate()
        .map(|(k, (arc, r))| {
            let scale = crate::time::scale_name(arc.time_scale());
            let largest = r
                .manoeuvres
                .iter()
                .max_by(|a, b| a.delta_v_km_s.total_cmp(&b.delta_v_km_s));
            SummaryRow {
                file: file.to_string(),
                object: arc.object.clone(),
                folder: folder.to_string(),
                arc: Some(k),
                samples: arc.len(),
                start_epoch: format!("{} {scale}", arc.epoch_text(0, 3)),
                stop_epoch: format!("{} {scale}", arc.epoch_text(arc.len() - 1, 3)),
                span_s: arc.t_s(arc.len() - 1) - arc.t_s(0),
                model: done.model.clone(),
                model_reason: done.choice.reason.clone(),
                manoeuvres: r.manoeuvres.len(),
                largest_dv_m_s: largest.map(|m| m.delta_v_km_s * 1e3),
                largest_dv_epoch: largest.map(|m| crate::time::format_epoch(m.start_epoch)),
                retained: r
                    .attribution
                    .iter()
                    .filter(|a| a.retained)
                    .map(|a| a.model.clone())
                    .collect(),
                rms_a_over_sigma_rtn: Some(r.residual.accel_rms_over_sigma_rtn),
                status: Status::Ok,
                message: String::new(),
                warnings: done
                    .messages
                    .warnings
                    .iter()
                    .cloned()
                    .chain(
                        r.residual
                            .model_warning
                            .iter()
                            .map(|w| format!("arc {k}: {w}")),
                    )
                    .collect(),
                resumed: false,
            }
        })
        .collect()
}

/// The columns of `summary.csv`, in order.
pub const SUMMARY_COLUMNS: [&str; 22] = [
    "file",
    "object",
    "folder",
    "arc",
    "samples",
    "start_epoch",
    "stop_epoch",
    "span_s",
    "model",
    "model_reason",
    "manoeuvres",
    "largest_dv_m_s",
    "largest_dv_epoch",
    "retained",
    "rms_a_over_sigma_r",
    "rms_a_over_sigma_t",
    "rms_a_over_sigma_n",
    "status",
    "message",
    "warnings",
    "resumed",
    "kappa_version",
];

/// `summary.csv`, `summary.json` and `index.html` in `dir`, all or none.
pub fn write_summaries(
    dir: &Path,
    rows: &[SummaryRow],
    messages: &[(String, super::Messages)],
) -> Result<(), output::OutputError> {
    let csv_path = dir.join(SUMMARY_OUTPUTS[0]);
    let json_path = dir.join(SUMMARY_OUTPUTS[1]);
    let csv = summary_csv(rows);
    let files: Vec<serde_json::Value> = messages
        .iter()
        .map(
            |(file, m)| serde_json::json!({"file": file, "warnings": m.warnings, "notes": m.notes}),
        )
        .collect();
    let json = serde_json::to_string_pretty(&serde_json::json!({
        "kappa_version": env!("CARGO_PKG_VERSION"),
        "files": files,
        "objects": rows,
    }))
    .expect("JSON of plain data")
        + "\n";
    let html = index_html(rows);
    output::write_atomic_all(vec![
        output::text_file(&csv_path, csv),
        output::text_file(&json_path, json),
        output::text_file(&dir.join(SUMMARY_OUTPUTS[2]), html),
    ])?;
    Ok(())
}

/// `index.html`: the batch's summary as a table sortable by column (a few lines of inline
/// script; readable without it), each object linked to its `report.html`.
pub fn index_html(rows: &[SummaryRow]) -> String {
    use crate::report::html::{STYLE, escape};
    let mut h = String::from("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n");
    h.push_str(&format!(
        "<title>kappa analyze: {} objects</title>\n<style>{STYLE}body{{max-width:none}}th{{cursor:pointer}}</style></head><body>\n",
        rows.len()
    ));
    let failed = rows.iter().filter(|r| r.status == Status::Error).count();
    h.push_str(&format!(
        "<h1>kappa analyze: a batch of {} rows</h1>\n<div class=\"answer\">{} ok, {} failed; {} with manoeuvres. Click a column's heading to sort by it.</div>\n<table id=\"t\">\n<tr>",
        rows.len(),
        rows.len() - failed,
        failed,
        rows.iter().filter(|r| r.manoeuvres > 0).count()
    ));
    for c in [
        "file",
        "object",
        "arc",
        "samples",
        "start",
        "span (h)",
        "model",
        "manoeuvres",
        "largest delta-V (m/s)",
        "its epoch",
        "retained",
        "rms(a/σ) R T N",
        "status",
    ] {
        h.push_str(&format!("<th>{c}</th>"));
    }
    h.push_str("</tr>\n");
    for r in rows {
        let object = if r.folder.is_empty() || r.status == Status::Error {
            escape(&r.object)
        } else {
            format!(
                "<a href=\"{}/report.html\">{}</a>",
                escape(&r.folder),
                escape(&r.object)
            )
        };
        let rms = r
            .rms_a_over_sigma_rtn
            .map(|v| format!("{:.2}, {:.2}, {:.2}", v[0], v[1], v[2]))
            .unwrap_or_default();
        let status = match r.status {
            Status::Ok => "<span class=\"ok\">ok</span>".to_string(),
            Status::Error => format!("<span class=\"warn\">error</span>: {}", escape(&r.message)),
        };
        let cells = [
            (
                false,
                format!(
                    "<span title=\"{}\">{}</span>",
                    escape(&r.file),
                    escape(
                        &Path::new(&r.file)
                            .file_name()
                            .map(|f| f.to_string_lossy().into_owned())
                            .unwrap_or_else(|| r.file.clone())
                    )
                ),
            ),
            (false, object),
            (true, r.arc.map(|a| a.to_string()).unwrap_or_default()),
            (true, r.samples.to_string()),
            (false, escape(&r.start_epoch)),
            (true, format!("{:.2}", r.span_s / 3600.0)),
            (false, escape(&r.model)),
            (true, r.manoeuvres.to_string()),
            (
                true,
                r.largest_dv_m_s
                    .map(|v| format!("{v:.4}"))
                    .unwrap_or_default(),
            ),
            (false, escape(r.largest_dv_epoch.as_deref().unwrap_or(""))),
            (false, escape(&r.retained.join(", "))),
            (true, rms),
            (false, status),
        ];
        h.push_str("<tr>");
        for (numeric, c) in cells {
            h.push_str(&format!(
                "<td{}>{c}</td>",
                if numeric { " class=\"n\"" } else { "" }
            ));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");
    // Sorting: numbers as numbers, the rest as text; a second click reverses.
    h.push_str("<script>\ndocument.querySelectorAll('#t th').forEach((th,i)=>th.onclick=()=>{const t=th.closest('table'),rows=[...t.rows].slice(1),d=th.dataset.d=th.dataset.d==='1'?'-1':'1',v=r=>r.cells[i].innerText,n=x=>parseFloat(x);rows.sort((a,b)=>{const x=v(a),y=v(b);return (isNaN(n(x))||isNaN(n(y))?x.localeCompare(y):n(x)-n(y))*d});rows.forEach(r=>t.appendChild(r))});\n</script>\n</body></html>\n");
    h
}

/// The summary as CSV text (RFC 4180 quoting; numbers as Rust prints them, shortest
/// round trip).
pub fn summary_csv(rows: &[SummaryRow]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(SUMMARY_COLUMNS).expect("in memory");
    let opt = |x: Option<f64>| x.map(|v| v.to_string()).unwrap_or_default();
    for r in rows {
        let rms = r.rms_a_over_sigma_rtn;
        w.write_record([
            r.file.clone(),
            r.object.clone(),
            r.folder.clone(),
            r.arc.map(|a| a.to_string()).unwrap_or_default(),
            r.samples.to_string(),
            r.start_epoch.clone(),
            r.stop_epoch.clone(),
            r.span_s.to_string(),
            r.model.clone(),
            r.model_reason.clone(),
            r.manoeuvres.to_string(),
            opt(r.largest_dv_m_s),
            r.largest_dv_epoch.clone().unwrap_or_default(),
            r.retained.join(";"),
            opt(rms.map(|x| x[0])),
            opt(rms.map(|x| x[1])),
            opt(rms.map(|x| x[2])),
            r.status.name().to_string(),
            r.message.clone(),
            r.warnings.join(" | "),
            r.resumed.to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ])
        .expect("in memory");
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("UTF-8 fields")
}

/// The console table of a batch: a line per row, then the counts and the files written.
pub struct Table<'a>(pub &'a BatchRun);

impl std::fmt::Display for Table<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let b = self.0;
        writeln!(
            f,
            "{:<16} {:>3} {:>8} {:<28} {:>3} {:>10} {:<6} message",
            "object", "arc", "samples", "model", "man", "max dv m/s", "status"
        )?;
        for r in &b.rows {
            let object = if r.object.is_empty() {
                &r.file
            } else {
                &r.object
            };
            writeln!(
                f,
                "{:<16} {:>3} {:>8} {:<28} {:>3} {:>10} {:<6} {}",
                object,
                r.arc.map(|a| a.to_string()).unwrap_or_else(|| "-".into()),
                r.samples,
                r.model,
                r.manoeuvres,
                r.largest_dv_m_s
                    .map(|x| format!("{x:.4}"))
                    .unwrap_or_else(|| "-".into()),
                if r.resumed { "kept" } else { r.status.name() },
                r.message
            )?;
        }
        writeln!(
            f,
            "{} objects analysed, {} kept from a previous run, {} failed; wrote {}/{{{}}} and a folder per object",
            b.analysed,
            b.resumed,
            b.failed,
            b.out.display(),
            SUMMARY_OUTPUTS.join(", ")
        )
    }
}
