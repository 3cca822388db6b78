//! Batch least squares of an orbit with hidden-force parameters: the precise estimator of
//! THEORY section 8 ("a finite burn fitted jointly with the reference orbit, force models with
//! few parameters for the rest").
//!
//! The arc is cut into segments, each with its own initial state (6 parameters), its finite
//! burns (constant acceleration in a local frame between a start and a stop: 3 + 2
//! parameters) and shared empirical force parameters ([`Empirical`]: constant and
//! once-per-revolution RTN accelerations, an SRP area-to-mass, a drag ballistic coefficient),
//! linear in their parameters. Positions are integrated with DOP853 together with their
//! sensitivities: the state-transition matrix and the parameter sensitivities S' = F S + [0; B]
//! (F the known model's gravity gradient, B the basis of the linear parameters). The burn
//! edges enter through the exact partials dx(t)/dt_start = -Phi(t, t_start) [0; a_burn] and
//! dx(t)/dt_stop = +Phi(t, t_stop) [0; a_burn] for t past the edge. Gauss-Newton on the
//! positions, with the normal matrix column-scaled before its Cholesky factorisation; the
//! covariance is the inverse normal matrix times the a-posteriori variance of unit weight.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use hifitime::Epoch;
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector3, Vector6};
use serde::Serialize;

use crate::dynamics::local::{LocalFrame, rtn};
use crate::dynamics::nongrav::{Drag, Shadow, Srp};
use crate::dynamics::propagate::{
    Integrator, IntegratorSettings, VARIATIONAL_MASS_KG, Variational, VariationalEquations,
};
use crate::dynamics::{Dynamics, ForceModel, StateContext};
use crate::ephemeris::Ephemeris;

use super::InverseError;

/// A finite burn: an acceleration fixed in a local frame from `start_s` to `stop_s`
/// (seconds in the arc's time base), constant, or growing as an engine's mass falls.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Burn {
    pub start_s: f64,
    pub stop_s: f64,
    pub frame: LocalFrame,
    /// Components in `frame`, km/s^2: the acceleration at ignition (constant without mass
    /// flow).
    pub accel_km_s2: [f64; 3],
    /// The mass flow over the ignition mass, 1/s (m(t) = m0 (1 - beta (t - start))): when
    /// `Some`, a parameter of the fit, and the acceleration is `accel_km_s2 / (1 - beta (t -
    /// start))`, the constant thrust of an engine whose mass falls linearly. Kept in [0,
    /// [`MAX_MASS_FRACTION`] / duration]: a thrusting engine only loses mass. `None`: no mass
    /// flow (constant acceleration).
    pub mass_flow_per_s: Option<f64>,
}

/// The largest fraction of its ignition mass a fitted burn may burn.
pub const MAX_MASS_FRACTION: f64 = 0.9;

impl Burn {
    /// A constant-acceleration burn.
    pub fn constant(start_s: f64, stop_s: f64, frame: LocalFrame, accel_km_s2: [f64; 3]) -> Self {
        Burn {
            start_s,
            stop_s,
            frame,
            accel_km_s2,
            mass_flow_per_s: None,
        }
    }

    /// The factor m0 / m(t) = 1 / (1 - beta (t - start)) at `t` (1 without mass flow).
    pub fn growth(&self, t: f64) -> f64 {
        match self.mass_flow_per_s {
            Some(beta) => 1.0 / (1.0 - beta * (t - self.start_s).max(0.0)),
            None => 1.0,
        }
    }

    /// The acceleration at `t` (inside the burn) in inertial axes at state (r, v).
    pub fn accel_at(&self, t: f64, r: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        self.frame
            .axes(r, v)
            .map(|m| m * Vector3::from(self.accel_km_s2) * self.growth(t))
            .unwrap_or_else(Vector3::zeros)
    }

    /// The delta-V |a0| integral of m0 / m(t) over the burn, km/s: |a0| T without mass flow,
    /// |a0| ln(1 / (1 - beta T)) / beta (the rocket equation) with it.
    pub fn delta_v_km_s(&self) -> f64 {
        let a = Vector3::from(self.accel_km_s2).norm();
        let t = self.stop_s - self.start_s;
        a * t * self.delta_v_factor()
    }

    /// The delta-V over |a0| T: 1 without mass flow, ln(1 / (1 - x)) / x with x = beta T.
    pub fn delta_v_factor(&self) -> f64 {
        let x = self.mass_flow_per_s.unwrap_or(0.0) * (self.stop_s - self.start_s);
        if x.abs() < 1e-8 {
            1.0 + 0.5 * x
        } else {
            -(-x).ln_1p() / x
        }
    }
}

/// An empirical force linear in its parameters, shared by all segments of a batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Empirical {
    /// Constant acceleration in RTN: (a_r, a_t, a_n), km/s^2.
    ConstantRtn,
    /// Once-per-revolution acceleration in RTN: for each axis a cos(u) and a sin(u) term,
    /// km/s^2, with u the in-plane angle of r measured from the inertial x axis projected on
    /// the orbit plane (from y for orbits whose normal is within 1 deg of x).
    OncePerRevRtn,
    /// Cannonball solar radiation pressure, conical shadow: Cr A/m, m^2/kg.
    Srp,
    /// Drag in the exponential atmosphere of [`crate::dynamics::nongrav::Drag`]: Cd A/m, m^2/kg.
    Drag,
}

impl Empirical {
    /// Every candidate, in the order attribution tries them.
    pub const ALL: [Empirical; 4] = [
        Empirical::ConstantRtn,
        Empirical::OncePerRevRtn,
        Empirical::Srp,
        Empirical::Drag,
    ];

    /// Number of parameters.
    pub fn count(self) -> usize {
        match self {
            Empirical::ConstantRtn => 3,
            Empirical::OncePerRevRtn => 6,
            Empirical::Srp | Empirical::Drag => 1,
        }
    }

    /// The name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Empirical::ConstantRtn => "constant-rtn",
            Empirical::OncePerRevRtn => "once-per-rev-rtn",
            Empirical::Srp => "srp",
            Empirical::Drag => "drag",
        }
    }

    /// Parameter names and units.
    pub fn parameters(self) -> Vec<(&'static str, &'static str)> {
        match self {
            Empirical::ConstantRtn => vec![("a_r", "km/s^2"), ("a_t", "km/s^2"), ("a_n", "km/s^2")],
            Empirical::OncePerRevRtn => vec![
                ("a_r_cos", "km/s^2"),
                ("a_r_sin", "km/s^2"),
                ("a_t_cos", "km/s^2"),
                ("a_t_sin", "km/s^2"),
                ("a_n_cos", "km/s^2"),
                ("a_n_sin", "km/s^2"),
            ],
            Empirical::Srp => vec![("cr_area_to_mass", "m^2/kg")],
            Empirical::Drag => vec![("cd_area_to_mass", "m^2/kg")],
        }
    }

    /// The acceleration per unit of each parameter at a state (inertial km/s^2).
    pub fn basis(self, ctx: &StateContext, out: &mut Vec<Vector3<f64>>) {
        match self {
            Empirical::ConstantRtn => match rtn(&ctx.r, &ctx.v) {
                Some(m) => out.extend((0..3).map(|k| m.column(k).into_owned())),
                None => out.extend([Vector3::zeros(); 3]),
            },
            Empirical::OncePerRevRtn => match rtn(&ctx.r, &ctx.v) {
                Some(m) => {
                    let u = in_plane_angle(&ctx.r, &m.column(2).into_owned());
                    for k in 0..3 {
                        let c = m.column(k).into_owned();
                        out.push(c * u.cos());
                        out.push(c * u.sin());
                    }
                }
                None => out.extend([Vector3::zeros(); 6]),
            },
            Empirical::Srp => out.push(
                Srp {
                    cr: 1.0,
                    area_to_mass_m2_kg: 1.0,
                    shadow: Shadow::Conical,
                }
                .acceleration(ctx),
            ),
            Empirical::Drag => out.push(
                Drag {
                    cd: 1.0,
                    area_to_mass_m2_kg: 1.0,
                }
                .acceleration(ctx),
            ),
        }
    }
}

/// The in-plane angle of `r` about the unit normal `n` from the inertial x axis projected on
/// the plane (y when the normal is within 1 deg of x).
pub fn in_plane_angle(r: &Vector3<f64>, n: &Vector3<f64>) -> f64 {
    let x = if n.x.abs() < 0.9998 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = (x - n * n.dot(&x)).normalize();
    let e2 = n.cross(&e1);
    r.dot(&e2).atan2(r.dot(&e1))
}

/// One segment of the batch: samples `start..end` of the arc, a first guess of the state at
/// the first sample and the burns inside it.
#[derive(Debug, Clone)]
pub struct Segment {
    pub start: usize,
    pub end: usize,
    /// (r, v) at the first sample, km and km/s: the first guess.
    pub x0: Vector6<f64>,
    pub burns: Vec<Burn>,
}

/// Settings of the batch estimator.
#[derive(Debug, Clone, Serialize)]
pub struct BatchSettings {
    /// Gauss-Newton iterations at most. Default 25.
    pub max_iterations: usize,
    /// Converged when every position correction is below this, km, and every edge moves less
    /// than `edge_tolerance_s`. Default 1e-7 km.
    pub tolerance_km: f64,
    /// Default 1e-3 s.
    pub edge_tolerance_s: f64,
    /// Estimate the burn edges (else they are held). Default true.
    pub fit_edges: bool,
    /// Shortest burn, s; edges are kept at least this far apart. Default 1.
    pub min_burn_s: f64,
    /// Return the last iterate (with `converged` false) instead of an error when the
    /// iterations run out. Default false.
    pub accept_unconverged: bool,
    /// A residual (km^2) to compare with: a fit that, at the rate its residual fell over
    /// its last step, could not get below it within its remaining iterations even
    /// [`ABANDON_MARGIN`] times faster ends there, unconverged, and so does a fit with free
    /// edges whose linear model's minimum is [`ABANDON_PREDICTED`] times it (the analysis'
    /// edge search compares a burn's frames by their residuals and drops unconverged fits).
    /// Default none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub abandon_above_km2: Option<f64>,
    /// The integrator of the orbits and their sensitivities. Default: rtol = atol =
    /// [`crate::fit::INTEGRATOR_RTOL`] (1e-12), largest step 300 s, each interval's first
    /// step at most 60 s (the propagator's defaults otherwise).
    pub integrator: IntegratorSettings,
}

impl Default for BatchSettings {
    fn default() -> Self {
        BatchSettings {
            max_iterations: 25,
            tolerance_km: 1e-7,
            edge_tolerance_s: 1e-3,
            fit_edges: true,
            min_burn_s: 1.0,
            accept_unconverged: false,
            abandon_above_km2: None,
            integrator: IntegratorSettings {
                rtol: crate::fit::INTEGRATOR_RTOL,
                atol: crate::fit::INTEGRATOR_RTOL,
                initial_step_s: Some(60.0),
                max_step_s: 300.0,
                ..IntegratorSettings::default()
            },
        }
    }
}

/// How much faster than over its last step a fit's residual would have to fall for
/// [`BatchSettings::abandon_above_km2`] to let it go on: Gauss-Newton's decrements shrink as
/// it converges, so a fit 10 times short at its current rate does not get there. (On the
/// 6-hour three-burn fixture the inertial-axes fit of the RTN burns, 23 times the RTN fit's
/// residual, fell by 2e-3 of it per iteration and ran its 50 iterations for nothing.)
pub const ABANDON_MARGIN: f64 = 10.0;

/// A fit with free edges whose Gauss-Newton model's own minimum from the current point
/// (the residual less the step's predicted fall, g . z) is this many times
/// [`BatchSettings::abandon_above_km2`] also ends there, unconverged: the linearised problem
/// (edges included) cannot get near the residual it is compared with. A margin of 4 leaves
/// room for the edges' curvature of the residual (the step's prediction is that of the
/// unclipped step, edges moved at once as far as the linear model asks). (On the 6-hour
/// three-burn fixture the inertial-axes fit of the RTN burns predicted 19 times the RTN
/// fit's residual from its first point and ran six iterations before the rate test ended it.)
pub const ABANDON_PREDICTED: f64 = 4.0;

