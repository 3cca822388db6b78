//! Symmetric positive definite banded matrices: LDL^T factorisation, solves, and the
//! selected inverse (the entries of A^-1 inside the band) by the Takahashi recursion.
//!
//! Written here rather than taken from faer because the smoothing fit needs the band of the
//! inverse (for the trace of the hat matrix and for the Bayesian variance of every derivative)
//! in O(n w^2), which no crate provides; faer's dense inverse is the reference in the tests.

/// A symmetric banded matrix of order `n` and half-bandwidth `w`, stored by rows:
/// `band[i * (w + 1) + k] = A[i][i - k]` for k = 0..=w.
#[derive(Debug, Clone, PartialEq)]
pub struct Banded {
    pub n: usize,
    pub w: usize,
    pub band: Vec<f64>,
}

/// The matrix is not positive definite: the pivot at `index` was `pivot`.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("banded matrix not positive definite: pivot {pivot:e} at row {index}")]
pub struct NotPositiveDefinite {
    pub index: usize,
    pub pivot: f64,
}

impl Banded {
    /// A zero matrix.
    pub fn zeros(n: usize, w: usize) -> Banded {
        Banded {
            n,
            w,
            band: vec![0.0; n * (w + 1)],
        }
    }

    /// Entry (i, j) with |i - j| <= w (0 outside the band).
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        let k = i - j;
        if k > self.w {
            0.0
        } else {
            self.band[i * (self.w + 1) + k]
        }
    }

    /// Adds `x` to entries (i, j) and (j, i), |i - j| <= w.
    #[inline]
    pub fn add(&mut self, i: usize, j: usize, x: f64) {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        self.band[i * (self.w + 1) + (i - j)] += x;
    }

    /// `self + s * other` (other's bandwidth must not exceed self's).
    pub fn plus_scaled(&self, s: f64, other: &Banded) -> Banded {
        let mut out = self.clone();
        for i in 0..self.n {
            for k in 0..=other.w.min(i) {
                out.band[i * (self.w + 1) + k] += s * other.band[i * (other.w + 1) + k];
            }
        }
        out
    }

    /// The trace of `self * other` for two symmetric banded matrices (sum of elementwise
    /// products over the common band).
    pub fn trace_product(&self, other: &Banded) -> f64 {
        let w = self.w.min(other.w);
        let mut t = 0.0;
        for i in 0..self.n {
            for k in 0..=w.min(i) {
                let p = self.band[i * (self.w + 1) + k] * other.band[i * (other.w + 1) + k];
                t += if k == 0 { p } else { 2.0 * p };
            }
        }
        t
    }

    /// The residual `rhs - g x - s (p x)` of the system (g + s p) x = rhs, for iterative
    /// refinement. `p x` is summed with error-free products and compensated sums, as if in
    /// twice the working precision (Ogita, Rump & Oishi 2005): with a heavy smoothing weight
    /// the penalty's rows, of integer entries up to C(2q, q), cancel to ~1e-9 of their terms
    /// on a smooth x, and in plain arithmetic that rounding is as large as the data's own
    /// residual. The products are exact without a fused multiply-add: x is split into two
    /// halves of 26 bits (Veltkamp), and an integer entry below 2^26 times either half is
    /// exact. `g x` has no such cancellation and is summed plainly.
    pub fn refinement_residual(rhs: &[f64], g: &Banded, s: f64, p: &Banded, x: &[f64]) -> Vec<f64> {
        let n = g.n;
        let (xh, xl): (Vec<f64>, Vec<f64>) = x.iter().map(|&v| split(v)).unzip();
        let entry = |m: &Banded, i: usize, j: usize| -> f64 {
            if i >= j {
                m.band[i * (m.w + 1) + (i - j)]
            } else {
                m.band[j * (m.w + 1) + (j - i)]
            }
        };
        (0..n)
            .map(|i| {
                let mut gx = 0.0;
                for j in i.saturating_sub(g.w)..(i + g.w + 1).min(n) {
                    gx += entry(g, i, j) * x[j];
                }
                let (mut hi, mut lo) = (0.0, 0.0);
                for j in i.saturating_sub(p.w)..(i + p.w + 1).min(n) {
                    let a = entry(p, i, j);
                    for prod in [a * xh[j], a * xl[j]] {
                        let (sum, err) = two_sum(hi, prod);
                        hi = sum;
                        lo += err;
                    }
                }
                let (px, pe) = two_sum(hi, lo);
                let (spx, sperr) = two_prod(s, px);
                let sperr = sperr + s * pe;
                let (r1, e1) = two_sum(rhs[i], -gx);
                let (r2, e2) = two_sum(r1, -spx);
                r2 + (e1 + e2 - sperr)
            })
            .collect()
    }

    /// The factorisation A = L D L^T.
    pub fn ldlt(&self) -> Result<Ldlt, NotPositiveDefinite> {
        let (n, w) = (self.n, self.w);
        let mut l = vec![0.0; n * (w + 1)]; // l[i*(w+1)+k] = L[i][i-k], k >= 1
        let mut d = vec![0.0; n];
        let scale = (0..n)
            .map(|i| self.get(i, i).abs())
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        for j in 0..n {
            let lo = j.saturating_sub(w);
            let mut dj = self.get(j, j);
            for k in lo..j {
                let ljk = l[j * (w + 1) + (j - k)];
                dj -= ljk * ljk * d[k];
            }
            if dj.is_nan() || dj <= 1e-15 * scale {
                return Err(NotPositiveDefinite {
                    index: j,
                    pivot: dj,
                });
            }
            d[j] = dj;
            for i in (j + 1)..(j + w + 1).min(n) {
                let lo_i = i.saturating_sub(w);
                let mut s = self.get(i, j);
                for k in lo_i.max(lo)..j {
                    s -= l[i * (w + 1) + (i - k)] * l[j * (w + 1) + (j - k)] * d[k];
                }
                l[i * (w + 1) + (i - j)] = s / dj;
            }
        }
        Ok(Ldlt { n, w, l, d })
    }
}

