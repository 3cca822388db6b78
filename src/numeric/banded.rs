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

/// The matrix is not positive definite to working precision: the pivot at `index` was
/// `pivot`, `relative` times the row's diagonal entry.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "banded matrix not positive definite to working precision: pivot {pivot:e} at row {index}, {relative:e} of its diagonal"
)]
pub struct NotPositiveDefinite {
    pub index: usize,
    pub pivot: f64,
    /// The pivot over the diagonal entry of its row of the matrix factored.
    pub relative: f64,
}

/// LDL^T: a pivot at most this many machine epsilons of its row's diagonal is lost to the
/// rounding of the elimination that produced it (each of the w <= 15 eliminated terms adds
/// about one epsilon of the diagonal), so the matrix is not positive definite to working
/// precision, whatever its sign.
pub const LDLT_PIVOT_EPSILONS: f64 = 64.0;

/// QR: the smallest pivot r_jj^2 of R^T R = A accepted, relative to A's diagonal entry A_jj
/// (the sum of squares of column j). The factor itself stays accurate far below it (rotations
/// never form A), but the selected inverse computed from it (the trace of the hat matrix,
/// every Bayesian variance) loses about epsilon / (r_jj^2 / A_jj) of its relative accuracy:
/// measured on a LEO residual fit, the effective degrees of freedom stop falling with the
/// weight (20 % off) at relative pivots of 6e-16 and the variances go negative at 6e-17,
/// while at 6e-14 both agree with a fit one decade lighter. At 1e-14 the selected inverse
/// is good to about 2 %; a heavier weight is refused with its row and relative pivot.
pub const QR_RELATIVE_PIVOT: f64 = 1e-14;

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
    /// residual. The products are made exact by the fused multiply-add where the CPU has one
    /// (checked at run time: half the instructions of the whole residual), else by splitting
    /// x into two halves of 26 bits (Veltkamp): an integer entry below 2^26 times either half
    /// is exact ([`residual_rows`]). The two agree to the last bit or two of the residual, not
    /// bit for bit: a fit's last digits may differ between CPUs with and without FMA (the
    /// refined solution is the same to the refinement's tolerance). `g x` has no such
    /// cancellation and is summed plainly.
    ///
    /// The rows are independent and computed in parallel (each exactly as alone); several
    /// columns at once: [`Banded::refinement_residuals`], which the fits use (this one
    /// column is kept for the tests).
    #[cfg(test)]
    pub fn refinement_residual(rhs: &[f64], g: &Banded, s: f64, p: &Banded, x: &[f64]) -> Vec<f64> {
        Self::refinement_residuals(&[rhs], g, s, p, &[x]).remove(0)
    }

    /// The refinement residual (`rhs - g x - s (p x)`, compensated as described for the one
    /// column of the tests) of several systems with the same `g`, `s` and `p` (the
    /// coordinates of one fit), each column's value exactly as alone (the same operations in
    /// the same order), in one sweep over the rows: the matrices' entries are read once for
    /// all the columns, and the halves of x are split where they are used rather than stored.
    /// Rows in parallel, in blocks of 8192 rows.
    pub fn refinement_residuals(
        rhs: &[&[f64]],
        g: &Banded,
        s: f64,
        p: &Banded,
        x: &[&[f64]],
    ) -> Vec<Vec<f64>> {
        assert_eq!(rhs.len(), x.len(), "one right-hand side per column");
        let mut out: Vec<Vec<f64>> = rhs.iter().map(|_| vec![0.0; g.n]).collect();
        for (start, chunk) in (0..rhs.len()).step_by(3).zip(out.chunks_mut(3)) {
            let (r, xs) = (
                &rhs[start..start + chunk.len()],
                &x[start..start + chunk.len()],
            );
            match chunk {
                [a] => Self::residuals_k(g, s, p, [r[0]], [xs[0]], [&mut a[..]]),
                [a, b] => Self::residuals_k(
                    g,
                    s,
                    p,
                    [r[0], r[1]],
                    [xs[0], xs[1]],
                    [&mut a[..], &mut b[..]],
                ),
                [a, b, c] => Self::residuals_k(
                    g,
                    s,
                    p,
                    [r[0], r[1], r[2]],
                    [xs[0], xs[1], xs[2]],
                    [&mut a[..], &mut b[..], &mut c[..]],
                ),
                _ => unreachable!("chunks of at most 3"),
            }
        }
        out
    }

    /// [`Banded::refinement_residuals`] for K columns into `out`.
    fn residuals_k<const K: usize>(
        g: &Banded,
        s: f64,
        p: &Banded,
        rhs: [&[f64]; K],
        x: [&[f64]; K],
        out: [&mut [f64]; K],
    ) {
        use rayon::prelude::*;
        let n = g.n;
        assert!(
            p.n == n
                && rhs.iter().chain(&x).all(|c| c.len() == n)
                && out.iter().all(|c| c.len() == n),
            "columns of the matrices' order"
        );
        // Each output column cut into the same blocks, and the blocks regrouped by row range.
        let mut blocks: Vec<Vec<&mut [f64]>> = Vec::new();
        for column in out {
            for (b, piece) in column.chunks_mut(RESIDUAL_BLOCK).enumerate() {
                if blocks.len() <= b {
                    blocks.push(Vec::with_capacity(K));
                }
                blocks[b].push(piece);
            }
        }
        let fma = fma_available();
        blocks
            .into_par_iter()
            .enumerate()
            .for_each(|(b, mut pieces)| {
                let first = b * RESIDUAL_BLOCK;
                if fma {
                    // SAFETY: the CPU has FMA (checked at run time by fma_available).
                    unsafe { residual_rows_fma(g, s, p, &rhs, &x, first, &mut pieces) }
                } else {
                    residual_rows::<K, false>(g, s, p, &rhs, &x, first, &mut pieces)
                }
            });
    }

    /// Calls `f(j, A_ij)` along row `i` within the band, j ascending: the row's own entries
    /// left of the diagonal, then those of the columns' (A is symmetric).
    #[inline(always)]
    fn for_row(&self, i: usize, mut f: impl FnMut(usize, f64)) {
        let (n, w) = (self.n, self.w);
        for j in i.saturating_sub(w)..i {
            f(j, self.band[i * (w + 1) + (i - j)]);
        }
        for j in i..(i + w + 1).min(n) {
            f(j, self.band[j * (w + 1) + (j - i)]);
        }
    }

    /// The factorisation A = L D L^T, refused where a pivot is lost to rounding (see
    /// [`LDLT_PIVOT_EPSILONS`]).
    pub fn ldlt(&self) -> Result<Ldlt, NotPositiveDefinite> {
        self.ldlt_with(0.0)
    }

    /// [`Banded::ldlt`], refused also where a pivot is at most `smallest_relative_pivot` of
    /// its row's diagonal entry.
    pub fn ldlt_with(&self, smallest_relative_pivot: f64) -> Result<Ldlt, NotPositiveDefinite> {
        // The smoothing fits' quintic splines have w = 5: that width as a constant lets the
        // compiler unroll the short loops and drop their bounds checks (the same operations in
        // the same order: the same bits as any other width's).
        let band = &self.band;
        if self.w == SPLINE_WIDTH {
            let w1 = SPLINE_WIDTH + 1;
            ldlt_width(
                self.n,
                SPLINE_WIDTH,
                |i, k| band[i * w1 + k],
                smallest_relative_pivot,
            )
        } else {
            let w1 = self.w + 1;
            ldlt_width(
                self.n,
                self.w,
                |i, k| band[i * w1 + k],
                smallest_relative_pivot,
            )
        }
    }

    /// `self.plus_scaled(s, other).ldlt_with(smallest_relative_pivot)` without forming the
    /// sum: each entry self + s other is made where the elimination reads it, as
    /// [`Banded::plus_scaled`] makes it (the same bits), and the matrix of the size of the
    /// band is neither allocated nor written.
    pub fn ldlt_of_sum(
        &self,
        s: f64,
        other: &Banded,
        smallest_relative_pivot: f64,
    ) -> Result<Ldlt, NotPositiveDefinite> {
        assert!(
            other.n == self.n && other.w <= self.w,
            "a sum within the band"
        );
        let (band, extra, ow) = (&self.band, &other.band, other.w);
        let entry = |w1: usize| {
            move |i: usize, k: usize| {
                let g = band[i * w1 + k];
                if k <= ow {
                    g + s * extra[i * (ow + 1) + k]
                } else {
                    g
                }
            }
        };
        if self.w == SPLINE_WIDTH {
            ldlt_width(
                self.n,
                SPLINE_WIDTH,
                entry(SPLINE_WIDTH + 1),
                smallest_relative_pivot,
            )
        } else {
            ldlt_width(self.n, self.w, entry(self.w + 1), smallest_relative_pivot)
        }
    }
}

