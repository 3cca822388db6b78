//! A control scenario: a simulation scenario ([`crate::simulate::Scenario`]) with
//! `[[constraint]]` tables (active for the whole run) and `[[phase]]` tables (each with its
//! own constraints, ending at a time, after a duration or at an event). The simulation stage
//! keeps these tables as TOML; they are read here, from the scenario text, with located
//! errors, and the template files of template constraints are loaded once.

use std::path::Path;

use nalgebra::Vector3;
use serde::Deserialize;

use super::ControlError;
use crate::input::{InputError, TomlSource};
use crate::simulate::{Prepared, Scenario};

/// A constraint of a control scenario.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ConstraintSpec {
    /// Curvature about the orbit normal of the initial state (planar): a constant kappa
    /// (1/km), or a logarithmic spiral r = c e^(b theta) (kappa = 1/(|r| sqrt(1 + b^2))), or a
    /// circle of radius `radius_km`.
    Curvature {
        #[serde(default)]
        kappa_1_km: Option<f64>,
        #[serde(default)]
        log_spiral_b: Option<f64>,
        #[serde(default)]
        radius_km: Option<f64>,
        /// The centre the path is measured about (`origin`, default, or `moon`).
        #[serde(default)]
        about: About,
    },
    /// A logarithmic spiral r = c e^(b theta) flown at the local circular speed: curvature
    /// 1/(|r| sqrt(1 + b^2)) about the initial normal and d|h|/dt = (mu / (2 |r|)) sin(g) cos(g),
    /// g = atan(b) (|h| = sqrt(mu |r|) cos g along the spiral). Start on it: speed
    /// sqrt(mu/|r|), flight-path angle atan(b). About the Moon (`about = "moon"`) r, v and mu
    /// are the Moon's: the spiral is flown in the frame that moves with the Moon, about the
    /// orbit normal relative to the Moon at the start of the phase. With `gain_1_s` > 0 an
    /// |h| off the spiral's is brought onto it: d|h|/dt gets -gain (|h| - sqrt(mu |r|) cos g),
    /// which removes an arrival's excess speed at that rate.
    LogSpiral {
        b: f64,
        #[serde(default)]
        about: About,
        #[serde(default)]
        gain_1_s: f64,
    },
    /// d|h|/dt = alpha (km^2/s^2); 0 is torque-free.
    AngularMomentumRate { alpha_km2_s2: f64 },
    /// d|v|/dt = value (km/s^2).
    SpeedRate { km_s2: f64 },
    /// d|v|/dt = v^ . a_world: the speed changes only by the world's own dynamics (the
    /// scenario's known model and its Moon; in the CR3BP, gravity and the frame's terms),
    /// whatever the hidden
    /// forces do. With a curvature template of a natural arc this replays the arc in time as
    /// well as in shape: on the same path the speed is then the natural one (in the CR3BP,
    /// the Jacobi integral's), and the control is what cancels the hidden forces.
    NaturalSpeed,
    /// |r| = radius_km, Baumgarte-stabilised (about the Moon with `about = "moon"`).
    HoldRadius {
        radius_km: f64,
        #[serde(default)]
        zeta: f64,
        #[serde(default)]
        omega_rad_s: f64,
        #[serde(default)]
        about: About,
    },
    /// z/|r| = sin(latitude_deg), Baumgarte-stabilised.
    HoldLatitude {
        latitude_deg: f64,
        #[serde(default)]
        zeta: f64,
        #[serde(default)]
        omega_rad_s: f64,
    },
    /// A fixed offset `offset_km` from the frame's origin (in the Hill world: a fixed position
    /// relative to the target), Baumgarte-stabilised. (A circle about the target is
    /// `hold-radius` with `hold-plane` in the Hill world.)
    HoldOffset {
        offset_km: [f64; 3],
        #[serde(default)]
        zeta: f64,
        #[serde(default)]
        omega_rad_s: f64,
    },
    /// |r| follows a geometric (exponential) profile from `from_km` at `start_s` to `to_km`
    /// at `stop_s` (held at the ends outside), Baumgarte-stabilised. With `angular-rate` it
    /// flies a logarithmic spiral r = R0 e^(b theta), b = ln(to/from) / (omega (stop - start)).
    RadiusProfile {
        from_km: f64,
        to_km: f64,
        start_s: f64,
        stop_s: f64,
        #[serde(default)]
        zeta: f64,
        #[serde(default)]
        omega_rad_s: f64,
    },
    /// The angular rate about the initial orbit normal held at `omega_rad_s` (rad/s), its
    /// error damped at `gain_1_s` (1/s, default 0).
    AngularRate {
        omega_rad_s: f64,
        #[serde(default)]
        gain_1_s: f64,
    },
    /// The orbit plane of the initial state, Baumgarte-stabilised.
    HoldPlane {
        #[serde(default)]
        zeta: f64,
        #[serde(default)]
        omega_rad_s: f64,
    },
    /// Curvature from a template file (`kappa template fit` writes them; see
    /// `kappa::template`), about the initial orbit normal: a shape's curvature at the
    /// distance from the frame's origin, or a profile's at the arc length, swept angle or
    /// time flown since the start (plus `offset`, the profile variable's value at the start;
    /// default the profile's own start). Only the shape of the path is constrained: pair it
    /// with a rate constraint (speed rate, angular-momentum rate) or leave the rate to the
    /// natural dynamics.
    Template {
        file: std::path::PathBuf,
        #[serde(default)]
        offset: Option<f64>,
        /// The axis about which the template's signed curvature is applied: `initial` (the
        /// initial orbit normal, default: the template's shape flown in the new orbit plane)
        /// or `template` (the template's own normal, in the scenario's frame: for replaying
        /// an arc whose angular momentum about the origin changes sign, as a libration does).
        #[serde(default)]
        axis: TemplateAxis,
        /// The template, loaded when the scenario is read.
        #[serde(skip)]
        loaded: Option<std::sync::Arc<crate::template::Template>>,
    },
}

