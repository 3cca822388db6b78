//! Sun and Moon: analytical geocentric positions and their third-body attraction.
//!
//! Positions follow the low-precision series of Montenbruck & Gill, *Satellite Orbits*
//! (2000), sec. 3.3.2, referred to the mean ecliptic and equinox of J2000 and rotated to the
//! EME2000 equator with obliquity 23.43929111 deg. The book states their accuracy as about
//! 0.1-1 % (Sun: ~1 arcmin; Moon: several arcmin in direction and ~500 km in distance); the
//! tests compare with Meeus' worked examples at two dates. For the third-body acceleration
//! on an Earth satellite this is a relative error of ~1e-3, a few 1e-12 km/s^2 at GNSS radius.

use hifitime::{Epoch, TimeScale};
use nalgebra::Vector3;

use super::{ForceModel, MU_MOON, MU_SUN, StateContext};

const DEG: f64 = std::f64::consts::PI / 180.0;
const ARCSEC: f64 = DEG / 3600.0;
/// Obliquity of the ecliptic at J2000, deg (IAU 1976 value used by Montenbruck & Gill).
pub const OBLIQUITY_J2000_DEG: f64 = 23.439_291_11;

/// Julian centuries of TT since J2000.
pub fn centuries_tt(epoch: Epoch) -> f64 {
    // Built once: the calendar conversion cost as much as the Sun's series (the integrators
    // ask for the Sun and Moon at every stage).
    static J2000: std::sync::LazyLock<Epoch> =
        std::sync::LazyLock::new(|| Epoch::from_gregorian(2000, 1, 1, 12, 0, 0, 0, TimeScale::TT));
    crate::time::elapsed(*J2000, epoch).to_seconds() / (36_525.0 * 86_400.0)
}

fn ecliptic_to_equator(lon: f64, lat: f64, dist: f64) -> Vector3<f64> {
    let (se, ce) = (OBLIQUITY_J2000_DEG * DEG).sin_cos();
    let x = dist * lat.cos() * lon.cos();
    let y = dist * lat.cos() * lon.sin();
    let z = dist * lat.sin();
    Vector3::new(x, ce * y - se * z, se * y + ce * z)
}

/// Sun's ecliptic longitude (rad, J2000 equinox) and distance (km).
pub fn sun_ecliptic(t: f64) -> (f64, f64) {
    let m = (357.5256 + 35_999.049 * t) * DEG;
    let lon = 282.94 * DEG + m + (6_892.0 * m.sin() + 72.0 * (2.0 * m).sin()) * ARCSEC;
    let r = (149.619 - 2.499 * m.cos() - 0.021 * (2.0 * m).cos()) * 1e6;
    (lon, r)
}

/// Geocentric Sun position, km, EME2000.
pub fn sun_position(epoch: Epoch) -> Vector3<f64> {
    let (lon, r) = sun_ecliptic(centuries_tt(epoch));
    ecliptic_to_equator(lon, 0.0, r)
}

/// Moon's ecliptic longitude and latitude (rad, J2000 equinox unless `of_date`) and distance (km).
pub fn moon_ecliptic(t: f64, of_date: bool) -> (f64, f64, f64) {
    let precession = if of_date { 0.0 } else { 1.3972 * t };
    let l0 = (218.316_17 + 481_267.880_88 * t - precession) * DEG;
    let l = (134.962_92 + 477_198.867_53 * t) * DEG;
    let lp = (357.525_43 + 35_999.049_44 * t) * DEG;
    let f = (93.272_83 + 483_202.018_73 * t) * DEG;
    let d = (297.850_27 + 445_267.111_35 * t) * DEG;
    let s = f64::sin;
    let lon = l0
        + (22_640.0 * s(l) + 769.0 * s(2.0 * l) - 4_586.0 * s(l - 2.0 * d) + 2_370.0 * s(2.0 * d)
            - 668.0 * s(lp)
            - 412.0 * s(2.0 * f)
            - 212.0 * s(2.0 * l - 2.0 * d)
            - 206.0 * s(l + lp - 2.0 * d)
            + 192.0 * s(l + 2.0 * d)
            - 165.0 * s(lp - 2.0 * d)
            + 148.0 * s(l - lp)
            - 125.0 * s(d)
            - 110.0 * s(l + lp)
            - 55.0 * s(2.0 * f - 2.0 * d))
            * ARCSEC;
    let lat = (18_520.0 * s(f + lon - l0 + (412.0 * s(2.0 * f) + 541.0 * s(lp)) * ARCSEC)
        - 526.0 * s(f - 2.0 * d)
        + 44.0 * s(l + f - 2.0 * d)
        - 31.0 * s(-l + f - 2.0 * d)
        - 25.0 * s(-2.0 * l + f)
        - 23.0 * s(lp + f - 2.0 * d)
        + 21.0 * s(-l + f)
        + 11.0 * s(-lp + f - 2.0 * d))
        * ARCSEC;
    let c = f64::cos;
    let r = 385_000.0
        - 20_905.0 * c(l)
        - 3_699.0 * c(2.0 * d - l)
        - 2_956.0 * c(2.0 * d)
        - 570.0 * c(2.0 * l)
        + 246.0 * c(2.0 * l - 2.0 * d)
        - 205.0 * c(lp - 2.0 * d)
        - 171.0 * c(l + 2.0 * d)
        - 152.0 * c(l + lp - 2.0 * d);
    (lon, lat, r)
}

