//! Non-gravitational forces: solar radiation pressure with Earth shadow, atmospheric drag,
//! thrust arcs with mass flow, and constant empirical accelerations.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::bodies::sun_position;
use super::local::LocalFrame;
use super::{AU_KM, ForceModel, G0, R_EARTH, R_SUN, SOLAR_PRESSURE_1AU, StateContext};
use crate::frames::EARTH_ROTATION_RATE_RAD_S;

/// Earth shadow model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Shadow {
    /// Umbra and penumbra from the apparent discs of Sun and Earth (Montenbruck & Gill 3.4.2).
    #[default]
    Conical,
    /// A cylinder of Earth radius behind the Earth.
    Cylindrical,
    /// No shadow.
    None,
}

/// The fraction of the solar disc visible from `r` (1 sunlit, 0 umbra), and the switching
/// functions whose signs change at the shadow boundaries (conical: penumbra, then umbra;
/// cylindrical: the shadow cylinder's wall).
pub fn sunlit_fraction(shadow: Shadow, r: &Vector3<f64>, sun: &Vector3<f64>) -> (f64, [f64; 2]) {
    match shadow {
        Shadow::None => (1.0, [1.0, 1.0]),
        Shadow::Cylindrical => {
            let u = sun.normalize();
            let along = r.dot(&u);
            let perp = (r - along * u).norm();
            if along >= 0.0 {
                (1.0, [1.0 + along, 1.0])
            } else {
                (
                    if perp < R_EARTH { 0.0 } else { 1.0 },
                    [perp - R_EARTH, 1.0],
                )
            }
        }
        Shadow::Conical => {
            let d = sun - r;
            let a = (R_SUN / d.norm()).asin();
            let b = (R_EARTH / r.norm()).asin();
            let c = (-r.dot(&d) / (r.norm() * d.norm())).clamp(-1.0, 1.0).acos();
            let g = [c - (a + b), c - (a - b).abs()];
            let nu = if c >= a + b {
                1.0
            } else if c <= b - a {
                0.0
            } else if c <= a - b {
                1.0 - (b * b) / (a * a)
            } else {
                let x = (c * c + a * a - b * b) / (2.0 * c);
                let y = (a * a - x * x).max(0.0).sqrt();
                let area = a * a * (x / a).clamp(-1.0, 1.0).acos()
                    + b * b * ((c - x) / b).clamp(-1.0, 1.0).acos()
                    - c * y;
                1.0 - area / (std::f64::consts::PI * a * a)
            };
            (nu, g)
        }
    }
}

/// Cannonball solar radiation pressure:
/// a = nu P (AU/d)^2 Cr (A/m) u, u the unit vector from the Sun to the satellite.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Srp {
    /// Radiation pressure coefficient (1 absorbing, 2 mirror).
    pub cr: f64,
    /// Area-to-mass ratio, m^2/kg.
    pub area_to_mass_m2_kg: f64,
    #[serde(default)]
    pub shadow: Shadow,
}

impl ForceModel for Srp {
    fn name(&self) -> String {
        "srp".into()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let sun = sun_position(ctx.epoch);
        let (nu, _) = sunlit_fraction(self.shadow, &ctx.r, &sun);
        if nu == 0.0 {
            return Vector3::zeros();
        }
        let d = ctx.r - sun;
        let dn = d.norm();
        // N/m^2 * m^2/kg = m/s^2; 1e-3 to km/s^2.
        let mag = nu
            * SOLAR_PRESSURE_1AU
            * (AU_KM / dn).powi(2)
            * self.cr
            * self.area_to_mass_m2_kg
            * 1e-3;
        mag * d / dn
    }

    fn switching_functions(&self, ctx: &StateContext) -> Vec<f64> {
        if self.shadow == Shadow::None {
            return Vec::new();
        }
        sunlit_fraction(self.shadow, &ctx.r, &sun_position(ctx.epoch))
            .1
            .to_vec()
    }
}

/// How a flat sail's normal is steered.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "law", rename_all = "kebab-case", deny_unknown_fields)]
pub enum SailNormal {
    /// Normal along the Sun-to-sail line (maximum push, straight away from the Sun).
    SunLine,
    /// Normal tilted from the Sun line by `cone_deg` towards the velocity (in the plane of
    /// the Sun line and the velocity): the classic orbit-raising law.
    Cone { cone_deg: f64 },
}

