//! The Generalized Transfer Equation (THEORY section 5): where two curves meet, the
//! environmental acceleration is common to both, so the speed to leave on a curve of
//! curvature kappa_f is v_f = sqrt(|a| sin(phi_f) / kappa_f), phi_f the angle between the
//! acceleration and the new velocity. With central gravity a points to the centre and
//! phi_f = 90 deg + gamma_f (gamma_f the new flight-path angle), so sin(phi_f) = cos(gamma_f).
//!
//! The result gives the speed change (what the paper's Table 6 prints) and the full vector
//! delta-V, which also turns the velocity from gamma_0 to gamma_f.
//!
//! Any two curves through the point (the paper's eq. 31b): [`between`] leaves a curve flown
//! naturally (at the speed its own curvature needs, v_0 = sqrt(|a| cos(gamma_0) / kappa_0))
//! for another; [`Target::Curve`] is any curve given by its curvature and flight-path angle
//! there.

use serde::Serialize;

/// A target curve through the departure point at radius r.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "family", rename_all = "kebab-case")]
pub enum Target {
    /// A circle of the departure radius (kappa = 1/r, gamma = 0).
    Circle,
    /// A conic about the centre with eccentricity `e`, met at true anomaly `nu_deg`
    /// (0: periapsis): p = r (1 + e cos nu), rho = p (1 + 2 e cos nu + e^2)^(3/2) / (1 + e cos nu)^3.
    Conic { e: f64, nu_deg: f64 },
    /// A logarithmic spiral r = c e^(b theta): kappa = 1 / (r sqrt(1 + b^2)), gamma = atan b.
    LogSpiral { b: f64 },
    /// Any curve, by its curvature (1/km, > 0: turning toward the centre) and flight-path
    /// angle (deg, in (-90, 90)) at the meeting point.
    Curve { kappa_1_km: f64, gamma_deg: f64 },
}

/// The transfer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Transfer {
    pub radius_km: f64,
    pub accel_km_s2: f64,
    pub kappa_0_1_km: f64,
    pub speed_0_km_s: f64,
    pub gamma_0_deg: f64,
    pub kappa_f_1_km: f64,
    pub gamma_f_deg: f64,
    pub speed_f_km_s: f64,
    /// v_f - v_0.
    pub speed_change_km_s: f64,
    /// |v_f - v_0| as vectors in the orbit plane.
    pub delta_v_km_s: f64,
}

/// Why a transfer cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GteError {
    #[error("{quantity} = {value}: expected {expected}")]
    Invalid {
        quantity: &'static str,
        value: f64,
        expected: &'static str,
    },
    #[error("a curve is straight (kappa = 0) where the two meet: no finite speed flies it there")]
    Straight,
}

fn check(
    quantity: &'static str,
    value: f64,
    ok: bool,
    expected: &'static str,
) -> Result<(), GteError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(GteError::Invalid {
            quantity,
            value,
            expected,
        })
    }
}

/// Curvature (1/km) and flight-path angle (rad) of the target at radius r.
pub fn target_geometry(target: &Target, r: f64) -> Result<(f64, f64), GteError> {
    match *target {
        Target::Circle => Ok((1.0 / r, 0.0)),
        Target::Conic { e, nu_deg } => {
            check("e", e, e >= 0.0, "an eccentricity >= 0")?;
            check("nu (deg)", nu_deg, true, "a finite true anomaly")?;
            let nu = nu_deg.to_radians();
            let k = 1.0 + e * nu.cos();
            check(
                "1 + e cos(nu)",
                k,
                k > 0.0,
                "a point on the conic (1 + e cos nu > 0)",
            )?;
            let p = r * k;
            let rho = p * (1.0 + 2.0 * e * nu.cos() + e * e).powf(1.5) / k.powi(3);
            Ok((1.0 / rho, (e * nu.sin() / k).atan()))
        }
        Target::LogSpiral { b } => {
            check("b", b, true, "a finite spiral growth b")?;
            Ok((1.0 / (r * (1.0 + b * b).sqrt()), b.atan()))
        }
        Target::Curve {
            kappa_1_km,
            gamma_deg,
        } => {
            check(
                "kappa (1/km)",
                kappa_1_km,
                kappa_1_km >= 0.0,
                "a curvature >= 0 (turning toward the centre, as gravity bends a path)",
            )?;
            check(
                "gamma (deg)",
                gamma_deg,
                gamma_deg.abs() < 90.0,
                "a flight-path angle in (-90, 90) deg",
            )?;
            Ok((kappa_1_km, gamma_deg.to_radians()))
        }
    }
}

