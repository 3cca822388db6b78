//! Constraint rows (A, b) at a state, for one body in 3-D (THEORY section 3): each returns
//! the rows of A q'' = b in the coordinates of the state's frame.

use nalgebra::{Matrix3, RowVector3, Vector3};

/// A block of constraint rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Rows {
    pub a: Vec<RowVector3<f64>>,
    pub b: Vec<f64>,
}

impl Rows {
    /// Stacks several blocks.
    pub fn stack(blocks: &[Rows]) -> Rows {
        Rows {
            a: blocks.iter().flat_map(|r| r.a.clone()).collect(),
            b: blocks.iter().flat_map(|r| r.b.clone()).collect(),
        }
    }
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Planar curvature about the z axis (THEORY eqs. 20-21): (v x q'') . z = kappa |v|^3, i.e.
/// A1 = [-y', x', 0], b1 = kappa (x'^2 + y'^2)^(3/2).
pub fn planar_curvature(v: &Vector3<f64>, kappa: f64) -> Rows {
    let s = (v.x * v.x + v.y * v.y).sqrt();
    Rows {
        a: vec![RowVector3::new(-v.y, v.x, 0.0)],
        b: vec![kappa * s * s * s],
    }
}

/// Planar angular-momentum rate about z (THEORY eqs. 26-27): d/dt (x y' - y x') = alpha, i.e.
/// A2 = [-y, x, 0], b2 = alpha (alpha = 0: torque-free).
pub fn planar_angular_momentum_rate(r: &Vector3<f64>, alpha: f64) -> Rows {
    Rows {
        a: vec![RowVector3::new(-r.y, r.x, 0.0)],
        b: vec![alpha],
    }
}

/// 3-D curvature with a desired unit binormal: \[v\]x q'' = kappa |v|^3 B_d (3 rows, rank 2).
pub fn curvature_with_binormal(v: &Vector3<f64>, kappa: f64, binormal: &Vector3<f64>) -> Rows {
    let m = skew(v);
    let rhs = binormal.normalize() * (kappa * v.norm().powi(3));
    Rows {
        a: (0..3).map(|i| m.row(i).into_owned()).collect(),
        b: rhs.iter().copied().collect(),
    }
}

/// Rate of |h| about its own direction: (h_hat x r) . q'' = alpha.
pub fn angular_momentum_rate(r: &Vector3<f64>, v: &Vector3<f64>, alpha: f64) -> Rows {
    let h = r.cross(v).normalize();
    Rows {
        a: vec![h.cross(r).transpose()],
        b: vec![alpha],
    }
}

/// Speed rate: v_hat . q'' = s_dot. At zero speed the direction is undefined: the row is
/// then 0 . q'' = s_dot, which no control meets unless s_dot = 0, so the degeneracy shows as
/// a rank drop and, for s_dot != 0, as the residual |s_dot| (the control history's `rank`
/// and `residual`), never as a NaN.
pub fn speed_rate(v: &Vector3<f64>, s_dot: f64) -> Rows {
    let n = v.norm();
    let dir = if n > 0.0 && n.is_finite() {
        v / n
    } else {
        Vector3::zeros()
    };
    Rows {
        a: vec![dir.transpose()],
        b: vec![s_dot],
    }
}

/// Baumgarte stabilisation gains: phi'' + 2 zeta w phi' + w^2 phi = 0 is folded into b.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Baumgarte {
    pub zeta: f64,
    pub omega_rad_s: f64,
}

impl Baumgarte {
    /// No stabilisation.
    pub const NONE: Baumgarte = Baumgarte {
        zeta: 0.0,
        omega_rad_s: 0.0,
    };
}

/// Hold the radius: phi = |r|^2 - R^2 = 0, phi'' = 2 (|v|^2 + r . q''), so
/// r . q'' = -|v|^2 - zeta w (2 r . v) - w^2 (|r|^2 - R^2) / 2.
pub fn hold_radius(r: &Vector3<f64>, v: &Vector3<f64>, radius_km: f64, g: Baumgarte) -> Rows {
    let phi = r.norm_squared() - radius_km * radius_km;
    let phi_dot = 2.0 * r.dot(v);
    let b = -v.norm_squared()
        - g.zeta * g.omega_rad_s * phi_dot
        - 0.5 * g.omega_rad_s * g.omega_rad_s * phi;
    Rows {
        a: vec![r.transpose()],
        b: vec![b],
    }
}

