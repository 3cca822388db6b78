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

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use hifitime::{Epoch, TimeScale};
use nalgebra::Vector3;
use rayon::prelude::*;

use super::time::{self, format_seconds_ns, parse_seconds_ns, trim_ascii};
use super::{Ephemeris, Format, Frame, Loaded, ReadOptions, Source};
use crate::error::{Column, IngestError, InputError, InputErrorKind, OutputError};

/// What an `epoch` field must be.
const EPOCH_EXPECTED: &str =
    "an ISO 8601 epoch with a time scale, e.g. 2024-03-01T12:00:00.000 UTC or 2024-03-01T12:00:00Z";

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
    let cleaned = raw.trim().trim_matches('"');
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
    epoch: Option<(Epoch, usize)>,
    frame: Option<String>,
    center: Option<String>,
    object: Option<String>,
    comments: Vec<String>,
}

/// Splits a line into fields at `delim`, stripping surrounding quotes.
#[inline]
fn for_each_field(
    line: &[u8],
    delim: u8,
    mut f: impl FnMut(usize, &[u8]) -> Result<(), InputError>,
) -> Result<usize, InputError> {
    let mut idx = 0;
    let mut rest = line;
    loop {
        let (field, next) = match memchr::memchr(delim, rest) {
            Some(p) => (&rest[..p], Some(&rest[p + 1..])),
            None => (rest, None),
        };
        let mut field = field;
        if field.first().is_some_and(|c| c.is_ascii_whitespace())
            || field.last().is_some_and(|c| c.is_ascii_whitespace())
        {
            field = trim_ascii(field);
        }
        if field.len() >= 2 && field[0] == b'"' && field[field.len() - 1] == b'"' {
            field = &field[1..field.len() - 1];
        }
        f(idx, field)?;
        idx += 1;
        match next {
            Some(n) => rest = n,
            None => return Ok(idx),
        }
    }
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
    time_scale_ns: f64,
    /// For `epoch` columns: the origin and scale all rows must share.
    epoch_origin: Option<Epoch>,
    /// For a `frame` column: the first row's frame, which all rows must share.
    first_frame: Option<Vec<u8>>,
}

struct ChunkOut {
    filled: usize,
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

