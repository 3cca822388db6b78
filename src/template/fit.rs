//! Fitting templates to curvature observations.
//!
//! **Shapes.** The residual of sample i is (kappa_i - kappa_T(r_i; p)) / sigma_i (with
//! |kappa_T| when the source curvature is unsigned). Parameters are estimated by
//! Levenberg-Marquardt (the MINPACK algorithm of the `levenberg-marquardt` crate) in an
//! internal parametrisation that keeps them in range (logarithms of the positive ones,
//! e = eta^2), started from a grid scaled to the arc's radii and curvatures; the best of the
//! three best-starting runs is kept.
//!
//! **Uncertainty.** The curvature errors of a smoothing fit are correlated over neighbouring
//! samples, so the plain (J^T J)^-1 would understate the parameters' spread by the
//! correlation length. kappa measures that length from the residuals' autocorrelation,
//! L = 1 + 2 sum rho_k (initial positive sequence), and reports
//! Cov = (J^T J)^-1 L max(1, chi^2/dof), mapped to the physical parameters with the
//! parametrisation's Jacobian. The goodness-of-fit p-value treats chi^2 / L as chi-squared with
//! dof / L degrees of freedom (Satterthwaite).
//!
//! **Selection.** `auto` fits every family and ranks them by BIC = chi^2 / L + k ln(n / L),
//! with one L for all (that of the best-fitting family, so that a poor fit's correlated misfit
//! cannot shrink its own penalty); the evidence is Delta BIC and the Schwarz weights
//! exp(-Delta/2) / sum.
//!
//! **Unresolved radius.** The radius and the curvature of a sample are computed from the same
//! smoothed positions, so their errors are correlated: where the radius hardly varies along
//! the arc (a circle), a family with a steep kappa(r) can fit that correlated noise, and it
//! did (a hypotrochoid chosen over the true circle by Delta BIC 20-80 at 1 m noise). When the
//! radius spans fewer than [`super::RESOLVED_RADIUS_SIGMAS`] of its own 1-sigma, the data
//! determine the curvature at one radius only, and `auto` compares the one-parameter
//! families only (and says so).

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::DMatrix;
use nalgebra_lm::{DVector as LmVector, Dyn, Owned};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::family::{Kind, Shape};
use super::profile::{Profile, Variable};
use super::{Observations, TemplateError};
use crate::numeric::Tolerance;

/// Singular values of a fit's Jacobian below `rel` times the largest are rank-deficient
/// directions (their variance is infinite): `{abs 0, rel 1e-8}`; 1e-8 of J's largest
/// singular value is 1e-16 of J^T J's, the resolution of f64.
pub const RANK_TOLERANCE: Tolerance = Tolerance {
    abs: 0.0,
    rel: 1e-8,
};

/// The finite-difference step of the residuals' Jacobian in internal parameters:
/// `max(abs, rel |q|)` with rel 1e-6 and abs 1e-6 x 1e-3 (a parameter near 0 stepped as
/// if it were 1e-3).
const RESIDUAL_STEP: Tolerance = Tolerance {
    abs: 1e-6 * 1e-3,
    rel: 1e-6,
};

/// The step of the map from internal to physical parameters: rel 1e-7, abs 1e-7 x 1e-3.
const MAP_STEP: Tolerance = Tolerance {
    abs: 1e-7 * 1e-3,
    rel: 1e-7,
};

/// The step of the map to the canonical representation (physical parameters, km): rel
/// 1e-7, abs 1e-7 x 1e-9.
const CANONICAL_STEP: Tolerance = Tolerance {
    abs: 1e-7 * 1e-9,
    rel: 1e-7,
};

