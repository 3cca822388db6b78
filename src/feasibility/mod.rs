//! Thrust-feasibility screening: can a propulsion system fly a candidate trajectory, and if
//! not, where and by how much does it fall short (THEORY section 9)?
//!
//! A candidate is a sampled trajectory with, at every sample `k`, the rows `A_k u_k = c_k`
//! it prescribes for the control `u_k` (km/s^2, Earth-centred inertial axes): the complete
//! set `u_k = a_obs - a_model` for an ephemeris (the inverse machinery's raw estimate), or
//! the constraint rows of a `kappa control` scenario evaluated along its minimum-norm
//! trajectory (`c_k = b_k - A_k a_natural`). The achievable set of the [`Capability`] at
//! sample `k` is the sum of the engine's ball `|u_e| <= T / m_k` (with per-axis limits),
//! the sail's cone and the tether's disc. The screening program is
//!
//! ```text
//! minimise   sum_k |u_e,k| dt_k
//! subject to A_k (u_e,k + u_s,k + u_t,k) = c_k,  u_e,k in E_k(m_k),  u_s,k in S_k,  u_t,k in T_k
//!            sum_k |u_e,k| dt_k <= dV_budget
//! ```
//!
//! **Separation.** Without the budget the program separates into one small cone program per
//! sample. With it, the Lagrangian with multiplier `lambda >= 0` on the budget is
//! `(1 + lambda) sum_k |u_e,k| dt_k - lambda dV_budget`, whose minimisers are the
//! per-sample minimisers for every `lambda`: the budget is either slack (`lambda = 0`) or
//! violated by the separable optimum, which is then the proof of infeasibility. No coupled
//! program is ever needed.
//!
//! **Mass.** The engine's limits grow as propellant is spent (`m(t) = m0 exp(-dV(t) / (g0
//! Isp))`). kappa uses a stated conservative bound rather than a convexification: the limits
//! at sample `k` are evaluated at `m0 exp(-dV_lo(t_k) / (g0 Isp))`, with `dV_lo` a lower
//! bound on the delta-V any admissible control has spent by `t_k`: for an engine-only
//! capability `|u_e| >= |A^+ c|` (the minimum-norm control), so `dV_lo` is its integral;
//! with a sail or tether present the engine may spend nothing, so `dV_lo = 0` (initial
//! mass). Every control kappa calls feasible is therefore flyable at its true mass; an
//! infeasible verdict is exact when the candidate prescribes the control completely
//! (there is then one control and one mass history) and otherwise holds for every control
//! that does not burn more propellant than needed before the failing sample.
//!
//! **Sail.** The flat sail's achievable set (force along the sail normal, magnitude
//! `(1 + rho) P A cos^2 theta`, theta the angle from the Sun line, never sunward) is not
//! convex; kappa uses the inner convex approximation `{u : u . s >= |u| cos theta_max,
//! |u| <= (1 + rho) P A cos^2 theta_max / m}`, with `s` the anti-Sun direction, P the
//! solar pressure scaled by the inverse square of the distance and zero in umbra (conical
//! shadow). It assumes the sail can lower its force below the flat-sail value in a given
//! direction (reflectivity control, as IKAROS flew); the set lies inside the true one, so a
//! feasible verdict is safe.
//!
//! **Tether.** `u_t` perpendicular to the local field of the IGRF-13 tilted dipole, with
//! `|u_t| <= I L |B| / m` (the tether can be oriented freely within the plane).
//!
//! **Uncertainty.** With a confidence level, the demand is `|u| + z sigma <= u_max` (z the
//! one-sided normal quantile from statrs, sigma the largest per-axis 1-sigma of the
//! required control from the fit); see `program` for how the margin enters the cones.

pub(crate) mod capability;
pub(crate) mod program;
pub(crate) mod solver;

use hifitime::Epoch;
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::Serialize;

use capability::Limits;
pub use capability::{AxisFrame, Capability, PerAxis, Sail};
pub use program::Prescribed;
use program::{BlockOutcome, Goal, SampleProblem, SolverStats, Split};
pub use solver::{ClarabelSettings, ClarabelStatus};

use crate::fundamental::constraints::Rows;
use crate::numeric::Tolerance;
use crate::time::format_epoch;

