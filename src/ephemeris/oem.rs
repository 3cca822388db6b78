//! CCSDS Orbit Ephemeris Message (502.0-B-2 and -B-3), KVN form: reader and writer; and the
//! segment logic shared with the XML reader (`super::oem_xml`).
//!
//! Kept from each segment: OBJECT_NAME (the ephemeris' `object`), OBJECT_ID (`object_alias`),
//! CENTER_NAME, REF_FRAME, TIME_SYSTEM, every other metadata keyword in order (START_TIME,
//! USEABLE_*, STOP_TIME, INTERPOLATION, INTERPOLATION_DEGREE, ...), comments (the header's,
//! the metadata's and the data's, in that order), optional accelerations and the covariance
//! blocks (EPOCH, COV_REF_FRAME and the 21 lower-triangular values).
//!
//! What the reader refuses, each at its line: a keyword the standard does not define for the
//! header or the metadata, or given twice; a REF_FRAME or CENTER_NAME kappa does not
//! understand (`super::frame_names`) or that do not go together; a state outside
//! [START_TIME, STOP_TIME], a USEABLE_START_TIME or USEABLE_STOP_TIME outside them, a
//! STOP_TIME before START_TIME; a line longer than [`MAX_LINE_BYTES`]. A UTF-8 byte-order
//! mark is skipped.
//!
//! What it decides and says in [`Loaded::warnings`]: epochs with more than nine decimals of
//! seconds are rounded to the nanosecond; accelerations are optional per state line in
//! CCSDS, but an [`Ephemeris`] holds them for all samples or none, so when only some states
//! of a segment carry them they are dropped (never filled in), naming the lines.

use std::io::Write;
use std::path::Path;

use hifitime::{Epoch, TimeScale};
use nalgebra::{Matrix6, Vector3};

use super::detect;
use super::frame_names;
use super::{Covariance, Ephemeris, Format, Loaded, Source};
use crate::ephemeris::IngestError;
use crate::input::{Column, InputError, InputErrorKind};
use crate::output::OutputError;
use crate::time::{self, scale_name};

/// OEM versions kappa reads.
pub const VERSIONS: [&str; 3] = ["1.0", "2.0", "3.0"];

/// Longest KVN line kappa reads, bytes. A keyword line or a state line is under 300
/// characters (an epoch and nine numbers of at most 25 characters each); 64 KiB is two
/// hundred times that, and bounds what a stream without newlines can make one line.
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// Metadata keywords every segment must have.
pub const REQUIRED_META: [&str; 6] = [
    "OBJECT_NAME",
    "OBJECT_ID",
    "CENTER_NAME",
    "REF_FRAME",
    "TIME_SYSTEM",
    "START_TIME",
];

/// The metadata keywords of an OEM segment (502.0-B-2 table 5-3, 502.0-B-3 table 5-3), in
/// the standard's order; COMMENT lines are kept apart.
pub const META_KEYWORDS: [&str; 12] = [
    "OBJECT_NAME",
    "OBJECT_ID",
    "CENTER_NAME",
    "REF_FRAME",
    "REF_FRAME_EPOCH",
    "TIME_SYSTEM",
    "START_TIME",
    "USEABLE_START_TIME",
    "USEABLE_STOP_TIME",
    "STOP_TIME",
    "INTERPOLATION",
    "INTERPOLATION_DEGREE",
];

/// The header keywords of an OEM after CCSDS_OEM_VERS (CLASSIFICATION and MESSAGE_ID are
/// 502.0-B-3's); COMMENT lines are kept apart.
pub const HEADER_KEYWORDS: [&str; 4] = [
    "CREATION_DATE",
    "ORIGINATOR",
    "CLASSIFICATION",
    "MESSAGE_ID",
];

/// The time systems kappa writes: the CCSDS names of the scales it reads. Files in other
/// scales (Galileo, BeiDou, QZSS system time from SP3) have no CCSDS TIME_SYSTEM value.
const WRITABLE_SCALES: [TimeScale; 5] = [
    TimeScale::UTC,
    TimeScale::TAI,
    TimeScale::TT,
    TimeScale::TDB,
    TimeScale::GPST,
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

    /// Adds a keyword; one the standard does not define for the metadata, or one already
    /// given, is an error at its line (`column` locates it, for XML).
    pub fn push(
        &mut self,
        path: &Path,
        key: &str,
        value: &str,
        line: usize,
        column: Column,
    ) -> Result<(), InputError> {
        if !META_KEYWORDS.contains(&key) {
            return Err(InputError::new(
                InputErrorKind::UnknownColumn,
                path,
                line,
                Some(column),
                key,
                format!(
                    "an OEM metadata keyword: COMMENT, {}, or META_STOP",
                    META_KEYWORDS.join(", ")
                ),
            ));
        }
        if let Some((_, _, first)) = self.get(key) {
            return Err(InputError::new(
                InputErrorKind::Malformed,
                path,
                line,
                Some(column),
                format!("{key} = {value}"),
                format!("{key} once per metadata block (it is given at line {first})"),
            ));
        }
        self.items.push((key.to_string(), value.to_string(), line));
        Ok(())
    }
}