/// Statistics of a fit (or of a fixed template against data).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSummary {
    pub family: String,
    pub samples: usize,
    pub parameters: usize,
    pub chi2: f64,
    pub dof: f64,
    pub reduced_chi2: f64,
    /// Correlation length of the residuals, samples.
    pub correlation_length: f64,
    pub effective_samples: f64,
    /// Goodness of fit: P(chi^2 larger) with the correlation allowed for.
    pub p_value: f64,
    /// Root mean square of kappa_obs - kappa_T, 1/km.
    pub rms_residual_1_km: f64,
    /// Largest |residual| / sigma.
    pub max_abs_z: f64,
    pub bic: f64,
    /// Numerical rank of the Jacobian (equal to `parameters` when every parameter is
    /// determined by the data).
    pub rank: usize,
    pub converged: bool,
    pub evaluations: usize,
}

/// One family in an `auto` ranking.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ranked {
    pub family: String,
    pub parameters: Vec<f64>,
    pub chi2: f64,
    pub reduced_chi2: f64,
    pub bic: f64,
    pub delta_bic: f64,
    /// Schwarz weight exp(-Delta BIC / 2), normalised over the families.
    pub weight: f64,
    pub p_value: f64,
    pub converged: bool,
}

/// A fitted shape.
#[derive(Debug, Clone)]
pub struct ShapeFit {
    pub shape: Shape,
    /// Covariance of the values of [`Kind::params`], in their order.
    pub covariance: Vec<Vec<f64>>,
    pub summary: FitSummary,
    /// Normalised residuals (kappa_obs - kappa_T) / sigma.
    pub residuals: Vec<f64>,
}

fn internal(kind: Kind, v: &[f64]) -> Vec<f64> {
    match kind {
        Kind::Conic => vec![v[0].ln(), v[1].max(0.0).sqrt()],
        Kind::Archimedean => vec![v[0].ln(), v[1]],
        Kind::LogSpiral => vec![v[0]],
        Kind::Hypotrochoid => {
            // (a, b, h) -> (ln A, ln H, ln k), A = a - b, k = A / b.
            let a = v[0] - v[1];
            vec![a.ln(), v[2].ln(), (a / v[1]).ln()]
        }
        _ => v.iter().map(|x| x.ln()).collect(),
    }
}

fn physical(kind: Kind, q: &[f64]) -> Vec<f64> {
    match kind {
        Kind::Conic => vec![q[0].exp(), q[1] * q[1]],
        Kind::Archimedean => vec![q[0].exp(), q[1]],
        Kind::LogSpiral => vec![q[0]],
        Kind::Hypotrochoid => {
            let (a, h, k) = (q[0].exp(), q[1].exp(), q[2].exp());
            vec![a + a / k, a / k, h]
        }
        _ => q.iter().map(|x| x.exp()).collect(),
    }
}

