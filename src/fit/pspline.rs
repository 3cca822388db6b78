//! The penalised B-spline problem of one arc: the normal equations and the QR factor of their
//! rows, the refined solve, the trace of the hat matrix and the frequentist variance ratios.

use super::FitError;
use crate::numeric::banded::{Banded, BandedQr, Ldlt};
use crate::numeric::bspline::{DEGREE, basis};

/// Coefficients per coordinate, the factorisation, the weighted RSS and tr(H).
pub(super) type Solved = ([Vec<f64>; 3], Ldlt, f64, f64);

/// The first basis index and the values of orders 0..=2 at one sample.
pub(super) type SampleBasis = (usize, [[f64; DEGREE + 1]; 3]);

/// Iterative refinement steps of a solve at most (see [`Problem::solve`]), and the relative
/// size of a correction at which it stops (or when a step no longer halves the correction:
/// it has stalled at what the factor resolves). Most solves stop after two or three.
pub(super) const REFINEMENT_STEPS: usize = 8;
pub(super) const REFINEMENT_TOLERANCE: f64 = 1e-10;
/// A correction below this many noise sigmas also ends the refinement: it moves the fit (a
/// convex combination of the coefficients) by at most that, and its second derivative by at
/// most 4 / h^2 times it, 1e-4 of the acceleration's sigma for a fit whose window spans ten
/// knot intervals. Residuals about a reference orbit are a few sigmas in size, where the
/// relative tolerance asked for 1e-10 of them, a round more than this.
pub(super) const REFINEMENT_TOLERANCE_SIGMAS: f64 = 1e-7;

/// A solve whose last refinement step still moved the coefficients (and so the fit, a convex
/// combination of them) by more than REFINEMENT_FAILURE of their size and by more than
/// REFINEMENT_FAILURE_SIGMAS noise sigmas has not converged: the factor is no
/// preconditioner at that weight. An error, not a result; the weight searches take it as
/// inadmissible. A correction that stalls below them (at the rounding the normal equations
/// allow: measured up to 1.4e-6 of the coefficients on the real GPS residual fits at their
/// lightest weights, 1e-4 of their noise) is the solve's working precision.
pub(super) const REFINEMENT_FAILURE: f64 = 1e-6;
pub(super) const REFINEMENT_FAILURE_SIGMAS: f64 = 1e-2;

/// The normal equations of one set of weights and, made when first needed, the QR factor
/// of their data rows.
pub(super) struct Normal {
    pub(super) g: Banded,
    pub(super) rhs: [Vec<f64>; 3],
    pub(super) data: std::sync::OnceLock<BandedQr>,
}

/// The smallest pivot, relative to its row's diagonal, at which the LDL^T of the formed
/// normal matrix G + lambda P is used. Forming and eliminating perturb the matrix by about
/// 10 epsilon of its diagonal, so a pivot of 1e-11 of it is good to ~2e-4, and so are the
/// selected inverse's entries that hang on it (the variances, the trace of the hat matrix;
/// the solves are refined anyway); below, the factor is made by rotations
/// ([`banded::BandedQr`]), whose perturbation is relative to each row and keeps the small
/// pivots' information that forming the matrix rounds away. The LDL^T costs a fraction of
/// the rotations, so it serves wherever it is good enough.
pub(super) const LDLT_SAFE_RELATIVE_PIVOT: f64 = 1e-11;

pub(super) struct Problem<'a> {
    pub(super) u: Vec<f64>,
    /// Basis at every sample, computed once (orders 0..=2).
    pub(super) basis: Vec<SampleBasis>,
    pub(super) y: [Vec<f64>; 3],
    /// Velocity observations in scaled units (dx/du) and their weight.
    pub(super) vel: Option<([Vec<f64>; 3], f64)>,
    pub(super) weights: Vec<f64>,
    pub(super) intervals: usize,
    pub(super) penalty: Banded,
    pub(super) penalty_order: usize,
    /// The noise sigma in the scaled units of the positions.
    pub(super) sigma_scaled: f64,
    pub(super) object: &'a str,
}

