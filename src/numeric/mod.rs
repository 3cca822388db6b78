//! Numerical building blocks with no knowledge of orbits: the one tolerance type, the SVD
//! (faer's for general matrices, a one-sided Jacobi for k x 3 systems) and pseudoinverses.
//! A leaf: it imports nothing of the crate.

use nalgebra::{DMatrix, RowVector3, Vector3};
use serde::Serialize;

pub(crate) mod banded;
pub(crate) mod bspline;

/// Regula falsi with Illinois' rule on a bracket [a, b] of a root (values `fa`, `fb` of
/// opposite signs): [`Illinois::secant`] is the next point, [`Illinois::replace_a`] or
/// [`Illinois::replace_b`] keeps it at one end, and a value kept at the other end twice in a
/// row is halved there (so the bracket shrinks from both sides). The caller owns the loop, its
/// bound and its stopping test.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Illinois {
    pub a: f64,
    pub fa: f64,
    pub b: f64,
    pub fb: f64,
    /// Which end the last point replaced: -1 a, +1 b, 0 none yet.
    side: i8,
}

impl Illinois {
    pub fn new(a: f64, fa: f64, b: f64, fb: f64) -> Self {
        Illinois {
            a,
            fa,
            b,
            fb,
            side: 0,
        }
    }

    /// The secant's zero through (a, fa) and (b, fb).
    pub fn secant(&self) -> f64 {
        (self.a * self.fb - self.b * self.fa) / (self.fb - self.fa)
    }

    pub fn replace_a(&mut self, c: f64, fc: f64) {
        (self.a, self.fa) = (c, fc);
        if self.side == -1 {
            self.fb *= 0.5;
        }
        self.side = -1;
    }

    pub fn replace_b(&mut self, c: f64, fc: f64) {
        (self.b, self.fb) = (c, fc);
        if self.side == 1 {
            self.fa *= 0.5;
        }
        self.side = 1;
    }

    /// `b` moved to `c`, where the function has no value (NaN: the caller bisects until the
    /// bracket has values at both ends again).
    pub fn replace_b_unknown(&mut self, c: f64) {
        (self.b, self.fb) = (c, f64::NAN);
        self.side = 0;
    }
}

/// Why a numerical building block could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NumericError {
    /// faer's SVD did not converge.
    #[error("the SVD of a {rows}x{cols} matrix failed to converge")]
    Svd { rows: usize, cols: usize },
}

/// The one tolerance type: singular values below `max(abs, rel * sigma_max)` are dropped.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tolerance {
    pub abs: f64,
    pub rel: f64,
}

impl Default for Tolerance {
    /// abs 0, rel 1e-12: an f64 SVD resolves singular values to ~1e-16 of the largest; 1e-12
    /// keeps four decades of margin for rows that are dependent only to rounding.
    fn default() -> Self {
        Tolerance {
            abs: 0.0,
            rel: 1e-12,
        }
    }
}

impl Tolerance {
    /// A tolerance of `abs` or `rel` of a scale, whichever is larger.
    pub const fn new(abs: f64, rel: f64) -> Self {
        Tolerance { abs, rel }
    }

    /// The threshold for a scale `scale` (a largest singular value, a reference value's
    /// magnitude): max(abs, rel * scale).
    pub fn threshold(&self, scale: f64) -> f64 {
        self.abs.max(self.rel * scale)
    }

    /// Whether `actual` is within the tolerance of `expected`: finite, and
    /// |actual - expected| <= max(abs, rel * |expected|).
    pub fn admits(&self, expected: f64, actual: f64) -> bool {
        actual.is_finite() && (actual - expected).abs() <= self.threshold(expected.abs())
    }
}

/// A thin singular value decomposition A = U diag(s) V^T (s descending).
#[derive(Debug, Clone)]
pub struct Svd {
    pub u: DMatrix<f64>,
    pub s: Vec<f64>,
    pub v: DMatrix<f64>,
}

