//! Smoothing fit of positions (and velocities): an [`Ephemeris`] arc becomes a
//! [`SmoothTrajectory`] giving r, v, a and jerk, each with its 1-sigma, at any time in the arc.
//!
//! Generic mode: a penalised B-spline of degree 5 (a P-spline, Eilers & Marx 1996) on uniform
//! knots, one per median sampling step, with a 5th-order difference penalty. The penalty's
//! null space is the quartics, so no end condition forces the acceleration or the jerk to
//! zero (the trap of natural cubic splines). Time is scaled to knot units and positions to O(1)
//! (mean removed, divided by their RMS spread) before anything is assembled. The normal
//! equations (B^T W B + lambda P) c = B^T W y are banded (half-bandwidth 5); their factor is
//! the R of a banded Givens QR of the weighted data rows and the penalty's difference rows
//! sqrt(lambda) D ([`banded::BandedQr`], O(N)), never an LDL^T of the formed matrix, whose
//! rounding at heavy weights (or with velocity rows 1e4 times the positions') gave negative
//! pivots; the band of the inverse (Takahashi recursion) gives both the trace of the hat
//! matrix and the Bayesian (Wahba 1983) variance of every derivative.
//!
//! Velocities, when the input has them, are rows of their own, weighted by their own noise:
//! w_v = (sigma_r / sigma_v)^2 in the scaled units, each sigma estimated from its own series
//! (or given) and floored at its own [`NoiseFloor`]. Velocities whose noise cannot be
//! estimated are left out, and [`NoiseEstimate::velocity_method`] says so.
//!
//! The smoothing weight: first the one that minimises the unbiased risk estimate
//! `RSS + 2 sigma^2 tr(H)` (Mallows' C_p) when the noise sigma is known, given (`--sigma-km`)
//! or estimated, or generalised cross-validation `N RSS / (N - tr H)^2` on request; then, for
//! Earth orbits in an inertial frame, the one that minimises the mean squared *acceleration*
//! error over the arc (bias measured on a Kepler proxy of the arc, plus the Bayesian
//! variance). It is lighter than the position choice, by 0.6 to 0.9 decades on the fixtures:
//! the ends, where the bias of a derivative grows fastest, weigh in the mean. Elsewhere the
//! position choice is shifted by the median of those shifts ([`ACCELERATION_SHIFT_DECADES`]).
//! Every solve is refined iteratively with a compensated residual
//! ([`banded::Banded::refinement_residual`]); without that, rounding in the heavily weighted
//! penalty mimicked bias, and the choices came out 1 to 2 decades off. The noise
//! estimate, when not given, comes from the data: the k-th differences of each coordinate on
//! uniformly spaced stretches have variance C(2k, k) sigma^2 for white noise, while the orbit's
//! contribution falls as (n dt)^k; sigma is the smallest of the robust (MAD-based) estimates
//! for k = 3..=16, which is the first k where the orbit no longer dominates. No sigma, given
//! or estimated, is taken below the input's [`NoiseFloor`] (its printed digits and the
//! integrator's tolerance); one whose square overflows or underflows is refused
//! ([`check_sigma`]).
//!
//! Robustness: iteratively reweighted least squares with Huber weights on the norm of each
//! sample's residual vector in sigmas (threshold 2.8, the 95 % point of chi with 3 degrees of
//! freedom); samples beyond `outlier_sigma` (default 5, a chi-3 tail probability of 1e-5) are
//! listed as outliers.

pub mod banded;
pub mod bspline;
pub mod reference;
pub mod velocities;

use hifitime::Epoch;
use nalgebra::{Matrix4, Vector3};
use serde::Serialize;

use banded::{Banded, BandedQr, Ldlt};
use bspline::{DEGREE, basis, difference_penalty};

use crate::dynamics::{MU_EARTH, kepler};
use crate::ephemeris::{Ephemeris, Frame, FrameKind};

/// How the smoothing weight is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Smoothing {
    /// Minimise the unbiased risk estimate with the known or estimated noise (default).
    Ubre,
    /// Generalised cross-validation (no noise level needed).
    Gcv,
}

/// Settings of the fit. Defaults in [`FitSettings::default`].
#[derive(Debug, Clone, Serialize)]
pub struct FitSettings {
    /// Position noise (1 sigma per coordinate), km. Default: estimated from the data.
    pub sigma_km: Option<f64>,
    /// Velocity noise, km/s. Default: estimated from the data when velocities are used.
    pub sigma_km_s: Option<f64>,
    /// Default UBRE.
    pub smoothing: Smoothing,
    /// Order of the difference penalty. Default 5 (quartic null space): measured on the LEO
    /// fixtures at 1 m, it halves the end-dominated acceleration error of order 4.
    pub penalty_order: usize,
    /// Knot spacing, s. Default: the median sampling step.
    pub knot_spacing_s: Option<f64>,
    /// Fit velocities jointly when the ephemeris has them. Default true.
    pub use_velocities: bool,
    /// Huber-weighted IRLS. Default true.
    pub robust: bool,
    /// Residual norm (in sigmas) beyond which a sample is listed as an outlier. Default 5.
    pub outlier_sigma: f64,
    /// A fixed smoothing weight (log10, relative to tr G / tr P) instead of a search.
    pub log10_lambda: Option<f64>,
    /// Choose the smoothing for the acceleration (see [`fit_generic`]) when the arc is an
    /// Earth orbit in an inertial frame. Default true.
    pub target_acceleration: bool,
    /// The smallest noise the fit assumes, per observation type. Default: [`noise_floor`] of
    /// the input (a residual fit about a reference orbit takes the original input's).
    pub noise_floor: Option<NoiseFloor>,
}

impl Default for FitSettings {
    fn default() -> Self {
        FitSettings {
            sigma_km: None,
            sigma_km_s: None,
            smoothing: Smoothing::Ubre,
            penalty_order: 5,
            knot_spacing_s: None,
            use_velocities: true,
            robust: true,
            outlier_sigma: 5.0,
            target_acceleration: true,
            log10_lambda: None,
            noise_floor: None,
        }
    }
}

/// Why a fit could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("object {object}: {found} samples; the smoothing fit needs at least {needed}")]
    TooFewSamples {
        object: String,
        found: usize,
        needed: usize,
    },
    #[error(
        "object {object}: the normal equations are singular to working precision at knot {index} (pivot {pivot:e}, {relative:e} of its diagonal): the data do not constrain that part of the arc at this smoothing weight"
    )]
    Singular {
        object: String,
        index: usize,
        pivot: f64,
        /// The pivot over the diagonal entry of the normal matrix in its row.
        relative: f64,
    },
    #[error("object {object}: {quantity} is singular: {detail}")]
    Degenerate {
        object: String,
        quantity: String,
        detail: String,
    },
    #[error("object {object}: {what} did not converge in {iterations} iterations: {detail}")]
    NoConvergence {
        object: String,
        what: String,
        iterations: usize,
        detail: String,
    },
    #[error(
        "object {object}: the reference orbit did not converge: RMS position residual {rms_km:.3} km after {iterations} iterations (limit {limit_km} km); the arc is too long for one orbit of the model, or the model is wrong"
    )]
    NotConverged {
        object: String,
        iterations: usize,
        rms_km: f64,
        limit_km: f64,
    },
    #[error("object {object}: {quantity} is {value}, expected {expected}")]
    BadSetting {
        object: String,
        quantity: String,
        value: f64,
        expected: String,
    },
}

