//! Ephemerides: one object's samples with their epoch, frame, centre and units, and the
//! readers and writers for CSV, CCSDS OEM (KVN and XML) and SP3.
//!
//! Units inside kappa are km, km/s and km/s^2 whatever the file used. Time is an absolute
//! [`Epoch`] `origin` (in the file's time scale) plus integer nanoseconds per sample, so that
//! epochs round-trip exactly and a ten-day arc keeps nanosecond resolution.

pub mod csv;
pub(crate) mod detect;
pub(crate) mod frame_names;
pub mod oem;
pub(crate) mod oem_xml;
pub(crate) mod sp3;

mod error;
pub use error::IngestError;

use std::path::{Path, PathBuf};

use hifitime::{Epoch, TimeScale};

use crate::time;
use nalgebra::{Matrix6, Vector3};
use rayon::prelude::*;
use serde::Serialize;

use crate::input::{Column, InputError, InputErrorKind};

/// How a frame behaves, as far as later stages care.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrameKind {
    /// Inertial or quasi-inertial (EME2000, GCRF, ICRF).
    Inertial,
    /// Rotating with the Earth (ITRF realisations, IGS frames, WGS84).
    EarthFixed,
    /// A rotating barycentric frame (CR3BP), normalised or in km.
    Rotating,
    /// A frame attached to another object (Hill / RTN / LVLH of a target).
    Relative,
    /// Not declared (a CSV without `# frame:`, named [`Frame::UNSPECIFIED`]), or a name the
    /// lenient [`Frame::from_name`] does not recognise ([`Frame::parse`] refuses those).
    Unknown,
}

impl std::fmt::Display for FrameKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FrameKind::Inertial => "inertial",
            FrameKind::EarthFixed => "Earth-fixed",
            FrameKind::Rotating => "rotating",
            FrameKind::Relative => "relative",
            FrameKind::Unknown => "unknown",
        })
    }
}

/// A reference frame: the name as the file gives it, and its kind.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Frame {
    pub name: String,
    pub kind: FrameKind,
}

/// The frame names [`Frame::parse`] understands, for messages.
pub const FRAME_NAMES: &str = frame_names::UNDERSTOOD;

/// Why [`Frame::parse`] refused a name: what was expected, ready to be located in a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameRefusal {
    /// `Unsupported` for a frame kappa knows but does not handle (TEME), `Malformed` for a
    /// name it does not know.
    pub kind: InputErrorKind,
    /// What was expected instead.
    pub expected: String,
    /// How to fix it.
    pub hint: Option<String>,
}

impl FrameRefusal {
    /// The refusal as an error at `line` (and `column`) of `path`, `text` being the name.
    pub fn at(self, path: &Path, line: usize, column: Option<Column>, text: &str) -> InputError {
        let e = InputError::new(self.kind, path, line, column, text, self.expected);
        match self.hint {
            Some(h) => e.with_hint(h),
            None => e,
        }
    }
}

impl Frame {
    /// The name kappa gives the frame of a file that declares none (kind `Unknown`).
    pub const UNSPECIFIED: &'static str = "UNSPECIFIED";

    /// The frame of a file that declares none: later stages treat it as inertial, and the
    /// readers warn.
    pub fn unspecified() -> Frame {
        Frame {
            name: Frame::UNSPECIFIED.to_string(),
            kind: FrameKind::Unknown,
        }
    }

    /// Classifies a frame by name (`frame_names::classify`), leniently: a name it does not
    /// understand becomes `FrameKind::Unknown`. For names kappa itself gives (the CR3BP and
    /// Hill worlds of a simulation); readers of files and users' names go through
    /// [`Frame::parse`], which refuses what it does not understand.
    pub fn from_name(name: &str) -> Frame {
        Frame {
            name: name.trim().to_string(),
            kind: frame_names::classify(name).map_or(FrameKind::Unknown, |c| c.kind),
        }
    }

    /// A frame name from a file or a user: one `frame_names::classify` understands
    /// (case-insensitive), or [`Frame::UNSPECIFIED`] (what kappa writes for a frame no file
    /// declared). TEME (true equator, mean equinox: TLE/SGP4 output) and the of-date frames
    /// are refused as unsupported, since treating TEME as inertial GCRF is wrong by the
    /// precession since J2000 (6e-3 rad by 2024, 40 km at a LEO radius); any other name is
    /// refused with the list of names kappa understands.
    pub fn parse(name: &str) -> Result<Frame, FrameRefusal> {
        if name.trim().eq_ignore_ascii_case(Frame::UNSPECIFIED) {
            return Ok(Frame::unspecified());
        }
        frame_names::frame(name).map_err(|r| FrameRefusal {
            kind: match r {
                frame_names::Refusal::Unknown => InputErrorKind::Malformed,
                frame_names::Refusal::Unsupported(_) => InputErrorKind::Unsupported,
            },
            expected: frame_names::expected(r),
            hint: None,
        })
    }
}

/// The centre of an ephemeris' frame, by name: trimmed and upper case, as the readers keep
/// it (EARTH, MARS BARYCENTER, ...; `frame_names::CENTERS` lists those kappa understands).
/// [`Ephemeris::center`] holds the name as text; this type is how the ephemeris stage asks
/// about it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Center(String);

impl Center {
    /// The name of the Earth's centre.
    pub const EARTH: &'static str = "EARTH";

    /// A centre by name (any case, surrounding blanks ignored).
    pub fn new(name: &str) -> Center {
        Center(name.trim().to_ascii_uppercase())
    }

    /// The Earth's centre: what a file that names no centre is about.
    pub fn earth() -> Center {
        Center(Center::EARTH.to_string())
    }

    /// Whether `name` (as [`Ephemeris::center`] holds it) is the Earth's centre.
    pub fn is_earth_name(name: &str) -> bool {
        name == Center::EARTH
    }

    /// Whether this is the Earth's centre.
    pub fn is_earth(&self) -> bool {
        Center::is_earth_name(&self.0)
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for Center {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl From<Center> for String {
    fn from(c: Center) -> String {
        c.0
    }
}

/// The file formats kappa reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Format {
    Csv,
    OemKvn,
    OemXml,
    Sp3,
}

impl Format {
    /// The name used by `--format`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::OemKvn => "oem",
            Format::OemXml => "oem-xml",
            Format::Sp3 => "sp3",
        }
    }

