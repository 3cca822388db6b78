//! Dynamics with frames of their own: the Earth-Moon circular restricted three-body problem
//! in the rotating barycentric frame, Hill-frame relative motion (Clohessy-Wiltshire and the
//! exact nonlinear form), and the Coriolis and centrifugal terms of a uniformly rotating frame
//! (an Earth-fixed frame). Also the transformations into and out of these frames.

use nalgebra::{Matrix3, Vector3};

use super::{ForceModel, MU_EARTH, MU_MOON, StateContext};

/// Mean Earth-Moon distance used as the CR3BP length unit, km.
pub const EARTH_MOON_DISTANCE_KM: f64 = 384_400.0;

/// An Earth-Moon CR3BP: mass parameter and units. Normalised units: length `length_km`,
/// time `time_s` = 1 / n (n the mean motion), so that the primaries are fixed at
/// (-mu, 0, 0) (Earth) and (1 - mu, 0, 0) (Moon) and the frame rotates at unit rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cr3bp {
    pub mu: f64,
    pub length_km: f64,
    pub time_s: f64,
}

impl Cr3bp {
    /// The Earth-Moon system with mu = GM_Moon / (GM_Earth + GM_Moon) = 0.012150585 (the paper
    /// uses 1/82.3 Earth masses, 0.01215) and L = 384400 km.
    pub fn earth_moon() -> Cr3bp {
        let gm = MU_EARTH + MU_MOON;
        let l = EARTH_MOON_DISTANCE_KM;
        Cr3bp {
            mu: MU_MOON / gm,
            length_km: l,
            time_s: (l * l * l / gm).sqrt(),
        }
    }

    /// Velocity unit, km/s.
    pub fn velocity_km_s(&self) -> f64 {
        self.length_km / self.time_s
    }

    /// Normalised (r, v) to km and km/s.
    pub fn to_km(&self, r: &Vector3<f64>, v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        (r * self.length_km, v * self.velocity_km_s())
    }

    /// km and km/s to normalised (r, v).
    pub fn to_normalised(
        &self,
        r: &Vector3<f64>,
        v: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        (r / self.length_km, v / self.velocity_km_s())
    }

    /// Acceleration in normalised units (rotating frame):
    /// x'' = 2y' + x - (1-mu)(x+mu)/r1^3 - mu(x-1+mu)/r2^3, y'' = -2x' + y - (1-mu)y/r1^3 - mu y/r2^3,
    /// z'' = -(1-mu)z/r1^3 - mu z/r2^3.
    pub fn acceleration_normalised(&self, r: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        let mu = self.mu;
        let r1 = Vector3::new(r.x + mu, r.y, r.z).norm();
        let r2 = Vector3::new(r.x - 1.0 + mu, r.y, r.z).norm();
        let (k1, k2) = ((1.0 - mu) / r1.powi(3), mu / r2.powi(3));
        Vector3::new(
            2.0 * v.y + r.x - k1 * (r.x + mu) - k2 * (r.x - 1.0 + mu),
            -2.0 * v.x + r.y - k1 * r.y - k2 * r.y,
            -k1 * r.z - k2 * r.z,
        )
    }

    /// The Jacobi constant C = x^2 + y^2 + 2(1-mu)/r1 + 2 mu/r2 - |v|^2 (normalised).
    pub fn jacobi(&self, r: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
        let mu = self.mu;
        let r1 = Vector3::new(r.x + mu, r.y, r.z).norm();
        let r2 = Vector3::new(r.x - 1.0 + mu, r.y, r.z).norm();
        r.x * r.x + r.y * r.y + 2.0 * (1.0 - mu) / r1 + 2.0 * mu / r2 - v.norm_squared()
    }

    /// The triangular point L4 (normalised).
    pub fn l4(&self) -> Vector3<f64> {
        Vector3::new(0.5 - self.mu, 3.0f64.sqrt() / 2.0, 0.0)
    }

    /// Barycentric inertial (normalised, axes aligned with the rotating frame at t = 0) to
    /// rotating, at normalised time `tau`.
    pub fn inertial_to_rotating(
        &self,
        tau: f64,
        r: &Vector3<f64>,
        v: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let m = rot_z(-tau);
        let rr = m * r;
        let w = Vector3::new(0.0, 0.0, 1.0);
        (rr, m * v - w.cross(&rr))
    }