/// A burn as estimated, with its 1-sigma.
#[derive(Debug, Clone, Serialize)]
pub struct BurnEstimate {
    pub burn: Burn,
    /// 1-sigma of the three components, km/s^2.
    pub sigma_accel_km_s2: [f64; 3],
    /// 1-sigma of the edges, s (0 when the edge was held).
    pub sigma_start_s: f64,
    pub sigma_stop_s: f64,
    /// Covariance of (a1, a2, a3, start, stop) in km/s^2 and s.
    #[serde(skip)]
    pub covariance: nalgebra::Matrix5<f64>,
    /// 1-sigma of the mass flow over the ignition mass, 1/s, when it was estimated.
    pub sigma_mass_flow_per_s: Option<f64>,
    /// The factor (>= 1) by which the burn's adequacy test widened its sigmas: the position
    /// residual inside the burn against the fit's noise (see the analysis' `adequacy`); 1
    /// when the burn fits as well as the rest of the arc.
    pub sigma_scale: f64,
    /// The p-value of that adequacy test (None: not tested).
    pub adequacy_p_value: Option<f64>,
    /// The covariance of a joint fit of the acceleration and the edges made elsewhere (the
    /// analysis' local window), when the edges were held here.
    #[serde(skip)]
    pub joint_covariance: Option<nalgebra::Matrix5<f64>>,
    /// Whether each edge was estimated (false: held, e.g. at a segment end).
    pub start_fitted: bool,
    pub stop_fitted: bool,
    /// The burn's effect on the positions, km: the RMS per coordinate, over its segment's
    /// samples, of the part of its position signature that no other parameter absorbs,
    /// sqrt(a^T C_aa^-1 a / n) with C_aa the acceleration block of the unscaled inverse
    /// normal matrix (exact for the linearised fit; generic mode: 1/2 |a| T^2, the
    /// displacement over the burn itself).
    pub effect_rms_km: f64,
    /// The input's noise floor, km ([`crate::fit::NoiseFloor`]): a burn whose effect is
    /// below it is not significant, whatever its statistic.
    pub floor_km: f64,
    /// Whether the fit that estimated the edges met its convergence test (false: its
    /// iterations ran out and the last iterate stands, see
    /// [`BatchSettings::accept_unconverged`]).
    pub edges_converged: bool,
}

/// An empirical force as estimated.
#[derive(Debug, Clone, Serialize)]
pub struct EmpiricalEstimate {
    pub model: Empirical,
    pub values: Vec<f64>,
    pub sigmas: Vec<f64>,
}

/// The result of a batch fit.
#[derive(Debug, Clone)]
pub struct BatchSolution {
    /// Per segment, the estimated initial state and burns.
    pub x0: Vec<Vector6<f64>>,
    pub burns: Vec<Vec<BurnEstimate>>,
    pub empirical: Vec<EmpiricalEstimate>,
    pub segments: Vec<(usize, usize)>,
    /// Sum of squared position residuals, km^2, over `observations` scalar observations.
    pub sse_km2: f64,
    pub observations: usize,
    pub parameters: usize,
    /// A-posteriori sigma of unit weight, km per coordinate: sqrt(sse / (observations -
    /// parameters)), and never below the input's noise floor (`floor_km`).
    pub sigma_post_km: f64,
    pub iterations: usize,
    /// Whether the convergence test was met (see [`BatchSettings::accept_unconverged`]).
    pub converged: bool,
    /// Per sample of the covered range: fitted position, velocity, known acceleration, the
    /// hidden (burns plus empirical) acceleration and its 1-sigma per inertial axis, and the
    /// jerk of the total model.
    pub r: Vec<Vector3<f64>>,
    pub v: Vec<Vector3<f64>>,
    pub a_known: Vec<Vector3<f64>>,
    pub a_hidden: Vec<Vector3<f64>>,
    pub sigma_hidden: Vec<Vector3<f64>>,
    pub jerk: Vec<Vector3<f64>>,
    /// Index of the burn active at each sample, as (segment, burn).
    pub active_burn: Vec<Option<(usize, usize)>>,
}

struct Rhs<'a> {
    known: &'a Dynamics,
    epoch: Epoch,
    burns: Vec<Burn>,
    active: Vec<bool>,
    empirical: &'a [(Empirical, Vec<f64>)],
    /// Number of linear parameter columns: 3 per burn, the empirical ones, then 3 per power
    /// of the local polynomial basis.
    lin: usize,
    /// Powers of the polynomial basis ([`local_sensitivities`]): columns for accelerations
    /// (t / [`POWER_UNIT_S`])^k along the RTN axes, k < `powers`, with no value (0 in fits).
    powers: usize,
    j2: crate::dynamics::gravity::Zonal,
    /// Per known model: whether its gradient is J2's alone ([`Rhs::gradient`]).
    j2_only: Vec<bool>,
}

impl Rhs<'_> {
    /// Known and hidden acceleration; the basis columns of the linear parameters appended to
    /// `basis`.
    fn evaluate(
        &self,
        ctx: &StateContext,
        basis: &mut Vec<Vector3<f64>>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let known = self.known.acceleration(ctx);
        let mut hidden = Vector3::zeros();
        for (b, on) in self.burns.iter().zip(&self.active) {
            let m = b.frame.axes(&ctx.r, &ctx.v);
            let flow = b.mass_flow_per_s.is_some();
            match (on, m) {
                (true, Some(m)) => {
                    let g = b.growth(ctx.t_s);
                    let a = m * Vector3::from(b.accel_km_s2);
                    hidden += a * g;
                    basis.extend((0..3).map(|k| m.column(k) * g));
                    if flow {
                        // d/d beta of a0 / (1 - beta tau) = a0 tau g^2.
                        basis.push(a * ((ctx.t_s - b.start_s).max(0.0) * g * g));
                    }
                }
                _ => basis.extend(std::iter::repeat_n(Vector3::zeros(), 3 + usize::from(flow))),
            }
        }
        for (model, values) in self.empirical {
            let at = basis.len();
            model.basis(ctx, basis);
            for (k, p) in values.iter().enumerate() {
                hidden += basis[at + k] * *p;
            }
        }
        if self.powers > 0 {
            let m = rtn(&ctx.r, &ctx.v).unwrap_or_else(Matrix3::zeros);
            let u = ctx.t_s / POWER_UNIT_S;
            let mut w = 1.0;
            for _ in 0..self.powers {
                basis.extend((0..3).map(|k| m.column(k) * w));
                w *= u;
            }
        }
        (known, hidden)
    }

    /// The gravity gradient of the variational equations: every model's own partials, except
    /// that a degree-n field or zonal model contributes the J2 gradient only, in closed form
    /// (its finite-difference partials would cost 6 to 12 evaluations of the model per step).
    /// The residuals use the full model, so Gauss-Newton converges to the same minimum; the
    /// neglected tesseral and higher zonal gradients (1e-3 of J2's) slow convergence and
    /// change the covariance by about as much.
    fn gradient(&self, ctx: &StateContext) -> (Matrix3<f64>, Matrix3<f64>) {
        let (mut gr, mut gv) = (Matrix3::zeros(), Matrix3::zeros());
        for (m, j2_only) in self.known.models.iter().zip(&self.j2_only) {
            let (r, v) = if *j2_only {
                (self.j2.j2_gradient(&ctx.r), Matrix3::zeros())
            } else {
                m.partials(ctx)
            };
            gr += r;
            gv += v;
        }
        (gr, gv)
    }
}

impl Rhs<'_> {
    /// The known and hidden acceleration alone (no basis, no gradient): the right-hand side
    /// of [`StateOnly`].
    fn total_acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let mut a = self.known.acceleration(ctx);
        for (b, on) in self.burns.iter().zip(&self.active) {
            if *on && let Some(m) = b.frame.axes(&ctx.r, &ctx.v) {
                a += m * Vector3::from(b.accel_km_s2) * b.growth(ctx.t_s);
            }
        }
        crate::dynamics::propagate::with_basis(|basis| {
            for (model, values) in self.empirical {
                if values.iter().all(|p| *p == 0.0) {
                    continue;
                }
                basis.clear();
                model.basis(ctx, basis);
                for (k, p) in values.iter().enumerate() {
                    a += basis[k] * *p;
                }
            }
        });
        a
    }
}

/// The state (r, v) alone under [`Rhs::total_acceleration`]: the residual of a trial step
/// costs one acceleration per stage, not the variational equations'.
struct StateOnly<'a, 'b>(&'a Rhs<'b>);

impl differential_equations::ode::ODE<f64, [f64; 6]> for StateOnly<'_, '_> {
    fn diff(&self, t: f64, y: &[f64; 6], d: &mut [f64; 6]) {
        let ctx = StateContext::from_state(self.0.epoch, t, y, VARIATIONAL_MASS_KG);
        let a = self.0.total_acceleration(&ctx);
        *d = [y[3], y[4], y[5], a.x, a.y, a.z];
    }
}

/// The batch's variational equations: the known and hidden accelerations, the gradient of
/// [`Rhs::gradient`] and the basis columns of the linear parameters (3 per burn, then the
/// empirical ones), integrated by the one propagator.
impl Variational for Rhs<'_> {
    fn parameters(&self) -> usize {
        self.lin
    }

    fn context(&self, t_s: f64, x: &[f64]) -> StateContext {
        StateContext::from_state(self.epoch, t_s, x, VARIATIONAL_MASS_KG)
    }

    fn evaluate(
        &self,
        ctx: &StateContext,
        basis: &mut Vec<Vector3<f64>>,
    ) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
        // The inherent `Rhs::evaluate` (known, hidden; basis appended), not this trait method.
        let (known, hidden) = Rhs::evaluate(self, ctx, basis);
        let (gr, gv) = self.gradient(ctx);
        (known + hidden, gr, gv)
    }
}

impl<'a> Rhs<'a> {
    fn new(
        known: &'a Dynamics,
        epoch: Epoch,
        burns: &[Burn],
        empirical: &'a [(Empirical, Vec<f64>)],
        lin: usize,
        powers: usize,
    ) -> Self {
        Rhs {
            known,
            epoch,
            burns: burns.to_vec(),
            active: vec![false; burns.len()],
            empirical,
            lin,
            powers,
            j2: crate::dynamics::gravity::Zonal::new(2),
            j2_only: known
                .models
                .iter()
                .map(|m| {
                    let name = m.name();
                    name.starts_with("field:") || name.starts_with("zonal:")
                })
                .collect(),
        }
    }

    /// Marks the burns active on (a, b), an interval between edges.
    fn set_active(&mut self, a: f64, b: f64) {
        let mid = 0.5 * (a + b);
        for (on, burn) in self.active.iter_mut().zip(&self.burns) {
            *on = mid >= burn.start_s && mid < burn.stop_s;
        }
    }

    /// The edges of the burns inside (0, `t_end`), in order: (time, burn, 0 start / 1 stop).
    fn edges(&self, t_end: f64) -> Vec<(f64, usize, usize)> {
        let mut edges: Vec<(f64, usize, usize)> = Vec::new();
        for (b, burn) in self.burns.iter().enumerate() {
            for (k, te) in [burn.start_s, burn.stop_s].into_iter().enumerate() {
                if te > 0.0 && te < t_end {
                    edges.push((te, b, k));
                }
            }
        }
        edges.sort_by(|a, b| a.0.total_cmp(&b.0));
        edges
    }
}

/// States of one segment at its samples, and its burns' edge vectors.
#[derive(Debug)]
struct Propagation {
    /// Per sample: the state.
    states: Vec<Vector6<f64>>,
    /// Per burn: the edge vectors w = Phi(t_edge)^-1 [0; a_burn] for start and stop (None
    /// when the edge lies outside the segment).
    edges: Vec<[Option<Vector6<f64>>; 2]>,
}

