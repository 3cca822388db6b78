//! CSV ephemerides: reader and writer.
//!
//! Schema (names case-insensitive, any order, a header row required):
//!
//! - time: `t` (seconds from the epoch given by `--epoch`, else by a leading
//!   `# epoch: 2024-03-01T00:00:00 UTC` comment, else 2000-01-01T12:00:00 TT), or `epoch`
//!   (ISO 8601 with a time scale: `2024-03-01T12:00:00.000 UTC`, or a trailing `Z` for UTC);
//! - positions `x,y,z` (km), optional velocities `vx,vy,vz` (km/s) and accelerations
//!   `ax,ay,az` (km/s^2); a unit suffix converts: `x_m`, `x[m]`, `x (m)`, `vx_m_s`, `vx[m/s]`,
//!   `ax_m_s2`, `ax[m/s^2]`, and `_km`, `_km_s`, `_km_s2` for the default units; `t` takes
//!   `s`, `min`, `h` or `d`;
//! - optional `object` for several objects in one file;
//! - comment lines start with `#`; before the header, `# key: value` comments set `epoch`,
//!   `frame`, `center` (or `centre`) and `object`; `# comment TEXT` lines are kept as the
//!   ephemeris' comments (OEM COMMENT lines are written this way).
//!
//! The reader is built for speed on large numeric files: the file is split at line
//! boundaries and the pieces are parsed in parallel straight into preallocated columns, with
//! no allocation per field and fast float parsing (`fast-float2`). Each row is read in one
//! pass: every number is parsed where it stands and must end at the delimiter, so the bytes
//! are not scanned for delimiters first; a line that does not fit that shape (a comment, a
//! blank, padding, quotes, an error) goes to the general path, which splits it into trimmed
//! fields and alone reports errors. Times in `t` are parsed as exact decimals into integer
//! nanoseconds.
//!
//! Fields follow RFC 4180: a field in double quotes may hold the delimiter, `#` and spaces,
//! and `""` inside it stands for one quote. Two limits are kappa's own: a record is one line
//! (a line break inside a quoted field is refused with its line), and a line holds at most
//! [`MAX_LINE_BYTES`] bytes (so that a stream without line breaks is refused rather than
//! read without end). Unquoted fields are trimmed of ASCII whitespace. The writer quotes with
//! the `csv` crate ([`push_field`]); a header comment value (`# object: ...`) is quoted the
//! same way when it has leading or trailing spaces or starts with a quote, and a name with
//! a line break cannot be written (a comment with line breaks becomes several `# comment`
//! lines).
//!
//! Epochs and times with more than nine decimals of a second are rounded to the nanosecond
//! (ties to even) and the read warns once, with the count and the first line.
//!
//! The frame and centre: the file's declaration (`# frame:`, a `frame` column, `# center:`)
//! names them; [`ReadOptions::frame`] and [`ReadOptions::center`] name them for a file that
//! declares none, and a read where they disagree with the file's declaration is refused
//! (naming both), since one of the two is wrong and kappa cannot tell which. Frame names
//! must be ones kappa understands ([`Frame::parse`]).

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use hifitime::{Epoch, TimeScale};
use nalgebra::Vector3;
use rayon::prelude::*;

use super::time::{self, RoundingTally, format_seconds_ns, trim_ascii};
use super::{Ephemeris, Format, Frame, Loaded, ReadOptions, Source};
use crate::ephemeris::IngestError;
use crate::input::{Column, InputError, InputErrorKind};
use crate::output::OutputError;

/// The longest line the reader accepts, bytes (64 KiB, newline excluded): far above any
/// ephemeris row (a row of 20 numbers at full precision is under 500 bytes) and small
/// enough that a stream without line breaks is stopped early.
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// What an `epoch` field must be.
const EPOCH_EXPECTED: &str =
    "an ISO 8601 epoch with a time scale, e.g. 2024-03-01T12:00:00.000 UTC or 2024-03-01T12:00:00Z";

/// An epoch error with a hint when the text has a second 60.
fn leap_hint(e: InputError) -> InputError {
    if e.text.contains(":60") {
        e.with_hint(
            "23:59:60 exists only in UTC, at the end of a day with a leap second (1972-2016, IERS Bulletin C)",
        )
    } else {
        e
    }
}

/// What a column holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    T,
    Epoch,
    Object,
    /// Frame name per row (must not change within the file).
    Frame,
    /// Component `k` (0..9) of x, y, z, vx, vy, vz, ax, ay, az.
    State(usize),
}

const STATE_NAMES: [&str; 9] = ["x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az"];

/// The accepted column names, for messages.
const KNOWN: &str = "t or epoch; x, y, z; optional vx, vy, vz, ax, ay, az, object, frame";

#[derive(Debug, Clone)]
struct ColumnSpec {
    role: Role,
    /// Factor to internal units (km, km/s, km/s^2; ns for `t`).
    scale: f64,
    name: String,
}

/// Splits `x[m]`, `x (m)`, `x_m`, `vx_m_s` into a base name and a unit.
fn split_unit(name: &str) -> (String, Option<String>) {
    let n = name.trim().to_ascii_lowercase();
    if let Some(p) = n.find(['[', '(']) {
        let base = n[..p].trim().to_string();
        let unit = n[p + 1..].trim_end_matches([']', ')']).trim().to_string();
        return (base, Some(unit));
    }
    if let Some(p) = n.find('_') {
        let base = n[..p].to_string();
        let unit = n[p + 1..].to_string();
        return (base, Some(unit));
    }
    (n, None)
}

/// Normalises a unit: `m_s` -> `m/s`, `m/s2` and `m_s2` -> `m/s^2`.
fn normalise_unit(u: &str) -> String {
    let u = u.replace(' ', "");
    let mut parts: Vec<&str> = u.split(['_', '/']).filter(|s| !s.is_empty()).collect();
    if parts.len() >= 2 {
        let last = parts.pop().unwrap();
        let last = match last {
            "s2" | "s^2" | "s**2" => "s^2",
            other => other,
        };
        let mut out = parts.join("/");
        out.push('/');
        out.push_str(last);
        return out;
    }
    u
}

fn column_spec(
    raw: &str,
    number: usize,
    path: &Path,
    line: usize,
) -> Result<ColumnSpec, InputError> {
    let cleaned = raw.trim();
    let (base, unit) = split_unit(cleaned);
    let err = |expected: String| {
        InputError::new(
            InputErrorKind::UnknownColumn,
            path,
            line,
            Some(Column::Field {
                number,
                name: cleaned.to_string(),
            }),
            cleaned,
            expected,
        )
    };
    let role = match base.as_str() {
        "t" => Role::T,
        "epoch" => Role::Epoch,
        "object" => Role::Object,
        "frame" => Role::Frame,
        b => match STATE_NAMES.iter().position(|&s| s == b) {
            Some(k) => Role::State(k),
            None => {
                return Err(err(format!("one of: {KNOWN}"))
                    .with_hint("remove the column or rename it; names are case-insensitive"));
            }
        },
    };
    let unit = unit.map(|u| normalise_unit(&u));
    let scale = match (role, unit.as_deref()) {
        (Role::T, None | Some("s")) => 1.0,
        (Role::T, Some("min")) => 60.0,
        (Role::T, Some("h")) => 3600.0,
        (Role::T, Some("d")) => 86400.0,
        (Role::Epoch | Role::Object | Role::Frame, None) => 1.0,
        (Role::State(k), u) => match (k / 3, u) {
            (0, None | Some("km")) => 1.0,
            (0, Some("m")) => 1e-3,
            (1, None | Some("km/s")) => 1.0,
            (1, Some("m/s")) => 1e-3,
            (2, None | Some("km/s^2")) => 1.0,
            (2, Some("m/s^2")) => 1e-3,
            _ => {
                let expected = ["m or km", "m/s or km/s", "m/s^2 or km/s^2"][k / 3];
                return Err(err(format!("a unit of {expected}")));
            }
        },
        (Role::T, Some(_)) => return Err(err("a time unit of s, min, h or d".into())),
        (_, Some(_)) => return Err(err(format!("`{base}` without a unit"))),
    };
    Ok(ColumnSpec {
        role,
        scale,
        name: cleaned.to_string(),
    })
}