    /// Rotating to barycentric inertial (normalised), at normalised time `tau`.
    pub fn rotating_to_inertial(
        &self,
        tau: f64,
        r: &Vector3<f64>,
        v: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let m = rot_z(tau);
        let w = Vector3::new(0.0, 0.0, 1.0);
        (m * r, m * (v + w.cross(r)))
    }
}

fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

impl ForceModel for Cr3bp {
    fn name(&self) -> String {
        "cr3bp".into()
    }

    /// In km and s, in the rotating frame.
    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let (r, v) = self.to_normalised(&ctx.r, &ctx.v);
        self.acceleration_normalised(&r, &v) * (self.length_km / (self.time_s * self.time_s))
    }
}

/// A flat solar sail facing the Sun in the Earth-Moon CR3BP's rotating frame: acceleration
/// (1 + rho) P A / m away from the Sun, P the solar pressure at 1 AU (the Earth-Moon system's
/// distance from the Sun varies by 3 % over a year, which this leaves out, as it leaves out
/// the Earth's and Moon's shadows). In the rotating frame the Sun turns clockwise at the
/// synodic rate n_EM - n_sun (one turn in 29.5 days), from `sun_angle_deg` (the Sun's
/// direction from +x at t = 0, in the xy plane).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cr3bpSail {
    pub area_m2: f64,
    /// Reflectivity rho in [0, 1].
    pub reflectivity: f64,
    #[serde(default)]
    pub sun_angle_deg: f64,
}

/// Sidereal year, s (365.25636 days).
const SIDEREAL_YEAR_S: f64 = 365.25636 * 86400.0;

impl Cr3bpSail {
    /// The unit vector to the Sun at `t_s` in the rotating frame.
    pub fn sun_direction(&self, t_s: f64) -> Vector3<f64> {
        let cr = Cr3bp::earth_moon();
        let synodic = 1.0 / cr.time_s - std::f64::consts::TAU / SIDEREAL_YEAR_S;
        let th = self.sun_angle_deg.to_radians() - synodic * t_s;
        Vector3::new(th.cos(), th.sin(), 0.0)
    }
}

impl ForceModel for Cr3bpSail {
    fn name(&self) -> String {
        "cr3bp-sail".into()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        // N/m^2 x m^2 / kg = m/s^2; 1e-3 to km/s^2.
        let a = (1.0 + self.reflectivity) * super::SOLAR_PRESSURE_1AU * self.area_m2 / ctx.mass_kg
            * 1e-3;
        -self.sun_direction(ctx.t_s) * a
    }
}

/// Relative motion in the Hill frame of a target on a circular orbit of radius `a_km`
/// (x radial out, y along-track, z along the orbit normal; the frame rotates at n).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hill {
    pub a_km: f64,
    pub mu: f64,
    /// Linear Clohessy-Wiltshire equations when true; the exact nonlinear relative dynamics
    /// otherwise.
    pub linear: bool,
}

impl Hill {
    /// Mean motion of the target, rad/s.
    pub fn n(&self) -> f64 {
        (self.mu / self.a_km.powi(3)).sqrt()
    }

    /// The closed-form Clohessy-Wiltshire solution from (r0, v0) after `t` seconds.
    pub fn cw_solution(
        &self,
        r0: &Vector3<f64>,
        v0: &Vector3<f64>,
        t: f64,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let n = self.n();
        let (s, c) = (n * t).sin_cos();
        let (x0, y0, z0) = (r0.x, r0.y, r0.z);
        let (u0, w0, q0) = (v0.x, v0.y, v0.z);
        let x = (4.0 - 3.0 * c) * x0 + s / n * u0 + 2.0 / n * (1.0 - c) * w0;
        let y = 6.0 * (s - n * t) * x0 + y0 - 2.0 / n * (1.0 - c) * u0
            + (4.0 * s - 3.0 * n * t) / n * w0;
        let z = z0 * c + q0 / n * s;
        let u = 3.0 * n * s * x0 + c * u0 + 2.0 * s * w0;
        let w = 6.0 * n * (c - 1.0) * x0 - 2.0 * s * u0 + (4.0 * c - 3.0) * w0;
        let q = -z0 * n * s + q0 * c;
        (Vector3::new(x, y, z), Vector3::new(u, w, q))
    }
}

