//! Curvature templates: a compact, frame-independent description of a trajectory's shape
//! (THEORY sections 1, 4 and 7), fitted to observations, compared across objects, and used
//! as the constraint that generates or controls a new trajectory.
//!
//! A template is either a **shape** of one of the curve families of `family` (curvature as
//! a function of the distance from the frame's origin, the curve's centre or focus) or a
//! **profile** (`profile`): curvature as a spline of arc length, swept angle or time, built
//! from any curvature history. Curvature values are for travel counter-clockwise about the
//! template's normal (the source arc's mean angular momentum when fitted); the forward engine
//! applies them about its own initial orbit normal.
//!
//! # The JSON format (`format = "kappa-template"`, `version = 1`)
//!
//! ```json
//! {
//!   "format": "kappa-template", "version": 1, "tool": "kappa 0.1.0",
//!   "label": "leo-log-spiral",
//!   "shape": { "family": "log-spiral", "b": 0.0005, "c_km": 7000.0 },
//!   "profile": null,
//!   "parameters": [ { "name": "b", "unit": "1", "range": "any", "value": 0.0005, "sigma": 1e-6 } ],
//!   "covariance": [[1e-12]],
//!   "frame": "EME2000", "centre": "EARTH", "normal": [0.0, -0.477, 0.879], "signed": true,
//!   "fit": { ... }, "source": { ... }, "ranking": [ ... ]
//! }
//! ```
//!
//! Exactly one of `shape` and `profile` is present. `shape` holds the values that are used;
//! `parameters` describes them (unit, valid range, 1-sigma) for people, and `covariance` is in
//! the order of `parameters`. `fit`, `source` and `ranking` are present when the template was
//! fitted (`kappa template fit`). A reader refuses any other `format` or a newer `version`.

pub(crate) mod family;
pub mod fit;
pub(crate) mod profile;

use std::path::Path;

use serde::{Deserialize, Serialize};

pub use family::{Kind, Shape};
pub use profile::{Profile, Variable};

use crate::curvature::CurvatureHistory;
use crate::input::{InputError, InputErrorKind};

/// The `format` value of every template file.
pub const FORMAT: &str = "kappa-template";
/// The newest format version this build reads and the one it writes.
pub const VERSION: u32 = 1;

/// A described parameter with its fitted 1-sigma.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Parameter {
    pub name: String,
    pub unit: String,
    pub range: String,
    pub value: f64,
    #[serde(default)]
    pub sigma: Option<f64>,
}

/// Where a fitted template came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SourceInfo {
    pub path: String,
    pub sha256: String,
    pub object: String,
    pub arc: usize,
    pub samples: usize,
    pub span_s: f64,
}

/// A curvature template.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Template {
    pub format: String,
    pub version: u32,
    #[serde(default)]
    pub tool: Option<String>,
    #[serde(default)]
    pub label: Option<String>,
    #[serde(default)]
    pub shape: Option<Shape>,
    #[serde(default)]
    pub profile: Option<Profile>,
    #[serde(default)]
    pub parameters: Vec<Parameter>,
    #[serde(default)]
    pub covariance: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    pub frame: Option<String>,
    #[serde(default)]
    pub centre: Option<String>,
    /// The axis about which the source's curvature is counter-clockwise positive.
    #[serde(default)]
    pub normal: Option<[f64; 3]>,
    /// False when the source arc was not near-planar and its curvature is unsigned.
    #[serde(default = "yes")]
    pub signed: bool,
    #[serde(default)]
    pub fit: Option<fit::FitSummary>,
    #[serde(default)]
    pub source: Option<SourceInfo>,
    #[serde(default)]
    pub ranking: Vec<fit::Ranked>,
}

fn yes() -> bool {
    true
}

/// Where along a trajectory a template is evaluated: distance from the frame's origin, and
/// arc length, swept angle and time from the trajectory's start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    pub radius_km: f64,
    pub arc_km: f64,
    pub angle_rad: f64,
    pub t_s: f64,
}

/// The slack of [`Template::in_range`]: `{abs 0, rel 1e-6}` of the range's larger bound.
pub const RANGE_SLACK: crate::numeric::Tolerance = crate::numeric::Tolerance {
    abs: 0.0,
    rel: 1e-6,
};

