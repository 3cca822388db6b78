//! Simulation: integrate a scenario's dynamics with DOP853, stopping exactly at
//! discontinuities, and write an ephemeris (optionally noisy) with the truth of its hidden
//! acceleration.
//!
//! A scenario (TOML) names the epoch and time scale, the frame, the initial state (Cartesian
//! or Keplerian), the span and output step, the force models that count as "known" and the
//! hidden forces. The truth at each output time is the sum of the hidden forces evaluated on
//! the noise-free state.
//!
//! ```toml
//! name = "leo-thrust"
//! epoch = "2024-03-01T00:00:00 UTC"
//! frame = "EME2000"
//! span_s = 21600.0
//! step_s = 10.0
//! mass_kg = 500.0
//! known = "zonal:6"                 # two-body is always included
//!
//! [initial.keplerian]                # or [initial.cartesian] position_km, velocity_km_s
//! a_km = 7078.1363
//! e = 0.001
//! i_deg = 98.2
//! raan_deg = 30.0
//! argp_deg = 0.0
//! nu_deg = 0.0
//!
//! [[hidden]]
//! type = "thrust"
//! arcs = [{ start_s = 3600.0, stop_s = 14400.0, thrust_n = 0.1, isp_s = 1500.0, frame = "rtn", direction = [0.0, 1.0, 0.0] }]
//! ```
//!
//! Hidden force types: `thrust` (arcs), `srp` (cr, area_to_mass_m2_kg, shadow =
//! conical|cylindrical|none), `drag` (cd, area_to_mass_m2_kg), `constant-accel` (frame,
//! accel_km_s2, optional start_s, stop_s), `gravity` (spec, e.g. `"sun,moon"`: models that
//! are real but not "known").

use std::io::Write;
use std::path::Path;

use differential_equations::ode::ODE;
use differential_equations::prelude::*;
use hifitime::Epoch;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use serde::Deserialize;

use crate::dynamics::kepler::Elements;
use crate::dynamics::nongrav::{ConstantAccel, Drag, Sail, Srp, Thrust, ThrustArc};
use crate::dynamics::special::{Cr3bp, Hill};
use crate::dynamics::{self, Dynamics, ForceModel, MU_EARTH, StateContext};
use crate::ephemeris::time;
use crate::ephemeris::{Ephemeris, Format, Frame, Source};
use crate::input::{InputError, InputErrorKind};

pub mod phases;
mod validate;

pub use validate::MAX_OUTPUT_SAMPLES;

/// Integrator settings.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegratorSettings {
    /// Relative tolerance of DOP853. Default 1e-12.
    #[serde(default = "default_rtol")]
    pub rtol: f64,
    /// Absolute tolerance (km, km/s, kg). Default 1e-12.
    #[serde(default = "default_atol")]
    pub atol: f64,
    /// Largest step, s. Default 600 s.
    #[serde(default = "default_hmax")]
    pub max_step_s: f64,
}

fn default_rtol() -> f64 {
    1e-12
}
fn default_atol() -> f64 {
    1e-12
}
fn default_hmax() -> f64 {
    600.0
}

impl Default for IntegratorSettings {
    fn default() -> Self {
        IntegratorSettings {
            rtol: default_rtol(),
            atol: default_atol(),
            max_step_s: default_hmax(),
        }
    }
}

/// Initial state.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum Initial {
    Cartesian {
        position_km: [f64; 3],
        velocity_km_s: [f64; 3],
    },
    Keplerian(Elements),
    /// CR3BP normalised units (length L, time 1/n), rotating frame.
    Normalised {
        position: [f64; 3],
        velocity: [f64; 3],
    },
}

/// Which world the scenario lives in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum World {
    /// Earth-centred inertial (EME2000/GCRF), km and s.
    #[default]
    Earth,
    /// The Earth-Moon CR3BP, rotating barycentric frame, in km and s (initial state may be
    /// given normalised).
    Cr3bp,
    /// Hill frame of a target on a circular orbit (`[hill]` table).
    Hill,
}

/// The Hill-frame target.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HillTarget {
    /// Radius of the target's circular orbit, km.
    pub target_a_km: f64,
    /// Use the linear Clohessy-Wiltshire equations instead of the exact relative dynamics.
    #[serde(default)]
    pub linear: bool,
}

/// A hidden force of a scenario.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Hidden {
    Thrust {
        arcs: Vec<ThrustArc>,
    },
    Srp(Srp),
    Drag(Drag),
    ConstantAccel(ConstantAccel),
    Sail(Sail),
    Gravity {
        spec: String,
    },
    /// A Sun-facing flat sail in the CR3BP world (see [`crate::dynamics::special::Cr3bpSail`]).
    Cr3bpSail(crate::dynamics::special::Cr3bpSail),
}

/// A scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    /// ISO 8601 epoch with a time scale, e.g. `2024-03-01T00:00:00 UTC`.
    pub epoch: String,
    /// Frame of the output (an inertial, Earth-centred frame). Default EME2000.
    #[serde(default = "default_frame")]
    pub frame: String,
    pub span_s: f64,
    pub step_s: f64,
    /// Initial mass, kg. Default 1000.
    #[serde(default = "default_mass")]
    pub mass_kg: f64,
    /// Known models beyond two-body (`--model` syntax). Default: two-body only. Ignored
    /// (must be empty) for the CR3BP and Hill worlds, whose dynamics are the known model.
    #[serde(default)]
    pub known: String,
    /// Earth (default), cr3bp or hill.
    #[serde(default)]
    pub world: World,
    /// The target of the Hill world.
    #[serde(default)]
    pub hill: Option<HillTarget>,
    pub initial: Initial,
    #[serde(default)]
    pub hidden: Vec<Hidden>,
    /// Constraints of a `kappa control` scenario (the forward engine); `simulate` ignores none
    /// of them silently: it refuses a scenario that has any.
    #[serde(default)]
    pub constraint: Vec<crate::fundamental::control::ConstraintSpec>,
    /// Phases of a `kappa control` scenario (`[[phase]]` with `until_s` and its own
    /// `[[phase.constraint]]` tables), in order.
    #[serde(default)]
    pub phase: Vec<crate::fundamental::control::Phase>,
    #[serde(default)]
    pub integrator: IntegratorSettings,
    /// A Moon on a Kepler orbit about the Earth (Earth world only): its pull joins the known
    /// dynamics and constraints may be measured about it (`about = "moon"`).
    #[serde(default)]
    pub moon: Option<MoonSpec>,
}

/// The `[moon]` table of a scenario: the Moon's Earth-centred state at one time, propagated
/// on its Kepler orbit about the Earth (see [`crate::dynamics::bodies::KeplerMoon`]).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoonSpec {
    pub position_km: [f64; 3],
    pub velocity_km_s: [f64; 3],
    /// The time the state holds, s from the start (default 0) ...
    #[serde(default)]
    pub at_s: Option<f64>,
    /// ... or the start of the named phase: `kappa control` then finds the Moon's phasing for
    /// which the phase starts when the Moon is there (a root of start(T) - T, by regula falsi
    /// to `phases::PHASING_TOL_S`, 1e-5 s).
    #[serde(default)]
    pub at_phase: Option<String>,
    /// km^3/s^2; default DE440's 4902.800118.
    #[serde(default = "default_mu_moon")]
    pub mu_km3_s2: f64,
    /// Add the indirect term (the Earth's acceleration toward the Moon). Default false: the
    /// Moon's orbit is about a fixed Earth, whose frame is then inertial.
    #[serde(default)]
    pub indirect: bool,
}