/// The noise level used, and how it was obtained.
#[derive(Debug, Clone, Serialize)]
pub struct NoiseEstimate {
    /// The position sigma used, km.
    pub sigma_km: f64,
    /// `given` or `differences:K` (the difference order that gave the estimate), followed by
    /// `, raised to the floor` when the floor exceeded it.
    pub method: String,
    /// sqrt(RSS / (N - tr H)) after the fit, km: a check on the estimate.
    pub residual_sigma_km: f64,
    /// Velocity sigma used, km/s, when velocities were fitted.
    pub sigma_km_s: Option<f64>,
    /// How the velocity sigma was obtained, as `method`; or why the velocities of the input
    /// were not fitted. None when the input has none (or `use_velocities` is off).
    pub velocity_method: Option<String>,
    /// The floor applied (see [`noise_floor`]).
    pub floor: NoiseFloor,
}

/// The smallest noise an input can be assumed to have, per coordinate, from what limits any
/// comparison of it with a model orbit:
///
/// - the printed digits: a value printed with d decimals carries a rounding error uniform
///   over +-10^-d / 2, of standard deviation q = 10^-d / sqrt(12); printed to full double
///   precision (the shortest round-trip form kappa writes) the spacing of doubles at the
///   largest coordinate takes the place of 10^-d;
/// - the integrator: the reference orbit and the batch are integrated by DOP853 at relative
///   tolerance [`INTEGRATOR_RTOL`] (absolute the same, in km), which keeps each step's local
///   error per coordinate below about rtol |r|; two integrations of one orbit (a simulated
///   input and kappa's model of it) cannot be trusted to agree better. Measured: noise-free
///   two-body LEO over 6 h fitted with two-body, RMS position residual 2.5e-11 km; GEO over
///   3 days, 1.4e-10 km; against rtol R = 7.1e-9 and 4.2e-8 km: the floor is conservative.
///
/// floor = sqrt(q^2 + (rtol R)^2), R the largest |r| of the arc; for velocities the same with
/// their own printed digits and the largest |v|. A noise estimate (or a given sigma) below it
/// is raised to it, and no effect on the positions smaller than it is called significant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NoiseFloor {
    /// Position floor per coordinate, km.
    pub position_km: f64,
    /// Resolution of the printed positions, km: 10^-d with d the most decimals any sampled
    /// coordinate needs, or 0 when printed to full double precision.
    pub position_resolution_km: f64,
    /// Velocity floor per coordinate, km/s (None without velocities).
    pub velocity_km_s: Option<f64>,
    /// Resolution of the printed velocities, km/s (0: full double precision).
    pub velocity_resolution_km_s: Option<f64>,
}

/// Relative (and absolute, km and km/s) tolerance of every DOP853 integration the fit and the
/// inverse stage make: the reference orbit ([`reference`]) and the batch
/// ([`crate::inverse::batch`]). `kappa simulate` integrates at the same tolerance.
pub const INTEGRATOR_RTOL: f64 = 1e-12;

/// At most this many values per coordinate are read by [`decimal_resolution`] (evenly
/// spread): the most decimals any of them needs is the file's resolution, and 1e4 values
/// with d decimals all ending in 0 has probability 1e-10000.
const RESOLUTION_SAMPLES: usize = 10_000;

/// The resolution of printed values (10^-d, d the most decimals any of them needs, d <= 17),
/// or 0 when some value needs more digits than a double resolves at its magnitude (printed to
/// full precision). A value x needs d decimals when x 10^d is an integer to within the
/// rounding of the product (4 of its ulps); the test is made only while x 10^d < 2^42, so
/// that an ulp of the product stays below 1e-3 and "integer" keeps its meaning.
pub fn decimal_resolution(values: impl Iterator<Item = f64> + Clone) -> f64 {
    let count = values.clone().count();
    let stride = (count / RESOLUTION_SAMPLES).max(1);
    let mut most = 0i32;
    for x in values.step_by(stride) {
        if !x.is_finite() {
            continue;
        }
        let mut found = None;
        let mut scale = 1.0f64;
        for d in 0..=17 {
            let p = x.abs() * scale;
            if p >= (1u64 << 42) as f64 {
                break;
            }
            let ulp = if p > 0.0 {
                f64::EPSILON * p
            } else {
                f64::MIN_POSITIVE
            };
            if (p - p.round()).abs() <= 4.0 * ulp {
                found = Some(d);
                break;
            }
            scale *= 10.0;
        }
        match found {
            Some(d) => most = most.max(d),
            None => return 0.0,
        }
    }
    10f64.powi(-most)
}

/// The spacing of doubles at `x` (its ulp).
fn ulp(x: f64) -> f64 {
    let x = x.abs();
    if x == 0.0 || !x.is_finite() {
        return 0.0;
    }
    let next = f64::from_bits(x.to_bits() + 1);
    next - x
}

/// The floor for one observation type: values `v` (vectors), their largest norm.
fn type_floor(v: &[Vector3<f64>]) -> (f64, f64) {
    let coords = v.iter().flat_map(|x| [x.x, x.y, x.z]);
    let resolution = decimal_resolution(coords.clone());
    let largest = v.iter().map(|x| x.norm()).fold(0.0, f64::max);
    let largest_coordinate = coords.map(f64::abs).fold(0.0, f64::max);
    let spacing = resolution.max(ulp(largest_coordinate));
    let quantisation = spacing / 12f64.sqrt();
    let integrator = INTEGRATOR_RTOL * largest;
    (quantisation.hypot(integrator), resolution)
}

/// The noise floor of an ephemeris (see [`NoiseFloor`]).
pub fn noise_floor(e: &Ephemeris) -> NoiseFloor {
    let (position_km, position_resolution_km) = type_floor(&e.positions);
    let vel = e.velocities.as_ref().map(|v| type_floor(v));
    NoiseFloor {
        position_km,
        position_resolution_km,
        velocity_km_s: vel.map(|x| x.0),
        velocity_resolution_km_s: vel.map(|x| x.1),
    }
}

/// Refuses a noise level whose square overflows or underflows (to zero or a subnormal), in
/// its own unit or in the fit's scaled units (`scale`: the unit's size in the fit), or that
/// is negative or not finite. 0 is allowed (noise-free: the floor applies).
pub fn check_sigma(object: &str, quantity: &str, value: f64, scale: f64) -> Result<(), FitError> {
    let square_ok = |x: f64| {
        let q = x * x;
        x == 0.0 || (q.is_finite() && q >= f64::MIN_POSITIVE)
    };
    if value.is_finite() && value >= 0.0 && square_ok(value) && square_ok(value / scale) {
        return Ok(());
    }
    Err(FitError::BadSetting {
        object: object.to_string(),
        quantity: quantity.to_string(),
        value,
        expected: format!(
            "0 or a positive noise level whose square is a finite normal number ({:.1e} to {:.1e}), also relative to the data's scale {scale:e}",
            f64::MIN_POSITIVE.sqrt(),
            f64::MAX.sqrt()
        ),
    })
}

/// A sample whose residual exceeded the outlier threshold.
#[derive(Debug, Clone, Serialize)]
pub struct Outlier {
    pub index: usize,
    pub t_s: f64,
    /// Norm of the sample's residual vector, in sigmas.
    pub sigmas: f64,
}

/// r, v, a, jerk at one time, with per-coordinate 4x4 covariances of (r, v, a, j).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Derivatives {
    pub t_s: f64,
    pub r: Vector3<f64>,
    pub v: Vector3<f64>,
    pub a: Vector3<f64>,
    pub j: Vector3<f64>,
    /// Covariance of (r_c, v_c, a_c, j_c) for each coordinate c; coordinates are independent.
    pub cov: [Matrix4<f64>; 3],
}

impl Derivatives {
    /// 1-sigma of derivative `order` (0 position .. 3 jerk) for each coordinate.
    pub fn sigma(&self, order: usize) -> Vector3<f64> {
        Vector3::new(
            self.cov[0][(order, order)].sqrt(),
            self.cov[1][(order, order)].sqrt(),
            self.cov[2][(order, order)].sqrt(),
        )
    }
}

