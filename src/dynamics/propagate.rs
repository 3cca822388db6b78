//! The one propagator of kappa: DOP853 with its settings ([`IntegratorSettings`]), with or
//! without the variational equations.
//!
//! Every integration of the crate goes through an [`Integrator`]: the simulator's
//! event-locating driver (`simulate`), the forward control (`control`), the reference-orbit
//! fit (`fit`) and the batch least squares (`inverse`). Each user keeps its own settings
//! (the values it had before they were gathered here, so that its results are unchanged)
//! and writes them into its report.
//!
//! [`Integrator::advance`] integrates any right-hand side from `t0` to `t1` and returns the
//! state at `t1` exactly (a step end point, never an interpolation);
//! [`Integrator::advance_sampled`] does the same in the method's own steps and gives the
//! states at output times inside by its dense output. [`propagate`] gives the
//! states of a [`Dynamics`] at output times; [`propagate_stm`] the states and their
//! state-transition matrices. [`VariationalEquations`] is the right-hand side of the state
//! with its sensitivities `Y = [Phi | S]` for any [`Variational`] model: Phi' = F Phi and
//! S' = F S + [0; B], F = [[0, I], [G_r, G_v]] the model's gradient and B the columns
//! d a / d p of its linear parameters.

use differential_equations::ode::ODE;
use differential_equations::prelude::{ExplicitRungeKutta, IVP};
use differential_equations::solout::{DefaultSolout, Solout};
use differential_equations::solution::Solution;
use differential_equations::traits::State;
use hifitime::Epoch;
use nalgebra::{DMatrix, Matrix3, Matrix6, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::{Dynamics, StateContext};

/// The integration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Dormand and Prince's explicit Runge-Kutta pair of order 8(5,3) (Hairer, Norsett and
    /// Wanner 1993, section II.10), adaptive steps. The only method.
    #[default]
    Dop853,
}

impl Method {
    /// The method's name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Method::Dop853 => "dop853",
        }
    }
}

/// Settings of the integrator.
///
/// The defaults are those of the [`Default`] impl, stated once here:
///
/// | field | default |
/// |---|---|
/// | `method` | `dop853` |
/// | `rtol` | 1e-12 |
/// | `atol` | 1e-12 (km, km/s, kg and the variational components alike) |
/// | `initial_step_s` | none: the largest step (each interval's first step is the smaller of this and the interval) |
/// | `max_step_s` | 600 s |
/// | `max_steps` | 20,000,000 accepted steps over one propagation |
///
/// A scenario's `[integrator]` table sets them by these names (missing keys take the
/// defaults); [`IntegratorSettings::builder`] builds validated settings in code, and
/// [`IntegratorSettings::validate`] refuses non-finite, non-positive or out-of-range values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IntegratorSettings {
    /// The method. Default `dop853`.
    pub method: Method,
    /// Relative tolerance, in (0, 1). Default 1e-12.
    pub rtol: f64,
    /// Absolute tolerance (km, km/s, kg), > 0. Default 1e-12.
    pub atol: f64,
    /// The first step tried on each interval, s (> 0; the smaller of this and the interval).
    /// Default none: the largest step.
    pub initial_step_s: Option<f64>,
    /// The largest step, s (> 0). Default 600 s.
    pub max_step_s: f64,
    /// The most accepted steps of one propagation (all its intervals together): beyond, the
    /// propagation ends with an error instead of never returning. A LEO day at rtol 1e-12
    /// takes about 3,000; a year about a million. Default 20,000,000.
    pub max_steps: usize,
}

impl Default for IntegratorSettings {
    fn default() -> Self {
        IntegratorSettings {
            method: Method::Dop853,
            rtol: 1e-12,
            atol: 1e-12,
            initial_step_s: None,
            max_step_s: 600.0,
            max_steps: 20_000_000,
        }
    }
}

/// An integrator setting outside its domain: the field, its value and the domain.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("integrator setting {key} = {value}: expected {key} {expected}")]
pub struct IntegratorSettingsError {
    /// The field (and scenario key): `rtol`, `atol`, `initial_step_s`, `max_step_s`,
    /// `max_steps`.
    pub key: &'static str,
    pub value: f64,
    /// The domain, e.g. `> 0 and finite`.
    pub expected: &'static str,
}

impl IntegratorSettings {
    /// A builder from the defaults, validated by [`IntegratorSettingsBuilder::build`].
    pub fn builder() -> IntegratorSettingsBuilder {
        IntegratorSettingsBuilder(IntegratorSettings::default())
    }