/// Header comments that set metadata.
#[derive(Debug, Default)]
struct HeaderMeta {
    /// The `# epoch:` instant, the scale it names, and its line.
    epoch: Option<(Epoch, TimeScale, usize)>,
    /// Values of `# frame:`, `# center:`, `# object:` with their lines.
    frame: Option<(String, usize)>,
    center: Option<(String, usize)>,
    object: Option<String>,
    comments: Vec<String>,
}

/// How a quoted field went wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum QuoteProblem {
    /// No closing quote on the line.
    Unclosed,
    /// Text other than spaces between the closing quote and the delimiter.
    TextAfter,
}

impl QuoteProblem {
    fn expected(self) -> &'static str {
        match self {
            QuoteProblem::Unclosed => {
                "a closing quote on the same line (kappa CSV holds one record per line, so a quoted field cannot span lines)"
            }
            QuoteProblem::TextAfter => {
                "the delimiter right after the closing quote (a quote inside a quoted field is written as two quotes)"
            }
        }
    }
}

/// Splits a line (without its line break) into fields at `delim` as RFC 4180 does: a field
/// that starts with a double quote ends at the next lone quote, may hold the delimiter, and
/// has `""` for each quote inside; unquoted fields are trimmed of ASCII whitespace (a quote
/// inside one is kept as text). `f` gets each field's index and text: a slice of the line
/// except for a quoted field with a doubled quote, which is copied once. `bad_quote` makes
/// the error for a quoted field that does not close on the line or is followed by text.
#[inline]
fn for_each_field(
    line: &[u8],
    delim: u8,
    mut f: impl FnMut(usize, &[u8]) -> Result<(), InputError>,
    bad_quote: impl Fn(usize, QuoteProblem) -> InputError,
) -> Result<usize, InputError> {
    let mut idx = 0;
    let mut p = 0;
    let mut unescaped = Vec::new();
    loop {
        let mut q = p;
        while q < line.len() && line[q] != delim && line[q].is_ascii_whitespace() {
            q += 1;
        }
        let next = if line.get(q) == Some(&b'"') {
            let mut r = q + 1;
            let mut doubled = false;
            let close = loop {
                let Some(o) = memchr::memchr(b'"', &line[r..]) else {
                    return Err(bad_quote(idx, QuoteProblem::Unclosed));
                };
                if line.get(r + o + 1) == Some(&b'"') {
                    doubled = true;
                    r += o + 2;
                } else {
                    break r + o;
                }
            };
            let mut e = close + 1;
            while e < line.len() && line[e] != delim && line[e].is_ascii_whitespace() {
                e += 1;
            }
            let next = match line.get(e) {
                None => None,
                Some(&c) if c == delim => Some(e + 1),
                Some(_) => return Err(bad_quote(idx, QuoteProblem::TextAfter)),
            };
            let content = &line[q + 1..close];
            if doubled {
                unescaped.clear();
                let mut k = 0;
                while k < content.len() {
                    unescaped.push(content[k]);
                    k += if content[k] == b'"' { 2 } else { 1 };
                }
                f(idx, &unescaped)?;
            } else {
                f(idx, content)?;
            }
            next
        } else {
            let (field, next) = match memchr::memchr(delim, &line[p..]) {
                Some(o) => (&line[p..p + o], Some(p + o + 1)),
                None => (&line[p..], None),
            };
            let field = if field.first().is_some_and(|c| c.is_ascii_whitespace())
                || field.last().is_some_and(|c| c.is_ascii_whitespace())
            {
                trim_ascii(field)
            } else {
                field
            };
            f(idx, field)?;
            next
        };
        idx += 1;
        match next {
            Some(n) => p = n,
            None => return Ok(idx),
        }
    }
}

/// Appends `field` to a CSV line as RFC 4180 requires and kappa's reader reads back to the
/// same text: as it is when it can be, else in double quotes with each quote doubled, by the
/// `csv` crate's writer. It is quoted when it holds a comma, a quote, a line break or `#`
/// (a line starting with `#` would read as a comment), when it is empty, or when it starts
/// or ends with whitespace (unquoted fields are trimmed). For other writers of CSV tables:
/// push each text field with this (numbers need no quoting), separated by `,`.
pub fn push_field(line: &mut String, field: &str) {
    let b = field.as_bytes();
    let edge_space = b.first().is_some_and(u8::is_ascii_whitespace)
        || b.last().is_some_and(u8::is_ascii_whitespace);
    let special = b
        .iter()
        .any(|&c| matches!(c, b',' | b'"' | b'\r' | b'\n' | b'#'));
    if !b.is_empty() && !edge_space && !special {
        line.push_str(field);
        return;
    }
    let mut w = ::csv::WriterBuilder::new()
        .has_headers(false)
        .quote_style(if special {
            ::csv::QuoteStyle::Necessary
        } else {
            ::csv::QuoteStyle::Always
        })
        .comment(Some(b'#'))
        .terminator(::csv::Terminator::Any(b'\n'))
        .from_writer(Vec::with_capacity(b.len() + 8));
    // Writing to a Vec cannot fail, and the text is valid UTF-8 with quotes added.
    let encoded = w
        .write_record([b])
        .ok()
        .and_then(|()| w.into_inner().ok())
        .and_then(|v| String::from_utf8(v).ok());
    match encoded {
        Some(mut text) => {
            text.pop();
            line.push_str(&text);
        }
        None => {
            line.push('"');
            line.push_str(&field.replace('"', "\"\""));
            line.push('"');
        }
    }
}

/// Writes one CSV record (the fields joined by `,`, each through [`push_field`], and a line
/// break).
pub fn write_record<W: Write>(w: &mut W, fields: &[&str]) -> std::io::Result<()> {
    let mut line = String::new();
    for (k, f) in fields.iter().enumerate() {
        if k > 0 {
            line.push(',');
        }
        push_field(&mut line, f);
    }
    line.push('\n');
    w.write_all(line.as_bytes())
}

