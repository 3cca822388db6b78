//! `kappa._kappa`: the native module of the Python package `kappa` (`python/kappa/`).
//!
//! Each function takes the command line of its subcommand (`argv`, built by the package from
//! keyword arguments named as the flags) and parses it with the binary's own parsers
//! (`kappa::cli`), so a setting is validated and defaulted exactly as `kappa` does it. The
//! work runs with the GIL released. Tables come back as the CSV text the command writes,
//! split into columns here: the numbers are the CLI's bit for bit.
//!
//! Errors: `kappa.InputError` (a located problem in an input: `path`, `line`, `column`,
//! `found`, `expected`, `hint`), `kappa.UsageError` (a setting the parsers refuse),
//! `kappa.Error` (the rest; both others derive from it). No panic crosses the boundary:
//! pyo3 turns one into `PanicException`, and the library's own code returns errors.

use std::path::{Path, PathBuf};

use kappa::cli::analyze::AnalyzeArgs;
use kappa::cli::args::ReadArgs;
use kappa::cli::fit::{CurvatureArgs, FitArgs};
use kappa::cli::screen::ScreenArgs;
use kappa::cli::simulate::SimulateArgs;
use kappa::commands::{self, analyze, batch, curvature, fit, screen, simulate};
use kappa::load::{self, LoadOptions, Loaded};
use pyo3::create_exception;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};

create_exception!(
    _kappa,
    Error,
    pyo3::exceptions::PyException,
    "A kappa run that failed (the message says why)."
);
create_exception!(
    _kappa,
    InputError,
    Error,
    "A located problem in an input file: path, line (1-based; 0 for the file as a whole), column (where in the line, or None), found (the offending text), expected, hint (or None)."
);
create_exception!(
    _kappa,
    UsageError,
    Error,
    "A setting that kappa's parsers refuse (an unknown name, a value outside its domain), or a combination the call cannot take."
);

/// Why a call failed, before it becomes a Python exception (built without the GIL).
enum Failure {
    Run(kappa::Error),
    Usage(String),
    /// A panic caught at the boundary, or kappa's own output not read back.
    Internal(String),
}

impl<E: Into<kappa::Error>> From<E> for Failure {
    fn from(e: E) -> Failure {
        Failure::Run(e.into())
    }
}

type Done<T> = Result<T, Failure>;

fn raise(py: Python<'_>, f: Failure) -> PyErr {
    match f {
        Failure::Usage(m) => UsageError::new_err(m),
        Failure::Internal(m) => Error::new_err(m),
        Failure::Run(e) => {
            let message = e.to_string();
            let Some(i) = e.input() else {
                return Error::new_err(message);
            };
            let err = InputError::new_err(message);
            let v = err.value(py);
            let column = i.column.as_ref().map(|c| c.to_string());
            let set = || -> PyResult<()> {
                v.setattr("path", i.path.display().to_string())?;
                v.setattr("line", i.line)?;
                v.setattr("column", column)?;
                v.setattr("found", i.text.clone())?;
                v.setattr("expected", i.expected.clone())?;
                v.setattr("hint", i.hint.clone())?;
                Ok(())
            };
            match set() {
                Ok(()) => err,
                Err(e) => e,
            }
        }
    }
}

/// `argv` parsed as the arguments `P` of the subcommand `name`, a refusal as
/// [`Failure::Usage`] in clap's words.
/// `f` run with the GIL released and any panic caught: it becomes `kappa.Error` with the
/// message the CLI batch gives a panicking object ("internal error (please report it): ..."),
/// never a `PanicException` (a `BaseException`, which `except kappa.Error` would miss).
fn detached<T: Send>(py: Python<'_>, f: impl FnOnce() -> Done<T> + Send) -> PyResult<T> {
    let caught = py.detach(|| std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)));
    let done = caught.unwrap_or_else(|p| Err(Failure::Internal(batch::panic_message(&*p))));
    done.map_err(|f| raise(py, f))
}

fn parse<P: clap::Args + clap::FromArgMatches>(name: &'static str, argv: Vec<String>) -> Done<P> {
    let usage = |e: clap::Error| Failure::Usage(e.render().to_string());
    let command = P::augment_args(clap::Command::new(name).no_binary_name(true));
    let matches = command.try_get_matches_from(argv).map_err(usage)?;
    P::from_arg_matches(&matches).map_err(usage)
}

