//! Where an input went wrong, and reading inputs within bounds.
//!
//! Input errors carry what a person needs to fix the file: the path, the 1-based line, the
//! column, the offending text and what was expected ([`InputError`]); [`TomlSource`] locates
//! them in scenario and capability files. A leaf: it imports nothing of the crate.
//!
//! Reading an input's bytes: a file, or standard input for `-`, with bounds so that an
//! endless stream (`/dev/zero`, `yes`) is an error and not a machine out of memory
//! (each reader adds its own, tighter, per-line bound):
//! - [`MAX_INPUT_BYTES`]: 4 GiB per input (a 7-column CSV of 3e7 samples; kappa holds
//!   about 60 bytes per sample beside the file's bytes);
//! - [`MAX_LINE_BYTES`]: 64 MiB without a line end (an XML OEM may be one long line).
//!
//! A regular file of [`MAP_FROM_BYTES`] or more is mapped into memory instead ([`Bytes`]):
//! its size bounds it, and each format's reader bounds its lines.
//!
//! Reading kappa's own CSV tables back (`accel.csv`, truth files) by column name, every
//! problem located: [`CsvTable`].

use std::fmt;
use std::io::Read;
use std::path::{Path, PathBuf};

mod table;
pub use table::{CsvTable, Row};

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
        read_input_text(path, expected).map_err(|e| match e {
            ReadError::Input(b) => *b,
            other => InputError::new(
                InputErrorKind::Empty,
                shown(path),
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

/// An input that could not be read, or was refused while reading (too large, a line without
/// end, not UTF-8).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A located problem.
    #[error("{0}")]
    Input(Box<InputError>),
}

impl From<InputError> for ReadError {
    fn from(e: InputError) -> Self {
        ReadError::Input(Box::new(e))
    }
}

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

/// The largest input kappa reads, bytes.
pub const MAX_INPUT_BYTES: u64 = 4 << 30;

/// The longest run of bytes without a line end that kappa reads, bytes.
pub const MAX_LINE_BYTES: usize = 64 << 20;

/// Is `path` the name of standard input (`-`)?
pub fn is_stdin(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// The name shown in messages for an input (`<stdin>` for `-`).
pub fn shown(path: &Path) -> std::path::PathBuf {
    if is_stdin(path) {
        "<stdin>".into()
    } else {
        path.to_path_buf()
    }
}

/// An input's bytes: read into memory, or a large regular file mapped.
pub enum Bytes {
    Owned(Vec<u8>),
    Mapped(memmap2::Mmap),
}

impl std::ops::Deref for Bytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            Bytes::Owned(v) => v,
            Bytes::Mapped(m) => m,
        }
    }
}

impl Bytes {
    /// The bytes as an owned vector (a copy when mapped).
    pub fn into_vec(self) -> Vec<u8> {
        match self {
            Bytes::Owned(v) => v,
            Bytes::Mapped(m) => m.to_vec(),
        }
    }
}

/// Regular files from this size on are mapped rather than read (no copy, no zeroed pages:
/// a third of `inspect`'s time on a 123-MB CSV), bytes.
pub const MAP_FROM_BYTES: u64 = 8 << 20;

/// Reads the whole input at `path` (`-`: standard input) within the bounds above.
pub fn read_input(path: &Path) -> Result<Bytes, ReadError> {
    let io = |source| ReadError::Io {
        path: shown(path),
        source,
    };
    if is_stdin(path) {
        let stdin = std::io::stdin();
        return read_bounded(path, stdin.lock(), None).map(Bytes::Owned);
    }
    let file = std::fs::File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if meta.is_dir() {
        return Err(InputError::new(
            InputErrorKind::Unsupported,
            path,
            0,
            None,
            "a folder",
            "a file",
        )
        .into());
    }
    let hint = meta.is_file().then_some(meta.len());
    if let Some(len) = hint
        && len > MAX_INPUT_BYTES
    {
        return Err(too_large(path, len));
    }
    if let Some(len) = hint
        && len >= MAP_FROM_BYTES
        && let Some(mapped) = map_file(&file, len)
    {
        return Ok(mapped);
    }
    read_bounded(path, file, hint).map(Bytes::Owned)
}