/// Geocentric Moon position, km, EME2000.
pub fn moon_position(epoch: Epoch) -> Vector3<f64> {
    let (lon, lat, r) = moon_ecliptic(centuries_tt(epoch), false);
    ecliptic_to_equator(lon, lat, r)
}

/// Which body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Body {
    Sun,
    Moon,
}

/// Third-body attraction in the direct-minus-indirect form
/// a = mu ((s - r)/|s - r|^3 - s/|s|^3), s the body's geocentric position.
#[derive(Debug, Clone, Copy)]
pub struct ThirdBody {
    pub body: Body,
    /// km^3/s^2.
    pub mu: f64,
}

impl ThirdBody {
    /// The Sun.
    pub fn sun() -> ThirdBody {
        ThirdBody {
            body: Body::Sun,
            mu: MU_SUN,
        }
    }

    /// The Moon.
    pub fn moon() -> ThirdBody {
        ThirdBody {
            body: Body::Moon,
            mu: MU_MOON,
        }
    }

    /// The body's position at an epoch. The last epoch's position of each body is kept per
    /// thread: an integrator stage asks for the acceleration and then the partials at one
    /// epoch, and the Moon's series is the costlier half of the lunisolar terms.
    pub fn position(&self, epoch: Epoch) -> Vector3<f64> {
        /// The last epoch and position of the Sun and of the Moon.
        type Kept = [Option<(Epoch, Vector3<f64>)>; 2];
        thread_local! {
            static LAST: std::cell::Cell<Kept> = const { std::cell::Cell::new([None, None]) };
        }
        let k = match self.body {
            Body::Sun => 0,
            Body::Moon => 1,
        };
        LAST.with(|last| {
            let mut kept = last.get();
            if let Some((e, s)) = kept[k]
                && e == epoch
            {
                return s;
            }
            let s = match self.body {
                Body::Sun => sun_position(epoch),
                Body::Moon => moon_position(epoch),
            };
            kept[k] = Some((epoch, s));
            last.set(kept);
            s
        })
    }
}

/// The direct-minus-indirect acceleration for a body at `s` on a satellite at `r`.
pub fn third_body_acceleration(mu: f64, s: &Vector3<f64>, r: &Vector3<f64>) -> Vector3<f64> {
    let d = s - r;
    let dn = d.norm();
    let sn = s.norm();
    mu * (d / (dn * dn * dn) - s / (sn * sn * sn))
}

/// The gradient d a / d r of [`third_body_acceleration`] in closed form:
/// mu (3 d d^T / |d|^5 - I / |d|^3), d = s - r (the indirect term does not depend on r).
pub fn third_body_gradient(mu: f64, s: &Vector3<f64>, r: &Vector3<f64>) -> nalgebra::Matrix3<f64> {
    let d = s - r;
    let d2 = d.norm_squared();
    let d3 = d2 * d2.sqrt();
    (d * d.transpose() * (3.0 / d2) - nalgebra::Matrix3::identity()) * (mu / d3)
}

impl ForceModel for ThirdBody {
    fn name(&self) -> String {
        match self.body {
            Body::Sun => "sun".into(),
            Body::Moon => "moon".into(),
        }
    }

    fn acceleration(&self, ctx: &StateContext) -> nalgebra::Vector3<f64> {
        third_body_acceleration(self.mu, &self.position(ctx.epoch), &ctx.r)
    }

    /// In closed form ([`third_body_gradient`]).
    fn partials(&self, ctx: &StateContext) -> (nalgebra::Matrix3<f64>, nalgebra::Matrix3<f64>) {
        let s = self.position(ctx.epoch);
        (
            third_body_gradient(self.mu, &s, &ctx.r),
            nalgebra::Matrix3::zeros(),
        )
    }

    /// The body's positions tabulated over the path's span ([`super::along_path::BodyAlongPath`]).
    fn along_path(&self, path: &super::along_path::Path) -> Option<std::sync::Arc<dyn ForceModel>> {
        Some(std::sync::Arc::new(super::along_path::BodyAlongPath::new(
            *self, path,
        )))
    }
}

