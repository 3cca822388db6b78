//! Uniform B-splines of degree p in knot units: knots at the integers, basis function j
//! supported on [j, j + p + 1). On [0, U] the basis has U + p functions, indexed c = j + p.

/// Degree of the smoothing spline: quintic, so that the acceleration is itself a C^2 cubic.
pub const DEGREE: usize = 5;

/// Values and derivatives (orders 0..=3, per unit u) of the p + 1 nonzero basis functions at
/// `u`, and the index of the first of them. `u` is clamped into [0, intervals].
pub fn basis(u: f64, intervals: usize) -> (usize, [[f64; DEGREE + 1]; 4]) {
    let p = DEGREE;
    let m = (u.floor().max(0.0) as usize).min(intervals.saturating_sub(1));
    let x = u - m as f64;
    // levels[d][r]: N_{m-d+r, d}(u), r = 0..=d.
    let mut levels = [[0.0f64; DEGREE + 1]; DEGREE + 1];
    levels[0][0] = 1.0;
    for d in 1..=p {
        let df = d as f64;
        for r in 0..=d {
            let left = if r >= 1 { levels[d - 1][r - 1] } else { 0.0 };
            let right = if r < d { levels[d - 1][r] } else { 0.0 };
            levels[d][r] = (x + df - r as f64) / df * left + (r as f64 + 1.0 - x) / df * right;
        }
    }
    let mut out = [[0.0; DEGREE + 1]; 4];
    out[0] = levels[p];
    // k-th derivative of N_{j,p} = sum_i (-1)^i C(k,i) N_{j+i, p-k} (unit knot spacing).
    for k in 1..=3 {
        let lower = p - k;
        for r in 0..=p {
            let mut acc = 0.0;
            for i in 0..=k {
                // N_{m-p+r+i, p-k} sits at index r' = r + i - k of level p-k.
                let rp = r as isize + i as isize - k as isize;
                if rp >= 0 && rp as usize <= lower {
                    acc += binomial(k, i)
                        * if i % 2 == 0 { 1.0 } else { -1.0 }
                        * levels[lower][rp as usize];
                }
            }
            out[k][r] = acc;
        }
    }
    (m, out)
}

pub(crate) fn binomial(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

/// The q-th order difference penalty D^T D on `n` coefficients, as a banded matrix.
pub fn difference_penalty(n: usize, q: usize) -> super::banded::Banded {
    let mut p = super::banded::Banded::zeros(n, q);
    let coef: Vec<f64> = (0..=q)
        .map(|k| binomial(q, k) * if (q - k).is_multiple_of(2) { 1.0 } else { -1.0 })
        .collect();
    for row in 0..n.saturating_sub(q) {
        for a in 0..=q {
            for b in 0..=a {
                p.add(row + a, row + b, coef[a] * coef[b]);
            }
        }
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partition_of_unity_and_derivatives_by_finite_differences() {
        for &u in &[0.0, 0.3, 1.7, 4.999, 7.25] {
            let (_, b) = basis(u, 10);
            assert!((b[0].iter().sum::<f64>() - 1.0).abs() < 1e-14);
            for k in 1..=3 {
                assert!(
                    b[k].iter().sum::<f64>().abs() < 1e-12,
                    "derivatives of 1 vanish"
                );
            }
            let h = 1e-5;
            let (m1, bp) = basis(u + h, 10);
            let (m0, bm) = basis(u - h, 10);
            if m1 == m0 && u > h {
                for r in 0..=DEGREE {
                    for k in 0..3 {
                        let fd = (bp[k][r] - bm[k][r]) / (2.0 * h);
                        assert!(
                            (fd - b[k + 1][r]).abs() < 1e-6,
                            "u {u} r {r} k {k}: {fd} vs {}",
                            b[k + 1][r]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn penalty_annihilates_low_degree_coefficient_sequences() {
        let p = difference_penalty(20, 4);
        // A cubic sequence has zero fourth differences.
        let c: Vec<f64> = (0..20)
            .map(|i| {
                let x = i as f64;
                1.0 + 2.0 * x - 0.5 * x * x + 0.1 * x * x * x
            })
            .collect();
        for i in 0..20 {
            let row: f64 = (0..20).map(|j| p.get(i, j) * c[j]).sum();
            assert!(row.abs() < 1e-9, "{i}: {row}");
        }
    }
}