    /// Parses a `--format` value.
    pub fn from_name(s: &str) -> Option<Format> {
        match s.to_ascii_lowercase().as_str() {
            "csv" => Some(Format::Csv),
            "oem" | "oem-kvn" | "kvn" => Some(Format::OemKvn),
            "oem-xml" | "xml" => Some(Format::OemXml),
            "sp3" => Some(Format::Sp3),
            _ => None,
        }
    }
}

/// A 6x6 position-velocity covariance (km^2, km^2/s, km^2/s^2) at its own epoch.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Covariance {
    /// Nanoseconds from the ephemeris origin.
    pub offset_ns: i64,
    /// The covariance's frame when it differs from the states' (COV_REF_FRAME).
    pub frame: Option<String>,
    #[serde(skip)]
    pub matrix: Matrix6<f64>,
    /// 1-based line where the block starts.
    pub line: usize,
}

/// Where an ephemeris came from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Source {
    pub path: PathBuf,
    pub format: Format,
    /// 0-based segment (OEM) or object order (SP3, CSV) in the file.
    pub segment: usize,
    /// The column that holds the epoch, for messages about time order.
    #[serde(skip)]
    pub time_column: Option<Column>,
}

/// One object's samples: absolute epochs in one time scale, positions (km), optional
/// velocities (km/s), accelerations (km/s^2) and covariances, in one frame about one centre.
#[derive(Debug, Clone, PartialEq)]
pub struct Ephemeris {
    /// Object identifier (OEM OBJECT_NAME, SP3 satellite id, CSV `object`).
    pub object: String,
    /// Another identifier the file gives for the object (OEM OBJECT_ID).
    pub object_alias: Option<String>,
    pub frame: Frame,
    /// Centre of the frame, upper case (EARTH, MARS BARYCENTER, ...).
    pub center: String,
    /// Time origin of `offsets_ns`, in the file's time scale. For CSV with a `t` column it is
    /// the epoch of `t = 0`; otherwise the first sample's epoch. A UTC origin is never inside
    /// a leap second (hifitime's UTC cannot hold one): an origin there is the second before,
    /// with offsets one second larger ([`time::origin_in`]).
    pub origin: Epoch,
    /// Per sample, elapsed nanoseconds from `origin`, counted in the file's scale (in TAI for
    /// UTC files, so that leap seconds count; see [`time::counting_scale`]).
    pub offsets_ns: Vec<i64>,
    /// Per sample, km.
    pub positions: Vec<Vector3<f64>>,
    /// Per sample, km/s.
    pub velocities: Option<Vec<Vector3<f64>>>,
    /// Per sample, km/s^2.
    pub accelerations: Option<Vec<Vector3<f64>>>,
    pub covariances: Vec<Covariance>,
    /// Per sample, the 1-based line of the file it came from (0 for computed samples).
    pub lines: Vec<u32>,
    /// Metadata as `(KEY, value)` in file order: OEM metadata (INTERPOLATION, ...), SP3 header.
    pub metadata: Vec<(String, String)>,
    /// Comment lines, in file order.
    pub comments: Vec<String>,
    /// Whether the time base came from the file's own `t` column.
    pub native_time: bool,
    /// Whether `origin` is an epoch the input gave (false: a CSV `t` column with no epoch,
    /// read from J2000 TT), so that plots may show its calendar.
    pub origin_stated: bool,
    pub source: Source,
}

/// How many median steps a step must exceed to be a gap, where arcs are split: a finite
/// number of at least 1 (below 1 about half of any sampling would be gaps; NaN would
/// silently find none). Default 10 ([`GapFactor::DEFAULT`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GapFactor(f64);

impl GapFactor {
    /// Ten median steps.
    pub const DEFAULT: GapFactor = GapFactor(10.0);

    /// A gap factor, or an error naming the value unless it is finite and at least 1.
    pub fn new(factor: f64) -> Result<GapFactor, IngestError> {
        if factor.is_finite() && factor >= 1.0 {
            Ok(GapFactor(factor))
        } else {
            Err(InputError::new(
                InputErrorKind::Malformed,
                "gap factor",
                0,
                None,
                factor.to_string(),
                "a finite number of median steps, at least 1 (a step longer than that many median steps is a gap)",
            )
            .into())
        }
    }

    /// The factor.
    pub fn get(self) -> f64 {
        self.0
    }
}

impl Default for GapFactor {
    fn default() -> Self {
        GapFactor::DEFAULT
    }
}

/// Minimum, median and maximum of the sample spacing, seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepStats {
    pub min_s: f64,
    pub median_s: f64,
    pub max_s: f64,
}

/// A gap in the sampling.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Gap {
    /// Index of the last sample before the gap.
    pub after: usize,
    /// Seconds from origin of the last sample before the gap.
    pub start_s: f64,
    /// Length of the gap, seconds.
    pub duration_s: f64,
}

/// Plausible distance from Earth's centre, km: below 100 km a position is not an orbit about
/// Earth in km (wrong unit or wrong centre); above 5e6 km it is most likely in metres (a LEO
/// in metres reads as 6.5e6 "km"; Earth-centred Sun-Earth L2 orbits reach 1.8e6 km, the
/// Earth's Hill sphere is 1.5e6 km).
pub const EARTH_RADIUS_PLAUSIBLE_KM: (f64, f64) = (100.0, 5.0e6);