/// A flat solar sail: force along the normal n (pointing away from the Sun) with magnitude
/// (1 + rho) P (AU/d)^2 A cos^2(theta), theta the angle between n and the Sun-to-sail line
/// (THEORY section 6: the paper's model; a sail can never push sunward). Earth shadow conical.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sail {
    pub area_m2: f64,
    /// Reflectivity rho in [0, 1].
    pub reflectivity: f64,
    #[serde(flatten)]
    pub normal: SailNormal,
}

impl Sail {
    /// The unit normal at a state, pointing away from the Sun, and the Sun-to-sail unit line.
    pub fn normal_at(
        &self,
        r: &Vector3<f64>,
        v: &Vector3<f64>,
        sun: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let u = (r - sun).normalize();
        let n = match self.normal {
            SailNormal::SunLine => u,
            SailNormal::Cone { cone_deg } => {
                let perp = v - v.dot(&u) * u;
                if perp.norm() == 0.0 {
                    u
                } else {
                    let (s, c) = cone_deg.to_radians().sin_cos();
                    c * u + s * perp.normalize()
                }
            }
        };
        (n, u)
    }
}

impl ForceModel for Sail {
    fn name(&self) -> String {
        "sail".into()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let sun = sun_position(ctx.epoch);
        let (nu, _) = sunlit_fraction(Shadow::Conical, &ctx.r, &sun);
        let (n, u) = self.normal_at(&ctx.r, &ctx.v, &sun);
        let cos = n.dot(&u);
        if nu == 0.0 || cos <= 0.0 {
            return Vector3::zeros();
        }
        let d = (ctx.r - sun).norm();
        let p = SOLAR_PRESSURE_1AU * (AU_KM / d).powi(2);
        nu * (1.0 + self.reflectivity) * p * self.area_m2 / ctx.mass_kg * cos * cos * 1e-3 * n
    }

    fn switching_functions(&self, ctx: &StateContext) -> Vec<f64> {
        sunlit_fraction(Shadow::Conical, &ctx.r, &sun_position(ctx.epoch))
            .1
            .to_vec()
    }
}

/// Exponential atmosphere: base altitude (km), density (kg/m^3), scale height (km). Vallado,
/// *Fundamentals of Astrodynamics and Applications* (4th ed., 2013), table 8-4.
pub const EXPONENTIAL_ATMOSPHERE: [(f64, f64, f64); 28] = [
    (0.0, 1.225, 7.249),
    (25.0, 3.899e-2, 6.349),
    (30.0, 1.774e-2, 6.682),
    (40.0, 3.972e-3, 7.554),
    (50.0, 1.057e-3, 8.382),
    (60.0, 3.206e-4, 7.714),
    (70.0, 8.770e-5, 6.549),
    (80.0, 1.905e-5, 5.799),
    (90.0, 3.396e-6, 5.382),
    (100.0, 5.297e-7, 5.877),
    (110.0, 9.661e-8, 7.263),
    (120.0, 2.438e-8, 9.473),
    (130.0, 8.484e-9, 12.636),
    (140.0, 3.845e-9, 16.149),
    (150.0, 2.070e-9, 22.523),
    (180.0, 5.464e-10, 29.740),
    (200.0, 2.789e-10, 37.105),
    (250.0, 7.248e-11, 45.546),
    (300.0, 2.418e-11, 53.628),
    (350.0, 9.518e-12, 53.298),
    (400.0, 3.725e-12, 58.515),
    (450.0, 1.585e-12, 60.828),
    (500.0, 6.967e-13, 63.822),
    (600.0, 1.454e-13, 71.835),
    (700.0, 3.614e-14, 88.667),
    (800.0, 1.170e-14, 124.64),
    (900.0, 5.245e-15, 181.05),
    (1000.0, 3.019e-15, 268.00),
];

/// Density (kg/m^3) of the exponential atmosphere at a height above the spherical Earth (km).
pub fn exponential_density(height_km: f64) -> f64 {
    let h = height_km.max(0.0);
    let row = EXPONENTIAL_ATMOSPHERE
        .iter()
        .rev()
        .find(|(h0, _, _)| h >= *h0)
        .unwrap_or(&EXPONENTIAL_ATMOSPHERE[0]);
    row.1 * (-(h - row.0) / row.2).exp()
}