/// A constraint's number outside its domain: the key, the value as found, and the domain.
#[derive(Debug, Clone, PartialEq)]
pub struct DomainError {
    pub key: &'static str,
    pub found: String,
    pub expected: String,
}

impl ConstraintSpec {
    /// Checks every number of the constraint against its domain: lengths and radii finite
    /// and > 0, rates and curvatures finite, Baumgarte gains finite and >= 0 (a negative
    /// gain makes the violation grow instead of decay), latitudes in [-90, 90] deg, and
    /// exactly one of a curvature's three forms.
    pub fn check_domain(&self) -> Result<(), DomainError> {
        let fail = |key: &'static str, v: f64, expected: &str| {
            Err(DomainError {
                key,
                found: v.to_string(),
                expected: format!("{key} {expected}"),
            })
        };
        let finite = |key: &'static str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                fail(key, v, "finite")
            }
        };
        let positive = |key: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                fail(key, v, "finite and > 0")
            }
        };
        let gain = |key: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                fail(
                    key,
                    v,
                    "finite and >= 0 (a negative gain amplifies the error)",
                )
            }
        };
        let baumgarte = |zeta: f64, omega: f64| {
            gain("zeta", zeta)?;
            gain("omega_rad_s", omega)
        };
        match *self {
            ConstraintSpec::Curvature {
                kappa_1_km,
                log_spiral_b,
                radius_km,
                ..
            } => {
                let given = [kappa_1_km, log_spiral_b, radius_km]
                    .iter()
                    .filter(|x| x.is_some())
                    .count();
                if given != 1 {
                    return Err(DomainError {
                        key: "curvature",
                        found: format!("{given} of kappa_1_km, log_spiral_b, radius_km"),
                        expected: "exactly one of kappa_1_km, log_spiral_b, radius_km".into(),
                    });
                }
                if let Some(k) = kappa_1_km {
                    finite("kappa_1_km", k)?;
                }
                if let Some(b) = log_spiral_b {
                    finite("log_spiral_b", b)?;
                }
                if let Some(r) = radius_km {
                    // A signed curvature is kappa_1_km; a radius is a length.
                    positive("radius_km", r)?;
                }
                Ok(())
            }
            ConstraintSpec::LogSpiral { b, gain_1_s, .. } => {
                finite("b", b)?;
                gain("gain_1_s", gain_1_s)
            }
            ConstraintSpec::AngularMomentumRate { alpha_km2_s2 } => {
                finite("alpha_km2_s2", alpha_km2_s2)
            }
            ConstraintSpec::SpeedRate { km_s2 } => finite("km_s2", km_s2),
            ConstraintSpec::NaturalSpeed => Ok(()),
            ConstraintSpec::HoldRadius {
                radius_km,
                zeta,
                omega_rad_s,
                ..
            } => {
                positive("radius_km", radius_km)?;
                baumgarte(zeta, omega_rad_s)
            }
            ConstraintSpec::HoldLatitude {
                latitude_deg,
                zeta,
                omega_rad_s,
            } => {
                if !(-90.0..=90.0).contains(&latitude_deg) {
                    return fail("latitude_deg", latitude_deg, "in [-90, 90] deg");
                }
                baumgarte(zeta, omega_rad_s)
            }
            ConstraintSpec::HoldOffset {
                offset_km,
                zeta,
                omega_rad_s,
            } => {
                for x in offset_km {
                    finite("offset_km", x)?;
                }
                baumgarte(zeta, omega_rad_s)
            }
            ConstraintSpec::RadiusProfile {
                from_km,
                to_km,
                start_s,
                stop_s,
                zeta,
                omega_rad_s,
            } => {
                positive("from_km", from_km)?;
                positive("to_km", to_km)?;
                finite("start_s", start_s)?;
                finite("stop_s", stop_s)?;
                if stop_s <= start_s {
                    return fail("stop_s", stop_s, "after start_s");
                }
                baumgarte(zeta, omega_rad_s)
            }
            ConstraintSpec::AngularRate {
                omega_rad_s,
                gain_1_s,
            } => {
                finite("omega_rad_s", omega_rad_s)?;
                gain("gain_1_s", gain_1_s)
            }
            ConstraintSpec::HoldPlane { zeta, omega_rad_s } => baumgarte(zeta, omega_rad_s),
            ConstraintSpec::Template { offset, .. } => match offset {
                Some(o) => finite("offset", o),
                None => Ok(()),
            },
        }
    }
}