/// Starting values (physical) from the arc's scales.
fn starts(kind: Kind, o: &Observations) -> Vec<Vec<f64>> {
    let mut r: Vec<f64> = o.radius_km.clone();
    r.sort_by(f64::total_cmp);
    let (rmin, rmax, rmed) = (r[0], r[r.len() - 1], r[r.len() / 2]);
    let mut k: Vec<f64> = o.kappa.iter().map(|x| x.abs()).collect();
    k.sort_by(f64::total_cmp);
    let kmed = k[k.len() / 2].max(1e-300);
    let mut out = Vec::new();
    match kind {
        Kind::Circle => out.push(vec![1.0 / kmed]),
        Kind::Ellipse => {
            for fa in [1.0, 1.1, 1.5] {
                for fb in [1.0, 0.9, 0.6] {
                    let (a, b) = (rmax * fa, rmin * fb);
                    out.push(vec![a.max(b), a.min(b)]);
                }
            }
        }
        Kind::Parabola => {
            for f in [0.03, 0.1, 0.3, 1.0, 3.0, 10.0] {
                out.push(vec![f / rmed]);
            }
        }
        Kind::Hyperbola => {
            for fa in [1.0, 0.8, 0.5, 0.2] {
                for fb in [0.3, 1.0, 3.0] {
                    out.push(vec![rmin * fa, rmed * fb]);
                }
            }
        }
        Kind::Conic => {
            for e in [0.01, 0.1, 0.3, 0.6, 0.9, 1.2, 2.0, 4.0] {
                out.push(vec![rmin * (1.0 + e), e]);
                out.push(vec![rmed, e]);
                if e < 1.0 {
                    out.push(vec![rmax * (1.0 - e), e]);
                }
            }
        }
        Kind::Archimedean => {
            for n in [-3.0, -2.0, -1.0, -0.5, 0.5, 1.0, 2.0, 3.0] {
                for th in [0.3, 1.0, 3.0, 10.0, 30.0] {
                    out.push(vec![rmed / f64::powf(th, 1.0 / n), n]);
                }
            }
        }
        Kind::Lituus | Kind::HyperbolicSpiral | Kind::ArchimedesSpiral | Kind::FermatSpiral => {
            let n = match kind {
                Kind::Lituus => -2.0,
                Kind::HyperbolicSpiral => -1.0,
                Kind::ArchimedesSpiral => 1.0,
                _ => 2.0,
            };
            for th in [0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0] {
                out.push(vec![rmed / f64::powf(th, 1.0 / n)]);
            }
        }
        Kind::LogSpiral => {
            let mut b2: Vec<f64> = o
                .radius_km
                .iter()
                .zip(&o.kappa)
                .map(|(r, k)| 1.0 / (r * k.abs()).powi(2) - 1.0)
                .collect();
            b2.sort_by(f64::total_cmp);
            let b = b2[b2.len() / 2].max(1e-8).sqrt();
            for f in [0.3, 1.0, 3.0] {
                out.push(vec![b * f]);
            }
        }
        Kind::Hypotrochoid | Kind::Epitrochoid => {
            let (sum, diff) = (rmax, (rmin).max(1e-3 * rmax));
            for (big_a, big_h) in [
                (0.5 * (sum + diff), 0.5 * (sum - diff)),
                (0.5 * (sum - diff), 0.5 * (sum + diff)),
                (0.55 * sum, 0.5 * sum),
            ] {
                let ks: &[f64] = if kind == Kind::Hypotrochoid {
                    &[1.05, 1.2, 1.5, 2.0, 3.0, 5.0, 8.0]
                } else {
                    &[1.5, 2.0, 3.0, 5.0, 8.0, 12.0]
                };
                for &kk in ks {
                    if kind == Kind::Hypotrochoid {
                        let b = big_a / kk;
                        out.push(vec![big_a + b, b, big_h]);
                    } else {
                        // A = a + b, k = A / b.
                        let b = big_a / kk;
                        out.push(vec![big_a - b, b, big_h]);
                    }
                }
            }
        }
    }
    out.retain(|v| v.iter().all(|x| x.is_finite()));
    out
}

/// The shape for internal parameters (the log spiral placed at the arc's first radius, its
/// b signed by the radial motion).
fn shape_of(kind: Kind, q: &[f64], o: &Observations) -> Shape {
    let v = physical(kind, q);
    match kind {
        Kind::LogSpiral => {
            let outward = o.radius_km[o.len() - 1] >= o.radius_km[0];
            Shape::LogSpiral {
                b: if outward { v[0].abs() } else { -v[0].abs() },
                c_km: o.radius_km[0],
            }
        }
        _ => kind.shape(&v),
    }
}

/// Normalised residuals of a shape against observations.
pub fn residuals(shape: &Shape, o: &Observations) -> Vec<f64> {
    (0..o.len())
        .map(|i| {
            let k = shape.kappa_at_radius(o.radius_km[i]);
            let model = if o.signed { k } else { k.abs() };
            (o.kappa[i] - model) / o.sigma[i]
        })
        .collect()
}

struct Problem<'a> {
    kind: Kind,
    obs: &'a Observations,
    q: LmVector<f64>,
}

