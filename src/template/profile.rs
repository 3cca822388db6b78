//! Profile templates: curvature as a smooth function of arc length, swept angle or time,
//! a penalised quintic B-spline fitted to any curvature history.
//!
//! The spline has `intervals` knot intervals on [start, end], uniform in the knot index u and
//! linear in x within each interval (x_j <= x < x_j+1 maps to u = j + (x - x_j)/(x_j+1 - x_j)).
//! By default the knots are adaptive: half of them spread evenly over the samples, half by the
//! total variation of the observed curvature, so that knots gather where curvature changes fast
//! (the start of a flight from rest, a close approach); `uniform` spaces them evenly. The
//! curvature is continuous everywhere, its derivatives in u too, and its derivative in x jumps
//! at a knot by the ratio of the neighbouring interval lengths. Its coefficients
//! minimise sum_i ((kappa_i - B(x_i) c) / sigma_i)^2 + lambda c^T P c, with P the third-order
//! difference penalty. Unless given, lambda minimises the unbiased risk estimate
//! (UBRE: chi^2 / n + 2 edf / n, the sigmas taken as known), searched on a log grid and refined
//! by golden section. The band of (B^T W B + lambda P)^-1 is kept: B(x) touches six adjacent
//! coefficients, so that band gives the 1-sigma of the profile at every x exactly.

use serde::{Deserialize, Serialize};

use crate::numeric::banded::Banded;
use crate::numeric::bspline::{DEGREE, basis, difference_penalty};

/// What a profile's curvature is a function of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Variable {
    /// Arc length from the start, km.
    ArcLength,
    /// Angle swept by the position vector from the start, rad.
    Angle,
    /// Time from the start, s.
    Time,
}

impl Variable {
    pub fn name(self) -> &'static str {
        match self {
            Variable::ArcLength => "arc-length",
            Variable::Angle => "angle",
            Variable::Time => "time",
        }
    }
    pub fn unit(self) -> &'static str {
        match self {
            Variable::ArcLength => "km",
            Variable::Angle => "rad",
            Variable::Time => "s",
        }
    }
    pub fn parse(s: &str) -> Option<Variable> {
        [Variable::ArcLength, Variable::Angle, Variable::Time]
            .into_iter()
            .find(|v| v.name() == s)
    }
}

/// A fitted curvature profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    pub variable: Variable,
    /// The variable's range, in its unit. Outside it the end values hold.
    pub start: f64,
    pub end: f64,
    /// Knot intervals on [start, end].
    pub intervals: usize,
    /// The knots x_0 = start < x_1 < ... < x_intervals = end.
    pub knots: Vec<f64>,
    /// Spline degree (5).
    pub degree: usize,
    /// The smoothing weight lambda, and whether it was chosen by UBRE.
    pub smoothing: f64,
    pub smoothing_chosen: bool,
    /// Effective degrees of freedom of the fit (trace of the hat matrix).
    pub edf: f64,
    /// B-spline coefficients (1/km), `intervals + degree` of them.
    pub coefficients: Vec<f64>,
    /// Rows of the band of the coefficients' covariance: `covariance_band[i][k]` is
    /// Cov(c_i, c_{i-k}), k = 0..=degree.
    pub covariance_band: Vec<Vec<f64>>,
}

/// Why a profile cannot be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProfileError {
    #[error("{what}")]
    Data { what: String },
}

impl Profile {
    fn unit(&self, x: f64) -> f64 {
        let k = &self.knots;
        let j = k.partition_point(|&kj| kj <= x).clamp(1, k.len() - 1) - 1;
        j as f64 + (x - k[j]) / (k[j + 1] - k[j])
    }

    /// The basis row at x (first coefficient index, values).
    fn row(&self, x: f64) -> (usize, [f64; DEGREE + 1]) {
        let (m, b) = basis(self.unit(x), self.intervals);
        (m, b[0])
    }

    /// Curvature (1/km) at x; x outside [start, end] takes the nearer end.
    pub fn kappa_at(&self, x: f64) -> f64 {
        let (m, b) = self.row(x.clamp(self.start, self.end));
        (0..=DEGREE).map(|r| b[r] * self.coefficients[m + r]).sum()
    }

    /// 1-sigma of the profile's curvature at x.
    pub fn sigma_at(&self, x: f64) -> f64 {
        let (m, b) = self.row(x.clamp(self.start, self.end));
        let cov = |i: usize, j: usize| {
            let (i, j) = if i >= j { (i, j) } else { (j, i) };
            self.covariance_band[i].get(i - j).copied().unwrap_or(0.0)
        };
        let mut v = 0.0;
        for r in 0..=DEGREE {
            for q in 0..=DEGREE {
                v += b[r] * b[q] * cov(m + r, m + q);
            }
        }
        v.max(0.0).sqrt()
    }

