//! The Udwadia-Kalaba fundamental equation of constrained motion, the one place that owns
//! pseudoinverses.
//!
//! For M q'' = F with constraints A q'' = b (THEORY section 2):
//! `q'' = a + M^(-1/2) (A M^(-1/2))^+ (b - A a)`, a = M^-1 F, and the constraint force is
//! `Fc = M^(1/2) (A M^(-1/2))^+ (b - A a)`. For M = m I the control acceleration
//! u = A^+ (b - A a) is the minimum-norm acceleration that satisfies the constraints
//! (Gauss's principle). Rank deficiency (redundant or dependent rows) is handled by the SVD
//! with a `{abs, rel}` tolerance.

pub mod constraints;
pub mod gte;

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

pub use crate::numeric::Tolerance;
use crate::numeric::pseudoinverse;

/// What the solver found.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Constrained acceleration q''.
    pub qdd: DVector<f64>,
    /// Constraint force Fc (M-weighted).
    pub force: DVector<f64>,
    /// The control acceleration M^-1 Fc = q'' - a.
    pub control: DVector<f64>,
    /// |A q'' - b|.
    pub residual: f64,
    /// Numerical rank of A M^(-1/2).
    pub rank: usize,
    /// Singular values of A M^(-1/2), largest first.
    pub singular_values: Vec<f64>,
}

impl Solution {
    /// True when the constraints were met: |A q'' - b| <= `rel` * (|b| + |A| |q''|).
    pub fn consistent(&self, b_norm: f64, rel: f64) -> bool {
        self.residual
            <= rel
                * (b_norm + self.singular_values.first().copied().unwrap_or(0.0) * self.qdd.norm())
                    .max(f64::MIN_POSITIVE)
    }
}