fn default_mu_moon() -> f64 {
    crate::dynamics::MU_MOON
}

fn default_frame() -> String {
    "EME2000".into()
}
fn default_mass() -> f64 {
    1000.0
}

/// Errors of the simulation stage.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    /// The scenario file is unreadable or invalid.
    #[error(transparent)]
    Scenario(Box<InputError>),
    /// The integrator failed.
    #[error("integration failed at t = {t_s} s: {reason}")]
    Integration { t_s: f64, reason: String },
    /// A setting outside its domain.
    #[error("{quantity} is {value}; expected {expected}")]
    Setting {
        quantity: &'static str,
        value: f64,
        expected: &'static str,
    },
}

impl From<InputError> for SimulateError {
    fn from(e: InputError) -> Self {
        SimulateError::Scenario(Box::new(e))
    }
}

/// A parsed scenario with its dynamics built.
pub struct Prepared {
    pub scenario: Scenario,
    pub epoch: Epoch,
    pub known: Dynamics,
    pub hidden: Dynamics,
    pub r0: Vector3<f64>,
    pub v0: Vector3<f64>,
    /// The scenario's Moon (its reference time `at_s`, or 0 until a control run phases it).
    pub moon: Option<crate::dynamics::bodies::KeplerMoon>,
}

/// The Moon as a force model (empty without one).
fn moon_dynamics(moon: Option<crate::dynamics::bodies::KeplerMoon>) -> Dynamics {
    Dynamics::new(
        moon.into_iter()
            .map(|m| Box::new(m) as Box<dyn ForceModel>)
            .collect(),
    )
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn read(path: &Path) -> Result<Prepared, SimulateError> {
        let text = InputError::read_text(path, "a readable scenario TOML file")?;
        Self::parse(path, &text)
    }

    /// Parses scenario text (`path` for messages).
    pub fn parse(path: &Path, text: &str) -> Result<Prepared, SimulateError> {
        Self::parse_with(path, text, true)
    }

    /// [`Self::parse`] without reading the template files of template constraints (their
    /// `loaded` stays empty): the schema and every number validated, the dynamics built.
    pub fn parse_schema(path: &Path, text: &str) -> Result<Prepared, SimulateError> {
        Self::parse_with(path, text, false)
    }

    /// [`Self::parse`], loading the template files of template constraints or not (a
    /// second parse that only wants its own copy of the force models need not read them
    /// again).
    fn parse_with(path: &Path, text: &str, templates: bool) -> Result<Prepared, SimulateError> {
        let src = crate::input::TomlSource {
            path,
            text,
            what: "scenario",
        };
        let mut scenario: Scenario = src.parse()?;
        validate::numbers(&scenario, &src)?;
        if scenario.world == World::Earth {
            let frame = Frame::from_name(&scenario.frame);
            if frame.kind != crate::ephemeris::FrameKind::Inertial {
                return Err(src
                    .error_at_key(
                        "frame",
                        &scenario.frame,
                        "an inertial Earth-centred frame for the Earth world (EME2000, J2000, GCRF, ICRF): the dynamics are integrated in inertial axes",
                    )
                    .into());
            }
        }
        // Each phase ends at a time, after a duration, or at an event (capped by a time or a
        // duration); the times that are known now increase, after the start.
        let mut last_end = 0.0;
        for (k, ph) in scenario.phase.iter_mut().enumerate() {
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
            if ph.until_event.is_some() && scenario.moon.is_none() {
                let (l, c) = src.find("until_event");
                return Err(src
                    .error(l, c, &label, "a [moon] table for the earth-moon-line event")
                    .into());
            }
        }
        let about_moon = scenario
            .constraint
            .iter()
            .chain(scenario.phase.iter().flat_map(|p| p.constraint.iter()))
            .any(|c| c.about() == crate::fundamental::control::About::Moon);
        if about_moon && scenario.moon.is_none() {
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
        let moon = match &scenario.moon {
            None => None,
            Some(m) => {
                if scenario.world != World::Earth {
                    let (l, c) = src.find("[moon]");
                    return Err(src
                        .error(l, c, "[moon]", "a [moon] table only in the Earth world")
                        .into());
                }
                let r = Vector3::from(m.position_km);
                let v = Vector3::from(m.velocity_km_s);
                let energy = 0.5 * v.norm_squared() - MU_EARTH / r.norm();
                let h = r.cross(&v).norm();
                if !(energy < 0.0 && h > 0.0 && r.iter().chain(v.iter()).all(|x| x.is_finite())) {
                    let (l, c) = src.find("position_km");
                    return Err(src
                        .error(
                            l,
                            c,
                            &format!("{:?} km, {:?} km/s", m.position_km, m.velocity_km_s),
                            "a bound, non-radial Earth orbit for the Moon (the Kepler propagation is elliptic)",
                        )
                        .into());
                }
                if !(m.mu_km3_s2.is_finite() && m.mu_km3_s2 > 0.0) {
                    let (l, c) = src.find("mu_km3_s2");
                    return Err(src
                        .error(l, c, &m.mu_km3_s2.to_string(), "mu_km3_s2 > 0")
                        .into());
                }
                if m.at_s.is_some() && m.at_phase.is_some() {
                    let (l, c) = src.find("at_phase");
                    return Err(src
                        .error(l, c, "at_s and at_phase", "one of at_s and at_phase")
                        .into());
                }
                if let Some(name) = &m.at_phase
                    && !scenario
                        .phase
                        .iter()
                        .any(|p| p.name.as_deref() == Some(name.as_str()))
                {
                    let (l, c) = src.find("at_phase");
                    return Err(src
                        .error(
                            l,
                            c,
                            name,
                            "the name of one of the scenario's [[phase]] tables",
                        )
                        .into());
                }
                Some(crate::dynamics::bodies::KeplerMoon {
                    mu: m.mu_km3_s2,
                    mu_central: MU_EARTH,
                    r_ref: r,
                    v_ref: v,
                    t_ref_s: m.at_s.unwrap_or(0.0),
                    indirect: m.indirect,
                })
            }
        };
        // Template constraints: load each file (relative to the scenario's directory).
        let phase_constraints = scenario
            .phase
            .iter_mut()
            .flat_map(|p| p.constraint.iter_mut());
        let all = scenario.constraint.iter_mut().chain(phase_constraints);
        for c in all.filter(|_| templates) {
            if let crate::fundamental::control::ConstraintSpec::Template { file, loaded, .. } = c {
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
        let epoch = time::parse_epoch_with_scale(&scenario.epoch).ok_or_else(|| {
            let (l, c) = src.find("epoch");
            src.error(
                l,
                c,
                &scenario.epoch,
                "an epoch with a time scale, e.g. 2024-03-01T00:00:00 UTC",
            )
        })?;
        let positive = |v: f64, key: &str| -> Result<(), InputError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                let (l, c) = src.find(key);
                Err(src.error(l, c, &v.to_string(), format!("{key} > 0")))
            }
        };
        let known: Vec<Box<dyn ForceModel>> = match scenario.world {
            World::Earth => dynamics::parse_gravity_models(&scenario.known).map_err(|e| {
                let (l, c) = src.find("known");
                src.error(l, c, &e.text, e.to_string())
            })?,
            World::Cr3bp | World::Hill if !scenario.known.trim().is_empty() => {
                let (l, c) = src.find("known");
                return Err(src
                    .error(
                        l,
                        c,
                        &scenario.known,
                        "no `known` list: the CR3BP or Hill dynamics are the known model",
                    )
                    .into());
            }
            World::Cr3bp => vec![Box::new(Cr3bp::earth_moon())],
            World::Hill => {
                let Some(h) = scenario.hill else {
                    let (l, c) = src.find("world");
                    return Err(src
                        .error(l, c, "hill", "a [hill] table with target_a_km")
                        .into());
                };
                positive(h.target_a_km, "target_a_km")?;
                vec![Box::new(Hill {
                    a_km: h.target_a_km,
                    mu: MU_EARTH,
                    linear: h.linear,
                })]
            }
        };
        let mut hidden: Vec<Box<dyn ForceModel>> = Vec::new();
        for h in &scenario.hidden {
            match h {
                Hidden::Thrust { arcs } => {
                    for a in arcs {
                        if a.stop_s.is_nan()
                            || a.stop_s <= a.start_s
                            || Vector3::from(a.direction).norm() == 0.0
                            || a.thrust_n.is_nan()
                            || a.thrust_n < 0.0
                        {
                            let (l, c) = src.find("arcs");
                            return Err(src
                                .error(
                                    l,
                                    c,
                                    &format!("{a:?}"),
                                    "stop_s > start_s, thrust_n >= 0 and a non-zero direction",
                                )
                                .into());
                        }
                    }
                    hidden.push(Box::new(Thrust { arcs: arcs.clone() }));
                }
                Hidden::Srp(_) | Hidden::Sail(_) | Hidden::Drag(_) | Hidden::Gravity { .. }
                    if scenario.world != World::Earth =>
                {
                    let (l, c) = src.find("[[hidden]]");
                    return Err(src.error(l, c, &format!("{h:?}"), "thrust or constant-accel hidden forces in the CR3BP and Hill worlds (the others need Earth-centred inertial states)").into());
                }
                Hidden::Cr3bpSail(c) => {
                    if scenario.world != World::Cr3bp
                        || !(c.area_m2 > 0.0 && (0.0..=1.0).contains(&c.reflectivity))
                    {
                        let (l, col) = src.find("cr3bp-sail");
                        return Err(src
                            .error(
                                l,
                                col,
                                &format!("{c:?}"),
                                "a cr3bp-sail in the cr3bp world, with area_m2 > 0 and reflectivity in [0, 1]",
                            )
                            .into());
                    }
                    hidden.push(Box::new(*c));
                }
                Hidden::Srp(s) => hidden.push(Box::new(*s)),
                Hidden::Sail(s) => hidden.push(Box::new(*s)),
                Hidden::Drag(d) => hidden.push(Box::new(*d)),
                Hidden::ConstantAccel(c) => hidden.push(Box::new(*c)),
                Hidden::Gravity { spec } => {
                    let models = dynamics::parse_gravity_models(spec)
                        .and_then(|m| {
                            dynamics::check_disjoint_models(&scenario.known, spec).map(|()| m)
                        })
                        .map_err(|e| {
                            let (l, c) = src.find("spec");
                            src.error(l, c, &e.text, e.to_string())
                        })?;
                    // parse_gravity_models always starts with two-body: drop it here.
                    hidden.extend(models.into_iter().skip(1));
                }
            }
        }
        let (r0, v0) = match &scenario.initial {
            Initial::Cartesian {
                position_km,
                velocity_km_s,
            } => (Vector3::from(*position_km), Vector3::from(*velocity_km_s)),
            Initial::Normalised { position, velocity } => {
                if scenario.world != World::Cr3bp {
                    let (l, c) = src.find("normalised");
                    return Err(src
                        .error(
                            l,
                            c,
                            "normalised",
                            "a normalised initial state only in the cr3bp world",
                        )
                        .into());
                }
                Cr3bp::earth_moon().to_km(&Vector3::from(*position), &Vector3::from(*velocity))
            }
            Initial::Keplerian(el) => el.to_state(MU_EARTH).map_err(|e| {
                let (l, c) = src.find("keplerian");
                src.error(l, c, &format!("{el:?}"), e.to_string())
            })?,
        };
        Ok(Prepared {
            epoch,
            known: Dynamics::new(known),
            hidden: Dynamics::new(hidden),
            r0,
            v0,
            scenario,
            moon,
        })
    }
}

/// State vector of the integrator: position (km), velocity (km/s), mass (kg).
pub type State7 = [f64; 7];

/// [`State7`] and two path quantities integrated alongside so that constraints can depend on
/// them (`kappa control`): the arc length flown (km, d/dt = |v|) and the angle swept by the
/// position vector (rad, d/dt = |r x v| / |r|^2), both from 0. (Runs without constraints keep
/// the 7 components: the integrator's error norm counts every component, so adding two would
/// change their step sequence and their output at the rounding level.)
pub type State9 = [f64; 9];

struct Rhs<'a> {
    models: &'a [&'a Dynamics],
    epoch: Epoch,
}