/// The centre a constraint's geometry is measured from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum About {
    /// The frame's origin (the Earth's centre in the Earth world).
    #[default]
    #[serde(alias = "earth")]
    Origin,
    /// The scenario's `[moon]`: positions and velocities relative to it, and the constraint
    /// met by the acceleration relative to it (A (q'' - a_moon) = b).
    Moon,
}

impl ConstraintSpec {
    /// The centre the constraint is measured about.
    pub fn about(&self) -> About {
        match *self {
            ConstraintSpec::Curvature { about, .. }
            | ConstraintSpec::LogSpiral { about, .. }
            | ConstraintSpec::HoldRadius { about, .. } => about,
            _ => About::Origin,
        }
    }
}

/// An event that ends a phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Event {
    /// The vehicle crosses the line from the Earth's centre through the Moon, on the Moon's
    /// side (its angle from the Moon's direction, about the run's orbit normal, passes zero).
    EarthMoonLine,
}

impl Event {
    /// The switching function whose zero is the event, and whether a zero there counts (a
    /// sign change of the angle's sine also happens opposite the Moon).
    pub fn function(
        &self,
        r: &Vector3<f64>,
        moon: &Vector3<f64>,
        normal: &Vector3<f64>,
    ) -> (f64, bool) {
        match self {
            Event::EarthMoonLine => (moon.cross(r).dot(normal), moon.dot(r) > 0.0),
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Event::EarthMoonLine => "earth-moon-line",
        }
    }
}

/// See [`ConstraintSpec::Template`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TemplateAxis {
    #[default]
    Initial,
    Template,
}