/// A header comment's value read back: a value in double quotes (as [`push_field`] writes
/// one) is unquoted; any other text is taken as it is.
fn comment_value(v: &str) -> String {
    let b = v.as_bytes();
    if b.first() == Some(&b'"') {
        let mut out = None;
        let ok = for_each_field(
            b,
            0,
            |_, f| {
                out = Some(String::from_utf8_lossy(f).into_owned());
                Ok(())
            },
            |_, _| InputError::new(InputErrorKind::Malformed, "", 0, None, "", ""),
        );
        if ok.is_ok_and(|n| n == 1)
            && let Some(o) = out
        {
            return o;
        }
    }
    v.to_string()
}

/// Output columns of one chunk.
struct Cols<'a> {
    offsets: &'a mut [i64],
    pos: &'a mut [[f64; 3]],
    vel: Option<&'a mut [[f64; 3]]>,
    acc: Option<&'a mut [[f64; 3]]>,
    lines: &'a mut [u32],
    objects: Option<&'a mut [u32]>,
}

/// Everything a chunk parser needs to know.
struct Plan<'p> {
    path: &'p Path,
    delim: u8,
    columns: Vec<ColumnSpec>,
    /// Nanoseconds per unit of the `t` column (1e9 for seconds).
    time_unit_ns: i64,
    /// For `epoch` columns: the origin and scale all rows must share.
    epoch_origin: Option<Epoch>,
    /// For a `frame` column: the first row's frame, which all rows must share.
    first_frame: Option<Vec<u8>>,
}

struct ChunkOut {
    filled: usize,
    /// Times and epochs rounded to the nanosecond.
    rounding: RoundingTally,
    /// Local object names, in order of first appearance in the chunk.
    names: Vec<Vec<u8>>,
}

impl Plan<'_> {
    fn field_error(
        &self,
        kind: InputErrorKind,
        line: usize,
        idx: usize,
        text: &[u8],
        expected: &str,
    ) -> InputError {
        InputError::new(
            kind,
            self.path,
            line,
            Some(Column::Field {
                number: idx + 1,
                name: self.columns[idx].name.clone(),
            }),
            String::from_utf8_lossy(text),
            expected,
        )
    }

    /// The error for a badly quoted field `idx` of `line`.
    fn quote_error(
        &self,
        line_no: usize,
        idx: usize,
        line: &[u8],
        problem: QuoteProblem,
    ) -> InputError {
        InputError::new(
            InputErrorKind::Malformed,
            self.path,
            line_no,
            self.columns.get(idx).map(|c| Column::Field {
                number: idx + 1,
                name: c.name.clone(),
            }),
            String::from_utf8_lossy(line),
            problem.expected(),
        )
    }

    /// Reads field `idx` (already split off and trimmed) of line `line` into `row`.
    fn field(
        &self,
        idx: usize,
        field: &[u8],
        line: usize,
        row: &mut Row,
        names: &mut Names,
    ) -> Result<(), InputError> {
        let spec = &self.columns[idx];
        match spec.role {
            Role::State(k) => {
                let v: f64 = fast_float2::parse(field).map_err(|_| {
                    self.field_error(
                        InputErrorKind::Malformed,
                        line,
                        idx,
                        field,
                        "a decimal number",
                    )
                })?;
                if !v.is_finite() {
                    return Err(self.field_error(
                        InputErrorKind::NonFinite,
                        line,
                        idx,
                        field,
                        "a finite number",
                    ));
                }
                row.state[k] = v * spec.scale;
            }
            Role::T => {
                let parsed = time::parse_time_prefix(field, self.time_unit_ns)
                    .filter(|d| d.used == field.len());
                row.t_ns = match parsed {
                    Some(d) => {
                        row.rounded |= d.rounded;
                        d.ns
                    }
                    None => {
                        let lower = String::from_utf8_lossy(field).to_ascii_lowercase();
                        let kind = if lower.contains("nan") || lower.contains("inf") {
                            InputErrorKind::NonFinite
                        } else {
                            InputErrorKind::Malformed
                        };
                        return Err(self.field_error(
                            kind,
                            line,
                            idx,
                            field,
                            "a time in seconds (a finite decimal number)",
                        ));
                    }
                };
            }
            Role::Epoch => {
                let text = std::str::from_utf8(field).unwrap_or("");
                // The origin is the first data row's epoch, so every data row has one; a
                // row seen without it is refused rather than trusted.
                let Some(origin) = self.epoch_origin else {
                    return Err(self.field_error(
                        InputErrorKind::Malformed,
                        line,
                        idx,
                        field,
                        EPOCH_EXPECTED,
                    ));
                };
                let parsed = time::parse_scaled_epoch(text).ok_or_else(|| {
                    leap_hint(self.field_error(
                        InputErrorKind::Malformed,
                        line,
                        idx,
                        field,
                        EPOCH_EXPECTED,
                    ))
                })?;
                let (e, declared) = (parsed.epoch, parsed.scale);
                row.rounded |= parsed.rounded;
                if declared != origin.time_scale {
                    return Err(self.field_error(
                        InputErrorKind::Mixed,
                        line,
                        idx,
                        field,
                        &format!(
                            "the time scale of the first row ({})",
                            time::scale_name(origin.time_scale)
                        ),
                    ));
                }
                row.t_ns = time::offset_ns(origin, e).ok_or_else(|| {
                    self.field_error(
                        InputErrorKind::Malformed,
                        line,
                        idx,
                        field,
                        "an epoch within 292 years of the first row",
                    )
                })?;
            }
            Role::Frame => {
                if self.first_frame.as_deref() != Some(field) {
                    return Err(self.field_error(
                        InputErrorKind::Mixed,
                        line,
                        idx,
                        field,
                        &format!(
                            "the frame of the first row ({}); write one frame per file",
                            String::from_utf8_lossy(self.first_frame.as_deref().unwrap_or(b""))
                        ),
                    ));
                }
            }
            Role::Object => row.object = names.id(field),
        }
        Ok(())
    }

    /// The fast path: one row read straight from the bytes in a single pass, each number by a
    /// prefix parse that must stop exactly at the delimiter (or at the line's end, for the
    /// last field). Returns the bytes used, newline included, or `None` to hand the line to
    /// the general path, which alone reports errors and handles comments, blank lines,
    /// padding, quotes and field-count mistakes. A row it accepts is one the general path
    /// reads to the same values (the same parsers on the same field text).
    #[inline]
    fn fast_row(&self, rest: &[u8], row: &mut Row, names: &mut Names) -> Option<usize> {
        let ncols = self.columns.len();
        // Comments and blank or padded lines are the general path's.
        if rest
            .first()
            .is_none_or(|&c| c == b'#' || c.is_ascii_whitespace())
        {
            return None;
        }
        let mut p = 0usize;
        for (idx, spec) in self.columns.iter().enumerate() {
            let here = &rest[p..];
            let used = match spec.role {
                Role::State(k) => {
                    let (v, used) = fast_float2::parse_partial::<f64, _>(here).ok()?;
                    if used == 0 || !v.is_finite() {
                        return None;
                    }
                    row.state[k] = v * spec.scale;
                    used
                }
                Role::T => {
                    let d = time::parse_time_prefix(here, self.time_unit_ns)?;
                    row.t_ns = d.ns;
                    row.rounded |= d.rounded;
                    d.used
                }
                Role::Epoch | Role::Frame | Role::Object => {
                    let mut end = memchr::memchr2(self.delim, b'\n', here).unwrap_or(here.len());
                    if idx + 1 == ncols && end > 0 && here[end - 1] == b'\r' {
                        end -= 1;
                    }
                    let text = &here[..end];
                    if text.is_empty()
                        || text[0].is_ascii_whitespace()
                        || text[end - 1].is_ascii_whitespace()
                        || text[0] == b'"'
                    {
                        return None;
                    }
                    self.field(idx, text, 0, row, names).ok()?;
                    end
                }
            };
            p += used;
            if idx + 1 < ncols {
                if rest.get(p) != Some(&self.delim) {
                    return None;
                }
                p += 1;
            }
        }
        if p > MAX_LINE_BYTES {
            return None;
        }
        match rest.get(p) {
            None => Some(p),
            Some(b'\n') => Some(p + 1),
            Some(b'\r') => match rest.get(p + 1) {
                None => Some(p + 1),
                Some(b'\n') => Some(p + 2),
                Some(_) => None,
            },
            Some(_) => None,
        }
    }

    fn parse_chunk(
        &self,
        data: &[u8],
        first_line: usize,
        cols: Cols<'_>,
    ) -> Result<ChunkOut, InputError> {
        let Cols {
            offsets,
            pos,
            mut vel,
            mut acc,
            lines,
            mut objects,
        } = cols;
        let mut names = Names::default();
        let mut rounding = RoundingTally::default();
        let mut n = 0usize;
        let mut line_no = first_line;
        let mut rest = data;
        let ncols = self.columns.len();
        while !rest.is_empty() {
            let this_line = line_no;
            line_no += 1;
            let mut row = Row::default();
            if let Some(used) = self.fast_row(rest, &mut row, &mut names) {
                rest = &rest[used..];
            } else {
                let (mut line, next, had_newline) = match memchr::memchr(b'\n', rest) {
                    Some(p) => (&rest[..p], &rest[p + 1..], true),
                    None => (rest, &b""[..], false),
                };
                rest = next;
                if let Some(b'\r') = line.last() {
                    line = &line[..line.len() - 1];
                }
                if line.len() > MAX_LINE_BYTES {
                    return Err(too_long(self.path, this_line, line));
                }
                let first = line.iter().position(|c| !c.is_ascii_whitespace());
                let Some(first) = first else { continue };
                if line[first] == b'#' {
                    continue;
                }
                row = Row::default();
                let count = for_each_field(
                    line,
                    self.delim,
                    |idx, field| {
                        if idx >= ncols {
                            return Ok(());
                        }
                        self.field(idx, field, this_line, &mut row, &mut names)
                    },
                    |idx, problem| self.quote_error(this_line, idx, line, problem),
                )?;
                if count != ncols {
                    let kind = if !had_newline && count < ncols {
                        InputErrorKind::Truncated
                    } else {
                        InputErrorKind::FieldCount
                    };
                    let mut e = InputError::new(
                        kind,
                        self.path,
                        this_line,
                        None,
                        String::from_utf8_lossy(line),
                        format!("{ncols} fields as in the header, found {count}"),
                    );
                    if kind == InputErrorKind::Truncated {
                        e = e.with_hint(
                            "the last line is incomplete; the file may have been cut short",
                        );
                    }
                    return Err(e);
                }
            }
            let state = &row.state;
            offsets[n] = row.t_ns;
            pos[n] = [state[0], state[1], state[2]];
            if let Some(v) = vel.as_deref_mut() {
                v[n] = [state[3], state[4], state[5]];
            }
            if let Some(a) = acc.as_deref_mut() {
                a[n] = [state[6], state[7], state[8]];
            }
            lines[n] = this_line as u32;
            if let Some(o) = objects.as_deref_mut() {
                o[n] = row.object;
            }
            if row.rounded {
                rounding.note(this_line);
            }
            n += 1;
        }
        Ok(ChunkOut {
            filled: n,
            rounding,
            names: names.list,
        })
    }
}