/// Drag a = -1/2 rho Cd (A/m) |v_rel| v_rel with the atmosphere rotating with the Earth
/// (v_rel = v - w x r) and the height taken above a sphere of radius R_EARTH (the Earth's
/// flattening changes the height by up to 21 km at the poles: a density factor of ~1.5 at
/// 400 km; acceptable for hidden-force fixtures, not for precise drag estimation).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Drag {
    pub cd: f64,
    pub area_to_mass_m2_kg: f64,
}

impl ForceModel for Drag {
    fn name(&self) -> String {
        "drag".into()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let w = Vector3::new(0.0, 0.0, EARTH_ROTATION_RATE_RAD_S);
        let vrel = ctx.v - w.cross(&ctx.r);
        let rho = exponential_density(ctx.r.norm() - R_EARTH);
        // kg/m^3 * m^2/kg = 1/m = 1e3/km; times km^2/s^2 gives 1e3 km/s^2.
        -0.5 * rho * self.cd * self.area_to_mass_m2_kg * 1e3 * vrel.norm() * vrel
    }
}

/// One thrust arc: on from `start_s` (inclusive) to `stop_s` (exclusive).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct ThrustArc {
    pub start_s: f64,
    pub stop_s: f64,
    pub thrust_n: f64,
    /// Specific impulse, s; the mass flow is -T / (Isp g0). Infinite or absent: no mass flow.
    #[serde(default)]
    pub isp_s: Option<f64>,
    pub frame: LocalFrame,
    /// Direction in `frame` (normalised when used).
    pub direction: [f64; 3],
}

/// Piecewise-constant thrust in a local frame, with mass flow.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Thrust {
    pub arcs: Vec<ThrustArc>,
}

impl Thrust {
    fn active(&self, t: f64) -> Option<&ThrustArc> {
        self.arcs.iter().find(|a| t >= a.start_s && t < a.stop_s)
    }
}

impl ForceModel for Thrust {
    fn name(&self) -> String {
        "thrust".into()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let Some(arc) = self.active(ctx.t_s) else {
            return Vector3::zeros();
        };
        let Some(m) = arc.frame.axes(&ctx.r, &ctx.v) else {
            return Vector3::zeros();
        };
        let dir = Vector3::from(arc.direction).normalize();
        // N/kg = m/s^2; 1e-3 to km/s^2.
        m * dir * (arc.thrust_n / ctx.mass_kg * 1e-3)
    }

    fn mass_rate(&self, ctx: &StateContext) -> f64 {
        match self.active(ctx.t_s) {
            Some(ThrustArc {
                thrust_n,
                isp_s: Some(isp),
                ..
            }) if isp.is_finite() && *isp > 0.0 => -thrust_n / (isp * G0),
            _ => 0.0,
        }
    }

    fn breakpoints(&self) -> Vec<f64> {
        self.arcs
            .iter()
            .flat_map(|a| [a.start_s, a.stop_s])
            .collect()
    }
}

/// A constant acceleration in a local frame (an empirical force), optionally limited to a
/// time window.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct ConstantAccel {
    pub frame: LocalFrame,
    pub accel_km_s2: [f64; 3],
    #[serde(default)]
    pub start_s: Option<f64>,
    #[serde(default)]
    pub stop_s: Option<f64>,
}

impl ForceModel for ConstantAccel {
    fn name(&self) -> String {
        "constant-accel".into()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let on =
            self.start_s.is_none_or(|s| ctx.t_s >= s) && self.stop_s.is_none_or(|s| ctx.t_s < s);
        match (on, self.frame.axes(&ctx.r, &ctx.v)) {
            (true, Some(m)) => m * Vector3::from(self.accel_km_s2),
            _ => Vector3::zeros(),
        }
    }

    fn breakpoints(&self) -> Vec<f64> {
        self.start_s.into_iter().chain(self.stop_s).collect()
    }
}

/// One sinusoid of a [`Harmonic`] force: `amplitude_km_s2 * sin(2 pi t / period_s + phase)`
/// along one axis of the frame.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HarmonicTerm {
    /// 0, 1, 2: the frame's first, second, third axis (RTN: radial, transverse, normal).
    pub axis: usize,
    pub amplitude_km_s2: f64,
    pub period_s: f64,
    #[serde(default)]
    pub phase_deg: f64,
}

/// A smooth hidden acceleration: a sum of sinusoids in time along the axes of a local frame
/// (an unmodelled force that no candidate model describes, e.g. for fixtures).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Harmonic {
    pub frame: LocalFrame,
    pub terms: Vec<HarmonicTerm>,
}