/// a + b as an unevaluated sum (sum, error), exactly (Knuth's TwoSum).
#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// Veltkamp's split: a = hi + lo exactly, each with at most 26 significant bits.
#[inline]
fn split(a: f64) -> (f64, f64) {
    const FACTOR: f64 = 134_217_729.0; // 2^27 + 1
    let c = FACTOR * a;
    let hi = c - (c - a);
    (hi, a - hi)
}

/// a b as an unevaluated sum (product, error), exactly (Dekker's TwoProduct, no FMA).
#[inline]
fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    let (ah, al) = split(a);
    let (bh, bl) = split(b);
    (p, ((ah * bh - p) + ah * bl + al * bh) + al * bl)
}

/// An LDL^T factorisation of a banded SPD matrix.
#[derive(Debug, Clone)]
pub struct Ldlt {
    pub n: usize,
    pub w: usize,
    l: Vec<f64>,
    d: Vec<f64>,
}

impl Ldlt {
    #[inline]
    fn lij(&self, i: usize, j: usize) -> f64 {
        self.l[i * (self.w + 1) + (i - j)]
    }

    /// Solves A x = b in place.
    pub fn solve_in_place(&self, b: &mut [f64]) {
        let (n, w) = (self.n, self.w);
        for i in 0..n {
            let mut s = b[i];
            for k in i.saturating_sub(w)..i {
                s -= self.lij(i, k) * b[k];
            }
            b[i] = s;
        }
        for i in 0..n {
            b[i] /= self.d[i];
        }
        for i in (0..n).rev() {
            let mut s = b[i];
            for k in (i + 1)..(i + w + 1).min(n) {
                s -= self.lij(k, i) * b[k];
            }
            b[i] = s;
        }
    }

    /// log det A.
    pub fn log_det(&self) -> f64 {
        self.d.iter().map(|d| d.ln()).sum()
    }

