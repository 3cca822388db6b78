//! The scenario file: its schema, its parsing with located errors and the dynamics it
//! names ([`Prepared`]). The domain of every number is checked in `validate`.

use std::path::Path;

use hifitime::Epoch;
use nalgebra::Vector3;
use serde::Deserialize;

use super::{SimulateError, validate};
use crate::dynamics::kepler::Elements;
use crate::dynamics::nongrav::{ConstantAccel, Drag, Harmonic, Sail, Srp, Thrust, ThrustArc};
pub use crate::dynamics::propagate::IntegratorSettings;
use crate::dynamics::special::{Cr3bp, Hill};
use crate::dynamics::{self, Dynamics, ForceModel, MU_EARTH};
use crate::ephemeris::Frame;
use crate::input::InputError;
use crate::time;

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
    /// The Earth's J2 (EGM2008) in the relative motion. The target's orbit is equatorial.
    #[serde(default)]
    pub j2: bool,
    /// Cannonball SRP of the chaser (and, in the differential reading, of the target).
    #[serde(default)]
    pub srp: Option<HillSrp>,
    /// How J2 and SRP act: `differential` (default; the target feels them too) or
    /// `absolute` (each chaser feels the whole of them; the target is a Keplerian point).
    #[serde(default)]
    pub perturbations: Option<crate::dynamics::special::Reading>,
    /// Right ascension of the target at the epoch, deg (for the Sun's direction). Default 0.
    #[serde(default)]
    pub target_ra_deg: Option<f64>,
}

impl HillTarget {
    /// The rate at which the Hill frame turns, rad/s: the target's mean motion n, or with J2
    /// in the differential reading the J2-perturbed n_J2.
    pub fn frame_rate(&self) -> f64 {
        let j2 = if self.j2 {
            crate::dynamics::gravity::Zonal::new(2).j(2)
        } else {
            0.0
        };
        crate::dynamics::special::hill_frame_rate(
            MU_EARTH,
            self.target_a_km,
            j2,
            self.perturbations.unwrap_or_default(),
        )
    }
}

/// The `[hill.srp]` table: area (m^2) and radiation pressure coefficient; the mass is the
/// scenario's `mass_kg`; the Earth's shadow (`conical`, default, `cylindrical` or `none`).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HillSrp {
    pub area_m2: f64,
    pub cr: f64,
    #[serde(default)]
    pub shadow: crate::dynamics::nongrav::Shadow,
}

/// The `[cr3bp]` table: the mass parameter mu = m2 / (m1 + m2), in (0, 0.5]. The units stay
/// the Earth-Moon ones (L = 384400 km, T = sqrt(L^3 / G(M_E + M_M))): a paper's mu (the
/// dissertation's 1/82.314) changes the primaries' share of the mass, not the scale.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cr3bpSystem {
    pub mu: f64,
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
    /// A sum of sinusoids along the axes of a local frame.
    Harmonic(Harmonic),
    Sail(Sail),
    Gravity {
        spec: String,
    },
    /// A Sun-facing flat sail in the CR3BP world (see [`crate::dynamics::special::Cr3bpSail`]).
    Cr3bpSail(crate::dynamics::special::Cr3bpSail),
    /// An electrodynamic tether along the local vertical with a constant current
    /// ([`crate::dynamics::magnetic::Tether`]).
    Tether(crate::dynamics::magnetic::Tether),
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
    /// Whether the output declares `known` as the model it was made with (its `known`
    /// comment, which `analyze --model auto` follows). Default true. False makes a fixture
    /// that is analysed like a real file, by the orbit's own regime (the model is still
    /// recorded, as `known-undeclared`).
    #[serde(default = "default_true")]
    pub declare_known: bool,
    /// Earth (default), cr3bp or hill.
    #[serde(default)]
    pub world: World,
    /// The target of the Hill world.
    #[serde(default)]
    pub hill: Option<HillTarget>,
    /// The CR3BP world's system (`[cr3bp]` table; default the Earth-Moon system of
    /// [`Cr3bp::earth_moon`]).
    #[serde(default)]
    pub cr3bp: Option<Cr3bpSystem>,
    /// The initial state (`[initial.cartesian]`, `[initial.keplerian]` or, in the CR3BP,
    /// `[initial.normalised]`); a `[formation]` places its bodies itself and takes none.
    #[serde(default)]
    pub initial: Option<Initial>,
    /// The `[formation]` table of a `kappa control` scenario in the Hill world (read by
    /// `control::formation`): its bodies and their rings.
    #[serde(default)]
    pub formation: Option<toml::Value>,
    #[serde(default)]
    pub hidden: Vec<Hidden>,
    /// The `[[constraint]]` tables of a `kappa control` scenario, kept as TOML: the control
    /// stage (`control`) reads them from the scenario text with located errors;
    /// `simulate` ignores none of them silently: it refuses a scenario that has any.
    #[serde(default)]
    pub constraint: Vec<toml::Value>,
    /// The `[[phase]]` tables of a `kappa control` scenario, in order (read by the control
    /// stage like `constraint`).
    #[serde(default)]
    pub phase: Vec<toml::Value>,
    /// The `[actuator]` table of a `kappa control` scenario (read by the control stage).
    #[serde(default)]
    pub actuator: Option<toml::Value>,
    /// The `[integrator]` table (see [`IntegratorSettings`] for its keys and defaults).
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
    /// to `control::phases::PHASING_TOL_S`, 1e-5 s).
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
fn default_true() -> bool {
    true
}