impl Rhs<'_> {
    fn context(&self, t: f64, y: &[f64]) -> StateContext {
        StateContext::from_state(self.epoch, t, y, y[6])
    }
}

impl<const N: usize> ODE<f64, [f64; N]> for Rhs<'_> {
    fn diff(&self, t: f64, y: &[f64; N], dydt: &mut [f64; N]) {
        let ctx = self.context(t, y);
        let mut a = Vector3::zeros();
        let mut mdot = 0.0;
        for d in self.models {
            a += d.acceleration(&ctx);
            mdot += d.mass_rate(&ctx);
        }
        let mut d = [0.0; N];
        d[..7].copy_from_slice(&[y[3], y[4], y[5], a.x, a.y, a.z, mdot]);
        if N >= 9 {
            let (r, v) = (ctx.r, ctx.v);
            let r2 = r.norm_squared();
            d[7] = v.norm();
            d[8] = if r2 > 0.0 {
                r.cross(&v).norm() / r2
            } else {
                0.0
            };
        }
        *dydt = d;
    }
}

/// An integrated trajectory at the requested output times.
#[derive(Debug, Clone)]
pub struct Trajectory<const N: usize = 7> {
    pub t_s: Vec<f64>,
    pub states: Vec<[f64; N]>,
    /// Accepted integrator steps, function evaluations, and stops at discontinuities.
    pub steps: usize,
    pub evaluations: usize,
    pub stops: usize,
    /// Times (s) where a switching function changed sign (shadow entries and exits).
    pub events_s: Vec<f64>,
}