    /// Checks every field against its domain (in the order rtol, atol, initial_step_s,
    /// max_step_s, max_steps) and returns the first that fails.
    pub fn validate(&self) -> Result<(), IntegratorSettingsError> {
        let positive = "> 0 and finite";
        let checks = [
            (
                "rtol",
                self.rtol,
                self.rtol.is_finite() && self.rtol > 0.0 && self.rtol < 1.0,
                "in (0, 1) (a relative tolerance)",
            ),
            (
                "atol",
                self.atol,
                self.atol.is_finite() && self.atol > 0.0,
                positive,
            ),
            (
                "initial_step_s",
                self.initial_step_s.unwrap_or(1.0),
                self.initial_step_s.is_none_or(|h| h.is_finite() && h > 0.0),
                "> 0 and finite (or absent: the largest step)",
            ),
            (
                "max_step_s",
                self.max_step_s,
                self.max_step_s.is_finite() && self.max_step_s > 0.0,
                positive,
            ),
            (
                "max_steps",
                self.max_steps as f64,
                self.max_steps > 0,
                "> 0 (accepted steps of one propagation)",
            ),
        ];
        match checks.into_iter().find(|c| !c.2) {
            None => Ok(()),
            Some((key, value, _, expected)) => Err(IntegratorSettingsError {
                key,
                value,
                expected,
            }),
        }
    }

    /// The first step of an interval of `length_s`.
    fn first_step(&self, length_s: f64) -> f64 {
        length_s.min(self.initial_step_s.unwrap_or(self.max_step_s))
    }
}

/// Every field, for a report: `dop853 rtol 1e-12 atol 1e-12 initial_step_s none max_step_s
/// 600 max_steps 20000000`.
impl std::fmt::Display for IntegratorSettings {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} rtol {:e} atol {:e} initial_step_s {} max_step_s {} max_steps {}",
            self.method.name(),
            self.rtol,
            self.atol,
            self.initial_step_s
                .map_or_else(|| "none".to_string(), |h| h.to_string()),
            self.max_step_s,
            self.max_steps
        )
    }
}

/// Builds validated [`IntegratorSettings`] (after Clarabel's settings builder).
#[derive(Debug, Clone, Copy)]
pub struct IntegratorSettingsBuilder(IntegratorSettings);

impl IntegratorSettingsBuilder {
    pub fn rtol(mut self, rtol: f64) -> Self {
        self.0.rtol = rtol;
        self
    }
    pub fn atol(mut self, atol: f64) -> Self {
        self.0.atol = atol;
        self
    }
    pub fn initial_step_s(mut self, h0_s: f64) -> Self {
        self.0.initial_step_s = Some(h0_s);
        self
    }
    pub fn max_step_s(mut self, h_max_s: f64) -> Self {
        self.0.max_step_s = h_max_s;
        self
    }
    pub fn max_steps(mut self, max_steps: usize) -> Self {
        self.0.max_steps = max_steps;
        self
    }
    /// The settings, or the first field outside its domain.
    pub fn build(self) -> Result<IntegratorSettings, IntegratorSettingsError> {
        self.0.validate().map(|()| self.0)
    }
}

/// What the DOP853 implementation reported when it gave up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolverFailure {
    #[error("the solver refused its input: {message}")]
    BadInput { message: String },
    #[error("its step limit was reached at t = {t_s} s")]
    MaxSteps { t_s: f64 },
    #[error("its step size became too small at t = {t_s} s")]
    StepSize { t_s: f64 },
    #[error("it detected stiffness at t = {t_s} s")]
    Stiffness { t_s: f64 },
    #[error("it failed at t = {t_s} s ({what})")]
    Other { t_s: f64, what: &'static str },
}

impl<Y: State<f64>> From<differential_equations::error::Error<f64, Y>> for SolverFailure {
    fn from(e: differential_equations::error::Error<f64, Y>) -> Self {
        use differential_equations::error::Error as E;
        match e {
            E::BadInput { msg } => SolverFailure::BadInput { message: msg },
            E::MaxSteps { t, .. } => SolverFailure::MaxSteps { t_s: t },
            E::StepSize { t, .. } => SolverFailure::StepSize { t_s: t },
            E::Stiffness { t, .. } => SolverFailure::Stiffness { t_s: t },
            E::LinearAlgebra { t, .. } => SolverFailure::Other {
                t_s: t,
                what: "linear algebra",
            },
            E::OutOfBounds { t_curr, .. } => SolverFailure::Other {
                t_s: t_curr,
                what: "interpolation out of bounds",
            },
            E::NoLags | E::InsufficientHistory { .. } => SolverFailure::Other {
                t_s: f64::NAN,
                what: "delay-equation history",
            },
        }
    }
}