impl Ephemeris {
    /// An empty ephemeris with the given identity.
    pub fn new(
        object: impl Into<String>,
        frame: Frame,
        center: impl Into<String>,
        origin: Epoch,
        source: Source,
    ) -> Ephemeris {
        Ephemeris {
            object: object.into(),
            object_alias: None,
            frame,
            center: center.into().trim().to_ascii_uppercase(),
            origin,
            offsets_ns: Vec::new(),
            positions: Vec::new(),
            velocities: None,
            accelerations: None,
            covariances: Vec::new(),
            lines: Vec::new(),
            metadata: Vec::new(),
            comments: Vec::new(),
            native_time: false,
            origin_stated: true,
            source,
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.offsets_ns.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.offsets_ns.is_empty()
    }

    /// The time scale of the epochs.
    pub fn time_scale(&self) -> TimeScale {
        self.origin.time_scale
    }

    /// Whether the frame's centre is the Earth's ([`Center::is_earth`]).
    pub fn is_earth_centred(&self) -> bool {
        Center::is_earth_name(&self.center)
    }

    /// Absolute epoch of sample `i`, in the file's scale; a UTC sample inside a leap second
    /// comes back in TAI (the same instant, [`time::add_ns`]). Text for it in the file's
    /// scale is [`Ephemeris::epoch_text`].
    pub fn epoch(&self, i: usize) -> Epoch {
        time::add_ns(self.origin, self.offsets_ns[i])
    }

    /// The epoch of sample `i` as calendar text in the file's scale (`23:59:60.x` inside a
    /// UTC leap second), with at least `min_decimals` decimals ([`time::format_calendar_in`]).
    pub fn epoch_text(&self, i: usize, min_decimals: usize) -> String {
        time::format_calendar_in(self.epoch(i), self.time_scale(), min_decimals)
    }

    /// Seconds from `origin` of sample `i`.
    pub fn t_s(&self, i: usize) -> f64 {
        self.offsets_ns[i] as f64 / 1e9
    }

    /// Seconds from `origin` of every sample.
    pub fn times_s(&self) -> Vec<f64> {
        self.offsets_ns.iter().map(|&n| n as f64 / 1e9).collect()
    }

    /// The known model the file declares it was made with: the text of its `known LIST`
    /// comment (`# comment known two-body,zonal:6` in CSV, `COMMENT known ...` in OEM), which
    /// `kappa simulate` writes; the first such comment, trimmed, when not empty.
    pub fn declared_model(&self) -> Option<&str> {
        self.comments
            .iter()
            .find_map(|c| c.trim().strip_prefix("known "))
            .map(str::trim)
            .filter(|m| !m.is_empty())
    }

    /// The sha256 (hex) of the gravity-field file the file declares it was made with: the
    /// `gravity-file sha256 HEX ...` comment `kappa simulate --gravity` writes.
    pub fn declared_gravity_sha256(&self) -> Option<&str> {
        self.comments.iter().find_map(|c| {
            c.trim()
                .strip_prefix("gravity-file sha256 ")
                .and_then(|rest| rest.split_whitespace().next())
        })
    }

    /// Metadata value by key (case-insensitive).
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(key))
            .map(|(_, v)| v.as_str())
    }

    /// Is `id` this object's id or its alias (how `--object` picks it)?
    pub fn is_named(&self, id: &str) -> bool {
        self.object == id || self.object_alias.as_deref() == Some(id)
    }

    /// Step statistics; `None` with fewer than two samples.
    pub fn step_stats(&self) -> Option<StepStats> {
        if self.len() < 2 {
            return None;
        }
        let t = &self.offsets_ns;
        let (min_s, max_s) = extremes(1..t.len(), |i| step_s(t[i - 1], t[i]));
        // A uniform grid (the common case): every step is the median, and no list is needed.
        if min_s == max_s {
            return Some(StepStats {
                min_s,
                median_s: min_s,
                max_s,
            });
        }
        let mut steps: Vec<f64> = t.windows(2).map(|w| step_s(w[0], w[1])).collect();
        let n = steps.len();
        // The median by selection (linear), not a sort: the upper middle, and for an even
        // count the largest of the lower half beside it.
        let (lower, &mut upper, _) = steps.select_nth_unstable_by(n / 2, f64::total_cmp);
        let median_s = if n % 2 == 1 {
            upper
        } else {
            let below = lower.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            0.5 * (below + upper)
        };
        Some(StepStats {
            min_s,
            median_s,
            max_s,
        })
    }

    /// Gaps: steps longer than `factor` times the median step.
    pub fn gaps(&self, factor: GapFactor) -> Vec<Gap> {
        self.gaps_given(factor, self.step_stats().as_ref())
    }

    /// [`Ephemeris::gaps`] with the step statistics already at hand: `stats` must be this
    /// ephemeris' own ([`Ephemeris::step_stats`]; its `max_s` decides whether a scan is
    /// needed at all).
    pub fn gaps_given(&self, factor: GapFactor, stats: Option<&StepStats>) -> Vec<Gap> {
        let Some(stats) = stats else {
            return Vec::new();
        };
        let limit = factor.get() * stats.median_s;
        // Every step is at most max_s: none exceeds the limit.
        if stats.max_s <= limit {
            return Vec::new();
        }
        self.offsets_ns
            .windows(2)
            .enumerate()
            .filter_map(|(i, w)| {
                let d = step_s(w[0], w[1]);
                (d > limit).then(|| Gap {
                    after: i,
                    start_s: w[0] as f64 / 1e9,
                    duration_s: d,
                })
            })
            .collect()
    }

    /// Splits into arcs at gaps longer than `factor` times the median step
    /// ([`GapFactor::DEFAULT`] is 10). Returns the arcs and the gaps that separated them.
    pub fn split_arcs(&self, factor: GapFactor) -> (Vec<Ephemeris>, Vec<Gap>) {
        let gaps = self.gaps(factor);
        if gaps.is_empty() {
            return (vec![self.clone()], gaps);
        }
        let mut bounds = vec![0];
        bounds.extend(gaps.iter().map(|g| g.after + 1));
        bounds.push(self.len());
        let arcs = bounds.windows(2).map(|w| self.slice(w[0], w[1])).collect();
        (arcs, gaps)
    }

    /// Samples `start..end` as a new ephemeris (same origin, covariances inside the span).
    pub fn slice(&self, start: usize, end: usize) -> Ephemeris {
        let (lo, hi) = (self.offsets_ns[start], self.offsets_ns[end - 1]);
        Ephemeris {
            offsets_ns: self.offsets_ns[start..end].to_vec(),
            positions: self.positions[start..end].to_vec(),
            velocities: self.velocities.as_ref().map(|v| v[start..end].to_vec()),
            accelerations: self.accelerations.as_ref().map(|v| v[start..end].to_vec()),
            covariances: self
                .covariances
                .iter()
                .filter(|c| c.offset_ns >= lo && c.offset_ns <= hi)
                .cloned()
                .collect(),
            lines: self.lines[start..end].to_vec(),
            ..self.clone_meta()
        }
    }

    /// A copy with identity and metadata but no samples.
    fn clone_meta(&self) -> Ephemeris {
        Ephemeris {
            object: self.object.clone(),
            object_alias: self.object_alias.clone(),
            frame: self.frame.clone(),
            center: self.center.clone(),
            origin: self.origin,
            offsets_ns: Vec::new(),
            positions: Vec::new(),
            velocities: None,
            accelerations: None,
            covariances: Vec::new(),
            lines: Vec::new(),
            metadata: self.metadata.clone(),
            comments: self.comments.clone(),
            native_time: self.native_time,
            origin_stated: self.origin_stated,
            source: self.source.clone(),
        }
    }

    /// Minimum and maximum of |r|, km.
    pub fn radius_range_km(&self) -> Option<(f64, f64)> {
        // The extremes of |r|^2, then their roots (the root is monotonic and |r| is the root
        // of |r|^2: the same numbers as the extremes of |r|).
        let p = &self.positions;
        let (lo, hi) = extremes(0..p.len(), |i| p[i].norm_squared());
        (!p.is_empty()).then(|| (lo.sqrt(), hi.sqrt()))
    }

    /// Error unless there are at least `needed` samples for `purpose`.
    pub fn require_samples(&self, needed: usize, purpose: &str) -> Result<(), IngestError> {
        if self.len() < needed {
            return Err(IngestError::TooFewSamples {
                path: self.source.path.clone(),
                object: self.object.clone(),
                found: self.len(),
                needed,
                purpose: purpose.to_string(),
            });
        }
        Ok(())
    }

    /// Appends a sample.
    pub fn push(
        &mut self,
        offset_ns: i64,
        position: Vector3<f64>,
        velocity: Option<Vector3<f64>>,
        acceleration: Option<Vector3<f64>>,
        line: usize,
    ) {
        self.offsets_ns.push(offset_ns);
        self.positions.push(position);
        if let Some(v) = velocity {
            self.velocities.get_or_insert_with(Vec::new).push(v);
        }
        if let Some(a) = acceleration {
            self.accelerations.get_or_insert_with(Vec::new).push(a);
        }
        self.lines.push(line as u32);
    }

    /// Moves the time origin to the first sample (keeping absolute epochs); for a first sample
    /// inside a UTC leap second, to the second before it ([`time::origin_in`]).
    pub fn rebase_to_first(&mut self) {
        if let Some(&first) = self.offsets_ns.first()
            && first != 0
        {
            let instant = time::add_ns(self.origin, first);
            let (origin, after) = time::origin_in(instant, self.time_scale());
            let shift = first - after;
            if shift == 0 {
                return;
            }
            self.origin = origin;
            for o in &mut self.offsets_ns {
                *o -= shift;
            }
            for c in &mut self.covariances {
                c.offset_ns -= shift;
            }
        }
    }

    fn input_error(
        &self,
        kind: InputErrorKind,
        line: usize,
        text: String,
        expected: &str,
    ) -> InputError {
        InputError::new(
            kind,
            &self.source.path,
            line,
            self.source.time_column.clone(),
            text,
            expected,
        )
    }

    /// Checks that epochs strictly increase. With `sort`, out-of-order samples are sorted
    /// (stably); with `dedupe`, samples at an epoch already seen are dropped (the first is
    /// kept). Returns what was done, for the user.
    pub fn check_time_order(
        &mut self,
        sort: bool,
        dedupe: bool,
    ) -> Result<Vec<String>, IngestError> {
        let mut notes = Vec::new();
        // The common case, strictly increasing epochs, in one parallel pass.
        if self
            .offsets_ns
            .par_windows(2)
            .with_min_len(PARALLEL_MIN)
            .all(|w| w[1] > w[0])
        {
            return Ok(notes);
        }
        let unsorted = self.offsets_ns.windows(2).position(|w| w[1] < w[0]);
        if let Some(i) = unsorted {
            if !sort {
                let e = self.input_error(
                    InputErrorKind::NonMonotonic,
                    self.lines[i + 1] as usize,
                    self.epoch_text(i + 1, 3),
                    &format!(
                        "an epoch after {} (line {})",
                        self.epoch_text(i, 3),
                        self.lines[i]
                    ),
                );
                return Err(e
                    .with_hint("pass --sort to sort the samples by epoch")
                    .into());
            }
            let mut idx: Vec<usize> = (0..self.len()).collect();
            idx.sort_by_key(|&k| self.offsets_ns[k]);
            let moved = idx.iter().enumerate().filter(|(a, b)| a != *b).count();
            self.permute(&idx);
            notes.push(format!(
                "{}: object {}: sorted by epoch ({moved} samples moved)",
                self.source.path.display(),
                self.object
            ));
        }
        let dup = self.offsets_ns.windows(2).position(|w| w[1] == w[0]);
        if let Some(i) = dup {
            if !dedupe {
                let e = self.input_error(
                    InputErrorKind::DuplicateEpoch,
                    self.lines[i + 1] as usize,
                    self.epoch_text(i + 1, 3),
                    &format!("an epoch after the one at line {}", self.lines[i]),
                );
                return Err(e
                    .with_hint("pass --dedupe to keep the first sample at each epoch")
                    .into());
            }
            let mut keep = Vec::with_capacity(self.len());
            let mut worst = 0.0f64;
            let mut dropped = 0usize;
            for k in 0..self.len() {
                if k > 0 && self.offsets_ns[k] == self.offsets_ns[*keep.last().unwrap_or(&0)] {
                    let prev: usize = *keep.last().unwrap();
                    let d: f64 = (self.positions[k] - self.positions[prev]).norm();
                    worst = worst.max(d);
                    dropped += 1;
                } else {
                    keep.push(k);
                }
            }
            self.permute(&keep);
            notes.push(format!(
                "{}: object {}: dropped {dropped} samples at repeated epochs (kept the first; largest position difference {worst:.6} km)",
                self.source.path.display(),
                self.object
            ));
        }
        Ok(notes)
    }

    /// Reorders (or selects) samples by index.
    fn permute(&mut self, idx: &[usize]) {
        self.offsets_ns = idx.iter().map(|&k| self.offsets_ns[k]).collect();
        self.positions = idx.iter().map(|&k| self.positions[k]).collect();
        self.lines = idx.iter().map(|&k| self.lines[k]).collect();
        if let Some(v) = &self.velocities {
            self.velocities = Some(idx.iter().map(|&k| v[k]).collect());
        }
        if let Some(a) = &self.accelerations {
            self.accelerations = Some(idx.iter().map(|&k| a[k]).collect());
        }
    }

    /// The ratio |v| / |dr/dt| at interior sample `i`, where dr/dt is the central difference
    /// of the positions, or `None` where that difference is not a good estimate of the
    /// velocity. The difference over an arc that turns by 2*phi (phi: the angle between the
    /// two chords) is short of |v| by phi^2/6 relative (chord against arc), and with unequal
    /// steps h1, h2 it is the velocity at the interval's middle, off by phi*|h2-h1|/(h1+h2)
    /// relative; the sample is used when their sum is below [`VELOCITY_DIFFERENCE_BOUND`].
    /// Noise that dominates a chord turns it at random, so such samples drop out too.
    fn velocity_ratio(&self, i: usize, velocities: &[Vector3<f64>]) -> Option<f64> {
        let (t0, t1, t2) = (
            self.offsets_ns[i - 1],
            self.offsets_ns[i],
            self.offsets_ns[i + 1],
        );
        let (h1, h2) = (step_s(t0, t1), step_s(t1, t2));
        if !(h1 > 0.0 && h2 > 0.0) {
            return None;
        }
        let c1 = self.positions[i] - self.positions[i - 1];
        let c2 = self.positions[i + 1] - self.positions[i];
        let (n1, n2) = (c1.norm(), c2.norm());
        if !(n1 > 0.0 && n2 > 0.0) {
            return None;
        }
        let phi = (c1.dot(&c2) / (n1 * n2)).clamp(-1.0, 1.0).acos();
        let error = phi * phi / 6.0 + phi * (h2 - h1).abs() / (h1 + h2);
        if error.is_nan() || error > VELOCITY_DIFFERENCE_BOUND {
            return None;
        }
        let difference = (c1 + c2).norm() / (h1 + h2);
        let ratio = velocities[i].norm() / difference;
        ratio.is_finite().then_some(ratio)
    }

    /// Checks that velocities agree with the positions: the median of |v| / |dr/dt| (the
    /// central difference of positions, where it is a good estimate: see `velocity_ratio`)
    /// must lie within a factor [`VELOCITY_RATIO_LIMIT`] of 1. A wrong velocity unit (m/s
    /// read as km/s: 1000) is far outside; a correct one is within the difference's error
    /// ([`VELOCITY_DIFFERENCE_BOUND`], 10 %) plus noise. The decision needs at least
    /// [`VELOCITY_CHECK_MIN_SAMPLES`] usable samples and half of those looked at (noise or
    /// coarse sampling makes differences meaningless, and then nothing is decided); at most
    /// [`VELOCITY_CHECK_SAMPLES`] samples, evenly spread, are looked at. The error names the
    /// first sample out of bounds and the factor found.
    pub fn check_velocities(&self) -> Result<(), IngestError> {
        let Some(velocities) = self.velocities.as_deref() else {
            return Ok(());
        };
        let n = self.len();
        if n < 3 {
            return Ok(());
        }
        let stride = ((n - 2) / VELOCITY_CHECK_SAMPLES).max(1);
        let mut considered = 0usize;
        let mut ratios = Vec::with_capacity((n - 2) / stride + 1);
        for i in (1..n - 1).step_by(stride) {
            considered += 1;
            ratios.extend(self.velocity_ratio(i, velocities));
        }
        if ratios.len() < VELOCITY_CHECK_MIN_SAMPLES || 2 * ratios.len() < considered {
            return Ok(());
        }
        let mid = ratios.len() / 2;
        let (_, &mut median, _) = ratios.select_nth_unstable_by(mid, f64::total_cmp);
        let limit = VELOCITY_RATIO_LIMIT;
        if (1.0 / limit..=limit).contains(&median) {
            return Ok(());
        }
        let out = (1..n - 1)
            .find(|&i| {
                self.velocity_ratio(i, velocities)
                    .is_some_and(|r| !(1.0 / limit..=limit).contains(&r))
            })
            .unwrap_or(1);
        let speed = velocities[out].norm();
        let span_ns = i128::from(self.offsets_ns[out + 1]) - i128::from(self.offsets_ns[out - 1]);
        let difference =
            (self.positions[out + 1] - self.positions[out - 1]).norm() / (span_ns as f64 / 1e9);
        let near = |f: f64| (median / f - 1.0).abs() < 0.2;
        let hint = if near(1e3) {
            "velocities 1000x too large: m/s under a km/s header? name the unit (vx_m_s, vx[m/s])"
        } else if near(1e-3) {
            "velocities 1000x too small: km/s where m/s were declared, or positions in m read as km?"
        } else if near(1e4) || near(1e-4) {
            "a factor of 1e4: velocities in dm/s (the SP3 unit) read as km/s?"
        } else if near(60.0) || near(3600.0) || near(86_400.0) {
            "velocities per minute, hour or day read as per second?"
        } else {
            "velocities and positions disagree: a unit, a time column in another unit, or velocities of another object or frame?"
        };
        Err(InputError::new(
            InputErrorKind::AmbiguousUnits,
            &self.source.path,
            self.lines[out] as usize,
            None,
            format!("|v| = {speed:.6e} km/s where the positions move at {difference:.6e} km/s"),
            format!(
                "velocities that match the position differences; they are {median:.4}x them (median over {} samples)",
                ratios.len()
            ),
        )
        .with_hint(hint)
        .into())
    }

    /// Checks that positions about the Earth have a plausible size for km.
    pub fn check_plausible(&self) -> Result<(), IngestError> {
        if !self.is_earth_centred()
            || matches!(self.frame.kind, FrameKind::Relative | FrameKind::Rotating)
        {
            return Ok(());
        }
        let (lo, hi) = EARTH_RADIUS_PLAUSIBLE_KM;
        let (lo2, hi2) = (lo * lo, hi * hi);
        // Chunks scanned in parallel, each by a plain serial search (rayon's `position_first`
        // over single items took 6x a serial scan here), the first chunk's hit kept.
        let outside = self
            .positions
            .par_chunks(PARALLEL_MIN)
            .enumerate()
            .filter_map(|(c, chunk)| {
                chunk
                    .iter()
                    .position(|r| {
                        let n2 = r.norm_squared();
                        (n2 < lo2 || n2 > hi2) && {
                            let n = n2.sqrt();
                            n < lo || n > hi
                        }
                    })
                    .map(|i| c * PARALLEL_MIN + i)
            })
            .min();
        if let Some(i) = outside {
            let n = self.positions[i].norm();
            if n < lo {
                let e = InputError::new(
                    InputErrorKind::ImplausibleRadius,
                    &self.source.path,
                    self.lines[i] as usize,
                    None,
                    format!("|r| = {n:.6} km"),
                    format!("a distance from the Earth's centre of at least {lo} km"),
                )
                .with_hint(
                    "positions are read as km; if the file uses another unit, name it in the \
                     column header (x_m, x[m]), or declare the centre and frame (# center:, # frame:)",
                );
                return Err(e.into());
            }
            if n > hi {
                let e = InputError::new(
                    InputErrorKind::ImplausibleRadius,
                    &self.source.path,
                    self.lines[i] as usize,
                    None,
                    format!("|r| = {n:.6e} km"),
                    format!("a distance from the Earth's centre below {hi:e} km"),
                )
                .with_hint("these look like metres: name the unit in the header (x_m or x[m])");
                return Err(e.into());
            }
        }
        Ok(())
    }
}

