//! The time base of a CSV ephemeris (the epoch of `t = 0`, or the first row's epoch for an
//! `epoch` column) and the first row's frame, read before the rows.

use std::path::Path;

use hifitime::{Epoch, TimeScale};

use super::columns::{ColumnSpec, Layout};
use super::fields::for_each_field;
use super::header::HeaderMeta;
use super::{EPOCH_EXPECTED, MAX_LINE_BYTES, leap_hint, too_long};
use crate::ephemeris::ReadOptions;
use crate::input::{Column, InputError, InputErrorKind};
use crate::time::{self, trim_ascii};

/// What the rows are read against.
#[derive(Debug, Clone)]
pub(super) struct TimeBase {
    /// The ephemeris origin: for `t`, its epoch; for `epoch`, the first row's (`None`
    /// without data rows).
    pub(super) origin: Option<Epoch>,
    /// Whether the origin is an epoch the file or the options gave (not J2000 TT assumed).
    pub(super) origin_stated: bool,
    /// For an `epoch` column: the origin and scale all rows must share.
    pub(super) epoch_origin: Option<Epoch>,
    /// Nanoseconds added to every `t` (an origin inside a UTC leap second is held as the
    /// UTC second before it: `time::origin_in`).
    pub(super) t_shift_ns: i64,
    /// The first data row's `frame` field and its line.
    pub(super) first_frame: Option<(Vec<u8>, usize)>,
}

impl TimeBase {
    /// Reads the first data row's epoch (an `epoch` column) and frame (a `frame` column),
    /// and settles the origin of `t`: the epoch option, else `# epoch:`, else J2000 TT.
    pub(super) fn read(
        path: &Path,
        data: &[u8],
        first_line: usize,
        delim: u8,
        layout: &Layout,
        meta: &HeaderMeta,
        options: &ReadOptions,
    ) -> Result<TimeBase, InputError> {
        let columns = &layout.columns;
        let epoch_origin = if layout.has_epoch {
            first_epoch(path, data, first_line, delim, layout.time_idx, columns)?
        } else {
            None
        };
        let first_frame = match layout.frame_idx {
            Some(k) => first_field(path, data, first_line, delim, k, columns)?,
            None => None,
        };
        let (origin, t_shift_ns) = if layout.has_epoch {
            (epoch_origin, 0)
        } else {
            let (o, shift) = t_origin(meta, options);
            (Some(o), shift)
        };
        let origin_stated = layout.has_epoch || options.epoch.is_some() || meta.epoch.is_some();
        Ok(TimeBase {
            origin,
            origin_stated,
            epoch_origin,
            t_shift_ns,
            first_frame,
        })
    }
}

/// The origin of `t`: the epoch option, else `# epoch:`, else J2000 TT. An origin inside a
/// UTC leap second is held as the UTC second before it, one second earlier, and every `t` is
/// moved by that second (see `time::origin_in`): the origin and that shift, ns.
fn t_origin(meta: &HeaderMeta, options: &ReadOptions) -> (Epoch, i64) {
    let (instant, scale) = match (options.epoch, meta.epoch) {
        (Some(e), _) => (e, e.time_scale),
        (None, Some((e, scale, _))) => (e, scale),
        (None, None) => {
            let e = Epoch::from_gregorian(2000, 1, 1, 12, 0, 0, 0, TimeScale::TT);
            (e, TimeScale::TT)
        }
    };
    time::origin_in(instant, scale)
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