/// A segment being read: the ephemeris, its time scale and span, and what the reader must
/// settle at the end (accelerations on some lines only, rounded epochs).
#[derive(Debug)]
pub struct Segment {
    pub eph: Ephemeris,
    pub scale: TimeScale,
    /// START_TIME's line.
    start_line: usize,
    /// STOP_TIME, ns from START_TIME, and its line.
    stop: Option<(i64, usize)>,
    /// Per state, the acceleration the line gave.
    accelerations: Vec<Option<Vector3<f64>>>,
    /// Lines of epochs rounded to the nanosecond.
    rounded: Vec<usize>,
    /// Line of META_START (or of the XML metadata element).
    meta_line: usize,
}

fn keyword_column(key: &str) -> Column {
    Column::At {
        column: 1,
        name: key.into(),
    }
}

/// Validates a segment's metadata and starts the segment. `column_of` gives the column of a
/// keyword's value (1 for KVN; the element's for XML), for errors.
pub fn start_segment(
    path: &Path,
    meta: &SegmentMeta,
    format: Format,
    segment: usize,
    column_of: &dyn Fn(&str) -> Column,
) -> Result<Segment, InputError> {
    check_required(path, meta)?;
    let keywords = Keywords {
        path,
        meta,
        column_of,
    };
    let (scale, frame) = keywords.scale_and_frame()?;
    let span = keywords.span(scale)?;
    keywords.check_interpolation_degree()?;
    let value = |key: &str| meta.get(key).unwrap().1.clone();
    let mut e = Ephemeris::new(
        value("OBJECT_NAME"),
        frame,
        value("CENTER_NAME"),
        span.origin,
        Source {
            path: path.to_path_buf(),
            format,
            segment,
            time_column: Some(keyword_column("EPOCH")),
        },
    );
    e.object_alias = Some(value("OBJECT_ID"));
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
    Ok(Segment {
        eph: e,
        scale,
        start_line: span.start_line,
        stop: span.stop,
        accelerations: Vec::new(),
        rounded: span.rounded,
        meta_line: meta.line,
    })
}

/// Every keyword of [`REQUIRED_META`] is there.
fn check_required(path: &Path, meta: &SegmentMeta) -> Result<(), InputError> {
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
    Ok(())
}

/// A segment's metadata with where to point errors at.
struct Keywords<'a> {
    path: &'a Path,
    meta: &'a SegmentMeta,
    column_of: &'a dyn Fn(&str) -> Column,
}

/// A segment's span as its metadata gives it.
struct Span {
    /// START_TIME, and its line.
    origin: Epoch,
    start_line: usize,
    /// STOP_TIME, ns from START_TIME, and its line.
    stop: Option<(i64, usize)>,
    /// Lines of epochs rounded to the nanosecond.
    rounded: Vec<usize>,
}

