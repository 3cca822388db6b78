//! Forward control with the fundamental equation: at every integrator evaluation the
//! constraint rows of the state give u = A^+ (b - A a), a the known dynamics, and the body
//! moves under a + u. The control is a [`ForceModel`], so the simulator integrates it like
//! any other force.

use nalgebra::Vector3;
use serde::Deserialize;

use super::Tolerance;
use super::constraints::{self, Baumgarte, Rows};
use crate::dynamics::{Dynamics, ForceModel, StateContext};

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

/// What a holonomic constraint leaves after integration: its violation phi along the
/// trajectory, in the constraint's own unit.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Drift {
    pub constraint: &'static str,
    /// The phase it belongs to (its name, or `phase N` from 1), none for the run's own.
    pub phase: Option<String>,
    pub unit: &'static str,
    /// Baumgarte gains (0, 0: unstabilised).
    pub zeta: f64,
    pub omega_rad_s: f64,
    pub max_abs: f64,
    pub max_abs_t_s: f64,
    pub final_value: f64,
}

impl std::fmt::Display for Drift {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "drift of {}{} (Baumgarte zeta {}, omega {} rad/s): largest |phi| {:.3e} {} at t = {} s, final {:.3e} {}",
            self.constraint,
            self.phase
                .as_ref()
                .map(|p| format!(" in {p}"))
                .unwrap_or_default(),
            self.zeta,
            self.omega_rad_s,
            self.max_abs,
            self.unit,
            self.max_abs_t_s,
            self.final_value,
            self.unit
        )
    }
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

/// Where a state is along its path, for templates.
pub fn path_point(ctx: &StateContext) -> crate::template::PathPoint {
    crate::template::PathPoint {
        radius_km: ctx.r.norm(),
        arc_km: ctx.arc_km,
        angle_rad: ctx.angle_rad,
        t_s: ctx.t_s,
    }
}

/// The control force: the known dynamics are evaluated to form b - A a.
pub struct ConstraintControl {
    pub known: Dynamics,
    /// Constraints active for the whole run.
    pub constraints: Vec<ConstraintSpec>,
    /// Phases: each phase's constraints are active from the previous phase's end (0 for the
    /// first) to its own resolved `end_s` (inclusive; the integrator stops exactly there).
    pub phases: Vec<Phase>,
    /// The initial orbit normal (planar curvature axis and plane hold).
    pub normal: Vector3<f64>,
    pub tolerance: Tolerance,
    /// The scenario's Moon, for constraints about it.
    pub moon: Option<crate::dynamics::bodies::KeplerMoon>,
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

/// A state relative to a constraint's centre: position, velocity, the centre's own
/// acceleration (zero for the origin) and its gravitational parameter.
struct Centred {
    r: Vector3<f64>,
    v: Vector3<f64>,
    a_centre: Vector3<f64>,
    mu: f64,
}

impl ConstraintControl {
    /// The constraints active at `t_s` (the run's and the current phase's), each with the
    /// axis of its planar constraints.
    pub fn active(&self, t_s: f64) -> impl Iterator<Item = (&ConstraintSpec, Vector3<f64>)> {
        let phase = self.phases.iter().position(|p| t_s <= p.end_s);
        let run = self.constraints.iter().map(move |c| (c, self.normal));
        run.chain(phase.into_iter().flat_map(move |k| {
            let ph = &self.phases[k];
            ph.constraint.iter().map(move |c| {
                let n = match c.about() {
                    About::Moon => ph.moon_normal.unwrap_or(self.normal),
                    About::Origin => self.normal,
                };
                (c, n)
            })
        }))
    }

    /// The state relative to a constraint's centre; None for the Moon when the scenario has
    /// none.
    fn relative(&self, about: About, ctx: &StateContext) -> Option<Centred> {
        match about {
            About::Origin => Some(Centred {
                r: ctx.r,
                v: ctx.v,
                a_centre: Vector3::zeros(),
                mu: crate::dynamics::MU_EARTH,
            }),
            About::Moon => {
                let m = self.moon.as_ref()?;
                let (r, v) = m.relative(ctx.t_s, &ctx.r, &ctx.v);
                Some(Centred {
                    r,
                    v,
                    a_centre: m.acceleration_of_centre(ctx.t_s),
                    mu: m.mu,
                })
            }
        }
    }

    /// The rows at a state.
    pub fn rows(&self, ctx: &StateContext) -> Rows {
        // One block per constraint, moved into one set of rows (this runs at every
        // integrator evaluation: no second copy).
        let mut out = Rows {
            a: Vec::with_capacity(8),
            b: Vec::with_capacity(8),
        };
        for (c, normal) in self.active(ctx.t_s) {
            // Scenario::parse refuses constraints about a Moon it does not have.
            let Some(Centred {
                r: rr,
                v: vv,
                a_centre,
                mu,
            }) = self.relative(c.about(), ctx)
            else {
                continue;
            };
            let mut rows = self.rows_of(c, ctx, &rr, &vv, &normal, mu);
            // Met by the acceleration relative to the centre: A (q'' - a_c) = b.
            if a_centre != Vector3::zeros() {
                for (row, b) in rows.a.iter().zip(rows.b.iter_mut()) {
                    *b += (row * a_centre)[(0, 0)];
                }
            }
            out.a.append(&mut rows.a);
            out.b.append(&mut rows.b);
        }
        out
    }

