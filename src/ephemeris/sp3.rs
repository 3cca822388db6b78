//! SP3 (versions a to d) precise orbits: positions (km), optional velocities, many satellites.
//!
//! - One [`Ephemeris`] per satellite, in the order of the header's satellite list.
//! - Line 1 is `#`, the version letter (`a` to `d`; another letter is refused at column 2),
//!   `P` or `V`, the start epoch, the number of epochs and the coordinate system (columns
//!   47-51), which must be a frame kappa understands ([`super::frame_names`]). Line 2 (`##`)
//!   gives the epoch interval (columns 25-38).
//! - The header is held to the file: the number of epochs it declares and the number of
//!   satellites it declares (columns 4-6 of the first `+` line) must be the counts found,
//!   and every epoch must lie on the grid start + k x interval, within
//!   [`grid_tolerance_ns`]. Each is an error at its line.
//! - Records of a satellite the header does not list are skipped, with a warning naming the
//!   satellite and the lines.
//! - Time system from the first `%c` line (columns 10-12; `ccc` or blank means GPS, as the
//!   format says for files older than SP3-c). GLONASS time (`GLO`) is rejected.
//! - "Bad or absent" positions are written as 0.000000: a record with any coordinate exactly
//!   zero is a missing sample, skipped and counted, never a point at the origin. Clocks
//!   (999999.999999 when absent) are not used.
//! - Velocity records are in dm/s: the standard fixes that unit, and it is assumed. Some
//!   producers write m/s: unless `--velocity-units` says, |v| is compared with the speed
//!   implied by consecutive positions less than 30 minutes apart, and when the ratio is
//!   within a factor 1.5 of 1e-3 (m/s) or 1 (km/s) km/s per file unit that unit is used, with
//!   a warning; a ratio that fits no unit keeps dm/s, with a warning. With no pair of
//!   epochs to compare, dm/s is used as the standard says.
//! - Epoch seconds beyond nine decimals are rounded to the nanosecond, with a warning.
//! - A UTF-8 byte-order mark is skipped; a line longer than [`MAX_LINE_BYTES`] is refused.

use std::path::Path;

use hifitime::{Epoch, TimeScale};
use nalgebra::Vector3;

use super::oem::{describe_lines, plural};
use super::{
    Center, Ephemeris, Format, Frame, FrameKind, Loaded, ReadOptions, Source, VelocityUnits,
    detect, frame_names,
};
use crate::ephemeris::IngestError;
use crate::input::{Column, InputError, InputErrorKind};
use crate::time::{self, CalendarTime};

/// Longest SP3 line kappa reads, bytes. SP3 lines are 80 columns (60 in files older than
/// SP3-c); some producers pad with blanks. 4 KiB is fifty times the standard's width, and
/// bounds what a stream without newlines can make one line.
pub const MAX_LINE_BYTES: usize = 4096;

/// The SP3 versions kappa reads.
pub const VERSIONS: [char; 4] = ['a', 'b', 'c', 'd'];

/// How far an epoch may sit from the header's grid start + k x interval, ns. SP3 prints
/// epochs (F11.8 seconds) and the interval (F14.8) to 1e-8 s, so a printed epoch is within
/// 0.5e-8 s of the true one, the start likewise, and k intervals add k x 0.5e-8 s of the
/// interval's rounding: |t - (t0 + k dt)| <= (1 + k / 2) x 1e-8 s.
pub fn grid_tolerance_ns(k: i128) -> i128 {
    10 + 5 * k.abs()
}

fn field(line: &str, first: usize, last: usize) -> Option<&str> {
    // 1-based inclusive columns.
    if line.len() < first {
        return None;
    }
    let end = last.min(line.len());
    line.get(first - 1..end).map(str::trim)
}

fn chars(first: usize, last: usize, name: &str) -> Option<Column> {
    Some(Column::Chars {
        first,
        last,
        name: name.into(),
    })
}

struct Sat {
    id: String,
    eph: Option<Ephemeris>,
    raw_velocities: Vec<Vector3<f64>>,
    missing: usize,
    /// Index of the last epoch with a P record accepted, to pair the V record.
    pending_velocity: bool,
}