/// Largest relative error of a central difference of positions as an estimate of the
/// velocity for the velocity check to use it (see `Ephemeris::velocity_ratio`): 10 %, far
/// inside [`VELOCITY_RATIO_LIMIT`] so that a correct file passes with margin.
pub const VELOCITY_DIFFERENCE_BOUND: f64 = 0.1;

/// Velocities whose median |v| / |dr/dt| is beyond this factor of 1 (either way) are refused:
/// 2, between the difference's error bound (1.1) and the smallest unit slip (dm/s against
/// m/s, 10).
pub const VELOCITY_RATIO_LIMIT: f64 = 2.0;

/// Usable samples the velocity check needs to decide anything.
pub const VELOCITY_CHECK_MIN_SAMPLES: usize = 3;

/// Most samples the velocity check looks at (evenly spread): the median of 4097 ratios is
/// as good a decision as that of a million.
pub const VELOCITY_CHECK_SAMPLES: usize = 4097;

/// Samples per task in the parallel validation passes (smaller arrays run on one thread).
const PARALLEL_MIN: usize = 1 << 16;

/// How SP3 velocity records are scaled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum VelocityUnits {
    /// Decimetres per second (the SP3 standard).
    DmPerS,
    /// Metres per second (some DORIS producers).
    MPerS,
    /// Kilometres per second.
    KmPerS,
}