/// The LDL^T of the symmetric band matrix of order n and width w whose entry (i, i - k) is
/// `entry(i, k)` (0 <= k <= min(i, w)), refused at a pivot lost to rounding or at most
/// `smallest_relative_pivot` of its diagonal ([`Banded::ldlt_with`]); inlined where w is a
/// constant.
#[inline(always)]
fn ldlt_width(
    n: usize,
    w: usize,
    entry: impl Fn(usize, usize) -> f64,
    smallest_relative_pivot: f64,
) -> Result<Ldlt, NotPositiveDefinite> {
    let mut l = vec![0.0; n * (w + 1)]; // l[i*(w+1)+k] = L[i][i-k], k >= 1
    let mut d = vec![0.0; n];
    let scale = (0..n)
        .map(|i| entry(i, 0).abs())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    for j in 0..n {
        let lo = j.saturating_sub(w);
        let diagonal = entry(j, 0);
        let mut dj = diagonal;
        for k in lo..j {
            let ljk = l[j * (w + 1) + (j - k)];
            dj -= ljk * ljk * d[k];
        }
        if dj.is_nan()
            || dj <= 1e-15 * scale
            || dj
                <= (LDLT_PIVOT_EPSILONS * f64::EPSILON).max(smallest_relative_pivot)
                    * diagonal.abs()
        {
            return Err(NotPositiveDefinite {
                index: j,
                pivot: dj,
                relative: dj / diagonal.abs().max(f64::MIN_POSITIVE),
            });
        }
        d[j] = dj;
        for i in (j + 1)..(j + w + 1).min(n) {
            let lo_i = i.saturating_sub(w);
            let mut s = entry(i, i - j);
            for k in lo_i.max(lo)..j {
                s -= l[i * (w + 1) + (i - k)] * l[j * (w + 1) + (j - k)] * d[k];
            }
            l[i * (w + 1) + (i - j)] = s / dj;
        }
    }
    Ok(Ldlt {
        n,
        w,
        l,
        d,
        inverse: std::sync::OnceLock::new(),
    })
}