fn normalise_id(raw: &str) -> String {
    let t = raw.trim();
    if t.len() < 3 && !t.is_empty() && t.chars().all(|c| c.is_ascii_digit()) {
        return format!("G{:02}", t.parse::<u32>().unwrap_or(0));
    }
    let mut s = raw.to_string();
    if s.starts_with(' ') {
        s.replace_range(0..1, "G");
    }
    s.replace(' ', "0")
}

/// The calendar epoch in columns 4-31 of line 1 or of an epoch line (`*  YYYY MM DD hh mm
/// ss.ssssssss`), and whether seconds beyond nine decimals were rounded away (the returned
/// time then still needs +1 ns when the flag's second member says so).
fn parse_calendar_fields(
    path: &Path,
    line: &str,
    line_no: usize,
    what: &str,
) -> Result<(CalendarTime, bool, bool), InputError> {
    let err = || {
        InputError::new(
            InputErrorKind::Malformed,
            path,
            line_no,
            chars(4, 31, "epoch"),
            line.trim_end(),
            format!("{what} `YYYY MM DD hh mm ss.ssssssss` in columns 4-31"),
        )
    };
    let parts: Vec<&str> = line
        .get(3..)
        .unwrap_or("")
        .split_whitespace()
        .take(6)
        .collect();
    if parts.len() < 6 {
        return Err(err());
    }
    let num = |s: &str| {
        (!s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
            .then(|| s.parse::<u32>().ok())
            .flatten()
    };
    let (Some(y), Some(mo), Some(d), Some(h), Some(mi)) = (
        num(parts[0]),
        num(parts[1]),
        num(parts[2]),
        num(parts[3]),
        num(parts[4]),
    ) else {
        return Err(err());
    };
    let secs = parts[5];
    let (whole, frac) = secs.split_once('.').unwrap_or((secs, ""));
    let Some(s) = num(whole) else {
        return Err(err());
    };
    if !frac.bytes().all(|b| b.is_ascii_digit()) {
        return Err(err());
    }
    let mut nanos = 0u32;
    for (i, c) in frac.bytes().take(9).enumerate() {
        nanos += u32::from(c - b'0') * 10u32.pow(8 - i as u32);
    }
    let rounded = frac.len() > 9;
    let round_up = frac.as_bytes().get(9).is_some_and(|&c| c >= b'5');
    if y > 9999 || mo == 0 || mo > 12 || d == 0 || d > 31 || h > 23 || mi > 59 || s > 60 {
        return Err(err());
    }
    Ok((
        CalendarTime {
            year: y as i32,
            month: mo as u8,
            day: d as u8,
            hour: h as u8,
            minute: mi as u8,
            second: s as u8,
            nanos,
        },
        rounded,
        round_up,
    ))
}

/// The epoch of columns 4-31 in `scale`, and whether it was rounded to the nanosecond.
fn parse_epoch_fields(
    path: &Path,
    line: &str,
    line_no: usize,
    what: &str,
    scale: TimeScale,
) -> Result<(Epoch, bool), InputError> {
    let (cal, rounded, up) = parse_calendar_fields(path, line, line_no, what)?;
    let e = cal.to_epoch(scale).ok_or_else(|| {
        InputError::new(
            InputErrorKind::Malformed,
            path,
            line_no,
            chars(4, 31, "epoch"),
            line.trim_end(),
            format!("{what} that exists in {}", time::scale_name(scale)),
        )
    })?;
    Ok((if up { time::add_ns(e, 1) } else { e }, rounded))
}

fn parse_xyz(path: &Path, line: &str, line_no: usize, what: &str) -> Result<[f64; 3], InputError> {
    let names = ["x", "y", "z"];
    let mut out = [0.0; 3];
    for k in 0..3 {
        let (first, last) = (5 + 14 * k, 18 + 14 * k);
        let col = Column::Chars {
            first,
            last,
            name: format!("{what} {}", names[k]),
        };
        let Some(text) = field(line, first, last).filter(|t| !t.is_empty()) else {
            return Err(InputError::new(
                InputErrorKind::FieldCount,
                path,
                line_no,
                Some(col),
                line.trim_end(),
                format!("a {what} record with x, y, z in columns 5-46"),
            ));
        };
        out[k] = match fast_float2::parse::<f64, _>(text) {
            Ok(v) if v.is_finite() => v,
            Ok(_) => {
                return Err(InputError::new(
                    InputErrorKind::NonFinite,
                    path,
                    line_no,
                    Some(col),
                    text,
                    "a finite number",
                ));
            }
            Err(_) => {
                return Err(InputError::new(
                    InputErrorKind::Malformed,
                    path,
                    line_no,
                    Some(col),
                    text,
                    "a number (F14.6)",
                ));
            }
        };
    }
    Ok(out)
}

/// Reads an SP3 file: the header's first two lines, then every line in turn, then the
/// checks of the whole file against its header, then one ephemeris per satellite.
pub fn read(path: &Path, bytes: &[u8], options: &ReadOptions) -> Result<Loaded, IngestError> {
    let bytes = detect::strip_bom(bytes);
    detect::check_line_lengths(path, bytes, MAX_LINE_BYTES, "SP3 lines are 80 columns")?;
    let text = String::from_utf8_lossy(bytes);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
    let (_, first) = lines.next().unwrap_or((1, ""));
    let start = read_line_one(path, first)?;
    let Some((_, second)) = lines.next() else {
        return Err(InputError::new(
            InputErrorKind::Truncated,
            path,
            1,
            None,
            "",
            "the header's line 2 (`##`) and the rest of the file",
        )
        .with_hint("the file may have been cut short")
        .into());
    };
    let (interval_ns, interval_text) = read_interval(path, second)?;
    let mut body = Body::new(path, &start, interval_ns, interval_text);
    for (line_no, line) in lines {
        body.read_line(line_no, line)?;
    }
    body.check_complete()?;
    let mut warnings = body.warnings();
    let ephemerides = body.into_ephemerides(options, &mut warnings)?;
    Ok(Loaded {
        format: Format::Sp3,
        ephemerides,
        warnings,
    })
}

/// What line 1 of the header says.
struct LineOne<'t> {
    /// The line, for messages.
    text: &'t str,
    version: char,
    /// `V`: the file has velocity records.
    has_velocity_flag: bool,
    /// The start epoch, whether it was rounded to the nanosecond, and whether up.
    start: CalendarTime,
    start_rounded: bool,
    start_up: bool,
    declared_epochs: usize,
    frame: Frame,
}