impl Problem<'_> {
    fn res(&self, q: &[f64]) -> Vec<f64> {
        let s = shape_of(self.kind, q, self.obs);
        if s.validate().is_err() {
            // Outside the family's range: a huge residual turns the step down.
            return vec![1e30; self.obs.len()];
        }
        residuals(&s, self.obs)
            .into_iter()
            .map(|r| if r.is_finite() { r } else { 1e30 })
            .collect()
    }

    fn jac(&self, q: &[f64]) -> DMatrix<f64> {
        central_jacobian(|x| self.res(x), q, &RESIDUAL_STEP)
    }
}

/// The Jacobian of `f` at `x` by central differences, one column per component of `x`, with
/// steps `step.threshold(|x_j|)` = max(abs, rel |x_j|).
fn central_jacobian(f: impl Fn(&[f64]) -> Vec<f64>, x: &[f64], step: &Tolerance) -> DMatrix<f64> {
    let cols: Vec<Vec<f64>> = (0..x.len())
        .map(|j| {
            let h = step.threshold(x[j].abs());
            let mut xp = x.to_vec();
            let mut xm = x.to_vec();
            xp[j] += h;
            xm[j] -= h;
            let (fp, fm) = (f(&xp), f(&xm));
            fp.iter()
                .zip(&fm)
                .map(|(a, b)| (a - b) / (2.0 * h))
                .collect()
        })
        .collect();
    let rows = cols.first().map_or(0, Vec::len);
    DMatrix::from_fn(rows, x.len(), |i, j| cols[j][i])
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &LmVector<f64>) {
        self.q.copy_from(x);
    }
    fn params(&self) -> LmVector<f64> {
        self.q.clone()
    }
    fn residuals(&self) -> Option<LmVector<f64>> {
        Some(LmVector::from_vec(self.res(self.q.as_slice())))
    }
    fn jacobian(&self) -> Option<nalgebra_lm::DMatrix<f64>> {
        let j = self.jac(self.q.as_slice());
        Some(nalgebra_lm::DMatrix::from_fn(
            j.nrows(),
            j.ncols(),
            |r, c| j[(r, c)],
        ))
    }
}

/// Correlation length (samples) of a residual series: 1 + 2 sum of its autocorrelations
/// over the initial positive sequence, at least 1, at most n / 4.
pub fn correlation_length(r: &[f64]) -> f64 {
    let n = r.len();
    let mean = r.iter().sum::<f64>() / n.max(1) as f64;
    let d: Vec<f64> = r.iter().map(|x| x - mean).collect();
    let c0: f64 = d.iter().map(|x| x * x).sum();
    if c0 <= 0.0 || n < 8 {
        return 1.0;
    }
    let mut l = 1.0;
    for k in 1..(n / 4).max(1) {
        let ck: f64 = (0..n - k).map(|i| d[i] * d[i + k]).sum::<f64>() / c0;
        if ck <= 0.0 {
            break;
        }
        l += 2.0 * ck;
    }
    l.min(n as f64 / 4.0).max(1.0)
}

/// Goodness-of-fit p-value of chi^2 on `dof` with correlation length `l`.
fn p_value(chi2: f64, dof: f64, l: f64) -> f64 {
    let d = (dof / l).max(1e-3);
    ChiSquared::new(d)
        .map(|c| c.sf(chi2 / l))
        .unwrap_or(f64::NAN)
}

/// Statistics of residuals `z` (normalised) from `k` free parameters, with correlation
/// length `l`.
#[allow(clippy::too_many_arguments)]
fn summarize(
    family: &str,
    z: &[f64],
    o: &Observations,
    k: usize,
    l: f64,
    rank: usize,
    converged: bool,
    evaluations: usize,
) -> FitSummary {
    let n = z.len();
    let chi2: f64 = z.iter().map(|x| x * x).sum();
    let dof = (n as f64 - k as f64).max(1.0);
    let rms = ((0..n).map(|i| (z[i] * o.sigma[i]).powi(2)).sum::<f64>() / n as f64).sqrt();
    FitSummary {
        family: family.into(),
        samples: n,
        parameters: k,
        chi2,
        dof,
        reduced_chi2: chi2 / dof,
        correlation_length: l,
        effective_samples: n as f64 / l,
        p_value: p_value(chi2, dof, l),
        rms_residual_1_km: rms,
        max_abs_z: z.iter().fold(0.0f64, |m, x| m.max(x.abs())),
        bic: chi2 / l + k as f64 * (n as f64 / l).ln(),
        rank,
        converged,
        evaluations,
    }
}