/// Reads a text input (a scenario, a capability, an EOP table) within the bounds above.
pub fn read_input_text(path: &Path, expected: &str) -> Result<String, ReadError> {
    let bytes = read_input(path)?.into_vec();
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let bytes = e.as_bytes();
        let line = bytes[..at].iter().filter(|&&b| b == b'\n').count() + 1;
        InputError::new(
            InputErrorKind::Malformed,
            shown(path),
            line,
            None,
            format!("byte 0x{:02x} at offset {at}", bytes[at]),
            format!("UTF-8 text ({expected})"),
        )
        .into()
    })
}

fn too_large(path: &Path, len: u64) -> ReadError {
    InputError::new(
        InputErrorKind::Unsupported,
        shown(path),
        0,
        None,
        format!("{len} bytes or more"),
        format!("an input of at most {MAX_INPUT_BYTES} bytes"),
    )
    .into()
}

fn read_bounded<R: Read>(path: &Path, mut r: R, hint: Option<u64>) -> Result<Vec<u8>, ReadError> {
    let mut out: Vec<u8> = Vec::with_capacity(hint.map_or(1 << 16, |n| n as usize + 1));
    let mut chunk = vec![0u8; 1 << 20];
    // Bytes since the last line end, and the line number it is on.
    let mut run = 0usize;
    let mut lines = 1usize;
    loop {
        let n = match r.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(source) => {
                return Err(ReadError::Io {
                    path: shown(path),
                    source,
                });
            }
        };
        let part = &chunk[..n];
        match memchr::memrchr(b'\n', part) {
            Some(last) => {
                let first = memchr::memchr(b'\n', part).unwrap_or(last);
                if run + first > MAX_LINE_BYTES {
                    return Err(long_line(path, lines));
                }
                lines += memchr::memchr_iter(b'\n', part).count();
                run = n - last - 1;
            }
            None => run += n,
        }
        if run > MAX_LINE_BYTES {
            return Err(long_line(path, lines));
        }
        if out.len() as u64 + n as u64 > MAX_INPUT_BYTES {
            return Err(too_large(path, out.len() as u64 + n as u64));
        }
        out.extend_from_slice(part);
    }
    Ok(out)
}

/// A regular file of `len` bytes mapped into memory; `None` when the system will not map
/// it (the caller then reads it). Its size bounds it; its lines are bounded by each reader
/// (the tighter per-format bounds), as there is no stream to stop.
fn map_file(file: &std::fs::File, len: u64) -> Option<Bytes> {
    // SAFETY: the map is read-only and kappa never writes its inputs. Another process
    // truncating the file while kappa reads it would end kappa with SIGBUS; the same file
    // rewritten in place would be read partly old, partly new (as `read` would).
    let map = unsafe { memmap2::MmapOptions::new().len(len as usize).map(file) }.ok()?;
    Some(Bytes::Mapped(map))
}

fn long_line(path: &Path, line: usize) -> ReadError {
    InputError::new(
        InputErrorKind::Malformed,
        shown(path),
        line,
        None,
        format!("more than {MAX_LINE_BYTES} bytes without a line end"),
        "lines of text (is this a binary file or an endless stream such as /dev/zero?)",
    )
    .into()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_line_is_refused_with_its_line() {
        // 2 lines, then zeros without end.
        let head = b"a\nb\n".to_vec();
        let endless = std::io::Cursor::new(head).chain(std::io::repeat(0));
        let e = read_bounded(Path::new("zero"), endless, None).unwrap_err();
        let ReadError::Input(input) = e else {
            panic!("located")
        };
        assert_eq!(input.line, 3);
        assert!(input.text.contains("without a line end"));
    }

    #[test]
    fn lines_inside_the_bound_are_read_whole() {
        let text = "x,y\n".repeat(300_000);
        let got = read_bounded(Path::new("t"), text.as_bytes(), None).unwrap();
        assert_eq!(got, text.as_bytes());
    }

    #[test]
    fn a_large_file_is_mapped_and_reads_as_its_bytes() {
        let dir = std::env::temp_dir().join(format!("kappa-map-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("big.csv");
        // Just above the mapping threshold, ending without a line end.
        let line = "12345.678,9\n";
        let mut text = line.repeat(MAP_FROM_BYTES as usize / line.len() + 1);
        text.push_str("tail");
        std::fs::write(&path, &text).unwrap();
        let got = read_input(&path).unwrap();
        assert!(
            matches!(got, Bytes::Mapped(_)),
            "a file of {} bytes is mapped",
            text.len()
        );
        assert_eq!(&got[..], text.as_bytes());
        let small = dir.join("small.csv");
        std::fs::write(&small, line).unwrap();
        assert!(matches!(read_input(&small).unwrap(), Bytes::Owned(_)));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