/// Why an integration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IntegrationError {
    /// The settings are outside their domain.
    #[error("{0}")]
    Settings(#[source] IntegratorSettingsError),
    /// The solver gave up on an interval.
    #[error("{method} from t = {from_s} s to {to_s} s: {source}")]
    Solver {
        method: &'static str,
        from_s: f64,
        to_s: f64,
        #[source]
        source: SolverFailure,
    },
    /// The propagation spent its step budget ([`IntegratorSettings::max_steps`]).
    #[error(
        "more than {max_steps} integrator steps by t = {t_s} s: the dynamics are too stiff for the tolerances (large Baumgarte gains, a close approach?)"
    )]
    StepBudget { t_s: f64, max_steps: usize },
    /// The solver returned before the end of its interval.
    #[error("the integrator stopped at t = {t_s} s, before t = {to_s} s")]
    Stopped { t_s: f64, to_s: f64 },
    /// The solver returned no state.
    #[error("no output from the integrator from t = {from_s} s")]
    NoOutput { from_s: f64 },
}

/// One propagation: its settings and the steps and right-hand-side evaluations spent so far.
#[derive(Debug, Clone)]
pub struct Integrator {
    settings: IntegratorSettings,
    /// Accepted steps so far.
    pub steps: usize,
    /// Right-hand-side evaluations so far.
    pub evaluations: usize,
}