impl ConstraintSpec {
    /// The violation of a holonomic constraint at a state and time (|r| - R in km for a radius
    /// or a radius profile,
    /// n . r in km for a plane, latitude error in deg, |r - offset| in km), with its name,
    /// unit and Baumgarte gains; None for the acceleration-level (non-holonomic) ones.
    pub fn violation(
        &self,
        r: &Vector3<f64>,
        normal: &Vector3<f64>,
        t_s: f64,
    ) -> Option<(&'static str, &'static str, f64, f64, f64)> {
        match *self {
            ConstraintSpec::HoldRadius {
                radius_km,
                zeta,
                omega_rad_s,
                ..
            } => Some(("hold-radius", "km", r.norm() - radius_km, zeta, omega_rad_s)),
            ConstraintSpec::HoldPlane { zeta, omega_rad_s } => Some((
                "hold-plane",
                "km",
                normal.normalize().dot(r),
                zeta,
                omega_rad_s,
            )),
            ConstraintSpec::HoldLatitude {
                latitude_deg,
                zeta,
                omega_rad_s,
            } => Some((
                "hold-latitude",
                "deg",
                (r.z / r.norm()).clamp(-1.0, 1.0).asin().to_degrees() - latitude_deg,
                zeta,
                omega_rad_s,
            )),
            ConstraintSpec::RadiusProfile {
                from_km,
                to_km,
                start_s,
                stop_s,
                zeta,
                omega_rad_s,
            } => Some((
                "radius-profile",
                "km",
                r.norm() - radius_profile(from_km, to_km, start_s, stop_s, t_s).0,
                zeta,
                omega_rad_s,
            )),
            ConstraintSpec::HoldOffset {
                offset_km,
                zeta,
                omega_rad_s,
            } => Some((
                "hold-offset",
                "km",
                (r - Vector3::from(offset_km)).norm(),
                zeta,
                omega_rad_s,
            )),
            _ => None,
        }
    }

    /// A template constraint from a template in memory.
    pub fn template(t: crate::template::Template, offset: Option<f64>) -> ConstraintSpec {
        ConstraintSpec::Template {
            file: std::path::PathBuf::new(),
            offset,
            axis: TemplateAxis::Initial,
            loaded: Some(std::sync::Arc::new(t)),
        }
    }
}

/// The geometric radius profile of [`ConstraintSpec::RadiusProfile`] at t: (R, R', R'').
pub fn radius_profile(from: f64, to: f64, start: f64, stop: f64, t: f64) -> (f64, f64, f64) {
    if t <= start {
        return (from, 0.0, 0.0);
    }
    if t >= stop {
        return (to, 0.0, 0.0);
    }
    let lambda = (to / from).ln() / (stop - start);
    let r = from * (lambda * (t - start)).exp();
    (r, lambda * r, lambda * lambda * r)
}

/// A phase of a `kappa control` scenario: constraints active until its end, which is a time
/// (`until_s`, s from the run start), a duration (`for_s`, from the phase's start) or an
/// event (`until_event`, with `until_s` or `for_s` as the latest end allowed).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Phase {
    #[serde(default)]
    pub name: Option<String>,
    /// End of the phase, s from the start (the last phase may run past the scenario's span).
    #[serde(default)]
    pub until_s: Option<f64>,
    /// Length of the phase, s.
    #[serde(default)]
    pub for_s: Option<f64>,
    /// The event that ends the phase.
    #[serde(default)]
    pub until_event: Option<Event>,
    #[serde(default)]
    pub constraint: Vec<ConstraintSpec>,
    /// The resolved end, s from the run start (set when the run resolves its phases).
    #[serde(skip)]
    pub end_s: f64,
    /// The orbit normal relative to the Moon at the phase's start (set when the phase is
    /// resolved), the axis of its constraints about the Moon.
    #[serde(skip)]
    pub moon_normal: Option<Vector3<f64>>,
    /// The plane of the phase's constraints about the origin (`hold-plane`, the axis of its
    /// planar curvature): `initial` (the initial orbit normal, default) or `phase-start` (the
    /// orbit normal at the phase's start: a plane frozen where it has regressed to).
    #[serde(default)]
    pub plane: PlaneRef,
    /// A given normal of that plane (the scenario's frame; normalised), instead of `plane`.
    #[serde(default)]
    pub plane_normal: Option<[f64; 3]>,
    /// That normal as resolved (set when the phase is resolved); None: the initial normal.
    #[serde(skip)]
    pub origin_normal: Option<Vector3<f64>>,
}