/// A Moon on a Keplerian orbit about a fixed Earth, given by its state at one time of the
/// run: the paper's model of the MoonSail capture (Table 5), whose Moon circles the Earth at
/// sqrt(mu_Earth / r) (its 1.02142985 km/s at 382050 km is exactly that). Its pull on the
/// vehicle is the direct term mu ((s - r)/|s - r|^3); the indirect term -mu s/|s|^3 (the
/// Earth's own acceleration toward the Moon) is added only if `indirect`: in the paper's
/// model the Earth does not move, so its frame is inertial and there is no indirect term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeplerMoon {
    /// The Moon's gravitational parameter, km^3/s^2.
    pub mu: f64,
    /// The Earth's, for the Moon's orbit, km^3/s^2.
    pub mu_central: f64,
    /// The Moon's Earth-centred position (km) and velocity (km/s) at `t_ref_s`.
    pub r_ref: Vector3<f64>,
    pub v_ref: Vector3<f64>,
    /// Seconds from the run start at which the state above holds.
    pub t_ref_s: f64,
    pub indirect: bool,
}

impl KeplerMoon {
    /// The Moon's position and velocity at `t_s` seconds from the run start.
    pub fn state(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        super::kepler::propagate(
            &self.r_ref,
            &self.v_ref,
            self.mu_central,
            t_s - self.t_ref_s,
        )
    }

    /// A state (position, velocity) at `t_s` relative to the Moon.
    pub fn relative(
        &self,
        t_s: f64,
        r: &Vector3<f64>,
        v: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let (s, sv) = self.state(t_s);
        (r - s, v - sv)
    }

    /// The Moon's own acceleration at `t_s` (its Kepler orbit's), km/s^2: what a frame
    /// centred on it accelerates at.
    pub fn acceleration_of_centre(&self, t_s: f64) -> Vector3<f64> {
        let (s, _) = self.state(t_s);
        -self.mu_central * s / s.norm().powi(3)
    }
}

impl ForceModel for KeplerMoon {
    fn name(&self) -> String {
        if self.indirect {
            "moon-kepler".into()
        } else {
            "moon-kepler(direct)".into()
        }
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let (s, _) = self.state(ctx.t_s);
        if self.indirect {
            third_body_acceleration(self.mu, &s, &ctx.r)
        } else {
            let d = s - ctx.r;
            self.mu * d / d.norm().powi(3)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed-form third-body gradient against central differences of the acceleration
    /// (their error is below 1e-6 of |J| for a LEO and the Moon).
    #[test]
    fn the_third_body_gradient_in_closed_form_matches_differences() {
        let s = Vector3::new(-3.0e5, 2.0e5, 1.0e5);
        let r = Vector3::new(3000.0, -4000.0, 5000.0);
        let exact = third_body_gradient(4902.8, &s, &r);
        let fd = super::super::position_partials(&r, |r| third_body_acceleration(4902.8, &s, r)).0;
        let err = (exact - fd).norm() / exact.norm();
        assert!(err < 1e-6, "relative error {err:e}");
    }

    fn tt(y: i32, mo: u8, d: u8) -> Epoch {
        Epoch::from_gregorian(y, mo, d, 0, 0, 0, 0, TimeScale::TT)
    }

    #[test]
    fn moon_against_meeus_example_47a() {
        // Meeus, Astronomical Algorithms (2nd ed.), example 47.a, 1992 April 12.0 TD:
        // geometric lambda = 133.167265 deg (mean equinox of date), beta = -3.229126 deg,
        // distance 368409.7 km.
        let (lon, lat, r) = moon_ecliptic(centuries_tt(tt(1992, 4, 12)), true);
        let dlon = (lon / DEG - 133.167_265).rem_euclid(360.0);
        let dlon = if dlon > 180.0 { dlon - 360.0 } else { dlon };
        // Montenbruck & Gill: several arcminutes, ~500 km.
        assert!(dlon.abs() < 0.1, "longitude off by {dlon} deg");
        assert!(
            (lat / DEG + 3.229_126).abs() < 0.05,
            "latitude {}",
            lat / DEG
        );
        assert!((r - 368_409.7).abs() < 500.0, "distance {r}");
    }

    #[test]
    fn sun_against_meeus_example_25a() {
        // Meeus example 25.a, 1992 October 13.0 TD: true geometric longitude 199.90988 deg
        // (mean equinox of date), R = 0.99766 AU.
        let t = centuries_tt(tt(1992, 10, 13));
        let (lon, r) = sun_ecliptic(t);
        // The series is referred to the J2000 equinox; of date adds the precession 1.3972 T deg.
        let lon_date = lon / DEG + 1.3972 * t;
        let dlon = (lon_date - 199.909_88).rem_euclid(360.0);
        let dlon = if dlon > 180.0 { dlon - 360.0 } else { dlon };
        // Measured 0.023 deg (1.4 arcmin), inside the series' arcminute class; 3 arcmin bound.
        assert!(dlon.abs() < 0.05, "longitude off by {dlon} deg");
        assert!(
            (r / super::super::AU_KM - 0.997_66).abs() < 1e-4,
            "distance {} AU",
            r / super::super::AU_KM
        );
    }

    #[test]
    fn indirect_term_cancels_far_from_the_satellite() {
        // A satellite at the Earth's centre feels no tidal acceleration.
        let s = Vector3::new(1.5e8, 0.0, 0.0);
        assert_eq!(
            third_body_acceleration(MU_SUN, &s, &Vector3::zeros()),
            Vector3::zeros()
        );
    }
}