impl Integrator {
    /// A propagation with validated settings.
    pub fn new(settings: &IntegratorSettings) -> Result<Integrator, IntegrationError> {
        settings.validate().map_err(IntegrationError::Settings)?;
        Ok(Integrator {
            settings: *settings,
            steps: 0,
            evaluations: 0,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &IntegratorSettings {
        &self.settings
    }

    /// Integrates `rhs` from the state `y0` at `t0` to `t1` and returns the state at `t1`
    /// exactly (`y0` itself when `t1 <= t0`).
    pub fn advance<Y, F>(&mut self, rhs: &F, t0: f64, t1: f64, y0: Y) -> Result<Y, IntegrationError>
    where
        Y: State<f64>,
        F: ODE<f64, Y>,
    {
        if t1 <= t0 {
            return Ok(y0);
        }
        let solution = self.solve(rhs, t0, t1, y0, DefaultSolout::new())?;
        match (solution.t.last(), solution.y.last()) {
            (Some(&tl), Some(yl)) if (tl - t1).abs() <= 1e-9 * t1.abs().max(1.0) => Ok(yl.clone()),
            (Some(&tl), _) => Err(IntegrationError::Stopped { t_s: tl, to_s: t1 }),
            _ => Err(IntegrationError::NoOutput { from_s: t0 }),
        }
    }

    /// One solve of `rhs` from `y0` at `t0` to `t1` (> `t0`) with `solout` choosing the
    /// output, within the step budget; the steps and evaluations are counted.
    fn solve<Y, F, O>(
        &mut self,
        rhs: &F,
        t0: f64,
        t1: f64,
        y0: Y,
        solout: O,
    ) -> Result<Solution<f64, Y>, IntegrationError>
    where
        Y: State<f64>,
        F: ODE<f64, Y>,
        O: Solout<f64, Y>,
    {
        let s = &self.settings;
        let budget = s.max_steps.saturating_sub(self.steps);
        if budget == 0 {
            return Err(IntegrationError::StepBudget {
                t_s: t0,
                max_steps: s.max_steps,
            });
        }
        let method = match s.method {
            Method::Dop853 => ExplicitRungeKutta::dop853()
                .rtol(s.rtol)
                .atol(s.atol)
                .h_max(s.max_step_s)
                .h0(s.first_step(t1 - t0))
                .max_steps(budget),
        };
        let solution = IVP::ode(rhs, t0, t1, y0)
            .solout(solout)
            .method(method)
            .solve()
            .map_err(|e| IntegrationError::Solver {
                method: s.method.name(),
                from_s: t0,
                to_s: t1,
                source: e.into(),
            })?;
        self.steps += solution.steps.accepted;
        self.evaluations += solution.evals.function;
        Ok(solution)
    }
}

/// The output of [`Integrator::advance_sampled`]: the states at `points` inside each step,
/// from DOP853's continuous extension (Hairer, Norsett and Wanner 1993, section II.6:
/// `P(s) = c0 + s (c1 + s1 (c2 + s (c3 + s1 (c4 + s (c5 + s1 (c6 + s c7))))))`, s1 = 1 - s).
///
/// The interpolant of differential-equations 0.7.0 evaluates its last four terms with s and
/// s1 exchanged, `c4 + s1 (c5 + s (c6 + s1 c7))`: at 10-s samples of a LEO in ~2-min steps it
/// is 5e-5 km off the step end points (test `dense_output_matches_step_end_points`). With
/// A(s) = c0 + s (c1 + s1 (c2 + s c3)), its Hermite part (c0 = y0, c1 = y1 - y0,
/// c2 = h f0 - c1, c3 = c1 - h f1 - c2, from the step's end points and their derivatives),
/// the crate's P~ satisfies P~(1 - s) = A(1 - s) + s^2 s1^2 (c4 + s (c5 + s1 (c6 + s c7))),
/// so P(s) = A(s) + P~(1 - s) - A(1 - s), at the cost of one derivative per step with output.
///
/// The states at the output times go to `out` as the steps pass them (not collected: a
/// variational state of 6 x (6 + lin) per sample for a whole segment was the batch fit's
/// largest array); only the end point goes into the solver's solution.
struct Sampler<'a, F, Y, O> {
    rhs: &'a F,
    points: &'a [f64],
    next: usize,
    /// The derivative at the last step end, kept for the next step's start.
    derivative: Option<(f64, Y)>,
    out: &'a mut O,
    /// The last output time handed to `out` (where a failed integration stopped).
    last: &'a std::cell::Cell<Option<f64>>,
}

impl<F: ODE<f64, Y>, Y: State<f64>, O> Sampler<'_, F, Y, O> {
    fn derivative(&self, t: f64, y: &Y) -> Y {
        match &self.derivative {
            Some((tc, d)) if *tc == t => d.clone(),
            _ => {
                let mut d = y.zeros_like();
                self.rhs.diff(t, y, &mut d);
                d
            }
        }
    }
}

impl<F, Y, O> Solout<f64, Y> for Sampler<'_, F, Y, O>
where
    Y: State<f64>,
    F: ODE<f64, Y>,
    O: FnMut(f64, &Y),
{
    fn solout<I>(
        &mut self,
        t_curr: f64,
        t_prev: f64,
        y_curr: &Y,
        y_prev: &Y,
        interpolator: &mut I,
        solution: &mut Solution<f64, Y>,
    ) -> differential_equations::control::ControlFlag<f64, Y>
    where
        I: differential_equations::interpolate::Interpolation<f64, Y> + ?Sized,
    {
        let h = t_curr - t_prev;
        let inside = self.points[self.next..]
            .iter()
            .take_while(|t| **t <= t_curr)
            .count();
        if inside == 0 || h <= 0.0 {
            return differential_equations::control::ControlFlag::Continue;
        }
        let f0 = self.derivative(t_prev, y_prev);
        let f1 = self.derivative(t_curr, y_curr);
        let c1 = y_curr.minus(y_prev);
        let mut c2 = f0.scaled(h);
        c2.add_scaled(-1.0, &c1);
        let mut c3 = c1.clone();
        c3.add_scaled(-h, &f1).add_scaled(-1.0, &c2);
        let hermite = |s: f64| {
            let mut a = c2.plus_scaled(s, &c3);
            a.scale_by(1.0 - s);
            a.add_scaled(1.0, &c1).scale_by(s);
            a.add_scaled(1.0, y_prev);
            a
        };
        for k in self.next..self.next + inside {
            let t = self.points[k];
            let y = if t == t_curr {
                y_curr.clone()
            } else {
                let s = (t - t_prev) / h;
                let mirrored = t_prev + (1.0 - s) * h;
                match interpolator.interpolate(mirrored) {
                    Ok(p) => {
                        let mut y = p.minus(&hermite(1.0 - s));
                        y.add_scaled(1.0, &hermite(s));
                        y
                    }
                    Err(_) => return differential_equations::control::ControlFlag::Terminate,
                }
            };
            if k + 1 < self.points.len() {
                (self.out)(t, &y);
                self.last.set(Some(t));
            } else {
                solution.push(t, y);
            }
        }
        self.next += inside;
        self.derivative = Some((t_curr, f1));
        differential_equations::control::ControlFlag::Continue
    }
}

impl Integrator {
    /// Integrates `rhs` from `y0` at `t0` to `t1` in the method's own steps and calls `out`
    /// with the state at each of `times` (sorted, each in `[t0, t1]`): a time at `t0` gets
    /// `y0`, a time at a step end its end point, any other the method's dense output
    /// (DOP853's 7th-order continuous extension, whose error is of the order of the local
    /// error the tolerances hold). Returns the state at `t1`, a step end point.
    ///
    /// Against [`Integrator::advance`] once per output time, the steps are not cut at every
    /// output: a 10-s ephemeris of LEO is integrated in steps of about a minute. `out` is
    /// called as the steps pass the times, in order; when the integration fails it has been
    /// called for the times before the failure (and the error says where it stopped).
    pub fn advance_sampled<Y, F>(
        &mut self,
        rhs: &F,
        t0: f64,
        t1: f64,
        y0: Y,
        times: &[f64],
        mut out: impl FnMut(f64, &Y),
    ) -> Result<Y, IntegrationError>
    where
        Y: State<f64>,
        F: ODE<f64, Y>,
    {
        let inside = times.partition_point(|t| *t <= t0);
        for &t in &times[..inside] {
            out(t, &y0);
        }
        let times = &times[inside..];
        if t1 <= t0 {
            return Ok(y0);
        }
        let mut points: Vec<f64> = times.iter().copied().filter(|t| *t < t1).collect();
        points.push(t1);
        let reached = std::cell::Cell::new(None);
        let sampler = Sampler {
            rhs,
            points: &points,
            next: 0,
            derivative: None,
            out: &mut out,
            last: &reached,
        };
        // The output times before t1 have gone to `out` as the steps passed them (on a failure
        // the caller discards what it got); the solution holds the end point alone.
        let solution = self.solve(rhs, t0, t1, y0, sampler)?;
        let last = match (solution.t.last(), solution.y.into_iter().last()) {
            (Some(&t), Some(y)) if t == t1 => y,
            _ => {
                return Err(match reached.get() {
                    Some(tl) => IntegrationError::Stopped { t_s: tl, to_s: t1 },
                    None => IntegrationError::NoOutput { from_s: t0 },
                });
            }
        };
        // Output times at t1 itself get the end point.
        for &t in times.iter().filter(|t| **t >= t1) {
            out(t, &last);
        }
        Ok(last)
    }
}

/// A model with the variational equations' ingredients: its acceleration, gradient and the
/// sensitivity columns of its linear parameters.
pub trait Variational {
    /// The number of linear parameters (columns of S beyond the 6 of Phi). Default 0.
    fn parameters(&self) -> usize {
        0
    }