/// A failure of the screening (never a verdict).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FeasibilityError {
    /// The prescribed rows contradict each other (rank-deficient and inconsistent).
    #[error(
        "candidate {candidate}: the prescribed rows are inconsistent at sample {sample} (t = {t_s} s): |A A^+ c - c| = {residual:.3e} km/s^2 against terms of {scale:.3e}"
    )]
    Inconsistent {
        candidate: String,
        sample: usize,
        t_s: f64,
        residual: f64,
        scale: f64,
    },
    /// A quantity the capability needs is undefined at a sample.
    #[error("candidate {candidate}: {quantity} is undefined at sample {sample} (t = {t_s} s)")]
    Degenerate {
        candidate: String,
        sample: usize,
        t_s: f64,
        quantity: &'static str,
    },
    /// Clarabel stopped without a solution or a certificate.
    #[error(
        "candidate {candidate}: the cone program failed at sample {sample} (t = {t_s} s): clarabel status {status}"
    )]
    Solver {
        candidate: String,
        sample: usize,
        t_s: f64,
        status: ClarabelStatus,
    },
    /// A returned solution violates its constraints in physical units.
    #[error(
        "candidate {candidate}: inaccurate solution at sample {sample} (t = {t_s} s): {quantity} violated by {violation:.3e} of the sample's scale"
    )]
    Inaccurate {
        candidate: String,
        sample: usize,
        t_s: f64,
        quantity: &'static str,
        violation: f64,
    },
    /// The closed form was requested where it does not give the optimum.
    #[error(
        "candidate {candidate}: the closed form needs an engine-only capability without per-axis limits, or a completely prescribed control and a single subsystem; use --method cone"
    )]
    NotClosedForm { candidate: String },
    /// The candidate's states are not Earth-centred inertial, which the sail and tether need.
    #[error(
        "candidate {candidate}: a sail or tether capability needs Earth-centred inertial states; this candidate is in {frame}"
    )]
    NotEarthInertial { candidate: String, frame: String },
    /// The confidence of the uncertainty option is outside (0.5, 1).
    #[error("screen settings: confidence {value} is not in (0.5, 1)")]
    Confidence { value: f64 },
    /// Blocks of no sample.
    #[error("screen settings: block must be >= 1")]
    Block { block: usize },
    /// A Clarabel setting ([`ClarabelSettings`]) is outside its range.
    #[error("screen settings: clarabel {setting} is {value}; expected {expected}")]
    SolverSetting {
        setting: &'static str,
        value: f64,
        expected: &'static str,
    },
    /// A number given to override the capability, or a setting, is outside its domain.
    #[error("{quantity} is {value}; expected {expected}")]
    Override {
        quantity: &'static str,
        value: f64,
        expected: &'static str,
    },
    /// A candidate folder holds no candidate.
    #[error("{}: a folder without candidate files", path.display())]
    EmptyFolder { path: std::path::PathBuf },
    /// The screen's model names a force that only `analyze` estimates.
    #[error(
        "model `{spec}`: known forces only (gravity, sun, moon): srp and drag are estimated by analyze, and the screen's required control is everything the model leaves out"
    )]
    EstimatedForceInModel { spec: String },
}

/// One sample of a candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct Demand {
    /// Seconds in the candidate's time base (its `t` column, or from its first epoch).
    pub t_s: f64,
    pub epoch: Epoch,
    /// Earth-centred inertial state, km and km/s.
    pub r: Vector3<f64>,
    pub v: Vector3<f64>,
    pub prescribed: Prescribed,
    /// 1-sigma of the required control, km/s^2 (largest axis; 0 when exact).
    pub sigma_km_s2: f64,
}

/// Where a candidate came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum CandidateKind {
    /// An ephemeris: the complete control from the inverse machinery.
    Ephemeris,
    /// A `kappa control` scenario: its constraint rows along its trajectory.
    Scenario,
}

/// A candidate trajectory and what it demands of the propulsion.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub name: String,
    pub kind: CandidateKind,
    /// The frame of the states; sail and tether need an Earth-centred inertial one.
    pub frame: String,
    pub earth_inertial: bool,
    pub samples: Vec<Demand>,
    /// Whether the samples' epochs are real (false: a CSV `t` column with no epoch, read
    /// from J2000 TT), so that plots may show their calendar.
    pub origin_stated: bool,
}

/// Tolerance of the consistency of prescribed rows, relative to the size of their terms
/// (see [`prescribe`]): `{abs 0, rel 1e-6}`.
pub const CONSISTENCY: Tolerance = Tolerance {
    abs: 0.0,
    rel: 1e-6,
};

/// How far outside its pointing cone the closed form lets a sail's control lie, relative
/// to the cone's bound `cos(cone) |u|`: `{abs 0, rel 1e-12}`, rounding of the dot product.
pub const SAIL_CONE: Tolerance = Tolerance {
    abs: 0.0,
    rel: 1e-12,
};

/// How far out of the plane perpendicular to the field the closed form lets a tether's
/// control lie, relative to |u|: `{abs 0, rel 1e-9}`.
pub const TETHER_PLANE: Tolerance = Tolerance {
    abs: 0.0,
    rel: 1e-9,
};

/// How far below 1 the gauge of a sample with a certificate of infeasibility may lie
/// before the two are said to disagree: `{abs 1e-4, rel 0}` (of a ratio of 1).
pub const GAUGE_AGREEMENT: Tolerance = Tolerance {
    abs: 1e-4,
    rel: 0.0,
};