/// One row's values as read.
#[derive(Default)]
struct Row {
    state: [f64; 9],
    t_ns: i64,
    object: u32,
    /// The time or epoch was rounded to the nanosecond.
    rounded: bool,
}

/// The error for a line longer than [`MAX_LINE_BYTES`].
fn too_long(path: &Path, line_no: usize, line: &[u8]) -> InputError {
    let shown = String::from_utf8_lossy(&line[..line.len().min(80)]).into_owned();
    InputError::new(
        InputErrorKind::Malformed,
        path,
        line_no,
        None,
        shown,
        format!(
            "a line of at most {MAX_LINE_BYTES} bytes; this one has {}",
            line.len()
        ),
    )
    .with_hint("is this a CSV ephemeris? a row holds a time and a few numbers")
}

/// A chunk's object names, in order of first appearance, with the last one cached (rows of
/// one object usually come together).
#[derive(Default)]
struct Names {
    list: Vec<Vec<u8>>,
    last: Option<u32>,
}

impl Names {
    #[inline]
    fn id(&mut self, name: &[u8]) -> u32 {
        if let Some(id) = self.last.filter(|&id| self.list[id as usize] == name) {
            return id;
        }
        let id = match self.list.iter().position(|nm| nm == name) {
            Some(p) => p as u32,
            None => {
                self.list.push(name.to_vec());
                (self.list.len() - 1) as u32
            }
        };
        self.last = Some(id);
        id
    }
}