/// The SVD of a k x 3 matrix given by its rows, by one-sided (Hestenes) Jacobi: plane
/// rotations orthogonalise the three columns until every pair is orthogonal to 1e-15 of
/// their norms; the singular values are then the column norms, V the accumulated rotations
/// and U the normalised columns. Accurate to rounding relative to the largest singular value
/// (the unit test checks it against faer), and fast: the one-body solve of 5 rows takes
/// 0.47 us with it against 2.50 us with faer's general SVD (`cargo bench --bench fundamental`).
/// Returns (singular values, descending; V's columns; A V's columns, i.e. U diag(s)).
pub fn svd_rows3(rows: &[RowVector3<f64>]) -> ([f64; 3], [Vector3<f64>; 3], Vec<[f64; 3]>) {
    // w[r] = row r of A V (so column j of A V is (w[r][j])_r).
    let mut w: Vec<[f64; 3]> = rows.iter().map(|r| [r[0], r[1], r[2]]).collect();
    let mut v = [Vector3::x(), Vector3::y(), Vector3::z()];
    for _sweep in 0..40 {
        let mut rotated = false;
        for (p, q) in [(0usize, 1usize), (0, 2), (1, 2)] {
            let (mut alpha, mut beta, mut gamma) = (0.0, 0.0, 0.0);
            for r in &w {
                alpha += r[p] * r[p];
                beta += r[q] * r[q];
                gamma += r[p] * r[q];
            }
            if gamma == 0.0 || gamma.abs() <= 1e-15 * (alpha * beta).sqrt() {
                continue;
            }
            rotated = true;
            let zeta = (beta - alpha) / (2.0 * gamma);
            let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
            let c = 1.0 / (1.0 + t * t).sqrt();
            let s = c * t;
            for r in &mut w {
                let (x, y) = (r[p], r[q]);
                r[p] = c * x - s * y;
                r[q] = s * x + c * y;
            }
            let (vp, vq) = (v[p], v[q]);
            v[p] = vp * c - vq * s;
            v[q] = vp * s + vq * c;
        }
        if !rotated {
            break;
        }
    }
    let mut sv = [0.0; 3];
    for (j, s) in sv.iter_mut().enumerate() {
        *s = w.iter().map(|r| r[j] * r[j]).sum::<f64>().sqrt();
    }
    // Descending order.
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| sv[b].total_cmp(&sv[a]));
    let sv_sorted = order.map(|j| sv[j]);
    let v_sorted = order.map(|j| v[j]);
    let w_sorted: Vec<[f64; 3]> = w.iter().map(|r| order.map(|j| r[j])).collect();
    (sv_sorted, v_sorted, w_sorted)
}

/// x = A^+ c from [`svd_rows3`]'s (s, V, A V), singular values at or below `thr` dropped,
/// and the rank kept: x = sum_j V_j (A V)_j . c / s_j^2.
pub fn pinv_rows3(
    (s, v, w): &([f64; 3], [Vector3<f64>; 3], Vec<[f64; 3]>),
    c: &[f64],
    thr: f64,
) -> (Vector3<f64>, usize) {
    let mut x = Vector3::zeros();
    let mut rank = 0;
    for j in 0..3 {
        if s[j] > thr {
            rank += 1;
            let proj: f64 = w.iter().zip(c).map(|(r, ci)| r[j] * ci).sum();
            x += v[j] * (proj / (s[j] * s[j]));
        }
    }
    (x, rank)
}

/// The thin SVD by faer. (nalgebra 0.35's SVD was measured to lose accuracy on some small
/// consistent systems: on the 4 x 3 rows of a curvature-plus-speed-rate constraint its
/// solution left a residual of 4e-6 against a right-hand side of 1e-4. kappa uses faer's, or
/// [`svd_rows3`] for k x 3 systems.)
pub fn svd(a: &DMatrix<f64>) -> Result<Svd, NumericError> {
    let (rows, cols) = a.shape();
    if rows == 0 || cols == 0 {
        return Ok(Svd {
            u: DMatrix::zeros(rows, 0),
            s: Vec::new(),
            v: DMatrix::zeros(cols, 0),
        });
    }
    let fm = faer::Mat::<f64>::from_fn(rows, cols, |i, j| a[(i, j)]);
    let d = fm
        .thin_svd()
        .map_err(|_| NumericError::Svd { rows, cols })?;
    let sv = d.S().column_vector();
    let k = sv.nrows();
    let (u, v) = (d.U(), d.V());
    Ok(Svd {
        u: DMatrix::from_fn(rows, k, |i, j| u[(i, j)]),
        s: (0..k).map(|i| sv[i]).collect(),
        v: DMatrix::from_fn(cols, k, |i, j| v[(i, j)]),
    })
}