/// Reduces rows `A u = c` to the minimum-norm solution and an orthonormal basis of the row
/// space (SVD of the k x 3 matrix, rows normalised first), or returns the inconsistency
/// `|A A^+ c - c|` (normalised rows) and its scale. `rhs_scale` is the size of the terms
/// `c` was formed from (|b| + |A| |a| for `c = b - A a`, per unit row): rows that are
/// dependent (the curvature's `[v]x` has rank 2) must agree to 1e-6 of those terms, not of
/// `c` after their cancellation. Along an integrated trajectory they agree only to the
/// integrator's drift (a velocity leaving the held plane by 2e-9 of the terms after 18
/// minutes in `fixtures/control/leo-log-spiral.toml`); contradictory constraints miss by
/// O(1). Within the tolerance the least-squares `u_min` is the forward engine's control.
pub fn prescribe(rows: &Rows, rhs_scale: f64, tol: &Tolerance) -> Result<Prescribed, (f64, f64)> {
    let k = rows.a.len();
    if k == 0 {
        return Ok(Prescribed {
            u_min: Vector3::zeros(),
            basis: [Vector3::x(), Vector3::y(), Vector3::z()],
            rank: 0,
        });
    }
    let norms: Vec<f64> = rows.a.iter().map(|r| r.norm()).collect();
    let unit = |i: usize| if norms[i] > 0.0 { 1.0 / norms[i] } else { 1.0 };
    let scaled: Vec<nalgebra::RowVector3<f64>> = (0..k).map(|i| rows.a[i] * unit(i)).collect();
    let c: Vec<f64> = (0..k).map(|i| rows.b[i] * unit(i)).collect();
    let svd = crate::numeric::svd_rows3(&scaled);
    let (sv, v) = (svd.0, svd.1);
    let smax = sv[0];
    let thr = tol.threshold(smax).max(f64::MIN_POSITIVE);
    let (u_min, _) = crate::numeric::pinv_rows3(&svd, &c, thr);
    let residual = scaled
        .iter()
        .zip(&c)
        .map(|(r, ci)| ((r * u_min)[(0, 0)] - ci).powi(2))
        .sum::<f64>()
        .sqrt();
    let c_norm = c.iter().map(|x| x * x).sum::<f64>().sqrt();
    let scale = c_norm.max(smax * u_min.norm()).max(rhs_scale);
    if residual > CONSISTENCY.threshold(scale.max(f64::MIN_POSITIVE)) {
        return Err((residual, scale));
    }
    let mut basis = [Vector3::zeros(); 3];
    let mut rank = 0;
    for (i, &s) in sv.iter().enumerate() {
        if s > thr && rank < 3 {
            basis[rank] = v[i];
            rank += 1;
        }
    }
    Ok(Prescribed { u_min, basis, rank })
}

/// A completely prescribed control (`u = c`).
pub fn complete(u: Vector3<f64>) -> Prescribed {
    Prescribed {
        u_min: u,
        basis: [Vector3::x(), Vector3::y(), Vector3::z()],
        rank: 3,
    }
}

/// How the per-sample problems are solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The closed form where it is exact, else the cone program.
    #[default]
    Auto,
    /// Always clarabel.
    Cone,
    /// The closed form (an error where it does not apply).
    ClosedForm,
}

/// Settings of a screening run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScreenSettings {
    /// Confidence of the uncertainty-aware check, in (0.5, 1); `None` (default) demands
    /// |u| <= u_max for the required control itself.
    pub confidence: Option<f64>,
    /// Default [`Method::Auto`].
    pub method: Method,
    /// Samples per clarabel program. Default 64.
    pub block: usize,
    /// Rank tolerance of the prescribed rows. Default `{abs 0, rel 1e-12}`.
    #[serde(skip)]
    pub tolerance: Tolerance,
    /// The settings of every Clarabel program. Default [`ClarabelSettings::DEFAULT`].
    pub clarabel: ClarabelSettings,
}

impl Default for ScreenSettings {
    fn default() -> Self {
        ScreenSettings {
            confidence: None,
            method: Method::Auto,
            block: 64,
            tolerance: Tolerance::default(),
            clarabel: ClarabelSettings::DEFAULT,
        }
    }
}

impl ScreenSettings {
    /// The normal quantile z of the confidence (0 without).
    pub fn z(&self) -> Result<f64, FeasibilityError> {
        use statrs::distribution::{ContinuousCDF, Normal};
        match self.confidence {
            None => Ok(0.0),
            Some(c) if c > 0.5 && c < 1.0 => Ok(Normal::standard().inverse_cdf(c)),
            Some(c) => Err(FeasibilityError::Confidence { value: c }),
        }
    }

    /// The settings, or the first one out of its range: the confidence, the block size,
    /// Clarabel's settings.
    pub fn validate(&self) -> Result<(), FeasibilityError> {
        self.z()?;
        if self.block == 0 {
            return Err(FeasibilityError::Block { block: self.block });
        }
        self.clarabel.validate()
    }
}