/// Why the solver could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FundamentalError {
    #[error(
        "dimensions: M is {m_rows}x{m_cols}, A is {a_rows}x{a_cols}, b has {b_len}, a has {acc_len}"
    )]
    Dimensions {
        m_rows: usize,
        m_cols: usize,
        a_rows: usize,
        a_cols: usize,
        b_len: usize,
        acc_len: usize,
    },
    #[error(
        "the mass matrix is not symmetric positive definite (smallest eigenvalue {min_eigenvalue:e})"
    )]
    MassNotPositive { min_eigenvalue: f64 },
    #[error("a non-finite value in {what}")]
    NonFinite { what: &'static str },
    #[error("the SVD of A M^(-1/2): {0}")]
    Svd(#[from] crate::numeric::NumericError),
}

/// The general solver: mass matrix `m` (n x n, SPD), constraint matrix `a_mat` (k x n),
/// right-hand side `b` (k), unconstrained acceleration `a` (n).
pub fn solve(
    m: &DMatrix<f64>,
    a_mat: &DMatrix<f64>,
    b: &DVector<f64>,
    a: &DVector<f64>,
    tol: &Tolerance,
) -> Result<Solution, FundamentalError> {
    let n = a.len();
    if m.shape() != (n, n) || a_mat.ncols() != n || a_mat.nrows() != b.len() {
        return Err(FundamentalError::Dimensions {
            m_rows: m.nrows(),
            m_cols: m.ncols(),
            a_rows: a_mat.nrows(),
            a_cols: a_mat.ncols(),
            b_len: b.len(),
            acc_len: n,
        });
    }
    for (what, ok) in [
        ("M", m.iter().all(|x| x.is_finite())),
        ("A", a_mat.iter().all(|x| x.is_finite())),
        ("b", b.iter().all(|x| x.is_finite())),
        ("a", a.iter().all(|x| x.is_finite())),
    ] {
        if !ok {
            return Err(FundamentalError::NonFinite { what });
        }
    }
    let eig = m.clone().symmetric_eigen();
    let min_eig = eig
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    if min_eig.is_nan() || min_eig <= 0.0 {
        return Err(FundamentalError::MassNotPositive {
            min_eigenvalue: min_eig,
        });
    }
    let q = &eig.eigenvectors;
    let sqrt = DMatrix::from_diagonal(&eig.eigenvalues.map(f64::sqrt));
    let inv_sqrt = DMatrix::from_diagonal(&eig.eigenvalues.map(|x| 1.0 / x.sqrt()));
    let m_half = q * &sqrt * q.transpose();
    let m_inv_half = q * &inv_sqrt * q.transpose();
    let bm = a_mat * &m_inv_half;
    let (pinv, rank, values) = pseudoinverse(&bm, tol)?;
    let force = &m_half * (&pinv * (b - a_mat * a));
    let control = &m_inv_half * (&pinv * (b - a_mat * a));
    let qdd = a + &control;
    let residual = (a_mat * &qdd - b).norm();
    Ok(Solution {
        qdd,
        force,
        control,
        residual,
        rank,
        singular_values: values,
    })
}

/// The path for one body of unit (or any scalar) mass with `K` constraint rows:
/// u = A^+ (b - A a) by the SVD of the K x 3 matrix, without the mass square roots of
/// [`solve`]. Same answer as [`solve`] with M = m I.
pub fn solve_body<const K: usize>(
    a_mat: &SMatrix<f64, K, 3>,
    b: &SVector<f64, K>,
    a: &SVector<f64, 3>,
    tol: &Tolerance,
) -> (SVector<f64, 3>, usize, f64) {
    let rows = constraints::Rows {
        a: (0..K).map(|i| a_mat.row(i).into_owned()).collect(),
        b: b.iter().copied().collect(),
    };
    let (u, rank, residual) = solve_rows(&rows, a, tol);
    (u, rank, residual)
}

/// u = A^+ (b - A a) for the rows of one body, by an SVD of the k x 3 matrix (the
/// eigenproblem of A^T A would square the condition number: the zero singular value of
/// \[v\]x would come back as sqrt(1e-16) of the others and be kept).
pub fn solve_rows(
    rows: &constraints::Rows,
    a: &nalgebra::Vector3<f64>,
    tol: &Tolerance,
) -> (nalgebra::Vector3<f64>, usize, f64) {
    let rhs: Vec<f64> = (0..rows.a.len())
        .map(|i| rows.b[i] - (rows.a[i] * a)[(0, 0)])
        .collect();
    let svd = crate::numeric::svd_rows3(&rows.a);
    let thr = tol.threshold(svd.0[0]).max(f64::MIN_POSITIVE);
    let (u, rank) = crate::numeric::pinv_rows3(&svd, &rhs, thr);
    let qdd = a + u;
    let residual = rows
        .a
        .iter()
        .zip(&rows.b)
        .map(|(row, &b)| ((row * qdd)[(0, 0)] - b).powi(2))
        .sum::<f64>()
        .sqrt();
    (u, rank, residual)
}

#[cfg(test)]
mod tests {

    use nalgebra::{RowVector3, Vector3};

    #[test]
    fn the_nalgebra_failure_case_is_solved_to_rounding() {
        // The 4 x 3 curvature-plus-speed-rate system on which nalgebra 0.35's SVD left a
        // residual of 4.4e-6 (right-hand side 1e-4): solved to rounding.
        let v = Vector3::new(0.9229946976896186, 2.01989366447842, 7.984008715161472e-15);
        let sp = v.norm();
        let rows = constraints::Rows {
            a: vec![
                RowVector3::new(0.0, -v.z, v.y),
                RowVector3::new(v.z, 0.0, -v.x),
                RowVector3::new(-v.y, v.x, 0.0),
                RowVector3::new(v.x / sp, v.y / sp, v.z / sp),
            ],
            b: vec![0.0, 0.0, 1e-5 * sp.powi(3), 0.0],
        };
        let (_, rank, residual) = solve_rows(&rows, &Vector3::zeros(), &Tolerance::default());
        assert_eq!(rank, 3);
        assert!(residual < 1e-18, "{residual:e}");
    }

    use super::*;

    fn rng(seed: u64) -> impl FnMut() -> f64 {
        let mut x = seed;
        move || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 11) as f64) / (1u64 << 53) as f64 - 0.5
        }
    }

    #[test]
    fn consistent_constraints_are_met_and_the_control_is_minimum_norm() {
        let mut r = rng(3);
        let n = 6;
        let a_mat = DMatrix::from_fn(3, n, |_, _| r());
        let q_star = DVector::from_fn(n, |_, _| r());
        let b = &a_mat * &q_star;
        let a = DVector::from_fn(n, |_, _| r());
        let m = DMatrix::identity(n, n) * 2.5;
        let s = solve(&m, &a_mat, &b, &a, &Tolerance::default()).unwrap();
        assert!(s.residual <= 1e-12 * b.norm(), "{}", s.residual);
        assert_eq!(s.rank, 3);
        // Any other solution a + u + w with A w = 0 has a larger |u + w|.
        // A null-space direction: (I - A^+ A) z for some z.
        let (pinv, _, _) = pseudoinverse(&a_mat, &Tolerance::default()).unwrap();
        let z = DVector::from_fn(n, |_, _| r());
        let null = &z - &pinv * (&a_mat * &z);
        assert!((&a_mat * &null).norm() < 1e-12 && null.norm() > 0.1);
        for scale in [1e-3, 0.1, 1.0] {
            assert!((&s.control + &null * scale).norm() > s.control.norm());
        }
    }

    #[test]
    fn redundant_rows_give_the_same_answer_as_the_reduced_set() {
        let mut r = rng(5);
        let a2 = DMatrix::from_fn(2, 3, |_, _| r());
        let b2 = DVector::from_fn(2, |_, _| r());
        let mut a4 = DMatrix::zeros(4, 3);
        let mut b4 = DVector::zeros(4);
        for j in 0..3 {
            a4[(0, j)] = a2[(0, j)];
            a4[(1, j)] = a2[(1, j)];
            a4[(2, j)] = 2.0 * a2[(0, j)] - a2[(1, j)];
            a4[(3, j)] = -3.0 * a2[(1, j)];
        }
        b4[0] = b2[0];
        b4[1] = b2[1];
        b4[2] = 2.0 * b2[0] - b2[1];
        b4[3] = -3.0 * b2[1];
        let a = DVector::from_vec(vec![0.1, -0.2, 0.3]);
        let m = DMatrix::identity(3, 3);
        let s2 = solve(&m, &a2, &b2, &a, &Tolerance::default()).unwrap();
        let s4 = solve(&m, &a4, &b4, &a, &Tolerance::default()).unwrap();
        assert_eq!(s4.rank, 2);
        assert!((&s2.qdd - &s4.qdd).norm() < 1e-12);
    }

    #[test]
    fn fast_path_equals_the_general_solver_and_mass_weighting_is_right() {
        let mut r = rng(9);
        let a3 = SMatrix::<f64, 2, 3>::from_fn(|_, _| r());
        let b = SVector::<f64, 2>::from_fn(|_, _| r());
        let a = SVector::<f64, 3>::from_fn(|_, _| r());
        let (u, rank, res) = solve_body(&a3, &b, &a, &Tolerance::default());
        let s = solve(
            &(DMatrix::identity(3, 3) * 7.0),
            &DMatrix::from_fn(2, 3, |i, j| a3[(i, j)]),
            &DVector::from_fn(2, |i, _| b[i]),
            &DVector::from_fn(3, |i, _| a[i]),
            &Tolerance::default(),
        )
        .unwrap();
        assert_eq!(rank, 2);
        assert!(res < 1e-14);
        for i in 0..3 {
            assert!((u[i] - s.control[i]).abs() < 1e-13);
            assert!((s.force[i] - 7.0 * s.control[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn a_decoupled_formation_equals_the_per_body_solutions() {
        let mut r = rng(11);
        let bodies: Vec<(SMatrix<f64, 2, 3>, SVector<f64, 2>, SVector<f64, 3>)> = (0..3)
            .map(|_| {
                (
                    SMatrix::from_fn(|_, _| r()),
                    SVector::from_fn(|_, _| r()),
                    SVector::from_fn(|_, _| r()),
                )
            })
            .collect();
        let mut a_mat = DMatrix::zeros(6, 9);
        let mut b = DVector::zeros(6);
        let mut acc = DVector::zeros(9);
        for (k, (ak, bk, ck)) in bodies.iter().enumerate() {
            for i in 0..2 {
                for j in 0..3 {
                    a_mat[(2 * k + i, 3 * k + j)] = ak[(i, j)];
                }
                b[2 * k + i] = bk[i];
            }
            for j in 0..3 {
                acc[3 * k + j] = ck[j];
            }
        }
        let s = solve(
            &DMatrix::identity(9, 9),
            &a_mat,
            &b,
            &acc,
            &Tolerance::default(),
        )
        .unwrap();
        for (k, (ak, bk, ck)) in bodies.iter().enumerate() {
            let one = solve(
                &DMatrix::identity(3, 3),
                &DMatrix::from_fn(2, 3, |i, j| ak[(i, j)]),
                &DVector::from_fn(2, |i, _| bk[i]),
                &DVector::from_fn(3, |i, _| ck[i]),
                &Tolerance::default(),
            )
            .unwrap();
            for j in 0..3 {
                assert!((s.control[3 * k + j] - one.control[j]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let m = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
        let a = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let e = solve(
            &m,
            &a,
            &DVector::from_vec(vec![1.0]),
            &DVector::zeros(2),
            &Tolerance::default(),
        )
        .unwrap_err();
        assert!(matches!(e, FundamentalError::MassNotPositive { .. }));
        let e = solve(
            &DMatrix::identity(2, 2),
            &a,
            &DVector::from_vec(vec![f64::NAN]),
            &DVector::zeros(2),
            &Tolerance::default(),
        )
        .unwrap_err();
        assert!(matches!(e, FundamentalError::NonFinite { what: "b" }));
    }
}
