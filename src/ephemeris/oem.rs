//! CCSDS Orbit Ephemeris Message (502.0-B-2 and -B-3), KVN form: reader and writer; and the
//! segment logic shared with the XML reader ([`super::oem_xml`]).
//!
//! Kept from each segment: OBJECT_NAME (the ephemeris' `object`), OBJECT_ID (`object_alias`),
//! CENTER_NAME, REF_FRAME, TIME_SYSTEM, every other metadata keyword in order (START_TIME,
//! USEABLE_*, INTERPOLATION, INTERPOLATION_DEGREE, ...), comments, optional accelerations and
//! the covariance blocks (EPOCH, COV_REF_FRAME and the 21 lower-triangular values).

use std::io::Write;
use std::path::Path;

use hifitime::{Epoch, TimeScale};
use nalgebra::{Matrix6, Vector3};

use super::time::{self, format_calendar, scale_name};
use super::{Covariance, Ephemeris, Format, Frame, Loaded, Source};
use crate::error::{Column, IngestError, InputError, InputErrorKind, OutputError};

/// OEM versions kappa reads.
pub const VERSIONS: [&str; 3] = ["1.0", "2.0", "3.0"];

/// Metadata keywords every segment must have.
pub const REQUIRED_META: [&str; 6] = [
    "OBJECT_NAME",
    "OBJECT_ID",
    "CENTER_NAME",
    "REF_FRAME",
    "TIME_SYSTEM",
    "START_TIME",
];

/// One segment's metadata, with the line of each keyword.
#[derive(Debug, Default, Clone)]
pub struct SegmentMeta {
    pub items: Vec<(String, String, usize)>,
    pub comments: Vec<String>,
    /// Line where the metadata block starts.
    pub line: usize,
}

impl SegmentMeta {
    pub fn get(&self, key: &str) -> Option<&(String, String, usize)> {
        self.items.iter().find(|(k, _, _)| k == key)
    }
}

/// Validates a segment's metadata and builds the (empty) ephemeris and its time scale.
pub fn start_segment(
    path: &Path,
    meta: &SegmentMeta,
    format: Format,
    segment: usize,
) -> Result<(Ephemeris, TimeScale), InputError> {
    for key in REQUIRED_META {
        if meta.get(key).is_none() {
            return Err(InputError::new(
                InputErrorKind::MissingColumn,
                path,
                meta.line,
                None,
                "META_START",
                format!(
                    "the keyword {key} in the metadata block (required: {})",
                    REQUIRED_META.join(", ")
                ),
            ));
        }
    }
    let (_, ts, ts_line) = meta.get("TIME_SYSTEM").unwrap();
    let scale = time::scale_from_name(ts).ok_or_else(|| {
        InputError::new(
            InputErrorKind::Unsupported,
            path,
            *ts_line,
            Some(Column::At {
                column: 1,
                name: "TIME_SYSTEM".into(),
            }),
            ts,
            format!("a time system kappa supports: {}", time::SCALE_NAMES),
        )
    })?;
    let (_, start, start_line) = meta.get("START_TIME").unwrap();
    let origin = parse_epoch(path, start, *start_line, "START_TIME", scale)?;
    let object = meta.get("OBJECT_NAME").unwrap().1.clone();
    let mut e = Ephemeris::new(
        object,
        Frame::from_name(&meta.get("REF_FRAME").unwrap().1),
        meta.get("CENTER_NAME").unwrap().1.clone(),
        origin,
        Source {
            path: path.to_path_buf(),
            format,
            segment,
            time_column: Some(Column::At {
                column: 1,
                name: "EPOCH".into(),
            }),
        },
    );
    e.object_alias = Some(meta.get("OBJECT_ID").unwrap().1.clone());
    e.metadata = meta
        .items
        .iter()
        .filter(|(k, _, _)| {
            !matches!(
                k.as_str(),
                "OBJECT_NAME" | "OBJECT_ID" | "CENTER_NAME" | "REF_FRAME" | "TIME_SYSTEM"
            )
        })
        .map(|(k, v, _)| (k.clone(), v.clone()))
        .collect();
    e.comments = meta.comments.clone();
    Ok((e, scale))
}