/// Why a stretch of a candidate is infeasible.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cause {
    /// The required acceleration exceeds what is available (ratio > 1).
    Magnitude,
    /// No scale of the achievable set contains it: a sunward demand on a sail, a demand
    /// along the field on a tether, or no subsystem able to act (a sail in umbra).
    Direction,
    /// The delta-V budget is spent.
    Budget,
}

/// A maximal run of infeasible samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Interval {
    pub start_s: f64,
    pub stop_s: f64,
    pub start_epoch: String,
    pub stop_epoch: String,
    pub first_sample: usize,
    pub samples: usize,
    /// Largest ratio of required to available acceleration in the run (`null`: direction).
    pub worst_ratio: Option<f64>,
    pub cause: Cause,
}

/// The verdict on one candidate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    pub feasible: bool,
    /// The method that was used.
    pub method: Method,
    pub samples: usize,
    /// Largest ratio of required to available acceleration (`None`: infinite, a direction
    /// the achievable set never reaches), its sample, time and epoch.
    pub worst_ratio: Option<f64>,
    pub worst_sample: usize,
    pub worst_t_s: f64,
    pub worst_epoch: String,
    /// 1 - worst ratio: the fraction of the available acceleration left at the tightest
    /// sample (negative when infeasible; `None` with an infinite ratio).
    pub margin: Option<f64>,
    pub infeasible_intervals: Vec<Interval>,
    /// Largest ratio of the minimum-norm demand |A^+ c| to the sum of the subsystems'
    /// largest accelerations, directions ignored: how far the magnitude alone falls short
    /// (informative where the worst ratio is a direction failure).
    pub magnitude_ratio: f64,
    /// Engine delta-V of the control (trapezoidal), km/s, the budget and what is left.
    pub delta_v_km_s: f64,
    pub dv_budget_km_s: Option<f64>,
    pub dv_margin_km_s: Option<f64>,
    /// Mass at the end of the candidate for that delta-V, kg.
    pub final_mass_kg: f64,
    /// The normal quantile of the uncertainty option (0 without).
    pub z: f64,
    pub solver: SolverStats,
    /// Per sample: the ratio (infinite for a direction failure).
    #[serde(skip)]
    pub ratio: Vec<f64>,
    /// Per sample: its time, s, the demand |A^+ c| plus the uncertainty margin, km/s^2, and
    /// the sum of the subsystems' largest accelerations (directions ignored), km/s^2: what
    /// the report plots.
    #[serde(skip)]
    pub t_s: Vec<f64>,
    #[serde(skip)]
    pub demand_km_s2: Vec<f64>,
    #[serde(skip)]
    pub available_km_s2: Vec<f64>,
    /// The epoch of t = 0 (the first sample's epoch less its t).
    #[serde(skip)]
    pub origin: Option<hifitime::Epoch>,
}

/// What one sample came to.
#[derive(Debug, Clone, Copy)]
struct SampleResult {
    feasible: bool,
    split: Split,
}

/// Cumulative trapezoidal integral of `f` over the sample times.
fn cumulative(t: &[f64], f: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(t.len());
    let mut acc = 0.0;
    for k in 0..t.len() {
        if k > 0 {
            acc += 0.5 * (f[k - 1] + f[k]) * (t[k] - t[k - 1]);
        }
        out.push(acc);
    }
    out
}

/// The closed-form membership check of an engine-only capability without per-axis limits:
/// the ratio (|u_k| + margin_k) / (T / m_k) at every sample, with m_k the rocket-equation
/// mass of the control's own delta-V. Returns the ratios and the total delta-V, km/s. This
/// is the hot loop the benchmark measures.
pub fn closed_form_engine(
    t_s: &[f64],
    u_norm: &[f64],
    margin: &[f64],
    thrust_n: f64,
    mass_kg: f64,
    exhaust_km_s: f64,
    ratio: &mut [f64],
) -> f64 {
    let thrust_km = thrust_n / 1000.0;
    let mut dv = 0.0;
    let mut prev = 0.0;
    for k in 0..t_s.len() {
        if k > 0 {
            dv += 0.5 * (prev + u_norm[k]) * (t_s[k] - t_s[k - 1]);
        }
        prev = u_norm[k];
        let m = mass_kg * (-dv / exhaust_km_s).exp();
        ratio[k] = (u_norm[k] + margin[k]) * m / thrust_km;
    }
    dv
}