/// Reads a CSV ephemeris from bytes.
pub fn read(path: &Path, bytes: &[u8], options: &ReadOptions) -> Result<Loaded, IngestError> {
    let bytes = bytes.strip_prefix(&[0xEF, 0xBB, 0xBF][..]).unwrap_or(bytes);
    let delim = options.delimiter;
    // 1. Comments and header.
    let mut meta = HeaderMeta::default();
    let mut line_no = 0usize;
    let mut pos = 0usize;
    let mut header: Option<(&[u8], usize)> = None;
    let mut rounding = RoundingTally::default();
    while pos < bytes.len() {
        let end = memchr::memchr(b'\n', &bytes[pos..]).map_or(bytes.len(), |p| pos + p);
        let line = &bytes[pos..end];
        pos = (end + 1).min(bytes.len());
        line_no += 1;
        if line.strip_suffix(b"\r").unwrap_or(line).len() > MAX_LINE_BYTES {
            return Err(too_long(path, line_no, line).into());
        }
        let t = trim_ascii(line);
        if t.is_empty() {
            continue;
        }
        if t[0] == b'#' {
            let text = String::from_utf8_lossy(&t[1..]).trim().to_string();
            if let Some((k, v)) = text.split_once(':') {
                let v = v.trim().to_string();
                match k.trim().to_ascii_lowercase().as_str() {
                    "epoch" => {
                        let e = time::parse_scaled_epoch(&v).ok_or_else(|| {
                            InputError::new(
                                InputErrorKind::Malformed,
                                path,
                                line_no,
                                Some(Column::At {
                                    column: 1,
                                    name: "# epoch".into(),
                                }),
                                &v,
                                "an ISO 8601 epoch with a time scale, e.g. 2024-03-01T00:00:00 UTC",
                            )
                        })?;
                        if e.rounded {
                            rounding.note(line_no);
                        }
                        meta.epoch = Some((e.epoch, e.scale, line_no));
                    }
                    "frame" => meta.frame = Some((comment_value(&v), line_no)),
                    "center" | "centre" => meta.center = Some((comment_value(&v), line_no)),
                    "object" => meta.object = Some(comment_value(&v)),
                    _ => {}
                }
            }
            if let Some(c) = text
                .strip_prefix("comment ")
                .or(text.strip_prefix("comment"))
            {
                meta.comments.push(c.to_string());
            }
            continue;
        }
        header = Some((line, line_no));
        break;
    }
    let Some((header_line, header_no)) = header else {
        return Err(InputError::new(
            InputErrorKind::Empty,
            path,
            line_no,
            None,
            "",
            "a header row naming the columns (t or epoch, x, y, z, ...)",
        )
        .into());
    };
    let header_line = header_line.strip_suffix(b"\r").unwrap_or(header_line);
    let header_text = String::from_utf8_lossy(header_line);
    let header_text = header_text.as_ref();
    let mut raw_names = Vec::new();
    for_each_field(
        header_line,
        delim,
        |_, f| {
            raw_names.push(String::from_utf8_lossy(f).into_owned());
            Ok(())
        },
        |idx, problem| {
            InputError::new(
                InputErrorKind::Malformed,
                path,
                header_no,
                Some(Column::Field {
                    number: idx + 1,
                    name: "header".into(),
                }),
                header_text,
                problem.expected(),
            )
        },
    )?;
    let mut columns = Vec::new();
    for (i, raw) in raw_names.iter().enumerate() {
        let spec = column_spec(raw, i + 1, path, header_no).map_err(|e| {
            if raw.trim().parse::<f64>().is_ok() {
                InputError::new(
                    InputErrorKind::MissingColumn,
                    path,
                    header_no,
                    None,
                    header_text,
                    format!("a header row naming the columns ({KNOWN})"),
                )
            } else {
                e
            }
        })?;
        if let Some(prev) = columns
            .iter()
            .position(|c: &ColumnSpec| c.role == spec.role)
        {
            return Err(InputError::new(
                InputErrorKind::UnknownColumn,
                path,
                header_no,
                Some(Column::Field {
                    number: i + 1,
                    name: spec.name.clone(),
                }),
                &spec.name,
                format!("each column once (it repeats column {})", prev + 1),
            )
            .into());
        }
        columns.push(spec);
    }
    let has = |r: Role| columns.iter().any(|c| c.role == r);
    let group = |g: usize| (0..3).filter(|&k| has(Role::State(3 * g + k))).count();
    for (g, what) in [(0, "x, y, z"), (1, "vx, vy, vz"), (2, "ax, ay, az")] {
        let n = group(g);
        if (g == 0 && n < 3) || (g > 0 && n != 0 && n != 3) {
            let missing: Vec<&str> = (0..3)
                .filter(|&k| !has(Role::State(3 * g + k)))
                .map(|k| STATE_NAMES[3 * g + k])
                .collect();
            return Err(InputError::new(
                InputErrorKind::MissingColumn,
                path,
                header_no,
                None,
                header_text,
                format!("columns {what} (missing: {})", missing.join(", ")),
            )
            .into());
        }
    }
    let (has_t, has_epoch) = (has(Role::T), has(Role::Epoch));
    if has_t == has_epoch {
        return Err(InputError::new(
            if has_t {
                InputErrorKind::UnknownColumn
            } else {
                InputErrorKind::MissingColumn
            },
            path,
            header_no,
            None,
            header_text,
            "exactly one time column: `t` (seconds) or `epoch` (ISO 8601 with a time scale)",
        )
        .into());
    }
    let has_vel = group(1) == 3;
    let has_acc = group(2) == 3;
    let time_idx = columns
        .iter()
        .position(|c| matches!(c.role, Role::T | Role::Epoch))
        .unwrap();
    let time_column = Column::Field {
        number: time_idx + 1,
        name: columns[time_idx].name.clone(),
    };

    // 2. Time origin.
    let data = &bytes[pos.min(bytes.len())..];
    let data_first_line = header_no + 1;
    let epoch_origin = if has_epoch {
        first_epoch(path, data, data_first_line, delim, time_idx, &columns)?
    } else {
        None
    };
    let frame_idx = columns.iter().position(|c| c.role == Role::Frame);
    let first_frame = match frame_idx {
        Some(k) => first_field(path, data, data_first_line, delim, k, &columns)?,
        None => None,
    };
    // The origin of `t`: the epoch option, else `# epoch:`, else J2000 TT. An origin inside
    // a UTC leap second is held as the UTC second before it, one second earlier, and every
    // `t` is moved by that second (see `time::origin_in`).
    let mut t_shift_ns = 0i64;
    let origin = if has_epoch {
        epoch_origin
    } else {
        let (instant, scale) = match (options.epoch, meta.epoch) {
            (Some(e), _) => (e, e.time_scale),
            (None, Some((e, scale, _))) => (e, scale),
            (None, None) => {
                let e = Epoch::from_gregorian(2000, 1, 1, 12, 0, 0, 0, TimeScale::TT);
                (e, TimeScale::TT)
            }
        };
        let (o, shift) = time::origin_in(instant, scale);
        t_shift_ns = shift;
        Some(o)
    };

    let has_object = has(Role::Object);
    let plan = Plan {
        path,
        delim,
        time_unit_ns: (columns[time_idx].scale * 1e9).round() as i64,
        columns,
        epoch_origin,
        first_frame: first_frame.as_ref().map(|(f, _)| f.clone()),
    };

    // 3. Split into chunks at line boundaries and parse in parallel.
    let threads = rayon::current_num_threads().max(1);
    let nchunks = if data.len() > (1 << 20) {
        threads * 4
    } else {
        1
    };
    let mut bounds = vec![0usize];
    for k in 1..nchunks {
        let target = data.len() * k / nchunks;
        let last = *bounds.last().unwrap();
        if target <= last {
            continue;
        }
        match memchr::memchr(b'\n', &data[target..]) {
            Some(p) => {
                let b = target + p + 1;
                if b > last && b < data.len() {
                    bounds.push(b);
                }
            }
            None => break,
        }
    }
    bounds.push(data.len());
    let pieces: Vec<&[u8]> = bounds.windows(2).map(|w| &data[w[0]..w[1]]).collect();
    let newline_counts: Vec<usize> = pieces
        .par_iter()
        .map(|p| memchr::memchr_iter(b'\n', p).count())
        .collect();
    let caps: Vec<usize> = pieces
        .iter()
        .zip(&newline_counts)
        .map(|(p, &c)| c + usize::from(!p.is_empty() && *p.last().unwrap() != b'\n'))
        .collect();
    let total: usize = caps.iter().sum();
    let mut first_lines = Vec::with_capacity(pieces.len());
    let mut acc_line = data_first_line;
    for &c in &newline_counts {
        first_lines.push(acc_line);
        acc_line += c;
    }

    let mut offsets = vec![0i64; total];
    let mut positions = vec![[0.0f64; 3]; total];
    let mut velocities = if has_vel {
        vec![[0.0f64; 3]; total]
    } else {
        Vec::new()
    };
    let mut accelerations = if has_acc {
        vec![[0.0f64; 3]; total]
    } else {
        Vec::new()
    };
    let mut lines = vec![0u32; total];
    let mut objects = if has_object {
        vec![0u32; total]
    } else {
        Vec::new()
    };

    let outs: Vec<Result<ChunkOut, InputError>> = {
        let mut jobs = Vec::with_capacity(pieces.len());
        let (mut o, mut p, mut v, mut a, mut l, mut ob) = (
            &mut offsets[..],
            &mut positions[..],
            &mut velocities[..],
            &mut accelerations[..],
            &mut lines[..],
            &mut objects[..],
        );
        for (i, &cap) in caps.iter().enumerate() {
            let (o1, o2) = o.split_at_mut(cap);
            let (p1, p2) = p.split_at_mut(cap);
            let (l1, l2) = l.split_at_mut(cap);
            let (v1, v2) = if has_vel {
                v.split_at_mut(cap)
            } else {
                (&mut [][..], v)
            };
            let (a1, a2) = if has_acc {
                a.split_at_mut(cap)
            } else {
                (&mut [][..], a)
            };
            let (ob1, ob2) = if has_object {
                ob.split_at_mut(cap)
            } else {
                (&mut [][..], ob)
            };
            jobs.push((
                pieces[i],
                first_lines[i],
                Cols {
                    offsets: o1,
                    pos: p1,
                    vel: has_vel.then_some(v1),
                    acc: has_acc.then_some(a1),
                    lines: l1,
                    objects: has_object.then_some(ob1),
                },
            ));
            (o, p, l, v, a, ob) = (o2, p2, l2, v2, a2, ob2);
        }
        jobs.into_par_iter()
            .map(|(piece, first, cols)| plan.parse_chunk(piece, first, cols))
            .collect()
    };
    let mut chunk_outs = Vec::with_capacity(outs.len());
    for o in outs {
        let o = o?;
        rounding.merge(o.rounding);
        chunk_outs.push(o);
    }

    // 4. Compact the chunks and map local object ids to global ones.
    let mut global_names: Vec<Vec<u8>> = Vec::new();
    let mut name_index: HashMap<Vec<u8>, u32> = HashMap::new();
    let mut write = 0usize;
    let mut read_base = 0usize;
    for (out, &cap) in chunk_outs.iter().zip(&caps) {
        let map: Vec<u32> = out
            .names
            .iter()
            .map(|nm| {
                *name_index.entry(nm.clone()).or_insert_with(|| {
                    global_names.push(nm.clone());
                    (global_names.len() - 1) as u32
                })
            })
            .collect();
        let src = read_base..read_base + out.filled;
        if write != read_base {
            offsets.copy_within(src.clone(), write);
            positions.copy_within(src.clone(), write);
            lines.copy_within(src.clone(), write);
            if has_vel {
                velocities.copy_within(src.clone(), write);
            }
            if has_acc {
                accelerations.copy_within(src.clone(), write);
            }
            if has_object {
                objects.copy_within(src.clone(), write);
            }
        }
        if has_object {
            for id in &mut objects[write..write + out.filled] {
                *id = map[*id as usize];
            }
        }
        write += out.filled;
        read_base += cap;
    }
    offsets.truncate(write);
    if t_shift_ns != 0 {
        for o in &mut offsets {
            *o = o.saturating_add(t_shift_ns);
        }
    }
    positions.truncate(write);
    lines.truncate(write);
    velocities.truncate(write);
    accelerations.truncate(write);
    objects.truncate(write);
    // Plain [f64; 3] arrays come zeroed from calloc (pages are first touched by the parallel
    // parsers, not by a serial memset); they become Vector3 columns in place (same size and
    // alignment, so the collect reuses the allocation).
    let to_vectors =
        |v: Vec<[f64; 3]>| -> Vec<Vector3<f64>> { v.into_iter().map(Vector3::from).collect() };
    let positions = to_vectors(positions);
    let velocities = to_vectors(velocities);
    let accelerations = to_vectors(accelerations);
    if write == 0 {
        return Err(InputError::new(
            InputErrorKind::Empty,
            path,
            header_no,
            None,
            header_text,
            "at least one data row after the header",
        )
        .into());
    }

    let origin = origin.expect("origin set");
    let column_frame = first_frame.map(|(f, line)| {
        let k = frame_idx.expect("a frame column");
        (
            String::from_utf8_lossy(&f).into_owned(),
            line,
            Column::Field {
                number: k + 1,
                name: plan.columns[k].name.clone(),
            },
        )
    });
    let frame = frame_of(
        path,
        column_frame,
        meta.frame.as_ref(),
        options.frame.as_deref(),
    )?;
    let center = match (&meta.center, &options.center) {
        (Some((c, line)), Some(o)) if !c.trim().eq_ignore_ascii_case(o.trim()) => {
            return Err(InputError::new(
                InputErrorKind::Mixed,
                path,
                *line,
                Some(Column::At {
                    column: 1,
                    name: "# center".into(),
                }),
                c,
                format!(
                    "the centre given as an option ({o}), which names the centre of a file that declares none"
                ),
            )
            .with_hint("drop the centre option (--center), or correct the file's `# center:`")
            .into());
        }
        (Some((c, _)), _) => c.clone(),
        (None, Some(o)) => o.clone(),
        (None, None) => "EARTH".to_string(),
    };
    let default_object = meta.object.clone().unwrap_or_else(|| {
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "object".into())
    });
    let make = |object: String, segment: usize| {
        let mut e = Ephemeris::new(
            object,
            frame.clone(),
            center.clone(),
            origin,
            Source {
                path: path.to_path_buf(),
                format: Format::Csv,
                segment,
                time_column: Some(time_column.clone()),
            },
        );
        e.native_time = has_t;
        e.comments = meta.comments.clone();
        e
    };
    let mut ephemerides = Vec::new();
    if !has_object || global_names.len() == 1 {
        let object = if has_object {
            String::from_utf8_lossy(&global_names[0]).into_owned()
        } else {
            default_object
        };
        let mut e = make(object, 0);
        e.offsets_ns = offsets;
        e.positions = positions;
        e.velocities = has_vel.then_some(velocities);
        e.accelerations = has_acc.then_some(accelerations);
        e.lines = lines;
        ephemerides.push(e);
    } else {
        for (g, nm) in global_names.iter().enumerate() {
            let mut e = make(String::from_utf8_lossy(nm).into_owned(), g);
            for i in (0..write).filter(|&i| objects[i] as usize == g) {
                e.push(
                    offsets[i],
                    positions[i],
                    has_vel.then(|| velocities[i]),
                    has_acc.then(|| accelerations[i]),
                    lines[i] as usize,
                );
            }
            ephemerides.push(e);
        }
    }
    if has_epoch {
        for e in &mut ephemerides {
            e.rebase_to_first();
        }
    }
    let mut warnings = Vec::new();
    warnings.extend(rounding.warning(path));
    if frame.kind == super::FrameKind::Unknown {
        warnings.push(format!(
            "{}: no frame declared (add `# frame: NAME` or pass --frame); later stages treat it as inertial",
            path.display()
        ));
    }
    Ok(Loaded {
        format: Format::Csv,
        ephemerides,
        warnings,
    })
}

