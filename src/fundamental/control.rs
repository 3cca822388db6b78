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
    },
    /// A logarithmic spiral r = c e^(b theta) flown at the local circular speed: curvature
    /// 1/(|r| sqrt(1 + b^2)) about the initial normal and d|h|/dt = (mu / (2 |r|)) sin(g) cos(g),
    /// g = atan(b) (|h| = sqrt(mu |r|) cos g along the spiral). Start on it: speed
    /// sqrt(mu/|r|), flight-path angle atan(b).
    LogSpiral { b: f64 },
    /// d|h|/dt = alpha (km^2/s^2); 0 is torque-free.
    AngularMomentumRate { alpha_km2_s2: f64 },
    /// d|v|/dt = value (km/s^2).
    SpeedRate { km_s2: f64 },
    /// |r| = radius_km, Baumgarte-stabilised.
    HoldRadius {
        radius_km: f64,
        #[serde(default)]
        zeta: f64,
        #[serde(default)]
        omega_rad_s: f64,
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
    /// first) to its own `until_s` (inclusive; the integrator stops exactly there).
    pub phases: Vec<Phase>,
    /// The initial orbit normal (planar curvature axis and plane hold).
    pub normal: Vector3<f64>,
    pub tolerance: Tolerance,
}

/// A phase of a `kappa control` scenario: constraints active until `until_s`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Phase {
    #[serde(default)]
    pub name: Option<String>,
    /// End of the phase, s from the start (the last phase may run past the scenario's span).
    pub until_s: f64,
    #[serde(default)]
    pub constraint: Vec<ConstraintSpec>,
}

impl ConstraintControl {
    /// The rows at a state.
    /// The constraints active at `t_s`: the run's and the current phase's.
    pub fn active(&self, t_s: f64) -> impl Iterator<Item = &ConstraintSpec> {
        let phase = self.phases.iter().position(|p| t_s <= p.until_s);
        self.constraints.iter().chain(
            phase
                .into_iter()
                .flat_map(|k| self.phases[k].constraint.iter()),
        )
    }

    pub fn rows(&self, ctx: &StateContext) -> Rows {
        let (r, v) = (&ctx.r, &ctx.v);
        let blocks: Vec<Rows> = self
            .active(ctx.t_s)
            .map(|c| match *c {
                ConstraintSpec::Curvature {
                    kappa_1_km,
                    log_spiral_b,
                    radius_km,
                } => {
                    let kappa = match (kappa_1_km, log_spiral_b, radius_km) {
                        (Some(k), _, _) => k,
                        (None, Some(b), _) => 1.0 / (r.norm() * (1.0 + b * b).sqrt()),
                        (None, None, Some(rad)) => 1.0 / rad,
                        _ => 0.0,
                    };
                    constraints::curvature_with_binormal(v, kappa, &self.normal)
                }
                ConstraintSpec::LogSpiral { b } => {
                    let g = b.atan();
                    let rn = r.norm();
                    let kappa = 1.0 / (rn * (1.0 + b * b).sqrt());
                    let alpha = crate::dynamics::MU_EARTH / (2.0 * rn) * g.sin() * g.cos();
                    Rows::stack(&[
                        constraints::curvature_with_binormal(v, kappa, &self.normal),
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
                } => constraints::hold_radius(r, v, radius_km, Baumgarte { zeta, omega_rad_s }),
                ConstraintSpec::HoldLatitude {
                    latitude_deg,
                    zeta,
                    omega_rad_s,
                } => {
                    constraints::hold_latitude(r, v, latitude_deg, Baumgarte { zeta, omega_rad_s })
                }
                ConstraintSpec::HoldPlane { zeta, omega_rad_s } => {
                    constraints::hold_plane(r, v, &self.normal, Baumgarte { zeta, omega_rad_s })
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
                } => constraints::angular_rate(r, v, &self.normal, omega_rad_s, gain_1_s),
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
                            _ => self.normal,
                        };
                        constraints::curvature_with_binormal(v, kappa, &n)
                    }
                    // Scenario::parse loads every template; one built in code without its
                    // template constrains nothing rather than something wrong.
                    None => Rows::stack(&[]),
                },
            })
            .collect();
        Rows::stack(&blocks)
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
    let svd = super::svd_rows3(&rows.a);
    let thr = tol.threshold(svd.0[0]).max(f64::MIN_POSITIVE);
    let (u, rank) = super::pinv_rows3(&svd, &rhs, thr);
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
        self.phases.iter().map(|p| p.until_s).collect()
    }
}