/// Screens one candidate against a capability.
pub fn screen(
    c: &Candidate,
    cap: &Capability,
    settings: &ScreenSettings,
) -> Result<Verdict, FeasibilityError> {
    settings.validate()?;
    let z = settings.z()?;
    if (cap.sail.is_some() || cap.tether.is_some()) && !c.earth_inertial {
        return Err(FeasibilityError::NotEarthInertial {
            candidate: c.name.clone(),
            frame: c.frame.clone(),
        });
    }
    let n = c.samples.len();
    let t: Vec<f64> = c.samples.iter().map(|s| s.t_s).collect();
    let margin: Vec<f64> = c.samples.iter().map(|s| z * s.sigma_km_s2).collect();
    let u_norm: Vec<f64> = c
        .samples
        .iter()
        .map(|s| s.prescribed.u_min.norm())
        .collect();
    let exhaust = cap.exhaust_km_s();
    let complete_all = c.samples.iter().all(|s| s.prescribed.rank == 3);
    let single = [
        cap.max_thrust_n > 0.0,
        cap.sail.is_some(),
        cap.tether.is_some(),
    ]
    .iter()
    .filter(|&&x| x)
    .count()
        == 1;
    let ball_only = cap.engine_only() && cap.per_axis.is_none();
    let closed_ok = ball_only || (single && complete_all);
    let method = match settings.method {
        Method::Auto if closed_ok => Method::ClosedForm,
        Method::Auto => Method::Cone,
        Method::ClosedForm if !closed_ok => {
            return Err(FeasibilityError::NotClosedForm {
                candidate: c.name.clone(),
            });
        }
        m => m,
    };
    // Mass upper bound from the delta-V lower bound.
    let dv_lo = if cap.engine_only() {
        cumulative(&t, &u_norm)
    } else {
        vec![0.0; n]
    };
    let limits: Vec<Limits> = c
        .samples
        .par_iter()
        .zip(&dv_lo)
        .map(|(s, &d)| cap.limits(s.epoch, &s.r, &s.v, cap.mass_kg * (-d / exhaust).exp()))
        .collect();
    if cap.per_axis.is_some()
        && let Some(k) = limits
            .iter()
            .position(|l| l.engine.as_ref().is_some_and(|e| e.axes.is_none()))
    {
        return Err(FeasibilityError::Degenerate {
            candidate: c.name.clone(),
            sample: k,
            t_s: t[k],
            quantity: "the per-axis local frame (zero angular momentum or speed)",
        });
    }
    let problems: Vec<SampleProblem<'_>> = c
        .samples
        .iter()
        .zip(&limits)
        .zip(&margin)
        .map(|((s, l), &m)| SampleProblem {
            prescribed: &s.prescribed,
            limits: l,
            margin: m,
        })
        .collect();
    let mut stats = SolverStats::default();
    let results: Vec<SampleResult> = match method {
        Method::ClosedForm if ball_only => {
            let mut ratio = vec![0.0; n];
            closed_form_engine(
                &t,
                &u_norm,
                &margin,
                cap.max_thrust_n,
                cap.mass_kg,
                exhaust,
                &mut ratio,
            );
            c.samples
                .iter()
                .zip(ratio)
                .map(|(s, r)| SampleResult {
                    feasible: r <= 1.0,
                    split: Split {
                        engine: s.prescribed.u_min,
                        ratio: r,
                        ..Default::default()
                    },
                })
                .collect()
        }
        Method::ClosedForm | Method::Auto => problems.iter().map(closed_form_sample).collect(),
        Method::Cone => {
            let parts: Vec<Result<(Vec<SampleResult>, SolverStats), FeasibilityError>> = problems
                .par_chunks(settings.block)
                .enumerate()
                .map(|(b, chunk)| solve_chunk(c, b * settings.block, chunk, &settings.clarabel))
                .collect();
            let mut all = Vec::with_capacity(n);
            for p in parts {
                let (r, s) = p?;
                all.extend(r);
                stats.add(&s);
            }
            all
        }
    };
    Ok(verdict(c, cap, method, z, &t, &limits, results, stats))
}

/// The closed form at one sample whose control is completely prescribed, for a single
/// subsystem (the engine ball alone goes through [`closed_form_engine`]).
fn closed_form_sample(p: &SampleProblem<'_>) -> SampleResult {
    let u = p.prescribed.u_min;
    let l = p.limits;
    let mut split = Split::default();
    let mut direction_ok = true;
    if l.engine.is_some() {
        split.engine = u;
    } else if let Some(s) = &l.sail {
        split.sail = u;
        direction_ok =
            u.norm() == 0.0 || s.away.dot(&u) >= s.cos_cone * u.norm() * (1.0 - SAIL_CONE.rel);
    } else if let Some(tt) = &l.tether {
        split.tether = u;
        direction_ok = tt.field.dot(&u).abs() <= TETHER_PLANE.threshold(u.norm());
    }
    split.ratio = if direction_ok {
        program::split_ratio(&split, p)
    } else {
        f64::INFINITY
    };
    SampleResult {
        feasible: split.ratio <= 1.0,
        split,
    }
}