/// Hold the orbit plane of unit normal n: phi = n . r = 0, so n . q'' = -2 zeta w (n . v) - w^2 (n . r).
pub fn hold_plane(r: &Vector3<f64>, v: &Vector3<f64>, normal: &Vector3<f64>, g: Baumgarte) -> Rows {
    let n = normal.normalize();
    let b = -2.0 * g.zeta * g.omega_rad_s * n.dot(v) - g.omega_rad_s * g.omega_rad_s * n.dot(r);
    Rows {
        a: vec![n.transpose()],
        b: vec![b],
    }
}

/// Follow a radius profile R(t) (km) with its first two derivatives: phi = |r| - R(t), and
/// with r' = (r . v)/|r|, r'' = (|v|^2 + r . q'' - r'^2)/|r|, the row
/// (r/|r|) . q'' = R'' - 2 zeta w (r' - R') - w^2 (|r| - R) - (|v|^2 - r'^2)/|r|.
pub fn follow_radius(
    r: &Vector3<f64>,
    v: &Vector3<f64>,
    target: (f64, f64, f64),
    g: Baumgarte,
) -> Rows {
    let rn = r.norm();
    let rdot = r.dot(v) / rn;
    let (rt, rt_dot, rt_ddot) = target;
    let b = rt_ddot
        - 2.0 * g.zeta * g.omega_rad_s * (rdot - rt_dot)
        - g.omega_rad_s * g.omega_rad_s * (rn - rt)
        - (v.norm_squared() - rdot * rdot) / rn;
    Rows {
        a: vec![(r / rn).transpose()],
        b: vec![b],
    }
}

/// Hold the angular rate about the unit normal n at omega (rad/s): phi = (r x v) . n - omega
/// |r_p|^2 with r_p the position in the plane normal to n; phi' = (n x r) . q'' - 2 omega
/// (r_p . v_p) = -k phi (first-order damping at rate k = `gain_1_s`).
pub fn angular_rate(
    r: &Vector3<f64>,
    v: &Vector3<f64>,
    normal: &Vector3<f64>,
    omega: f64,
    gain_1_s: f64,
) -> Rows {
    let n = normal.normalize();
    let rp = r - n * n.dot(r);
    let vp = v - n * n.dot(v);
    let phi = r.cross(v).dot(&n) - omega * rp.norm_squared();
    Rows {
        a: vec![n.cross(r).transpose()],
        b: vec![2.0 * omega * rp.dot(&vp) - gain_1_s * phi],
    }
}

/// Hold a fixed offset from the frame's origin (in the Hill frame: a fixed position relative
/// to the target): phi = r - offset = 0 (three rows), so q'' = -2 zeta w v - w^2 (r - offset).
pub fn hold_offset(
    r: &Vector3<f64>,
    v: &Vector3<f64>,
    offset: &Vector3<f64>,
    g: Baumgarte,
) -> Rows {
    let b = -v * (2.0 * g.zeta * g.omega_rad_s) - (r - offset) * (g.omega_rad_s * g.omega_rad_s);
    Rows {
        a: vec![
            Vector3::x().transpose(),
            Vector3::y().transpose(),
            Vector3::z().transpose(),
        ],
        b: vec![b.x, b.y, b.z],
    }
}