impl Problem<'_> {
    pub(super) fn n_coef(&self) -> usize {
        self.intervals + DEGREE
    }

    /// The QR factor of the weighted data rows (R_G^T R_G = G), from which the factor of a
    /// heavy smoothing weight is made ([`Problem::factor`]).
    pub(super) fn data_factor(&self) -> BandedQr {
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
    pub(super) fn normal_matrix(&self) -> Normal {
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
            data: std::sync::OnceLock::new(),
        }
    }

    /// The factorisation of G + lambda P: the LDL^T of the formed matrix while its pivots
    /// stay above [`LDLT_SAFE_RELATIVE_PIVOT`] of their diagonals; else the data rows' factor
    /// R_G and the penalty's difference rows sqrt(lambda) D, merged in column order and
    /// rotated into one R (see [`BandedQr`]). Forming G + lambda P at heavy weights (or with
    /// velocity rows 1e4 times the positions') rounds away the data's information on the
    /// penalty's null space: its LDL^T then gave negative pivots of a positive definite
    /// matrix.
    pub(super) fn factor(&self, normal: &Normal, lambda: f64) -> Result<Ldlt, FitError> {
        if let Ok(f) = normal
            .g
            .ldlt_of_sum(lambda, &self.penalty, LDLT_SAFE_RELATIVE_PIVOT)
        {
            return Ok(f);
        }
        let data = normal.data.get_or_init(|| self.data_factor());
        let k = self.n_coef();
        let q = self.penalty_order;
        let difference: Vec<f64> = (0..=q)
            .map(|i| {
                let c = crate::numeric::bspline::binomial(q, i);
                if (q - i).is_multiple_of(2) { c } else { -c }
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

    /// The coefficients for lambda and the factorisation, without the RSS and tr H (a
    /// reweighting pass at a fixed weight needs only the coefficients; [`Problem::complete`]
    /// adds the two to the last pass's).
    pub(super) fn coefficients(
        &self,
        normal: &Normal,
        lambda: f64,
    ) -> Result<([Vec<f64>; 3], Ldlt), FitError> {
        let f = self.factor(normal, lambda)?;
        let coef = self.solve_with(&f, &normal.g, &normal.rhs, lambda)?;
        Ok((coef, f))
    }

    /// The solve of [`Problem::coefficients`] completed with its RSS (weighted) and tr H: the
    /// same numbers as [`Problem::solve`] gives.
    pub(super) fn complete(&self, normal: &Normal, coef: [Vec<f64>; 3], f: Ldlt) -> Solved {
        let (tr, rss) = rayon::join(
            || f.selected_inverse().trace_product(&normal.g),
            || self.rss(&coef),
        );
        (coef, f, rss, tr)
    }

    /// Solves for lambda; returns coefficients, factorisation, RSS (weighted), tr H.
    pub(super) fn solve(&self, normal: &Normal, lambda: f64) -> Result<Solved, FitError> {
        let f = self.factor(normal, lambda)?;
        // The coefficients and the trace of the hat matrix are independent.
        let (coef, tr) = rayon::join(
            || self.solve_with(&f, &normal.g, &normal.rhs, lambda),
            || f.selected_inverse().trace_product(&normal.g),
        );
        let coef = coef?;
        let rss = self.rss(&coef);
        Ok((coef, f, rss, tr))
    }

    /// The coefficients for the right-hand sides `rhs` with the factorisation `f` of
    /// g + lambda P, refined iteratively with the compensated residual: the factorisation of
    /// a matrix whose entries reach lambda C(10, 5) is only a preconditioner for the smooth
    /// part of the solution. Measured before this: the weighted RSS was not monotonic in
    /// lambda, and on 2e4 LEO samples at 1 m the fit left a 1 m systematic. Each step gains
    /// the factor's accuracy; it stops when the correction falls below 1e-10 of the
    /// coefficients.
    pub(super) fn solve_with(
        &self,
        f: &Ldlt,
        g: &Banded,
        rhs: &[Vec<f64>; 3],
        lambda: f64,
    ) -> Result<[Vec<f64>; 3], FitError> {
        self.solve_refined(f, g, rhs, lambda, REFINEMENT_TOLERANCE_SIGMAS)
    }

    /// [`Problem::solve_with`] stopping at corrections below `sigmas` noise sigmas (or its
    /// relative tolerance).
    fn solve_refined(
        &self,
        f: &Ldlt,
        g: &Banded,
        rhs: &[Vec<f64>; 3],
        lambda: f64,
        sigmas: f64,
    ) -> Result<[Vec<f64>; 3], FitError> {
        // The three coordinates are independent, each refined until its own correction is
        // small; their substitutions share one sweep through the factor (latency-bound
        // chains, interleaved: see [`Ldlt::solve_columns`]), and each residual is parallel
        // over the rows.
        let mut coef = rhs.clone();
        {
            let mut views: Vec<&mut [f64]> = coef.iter_mut().map(|c| c.as_mut_slice()).collect();
            f.solve_columns(&mut views);
        }
        let size: [f64; 3] = std::array::from_fn(|d| {
            coef[d]
                .iter()
                .fold(0.0f64, |m, x| m.max(x.abs()))
                .max(f64::MIN_POSITIVE)
        });
        let mut last = [f64::INFINITY; 3];
        let mut active = [true; 3];
        for _ in 0..REFINEMENT_STEPS {
            let open: Vec<usize> = (0..3).filter(|d| active[*d]).collect();
            if open.is_empty() {
                break;
            }
            let mut deltas = Banded::refinement_residuals(
                &open.iter().map(|&d| rhs[d].as_slice()).collect::<Vec<_>>(),
                g,
                lambda,
                &self.penalty,
                &open.iter().map(|&d| coef[d].as_slice()).collect::<Vec<_>>(),
            );
            {
                let mut views: Vec<&mut [f64]> =
                    deltas.iter_mut().map(|c| c.as_mut_slice()).collect();
                f.solve_columns(&mut views);
            }
            for (&d, delta) in open.iter().zip(&deltas) {
                let worst = delta.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                coef[d].iter_mut().zip(delta).for_each(|(x, e)| *x += e);
                // Each step shrinks the error by ~1e-4 (measured on the LEO fixtures: first
                // corrections of 1e-5 to 1e-2 of the coefficients, then 1e-9, then 1e-13), so
                // after a correction of 1e-10 what is left is ~1e-14: nanometres in position.
                // A step that no longer halves the correction has met the rounding floor.
                let stalled = worst > 0.5 * last[d];
                last[d] = worst;
                if worst <= REFINEMENT_TOLERANCE * size[d]
                    || worst <= sigmas * self.sigma_scaled
                    || stalled
                {
                    active[d] = false;
                }
            }
        }
        for d in 0..3 {
            let (last, size) = (last[d], size[d]);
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

    pub(super) fn residuals(&self, coef: &[Vec<f64>; 3], i: usize) -> ([f64; 3], [f64; 3]) {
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

    pub(super) fn rss(&self, coef: &[Vec<f64>; 3]) -> f64 {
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

/// Samples per side of the centre used by [`frequentist_ratio`]'s equivalent problem.
pub(super) const RATIO_HALF_WIDTH: usize = 150;

/// Frequentist-to-Bayesian variance ratios of the four derivative orders at the centre of an
/// equivalent problem: the central `2 * RATIO_HALF_WIDTH + 1` samples of this one (same
/// sampling, weights, penalty and lambda). With x = A^-1 b for the basis row b of each
/// derivative at the centre, the Bayesian variance is b^T x and the frequentist one
/// x^T G x: two banded solves, no dense inverse.
/// The Bayesian variance also counts the prior's allowance for bias; the frequentist one is
/// the spread of the estimate over noise realisations, which is what the error statistics of
/// a fixture measure.
pub(super) fn frequentist_ratio(problem: &Problem, lambda: f64) -> Result<[f64; 4], FitError> {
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
            let c = crate::numeric::bspline::binomial(q, i);
            if (q - i).is_multiple_of(2) { c } else { -c }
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

pub(super) fn trace(b: &Banded) -> f64 {
    (0..b.n).map(|i| b.get(i, i)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numeric::bspline::{basis, difference_penalty};

    /// The refinement's stop at [`REFINEMENT_TOLERANCE_SIGMAS`]: data the size of residuals
    /// about a reference orbit (a signal of 3 sigmas plus unit noise, sigma 1 in the scaled
    /// units), 3000 samples on 600 intervals, at weights from light to heavy (1 to 1e12
    /// times the data's trace). Against the solve refined to the relative tolerance alone,
    /// every coefficient within the stated bound, 1e-7 sigma (what is left after a step is
    /// about 1e-4 of its correction, so the bound holds with room: measured at most 3e-13),
    /// where the factor's solve alone is not at the heavy weights.
    #[test]
    fn the_noise_relative_stop_leaves_the_coefficients_within_its_bound() {
        let n = 3000;
        let intervals = 600;
        let u: Vec<f64> = (0..n)
            .map(|i| i as f64 * intervals as f64 / (n - 1) as f64)
            .collect();
        // Unit-variance noise from a fixed sequence (uniform on +-sqrt(3)).
        let noise = |i: usize, d: usize| {
            let x = ((i * 7919 + d * 104_729) % 10_007) as f64 / 10_007.0;
            (x - 0.5) * 12f64.sqrt()
        };
        let y: [Vec<f64>; 3] = std::array::from_fn(|d| {
            (0..n)
                .map(|i| 3.0 * (0.01 * u[i] + d as f64).sin() + noise(i, d))
                .collect()
        });
        let problem = Problem {
            basis: u
                .iter()
                .map(|&x| {
                    let (m, b) = basis(x, intervals);
                    (m, [b[0], b[1], b[2]])
                })
                .collect(),
            u,
            y,
            vel: None,
            weights: vec![1.0; n],
            intervals,
            penalty: difference_penalty(intervals + DEGREE, 5),
            penalty_order: 5,
            sigma_scaled: 1.0,
            object: "test",
        };
        let normal = problem.normal_matrix();
        let unit = trace(&normal.g) / trace(&problem.penalty);
        let largest_difference = |a: &[Vec<f64>; 3], b: &[Vec<f64>; 3]| {
            (0..3)
                .flat_map(|d| a[d].iter().zip(&b[d]).map(|(x, y)| (x - y).abs()))
                .fold(0.0f64, f64::max)
        };
        for decade in [0, 3, 6, 9, 12] {
            let lambda = unit * 10f64.powi(decade);
            let f = problem.factor(&normal, lambda).unwrap();
            let fast = problem
                .solve_with(&f, &normal.g, &normal.rhs, lambda)
                .unwrap();
            let full = problem
                .solve_refined(&f, &normal.g, &normal.rhs, lambda, 0.0)
                .unwrap();
            let worst = largest_difference(&fast, &full);
            let mut bare = normal.rhs.clone();
            {
                let mut views: Vec<&mut [f64]> =
                    bare.iter_mut().map(|c| c.as_mut_slice()).collect();
                f.solve_columns(&mut views);
            }
            let unrefined = largest_difference(&bare, &full);
            // At heavy weights the factor alone misses the bound (measured 2e-7 and 1.5e-4
            // sigma at 1e9 and 1e12): the data need the refinement the stop must not cut.
            if decade >= 9 {
                assert!(
                    unrefined > REFINEMENT_TOLERANCE_SIGMAS * problem.sigma_scaled,
                    "lambda 1e{decade} x unit: the unrefined solve already within the bound ({unrefined:e})"
                );
            }
            assert!(
                worst <= REFINEMENT_TOLERANCE_SIGMAS * problem.sigma_scaled,
                "lambda 1e{decade} x unit: coefficients differ by {worst:e} sigma"
            );
        }
    }
}