/// Which plane a phase's constraints about the origin use.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlaneRef {
    #[default]
    Initial,
    PhaseStart,
}

/// What flies the control (default: any acceleration the constraints ask for).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Actuator {
    /// An electrodynamic tether along the local vertical whose current the law modulates
    /// within [0, current_max_a], flowing downwards (the thrust mode of a prograde orbit,
    /// driven by a power supply): the control is I L (B x r^) / m, its direction set by the
    /// tether and the dipole field ([`crate::dynamics::magnetic`]); the current is the one
    /// whose force meets the constraint rows best (least squares), clamped to that range.
    Tether { length_m: f64, current_max_a: f64 },
}

impl Phase {
    /// The phase's name for messages: its own, or `phase N` (from 1).
    pub fn label(&self, index: usize) -> String {
        self.name
            .clone()
            .unwrap_or_else(|| format!("phase {}", index + 1))
    }

    /// The latest end a phase starting at `start_s` may have: its time or its duration's end.
    pub fn latest_end(&self, start_s: f64) -> Option<f64> {
        self.until_s.or(self.for_s.map(|d| start_s + d))
    }
}

/// The control tables of a scenario (the rest of the document is the simulation's, checked
/// by [`Scenario::parse`]).
#[derive(Debug, Deserialize)]
struct ControlTables {
    #[serde(default)]
    constraint: Vec<ConstraintSpec>,
    #[serde(default)]
    phase: Vec<Phase>,
    #[serde(default)]
    actuator: Option<Actuator>,
}

/// A parsed control scenario: the simulation's scenario with its dynamics built, and its
/// constraints and phases (template constraints loaded).
pub struct ControlScenario {
    pub prepared: Prepared,
    /// Constraints active for the whole run.
    pub constraints: Vec<ConstraintSpec>,
    /// Phases, in order (their ends still to be resolved on the run).
    pub phases: Vec<Phase>,
    /// What flies the control (`[actuator]`); None: any acceleration.
    pub actuator: Option<Actuator>,
}

impl ControlScenario {
    /// Reads, validates and prepares a control scenario file.
    pub fn read(path: &Path) -> Result<ControlScenario, ControlError> {
        let text = InputError::read_text(path, "a readable scenario TOML file")?;
        Self::parse(path, &text)
    }

    /// Parses scenario text (`path` for messages and for the template files, which are
    /// relative to the scenario's folder).
    pub fn parse(path: &Path, text: &str) -> Result<ControlScenario, ControlError> {
        Self::parse_with(path, text, true)
    }

    /// [`Self::parse`] without reading the template files of template constraints (their
    /// `loaded` stays empty): the schema and every number validated, the dynamics built.
    pub fn parse_schema(path: &Path, text: &str) -> Result<ControlScenario, ControlError> {
        Self::parse_with(path, text, false)
    }

