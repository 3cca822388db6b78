//! The data rows of a CSV ephemeris: the file split at line boundaries, the pieces parsed in
//! parallel straight into preallocated columns (a fast one-pass path per row, and a general
//! path that splits fields and alone reports errors), then compacted into one table.

use std::collections::HashMap;
use std::path::Path;

use hifitime::Epoch;
use nalgebra::Vector3;
use rayon::prelude::*;

use super::columns::{ColumnSpec, Layout, Role};
use super::fields::{QuoteProblem, for_each_field};
use super::{EPOCH_EXPECTED, MAX_LINE_BYTES, leap_hint, too_long};
use crate::input::{Column, InputError, InputErrorKind};
use crate::time::{self, RoundingTally};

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
pub(super) struct Plan<'p> {
    pub(super) path: &'p Path,
    pub(super) delim: u8,
    pub(super) columns: &'p [ColumnSpec],
    /// Nanoseconds per unit of the `t` column (1e9 for seconds).
    pub(super) time_unit_ns: i64,
    /// For `epoch` columns: the origin and scale all rows must share.
    pub(super) epoch_origin: Option<Epoch>,
    /// For a `frame` column: the first row's frame, which all rows must share.
    pub(super) first_frame: Option<Vec<u8>>,
}

/// What one chunk parser found.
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
            Role::State(k) => row.state[k] = self.state_value(idx, field, line)? * spec.scale,
            Role::T => row.t_ns = self.t_value(idx, field, line, &mut row.rounded)?,
            Role::Epoch => row.t_ns = self.epoch_value(idx, field, line, &mut row.rounded)?,
            Role::Frame => self.check_frame(idx, field, line)?,
            Role::Object => row.object = names.id(field),
        }
        Ok(())
    }

    /// A state component: a finite decimal number, in the file's unit.
    fn state_value(&self, idx: usize, field: &[u8], line: usize) -> Result<f64, InputError> {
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
        Ok(v)
    }

    /// A `t` field: exact decimal time units as nanoseconds (`rounded` set when more than
    /// nine decimals of a second were rounded away).
    fn t_value(
        &self,
        idx: usize,
        field: &[u8],
        line: usize,
        rounded: &mut bool,
    ) -> Result<i64, InputError> {
        let parsed =
            time::parse_time_prefix(field, self.time_unit_ns).filter(|d| d.used == field.len());
        match parsed {
            Some(d) => {
                *rounded |= d.rounded;
                Ok(d.ns)
            }
            None => {
                let lower = String::from_utf8_lossy(field).to_ascii_lowercase();
                let kind = if lower.contains("nan") || lower.contains("inf") {
                    InputErrorKind::NonFinite
                } else {
                    InputErrorKind::Malformed
                };
                Err(self.field_error(
                    kind,
                    line,
                    idx,
                    field,
                    "a time in seconds (a finite decimal number)",
                ))
            }
        }
    }

    /// An `epoch` field: nanoseconds from the first row's epoch, in the first row's scale.
    fn epoch_value(
        &self,
        idx: usize,
        field: &[u8],
        line: usize,
        rounded: &mut bool,
    ) -> Result<i64, InputError> {
        let text = std::str::from_utf8(field).unwrap_or("");
        // The origin is the first data row's epoch, so every data row has one; a row seen
        // without it is refused rather than trusted.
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
            leap_hint(self.field_error(InputErrorKind::Malformed, line, idx, field, EPOCH_EXPECTED))
        })?;
        let (e, declared) = (parsed.epoch, parsed.scale);
        *rounded |= parsed.rounded;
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
        time::offset_ns(origin, e).ok_or_else(|| {
            self.field_error(
                InputErrorKind::Malformed,
                line,
                idx,
                field,
                "an epoch within 292 years of the first row",
            )
        })
    }

    /// A `frame` field: the first row's frame again.
    fn check_frame(&self, idx: usize, field: &[u8], line: usize) -> Result<(), InputError> {
        if self.first_frame.as_deref() == Some(field) {
            return Ok(());
        }
        Err(self.field_error(
            InputErrorKind::Mixed,
            line,
            idx,
            field,
            &format!(
                "the frame of the first row ({}); write one frame per file",
                String::from_utf8_lossy(self.first_frame.as_deref().unwrap_or(b""))
            ),
        ))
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

    /// Reads the rows of one chunk (starting at line `first_line`) into its columns.
    fn parse_chunk(
        &self,
        data: &[u8],
        first_line: usize,
        mut cols: Cols<'_>,
    ) -> Result<ChunkOut, InputError> {
        let mut names = Names::default();
        let mut rounding = RoundingTally::default();
        let mut n = 0usize;
        let mut line_no = first_line;
        let mut rest = data;
        while !rest.is_empty() {
            let this_line = line_no;
            line_no += 1;
            let mut row = Row::default();
            if let Some(used) = self.fast_row(rest, &mut row, &mut names) {
                rest = &rest[used..];
            } else {
                let (next, is_row) = self.general_row(rest, this_line, &mut row, &mut names)?;
                rest = next;
                if !is_row {
                    continue;
                }
            }
            cols.put(n, &row, this_line);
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

    /// The general path: the line at the start of `rest` (line `line_no`) split into
    /// trimmed fields and read into `row`. Returns what follows the line and whether the
    /// line held a row (a blank line or a comment does not); every error of a row is
    /// reported here.
    fn general_row<'d>(
        &self,
        rest: &'d [u8],
        line_no: usize,
        row: &mut Row,
        names: &mut Names,
    ) -> Result<(&'d [u8], bool), InputError> {
        let ncols = self.columns.len();
        let (mut line, next, had_newline) = match memchr::memchr(b'\n', rest) {
            Some(p) => (&rest[..p], &rest[p + 1..], true),
            None => (rest, &b""[..], false),
        };
        if let Some(b'\r') = line.last() {
            line = &line[..line.len() - 1];
        }
        if line.len() > MAX_LINE_BYTES {
            return Err(too_long(self.path, line_no, line));
        }
        let first = line.iter().position(|c| !c.is_ascii_whitespace());
        let Some(first) = first else {
            return Ok((next, false));
        };
        if line[first] == b'#' {
            return Ok((next, false));
        }
        *row = Row::default();
        let count = for_each_field(
            line,
            self.delim,
            |idx, field| {
                if idx >= ncols {
                    return Ok(());
                }
                self.field(idx, field, line_no, row, names)
            },
            |idx, problem| self.quote_error(line_no, idx, line, problem),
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
                line_no,
                None,
                String::from_utf8_lossy(line),
                format!("{ncols} fields as in the header, found {count}"),
            );
            if kind == InputErrorKind::Truncated {
                e = e.with_hint("the last line is incomplete; the file may have been cut short");
            }
            return Err(e);
        }
        Ok((next, true))
    }
}