/// Parses an OEM epoch in the segment's scale.
pub fn parse_epoch(
    path: &Path,
    text: &str,
    line: usize,
    name: &str,
    scale: TimeScale,
) -> Result<Epoch, InputError> {
    time::parse_calendar(text)
        .and_then(|(c, _)| c.to_epoch(scale))
        .ok_or_else(|| {
            InputError::new(
                InputErrorKind::Malformed,
                path,
                line,
                Some(Column::At {
                    column: 1,
                    name: name.into(),
                }),
                text,
                "an epoch YYYY-MM-DDThh:mm:ss[.f] or YYYY-DDDThh:mm:ss[.f]",
            )
        })
}

/// Parses one finite number.
pub fn parse_number(
    path: &Path,
    text: &str,
    line: usize,
    column: Column,
) -> Result<f64, InputError> {
    match fast_float2::parse::<f64, _>(text.trim()) {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(InputError::new(
            InputErrorKind::NonFinite,
            path,
            line,
            Some(column),
            text,
            "a finite number",
        )),
        Err(_) => Err(InputError::new(
            InputErrorKind::Malformed,
            path,
            line,
            Some(column),
            text,
            "a decimal number",
        )),
    }
}

/// Fills a symmetric 6x6 matrix from 21 lower-triangular values in row order.
pub fn lower_triangular(values: &[f64]) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    let mut k = 0;
    for i in 0..6 {
        for j in 0..=i {
            m[(i, j)] = values[k];
            m[(j, i)] = values[k];
            k += 1;
        }
    }
    m
}

fn checked_offset(path: &Path, origin: Epoch, e: Epoch, line: usize) -> Result<i64, InputError> {
    time::offset_ns(origin, e).ok_or_else(|| {
        InputError::new(
            InputErrorKind::Malformed,
            path,
            line,
            None,
            format_calendar(e, 3),
            "an epoch within 292 years of START_TIME",
        )
    })
}

enum State {
    Header,
    Meta(SegmentMeta),
    Data,
    Covariance,
}

const STATE_FIELDS: [&str; 10] = [
    "EPOCH", "X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT", "X_DDOT", "Y_DDOT", "Z_DDOT",
];