/// The command line a report records for a call from Python.
fn command_line(function: &str, argv: &[String]) -> Vec<String> {
    let mut c = vec![format!("python: kappa.{function}")];
    c.extend(argv.iter().cloned());
    c
}

/// An output path from Python: a file, never standard output.
fn not_stdout(path: &Path, flag: &str) -> Done<()> {
    if kappa::output::is_std_stream(path) {
        return Err(Failure::Usage(format!(
            "{flag} `-` (standard output) is the CLI's; from Python give a file, or none to get the result in memory"
        )));
    }
    Ok(())
}

// --- tables -------------------------------------------------------------------------------

/// One column of a table: numbers (empty fields NaN), integers, or text.
enum Column {
    F64(Vec<f64>),
    I64(Vec<i64>),
    Text(Vec<String>),
}

/// A CSV table as kappa writes it (`#` comment lines, a header, RFC 4180 fields) split into
/// columns: a column is integers when every field is one, numbers when every non-empty field
/// is one (empty fields are NaN), else text. Numbers parse exactly: kappa prints the shortest
/// text that reads back to the same f64.
fn columns(text: &[u8], what: &str) -> Done<Vec<(String, Column)>> {
    let mut r = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .from_reader(text);
    let bad = |e: csv::Error| Failure::Internal(format!("{what} as kappa wrote it: {e}"));
    let names: Vec<String> = r
        .headers()
        .map_err(bad)?
        .iter()
        .map(str::to_string)
        .collect();
    let records: Vec<csv::ByteRecord> = r.byte_records().collect::<Result<_, _>>().map_err(bad)?;
    let field = |rec: &csv::ByteRecord, j: usize| -> String {
        String::from_utf8_lossy(rec.get(j).unwrap_or_default()).into_owned()
    };
    let mut out = Vec::with_capacity(names.len());
    for (j, name) in names.into_iter().enumerate() {
        let ints: Option<Vec<i64>> = records
            .iter()
            .map(|rec| std::str::from_utf8(rec.get(j)?).ok()?.parse::<i64>().ok())
            .collect();
        let col = if let Some(v) = ints.filter(|v| !v.is_empty()) {
            Column::I64(v)
        } else {
            let nums: Option<Vec<f64>> = records
                .iter()
                .map(|rec| {
                    let b = rec.get(j).unwrap_or_default();
                    if b.is_empty() {
                        return Some(f64::NAN);
                    }
                    std::str::from_utf8(b).ok()?.parse::<f64>().ok()
                })
                .collect();
            match nums {
                Some(v) => Column::F64(v),
                None => Column::Text(records.iter().map(|rec| field(rec, j)).collect()),
            }
        };
        out.push((name, col));
    }
    Ok(out)
}

/// Columns as a Python list of `(name, kind, data)`: kind `"f8"` or `"i8"` with
/// little-endian bytes, or `"str"` with a list of str.
fn py_columns<'py>(py: Python<'py>, cols: Vec<(String, Column)>) -> PyResult<Bound<'py, PyList>> {
    let list = PyList::empty(py);
    for (name, c) in cols {
        match c {
            Column::F64(v) => {
                let b: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
                list.append((name, "f8", PyBytes::new(py, &b)))?;
            }
            Column::I64(v) => {
                let b: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
                list.append((name, "i8", PyBytes::new(py, &b)))?;
            }
            Column::Text(v) => list.append((name, "str", v))?,
        }
    }
    Ok(list)
}

fn messages_dict<'py>(py: Python<'py>, m: &commands::Messages) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("warnings", m.warnings.clone())?;
    d.set_item("notes", m.notes.clone())?;
    Ok(d)
}

// --- ephemerides --------------------------------------------------------------------------

/// One object of an ephemeris file, in memory (every segment of it, in file order).
#[pyclass(frozen, module = "kappa._kappa", name = "Ephemeris")]
struct Ephemeris {
    loaded: Loaded,
}