impl ForceModel for Hill {
    fn name(&self) -> String {
        if self.linear {
            "cw".into()
        } else {
            "hill".into()
        }
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let n = self.n();
        let (r, v) = (&ctx.r, &ctx.v);
        if self.linear {
            return Vector3::new(
                3.0 * n * n * r.x + 2.0 * n * v.y,
                -2.0 * n * v.x,
                -n * n * r.z,
            );
        }
        // Chaser at (a + x, y, z) in the rotating frame; target gravity balanced by the
        // frame's rotation: x'' = 2n y' + n^2 (a + x) - mu (a + x)/rc^3, etc.
        let p = Vector3::new(self.a_km + r.x, r.y, r.z);
        let rc3 = p.norm().powi(3);
        Vector3::new(
            2.0 * n * v.y + n * n * p.x - self.mu * p.x / rc3,
            -2.0 * n * v.x + n * n * p.y - self.mu * p.y / rc3,
            -self.mu * p.z / rc3,
        )
    }
}

/// How the Hill world's perturbations act (THEORY section 7, the paper's eqs. 42-46).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Reading {
    /// The node is a satellite that feels the same J2 and SRP: the frame turns at the rate
    /// of the J2-perturbed circular equatorial orbit, n_J2^2 = n^2 (1 + 3/2 J2 (R/a)^2), whose
    /// centrifugal term balances the node's own J2, and the SRP counts as the element's minus
    /// the node's. Only the differences across the formation remain.
    #[default]
    Differential,
    /// The node is a point on the Keplerian circle (the frame turns at n): each element feels
    /// the whole J2 and SRP acceleration, as the paper's equations write them.
    Absolute,
}

/// The rate at which the Hill frame of a circular equatorial target of radius `a_km` turns,
/// rad/s: its mean motion n, or in the differential reading with J2 (`j2` != 0) the rate of
/// the J2-perturbed circle, n_J2^2 = n^2 (1 + 3/2 J2 (R/a)^2).
pub fn hill_frame_rate(mu: f64, a_km: f64, j2: f64, reading: Reading) -> f64 {
    let n2 = mu / a_km.powi(3);
    match reading {
        Reading::Differential => (n2 * (1.0 + 1.5 * j2 * (super::R_EARTH / a_km).powi(2))).sqrt(),
        Reading::Absolute => n2.sqrt(),
    }
}

/// J2 and solar radiation pressure in the Hill world of [`Hill`] (exact relative dynamics
/// about a target on a circular equatorial orbit of radius `a_km`), in the Hill axes: added
/// to [`Hill`]'s acceleration. The frame's x axis points at right ascension
/// `ra0_rad + rate t` (rate n, or n_J2 in the differential reading), its z axis along the
/// Earth's pole; the Sun is the analytical ephemeris of [`super::bodies::sun_position`].
#[derive(Debug, Clone)]
pub struct HillPerturbations {
    pub a_km: f64,
    pub mu: f64,
    /// J2 about the pole (EGM2008's), when modelled.
    pub j2: Option<super::gravity::Zonal>,
    /// Cannonball SRP of the elements (and, in the differential reading, of the node).
    pub srp: Option<super::nongrav::Srp>,
    pub reading: Reading,
    pub ra0_rad: f64,
}

impl HillPerturbations {
    /// The Keplerian mean motion n and the frame's rate (n_J2 in the differential reading
    /// with J2), rad/s.
    pub fn rates(&self) -> (f64, f64) {
        let j2 = self.j2.as_ref().map_or(0.0, |z| z.j(2));
        (
            (self.mu / self.a_km.powi(3)).sqrt(),
            hill_frame_rate(self.mu, self.a_km, j2, self.reading),
        )
    }

    /// The Earth-centred inertial context of the point `p` (Earth-centred, in the rotating
    /// axes at angle `theta` from the inertial x axis) moving at `v` in those axes.
    fn inertial(&self, ctx: &StateContext, p: &Vector3<f64>, theta: f64, w: f64) -> StateContext {
        let m = rot_z(theta);
        StateContext {
            r: m * p,
            v: m * (ctx.v + Vector3::new(-w * p.y, w * p.x, 0.0)),
            ..*ctx
        }
    }

    /// The perturbing acceleration at the point `p` (see [`Self::inertial`]), in the
    /// rotating axes.
    fn at(&self, ctx: &StateContext, p: &Vector3<f64>, theta: f64, w: f64) -> Vector3<f64> {
        let inertial = self.inertial(ctx, p, theta, w);
        let mut a = Vector3::zeros();
        if let Some(z) = &self.j2 {
            a += z.acceleration(&inertial);
        }
        if let Some(s) = &self.srp {
            a += s.acceleration(&inertial);
        }
        rot_z(-theta) * a
    }
}