impl VelocityUnits {
    /// Factor to km/s.
    pub fn to_km_s(self) -> f64 {
        match self {
            VelocityUnits::DmPerS => 1e-4,
            VelocityUnits::MPerS => 1e-3,
            VelocityUnits::KmPerS => 1.0,
        }
    }

    /// Parses `dm/s`, `m/s`, `km/s`.
    pub fn from_name(s: &str) -> Option<VelocityUnits> {
        match s.trim().to_ascii_lowercase().as_str() {
            "dm/s" | "dm_s" => Some(VelocityUnits::DmPerS),
            "m/s" | "m_s" => Some(VelocityUnits::MPerS),
            "km/s" | "km_s" => Some(VelocityUnits::KmPerS),
            _ => None,
        }
    }

    /// The unit's name.
    pub fn name(self) -> &'static str {
        match self {
            VelocityUnits::DmPerS => "dm/s",
            VelocityUnits::MPerS => "m/s",
            VelocityUnits::KmPerS => "km/s",
        }
    }
}

/// Settings of a read. Every field has a documented default (see [`ReadOptions::default`]).
#[derive(Debug, Clone)]
pub struct ReadOptions {
    /// Force a format instead of detecting it from the content. Default: detect.
    pub format: Option<Format>,
    /// CSV: epoch of `t = 0`; overrides a `# epoch:` comment. Default: the comment, else
    /// 2000-01-01T12:00:00 TT.
    pub epoch: Option<Epoch>,
    /// CSV field delimiter. Default `,`.
    pub delimiter: u8,
    /// CSV: frame name when the file does not declare one (`# frame:` or a `frame` column);
    /// one that disagrees with the file's declaration is an error naming both. Must be a
    /// name [`Frame::parse`] understands. Default: none.
    pub frame: Option<String>,
    /// CSV: centre when the file does not declare one (`# center:`); one that disagrees with
    /// the declaration is an error naming both. Default `EARTH`.
    pub center: Option<String>,
    /// Sort samples by epoch instead of rejecting out-of-order ones. Default false.
    pub sort: bool,
    /// Drop samples at repeated epochs instead of rejecting them. Default false.
    pub dedupe: bool,
    /// SP3 velocity units; default: decided from the file and reported.
    pub velocity_units: Option<VelocityUnits>,
    /// Check that Earth-centred positions have a plausible size in km. Default true.
    pub check_radius: bool,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            format: None,
            epoch: None,
            delimiter: b',',
            frame: None,
            center: None,
            sort: false,
            dedupe: false,
            velocity_units: None,
            check_radius: true,
        }
    }
}