/// Reads an OEM in KVN form.
pub fn read(path: &Path, bytes: &[u8]) -> Result<Loaded, IngestError> {
    let text = String::from_utf8_lossy(bytes);
    let mut state = State::Header;
    let mut version_seen = false;
    let mut segments: Vec<Ephemeris> = Vec::new();
    let mut current: Option<(Ephemeris, TimeScale)> = None;
    let mut data_fields: Option<usize> = None;
    // Covariance in progress: epoch offset, frame, values, start line.
    let mut cov: Option<(i64, Option<String>, Vec<f64>, usize)> = None;
    let mut last_line = 0;
    let ends_with_newline = bytes.last() == Some(&b'\n');
    let line_count = text.lines().count();

    let finish_cov = |cov: &mut Option<(i64, Option<String>, Vec<f64>, usize)>,
                      seg: &mut Ephemeris,
                      line: usize|
     -> Result<(), InputError> {
        if let Some((off, frame, values, start)) = cov.take() {
            if values.len() != 21 {
                return Err(InputError::new(
                    InputErrorKind::FieldCount,
                    path,
                    line,
                    None,
                    format!("{} values", values.len()),
                    format!("21 lower-triangular covariance values for the block at line {start}"),
                ));
            }
            seg.covariances.push(Covariance {
                offset_ns: off,
                frame,
                matrix: lower_triangular(&values),
                line: start,
            });
        }
        Ok(())
    };

    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        last_line = line_no;
        let line = raw.trim();
        if line.is_empty() {
            continue;
        }
        let (keyword, value) = match line.split_once('=') {
            Some((k, v)) => (k.trim(), Some(v.trim())),
            None => (line.split_whitespace().next().unwrap_or(""), None),
        };
        if keyword == "COMMENT" || line.starts_with("COMMENT") {
            let c = line
                .strip_prefix("COMMENT")
                .unwrap_or("")
                .trim()
                .to_string();
            match (&mut state, &mut current) {
                (State::Meta(m), _) => m.comments.push(c),
                (_, Some((seg, _))) => seg.comments.push(c),
                _ => {}
            }
            continue;
        }
        match &mut state {
            State::Header => {
                if !version_seen {
                    if keyword != "CCSDS_OEM_VERS" {
                        return Err(InputError::new(
                            InputErrorKind::MissingColumn,
                            path,
                            line_no,
                            None,
                            line,
                            "CCSDS_OEM_VERS = <version> as the first keyword",
                        )
                        .into());
                    }
                    let v = value.unwrap_or("");
                    if !VERSIONS.contains(&v) {
                        return Err(InputError::new(
                            InputErrorKind::Unsupported,
                            path,
                            line_no,
                            Some(Column::At {
                                column: 1,
                                name: "CCSDS_OEM_VERS".into(),
                            }),
                            v,
                            format!("an OEM version kappa reads ({})", VERSIONS.join(", ")),
                        )
                        .into());
                    }
                    version_seen = true;
                    continue;
                }
                if keyword == "META_START" {
                    state = State::Meta(SegmentMeta {
                        line: line_no,
                        ..Default::default()
                    });
                    continue;
                }
                if value.is_none() {
                    return Err(InputError::new(
                        InputErrorKind::Malformed,
                        path,
                        line_no,
                        None,
                        line,
                        "a header line KEYWORD = value, or META_START",
                    )
                    .into());
                }
            }
            State::Meta(m) => {
                if keyword == "META_STOP" {
                    let (seg, scale) = start_segment(path, m, Format::OemKvn, segments.len())?;
                    current = Some((seg, scale));
                    data_fields = None;
                    state = State::Data;
                    continue;
                }
                let Some(v) = value else {
                    return Err(InputError::new(
                        InputErrorKind::Malformed,
                        path,
                        line_no,
                        None,
                        line,
                        "a metadata line KEYWORD = value, or META_STOP",
                    )
                    .into());
                };
                m.items.push((keyword.to_string(), v.to_string(), line_no));
            }
            State::Data => {
                if keyword == "META_START" {
                    let (seg, _) = current.take().expect("segment open");
                    segments.push(seg);
                    state = State::Meta(SegmentMeta {
                        line: line_no,
                        ..Default::default()
                    });
                    continue;
                }
                if keyword == "COVARIANCE_START" {
                    state = State::Covariance;
                    continue;
                }
                let (seg, scale) = current.as_mut().expect("segment open");
                let fields: Vec<&str> = line.split_whitespace().collect();
                let n = fields.len();
                if n != 7 && n != 10 {
                    let truncated = line_no == line_count && !ends_with_newline;
                    return Err(InputError::new(
                        if truncated { InputErrorKind::Truncated } else { InputErrorKind::FieldCount },
                        path,
                        line_no,
                        None,
                        line,
                        format!("an epoch and 6 state values (or 9 with accelerations), found {n} fields"),
                    )
                    .into());
                }
                match data_fields {
                    None => data_fields = Some(n),
                    Some(m) if m != n => {
                        return Err(InputError::new(
                            InputErrorKind::FieldCount,
                            path,
                            line_no,
                            None,
                            line,
                            format!("{m} fields like the segment's first data line"),
                        )
                        .into());
                    }
                    _ => {}
                }
                let epoch = parse_epoch(path, fields[0], line_no, "EPOCH", *scale)?;
                let off = checked_offset(path, seg.origin, epoch, line_no)?;
                let mut v = [0.0; 9];
                for k in 1..n {
                    v[k - 1] = parse_number(
                        path,
                        fields[k],
                        line_no,
                        Column::Field {
                            number: k + 1,
                            name: STATE_FIELDS[k].into(),
                        },
                    )?;
                }
                seg.push(
                    off,
                    Vector3::new(v[0], v[1], v[2]),
                    Some(Vector3::new(v[3], v[4], v[5])),
                    (n == 10).then(|| Vector3::new(v[6], v[7], v[8])),
                    line_no,
                );
            }
            State::Covariance => {
                let (seg, scale) = current.as_mut().expect("segment open");
                if keyword == "COVARIANCE_STOP" {
                    finish_cov(&mut cov, seg, line_no)?;
                    state = State::Data;
                    continue;
                }
                if keyword == "EPOCH" {
                    finish_cov(&mut cov, seg, line_no)?;
                    let e = parse_epoch(path, value.unwrap_or(""), line_no, "EPOCH", *scale)?;
                    cov = Some((
                        checked_offset(path, seg.origin, e, line_no)?,
                        None,
                        Vec::with_capacity(21),
                        line_no,
                    ));
                    continue;
                }
                if keyword == "COV_REF_FRAME" {
                    if let Some(c) = cov.as_mut() {
                        c.1 = value.map(str::to_string);
                    }
                    continue;
                }
                let Some(c) = cov.as_mut() else {
                    return Err(InputError::new(
                        InputErrorKind::Malformed,
                        path,
                        line_no,
                        None,
                        line,
                        "EPOCH = <epoch> to start a covariance matrix",
                    )
                    .into());
                };
                for (k, f) in line.split_whitespace().enumerate() {
                    let x = parse_number(
                        path,
                        f,
                        line_no,
                        Column::Field {
                            number: k + 1,
                            name: "covariance".into(),
                        },
                    )?;
                    c.2.push(x);
                }
                if c.2.len() > 21 {
                    return Err(InputError::new(
                        InputErrorKind::FieldCount,
                        path,
                        line_no,
                        None,
                        line,
                        "21 lower-triangular covariance values per matrix",
                    )
                    .into());
                }
            }
        }
    }
    match state {
        State::Meta(_) => {
            return Err(InputError::new(
                InputErrorKind::Truncated,
                path,
                last_line,
                None,
                "",
                "META_STOP to close the metadata block",
            )
            .with_hint("the file may have been cut short")
            .into());
        }
        State::Covariance => {
            return Err(InputError::new(
                InputErrorKind::Truncated,
                path,
                last_line,
                None,
                "",
                "COVARIANCE_STOP to close the covariance block",
            )
            .with_hint("the file may have been cut short")
            .into());
        }
        State::Header => {
            return Err(InputError::new(
                InputErrorKind::Empty,
                path,
                last_line,
                None,
                "",
                "at least one META_START ... META_STOP segment with data",
            )
            .into());
        }
        State::Data => {}
    }
    if let Some((seg, _)) = current.take() {
        segments.push(seg);
    }
    for s in &segments {
        if s.is_empty() {
            return Err(InputError::new(
                InputErrorKind::Empty,
                path,
                s.source.segment + 1,
                None,
                &s.object,
                "at least one state vector in every segment",
            )
            .into());
        }
    }
    for s in &mut segments {
        let shift = s.offsets_ns[0];
        if shift != 0 {
            s.rebase_to_first();
        }
    }
    Ok(Loaded {
        format: Format::OemKvn,
        ephemerides: segments,
        warnings: Vec::new(),
    })
}