    /// Where the model is evaluated for the state (r, v) = `x` at `t_s`.
    fn context(&self, t_s: f64, x: &[f64]) -> StateContext;

    /// The acceleration a, its gradient (d a / d r, d a / d v), and d a / d p for each
    /// linear parameter p pushed onto `basis` (which arrives empty).
    fn evaluate(
        &self,
        ctx: &StateContext,
        basis: &mut Vec<Vector3<f64>>,
    ) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>);
}

/// The right-hand side of the state and its sensitivities: `y = [x | Y]`, x = (r, v) and
/// Y = [Phi | S] (6 x (6 + parameters)) row-major from `y[6]`.
pub struct VariationalEquations<'a, V: Variational + ?Sized>(pub &'a V);

impl<V: Variational + ?Sized> VariationalEquations<'_, V> {
    /// The initial `y`: the state `x0`, Phi = I and S = 0.
    pub fn initial(&self, x0: &Vector6<f64>) -> Vec<f64> {
        let cols = 6 + self.0.parameters();
        let mut y = vec![0.0; 6 + 6 * cols];
        y[..6].copy_from_slice(x0.as_slice());
        for i in 0..6 {
            y[6 + i * cols + i] = 1.0;
        }
        y
    }

    /// The state and [Phi | S] of `y`.
    pub fn unpack(&self, y: &[f64]) -> (Vector6<f64>, DMatrix<f64>) {
        let cols = 6 + self.0.parameters();
        (
            Vector6::from_row_slice(&y[..6]),
            DMatrix::from_row_slice(6, cols, &y[6..6 + 6 * cols]),
        )
    }

    /// The right-hand side into `d`, with `basis` (empty) for the model's columns.
    fn diff_with(&self, t: f64, y: &[f64], d: &mut [f64], basis: &mut Vec<Vector3<f64>>) {
        let model = self.0;
        let ctx = model.context(t, &y[..6]);
        let lin = model.parameters();
        let (a, gr, gv) = model.evaluate(&ctx, basis);
        d[..3].copy_from_slice(&y[3..6]);
        d[3] = a.x;
        d[4] = a.y;
        d[5] = a.z;
        let cols = 6 + lin;
        for c in 0..cols {
            let at = |i: usize| y[6 + i * cols + c];
            let (pr, pv) = (
                Vector3::new(at(0), at(1), at(2)),
                Vector3::new(at(3), at(4), at(5)),
            );
            let mut acc = gr * pr + gv * pv;
            if c >= 6 {
                acc += basis[c - 6];
            }
            for i in 0..3 {
                d[6 + i * cols + c] = pv[i];
                d[6 + (i + 3) * cols + c] = acc[i];
            }
        }
    }
}