/// The pseudoinverse of `b` by SVD with `tol`: returns (B^+, rank, singular values).
pub fn pseudoinverse(
    b: &DMatrix<f64>,
    tol: &Tolerance,
) -> Result<(DMatrix<f64>, usize, Vec<f64>), NumericError> {
    let (rows, cols) = b.shape();
    let d = svd(b)?;
    let smax = d.s.first().copied().unwrap_or(0.0);
    let thr = tol.threshold(smax);
    let mut pinv = DMatrix::<f64>::zeros(cols, rows);
    let mut rank = 0;
    for (i, &si) in d.s.iter().enumerate() {
        if si > thr && si > 0.0 {
            rank += 1;
            for r in 0..cols {
                let vr = d.v[(r, i)] / si;
                for c in 0..rows {
                    pinv[(r, c)] += vr * d.u[(c, i)];
                }
            }
        }
    }
    Ok((pinv, rank, d.s))
}

/// The dot product with four running sums (one sum's chain of additions is the loop's
/// latency bound; four let the additions overlap).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0.0; 4];
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Reduces the first `rows` rows of `a` to their triangle in place by Householder
/// reflections (the R of a QR factorisation, its diagonal of either sign, below it zeros);
/// returns the triangle's rows, min(rows, columns). For the block-wise least squares of tall
/// designs: the triangle so far stacked on the next block's rows, reduced again, with no
/// copy and no allocation (nalgebra's QR takes the matrix by value and unpacks R into a new
/// one).
pub(crate) fn triangularize(a: &mut DMatrix<f64>, rows: usize) -> usize {
    let (ld, cols) = a.shape();
    let rows = rows.min(ld);
    let data = a.as_mut_slice();
    for j in 0..cols.min(rows) {
        let (head, tail) = data.split_at_mut((j + 1) * ld);
        let x = &mut head[j * ld + j..j * ld + rows];
        let norm = dot(x, x).sqrt();
        if norm == 0.0 {
            continue;
        }
        // v = x - alpha e1 with alpha of the sign opposite x0 (no cancellation); then
        // H = I - 2 v v^T / (v^T v) maps x to alpha e1.
        let alpha = if x[0] > 0.0 { -norm } else { norm };
        x[0] -= alpha;
        let vv = dot(x, x);
        for c in 0..cols - j - 1 {
            let col = &mut tail[c * ld + j..c * ld + rows];
            let s = 2.0 * dot(x, col) / vv;
            for (y, v) in col.iter_mut().zip(x.iter()) {
                *y -= s * v;
            }
        }
        x[0] = alpha;
        x[1..].iter_mut().for_each(|v| *v = 0.0);
    }
    rows.min(cols)
}

#[cfg(test)]
mod tests {