fn default_mass() -> f64 {
    1000.0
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

impl Prepared {
    /// The scenario's frame and centre names as written: the Earth world's own frame, the
    /// CR3BP's rotating barycentric frame, the Hill frame of the target.
    pub fn frame_and_center(&self) -> (&str, &'static str) {
        let s = &self.scenario;
        match s.world {
            World::Earth => (s.frame.as_str(), "EARTH"),
            World::Cr3bp => ("CR3BP-EARTH-MOON", "EARTH-MOON BARYCENTER"),
            World::Hill => ("HILL", "TARGET"),
        }
    }
}

/// The Moon as a force model (empty without one).
pub fn moon_dynamics(moon: Option<crate::dynamics::bodies::KeplerMoon>) -> Dynamics {
    Dynamics::new(
        moon.into_iter()
            .map(|m| Box::new(m) as Box<dyn ForceModel>)
            .collect(),
    )
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn read(path: &Path) -> Result<Prepared, SimulateError> {
        Self::read_with(path, None)
    }

    /// [`Scenario::read`] with the gravity terms of `known` and of a hidden `gravity` from
    /// `field` (a `--gravity` file; [`dynamics::parse_gravity_models_with`]).
    pub fn read_with(
        path: &Path,
        field: Option<&dynamics::GravityField>,
    ) -> Result<Prepared, SimulateError> {
        let text = InputError::read_text(path, "a readable scenario TOML file")?;
        Self::parse_with(path, &text, field)
    }

    /// Parses and validates scenario text (`path` for messages) and builds its dynamics.
    /// The `[[constraint]]` and `[[phase]]` tables are kept as TOML for the control stage.
    pub fn parse(path: &Path, text: &str) -> Result<Prepared, SimulateError> {
        Self::parse_with(path, text, None)
    }

    /// [`Scenario::parse`] with the gravity terms from `field`.
    pub fn parse_with(
        path: &Path,
        text: &str,
        field: Option<&dynamics::GravityField>,
    ) -> Result<Prepared, SimulateError> {
        let src = crate::input::TomlSource {
            path,
            text,
            what: "scenario",
        };
        let scenario: Scenario = src.parse()?;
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
                        .any(|p| p.get("name").and_then(toml::Value::as_str) == Some(name.as_str()))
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
        for (table, world, given) in [
            ("[cr3bp]", World::Cr3bp, scenario.cr3bp.is_some()),
            ("[hill]", World::Hill, scenario.hill.is_some()),
        ] {
            if given && scenario.world != world {
                return Err(src
                    .error_at_key(
                        table,
                        table,
                        format!(
                            "{table} only with world = \"{}\"",
                            table.trim_matches(['[', ']'])
                        ),
                    )
                    .into());
            }
        }
        let known: Vec<Box<dyn ForceModel>> = match scenario.world {
            World::Earth => {
                dynamics::parse_gravity_models_with(&scenario.known, field).map_err(|e| {
                    let (l, c) = src.find("known");
                    src.error(l, c, &e.text, e.to_string())
                })?
            }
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
            World::Cr3bp => {
                let mut system = Cr3bp::earth_moon();
                if let Some(c) = scenario.cr3bp {
                    if !(c.mu > 0.0 && c.mu <= 0.5) {
                        return Err(src
                            .error_at_key("mu", &c.mu.to_string(), "[cr3bp] mu in (0, 0.5]")
                            .into());
                    }
                    system.mu = c.mu;
                }
                vec![Box::new(system)]
            }
            World::Hill => {
                let Some(h) = scenario.hill else {
                    let (l, c) = src.find("world");
                    return Err(src
                        .error(l, c, "hill", "a [hill] table with target_a_km")
                        .into());
                };
                positive(h.target_a_km, "target_a_km")?;
                let mut models: Vec<Box<dyn ForceModel>> = vec![Box::new(Hill {
                    a_km: h.target_a_km,
                    mu: MU_EARTH,
                    linear: h.linear,
                })];
                if !h.j2 && h.srp.is_none() {
                    for (key, given) in [
                        ("perturbations", h.perturbations.is_some()),
                        ("target_ra_deg", h.target_ra_deg.is_some()),
                    ] {
                        if given {
                            return Err(src
                                .error_at_key(
                                    key,
                                    key,
                                    format!("{key} only with j2 = true or an srp table"),
                                )
                                .into());
                        }
                    }
                }
                if h.j2 || h.srp.is_some() {
                    if h.linear {
                        return Err(src
                            .error_at_key(
                                "linear",
                                "linear",
                                "the exact relative dynamics (no `linear`) with j2 or srp",
                            )
                            .into());
                    }
                    let ra = h.target_ra_deg.unwrap_or(0.0);
                    if !ra.is_finite() {
                        return Err(src
                            .error_at_key(
                                "target_ra_deg",
                                &ra.to_string(),
                                "a finite target_ra_deg",
                            )
                            .into());
                    }
                    let srp = match h.srp {
                        Some(s) => {
                            positive(s.area_m2, "area_m2")?;
                            if !(s.cr.is_finite() && (0.0..=2.0).contains(&s.cr)) {
                                return Err(src
                                    .error_at_key("cr", &s.cr.to_string(), "cr in [0, 2]")
                                    .into());
                            }
                            positive(scenario.mass_kg, "mass_kg")?;
                            Some(crate::dynamics::nongrav::Srp {
                                cr: s.cr,
                                area_to_mass_m2_kg: s.area_m2 / scenario.mass_kg,
                                shadow: s.shadow,
                            })
                        }
                        None => None,
                    };
                    models.push(Box::new(crate::dynamics::special::HillPerturbations {
                        a_km: h.target_a_km,
                        mu: MU_EARTH,
                        j2: h.j2.then(|| crate::dynamics::gravity::Zonal::new(2)),
                        srp,
                        reading: h.perturbations.unwrap_or_default(),
                        ra0_rad: ra.to_radians(),
                    }));
                }
                models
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
                Hidden::Srp(_)
                | Hidden::Sail(_)
                | Hidden::Drag(_)
                | Hidden::Gravity { .. }
                | Hidden::Tether(_)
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
                Hidden::Tether(t) => hidden.push(Box::new(*t)),
                Hidden::Sail(s) => hidden.push(Box::new(*s)),
                Hidden::Drag(d) => hidden.push(Box::new(*d)),
                Hidden::ConstantAccel(c) => hidden.push(Box::new(*c)),
                Hidden::Harmonic(h) => hidden.push(Box::new(h.clone())),
                Hidden::Gravity { spec } => {
                    let models = dynamics::parse_gravity_models_with(spec, field)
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
            None if scenario.formation.is_some() => {
                if scenario.world != World::Hill {
                    return Err(src
                        .error_at_key(
                            "[formation]",
                            "[formation]",
                            "a [formation] only with world = \"hill\"",
                        )
                        .into());
                }
                (Vector3::zeros(), Vector3::zeros())
            }
            Some(_) if scenario.formation.is_some() => {
                return Err(src
                    .error_at_key(
                        "[initial",
                        "[initial]",
                        "no [initial] table with a [formation] (the formation places its bodies)",
                    )
                    .into());
            }
            None => {
                return Err(src
                    .error(
                        0,
                        0,
                        "",
                        "an [initial] table (cartesian, keplerian or normalised)",
                    )
                    .into());
            }
            Some(Initial::Cartesian {
                position_km,
                velocity_km_s,
            }) => (Vector3::from(*position_km), Vector3::from(*velocity_km_s)),
            Some(Initial::Normalised { position, velocity }) => {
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
            Some(Initial::Keplerian(el)) => el.to_state(MU_EARTH).map_err(|e| {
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