fn need(o: &Observations, k: usize) -> Result<(), TemplateError> {
    if o.len() < k + 3 {
        return Err(TemplateError::TooFewSamples {
            usable: o.len(),
            dropped: o.dropped.len(),
            first_dropped: o.dropped.first().copied(),
            parameters: k,
            needed: k + 3,
        });
    }
    Ok(())
}

/// Starting points (the lowest-cost ones of the grid) from which Levenberg-Marquardt runs.
/// Three for most families. The trochoids' cost is multi-modal in the ratio k, and the cost
/// at a start says little about its basin: on one seed of the family test the five cheapest
/// epitrochoid starts (a wrong radius split) all went to the cusp h = b at reduced chi^2 1e6,
/// while a start 8x costlier converged to the truth. They run from every start.
fn start_trials(kind: Kind) -> usize {
    match kind {
        Kind::Hypotrochoid | Kind::Epitrochoid => usize::MAX,
        _ => 3,
    }
}

/// Fits one family.
pub fn fit_shape(kind: Kind, o: &Observations) -> Result<ShapeFit, TemplateError> {
    let np = kind.params().len();
    need(o, np)?;
    let cost = |q: &[f64]| -> f64 {
        let s = shape_of(kind, q, o);
        if s.validate().is_err() {
            return f64::INFINITY;
        }
        residuals(&s, o)
            .iter()
            .map(|r| if r.is_finite() { r * r } else { f64::INFINITY })
            .sum()
    };
    let mut cands: Vec<(f64, Vec<f64>)> = starts(kind, o)
        .into_iter()
        .map(|v| internal(kind, &v))
        .filter(|q| q.iter().all(|x| x.is_finite()))
        .map(|q| (cost(&q), q))
        .filter(|(c, _)| c.is_finite())
        .collect();
    cands.sort_by(|a, b| a.0.total_cmp(&b.0));
    if cands.is_empty() {
        return Err(TemplateError::NoStartingPoint {
            family: kind.name(),
        });
    }
    let mut best: Option<(f64, Vec<f64>, bool, usize)> = None;
    for (_, q0) in cands.into_iter().take(start_trials(kind)) {
        let problem = Problem {
            kind,
            obs: o,
            q: LmVector::from_vec(q0),
        };
        let (solved, report) = LevenbergMarquardt::new()
            .with_patience(200)
            .minimize(problem);
        let q: Vec<f64> = solved.q.as_slice().to_vec();
        let c = cost(&q);
        if c.is_finite() && best.as_ref().is_none_or(|b| c < b.0) {
            best = Some((
                c,
                q,
                report.termination.was_successful(),
                report.number_of_evaluations,
            ));
        }
    }
    let (_, q, converged, evaluations) = best.ok_or(TemplateError::Diverged {
        family: kind.name(),
    })?;
    let shape = shape_of(kind, &q, o);
    let z = residuals(&shape, o);
    let l = correlation_length(&z);
    // Covariance in internal parameters, then mapped to physical ones.
    let problem = Problem {
        kind,
        obs: o,
        q: LmVector::from_vec(q.clone()),
    };
    let j = problem.jac(&q);
    // Singular values of J itself (not J^T J, whose conditioning is the square).
    let svd = crate::numeric::svd(&j).map_err(|source| TemplateError::Jacobian {
        family: kind.name(),
        source,
    })?;
    let smax = svd.s.iter().copied().fold(0.0, f64::max);
    let thr = RANK_TOLERANCE.threshold(smax);
    let rank = svd.s.iter().filter(|&&s| s > thr).count();
    let summary = summarize(kind.name(), &z, o, np, l, rank, converged, evaluations);
    // (J^T J)^+ = V diag(1/s^2) V^T over the kept singular values.
    let mut inv = DMatrix::zeros(np, np);
    for (i, &si) in svd.s.iter().enumerate() {
        if si > thr {
            let vi = svd.v.column(i);
            inv += vi * vi.transpose() / (si * si);
        }
    }
    let scale = l * summary.reduced_chi2.max(1.0);
    // d physical / d internal by central differences.
    let p0 = physical(kind, &q);
    let dmap = central_jacobian(|x| physical(kind, x), &q, &MAP_STEP);
    let mut cov = &dmap * inv * dmap.transpose() * scale;
    if rank < np {
        // Undetermined directions: an infinite variance, never a spuriously small one.
        for r in 0..np {
            cov[(r, r)] = f64::INFINITY;
        }
    }
    // The canonical representation (same curve): ellipse a >= b, hypotrochoid k >= 1. Its
    // covariance follows by the same delta method on the swap.
    let canonical = shape.canonical();
    let covariance = if canonical != shape {
        let d = central_jacobian(|v| kind.shape(v).canonical().values(), &p0, &CANONICAL_STEP);
        &d * cov * d.transpose()
    } else {
        cov
    };
    Ok(ShapeFit {
        shape: canonical,
        covariance: (0..np)
            .map(|r| (0..np).map(|c| covariance[(r, c)]).collect())
            .collect(),
        summary,
        residuals: z,
    })
}