impl Keywords<'_> {
    /// The value and line of a keyword that is there.
    fn value(&self, key: &str) -> (&str, usize) {
        let (_, v, line) = self.meta.get(key).unwrap();
        (v, *line)
    }

    /// An error of `kind` at the value of `key`.
    fn error(&self, kind: InputErrorKind, key: &str, expected: String) -> InputError {
        let (v, line) = self.value(key);
        InputError::new(
            kind,
            self.path,
            line,
            Some((self.column_of)(key)),
            v,
            expected,
        )
    }

    /// TIME_SYSTEM, REF_FRAME and CENTER_NAME: ones kappa understands, and a centre that
    /// goes with the frame.
    fn scale_and_frame(&self) -> Result<(TimeScale, super::Frame), InputError> {
        let unsupported =
            |key: &str, expected: String| self.error(InputErrorKind::Unsupported, key, expected);
        let (ts, _) = self.value("TIME_SYSTEM");
        let scale = time::scale_from_name(ts).ok_or_else(|| {
            unsupported(
                "TIME_SYSTEM",
                format!("a time system kappa supports: {}", time::SCALE_NAMES),
            )
        })?;
        let (frame_name, _) = self.value("REF_FRAME");
        let frame = frame_names::frame(frame_name)
            .map_err(|r| unsupported("REF_FRAME", frame_names::expected(r)))?;
        let (center, _) = self.value("CENTER_NAME");
        if !frame_names::center_known(center) {
            return Err(unsupported(
                "CENTER_NAME",
                format!("a centre kappa understands: {}", frame_names::CENTERS),
            ));
        }
        frame_names::check_center(frame_name, center).map_err(|e| unsupported("CENTER_NAME", e))?;
        Ok((scale, frame))
    }

    /// The epoch of `key` in `scale`, if given, with its line (a rounded one noted).
    fn epoch(
        &self,
        key: &str,
        scale: TimeScale,
        rounded: &mut Vec<usize>,
    ) -> Result<Option<(Epoch, usize)>, InputError> {
        let Some((_, text, line)) = self.meta.get(key) else {
            return Ok(None);
        };
        let (e, r) = parse_epoch_rounded(self.path, text, *line, (self.column_of)(key), scale)?;
        if r {
            rounded.push(*line);
        }
        Ok(Some((e, *line)))
    }

    /// START_TIME, STOP_TIME at or after it, USEABLE_START_TIME and USEABLE_STOP_TIME
    /// within them and in order; REF_FRAME_EPOCH an epoch.
    fn span(&self, scale: TimeScale) -> Result<Span, InputError> {
        let mut rounded = Vec::new();
        let (origin, start_line) = self
            .epoch("START_TIME", scale, &mut rounded)?
            .expect("START_TIME is required");
        let stop = self.epoch("STOP_TIME", scale, &mut rounded)?;
        let useable_start = self.epoch("USEABLE_START_TIME", scale, &mut rounded)?;
        let useable_stop = self.epoch("USEABLE_STOP_TIME", scale, &mut rounded)?;
        self.epoch("REF_FRAME_EPOCH", scale, &mut rounded)?;
        let span_error =
            |key: &str, expected: String| self.error(InputErrorKind::Malformed, key, expected);
        let offset = |e: Epoch, key: &str| {
            time::offset_ns(origin, e)
                .ok_or_else(|| span_error(key, "an epoch within 292 years of START_TIME".into()))
        };
        let stop = match stop {
            Some((e, line)) => {
                let off = offset(e, "STOP_TIME")?;
                if off < 0 {
                    return Err(span_error(
                        "STOP_TIME",
                        format!("a STOP_TIME at or after START_TIME (line {start_line})"),
                    ));
                }
                Some((off, line))
            }
            None => None,
        };
        let bounds = span_text(start_line, stop.map(|s| s.1));
        let mut useable = [0i64; 2];
        for (k, (key, given)) in [
            ("USEABLE_START_TIME", useable_start),
            ("USEABLE_STOP_TIME", useable_stop),
        ]
        .into_iter()
        .enumerate()
        {
            if let Some((e, _)) = given {
                let off = offset(e, key)?;
                if off < 0 || stop.is_some_and(|(s, _)| off > s) {
                    return Err(span_error(key, format!("an epoch within {bounds}")));
                }
                useable[k] = off;
            }
        }
        if let (Some(_), Some(_)) = (useable_start, useable_stop)
            && useable[1] < useable[0]
        {
            return Err(span_error(
                "USEABLE_STOP_TIME",
                "a USEABLE_STOP_TIME at or after USEABLE_START_TIME".into(),
            ));
        }
        Ok(Span {
            origin,
            start_line,
            stop,
            rounded,
        })
    }

    /// INTERPOLATION_DEGREE, if given, a whole number.
    fn check_interpolation_degree(&self) -> Result<(), InputError> {
        if let Some((_, text, line)) = self.meta.get("INTERPOLATION_DEGREE")
            && text.parse::<u32>().is_err()
        {
            return Err(InputError::new(
                InputErrorKind::Malformed,
                self.path,
                *line,
                Some((self.column_of)("INTERPOLATION_DEGREE")),
                text,
                "a whole number of degrees of interpolation",
            ));
        }
        Ok(())
    }
}

/// "START_TIME (line 9) and STOP_TIME (line 12)", or with no STOP_TIME.
fn span_text(start_line: usize, stop_line: Option<usize>) -> String {
    match stop_line {
        Some(l) => format!("START_TIME (line {start_line}) and STOP_TIME (line {l})"),
        None => format!("START_TIME (line {start_line}) and later"),
    }
}

impl Segment {
    /// Parses an epoch of this segment as ns from START_TIME (a state's or a covariance's;
    /// more than nine decimals are rounded and counted for the warning).
    pub fn offset(
        &mut self,
        path: &Path,
        text: &str,
        line: usize,
        column: Column,
    ) -> Result<i64, InputError> {
        let (e, rounded) = parse_epoch_rounded(path, text, line, column.clone(), self.scale)?;
        if rounded {
            self.rounded.push(line);
        }
        time::offset_ns(self.eph.origin, e).ok_or_else(|| {
            InputError::new(
                InputErrorKind::Malformed,
                path,
                line,
                Some(column),
                text,
                "an epoch within 292 years of START_TIME",
            )
        })
    }