/// What a read produced: one ephemeris per object (per segment for OEM), and warnings for
/// the user (things the reader decided or repaired).
#[derive(Debug, Clone)]
pub struct Loaded {
    pub format: Format,
    pub ephemerides: Vec<Ephemeris>,
    pub warnings: Vec<String>,
}

/// Reads an ephemeris file (`-`: standard input), detecting the format from the content
/// unless forced, and validates it (time order, plausibility, and for CSV and OEM velocities
/// against position differences: [`Ephemeris::check_velocities`]).
pub fn read(path: &Path, options: &ReadOptions) -> Result<Loaded, IngestError> {
    let bytes = crate::input::read_input(path)?;
    read_bytes(&crate::input::shown(path), &bytes, options)
}

/// As [`read`], from bytes already in memory (`path` is used in messages).
pub fn read_bytes(path: &Path, bytes: &[u8], options: &ReadOptions) -> Result<Loaded, IngestError> {
    if detect::is_blank(bytes) {
        return Err(InputError::new(
            InputErrorKind::Empty,
            path,
            0,
            None,
            "",
            "an ephemeris (CSV with a header row, CCSDS OEM, or SP3)",
        )
        .into());
    }
    let format = match options.format {
        Some(f) => f,
        None => detect::detect(path, bytes)?,
    };
    let mut loaded = match format {
        Format::Csv => csv::read(path, bytes, options)?,
        Format::OemKvn => oem::read(path, bytes)?,
        Format::OemXml => oem_xml::read(path, bytes)?,
        Format::Sp3 => sp3::read(path, bytes, options)?,
    };
    let mut notes = Vec::new();
    for e in &mut loaded.ephemerides {
        notes.extend(e.check_time_order(options.sort, options.dedupe)?);
        if options.check_radius {
            e.check_plausible()?;
        }
        // SP3 checks its velocities itself, while deciding their unit.
        if format != Format::Sp3 {
            e.check_velocities()?;
        }
    }
    loaded.warnings.extend(notes);
    Ok(loaded)
}