/// What `auto` returns: the best fit, the ranking, and the families left out with why.
pub type AutoFit = (ShapeFit, Vec<Ranked>, Vec<(Kind, String)>);

/// Fits every family in `kinds` and ranks them by BIC with a common correlation length.
/// Families whose fit fails are left out of the ranking (with the reason in the second
/// list).
pub fn fit_auto(kinds: &[Kind], o: &Observations) -> Result<AutoFit, TemplateError> {
    use rayon::prelude::*;
    let mut failed = Vec::new();
    let resolved = o.radius_resolved();
    let kinds: Vec<Kind> = kinds
        .iter()
        .copied()
        .filter(|k| {
            let keep = resolved || k.params().len() == 1 || kinds.len() == 1;
            if !keep {
                failed.push((
                    *k,
                    format!(
                        "the radius varies by less than {} of its 1-sigma along the arc, so curvature as a function of radius is not resolved; only one-parameter families are compared",
                        super::RESOLVED_RADIUS_SIGMAS
                    ),
                ));
            }
            keep
        })
        .collect();
    let results: Vec<(Kind, Result<ShapeFit, TemplateError>)> =
        kinds.par_iter().map(|&k| (k, fit_shape(k, o))).collect();
    let mut fits = Vec::new();
    for (k, r) in results {
        match r {
            Ok(f) => fits.push(f),
            Err(e) => failed.push((k, e.to_string())),
        }
    }
    if fits.is_empty() {
        return Err(TemplateError::NoFamily {
            failures: failed.iter().map(|(k, e)| (k.name(), e.clone())).collect(),
        });
    }
    let best_chi2 = fits
        .iter()
        .min_by(|a, b| a.summary.chi2.total_cmp(&b.summary.chi2))
        .expect("non-empty");
    let l = correlation_length(&best_chi2.residuals);
    let n = o.len() as f64;
    for f in &mut fits {
        let s = &mut f.summary;
        s.bic = s.chi2 / l + s.parameters as f64 * (n / l).ln();
        s.p_value = p_value(s.chi2, s.dof, l);
    }
    fits.sort_by(|a, b| a.summary.bic.total_cmp(&b.summary.bic));
    let bmin = fits[0].summary.bic;
    let wsum: f64 = fits
        .iter()
        .map(|f| (-(f.summary.bic - bmin) / 2.0).exp())
        .sum();
    let ranking = fits
        .iter()
        .map(|f| Ranked {
            family: f.summary.family.clone(),
            parameters: f.shape.values(),
            chi2: f.summary.chi2,
            reduced_chi2: f.summary.reduced_chi2,
            bic: f.summary.bic,
            delta_bic: f.summary.bic - bmin,
            weight: (-(f.summary.bic - bmin) / 2.0).exp() / wsum,
            p_value: f.summary.p_value,
            converged: f.summary.converged,
        })
        .collect();
    let best = fits.swap_remove(0);
    Ok((best, ranking, failed))
}