/// Integrates `models` (summed) from `y0` at `t = 0` (`epoch`) and returns the states at
/// `outputs` (sorted, >= 0). Every output time, every breakpoint (burn edges) and every sign
/// change of the models' switching functions (shadow boundaries) ends an integrator step
/// exactly: outputs are step end points, never interpolated. (The dense output of the DOP853
/// in `differential-equations` 0.7 was measured here to be far less accurate than its steps,
/// 3.6e-5 km against 1.7e-8 km at the step points on a LEO orbit at rtol 1e-12, and its event
/// detection reported spurious events on restarts inside a penumbra; so kappa locates
/// switching times itself, by bisection on re-integrated sub-intervals, to 1e-6 s.)
pub fn integrate<const N: usize>(
    models: &[&Dynamics],
    epoch: Epoch,
    y0: [f64; N],
    outputs: &[f64],
    settings: &IntegratorSettings,
) -> Result<Trajectory<N>, SimulateError> {
    integrate_from(models, epoch, 0.0, y0, outputs, settings)
}

/// [`integrate`] from the state `y0` at `t0` seconds after `epoch` (outputs >= t0).
pub fn integrate_from<const N: usize>(
    models: &[&Dynamics],
    epoch: Epoch,
    t0: f64,
    y0: [f64; N],
    outputs: &[f64],
    settings: &IntegratorSettings,
) -> Result<Trajectory<N>, SimulateError> {
    let rhs = Rhs { models, epoch };
    let end = outputs.last().copied().unwrap_or(t0);
    let tol = 1e-9;
    // Targets: outputs and breakpoints, sorted; `true` marks an output.
    let mut targets: Vec<(f64, bool)> = outputs.iter().map(|&o| (o, true)).collect();
    targets.extend(
        models
            .iter()
            .flat_map(|d| d.breakpoints())
            .filter(|&b| b > t0 && b < end)
            .map(|b| (b, false)),
    );
    targets.sort_by(|a, b| a.0.total_cmp(&b.0));
    let switches = |t: f64, y: &[f64; N]| -> Vec<f64> {
        let ctx = rhs.context(t, y);
        models
            .iter()
            .flat_map(|d| d.switching_functions(&ctx))
            .collect()
    };
    let mut traj = Trajectory {
        t_s: Vec::with_capacity(outputs.len()),
        states: Vec::with_capacity(outputs.len()),
        steps: 0,
        evaluations: 0,
        stops: 0,
        events_s: Vec::new(),
    };
    let mut t = t0;
    let mut y = y0;
    let mut g = switches(t, &y);
    for &(target, is_output) in &targets {
        if target > t + tol {
            let mut y_end = step(&rhs, t, target, &y, settings, &mut traj)?;
            let mut g_end = switches(target, &y_end);
            // A switching function changed sign: find the first crossing, stop there, go on.
            for events in 0.. {
                if events >= MAX_EVENTS_PER_INTERVAL {
                    return Err(SimulateError::Integration {
                        t_s: t,
                        reason: format!(
                            "more than {MAX_EVENTS_PER_INTERVAL} switching events (shadow entries and exits) before t = {target} s: the switching functions chatter"
                        ),
                    });
                }
                let changed: Vec<usize> = (0..g.len())
                    .filter(|&k| g[k].signum() != g_end[k].signum() && g[k] != 0.0)
                    .collect();
                if changed.is_empty() {
                    break;
                }
                // The earliest crossing among the functions that changed sign.
                let mut first: Option<(f64, usize)> = None;
                for &k in &changed {
                    let (mut lo, mut hi) = (t, target);
                    let sign = g[k].signum();
                    // To 1e-6 s, or to the resolution of f64 at this time (60 halvings).
                    for _ in 0..60 {
                        if hi - lo <= 1e-6 {
                            break;
                        }
                        let mid = 0.5 * (lo + hi);
                        let ym = step(&rhs, t, mid, &y, settings, &mut traj)?;
                        if switches(mid, &ym)[k].signum() == sign {
                            lo = mid
                        } else {
                            hi = mid
                        }
                    }
                    if first.is_none_or(|(tf, _)| hi < tf) {
                        first = Some((hi, k));
                    }
                }
                let (hi, k) = first.expect("at least one change");
                let sign = g[k].signum();
                let y_event = step(&rhs, t, hi, &y, settings, &mut traj)?;
                traj.events_s.push(hi);
                traj.stops += 1;
                t = hi;
                y = y_event;
                g = switches(t, &y);
                // At the crossing the function is ~0: take the side it is heading to.
                g[k] = -sign;
                if target > t + tol {
                    y_end = step(&rhs, t, target, &y, settings, &mut traj)?;
                    g_end = switches(target, &y_end);
                } else {
                    y_end = y;
                    g_end = g.clone();
                }
            }
            t = target;
            y = y_end;
            g = g_end;
        }
        if is_output {
            traj.t_s.push(target);
            traj.states.push(y);
        } else {
            traj.stops += 1;
        }
    }
    Ok(traj)
}

/// The most accepted DOP853 steps of one run (a LEO day at rtol 1e-12 takes about 3,000;
/// a year, about a million): beyond, the run ends with an error instead of never returning.
pub const MAX_STEPS: usize = 20_000_000;

/// The most switching events located between two consecutive output times.
const MAX_EVENTS_PER_INTERVAL: usize = 10_000;

/// One DOP853 integration from `t0` to `t1`, returning the state at `t1` exactly.
fn step<const N: usize>(
    rhs: &Rhs,
    t0: f64,
    t1: f64,
    y0: &[f64; N],
    settings: &IntegratorSettings,
    traj: &mut Trajectory<N>,
) -> Result<[f64; N], SimulateError> {
    let budget = MAX_STEPS.saturating_sub(traj.steps);
    if budget == 0 {
        return Err(SimulateError::Integration {
            t_s: t0,
            reason: format!(
                "more than {MAX_STEPS} integrator steps: the dynamics are too stiff for the tolerances (large Baumgarte gains, a close approach?)"
            ),
        });
    }
    let method = ExplicitRungeKutta::dop853()
        .rtol(settings.rtol)
        .atol(settings.atol)
        .h_max(settings.max_step_s)
        .h0((t1 - t0).min(settings.max_step_s))
        .max_steps(budget);
    let solution = IVP::ode(rhs, t0, t1, *y0)
        .method(method)
        .solve()
        .map_err(|e| SimulateError::Integration {
            t_s: t0,
            reason: format!("{e:?}"),
        })?;
    traj.steps += solution.steps.accepted;
    traj.evaluations += solution.evals.function;
    match (solution.t.last(), solution.y.last()) {
        (Some(&tl), Some(yl)) if (tl - t1).abs() <= 1e-9 * t1.abs().max(1.0) => Ok(*yl),
        (Some(&tl), _) => Err(SimulateError::Integration {
            t_s: tl,
            reason: format!("stopped before t = {t1} s"),
        }),
        _ => Err(SimulateError::Integration {
            t_s: t0,
            reason: "no output from the integrator".into(),
        }),
    }
}

/// Output of a simulation.
pub struct Simulated {
    /// The (possibly noisy) ephemeris.
    pub ephemeris: Ephemeris,
    /// Noise-free states.
    pub truth_states: Vec<State7>,
    /// Hidden acceleration at each output time, km/s^2.
    pub hidden_accel: Vec<Vector3<f64>>,
    pub trajectory: Trajectory,
}