#[pymethods]
impl Ephemeris {
    /// The object's id (OEM OBJECT_NAME, SP3 satellite id, CSV `object`).
    #[getter]
    fn object(&self) -> String {
        self.loaded.ephemerides[0].object.clone()
    }
    /// The frame's name (EME2000, GCRF, ITRF, ...).
    #[getter]
    fn frame(&self) -> String {
        self.loaded.ephemerides[0].frame.name.clone()
    }
    /// The frame's centre, upper case.
    #[getter]
    fn center(&self) -> String {
        self.loaded.ephemerides[0].center.clone()
    }
    /// The file's time scale (UTC, TAI, TT, GPST, TDB, ...).
    #[getter]
    fn time_scale(&self) -> String {
        kappa::time::scale_name(self.loaded.ephemerides[0].time_scale()).to_string()
    }
    /// The epoch of t = 0, ISO 8601 with its time scale.
    #[getter]
    fn epoch(&self) -> String {
        kappa::time::format_epoch(self.loaded.ephemerides[0].origin)
    }
    /// The file as messages name it.
    #[getter]
    fn path(&self) -> String {
        self.loaded.path.display().to_string()
    }
    /// Hex sha256 of the file's bytes.
    #[getter]
    fn sha256(&self) -> String {
        self.loaded.sha256.clone()
    }
    /// The file's format (csv, oem-kvn, oem-xml, sp3).
    #[getter]
    fn format(&self) -> String {
        self.loaded.format.name().to_string()
    }
    /// The number of segments (an OEM may give one object several).
    #[getter]
    fn segments(&self) -> usize {
        self.loaded.ephemerides.len()
    }
    fn __len__(&self) -> usize {
        self.loaded.ephemerides.iter().map(|e| e.len()).sum()
    }
    fn __repr__(&self) -> String {
        format!(
            "Ephemeris(object={:?}, samples={}, frame={:?}, center={:?}, time_scale={:?}, epoch={:?}, path={:?})",
            self.object(),
            self.__len__(),
            self.frame(),
            self.center(),
            self.time_scale(),
            self.epoch(),
            self.path()
        )
    }
    /// `(t, r, v)` as little-endian f64 bytes: t in s from `epoch` (N), r in km (N x 3),
    /// v in km/s (N x 3) or None when the file has no velocities.
    fn _arrays<'py>(
        &self,
        py: Python<'py>,
    ) -> (
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Option<Bound<'py, PyBytes>>,
    ) {
        let segs = &self.loaded.ephemerides;
        let origin = segs[0].origin;
        let (mut t, mut r, mut v) = (Vec::new(), Vec::new(), Vec::new());
        let has_v = segs.iter().all(|e| e.velocities.is_some());
        for e in segs {
            let shift = if e.origin == origin {
                0.0
            } else {
                (e.origin - origin).to_seconds()
            };
            for i in 0..e.len() {
                t.extend((e.t_s(i) + shift).to_le_bytes());
                for c in 0..3 {
                    r.extend(e.positions[i][c].to_le_bytes());
                }
            }
            if let (true, Some(vel)) = (has_v, &e.velocities) {
                for x in vel {
                    for c in 0..3 {
                        v.extend(x[c].to_le_bytes());
                    }
                }
            }
        }
        (
            PyBytes::new(py, &t),
            PyBytes::new(py, &r),
            has_v.then(|| PyBytes::new(py, &v)),
        )
    }
}

/// The arguments of `kappa.read`.
#[derive(clap::Args)]
struct ReadCli {
    file: PathBuf,
    /// Only this object.
    #[arg(long)]
    object: Option<String>,
    /// Earth-fixed states rotated to the GCRF (with --eop when given).
    #[arg(long)]
    inertial: bool,
    #[command(flatten)]
    read: ReadArgs,
}

/// Reads a file: its objects and the file's warnings and notes.
fn read_objects(argv: Vec<String>) -> Done<(Vec<Loaded>, commands::Messages)> {
    let a: ReadCli = parse("kappa.read", argv)?;
    let options = a.read.load(a.object.clone())?;
    let mut loaded = load::read(&a.file, &options)?;
    if a.inertial {
        loaded = load::to_inertial(loaded, options.eop.as_ref())?;
    }
    let m = commands::Messages {
        warnings: std::mem::take(&mut loaded.warnings),
        notes: std::mem::take(&mut loaded.notes),
    };
    Ok((load::by_object(loaded), m))
}