/// Fits a profile of `variable` and its summary against the observations.
pub fn fit_profile(
    o: &Observations,
    variable: Variable,
    intervals: Option<usize>,
    smoothing: Option<f64>,
    uniform: bool,
) -> Result<(Profile, FitSummary), TemplateError> {
    need(o, 6)?;
    let x = o.variable(variable);
    let p = Profile::fit(
        variable, x, &o.kappa, &o.sigma, intervals, smoothing, uniform,
    )
    .map_err(TemplateError::Profile)?;
    let z: Vec<f64> = (0..o.len())
        .map(|i| (o.kappa[i] - p.kappa_at(x[i])) / o.sigma[i])
        .collect();
    let l = correlation_length(&z);
    let mut s = summarize(
        "profile",
        &z,
        o,
        p.edf.round() as usize,
        l,
        p.intervals + p.degree,
        true,
        1,
    );
    s.dof = (o.len() as f64 - p.edf).max(1.0);
    s.reduced_chi2 = s.chi2 / s.dof;
    s.p_value = p_value(s.chi2, s.dof, l);
    Ok((p, s))
}

/// A fixed template against observations (no parameter is adjusted): what `template match`
/// ranks by.
pub fn assess(t: &super::Template, o: &Observations) -> Result<FitSummary, TemplateError> {
    need(o, 0)?;
    let z: Vec<f64> = (0..o.len())
        .map(|i| {
            let k = t.kappa(&o.point(i), None);
            let model = if o.signed { k } else { k.abs() };
            (o.kappa[i] - model) / o.sigma[i]
        })
        .collect();
    let l = correlation_length(&z);
    let mut s = summarize(t.family_name(), &z, o, 0, l, 0, true, 0);
    s.dof = o.len() as f64;
    s.reduced_chi2 = s.chi2 / s.dof;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn internal_parametrisation_round_trips() {
        for kind in Kind::ALL {
            let v = match kind.params().len() {
                1 => vec![0.37],
                2 if kind == Kind::Archimedean => vec![3000.0, -1.5],
                2 if kind == Kind::Conic => vec![8000.0, 0.3],
                2 => vec![9000.0, 4000.0],
                _ => vec![20000.0, 8000.0, 20000.0],
            };
            let back = physical(kind, &internal(kind, &v));
            for (a, b) in v.iter().zip(&back) {
                assert!(
                    (a - b).abs() < 1e-12 * a.abs(),
                    "{kind:?}: {v:?} -> {back:?}"
                );
            }
        }
    }

    #[test]
    fn correlation_length_of_white_and_smoothed_noise() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let nd = Normal::new(0.0, 1.0).unwrap();
        let white: Vec<f64> = (0..4000).map(|_| nd.sample(&mut rng)).collect();
        let lw = correlation_length(&white);
        // White noise: L = 1 + 2 sum of O(1/sqrt(n)) terms, well below 1.5.
        assert!(lw < 1.5, "{lw}");
        // A 9-point moving average: the true L = sum_{k=-8}^{8} (9 - |k|)/9 = 9.
        let ma: Vec<f64> = (0..white.len() - 9)
            .map(|i| white[i..i + 9].iter().sum::<f64>() / 3.0)
            .collect();
        let lm = correlation_length(&ma);
        assert!((lm - 9.0).abs() < 2.0, "{lm}");
    }
}
