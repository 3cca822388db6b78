//! Smoothing fit of positions (and velocities): an `Ephemeris` arc becomes a
//! [`SmoothTrajectory`] giving r, v, a and jerk, each with its 1-sigma, at any time in the arc.
//!
//! Generic mode: a penalised B-spline of degree 5 (a P-spline, Eilers & Marx 1996) on uniform
//! knots, one per median sampling step, with a 5th-order difference penalty. The penalty's
//! null space is the quartics, so no end condition forces the acceleration or the jerk to
//! zero (the trap of natural cubic splines). Time is scaled to knot units and positions to O(1)
//! (mean removed, divided by their RMS spread) before anything is assembled. The normal
//! equations (B^T W B + lambda P) c = B^T W y are banded (half-bandwidth 5); their factor is
//! the R of a banded Givens QR of the weighted data rows and the penalty's difference rows
//! sqrt(lambda) D (`BandedQr`, O(N)), never an LDL^T of the formed matrix, whose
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
//! (`Banded::refinement_residual`); without that, rounding in the heavily weighted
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
//!
//! The stage in files: [`noise`](self) (the noise estimate and its floor), `pspline` (the
//! penalised B-spline problem: normal equations, factor, refined solve, variance ratios),
//! `smoothing` (the choice of weight, the robust reweighting: [`fit_generic`]),
//! `trajectory` (the product, [`SmoothTrajectory`], and its evaluator), `reference` (the
//! reference-orbit mode) and `velocities`.

mod noise;
mod pspline;
pub(crate) mod reference;
mod smoothing;
mod trajectory;
pub(crate) mod velocities;

use serde::Serialize;

pub use noise::{
    INTEGRATOR_RTOL, MAX_NOISE_DIFFERENCES, NoiseEstimate, NoiseFloor, NoiseMethod, NoiseSource,
    check_sigma, decimal_resolution, difference_noise, noise_floor,
};
pub use reference::{Reference, ReferenceSettings, fit_reference_orbit, fit_segments};
pub use smoothing::{
    ACCELERATION_SHIFT_DECADES, HUBER_CHI3, MIN_SAMPLES, ROBUST_PASSES, WEIGHT_SEARCH_SAMPLES,
    fit_generic,
};
pub use trajectory::{Derivatives, Outlier, OutsideArc, Reweighting, SmoothTrajectory};
pub use velocities::{FittedVelocities, with_fitted_velocities};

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

impl FitSettings {
    /// Checks every number against its domain; the fit's entry calls it, so a setting out
    /// of range is refused before any work, naming the setting and its value.
    pub fn validate(&self, object: &str) -> Result<(), FitError> {
        let bad = |quantity: &str, value: f64, expected: String| {
            Err(FitError::BadSetting {
                object: object.to_string(),
                quantity: quantity.into(),
                value,
                expected,
            })
        };
        let degree = crate::numeric::bspline::DEGREE;
        if !(1..=degree).contains(&self.penalty_order) {
            return bad(
                "penalty order",
                self.penalty_order as f64,
                format!("1 to {degree} (the spline's degree)"),
            );
        }
        if let Some(h) = self.knot_spacing_s
            && !(h.is_finite() && h > 0.0)
        {
            return bad("knot spacing (s)", h, "a positive number of seconds".into());
        }
        if !(self.outlier_sigma.is_finite() && self.outlier_sigma > 0.0) {
            return bad(
                "outlier threshold (sigmas)",
                self.outlier_sigma,
                "a positive number of sigmas".into(),
            );
        }
        if let Some(l) = self.log10_lambda
            && !(l.is_finite() && l.abs() <= 40.0)
        {
            return bad(
                "log10 smoothing weight",
                l,
                "a finite log10 within +-40 (the weight search spans -14 to 18)".into(),
            );
        }
        if let Some(s) = self.sigma_km {
            check_sigma(object, "position sigma (km)", s, 1.0)?;
        }
        if let Some(s) = self.sigma_km_s {
            check_sigma(object, "velocity sigma (km/s)", s, 1.0)?;
        }
        Ok(())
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
    #[error(
        "object {object}: the integration of the orbit and its variational equations to t = {t_s} s failed: {source}"
    )]
    Integration {
        object: String,
        t_s: f64,
        #[source]
        source: crate::dynamics::IntegrationError,
    },
    #[error("object {object}: {quantity} is {value}, expected {expected}")]
    BadSetting {
        object: String,
        quantity: String,
        value: f64,
        expected: String,
    },
}