impl ForceModel for HillPerturbations {
    /// The chaser's shadow boundaries (the node's, in the differential reading, are a few
    /// hundred metres away and cross within a fraction of a second of them).
    fn switching_functions(&self, ctx: &StateContext) -> Vec<f64> {
        let Some(s) = &self.srp else {
            return Vec::new();
        };
        let (_, w) = self.rates();
        let theta = self.ra0_rad + w * ctx.t_s;
        let p = Vector3::new(self.a_km + ctx.r.x, ctx.r.y, ctx.r.z);
        s.switching_functions(&self.inertial(ctx, &p, theta, w))
    }

    fn name(&self) -> String {
        let mut parts = Vec::new();
        if self.j2.is_some() {
            parts.push("j2");
        }
        if self.srp.is_some() {
            parts.push("srp");
        }
        format!(
            "{} ({})",
            parts.join("+"),
            match self.reading {
                Reading::Differential => "differential",
                Reading::Absolute => "absolute",
            }
        )
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let (n, w) = self.rates();
        let theta = self.ra0_rad + w * ctx.t_s;
        let p = Vector3::new(self.a_km + ctx.r.x, ctx.r.y, ctx.r.z);
        let a = self.at(ctx, &p, theta, w);
        match self.reading {
            Reading::Absolute => a,
            Reading::Differential => {
                // The node's own perturbation taken out: its J2 is balanced by the faster
                // frame (the centrifugal and Coriolis terms at w less [`Hill`]'s at n), its
                // SRP subtracted.
                let mut node = Vector3::zeros();
                if let Some(s) = &self.srp {
                    let target = StateContext {
                        r: rot_z(theta) * Vector3::new(self.a_km, 0.0, 0.0),
                        ..*ctx
                    };
                    node = rot_z(-theta) * s.acceleration(&target);
                }
                let v = &ctx.v;
                a - node
                    + (w * w - n * n) * Vector3::new(p.x, p.y, 0.0)
                    + 2.0 * (w - n) * Vector3::new(v.y, -v.x, 0.0)
            }
        }
    }
}

/// Coriolis and centrifugal accelerations of a frame rotating uniformly at `omega` (rad/s):
/// a = -2 w x v - w x (w x r). With w = (0, 0, 7.292115e-5) this turns inertial forces into
/// those of an Earth-fixed frame (precession, nutation and polar motion neglected).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotatingFrame {
    pub omega_rad_s: Vector3<f64>,
}

impl ForceModel for RotatingFrame {
    fn name(&self) -> String {
        "rotating-frame".into()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let w = self.omega_rad_s;
        -2.0 * w.cross(&ctx.v) - w.cross(&w.cross(&ctx.r))
    }
}

/// The RTN axes of a target and the frame's rotation vector in those axes (|h|/r^2 about N).
fn hill_axes(
    target_r: &Vector3<f64>,
    target_v: &Vector3<f64>,
) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    let m = super::local::rtn(target_r, target_v)?;
    let w = Vector3::new(
        0.0,
        0.0,
        target_r.cross(target_v).norm() / target_r.norm_squared(),
    );
    Some((m, w))
}

/// The Hill (RTN) frame of a target state: the chaser's relative position and velocity,
/// with the frame's rotation (rate |h|/r^2 about the normal) taken out of the velocity.
pub fn inertial_to_hill(
    target_r: &Vector3<f64>,
    target_v: &Vector3<f64>,
    r: &Vector3<f64>,
    v: &Vector3<f64>,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let (m, w) = hill_axes(target_r, target_v)?;
    let rho = m.transpose() * (r - target_r);
    let rho_dot = m.transpose() * (v - target_v) - w.cross(&rho);
    Some((rho, rho_dot))
}

/// The inverse of [`inertial_to_hill`].
pub fn hill_to_inertial(
    target_r: &Vector3<f64>,
    target_v: &Vector3<f64>,
    rho: &Vector3<f64>,
    rho_dot: &Vector3<f64>,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let (m, w) = hill_axes(target_r, target_v)?;
    Some((target_r + m * rho, target_v + m * (rho_dot + w.cross(rho))))
}