    /// Checks the stored profile is self-consistent (what a JSON file must satisfy).
    pub fn validate(&self) -> Result<(), String> {
        if self.degree != DEGREE {
            return Err(format!("degree = {}: expected {DEGREE}", self.degree));
        }
        if !(self.start.is_finite() && self.end.is_finite() && self.end > self.start) {
            return Err(format!(
                "range [{}, {}]: expected finite start < end",
                self.start, self.end
            ));
        }
        if self.intervals == 0 {
            return Err("intervals = 0: expected at least 1".into());
        }
        if self.knots.len() != self.intervals + 1 {
            return Err(format!(
                "{} knots: expected intervals + 1 = {}",
                self.knots.len(),
                self.intervals + 1
            ));
        }
        if let Some(j) = (1..self.knots.len())
            .find(|&j| !(self.knots[j] > self.knots[j - 1] && self.knots[j].is_finite()))
        {
            return Err(format!(
                "knot {j} = {}: expected finite knots increasing from start to end",
                self.knots[j]
            ));
        }
        if self.knots[0] != self.start || self.knots[self.intervals] != self.end {
            return Err("the first and last knots must equal start and end".into());
        }
        let n = self.intervals + DEGREE;
        if self.coefficients.len() != n {
            return Err(format!(
                "{} coefficients: expected intervals + degree = {n}",
                self.coefficients.len()
            ));
        }
        if self.covariance_band.len() != n
            || self.covariance_band.iter().any(|r| r.len() != DEGREE + 1)
        {
            return Err(format!(
                "covariance_band: expected {n} rows of {} values",
                DEGREE + 1
            ));
        }
        if let Some(i) = self
            .coefficients
            .iter()
            .chain(self.covariance_band.iter().flatten())
            .position(|c| !c.is_finite())
        {
            return Err(format!("value {i} of the coefficients is not finite"));
        }
        Ok(())
    }

    /// Fits a profile to samples (x_i increasing, kappa_i, sigma_i > 0); `smoothing`
    /// defaults to the UBRE choice and the knots are adaptive unless `uniform`.
    ///
    /// Without `intervals`, the knot count is chosen by the data: n/16, n/8, n/4, n/2 and
    /// n - 5 intervals are tried in turn (at least 4) and the first whose fit is consistent
    /// with the samples' 1-sigma (chi^2 / (n - edf) <= 1.2) is kept, else the finest. A
    /// profile is meant to reproduce its source within the source's uncertainty, and how many
    /// knots that takes depends on how precise and how structured the curvature is (a CR3BP
    /// arc known to 1e-5 of its curvature needs nearly one knot per sample).
    pub fn fit(
        variable: Variable,
        x: &[f64],
        kappa: &[f64],
        sigma: &[f64],
        intervals: Option<usize>,
        smoothing: Option<f64>,
        uniform: bool,
    ) -> Result<Profile, ProfileError> {
        if let Some(k) = intervals {
            return Self::fit_fixed(variable, x, kappa, sigma, k, smoothing, uniform);
        }
        let n = x.len();
        let mut ladder: Vec<usize> = [n / 16, n / 8, n / 4, n / 2, n.saturating_sub(DEGREE)]
            .iter()
            .map(|&k| k.max(4))
            .collect();
        ladder.dedup();
        let mut last = None;
        for k in ladder {
            if k + DEGREE > n && last.is_some() {
                break;
            }
            let p = Self::fit_fixed(variable, x, kappa, sigma, k, smoothing, uniform)?;
            let chi2: f64 = (0..n)
                .map(|i| ((kappa[i] - p.kappa_at(x[i])) / sigma[i]).powi(2))
                .sum();
            let consistent = chi2 / (n as f64 - p.edf).max(1.0) <= 1.2;
            last = Some(p);
            if consistent {
                break;
            }
        }
        Ok(last.expect("at least one rung"))
    }