/// `read(argv) -> (list[Ephemeris], messages)`.
#[pyfunction]
fn read<'py>(py: Python<'py>, argv: Vec<String>) -> PyResult<(Vec<Ephemeris>, Bound<'py, PyDict>)> {
    let (objects, m) = detached(py, || read_objects(argv))?;
    Ok((
        objects
            .into_iter()
            .map(|loaded| Ephemeris { loaded })
            .collect(),
        messages_dict(py, &m)?,
    ))
}

// --- analyze ------------------------------------------------------------------------------

/// What an analysis returns before it becomes Python values.
struct Analysed {
    report: String,
    table: Vec<(String, Column)>,
    summary: String,
    rows: String,
    file_messages: commands::Messages,
    messages: commands::Messages,
}

fn run_analyze(argv: Vec<String>, ephemeris: Option<Loaded>, write: bool) -> Done<Analysed> {
    let line = command_line("analyze", &argv);
    let a: AnalyzeArgs = parse("kappa.analyze", argv)?;
    if a.is_batch() {
        return Err(Failure::Usage(
            "kappa.analyze takes one file and one object (object=ID); for a batch, call it once per object (see examples/dask_constellation.py) or use the CLI's `kappa analyze FILE... --all-objects`".into(),
        ));
    }
    if write {
        not_stdout(&a.out, "out")?;
    }
    let s = a.settings(line)?;
    if let Some(n) = a.jobs {
        // As the CLI: the analysis' threads, when the global pool has not started yet.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(n as usize)
            .build_global();
    }
    let field = commands::read_gravity(s.gravity.as_deref())?;
    analyze::check_model(&s.model, field.as_ref())?;
    let out_dir = if write {
        Some(analyze::prepare_out(&s, &kappa::report::folder_names())?)
    } else {
        None
    };
    // The CLI batch's path: the file read in its frames, its messages taken, the object
    // picked, rotated to the GCRF and split into arcs (the numbers are those of
    // `kappa analyze FILE`, which reads, rotates and splits the same way).
    let mut loaded = match ephemeris {
        Some(l) => l,
        None => load::read(
            &s.input,
            &LoadOptions {
                to_inertial: false,
                ..s.load.clone()
            },
        )?,
    };
    let file_messages = commands::Messages {
        warnings: std::mem::take(&mut loaded.warnings),
        notes: std::mem::take(&mut loaded.notes),
    };
    let names = load::object_names(&loaded);
    if names.len() > 1 {
        return Err(kappa::ephemeris::IngestError::ObjectRequired {
            path: loaded.path.clone(),
            available: names.join(", "),
        }
        .into());
    }
    let loaded = load::to_inertial(loaded, s.load.eop.as_ref())?;
    let loaded = load::split(loaded, s.gap_factor, kappa::fit::MIN_SAMPLES)?;
    let quiet = kappa::inverse::Quiet;
    let run = match &out_dir {
        Some(dir) => {
            analyze::analyze_loaded(&s, field.as_ref(), loaded, dir, &quiet, &|_| Vec::new())?
        }
        None => analyze::analyze_object(&s, field.as_ref(), loaded, &quiet)?,
    };
    let (report, table) = analyze::report_and_table(&s, field.as_ref(), &run)?;
    let folder = if write {
        s.out
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default()
    } else {
        String::new()
    };
    let rows = batch::rows_of(&run, &run.input.display().to_string(), &folder);
    let mut summary = run.to_string();
    if !write {
        // The CLI's last line names the files it wrote; nothing was written here.
        if let Some(cut) = summary.trim_end().rfind('\n') {
            summary.truncate(cut + 1);
        }
    }
    Ok(Analysed {
        report,
        table: columns(&table, "accel.csv")?,
        summary,
        rows: serde_json::to_string(&rows).expect("JSON of plain data"),
        file_messages,
        messages: run.messages.clone(),
    })
}

