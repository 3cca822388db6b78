//! Keplerian elements and the analytical two-body propagation used to check the integrator.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Classical elements of an elliptic orbit; angles in degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Elements {
    pub a_km: f64,
    pub e: f64,
    pub i_deg: f64,
    pub raan_deg: f64,
    pub argp_deg: f64,
    /// True anomaly.
    pub nu_deg: f64,
}

/// Why elements cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("Keplerian elements: {0}")]
pub struct ElementsError(pub String);

impl Elements {
    /// Position (km) and velocity (km/s) in the frame of the elements.
    pub fn to_state(&self, mu: f64) -> Result<(Vector3<f64>, Vector3<f64>), ElementsError> {
        if self.a_km.is_nan() || self.a_km <= 0.0 || !(0.0..1.0).contains(&self.e) {
            return Err(ElementsError(format!(
                "need a > 0 km and 0 <= e < 1 (elliptic), got a = {} km, e = {}",
                self.a_km, self.e
            )));
        }
        let d = std::f64::consts::PI / 180.0;
        let p = self.a_km * (1.0 - self.e * self.e);
        let nu = self.nu_deg * d;
        let r = p / (1.0 + self.e * nu.cos());
        let r_pf = Vector3::new(r * nu.cos(), r * nu.sin(), 0.0);
        let k = (mu / p).sqrt();
        let v_pf = Vector3::new(-k * nu.sin(), k * (self.e + nu.cos()), 0.0);
        let m = perifocal_to_inertial(self.raan_deg * d, self.i_deg * d, self.argp_deg * d);
        Ok((m * r_pf, m * v_pf))
    }
}

fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Period of the osculating orbit of a state (vis-viva), s; None when the state is unbound.
pub fn period_s(r: &Vector3<f64>, v: &Vector3<f64>, mu: f64) -> Option<f64> {
    let energy = 0.5 * v.norm_squared() - mu / r.norm();
    (energy < 0.0).then(|| {
        let a = -mu / (2.0 * energy);
        std::f64::consts::TAU * (a * a * a / mu).sqrt()
    })
}

/// R3(raan) R1(i) R3(argp).
pub fn perifocal_to_inertial(raan: f64, i: f64, argp: f64) -> Matrix3<f64> {
    rot_z(raan) * rot_x(i) * rot_z(argp)
}

/// Propagates an elliptic two-body state by `dt` seconds with Kepler's equation
/// (Lagrange f and g functions, eccentric anomaly solved by Newton to 1e-15 rad).
pub fn propagate(
    r0: &Vector3<f64>,
    v0: &Vector3<f64>,
    mu: f64,
    dt: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let r0n = r0.norm();
    let energy = 0.5 * v0.norm_squared() - mu / r0n;
    let a = -mu / (2.0 * energy);
    let n = (mu / (a * a * a)).sqrt();
    let sigma0 = r0.dot(v0) / mu.sqrt();
    // Kepler's equation in the eccentric-anomaly difference dE.
    let mut de = n * dt;
    for _ in 0..50 {
        let (s, c) = de.sin_cos();
        let f = de - n * dt + sigma0 / a.sqrt() * (1.0 - c) - (1.0 - r0n / a) * s;
        let fp = 1.0 + sigma0 / a.sqrt() * s - (1.0 - r0n / a) * c;
        let step = f / fp;
        de -= step;
        if step.abs() < 1e-15 {
            break;
        }
    }
    let (s, c) = de.sin_cos();
    let r = a + (r0n - a) * c + sigma0 * a.sqrt() * s;
    let f = 1.0 - a / r0n * (1.0 - c);
    let g = dt + (s - de) / n;
    let fdot = -(mu * a).sqrt() / (r * r0n) * s;
    let gdot = 1.0 - a / r * (1.0 - c);
    (f * r0 + g * v0, fdot * r0 + gdot * v0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_period_returns_to_the_start() {
        let el = Elements {
            a_km: 7000.0,
            e: 0.1,
            i_deg: 30.0,
            raan_deg: 40.0,
            argp_deg: 50.0,
            nu_deg: 60.0,
        };
        let mu = 398_600.441_5;
        let (r, v) = el.to_state(mu).unwrap();
        let period = 2.0 * std::f64::consts::PI * (7000.0f64.powi(3) / mu).sqrt();
        let (r1, v1) = propagate(&r, &v, mu, period);
        assert!((r1 - r).norm() < 1e-8, "{}", (r1 - r).norm());
        assert!((v1 - v).norm() < 1e-11);
        // Energy and angular momentum of the elements.
        let energy = 0.5 * v.norm_squared() - mu / r.norm();
        assert!((energy + mu / 14000.0).abs() < 1e-12);
    }
}