/// Writes ephemerides as an OEM 2.0 KVN message, one segment each. OEM requires velocities;
/// accelerations are written when present. `creation_date` is the CREATION_DATE text.
pub fn write<W: Write>(
    out: &mut W,
    ephemerides: &[Ephemeris],
    path: &Path,
    creation_date: &str,
) -> Result<(), OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    for e in ephemerides {
        if e.velocities.is_none() {
            return Err(OutputError::Unrepresentable {
                path: path.to_path_buf(),
                format: "CCSDS OEM".into(),
                reason: format!(
                    "object {} has no velocities, which OEM requires; write CSV instead",
                    e.object
                ),
            });
        }
        if e.is_empty() {
            return Err(OutputError::Unrepresentable {
                path: path.to_path_buf(),
                format: "CCSDS OEM".into(),
                reason: format!("object {} has no samples", e.object),
            });
        }
    }
    let mut w = std::io::BufWriter::new(out);
    let mut buf = ryu::Buffer::new();
    writeln!(w, "CCSDS_OEM_VERS = 2.0").map_err(io)?;
    writeln!(w, "CREATION_DATE = {creation_date}").map_err(io)?;
    writeln!(w, "ORIGINATOR = kappa {}", env!("CARGO_PKG_VERSION")).map_err(io)?;
    for e in ephemerides {
        writeln!(w, "\nMETA_START").map_err(io)?;
        writeln!(w, "OBJECT_NAME = {}", e.object).map_err(io)?;
        writeln!(
            w,
            "OBJECT_ID = {}",
            e.object_alias.as_deref().unwrap_or(&e.object)
        )
        .map_err(io)?;
        writeln!(w, "CENTER_NAME = {}", e.center).map_err(io)?;
        writeln!(w, "REF_FRAME = {}", e.frame.name).map_err(io)?;
        writeln!(w, "TIME_SYSTEM = {}", scale_name(e.time_scale())).map_err(io)?;
        writeln!(w, "START_TIME = {}", e.epoch_text(0, 3)).map_err(io)?;
        writeln!(w, "STOP_TIME = {}", e.epoch_text(e.len() - 1, 3)).map_err(io)?;
        for (k, v) in &e.metadata {
            if matches!(
                k.as_str(),
                "USEABLE_START_TIME"
                    | "USEABLE_STOP_TIME"
                    | "INTERPOLATION"
                    | "INTERPOLATION_DEGREE"
            ) {
                writeln!(w, "{k} = {v}").map_err(io)?;
            }
        }
        writeln!(w, "META_STOP\n").map_err(io)?;
        for c in &e.comments {
            writeln!(w, "COMMENT {c}").map_err(io)?;
        }
        let vel = e.velocities.as_ref().unwrap();
        let mut line = String::with_capacity(200);
        for i in 0..e.len() {
            line.clear();
            line.push_str(&e.epoch_text(i, 3));
            let vals = [e.positions[i], vel[i]];
            for v in vals.iter().chain(e.accelerations.as_ref().map(|a| &a[i])) {
                for k in 0..3 {
                    line.push(' ');
                    line.push_str(buf.format(v[k]));
                }
            }
            writeln!(w, "{line}").map_err(io)?;
        }
        if !e.covariances.is_empty() {
            writeln!(w, "\nCOVARIANCE_START").map_err(io)?;
            for c in &e.covariances {
                writeln!(
                    w,
                    "EPOCH = {}",
                    time::format_calendar_in(
                        time::add_ns(e.origin, c.offset_ns),
                        e.time_scale(),
                        3
                    )
                )
                .map_err(io)?;
                if let Some(f) = &c.frame {
                    writeln!(w, "COV_REF_FRAME = {f}").map_err(io)?;
                }
                for i in 0..6 {
                    let row: Vec<String> = (0..=i)
                        .map(|j| buf.format(c.matrix[(i, j)]).to_string())
                        .collect();
                    writeln!(w, "{}", row.join(" ")).map_err(io)?;
                }
            }
            writeln!(w, "COVARIANCE_STOP").map_err(io)?;
        }
    }
    w.flush().map_err(io)?;
    Ok(())
}