/// A smooth trajectory fitted to one arc.
#[derive(Debug, Clone)]
pub struct SmoothTrajectory {
    pub object: String,
    pub frame: Frame,
    pub center: String,
    /// The ephemeris' time origin; times are seconds from it.
    pub origin: Epoch,
    /// Times of the fitted samples, s.
    pub sample_times_s: Vec<f64>,
    /// First knot time and knot spacing, s.
    pub t0_s: f64,
    pub h_s: f64,
    pub intervals: usize,
    mean_km: Vector3<f64>,
    scale_km: f64,
    coef: [Vec<f64>; 3],
    inverse_band: Banded,
    /// Noise sigma in scaled units (sigma_km / scale).
    sigma_scaled: f64,
    /// log10 of the smoothing weight used (relative to tr G / tr P).
    pub log10_lambda: f64,
    /// log10 of the weight that minimises the position risk (UBRE or GCV).
    pub log10_lambda_position: f64,
    /// `acceleration` or `position`: which criterion chose `log10_lambda`.
    pub lambda_choice: String,
    /// Effective degrees of freedom tr(H) per coordinate.
    pub effective_dof: f64,
    pub noise: NoiseEstimate,
    pub outliers: Vec<Outlier>,
    pub settings: FitSettings,
    /// In reference-orbit mode, the fitted reference orbit: the spline then holds the residual.
    pub reference: Option<reference::Reference>,
    /// Per derivative order (r, v, a, j): the ratio of the frequentist variance
    /// sigma^2 b^T A^-1 G A^-1 b to the Bayesian sigma^2 b^T A^-1 b, computed exactly on an
    /// equivalent uniform problem (see [`frequentist_ratio`]); the reported covariances are
    /// the Bayesian ones scaled by these ratios.
    pub variance_ratio: [f64; 4],
    /// How the robust reweighting ended (see [`ROBUST_PASSES`]).
    pub reweighting: Reweighting,
}

/// Huber threshold on the residual norm in sigmas: the 95 % point of the chi distribution
/// with 3 degrees of freedom (2.80), so that 95 % of clean samples keep full weight.
pub const HUBER_CHI3: f64 = 2.8;

/// Minimum number of samples for a fit.
pub const MIN_SAMPLES: usize = 20;

/// Passes of the robust reweighting at most (the first with the weight search): a fixed
/// budget, as Huber's iteratively reweighted least squares is an approximation here, not a
/// solve to convergence. It has settled when no weight moves by 1e-3 (3 to 6 passes on the
/// noisy fixtures). Where it does not settle within the budget the fit stands, and
/// [`SmoothTrajectory::reweighting`] says so with how many weights still move: measured on
/// the ISS OEM, the weights of a segment whose misfit is 200 times its noise estimate
/// oscillate without end (119 still moving after 50 passes), and a robust scale that makes
/// them settle moves the reboost's start by 60 s; an error would refuse an analysis that
/// finds the reboost to 18 s.
pub const ROBUST_PASSES: usize = 5;

/// How the robust reweighting ended.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reweighting {
    /// Passes made (the first with the weight search).
    pub passes: usize,
    /// Whether no weight moved by more than 1e-3 in the last pass (always true when the fit
    /// is not robust).
    pub settled: bool,
    /// Weights that moved by more than 1e-3 in the last pass, and the largest move.
    pub weights_moving: usize,
    pub largest_change: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// At most this many differences per order enter the noise estimate (evenly spread): the
/// median's relative standard error is then ~1 %.
pub const MAX_NOISE_DIFFERENCES: usize = 20_000;

/// Arcs longer than this choose their smoothing weight on their central part of this many
/// samples: the criteria are local (per knot), so the weight carries over, and the full arc
/// is then solved once with it.
pub const WEIGHT_SEARCH_SAMPLES: usize = 20_000;

/// Robust white-noise sigma of a series from its k-th differences on uniformly spaced
/// stretches (steps equal to the median within 1e-6), minimised over k = 3..=16. Returns
/// (sigma, k), or None with too few uniform stretches.
pub fn difference_noise(t: &[f64], x: &[f64]) -> Option<(f64, usize)> {
    let steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let h = median(steps.clone());
    let uniform: Vec<bool> = steps.iter().map(|s| ((s - h) / h).abs() < 1e-6).collect();
    let mut best: Option<(f64, usize)> = None;
    for k in 3..=16usize {
        let norm = (1..=k)
            .fold(1.0, |acc, i| acc * (k + i) as f64 / i as f64)
            .sqrt(); // sqrt(C(2k,k))
        let mut diffs = Vec::with_capacity(x.len().min(MAX_NOISE_DIFFERENCES));
        let stride = (x.len() / MAX_NOISE_DIFFERENCES).max(1);
        let mut i = 0;
        while i + k < x.len() {
            if uniform[i..i + k].iter().all(|&u| u) {
                let mut d = 0.0;
                let mut c = 1.0f64;
                for m in 0..=k {
                    // (-1)^(k-m) C(k, m) x_{i+m}
                    let sign = if (k - m) % 2 == 0 { 1.0 } else { -1.0 };
                    d += sign * c * x[i + m];
                    c = c * (k - m) as f64 / (m + 1) as f64;
                }
                diffs.push(d.abs());
            }
            i += stride;
        }
        if diffs.len() < 10 {
            continue;
        }
        let mid = diffs.len() / 2;
        let (_, med, _) = diffs.select_nth_unstable_by(mid, f64::total_cmp);
        let sigma = 1.4826 * *med / norm;
        if best.is_none_or(|(b, _)| sigma < b) {
            best = Some((sigma, k));
        }
    }
    best
}

/// Coefficients per coordinate, the factorisation, the weighted RSS and tr(H).
type Solved = ([Vec<f64>; 3], Ldlt, f64, f64);

/// The first basis index and the values of orders 0..=2 at one sample.
type SampleBasis = (usize, [[f64; DEGREE + 1]; 3]);

/// Shift (decades) from the position-optimal smoothing weight to the acceleration-optimal
/// one where no Kepler proxy measures it: the median of the shifts the acceleration
/// criterion makes on the Earth-orbit fixtures at 1 m and 10 m noise (measured with exact
/// solves: leo-coast -0.88 / -0.88, leo-burns 1 m -0.79, leo-thrust 10 m -0.88, geo-rtn
/// -0.74 / -0.82, gnss-srp -0.93 / -0.57; `kappa fit` prints both weights). A derivative is
/// estimated best with a lighter weight than the positions, by a factor that depends on the
/// penalty order and the derivative more than on the trajectory.
pub const ACCELERATION_SHIFT_DECADES: f64 = -0.8;

/// Iterative refinement steps of a solve at most (see [`Problem::solve`]), and the relative
/// size of a correction at which it stops (or when a step no longer halves the correction:
/// it has stalled at what the factor resolves). Most solves stop after two or three.
const REFINEMENT_STEPS: usize = 8;
const REFINEMENT_TOLERANCE: f64 = 1e-10;

/// A solve whose last refinement step still moved the coefficients (and so the fit, a convex
/// combination of them) by more than REFINEMENT_FAILURE of their size and by more than
/// REFINEMENT_FAILURE_SIGMAS noise sigmas has not converged: the factor is no
/// preconditioner at that weight. An error, not a result; the weight searches take it as
/// inadmissible. A correction that stalls below them (at the rounding the normal equations
/// allow: measured up to 1.4e-6 of the coefficients on the real GPS residual fits at their
/// lightest weights, 1e-4 of their noise) is the solve's working precision.
const REFINEMENT_FAILURE: f64 = 1e-6;
const REFINEMENT_FAILURE_SIGMAS: f64 = 1e-2;

/// The normal equations of one set of weights and, made when first needed, the QR factor
/// of their data rows.
struct Normal {
    g: Banded,
    rhs: [Vec<f64>; 3],
    data: std::cell::OnceCell<BandedQr>,
}