/// The band width of the smoothing fits' matrices (quintic splines), for which the
/// factorisation and the solves are compiled with the width a constant.
const SPLINE_WIDTH: usize = crate::numeric::bspline::DEGREE;

/// Rows per parallel block of [`Banded::refinement_residuals`]: large enough that a block's
/// scheduling is negligible against its work (a few microseconds per thousand rows).
const RESIDUAL_BLOCK: usize = 8192;

/// a + b as an unevaluated sum (sum, error), exactly (Knuth's TwoSum).
#[inline(always)]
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

/// Whether the residual kernel may use the fused multiply-add for its exact products (every
/// x86-64 CPU since 2013 and every aarch64 one has it); the split products otherwise.
fn fma_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        cfg!(any(target_arch = "aarch64", target_feature = "fma"))
    }
}

/// [`residual_rows`] compiled with FMA, its exact products one instruction each.
///
/// # Safety
/// The CPU must have FMA ([`fma_available`]).
#[cfg_attr(target_arch = "x86_64", target_feature(enable = "fma"))]
unsafe fn residual_rows_fma<const K: usize>(
    g: &Banded,
    s: f64,
    p: &Banded,
    rhs: &[&[f64]; K],
    x: &[&[f64]; K],
    first: usize,
    pieces: &mut [&mut [f64]],
) {
    residual_rows::<K, true>(g, s, p, rhs, x, first, pieces)
}

/// Rows `first..` (as many as `pieces[0]` holds) of the compensated refinement residual of
/// [`Banded::refinement_residuals`], K columns. Each product a x_j of p x is made exact as an
/// unevaluated sum: with `FMA`, a x_j and its rounding error fma(a, x_j, -a x_j) (2 flops);
/// without, a times the two 26-bit halves of x_j (Veltkamp's split; both products exact for
/// the penalty's integer entries below 2^26), each half's terms summed apart. Either way the
/// sum is compensated (TwoSum) and p x comes out as if in twice the working precision; the
/// two variants agree to the last bit or two of the result, not bit for bit.
#[inline(always)]
fn residual_rows<const K: usize, const FMA: bool>(
    g: &Banded,
    s: f64,
    p: &Banded,
    rhs: &[&[f64]; K],
    x: &[&[f64]; K],
    first: usize,
    pieces: &mut [&mut [f64]],
) {
    for k in 0..pieces[0].len() {
        let i = first + k;
        let mut gx = [0.0; K];
        g.for_row(i, |j, a| {
            for c in 0..K {
                gx[c] += a * x[c][j];
            }
        });
        let (mut h1, mut l1, mut h2, mut l2) = ([0.0; K], [0.0; K], [0.0; K], [0.0; K]);
        p.for_row(i, |j, a| {
            for c in 0..K {
                if FMA {
                    let pr = a * x[c][j];
                    let e = a.mul_add(x[c][j], -pr);
                    let (s1, e1) = two_sum(h1[c], pr);
                    h1[c] = s1;
                    l1[c] += e1 + e;
                } else {
                    let (xh, xl) = split(x[c][j]);
                    let (s1, e1) = two_sum(h1[c], a * xh);
                    let (s2, e2) = two_sum(h2[c], a * xl);
                    (h1[c], h2[c]) = (s1, s2);
                    l1[c] += e1;
                    l2[c] += e2;
                }
            }
        });
        for c in 0..K {
            let (hi, e) = two_sum(h1[c], h2[c]);
            let (px, pe) = two_sum(hi, e + (l1[c] + l2[c]));
            let (spx, sperr) = two_prod(s, px);
            let sperr = sperr + s * pe;
            let (r1, e1) = two_sum(rhs[c][i], -gx[c]);
            let (r2, e2) = two_sum(r1, -spx);
            pieces[c][k] = r2 + (e1 + e2 - sperr);
        }
    }
}

