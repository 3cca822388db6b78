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
use super::time::{self, CalendarTime};
use super::{
    Ephemeris, Format, FrameKind, Loaded, ReadOptions, Source, VelocityUnits, detect, frame_names,
};
use crate::ephemeris::IngestError;
use crate::input::{Column, InputError, InputErrorKind};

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

/// Reads an SP3 file.
pub fn read(path: &Path, bytes: &[u8], options: &ReadOptions) -> Result<Loaded, IngestError> {
    let bytes = detect::strip_bom(bytes);
    detect::check_line_lengths(path, bytes, MAX_LINE_BYTES, "SP3 lines are 80 columns")?;
    let text = String::from_utf8_lossy(bytes);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
    let (_, first) = lines.next().unwrap_or((1, ""));
    let header_error = |kind, line: usize, column, text: &str, expected: String| {
        InputError::new(kind, path, line, column, text, expected)
    };
    if !first.starts_with('#') {
        return Err(header_error(
            InputErrorKind::Malformed,
            1,
            chars(1, 1, "header"),
            first,
            "an SP3 header line `#cP2024 ...` (`#`, the version letter, P or V, the start epoch)"
                .into(),
        )
        .into());
    }
    let version = first[1..].chars().next().unwrap_or(' ');
    if !VERSIONS.contains(&version) {
        return Err(header_error(
            InputErrorKind::Unsupported,
            1,
            Some(Column::At {
                column: 2,
                name: "SP3 version".into(),
            }),
            &version.to_string(),
            "an SP3 version kappa reads (a, b, c or d)".into(),
        )
        .into());
    }
    let has_velocity_flag = match first[1..].chars().nth(1) {
        Some('P') => false,
        Some('V') => true,
        other => {
            return Err(header_error(
                InputErrorKind::Malformed,
                1,
                chars(3, 3, "position/velocity flag"),
                &other.map(String::from).unwrap_or_default(),
                "P (positions) or V (positions and velocities)".into(),
            )
            .into());
        }
    };
    let (start_cal, start_rounded, start_up) =
        parse_calendar_fields(path, first, 1, "a start epoch")?;
    let declared_epochs: usize = field(first, 33, 39)
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| {
            header_error(
                InputErrorKind::Malformed,
                1,
                chars(33, 39, "number of epochs"),
                field(first, 33, 39).unwrap_or(""),
                "the number of epochs (I7)".into(),
            )
        })?;
    let frame_name = field(first, 47, 51).unwrap_or("").to_string();
    let frame = frame_names::frame(&frame_name)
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
            header_error(
                InputErrorKind::Unsupported,
                1,
                chars(47, 51, "coordinate system"),
                &frame_name,
                expected,
            )
        })?;
    let Some((_, second)) = lines.next() else {
        return Err(header_error(
            InputErrorKind::Truncated,
            1,
            None,
            "",
            "the header's line 2 (`##`) and the rest of the file".into(),
        )
        .with_hint("the file may have been cut short")
        .into());
    };
    let interval_text = field(second, 25, 38).unwrap_or("");
    let interval_ns = second
        .starts_with("##")
        .then(|| time::parse_seconds_ns(interval_text.as_bytes()))
        .flatten()
        .filter(|&ns| ns > 0)
        .ok_or_else(|| {
            header_error(
                InputErrorKind::Malformed,
                2,
                chars(25, 38, "epoch interval"),
                second,
                "line 2 `## GPS-week seconds-of-week epoch-interval MJD fraction`, with an epoch interval above 0 s in columns 25-38".into(),
            )
        })?;
    let mut metadata = vec![
        ("SP3_VERSION".to_string(), version.to_string()),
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
    ];
    let mut sats: Vec<Sat> = Vec::new();
    // The declared number of satellites and the line of the first `+` line.
    let mut declared_sats: Option<(usize, usize)> = None;
    let mut list_checked = false;
    let mut scale: Option<TimeScale> = None;
    let mut comments = Vec::new();
    let mut current_epoch: Option<i64> = None;
    let mut origin: Option<Epoch> = None;
    let mut grid_start: Option<Epoch> = None;
    let mut epochs_seen = 0usize;
    let mut saw_eof = false;
    let mut last_line = 2;
    let mut warnings = Vec::new();
    let mut rounded_lines: Vec<usize> = if start_rounded { vec![1] } else { vec![] };
    // Records of satellites the header does not list: id and lines.
    let mut unlisted: Vec<(String, Vec<usize>)> = Vec::new();

    let find = |sats: &Vec<Sat>, id: &str| sats.iter().position(|s| s.id == id);
    let check_list =
        |sats: &Vec<Sat>, declared: Option<(usize, usize)>, line_no: usize| match declared {
            None => Err(InputError::new(
                InputErrorKind::MissingColumn,
                path,
                line_no,
                None,
                "",
                "the header's satellite list (`+` lines) before the first epoch",
            )),
            Some((n, line)) if n != sats.len() => Err(InputError::new(
                InputErrorKind::Malformed,
                path,
                line,
                chars(4, 6, "number of satellites"),
                n.to_string(),
                format!(
                    "the number of satellites the `+` lines list ({})",
                    sats.len()
                ),
            )),
            Some(_) => Ok(()),
        };

    for (line_no, line) in lines {
        last_line = line_no;
        if saw_eof {
            if !line.trim().is_empty() {
                return Err(InputError::new(
                    InputErrorKind::Malformed,
                    path,
                    line_no,
                    None,
                    line,
                    "nothing after the EOF line",
                )
                .into());
            }
            continue;
        }
        if line.starts_with("EOF") {
            saw_eof = true;
            continue;
        }
        if line.starts_with("++") {
            continue;
        }
        if let Some(rest) = line.strip_prefix('+') {
            if epochs_seen > 0 {
                return Err(InputError::new(
                    InputErrorKind::Malformed,
                    path,
                    line_no,
                    chars(1, 1, "record type"),
                    line,
                    "the satellite list (`+` lines) in the header, before the first epoch",
                )
                .into());
            }
            if declared_sats.is_none() {
                let n = field(line, 4, 6)
                    .and_then(|s| s.parse().ok())
                    .ok_or_else(|| {
                        InputError::new(
                            InputErrorKind::Malformed,
                            path,
                            line_no,
                            chars(4, 6, "number of satellites"),
                            line,
                            "the number of satellites",
                        )
                    })?;
                declared_sats = Some((n, line_no));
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
                sats.push(Sat {
                    id: normalise_id(raw),
                    eph: None,
                    raw_velocities: Vec::new(),
                    missing: 0,
                    pending_velocity: false,
                });
            }
            continue;
        }
        if line.starts_with("%c") {
            if scale.is_none() {
                let ts = field(line, 10, 12).unwrap_or("");
                scale = Some(if ts.is_empty() || ts == "ccc" {
                    TimeScale::GPST
                } else {
                    time::scale_from_name(ts).ok_or_else(|| {
                        InputError::new(
                            InputErrorKind::Unsupported,
                            path,
                            line_no,
                            chars(10, 12, "time system"),
                            ts,
                            format!("a time system kappa supports: {}", time::SCALE_NAMES),
                        )
                    })?
                });
                metadata.push((
                    "FILE_TYPE".into(),
                    field(line, 4, 5).unwrap_or("").to_string(),
                ));
            }
            continue;
        }
        if line.starts_with("%f") || line.starts_with("%i") || line.starts_with("%/") {
            continue;
        }
        if let Some(c) = line.strip_prefix("/*") {
            comments.push(c.trim().to_string());
            continue;
        }
        if line.starts_with('*') {
            if !list_checked {
                check_list(&sats, declared_sats, line_no)?;
                list_checked = true;
            }
            let sc = *scale.get_or_insert(TimeScale::GPST);
            let (e, rounded) = parse_epoch_fields(path, line, line_no, "an epoch line", sc)?;
            if rounded {
                rounded_lines.push(line_no);
            }
            let t0 = match grid_start {
                Some(t) => t,
                None => {
                    let t = start_cal.to_epoch(sc).ok_or_else(|| {
                        InputError::new(
                            InputErrorKind::Malformed,
                            path,
                            1,
                            chars(4, 31, "start epoch"),
                            first,
                            format!("a start epoch that exists in {}", time::scale_name(sc)),
                        )
                    })?;
                    *grid_start.insert(if start_up { time::add_ns(t, 1) } else { t })
                }
            };
            check_grid(path, line, line_no, t0, e, interval_ns)?;
            let o = *origin.get_or_insert(e);
            current_epoch = Some(time::offset_ns(o, e).ok_or_else(|| {
                InputError::new(
                    InputErrorKind::Malformed,
                    path,
                    line_no,
                    None,
                    line,
                    "an epoch within 292 years of the first",
                )
            })?);
            epochs_seen += 1;
            for s in &mut sats {
                s.pending_velocity = false;
            }
            continue;
        }
        if line.starts_with("EP") || line.starts_with("EV") {
            continue;
        }
        let kind = line.chars().next().unwrap_or(' ');
        if kind == 'P' || kind == 'V' {
            let Some(off) = current_epoch else {
                return Err(InputError::new(
                    InputErrorKind::Malformed,
                    path,
                    line_no,
                    None,
                    line,
                    "an epoch line (`*  YYYY ...`) before the first record",
                )
                .into());
            };
            let id = normalise_id(line.get(1..4).unwrap_or(""));
            let Some(si) = find(&sats, &id) else {
                match unlisted.iter_mut().find(|(u, _)| *u == id) {
                    Some((_, ls)) => ls.push(line_no),
                    None => unlisted.push((id, vec![line_no])),
                }
                continue;
            };
            let xyz = parse_xyz(
                path,
                line,
                line_no,
                if kind == 'P' { "position" } else { "velocity" },
            )?;
            let missing = xyz.contains(&0.0);
            let sat = &mut sats[si];
            if kind == 'P' {
                if missing {
                    sat.missing += 1;
                    sat.pending_velocity = false;
                    continue;
                }
                let o = origin.expect("origin set with the first epoch");
                let eph = sat.eph.get_or_insert_with(|| {
                    let mut e = Ephemeris::new(
                        id.clone(),
                        frame.clone(),
                        "EARTH",
                        o,
                        Source {
                            path: path.to_path_buf(),
                            format: Format::Sp3,
                            segment: si,
                            time_column: chars(4, 31, "epoch"),
                        },
                    );
                    e.metadata = metadata.clone();
                    e
                });
                eph.push(off, Vector3::from(xyz), None, None, line_no);
                sat.pending_velocity = true;
            } else {
                if !sat.pending_velocity {
                    // The position at this epoch was missing: the velocity goes with it.
                    continue;
                }
                if missing {
                    return Err(InputError::new(
                        InputErrorKind::Malformed,
                        path,
                        line_no,
                        None,
                        line,
                        "a velocity for a satellite whose position at this epoch is present",
                    )
                    .into());
                }
                sat.raw_velocities.push(Vector3::from(xyz));
                sat.pending_velocity = false;
            }
            continue;
        }
        if line.trim().is_empty() {
            continue;
        }
        return Err(InputError::new(
            InputErrorKind::Malformed,
            path,
            line_no,
            chars(1, 2, "record type"),
            line,
            "an SP3 record (#, +, ++, %c, %f, %i, /*, *, P, V, EP, EV, EOF)",
        )
        .into());
    }
    if !saw_eof {
        return Err(InputError::new(
            InputErrorKind::Truncated,
            path,
            last_line,
            None,
            "",
            "the EOF line that ends an SP3 file",
        )
        .with_hint("the file may have been cut short")
        .into());
    }
    if !list_checked {
        check_list(&sats, declared_sats, last_line)?;
    }
    if declared_epochs != epochs_seen {
        return Err(InputError::new(
            InputErrorKind::Malformed,
            path,
            1,
            chars(33, 39, "number of epochs"),
            declared_epochs.to_string(),
            format!("the number of epoch lines (`*`) in the file, {epochs_seen}"),
        )
        .into());
    }
    for (id, ls) in &unlisted {
        warnings.push(format!(
            "{}: satellite {id} is not in the header's list: {} skipped ({})",
            path.display(),
            plural(ls.len(), "record"),
            describe_lines(ls)
        ));
    }
    if !rounded_lines.is_empty() {
        warnings.push(format!(
            "{}: {} with more than 9 decimals of seconds rounded to the nanosecond ({})",
            path.display(),
            plural(rounded_lines.len(), "epoch"),
            describe_lines(&rounded_lines)
        ));
    }

    let mut ephemerides = Vec::new();
    for sat in sats.into_iter() {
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
        if has_velocity_flag || !sat.raw_velocities.is_empty() {
            if sat.raw_velocities.len() != eph.len() {
                return Err(InputError::new(
                    InputErrorKind::MissingColumn,
                    path,
                    eph.lines[sat.raw_velocities.len().min(eph.len() - 1)] as usize,
                    None,
                    &sat.id,
                    "a V record after every P record (the header declares velocities)",
                )
                .into());
            }
            let units = velocity_units(
                path,
                &eph,
                &sat.raw_velocities,
                options.velocity_units,
                &mut warnings,
            );
            let f = units.to_km_s();
            eph.velocities = Some(sat.raw_velocities.iter().map(|v| v * f).collect());
            eph.metadata
                .push(("VELOCITY_UNITS".into(), units.name().into()));
        }
        eph.comments = comments.clone();
        eph.rebase_to_first();
        ephemerides.push(eph);
    }
    if ephemerides.is_empty() {
        return Err(InputError::new(
            InputErrorKind::Empty,
            path,
            last_line,
            None,
            "",
            "at least one satellite with a valid position",
        )
        .into());
    }
    Ok(Loaded {
        format: Format::Sp3,
        ephemerides,
        warnings,
    })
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