/// Line 1: `#`, the version, P or V, the start epoch, the number of epochs and the
/// coordinate system.
fn read_line_one<'t>(path: &Path, first: &'t str) -> Result<LineOne<'t>, InputError> {
    if !first.starts_with('#') {
        return Err(InputError::new(
            InputErrorKind::Malformed,
            path,
            1,
            chars(1, 1, "header"),
            first,
            "an SP3 header line `#cP2024 ...` (`#`, the version letter, P or V, the start epoch)",
        ));
    }
    let version = first[1..].chars().next().unwrap_or(' ');
    if !VERSIONS.contains(&version) {
        return Err(InputError::new(
            InputErrorKind::Unsupported,
            path,
            1,
            Some(Column::At {
                column: 2,
                name: "SP3 version".into(),
            }),
            version.to_string(),
            "an SP3 version kappa reads (a, b, c or d)",
        ));
    }
    let has_velocity_flag = match first[1..].chars().nth(1) {
        Some('P') => false,
        Some('V') => true,
        other => {
            return Err(InputError::new(
                InputErrorKind::Malformed,
                path,
                1,
                chars(3, 3, "position/velocity flag"),
                other.map(String::from).unwrap_or_default(),
                "P (positions) or V (positions and velocities)",
            ));
        }
    };
    let (start, start_rounded, start_up) = parse_calendar_fields(path, first, 1, "a start epoch")?;
    let declared_epochs: usize = field(first, 33, 39)
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| {
            InputError::new(
                InputErrorKind::Malformed,
                path,
                1,
                chars(33, 39, "number of epochs"),
                field(first, 33, 39).unwrap_or(""),
                "the number of epochs (I7)",
            )
        })?;
    Ok(LineOne {
        text: first,
        version,
        has_velocity_flag,
        start,
        start_rounded,
        start_up,
        declared_epochs,
        frame: coordinate_system(path, first)?,
    })
}