/// The smallest pivot, relative to its row's diagonal, at which the LDL^T of the formed
/// normal matrix G + lambda P is used. Forming and eliminating perturb the matrix by about
/// 10 epsilon of its diagonal, so a pivot of 1e-11 of it is good to ~2e-4, and so are the
/// selected inverse's entries that hang on it (the variances, the trace of the hat matrix;
/// the solves are refined anyway); below, the factor is made by rotations
/// ([`banded::BandedQr`]), whose perturbation is relative to each row and keeps the small
/// pivots' information that forming the matrix rounds away. The LDL^T costs a fraction of
/// the rotations, so it serves wherever it is good enough.
const LDLT_SAFE_RELATIVE_PIVOT: f64 = 1e-11;

struct Problem<'a> {
    u: Vec<f64>,
    /// Basis at every sample, computed once (orders 0..=2).
    basis: Vec<SampleBasis>,
    y: [Vec<f64>; 3],
    /// Velocity observations in scaled units (dx/du) and their weight.
    vel: Option<([Vec<f64>; 3], f64)>,
    weights: Vec<f64>,
    intervals: usize,
    penalty: Banded,
    penalty_order: usize,
    /// The noise sigma in the scaled units of the positions.
    sigma_scaled: f64,
    object: &'a str,
}

impl Problem<'_> {
    fn n_coef(&self) -> usize {
        self.intervals + DEGREE
    }

    /// The QR factor of the weighted data rows (R_G^T R_G = G), from which the factor of a
    /// heavy smoothing weight is made ([`Problem::factor`]).
    fn data_factor(&self) -> BandedQr {
        let k = self.n_coef();
        let mut data = BandedQr::zeros(k, DEGREE);
        for (i, (m, b)) in self.basis.iter().enumerate() {
            let w = self.weights[i];
            data.add_weighted_row(*m, &b[0], w);
            if let Some((_, wv)) = &self.vel {
                data.add_weighted_row(*m, &b[1], w * wv);
            }
        }
        data
    }

    /// The normal matrix G = B^T W B and the right-hand sides B^T W y.
    fn normal_matrix(&self) -> Normal {
        let k = self.n_coef();
        let mut g = Banded::zeros(k, DEGREE);
        let mut rhs = [vec![0.0; k], vec![0.0; k], vec![0.0; k]];
        for (i, (m, b)) in self.basis.iter().enumerate() {
            let (m, b) = (*m, b);
            let w = self.weights[i];
            for a in 0..=DEGREE {
                for c in 0..=a {
                    let mut x = w * b[0][a] * b[0][c];
                    if let Some((_, wv)) = &self.vel {
                        x += w * wv * b[1][a] * b[1][c];
                    }
                    g.add(m + a, m + c, x);
                }
                for d in 0..3 {
                    let mut r = w * b[0][a] * self.y[d][i];
                    if let Some((v, wv)) = &self.vel {
                        r += w * wv * b[1][a] * v[d][i];
                    }
                    rhs[d][m + a] += r;
                }
            }
        }
        Normal {
            g,
            rhs,
            data: std::cell::OnceCell::new(),
        }
    }

    /// The factorisation of G + lambda P: the LDL^T of the formed matrix while its pivots
    /// stay above [`LDLT_SAFE_RELATIVE_PIVOT`] of their diagonals; else the data rows' factor
    /// R_G and the penalty's difference rows sqrt(lambda) D, merged in column order and
    /// rotated into one R (see [`BandedQr`]). Forming G + lambda P at heavy weights (or with
    /// velocity rows 1e4 times the positions') rounds away the data's information on the
    /// penalty's null space: its LDL^T then gave negative pivots of a positive definite
    /// matrix.
    fn factor(&self, normal: &Normal, lambda: f64) -> Result<Ldlt, FitError> {
        if let Ok(f) = normal
            .g
            .plus_scaled(lambda, &self.penalty)
            .ldlt_with(LDLT_SAFE_RELATIVE_PIVOT)
        {
            return Ok(f);
        }
        let data = normal.data.get_or_init(|| self.data_factor());
        let k = self.n_coef();
        let q = self.penalty_order;
        let difference: Vec<f64> = (0..=q)
            .map(|i| {
                let c = bspline::binomial(q, i);
                if (q - i) % 2 == 0 { c } else { -c }
            })
            .collect();
        let mut r = BandedQr::zeros(k, DEGREE);
        let mut row = [0.0; DEGREE + 1];
        for j in 0..k {
            let (weight, len) = data.weighted_row(j, &mut row);
            r.add_weighted_row(j, &row[..len], weight);
            if j + q < k {
                r.add_weighted_row(j, &difference, lambda);
            }
        }
        let f = r.ldlt().map_err(|e| FitError::Singular {
            object: self.object.to_string(),
            index: e.index,
            pivot: e.pivot,
            relative: e.relative,
        })?;
        // A pivot below 1e-15 of the data's largest diagonal entry determines its coefficient
        // no better than the rounding of G x, which the refinement computes plainly: refused,
        // as the LDL^T of the formed matrix refuses one below 1e-15 of its own largest
        // diagonal (a coefficient the data barely reach, at a light weight).
        let largest = (0..k).map(|j| normal.g.get(j, j)).fold(0.0, f64::max);
        if let Some((j, d)) = f
            .pivots()
            .iter()
            .enumerate()
            .find(|(_, d)| **d <= 1e-15 * largest)
        {
            return Err(FitError::Singular {
                object: self.object.to_string(),
                index: j,
                pivot: *d,
                relative: *d / r.diagonal(j).max(f64::MIN_POSITIVE),
            });
        }
        Ok(f)
    }

    /// Solves for lambda; returns coefficients, factorisation, RSS (weighted), tr H.
    fn solve(&self, normal: &Normal, lambda: f64) -> Result<Solved, FitError> {
        let f = self.factor(normal, lambda)?;
        let coef = self.solve_with(&f, &normal.g, &normal.rhs, lambda)?;
        let rss = self.rss(&coef);
        let tr = f.selected_inverse().trace_product(&normal.g);
        Ok((coef, f, rss, tr))
    }

    /// The coefficients for the right-hand sides `rhs` with the factorisation `f` of
    /// g + lambda P, refined iteratively with the compensated residual: the factorisation of
    /// a matrix whose entries reach lambda C(10, 5) is only a preconditioner for the smooth
    /// part of the solution. Measured before this: the weighted RSS was not monotonic in
    /// lambda, and on 2e4 LEO samples at 1 m the fit left a 1 m systematic. Each step gains
    /// the factor's accuracy; it stops when the correction falls below 1e-10 of the
    /// coefficients.
    fn solve_with(
        &self,
        f: &Ldlt,
        g: &Banded,
        rhs: &[Vec<f64>; 3],
        lambda: f64,
    ) -> Result<[Vec<f64>; 3], FitError> {
        let mut coef = rhs.clone();
        for (d, (c, b)) in coef.iter_mut().zip(rhs).enumerate() {
            f.solve_in_place(c);
            let size = c
                .iter()
                .fold(0.0f64, |m, x| m.max(x.abs()))
                .max(f64::MIN_POSITIVE);
            let mut last = f64::INFINITY;
            for _ in 0..REFINEMENT_STEPS {
                let mut delta = Banded::refinement_residual(b, g, lambda, &self.penalty, c);
                f.solve_in_place(&mut delta);
                let worst = delta.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                c.iter_mut().zip(&delta).for_each(|(x, d)| *x += d);
                // Each step shrinks the error by ~1e-4 (measured on the LEO fixtures: first
                // corrections of 1e-5 to 1e-2 of the coefficients, then 1e-9, then 1e-13), so
                // after a correction of 1e-10 what is left is ~1e-14: nanometres in position.
                // A step that no longer halves the correction has met the rounding floor.
                let stalled = worst > 0.5 * last;
                last = worst;
                if worst <= REFINEMENT_TOLERANCE * size || stalled {
                    break;
                }
            }
            if !(last <= REFINEMENT_FAILURE * size
                || last <= REFINEMENT_FAILURE_SIGMAS * self.sigma_scaled)
            {
                return Err(FitError::NoConvergence {
                    object: self.object.to_string(),
                    what: format!(
                        "iterative refinement of the smoothing solve (coordinate {d}, lambda {lambda:e})"
                    ),
                    iterations: REFINEMENT_STEPS,
                    detail: format!(
                        "the last correction was {:e} of the coefficients' size and {:e} noise sigmas (accepted below {REFINEMENT_FAILURE:e} of the size or {REFINEMENT_FAILURE_SIGMAS:e} sigma)",
                        last / size,
                        last / self.sigma_scaled
                    ),
                });
            }
        }
        Ok(coef)
    }

    fn residuals(&self, coef: &[Vec<f64>; 3], i: usize) -> ([f64; 3], [f64; 3]) {
        let (m, b) = &self.basis[i];
        let m = *m;
        let mut rp = [0.0; 3];
        let mut rv = [0.0; 3];
        for d in 0..3 {
            let c = &coef[d][m..m + DEGREE + 1];
            let fit: f64 = (0..=DEGREE).map(|r| b[0][r] * c[r]).sum();
            rp[d] = self.y[d][i] - fit;
            if let Some((v, _)) = &self.vel {
                let fv: f64 = (0..=DEGREE).map(|r| b[1][r] * c[r]).sum();
                rv[d] = v[d][i] - fv;
            }
        }
        (rp, rv)
    }

    fn rss(&self, coef: &[Vec<f64>; 3]) -> f64 {
        let wv = self.vel.as_ref().map_or(0.0, |(_, w)| *w);
        (0..self.u.len())
            .map(|i| {
                let (rp, rv) = self.residuals(coef, i);
                self.weights[i]
                    * (rp.iter().map(|x| x * x).sum::<f64>()
                        + wv * rv.iter().map(|x| x * x).sum::<f64>())
            })
            .sum()
    }
}