/// The frame of a CSV file: its declaration (a `frame` column, `# frame:`), else the
/// option (`--frame`), else unspecified. Declarations that disagree, or an option that
/// disagrees with the declaration, are refused: one of the two is wrong and kappa cannot tell
/// which. The name must be one kappa understands ([`Frame::parse`]).
fn frame_of(
    path: &Path,
    column: Option<(String, usize, Column)>,
    comment: Option<&(String, usize)>,
    option: Option<&str>,
) -> Result<Frame, InputError> {
    let comment_column = || Column::At {
        column: 1,
        name: "# frame".into(),
    };
    let declared = match (column, comment) {
        (Some((name, line, col)), Some((other, other_line))) => {
            if !name.trim().eq_ignore_ascii_case(other.trim()) {
                return Err(InputError::new(
                    InputErrorKind::Mixed,
                    path,
                    line,
                    Some(col),
                    &name,
                    format!("the frame that `# frame:` declares at line {other_line} ({other})"),
                ));
            }
            Some((name, line, col))
        }
        (Some(c), None) => Some(c),
        (None, Some((name, line))) => Some((name.clone(), *line, comment_column())),
        (None, None) => None,
    };
    match (declared, option) {
        (Some((name, line, col)), Some(o)) if !o.trim().eq_ignore_ascii_case(name.trim()) => {
            Err(InputError::new(
                InputErrorKind::Mixed,
                path,
                line,
                Some(col),
                &name,
                format!(
                    "the frame given as an option ({o}), which names the frame of a file that declares none"
                ),
            )
            .with_hint("drop the frame option (--frame), or correct the file's declaration"))
        }
        (Some((name, line, col)), _) => {
            Frame::parse(&name).map_err(|r| r.at(path, line, Some(col), &name))
        }
        (None, Some(o)) => Frame::parse(o).map_err(|r| {
            r.at(
                path,
                0,
                Some(Column::At {
                    column: 0,
                    name: "frame option (--frame)".into(),
                }),
                o,
            )
        }),
        (None, None) => Ok(Frame::unspecified()),
    }
}