/// Why a template cannot be made, read or used.
#[derive(Debug, thiserror::Error)]
pub enum TemplateError {
    /// An unreadable or invalid file.
    #[error(transparent)]
    Input(Box<InputError>),
    /// Too few samples with a defined curvature for a fit of `parameters` parameters.
    #[error(
        "{usable} usable curvature samples (of {dropped} dropped: {}): a fit of {parameters} parameters needs at least {needed}",
        first_dropped_text(first_dropped)
    )]
    TooFewSamples {
        usable: usize,
        dropped: usize,
        /// The first dropped sample and why it was dropped.
        first_dropped: Option<(usize, &'static str)>,
        parameters: usize,
        needed: usize,
    },
    /// No starting point of a family's grid gives a finite curvature along the arc.
    #[error("no starting point of the {family} family gives a finite curvature on this arc")]
    NoStartingPoint { family: &'static str },
    /// Levenberg-Marquardt diverged from every starting point of a family.
    #[error("the {family} fit diverged from every start")]
    Diverged { family: &'static str },
    /// The SVD of a fit's Jacobian failed.
    #[error("the {family} fit's Jacobian: {source}")]
    Jacobian {
        family: &'static str,
        #[source]
        source: crate::numeric::NumericError,
    },
    /// Every family failed; each with why.
    #[error("no family could be fitted: {}", failures_text(failures))]
    NoFamily {
        failures: Vec<(&'static str, String)>,
    },
    /// The profile fit failed.
    #[error(transparent)]
    Profile(#[from] profile::ProfileError),
    /// The arc asked for is not in the input.
    #[error("{}: no arc {arc}: the input has {arcs} (arcs are numbered from 0)", path.display())]
    NoSuchArc {
        path: std::path::PathBuf,
        arc: usize,
        arcs: usize,
    },
    /// No sample of the arc has a defined curvature.
    #[error("{}: arc {arc} has no sample with a defined curvature ({flagged} flagged)", path.display())]
    NoDefinedCurvature {
        path: std::path::PathBuf,
        arc: usize,
        flagged: usize,
    },
    /// A template library folder without templates.
    #[error("{}: no template files (*.json) in this folder", path.display())]
    EmptyLibrary { path: std::path::PathBuf },
}

/// "first at sample 7, no curvature sigma", or "none".
fn first_dropped_text(first: &Option<(usize, &'static str)>) -> String {
    first
        .map(|(i, w)| format!("first at sample {i}, {w}"))
        .unwrap_or_else(|| "none".into())
}

/// "circle: why; ellipse: why".
fn failures_text(failures: &[(&'static str, String)]) -> String {
    failures
        .iter()
        .map(|(k, e)| format!("{k}: {e}"))
        .collect::<Vec<_>>()
        .join("; ")
}

impl From<InputError> for TemplateError {
    fn from(e: InputError) -> Self {
        TemplateError::Input(Box::new(e))
    }
}

impl Template {
    /// A template of a shape with no fit attached.
    pub fn from_shape(shape: Shape) -> Template {
        Template::bare(Some(shape), None, describe(&shape, None))
    }

    /// A template of a profile.
    pub fn from_profile(profile: Profile) -> Template {
        let described = |name: &str, range: &str, value: f64| Parameter {
            name: name.into(),
            unit: "1".into(),
            range: range.into(),
            value,
            sigma: None,
        };
        let parameters = vec![
            described("intervals", ">= 1", profile.intervals as f64),
            described("smoothing", ">= 0", profile.smoothing),
        ];
        Template::bare(None, Some(profile), parameters)
    }

    fn bare(
        shape: Option<Shape>,
        profile: Option<Profile>,
        parameters: Vec<Parameter>,
    ) -> Template {
        Template {
            format: FORMAT.into(),
            version: VERSION,
            tool: Some(format!(
                "{} {}",
                crate::output::TOOL.name,
                crate::output::TOOL.version
            )),
            label: None,
            shape,
            profile,
            parameters,
            covariance: None,
            frame: None,
            centre: None,
            normal: None,
            signed: true,
            fit: None,
            source: None,
            ranking: Vec::new(),
        }
    }

    /// The family's name (`profile` for profiles).
    pub fn family_name(&self) -> &'static str {
        match (&self.shape, &self.profile) {
            (Some(s), _) => s.kind().name(),
            _ => "profile",
        }
    }

    /// Curvature (1/km, counter-clockwise about the normal) at a point of a path. A profile
    /// starts at its own `start` unless `offset` gives the variable's value at the path's
    /// start.
    pub fn kappa(&self, at: &PathPoint, offset: Option<f64>) -> f64 {
        match (&self.shape, &self.profile) {
            (Some(s), _) => s.kappa_at_radius(at.radius_km),
            (None, Some(p)) => p.kappa_at(profile_x(p, at, offset)),
            (None, None) => unreachable!("validated: a shape or a profile"),
        }
    }

    /// Whether a path point lies in the template's range (radius range of a shape, variable
    /// range of a profile, each with a relative slack of 1e-6).
    pub fn in_range(&self, at: &PathPoint, offset: Option<f64>) -> bool {
        let inside = |x: f64, lo: f64, hi: f64| {
            let slack = RANGE_SLACK.threshold(lo.abs().max(hi.abs()).max(1e-300));
            x >= lo - slack && x <= hi + slack
        };
        match (&self.shape, &self.profile) {
            (Some(s), _) => {
                let (lo, hi) = s.radius_range();
                inside(at.radius_km, lo, if hi.is_finite() { hi } else { f64::MAX })
            }
            (None, Some(p)) => inside(profile_x(p, at, offset), p.start, p.end),
            (None, None) => false,
        }
    }

    /// 1-sigma of the template's curvature at a point (profiles only; shapes carry their
    /// parameters' covariance instead).
    pub fn sigma(&self, at: &PathPoint, offset: Option<f64>) -> Option<f64> {
        self.profile
            .as_ref()
            .map(|p| p.sigma_at(profile_x(p, at, offset)))
    }

    /// Checks format, version and content.
    pub fn validate(&self) -> Result<(), String> {
        if self.format != FORMAT {
            return Err(format!("format = {:?}: expected {FORMAT:?}", self.format));
        }
        if self.version == 0 || self.version > VERSION {
            return Err(format!(
                "version = {}: this kappa reads versions 1 to {VERSION}",
                self.version
            ));
        }
        match (&self.shape, &self.profile) {
            (Some(s), None) => s.validate(),
            (None, Some(p)) => p.validate(),
            (Some(_), Some(_)) => Err("both `shape` and `profile`: expected exactly one".into()),
            (None, None) => Err("neither `shape` nor `profile`: expected exactly one".into()),
        }
    }

    /// Reads and validates a template file; errors give the file, line, column and text.
    pub fn read(path: &Path) -> Result<Template, TemplateError> {
        let text = InputError::read_text(path, "a readable kappa template (JSON)")?;
        Template::parse(path, &text)
    }

    /// Parses and validates template JSON.
    pub fn parse(path: &Path, text: &str) -> Result<Template, TemplateError> {
        let t: Template = serde_json::from_str(text).map_err(|e| {
            let line_text = text.lines().nth(e.line().saturating_sub(1)).unwrap_or("");
            InputError::new(
                if text.trim().is_empty() {
                    InputErrorKind::Empty
                } else {
                    InputErrorKind::Malformed
                },
                path,
                e.line(),
                Some(crate::input::Column::At {
                    column: e.column(),
                    name: "template".into(),
                }),
                line_text.trim(),
                format!("a kappa template (JSON, format {FORMAT:?}, see `kappa::template`): {e}"),
            )
        })?;
        t.validate().map_err(|what| {
            let key = if what.starts_with("format") {
                "\"format\""
            } else if what.starts_with("version") {
                "\"version\""
            } else if t.profile.is_some() {
                "\"profile\""
            } else {
                "\"shape\""
            };
            let (line, col) = crate::input::TomlSource {
                path,
                text,
                what: "template",
            }
            .find(key);
            let line_text = text.lines().nth(line.saturating_sub(1)).unwrap_or("");
            InputError::new(
                InputErrorKind::Malformed,
                path,
                line,
                Some(crate::input::Column::At {
                    column: col,
                    name: key.trim_matches('"').into(),
                }),
                line_text.trim(),
                what,
            )
        })?;
        let mut t = t;
        if t.parameters.is_empty()
            && let Some(s) = &t.shape
        {
            t.parameters = describe(s, None);
        }
        Ok(t)
    }

    /// The template as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a template serialises")
    }
}

fn profile_x(p: &Profile, at: &PathPoint, offset: Option<f64>) -> f64 {
    let base = offset.unwrap_or(p.start);
    base + match p.variable {
        Variable::ArcLength => at.arc_km,
        Variable::Angle => at.angle_rad,
        Variable::Time => at.t_s,
    }
}

/// The shape's parameters described, with 1-sigma when a covariance is given.
pub fn describe(shape: &Shape, cov: Option<&[Vec<f64>]>) -> Vec<Parameter> {
    shape
        .kind()
        .params()
        .iter()
        .zip(shape.values())
        .enumerate()
        .map(|(i, (p, v))| Parameter {
            name: p.name.into(),
            unit: p.unit.into(),
            range: p.range.into(),
            value: v,
            sigma: cov.map(|c| c[i][i].max(0.0).sqrt()),
        })
        .collect()
}

/// How many 1-sigma of the radius its range along the arc must span for curvature as a
/// function of radius to be resolved (see [`fit::fit_auto`]).
pub const RESOLVED_RADIUS_SIGMAS: f64 = 100.0;

/// Curvature observations along an arc, the input of every fit.
#[derive(Debug, Clone, Default)]
pub struct Observations {
    pub t_s: Vec<f64>,
    pub radius_km: Vec<f64>,
    pub arc_km: Vec<f64>,
    pub angle_rad: Vec<f64>,
    pub kappa: Vec<f64>,
    pub sigma: Vec<f64>,
    /// 1-sigma of the radius (0 when the source does not say).
    pub sigma_radius_km: Vec<f64>,
    /// Whether the curvature is signed (near-planar source).
    pub signed: bool,
    pub normal: Option<[f64; 3]>,
    /// Samples dropped because curvature or its sigma was undefined, with why.
    pub dropped: Vec<(usize, &'static str)>,
}

impl Observations {
    /// The usable samples of a curvature history: those with a curvature and a positive
    /// sigma (undefined ones are counted in `dropped`, never used). Times are from the
    /// arc's first sample.
    pub fn from_history(h: &CurvatureHistory) -> Observations {
        let mut o = Observations {
            signed: h.planar,
            normal: h.mean_h,
            ..Default::default()
        };
        let t0 = h.samples.first().map_or(0.0, |s| s.t_s);
        for (i, s) in h.samples.iter().enumerate() {
            let why = if s.flag_speed {
                Some("speed ~ 0")
            } else if s.flag_straight {
                Some("straight flight")
            } else {
                None
            };
            match (why, s.kappa_1_km, s.sigma_kappa_1_km) {
                (None, Some(k), Some(sg)) if sg > 0.0 && sg.is_finite() && k.is_finite() => {
                    o.t_s.push(s.t_s - t0);
                    o.radius_km.push(s.radius_km);
                    o.arc_km.push(s.arc_km);
                    o.angle_rad.push(s.angle_rad);
                    o.kappa.push(k);
                    o.sigma.push(sg);
                    o.sigma_radius_km.push(s.sigma_radius_km.unwrap_or(0.0));
                }
                (Some(w), _, _) => o.dropped.push((i, w)),
                _ => o.dropped.push((i, "no curvature sigma")),
            }
        }
        o
    }

    pub fn len(&self) -> usize {
        self.kappa.len()
    }

    pub fn is_empty(&self) -> bool {
        self.kappa.is_empty()
    }

    pub fn point(&self, i: usize) -> PathPoint {
        PathPoint {
            radius_km: self.radius_km[i],
            arc_km: self.arc_km[i],
            angle_rad: self.angle_rad[i],
            t_s: self.t_s[i],
        }
    }

    /// Whether the distance from the origin varies enough along the arc to resolve curvature
    /// as a function of it: its range against the median 1-sigma of the radius (true when
    /// the source gives no sigma).
    pub fn radius_resolved(&self) -> bool {
        let mut s: Vec<f64> = self.sigma_radius_km.clone();
        if s.is_empty() {
            return true;
        }
        s.sort_by(f64::total_cmp);
        let sigma = s[s.len() / 2];
        let (lo, hi) = self
            .radius_km
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &r| (a.min(r), b.max(r)));
        sigma <= 0.0 || hi - lo > RESOLVED_RADIUS_SIGMAS * sigma
    }

    /// The variable of a profile at every sample.
    pub fn variable(&self, v: Variable) -> &[f64] {
        match v {
            Variable::ArcLength => &self.arc_km,
            Variable::Angle => &self.angle_rad,
            Variable::Time => &self.t_s,
        }
    }
}

/// Parses a `curvature.csv` as written by `kappa curvature` or `kappa analyze` (columns `t`,
/// `kappa`, `sigma_kappa`, `flags`, `arc`, `r`, `s`, `theta`, and `sigma_r` when present;
/// comment lines `#`), keeping arc `arc`. Errors give the file, line, column and text.
/// `path` names the file in messages.
pub fn parse_curvature_csv(
    path: &Path,
    text: &str,
    arc: usize,
) -> Result<Observations, TemplateError> {
    // The arc's own comment line: `# comment arc K: signed curvature about mean h = (...)`.
    let arc_tag = format!("arc {arc}: ");
    let mut o = Observations {
        signed: text
            .lines()
            .any(|l| l.starts_with('#') && l.contains(&format!("{arc_tag}signed curvature"))),
        ..Default::default()
    };
    let mut header: Option<Vec<String>> = None;
    let need = [
        "t",
        "kappa",
        "sigma_kappa",
        "flags",
        "arc",
        "r",
        "s",
        "theta",
    ];
    let mut idx = [0usize; 8];
    // Optional (written since the radius sigma was added): sigma_r.
    let mut idx_sigma_r: Option<usize> = None;
    let mut t0 = None;
    let mut sample = 0usize;
    for (ln, line) in text.lines().enumerate() {
        let lnum = ln + 1;
        if line.starts_with('#') {
            if !line.contains(&arc_tag) {
                continue;
            }
            if let Some(rest) = line.split("about mean h = (").nth(1) {
                let v: Vec<f64> = rest
                    .trim_end_matches(')')
                    .split(',')
                    .filter_map(|x| x.trim().parse().ok())
                    .collect();
                if v.len() == 3 && o.normal.is_none() {
                    o.normal = Some([v[0], v[1], v[2]]);
                }
            }
            continue;
        }
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        let Some(h) = &header else {
            let names: Vec<String> = fields.iter().map(|f| f.trim().to_lowercase()).collect();
            for (k, want) in need.iter().enumerate() {
                idx[k] = names.iter().position(|n| n == want).ok_or_else(|| {
                    InputError::new(
                        InputErrorKind::MissingColumn,
                        path,
                        lnum,
                        None,
                        line,
                        format!(
                            "a curvature.csv header with the column `{want}` (written by `kappa curvature` or `kappa analyze`)"
                        ),
                    )
                })?;
            }
            idx_sigma_r = names.iter().position(|n| n == "sigma_r");
            header = Some(names);
            continue;
        };
        if fields.len() != h.len() {
            return Err(InputError::new(
                InputErrorKind::FieldCount,
                path,
                lnum,
                None,
                line,
                format!("{} fields as in the header", h.len()),
            )
            .into());
        }
        let num = |k: usize, allow_empty: bool| -> Result<Option<f64>, TemplateError> {
            let f = fields[idx[k]].trim();
            if f.is_empty() && allow_empty {
                return Ok(None);
            }
            let col = Some(crate::input::Column::Field {
                number: idx[k] + 1,
                name: need[k].into(),
            });
            let v: f64 = f.parse().map_err(|_| {
                InputError::new(
                    InputErrorKind::Malformed,
                    path,
                    lnum,
                    col.clone(),
                    f,
                    "a number",
                )
            })?;
            if !v.is_finite() {
                return Err(InputError::new(
                    InputErrorKind::NonFinite,
                    path,
                    lnum,
                    col,
                    f,
                    "a finite number",
                )
                .into());
            }
            Ok(Some(v))
        };
        let this_arc = num(4, false)?.expect("required") as usize;
        if this_arc != arc {
            continue;
        }
        let t = num(0, false)?.expect("required");
        let t0v = *t0.get_or_insert(t);
        let flags = fields[idx[3]].trim();
        match (num(1, true)?, num(2, true)?) {
            (Some(k), Some(s)) if s > 0.0 && flags.is_empty() => {
                o.t_s.push(t - t0v);
                o.kappa.push(k);
                o.sigma.push(s);
                o.radius_km.push(num(5, false)?.expect("required"));
                o.sigma_radius_km.push(
                    idx_sigma_r
                        .and_then(|k| fields[k].trim().parse::<f64>().ok())
                        .filter(|v| v.is_finite() && *v >= 0.0)
                        .unwrap_or(0.0),
                );
                o.arc_km.push(num(6, false)?.expect("required"));
                o.angle_rad.push(num(7, false)?.expect("required"));
            }
            _ => o.dropped.push((
                sample,
                if flags.contains('s') {
                    "speed ~ 0"
                } else if flags.contains('b') {
                    "straight flight"
                } else {
                    "no curvature sigma"
                },
            )),
        }
        sample += 1;
    }
    if header.is_none() {
        return Err(InputError::new(
            InputErrorKind::Empty,
            path,
            0,
            None,
            "",
            "a curvature.csv header and rows",
        )
        .into());
    }
    Ok(o)
}