impl Simulated {
    /// The mean |hidden acceleration| over the output times in [start_s, stop_s), km/s^2
    /// (the truth of a burn's mean acceleration); NaN-free: 0 when no output falls inside.
    pub fn mean_hidden_norm(&self, start_s: f64, stop_s: f64) -> f64 {
        let inside: Vec<f64> = self
            .trajectory
            .t_s
            .iter()
            .zip(&self.hidden_accel)
            .filter(|(t, _)| **t >= start_s && **t < stop_s)
            .map(|(_, a)| a.norm())
            .collect();
        if inside.is_empty() {
            0.0
        } else {
            inside.iter().sum::<f64>() / inside.len() as f64
        }
    }

    /// The total acceleration, known plus hidden forces, on the noise-free states at the
    /// output times (km/s^2): the truth against which fitted accelerations are measured.
    pub fn total_acceleration(&self, p: &Prepared) -> Vec<Vector3<f64>> {
        let rhs = Rhs {
            models: &[&p.known, &p.hidden],
            epoch: p.epoch,
        };
        self.trajectory
            .t_s
            .iter()
            .zip(&self.truth_states)
            .map(|(&t, y)| {
                let ctx = rhs.context(t, y);
                p.known.acceleration(&ctx)
                    + p.hidden.acceleration(&ctx)
                    + p.moon.map_or(Vector3::zeros(), |m| m.acceleration(&ctx))
            })
            .collect()
    }
}

/// Noise to add to the output.
#[derive(Debug, Clone, Copy, Default)]
pub struct Noise {
    /// 1-sigma on each position coordinate, km.
    pub sigma_km: f64,
    /// 1-sigma on each velocity coordinate, km/s (only with `velocities`).
    pub sigma_km_s: f64,
    pub seed: u64,
    /// Write velocities even when noisy.
    pub velocities: bool,
}

impl Noise {
    /// Refuses a sigma that is negative or not finite.
    pub fn check(&self) -> Result<(), SimulateError> {
        for (quantity, value) in [
            ("position noise sigma (km)", self.sigma_km),
            ("velocity noise sigma (km/s)", self.sigma_km_s),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SimulateError::Setting {
                    quantity,
                    value,
                    expected: "a finite sigma >= 0",
                });
            }
        }
        Ok(())
    }
}

/// An observed copy of a trajectory: Gaussian noise of 1-sigma `sigma_km` on each position
/// coordinate (ChaCha8 from `seed`), velocities dropped (they would not be observed with the
/// same precision), and a comment saying so. `sigma_km = 0` returns the trajectory unchanged.
pub fn observed(e: &Ephemeris, sigma_km: f64, seed: u64) -> Result<Ephemeris, SimulateError> {
    if sigma_km == 0.0 {
        return Ok(e.clone());
    }
    let noise = Normal::new(0.0, sigma_km).map_err(|err| {
        SimulateError::Scenario(Box::new(InputError::new(
            InputErrorKind::Malformed,
            "--noise-km",
            0,
            None,
            sigma_km.to_string(),
            format!("a noise 1-sigma >= 0 km ({err})"),
        )))
    })?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = e.clone();
    for r in &mut out.positions {
        *r += Vector3::new(
            noise.sample(&mut rng),
            noise.sample(&mut rng),
            noise.sample(&mut rng),
        );
    }
    out.velocities = None;
    out.comments.push(format!(
        "noise sigma_km {sigma_km} sigma_km_s 0 seed {seed}"
    ));
    Ok(out)
}

/// Runs a prepared scenario.
pub fn run(p: &Prepared, noise: &Noise, source: &Path) -> Result<Simulated, SimulateError> {
    let s = &p.scenario;
    if !s.constraint.is_empty() || !s.phase.is_empty() {
        return Err(SimulateError::Scenario(Box::new(InputError::new(
            InputErrorKind::Unsupported,
            source,
            0,
            None,
            "[[constraint]] or [[phase]]",
            "a scenario without constraints for `kappa simulate` (run constrained scenarios with `kappa control`)",
        ))));
    }
    let n = (s.span_s / s.step_s).floor() as usize + 1;
    let outputs: Vec<f64> = (0..n).map(|k| k as f64 * s.step_s).collect();
    let y0: State7 = [p.r0.x, p.r0.y, p.r0.z, p.v0.x, p.v0.y, p.v0.z, s.mass_kg];
    let moon = moon_dynamics(p.moon);
    let traj = integrate(
        &[&p.known, &p.hidden, &moon],
        p.epoch,
        y0,
        &outputs,
        &s.integrator,
    )?;
    let rhs = Rhs {
        models: &[&p.hidden],
        epoch: p.epoch,
    };
    let hidden_accel: Vec<Vector3<f64>> = traj
        .t_s
        .iter()
        .zip(&traj.states)
        .map(|(&t, y)| p.hidden.acceleration(&rhs.context(t, y)))
        .collect();
    let (frame, center) = match s.world {
        World::Earth => (s.frame.as_str(), "EARTH"),
        World::Cr3bp => ("CR3BP-EARTH-MOON", "EARTH-MOON BARYCENTER"),
        World::Hill => ("HILL", "TARGET"),
    };
    let mut e = Ephemeris::new(
        s.name.clone(),
        Frame::from_name(frame),
        center,
        p.epoch,
        Source {
            path: source.to_path_buf(),
            format: Format::Csv,
            segment: 0,
            time_column: None,
        },
    );
    e.native_time = true;
    let noisy = noise.sigma_km > 0.0 || noise.sigma_km_s > 0.0;
    let with_vel = !noisy || noise.velocities;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(noise.seed);
    let pos_noise =
        Normal::new(0.0, noise.sigma_km.max(0.0)).map_err(|e| SimulateError::Integration {
            t_s: 0.0,
            reason: e.to_string(),
        })?;
    let vel_noise =
        Normal::new(0.0, noise.sigma_km_s.max(0.0)).map_err(|e| SimulateError::Integration {
            t_s: 0.0,
            reason: e.to_string(),
        })?;
    for (&t, y) in traj.t_s.iter().zip(&traj.states) {
        let mut r = Vector3::new(y[0], y[1], y[2]);
        let mut v = Vector3::new(y[3], y[4], y[5]);
        if noise.sigma_km > 0.0 {
            r += Vector3::new(
                pos_noise.sample(&mut rng),
                pos_noise.sample(&mut rng),
                pos_noise.sample(&mut rng),
            );
        }
        if with_vel && noise.sigma_km_s > 0.0 {
            v += Vector3::new(
                vel_noise.sample(&mut rng),
                vel_noise.sample(&mut rng),
                vel_noise.sample(&mut rng),
            );
        }
        e.push((t * 1e9).round() as i64, r, with_vel.then_some(v), None, 0);
    }
    e.comments = vec![
        format!("scenario {}", s.name),
        format!("known {}", p.known.name()),
        format!(
            "hidden {}",
            if p.hidden.models.is_empty() {
                "none".to_string()
            } else {
                p.hidden.name()
            }
        ),
        format!(
            "noise sigma_km {} sigma_km_s {} seed {}",
            noise.sigma_km, noise.sigma_km_s, noise.seed
        ),
        format!(
            "integrator dop853 rtol {:e} atol {:e}, {} steps, {} evaluations, {} stops at discontinuities",
            s.integrator.rtol, s.integrator.atol, traj.steps, traj.evaluations, traj.stops
        ),
    ];
    Ok(Simulated {
        ephemeris: e,
        truth_states: traj.states.clone(),
        hidden_accel,
        trajectory: traj,
    })
}

