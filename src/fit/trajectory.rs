//! The product of the fit: a smooth trajectory and its evaluator (r, v, a, jerk with their
//! covariances at any time in the arc).

use hifitime::Epoch;
use nalgebra::{Matrix4, Vector3};
use serde::Serialize;

use super::reference;
use super::{FitSettings, NoiseEstimate};
use crate::ephemeris::Frame;
use crate::numeric::banded::Banded;
use crate::numeric::bspline::{DEGREE, basis};

/// A sample whose residual exceeded the outlier threshold.
#[derive(Debug, Clone, Serialize)]
pub struct Outlier {
    pub index: usize,
    pub t_s: f64,
    /// Norm of the sample's residual vector, in sigmas.
    pub sigmas: f64,
}

/// r, v, a, jerk at one time, with the 4x4 covariance of (r, v, a, j) of each coordinate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Derivatives {
    pub t_s: f64,
    pub r: Vector3<f64>,
    pub v: Vector3<f64>,
    pub a: Vector3<f64>,
    pub j: Vector3<f64>,
    /// Covariance of (r_c, v_c, a_c, j_c), the same for each coordinate c (the coordinates
    /// are independent, fitted with the same weights); stored once, not three times.
    pub cov: Matrix4<f64>,
}

impl Derivatives {
    /// 1-sigma of derivative `order` (0 position .. 3 jerk) for each coordinate.
    pub fn sigma(&self, order: usize) -> Vector3<f64> {
        Vector3::repeat(self.cov[(order, order)].sqrt())
    }

    /// The covariance of each coordinate, as [`crate::curvature::sample`] takes them.
    pub fn covariances(&self) -> [Matrix4<f64>; 3] {
        [self.cov; 3]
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
    pub(super) mean_km: Vector3<f64>,
    pub(super) scale_km: f64,
    pub(super) coef: [Vec<f64>; 3],
    pub(super) inverse_band: Banded,
    /// Noise sigma in scaled units (sigma_km / scale).
    pub(super) sigma_scaled: f64,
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
    /// equivalent uniform problem (see `frequentist_ratio`); the reported covariances are
    /// the Bayesian ones scaled by these ratios.
    pub variance_ratio: [f64; 4],
    /// How the robust reweighting ended (see `ROBUST_PASSES`).
    pub reweighting: Reweighting,
}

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

    /// Keeps samples `first..end` of those fitted (the fit itself is unchanged; times
    /// outside the kept samples are then outside the arc, and outliers are renumbered).
    pub fn keep_samples(&mut self, first: usize, end: usize) {
        self.sample_times_s = self.sample_times_s[first..end].to_vec();
        self.outliers.retain(|o| (first..end).contains(&o.index));
        for o in &mut self.outliers {
            o.index -= first;
        }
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
        // Bayesian covariance of the four derivatives: sigma^2 B S B^T (scaled units), S the
        // block of the selected inverse on the sample's DEGREE + 1 coefficients.
        let bm = nalgebra::SMatrix::<f64, 4, { DEGREE + 1 }>::from_fn(|k, r| b[k][r]);
        let block = nalgebra::SMatrix::<f64, { DEGREE + 1 }, { DEGREE + 1 }>::from_fn(|r, s| {
            self.inverse_band.get(m + r, m + s)
        });
        let c = bm * block * bm.transpose();
        // Exactly symmetric, as a covariance must be (the product rounds each side apart).
        let cov_u: Matrix4<f64> = (c + c.transpose()) * 0.5;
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
            cov,
        })
    }

    /// The fitted derivatives at every sample time.
    pub fn samples(&self) -> impl Iterator<Item = Derivatives> + '_ {
        self.sample_times_s
            .iter()
            .map(|&t| self.eval(t).expect("sample times are inside the arc"))
    }

    /// [`SmoothTrajectory::samples`], evaluated in parallel.
    pub fn samples_par(&self) -> Vec<Derivatives> {
        let mut out = Vec::with_capacity(self.sample_times_s.len());
        self.extend_samples_par(&mut out);
        out
    }

    /// [`SmoothTrajectory::samples_par`] appended to `out` (no copy through a vector of
    /// their own).
    pub fn extend_samples_par(&self, out: &mut Vec<Derivatives>) {
        use rayon::prelude::*;
        out.par_extend(
            self.sample_times_s
                .par_iter()
                .map(|&t| self.eval(t).expect("sample times are inside the arc")),
        );
    }
}