/// Fits one arc (generic mode). The ephemeris should be a single arc (see
/// [`Ephemeris::split_arcs`]).
pub fn fit_generic(e: &Ephemeris, settings: &FitSettings) -> Result<SmoothTrajectory, FitError> {
    let n = e.len();
    if n < MIN_SAMPLES {
        return Err(FitError::TooFewSamples {
            object: e.object.clone(),
            found: n,
            needed: MIN_SAMPLES,
        });
    }
    if !(1..=DEGREE).contains(&settings.penalty_order) {
        return Err(FitError::BadSetting {
            object: e.object.clone(),
            quantity: "penalty order".into(),
            value: settings.penalty_order as f64,
            expected: format!("1 to {DEGREE} (the spline's degree)"),
        });
    }
    if n > WEIGHT_SEARCH_SAMPLES && settings.log10_lambda.is_none() {
        let start = (n - WEIGHT_SEARCH_SAMPLES) / 2;
        let central = e.slice(start, start + WEIGHT_SEARCH_SAMPLES);
        // The floor is the whole arc's (its largest radius, its digits).
        let whole = FitSettings {
            noise_floor: Some(settings.noise_floor.unwrap_or_else(|| noise_floor(e))),
            ..settings.clone()
        };
        let pilot = fit_generic(&central, &whole)?;
        let fixed = FitSettings {
            log10_lambda: Some(pilot.log10_lambda),
            ..whole
        };
        let mut full = fit_generic(e, &fixed)?;
        full.log10_lambda_position = pilot.log10_lambda_position;
        full.lambda_choice = format!(
            "{} (searched on the central {} samples)",
            pilot.lambda_choice, WEIGHT_SEARCH_SAMPLES
        );
        full.settings = settings.clone();
        return Ok(full);
    }
    let t = e.times_s();
    let t0 = t[0];
    let span = t[n - 1] - t0;
    let steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let h = settings.knot_spacing_s.unwrap_or_else(|| median(steps));
    if !(h.is_finite() && h > 0.0) {
        return Err(FitError::BadSetting {
            object: e.object.clone(),
            quantity: "knot spacing (s)".into(),
            value: h,
            expected: "a positive number of seconds".into(),
        });
    }
    // At most N - p - 1 intervals (N - 1 coefficients): the least-squares problem stays
    // overdetermined as lambda -> 0, so that noise-free data can be fitted as closely as the
    // spline allows instead of leaving the end coefficients to the penalty.
    let intervals = ((span / h).ceil() as usize).clamp(1, n - DEGREE - 1);
    let h = span / intervals as f64;
    let mean = e.positions.iter().sum::<Vector3<f64>>() / n as f64;
    let scale = (e
        .positions
        .iter()
        .map(|r| (r - mean).norm_squared())
        .sum::<f64>()
        / n as f64)
        .sqrt()
        .max(1e-3);
    let u: Vec<f64> = t.iter().map(|&ti| (ti - t0) / h).collect();
    let coords = |d: usize| -> Vec<f64> {
        e.positions
            .iter()
            .map(|r| (r[d] - mean[d]) / scale)
            .collect()
    };
    let y = [coords(0), coords(1), coords(2)];

    // Noise: per observation type, estimated (or given) and floored at what the printed
    // digits and the integrator allow (see [`NoiseFloor`]).
    let floor = settings.noise_floor.unwrap_or_else(|| noise_floor(e));
    let (estimate_km, mut method) = match settings.sigma_km {
        Some(s) => (s, "given".to_string()),
        None => {
            let mut est: Vec<(f64, usize)> = (0..3)
                .filter_map(|d| {
                    difference_noise(&t, &e.positions.iter().map(|r| r[d]).collect::<Vec<_>>())
                })
                .collect();
            est.sort_by(|a, b| a.0.total_cmp(&b.0));
            match est.get(est.len() / 2) {
                Some(&(s, k)) => (s, format!("differences:{k}")),
                None => (0.0, "none".to_string()),
            }
        }
    };
    check_sigma(&e.object, "position sigma (km)", estimate_km, scale)?;
    // The floor, and 1e-12 of the data's scale (which it exceeds for any orbit): the fit
    // stays well posed on data that the floor does not describe (all at one point).
    let sigma_km = estimate_km.max(floor.position_km).max(1e-12 * scale);
    if sigma_km > estimate_km {
        method.push_str(", raised to the floor");
    }
    let sigma_s = sigma_km / scale;
    check_sigma(&e.object, "position sigma (km)", sigma_km, scale)?;

    let mut velocity_method = None;
    let vel = match (&e.velocities, settings.use_velocities) {
        (Some(v), true) => {
            let (estimate, how) = match settings.sigma_km_s {
                Some(s) => (Some(s), "given".to_string()),
                None => {
                    let mut est: Vec<(f64, usize)> = (0..3)
                        .filter_map(|d| {
                            difference_noise(&t, &v.iter().map(|x| x[d]).collect::<Vec<_>>())
                        })
                        .collect();
                    est.sort_by(|a, b| a.0.total_cmp(&b.0));
                    match est.get(est.len() / 2) {
                        Some(&(s, k)) => (Some(s), format!("differences:{k}")),
                        None => (None, String::new()),
                    }
                }
            };
            match estimate {
                // Velocities whose noise is unknown would get an arbitrary weight against the
                // positions: they are left out, and the estimate says so.
                None => {
                    velocity_method = Some(
                        "ignored: the velocity noise could not be estimated (fewer than 10 uniformly spaced stretches) and was not given"
                            .to_string(),
                    );
                    None
                }
                Some(sv) => {
                    let unit = scale / h;
                    check_sigma(&e.object, "velocity sigma (km/s)", sv, unit)?;
                    let floor_v = floor.velocity_km_s.unwrap_or(0.0).max(1e-12 * unit);
                    let used = sv.max(floor_v);
                    let mut how = how;
                    if used > sv {
                        how.push_str(", raised to the floor");
                    }
                    velocity_method = Some(how);
                    // Each type weighted by its own noise: w_v = (sigma_r / sigma_v)^2 in the
                    // scaled units (positions / scale, velocities * h / scale).
                    let sv_scaled = used / unit;
                    let conv = |d: usize| -> Vec<f64> { v.iter().map(|x| x[d] / unit).collect() };
                    Some((
                        [conv(0), conv(1), conv(2)],
                        (sigma_s / sv_scaled).powi(2),
                        used,
                    ))
                }
            }
        }
        _ => None,
    };
    let basis_cache: Vec<SampleBasis> = u
        .iter()
        .map(|&x| {
            let (m, b) = basis(x, intervals);
            (m, [b[0], b[1], b[2]])
        })
        .collect();
    let mut problem = Problem {
        basis: basis_cache,
        u,
        y,
        vel: vel.as_ref().map(|(v, w, _)| (v.clone(), *w)),
        weights: vec![1.0; n],
        intervals,
        penalty: difference_penalty(intervals + DEGREE, settings.penalty_order),
        penalty_order: settings.penalty_order,
        sigma_scaled: sigma_s,
        object: &e.object,
    };
    let n_obs = (3 * n * if problem.vel.is_some() { 2 } else { 1 }) as f64;

    let mut outliers = Vec::new();
    let mut searched: Option<f64> = None;
    let (mut coef, mut factor, mut rss, mut tr, mut log_lambda);
    let mut pass = 0;
    let mut reweighting;
    loop {
        pass += 1;
        let normal = problem.normal_matrix();
        let base = trace(&normal.g) / trace(&problem.penalty).max(f64::MIN_POSITIVE);
        let criterion = |rss: f64, tr: f64| match settings.smoothing {
            Smoothing::Ubre => rss + 2.0 * sigma_s * sigma_s * 3.0 * tr,
            Smoothing::Gcv => n_obs * rss / (n_obs - 3.0 * tr).powi(2),
        };
        // A lambda too small to make the system positive definite (more coefficients than
        // data near the ends) is simply not a candidate.
        let eval = |s: f64| -> Result<f64, FitError> {
            match problem.solve(&normal, base * 10f64.powf(s)) {
                Ok((_, _, rss, tr)) => Ok(criterion(rss, tr)),
                Err(FitError::Singular { .. } | FitError::NoConvergence { .. }) => {
                    Ok(f64::INFINITY)
                }
                Err(e) => Err(e),
            }
        };
        // The weight is searched once, on the first pass; reweighting passes reuse it.
        let start = match settings.log10_lambda.or(searched) {
            Some(fixed) => fixed,
            None => {
                // Coarse grid over 32 decades in steps of 4, then golden section to 0.1
                // decade.
                let grid: Vec<f64> = (0..9).map(|k| -14.0 + 4.0 * k as f64).collect();
                grid_then_golden(&grid, 0.1, &e.object, "the position smoothing weight", eval)?
            }
        };
        // A searched weight at the edge of what the factorisation and the refinement take (a
        // pure-noise residual drives UBRE to the heaviest, noise-free data to the lightest)
        // can fail after reweighting: the nearest weight that does not, a decade at a time
        // either side, at most 12 decades off. A given weight is taken or refused.
        let mut attempt = 0usize;
        log_lambda = start;
        loop {
            match problem.solve(&normal, base * 10f64.powf(log_lambda)) {
                Ok(v) => {
                    (coef, factor, rss, tr) = v;
                    searched = Some(log_lambda);
                    break;
                }
                Err(FitError::Singular { .. } | FitError::NoConvergence { .. })
                    if attempt < 24 && settings.log10_lambda.is_none() =>
                {
                    attempt += 1;
                    let step = attempt.div_ceil(2) as f64;
                    log_lambda = if attempt % 2 == 1 {
                        start - step
                    } else {
                        start + step
                    };
                }
                Err(e) => return Err(e),
            }
        }
        // Robust reweighting, until no weight moves by more than 1e-3, for at most
        // ROBUST_PASSES passes.
        let mut changed = 0usize;
        let mut largest_change = 0.0f64;
        outliers.clear();
        let mut new_w = Vec::with_capacity(n);
        for i in 0..n {
            let (rp, _) = problem.residuals(&coef, i);
            // The residual vector's norm in sigmas (chi with 3 degrees of freedom for Gaussian
            // noise; rotation-invariant, unlike the largest component).
            let z = (rp[0] * rp[0] + rp[1] * rp[1] + rp[2] * rp[2]).sqrt() / sigma_s;
            if z > settings.outlier_sigma {
                outliers.push(Outlier {
                    index: i,
                    t_s: t[i],
                    sigmas: z,
                });
            }
            let w = if settings.robust && z > HUBER_CHI3 {
                HUBER_CHI3 / z
            } else {
                1.0
            };
            let change = (w - problem.weights[i]).abs();
            if change > 1e-3 {
                changed += 1;
                largest_change = largest_change.max(change);
            }
            new_w.push(w);
        }
        reweighting = Reweighting {
            passes: pass,
            settled: !settings.robust || changed == 0,
            weights_moving: changed,
            largest_change,
        };
        if reweighting.settled || pass == ROBUST_PASSES {
            break;
        }
        problem.weights = new_w;
    }
    let log_lambda_position = log_lambda;
    let mut lambda_choice = if settings.log10_lambda.is_some() {
        "fixed".to_string()
    } else {
        "position".to_string()
    };
    // The normal matrix with the final robust weights, and the weights' unit.
    let normal = problem.normal_matrix();
    let base_lambda = trace(&normal.g) / trace(&problem.penalty).max(f64::MIN_POSITIVE);
    if settings.log10_lambda.is_none() && settings.target_acceleration {
        let earth_orbit =
            e.center == "EARTH" && matches!(e.frame.kind, FrameKind::Inertial | FrameKind::Unknown);
        let proxy = if earth_orbit {
            acceleration_lambda(
                &problem,
                &normal,
                base_lambda,
                log_lambda,
                &coef,
                &t,
                h,
                scale,
                mean,
                sigma_s,
            )?
        } else {
            None
        };
        // Without a Kepler proxy (other centres and frames, or an arc that is not a bound
        // orbit): the position choice shifted by the median shift the criterion makes on
        // Earth orbits.
        let (choice, s_best) = match proxy {
            Some(s) => ("acceleration", s),
            None => (
                "acceleration (position optimum shifted by the Earth-orbit median)",
                log_lambda + ACCELERATION_SHIFT_DECADES,
            ),
        };
        // The acceleration criterion takes two-body gravity as its proxy. On a trajectory
        // far from an orbit (a strongly controlled flight) that proxy is wrong and can ask
        // for a weight that no longer fits the positions, or that the factorisation
        // refuses: keep the position choice then. Accepted: a residual sum of squares at
        // most 4 times the position choice's (an rms residual at most twice).
        match problem.solve(&normal, base_lambda * 10f64.powf(s_best)) {
            Ok(v) if v.2 <= 4.0 * rss => {
                log_lambda = s_best;
                (coef, factor, rss, tr) = v;
                lambda_choice = choice.to_string();
            }
            Ok(_) => {
                lambda_choice =
                    "position (the acceleration criterion's weight did not fit the positions)"
                        .to_string()
            }
            Err(FitError::Singular { .. } | FitError::NoConvergence { .. }) => {
                lambda_choice =
                    "position (the acceleration criterion's weight was singular)".to_string()
            }
            Err(e) => return Err(e),
        }
    }
    let dof = (n_obs - 3.0 * tr).max(1.0);
    let residual_sigma_km = (rss / dof).sqrt() * scale;
    Ok(SmoothTrajectory {
        object: e.object.clone(),
        frame: e.frame.clone(),
        center: e.center.clone(),
        origin: e.origin,
        sample_times_s: t,
        t0_s: t0,
        h_s: h,
        intervals,
        mean_km: mean,
        scale_km: scale,
        coef,
        inverse_band: factor.selected_inverse(),
        sigma_scaled: sigma_s,
        log10_lambda: log_lambda,
        log10_lambda_position: log_lambda_position,
        lambda_choice,
        effective_dof: tr,
        noise: NoiseEstimate {
            sigma_km,
            method,
            residual_sigma_km,
            sigma_km_s: vel.map(|v| v.2),
            velocity_method,
            floor,
        },
        variance_ratio: frequentist_ratio(&problem, base_lambda * 10f64.powf(log_lambda))?,
        outliers,
        settings: settings.clone(),
        reference: None,
        reweighting,
    })
}