/// The settings of `argv` checked as [`run_analyze`] checks them before any work.
fn check_analyze_args(argv: Vec<String>) -> Done<()> {
    let a: AnalyzeArgs = parse("kappa.analyze", argv)?;
    let s = a.settings(Vec::new())?;
    let field = commands::read_gravity(s.gravity.as_deref())?;
    analyze::check_model(&s.model, field.as_ref())?;
    Ok(())
}

/// `check_analyze(argv)`: raises as `analyze` would on its settings, without any work.
#[pyfunction]
fn check_analyze(py: Python<'_>, argv: Vec<String>) -> PyResult<()> {
    detached(py, || check_analyze_args(argv))
}

/// `analyze(argv, ephemeris=None, write=False) -> dict`: `report` (report.json's text),
/// `table` (accel.csv's columns), `summary` (the console text), `rows` (summary.csv's rows
/// as JSON), `file_messages`, `messages`.
#[pyfunction]
#[pyo3(signature = (argv, ephemeris=None, write=false))]
#[pyo3(name = "analyze")]
fn py_analyze<'py>(
    py: Python<'py>,
    argv: Vec<String>,
    ephemeris: Option<PyRef<'py, Ephemeris>>,
    write: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let loaded = ephemeris.map(|e| e.loaded.clone());
    let done = detached(py, || run_analyze(argv, loaded, write))?;
    let d = PyDict::new(py);
    d.set_item("report", done.report)?;
    d.set_item("table", py_columns(py, done.table)?)?;
    d.set_item("summary", done.summary)?;
    d.set_item("rows", done.rows)?;
    d.set_item("file_messages", messages_dict(py, &done.file_messages)?)?;
    d.set_item("messages", messages_dict(py, &done.messages)?)?;
    Ok(d)
}

// --- fit, curvature, simulate, screen -----------------------------------------------------

/// `path`, or a file named `name` in a fresh temporary folder (kept alive by the returned
/// guard) when the caller wants the result in memory only.
fn out_or_temp(path: Option<PathBuf>, name: &str) -> Done<(PathBuf, Option<tempfile::TempDir>)> {
    match path {
        Some(p) => Ok((p, None)),
        None => {
            let dir = tempfile::tempdir().map_err(|e| {
                kappa::Error::from(kappa::output::OutputError::Io {
                    path: std::env::temp_dir(),
                    source: e,
                })
            })?;
            Ok((dir.path().join(name), Some(dir)))
        }
    }
}

fn read_back(path: &Path) -> Done<Vec<u8>> {
    std::fs::read(path).map_err(|e| {
        Failure::Run(
            kappa::output::OutputError::Io {
                path: path.to_path_buf(),
                source: e,
            }
            .into(),
        )
    })
}

/// `argv` with `flag PATH` put first (before the positional arguments' `--`).
fn with_out(argv: Vec<String>, flag: &str, path: &Path) -> Vec<String> {
    let mut out = vec![flag.to_string(), path.display().to_string()];
    out.extend(argv);
    out
}

/// A table command's result: the table's columns and the messages.
struct Tabled {
    table: Vec<(String, Column)>,
    messages: commands::Messages,
}

fn run_fit(argv: Vec<String>, out: Option<PathBuf>) -> Done<Tabled> {
    if let Some(o) = &out {
        not_stdout(o, "out")?;
    }
    let (path, _guard) = out_or_temp(out, "fit.csv")?;
    let a: FitArgs = parse("kappa.fit", with_out(argv, "--out", &path))?;
    let done = fit::run(&a.settings()?)?;
    Ok(Tabled {
        table: columns(&read_back(&path)?, "fit.csv")?,
        messages: done.messages,
    })
}

fn run_curvature(argv: Vec<String>, out: Option<PathBuf>) -> Done<Tabled> {
    if let Some(o) = &out {
        not_stdout(o, "out")?;
    }
    let (path, _guard) = out_or_temp(out, "curvature.csv")?;
    let a: CurvatureArgs = parse("kappa.curvature", with_out(argv, "--out", &path))?;
    if let Some(p) = &a.plot {
        not_stdout(p, "plot")?;
    }
    let done = curvature::run(&a.settings()?)?;
    Ok(Tabled {
        table: columns(&read_back(&path)?, "curvature.csv")?,
        messages: done.messages,
    })
}