    /// The entries of A^-1 within the band (Takahashi et al. 1973): from the last row up,
    /// S_ij = -sum_{k>i} L_ki S_kj (j > i) and S_ii = 1/d_i - sum_{k>i} L_ki S_ki.
    pub fn selected_inverse(&self) -> Banded {
        let (n, w) = (self.n, self.w);
        let mut s = Banded::zeros(n, w);
        for i in (0..n).rev() {
            let hi = (i + w + 1).min(n);
            for j in ((i + 1)..hi).rev() {
                let mut acc = 0.0;
                for k in (i + 1)..hi {
                    acc -= self.lij(k, i) * s.get(k, j);
                }
                s.band[j * (w + 1) + (j - i)] = acc;
            }
            let mut acc = 1.0 / self.d[i];
            for k in (i + 1)..hi {
                acc -= self.lij(k, i) * s.get(k, i);
            }
            s.band[i * (w + 1)] = acc;
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::linalg::solvers::DenseSolveCore;

    #[test]
    fn refinement_residual_is_exact_on_a_cancelling_penalty() {
        // x: a smooth quartic-plus-sine in [0.3, 1) at full precision, as exact multiples of
        // 2^-52, so that P x (P the 5th-difference penalty, integer entries) is computed
        // exactly in i128 and
        // compared: the compensated residual equals it to the last bit of the result, while
        // plain summation loses about 1e-4 of it to the cancellation of terms ~1e4 larger.
        let n = 200;
        let p = crate::fit::bspline::difference_penalty(n, 5);
        let scale = (1u64 << 52) as f64;
        let k: Vec<i128> = (0..n)
            .map(|i| {
                let t = i as f64 / n as f64;
                ((0.3 + t - 0.7 * t.powi(4) + 1e-6 * (40.0 * t).sin()) * scale).round() as i128
            })
            .collect();
        let x: Vec<f64> = k.iter().map(|v| *v as f64 / scale).collect();
        let g = Banded::zeros(n, 5);
        let r = Banded::refinement_residual(&vec![0.0; n], &g, 1.0, &p, &x);
        let mut plain_worst = 0.0f64;
        for i in 0..n {
            let exact: i128 = (i.saturating_sub(5)..(i + 6).min(n))
                .map(|j| p.get(i, j) as i128 * k[j])
                .sum();
            let exact = -(exact as f64) / scale;
            assert!(
                (r[i] - exact).abs() <= exact.abs() * 2.0 * f64::EPSILON,
                "row {i}: {} vs {exact}",
                r[i]
            );
            let plain: f64 = (i.saturating_sub(5)..(i + 6).min(n))
                .map(|j| p.get(i, j) * x[j])
                .sum();
            if exact != 0.0 {
                plain_worst = plain_worst.max(((-plain - exact) / exact).abs());
            }
        }
        // The plain sum is measurably worse (this is what the refinement is for).
        assert!(plain_worst > 1e-9, "{plain_worst:e}");
        // Dekker's product against an exact integer one.
        let (a, b) = (123_456_789.0_f64, 987_654_321.0_f64);
        let (pr, e) = two_prod(a, b);
        assert_eq!(pr as i128 + e as i128, 123_456_789_i128 * 987_654_321_i128);
    }

    fn random_spd(n: usize, w: usize, seed: u64) -> Banded {
        let mut x = seed;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 11) as f64) / (1u64 << 53) as f64 - 0.5
        };
        let mut a = Banded::zeros(n, w);
        for i in 0..n {
            for k in 1..=w.min(i) {
                a.add(i, i - k, next());
            }
            a.add(i, i, 2.0 * w as f64 + 1.0 + next());
        }
        a
    }

    #[test]
    fn solve_and_selected_inverse_match_a_dense_inverse() {
        let (n, w) = (40, 5);
        let a = random_spd(n, w, 7);
        let dense = faer::Mat::<f64>::from_fn(n, n, |i, j| a.get(i, j));
        let inv = dense.partial_piv_lu().inverse();
        let f = a.ldlt().unwrap();
        let s = f.selected_inverse();
        for i in 0..n {
            for j in i.saturating_sub(w)..=i {
                assert!((s.get(i, j) - inv[(i, j)]).abs() < 1e-13, "({i},{j})");
            }
        }
        let mut b: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let x_ref: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| inv[(i, j)] * b[j]).sum())
            .collect();
        f.solve_in_place(&mut b);
        for i in 0..n {
            assert!((b[i] - x_ref[i]).abs() < 1e-13);
        }
    }

    #[test]
    fn indefinite_matrices_are_reported_with_the_row() {
        let mut a = Banded::zeros(3, 1);
        a.add(0, 0, 1.0);
        a.add(1, 1, 1.0);
        a.add(1, 0, 2.0);
        a.add(2, 2, 1.0);
        let e = a.ldlt().unwrap_err();
        assert_eq!(e.index, 1);
    }
}
