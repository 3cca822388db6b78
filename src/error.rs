//! The crate's error type: one variant per stage, each wrapping that stage's enum.
//!
//! Input errors carry what a person needs to fix the file: the path, the 1-based line, the
//! column, the offending text and what was expected ([`InputError`]). "Infeasible" and "no
//! manoeuvre found" are results, not errors.

use std::fmt;
use std::path::PathBuf;

/// Top-level error of the library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or validating an ephemeris.
    #[error(transparent)]
    Ingest(#[from] IngestError),
    /// Earth orientation data and frame transformations.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// Writing outputs.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// Simulation (scenario or integration).
    #[error(transparent)]
    Simulate(#[from] crate::simulate::SimulateError),
    /// The smoothing fit.
    #[error(transparent)]
    Fit(#[from] crate::fit::FitError),
    /// Hidden-acceleration recovery, manoeuvre detection, attribution.
    #[error(transparent)]
    Inverse(#[from] crate::inverse::InverseError),
    /// Curvature templates: reading, fitting, using.
    #[error(transparent)]
    Template(#[from] crate::template::TemplateError),
    /// Thrust-feasibility screening (never an "infeasible" verdict, which is a result).
    #[error(transparent)]
    Feasibility(#[from] crate::feasibility::FeasibilityError),
    /// A feature named on the command line that this version does not have yet.
    #[error("{feature} is not available in this version: {advice}")]
    NotYet {
        feature: &'static str,
        advice: &'static str,
    },
}

/// Where in a line the problem sits.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Column {
    /// A delimited field: 1-based field number and its header name.
    Field { number: usize, name: String },
    /// A fixed-format character range, 1-based inclusive (SP3, finals2000A), with its name.
    Chars {
        first: usize,
        last: usize,
        name: String,
    },
    /// A 1-based character column (XML), with the element or keyword name.
    At { column: usize, name: String },
}

impl fmt::Display for Column {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Column::Field { number, name } => write!(f, "column {number} ({name})"),
            Column::Chars { first, last, name } => write!(f, "columns {first}-{last} ({name})"),
            Column::At { column, name } => write!(f, "column {column} ({name})"),
        }
    }
}

/// The class of an input problem; tests and callers match on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputErrorKind {
    /// The file holds no data at all.
    Empty,
    /// A required column or keyword is absent.
    MissingColumn,
    /// A column or keyword kappa does not know.
    UnknownColumn,
    /// Text that should be a number, epoch, or keyword value is not.
    Malformed,
    /// A number that is NaN or infinite.
    NonFinite,
    /// A line with more or fewer fields than the header.
    FieldCount,
    /// The file ends in the middle of a record or block.
    Truncated,
    /// An epoch earlier than the one before it.
    NonMonotonic,
    /// An epoch equal to the one before it.
    DuplicateEpoch,
    /// Frames or time scales that change inside one segment.
    Mixed,
    /// A position whose size is not plausible for the centre and unit.
    ImplausibleRadius,
    /// Content that is well formed but that kappa does not support (a time system, a version).
    Unsupported,
    /// Units that cannot be decided from the file (SP3 velocities).
    AmbiguousUnits,
}

impl InputErrorKind {
    fn label(self) -> &'static str {
        match self {
            InputErrorKind::Empty => "empty input",
            InputErrorKind::MissingColumn => "missing column",
            InputErrorKind::UnknownColumn => "unknown column",
            InputErrorKind::Malformed => "malformed value",
            InputErrorKind::NonFinite => "non-finite value",
            InputErrorKind::FieldCount => "wrong number of fields",
            InputErrorKind::Truncated => "truncated file",
            InputErrorKind::NonMonotonic => "epochs out of order",
            InputErrorKind::DuplicateEpoch => "duplicate epoch",
            InputErrorKind::Mixed => "mixed frames or time scales",
            InputErrorKind::ImplausibleRadius => "implausible position",
            InputErrorKind::Unsupported => "unsupported content",
            InputErrorKind::AmbiguousUnits => "ambiguous units",
        }
    }
}

/// A problem in an input file, located precisely.
#[derive(Debug, Clone, PartialEq)]
pub struct InputError {
    /// Class of problem.
    pub kind: InputErrorKind,
    /// The file.
    pub path: PathBuf,
    /// 1-based line number (0 when the problem is the file as a whole).
    pub line: usize,
    /// Where in the line, when it can be said.
    pub column: Option<Column>,
    /// The offending text, verbatim (shortened to 80 characters).
    pub text: String,
    /// What was expected instead.
    pub expected: String,
    /// A hint on how to fix it, when there is one.
    pub hint: Option<String>,
}