/// A state in a local orbital frame of itself has no meaning; this gives the components of
/// an inertial vector `x` in the RTN or VNC axes of the state (r, v).
pub fn vector_in_local(
    frame: super::local::LocalFrame,
    r: &Vector3<f64>,
    v: &Vector3<f64>,
    x: &Vector3<f64>,
) -> Option<Vector3<f64>> {
    Some(frame.axes(r, v)?.transpose() * x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hill_worlds_node_is_balanced_only_in_the_differential_reading() {
        use crate::dynamics::gravity::Zonal;
        let a = 42164.17;
        let ctx = StateContext::from_state(
            hifitime::Epoch::from_gregorian_utc_at_midnight(2024, 3, 1),
            3600.0,
            &[0.0; 6],
            100.0,
        );
        let hill = Hill {
            a_km: a,
            mu: MU_EARTH,
            linear: false,
        };
        let srp = crate::dynamics::nongrav::Srp {
            cr: 1.5,
            area_to_mass_m2_kg: 0.01,
            shadow: crate::dynamics::nongrav::Shadow::None,
        };
        let p = |reading| HillPerturbations {
            a_km: a,
            mu: MU_EARTH,
            j2: Some(Zonal::new(2)),
            srp: Some(srp),
            reading,
            ra0_rad: 0.0,
        };
        // Differential: the node at rest in the frame stays there (its J2 balanced by the
        // frame's rate n_J2, its SRP subtracted), to rounding of the 2.2e-4 km/s^2 terms.
        let d = hill.acceleration(&ctx) + p(Reading::Differential).acceleration(&ctx);
        assert!(d.norm() < 1e-18, "{d:?}");
        // n_J2^2 = n^2 (1 + 3/2 J2 (R/a)^2).
        let (n, w) = p(Reading::Differential).rates();
        let j2 = Zonal::new(2).j(2);
        assert!(
            (w * w / (n * n) - 1.0 - 1.5 * j2 * (super::super::R_EARTH / a).powi(2)).abs() < 1e-15
        );
        // Absolute: the whole J2 (radial, -3/2 J2 mu R^2 / a^4 on the equator) and the whole SRP
        // (P cr A/m, scaled by the Sun's distance) remain.
        let abs = p(Reading::Absolute).acceleration(&ctx);
        let a_j2 = 1.5 * j2 * MU_EARTH * super::super::R_EARTH.powi(2) / a.powi(4);
        let with_j2_only = HillPerturbations {
            srp: None,
            ..p(Reading::Absolute)
        }
        .acceleration(&ctx);
        assert!((with_j2_only - Vector3::new(-a_j2, 0.0, 0.0)).norm() < 1e-12 * a_j2);
        let srp_part = (abs - with_j2_only).norm();
        let p_srp = super::super::SOLAR_PRESSURE_1AU * 1.5 * 0.01 * 1e-3;
        assert!(
            (srp_part / p_srp - 1.0).abs() < 0.04,
            "{srp_part} vs {p_srp}"
        );
    }

    #[test]
    fn cr3bp_units_round_trip_and_l4_is_an_equilibrium() {
        let s = Cr3bp::earth_moon();
        assert!((s.mu - 0.012_150_58).abs() < 1e-7, "{}", s.mu);
        // T = 1/n = 4.34 days for the Earth-Moon system.
        assert!(
            (s.time_s / 86_400.0 - 4.342).abs() < 0.01,
            "{}",
            s.time_s / 86_400.0
        );
        let (r, v) = (Vector3::new(0.3, -0.2, 0.1), Vector3::new(0.01, 0.5, -0.02));
        let (rk, vk) = s.to_km(&r, &v);
        let (r2, v2) = s.to_normalised(&rk, &vk);
        assert!((r2 - r).norm() < 1e-15 && (v2 - v).norm() < 1e-15);
        assert!(s.acceleration_normalised(&s.l4(), &Vector3::zeros()).norm() < 1e-15);
        let (ri, vi) = s.rotating_to_inertial(0.7, &r, &v);
        let (rr, vr) = s.inertial_to_rotating(0.7, &ri, &vi);
        assert!((rr - r).norm() < 1e-15 && (vr - v).norm() < 1e-15);
    }

    #[test]
    fn hill_frame_round_trip() {
        let (tr, tv) = (
            Vector3::new(42_164.0, 10.0, 0.0),
            Vector3::new(0.0, 3.0747, 0.01),
        );
        let (r, v) = (
            tr + Vector3::new(1.0, 2.0, -3.0),
            tv + Vector3::new(1e-4, -2e-4, 3e-4),
        );
        let (rho, rd) = inertial_to_hill(&tr, &tv, &r, &v).unwrap();
        let (r2, v2) = hill_to_inertial(&tr, &tv, &rho, &rd).unwrap();
        assert!((r2 - r).norm() < 1e-9 && (v2 - v).norm() < 1e-15);
    }
}