/// The states at `times` (from `epoch`) and the edge vectors, with the sensitivities
/// handed to `sink` sample by sample (not stored: 6 x (6 + lin) per sample was the batch
/// fit's peak heap): `sink(k, y, edges)` gets sample `k`'s integration state, the state then
/// [Phi | S] row-major (`y[6 + row * (6 + lin) + column]`), and the edge vectors of the
/// edges passed so far.
#[allow(clippy::too_many_arguments)]
fn propagate(
    known: &Dynamics,
    epoch: Epoch,
    x0: &Vector6<f64>,
    times: &[f64],
    burns: &[Burn],
    empirical: &[(Empirical, Vec<f64>)],
    powers: usize,
    object: &str,
    settings: &IntegratorSettings,
    mut sink: impl FnMut(usize, &[f64], &[[Option<Vector6<f64>>; 2]]),
) -> Result<Propagation, InverseError> {
    let t_end = *times.last().expect("non-empty segment");
    let settings = &bounded_steps(settings, t_end);
    let mut integrator = Integrator::new(settings).map_err(|source| InverseError::Integration {
        object: object.to_string(),
        t_s: 0.0,
        source,
    })?;
    let lin = burns.iter().map(burn_columns).sum::<usize>()
        + empirical.iter().map(|(m, _)| m.count()).sum::<usize>()
        + 3 * powers;
    let cols = 6 + lin;
    let mut y = vec![0.0; 6 + 6 * cols];
    y[..6].copy_from_slice(x0.as_slice());
    for i in 0..6 {
        y[6 + i * cols + i] = 1.0;
    }
    let mut rhs = Rhs::new(known, epoch, burns, empirical, lin, powers);
    // Events: sample times and burn edges, in order.
    let edges = rhs.edges(t_end);
    let mut out = Propagation {
        states: Vec::with_capacity(times.len()),
        edges: vec![[None, None]; burns.len()],
    };
    // From edge to edge in the integrator's own steps, the samples inside by its dense output;
    // a sample at an edge is taken before the burn switches (the state is continuous there).
    let mut t = 0.0;
    let mut next = 0;
    let boundaries = edges
        .iter()
        .map(|x| (x.0, Some((x.1, x.2))))
        .chain(std::iter::once((t_end, None)));
    for (tb, edge) in boundaries {
        let k = next + times[next..].partition_point(|x| *x <= tb);
        rhs.set_active(t, tb);
        y = integrator
            .advance_sampled(
                &VariationalEquations(&rhs),
                t,
                tb,
                y,
                &times[next..k],
                |_, y| {
                    sink(out.states.len(), y, &out.edges);
                    out.states.push(Vector6::from_row_slice(&y[..6]));
                },
            )
            .map_err(|source| InverseError::Integration {
                object: object.to_string(),
                t_s: tb,
                source,
            })?;
        next = k;
        t = tb;
        let Some((b, k)) = edge else { continue };
        let x = Vector6::from_row_slice(&y[..6]);
        let phi = Matrix6::from_fn(|i, j| y[6 + i * cols + j]);
        let a = burns[b].accel_at(
            tb,
            &Vector3::new(x[0], x[1], x[2]),
            &Vector3::new(x[3], x[4], x[5]),
        );
        let kick = Vector6::new(0.0, 0.0, 0.0, a.x, a.y, a.z);
        let w = phi.lu().solve(&kick).ok_or(InverseError::Singular {
            object: object.to_string(),
            quantity: format!("state-transition matrix at the burn edge t = {tb} s"),
        })?;
        out.edges[b][k] = Some(w);
    }
    Ok(out)
}

/// Accepted steps per largest step of the span that a batch propagation may take
/// ([`bounded_steps`]).
const STEPS_PER_MAX_STEP: f64 = 200.0;

/// `settings` with its step count bounded for a propagation over `span_s`: at most
/// [`STEPS_PER_MAX_STEP`] times the steps of the span at the largest step, and 10,000 more
/// (a LEO at rtol 1e-12 steps about 30 s against the batch's 300-s largest step: 20 times
/// margin). A trial point that needs more has gone astray (into the Earth, or a burn of
/// unbounded acceleration): its propagation ends with an error, which the fit takes for a
/// rejected step, instead of crawling on for up to `max_steps` (20 million by default,
/// minutes of the whole field off the path).
fn bounded_steps(settings: &IntegratorSettings, span_s: f64) -> IntegratorSettings {
    let bound = STEPS_PER_MAX_STEP * (span_s.abs() / settings.max_step_s).ceil() + 10_000.0;
    IntegratorSettings {
        max_steps: settings.max_steps.min(bound as usize),
        ..*settings
    }
}

/// The positions of one segment at its samples (`times` from the segment's start) under
/// the known model, the burns and the empirical forces: [`propagate`] without the
/// sensitivities.
#[allow(clippy::too_many_arguments)]
fn propagate_positions(
    known: &Dynamics,
    epoch: Epoch,
    x0: &Vector6<f64>,
    times: &[f64],
    burns: &[Burn],
    empirical: &[(Empirical, Vec<f64>)],
    object: &str,
    settings: &IntegratorSettings,
) -> Result<Vec<Vector3<f64>>, InverseError> {
    let failed = |t_s: f64| {
        move |source| InverseError::Integration {
            object: object.to_string(),
            t_s,
            source,
        }
    };
    let t_end = *times.last().expect("non-empty segment");
    let settings = &bounded_steps(settings, t_end);
    let mut integrator = Integrator::new(settings).map_err(failed(0.0))?;
    let mut rhs = Rhs::new(known, epoch, burns, empirical, 0, 0);
    let edges = rhs.edges(t_end);
    let mut out = Vec::with_capacity(times.len());
    let mut y: [f64; 6] = [x0[0], x0[1], x0[2], x0[3], x0[4], x0[5]];
    let (mut t, mut next) = (0.0, 0);
    for tb in edges.iter().map(|x| x.0).chain(std::iter::once(t_end)) {
        let k = next + times[next..].partition_point(|x| *x <= tb);
        rhs.set_active(t, tb);
        y = integrator
            .advance_sampled(&StateOnly(&rhs), t, tb, y, &times[next..k], |_, y| {
                out.push(Vector3::new(y[0], y[1], y[2]))
            })
            .map_err(failed(tb))?;
        (t, next) = (tb, k);
    }
    Ok(out)
}

/// The residual sum of squares, km^2, at the current values: [`assemble`]'s without its
/// normal equations.
fn residual_sse(
    e: &Ephemeris,
    known: &Dynamics,
    segments: &[Segment],
    seg_x0: &[Vector6<f64>],
    seg_burns: &[Vec<Burn>],
    emp: &[(Empirical, Vec<f64>)],
    integrator: &IntegratorSettings,
) -> Result<f64, InverseError> {
    use rayon::prelude::*;
    // The segments are independent: in parallel, summed in their order.
    let per_segment: Vec<f64> = segments
        .par_iter()
        .enumerate()
        .map(|(s, seg)| {
            let (times, rel_burns) = segment_times(e, seg, &seg_burns[s]);
            let positions = propagate_positions(
                known,
                e.epoch(seg.start),
                &seg_x0[s],
                &times,
                &rel_burns,
                emp,
                &e.object,
                integrator,
            )?;
            Ok(positions
                .iter()
                .zip(&e.positions[seg.start..seg.end])
                .map(|(p, o)| (o - p).norm_squared())
                .sum::<f64>())
        })
        .collect::<Result<_, InverseError>>()?;
    Ok(per_segment.iter().sum())
}

/// A segment's sample times and its burns' edges, s from its first sample.
fn segment_times(e: &Ephemeris, seg: &Segment, burns: &[Burn]) -> (Vec<f64>, Vec<Burn>) {
    let t_seg = e.t_s(seg.start);
    let times = (seg.start..seg.end).map(|i| e.t_s(i) - t_seg).collect();
    let rel = burns
        .iter()
        .map(|b| Burn {
            start_s: b.start_s - t_seg,
            stop_s: b.stop_s - t_seg,
            ..*b
        })
        .collect();
    (times, rel)
}

/// The linear columns of a burn: its 3 acceleration components, and its mass flow when
/// estimated.
fn burn_columns(b: &Burn) -> usize {
    3 + usize::from(b.mass_flow_per_s.is_some())
}

/// Layout of one segment's parameters in the global vector.
#[derive(Debug, Clone)]
struct Layout {
    x0: usize,
    /// Per burn: index of its 3 acceleration columns and of its edge columns (if fitted).
    burns: Vec<(usize, Option<usize>, Option<usize>)>,
    /// Per burn: index of its mass-flow column (if estimated).
    flows: Vec<Option<usize>>,
}

/// The parameters' layout of each segment, and the count of the segments' parameters (the
/// empirical ones follow): the state, then per burn its 3 accelerations, its edges when
/// `fit_edges` and they lie inside the segment, and its mass flow when estimated.
fn layouts(
    e: &Ephemeris,
    segments: &[Segment],
    seg_burns: &[Vec<Burn>],
    fit_edges: bool,
) -> (Vec<Layout>, usize) {
    let mut layouts = Vec::with_capacity(segments.len());
    let mut n = 0;
    for (s, seg) in segments.iter().enumerate() {
        let (t0, t1) = (e.t_s(seg.start), e.t_s(seg.end - 1));
        let x0 = n;
        n += 6;
        let mut burns = Vec::new();
        let mut flows = Vec::new();
        for b in &seg_burns[s] {
            let a = n;
            n += 3;
            let start = (fit_edges && b.start_s > t0).then(|| {
                n += 1;
                n - 1
            });
            let stop = (fit_edges && b.stop_s < t1).then(|| {
                n += 1;
                n - 1
            });
            burns.push((a, start, stop));
            flows.push(b.mass_flow_per_s.map(|_| {
                n += 1;
                n - 1
            }));
        }
        layouts.push(Layout { x0, burns, flows });
    }
    (layouts, n)
}

/// The batch linearised at a point: the normal equations J^T J and J^T r of every segment's
/// parameters (burn edges held) and of the given empirical models' at their given values, and
/// the residual sum of squares there. A fit of any subset of the models' columns, one
/// Gauss-Newton step from the point, is then linear algebra ([`Linearisation::solve`]).
#[derive(Debug, Clone)]
pub struct Linearisation {
    pub normal: DMatrix<f64>,
    pub rhs: DVector<f64>,
    /// km^2, at the point.
    pub sse_km2: f64,
    pub observations: usize,
    /// The segments' parameters, columns 0..segment_parameters.
    pub segment_parameters: usize,
    /// Per model, its first column (its columns follow, [`Empirical::count`]) and its value
    /// at the point.
    pub models: Vec<(Empirical, usize, Vec<f64>)>,
    /// The input's noise floor, km ([`crate::fit::NoiseFloor`]).
    pub floor_km: f64,
    /// The point: the segments (initial states and burns), their columns, and the shortest
    /// burn (which bounds a mass flow's step, as in [`fit`]).
    point: Vec<Segment>,
    layouts: Vec<Layout>,
    min_burn_s: f64,
}

/// A linear fit of a subset of a [`Linearisation`]'s models.
#[derive(Debug, Clone)]
pub struct LinearFit {
    /// The residual sum of squares after the step, km^2: SSE - b^T dx.
    pub sse_km2: f64,
    pub observations: usize,
    /// Parameters of the subset fit (the segments' and the models').
    pub parameters: usize,
    pub floor_km: f64,
    /// The models' values after the step and their 1-sigma (a-posteriori variance, never
    /// below the floor's).
    pub empirical: Vec<EmpiricalEstimate>,
    /// The segments after the step (their initial states and burns' accelerations and mass
    /// flows moved with the models): where a full fit of the subset starts ([`fit_from`]).
    pub segments: Vec<Segment>,
}

impl LinearFit {
    /// The models' values after the step, as [`fit_from`] takes them.
    pub fn values(&self) -> Vec<(Empirical, Vec<f64>)> {
        self.empirical
            .iter()
            .map(|x| (x.model, x.values.clone()))
            .collect()
    }
}

/// Linearises the batch at `segments`' states and burns (edges held) with `models` at their
/// values ([`Linearisation`]).
pub fn linearise(
    e: &Ephemeris,
    known: &Dynamics,
    segments: &[Segment],
    models: &[(Empirical, Vec<f64>)],
    settings: &BatchSettings,
) -> Result<Linearisation, InverseError> {
    let seg_x0: Vec<Vector6<f64>> = segments.iter().map(|s| s.x0).collect();
    let seg_burns: Vec<Vec<Burn>> = segments.iter().map(|s| s.burns.clone()).collect();
    let (layouts, segment_parameters) = layouts(e, segments, &seg_burns, false);
    let mut n = segment_parameters;
    let mut columns = Vec::with_capacity(models.len());
    for (m, values) in models {
        columns.push((*m, n, values.clone()));
        n += m.count();
    }
    let observations: usize = segments.iter().map(|s| 3 * (s.end - s.start)).sum();
    let (normal, rhs, sse, _) = assemble(
        e,
        known,
        segments,
        &seg_x0,
        &seg_burns,
        models,
        &layouts,
        n,
        segment_parameters,
        &settings.integrator,
        None,
    )?;
    Ok(Linearisation {
        normal,
        rhs,
        sse_km2: sse,
        observations,
        segment_parameters,
        models: columns,
        floor_km: crate::fit::noise_floor(e).position_km,
        point: segments.to_vec(),
        layouts,
        min_burn_s: settings.min_burn_s,
    })
}