/// Samples per side of the centre used by [`frequentist_ratio`]'s equivalent problem.
const RATIO_HALF_WIDTH: usize = 150;

/// Frequentist-to-Bayesian variance ratios of the four derivative orders at the centre of an
/// equivalent problem: the central `2 * RATIO_HALF_WIDTH + 1` samples of this one (same
/// sampling, weights, penalty and lambda). With x = A^-1 b for the basis row b of each
/// derivative at the centre, the Bayesian variance is b^T x and the frequentist one
/// x^T G x: two banded solves, no dense inverse.
/// The Bayesian variance also counts the prior's allowance for bias; the frequentist one is
/// the spread of the estimate over noise realisations, which is what the error statistics of
/// a fixture measure.
fn frequentist_ratio(problem: &Problem, lambda: f64) -> Result<[f64; 4], FitError> {
    let n = problem.u.len();
    let (lo, hi) = if n > 2 * RATIO_HALF_WIDTH + 1 {
        (n / 2 - RATIO_HALF_WIDTH, n / 2 + RATIO_HALF_WIDTH + 1)
    } else {
        (0, n)
    };
    let m_lo = problem.basis[lo].0;
    let m_hi = problem.basis[hi - 1].0 + DEGREE + 1;
    let k = m_hi - m_lo;
    let wv = problem.vel.as_ref().map_or(0.0, |(_, w)| *w);
    // The local penalty: the difference rows that touch the window, cut to it (the principal
    // submatrix of P), merged with the data rows in column order.
    let q = problem.penalty_order;
    let difference: Vec<f64> = (0..=q)
        .map(|i| {
            let c = bspline::binomial(q, i);
            if (q - i) % 2 == 0 { c } else { -c }
        })
        .collect();
    let total = problem.n_coef();
    // (first column, entries, how many, weight)
    let mut rows: Vec<(usize, [f64; DEGREE + 1], usize, f64)> = Vec::new();
    for i in lo..hi {
        let (m, b) = &problem.basis[i];
        let w = problem.weights[i];
        rows.push((m - m_lo, b[0], DEGREE + 1, w));
        if wv > 0.0 {
            rows.push((m - m_lo, b[1], DEGREE + 1, w * wv));
        }
    }
    for first in m_lo.saturating_sub(q)..m_hi.min(total.saturating_sub(q)) {
        let (a, b) = (first.max(m_lo), (first + q + 1).min(m_hi));
        if a >= b {
            continue;
        }
        let mut row = [0.0; DEGREE + 1];
        row[..b - a].copy_from_slice(&difference[a - first..b - first]);
        rows.push((a - m_lo, row, b - a, lambda));
    }
    rows.sort_by_key(|r| r.0);
    let mut qr = BandedQr::zeros(k, DEGREE);
    for (first, row, len, weight) in &rows {
        let len = (*len).min(k - first);
        qr.add_weighted_row(*first, &row[..len], *weight);
    }
    let f = qr.ldlt().map_err(|e| FitError::Singular {
        object: problem.object.to_string(),
        index: e.index + m_lo,
        pivot: e.pivot,
        relative: e.relative,
    })?;
    let centre = (lo + hi) / 2;
    let (m, _) = problem.basis[centre];
    let (_, full) = basis(problem.u[centre], problem.intervals);
    let mut out = [1.0; 4];
    for (order, ratio) in out.iter_mut().enumerate() {
        let mut x = vec![0.0; k];
        for r in 0..=DEGREE {
            x[m - m_lo + r] = full[order][r];
        }
        f.solve_in_place(&mut x);
        let bayes: f64 = (0..=DEGREE).map(|r| full[order][r] * x[m - m_lo + r]).sum();
        let mut freq = 0.0;
        for i in lo..hi {
            let (mi, b) = &problem.basis[i];
            let at = mi - m_lo;
            let p: f64 = (0..=DEGREE).map(|r| b[0][r] * x[at + r]).sum();
            let v: f64 = (0..=DEGREE).map(|r| b[1][r] * x[at + r]).sum();
            freq += problem.weights[i] * (p * p + wv * v * v);
        }
        if bayes > 0.0 && freq > 0.0 {
            *ratio = (freq / bayes).min(1.0);
        }
    }
    Ok(out)
}