/// The comment lines that open the simulator's tables: tool, what, object, frame, epoch.
fn table_header<W: Write>(
    w: &mut W,
    what: &str,
    e: &Ephemeris,
    path: &Path,
) -> Result<(), crate::output::OutputError> {
    let object = crate::ephemeris::csv::header_value("object", &e.object, path)?;
    let frame = crate::ephemeris::csv::header_value("frame", &e.frame.name, path)?;
    (|| {
        writeln!(w, "# kappa {} {what}", env!("CARGO_PKG_VERSION"))?;
        writeln!(w, "# object: {object}")?;
        writeln!(w, "# frame: {frame}")?;
        writeln!(
            w,
            "# epoch: {} {}",
            time::format_calendar(e.origin, 3),
            time::scale_name(e.time_scale())
        )
    })()
    .map_err(|source| crate::output::OutputError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes the truth file: `t,ax,ay,az` (km/s^2, output frame) with the ephemeris' header.
pub fn write_truth<W: Write>(
    out: &mut W,
    sim: &Simulated,
    path: &Path,
) -> Result<(), crate::output::OutputError> {
    let io = |source| crate::output::OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let e = &sim.ephemeris;
    let mut w = std::io::BufWriter::new(out);
    table_header(&mut w, "truth: hidden acceleration, km/s^2", e, path)?;
    // A comment with line breaks becomes several comment lines, as in the ephemeris.
    for line in e.comments.iter().flat_map(|c| c.lines()) {
        writeln!(w, "# comment {line}").map_err(io)?;
    }
    writeln!(w, "t,ax,ay,az").map_err(io)?;
    let mut b = ryu::Buffer::new();
    for (k, a) in sim.hidden_accel.iter().enumerate() {
        let t = time::format_seconds_ns(e.offsets_ns[k]);
        let (x, y, z) = (
            b.format(a.x).to_string(),
            b.format(a.y).to_string(),
            b.format(a.z).to_string(),
        );
        writeln!(w, "{t},{x},{y},{z}").map_err(io)?;
    }
    w.flush().map_err(io)
}

/// A controlled run: the trajectory under a + u and the control history.
pub struct Controlled {
    pub ephemeris: Ephemeris,
    /// Control acceleration at each output time, km/s^2 (frame of the scenario).
    pub control: Vec<Vector3<f64>>,
    /// Numerical rank of A and the constraint residual |A q'' - b| at each output time.
    pub rank: Vec<usize>,
    pub residual: Vec<f64>,
    /// Accumulated delta-V, km/s (trapezoidal in time).
    pub delta_v_km_s: Vec<f64>,
    pub trajectory: Trajectory<9>,
    /// The constraint rows at each output state and the natural acceleration (known plus
    /// hidden forces) there: the control must satisfy `A u = b - A a_natural`, and the
    /// total acceleration is `natural + control`.
    pub rows: Vec<crate::fundamental::constraints::Rows>,
    pub natural: Vec<Vector3<f64>>,
    /// True for the Earth world (Earth-centred inertial states).
    pub earth_inertial: bool,
    /// The drift each holonomic constraint leaves (Baumgarte-stabilised or not).
    pub drift: Vec<crate::fundamental::control::Drift>,
    /// The phases as run (start, end, the event that ended each, delta-V in each).
    pub phases: Vec<phases::PhaseRun>,
    /// The run's Moon (phased, when the scenario asked for it) and what was done.
    pub moon: Option<crate::dynamics::bodies::KeplerMoon>,
    pub notes: Vec<String>,
}

/// Runs a `kappa control` scenario: phases are resolved (and a `[moon]` phased) on the
/// controlled trajectory, then the run is integrated once with every phase end a breakpoint.
/// The control law and the history each own a copy of the natural dynamics (known, hidden
/// and the Moon), from which they form b - A a ([`phases::control_law`]).
pub fn run_controlled(path: &Path, text: &str) -> Result<Controlled, SimulateError> {
    let p = Scenario::parse(path, text)?;
    if p.scenario.constraint.is_empty()
        && p.scenario.phase.iter().all(|ph| ph.constraint.is_empty())
    {
        return Err(SimulateError::Scenario(Box::new(InputError::new(
            InputErrorKind::MissingColumn,
            path,
            0,
            None,
            "",
            "at least one [[constraint]] (or [[phase.constraint]]) for `kappa control`",
        ))));
    }
    let s = &p.scenario;
    let h0 = p.r0.cross(&p.v0);
    if h0.norm() <= 1e-12 * p.r0.norm() * p.v0.norm() || h0.norm() == 0.0 || h0.norm().is_nan() {
        let (l, c) = crate::input::TomlSource {
            path,
            text,
            what: "scenario",
        }
        .find("[initial");
        return Err(SimulateError::Scenario(Box::new(InputError::new(
            InputErrorKind::Malformed,
            path,
            l,
            Some(crate::input::Column::At {
                column: c,
                name: "initial".into(),
            }),
            format!("r0 x v0 = {:e} km^2/s", h0.norm()),
            "an initial state with an orbit normal (r x v != 0: not at rest, not moving radially); the planar constraints are about that normal",
        ))));
    }
    let normal = h0.normalize();
    let y0: State9 = [
        p.r0.x, p.r0.y, p.r0.z, p.v0.x, p.v0.y, p.v0.z, s.mass_kg, 0.0, 0.0,
    ];
    // The Moon's phasing, then every phase's end on the controlled trajectory.
    let (moon, moon_note) = phases::phase_moon(&p, path, normal, y0)?;
    let resolved = phases::resolve(&p, path, moon, normal, y0, None)?;
    if let Some((k, from, to)) = resolved.missing {
        let ph = &s.phase[k];
        return Err(SimulateError::Scenario(Box::new(InputError::new(
            InputErrorKind::Malformed,
            path,
            0,
            None,
            format!(
                "phase {}: no {} event between t = {from} and {to} s",
                ph.label(k),
                ph.until_event.map_or("", |e| e.name())
            ),
            "an event within the phase's latest end (until_s, for_s, or the scenario's span_s)",
        ))));
    }
    let run_phases = resolved.phases;
    // The run ends at span_s, or where the last phase ends if a duration or an event ends it.
    let run_end = match run_phases.last() {
        Some(last) if last.for_s.is_some() || last.until_event.is_some() => {
            s.span_s.min(last.end_s)
        }
        _ => s.span_s,
    };
    let n = (run_end / s.step_s).floor() as usize + 1;
    let mut outputs: Vec<f64> = (0..n).map(|k| k as f64 * s.step_s).collect();
    // Phase ends are samples too (the control changes there), and so is the run's end.
    outputs.extend(
        run_phases
            .iter()
            .map(|ph| ph.end_s)
            .chain(std::iter::once(run_end))
            .filter(|&t| t > 0.0 && t <= run_end),
    );
    outputs.sort_by(f64::total_cmp);
    outputs.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
    let control = Dynamics::new(vec![Box::new(phases::control_law(
        &p,
        run_phases.clone(),
        normal,
        moon,
    ))]);
    let moon_dyn = moon_dynamics(moon);
    let traj = integrate(
        &[&p.known, &p.hidden, &moon_dyn, &control],
        p.epoch,
        y0,
        &outputs,
        &s.integrator,
    )?;
    let rhs = Rhs {
        models: &[&p.known, &p.hidden],
        epoch: p.epoch,
    };
    // The same control law, evaluated again at the output states for the history.
    let law = phases::control_law(&p, run_phases.clone(), normal, moon);
    let (mut u, mut rank, mut residual, mut dv) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut rows, mut naturals) = (Vec::new(), Vec::new());
    let (world_frame, center) = match s.world {
        World::Earth => (s.frame.as_str(), "EARTH"),
        World::Cr3bp => ("CR3BP-EARTH-MOON", "EARTH-MOON BARYCENTER"),
        World::Hill => ("HILL", "TARGET"),
    };
    let mut e = Ephemeris::new(
        s.name.clone(),
        Frame::from_name(world_frame),
        center,
        p.epoch,
        Source {
            path: path.to_path_buf(),
            format: Format::Csv,
            segment: 0,
            time_column: None,
        },
    );
    e.native_time = true;
    // |u| just after the previous sample, for the trapezoid: at a phase end, the next
    // phase's control (the law evaluated a nanosecond on).
    let mut u_after_prev = 0.0;
    for (k, (&t, y)) in traj.t_s.iter().zip(&traj.states).enumerate() {
        let ctx = rhs.context(t, y);
        let ((uk, rk, res), rows_k, _) = law.control_with_rows(&ctx);
        let natural =
            p.known.acceleration(&ctx) + p.hidden.acceleration(&ctx) + moon_dyn.acceleration(&ctx);
        let prev = dv.last().copied().unwrap_or(0.0);
        let step = if k == 0 {
            0.0
        } else {
            0.5 * (u_after_prev + uk.norm()) * (t - traj.t_s[k - 1])
        };
        u_after_prev = if run_phases.iter().any(|ph| (ph.end_s - t).abs() < 1e-6) {
            let mut after = ctx;
            after.t_s = t + 1e-9;
            law.control(&after).0.norm()
        } else {
            uk.norm()
        };
        dv.push(prev + step);
        u.push(uk);
        rows.push(rows_k);
        naturals.push(natural);
        rank.push(rk);
        residual.push(res);
        e.push((t * 1e9).round() as i64, ctx.r, Some(ctx.v), None, 0);
    }
    // Every constraint with the window where it is active: the run's throughout, a phase's
    // from the previous phase's end (exclusive) to its own (inclusive).
    type Window<'a> = (
        &'a crate::fundamental::control::ConstraintSpec,
        f64,
        f64,
        Option<String>,
    );
    let mut windows: Vec<Window> = s
        .constraint
        .iter()
        .map(|c| (c, f64::NEG_INFINITY, f64::INFINITY, None))
        .collect();
    let mut from = f64::NEG_INFINITY;
    for (k, ph) in run_phases.iter().enumerate() {
        let label = ph.label(k);
        windows.extend(
            ph.constraint
                .iter()
                .map(|c| (c, from, ph.end_s, Some(label.clone()))),
        );
        from = ph.end_s;
    }
    e.comments = vec![
        format!("scenario {}", s.name),
        format!(
            "controlled by {} constraints{}; natural forces {}",
            windows.len(),
            if s.phase.is_empty() {
                String::new()
            } else {
                format!(" in {} phases", s.phase.len())
            },
            law.known.name()
        ),
    ];
    // The drift each holonomic constraint leaves while it is active.
    let mut drift = Vec::new();
    for (c, lo, hi, label) in &windows {
        let (lo, hi) = (*lo, *hi);
        let mut d: Option<crate::fundamental::control::Drift> = None;
        for (tk, y) in traj.t_s.iter().zip(&traj.states) {
            if !(*tk > lo && *tk <= hi) {
                continue;
            }
            // Measured about the constraint's own centre.
            let mut r = Vector3::new(y[0], y[1], y[2]);
            if c.about() == crate::fundamental::control::About::Moon
                && let Some(m) = moon
            {
                r -= m.state(*tk).0;
            }
            if let Some((name, unit, phi, zeta, omega)) = c.violation(&r, &normal, *tk) {
                let e = d.get_or_insert(crate::fundamental::control::Drift {
                    constraint: name,
                    phase: label.clone(),
                    unit,
                    zeta,
                    omega_rad_s: omega,
                    max_abs: 0.0,
                    max_abs_t_s: 0.0,
                    final_value: 0.0,
                });
                if phi.abs() > e.max_abs {
                    e.max_abs = phi.abs();
                    e.max_abs_t_s = *tk;
                }
                e.final_value = phi;
            }
        }
        if let Some(d) = d {
            e.comments.push(d.to_string());
            drift.push(d);
        }
    }
    // A template evaluated outside its range takes its nearest end: say where that happened.
    for &(c, lo, hi, _) in &windows {
        if let crate::fundamental::control::ConstraintSpec::Template {
            file,
            offset,
            loaded: Some(t),
            ..
        } = c
        {
            let outside: Vec<f64> = traj
                .t_s
                .iter()
                .zip(&traj.states)
                .filter(|(tk, _)| **tk > lo && **tk <= hi)
                .filter(|(tk, y)| {
                    let ctx = rhs.context(**tk, *y);
                    !t.in_range(&crate::fundamental::control::path_point(&ctx), *offset)
                })
                .map(|(tk, _)| *tk)
                .collect();
            if let (Some(first), Some(last)) = (outside.first(), outside.last()) {
                e.comments.push(format!(
                    "template {}: {} of {} samples outside its range (t = {first} to {last} s); its nearest end was used there",
                    file.display(),
                    outside.len(),
                    traj.t_s.len()
                ));
            }
        }
    }
    // The phases as run, with the delta-V of each and, about a Moon, the arrival there.
    let sample_at = |t: f64| traj.t_s.iter().position(|&tk| (tk - t).abs() < 1e-6);
    let mut phase_runs = Vec::with_capacity(run_phases.len());
    let mut start = 0.0;
    for (k, ph) in run_phases.iter().enumerate() {
        if start >= run_end {
            break;
        }
        let end = ph.end_s.min(run_end);
        let (i0, i1) = (sample_at(start), sample_at(end));
        let mut pr = phases::PhaseRun {
            name: ph.label(k),
            start_s: start,
            end_s: ph.end_s,
            event: ph
                .until_event
                .filter(|_| ph.end_s < ph.latest_end(start).unwrap_or(f64::INFINITY))
                .map(|e| e.name()),
            delta_v_km_s: match (i0, i1) {
                (Some(a), Some(b)) => dv[b] - dv[a],
                _ => f64::NAN,
            },
            moon_distance_km: None,
            moon_speed_km_s: None,
            moon_circular_km_s: None,
        };
        if let (Some(m), Some(a)) = (moon, i0) {
            let vel = e
                .velocities
                .as_ref()
                .expect("controlled runs carry velocities");
            let (dr, dv) = m.relative(start, &e.positions[a], &vel[a]);
            let d = dr.norm();
            pr.moon_distance_km = Some(d);
            pr.moon_speed_km_s = Some(dv.norm());
            pr.moon_circular_km_s = Some((m.mu / d).sqrt());
        }
        e.comments.push(pr.to_string());
        phase_runs.push(pr);
        start = ph.end_s;
    }
    let mut notes: Vec<String> = moon_note.into_iter().collect();
    // A log spiral entered off the spiral drifts: its constraints fix the curvature and the
    // rate of |h|, not |h| itself, so say so where a window of one starts off it.
    for &(c, lo, _, ref label) in &windows {
        let crate::fundamental::control::ConstraintSpec::LogSpiral {
            b, about, gain_1_s, ..
        } = *c
        else {
            continue;
        };
        let start = lo.max(0.0);
        let Some(k) = sample_at(start) else { continue };
        let vel = e
            .velocities
            .as_ref()
            .expect("controlled runs carry velocities");
        let (mut r, mut v, mut mu) = (e.positions[k], vel[k], MU_EARTH);
        if about == crate::fundamental::control::About::Moon
            && let Some(m) = moon
        {
            (r, v) = m.relative(start, &r, &v);
            mu = m.mu;
        }
        let gamma = (r.dot(&v) / (r.norm() * v.norm())).asin();
        let speed = v.norm() / (mu / r.norm()).sqrt();
        if gain_1_s == 0.0 && ((gamma - b.atan()).abs() > 1e-4 || (speed - 1.0).abs() > 1e-4) {
            notes.push(format!(
                "log-spiral b = {b}{}: entered off the spiral at t = {start} s (flight-path angle {:.4} deg against atan b = {:.4} deg, speed {speed:.6} of circular); its constraints hold the curvature and the rate of |h|, not |h|, so the error stays or grows: enter on it (kappa gte gives the burn) or set gain_1_s",
                label.as_ref().map(|l| format!(" in {l}")).unwrap_or_default(),
                gamma.to_degrees(),
                b.atan().to_degrees()
            ));
        }
    }
    e.comments.extend(notes.iter().cloned());
    Ok(Controlled {
        ephemeris: e,
        control: u,
        rank,
        residual,
        delta_v_km_s: dv,
        trajectory: traj,
        rows,
        natural: naturals,
        earth_inertial: s.world == World::Earth,
        drift,
        phases: phase_runs,
        moon,
        notes,
    })
}