/// Field `k` of the first data row and the row's line, or `None` without data rows.
fn first_field(
    path: &Path,
    data: &[u8],
    first_line: usize,
    delim: u8,
    k: usize,
    columns: &[ColumnSpec],
) -> Result<Option<(Vec<u8>, usize)>, InputError> {
    for (n, line) in data.split(|&c| c == b'\n').enumerate() {
        let line_no = first_line + n;
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        if line.len() > MAX_LINE_BYTES {
            return Err(too_long(path, line_no, line));
        }
        let t = trim_ascii(line);
        if t.is_empty() || t[0] == b'#' {
            continue;
        }
        let mut found = None;
        for_each_field(
            line,
            delim,
            |idx, field| {
                if idx == k {
                    found = Some(field.to_vec());
                }
                Ok(())
            },
            |idx, problem| {
                InputError::new(
                    InputErrorKind::Malformed,
                    path,
                    line_no,
                    columns.get(idx).map(|c| Column::Field {
                        number: idx + 1,
                        name: c.name.clone(),
                    }),
                    String::from_utf8_lossy(line),
                    problem.expected(),
                )
            },
        )?;
        return Ok(found.map(|f| (f, line_no)));
    }
    Ok(None)
}

/// The origin of an `epoch` column: the first data row's epoch, in the scale it names (for a
/// first row inside a UTC leap second, the UTC second before it: `time::origin_in`).
fn first_epoch(
    path: &Path,
    data: &[u8],
    first_line: usize,
    delim: u8,
    time_idx: usize,
    columns: &[ColumnSpec],
) -> Result<Option<Epoch>, InputError> {
    let Some((field, line)) = first_field(path, data, first_line, delim, time_idx, columns)? else {
        return Ok(None);
    };
    let text = String::from_utf8_lossy(&field);
    time::parse_scaled_epoch(&text)
        .map(|p| Some(time::origin_in(p.epoch, p.scale).0))
        .ok_or_else(|| {
            leap_hint(InputError::new(
                InputErrorKind::Malformed,
                path,
                line,
                Some(Column::Field {
                    number: time_idx + 1,
                    name: columns[time_idx].name.clone(),
                }),
                text,
                EPOCH_EXPECTED,
            ))
        })
}

/// A header comment value as written: as it is, or in quotes ([`push_field`]) when it
/// starts or ends with whitespace or starts with a quote (the reader trims comment values and
/// unquotes a quoted one); a line break cannot be written in a one-line comment.
pub fn header_value(what: &str, value: &str, path: &Path) -> Result<String, OutputError> {
    if value.contains(['\n', '\r']) {
        return Err(OutputError::Unrepresentable {
            path: path.to_path_buf(),
            format: "csv".into(),
            reason: format!(
                "the {what} {value:?} holds a line break, which a CSV header comment cannot"
            ),
        });
    }
    let b = value.as_bytes();
    if b.is_empty()
        || b[0] == b'"'
        || b[0].is_ascii_whitespace()
        || b[b.len() - 1].is_ascii_whitespace()
    {
        let mut out = String::new();
        let mut w = ::csv::WriterBuilder::new()
            .has_headers(false)
            .quote_style(::csv::QuoteStyle::Always)
            .terminator(::csv::Terminator::Any(b'\n'))
            .from_writer(Vec::new());
        let io = |e: ::csv::Error| OutputError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        };
        w.write_record([b]).map_err(io)?;
        let bytes = w.into_inner().map_err(|e| OutputError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e.to_string()),
        })?;
        out.push_str(String::from_utf8_lossy(&bytes).trim_end_matches('\n'));
        return Ok(out);
    }
    Ok(value.to_string())
}