/// The transfer at radius `r_km` from the curve `from`, flown at the speed its curvature
/// needs there, to the curve `to` (eq. 31b: any two curves through the point).
pub fn between(mu: f64, r_km: f64, from: &Target, to: &Target) -> Result<Transfer, GteError> {
    // The radius and mu are checked by `transfer`, first, before the speed they give.
    let (k0, g0) = target_geometry(from, r_km)?;
    if k0.abs() < 1e-300 {
        return Err(GteError::Straight);
    }
    let v0 = (mu / (r_km * r_km) * g0.cos() / k0).sqrt();
    transfer(mu, r_km, v0, g0, to)
}

/// The transfer from a circular orbit of radius `r_km` about a body of parameter `mu`.
pub fn from_circle(mu: f64, r_km: f64, target: &Target) -> Result<Transfer, GteError> {
    check("radius (km)", r_km, r_km > 0.0, "a positive radius")?;
    check(
        "mu (km^3/s^2)",
        mu,
        mu > 0.0,
        "a positive gravitational parameter",
    )?;
    let v0 = (mu / r_km).sqrt();
    transfer(mu, r_km, v0, 0.0, target)
}

/// The transfer from a point at radius `r_km` with speed `v0` and flight-path angle `gamma0`
/// (rad) under central gravity of parameter `mu`.
pub fn transfer(
    mu: f64,
    r_km: f64,
    v0: f64,
    gamma0: f64,
    target: &Target,
) -> Result<Transfer, GteError> {
    check("radius (km)", r_km, r_km > 0.0, "a positive radius")?;
    check(
        "mu (km^3/s^2)",
        mu,
        mu > 0.0,
        "a positive gravitational parameter",
    )?;
    check("speed (km/s)", v0, v0 >= 0.0, "a speed >= 0")?;
    check("flight-path angle (rad)", gamma0, true, "a finite angle")?;
    let accel = mu / (r_km * r_km);
    let (kf, gf) = target_geometry(target, r_km)?;
    if kf.abs() < 1e-300 {
        return Err(GteError::Straight);
    }
    let vf = (accel * gf.cos() / kf).sqrt();
    let dv = ((vf * gf.sin() - v0 * gamma0.sin()).powi(2)
        + (vf * gf.cos() - v0 * gamma0.cos()).powi(2))
    .sqrt();
    Ok(Transfer {
        radius_km: r_km,
        accel_km_s2: accel,
        kappa_0_1_km: accel * gamma0.cos() / (v0 * v0),
        speed_0_km_s: v0,
        gamma_0_deg: gamma0.to_degrees(),
        kappa_f_1_km: kf,
        gamma_f_deg: gf.to_degrees(),
        speed_f_km_s: vf,
        speed_change_km_s: vf - v0,
        delta_v_km_s: dv,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's mu (THEORY: "mu_Earth = 3.986e5 km^3/s^2").
    const MU_PAPER: f64 = 3.986e5;

    #[test]
    fn table_6_case_1_hohmann_perigee() {
        let t = from_circle(
            MU_PAPER,
            6578.0,
            &Target::Conic {
                e: 0.73,
                nu_deg: 0.0,
            },
        )
        .unwrap();
        // The paper prints 8.7879e-5 1/km, 10.24 km/s, 2.45 km/s. 1/(6578 x 1.73) is
        // 8.78739e-5: the printed value agrees to 4 significant digits (5.8e-5 relative).
        assert!(
            (t.kappa_f_1_km - 8.7879e-5).abs() < 1e-4 * 8.7879e-5,
            "{}",
            t.kappa_f_1_km
        );
        assert!((t.speed_f_km_s - 10.24).abs() < 0.005, "{}", t.speed_f_km_s);
        assert!(
            (t.speed_change_km_s - 2.45).abs() < 0.005,
            "{}",
            t.speed_change_km_s
        );
        assert!(
            (t.delta_v_km_s - t.speed_change_km_s).abs() < 1e-12,
            "tangential burn at perigee"
        );
        // The paper's 7.78 km/s and 0.009211 km/s^2 are truncations of 7.7843 and 0.0092119.
        assert!((t.speed_0_km_s - 7.78).abs() < 0.005 && (t.accel_km_s2 - 0.009211).abs() < 1e-6);
    }

    #[test]
    fn table_6_case_2_log_spiral_as_documented() {
        let t = from_circle(MU_PAPER, 6578.0, &Target::LogSpiral { b: 0.1 }).unwrap();
        // THEORY section 5: kappa_f = 1.5127e-4 (the paper's 0.000149 is not reproducible),
        // v_f is the circular speed, and the real manoeuvre turns the velocity by
        // gamma = 5.71 deg: |dV| = 2 v sin(gamma/2) = 0.776 km/s. The paper's 0.08 counts
        // only a speed change, which is zero here.
        assert!(
            (t.kappa_f_1_km - 1.5127e-4).abs() < 5e-9,
            "{}",
            t.kappa_f_1_km
        );
        assert!((t.speed_f_km_s - t.speed_0_km_s).abs() < 1e-12);
        assert!((t.gamma_f_deg - 5.7106).abs() < 1e-3);
        assert!((t.delta_v_km_s - 0.776).abs() < 0.001, "{}", t.delta_v_km_s);
    }

    #[test]
    fn between_two_curves_is_the_circle_transfer_from_a_circle_and_reverses() {
        // From the circle it is from_circle; from the Hohmann ellipse's perigee back to the
        // circle it is the same burn reversed; a curve given by its numbers is the family's.
        let hohmann = Target::Conic {
            e: 0.73,
            nu_deg: 0.0,
        };
        let a = between(MU_PAPER, 6578.0, &Target::Circle, &hohmann).unwrap();
        assert_eq!(a, from_circle(MU_PAPER, 6578.0, &hohmann).unwrap());
        let back = between(MU_PAPER, 6578.0, &hohmann, &Target::Circle).unwrap();
        assert!((back.speed_0_km_s - a.speed_f_km_s).abs() < 1e-12);
        assert!((back.speed_change_km_s + a.speed_change_km_s).abs() < 1e-12);
        assert!((back.delta_v_km_s - a.delta_v_km_s).abs() < 1e-12);
        let (k, g) = target_geometry(&Target::LogSpiral { b: 0.1 }, 6578.0).unwrap();
        let curve = Target::Curve {
            kappa_1_km: k,
            gamma_deg: g.to_degrees(),
        };
        let x = between(MU_PAPER, 6578.0, &hohmann, &curve).unwrap();
        let y = between(MU_PAPER, 6578.0, &hohmann, &Target::LogSpiral { b: 0.1 }).unwrap();
        assert!((x.delta_v_km_s - y.delta_v_km_s).abs() < 1e-12);
        // Between two conics through a point on both, off their apsides: the ellipse e = 0.2
        // met at nu = 90 deg (r = p) and the parabola (e = 1) there: at r = p the parabola's
        // speed is sqrt(2 mu / r), the ellipse's sqrt(mu (2/r - 1/a)), a = p / (1 - e^2).
        let r = 7000.0;
        let ell = Target::Conic {
            e: 0.2,
            nu_deg: 90.0,
        };
        let par = Target::Conic {
            e: 1.0,
            nu_deg: 90.0,
        };
        let t = between(MU_PAPER, r, &ell, &par).unwrap();
        let a_ell = r / (1.0 - 0.04);
        assert!((t.speed_0_km_s - (MU_PAPER * (2.0 / r - 1.0 / a_ell)).sqrt()).abs() < 1e-9);
        assert!((t.speed_f_km_s - (2.0 * MU_PAPER / r).sqrt()).abs() < 1e-9);
        // A curve bending away from the centre, or vertical, is refused with its number.
        for bad in [
            Target::Curve {
                kappa_1_km: -1e-4,
                gamma_deg: 0.0,
            },
            Target::Curve {
                kappa_1_km: 1e-4,
                gamma_deg: 90.0,
            },
        ] {
            assert!(matches!(
                between(MU_PAPER, r, &Target::Circle, &bad),
                Err(GteError::Invalid { .. })
            ));
        }
    }

    #[test]
    fn a_circle_needs_nothing_and_bad_input_is_an_error() {
        let t = from_circle(MU_PAPER, 7000.0, &Target::Circle).unwrap();
        assert!(t.delta_v_km_s.abs() < 1e-12);
        assert!(from_circle(MU_PAPER, -1.0, &Target::Circle).is_err());
        assert!(
            from_circle(
                MU_PAPER,
                7000.0,
                &Target::Conic {
                    e: 2.0,
                    nu_deg: 180.0
                }
            )
            .is_err()
        );
    }
}