impl Linearisation {
    /// The Gauss-Newton step of the segments' parameters and of `chosen` models (the others
    /// held at their values), solved by Cholesky with column scaling. `None` when the
    /// subset's normal matrix is singular (a parameter without sensitivity, or columns the
    /// data do not separate), or when there are no more observations than parameters.
    pub fn solve(&self, chosen: &[Empirical]) -> Option<LinearFit> {
        let mut index: Vec<usize> = (0..self.segment_parameters).collect();
        let mut picked = Vec::with_capacity(chosen.len());
        for c in chosen {
            let (m, at, values) = self.models.iter().find(|(m, _, _)| m == c)?;
            picked.push((*m, index.len(), values));
            index.extend(*at..at + m.count());
        }
        let p = index.len();
        if self.observations <= p {
            return None;
        }
        let scale: Vec<f64> = index
            .iter()
            .map(|&i| {
                let d = self.normal[(i, i)];
                if d > 0.0 { 1.0 / d.sqrt() } else { 0.0 }
            })
            .collect();
        if scale.contains(&0.0) {
            return None;
        }
        let scaled = DMatrix::from_fn(p, p, |i, j| {
            self.normal[(index[i], index[j])] * scale[i] * scale[j]
        });
        let g = DVector::from_fn(p, |i, _| self.rhs[index[i]] * scale[i]);
        let chol = scaled.cholesky()?;
        let z = chol.solve(&g);
        let dx = DVector::from_fn(p, |i, _| z[i] * scale[i]);
        let b = DVector::from_fn(p, |i, _| self.rhs[index[i]]);
        let sse = (self.sse_km2 - b.dot(&dx)).max(0.0);
        let variance = (sse / (self.observations - p) as f64).max(self.floor_km * self.floor_km);
        let inverse = chol.inverse();
        // The segments' parameters after the step (columns 0..segment_parameters, first in
        // `index`, so `dx` is indexed as the layouts), as a fit moves them with the edges
        // held.
        let segments = self
            .point
            .iter()
            .zip(&self.layouts)
            .map(|(seg, lay)| {
                let mut seg = seg.clone();
                step_linear(&mut seg.x0, &mut seg.burns, lay, &dx, self.min_burn_s);
                seg
            })
            .collect();
        let empirical = picked
            .iter()
            .map(|(m, first, values)| EmpiricalEstimate {
                model: *m,
                values: (0..m.count()).map(|k| values[k] + dx[first + k]).collect(),
                sigmas: (0..m.count())
                    .map(|k| {
                        let i = first + k;
                        (inverse[(i, i)].max(0.0) * variance).sqrt() * scale[i]
                    })
                    .collect(),
            })
            .collect();
        Some(LinearFit {
            sse_km2: sse,
            observations: self.observations,
            parameters: p,
            floor_km: self.floor_km,
            empirical,
            segments,
        })
    }
}

/// The residual's relative change below which the batch iterations end (see [`fit`]).
const STALL: f64 = 1e-5;

/// Fits the batch. `e` must be inertial and Earth-centred; `segments` must tile a
/// contiguous range of samples in order; `empirical` lists the shared models (with first
/// guesses, usually zero).
pub fn fit(
    e: &Ephemeris,
    known: &Dynamics,
    segments: &[Segment],
    empirical: &[Empirical],
    settings: &BatchSettings,
) -> Result<BatchSolution, InverseError> {
    fit_with(e, known, segments, empirical, settings, None)
}

/// [`fit`], taking the segment evaluations `memo` holds (and recording its own there): the
/// memo must be one kept for `e` and `known` alone.
pub(crate) fn fit_with(
    e: &Ephemeris,
    known: &Dynamics,
    segments: &[Segment],
    empirical: &[Empirical],
    settings: &BatchSettings,
    memo: Option<&SegmentMemo>,
) -> Result<BatchSolution, InverseError> {
    let zero: Vec<(Empirical, Vec<f64>)> = empirical
        .iter()
        .map(|m| (*m, vec![0.0; m.count()]))
        .collect();
    fit_from(e, known, segments, &zero, settings, memo)
}

