//! The geomagnetic field as a tilted dipole (IGRF-13, degree 1, epoch 2020.0) and the
//! electrodynamic tether it acts on: the Lorentz force I L x B on a straight conducting
//! tether.
//!
//! The dipole: g10 = -29404.8 nT, g11 = -1450.9 nT, h11 = 4652.5 nT (Alken et al. 2021, the
//! IGRF-13 main field at 2020.0; the secular variation, about 0.03 % a year in |B0|, is not
//! applied). Its field at r is B = B0 (R/r)^3 (n - 3 (n . r^) r^), n the unit vector towards
//! the geomagnetic north pole (80.65 N, 72.68 W), carried from the ITRS by the Earth rotation
//! angle only (UT1 = UTC; precession since J2000, 0.3 deg by 2024, and polar motion are far
//! below the dipole's own error of several degrees against the full field).

use hifitime::Epoch;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::{ForceModel, StateContext};
use crate::frames::EarthRotation;

/// |B| of the IGRF-13 2020.0 dipole at the equator on the reference sphere, T.
pub const DIPOLE_B0_T: f64 = 2.9805e-5;
/// IGRF-13 reference radius, km.
pub const DIPOLE_REFERENCE_KM: f64 = 6_371.2;
/// The dipole axis (towards the geomagnetic north pole) in the ITRS: (-g11, -h11, -g10) / B0.
pub const DIPOLE_NORTH_ITRS: [f64; 3] = [1450.9 / 29805.0, -4652.5 / 29805.0, 29404.8 / 29805.0];

/// The unit vector towards the geomagnetic north pole at `epoch`, in the Earth-centred
/// inertial axes.
pub fn dipole_north(epoch: Epoch) -> Vector3<f64> {
    let era = EarthRotation::earth_rotation_angle(epoch, &EarthRotation::no_eop_values(epoch));
    let (s, c) = era.sin_cos();
    let [x, y, z] = DIPOLE_NORTH_ITRS;
    Vector3::new(c * x - s * y, s * x + c * y, z)
}

/// The field of the tilted dipole at an Earth-centred inertial position `r` (km), T.
pub fn dipole_field(epoch: Epoch, r: &Vector3<f64>) -> Vector3<f64> {
    dipole_field_about(&dipole_north(epoch), r)
}

/// The dipole's field at `r` (km) for the unit axis `north`, T: the moment points to the
/// geomagnetic south, so B = B0 (R/r)^3 (north - 3 (north . r^) r^).
pub fn dipole_field_about(north: &Vector3<f64>, r: &Vector3<f64>) -> Vector3<f64> {
    let rn = r.norm();
    let rh = r / rn;
    DIPOLE_B0_T * (DIPOLE_REFERENCE_KM / rn).powi(3) * (north - 3.0 * north.dot(&rh) * rh)
}

/// A straight conducting tether along the local vertical (gravity-gradient stabilised),
/// carrying `current_a` downwards (from the upper end to the lower): the Lorentz force
/// I (L x B) = I L (B x r^) on the system's mass, the direction set by the tether and the
/// field. On a prograde orbit (h . n > 0, n the geomagnetic north axis) the motional EMF
/// (v x B) . r^ = |v| B . h^ > 0 drives current upwards, which drags (the generator mode);
/// a positive (downward) current is driven against it by a power supply and pushes along
/// track: the thrust mode. A negative current is the generator mode.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Tether {
    pub length_m: f64,
    pub current_a: f64,
}

/// The acceleration of a vertical tether of `length_m` carrying one ampere downwards (the
/// thrust mode of a prograde orbit, see [`Tether`]), on `mass_kg`, at `r` (km) in the field
/// `b` (T): L (B x r^) / m, km/s^2 per A.
pub fn tether_accel_per_ampere(
    r: &Vector3<f64>,
    b: &Vector3<f64>,
    length_m: f64,
    mass_kg: f64,
) -> Vector3<f64> {
    let up = r / r.norm();
    length_m * b.cross(&up) / mass_kg * 1e-3
}

impl ForceModel for Tether {
    fn name(&self) -> String {
        "tether".into()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let b = dipole_field(ctx.epoch, &ctx.r);
        self.current_a * tether_accel_per_ampere(&ctx.r, &b, self.length_m, ctx.mass_kg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_the_magnetic_equator_the_force_is_i_l_b0_r3_eastward_across_the_field() {
        // An independent closed form: in a pure dipole, at the magnetic equator (r^ . n = 0)
        // the field is B0 (R/r)^3 n, horizontal and northward; a vertical tether carrying I
        // downwards (L = -L r^) feels I (L x B) = I L B0 (R/r)^3 along n x r^: horizontal,
        // perpendicular to the field, eastward, along the velocity of a prograde orbit there.
        // 3 km, 1 A, 500 kg at 700 km altitude on the magnetic equator.
        let north = Vector3::new(0.1, -0.2, 0.97).normalize();
        let e = north.cross(&Vector3::z()).normalize(); // on the magnetic equator
        let r = 7078.137 * e;
        let b = dipole_field_about(&north, &r);
        let b_eq = DIPOLE_B0_T * (DIPOLE_REFERENCE_KM / 7078.137_f64).powi(3);
        assert!((b - b_eq * north).norm() < 1e-15 * b_eq, "{b}");
        let a = 1.0 * tether_accel_per_ampere(&r, &b, 3000.0, 500.0);
        let expected = 1.0 * 3000.0 * b_eq / 500.0 * 1e-3; // km/s^2
        // |a| to rounding, and its direction r^ x n exactly (1e-12 of the unit vector).
        assert!(
            (a.norm() / expected - 1.0).abs() < 1e-12,
            "{} vs {expected}",
            a.norm()
        );
        let dir = north.cross(&e).normalize();
        assert!((a.normalize() - dir).norm() < 1e-12);
        // The prograde direction there (h^ = n: r^ x t^ = n with t^ = n x r^) is dir itself:
        // the downward current pushes the orbit forward, raising it.
        let t_hat = north.cross(&e);
        assert!((e.cross(&t_hat) - north).norm() < 1e-12 && a.dot(&t_hat) > 0.0);
        assert!(a.dot(&r).abs() < 1e-12 * a.norm() * r.norm());
        assert!(a.dot(&b).abs() < 1e-12 * a.norm() * b.norm());
        // B at 700 km is 2.174e-5 T: 0.0652 N on 500 kg, 1.304e-7 km/s^2.
        assert!((b_eq - 2.174e-5).abs() < 0.001e-5, "{b_eq}");
        assert!((expected - 1.304e-7).abs() < 0.001e-7, "{expected}");
    }

    #[test]
    fn over_the_magnetic_pole_a_vertical_tether_feels_nothing() {
        // There the field is along the vertical: B x r^ = 0.
        let north = Vector3::new(0.1, -0.2, 0.97).normalize();
        let r = -7078.137 * north; // above the geomagnetic south pole... either pole
        let b = dipole_field_about(&north, &r);
        let a = tether_accel_per_ampere(&r, &b, 3000.0, 500.0);
        assert!(a.norm() < 1e-12 * 3000.0 * b.norm() / 500.0 * 1e-3, "{a}");
        // and the field there is twice the equator's, vertical.
        let b_eq = DIPOLE_B0_T * (DIPOLE_REFERENCE_KM / 7078.137_f64).powi(3);
        assert!((b.norm() / (2.0 * b_eq) - 1.0).abs() < 1e-12);
    }
}