    /// [`Self::fit`] with a given number of knot intervals.
    #[allow(clippy::too_many_arguments)]
    fn fit_fixed(
        variable: Variable,
        x: &[f64],
        kappa: &[f64],
        sigma: &[f64],
        intervals: usize,
        smoothing: Option<f64>,
        uniform: bool,
    ) -> Result<Profile, ProfileError> {
        let n = x.len();
        let data = |what: String| ProfileError::Data { what };
        if n < DEGREE + 3 {
            return Err(data(format!(
                "{n} usable curvature samples: a profile needs at least {}",
                DEGREE + 3
            )));
        }
        if let Some(k) = (1..n).find(|&k| x[k] <= x[k - 1]) {
            return Err(data(format!(
                "the {} is not increasing at sample {k} ({} after {}): a profile needs a monotonic variable",
                variable.name(),
                x[k],
                x[k - 1]
            )));
        }
        if let Some(k) = sigma.iter().position(|s| !(*s > 0.0 && s.is_finite())) {
            return Err(data(format!(
                "sigma_kappa = {} at sample {k}: expected a positive 1-sigma",
                sigma[k]
            )));
        }
        if intervals == 0 || intervals + DEGREE > n {
            return Err(data(format!(
                "{intervals} knot intervals need {} samples; {n} given",
                intervals + DEGREE
            )));
        }
        let knots = if uniform {
            (0..=intervals)
                .map(|j| x[0] + (x[n - 1] - x[0]) * j as f64 / intervals as f64)
                .collect()
        } else {
            adaptive_knots(x, kappa, sigma, intervals)
        };
        let mut p = Profile {
            variable,
            start: x[0],
            end: x[n - 1],
            intervals,
            knots,
            degree: DEGREE,
            smoothing: 0.0,
            smoothing_chosen: smoothing.is_none(),
            edf: 0.0,
            coefficients: vec![0.0; intervals + DEGREE],
            covariance_band: Vec::new(),
        };
        // Normal equations in scaled units: kappa / scale, weights w_i = (scale / sigma_i)^2
        // divided by their mean, so that lambda is relative to the data's own weight.
        let scale = {
            let mut a: Vec<f64> = kappa.iter().map(|k| k.abs()).collect();
            a.sort_by(f64::total_cmp);
            a[n / 2].max(1e-300)
        };
        let w: Vec<f64> = sigma.iter().map(|s| (scale / s).powi(2)).collect();
        let wmean = w.iter().sum::<f64>() / n as f64;
        let nc = intervals + DEGREE;
        let mut g = Banded::zeros(nc, DEGREE);
        let mut rhs = vec![0.0; nc];
        let rows: Vec<(usize, [f64; DEGREE + 1])> = x.iter().map(|&xi| p.row(xi)).collect();
        for (i, (m, b)) in rows.iter().enumerate() {
            let wi = w[i] / wmean;
            for r in 0..=DEGREE {
                rhs[m + r] += wi * b[r] * kappa[i] / scale;
                for q in 0..=r {
                    g.add(m + r, m + q, wi * b[r] * b[q]);
                }
            }
        }
        let pen = difference_penalty(nc, 3);
        let pen_wide = Banded::zeros(nc, DEGREE).plus_scaled(1.0, &pen);
        // Data weight per coefficient, to put lambda on a unit scale.
        let unit = (0..nc).map(|i| g.get(i, i)).sum::<f64>() / nc as f64;
        let solve = |lambda: f64| -> Option<(Vec<f64>, f64, f64, Banded)> {
            let a = g.plus_scaled(lambda * unit, &pen_wide);
            let f = a.ldlt().ok()?;
            let mut c = rhs.clone();
            f.solve_in_place(&mut c);
            let inv = f.into_selected_inverse();
            let edf = inv.trace_product(&g);
            let chi2: f64 = rows
                .iter()
                .enumerate()
                .map(|(i, (m, b))| {
                    let fit: f64 = (0..=DEGREE).map(|r| b[r] * c[m + r]).sum();
                    (w[i] / wmean) * (kappa[i] / scale - fit).powi(2)
                })
                .sum::<f64>()
                * wmean;
            Some((c, edf, chi2, inv))
        };
        let ubre = |lambda: f64| {
            solve(lambda)
                .map(|(_, edf, chi2, _)| (chi2 + 2.0 * edf) / n as f64)
                .unwrap_or(f64::INFINITY)
        };
        let lambda = match smoothing {
            Some(l) => {
                if !(l >= 0.0 && l.is_finite()) {
                    return Err(data(format!(
                        "smoothing = {l}: expected a finite value >= 0"
                    )));
                }
                l
            }
            None => {
                let grid: Vec<f64> = (-12..=8).map(|e| 10f64.powi(e)).collect();
                let scores: Vec<f64> = grid.iter().map(|&l| ubre(l)).collect();
                let k = (0..grid.len())
                    .min_by(|&a, &b| scores[a].total_cmp(&scores[b]))
                    .expect("a grid");
                let (mut lo, mut hi) = (
                    grid[k.saturating_sub(1)].ln(),
                    grid[(k + 1).min(grid.len() - 1)].ln(),
                );
                let phi = 0.5 * (5f64.sqrt() - 1.0);
                for _ in 0..30 {
                    let a = hi - phi * (hi - lo);
                    let b = lo + phi * (hi - lo);
                    if ubre(a.exp()) < ubre(b.exp()) {
                        hi = b
                    } else {
                        lo = a
                    }
                }
                (0.5 * (lo + hi)).exp()
            }
        };
        let (c, edf, _, inv) = solve(lambda).ok_or_else(|| {
            data(format!(
                "the profile's normal equations are singular at smoothing {lambda}: too few samples per knot interval"
            ))
        })?;
        p.smoothing = lambda;
        p.edf = edf;
        p.coefficients = c.iter().map(|ci| ci * scale).collect();
        // Cov(c) in physical units is (B^T W B + lambda' P)^-1 with W = 1/sigma^2. The scaled
        // matrix above is that one times scale^2 / wmean, so Cov(c) = inv * scale^2 / wmean.
        let factor = scale * scale / wmean;
        p.covariance_band = (0..nc)
            .map(|i| {
                (0..=DEGREE)
                    .map(|k| {
                        if k <= i {
                            inv.get(i, i - k) * factor
                        } else {
                            0.0
                        }
                    })
                    .collect()
            })
            .collect();
        Ok(p)
    }
}