impl Harmonic {
    /// The acceleration's components in the frame at time `t_s`.
    pub fn local(&self, t_s: f64) -> Vector3<f64> {
        let mut a = Vector3::zeros();
        for k in &self.terms {
            a[k.axis] += k.amplitude_km_s2
                * (std::f64::consts::TAU * t_s / k.period_s + k.phase_deg.to_radians()).sin();
        }
        a
    }
}

impl ForceModel for Harmonic {
    fn name(&self) -> String {
        "harmonic".into()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        match self.frame.axes(&ctx.r, &ctx.v) {
            Some(m) => m * self.local(ctx.t_s),
            None => Vector3::zeros(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_harmonic_force_sums_its_sinusoids_on_their_axes() {
        let h = Harmonic {
            frame: LocalFrame::Rtn,
            terms: vec![
                HarmonicTerm {
                    axis: 1,
                    amplitude_km_s2: 2.0,
                    period_s: 4.0,
                    phase_deg: 0.0,
                },
                HarmonicTerm {
                    axis: 2,
                    amplitude_km_s2: 3.0,
                    period_s: 8.0,
                    phase_deg: 90.0,
                },
            ],
        };
        // t = 1: sin(pi/2) = 1 on T; sin(pi/4 + pi/2) = cos(pi/4) on N.
        let a = h.local(1.0);
        assert_eq!(a[0], 0.0);
        assert!((a[1] - 2.0).abs() < 1e-15);
        assert!((a[2] - 3.0 * std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-15);
    }

    #[test]
    fn conical_shadow_limits() {
        let sun = Vector3::new(AU_KM, 0.0, 0.0);
        // Sunlit side, behind the Earth on the axis (umbra), and far to the side.
        assert_eq!(
            sunlit_fraction(Shadow::Conical, &Vector3::new(7000.0, 0.0, 0.0), &sun).0,
            1.0
        );
        assert_eq!(
            sunlit_fraction(Shadow::Conical, &Vector3::new(-7000.0, 0.0, 0.0), &sun).0,
            0.0
        );
        assert_eq!(
            sunlit_fraction(Shadow::Conical, &Vector3::new(-7000.0, 7000.0, 0.0), &sun).0,
            1.0
        );
        // A point on the umbra/penumbra edge region is partially lit.
        let mut lit = Vec::new();
        for k in 0..2000 {
            let y = 6300.0 + k as f64 * 0.1;
            lit.push(sunlit_fraction(Shadow::Conical, &Vector3::new(-7000.0, y, 0.0), &sun).0);
        }
        assert!(
            lit.windows(2).all(|w| w[1] >= w[0] - 1e-12),
            "monotone across the penumbra"
        );
        assert!(lit.iter().any(|&f| f > 0.0 && f < 1.0));
    }

    #[test]
    fn sail_never_pushes_sunward_and_peaks_on_the_sun_line() {
        let ctx = StateContext {
            epoch: hifitime::Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, hifitime::TimeScale::TT),
            t_s: 0.0,
            r: Vector3::new(42_164.0, 0.0, 0.0),
            v: Vector3::new(0.0, 3.07, 0.0),
            mass_kg: 10.0,
            arc_km: 0.0,
            angle_rad: 0.0,
        };
        let sun = sun_position(ctx.epoch);
        let lightsail = |cone: f64| Sail {
            area_m2: 35.0,
            reflectivity: 0.999,
            normal: SailNormal::Cone { cone_deg: cone },
        };
        let a0 = lightsail(0.0).acceleration(&ctx);
        let away = (ctx.r - sun).normalize();
        assert!(a0.dot(&away) > 0.0);
        // cos^2 law: 60 deg gives a quarter of the thrust.
        let a60 = lightsail(60.0).acceleration(&ctx);
        assert!((a60.norm() / a0.norm() - 0.25).abs() < 1e-12);
        for cone in [0.0, 30.0, 60.0, 89.0, 90.0, 120.0] {
            assert!(
                lightsail(cone).acceleration(&ctx).dot(&away) >= 0.0,
                "cone {cone}"
            );
        }
        assert_eq!(lightsail(120.0).acceleration(&ctx), Vector3::zeros());
    }

    #[test]
    fn density_is_continuous_enough_and_decreasing() {
        let mut prev = exponential_density(0.0);
        for h in 1..1200 {
            let d = exponential_density(h as f64);
            assert!(d < prev, "{h}");
            prev = d;
        }
        assert!((exponential_density(400.0) - 3.725e-12).abs() < 1e-20);
    }
}