impl<V: Variational + ?Sized> ODE<f64, Vec<f64>> for VariationalEquations<'_, V> {
    fn diff(&self, t: f64, y: &Vec<f64>, d: &mut Vec<f64>) {
        with_basis(|basis| self.diff_with(t, y, d, basis))
    }
}

thread_local! {
    /// One basis buffer per thread for the right-hand sides: an allocation per stage
    /// otherwise.
    static BASIS: std::cell::RefCell<Vec<Vector3<f64>>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// Runs `f` with this thread's basis buffer, empty (a fresh one should it be in use).
pub fn with_basis<R>(f: impl FnOnce(&mut Vec<Vector3<f64>>) -> R) -> R {
    BASIS.with(|cell| match cell.try_borrow_mut() {
        Ok(mut basis) => {
            basis.clear();
            f(&mut basis)
        }
        Err(_) => f(&mut Vec::new()),
    })
}

/// A [`Dynamics`] as a [`Variational`] model without parameters: its own partials, at a
/// fixed mass.
pub struct Natural<'a> {
    pub dynamics: &'a Dynamics,
    pub epoch: Epoch,
    pub mass_kg: f64,
}

impl Variational for Natural<'_> {
    fn context(&self, t_s: f64, x: &[f64]) -> StateContext {
        StateContext::from_state(self.epoch, t_s, x, self.mass_kg)
    }

    fn evaluate(
        &self,
        ctx: &StateContext,
        _basis: &mut Vec<Vector3<f64>>,
    ) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
        let (gr, gv) = self.dynamics.partials(ctx);
        (self.dynamics.acceleration(ctx), gr, gv)
    }
}

/// The mass of the variational propagations, kg: the models of an orbit fit have no
/// mass-dependent force, so any mass serves; this one is the simulator's default.
pub const VARIATIONAL_MASS_KG: f64 = 1000.0;

struct Plain<'a> {
    dynamics: &'a Dynamics,
    epoch: Epoch,
}

impl ODE<f64, [f64; 6]> for Plain<'_> {
    fn diff(&self, t: f64, y: &[f64; 6], d: &mut [f64; 6]) {
        let ctx = StateContext::from_state(self.epoch, t, y, VARIATIONAL_MASS_KG);
        let a = self.dynamics.acceleration(&ctx);
        *d = [y[3], y[4], y[5], a.x, a.y, a.z];
    }
}

/// The states (r, v) of `dynamics` from `x0` at `t = 0` (`epoch`) at `times` (sorted, s from
/// `epoch`, none before 0), by [`Integrator::advance_sampled`].
pub fn propagate(
    dynamics: &Dynamics,
    epoch: Epoch,
    x0: &Vector6<f64>,
    times: &[f64],
    settings: &IntegratorSettings,
) -> Result<Vec<Vector6<f64>>, IntegrationError> {
    let rhs = Plain { dynamics, epoch };
    let mut integrator = Integrator::new(settings)?;
    let y = [x0[0], x0[1], x0[2], x0[3], x0[4], x0[5]];
    let mut out = Vec::with_capacity(times.len());
    let t1 = times.last().copied().unwrap_or(0.0);
    integrator.advance_sampled(&rhs, 0.0, t1, y, times, |_, y| {
        out.push(Vector6::from_row_slice(y))
    })?;
    Ok(out)
}

/// A state (r, v) and its 6x6 state-transition matrix from the initial state.
pub type StateAndStm = (Vector6<f64>, Matrix6<f64>);

