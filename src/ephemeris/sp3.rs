//! SP3 (versions a to d) precise orbits: positions (km), optional velocities, many satellites.
//!
//! - One [`Ephemeris`] per satellite, in the order of the header's satellite list.
//! - Time system from the first `%c` line (columns 10-12; `ccc` or blank means GPS, as the
//!   format says for files older than SP3-c). GLONASS time (`GLO`) is rejected.
//! - "Bad or absent" positions are written as 0.000000: a record with any coordinate exactly
//!   zero is a missing sample, skipped and counted, never a point at the origin. Clocks
//!   (999999.999999 when absent) are not used.
//! - Velocity records are in dm/s by the standard; some producers write m/s. Unless
//!   `--velocity-units` says, the unit is decided by comparing |v| with the speed implied by
//!   consecutive positions (the ratio must be within a factor 1.5 of 1e-4, 1e-3 or 1 km/s per
//!   unit), and a non-standard unit is reported as a warning. If it cannot be decided the read
//!   fails with a message, rather than guessing.

use std::path::Path;

use hifitime::{Epoch, TimeScale};
use nalgebra::Vector3;

use super::time::{self, CalendarTime};
use super::{Ephemeris, Format, Frame, FrameKind, Loaded, ReadOptions, Source, VelocityUnits};
use crate::error::{Column, IngestError, InputError, InputErrorKind};

