//! The raw estimate of the hidden acceleration (the smoothed acceleration minus the known
//! model, per sample, with its sigma) and the fundamental-equation split of it.

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use super::{AccelSample, AnalyzeSettings, InverseError, SampleFlags};
use crate::curvature::{self, CurvatureHistory};
use crate::dynamics::local::rtn;
use crate::dynamics::{Dynamics, StateContext};
use crate::ephemeris::Ephemeris;
use crate::fit::reference;
use crate::fit::{Derivatives, NoiseEstimate, SmoothTrajectory};

fn rtn_of(r: &Vector3<f64>, v: &Vector3<f64>) -> Matrix3<f64> {
    rtn(r, v).unwrap_or_else(Matrix3::identity)
}

/// Per-axis 1-sigma rotated to RTN (diagonal propagation).
pub(crate) fn sigma_to_rtn(m: &Matrix3<f64>, s: &Vector3<f64>) -> Vector3<f64> {
    Vector3::from_fn(|k, _| {
        (0..3)
            .map(|j| (m[(j, k)] * s[j]).powi(2))
            .sum::<f64>()
            .sqrt()
    })
}

/// Effective window of a fit: T = (720 sigma^2 dt / s_a^2)^(1/5) (THEORY section 8).
fn window_of(fit: &SmoothTrajectory, d: &[Derivatives]) -> f64 {
    let var = d
        .iter()
        .map(|x| x.sigma(2).norm_squared() / 3.0)
        .sum::<f64>()
        / d.len() as f64;
    reference::effective_window_s(fit.noise.sigma_km, fit.h_s, var)
}

/// The raw estimate: per sample, the smoothed acceleration minus the known model at the
/// smoothed position, with the fit's 1-sigma; also the fits' mean effective window.
pub struct Evidence {
    /// The fitted r, v, a, jerk per sample.
    pub derivatives: Vec<Derivatives>,
    /// a - a_model(r), km/s^2 (inertial), and its 1-sigma per axis.
    pub hidden: Vec<Vector3<f64>>,
    pub sigma: Vec<Vector3<f64>>,
    /// The known model's acceleration at each fitted state, km/s^2 (inertial): evaluated
    /// once, for h and for the fundamental-equation split.
    pub model: Vec<Vector3<f64>>,
    pub window_s: f64,
    pub noise: NoiseEstimate,
}

/// The raw estimate of step 1: the reference-orbit smoothing of `e` (inertial,
/// Earth-centred) against `known`, with the settings' fit and reference options.
pub fn raw_estimate(
    e: &Ephemeris,
    known: &Dynamics,
    settings: &AnalyzeSettings,
) -> Result<Evidence, InverseError> {
    let fits = reference::fit_segments(e, known, &settings.fit, &settings.reference)?;
    Ok(evidence(e, known, &fits, None))
}

pub(crate) fn evidence(
    e: &Ephemeris,
    known: &Dynamics,
    fits: &[SmoothTrajectory],
    minus: Option<&[Vector3<f64>]>,
) -> Evidence {
    let mut d: Vec<Derivatives> = Vec::with_capacity(e.len());
    let mut windows = Vec::new();
    for f in fits {
        let from = d.len();
        f.extend_samples_par(&mut d);
        windows.push((window_of(f, &d[from..]), d.len() - from));
    }
    // The known model at every fitted state, in parallel.
    #[allow(clippy::type_complexity)]
    let (hidden, (sigma, model)): (Vec<Vector3<f64>>, (Vec<Vector3<f64>>, Vec<Vector3<f64>>)) = d
        .par_iter()
        .enumerate()
        .map(|(i, x)| {
            let model = known.acceleration(&fitted_context(e, i, x));
            let mut h = x.a - model;
            if let Some(m) = minus {
                h -= m[i];
            }
            (h, (x.sigma(2), model))
        })
        .unzip();
    let total: usize = windows.iter().map(|w| w.1).sum();
    let window_s = windows.iter().map(|w| w.0 * w.1 as f64).sum::<f64>() / total as f64;
    Evidence {
        derivatives: d,
        hidden,
        sigma,
        model,
        window_s,
        noise: fits[0].noise.clone(),
    }
}

impl Evidence {
    /// Per sample: the RTN axes of the fitted state, and the raw estimate and its 1-sigma in
    /// them.
    #[allow(clippy::type_complexity)]
    pub(super) fn in_rtn(&self) -> (Vec<Matrix3<f64>>, Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let frames: Vec<Matrix3<f64>> = self
            .derivatives
            .iter()
            .map(|x| rtn_of(&x.r, &x.v))
            .collect();
        let h = (0..frames.len())
            .map(|i| frames[i].transpose() * self.hidden[i])
            .collect();
        let s = (0..frames.len())
            .map(|i| sigma_to_rtn(&frames[i], &self.sigma[i]))
            .collect();
        (frames, h, s)
    }