    /// The time field in integer nanoseconds, scaled from the column's unit.
    #[inline]
    fn scaled_ns(&self, ns: i64) -> Option<i64> {
        if self.time_scale_ns == 1.0 {
            return Some(ns);
        }
        let v = ns as f64 * self.time_scale_ns;
        (v.abs() < 9.2e18).then_some(v.round() as i64)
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
                row.t_ns = match parse_seconds_ns(field).and_then(|ns| self.scaled_ns(ns)) {
                    Some(ns) => ns,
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
                let (e, declared) = time::parse_epoch_and_scale(text).ok_or_else(|| {
                    self.field_error(InputErrorKind::Malformed, line, idx, field, EPOCH_EXPECTED)
                })?;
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
                    let (ns, used) = time::parse_seconds_prefix(here)?;
                    row.t_ns = self.scaled_ns(ns)?;
                    used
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
                let first = line.iter().position(|c| !c.is_ascii_whitespace());
                let Some(first) = first else { continue };
                if line[first] == b'#' {
                    continue;
                }
                row = Row::default();
                let count = for_each_field(line, self.delim, |idx, field| {
                    if idx >= ncols {
                        return Ok(());
                    }
                    self.field(idx, field, this_line, &mut row, &mut names)
                })?;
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
            n += 1;
        }
        Ok(ChunkOut {
            filled: n,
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
    while pos < bytes.len() {
        let end = memchr::memchr(b'\n', &bytes[pos..]).map_or(bytes.len(), |p| pos + p);
        let line = &bytes[pos..end];
        pos = (end + 1).min(bytes.len());
        line_no += 1;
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
                        let e = time::parse_epoch_with_scale(&v).ok_or_else(|| {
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
                        meta.epoch = Some((e, line_no));
                    }
                    "frame" => meta.frame = Some(v),
                    "center" | "centre" => meta.center = Some(v),
                    "object" => meta.object = Some(v),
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
    let header_text = String::from_utf8_lossy(header_line);
    let header_text = header_text.trim_end_matches('\r');
    let mut columns = Vec::new();
    for (i, raw) in header_text.split(delim as char).enumerate() {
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
    let first_frame = columns
        .iter()
        .position(|c| c.role == Role::Frame)
        .and_then(|k| first_field(data, delim, k).map(|(f, _)| f));
    let origin = if has_epoch {
        epoch_origin
    } else {
        Some(
            options
                .epoch
                .or(meta.epoch.map(|(e, _)| e))
                .unwrap_or_else(|| Epoch::from_gregorian(2000, 1, 1, 12, 0, 0, 0, TimeScale::TT)),
        )
    };

    let has_object = has(Role::Object);
    let plan = Plan {
        path,
        delim,
        time_scale_ns: columns[time_idx].scale,
        columns,
        epoch_origin,
        first_frame: first_frame.clone(),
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
        chunk_outs.push(o?);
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
    let column_frame = first_frame.map(|f| String::from_utf8_lossy(&f).into_owned());
    let frame = Frame::from_name(
        column_frame
            .as_deref()
            .or(options.frame.as_deref())
            .or(meta.frame.as_deref())
            .unwrap_or("UNSPECIFIED"),
    );
    let center = options
        .center
        .clone()
        .or(meta.center.clone())
        .unwrap_or_else(|| "EARTH".to_string());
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

/// Field `k` of the first data row, and the row's offset (in lines) from the data start.
fn first_field(data: &[u8], delim: u8, k: usize) -> Option<(Vec<u8>, usize)> {
    for (n, line) in data.split(|&c| c == b'\n').enumerate() {
        let t = trim_ascii(line);
        if t.is_empty() || t[0] == b'#' {
            continue;
        }
        let mut found = None;
        let _ = for_each_field(t, delim, |idx, field| {
            if idx == k {
                found = Some(field.to_vec());
            }
            Ok(())
        });
        return found.map(|f| (f, n));
    }
    None
}

/// The epoch of the first data row, which fixes the origin and time scale of an `epoch`
/// column.
fn first_epoch(
    path: &Path,
    data: &[u8],
    first_line: usize,
    delim: u8,
    time_idx: usize,
    columns: &[ColumnSpec],
) -> Result<Option<Epoch>, InputError> {
    let Some((field, k)) = first_field(data, delim, time_idx) else {
        return Ok(None);
    };
    let text = String::from_utf8_lossy(&field);
    time::parse_epoch_with_scale(&text)
        .map(Some)
        .ok_or_else(|| {
            InputError::new(
                InputErrorKind::Malformed,
                path,
                first_line + k,
                Some(Column::Field {
                    number: time_idx + 1,
                    name: columns[time_idx].name.clone(),
                }),
                text,
                EPOCH_EXPECTED,
            )
        })
}

/// Writes ephemerides as kappa CSV: `# object/frame/center/epoch` comments, a `t` column
/// (exact decimal seconds from `# epoch`), positions, and velocities and accelerations when
/// every ephemeris has them; an `object` column when there are several objects. Floats are
/// written in their shortest form that reads back to the same `f64`.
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
    let multi = ephemerides.len() > 1;
    let has_vel = ephemerides.iter().all(|e| e.velocities.is_some());
    let has_acc = ephemerides.iter().all(|e| e.accelerations.is_some());
    let mut w = std::io::BufWriter::with_capacity(1 << 20, out);
    writeln!(w, "# kappa {} ephemeris", env!("CARGO_PKG_VERSION")).map_err(io)?;
    if !multi {
        writeln!(w, "# object: {}", first.object).map_err(io)?;
        for c in &first.comments {
            writeln!(w, "# comment {c}").map_err(io)?;
        }
    }
    writeln!(w, "# frame: {}", first.frame.name).map_err(io)?;
    writeln!(w, "# center: {}", first.center).map_err(io)?;
    writeln!(
        w,
        "# epoch: {} {}",
        time::format_calendar(origin, 3),
        time::scale_name(origin.time_scale)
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
    for e in ephemerides {
        let shift = time::offset_ns(origin, e.origin).unwrap_or(0);
        for i in 0..e.len() {
            line.clear();
            if multi {
                line.push_str(&e.object);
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
    fn normalised_units() {
        assert_eq!(normalise_unit("m_s"), "m/s");
        assert_eq!(normalise_unit("m_s2"), "m/s^2");
        assert_eq!(normalise_unit("km/s^2"), "km/s^2");
        assert_eq!(normalise_unit("m"), "m");
    }
}