/// An LDL^T factorisation of a banded SPD matrix.
#[derive(Debug, Clone)]
pub struct Ldlt {
    pub n: usize,
    pub w: usize,
    l: Vec<f64>,
    d: Vec<f64>,
    /// The selected inverse, computed once when first asked for.
    inverse: std::sync::OnceLock<Banded>,
}

impl Ldlt {
    #[inline]
    fn lij(&self, i: usize, j: usize) -> f64 {
        self.l[i * (self.w + 1) + (i - j)]
    }

    /// Solves A x = b in place.
    pub fn solve_in_place(&self, b: &mut [f64]) {
        self.solve_k([b]);
    }

    /// Solves A x = b in place for several right-hand sides at once: each column exactly as
    /// [`Ldlt::solve_in_place`] solves it alone (the same operations in the same order, so the
    /// same bits), in one sweep through the factor. The substitutions are chains of dependent
    /// multiply-adds, bound by their latency rather than by arithmetic, so up to three columns
    /// interleaved cost little more than one (at 1e6 rows and w = 5, with the shared residual
    /// sweep, the smoothing fit's refined solve fell from about 230 to 165 ms per pass).
    pub fn solve_columns(&self, columns: &mut [&mut [f64]]) {
        for chunk in columns.chunks_mut(3) {
            match chunk {
                [a] => self.solve_in_place(a),
                [a, b] => self.solve_k([&mut **a, &mut **b]),
                [a, b, c] => self.solve_k([&mut **a, &mut **b, &mut **c]),
                _ => unreachable!("chunks of at most 3"),
            }
        }
    }

    /// [`Ldlt::solve_columns`] for K columns, each of length n (at the constant width of the
    /// splines, see [`Banded::ldlt_with`], where it is theirs); K = 1 is
    /// [`Ldlt::solve_in_place`].
    fn solve_k<const K: usize>(&self, b: [&mut [f64]; K]) {
        if self.w == SPLINE_WIDTH {
            self.solve_k_width(SPLINE_WIDTH, b)
        } else {
            self.solve_k_width(self.w, b)
        }
    }

    #[inline(always)]
    fn solve_k_width<const K: usize>(&self, w: usize, mut b: [&mut [f64]; K]) {
        let n = self.n;
        assert!(
            b.iter().all(|c| c.len() == n),
            "columns of the factor's order"
        );
        let row = w + 1;
        for i in 0..n {
            let lo = i.saturating_sub(w);
            let li = &self.l[i * row..i * row + row];
            let mut s: [f64; K] = std::array::from_fn(|r| b[r][i]);
            for k in lo..i {
                let l = li[i - k];
                for r in 0..K {
                    s[r] -= l * b[r][k];
                }
            }
            for r in 0..K {
                b[r][i] = s[r];
            }
        }
        for i in 0..n {
            let d = self.d[i];
            for c in b.iter_mut() {
                c[i] /= d;
            }
        }
        for i in (0..n).rev() {
            let mut s: [f64; K] = std::array::from_fn(|r| b[r][i]);
            for k in (i + 1)..(i + w + 1).min(n) {
                let l = self.l[k * row + (k - i)];
                for r in 0..K {
                    s[r] -= l * b[r][k];
                }
            }
            for r in 0..K {
                b[r][i] = s[r];
            }
        }
    }

    /// The pivots d_j.
    pub fn pivots(&self) -> &[f64] {
        &self.d
    }

    /// The entries of A^-1 within the band (Takahashi et al. 1973): from the last row up,
    /// S_ij = -sum_{k>i} L_ki S_kj (j > i) and S_ii = 1/d_i - sum_{k>i} L_ki S_ki.
    /// Computed once per factorisation: the trace of the hat matrix and the fit's
    /// covariances ask for the same one.
    pub fn selected_inverse(&self) -> &Banded {
        self.inverse.get_or_init(|| self.compute_selected_inverse())
    }

    /// [`Ldlt::selected_inverse`], owned.
    pub fn into_selected_inverse(mut self) -> Banded {
        match self.inverse.take() {
            Some(s) => s,
            None => self.compute_selected_inverse(),
        }
    }