impl InputError {
    /// A new error; `text` is shortened to 80 characters.
    pub fn new(
        kind: InputErrorKind,
        path: impl Into<PathBuf>,
        line: usize,
        column: Option<Column>,
        text: impl AsRef<str>,
        expected: impl Into<String>,
    ) -> Self {
        let text = text.as_ref();
        let text = if text.chars().count() > 80 {
            let mut s: String = text.chars().take(77).collect();
            s.push_str("...");
            s
        } else {
            text.to_string()
        };
        InputError {
            kind,
            path: path.into(),
            line,
            column,
            text,
            expected: expected.into(),
            hint: None,
        }
    }

    /// Reads a text file (`-`: standard input) within kappa's input bounds; an unreadable
    /// one is an error naming the file and `expected` (what the file should have been).
    pub fn read_text(path: &std::path::Path, expected: &str) -> Result<String, InputError> {
        crate::ephemeris::source::read_input_text(path, expected).map_err(|e| match e {
            IngestError::Input(b) => *b,
            other => InputError::new(
                InputErrorKind::Empty,
                crate::ephemeris::source::shown(path),
                0,
                None,
                other.to_string(),
                expected,
            ),
        })
    }

    /// Adds a hint.
    pub fn with_hint(mut self, hint: impl Into<String>) -> Self {
        self.hint = Some(hint.into());
        self
    }
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if self.line > 0 {
            write!(f, ":{}", self.line)?;
        }
        write!(f, ": {}", self.kind.label())?;
        if let Some(c) = &self.column {
            write!(f, " in {c}")?;
        }
        write!(f, ": found `{}`, expected {}", self.text, self.expected)?;
        if let Some(h) = &self.hint {
            write!(f, " (hint: {h})")?;
        }
        Ok(())
    }
}

impl std::error::Error for InputError {}

/// Errors of the ingest stage.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A located problem in the file's content.
    #[error("{0}")]
    Input(Box<InputError>),
    /// Fewer samples than the requested stage needs.
    #[error(
        "{}: object {object}: {found} samples, but {purpose} needs at least {needed}",
        path.display()
    )]
    TooFewSamples {
        path: PathBuf,
        object: String,
        found: usize,
        needed: usize,
        purpose: String,
    },
    /// The file holds several objects and the command needs one.
    #[error("{}: holds several objects; pass --object with one of: {available}", path.display())]
    ObjectRequired { path: PathBuf, available: String },
    /// The requested object is not in the file.
    #[error("{}: no object `{object}`; the file holds: {available}", path.display())]
    NoSuchObject {
        path: PathBuf,
        object: String,
        available: String,
    },
}

impl From<InputError> for IngestError {
    fn from(e: InputError) -> Self {
        IngestError::Input(Box::new(e))
    }
}

impl IngestError {
    /// The located input error, if this is one.
    pub fn input(&self) -> Option<&InputError> {
        match self {
            IngestError::Input(e) => Some(e),
            _ => None,
        }
    }
}

/// Errors of Earth orientation data and frame transformations.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The EOP file could not be read or parsed.
    #[error(transparent)]
    Eop(#[from] IngestError),
    /// The EOP table does not cover an epoch that needs it.
    #[error(
        "{}: the Earth orientation data cover MJD {first_mjd:.1} to {last_mjd:.1} (UTC) but sample {sample} is at MJD {mjd:.5} ({epoch}); use a finals2000A file that spans the arc with a day to spare on each side",
        eop.display()
    )]
    EopCoverage {
        eop: PathBuf,
        sample: usize,
        epoch: hifitime::Epoch,
        mjd: f64,
        first_mjd: f64,
        last_mjd: f64,
    },
    /// No transformation exists from this frame to an inertial one.
    #[error(
        "frame `{frame}` ({kind}) has no transformation to an inertial frame; kappa knows Earth-fixed (ITRF, IGS, WGS84) and inertial (EME2000, GCRF, ICRF) frames"
    )]
    NoInertial { frame: String, kind: String },
}