    /// One constraint's rows for the state (r, v) relative to its centre.
    fn rows_of(
        &self,
        c: &ConstraintSpec,
        ctx: &StateContext,
        r: &Vector3<f64>,
        v: &Vector3<f64>,
        normal: &Vector3<f64>,
        mu: f64,
    ) -> Rows {
        match *c {
            ConstraintSpec::Curvature {
                kappa_1_km,
                log_spiral_b,
                radius_km,
                ..
            } => {
                let kappa = match (kappa_1_km, log_spiral_b, radius_km) {
                    (Some(k), _, _) => k,
                    (None, Some(b), _) => 1.0 / (r.norm() * (1.0 + b * b).sqrt()),
                    (None, None, Some(rad)) => 1.0 / rad,
                    _ => 0.0,
                };
                constraints::curvature_with_binormal(v, kappa, normal)
            }
            ConstraintSpec::LogSpiral { b, gain_1_s, .. } => {
                let g = b.atan();
                let rn = r.norm();
                let kappa = 1.0 / (rn * (1.0 + b * b).sqrt());
                let mut alpha = mu / (2.0 * rn) * g.sin() * g.cos();
                if gain_1_s != 0.0 {
                    alpha -= gain_1_s * (r.cross(v).norm() - (mu * rn).sqrt() * g.cos());
                }
                Rows::stack(&[
                    constraints::curvature_with_binormal(v, kappa, normal),
                    constraints::angular_momentum_rate(r, v, alpha),
                ])
            }
            ConstraintSpec::AngularMomentumRate { alpha_km2_s2 } => {
                constraints::angular_momentum_rate(r, v, alpha_km2_s2)
            }
            ConstraintSpec::SpeedRate { km_s2 } => constraints::speed_rate(v, km_s2),
            ConstraintSpec::HoldRadius {
                radius_km,
                zeta,
                omega_rad_s,
                ..
            } => constraints::hold_radius(r, v, radius_km, Baumgarte { zeta, omega_rad_s }),
            ConstraintSpec::HoldLatitude {
                latitude_deg,
                zeta,
                omega_rad_s,
            } => constraints::hold_latitude(r, v, latitude_deg, Baumgarte { zeta, omega_rad_s }),
            ConstraintSpec::HoldPlane { zeta, omega_rad_s } => {
                constraints::hold_plane(r, v, normal, Baumgarte { zeta, omega_rad_s })
            }
            ConstraintSpec::RadiusProfile {
                from_km,
                to_km,
                start_s,
                stop_s,
                zeta,
                omega_rad_s,
            } => constraints::follow_radius(
                r,
                v,
                radius_profile(from_km, to_km, start_s, stop_s, ctx.t_s),
                Baumgarte { zeta, omega_rad_s },
            ),
            ConstraintSpec::AngularRate {
                omega_rad_s,
                gain_1_s,
            } => constraints::angular_rate(r, v, normal, omega_rad_s, gain_1_s),
            ConstraintSpec::HoldOffset {
                offset_km,
                zeta,
                omega_rad_s,
            } => constraints::hold_offset(
                r,
                v,
                &Vector3::from(offset_km),
                Baumgarte { zeta, omega_rad_s },
            ),
            ConstraintSpec::Template {
                ref loaded,
                offset,
                axis,
                ..
            } => match loaded {
                Some(t) => {
                    let kappa = t.kappa(&path_point(ctx), offset);
                    let n = match (axis, t.normal) {
                        (TemplateAxis::Template, Some(n)) => Vector3::from(n),
                        _ => *normal,
                    };
                    constraints::curvature_with_binormal(v, kappa, &n)
                }
                // Scenario::parse loads every template; one built in code without its
                // template constrains nothing rather than something wrong.
                None => Rows::stack(&[]),
            },
        }
    }

    /// The control acceleration, its rank and the constraint residual at a state.
    pub fn control(&self, ctx: &StateContext) -> (Vector3<f64>, usize, f64) {
        self.control_with_rows(ctx).0
    }

    /// [`Self::control`] together with the rows it satisfies and the known acceleration
    /// it was formed against.
    pub fn control_with_rows(
        &self,
        ctx: &StateContext,
    ) -> ((Vector3<f64>, usize, f64), Rows, Vector3<f64>) {
        let rows = self.rows(ctx);
        let a = self.known.acceleration(ctx);
        (solve_rows(&rows, &a, &self.tolerance), rows, a)
    }
}

/// u = A^+ (b - A a) for the rows of one body, by an SVD of the k x 3 matrix (the
/// eigenproblem of A^T A would square the condition number: the zero singular value of
/// [v]x would come back as sqrt(1e-16) of the others and be kept).
pub fn solve_rows(rows: &Rows, a: &Vector3<f64>, tol: &Tolerance) -> (Vector3<f64>, usize, f64) {
    let rhs: Vec<f64> = (0..rows.a.len())
        .map(|i| rows.b[i] - (rows.a[i] * a)[(0, 0)])
        .collect();
    let svd = crate::numeric::svd_rows3(&rows.a);
    let thr = tol.threshold(svd.0[0]).max(f64::MIN_POSITIVE);
    let (u, rank) = crate::numeric::pinv_rows3(&svd, &rhs, thr);
    let qdd = a + u;
    let residual = rows
        .a
        .iter()
        .zip(&rows.b)
        .map(|(row, &b)| ((row * qdd)[(0, 0)] - b).powi(2))
        .sum::<f64>()
        .sqrt();
    (u, rank, residual)
}

impl ForceModel for ConstraintControl {
    fn name(&self) -> String {
        "control".into()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        self.control(ctx).0
    }

    /// Phase ends: the constraint set changes there.
    fn breakpoints(&self) -> Vec<f64> {
        self.phases.iter().map(|p| p.end_s).collect()
    }
}