/// Hold a latitude: s = z/|r| = sin(latitude), a latitude-controlled orbit. With
/// r' = (r . v)/|r| and r'' = (|v|^2 + r . q'' - r'^2)/|r|:
/// s'' = (e_z/|r| - z r/|r|^3) . q'' - 2 z' r'/|r|^2 - z (|v|^2 - r'^2)/|r|^3 + 2 z r'^2/|r|^3,
/// set to -2 zeta w s' - w^2 (s - sin(latitude)).
pub fn hold_latitude(r: &Vector3<f64>, v: &Vector3<f64>, latitude_deg: f64, g: Baumgarte) -> Rows {
    let rn = r.norm();
    let rdot = r.dot(v) / rn;
    let s = r.z / rn;
    let sdot = v.z / rn - r.z * rdot / (rn * rn);
    let a = Vector3::new(0.0, 0.0, 1.0) / rn - r * (r.z / rn.powi(3));
    let free = -2.0 * v.z * rdot / (rn * rn) - r.z * (v.norm_squared() - rdot * rdot) / rn.powi(3)
        + 2.0 * r.z * rdot * rdot / rn.powi(3);
    let target = -2.0 * g.zeta * g.omega_rad_s * sdot
        - g.omega_rad_s * g.omega_rad_s * (s - latitude_deg.to_radians().sin());
    Rows {
        a: vec![a.transpose()],
        b: vec![target - free],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fundamental::{Tolerance, solve_body};
    use nalgebra::{SMatrix, SVector};

    #[test]
    fn a_keplerian_orbit_constrained_to_its_own_curvature_and_momentum_needs_no_control() {
        let mu = crate::dynamics::MU_EARTH;
        let (r, v): (Vector3<f64>, Vector3<f64>) =
            (Vector3::new(7000.0, 0.0, 0.0), Vector3::new(0.0, 7.2, 1.0));
        let a = -mu / r.norm().powi(3) * r;
        let kappa = v.cross(&a).norm() / v.norm().powi(3);
        let binormal = v.cross(&a).normalize();
        let rows = Rows::stack(&[
            curvature_with_binormal(&v, kappa, &binormal),
            angular_momentum_rate(&r, &v, 0.0),
            speed_rate(&v, v.dot(&a) / v.norm()),
        ]);
        let am = SMatrix::<f64, 5, 3>::from_fn(|i, j| rows.a[i][j]);
        let b = SVector::<f64, 5>::from_fn(|i, _| rows.b[i]);
        let (u, rank, res) = solve_body(&am, &b, &a, &Tolerance::default());
        assert_eq!(rank, 3);
        assert!(u.norm() < 1e-15, "{u}");
        assert!(res < 1e-12);
    }

    #[test]
    fn latitude_row_matches_the_second_derivative_of_z_over_r() {
        // For any q'', A q'' - (b without stabilisation) equals d^2/dt^2 (z/|r|), checked by
        // finite differences of a trajectory r(t) = r0 + v0 t + q'' t^2/2.
        let (r0, v0, qdd) = (
            Vector3::new(5000.0, 3000.0, 4000.0),
            Vector3::new(-3.0, 5.0, 2.0),
            Vector3::new(1e-3, -2e-3, 5e-4),
        );
        let rows = hold_latitude(&r0, &v0, 0.0, Baumgarte::NONE);
        // With w = 0 the target is 0, so b = -free and A q'' - b = s''.
        let sdd = (rows.a[0] * qdd)[(0, 0)] - rows.b[0];
        let s = |t: f64| {
            let r = r0 + v0 * t + qdd * (0.5 * t * t);
            r.z / r.norm()
        };
        let h = 1.0;
        let fd = (s(h) - 2.0 * s(0.0) + s(-h)) / (h * h);
        assert!((sdd - fd).abs() < 1e-12, "{sdd:e} vs {fd:e}");
    }

    #[test]
    fn planar_rows_are_the_papers() {
        let v = Vector3::new(3.0, 4.0, 0.0);
        let c = planar_curvature(&v, 0.01);
        assert_eq!(c.a[0], RowVector3::new(-4.0, 3.0, 0.0));
        assert!((c.b[0] - 0.01 * 125.0).abs() < 1e-15);
        let h = planar_angular_momentum_rate(&Vector3::new(1.0, 2.0, 0.0), 0.0);
        assert_eq!(h.a[0], RowVector3::new(-2.0, 1.0, 0.0));
    }
}

#[cfg(test)]
mod zero_speed {
    use super::*;

    #[test]
    fn a_speed_rate_at_rest_is_a_zero_row_not_a_nan() {
        let rows = speed_rate(&Vector3::zeros(), 1e-6);
        assert_eq!(rows.a[0], RowVector3::zeros());
        assert_eq!(rows.b[0], 1e-6);
        let (u, rank, residual) = crate::fundamental::solve_rows(
            &rows,
            &Vector3::zeros(),
            &crate::fundamental::Tolerance::default(),
        );
        assert_eq!((u, rank), (Vector3::zeros(), 0));
        assert_eq!(residual, 1e-6);
    }
}