fn field(line: &str, first: usize, last: usize) -> Option<&str> {
    // 1-based inclusive columns.
    if line.len() < first {
        return None;
    }
    let end = last.min(line.len());
    line.get(first - 1..end).map(str::trim)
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

fn parse_epoch_line(
    path: &Path,
    line: &str,
    line_no: usize,
    scale: TimeScale,
) -> Result<Epoch, InputError> {
    let err = || {
        InputError::new(
            InputErrorKind::Malformed,
            path,
            line_no,
            Some(Column::Chars {
                first: 4,
                last: 31,
                name: "epoch".into(),
            }),
            line.trim_end(),
            "an epoch line `*  YYYY MM DD hh mm ss.ssssssss`",
        )
    };
    let parts: Vec<&str> = line[1..].split_whitespace().collect();
    if parts.len() < 6 {
        return Err(err());
    }
    let num = |s: &str| s.parse::<u32>().ok();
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
    let mut nanos = 0u32;
    for (i, c) in frac.chars().enumerate() {
        if i >= 9 {
            break;
        }
        let Some(dg) = c.to_digit(10) else {
            return Err(err());
        };
        nanos += dg * 10u32.pow(8 - i as u32);
    }
    if mo == 0 || mo > 12 || d == 0 || d > 31 || h > 23 || mi > 59 || s > 60 {
        return Err(err());
    }
    CalendarTime {
        year: y as i32,
        month: mo as u8,
        day: d as u8,
        hour: h as u8,
        minute: mi as u8,
        second: s as u8,
        nanos,
    }
    .to_epoch(scale)
    .ok_or_else(err)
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
    let text = String::from_utf8_lossy(bytes);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
    let (_, first) = lines.next().unwrap_or((1, ""));
    let version = first.chars().nth(1).unwrap_or(' ');
    let has_velocity_flag = first.chars().nth(2) == Some('V');
    let frame_name = field(first, 47, 51).unwrap_or("").to_string();
    let declared_epochs: Option<usize> = field(first, 33, 39).and_then(|s| s.parse().ok());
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
    ];
    let mut sats: Vec<Sat> = Vec::new();
    let mut declared_sats: Option<usize> = None;
    let mut scale: Option<TimeScale> = None;
    let mut comments = Vec::new();
    let mut current_epoch: Option<i64> = None;
    let mut origin: Option<Epoch> = None;
    let mut epochs_seen = 0usize;
    let mut saw_eof = false;
    let mut last_line = 1;
    let frame = Frame::from_name(&frame_name);
    let mut warnings = Vec::new();

    let find = |sats: &Vec<Sat>, id: &str| sats.iter().position(|s| s.id == id);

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
        if line.starts_with("##") {
            continue;
        }
        if line.starts_with("++") {
            continue;
        }
        if let Some(rest) = line.strip_prefix('+') {
            if declared_sats.is_none() {
                declared_sats = field(line, 4, 6).and_then(|s| s.parse().ok());
                if declared_sats.is_none() {
                    return Err(InputError::new(
                        InputErrorKind::Malformed,
                        path,
                        line_no,
                        Some(Column::Chars {
                            first: 4,
                            last: 6,
                            name: "number of satellites".into(),
                        }),
                        line,
                        "the number of satellites",
                    )
                    .into());
                }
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
                if sats.len() < declared_sats.unwrap_or(usize::MAX) {
                    sats.push(Sat {
                        id: normalise_id(raw),
                        eph: None,
                        raw_velocities: Vec::new(),
                        missing: 0,
                        pending_velocity: false,
                    });
                }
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
                            Some(Column::Chars {
                                first: 10,
                                last: 12,
                                name: "time system".into(),
                            }),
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
            let sc = *scale.get_or_insert(TimeScale::GPST);
            let e = parse_epoch_line(path, line, line_no, sc)?;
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
                return Err(InputError::new(
                    InputErrorKind::UnknownColumn,
                    path,
                    line_no,
                    Some(Column::Chars {
                        first: 2,
                        last: 4,
                        name: "satellite id".into(),
                    }),
                    &id,
                    "a satellite listed in the header's + lines",
                )
                .into());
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
                            time_column: Some(Column::Chars {
                                first: 4,
                                last: 31,
                                name: "epoch".into(),
                            }),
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
            Some(Column::Chars {
                first: 1,
                last: 2,
                name: "record type".into(),
            }),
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
    if let Some(n) = declared_epochs
        && n != epochs_seen
    {
        warnings.push(format!(
            "{}: header declares {n} epochs, the file has {epochs_seen}",
            path.display()
        ));
    }
    if frame.kind != FrameKind::EarthFixed {
        warnings.push(format!(
            "{}: SP3 coordinate system `{frame_name}` is not a known Earth-fixed frame name; kept as given",
            path.display()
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
        let Some(mut eph) = sat.eph else { continue };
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
            )?;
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

/// Decides the unit of raw SP3 velocities (see the module docs).
fn velocity_units(
    path: &Path,
    eph: &Ephemeris,
    raw: &[Vector3<f64>],
    forced: Option<VelocityUnits>,
    warnings: &mut Vec<String>,
) -> Result<VelocityUnits, InputError> {
    let candidates = [
        VelocityUnits::DmPerS,
        VelocityUnits::MPerS,
        VelocityUnits::KmPerS,
    ];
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
    let describe = |r: Option<f64>| match r {
        Some(r) => format!("|dr/dt| / |v| = {r:.3e} km/s per file unit"),
        None => "no pair of epochs closer than 30 minutes to compare".to_string(),
    };
    match (forced, decided) {
        (Some(f), Some(d)) if f != d => {
            warnings.push(format!(
                "{}: {}: --velocity-units {} used as asked, but the positions imply {} ({})",
                path.display(),
                eph.object,
                f.name(),
                d.name(),
                describe(ratio)
            ));
            Ok(f)
        }
        (Some(f), _) => Ok(f),
        (None, Some(d)) => {
            if d != VelocityUnits::DmPerS {
                warnings.push(format!(
                    "{}: {}: velocities are in {}, not the standard dm/s ({}); pass --velocity-units to override",
                    path.display(),
                    eph.object,
                    d.name(),
                    describe(ratio)
                ));
            }
            Ok(d)
        }
        (None, None) => Err(InputError::new(
            InputErrorKind::AmbiguousUnits,
            path,
            eph.lines[0] as usize,
            None,
            &eph.object,
            format!(
                "velocities consistent with the positions in dm/s, m/s or km/s ({})",
                describe(ratio)
            ),
        )
        .with_hint("pass --velocity-units dm/s|m/s|km/s")),
    }
}