    fn parse_with(
        path: &Path,
        text: &str,
        templates: bool,
    ) -> Result<ControlScenario, ControlError> {
        let prepared = Scenario::parse(path, text)?;
        let src = TomlSource {
            path,
            text,
            what: "scenario",
        };
        let mut tables: ControlTables = src.parse()?;
        let constraints = tables
            .constraint
            .iter()
            .chain(tables.phase.iter().flat_map(|p| p.constraint.iter()));
        for c in constraints {
            if let Err(d) = c.check_domain() {
                return Err(src.error_at_key(d.key, &d.found, d.expected).into());
            }
        }
        // Each phase ends at a time, after a duration, or at an event (capped by a time or a
        // duration); the times that are known now increase, after the start.
        let mut last_end = 0.0;
        for (k, ph) in tables.phase.iter().enumerate() {
            let label = ph.label(k);
            let ends = usize::from(ph.until_s.is_some()) + usize::from(ph.for_s.is_some());
            if ends > 1 || (ends == 0 && ph.until_event.is_none()) {
                let (l, c) = src.find("[[phase]]");
                return Err(src
                    .error(
                        l,
                        c,
                        &label,
                        "a phase with one end: until_s, for_s, or until_event (with at most one of until_s and for_s as its latest end)",
                    )
                    .into());
            }
            if let Some(d) = ph.for_s
                && !(d.is_finite() && d > 0.0)
            {
                let (l, c) = src.find("for_s");
                return Err(src.error(l, c, &d.to_string(), "for_s > 0 (s)").into());
            }
            if let Some(u) = ph.until_s {
                if !(u.is_finite() && u > last_end) {
                    let (l, c) = src.find("until_s");
                    return Err(src
                        .error(
                            l,
                            c,
                            &u.to_string(),
                            "phases ending in increasing order after t = 0 (until_s, s from the start)",
                        )
                        .into());
                }
                last_end = u;
            }
            if ph.until_event.is_some() && prepared.scenario.moon.is_none() {
                let (l, c) = src.find("until_event");
                return Err(src
                    .error(l, c, &label, "a [moon] table for the earth-moon-line event")
                    .into());
            }
        }
        if let Some(Actuator::Tether {
            length_m,
            current_max_a,
        }) = tables.actuator
        {
            if !(length_m.is_finite() && length_m > 0.0) {
                let (l, c) = src.find("length_m");
                return Err(src
                    .error(l, c, &length_m.to_string(), "length_m > 0 (m)")
                    .into());
            }
            if !(current_max_a.is_finite() && current_max_a >= 0.0) {
                let (l, c) = src.find("current_max_a");
                return Err(src
                    .error(l, c, &current_max_a.to_string(), "current_max_a >= 0 (A)")
                    .into());
            }
            if prepared.scenario.world != crate::simulate::World::Earth {
                let (l, c) = src.find("[actuator]");
                return Err(src
                    .error(l, c, "tether", "a tether in the Earth world (it needs the geomagnetic field at Earth-centred inertial states)")
                    .into());
            }
        }
        for (k, ph) in tables.phase.iter().enumerate() {
            if let Some(n) = ph.plane_normal {
                let norm = Vector3::from(n).norm();
                if !(norm.is_finite() && norm > 0.0) {
                    let (l, c) = src.find("plane_normal");
                    return Err(src
                        .error(
                            l,
                            c,
                            &format!("{n:?}"),
                            format!("phase {}: a finite, non-zero plane_normal", ph.label(k)),
                        )
                        .into());
                }
            }
        }
        let about_moon = tables
            .constraint
            .iter()
            .chain(tables.phase.iter().flat_map(|p| p.constraint.iter()))
            .any(|c| c.about() == About::Moon);
        if about_moon && prepared.scenario.moon.is_none() {
            let (l, c) = src.find("about");
            return Err(src
                .error(
                    l,
                    c,
                    "moon",
                    "a [moon] table for constraints about the Moon",
                )
                .into());
        }
        // Template constraints: load each file (relative to the scenario's directory).
        let phase_constraints = tables
            .phase
            .iter_mut()
            .flat_map(|p| p.constraint.iter_mut());
        let all = tables.constraint.iter_mut().chain(phase_constraints);
        for c in all.filter(|_| templates) {
            if let ConstraintSpec::Template { file, loaded, .. } = c {
                let full = path.parent().unwrap_or(Path::new(".")).join(&*file);
                let t = crate::template::Template::read(&full).map_err(|e| match e {
                    crate::template::TemplateError::Input(b) => *b,
                    other => {
                        let (l, c) = src.find("file");
                        src.error(l, c, &file.display().to_string(), other.to_string())
                    }
                })?;
                *loaded = Some(std::sync::Arc::new(t));
            }
        }
        Ok(ControlScenario {
            prepared,
            constraints: tables.constraint,
            phases: tables.phase,
            actuator: tables.actuator,
        })
    }
}