    /// The in-place triangle is the QR factorisation's R: R^T R = A^T A to rounding, the
    /// same triangle as nalgebra's QR up to the signs of its rows, and zeros below it; also
    /// for fewer rows than columns (the triangle is then the rows' trapezoid).
    #[test]
    fn the_in_place_triangle_is_the_qr_factorisation_s() {
        for (rows, cols) in [(40, 16), (16, 16), (5, 16), (1, 3)] {
            let a = DMatrix::from_fn(rows + 3, cols, |i, j| {
                ((i * 7919 + j * 104_729) % 1000) as f64 / 500.0 - 1.0
                    + if i == j { 3.0 } else { 0.0 }
            });
            let mut b = a.clone();
            let top = triangularize(&mut b, rows);
            assert_eq!(top, rows.min(cols));
            let used = a.rows(0, rows).into_owned();
            let r = b.rows(0, top).into_owned();
            let gram = used.transpose() * &used;
            let back = r.transpose() * &r;
            assert!(
                (&gram - &back).amax() <= 1e-13 * gram.amax(),
                "{rows}x{cols}"
            );
            let reference = used.clone().qr().unpack_r();
            for i in 0..top {
                let sign = if (r[(i, i)] > 0.0) == (reference[(i, i)] > 0.0) {
                    1.0
                } else {
                    -1.0
                };
                for j in 0..cols {
                    assert!(
                        (r[(i, j)] - sign * reference[(i, j)]).abs() <= 1e-13 * gram.amax().sqrt()
                    );
                }
            }
            assert!(b.rows(top, rows - top).iter().all(|v| *v == 0.0));
            // The rows past `rows` are left as they were.
            assert_eq!(b.rows(rows, 3), a.rows(rows, 3));
        }
    }
    use super::*;

    /// x^2 - 2 on [0, 2]: Illinois converges superlinearly, to 1e-12 in under 20 points.
    #[test]
    fn illinois_finds_a_root_from_both_sides() {
        let f = |x: f64| x * x - 2.0;
        let mut r = Illinois::new(0.0, f(0.0), 2.0, f(2.0));
        let mut points = 0;
        while (r.b - r.a).abs() > 1e-12 && points < 20 {
            let c = r.secant();
            let fc = f(c);
            if fc < 0.0 {
                r.replace_a(c, fc);
            } else {
                r.replace_b(c, fc);
            }
            points += 1;
        }
        assert!(
            (r.b - r.a).abs() <= 1e-12,
            "bracket {} after {points}",
            r.b - r.a
        );
        assert!((r.a - 2f64.sqrt()).abs() <= 1e-12);
    }

    #[test]
    fn a_tolerance_admits_within_its_bound_and_never_a_non_finite_value() {
        let t = Tolerance::new(1e-3, 1e-6);
        // Near zero the absolute part bounds, far from it the relative part.
        assert!(t.admits(0.0, 9e-4) && !t.admits(0.0, 1.1e-3));
        assert!(t.admits(1e4, 1e4 + 9e-3) && !t.admits(1e4, 1e4 + 1.1e-2));
        assert!(!t.admits(1.0, f64::NAN) && !t.admits(1.0, f64::INFINITY));
    }

    #[test]
    fn jacobi_svd_of_k_by_3_matches_faer_and_solves_to_rounding() {
        // Random k x 3 matrices (k = 1..8, some rank-deficient): singular values against
        // faer's to 1e-13 of the largest, and A V = U diag(s) with orthogonal columns.
        let mut x = 12345u64;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 11) as f64) / (1u64 << 53) as f64 - 0.5
        };
        for trial in 0..300 {
            let k = 1 + trial % 8;
            let mut rows: Vec<RowVector3<f64>> = (0..k)
                .map(|_| RowVector3::new(next(), next(), next()))
                .collect();
            if trial % 5 == 0 && k > 1 {
                rows[k - 1] = rows[0] * 2.0;
            }
            let (s, v, w) = svd_rows3(&rows);
            let am = DMatrix::from_fn(k, 3, |i, j| rows[i][j]);
            let reference = svd(&am).unwrap();
            for (i, &sr) in reference.s.iter().enumerate() {
                assert!(
                    (s[i] - sr).abs() < 1e-13 * s[0],
                    "trial {trial}: {s:?} vs {:?}",
                    reference.s
                );
            }
            for a in 0..3 {
                assert!((v[a].norm() - 1.0).abs() < 1e-14);
                for b in 0..a {
                    assert!(v[a].dot(&v[b]).abs() < 1e-14);
                    let dot: f64 = w.iter().map(|r| r[a] * r[b]).sum();
                    assert!(dot.abs() < 1e-13 * s[0] * s[0], "columns {a}, {b}: {dot}");
                }
            }
        }
    }
}