/// Writes ephemerides as kappa CSV: `# object/frame/center/epoch` comments, a `t` column
/// (exact decimal seconds from `# epoch`), positions, and velocities and accelerations when
/// every ephemeris has them; an `object` column when there are several objects. Floats are
/// written in their shortest form that reads back to the same `f64`; object names are
/// quoted as RFC 4180 needs ([`push_field`]). A name (object, frame, centre) with a line
/// break is refused; a comment with line breaks is written as one `# comment` line each.
pub fn write<W: Write>(
    out: &mut W,
    ephemerides: &[Ephemeris],
    path: &Path,
) -> Result<(), OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let first = ephemerides
        .first()
        .ok_or_else(|| OutputError::Unrepresentable {
            path: path.to_path_buf(),
            format: "csv".into(),
            reason: "no ephemeris to write".into(),
        })?;
    for e in ephemerides {
        if e.time_scale() != first.time_scale()
            || e.frame.name != first.frame.name
            || e.center != first.center
        {
            return Err(OutputError::Unrepresentable {
                path: path.to_path_buf(),
                format: "csv".into(),
                reason: format!(
                    "objects {} and {} differ in frame, centre or time scale; write them to separate files",
                    first.object, e.object
                ),
            });
        }
    }
    let origin = ephemerides
        .iter()
        .map(|e| e.origin)
        .min_by(|a, b| a.partial_cmp(b).unwrap())
        .unwrap();
    let scale = first.time_scale();
    let multi = ephemerides.len() > 1;
    let has_vel = ephemerides.iter().all(|e| e.velocities.is_some());
    let has_acc = ephemerides.iter().all(|e| e.accelerations.is_some());
    let frame = header_value("frame name", &first.frame.name, path)?;
    let center = header_value("centre name", &first.center, path)?;
    // Each object's name as its field (or header value), encoded once.
    let mut names = Vec::with_capacity(ephemerides.len());
    for e in ephemerides {
        let checked = header_value("object name", &e.object, path)?;
        names.push(if multi {
            let mut f = String::new();
            push_field(&mut f, &e.object);
            f
        } else {
            checked
        });
    }
    let mut w = std::io::BufWriter::with_capacity(1 << 20, out);
    writeln!(w, "# kappa {} ephemeris", env!("CARGO_PKG_VERSION")).map_err(io)?;
    if !multi {
        writeln!(w, "# object: {}", names[0]).map_err(io)?;
        for c in &first.comments {
            for l in c.split(['\n', '\r']).filter(|l| !l.is_empty()) {
                writeln!(w, "# comment {l}").map_err(io)?;
            }
        }
    }
    if first.frame.kind != super::FrameKind::Unknown || first.frame.name != Frame::UNSPECIFIED {
        writeln!(w, "# frame: {frame}").map_err(io)?;
    }
    writeln!(w, "# center: {center}").map_err(io)?;
    writeln!(
        w,
        "# epoch: {} {}",
        time::format_calendar_in(origin, scale, 3),
        time::scale_name(scale)
    )
    .map_err(io)?;
    let mut header = String::new();
    if multi {
        header.push_str("object,");
    }
    header.push_str("t,x,y,z");
    if has_vel {
        header.push_str(",vx,vy,vz");
    }
    if has_acc {
        header.push_str(",ax,ay,az");
    }
    writeln!(w, "{header}").map_err(io)?;
    let mut buf = ryu::Buffer::new();
    let mut line = String::with_capacity(256);
    for (e, name) in ephemerides.iter().zip(&names) {
        let shift = time::offset_ns(origin, e.origin).unwrap_or(0);
        for i in 0..e.len() {
            line.clear();
            if multi {
                line.push_str(name);
                line.push(',');
            }
            line.push_str(&format_seconds_ns(e.offsets_ns[i] + shift));
            let mut push3 = |v: &Vector3<f64>, line: &mut String| {
                for k in 0..3 {
                    line.push(',');
                    line.push_str(buf.format(v[k]));
                }
            };
            push3(&e.positions[i], &mut line);
            if has_vel {
                push3(&e.velocities.as_ref().unwrap()[i], &mut line);
            }
            if has_acc {
                push3(&e.accelerations.as_ref().unwrap()[i], &mut line);
            }
            line.push('\n');
            w.write_all(line.as_bytes()).map_err(io)?;
        }
    }
    w.flush().map_err(io)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_str(s: &str) -> Result<Loaded, IngestError> {
        read(Path::new("test.csv"), s.as_bytes(), &ReadOptions::default())
    }

    #[test]
    fn units_and_names() {
        let l = read_str("# epoch: 2024-03-01T00:00:00 UTC\n# frame: EME2000\nT,X_m,y[m],Z (m),VX_m_s,vy[km/s],vz\n0,7000000,0,0,0,7.5,0\n10,7000000,75000,0,0,7.5,0\n").unwrap();
        let e = &l.ephemerides[0];
        assert_eq!(e.positions[1], Vector3::new(7000.0, 75.0, 0.0));
        assert_eq!(
            e.velocities.as_ref().unwrap()[0],
            Vector3::new(0.0, 7.5, 0.0)
        );
        assert_eq!(e.offsets_ns[1], 10_000_000_000);
        assert_eq!(e.frame.kind, super::super::FrameKind::Inertial);
        assert_eq!(e.time_scale(), TimeScale::UTC);
    }

    #[test]
    fn epoch_column_and_objects() {
        let l = read_str("epoch,object,x,y,z\n2024-03-01T12:00:00Z,A,7000,0,0\n2024-03-01T12:00:00Z,B,0,7000,0\n2024-03-01T12:00:10.5Z,A,7000,1,0\n").unwrap();
        assert_eq!(l.ephemerides.len(), 2);
        let a = &l.ephemerides[0];
        assert_eq!(a.object, "A");
        assert_eq!(a.offsets_ns, vec![0, 10_500_000_000]);
        assert_eq!(a.lines, vec![2, 4]);
    }

    #[test]
    fn mixed_time_scales_rejected() {
        let e = read_str(
            "epoch,x,y,z\n2024-03-01T12:00:00 UTC,7000,0,0\n2024-03-01T12:00:10 TAI,7000,1,0\n",
        )
        .unwrap_err();
        let e = e.input().unwrap();
        assert_eq!(e.kind, InputErrorKind::Mixed);
        assert_eq!(e.line, 3);
    }

    #[test]
    fn fields_are_quoted_only_when_needed() {
        let q = |f: &str| {
            let mut s = String::new();
            push_field(&mut s, f);
            s
        };
        assert_eq!(q("SAT1"), "SAT1");
        assert_eq!(q("MGS, \"A\""), "\"MGS, \"\"A\"\"\"");
        assert_eq!(q("#B"), "\"#B\"");
        assert_eq!(q(" C"), "\" C\"");
        assert_eq!(q(""), "\"\"");
        for f in ["SAT1", "MGS, \"A\"", "#B", " C ", "", "\"", "a\"b"] {
            let mut got = Vec::new();
            let n = for_each_field(
                q(f).as_bytes(),
                b',',
                |_, x| {
                    got.push(String::from_utf8(x.to_vec()).unwrap());
                    Ok(())
                },
                |_, p| panic!("{f:?}: {p:?}"),
            )
            .unwrap();
            assert_eq!((n, got[0].as_str()), (1, f));
            assert_eq!(
                comment_value(&header_value("x", f, Path::new("m")).unwrap()),
                f
            );
        }
    }

    #[test]
    fn quoting_errors_are_told_apart() {
        let split = |line: &str| {
            for_each_field(
                line.as_bytes(),
                b',',
                |_, _| Ok(()),
                |idx, p| {
                    InputError::new(
                        InputErrorKind::Malformed,
                        "m",
                        1,
                        None,
                        format!("{idx}"),
                        p.expected(),
                    )
                },
            )
        };
        assert_eq!(split("a, \"b,c\" ,d").unwrap(), 3);
        let e = split("a,\"b").unwrap_err();
        assert!(e.expected.contains("same line") && e.text == "1");
        let e = split("a,\"b\"c,d").unwrap_err();
        assert!(e.expected.contains("two quotes") && e.text == "1");
    }

    #[test]
    fn tab_delimited_fields_keep_their_tabs_apart() {
        let mut got = Vec::new();
        let n = for_each_field(
            b" 1\t\"a\tb\"\t 3 ",
            b'\t',
            |_, x| {
                got.push(x.to_vec());
                Ok(())
            },
            |_, p| panic!("{p:?}"),
        )
        .unwrap();
        assert_eq!(n, 3);
        assert_eq!(got, [b"1".to_vec(), b"a\tb".to_vec(), b"3".to_vec()]);
    }

    #[test]
    fn normalised_units() {
        assert_eq!(normalise_unit("m_s"), "m/s");
        assert_eq!(normalise_unit("m_s2"), "m/s^2");
        assert_eq!(normalise_unit("km/s^2"), "km/s^2");
        assert_eq!(normalise_unit("m"), "m");
    }
}