/// Golden-section steps at most in [`grid_then_golden`]: the bracket shrinks by 0.618 a step,
/// so 200 steps take any bracket of doubles below any positive tolerance.
const GOLDEN_STEPS: usize = 200;

/// Minimises `f` over a coarse `grid` (sorted), then by golden section in the bracket around
/// the best grid point, down to a bracket of `tol`; returns the bracket's midpoint when the
/// two last points, which straddle it, are admissible (their criteria finite: the weights the
/// factorisation takes form an interval, so the midpoint is one of them), else the best
/// point evaluated: at the edge of what the factorisation takes, the midpoint could be
/// refused. An error when no grid point is admissible (all infinite), naming `what`.
fn grid_then_golden(
    grid: &[f64],
    tol: f64,
    object: &str,
    what: &str,
    mut f: impl FnMut(f64) -> Result<f64, FitError>,
) -> Result<f64, FitError> {
    let mut values = Vec::with_capacity(grid.len());
    for &x in grid {
        values.push(f(x)?);
    }
    let best = (0..grid.len())
        .min_by(|&a, &b| values[a].total_cmp(&values[b]))
        .unwrap_or(0);
    if !values[best].is_finite() {
        return Err(FitError::NoConvergence {
            object: object.to_string(),
            what: format!("the search for {what}"),
            iterations: grid.len(),
            detail: format!(
                "no weight on the grid {:?} (log10, relative to tr G / tr P) gave a finite criterion: the factorisation refused every one",
                [grid[0], grid[grid.len() - 1]]
            ),
        });
    }
    let (mut best_x, mut best_f) = (grid[best], values[best]);
    let (mut lo, mut hi) = (
        grid[best.saturating_sub(1)],
        grid[(best + 1).min(grid.len() - 1)],
    );
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = hi - phi * (hi - lo);
    let mut x2 = lo + phi * (hi - lo);
    let (mut f1, mut f2) = (f(x1)?, f(x2)?);
    let mut steps = 0;
    loop {
        for (x, v) in [(x1, f1), (x2, f2)] {
            if v < best_f {
                (best_x, best_f) = (x, v);
            }
        }
        if hi - lo <= tol {
            break;
        }
        steps += 1;
        if steps > GOLDEN_STEPS {
            return Err(FitError::NoConvergence {
                object: object.to_string(),
                what: format!("the golden-section search for {what}"),
                iterations: GOLDEN_STEPS,
                detail: format!("the bracket [{lo}, {hi}] is still wider than {tol}"),
            });
        }
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - phi * (hi - lo);
            f1 = f(x1)?;
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + phi * (hi - lo);
            f2 = f(x2)?;
        }
    }
    Ok(if f1.is_finite() && f2.is_finite() {
        0.5 * (lo + hi)
    } else {
        best_x
    })
}