/// The states (r, v) of `dynamics` from `x0` at `t = 0` (`epoch`) and their 6x6
/// state-transition matrices from `x0`, at `times` (sorted, s from `epoch`, none before 0),
/// by [`Integrator::advance_sampled`].
pub fn propagate_stm(
    dynamics: &Dynamics,
    epoch: Epoch,
    x0: &Vector6<f64>,
    times: &[f64],
    settings: &IntegratorSettings,
) -> Result<Vec<StateAndStm>, IntegrationError> {
    let model = Natural {
        dynamics,
        epoch,
        mass_kg: VARIATIONAL_MASS_KG,
    };
    let rhs = VariationalEquations(&model);
    let mut integrator = Integrator::new(settings)?;
    let mut out = Vec::with_capacity(times.len());
    let t1 = times.last().copied().unwrap_or(0.0);
    integrator.advance_sampled(&rhs, 0.0, t1, rhs.initial(x0), times, |_, y| {
        out.push((
            Vector6::from_row_slice(&y[..6]),
            Matrix6::from_row_slice(&y[6..42]),
        ))
    })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::MU_EARTH;
    use crate::dynamics::gravity::{TwoBody, Zonal};
    use crate::dynamics::kepler::{self, Elements};

    fn epoch() -> Epoch {
        Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, hifitime::TimeScale::TT)
    }

    fn leo() -> Vector6<f64> {
        let el = Elements {
            a_km: 7000.0,
            e: 0.01,
            i_deg: 51.6,
            raan_deg: 10.0,
            argp_deg: 20.0,
            nu_deg: 30.0,
        };
        let (r, v) = el.to_state(MU_EARTH).unwrap();
        Vector6::new(r.x, r.y, r.z, v.x, v.y, v.z)
    }

    #[test]
    fn defaults_are_valid_and_stated_once() {
        let d = IntegratorSettings::default();
        assert_eq!(d.validate(), Ok(()));
        assert_eq!(IntegratorSettings::builder().build(), Ok(d));
        // A scenario's empty [integrator] table takes the same defaults.
        let parsed: IntegratorSettings = toml::from_str("").unwrap();
        assert_eq!(parsed, d);
        let parsed: IntegratorSettings = toml::from_str("max_step_s = 60.0").unwrap();
        assert_eq!(parsed.max_step_s, 60.0);
        assert_eq!(parsed.rtol, d.rtol);
    }

    #[test]
    fn non_finite_negative_and_out_of_range_settings_are_refused() {
        let b = IntegratorSettings::builder;
        let refused = [
            (b().rtol(f64::NAN).build(), "rtol"),
            (b().rtol(0.0).build(), "rtol"),
            (b().rtol(1.0).build(), "rtol"),
            (b().rtol(-1e-9).build(), "rtol"),
            (b().atol(f64::INFINITY).build(), "atol"),
            (b().atol(-1e-12).build(), "atol"),
            (b().initial_step_s(0.0).build(), "initial_step_s"),
            (b().initial_step_s(f64::NAN).build(), "initial_step_s"),
            (b().max_step_s(-600.0).build(), "max_step_s"),
            (b().max_step_s(f64::INFINITY).build(), "max_step_s"),
            (b().max_steps(0).build(), "max_steps"),
        ];
        for (result, key) in refused {
            let e = result.expect_err(key);
            assert_eq!(e.key, key);
            let message = e.to_string();
            assert!(
                message.contains(key) && message.contains("expected"),
                "{message}"
            );
        }
        // The propagator refuses them too, before integrating anything.
        let bad = IntegratorSettings {
            atol: -1.0,
            ..Default::default()
        };
        let d = Dynamics::new(vec![Box::new(TwoBody { mu: MU_EARTH })]);
        let err = propagate(&d, epoch(), &leo(), &[10.0], &bad).unwrap_err();
        assert!(matches!(err, IntegrationError::Settings(ref s) if s.key == "atol"));
        assert!(std::error::Error::source(&err).is_some());
    }

    #[test]
    fn two_body_states_match_kepler() {
        let d = Dynamics::new(vec![Box::new(TwoBody { mu: MU_EARTH })]);
        let x0 = leo();
        let times: Vec<f64> = (0..=20).map(|k| k as f64 * 600.0).collect();
        let states = propagate(&d, epoch(), &x0, &times, &IntegratorSettings::default()).unwrap();
        let (r0, v0) = (x0.fixed_rows::<3>(0).into(), x0.fixed_rows::<3>(3).into());
        for (t, x) in times.iter().zip(&states) {
            let (rk, _) = kepler::propagate(&r0, &v0, MU_EARTH, *t);
            // rtol 1e-12 over two orbits: 1e-12 of 7000 km per step accumulates to well
            // below 1e-6 km (measured ~1e-8).
            let err = (x.fixed_rows::<3>(0) - rk).norm();
            assert!(err < 1e-6, "t = {t}: {err:e} km");
        }
        // With the STM the states are the same integration's (a finer error norm over 42
        // components, so equal to the integrator tolerance, not bit for bit).
        let with = propagate_stm(&d, epoch(), &x0, &times, &IntegratorSettings::default()).unwrap();
        for ((x, _), y) in with.iter().zip(&states) {
            assert!((x - y).norm() < 1e-6, "{:e}", (x - y).norm());
        }
    }

    #[test]
    fn stm_matches_central_differences_of_the_propagation() {
        // J2 so that the gradient is not two-body's alone.
        let d = Dynamics::new(vec![
            Box::new(TwoBody { mu: MU_EARTH }),
            Box::new(Zonal::new(2)),
        ]);
        let settings = IntegratorSettings::default();
        let x0 = leo();
        let times = [0.0, 1500.0, 3000.0, 6000.0];
        let stm = propagate_stm(&d, epoch(), &x0, &times, &settings).unwrap();
        assert_eq!(stm[0].1, Matrix6::identity());
        // The tolerance, from the integrator's: each propagation's position error is at
        // most about rtol |r| = 1e-12 x 7000 km = 7e-9 km, so a central difference with step h
        // carries at most 7e-9 / h of it (uncorrelated worst case; the two propagations'
        // errors are in fact nearly equal): 7e-6 for the position columns (h = 1e-3 km,
        // entries of order 1 to 10) and 7e-3 km per km/s for the velocity columns (h = 1e-6
        // km/s, entries of order t ~ 1e3 s), i.e. below 1e-5 of each column's largest entry.
        // The difference's own truncation error, h^2 |d^3 x / d x0^3| / 6, is ~1e-12 of it.
        // So 1e-4 of the column's largest entry (at least 1) leaves a margin of 10.
        for (c, h) in [
            (0, 1e-3),
            (1, 1e-3),
            (2, 1e-3),
            (3, 1e-6),
            (4, 1e-6),
            (5, 1e-6),
        ] {
            let mut plus = x0;
            let mut minus = x0;
            plus[c] += h;
            minus[c] -= h;
            let p = propagate(&d, epoch(), &plus, &times, &settings).unwrap();
            let m = propagate(&d, epoch(), &minus, &times, &settings).unwrap();
            for k in 1..times.len() {
                let fd = (p[k] - m[k]) / (2.0 * h);
                let col = stm[k].1.column(c).into_owned();
                let scale = col.amax().max(1.0);
                let err = (fd - col).amax();
                assert!(
                    err <= 1e-4 * scale,
                    "column {c} at t = {}: |fd - stm| = {err:e}, scale {scale:e}",
                    times[k]
                );
            }
        }
    }

    #[test]
    fn the_step_budget_ends_a_propagation_with_a_typed_error() {
        let d = Dynamics::new(vec![Box::new(TwoBody { mu: MU_EARTH })]);
        let few = IntegratorSettings::builder().max_steps(3).build().unwrap();
        let err = propagate(&d, epoch(), &leo(), &[6000.0, 12000.0], &few).unwrap_err();
        assert!(
            matches!(
                err,
                IntegrationError::Solver {
                    source: SolverFailure::MaxSteps { .. },
                    ..
                } | IntegrationError::StepBudget { .. }
            ),
            "{err:?}"
        );
    }
}