/// [`fit_with`] from the models' values given (one per model's parameter).
pub(crate) fn fit_from(
    e: &Ephemeris,
    known: &Dynamics,
    segments: &[Segment],
    models: &[(Empirical, Vec<f64>)],
    settings: &BatchSettings,
    memo: Option<&SegmentMemo>,
) -> Result<BatchSolution, InverseError> {
    let object = e.object.as_str();
    // A burn without a first guess of its acceleration gives its edges and its mass flow no
    // sensitivity: estimate the accelerations with the edges held and no mass flow first.
    if segments
        .iter()
        .flat_map(|s| &s.burns)
        .any(|b| b.accel_km_s2 == [0.0; 3] && (settings.fit_edges || b.mass_flow_per_s.is_some()))
    {
        let constant: Vec<Segment> = segments
            .iter()
            .map(|seg| Segment {
                burns: seg
                    .burns
                    .iter()
                    .map(|b| Burn {
                        mass_flow_per_s: None,
                        ..*b
                    })
                    .collect(),
                ..seg.clone()
            })
            .collect();
        let held = fit_from(
            e,
            known,
            &constant,
            models,
            &BatchSettings {
                fit_edges: false,
                ..settings.clone()
            },
            memo,
        )?;
        let seeded: Vec<Segment> = segments
            .iter()
            .enumerate()
            .map(|(s, seg)| Segment {
                x0: held.x0[s],
                burns: held.burns[s]
                    .iter()
                    .zip(&seg.burns)
                    .map(|(b, original)| Burn {
                        mass_flow_per_s: original.mass_flow_per_s,
                        ..b.burn
                    })
                    .collect(),
                ..seg.clone()
            })
            .collect();
        return fit_from(e, known, &seeded, models, settings, memo);
    }
    let mut seg_x0: Vec<Vector6<f64>> = segments.iter().map(|s| s.x0).collect();
    let mut seg_burns: Vec<Vec<Burn>> = segments.iter().map(|s| s.burns.clone()).collect();
    debug_assert!(models.iter().all(|(m, v)| v.len() == m.count()));
    let mut emp: Vec<(Empirical, Vec<f64>)> = models.to_vec();
    let (layouts, mut n) = layouts(e, segments, &seg_burns, settings.fit_edges);
    let emp_at = n;
    n += emp.iter().map(|(m, _)| m.count()).sum::<usize>();
    let observations: usize = segments.iter().map(|s| 3 * (s.end - s.start)).sum();
    if observations <= n {
        return Err(InverseError::TooFewSamples {
            object: object.to_string(),
            observations,
            parameters: n,
        });
    }
    // Noise-free input leaves residuals at the integrator's level, which are not white noise:
    // the variance of unit weight is never taken below the input's floor.
    let floor_km = crate::fit::noise_floor(e).position_km;
    let mut iterations = 0;
    let mut small_step = false;
    let mut last_step = (f64::NAN, f64::NAN);
    // Step control: a step that raises the residual (or whose orbit cannot be integrated) is
    // halved from the last accepted point, at most 12 times.
    type Point = (
        Vec<Vector6<f64>>,
        Vec<Vec<Burn>>,
        Vec<(Empirical, Vec<f64>)>,
    );
    // The accepted point, its SSE, and the step from it with the change of coordinates it
    // was solved in (see `delta_v_jacobian`).
    type Step = (DVector<f64>, Option<DMatrix<f64>>);
    let mut accepted: Option<(Point, f64, Step)> = None;
    let mut halvings = 0;
    let mut fraction = 1.0;
    let mut accepted_sse: Option<f64> = None;
    // Whether the last full Gauss-Newton step was accepted (see `direct` below).
    let mut full_steps_hold = true;
    let (cov_unit, sse, props) = loop {
        // A trial step is judged on its residual alone (the state without its
        // sensitivities, about half the cost of a propagation with them); the normal
        // equations are formed where it is accepted. In a fit of several segments (an arc,
        // not an edge search's window), while full steps are being accepted, the trial
        // would only repeat the propagation that forms them: the step is then evaluated
        // with its normal equations at once and judged on their residual, like with like
        // (the accepted point's residual is that propagation's: the state-only one differs
        // from it by up to 3e-3 of the SSE on the ISS OEM at rtol 1e-12, more than the
        // decrements near the minimum). On the ISS OEM's 60-segment fits this halved the
        // batch's time. After a rejected full step, trials again. One-segment fits (the
        // edge searches' windows, and arcs of one segment) keep their trials: an edge
        // search's decisions near the minimum choose among near-equal edges and frames, and
        // on the ISS OEM the chosen frame changed with them (inertial to RTN, delta-V 0.4201
        // to 0.4191 m/s, against a sigma of 1e-4).
        let direct = full_steps_hold && halvings == 0 && segments.len() > 1;
        let is_worse = |sse: f64, prev: f64| sse > prev * (1.0 + 1e-9) + 1e-18;
        let worse = !direct
            && accepted.as_ref().is_some_and(|(_, prev, _)| {
                residual_sse(
                    e,
                    known,
                    segments,
                    &seg_x0,
                    &seg_burns,
                    &emp,
                    &settings.integrator,
                )
                .map_or(true, |sse| is_worse(sse, *prev))
            });
        let evaluated = (!worse).then(|| {
            assemble(
                e,
                known,
                segments,
                &seg_x0,
                &seg_burns,
                &emp,
                &layouts,
                n,
                emp_at,
                &settings.integrator,
                memo,
            )
        });
        let worse = worse
            || accepted
                .as_ref()
                .is_some_and(|(_, prev, _)| match &evaluated {
                    Some(Err(_)) => true,
                    Some(Ok((_, _, sse, _))) => direct && is_worse(*sse, *prev),
                    None => false,
                });
        if accepted.is_some() && halvings == 0 {
            full_steps_hold = !worse;
        }
        if worse {
            let (point, _, (dx, m)) = accepted.as_ref().expect("an accepted point");
            if halvings == 12 || small_step {
                // No fraction of the Gauss-Newton step lowers the residual, or a step already
                // within the convergence test (below 1 % of every sigma, or the residual
                // stalled) raises it: the accepted point is the minimum to working precision
                // (or a bound of an edge holds). Halving a converged step would only trade
                // rounding for propagations.
                (seg_x0, seg_burns, emp) = point.clone();
                small_step = true;
                accepted = None;
                continue;
            }
            halvings += 1;
            fraction *= 0.5;
            (seg_x0, seg_burns, emp) = point.clone();
            let dx = dx * fraction;
            apply_delta_v_step(
                e,
                segments,
                &layouts,
                emp_at,
                settings,
                &dx,
                m.as_ref(),
                &mut seg_x0,
                &mut seg_burns,
                &mut emp,
            );
            continue;
        }
        let (normal, rhs_vec, sse, props) = evaluated.expect("evaluated when not worse")?;
        halvings = 0;
        fraction = 1.0;
        // Column scaling, then Cholesky.
        let factor = |normal: &DMatrix<f64>| {
            let scale: Vec<f64> = (0..n)
                .map(|i| {
                    let d = normal[(i, i)];
                    if d > 0.0 { 1.0 / d.sqrt() } else { 0.0 }
                })
                .collect();
            if let Some(i) = scale.iter().position(|s| *s == 0.0) {
                return Err(InverseError::Singular {
                    object: object.to_string(),
                    quantity: format!(
                        "batch parameter {i} has no sensitivity (no data constrain it)"
                    ),
                });
            }
            let scaled = DMatrix::from_fn(n, n, |i, j| normal[(i, j)] * scale[i] * scale[j]);
            match scaled.cholesky() {
                Some(chol) => Ok((scale, chol)),
                None => Err(InverseError::Singular {
                    object: object.to_string(),
                    quantity: "batch normal matrix (parameters not separable by the data)".into(),
                }),
            }
        };
        // The unit covariance of the parameters from a column-scaled factor.
        // (Scaled in place: the parameters' matrices are the batch's largest allocations.)
        let covariance = |scale: &[f64], chol: &nalgebra::Cholesky<f64, nalgebra::Dyn>| {
            let mut inv = chol.inverse();
            for j in 0..n {
                for i in 0..n {
                    inv[(i, j)] *= scale[i] * scale[j];
                }
            }
            inv
        };
        let (scale0, chol0) = factor(&normal)?;
        let (scale, chol) = (&scale0, &chol0);
        // A fit that cannot reach the residual it is compared with stops: at the rate its
        // residual falls, or (edges free) by its linear model's minimum.
        let out_of_reach = |target: f64| {
            let g = DVector::from_fn(n, |i, _| rhs_vec[i] * scale[i]);
            sse - g.dot(&chol.solve(&g)) > ABANDON_PREDICTED * target
        };
        let abandoned = !small_step
            && (settings.abandon_above_km2.zip(accepted_sse).is_some_and(
                |(target, prev): (f64, f64)| {
                    let remaining = settings.max_iterations.saturating_sub(iterations) as f64;
                    sse - target > ABANDON_MARGIN * remaining * (prev - sse).max(0.0)
                },
            ) || (settings.fit_edges && settings.abandon_above_km2.is_some_and(out_of_reach)));
        if small_step || abandoned || iterations == settings.max_iterations {
            break (covariance(scale, chol), sse, props);
        }
        // The step is taken in the burns' delta-V coordinates when edges are free (see
        // `delta_v_jacobian`): the same least squares, a straighter valley.
        let m = delta_v_jacobian(&layouts, &seg_burns, n);
        // (Should the transformed matrix not factor, where the old one did, the step is
        // taken in the old coordinates.)
        let transformed = m.and_then(|m| {
            factor(&(m.transpose() * &normal * &m))
                .ok()
                .map(|f| (f, m.transpose() * &rhs_vec, m))
        });
        drop(normal);
        let ((scale, chol), rhs_vec, m) = match &transformed {
            Some(((scale, chol), rhs, m)) => ((scale, chol), rhs, Some(m)),
            None => ((scale, chol), &rhs_vec, None),
        };
        let g = DVector::from_fn(n, |i, _| rhs_vec[i] * scale[i]);
        let z = chol.solve(&g);
        let dx = DVector::from_fn(n, |i, _| z[i] * scale[i]);
        // Every correction below 1 % of its parameter's sigma also counts as converged (with
        // an imperfect known model the absolute tolerances may be unreachable); so does a
        // step whose predicted fall of the residual (g . z = rhs . dx, the Gauss-Newton
        // model's) is below 1e-4 n of the variance of unit weight, i.e. a step of 1 % of a
        // sigma per parameter on average (the same test on the whole step, in the units of
        // the sigmas, independent of the number of observations): at the minimum to working
        // precision every fraction of such a step can raise the residual by rounding, and
        // halving it twelve times cost the ISS edge fits a third of their propagations.
        let var_post = (sse / (observations - n) as f64).max(floor_km * floor_km);
        let inv = inverse_diagonal(chol);
        let each_below =
            (0..n).all(|i| dx[i].abs() <= 0.01 * (inv[i] * var_post).sqrt() * scale[i]);
        let below_sigma = each_below || g.dot(&z) <= 1e-4 * n as f64 * var_post;
        if each_below {
            // Converged at the point just evaluated: its step is below 1 % of every sigma,
            // so the solution is this point, with its normal equations and per-sample
            // states, not the point a step further that another propagation would only
            // confirm (it cost every fit one propagation in three or four on the ISS OEM).
            // A step as small only on average (which bounds a parameter's share by 1 % of
            // its sigma times sqrt(n)) is still taken, and the fit ends after it.
            small_step = true;
            break (covariance(&scale0, &chol0), sse, props);
        }
        iterations += 1;
        accepted = Some((
            (seg_x0.clone(), seg_burns.clone(), emp.clone()),
            sse,
            (dx.clone(), m.cloned()),
        ));
        let (max_pos, max_edge) = apply_delta_v_step(
            e,
            segments,
            &layouts,
            emp_at,
            settings,
            &dx,
            m,
            &mut seg_x0,
            &mut seg_burns,
            &mut emp,
        );
        // The residual no longer falls (relative change below 1e-5) also ends the iterations:
        // with model errors the last fractions of a sigma cost many slow steps.
        let stalled = accepted_sse.is_some_and(|p: f64| (p - sse).abs() <= STALL * sse);
        accepted_sse = Some(sse);
        last_step = (max_pos, max_edge);
        small_step = below_sigma
            || stalled
            || (max_pos < settings.tolerance_km && max_edge < settings.edge_tolerance_s);
    };
    if !small_step && !settings.accept_unconverged {
        return Err(InverseError::NotConverged {
            object: object.to_string(),
            iterations,
            rms_km: (sse / observations as f64).sqrt(),
            position_km: last_step.0,
            edge_s: last_step.1,
        });
    }
    let dof = (observations - n) as f64;
    let var_post = (sse / dof).max(floor_km * floor_km);
    let sigma_post_km = var_post.sqrt();
    // The burns' own blocks of the unit covariance (their position signatures, below), then
    // the covariance scaled in place (no second n x n matrix beside it).
    let unit_blocks: Vec<Vec<DMatrix<f64>>> = layouts
        .iter()
        .map(|lay| {
            lay.burns
                .iter()
                .map(|(a, _, _)| cov_unit.view((*a, *a), (3, 3)).into_owned())
                .collect()
        })
        .collect();
    let mut cov = cov_unit;
    cov *= var_post;
    // Per-sample outputs.
    let total: usize = segments.iter().map(|s| s.end - s.start).sum();
    let mut sol = BatchSolution {
        x0: seg_x0.clone(),
        burns: Vec::new(),
        empirical: Vec::new(),
        segments: segments.iter().map(|s| (s.start, s.end)).collect(),
        sse_km2: sse,
        observations,
        parameters: n,
        sigma_post_km,
        iterations,
        converged: small_step,
        r: Vec::with_capacity(total),
        v: Vec::with_capacity(total),
        a_known: Vec::with_capacity(total),
        a_hidden: Vec::with_capacity(total),
        sigma_hidden: Vec::with_capacity(total),
        jerk: Vec::with_capacity(total),
        active_burn: Vec::with_capacity(total),
    };
    let mut at = emp_at;
    for (m, values) in &emp {
        let sig = (0..m.count())
            .map(|k| cov[(at + k, at + k)].sqrt())
            .collect();
        sol.empirical.push(EmpiricalEstimate {
            model: *m,
            values: values.clone(),
            sigmas: sig,
        });
        at += m.count();
    }
    for (s, lay) in layouts.iter().enumerate() {
        let mut list = Vec::new();
        for (b, (a, start, stop)) in lay.burns.iter().enumerate() {
            let idx: [Option<usize>; 5] = [Some(*a), Some(a + 1), Some(a + 2), *start, *stop];
            let c5 = nalgebra::Matrix5::from_fn(|i, j| match (idx[i], idx[j]) {
                (Some(p), Some(q)) => cov[(p, q)],
                _ => 0.0,
            });
            // The burn's own position signature, beyond what the other parameters absorb.
            let block = unit_blocks[s][b].clone();
            let acc = DVector::from_column_slice(&seg_burns[s][b].accel_km_s2);
            let energy = block
                .cholesky()
                .map(|c| acc.dot(&c.solve(&acc)))
                .unwrap_or(0.0);
            let samples = (segments[s].end - segments[s].start) as f64;
            let flow = lay.flows[b].map(|c| cov[(c, c)].max(0.0).sqrt());
            list.push(BurnEstimate {
                sigma_mass_flow_per_s: flow,
                sigma_scale: 1.0,
                adequacy_p_value: None,
                effect_rms_km: (energy.max(0.0) / (3.0 * samples)).sqrt(),
                floor_km,
                edges_converged: small_step,
                burn: seg_burns[s][b],
                sigma_accel_km_s2: [c5[(0, 0)].sqrt(), c5[(1, 1)].sqrt(), c5[(2, 2)].sqrt()],
                sigma_start_s: c5[(3, 3)].sqrt(),
                sigma_stop_s: c5[(4, 4)].sqrt(),
                covariance: c5,
                joint_covariance: None,
                start_fitted: start.is_some(),
                stop_fitted: stop.is_some(),
            });
        }
        sol.burns.push(list);
    }
    for (s, (seg, p)) in segments.iter().zip(&props).enumerate() {
        let t_seg = e.t_s(seg.start);
        let lay = &layouts[s];
        for (k, x) in p.propagation.states.iter().enumerate() {
            let i = seg.start + k;
            let t = e.t_s(i);
            let r = Vector3::new(x[0], x[1], x[2]);
            let v = Vector3::new(x[3], x[4], x[5]);
            let ctx = StateContext {
                epoch: e.epoch(i),
                t_s: t - t_seg,
                r,
                v,
                mass_kg: 1000.0,
                arc_km: 0.0,
                angle_rad: 0.0,
            };
            let active = seg_burns[s]
                .iter()
                .position(|b| t >= b.start_s && t < b.stop_s);
            // Hidden acceleration and its linear sensitivity to the parameters.
            let mut hidden = Vector3::zeros();
            let mut cols: Vec<(usize, Vector3<f64>)> = Vec::new();
            if let Some(b) = active {
                let burn = &seg_burns[s][b];
                let g = burn.growth(t);
                hidden += burn.accel_at(t, &r, &v);
                if let Some(m) = burn.frame.axes(&r, &v) {
                    for k in 0..3 {
                        cols.push((lay.burns[b].0 + k, m.column(k) * g));
                    }
                    if let Some(c) = lay.flows[b] {
                        let a0 = m * Vector3::from(burn.accel_km_s2);
                        cols.push((c, a0 * ((t - burn.start_s) * g * g)));
                    }
                }
            }
            let mut basis = Vec::new();
            let mut at = emp_at;
            for (m, values) in &emp {
                basis.clear();
                m.basis(&ctx, &mut basis);
                for (k, p) in values.iter().enumerate() {
                    hidden += basis[k] * *p;
                    cols.push((at + k, basis[k]));
                }
                at += m.count();
            }
            let mut var = Vector3::zeros();
            for (ci, vi) in &cols {
                for (cj, vj) in &cols {
                    var += vi.component_mul(vj) * cov[(*ci, *cj)];
                }
            }
            let known_a = known.acceleration(&ctx);
            let (gr, gv) = known.partials(&ctx);
            sol.r.push(r);
            sol.v.push(v);
            sol.a_known.push(known_a);
            sol.a_hidden.push(hidden);
            sol.sigma_hidden.push(var.map(|x| x.max(0.0).sqrt()));
            sol.jerk.push(gr * v + gv * (known_a + hidden));
            sol.active_burn.push(active.map(|b| (s, b)));
        }
    }
    Ok(sol)
}

/// The largest move of a burn's edge in one Gauss-Newton step, s, for a burn of
/// `duration_s`: a quarter of the burn (at least `min_burn_s`), and at most
/// [`EDGE_STEP_S`] or a fifth of the burn, whichever is longer. A short burn's edges thus
/// move at most 120 s a step, as they always did; a long one's at most a fifth of it, so
/// that a burn growing to hours (a candidate of the known model's error on the ISS OEM,
/// which the arc's fit then drops) grows by a factor per step, not by 240 s: its local
/// fits took 35 to 50 steps of 120 s (with a fifth, the RTN fit of the reboost's second
/// window 24 instead of 35; the ISS OEM's analysis 12.8 s of CPU instead of 13.0, means
/// of 4 runs alternated), its reboost moved 0.03 s (sigma 1.5 s) and no simulated
/// fixture's figures moved; with a quarter on every burn its reboost's window chose RTN
/// over inertial axes and a start 8 s later.
pub(crate) fn edge_step_limit(duration_s: f64, min_burn_s: f64) -> f64 {
    (0.25 * duration_s)
        .max(min_burn_s)
        .min(EDGE_STEP_S.max(0.2 * duration_s))
}

/// The largest edge move of a step of a burn up to 600 s long ([`edge_step_limit`]), s.
const EDGE_STEP_S: f64 = 120.0;

