//! The control law: at every integrator evaluation the constraint rows of the state give
//! u = A^+ (b - A a) ([`crate::fundamental::solve_rows`]), a the natural dynamics, and the
//! body moves under a + u. The law is a [`ForceModel`], so the simulator's driver
//! integrates it like any other force.

use nalgebra::Vector3;

use super::scenario::{About, Actuator, ConstraintSpec, Phase, TemplateAxis, radius_profile};
use crate::dynamics::{Dynamics, ForceModel, StateContext};
use crate::fundamental::constraints::{self, Baumgarte, Rows};
use crate::fundamental::{Tolerance, solve_rows};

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
    /// The world's own dynamics alone (the scenario's known model and its Moon, without the
    /// hidden forces), for `natural-speed`.
    pub world: Dynamics,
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
    /// What flies the control; None: the minimum-norm control itself.
    pub actuator: Option<Actuator>,
}

/// The control at one state in full: what the constraints demand (the minimum-norm
/// u = A^+ (b - A a)), what the actuator gives, and, for a tether, its current.
#[derive(Debug, Clone, Copy)]
pub struct ControlDetail {
    pub demand: Vector3<f64>,
    pub u: Vector3<f64>,
    pub rank: usize,
    /// |A (a + u) - b| of the control flown.
    pub residual: f64,
    pub current_a: Option<f64>,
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
                    About::Origin => ph.origin_normal.unwrap_or(self.normal),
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
            // ControlScenario::parse refuses constraints about a Moon it does not have.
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
            ConstraintSpec::NaturalSpeed => {
                let a = self.world.acceleration(ctx);
                let vn = v.norm();
                let along = if vn > 0.0 { v.dot(&a) / vn } else { 0.0 };
                constraints::speed_rate(v, along)
            }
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
                // ControlScenario::parse loads every template; one built in code without its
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
        let (d, rows, a) = self.detail_with_rows(ctx);
        ((d.u, d.rank, d.residual), rows, a)
    }

    /// The control in full ([`ControlDetail`]) with its rows and the known acceleration.
    pub fn detail_with_rows(&self, ctx: &StateContext) -> (ControlDetail, Rows, Vector3<f64>) {
        let rows = self.rows(ctx);
        let a = self.known.acceleration(ctx);
        let (demand, rank, residual) = solve_rows(&rows, &a, &self.tolerance);
        let detail = match self.actuator {
            None => ControlDetail {
                demand,
                u: demand,
                rank,
                residual,
                current_a: None,
            },
            Some(Actuator::Tether {
                length_m,
                current_max_a,
            }) => {
                // The force of one ampere, then the current whose force best meets the rows
                // (least squares in the rows' space), within [0, I_max].
                let b = crate::dynamics::magnetic::dipole_field(ctx.epoch, &ctx.r);
                let f1 = crate::dynamics::magnetic::tether_accel_per_ampere(
                    &ctx.r,
                    &b,
                    length_m,
                    ctx.mass_kg,
                );
                let (mut num, mut den) = (0.0, 0.0);
                for (row, &bi) in rows.a.iter().zip(&rows.b) {
                    let af = (row * f1)[(0, 0)];
                    num += af * (bi - (row * a)[(0, 0)]);
                    den += af * af;
                }
                let current = if den > 0.0 {
                    (num / den).clamp(0.0, current_max_a)
                } else {
                    0.0
                };
                let u = current * f1;
                let qdd = a + u;
                let residual = rows
                    .a
                    .iter()
                    .zip(&rows.b)
                    .map(|(row, &bi)| ((row * qdd)[(0, 0)] - bi).powi(2))
                    .sum::<f64>()
                    .sqrt();
                ControlDetail {
                    demand,
                    u,
                    rank,
                    residual,
                    current_a: Some(current),
                }
            }
        };
        (detail, rows, a)
    }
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