    /// The record of sample `i`: the best estimate `best` (a, sigma; inertial axes) in
    /// inertial and RTN axes (`m` the RTN axes), this raw estimate beside it, and the
    /// fundamental-equation split of the raw estimate (against the known model that made
    /// it).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn sample(
        &self,
        e: &Ephemeris,
        i: usize,
        hist: &CurvatureHistory,
        m: &Matrix3<f64>,
        best: (Vector3<f64>, Vector3<f64>),
        flags: SampleFlags,
        manoeuvre: Option<usize>,
    ) -> AccelSample {
        let (a, sigma) = best;
        let d = &self.derivatives[i];
        let (normal_part, tangential_part) = fundamental_split(&self.model[i], d, &hist.samples[i]);
        AccelSample {
            t_s: d.t_s,
            epoch: e.epoch(i),
            a,
            sigma,
            rtn: m.transpose() * a,
            sigma_rtn: sigma_to_rtn(m, &sigma),
            raw: self.hidden[i],
            raw_sigma: self.sigma[i],
            raw_rtn: m.transpose() * self.hidden[i],
            raw_sigma_rtn: sigma_to_rtn(m, &self.sigma[i]),
            oc_rtn_km: m.transpose() * (e.positions[i] - d.r),
            normal_part,
            tangential_part,
            flags,
            manoeuvre,
            window_s: None,
            remainder_significant: None,
        }
    }
}

/// The state context of sample `i` of `e` at its fitted state `d` (mass and path unused by
/// the analysis' force models).
pub fn fitted_context(e: &Ephemeris, i: usize, d: &Derivatives) -> StateContext {
    StateContext {
        epoch: e.epoch(i),
        t_s: d.t_s,
        r: d.r,
        v: d.v,
        mass_kg: 1000.0,
        arc_km: 0.0,
        angle_rad: 0.0,
    }
}

/// The fundamental-equation split of the raw estimate at one sample: the control that the
/// observed curvature (normal plane) and the observed speed rate (tangent) each demand
/// against the known model at the fitted state; None where the tangent, or for the normal
/// part the curvature, is undefined.
///
/// Both constraint sets have orthonormal rows, so u = A^+ (b - A a_model) is in closed form:
/// the speed-rate row is the unit tangent t (A^+ = t), the shape rows are the normal-plane
/// projector P = I - t t^T (kappa |v|^2 N = P a_obs, and P^+ = P). With d = a_obs - a_model,
/// the tangential part is t . d and the normal part P d: what the SVD solve of
/// [`crate::fundamental::solve_body`] gives to rounding (a test compares them), without
/// its Jacobi sweeps at every sample.
fn fundamental_split(
    a_model: &Vector3<f64>,
    d: &Derivatives,
    cs: &curvature::CurvatureSample,
) -> (Option<Vector3<f64>>, Option<f64>) {
    let Some(tan) = cs.tangent else {
        return (None, None);
    };
    let demand = d.a - a_model;
    let along = tan.dot(&demand);
    if cs.flag_straight {
        return (None, Some(along));
    }
    (Some(demand - along * tan), Some(along))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curvature::Kinematics;
    use crate::fundamental::solve_body;
    use crate::numeric::Tolerance;
    use nalgebra::Matrix4;

    #[test]
    fn the_closed_form_split_is_the_fundamental_equations_solve() {
        // The SVD solve of the speed-rate row and of the projector's rows, against the
        // closed form: equal to rounding, 1e-14 of the accelerations (b - A a_model cancels
        // them to the demand; a few roundings of the projector's entries and the Jacobi
        // rotations, each ~1e-16 of them).
        let cases = [
            (
                Vector3::new(7000.0, 100.0, -50.0),
                Vector3::new(0.1, 7.5, 0.3),
                Vector3::new(-8.1e-3, -1.2e-4, 5e-5),
                Vector3::new(-8.1e-3 + 3e-9, -1.2e-4 - 2e-8, 5e-5 + 1e-9),
            ),
            (
                Vector3::new(-3000.0, 6000.0, 2000.0),
                Vector3::new(-5.0, -3.0, 4.0),
                Vector3::new(1e-3, -2e-3, 3e-3),
                Vector3::new(0.0, 0.0, 0.0),
            ),
            (
                Vector3::new(6600.0, 0.0, 0.0),
                Vector3::new(0.0, 10.2, 1.1),
                Vector3::new(-9.1e-3, 0.0, 0.0),
                Vector3::new(-9.2e-3, 1e-5, -1e-5),
            ),
        ];
        for (n, (r, v, a, model)) in cases.iter().enumerate() {
            let d = Derivatives {
                t_s: 0.0,
                r: *r,
                v: *v,
                a: *a,
                j: Vector3::zeros(),
                cov: Matrix4::identity() * 1e-12,
            };
            let k = Kinematics {
                r: *r,
                v: *v,
                a: *a,
                j: Vector3::zeros(),
            };
            let cs = crate::curvature::sample(0.0, &k, None, None);
            let (normal, along) = fundamental_split(model, &d, &cs);
            let tan = cs.tangent.unwrap();
            let tol = Tolerance::default();
            let rate = nalgebra::SMatrix::<f64, 1, 3>::from_row_slice(tan.as_slice());
            let (u, _, _) = solve_body::<1>(
                &rate,
                &nalgebra::SVector::<f64, 1>::new(tan.dot(a)),
                model,
                &tol,
            );
            let p = Matrix3::identity() - tan * tan.transpose();
            let (w, rank, _) = solve_body::<3>(&p, &(p * a), model, &tol);
            let scale = a.norm().max(model.norm());
            assert_eq!(rank, 2, "case {n}: the projector has rank 2");
            assert!(
                (along.unwrap() - u.dot(&tan)).abs() <= 1e-14 * scale,
                "case {n} tangent"
            );
            assert!(
                (normal.unwrap() - w).norm() <= 1e-14 * scale,
                "case {n} normal"
            );
        }
    }
}