/// Applies the step `dx` (indexed as `lay`) to one segment's linear parameters: its initial
/// state, its burns' accelerations and their mass flows (each a bounded least squares of
/// one parameter: a step past a bound stops on it, the quadratic's minimum over the
/// interval). Returns the norm of the position's correction, km.
fn step_linear(
    x0: &mut Vector6<f64>,
    burns: &mut [Burn],
    lay: &Layout,
    dx: &DVector<f64>,
    min_burn_s: f64,
) -> f64 {
    for k in 0..6 {
        x0[k] += dx[lay.x0 + k];
    }
    for (burn, ((a, _, _), flow)) in burns.iter_mut().zip(lay.burns.iter().zip(&lay.flows)) {
        for k in 0..3 {
            burn.accel_km_s2[k] += dx[a + k];
        }
        if let (Some(c), Some(beta)) = (flow, burn.mass_flow_per_s.as_mut()) {
            let most = MAX_MASS_FRACTION / (burn.stop_s - burn.start_s).max(min_burn_s);
            *beta = (*beta + dx[*c]).clamp(0.0, most);
        }
    }
    Vector3::new(dx[lay.x0], dx[lay.x0 + 1], dx[lay.x0 + 2]).norm()
}

/// Applies a Gauss-Newton step; edges move at most [`edge_step_limit`].
/// Returns the largest position correction (km) and edge move (s).
#[allow(clippy::too_many_arguments)]
fn apply_step(
    e: &Ephemeris,
    segments: &[Segment],
    layouts: &[Layout],
    emp_at: usize,
    settings: &BatchSettings,
    dx: &DVector<f64>,
    seg_x0: &mut [Vector6<f64>],
    seg_burns: &mut [Vec<Burn>],
    emp: &mut [(Empirical, Vec<f64>)],
) -> (f64, f64) {
    let mut max_pos: f64 = 0.0;
    let mut max_edge: f64 = 0.0;
    for (s, lay) in layouts.iter().enumerate() {
        let moved = step_linear(
            &mut seg_x0[s],
            &mut seg_burns[s],
            lay,
            dx,
            settings.min_burn_s,
        );
        max_pos = max_pos.max(moved);
        let (t0, t1) = (e.t_s(segments[s].start), e.t_s(segments[s].end - 1));
        for (b, (_, start, stop)) in lay.burns.iter().enumerate() {
            let burn = &mut seg_burns[s][b];
            let limit = edge_step_limit(burn.stop_s - burn.start_s, settings.min_burn_s);
            if let Some(c) = start {
                let step = dx[*c].clamp(-limit, limit);
                // max then min, not clamp: bounds that cross (a burn within `min_burn_s` of
                // its segment's start) must not panic; the upper bound wins.
                burn.start_s = (burn.start_s + step)
                    .max(t0 + 1e-3)
                    .min(burn.stop_s - settings.min_burn_s);
                max_edge = max_edge.max(step.abs());
            }
            if let Some(c) = stop {
                let step = dx[*c].clamp(-limit, limit);
                burn.stop_s = (burn.stop_s + step)
                    .max(burn.start_s + settings.min_burn_s)
                    .min(t1 - 1e-3);
                max_edge = max_edge.max(step.abs());
            }
        }
    }
    let mut at = emp_at;
    for (_, values) in emp.iter_mut() {
        for v in values.iter_mut() {
            *v += dx[at];
            at += 1;
        }
    }
    (max_pos, max_edge)
}

/// The diagonal of the inverse of a Cholesky-factored matrix A = L L^T, without forming the
/// inverse: (A^-1)_ii = |L^-1 e_i|^2, each column of L^-1 by forward substitution (n^3 / 6
/// operations and one vector, where the whole inverse takes n^3 and two n x n matrices).
fn inverse_diagonal(chol: &nalgebra::Cholesky<f64, nalgebra::Dyn>) -> Vec<f64> {
    let l = chol.l_dirty();
    let n = l.nrows();
    let mut y = vec![0.0; n];
    (0..n)
        .map(|i| {
            y[i..].fill(0.0);
            y[i] = 1.0;
            let mut sum = 0.0;
            for j in i..n {
                let yj = y[j] / l[(j, j)];
                y[j] = yj;
                sum += yj * yj;
                if yj != 0.0 {
                    let col = &l.as_slice()[j * n + j + 1..(j + 1) * n];
                    for (yk, &lkj) in y[j + 1..].iter_mut().zip(col) {
                        *yk -= lkj * yj;
                    }
                }
            }
            sum
        })
        .collect()
}

/// The change of coordinates of a Gauss-Newton step when burn edges are free: each such
/// burn's acceleration a is replaced by its delta-V coordinate w = a T (T = stop - start, the
/// initial acceleration's when the burn's mass flows), so that moving an edge at fixed w
/// keeps the burn's delta-V. Returns M = d(old)/d(new) at the current values (the new
/// coordinates' columns are the old ones': edges and w in the columns of the edges and of a),
/// or `None` when no edge is free.
///
/// Why: a burn whose edges lie in a sampling gap is seen mostly through its delta-V and its
/// centroid; its duration trades against its acceleration along a T = const, a hyperbola in
/// (edges, a), on which Gauss-Newton steps had to be halved six times per iteration and 50
/// iterations left the ISS reboost's start 65 to 85 s from its minimum. In (edges, w) that
/// valley is a straight line. The least squares, its minimum and the covariance (formed in
/// the old coordinates) are unchanged.
fn delta_v_jacobian(layouts: &[Layout], seg_burns: &[Vec<Burn>], n: usize) -> Option<DMatrix<f64>> {
    let free = |(_, start, stop): &(usize, Option<usize>, Option<usize>)| {
        start.is_some() || stop.is_some()
    };
    if !layouts.iter().any(|l| l.burns.iter().any(free)) {
        return None;
    }
    let mut m = DMatrix::identity(n, n);
    for (lay, burns) in layouts.iter().zip(seg_burns) {
        for (cols, b) in lay.burns.iter().zip(burns) {
            if !free(cols) {
                continue;
            }
            let (a, start, stop) = *cols;
            let t = b.stop_s - b.start_s;
            if t <= 0.0 {
                // No delta-V coordinate for a burn without duration (never after a step,
                // which keeps the edges `min_burn_s` apart): its acceleration stays.
                continue;
            }
            for k in 0..3 {
                // a = w / (stop - start): da/dw = 1/T, da/dstart = a/T, da/dstop = -a/T.
                m[(a + k, a + k)] = 1.0 / t;
                if let Some(c) = start {
                    m[(a + k, c)] = b.accel_km_s2[k] / t;
                }
                if let Some(c) = stop {
                    m[(a + k, c)] = -b.accel_km_s2[k] / t;
                }
            }
        }
    }
    Some(m)
}

/// [`apply_step`] of a step `dx` solved in the coordinates of `m`, [`delta_v_jacobian`] at
/// the current values (`None`: the old coordinates): the edges move as in `dx` (within
/// `apply_step`'s bounds), and each free burn's acceleration is its new delta-V coordinate
/// over its new duration, exactly (not the linearised change).
#[allow(clippy::too_many_arguments)]
fn apply_delta_v_step(
    e: &Ephemeris,
    segments: &[Segment],
    layouts: &[Layout],
    emp_at: usize,
    settings: &BatchSettings,
    dx: &DVector<f64>,
    m: Option<&DMatrix<f64>>,
    seg_x0: &mut [Vector6<f64>],
    seg_burns: &mut [Vec<Burn>],
    emp: &mut [(Empirical, Vec<f64>)],
) -> (f64, f64) {
    let Some(m) = m else {
        return apply_step(
            e, segments, layouts, emp_at, settings, dx, seg_x0, seg_burns, emp,
        );
    };
    let before: Vec<Vec<(f64, [f64; 3])>> = seg_burns
        .iter()
        .map(|bs| {
            bs.iter()
                .map(|b| (b.stop_s - b.start_s, b.accel_km_s2))
                .collect()
        })
        .collect();
    let linear = m * dx;
    let moved = apply_step(
        e, segments, layouts, emp_at, settings, &linear, seg_x0, seg_burns, emp,
    );
    for (s, lay) in layouts.iter().enumerate() {
        for (b, cols) in lay.burns.iter().enumerate() {
            let (a, start, stop) = *cols;
            if start.is_none() && stop.is_none() {
                continue;
            }
            let (t, accel) = before[s][b];
            let burn = &mut seg_burns[s][b];
            let t_new = burn.stop_s - burn.start_s;
            if t <= 0.0 || t_new <= 0.0 {
                // The linearised change `apply_step` made stands (see `delta_v_jacobian`).
                continue;
            }
            for k in 0..3 {
                burn.accel_km_s2[k] = (accel[k] * t + dx[a + k]) / t_new;
            }
        }
    }
    moved
}

/// Normal matrix, right-hand side, residual sum of squares and propagations.
type Assembled = (DMatrix<f64>, DVector<f64>, f64, Vec<Arc<SegmentNormal>>);

/// The normal equations, residual sum of squares and segment evaluations at the current
/// values. A segment the `memo` holds at exactly its values takes the memo's evaluation;
/// the others are propagated (and, with a memo, recorded in it).
#[allow(clippy::too_many_arguments)]
fn assemble(
    e: &Ephemeris,
    known: &Dynamics,
    segments: &[Segment],
    seg_x0: &[Vector6<f64>],
    seg_burns: &[Vec<Burn>],
    emp: &[(Empirical, Vec<f64>)],
    layouts: &[Layout],
    n: usize,
    emp_at: usize,
    integrator: &IntegratorSettings,
    memo: Option<&SegmentMemo>,
) -> Result<Assembled, InverseError> {
    use rayon::prelude::*;
    // The segments are independent: each is propagated and its normal equations formed over
    // its own columns in parallel, then added into the whole system in the segments' order.
    let parts: Vec<Arc<SegmentNormal>> = segments
        .par_iter()
        .enumerate()
        .map(|(s, seg)| {
            let key =
                memo.map(|_| MemoKey::new(&seg_x0[s], &seg_burns[s], emp, &layouts[s], integrator));
            if let (Some(memo), Some(key)) = (memo, &key)
                && let Some(part) = memo.get(seg, key)
            {
                return Ok(part);
            }
            let part = Arc::new(segment_normal(
                e,
                known,
                seg,
                &seg_x0[s],
                &seg_burns[s],
                emp,
                &layouts[s],
                n,
                emp_at,
                integrator,
            )?);
            if let (Some(memo), Some(key)) = (memo, key) {
                memo.put(seg, key, part.clone());
            }
            Ok(part)
        })
        .collect::<Result<_, InverseError>>()?;
    let mut normal = DMatrix::<f64>::zeros(n, n);
    let mut rhs_vec = DVector::<f64>::zeros(n);
    let mut sse = 0.0;
    for (part, lay) in parts.iter().zip(layouts) {
        let index = local_columns(lay, n, emp_at).0;
        for (li, &gi) in index.iter().enumerate() {
            rhs_vec[gi] += part.rhs[li];
            for (lj, &gj) in index.iter().enumerate() {
                normal[(gi, gj)] += part.normal[(li, lj)];
            }
        }
        sse += part.sse;
    }
    Ok((normal, rhs_vec, sse, parts))
}

/// One segment's share of the normal equations, over its own columns (those of
/// [`local_columns`], in its order), and its propagation.
#[derive(Debug)]
struct SegmentNormal {
    normal: DMatrix<f64>,
    rhs: DVector<f64>,
    sse: f64,
    propagation: Propagation,
}

/// A segment's columns in the whole system (each once; the state, the burns' linear
/// columns and the empirical ones, then the fitted edges), how many of them are the linear
/// columns of the sensitivities Y = [Phi | S], and per burn the local index of its fitted
/// edges' columns.
fn local_columns(
    lay: &Layout,
    n: usize,
    emp_at: usize,
) -> (Vec<usize>, usize, Vec<[Option<usize>; 2]>) {
    let mut index: Vec<usize> = (lay.x0..lay.x0 + 6).collect();
    for ((a, _, _), flow) in lay.burns.iter().zip(&lay.flows) {
        index.extend(*a..*a + 3);
        index.extend(*flow);
    }
    index.extend(emp_at..n);
    let y_cols = index.len();
    let mut edge_local: Vec<[Option<usize>; 2]> = Vec::with_capacity(lay.burns.len());
    for (_, start, stop) in &lay.burns {
        let mut local = [None, None];
        for (slot, col) in local.iter_mut().zip([start, stop]) {
            if let Some(c) = col {
                index.push(*c);
                *slot = Some(index.len() - 1);
            }
        }
        edge_local.push(local);
    }
    (index, y_cols, edge_local)
}