    fn compute_selected_inverse(&self) -> Banded {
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

/// Largest half-bandwidth [`BandedQr`] takes (its working row lives on the stack).
pub const QR_MAX_BANDWIDTH: usize = 15;

/// The triangular factor of a banded least-squares matrix, A = R^T R = U^T D U with U unit
/// upper triangular, built row by row with Givens rotations in Gentleman's square-root-free
/// form (Gentleman 1973: each rotation costs one division and no square root; the same
/// rotations as R's, carried as D and U). Unlike an LDL^T of A formed explicitly, it never
/// squares the condition number: with a heavy smoothing weight the penalty rows are ~1e9
/// times the data rows, A's entries ~1e18 times the data's information on the penalty's null
/// space, and forming A already rounds that information away (a negative pivot was the
/// symptom); the rotations keep it. What limits the weight is then the selected inverse
/// ([`QR_RELATIVE_PIVOT`]).
///
/// Rows must be added in nondecreasing order of their first column: then no fill reaches
/// beyond a row's own band, and each row costs at most (w + 1)^2 / 2 rotated pairs.
/// Stored by rows: `u[i * (w + 1) + k] = U[i][i + k]` (k >= 1; the unit diagonal is not
/// stored) and `d[i]`.
#[derive(Debug, Clone, PartialEq)]
pub struct BandedQr {
    pub n: usize,
    pub w: usize,
    u: Vec<f64>,
    d: Vec<f64>,
    /// Per column, the weighted sum of squares of the rows added: the diagonal of A.
    column_squares: Vec<f64>,
    /// First column of the last row added (rows must come in order).
    last_first: usize,
}

impl BandedQr {
    /// An empty factor (no rows) of order `n` and half-bandwidth `w` <= [`QR_MAX_BANDWIDTH`].
    pub fn zeros(n: usize, w: usize) -> BandedQr {
        assert!(
            w <= QR_MAX_BANDWIDTH,
            "half-bandwidth {w} above {QR_MAX_BANDWIDTH}"
        );
        BandedQr {
            n,
            w,
            u: vec![0.0; n * (w + 1)],
            d: vec![0.0; n],
            column_squares: vec![0.0; n],
            last_first: 0,
        }
    }

    /// Entry R[i][j] = sqrt(d_i) U[i][j] of the square-root form (0 outside the upper band).
    #[cfg(test)]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        if j < i || j - i > self.w {
            0.0
        } else if j == i {
            self.d[i].sqrt()
        } else {
            self.d[i].sqrt() * self.u[i * (self.w + 1) + (j - i)]
        }
    }

    /// Rotates the row whose entries at columns `first..first + values.len()` are `values`
    /// (at most w + 1 of them, inside the matrix) into the factor with weight 1.
    #[cfg(test)]
    pub fn add_row(&mut self, first: usize, values: &[f64]) {
        self.add_weighted_row(first, values, 1.0);
    }

    /// The diagonal entry A_jj of the matrix factored (the weighted sum of squares of column
    /// j of the rows added).
    pub fn diagonal(&self, j: usize) -> f64 {
        self.column_squares[j]
    }

    /// Row `i` of the factor as a weighted row: its weight d_i and its entries (1, U[i][i+1],
    /// ...) from column i, as many as the band and the matrix hold. Added to another factor
    /// with that weight, it contributes R[i]^T R[i].
    pub fn weighted_row(&self, i: usize, out: &mut [f64]) -> (f64, usize) {
        let len = (self.w + 1).min(self.n - i).min(out.len());
        out[0] = 1.0;
        out[1..len].copy_from_slice(&self.u[i * (self.w + 1) + 1..i * (self.w + 1) + len]);
        (self.d[i], len)
    }

    /// Rotates the row `values` (from column `first`) with weight `weight` >= 0 (the row
    /// sqrt(weight) values) into the factor. Rows must come in nondecreasing order of
    /// `first`.
    pub fn add_weighted_row(&mut self, first: usize, values: &[f64], weight: f64) {
        let (n, w) = (self.n, self.w);
        let len = values.len();
        assert!(len <= w + 1 && first + len <= n, "row outside the band");
        debug_assert!(first >= self.last_first, "rows out of order");
        self.last_first = first;
        if weight.is_nan() || weight <= 0.0 {
            return;
        }
        // The working row: x[k] is its entry at column first + k, k = 0..=w (the rotations
        // fill it up to column first + w at most, since the factor's rows are still empty
        // beyond it).
        let mut x = [0.0f64; QR_MAX_BANDWIDTH + 1];
        x[..len].copy_from_slice(values);
        let mut norm = 0.0;
        for (c, v) in values.iter().enumerate() {
            self.column_squares[first + c] += weight * v * v;
            norm += weight * v * v;
        }
        // What is left of the row below epsilon of its own norm is its rounding: rotating it
        // into an empty row of the factor would make that row of U (R / sqrt(d)) as large as
        // 1 / epsilon and amplify it in every later rotation. It is dropped, a perturbation of
        // the row within its own rounding.
        let negligible = f64::EPSILON * f64::EPSILON * norm;
        let last = (first + w).min(n - 1);
        let mut delta = weight;
        for j in first..=last {
            let xj = x[j - first];
            if xj == 0.0 || delta * xj * xj <= negligible {
                continue;
            }
            let dj = self.d[j];
            let dp = dj + delta * xj * xj;
            if !(dp.is_normal() && dp.is_finite()) {
                continue;
            }
            let inverse = 1.0 / dp;
            let (c, s) = (dj * inverse, delta * xj * inverse);
            delta *= c;
            self.d[j] = dp;
            let row = j * (w + 1);
            // U row j spans columns j+1..=j+w, but beyond the working row's last column it is
            // still zero (rows come in order of their first column): only j+1..=last rotate.
            let u_row = &mut self.u[row + 1..=row + (last - j)];
            for (uk, xk) in u_row.iter_mut().zip(&mut x[j + 1 - first..=last - first]) {
                let (uv, xv) = (*uk, *xk);
                *xk = xv - xj * uv;
                *uk = c * uv + s * xv;
            }
            if delta == 0.0 {
                // The row is absorbed (it met an empty row of the factor).
                break;
            }
        }
    }