/// Picks one object from a read (by id or name), or the only one.
pub fn select(
    loaded: Loaded,
    object: Option<&str>,
    path: &Path,
) -> Result<Vec<Ephemeris>, IngestError> {
    match object {
        None => Ok(loaded.ephemerides),
        Some(id) => {
            let chosen: Vec<Ephemeris> = loaded
                .ephemerides
                .iter()
                .filter(|e| e.is_named(id))
                .cloned()
                .collect();
            if chosen.is_empty() {
                let mut names: Vec<&str> = loaded
                    .ephemerides
                    .iter()
                    .map(|e| e.object.as_str())
                    .collect();
                names.dedup();
                return Err(IngestError::NoSuchObject {
                    path: path.to_path_buf(),
                    object: id.to_string(),
                    available: names.join(", "),
                });
            }
            Ok(chosen)
        }
    }
}

/// The least and the greatest of `value(i)` over `range` (NaN-free values; infinity and minus
/// infinity for an empty range), in parallel pieces of at least [`PARALLEL_MIN`]: min and max
/// do not depend on the order, so the result is a serial fold's.
fn extremes(range: std::ops::Range<usize>, value: impl Fn(usize) -> f64 + Sync) -> (f64, f64) {
    let none = || (f64::INFINITY, f64::NEG_INFINITY);
    range
        .into_par_iter()
        .with_min_len(PARALLEL_MIN)
        .fold(none, |(lo, hi), i| {
            let x = value(i);
            (lo.min(x), hi.max(x))
        })
        .reduce(none, |a, b| (a.0.min(b.0), a.1.max(b.1)))
}