fn trace(b: &Banded) -> f64 {
    (0..b.n).map(|i| b.get(i, i)).sum()
}

/// The smoothing weight that minimises the mean squared acceleration error, bias plus
/// variance. The bias of each candidate is measured exactly on a proxy: the Kepler orbit
/// through the position-optimal fit's state at mid-arc, sampled at the data times, smoothed
/// with the candidate and compared with its own -mu r/|r|^3 (ends included). The variance is
/// the Bayesian variance of the fitted acceleration. Searched from the position optimum up
/// by 12 decades. Returns None when the proxy cannot be built (a non-elliptic state).
#[allow(clippy::too_many_arguments)]
fn acceleration_lambda(
    problem: &Problem,
    normal: &Normal,
    base: f64,
    s0: f64,
    pilot: &[Vec<f64>; 3],
    t: &[f64],
    h: f64,
    scale: f64,
    mean: Vector3<f64>,
    sigma_s: f64,
) -> Result<Option<f64>, FitError> {
    let n = t.len();
    let mid = n / 2;
    let (m, b) = basis(problem.u[mid], problem.intervals);
    let val = |k: usize, d: usize| -> f64 { (0..=DEGREE).map(|r| b[k][r] * pilot[d][m + r]).sum() };
    let r_mid = Vector3::new(val(0, 0), val(0, 1), val(0, 2)) * scale + mean;
    let v_mid = Vector3::new(val(1, 0), val(1, 1), val(1, 2)) * (scale / h);
    let energy = 0.5 * v_mid.norm_squared() - MU_EARTH / r_mid.norm();
    if energy.is_nan() || energy >= 0.0 || r_mid.norm() < 100.0 {
        return Ok(None);
    }
    let mut proxy_y = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
    let mut proxy_v = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
    let mut proxy_a = Vec::with_capacity(n);
    for i in 0..n {
        let (r, v) = kepler::propagate(&r_mid, &v_mid, MU_EARTH, t[i] - t[mid]);
        for d in 0..3 {
            proxy_y[d][i] = (r[d] - mean[d]) / scale;
            proxy_v[d][i] = v[d] * h / scale;
        }
        proxy_a.push(-MU_EARTH / r.norm().powi(3) * r);
    }
    let wv = problem.vel.as_ref().map(|(_, w)| *w);
    let k = problem.n_coef();
    let mut rhs = [vec![0.0; k], vec![0.0; k], vec![0.0; k]];
    for i in 0..n {
        let (m, b) = &problem.basis[i];
        let m = *m;
        let w = problem.weights[i];
        for a in 0..=DEGREE {
            for d in 0..3 {
                let mut x = w * b[0][a] * proxy_y[d][i];
                if let Some(wv) = wv {
                    x += w * wv * b[1][a] * proxy_v[d][i];
                }
                rhs[d][m + a] += x;
            }
        }
    }
    let acc_factor = scale / (h * h);
    let risk = |s: f64| -> Result<f64, FitError> {
        let lambda = base * 10f64.powf(s);
        let f = match problem.factor(normal, lambda) {
            Ok(f) => f,
            Err(_) => return Ok(f64::INFINITY),
        };
        let c = match problem.solve_with(&f, &normal.g, &rhs, lambda) {
            Ok(c) => c,
            Err(FitError::NoConvergence { .. }) => return Ok(f64::INFINITY),
            Err(e) => return Err(e),
        };
        let inv = f.selected_inverse();
        let mut total = 0.0;
        for i in 0..n {
            let (m, b) = &problem.basis[i];
            let m = *m;
            let mut var = 0.0;
            for r in 0..=DEGREE {
                for q in 0..=DEGREE {
                    var += b[2][r] * inv.get(m + r, m + q) * b[2][q];
                }
            }
            for d in 0..3 {
                let fit: f64 =
                    (0..=DEGREE).map(|r| b[2][r] * c[d][m + r]).sum::<f64>() * acc_factor;
                let bias = fit - proxy_a[i][d];
                total += bias * bias + sigma_s * sigma_s * var * acc_factor * acc_factor;
            }
        }
        Ok(total / n as f64)
    };
    // From 4 decades lighter than the position choice to 8 heavier: with exact solves the
    // two choices can be close, and the acceleration's can be the lighter (the ends, where
    // the bias of a heavy weight grows fastest, count in the mean).
    let grid: Vec<f64> = (-2..=4).map(|k| s0 + 2.0 * k as f64).collect();
    Ok(Some(grid_then_golden(
        &grid,
        0.1,
        problem.object,
        "the acceleration smoothing weight",
        risk,
    )?))
}

/// A time outside the fitted arc.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("t = {t_s} s is outside the fitted arc [{start_s}, {stop_s}] s")]
pub struct OutsideArc {
    pub t_s: f64,
    pub start_s: f64,
    pub stop_s: f64,
}

impl SmoothTrajectory {
    /// First and last fitted times, s.
    pub fn span_s(&self) -> (f64, f64) {
        (self.sample_times_s[0], *self.sample_times_s.last().unwrap())
    }

    /// r, v, a, jerk and their covariances at time `t_s` inside the arc.
    pub fn eval(&self, t_s: f64) -> Result<Derivatives, OutsideArc> {
        let (start_s, stop_s) = self.span_s();
        if !(t_s >= start_s - 1e-9 && t_s <= stop_s + 1e-9) {
            return Err(OutsideArc {
                t_s,
                start_s,
                stop_s,
            });
        }
        let u = (t_s - self.t0_s) / self.h_s;
        let (m, b) = basis(u, self.intervals);
        let mut vals = [[0.0f64; 4]; 3];
        for d in 0..3 {
            let c = &self.coef[d][m..m + DEGREE + 1];
            for k in 0..4 {
                vals[d][k] = (0..=DEGREE).map(|r| b[k][r] * c[r]).sum();
            }
        }
        // Bayesian covariance of the four derivatives: sigma^2 B_k S B_l^T (scaled units).
        let mut cov_u = Matrix4::zeros();
        for k in 0..4 {
            for l in 0..=k {
                let mut acc = 0.0;
                for r in 0..=DEGREE {
                    for s in 0..=DEGREE {
                        acc += b[k][r] * self.inverse_band.get(m + r, m + s) * b[l][s];
                    }
                }
                cov_u[(k, l)] = acc;
                cov_u[(l, k)] = acc;
            }
        }
        let factors = [
            self.scale_km,
            self.scale_km / self.h_s,
            self.scale_km / (self.h_s * self.h_s),
            self.scale_km / self.h_s.powi(3),
        ];
        let f = Matrix4::from_diagonal(&nalgebra::Vector4::from(factors))
            * Matrix4::from_diagonal(&nalgebra::Vector4::from(self.variance_ratio.map(f64::sqrt)));
        let cov = f * cov_u * f * (self.sigma_scaled * self.sigma_scaled);
        let vec = |k: usize| Vector3::new(vals[0][k], vals[1][k], vals[2][k]) * factors[k];
        let base = match &self.reference {
            Some(r) => reference::hermite(r, t_s),
            None => [Vector3::zeros(); 4],
        };
        Ok(Derivatives {
            t_s,
            r: vec(0) + self.mean_km + base[0],
            v: vec(1) + base[1],
            a: vec(2) + base[2],
            j: vec(3) + base[3],
            cov: [cov, cov, cov],
        })
    }

    /// The fitted derivatives at every sample time.
    pub fn samples(&self) -> impl Iterator<Item = Derivatives> + '_ {
        self.sample_times_s
            .iter()
            .map(|&t| self.eval(t).expect("sample times are inside the arc"))
    }
}