/// Errors while writing outputs.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Writing failed; nothing was left at `path`.
    #[error("{}: cannot write: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The output would overwrite an input.
    #[error("{}: refusing to overwrite an input file", path.display())]
    WouldOverwriteInput { path: PathBuf },
    /// The data cannot be represented in the requested format.
    #[error("{}: cannot write as {format}: {reason}", path.display())]
    Unrepresentable {
        path: PathBuf,
        format: String,
        reason: String,
    },
    /// Two outputs of one run reach one destination.
    #[error(
        "{} and {}: two outputs of one run would go to one file; give each its own path",
        first.display(),
        second.display()
    )]
    SamePath { first: PathBuf, second: PathBuf },
    /// An output file's name is a folder.
    #[error("{}: is a folder; expected a file name for this output", path.display())]
    IsDirectory { path: PathBuf },
    /// An output folder's name is a file or a special file.
    #[error("{}: is not a folder; expected a folder (absent, empty, or a previous run's outputs)", path.display())]
    NotAFolder { path: PathBuf },
    /// The folder an output should go into does not exist or is not a folder.
    #[error("{}: the folder {} does not exist (or is not a folder)", path.display(), folder.display())]
    NoFolder { path: PathBuf, folder: PathBuf },
    /// An output folder holds files kappa did not write; replacing it would lose them.
    #[error(
        "{}: the output folder holds `{found}`, which kappa does not write there (it writes {expected}); choose a new or empty folder",
        path.display()
    )]
    FolderInUse {
        path: PathBuf,
        found: String,
        expected: String,
    },
    /// Symbolic links that do not end.
    #[error("{}: more than {limit} symbolic links to follow (a loop?)", path.display())]
    LinkLoop { path: PathBuf, limit: usize },
}

/// Result alias of the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// A TOML document being validated: turns byte offsets and keys into located
/// [`InputError`]s, for scenario and capability files alike.
pub struct TomlSource<'a> {
    pub path: &'a std::path::Path,
    pub text: &'a str,
    /// What the file is, for messages ("scenario", "capability").
    pub what: &'static str,
}

impl TomlSource<'_> {
    /// The 1-based (line, column) of a byte offset.
    pub fn locate(&self, offset: usize) -> (usize, usize) {
        let before = &self.text[..offset.min(self.text.len())];
        let line = before.matches('\n').count() + 1;
        let col = offset - before.rfind('\n').map_or(0, |p| p + 1) + 1;
        (line, col)
    }

    /// The (line, column) of the first occurrence of `key`, (0, 0) when absent.
    ///
    /// A key is found where it is written as one: at the start of a line or after `{` or
    /// `,` (an inline table), followed by `=`; not in a comment or inside another word.
    /// Text that is not a key (`[[phase]]`, a value) is found where it first occurs.
    pub fn find(&self, key: &str) -> (usize, usize) {
        let as_key = self.text.match_indices(key).map(|(o, _)| o).find(|&o| {
            let before = self.text[..o].trim_end_matches([' ', '\t']);
            let after = self.text[o + key.len()..].trim_start_matches([' ', '\t']);
            let starts = before.is_empty()
                || before.ends_with('\n')
                || before.ends_with('{')
                || before.ends_with(',');
            starts && after.starts_with('=')
        });
        as_key
            .or_else(|| self.text.find(key))
            .map(|o| self.locate(o))
            .unwrap_or((0, 0))
    }

    /// An error at (line, column).
    pub fn error(
        &self,
        line: usize,
        col: usize,
        found: &str,
        expected: impl Into<String>,
    ) -> InputError {
        InputError::new(
            InputErrorKind::Malformed,
            self.path,
            line,
            Some(Column::At {
                column: col,
                name: self.what.into(),
            }),
            found,
            expected,
        )
    }

    /// An error at the first occurrence of `key`.
    pub fn error_at_key(&self, key: &str, found: &str, expected: impl Into<String>) -> InputError {
        let (l, c) = self.find(key);
        self.error(l, c, found, expected)
    }

    /// Deserialises the document, locating a syntax or schema error.
    pub fn parse<T: serde::de::DeserializeOwned>(&self) -> Result<T, InputError> {
        toml::from_str(self.text).map_err(|e| {
            let (line, col, found) = match e.span() {
                Some(s) => {
                    let (l, c) = self.locate(s.start);
                    (l, c, self.text.get(s.clone()).unwrap_or("").to_string())
                }
                None => (0, 0, String::new()),
            };
            self.error(
                line,
                col,
                &found,
                format!("a valid {} ({})", self.what, e.message()),
            )
        })
    }
}