/// Seconds from offset `a` to offset `b` (ns). Offsets are only known to increase and may be
/// more than i64 apart: the difference in i64 when it fits (a hardware conversion to f64),
/// else in i128; both round the same integer to the nearest f64, so the value is the same.
#[inline]
fn step_s(a: i64, b: i64) -> f64 {
    match b.checked_sub(a) {
        Some(d) => d as f64 / 1e9,
        None => (i128::from(b) - i128::from(a)) as f64 / 1e9,
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_in_i64_is_the_step_in_i128() {
        // Beyond 2^53 ns the conversion rounds; both conversions round alike, and a
        // difference that overflows i64 takes the i128 path.
        let wide = |a: i64, b: i64| (i128::from(b) - i128::from(a)) as f64 / 1e9;
        let values = [
            i64::MIN,
            -9_007_199_254_740_993,
            -1,
            0,
            1,
            10_000_000_000,
            9_007_199_254_740_993,
            123_456_789_012_345_677,
            i64::MAX,
        ];
        for a in values {
            for b in values {
                assert_eq!(step_s(a, b).to_bits(), wide(a, b).to_bits(), "{a} -> {b}");
            }
        }
    }

    #[test]
    fn gap_factor_is_finite_and_at_least_one() {
        for bad in [f64::NAN, f64::INFINITY, -1.0, 0.0, 0.999] {
            let e = GapFactor::new(bad).unwrap_err();
            assert_eq!(e.input().unwrap().kind, InputErrorKind::Malformed, "{bad}");
        }
        assert_eq!(GapFactor::new(1.0).unwrap().get(), 1.0);
        assert_eq!(GapFactor::default(), GapFactor::DEFAULT);
        assert_eq!(GapFactor::DEFAULT.get(), 10.0);
    }

    #[test]
    fn frame_names_are_understood_or_refused() {
        for (name, kind) in [
            ("EME2000", FrameKind::Inertial),
            ("gcrf", FrameKind::Inertial),
            ("ICRF3", FrameKind::Inertial),
            ("ITRF2014", FrameKind::EarthFixed),
            ("ITRF-93", FrameKind::EarthFixed),
            ("IGb08", FrameKind::EarthFixed),
            ("WGS84", FrameKind::EarthFixed),
            ("CR3BP-EARTH-MOON", FrameKind::Rotating),
            ("RTN", FrameKind::Relative),
            ("UNSPECIFIED", FrameKind::Unknown),
        ] {
            let f = Frame::parse(&format!(" {name} ")).unwrap();
            assert_eq!((f.name.as_str(), f.kind), (name, kind));
            // The lenient classification agrees on every name parse accepts.
            assert_eq!(Frame::from_name(name).kind, kind);
        }
        let teme = Frame::parse("TEME").unwrap_err();
        assert_eq!(teme.kind, InputErrorKind::Unsupported);
        assert!(
            teme.expected
                .contains("convert the states to GCRF or EME2000 first")
        );
        // Of-date frames: known, and refused as unsupported.
        for of_date in ["TOD", "MOD"] {
            let r = Frame::parse(of_date).unwrap_err();
            assert_eq!(r.kind, InputErrorKind::Unsupported, "{of_date}");
        }
        for unknown in ["MARSIAU", "XYZ", ""] {
            let r = Frame::parse(unknown).unwrap_err();
            assert_eq!(r.kind, InputErrorKind::Malformed, "{unknown}");
            assert!(r.expected.contains(FRAME_NAMES));
        }
    }

    fn sample(object: &str) -> Ephemeris {
        Ephemeris::new(
            object,
            Frame::from_name("EME2000"),
            "EARTH",
            Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, TimeScale::UTC),
            Source {
                path: "mem".into(),
                format: Format::Csv,
                segment: 0,
                time_column: None,
            },
        )
    }

    /// A circular orbit of 7000 km sampled at `step_s`, velocities times `factor`.
    fn orbit(n: usize, step_s: f64, factor: f64) -> Ephemeris {
        let mut e = sample("leo");
        let mean_motion = (398_600.441_8_f64 / 7000f64.powi(3)).sqrt();
        for k in 0..n {
            let t = k as f64 * step_s;
            let (s, c) = (mean_motion * t).sin_cos();
            let r = Vector3::new(7000.0 * c, 7000.0 * s, 0.0);
            let v = Vector3::new(-s, c, 0.0) * 7000.0 * mean_motion * factor;
            e.push((t * 1e9) as i64, r, Some(v), None, k + 1);
        }
        e
    }

    #[test]
    fn velocity_ratio_is_within_its_stated_bound() {
        // At 240 s steps the chords turn by phi = n h = 0.26 rad: the difference is short of
        // |v| by sin(phi)/phi - 1 = -1.1 %, within phi^2/6 (1.1 %) and the 10 % bound.
        let e = orbit(10, 240.0, 1.0);
        let v = e.velocities.as_ref().unwrap();
        let ratio = e.velocity_ratio(5, v).unwrap();
        let phi = 240.0 * (398_600.441_8_f64 / 7000f64.powi(3)).sqrt();
        let expected = phi / phi.sin();
        assert!((ratio - expected).abs() < 1e-9, "{ratio} vs {expected}");
        // At 1200 s steps phi = 1.3 rad: the difference is no estimate; not used.
        let coarse = orbit(10, 1200.0, 1.0);
        assert!(
            coarse
                .velocity_ratio(5, coarse.velocities.as_ref().unwrap())
                .is_none()
        );
        assert!(coarse.check_velocities().is_ok());
        assert!(orbit(10, 240.0, 1.0).check_velocities().is_ok());
        for factor in [1e3, 1e-3, 1e4, 60.0, 0.0] {
            let e = orbit(10, 240.0, factor).check_velocities().unwrap_err();
            assert_eq!(e.input().unwrap().line, 2, "{factor}");
        }
    }

    /// The step statistics, gaps, radius range and radius check (parallel over chunks of
    /// PARALLEL_MIN samples, with short cuts for a uniform grid) against their definitions
    /// computed serially, on grids longer than several chunks.
    #[test]
    fn summaries_match_their_serial_definitions() {
        let n = 5 * PARALLEL_MIN + 123;
        // A pseudo-random walk of steps (10 s +- up to 3 s, a few 200-s gaps) and radii.
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut irregular = sample("walk");
        let mut t = 0i64;
        for k in 0..n {
            let r = 6900.0 + 300.0 * next();
            let a = next() * std::f64::consts::TAU;
            irregular.push(
                t,
                Vector3::new(r * a.cos(), r * a.sin(), 0.0),
                None,
                None,
                k + 1,
            );
            let step = if k % 40_000 == 39_999 {
                200e9
            } else {
                7e9 + 6e9 * next()
            };
            t += step as i64;
        }
        let uniform = orbit(n, 10.0, 1.0);
        for e in [&irregular, &uniform] {
            let mut steps: Vec<f64> = e
                .offsets_ns
                .windows(2)
                .map(|w| (w[1] - w[0]) as f64 / 1e9)
                .collect();
            steps.sort_by(f64::total_cmp);
            let m = steps.len();
            let median = if m % 2 == 1 {
                steps[m / 2]
            } else {
                0.5 * (steps[m / 2 - 1] + steps[m / 2])
            };
            let stats = e.step_stats().unwrap();
            assert_eq!(stats.min_s, steps[0]);
            assert_eq!(stats.max_s, steps[m - 1]);
            assert_eq!(stats.median_s, median);
            let factor = GapFactor::new(10.0).unwrap();
            let gaps = e.gaps(factor);
            let expected: Vec<usize> = e
                .offsets_ns
                .windows(2)
                .enumerate()
                .filter(|(_, w)| (w[1] - w[0]) as f64 / 1e9 > 10.0 * median)
                .map(|(i, _)| i)
                .collect();
            assert_eq!(gaps.iter().map(|g| g.after).collect::<Vec<_>>(), expected);
            let radii = e.positions.iter().map(|r| r.norm());
            let lo = radii.clone().fold(f64::INFINITY, f64::min);
            let hi = radii.fold(f64::NEG_INFINITY, f64::max);
            assert_eq!(e.radius_range_km(), Some((lo, hi)));
        }
        // The irregular grid has its eight gaps; the uniform one none.
        assert_eq!(irregular.gaps(GapFactor::DEFAULT).len(), (n - 1) / 40_000);
        assert!(uniform.gaps(GapFactor::DEFAULT).is_empty());
        // The radius check names the first implausible sample, not another chunk's.
        let mut bad = uniform.clone();
        for i in [3 * PARALLEL_MIN + 5, PARALLEL_MIN + 17, 2 * PARALLEL_MIN] {
            bad.positions[i] *= 1e3;
        }
        let e = bad.check_plausible().unwrap_err();
        assert_eq!(e.input().unwrap().line, PARALLEL_MIN + 18);
        assert!(uniform.check_plausible().is_ok());
    }

    #[test]
    fn rebase_keeps_a_utc_origin_out_of_a_leap_second() {
        let origin = time::parse_epoch_with_scale("2016-12-31T23:59:58 UTC").unwrap();
        let mut e = sample("a");
        e.origin = origin;
        for k in 2..5 {
            e.push(
                k * 1_000_000_000,
                Vector3::new(7000.0, 0.0, 0.0),
                None,
                None,
                0,
            );
        }
        e.rebase_to_first();
        assert_eq!(e.time_scale(), TimeScale::UTC);
        assert_eq!(e.epoch_text(0, 0), "2016-12-31T23:59:60");
        assert_eq!(e.epoch_text(1, 0), "2017-01-01T00:00:00");
        assert_eq!(e.offsets_ns[0], 1_000_000_000);
        assert_eq!(time::format_calendar(e.origin, 0), "2016-12-31T23:59:59");
    }
}