/// Knots at equal steps of G(x_i) = i/(n-1)/2 + TV(x_i)/TV/2 (half by the samples' density,
/// half by the curvature's change), TV(x) the relative total
/// variation of the observed curvature up to x (each step's change over the sum of the two
/// magnitudes and twice the larger 1-sigma: a change of scale counts wherever it happens,
/// noise no more than about 1/2 per step, and a poorly determined sample cannot draw the
/// knots), interpolated linearly between samples.
fn adaptive_knots(x: &[f64], kappa: &[f64], sigma: &[f64], intervals: usize) -> Vec<f64> {
    let n = x.len();
    let mut tv = vec![0.0; n];
    for i in 1..n {
        let scale = kappa[i].abs() + kappa[i - 1].abs() + 2.0 * sigma[i].max(sigma[i - 1]);
        tv[i] = tv[i - 1] + (kappa[i] - kappa[i - 1]).abs() / scale;
    }
    let (span, total) = (x[n - 1] - x[0], tv[n - 1]);
    let g: Vec<f64> = (0..n)
        .map(|i| {
            let lin = i as f64 / (n - 1) as f64;
            if total > 0.0 {
                0.5 * lin + 0.5 * tv[i] / total
            } else {
                lin
            }
        })
        .collect();
    let mut knots = Vec::with_capacity(intervals + 1);
    knots.push(x[0]);
    let mut i = 0;
    for j in 1..intervals {
        let target = j as f64 / intervals as f64;
        while i + 1 < n && g[i + 1] < target {
            i += 1;
        }
        let (g0, g1) = (g[i], g[(i + 1).min(n - 1)]);
        let f = if g1 > g0 {
            ((target - g0) / (g1 - g0)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let k = x[i] + f * (x[(i + 1).min(n - 1)] - x[i]);
        // G is strictly increasing (its linear half is), so are the knots; guard rounding.
        let prev = *knots.last().expect("first knot");
        knots.push(if k > prev { k } else { prev + 1e-9 * span });
    }
    knots.push(x[n - 1]);
    knots
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn recovers_a_smooth_profile_within_its_sigma() {
        let n = 400;
        let x: Vec<f64> = (0..n).map(|i| i as f64 * 10.0).collect();
        let truth = |x: f64| 1e-4 * (1.0 + 0.3 * (x / 700.0).sin());
        let sigma = vec![2e-7; n];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 2e-7).unwrap();
        let k: Vec<f64> = x
            .iter()
            .map(|&xi| truth(xi) + noise.sample(&mut rng))
            .collect();
        let p = Profile::fit(Variable::ArcLength, &x, &k, &sigma, None, None, false).unwrap();
        p.validate().unwrap();
        let mut z2 = 0.0;
        for &xi in &x {
            let z = (p.kappa_at(xi) - truth(xi)) / p.sigma_at(xi);
            z2 += z * z;
            // Pointwise: a 5-sigma excursion has probability 6e-7 per (correlated) point.
            assert!(z.abs() < 5.0, "at {xi}: z = {z}");
        }
        // The smoothing bias is small against the sigma band: mean z^2 near 1 (allow 3).
        assert!(z2 / (n as f64) < 3.0, "mean z^2 {}", z2 / n as f64);
        // The profile is smoother than the data: far fewer degrees of freedom than samples.
        assert!(p.edf < 40.0, "edf {}", p.edf);
    }

    #[test]
    fn bad_inputs_are_refused_with_the_sample() {
        let x = [0.0, 1.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        let k = [1.0; 9];
        let s = [0.1; 9];
        let e = Profile::fit(Variable::Time, &x, &k, &s, Some(1), None, false).unwrap_err();
        assert!(e.to_string().contains("sample 2"), "{e}");
        let e =
            Profile::fit(Variable::Time, &x[..5], &k[..5], &s[..5], None, None, false).unwrap_err();
        assert!(e.to_string().contains("at least"), "{e}");
    }
}