    /// Adds a state at `offset_ns` from START_TIME; one outside [START_TIME, STOP_TIME] is
    /// an error at its line (CCSDS 502.0: the data lie within the segment's span).
    #[allow(clippy::too_many_arguments)]
    pub fn push_state(
        &mut self,
        path: &Path,
        text: &str,
        line: usize,
        column: Column,
        offset_ns: i64,
        state: [Vector3<f64>; 2],
        acceleration: Option<Vector3<f64>>,
    ) -> Result<(), InputError> {
        if offset_ns < 0 || self.stop.is_some_and(|(s, _)| offset_ns > s) {
            return Err(InputError::new(
                InputErrorKind::Malformed,
                path,
                line,
                Some(column),
                text,
                format!(
                    "an epoch within {} (CCSDS 502.0: states lie within the segment's span)",
                    span_text(self.start_line, self.stop.map(|s| s.1))
                ),
            )
            .with_hint("correct START_TIME / STOP_TIME, or move the state to its own segment"));
        }
        self.eph
            .push(offset_ns, state[0], Some(state[1]), None, line);
        self.accelerations.push(acceleration);
        Ok(())
    }

    /// Settles the accelerations (kept when every state has one, dropped with a warning when
    /// only some do), reports rounded epochs, and returns the ephemeris, rebased to its first
    /// state. A segment without states is an error at its metadata line.
    pub fn finish(mut self, warnings: &mut Vec<String>) -> Result<Ephemeris, InputError> {
        let e = &mut self.eph;
        if e.is_empty() {
            return Err(InputError::new(
                InputErrorKind::Empty,
                &e.source.path,
                self.meta_line,
                None,
                &e.object,
                "at least one state vector in every segment",
            ));
        }
        let what = format!(
            "{}: segment {} ({})",
            e.source.path.display(),
            e.source.segment + 1,
            e.object
        );
        let with: Vec<usize> = self
            .accelerations
            .iter()
            .zip(&e.lines)
            .filter(|(a, _)| a.is_some())
            .map(|(_, &l)| l as usize)
            .collect();
        if !with.is_empty() && with.len() == e.len() {
            e.accelerations = Some(self.accelerations.iter().map(|a| a.unwrap()).collect());
        } else if !with.is_empty() {
            warnings.push(format!(
                "{what}: accelerations dropped: only {} of {} states give them ({}); \
                 kappa keeps accelerations only when every state of a segment has them",
                with.len(),
                e.len(),
                describe_lines(&with)
            ));
        }
        if !self.rounded.is_empty() {
            warnings.push(format!(
                "{what}: {} with more than 9 decimals of seconds rounded to the nanosecond ({})",
                plural(self.rounded.len(), "epoch"),
                describe_lines(&self.rounded)
            ));
        }
        self.eph.rebase_to_first();
        Ok(self.eph)
    }
}