/// What a segment's evaluation depends on beyond the arc's ephemeris and known model: its
/// initial state, burns, empirical forces at their values, which of its parameters are
/// estimated, and the integrator's settings.
#[derive(Debug, Clone, PartialEq)]
struct MemoKey {
    x0: Vector6<f64>,
    burns: Vec<Burn>,
    emp: Vec<(Empirical, Vec<f64>)>,
    /// Per burn: whether its mass flow, its start and its stop are estimated.
    shape: Vec<(bool, bool, bool)>,
    integrator: IntegratorSettings,
}

impl MemoKey {
    fn new(
        x0: &Vector6<f64>,
        burns: &[Burn],
        emp: &[(Empirical, Vec<f64>)],
        lay: &Layout,
        integrator: &IntegratorSettings,
    ) -> Self {
        MemoKey {
            x0: *x0,
            burns: burns.to_vec(),
            emp: emp.to_vec(),
            shape: lay
                .burns
                .iter()
                .zip(&lay.flows)
                .map(|((_, a, b), f)| (f.is_some(), a.is_some(), b.is_some()))
                .collect(),
            integrator: *integrator,
        }
    }
}

/// Segment evaluations kept across the batch fits of one arc (one ephemeris and one known
/// model: the memo's owner sees to it), the last per segment's sample range: a fit that
/// evaluates a segment at exactly the values a previous fit evaluated it at takes that
/// evaluation instead of propagating it again. The analysis' passes refit every segment of
/// the arc, and those away from the burns start at the states their last fit converged at
/// (on the ISS OEM, 60 segments, one propagation of the arc per pass).
#[derive(Debug, Default)]
pub struct SegmentMemo {
    last: Mutex<HashMap<(usize, usize), MemoEntry>>,
    /// The evaluations recorded: segments propagated by fits with this memo.
    #[cfg(test)]
    recorded: std::sync::atomic::AtomicUsize,
}

/// A segment's last evaluation and the values it was made at.
type MemoEntry = (MemoKey, Arc<SegmentNormal>);

impl SegmentMemo {
    fn get(&self, seg: &Segment, key: &MemoKey) -> Option<Arc<SegmentNormal>> {
        let map = self.last.lock().unwrap_or_else(|p| p.into_inner());
        map.get(&(seg.start, seg.end))
            .filter(|(k, _)| k == key)
            .map(|(_, part)| part.clone())
    }

    fn put(&self, seg: &Segment, key: MemoKey, part: Arc<SegmentNormal>) {
        #[cfg(test)]
        self.recorded
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let mut map = self.last.lock().unwrap_or_else(|p| p.into_inner());
        map.insert((seg.start, seg.end), (key, part));
    }

    /// How many segment propagations the fits with this memo have made.
    #[cfg(test)]
    fn propagations(&self) -> usize {
        self.recorded.load(std::sync::atomic::Ordering::Relaxed)
    }
}

/// Propagates one segment and forms its normal equations ([`assemble`]).
#[allow(clippy::too_many_arguments)]
fn segment_normal(
    e: &Ephemeris,
    known: &Dynamics,
    seg: &Segment,
    x0: &Vector6<f64>,
    burns: &[Burn],
    emp: &[(Empirical, Vec<f64>)],
    lay: &Layout,
    n: usize,
    emp_at: usize,
    integrator: &IntegratorSettings,
) -> Result<SegmentNormal, InverseError> {
    let epoch = e.epoch(seg.start);
    let (times, rel_burns) = segment_times(e, seg, burns);
    // Local columns: Y = [Phi | S] (the state, the burns' linear columns, the empirical
    // ones), then the fitted edges.
    let (index, y_cols, edge_local) = local_columns(lay, n, emp_at);
    let m = index.len();
    let mut normal = DMatrix::<f64>::zeros(m, m);
    let mut rhs = DVector::<f64>::zeros(m);
    let mut sse = 0.0;
    let mut cols: Vec<(usize, Vector3<f64>)> = Vec::with_capacity(m);
    // Accumulated sample by sample as the propagation passes them, from the position rows
    // of [Phi | S] (and Phi w for the edges passed).
    let p = propagate(
        known,
        epoch,
        x0,
        &times,
        &rel_burns,
        emp,
        0,
        &e.object,
        integrator,
        |k, y, edges| {
            let i = seg.start + k;
            let resid = e.positions[i] - Vector3::new(y[0], y[1], y[2]);
            sse += resid.norm_squared();
            let stride = (y.len() - 6) / 6;
            let row = |r: usize, c: usize| y[6 + r * stride + c];
            cols.clear();
            cols.extend((0..y_cols).map(|c| (c, Vector3::new(row(0, c), row(1, c), row(2, c)))));
            for (b, local) in edge_local.iter().enumerate() {
                let edge_t = [rel_burns[b].start_s, rel_burns[b].stop_s];
                for (edge, col, sign) in [(0, local[0], -1.0), (1, local[1], 1.0)] {
                    if let (Some(c), Some(w)) = (col, edges[b][edge])
                        && times[k] > edge_t[edge]
                    {
                        // Phi w, its position rows, summed in the order of a column sweep.
                        let d = Vector3::from_fn(|r, _| {
                            (1..6).fold(row(r, 0) * w[0], |acc, j| acc + row(r, j) * w[j])
                        });
                        cols.push((c, d * sign));
                    }
                }
            }
            for (ci, vi) in &cols {
                rhs[*ci] += vi.dot(&resid);
                for (cj, vj) in &cols {
                    if cj <= ci {
                        normal[(*ci, *cj)] += vi.dot(vj);
                    }
                }
            }
        },
    )?;
    for i in 0..m {
        for j in 0..i {
            normal[(j, i)] = normal[(i, j)];
        }
    }
    Ok(SegmentNormal {
        normal,
        rhs,
        sse,
        propagation: p,
    })
}

/// The time unit of the polynomial basis of [`local_sensitivities`], s.
pub(crate) const POWER_UNIT_S: f64 = 3600.0;

/// Per sample of segment `s` of a solution: the 6 x (6 + 3 `powers`) sensitivities of the
/// state to the segment's initial state (the first 6 columns, Phi) and to
/// accelerations (t / [`POWER_UNIT_S`])^k along the RTN axes of the orbit (columns 6 + 3k +
/// axis, k < `powers`, t from the segment's first sample), integrated along the solution's
/// orbit with its burns and empirical forces. Any acceleration polynomial in time in RTN is
/// a combination of these columns plus a state change, whatever time it is centred on: the
/// basis of the local remainder fits of [`super::adaptive`].
pub(crate) fn local_sensitivities(
    e: &Ephemeris,
    known: &Dynamics,
    sol: &BatchSolution,
    s: usize,
    powers: usize,
    integrator: &IntegratorSettings,
) -> Result<Sensitivities, InverseError> {
    let (a, b) = sol.segments[s];
    let t_seg = e.t_s(a);
    let times: Vec<f64> = (a..b).map(|i| e.t_s(i) - t_seg).collect();
    let burns: Vec<Burn> = sol.burns[s]
        .iter()
        .map(|x| Burn {
            start_s: x.burn.start_s - t_seg,
            stop_s: x.burn.stop_s - t_seg,
            ..x.burn
        })
        .collect();
    let emp: Vec<(Empirical, Vec<f64>)> = sol
        .empirical
        .iter()
        .map(|x| (x.model, x.values.clone()))
        .collect();
    let cols = 6 + 3 * powers;
    let mut out = Sensitivities {
        cols,
        position: Vec::with_capacity(3 * cols * times.len()),
        velocity: Vec::with_capacity(3 * cols * times.len().div_ceil(Sensitivities::ANCHOR_STEP)),
    };
    propagate(
        known,
        e.epoch(a),
        &sol.x0[s],
        &times,
        &burns,
        &emp,
        powers,
        &e.object,
        integrator,
        |k, y, _| {
            // [Phi | S] row-major after the state; the powers' columns are its last.
            let y_cols = (y.len() - 6) / 6;
            let first = y_cols - 3 * powers;
            out.push(k, |i, j| {
                let c = if j < 6 { j } else { first + j - 6 };
                y[6 + i * y_cols + c]
            });
        },
    )?;
    Ok(out)
}

/// The sensitivities of [`local_sensitivities`] of one segment: the position rows at every
/// sample, the velocity rows (for re-basing the state's columns) at every
/// [`Sensitivities::ANCHOR_STEP`]-th only: 0.45 kB per sample at the default degree
/// against 0.72 kB for the whole matrices, the remainder's largest array.
pub(crate) struct Sensitivities {
    /// Columns: 6 + 3 powers.
    cols: usize,
    /// Per sample, 3 x `cols` column-major.
    position: Vec<f64>,
    /// Per anchor sample, 3 x `cols` column-major.
    velocity: Vec<f64>,
}

impl Sensitivities {
    /// Samples from one anchor to the next (the segment's first sample is one).
    pub(crate) const ANCHOR_STEP: usize = 4;

    /// The number of samples.
    pub(crate) fn len(&self) -> usize {
        self.position.len() / (3 * self.cols)
    }