/// Solves a block of samples. A block is first solved fast (clarabel without iterative
/// refinement); a solution that fails the check in physical units, or a failed solve, is
/// retried with refinement; a block that is infeasible (or still fails) is bisected, so
/// that k infeasible samples in a block of B cost O(k log B) programs. A single infeasible
/// sample is measured with the gauge program.
fn solve_chunk(
    c: &Candidate,
    first: usize,
    chunk: &[SampleProblem<'_>],
    settings: &ClarabelSettings,
) -> Result<(Vec<SampleResult>, SolverStats), FeasibilityError> {
    let mut stats = SolverStats::default();
    let mut out = Vec::with_capacity(chunk.len());
    solve_range(c, first, chunk, settings, &mut stats, &mut out)?;
    Ok((out, stats))
}

fn solve_range(
    c: &Candidate,
    first: usize,
    chunk: &[SampleProblem<'_>],
    settings: &ClarabelSettings,
    stats: &mut SolverStats,
    out: &mut Vec<SampleResult>,
) -> Result<(), FeasibilityError> {
    use ClarabelStatus as SolverStatus;
    let bisect = |stats: &mut SolverStats, out: &mut Vec<SampleResult>| {
        stats.fallbacks += 1;
        let half = chunk.len() / 2;
        solve_range(c, first, &chunk[..half], settings, stats, out)?;
        solve_range(c, first + half, &chunk[half..], settings, stats, out)
    };
    let solvable =
        |p: &SampleProblem<'_>| p.limits.engine.is_some() || sail_or_tether_active(p.limits);
    if chunk.len() == 1 && !solvable(&chunk[0]) {
        // Nothing can act here: feasible only for a zero demand.
        let zero = chunk[0].prescribed.u_min.norm() == 0.0;
        out.push(SampleResult {
            feasible: zero,
            split: Split {
                ratio: if zero { 0.0 } else { f64::INFINITY },
                ..Default::default()
            },
        });
        return Ok(());
    }
    if !chunk.iter().all(solvable) {
        return bisect(stats, out);
    }
    let mut last = SolverStatus::Unsolved;
    let mut inaccurate = None;
    for accurate in [false, true] {
        match program::solve_block(chunk, Goal::MinDeltaV, settings, accurate, stats) {
            BlockOutcome::Solved(splits) => match checked(chunk, &splits, stats) {
                Ok(results) => {
                    out.extend(results);
                    return Ok(());
                }
                Err(e) => inaccurate = Some(e),
            },
            BlockOutcome::Infeasible => {
                last = SolverStatus::PrimalInfeasible;
                break;
            }
            BlockOutcome::Failed(st) => last = st,
        }
    }
    if chunk.len() > 1 {
        return bisect(stats, out);
    }
    let k = first;
    let t_s = c.samples[k].t_s;
    let fail = |status: SolverStatus| FeasibilityError::Solver {
        candidate: c.name.clone(),
        sample: k,
        t_s,
        status,
    };
    if let Some((quantity, violation)) = inaccurate
        && last == SolverStatus::Unsolved
    {
        return Err(FeasibilityError::Inaccurate {
            candidate: c.name.clone(),
            sample: k,
            t_s,
            quantity,
            violation,
        });
    }
    // Infeasible, or the solver stopped short: the gauge program (always feasible thanks
    // to its elastic slack) decides with a solution that is checked like any other.
    let gauge = match program::solve_block(chunk, Goal::Gauge, settings, true, stats) {
        BlockOutcome::Solved(s) => s[0],
        BlockOutcome::Infeasible => return Err(fail(SolverStatus::PrimalInfeasible)),
        BlockOutcome::Failed(st) => return Err(fail(st)),
    };
    if gauge.ratio > 1.0 {
        out.push(SampleResult {
            feasible: false,
            split: gauge,
        });
        return Ok(());
    }
    if last == SolverStatus::PrimalInfeasible && gauge.ratio < 1.0 - GAUGE_AGREEMENT.threshold(1.0)
    {
        // The certificate and the gauge disagree: no verdict can be trusted.
        return Err(fail(last));
    }
    // The minimum-delta-V solve failed but the gauge found a control within the limits:
    // feasible, with that (not delta-V-optimal, so conservative) control.
    let mut results = checked(chunk, &[gauge], stats).map_err(|(quantity, violation)| {
        FeasibilityError::Inaccurate {
            candidate: c.name.clone(),
            sample: k,
            t_s,
            quantity,
            violation,
        }
    })?;
    stats.gauge_substitutions += 1;
    out.append(&mut results);
    Ok(())
}

fn sail_or_tether_active(l: &Limits) -> bool {
    l.sail.as_ref().is_some_and(|s| s.radius > 0.0)
        || l.tether.as_ref().is_some_and(|t| t.radius > 0.0)
}

/// Checks solved splits against the true constraints in physical units; on failure, the
/// quantity and its violation.
fn checked(
    chunk: &[SampleProblem<'_>],
    splits: &[Split],
    stats: &mut SolverStats,
) -> Result<Vec<SampleResult>, (&'static str, f64)> {
    let mut out = Vec::with_capacity(splits.len());
    for (s, p) in splits.iter().zip(chunk) {
        let v = program::violation(s, p);
        stats.max_violation_rel = stats.max_violation_rel.max(v);
        let over = s.ratio - 1.0;
        if v > program::CHECK_TOLERANCE {
            return Err(("a prescribed row, the pointing cone or the tether plane", v));
        }
        if over > program::CHECK_TOLERANCE {
            return Err(("a magnitude limit", over));
        }
        out.push(SampleResult {
            feasible: true,
            split: Split {
                ratio: s.ratio.min(1.0),
                ..*s
            },
        });
    }
    Ok(out)
}

#[allow(clippy::too_many_arguments)]
fn verdict(
    c: &Candidate,
    cap: &Capability,
    method: Method,
    z: f64,
    t: &[f64],
    limits: &[Limits],
    results: Vec<SampleResult>,
    solver: SolverStats,
) -> Verdict {
    let n = results.len();
    let ratio: Vec<f64> = results.iter().map(|r| r.split.ratio).collect();
    let engine: Vec<f64> = results
        .iter()
        .zip(&c.samples)
        .map(|(r, s)| {
            if r.feasible || r.split.ratio.is_finite() {
                r.split.engine.norm()
            } else if cap.max_thrust_n > 0.0 {
                s.prescribed.u_min.norm()
            } else {
                0.0
            }
        })
        .collect();
    let dv_cum = cumulative(t, &engine);
    let delta_v = dv_cum.last().copied().unwrap_or(0.0);
    let mut bad: Vec<Option<Cause>> = results
        .iter()
        .map(|r| {
            (!r.feasible).then_some(if r.split.ratio.is_finite() {
                Cause::Magnitude
            } else {
                Cause::Direction
            })
        })
        .collect();
    if let Some(budget) = cap.dv_budget_km_s
        && let Some(k) = dv_cum.iter().position(|&d| d > budget)
    {
        for b in bad.iter_mut().skip(k) {
            b.get_or_insert(Cause::Budget);
        }
    }
    let mut intervals = Vec::new();
    let mut k = 0;
    while k < n {
        let Some(cause) = bad[k] else {
            k += 1;
            continue;
        };
        let start = k;
        let mut worst: Option<f64> = Some(0.0);
        while k < n && bad[k] == Some(cause) {
            worst = match (worst, ratio[k].is_finite()) {
                (Some(w), true) => Some(w.max(ratio[k])),
                _ => None,
            };
            k += 1;
        }
        intervals.push(Interval {
            start_s: t[start],
            stop_s: t[k - 1],
            start_epoch: format_epoch(c.samples[start].epoch),
            stop_epoch: format_epoch(c.samples[k - 1].epoch),
            first_sample: start,
            samples: k - start,
            worst_ratio: if cause == Cause::Budget { None } else { worst },
            cause,
        });
    }
    let (mut wk, mut wr) = (0, 0.0_f64);
    for (k, &r) in ratio.iter().enumerate() {
        if r > wr || (r.is_infinite() && wr.is_finite()) {
            wk = k;
            wr = r;
        }
    }
    let finite = wr.is_finite();
    let feasible = bad.iter().all(Option::is_none);
    let available: Vec<f64> = limits
        .iter()
        .map(|l| {
            l.engine.as_ref().map_or(0.0, |e| e.radius)
                + l.sail.as_ref().map_or(0.0, |x| x.radius)
                + l.tether.as_ref().map_or(0.0, |x| x.radius)
        })
        .collect();
    let demand: Vec<f64> = c
        .samples
        .iter()
        .map(|s| s.prescribed.u_min.norm() + z * s.sigma_km_s2)
        .collect();
    let magnitude_ratio = c
        .samples
        .iter()
        .zip(&available)
        .map(|(s, &avail)| {
            let need = s.prescribed.u_min.norm();
            if need == 0.0 {
                0.0
            } else if avail > 0.0 {
                need / avail
            } else {
                f64::INFINITY
            }
        })
        .fold(0.0, f64::max);
    Verdict {
        feasible,
        method,
        samples: n,
        worst_ratio: finite.then_some(wr),
        worst_sample: wk,
        worst_t_s: t.get(wk).copied().unwrap_or(0.0),
        worst_epoch: c
            .samples
            .get(wk)
            .map(|s| format_epoch(s.epoch))
            .unwrap_or_default(),
        margin: finite.then_some(1.0 - wr),
        infeasible_intervals: intervals,
        magnitude_ratio,
        delta_v_km_s: delta_v,
        dv_budget_km_s: cap.dv_budget_km_s,
        dv_margin_km_s: cap.dv_budget_km_s.map(|b| b - delta_v),
        final_mass_kg: cap.mass_kg * (-delta_v / cap.exhaust_km_s()).exp(),
        z,
        solver,
        ratio,
        t_s: t.to_vec(),
        demand_km_s2: demand,
        available_km_s2: available,
        origin: c
            .samples
            .first()
            .filter(|_| c.origin_stated)
            .map(|s| crate::time::add_ns(s.epoch, -(s.t_s * 1e9).round() as i64)),
    }
}

/// Velocities by central differences of the positions (one-sided at the ends), for the
/// local axes of per-axis limits when the ephemeris has none: 1 m noise over 10 s tilts
/// the axes by ~1e-5 rad.
fn differenced_velocity(e: &crate::ephemeris::Ephemeris) -> Vec<Vector3<f64>> {
    let n = e.len();
    (0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
            if a == b {
                Vector3::zeros()
            } else {
                (e.positions[b] - e.positions[a]) / (e.t_s(b) - e.t_s(a))
            }
        })
        .collect()
}

/// A sample of an observed candidate: the control is the estimate `a`, known to the
/// largest of its per-axis sigmas.
fn observed_demand(
    (t_s, epoch): (f64, Epoch),
    (r, v): (Vector3<f64>, Vector3<f64>),
    a: Vector3<f64>,
    sigma: &Vector3<f64>,
) -> Demand {
    Demand {
        t_s,
        epoch,
        r,
        v,
        prescribed: complete(a),
        sigma_km_s2: sigma.x.max(sigma.y).max(sigma.z),
    }
}

fn observed(name: &str, frame: String, samples: Vec<Demand>, origin_stated: bool) -> Candidate {
    Candidate {
        name: name.to_string(),
        kind: CandidateKind::Ephemeris,
        frame,
        earth_inertial: true,
        samples,
        origin_stated,
    }
}

impl Candidate {
    /// A `kappa control` scenario's run: at each output state the control must satisfy
    /// the scenario's rows `A u = b - A a_natural`.
    pub fn from_controlled(
        name: &str,
        run: &crate::control::Controlled,
        tol: &Tolerance,
    ) -> Result<Candidate, FeasibilityError> {
        let e = &run.ephemeris;
        let vel = e.velocities.as_deref().unwrap_or(&[]);
        let mut samples = Vec::with_capacity(e.len());
        for k in 0..e.len() {
            let rows = &run.rows[k];
            let a = run.natural[k];
            let rhs_scale = rows
                .a
                .iter()
                .zip(&rows.b)
                .map(|(row, &b)| {
                    let n = row.norm();
                    if n > 0.0 {
                        (b.abs() + n * a.norm()) / n
                    } else {
                        b.abs()
                    }
                })
                .fold(0.0, f64::max);
            let reduced = Rows {
                a: rows.a.clone(),
                b: rows
                    .a
                    .iter()
                    .zip(&rows.b)
                    .map(|(row, &b)| b - (row * a)[(0, 0)])
                    .collect(),
            };
            let prescribed = prescribe(&reduced, rhs_scale, tol).map_err(|(residual, scale)| {
                FeasibilityError::Inconsistent {
                    candidate: name.to_string(),
                    sample: k,
                    t_s: e.t_s(k),
                    residual,
                    scale,
                }
            })?;
            samples.push(Demand {
                t_s: e.t_s(k),
                epoch: e.epoch(k),
                r: e.positions[k],
                v: vel.get(k).copied().unwrap_or_default(),
                prescribed,
                sigma_km_s2: 0.0,
            });
        }
        Ok(Candidate {
            name: name.to_string(),
            kind: CandidateKind::Scenario,
            frame: e.frame.name.clone(),
            earth_inertial: run.earth_inertial,
            samples,
            origin_stated: true,
        })
    }

    /// Observed arcs (Earth-centred inertial) and their analyses: the control must be the
    /// best estimate of the hidden acceleration (inside a fitted burn, the burn; elsewhere
    /// the retained force models plus the smoothed remainder), known to its sigma.
    pub fn from_analysis(
        name: &str,
        arcs: &[(&crate::ephemeris::Ephemeris, &crate::inverse::ArcAnalysis)],
    ) -> Candidate {
        let mut samples = Vec::new();
        let mut frame = String::new();
        for (e, an) in arcs {
            frame = e.frame.name.clone();
            let vel = e
                .velocities
                .clone()
                .unwrap_or_else(|| differenced_velocity(e));
            for (k, a) in an.samples.iter().enumerate() {
                samples.push(observed_demand(
                    (a.t_s, a.epoch),
                    (e.positions[k], vel[k]),
                    a.a,
                    &a.sigma,
                ));
            }
        }
        observed(
            name,
            frame,
            samples,
            arcs.iter().all(|(e, _)| e.origin_stated),
        )
    }

    /// An observed arc (Earth-centred inertial) and its raw estimate: the control must be
    /// the raw per-sample hidden acceleration, known to its sigma.
    pub fn from_evidence(
        name: &str,
        arcs: &[(&crate::ephemeris::Ephemeris, &crate::inverse::Evidence)],
    ) -> Candidate {
        let mut samples = Vec::new();
        let mut frame = String::new();
        for (e, ev) in arcs {
            frame = e.frame.name.clone();
            for (k, d) in ev.derivatives.iter().enumerate() {
                samples.push(observed_demand(
                    (e.t_s(k), e.epoch(k)),
                    (d.r, d.v),
                    ev.hidden[k],
                    &ev.sigma[k],
                ));
            }
        }
        observed(
            name,
            frame,
            samples,
            arcs.iter().all(|(e, _)| e.origin_stated),
        )
    }
}