#[cfg(test)]
mod dense_tests {
    use super::*;
    use crate::dynamics::MU_EARTH;
    use crate::dynamics::gravity::Zonal;
    use crate::dynamics::kepler::Elements;

    /// The dense output at 10-s samples against step end points at each sample (the
    /// propagation cut at every output): a LEO under J2..J6 over 6 hours, rtol = atol = 1e-12.
    #[test]
    fn dense_output_matches_step_end_points() {
        let el = Elements {
            a_km: 7000.0,
            e: 0.01,
            i_deg: 51.6,
            raan_deg: 10.0,
            argp_deg: 20.0,
            nu_deg: 30.0,
        };
        let (r, v) = el.to_state(MU_EARTH).unwrap();
        let x0 = Vector6::new(r.x, r.y, r.z, v.x, v.y, v.z);
        let dynamics = Dynamics::new(vec![
            Box::new(crate::dynamics::gravity::TwoBody { mu: MU_EARTH }),
            Box::new(Zonal::new(6)),
        ]);
        let epoch = Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, hifitime::TimeScale::TT);
        let times: Vec<f64> = (0..2161).map(|k| k as f64 * 10.0).collect();
        let s = IntegratorSettings {
            initial_step_s: Some(60.0),
            max_step_s: 300.0,
            ..IntegratorSettings::default()
        };
        let dense = propagate(&dynamics, epoch, &x0, &times, &s).unwrap();
        let rhs = Plain {
            dynamics: &dynamics,
            epoch,
        };
        let mut integrator = Integrator::new(&s).unwrap();
        let (mut t, mut y) = (0.0, [x0[0], x0[1], x0[2], x0[3], x0[4], x0[5]]);
        let mut worst: f64 = 0.0;
        for (k, &target) in times.iter().enumerate() {
            y = integrator.advance(&rhs, t, target, y).unwrap();
            t = target;
            let d = (Vector3::new(y[0], y[1], y[2]) - dense[k].fixed_rows::<3>(0)).norm();
            worst = worst.max(d);
        }
        // rtol 1e-12 over ~190 steps of ~2 min at 7000 km: a global error of at most
        // 190 * 1e-12 * 7000 km = 1.3e-6 km; measured 5.1e-8, the natural-step integration's
        // own end-point difference (the crate's uncorrected interpolant: 4.9e-5 km).
        assert!(worst < 1.3e-6, "dense output off by {worst:e} km");
    }
}