/// A list of line numbers for a message, "line 7" or "lines 7, 9": all of them up to six,
/// else the first five, the count and the last.
pub fn describe_lines(lines: &[usize]) -> String {
    let list = |ls: &[usize]| {
        ls.iter()
            .map(usize::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    };
    if lines.len() == 1 {
        format!("line {}", lines[0])
    } else if lines.len() <= 6 {
        format!("lines {}", list(lines))
    } else {
        format!(
            "lines {}, ... ({} in all), {}",
            list(&lines[..5]),
            lines.len(),
            lines[lines.len() - 1]
        )
    }
}

/// "1 epoch", "2 epochs".
pub fn plural(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

/// Parses an OEM epoch in the segment's scale; more than nine decimals of seconds are
/// rounded to the nanosecond (the flag says so).
pub fn parse_epoch_rounded(
    path: &Path,
    text: &str,
    line: usize,
    column: Column,
    scale: TimeScale,
) -> Result<(Epoch, bool), InputError> {
    time::parse_calendar_rounded(text, scale)
        .map(|(e, _, rounded)| (e, rounded))
        .ok_or_else(|| {
            InputError::new(
                InputErrorKind::Malformed,
                path,
                line,
                Some(column),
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

/// The message's text: UTF-8 without a byte-order mark, every line within
/// [`MAX_LINE_BYTES`].
fn text_of<'b>(path: &Path, bytes: &'b [u8]) -> Result<std::borrow::Cow<'b, str>, InputError> {
    let bytes = detect::strip_bom(bytes);
    detect::check_line_lengths(
        path,
        bytes,
        MAX_LINE_BYTES,
        "an OEM KVN line is a keyword or one state",
    )?;
    Ok(String::from_utf8_lossy(bytes))
}

/// Where a KVN reader is in the message.
enum State {
    Header,
    Meta(SegmentMeta),
    Data,
    Covariance,
}

const STATE_FIELDS: [&str; 10] = [
    "EPOCH", "X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT", "X_DDOT", "Y_DDOT", "Z_DDOT",
];

/// Reads an OEM in KVN form: line by line through the header, each segment's metadata,
/// data and covariance blocks, then the checks of how the message ends.
pub fn read(path: &Path, bytes: &[u8]) -> Result<Loaded, IngestError> {
    let text = text_of(path, bytes)?;
    let mut reader = KvnReader {
        path,
        state: State::Header,
        version_seen: false,
        header_comments: Vec::new(),
        segments: Vec::new(),
        warnings: Vec::new(),
        current: None,
        covariance: None,
        line_count: text.lines().count(),
        ends_with_newline: bytes.last() == Some(&b'\n'),
    };
    let mut last_line = 0;
    for (i, raw) in text.lines().enumerate() {
        last_line = i + 1;
        reader.read_line(i + 1, raw.trim())?;
    }
    Ok(reader.finish(last_line)?)
}

/// A covariance block being read.
struct CovarianceBlock {
    /// Its EPOCH, ns from START_TIME.
    offset_ns: i64,
    /// COV_REF_FRAME, when given.
    frame: Option<String>,
    /// The lower-triangular values so far.
    values: Vec<f64>,
    /// The line of its EPOCH.
    line: usize,
}

/// An OEM KVN message as it is read.
struct KvnReader<'p> {
    path: &'p Path,
    state: State,
    version_seen: bool,
    header_comments: Vec<String>,
    /// The segments read so far.
    segments: Vec<Ephemeris>,
    warnings: Vec<String>,
    /// The segment being read.
    current: Option<Segment>,
    covariance: Option<CovarianceBlock>,
    /// The number of lines, and whether the last ends with a line break (a state line cut
    /// short at the end of the message is then a truncation).
    line_count: usize,
    ends_with_newline: bool,
}

impl KvnReader<'_> {
    fn error(
        &self,
        kind: InputErrorKind,
        line_no: usize,
        line: &str,
        expected: &str,
    ) -> InputError {
        InputError::new(kind, self.path, line_no, None, line, expected)
    }

    /// One line (trimmed): a COMMENT goes to where the reader is; any other line to the
    /// reader of its block.
    fn read_line(&mut self, line_no: usize, line: &str) -> Result<(), InputError> {
        if line.is_empty() {
            return Ok(());
        }
        let (keyword, value) = match line.split_once('=') {
            Some((k, v)) => (k.trim(), Some(v.trim())),
            None => (line.split_whitespace().next().unwrap_or(""), None),
        };
        if line.split_whitespace().next() == Some("COMMENT") {
            self.comment(line["COMMENT".len()..].trim().to_string());
            return Ok(());
        }
        let state = std::mem::replace(&mut self.state, State::Header);
        self.state = match state {
            State::Header => self.header_line(line_no, line, keyword, value)?,
            State::Meta(m) => self.meta_line(m, line_no, line, keyword, value)?,
            State::Data => self.data_line(line_no, line, keyword)?,
            State::Covariance => self.covariance_line(line_no, line, keyword, value)?,
        };
        Ok(())
    }

    /// A COMMENT: the header's, the metadata block's, or the segment's data's.
    fn comment(&mut self, c: String) {
        match (&mut self.state, &mut self.current) {
            (State::Header, _) => self.header_comments.push(c),
            (State::Meta(m), _) => m.comments.push(c),
            (_, Some(seg)) => seg.eph.comments.push(c),
            _ => {}
        }
    }

    /// A header line: CCSDS_OEM_VERS first, then header keywords, until META_START.
    fn header_line(
        &mut self,
        line_no: usize,
        line: &str,
        keyword: &str,
        value: Option<&str>,
    ) -> Result<State, InputError> {
        if !self.version_seen {
            if keyword != "CCSDS_OEM_VERS" {
                return Err(self.error(
                    InputErrorKind::MissingColumn,
                    line_no,
                    line,
                    "CCSDS_OEM_VERS = <version> as the first keyword",
                ));
            }
            let v = value.unwrap_or("");
            if !VERSIONS.contains(&v) {
                return Err(InputError::new(
                    InputErrorKind::Unsupported,
                    self.path,
                    line_no,
                    Some(keyword_column("CCSDS_OEM_VERS")),
                    v,
                    format!("an OEM version kappa reads ({})", VERSIONS.join(", ")),
                ));
            }
            self.version_seen = true;
            return Ok(State::Header);
        }
        if keyword == "META_START" {
            return Ok(meta_start(line_no));
        }
        if value.is_none() {
            return Err(self.error(
                InputErrorKind::Malformed,
                line_no,
                line,
                "a header line KEYWORD = value, or META_START",
            ));
        }
        if !HEADER_KEYWORDS.contains(&keyword) {
            return Err(InputError::new(
                InputErrorKind::UnknownColumn,
                self.path,
                line_no,
                Some(keyword_column(keyword)),
                keyword,
                format!(
                    "an OEM header keyword: COMMENT, {}, or META_START",
                    HEADER_KEYWORDS.join(", ")
                ),
            ));
        }
        Ok(State::Header)
    }

    /// A metadata line, until META_STOP starts the segment ([`start_segment`]).
    fn meta_line(
        &mut self,
        mut m: SegmentMeta,
        line_no: usize,
        line: &str,
        keyword: &str,
        value: Option<&str>,
    ) -> Result<State, InputError> {
        if keyword == "META_STOP" {
            let mut seg = start_segment(
                self.path,
                &m,
                Format::OemKvn,
                self.segments.len(),
                &keyword_column,
            )?;
            let mut comments = self.header_comments.clone();
            comments.append(&mut seg.eph.comments);
            seg.eph.comments = comments;
            self.current = Some(seg);
            return Ok(State::Data);
        }
        let Some(v) = value else {
            return Err(self.error(
                InputErrorKind::Malformed,
                line_no,
                line,
                "a metadata line KEYWORD = value, or META_STOP",
            ));
        };
        m.push(self.path, keyword, v, line_no, keyword_column(keyword))?;
        Ok(State::Meta(m))
    }

    /// A data line: a state vector, COVARIANCE_START, or META_START (the next segment).
    fn data_line(
        &mut self,
        line_no: usize,
        line: &str,
        keyword: &str,
    ) -> Result<State, InputError> {
        if keyword == "META_START" {
            let seg = self.current.take().expect("segment open");
            self.segments.push(seg.finish(&mut self.warnings)?);
            return Ok(meta_start(line_no));
        }
        if keyword == "COVARIANCE_START" {
            return Ok(State::Covariance);
        }
        self.state_vector(line_no, line)?;
        Ok(State::Data)
    }

    /// A state vector: an epoch and 6 values, or 9 with accelerations.
    fn state_vector(&mut self, line_no: usize, line: &str) -> Result<(), InputError> {
        let path = self.path;
        let fields: Vec<&str> = line.split_whitespace().collect();
        let n = fields.len();
        if n != 7 && n != 10 {
            let truncated = line_no == self.line_count && !self.ends_with_newline;
            return Err(self.error(
                if truncated {
                    InputErrorKind::Truncated
                } else {
                    InputErrorKind::FieldCount
                },
                line_no,
                line,
                &format!("an epoch and 6 state values (or 9 with accelerations), found {n} fields"),
            ));
        }
        let seg = self.current.as_mut().expect("segment open");
        let off = seg.offset(path, fields[0], line_no, keyword_column("EPOCH"))?;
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
        seg.push_state(
            path,
            fields[0],
            line_no,
            keyword_column("EPOCH"),
            off,
            [
                Vector3::new(v[0], v[1], v[2]),
                Vector3::new(v[3], v[4], v[5]),
            ],
            (n == 10).then(|| Vector3::new(v[6], v[7], v[8])),
        )
    }

    /// A line of a covariance block: EPOCH (a new matrix), COV_REF_FRAME, values, or
    /// COVARIANCE_STOP.
    fn covariance_line(
        &mut self,
        line_no: usize,
        line: &str,
        keyword: &str,
        value: Option<&str>,
    ) -> Result<State, InputError> {
        if keyword == "COVARIANCE_STOP" {
            self.finish_covariance(line_no)?;
            return Ok(State::Data);
        }
        if keyword == "EPOCH" {
            self.finish_covariance(line_no)?;
            let seg = self.current.as_mut().expect("segment open");
            let off = seg.offset(
                self.path,
                value.unwrap_or(""),
                line_no,
                keyword_column("EPOCH"),
            )?;
            self.covariance = Some(CovarianceBlock {
                offset_ns: off,
                frame: None,
                values: Vec::with_capacity(21),
                line: line_no,
            });
            return Ok(State::Covariance);
        }
        if keyword == "COV_REF_FRAME" {
            if let Some(c) = self.covariance.as_mut() {
                c.frame = value.map(str::to_string);
            }
            return Ok(State::Covariance);
        }
        let path = self.path;
        let Some(c) = self.covariance.as_mut() else {
            return Err(self.error(
                InputErrorKind::Malformed,
                line_no,
                line,
                "EPOCH = <epoch> to start a covariance matrix",
            ));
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
            c.values.push(x);
        }
        if c.values.len() > 21 {
            return Err(self.error(
                InputErrorKind::FieldCount,
                line_no,
                line,
                "21 lower-triangular covariance values per matrix",
            ));
        }
        Ok(State::Covariance)
    }

    /// Ends the covariance matrix being read, if any (at line `line`): 21 values, kept with
    /// the segment.
    fn finish_covariance(&mut self, line: usize) -> Result<(), InputError> {
        let Some(c) = self.covariance.take() else {
            return Ok(());
        };
        if c.values.len() != 21 {
            return Err(InputError::new(
                InputErrorKind::FieldCount,
                self.path,
                line,
                None,
                format!("{} values", c.values.len()),
                format!(
                    "21 lower-triangular covariance values for the block at line {}",
                    c.line
                ),
            ));
        }
        let seg = self.current.as_mut().expect("segment open");
        seg.eph.covariances.push(Covariance {
            offset_ns: c.offset_ns,
            frame: c.frame,
            matrix: lower_triangular(&c.values),
            line: c.line,
        });
        Ok(())
    }

    /// The end of the message (`last_line` its last line): no block left open, at least one
    /// segment; the last segment finished.
    fn finish(mut self, last_line: usize) -> Result<Loaded, InputError> {
        let open = |expected: &str| {
            InputError::new(
                InputErrorKind::Truncated,
                self.path,
                last_line,
                None,
                "",
                expected,
            )
            .with_hint("the file may have been cut short")
        };
        match self.state {
            State::Meta(_) => return Err(open("META_STOP to close the metadata block")),
            State::Covariance => return Err(open("COVARIANCE_STOP to close the covariance block")),
            State::Header => {
                return Err(self.error(
                    InputErrorKind::Empty,
                    last_line,
                    "",
                    "at least one META_START ... META_STOP segment with data",
                ));
            }
            State::Data => {}
        }
        if let Some(seg) = self.current.take() {
            self.segments.push(seg.finish(&mut self.warnings)?);
        }
        Ok(Loaded {
            format: Format::OemKvn,
            ephemerides: self.segments,
            warnings: self.warnings,
        })
    }
}

/// The state at META_START (line `line_no`): an empty metadata block.
fn meta_start(line_no: usize) -> State {
    State::Meta(SegmentMeta {
        line: line_no,
        ..Default::default()
    })
}

/// What the writer puts in one segment's metadata, decided before anything is written.
struct SegmentPlan {
    ref_frame: &'static str,
    /// A COMMENT saying which frame the input named, when REF_FRAME spells it otherwise.
    frame_note: Option<String>,
    time_system: &'static str,
    start: String,
    useable_start: Option<String>,
    useable_stop: Option<String>,
    stop: String,
}

/// Decides a segment's metadata: the SANA frame name, the CCSDS time system, and the span.
/// START_TIME and STOP_TIME are the input's when they enclose the states (an OEM read
/// keeps its span, covariances and USEABLE_* times included), else the first and last
/// states'; USEABLE_* are written when they lie within that span.
fn plan(e: &Ephemeris, path: &Path) -> Result<SegmentPlan, OutputError> {
    let refuse = |reason: String| OutputError::Unrepresentable {
        path: path.to_path_buf(),
        format: "CCSDS OEM".into(),
        reason: format!("object {}: {reason}", e.object),
    };
    if e.velocities.is_none() {
        return Err(refuse(
            "no velocities, which OEM requires; write CSV instead, or give `convert --velocities-from-fit` the velocities of the smoothing fit".into(),
        ));
    }
    if e.is_empty() {
        return Err(refuse("no samples".into()));
    }
    let (ref_frame, frame_note) = frame_names::sana_for_writing(&e.frame.name).map_err(refuse)?;
    if !frame_names::center_known(&e.center) {
        return Err(refuse(format!(
            "centre `{}` is not one kappa understands ({})",
            e.center,
            frame_names::CENTERS
        )));
    }
    frame_names::check_center(ref_frame, &e.center).map_err(|need| {
        refuse(format!(
            "centre `{}` does not go with the frame: it needs {need}",
            e.center
        ))
    })?;
    let scale = e.time_scale();
    if !WRITABLE_SCALES.contains(&scale) {
        return Err(refuse(format!(
            "time scale {} has no CCSDS TIME_SYSTEM (OEM takes UTC, TAI, TT, TDB, GPS)",
            scale_name(scale)
        )));
    }
    let (first, last) = (e.epoch(0), e.epoch(e.len() - 1));
    let given = |key: &str| {
        e.meta(key)
            .and_then(|t| time::parse_calendar_rounded(t, scale))
            .map(|(ep, _, _)| ep)
    };
    let not_after = |a: Epoch, b: Epoch| time::offset_ns(a, b).is_some_and(|d| d >= 0);
    let start = given("START_TIME")
        .filter(|&s| not_after(s, first))
        .unwrap_or(first);
    let stop = given("STOP_TIME")
        .filter(|&s| not_after(last, s))
        .unwrap_or(last);
    let text = |ep: Epoch| time::format_calendar_in(ep, scale, 3);
    let mut useable = [None, None];
    for (k, key) in ["USEABLE_START_TIME", "USEABLE_STOP_TIME"]
        .iter()
        .enumerate()
    {
        if let Some(raw) = e.meta(key) {
            match given(key) {
                Some(u) if not_after(start, u) && not_after(u, stop) => useable[k] = Some(text(u)),
                _ => {
                    return Err(refuse(format!(
                        "{key} `{raw}` is not an epoch within START_TIME {} and STOP_TIME {}",
                        text(start),
                        text(stop)
                    )));
                }
            }
        }
    }
    let [useable_start, useable_stop] = useable;
    Ok(SegmentPlan {
        ref_frame,
        frame_note,
        time_system: scale_name(scale),
        start: text(start),
        useable_start,
        useable_stop,
        stop: text(stop),
    })
}

/// Writes ephemerides as an OEM 2.0 KVN message, one segment each. OEM requires velocities;
/// accelerations are written when present. The metadata follow CCSDS 502.0 order (OBJECT_NAME,
/// OBJECT_ID, CENTER_NAME, REF_FRAME, REF_FRAME_EPOCH, TIME_SYSTEM, START_TIME,
/// USEABLE_START_TIME, USEABLE_STOP_TIME, STOP_TIME, INTERPOLATION, INTERPOLATION_DEGREE);
/// REF_FRAME is the frame's SANA name (`frame_names`), with a COMMENT naming the input's
/// frame when that is spelled otherwise; a frame, centre or time scale with no CCSDS name is
/// refused before anything is written. The ephemeris' comments follow META_STOP.
/// `creation_date` is the CREATION_DATE text.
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
    let plans: Vec<SegmentPlan> = ephemerides
        .iter()
        .map(|e| plan(e, path))
        .collect::<Result<_, _>>()?;
    let mut w = std::io::BufWriter::new(out);
    let mut buf = ryu::Buffer::new();
    writeln!(w, "CCSDS_OEM_VERS = 2.0").map_err(io)?;
    writeln!(w, "CREATION_DATE = {creation_date}").map_err(io)?;
    writeln!(
        w,
        "ORIGINATOR = {} {}",
        crate::output::TOOL.name,
        crate::output::TOOL.version
    )
    .map_err(io)?;
    for (e, p) in ephemerides.iter().zip(&plans) {
        writeln!(w, "\nMETA_START").map_err(io)?;
        if let Some(note) = &p.frame_note {
            writeln!(w, "COMMENT {note}").map_err(io)?;
        }
        writeln!(w, "OBJECT_NAME = {}", e.object).map_err(io)?;
        writeln!(
            w,
            "OBJECT_ID = {}",
            e.object_alias.as_deref().unwrap_or(&e.object)
        )
        .map_err(io)?;
        writeln!(w, "CENTER_NAME = {}", e.center).map_err(io)?;
        writeln!(w, "REF_FRAME = {}", p.ref_frame).map_err(io)?;
        if let Some(v) = e.meta("REF_FRAME_EPOCH") {
            writeln!(w, "REF_FRAME_EPOCH = {v}").map_err(io)?;
        }
        writeln!(w, "TIME_SYSTEM = {}", p.time_system).map_err(io)?;
        writeln!(w, "START_TIME = {}", p.start).map_err(io)?;
        if let Some(u) = &p.useable_start {
            writeln!(w, "USEABLE_START_TIME = {u}").map_err(io)?;
        }
        if let Some(u) = &p.useable_stop {
            writeln!(w, "USEABLE_STOP_TIME = {u}").map_err(io)?;
        }
        writeln!(w, "STOP_TIME = {}", p.stop).map_err(io)?;
        for key in ["INTERPOLATION", "INTERPOLATION_DEGREE"] {
            if let Some(v) = e.meta(key) {
                writeln!(w, "{key} = {v}").map_err(io)?;
            }
        }
        writeln!(w, "META_STOP\n").map_err(io)?;
        for c in &e.comments {
            writeln!(w, "COMMENT {c}").map_err(io)?;
        }
        let vel = e.velocities.as_ref().expect("checked by plan");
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