/// Writes the control history: `t,ux,uy,uz,ur,ut,un,u,dv,rank,residual` (km/s^2, km/s;
/// u in the scenario's frame and in RTN of the controlled state).
pub fn write_control<W: Write>(
    out: &mut W,
    run: &Controlled,
    path: &Path,
) -> Result<(), crate::output::OutputError> {
    let io = |source| crate::output::OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let e = &run.ephemeris;
    let mut w = std::io::BufWriter::new(out);
    table_header(&mut w, "control history", e, path)?;
    writeln!(w, "t,ux,uy,uz,ur,ut,un,u,dv,rank,residual").map_err(io)?;
    let mut b = ryu::Buffer::new();
    let vel = e
        .velocities
        .as_ref()
        .expect("controlled runs carry velocities");
    for k in 0..e.len() {
        let u = run.control[k];
        let rtn = crate::dynamics::local::rtn(&e.positions[k], &vel[k])
            .map(|m| m.transpose() * u)
            .unwrap_or_else(Vector3::zeros);
        let mut line = time::format_seconds_ns(e.offsets_ns[k]);
        for x in [
            u.x,
            u.y,
            u.z,
            rtn.x,
            rtn.y,
            rtn.z,
            u.norm(),
            run.delta_v_km_s[k],
        ] {
            line.push(',');
            line.push_str(b.format(x));
        }
        line.push_str(&format!(",{},", run.rank[k]));
        line.push_str(b.format(run.residual[k]));
        writeln!(w, "{line}").map_err(io)?;
    }
    w.flush().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::gravity::TwoBody;
    use crate::dynamics::kepler;

    fn two_body() -> Dynamics {
        Dynamics::new(vec![Box::new(TwoBody { mu: MU_EARTH })])
    }

    #[test]
    fn two_body_matches_kepler_and_conserves_integrals() {
        let el = Elements {
            a_km: 7078.0,
            e: 0.01,
            i_deg: 51.6,
            raan_deg: 10.0,
            argp_deg: 20.0,
            nu_deg: 0.0,
        };
        let (r0, v0) = el.to_state(MU_EARTH).unwrap();
        let period = 2.0 * std::f64::consts::PI * (el.a_km.powi(3) / MU_EARTH).sqrt();
        let outputs: Vec<f64> = (0..=100).map(|k| k as f64 * period / 10.0).collect();
        let d = two_body();
        let epoch = Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, hifitime::TimeScale::TT);
        let traj = integrate(
            &[&d],
            epoch,
            [r0.x, r0.y, r0.z, v0.x, v0.y, v0.z, 1.0, 0.0, 0.0],
            &outputs,
            &IntegratorSettings::default(),
        )
        .unwrap();
        let energy = |y: &State9| {
            0.5 * (y[3] * y[3] + y[4] * y[4] + y[5] * y[5])
                - MU_EARTH / (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt()
        };
        let h = |y: &State9| {
            Vector3::new(y[0], y[1], y[2])
                .cross(&Vector3::new(y[3], y[4], y[5]))
                .norm()
        };
        let (e0, h0) = (energy(&traj.states[0]), h(&traj.states[0]));
        for (t, y) in traj.t_s.iter().zip(&traj.states) {
            // Ten orbits at rtol 1e-12: integrals to 1e-12 relative (the issue's target).
            assert!(
                ((energy(y) - e0) / e0).abs() < 1e-12,
                "energy at {t}: {:e}",
                (energy(y) - e0) / e0
            );
            assert!(((h(y) - h0) / h0).abs() < 1e-12, "h at {t}");
            let (rk, _) = kepler::propagate(&r0, &v0, MU_EARTH, *t);
            // Position error grows ~linearly; 1e-12 relative per orbit is ~7e-8 km after ten.
            assert!(
                (Vector3::new(y[0], y[1], y[2]) - rk).norm() < 1e-6,
                "position at {t}: {}",
                (Vector3::new(y[0], y[1], y[2]) - rk).norm()
            );
        }
        // The path quantities: after k whole orbits the swept angle is 2 pi k, and the arc
        // length k times the ellipse's perimeter (Simpson's rule over the eccentric anomaly
        // with 2000 intervals: error ~1e-13 relative for this smooth periodic integrand).
        let (a, e) = (el.a_km, el.e);
        let b = a * (1.0 - e * e).sqrt();
        let n = 2000;
        let f = |u: f64| (a * a * u.sin().powi(2) + b * b * u.cos().powi(2)).sqrt();
        let hstep = 2.0 * std::f64::consts::PI / n as f64;
        let perimeter = (0..n)
            .map(|i| {
                let u = i as f64 * hstep;
                hstep / 6.0 * (f(u) + 4.0 * f(u + 0.5 * hstep) + f(u + hstep))
            })
            .sum::<f64>();
        for k in 1..=10 {
            let y = &traj.states[10 * k];
            let turns = k as f64;
            // Integrated at rtol 1e-12 over k orbits: 1e-10 relative leaves margin.
            assert!(
                (y[8] - 2.0 * std::f64::consts::PI * turns).abs() < 1e-10 * y[8],
                "angle after {k} orbits: {}",
                y[8]
            );
            assert!(
                (y[7] - perimeter * turns).abs() < 1e-10 * y[7],
                "arc after {k} orbits: {} vs {}",
                y[7],
                perimeter * turns
            );
        }
    }
}