impl Cols<'_> {
    /// Stores `row` (read from line `line`) as the chunk's `n`-th sample.
    #[inline]
    fn put(&mut self, n: usize, row: &Row, line: usize) {
        let state = &row.state;
        self.offsets[n] = row.t_ns;
        self.pos[n] = [state[0], state[1], state[2]];
        if let Some(v) = self.vel.as_deref_mut() {
            v[n] = [state[3], state[4], state[5]];
        }
        if let Some(a) = self.acc.as_deref_mut() {
            a[n] = [state[6], state[7], state[8]];
        }
        self.lines[n] = line as u32;
        if let Some(o) = self.objects.as_deref_mut() {
            o[n] = row.object;
        }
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

/// The data rows, in file order, in internal units.
pub(super) struct Table {
    /// Per row, ns from the time base's origin (the `t` shift applied).
    pub(super) offsets: Vec<i64>,
    pub(super) positions: Vec<Vector3<f64>>,
    /// Empty without velocity (acceleration) columns.
    pub(super) velocities: Vec<Vector3<f64>>,
    pub(super) accelerations: Vec<Vector3<f64>>,
    /// Per row, its 1-based line.
    pub(super) lines: Vec<u32>,
    /// Per row, the index of its object in `names` (empty without an `object` column).
    pub(super) objects: Vec<u32>,
    /// The object names, in order of first appearance.
    pub(super) names: Vec<Vec<u8>>,
    /// Times and epochs rounded to the nanosecond.
    pub(super) rounding: RoundingTally,
}

impl Table {
    pub(super) fn len(&self) -> usize {
        self.offsets.len()
    }
}

/// Reads the data rows `data` (the first at line `first_line`): split into chunks at line
/// boundaries, parsed in parallel, compacted; every `t` moved by `t_shift_ns`.
pub(super) fn read_rows(
    plan: &Plan<'_>,
    layout: &Layout,
    data: &[u8],
    first_line: usize,
    t_shift_ns: i64,
) -> Result<Table, InputError> {
    let pieces = chunks(data);
    let newline_counts: Vec<usize> = pieces
        .par_iter()
        .map(|p| memchr::memchr_iter(b'\n', p).count())
        .collect();
    // Room for every line of a piece, the last one without a newline included.
    let caps: Vec<usize> = pieces
        .iter()
        .zip(&newline_counts)
        .map(|(p, &c)| c + usize::from(!p.is_empty() && *p.last().unwrap() != b'\n'))
        .collect();
    let mut first_lines = Vec::with_capacity(pieces.len());
    let mut acc_line = first_line;
    for &c in &newline_counts {
        first_lines.push(acc_line);
        acc_line += c;
    }
    let mut buffers = Buffers::zeroed(caps.iter().sum(), layout);
    let outs: Vec<Result<ChunkOut, InputError>> = {
        let jobs: Vec<_> = pieces
            .iter()
            .zip(&first_lines)
            .zip(buffers.split(&caps))
            .collect();
        jobs.into_par_iter()
            .map(|((piece, &first), cols)| plan.parse_chunk(piece, first, cols))
            .collect()
    };
    let mut rounding = RoundingTally::default();
    let mut chunk_outs = Vec::with_capacity(outs.len());
    for o in outs {
        let o = o?;
        rounding.merge(o.rounding);
        chunk_outs.push(o);
    }
    let names = buffers.compact(&chunk_outs, &caps);
    if t_shift_ns != 0 {
        for o in &mut buffers.offsets {
            *o = o.saturating_add(t_shift_ns);
        }
    }
    // Plain [f64; 3] arrays come zeroed from calloc (pages are first touched by the parallel
    // parsers, not by a serial memset); they become Vector3 columns in place (same size and
    // alignment, so the collect reuses the allocation).
    let to_vectors =
        |v: Vec<[f64; 3]>| -> Vec<Vector3<f64>> { v.into_iter().map(Vector3::from).collect() };
    Ok(Table {
        offsets: buffers.offsets,
        positions: to_vectors(buffers.positions),
        velocities: to_vectors(buffers.velocities),
        accelerations: to_vectors(buffers.accelerations),
        lines: buffers.lines,
        objects: buffers.objects,
        names,
        rounding,
    })
}

/// `data` split at line boundaries: one piece up to 1 MiB, else sixteen per thread (small
/// pieces, so that the thread that hashed the file while the other parsed finds work to the
/// end and the threads finish together).
fn chunks(data: &[u8]) -> Vec<&[u8]> {
    let threads = rayon::current_num_threads().max(1);
    let nchunks = if data.len() > (1 << 20) {
        threads * 16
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
    bounds.windows(2).map(|w| &data[w[0]..w[1]]).collect()
}

/// The preallocated columns every chunk writes into (velocities, accelerations and objects
/// empty when the file has none).
struct Buffers {
    offsets: Vec<i64>,
    positions: Vec<[f64; 3]>,
    velocities: Vec<[f64; 3]>,
    accelerations: Vec<[f64; 3]>,
    lines: Vec<u32>,
    objects: Vec<u32>,
    has_vel: bool,
    has_acc: bool,
    has_object: bool,
}

impl Buffers {
    /// Zeroed columns for `total` rows.
    fn zeroed(total: usize, layout: &Layout) -> Buffers {
        let (has_vel, has_acc, has_object) = (layout.has_vel, layout.has_acc, layout.has_object);
        let vectors = |on: bool| {
            if on {
                vec![[0.0f64; 3]; total]
            } else {
                Vec::new()
            }
        };
        Buffers {
            offsets: vec![0i64; total],
            positions: vec![[0.0f64; 3]; total],
            velocities: vectors(has_vel),
            accelerations: vectors(has_acc),
            lines: vec![0u32; total],
            objects: if has_object {
                vec![0u32; total]
            } else {
                Vec::new()
            },
            has_vel,
            has_acc,
            has_object,
        }
    }

    /// Disjoint slices of the columns, `caps[i]` rows for chunk `i`.
    fn split(&mut self, caps: &[usize]) -> Vec<Cols<'_>> {
        let (has_vel, has_acc, has_object) = (self.has_vel, self.has_acc, self.has_object);
        let mut out = Vec::with_capacity(caps.len());
        let (mut o, mut p, mut v, mut a, mut l, mut ob) = (
            &mut self.offsets[..],
            &mut self.positions[..],
            &mut self.velocities[..],
            &mut self.accelerations[..],
            &mut self.lines[..],
            &mut self.objects[..],
        );
        for &cap in caps {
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
            out.push(Cols {
                offsets: o1,
                pos: p1,
                vel: has_vel.then_some(v1),
                acc: has_acc.then_some(a1),
                lines: l1,
                objects: has_object.then_some(ob1),
            });
            (o, p, l, v, a, ob) = (o2, p2, l2, v2, a2, ob2);
        }
        out
    }

    /// Moves each chunk's rows up behind the previous chunk's, maps the chunks' local
    /// object ids to global ones, and truncates to the rows read. Returns the global object
    /// names, in order of first appearance.
    fn compact(&mut self, outs: &[ChunkOut], caps: &[usize]) -> Vec<Vec<u8>> {
        let mut global_names: Vec<Vec<u8>> = Vec::new();
        let mut name_index: HashMap<Vec<u8>, u32> = HashMap::new();
        let mut write = 0usize;
        let mut read_base = 0usize;
        for (out, &cap) in outs.iter().zip(caps) {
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
                self.offsets.copy_within(src.clone(), write);
                self.positions.copy_within(src.clone(), write);
                self.lines.copy_within(src.clone(), write);
                if self.has_vel {
                    self.velocities.copy_within(src.clone(), write);
                }
                if self.has_acc {
                    self.accelerations.copy_within(src.clone(), write);
                }
                if self.has_object {
                    self.objects.copy_within(src.clone(), write);
                }
            }
            if self.has_object {
                for id in &mut self.objects[write..write + out.filled] {
                    *id = map[*id as usize];
                }
            }
            write += out.filled;
            read_base += cap;
        }
        self.offsets.truncate(write);
        self.positions.truncate(write);
        self.lines.truncate(write);
        self.velocities.truncate(write);
        self.accelerations.truncate(write);
        self.objects.truncate(write);
        global_names
    }
}