fn tabled<'py>(py: Python<'py>, t: Tabled) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("table", py_columns(py, t.table)?)?;
    d.set_item("messages", messages_dict(py, &t.messages)?)?;
    Ok(d)
}

/// `fit(argv, out=None) -> dict`: `table` (fit.csv's columns), `messages`.
#[pyfunction]
#[pyo3(signature = (argv, out=None))]
#[pyo3(name = "fit")]
fn py_fit<'py>(
    py: Python<'py>,
    argv: Vec<String>,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let t = detached(py, || run_fit(argv, out))?;
    tabled(py, t)
}

/// `curvature(argv, out=None) -> dict`: `table` (curvature.csv's columns), `messages`.
#[pyfunction]
#[pyo3(signature = (argv, out=None))]
#[pyo3(name = "curvature")]
fn py_curvature<'py>(
    py: Python<'py>,
    argv: Vec<String>,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let t = detached(py, || run_curvature(argv, out))?;
    tabled(py, t)
}

/// A simulation: the ephemeris (read back from the file `simulate` writes) and the truth.
struct Simulated {
    ephemerides: Vec<Loaded>,
    truth: Vec<(String, Column)>,
    burns: Vec<String>,
    summary: String,
}

fn run_simulate(
    argv: Vec<String>,
    out: Option<PathBuf>,
    truth: Option<PathBuf>,
) -> Done<Simulated> {
    for p in [&out, &truth].into_iter().flatten() {
        not_stdout(p, "out and truth")?;
    }
    let named = out.clone();
    let (path, _g1) = out_or_temp(out, "ephemeris.csv")?;
    let (truth_path, _g2) = out_or_temp(truth, "truth.csv")?;
    let argv = with_out(with_out(argv, "--out", &path), "--truth", &truth_path);
    let a: SimulateArgs = parse("kappa.simulate", argv)?;
    let done = simulate::run(&a.settings())?;
    let mut loaded = load::read(&path, &LoadOptions::default())?;
    if named.is_none() {
        // The temporary file is gone when this returns: name the ephemeris by its scenario.
        loaded.path = PathBuf::from(format!("<simulated {}>", a.scenario.display()));
    }
    let truth_text = read_back(&truth_path)?;
    let burns = String::from_utf8_lossy(&truth_text)
        .lines()
        .filter(|l| l.starts_with("# burn "))
        .map(str::to_string)
        .collect();
    Ok(Simulated {
        ephemerides: load::by_object(loaded),
        truth: columns(&truth_text, "truth.csv")?,
        burns,
        summary: done.to_string(),
    })
}

/// `simulate(argv, out=None, truth=None) -> dict`: `ephemerides` (list of Ephemeris),
/// `truth` (the truth file's columns), `burns` (its `# burn K:` lines), `summary`.
#[pyfunction]
#[pyo3(signature = (argv, out=None, truth=None))]
#[pyo3(name = "simulate")]
fn py_simulate<'py>(
    py: Python<'py>,
    argv: Vec<String>,
    out: Option<PathBuf>,
    truth: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let s = detached(py, || run_simulate(argv, out, truth))?;
    let d = PyDict::new(py);
    let e: Vec<Ephemeris> = s
        .ephemerides
        .into_iter()
        .map(|loaded| Ephemeris { loaded })
        .collect();
    d.set_item("ephemerides", e)?;
    d.set_item("truth", py_columns(py, s.truth)?)?;
    d.set_item("burns", s.burns)?;
    d.set_item("summary", s.summary)?;
    Ok(d)
}

/// A screening's result.
struct Screened {
    report: String,
    table: Vec<(String, Column)>,
    exit_code: u8,
    summary: String,
    messages: commands::Messages,
}

fn run_screen(argv: Vec<String>) -> Done<Screened> {
    let line = command_line("screen", &argv);
    let a: ScreenArgs = parse("kappa.screen", argv)?;
    for p in [&a.out, &a.csv].into_iter().flatten() {
        not_stdout(p, "out and csv")?;
    }
    let done = screen::run(&a.settings(line)?, &screen::Silent)?;
    Ok(Screened {
        report: serde_json::to_string_pretty(&done.report).expect("JSON of plain data") + "\n",
        table: columns(
            screen::table_csv(&done.rows).as_bytes(),
            "the screening table",
        )?,
        exit_code: done.exit_code(),
        summary: done.to_string(),
        messages: done.messages.clone(),
    })
}