/// The coordinate system of line 1 (columns 47-51): an Earth-fixed or inertial frame kappa
/// understands.
fn coordinate_system(path: &Path, first: &str) -> Result<Frame, InputError> {
    let frame_name = field(first, 47, 51).unwrap_or("").to_string();
    frame_names::frame(&frame_name)
        .ok()
        .filter(|f| matches!(f.kind, FrameKind::EarthFixed | FrameKind::Inertial))
        .ok_or_else(|| {
            let expected = match frame_names::frame(&frame_name) {
                Err(r) => frame_names::expected(r),
                Ok(f) => format!(
                    "an Earth-fixed or inertial frame (`{frame_name}` is {}; SP3 coordinates are Earth-fixed)",
                    f.kind
                ),
            };
            InputError::new(
                InputErrorKind::Unsupported,
                path,
                1,
                chars(47, 51, "coordinate system"),
                &frame_name,
                expected,
            )
        })
}

/// Line 2 (`##`): the epoch interval (columns 25-38), ns above 0, and its text.
fn read_interval<'t>(path: &Path, second: &'t str) -> Result<(i64, &'t str), InputError> {
    let interval_text = field(second, 25, 38).unwrap_or("");
    let interval_ns = second
        .starts_with("##")
        .then(|| time::parse_seconds_ns(interval_text.as_bytes()))
        .flatten()
        .filter(|&ns| ns > 0)
        .ok_or_else(|| {
            InputError::new(
                InputErrorKind::Malformed,
                path,
                2,
                chars(25, 38, "epoch interval"),
                second,
                "line 2 `## GPS-week seconds-of-week epoch-interval MJD fraction`, with an epoch interval above 0 s in columns 25-38",
            )
        })?;
    Ok((interval_ns, interval_text))
}