    /// Sample `k`'s position rows, 3 x (6 + 3 powers).
    pub(crate) fn position(&self, k: usize) -> nalgebra::DMatrixView<'_, f64> {
        let n = 3 * self.cols;
        nalgebra::DMatrixView::from_slice(&self.position[k * n..(k + 1) * n], 3, self.cols)
    }

    /// Sample `k`'s position rows as stored: 3 x (6 + 3 powers) column-major, entry (r, j)
    /// at 3 j + r.
    pub(crate) fn position_slice(&self, k: usize) -> &[f64] {
        let n = 3 * self.cols;
        &self.position[k * n..(k + 1) * n]
    }

    /// The anchor nearest sample `k`.
    pub(crate) fn anchor_near(&self, k: usize) -> usize {
        let step = Self::ANCHOR_STEP;
        ((k + step / 2) / step * step).min((self.len() - 1) / step * step)
    }

    /// The sensitivities of whole matrices, 6 x `cols` per sample (tests).
    #[cfg(test)]
    pub(crate) fn from_matrices(cols: usize, m: &[DMatrix<f64>]) -> Self {
        let mut out = Sensitivities {
            cols,
            position: Vec::new(),
            velocity: Vec::new(),
        };
        for (k, x) in m.iter().enumerate() {
            out.push(k, |i, j| x[(i, j)]);
        }
        out
    }

    /// Appends sample `k` (the next), whose whole matrix has `entry(row, column)`: its
    /// position rows, and its velocity rows when it is an anchor.
    fn push(&mut self, k: usize, entry: impl Fn(usize, usize) -> f64) {
        for j in 0..self.cols {
            self.position.extend((0..3).map(|i| entry(i, j)));
        }
        if k.is_multiple_of(Self::ANCHOR_STEP) {
            for j in 0..self.cols {
                self.velocity.extend((3..6).map(|i| entry(i, j)));
            }
        }
    }

    /// Anchor sample `k`'s whole matrix, 6 x (6 + 3 powers); None when `k` is not an anchor
    /// or not a sample.
    pub(crate) fn full(&self, k: usize) -> Option<DMatrix<f64>> {
        if !k.is_multiple_of(Self::ANCHOR_STEP) || k >= self.len() {
            return None;
        }
        let n = 3 * self.cols;
        let (p, v) = (
            self.position(k),
            &self.velocity[k / Self::ANCHOR_STEP * n..][..n],
        );
        Some(DMatrix::from_fn(6, self.cols, |i, j| {
            if i < 3 { p[(i, j)] } else { v[3 * j + i - 3] }
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inverse's diagonal from the factor equals the whole inverse's, on an SPD matrix
    /// as ill-conditioned as the batch's scaled normal matrices get (condition about 1e8):
    /// within 1e-7 relative, 1e-16 times the condition number and a margin for n = 40.
    #[test]
    fn the_inverse_diagonal_from_the_factor_is_the_inverses() {
        let n = 40;
        let b = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 13) % 17) as f64 / 17.0 - 0.5);
        let d = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                10f64.powf(-8.0 * i as f64 / (n - 1) as f64)
            } else {
                0.0
            }
        });
        let q = b.clone().qr().q();
        let a = &q * d * q.transpose();
        let a = (&a + a.transpose()) * 0.5;
        let chol = a.clone().cholesky().expect("SPD");
        let full = chol.inverse();
        let diag = inverse_diagonal(&chol);
        for i in 0..n {
            let rel = (diag[i] - full[(i, i)]).abs() / full[(i, i)];
            assert!(rel < 1e-7, "{i}: {} against {}", diag[i], full[(i, i)]);
        }
    }

    /// A batch propagation's step bound: 200 steps per largest step of the span and 10,000
    /// more (3 h at 300 s: 36 largest steps, 17,200), never above the settings' own.
    #[test]
    fn a_propagation_is_bounded_by_its_span() {
        let settings = BatchSettings::default().integrator;
        assert_eq!(bounded_steps(&settings, 3.0 * 3600.0).max_steps, 17_200);
        assert_eq!(bounded_steps(&settings, -3.0 * 3600.0).max_steps, 17_200);
        let tight = IntegratorSettings {
            max_steps: 500,
            ..settings
        };
        assert_eq!(bounded_steps(&tight, 86400.0).max_steps, 500);
        assert_eq!(bounded_steps(&settings, 0.0).max_steps, 10_000);
    }

    /// The edge search's abandonment by the linear model's minimum: the along-track
    /// 10-minute burn of `leo-burns` (9000-9600 s; 1 cm noise, 80 min of 10-s samples,
    /// known model zonal:6) fitted with free edges in RTN axes, then in inertial axes
    /// against the RTN fit's residual. Held inertially, a thrust that turns 39 degrees with
    /// the orbit over the burn leaves metres of misfit against centimetres of noise, which
    /// the first point's Gauss-Newton model already shows: the inertial fit ends there
    /// (zero iterations, unconverged), where the rate test alone needs two evaluations. The
    /// RTN fit against its own residual reaches it and is not abandoned.
    #[test]
    fn a_fit_whose_linear_model_cannot_reach_the_target_is_abandoned_at_once() {
        let sim = crate::simulate::fixture_run("leo-burns", 1e-5, 3);
        let full = &sim.ephemeris;
        let first = (0..full.len()).find(|&i| full.t_s(i) >= 7000.0).unwrap();
        let last = (0..full.len()).rfind(|&i| full.t_s(i) <= 11800.0).unwrap();
        let e = full.slice(first, last + 1);
        let known = Dynamics::new(crate::dynamics::parse_gravity_models("zonal:6").unwrap());
        let x = sim.truth_states[first];
        let segment = |frame| Segment {
            start: 0,
            end: e.len(),
            x0: Vector6::new(x[0], x[1], x[2], x[3], x[4], x[5]),
            burns: vec![Burn::constant(8990.0, 9610.0, frame, [0.0; 3])],
        };
        let against = |target| BatchSettings {
            accept_unconverged: true,
            abandon_above_km2: target,
            ..BatchSettings::default()
        };
        let rtn = fit(&e, &known, &[segment(LocalFrame::Rtn)], &[], &against(None)).unwrap();
        assert!(rtn.converged);
        let target = Some(rtn.sse_km2);
        let inertial = fit(
            &e,
            &known,
            &[segment(LocalFrame::Inertial)],
            &[],
            &against(target),
        )
        .unwrap();
        assert!(
            !inertial.converged && inertial.iterations == 0,
            "inertial fit: {} iterations, converged {}, SSE {:e} km^2 against {:e}",
            inertial.iterations,
            inertial.converged,
            inertial.sse_km2,
            rtn.sse_km2
        );
        let again = fit(
            &e,
            &known,
            &[segment(LocalFrame::Rtn)],
            &[],
            &against(target),
        )
        .unwrap();
        assert!(
            again.converged,
            "the RTN fit against its own residual was abandoned"
        );
        assert!((again.sse_km2 - rtn.sse_km2).abs() <= 1e-6 * rtn.sse_km2);
    }

    /// The two-segment arc of the tests below: `leo-burns` with 1 m noise, cut at 7000 s,
    /// its known model (zonal:6), edges held.
    struct TwoSegmentArc {
        sim: crate::simulate::Simulated,
        known: Dynamics,
        cut: usize,
        settings: BatchSettings,
    }

    impl TwoSegmentArc {
        fn new() -> Self {
            let sim = crate::simulate::fixture_run("leo-burns", 1e-3, 4);
            let e = &sim.ephemeris;
            let cut = (0..e.len()).find(|&i| e.t_s(i) >= 7000.0).unwrap();
            TwoSegmentArc {
                known: Dynamics::new(crate::dynamics::parse_gravity_models("zonal:6").unwrap()),
                cut,
                settings: BatchSettings {
                    fit_edges: false,
                    ..BatchSettings::default()
                },
                sim,
            }
        }

        /// The true state at sample `i`.
        fn state(&self, i: usize) -> Vector6<f64> {
            let x = self.sim.truth_states[i];
            Vector6::new(x[0], x[1], x[2], x[3], x[4], x[5])
        }

        /// The two segments from `x0`, `burn` in the second.
        fn segments(&self, x0: [Vector6<f64>; 2], burn: Burn) -> Vec<Segment> {
            let end = self.sim.ephemeris.len();
            vec![
                Segment {
                    start: 0,
                    end: self.cut,
                    x0: x0[0],
                    burns: vec![],
                },
                Segment {
                    start: self.cut,
                    end,
                    x0: x0[1],
                    burns: vec![burn],
                },
            ]
        }
    }

    /// A fit that starts where a converged fit ended takes no step: its first evaluation
    /// shows a step below 1 % of every sigma, and that point, with its normal equations and
    /// per-sample states, is the solution (no propagation a step further to confirm it).
    /// Two segments (the arc's fits), the along-track burn of `leo-burns` held, 1 m noise.
    #[test]
    fn a_fit_started_at_its_solution_ends_at_its_first_evaluation() {
        let arc = TwoSegmentArc::new();
        let (e, known, settings) = (&arc.sim.ephemeris, &arc.known, &arc.settings);
        let burn = Burn::constant(9000.0, 9600.0, LocalFrame::Rtn, [0.0; 3]);
        let first = fit(
            e,
            known,
            &arc.segments([arc.state(0), arc.state(arc.cut)], burn),
            &[],
            settings,
        )
        .unwrap();
        assert!(first.converged && first.iterations >= 1);
        let from = arc.segments([first.x0[0], first.x0[1]], first.burns[1][0].burn);
        let again = fit(e, known, &from, &[], settings).unwrap();
        assert!(
            again.converged && again.iterations == 0,
            "{} iterations from the solution",
            again.iterations
        );
        // The same point: its residual and states are the first fit's (one propagation of
        // the same initial states, bit for bit the same integration).
        assert_eq!(again.sse_km2, first.sse_km2);
        assert_eq!(again.r, first.r);
    }

    /// The edges' trust region: a quarter of a short burn, 120 s from 480 s to 600 s, a
    /// fifth of a longer one; never below the shortest burn.
    #[test]
    fn an_edge_moves_by_a_fraction_of_its_burn_and_by_120_s_at_most_on_short_ones() {
        let limit = |d: f64| edge_step_limit(d, 1.0);
        assert_eq!(limit(0.5), 1.0);
        assert_eq!(limit(240.0), 60.0);
        assert_eq!(limit(480.0), 120.0);
        assert_eq!(limit(536.0), 120.0);
        assert_eq!(limit(600.0), 120.0);
        assert_eq!(limit(1200.0), 240.0);
        assert_eq!(limit(7200.0), 1440.0);
        // Continuous and never shrinking as the burn grows.
        let mut last = 0.0;
        for k in 1..20_000 {
            let l = limit(k as f64);
            assert!(l >= last, "{l} after {last} at {k} s");
            last = l;
        }
    }

    /// A fit with a [`SegmentMemo`] is the fit without one, bit for bit; a second fit of
    /// the same segments from the first's solution (what the analysis' next pass does away
    /// from the burns) finds every evaluation it needs in the memo and propagates nothing.
    /// The 2-segment fit of `a_fit_started_at_its_solution_ends_at_its_first_evaluation`.
    #[test]
    fn a_memo_gives_the_same_fit_and_spares_the_propagations_it_holds() {
        let arc = TwoSegmentArc::new();
        let (e, known, settings) = (&arc.sim.ephemeris, &arc.known, &arc.settings);
        let start = arc.segments(
            [arc.state(0), arc.state(arc.cut)],
            Burn::constant(9000.0, 9600.0, LocalFrame::Rtn, [0.0; 3]),
        );
        let memo = SegmentMemo::default();
        let plain = fit(e, known, &start, &[], settings).unwrap();
        let first = fit_with(e, known, &start, &[], settings, Some(&memo)).unwrap();
        let same = |a: &BatchSolution, b: &BatchSolution| {
            assert_eq!(a.x0, b.x0);
            assert_eq!(a.sse_km2, b.sse_km2);
            assert_eq!(a.r, b.r);
            assert_eq!(a.burns[1][0].burn, b.burns[1][0].burn);
            assert_eq!(a.burns[1][0].covariance, b.burns[1][0].covariance);
        };
        same(&plain, &first);
        let made = memo.propagations();
        // At least the first evaluation and the one after the first step, per segment.
        assert!(made >= 4, "{made} propagations recorded");
        let from = arc.segments([first.x0[0], first.x0[1]], first.burns[1][0].burn);
        let again = fit_with(e, known, &from, &[], settings, Some(&memo)).unwrap();
        assert_eq!(memo.propagations(), made, "the second fit propagated");
        let unmemoised = fit(e, known, &from, &[], settings).unwrap();
        same(&unmemoised, &again);
    }

    /// A burn seen only through a 240-s sampling (the ISS OEM's outside its events) and first
    /// guessed 700 s too wide on each side, so both edges start in sampling gaps, where the
    /// duration trades against the acceleration. The along-track 10-minute burn of
    /// `leo-burns` (0.5 N on 500 kg, 9000-9600 s), 1 cm noise, known model the simulator's
    /// (zonal:6), 2.9 h of samples. The fit must converge within the default 25 iterations:
    /// measured 9 (with the steps taken in the acceleration's own coordinates: `NotConverged`
    /// after 25, halving its steps), and find the edges within 4 sigma (measured: start
    /// 9000.089 +- 0.035 s, stop 9599.988 +- 0.033 s; the start's 2.5 sigma is the constant
    /// fit of a burn whose mass flows, 2e-4 of its acceleration over the burn).
    #[test]
    fn edges_guessed_in_sampling_gaps_converge_to_the_burn() {
        let sim = crate::simulate::fixture_run("leo-burns", 1e-5, 7);
        let full = &sim.ephemeris;
        let keep: Vec<usize> = (0..full.len())
            .filter(|&i| {
                let t = full.t_s(i);
                (4000.0..=14400.0).contains(&t) && (t as i64) % 240 == 0
            })
            .collect();
        let mut e = full.slice(keep[0], keep[keep.len() - 1] + 1);
        let pick = |v: &[Vector3<f64>]| keep.iter().map(|&i| v[i]).collect::<Vec<_>>();
        e.positions = pick(&full.positions);
        e.velocities = full.velocities.as_ref().map(|v| pick(v));
        e.accelerations = None;
        e.covariances.clear();
        e.offsets_ns = keep.iter().map(|&i| full.offsets_ns[i]).collect();
        e.lines = keep.iter().map(|&i| full.lines[i]).collect();
        let known = Dynamics::new(crate::dynamics::parse_gravity_models("zonal:6").unwrap());
        let x = sim.truth_states[keep[0]];
        let segment = Segment {
            start: 0,
            end: e.len(),
            x0: Vector6::new(x[0], x[1], x[2], x[3], x[4], x[5]),
            burns: vec![Burn::constant(8300.0, 10300.0, LocalFrame::Rtn, [0.0; 3])],
        };
        let sol = fit(&e, &known, &[segment], &[], &BatchSettings::default()).unwrap();
        assert!(sol.converged);
        let b = &sol.burns[0][0];
        for (what, truth, got, sigma) in [
            ("start", 9000.0, b.burn.start_s, b.sigma_start_s),
            ("stop", 9600.0, b.burn.stop_s, b.sigma_stop_s),
        ] {
            assert!(
                (got - truth).abs() <= 4.0 * sigma,
                "{what}: {got} +- {sigma} s against {truth} s ({} iterations)",
                sol.iterations
            );
        }
    }
}