/// `screen(argv) -> dict`: `report` (the JSON report's text), `table` (the CSV table's
/// columns), `exit_code` (the CLI's: 0 all feasible, 1 some not, 2 some not screened),
/// `summary`, `messages`.
#[pyfunction]
#[pyo3(name = "screen")]
fn py_screen<'py>(py: Python<'py>, argv: Vec<String>) -> PyResult<Bound<'py, PyDict>> {
    let s = detached(py, || run_screen(argv))?;
    let d = PyDict::new(py);
    d.set_item("report", s.report)?;
    d.set_item("table", py_columns(py, s.table)?)?;
    d.set_item("exit_code", s.exit_code)?;
    d.set_item("summary", s.summary)?;
    d.set_item("messages", messages_dict(py, &s.messages)?)?;
    Ok(d)
}

// --- batch summaries ----------------------------------------------------------------------

/// `batch_folders(files, objects) -> list[str]`: the folder the CLI batch gives each
/// `(index into files, object)`, in the batch's order.
#[pyfunction]
fn batch_folders(files: Vec<PathBuf>, objects: Vec<(usize, String)>) -> PyResult<Vec<String>> {
    if let Some((k, _)) = objects.iter().find(|(k, _)| *k >= files.len()) {
        return Err(UsageError::new_err(format!(
            "object of file index {k}, but {} files",
            files.len()
        )));
    }
    let o: Vec<(usize, &str)> = objects.iter().map(|(k, n)| (*k, n.as_str())).collect();
    Ok(batch::folder_names(&o, &files))
}

/// `summary_csv(rows_json) -> str`: summary.csv's text for rows (the JSON of
/// `Analysis.rows`, concatenated in the batch's order).
#[pyfunction]
fn summary_csv(rows_json: &str) -> PyResult<String> {
    let rows: Vec<batch::SummaryRow> = serde_json::from_str(rows_json)
        .map_err(|e| UsageError::new_err(format!("summary rows: {e}")))?;
    Ok(batch::summary_csv(&rows))
}

/// `write_summaries(out, rows_json, files)`: summary.csv and summary.json into the folder
/// `out` as the CLI batch writes them; `files` is `[(file, warnings, notes)]`.
#[pyfunction]
fn write_summaries(
    py: Python<'_>,
    out: PathBuf,
    rows_json: &str,
    files: Vec<(String, Vec<String>, Vec<String>)>,
) -> PyResult<()> {
    let rows: Vec<batch::SummaryRow> = serde_json::from_str(rows_json)
        .map_err(|e| UsageError::new_err(format!("summary rows: {e}")))?;
    let messages: Vec<(String, commands::Messages)> = files
        .into_iter()
        .map(|(f, warnings, notes)| (f, commands::Messages { warnings, notes }))
        .collect();
    py.detach(|| batch::write_summaries(&out, &rows, &messages))
        .map_err(|e| raise(py, Failure::Run(e.into())))
}

#[pymodule]
fn _kappa(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("Error", py.get_type::<Error>())?;
    m.add("InputError", py.get_type::<InputError>())?;
    m.add("UsageError", py.get_type::<UsageError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("SUMMARY_COLUMNS", batch::SUMMARY_COLUMNS.to_vec())?;
    m.add_class::<Ephemeris>()?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(py_analyze, m)?)?;
    m.add_function(wrap_pyfunction!(py_fit, m)?)?;
    m.add_function(wrap_pyfunction!(py_curvature, m)?)?;
    m.add_function(wrap_pyfunction!(py_simulate, m)?)?;
    m.add_function(wrap_pyfunction!(py_screen, m)?)?;
    m.add_function(wrap_pyfunction!(check_analyze, m)?)?;
    m.add_function(wrap_pyfunction!(batch_folders, m)?)?;
    m.add_function(wrap_pyfunction!(summary_csv, m)?)?;
    m.add_function(wrap_pyfunction!(write_summaries, m)?)?;
    Ok(())
}