/// What a line after line 2 is, by its first characters.
enum Record<'l> {
    Eof,
    /// A `+` line, with what follows the `+`.
    SatelliteList(&'l str),
    /// A `%c` line.
    TimeSystem,
    /// A `/*` line, with what follows the `/*`.
    Comment(&'l str),
    /// An epoch line (`*`).
    Epoch,
    /// A position or velocity record (`P`, `V`).
    State,
    /// What kappa does not use: accuracies (`++`), `%f`, `%i`, `%/`, `EP`, `EV`, blank lines.
    Skipped,
    Unknown,
}

impl<'l> Record<'l> {
    fn of(line: &'l str) -> Record<'l> {
        if line.starts_with("EOF") {
            Record::Eof
        } else if line.starts_with("++") {
            Record::Skipped
        } else if let Some(rest) = line.strip_prefix('+') {
            Record::SatelliteList(rest)
        } else if line.starts_with("%c") {
            Record::TimeSystem
        } else if line.starts_with("%f") || line.starts_with("%i") || line.starts_with("%/") {
            Record::Skipped
        } else if let Some(c) = line.strip_prefix("/*") {
            Record::Comment(c)
        } else if line.starts_with('*') {
            Record::Epoch
        } else if line.starts_with("EP") || line.starts_with("EV") {
            Record::Skipped
        } else if matches!(line.chars().next(), Some('P' | 'V')) {
            Record::State
        } else if line.trim().is_empty() {
            Record::Skipped
        } else {
            Record::Unknown
        }
    }
}

/// The rest of the file as it is read, line by line.
struct Body<'a> {
    path: &'a Path,
    start: &'a LineOne<'a>,
    interval_ns: i64,
    /// The header's values, kept as each ephemeris' metadata.
    metadata: Vec<(String, String)>,
    sats: Vec<Sat>,
    /// The declared number of satellites and the line of the first `+` line.
    declared_sats: Option<(usize, usize)>,
    list_checked: bool,
    scale: Option<TimeScale>,
    comments: Vec<String>,
    /// The current epoch, ns from the origin.
    current_epoch: Option<i64>,
    /// The first epoch.
    origin: Option<Epoch>,
    /// The start epoch of line 1, in the file's time scale.
    grid_start: Option<Epoch>,
    epochs_seen: usize,
    saw_eof: bool,
    last_line: usize,
    /// Lines of epochs rounded to the nanosecond.
    rounded_lines: Vec<usize>,
    /// Records of satellites the header does not list: id and lines.
    unlisted: Vec<(String, Vec<usize>)>,
}

impl<'a> Body<'a> {
    fn new(path: &'a Path, start: &'a LineOne<'a>, interval_ns: i64, interval_text: &str) -> Self {
        let first = start.text;
        Body {
            path,
            start,
            interval_ns,
            metadata: vec![
                ("SP3_VERSION".to_string(), start.version.to_string()),
                (
                    "DATA_USED".to_string(),
                    field(first, 41, 45).unwrap_or("").to_string(),
                ),
                (
                    "ORBIT_TYPE".to_string(),
                    field(first, 53, 55).unwrap_or("").to_string(),
                ),
                (
                    "AGENCY".to_string(),
                    field(first, 57, 60).unwrap_or("").to_string(),
                ),
                ("EPOCH_INTERVAL".to_string(), interval_text.to_string()),
            ],
            sats: Vec::new(),
            declared_sats: None,
            list_checked: false,
            scale: None,
            comments: Vec::new(),
            current_epoch: None,
            origin: None,
            grid_start: None,
            epochs_seen: 0,
            saw_eof: false,
            last_line: 2,
            rounded_lines: if start.start_rounded { vec![1] } else { vec![] },
            unlisted: Vec::new(),
        }
    }

    fn error(
        &self,
        line_no: usize,
        column: Option<Column>,
        text: &str,
        expected: &str,
    ) -> InputError {
        InputError::new(
            InputErrorKind::Malformed,
            self.path,
            line_no,
            column,
            text,
            expected,
        )
    }

    /// Reads one line after line 2, by its record type.
    fn read_line(&mut self, line_no: usize, line: &str) -> Result<(), InputError> {
        self.last_line = line_no;
        if self.saw_eof {
            if !line.trim().is_empty() {
                return Err(self.error(line_no, None, line, "nothing after the EOF line"));
            }
            return Ok(());
        }
        match Record::of(line) {
            Record::Eof => self.saw_eof = true,
            Record::SatelliteList(rest) => self.satellite_list(line_no, line, rest)?,
            Record::TimeSystem => self.time_system(line_no, line)?,
            Record::Comment(c) => self.comments.push(c.trim().to_string()),
            Record::Epoch => self.epoch_line(line_no, line)?,
            Record::State => self.record(line_no, line)?,
            Record::Skipped => {}
            Record::Unknown => {
                return Err(self.error(
                    line_no,
                    chars(1, 2, "record type"),
                    line,
                    "an SP3 record (#, +, ++, %c, %f, %i, /*, *, P, V, EP, EV, EOF)",
                ));
            }
        }
        Ok(())
    }

    /// A `+` line of the satellite list (`rest` after the `+`); the first gives the number
    /// of satellites.
    fn satellite_list(&mut self, line_no: usize, line: &str, rest: &str) -> Result<(), InputError> {
        if self.epochs_seen > 0 {
            return Err(self.error(
                line_no,
                chars(1, 1, "record type"),
                line,
                "the satellite list (`+` lines) in the header, before the first epoch",
            ));
        }
        if self.declared_sats.is_none() {
            let n = field(line, 4, 6)
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| {
                    self.error(
                        line_no,
                        chars(4, 6, "number of satellites"),
                        line,
                        "the number of satellites",
                    )
                })?;
            self.declared_sats = Some((n, line_no));
        }
        let ids = rest.get(8..).unwrap_or("");
        for k in 0..17 {
            let Some(raw) = ids.get(3 * k..3 * k + 3) else {
                break;
            };
            let t = raw.trim();
            if t.is_empty() || t == "0" || t == "00" {
                continue;
            }
            self.sats.push(Sat {
                id: normalise_id(raw),
                eph: None,
                raw_velocities: Vec::new(),
                missing: 0,
                pending_velocity: false,
            });
        }
        Ok(())
    }

    /// A `%c` line: the first gives the time system (columns 10-12) and the file type.
    fn time_system(&mut self, line_no: usize, line: &str) -> Result<(), InputError> {
        if self.scale.is_some() {
            return Ok(());
        }
        let ts = field(line, 10, 12).unwrap_or("");
        self.scale = Some(if ts.is_empty() || ts == "ccc" {
            TimeScale::GPST
        } else {
            time::scale_from_name(ts).ok_or_else(|| {
                InputError::new(
                    InputErrorKind::Unsupported,
                    self.path,
                    line_no,
                    chars(10, 12, "time system"),
                    ts,
                    format!("a time system kappa supports: {}", time::SCALE_NAMES),
                )
            })?
        });
        self.metadata.push((
            "FILE_TYPE".into(),
            field(line, 4, 5).unwrap_or("").to_string(),
        ));
        Ok(())
    }

    /// The header's satellite list against the number it declares (at the first epoch, or
    /// at the end of a file without one).
    fn check_list(&mut self, line_no: usize) -> Result<(), InputError> {
        self.list_checked = true;
        match self.declared_sats {
            None => Err(InputError::new(
                InputErrorKind::MissingColumn,
                self.path,
                line_no,
                None,
                "",
                "the header's satellite list (`+` lines) before the first epoch",
            )),
            Some((n, line)) if n != self.sats.len() => Err(InputError::new(
                InputErrorKind::Malformed,
                self.path,
                line,
                chars(4, 6, "number of satellites"),
                n.to_string(),
                format!(
                    "the number of satellites the `+` lines list ({})",
                    self.sats.len()
                ),
            )),
            Some(_) => Ok(()),
        }
    }

    /// An epoch line (`*  YYYY MM DD hh mm ss.ssssssss`): on the header's grid; the
    /// records that follow are at it.
    fn epoch_line(&mut self, line_no: usize, line: &str) -> Result<(), InputError> {
        if !self.list_checked {
            self.check_list(line_no)?;
        }
        let sc = *self.scale.get_or_insert(TimeScale::GPST);
        let (e, rounded) = parse_epoch_fields(self.path, line, line_no, "an epoch line", sc)?;
        if rounded {
            self.rounded_lines.push(line_no);
        }
        let t0 = self.grid_start(sc)?;
        check_grid(self.path, line, line_no, t0, e, self.interval_ns)?;
        let o = *self.origin.get_or_insert(e);
        self.current_epoch = Some(time::offset_ns(o, e).ok_or_else(|| {
            self.error(
                line_no,
                None,
                line,
                "an epoch within 292 years of the first",
            )
        })?);
        self.epochs_seen += 1;
        for s in &mut self.sats {
            s.pending_velocity = false;
        }
        Ok(())
    }

    /// The start epoch of line 1 in the file's scale `sc`, settled at the first epoch line.
    fn grid_start(&mut self, sc: TimeScale) -> Result<Epoch, InputError> {
        if let Some(t) = self.grid_start {
            return Ok(t);
        }
        let start = self.start;
        let t = start.start.to_epoch(sc).ok_or_else(|| {
            InputError::new(
                InputErrorKind::Malformed,
                self.path,
                1,
                chars(4, 31, "start epoch"),
                start.text,
                format!("a start epoch that exists in {}", time::scale_name(sc)),
            )
        })?;
        Ok(*self.grid_start.insert(if start.start_up {
            time::add_ns(t, 1)
        } else {
            t
        }))
    }

    /// A position (`P`) or velocity (`V`) record. A record of a satellite the header does
    /// not list is noted and skipped; a position with a coordinate exactly 0 is a missing
    /// sample, and the velocity that follows it goes with it.
    fn record(&mut self, line_no: usize, line: &str) -> Result<(), InputError> {
        let Some(off) = self.current_epoch else {
            return Err(self.error(
                line_no,
                None,
                line,
                "an epoch line (`*  YYYY ...`) before the first record",
            ));
        };
        let id = normalise_id(line.get(1..4).unwrap_or(""));
        let Some(si) = self.sats.iter().position(|s| s.id == id) else {
            match self.unlisted.iter_mut().find(|(u, _)| *u == id) {
                Some((_, ls)) => ls.push(line_no),
                None => self.unlisted.push((id, vec![line_no])),
            }
            return Ok(());
        };
        let is_position = line.starts_with('P');
        let what = if is_position { "position" } else { "velocity" };
        let xyz = parse_xyz(self.path, line, line_no, what)?;
        let missing = xyz.contains(&0.0);
        if is_position {
            self.position(si, off, xyz, missing, line_no);
            return Ok(());
        }
        let sat = &mut self.sats[si];
        if !sat.pending_velocity {
            // The position at this epoch was missing: the velocity goes with it.
            return Ok(());
        }
        if missing {
            return Err(self.error(
                line_no,
                None,
                line,
                "a velocity for a satellite whose position at this epoch is present",
            ));
        }
        sat.raw_velocities.push(Vector3::from(xyz));
        sat.pending_velocity = false;
        Ok(())
    }

    /// The position `xyz` of satellite `si` at `off` ns from the origin (or a missing one).
    fn position(&mut self, si: usize, off: i64, xyz: [f64; 3], missing: bool, line_no: usize) {
        let sat = &mut self.sats[si];
        if missing {
            sat.missing += 1;
            sat.pending_velocity = false;
            return;
        }
        let o = self.origin.expect("origin set with the first epoch");
        let eph = sat.eph.get_or_insert_with(|| {
            let mut e = Ephemeris::new(
                sat.id.clone(),
                self.start.frame.clone(),
                Center::earth(),
                o,
                Source {
                    path: self.path.to_path_buf(),
                    format: Format::Sp3,
                    segment: si,
                    time_column: chars(4, 31, "epoch"),
                },
            );
            e.metadata = self.metadata.clone();
            e
        });
        eph.push(off, Vector3::from(xyz), None, None, line_no);
        sat.pending_velocity = true;
    }

    /// The file against its header: an EOF line, the satellite list, the number of epochs.
    fn check_complete(&mut self) -> Result<(), InputError> {
        if !self.saw_eof {
            return Err(InputError::new(
                InputErrorKind::Truncated,
                self.path,
                self.last_line,
                None,
                "",
                "the EOF line that ends an SP3 file",
            )
            .with_hint("the file may have been cut short"));
        }
        if !self.list_checked {
            self.check_list(self.last_line)?;
        }
        let declared = self.start.declared_epochs;
        if declared != self.epochs_seen {
            return Err(self.error(
                1,
                chars(33, 39, "number of epochs"),
                &declared.to_string(),
                &format!(
                    "the number of epoch lines (`*`) in the file, {}",
                    self.epochs_seen
                ),
            ));
        }
        Ok(())
    }

    /// Warnings about the whole file: unlisted satellites, rounded epochs.
    fn warnings(&self) -> Vec<String> {
        let path = self.path.display();
        let mut warnings = Vec::new();
        for (id, ls) in &self.unlisted {
            warnings.push(format!(
                "{path}: satellite {id} is not in the header's list: {} skipped ({})",
                plural(ls.len(), "record"),
                describe_lines(ls)
            ));
        }
        if !self.rounded_lines.is_empty() {
            warnings.push(format!(
                "{path}: {} with more than 9 decimals of seconds rounded to the nanosecond ({})",
                plural(self.rounded_lines.len(), "epoch"),
                describe_lines(&self.rounded_lines)
            ));
        }
        warnings
    }

    /// One ephemeris per satellite with a position, in the header's order, velocities in
    /// the unit [`velocity_units`] decides; satellites without one are left out, with a
    /// warning.
    fn into_ephemerides(
        self,
        options: &ReadOptions,
        warnings: &mut Vec<String>,
    ) -> Result<Vec<Ephemeris>, InputError> {
        let path = self.path;
        let mut ephemerides = Vec::new();
        for sat in self.sats {
            if sat.missing > 0 {
                warnings.push(format!(
                    "{}: {}: {} epochs with bad or absent positions (0.000000) skipped",
                    path.display(),
                    sat.id,
                    sat.missing
                ));
            }
            let Some(mut eph) = sat.eph else {
                if sat.missing == 0 {
                    warnings.push(format!(
                        "{}: {}: listed in the header but without a position record; left out",
                        path.display(),
                        sat.id
                    ));
                }
                continue;
            };
            if self.start.has_velocity_flag || !sat.raw_velocities.is_empty() {
                attach_velocities(
                    path,
                    &mut eph,
                    &sat.id,
                    &sat.raw_velocities,
                    options,
                    warnings,
                )?;
            }
            eph.comments = self.comments.clone();
            eph.rebase_to_first();
            ephemerides.push(eph);
        }
        if ephemerides.is_empty() {
            return Err(InputError::new(
                InputErrorKind::Empty,
                path,
                self.last_line,
                None,
                "",
                "at least one satellite with a valid position",
            ));
        }
        Ok(ephemerides)
    }
}