    /// The factorisation A = L D L^T with L = U^T, for the banded solves and the selected
    /// inverse of [`Ldlt`]. Refused (with the row and the pivot relative to A's diagonal)
    /// where a pivot d_j is at most [`QR_RELATIVE_PIVOT`] of the column's weighted sum of
    /// squares.
    pub fn ldlt(&self) -> Result<Ldlt, NotPositiveDefinite> {
        self.ldlt_with(QR_RELATIVE_PIVOT)
    }

    /// [`BandedQr::ldlt`] with another smallest relative pivot (0: any positive pivot).
    pub fn ldlt_with(&self, smallest_relative_pivot: f64) -> Result<Ldlt, NotPositiveDefinite> {
        let (n, w) = (self.n, self.w);
        let mut l = vec![0.0; n * (w + 1)];
        for j in 0..n {
            let pivot = self.d[j];
            let relative = pivot / self.column_squares[j].max(f64::MIN_POSITIVE);
            if relative.is_nan() || relative <= smallest_relative_pivot || !pivot.is_finite() {
                return Err(NotPositiveDefinite {
                    index: j,
                    pivot,
                    relative,
                });
            }
            for k in 1..=w.min(n - 1 - j) {
                // L[j + k][j] = U[j][j + k].
                l[(j + k) * (w + 1) + k] = self.u[j * (w + 1) + k];
            }
        }
        Ok(Ldlt {
            n,
            w,
            l,
            d: self.d.clone(),
            inverse: std::sync::OnceLock::new(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::linalg::solvers::DenseSolveCore;

    /// The residual of one column by the split kernel and, where the CPU has FMA, by the FMA
    /// kernel (whichever `refinement_residual` does not use is otherwise untested here).
    fn residuals_by_each_kernel(
        rhs: &[f64],
        g: &Banded,
        s: f64,
        p: &Banded,
        x: &[f64],
    ) -> Vec<(&'static str, Vec<f64>)> {
        let mut out = Vec::new();
        let mut r = vec![0.0; g.n];
        residual_rows::<1, false>(g, s, p, &[rhs], &[x], 0, &mut [&mut r[..]]);
        out.push(("split", r));
        if fma_available() {
            let mut r = vec![0.0; g.n];
            // SAFETY: fma_available.
            unsafe { residual_rows_fma::<1>(g, s, p, &[rhs], &[x], 0, &mut [&mut r[..]]) };
            out.push(("fma", r));
        }
        out
    }

    #[test]
    fn refinement_residual_is_exact_on_a_cancelling_penalty() {
        // x: a smooth quartic-plus-sine in [0.3, 1) at full precision, as exact multiples of
        // 2^-52, so that P x (P the 5th-difference penalty, integer entries) is computed
        // exactly in i128 and
        // compared: the compensated residual equals it to the last bit of the result, while
        // plain summation loses about 1e-4 of it to the cancellation of terms ~1e4 larger.
        let n = 200;
        let p = crate::numeric::bspline::difference_penalty(n, 5);
        let scale = (1u64 << 52) as f64;
        let k: Vec<i128> = (0..n)
            .map(|i| {
                let t = i as f64 / n as f64;
                ((0.3 + t - 0.7 * t.powi(4) + 1e-6 * (40.0 * t).sin()) * scale).round() as i128
            })
            .collect();
        let x: Vec<f64> = k.iter().map(|v| *v as f64 / scale).collect();
        let g = Banded::zeros(n, 5);
        let mut kernels = residuals_by_each_kernel(&vec![0.0; n], &g, 1.0, &p, &x);
        kernels.push((
            "refinement_residual",
            Banded::refinement_residual(&vec![0.0; n], &g, 1.0, &p, &x),
        ));
        let mut plain_worst = 0.0f64;
        for i in 0..n {
            let exact: i128 = (i.saturating_sub(5)..(i + 6).min(n))
                .map(|j| p.get(i, j) as i128 * k[j])
                .sum();
            let exact = -(exact as f64) / scale;
            for (name, r) in &kernels {
                assert!(
                    (r[i] - exact).abs() <= exact.abs() * 2.0 * f64::EPSILON,
                    "{name}, row {i}: {} vs {exact}",
                    r[i]
                );
            }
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
    fn residuals_of_columns_together_match_each_alone_bit_for_bit() {
        // Blocks of RESIDUAL_BLOCK rows: n spans three blocks, the last one short.
        let n = 2 * RESIDUAL_BLOCK + 77;
        let p = crate::numeric::bspline::difference_penalty(n, 5);
        let g = random_spd(n, 5, 4);
        for count in 1..=4 {
            let xs: Vec<Vec<f64>> = (0..count)
                .map(|c| {
                    (0..n)
                        .map(|i| 0.3 + (i as f64 * 1e-3 * (c + 1) as f64).sin())
                        .collect()
                })
                .collect();
            let rhs: Vec<Vec<f64>> = (0..count)
                .map(|c| (0..n).map(|i| ((i + c) as f64).cos()).collect())
                .collect();
            let together = Banded::refinement_residuals(
                &rhs.iter().map(|v| v.as_slice()).collect::<Vec<_>>(),
                &g,
                1.7e3,
                &p,
                &xs.iter().map(|v| v.as_slice()).collect::<Vec<_>>(),
            );
            for c in 0..count {
                let alone = Banded::refinement_residual(&rhs[c], &g, 1.7e3, &p, &xs[c]);
                for i in 0..n {
                    assert_eq!(
                        together[c][i].to_bits(),
                        alone[i].to_bits(),
                        "count {count} column {c} row {i}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_factor_of_a_sum_is_the_factor_of_the_formed_sum_bit_for_bit() {
        // G + lambda P formed by plus_scaled then factored, against the entries made where
        // the elimination reads them: the same pivots and solves, bit for bit, at w = 5 (the
        // splines' constant width) and w = 7 with a narrower penalty; and the same refusal
        // (row and pivot) where the sum is indefinite.
        for (n, w, q) in [(300, 5, 5), (120, 7, 3)] {
            let g = random_spd(n, w, 21);
            let p = crate::numeric::bspline::difference_penalty(n, q);
            for lambda in [0.0, 3.7, 1.2e4] {
                let formed = g.plus_scaled(lambda, &p).ldlt_with(1e-11).unwrap();
                let fused = g.ldlt_of_sum(lambda, &p, 1e-11).unwrap();
                let mut a: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).cos()).collect();
                let mut b = a.clone();
                formed.solve_in_place(&mut a);
                fused.solve_in_place(&mut b);
                for i in 0..n {
                    assert_eq!(
                        formed.pivots()[i].to_bits(),
                        fused.pivots()[i].to_bits(),
                        "pivot {i}"
                    );
                    assert_eq!(a[i].to_bits(), b[i].to_bits(), "solve {i}");
                }
            }
            let formed = g.plus_scaled(-50.0, &p).ldlt_with(0.0).unwrap_err();
            let fused = g.ldlt_of_sum(-50.0, &p, 0.0).unwrap_err();
            assert_eq!(
                (formed.index, formed.pivot.to_bits()),
                (fused.index, fused.pivot.to_bits())
            );
        }
    }

    #[test]
    fn solving_columns_together_gives_each_columns_own_solve_bit_for_bit() {
        // The interleaved sweep does each column's operations in the same order as the
        // single solve, so equality is exact, for every chunking (1 to 7 columns: chunks of
        // 3, 2 and 1), and at w = 5 and w = 2 (rows shorter than the band at the start).
        for (n, w) in [(50, 5), (17, 2)] {
            let f = random_spd(n, w, 11).ldlt().unwrap();
            for count in 1..=7 {
                let mut cols: Vec<Vec<f64>> = (0..count)
                    .map(|c| {
                        (0..n)
                            .map(|i| ((i * (c + 3)) as f64).sin() * 10f64.powi(c as i32))
                            .collect()
                    })
                    .collect();
                let alone: Vec<Vec<f64>> = cols
                    .iter()
                    .map(|c| {
                        let mut x = c.clone();
                        f.solve_in_place(&mut x);
                        x
                    })
                    .collect();
                let mut views: Vec<&mut [f64]> =
                    cols.iter_mut().map(|c| c.as_mut_slice()).collect();
                f.solve_columns(&mut views);
                for (c, (together, own)) in cols.iter().zip(&alone).enumerate() {
                    for i in 0..n {
                        assert_eq!(
                            together[i].to_bits(),
                            own[i].to_bits(),
                            "n {n} w {w} count {count} column {c} row {i}"
                        );
                    }
                }
            }
        }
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

    /// Rows of a least-squares problem in band form: `count` rows of `w + 1` entries at
    /// nondecreasing first columns, pseudo-random, of magnitudes spread over `spread` decades.
    fn random_rows(
        n: usize,
        w: usize,
        count: usize,
        spread: f64,
        seed: u64,
    ) -> Vec<(usize, Vec<f64>)> {
        let mut x = seed;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 11) as f64) / (1u64 << 53) as f64
        };
        (0..count)
            .map(|k| {
                let first = (k * (n - w)) / count;
                let scale = 10f64.powf(spread * next());
                (first, (0..=w).map(|_| scale * (next() - 0.5)).collect())
            })
            .collect()
    }

    fn normal_of(n: usize, w: usize, rows: &[(usize, Vec<f64>)]) -> Banded {
        let mut a = Banded::zeros(n, w);
        for (first, v) in rows {
            for (i, x) in v.iter().enumerate() {
                for (j, y) in v.iter().enumerate().take(i + 1) {
                    a.add(first + i, first + j, x * y);
                }
            }
        }
        a
    }

    #[test]
    fn qr_factor_reproduces_the_normal_matrix_and_its_solves() {
        // R^T R = A to rounding: each entry within 50 epsilon of sqrt(A_ii A_jj) (a few
        // dozen rotations touch each entry, each rounding by about an epsilon of the row);
        // and its solves agree with an LDL^T of the formed A, which is well conditioned
        // here (rows within one decade), to 1e-12.
        let (n, w) = (60, 5);
        let rows = random_rows(n, w, 200, 1.0, 3);
        let mut qr = BandedQr::zeros(n, w);
        for (first, v) in &rows {
            qr.add_row(*first, v);
        }
        let a = normal_of(n, w, &rows);
        for i in 0..n {
            for j in i.saturating_sub(w)..=i {
                let rtr: f64 = (0..=j).map(|k| qr.get(k, i) * qr.get(k, j)).sum();
                let tol = 50.0 * f64::EPSILON * (a.get(i, i) * a.get(j, j)).sqrt();
                assert!(
                    (rtr - a.get(i, j)).abs() <= tol,
                    "({i},{j}): {rtr} vs {}",
                    a.get(i, j)
                );
            }
        }
        let (f, g) = (qr.ldlt().unwrap(), a.ldlt().unwrap());
        let mut x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).cos()).collect();
        let mut y = x.clone();
        f.solve_in_place(&mut x);
        g.solve_in_place(&mut y);
        for i in 0..n {
            assert!(
                (x[i] - y[i]).abs() <= 1e-12 * y[i].abs().max(1.0),
                "{i}: {} vs {}",
                x[i],
                y[i]
            );
        }
    }

    #[test]
    fn qr_keeps_a_heavy_penalty_positive_where_the_formed_matrix_breaks_down() {
        // A smoothing problem: data rows of O(1) and sqrt(lambda) times the 5th differences,
        // lambda = 1e16. Formed, G + lambda P has entries ~1e18 and G's information on the
        // penalty's null space (the quartic sequences, c^T G c ~ 10 to 100) is below its
        // rounding: its LDL^T is refused (a pivot at most 64 epsilon of its diagonal, or
        // negative). The rotations keep that information: for c a quartic sequence,
        // |R c|^2 = c^T (G + lambda P) c = c^T G c, here to 1e-6 relative (each entry of R
        // carries an error of about epsilon times the heavy rows' size, 1e-7 against the
        // O(1) entries that hold the data's information), and every pivot is positive. The
        // weight is beyond what the selected inverse resolves, so the default check refuses
        // it, with a positive pivot below 1e-14 of its diagonal.
        let (n, w, q) = (80, 5, 5);
        let data = random_rows(n, w, 200, 0.0, 9);
        let lambda = 1e16f64;
        let diff: Vec<f64> = (0..=q)
            .map(|i| {
                let c = crate::numeric::bspline::binomial(q, i);
                if (q - i) % 2 == 0 { c } else { -c }
            })
            .collect();
        let mut rows: Vec<(usize, Vec<f64>)> = data.clone();
        rows.extend((0..n - q).map(|k| (k, diff.iter().map(|d| d * lambda.sqrt()).collect())));
        rows.sort_by_key(|r| r.0);
        let mut qr = BandedQr::zeros(n, w);
        for (first, v) in &rows {
            qr.add_row(*first, v);
        }
        let g = normal_of(n, w, &data);
        let p = crate::numeric::bspline::difference_penalty(n, q);
        assert!(
            g.plus_scaled(lambda, &p).ldlt().is_err(),
            "the formed matrix was factored"
        );
        for degree in 0..=4 {
            let c: Vec<f64> = (0..n).map(|i| (i as f64 / n as f64).powi(degree)).collect();
            let rc: f64 = (0..n)
                .map(|i| {
                    let v: f64 = (i..(i + w + 1).min(n)).map(|j| qr.get(i, j) * c[j]).sum();
                    v * v
                })
                .sum();
            let gc: f64 = (0..n)
                .map(|i| c[i] * (0..n).map(|j| g.get(i, j) * c[j]).sum::<f64>())
                .sum();
            assert!(
                (rc - gc).abs() <= 1e-6 * gc,
                "degree {degree}: |Rc|^2 {rc} vs c'Gc {gc}"
            );
        }
        let f = qr.ldlt_with(0.0).expect("the rotations' factor");
        assert!(f.d.iter().all(|d| *d > 0.0));
        let refused = qr.ldlt().unwrap_err();
        assert!(
            refused.pivot > 0.0 && refused.relative <= QR_RELATIVE_PIVOT,
            "{refused}"
        );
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