/// A satellite's velocities, one per position, in km/s.
fn attach_velocities(
    path: &Path,
    eph: &mut Ephemeris,
    id: &str,
    raw: &[Vector3<f64>],
    options: &ReadOptions,
    warnings: &mut Vec<String>,
) -> Result<(), InputError> {
    if raw.len() != eph.len() {
        return Err(InputError::new(
            InputErrorKind::MissingColumn,
            path,
            eph.lines[raw.len().min(eph.len() - 1)] as usize,
            None,
            id,
            "a V record after every P record (the header declares velocities)",
        ));
    }
    let units = velocity_units(path, eph, raw, options.velocity_units, warnings);
    let f = units.to_km_s();
    eph.velocities = Some(raw.iter().map(|v| v * f).collect());
    eph.metadata
        .push(("VELOCITY_UNITS".into(), units.name().into()));
    Ok(())
}

/// Error unless epoch `e` is start + k x interval, k >= 0, within [`grid_tolerance_ns`].
fn check_grid(
    path: &Path,
    line: &str,
    line_no: usize,
    start: Epoch,
    e: Epoch,
    interval_ns: i64,
) -> Result<(), InputError> {
    let d = time::elapsed(start, e).total_nanoseconds();
    let dt = i128::from(interval_ns);
    let k = (d + dt / 2).div_euclid(dt);
    let off = d - k * dt;
    if k >= 0 && off.abs() <= grid_tolerance_ns(k) {
        return Ok(());
    }
    let k = k.max(0);
    let nearest = time::add_ns(start, i64::try_from(k * dt).unwrap_or(i64::MAX));
    Err(InputError::new(
        InputErrorKind::Malformed,
        path,
        line_no,
        chars(4, 31, "epoch"),
        line.trim_end(),
        format!(
            "an epoch on the header's grid, the start (line 1) plus a whole number of {} s intervals (line 2): the nearest is {}, {} s away",
            time::format_seconds_ns(interval_ns),
            time::format_calendar(nearest, 1),
            time::format_seconds_ns(i64::try_from(d - k * dt).unwrap_or(i64::MAX))
        ),
    ))
}

/// Decides the unit of raw SP3 velocities (see the module docs): dm/s, the standard's,
/// unless the positions say otherwise or `--velocity-units` forces one.
fn velocity_units(
    path: &Path,
    eph: &Ephemeris,
    raw: &[Vector3<f64>],
    forced: Option<VelocityUnits>,
    warnings: &mut Vec<String>,
) -> VelocityUnits {
    let candidates = [
        VelocityUnits::DmPerS,
        VelocityUnits::MPerS,
        VelocityUnits::KmPerS,
    ];
    // |dr/dt| from a chord stands for the speed when the arc is short: at 30 min a GNSS
    // chord is 0.9993 of its arc, far inside the factor 1.5 that separates the units.
    let mut ratios: Vec<f64> = (1..eph.len())
        .filter_map(|i| {
            let dt = (eph.offsets_ns[i] - eph.offsets_ns[i - 1]) as f64 / 1e9;
            let speed_raw = 0.5 * (raw[i].norm() + raw[i - 1].norm());
            (dt > 0.0 && dt <= 1800.0 && speed_raw > 0.0)
                .then(|| (eph.positions[i] - eph.positions[i - 1]).norm() / dt / speed_raw)
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    let ratio = ratios.get(ratios.len() / 2).copied();
    let decided = ratio.and_then(|r| {
        candidates
            .into_iter()
            .find(|u| (r / u.to_km_s()).ln().abs() < 1.5f64.ln())
    });
    let what = format!("{}: {}", path.display(), eph.object);
    match (forced, decided, ratio) {
        (Some(f), Some(d), Some(r)) if f != d => {
            warnings.push(format!(
                "{what}: --velocity-units {} used as asked, but the positions imply {} (|dr/dt| / |v| = {r:.3e} km/s per file unit)",
                f.name(),
                d.name(),
            ));
            f
        }
        (Some(f), _, _) => f,
        (None, Some(d), Some(r)) => {
            if d != VelocityUnits::DmPerS {
                warnings.push(format!(
                    "{what}: velocities are in {}, not the standard dm/s (|dr/dt| / |v| = {r:.3e} km/s per file unit); pass --velocity-units to override",
                    d.name(),
                ));
            }
            d
        }
        (None, _, Some(r)) => {
            warnings.push(format!(
                "{what}: velocities read as dm/s (the SP3 standard), but the positions fit no unit: |dr/dt| / |v| = {r:.3e} km/s per file unit (1e-4 for dm/s); check the velocity records"
            ));
            VelocityUnits::DmPerS
        }
        // No two epochs closer than 30 minutes: nothing contradicts the standard's unit.
        (None, _, None) => VelocityUnits::DmPerS,
    }
}
