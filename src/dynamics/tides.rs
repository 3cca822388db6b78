//! The solid Earth tide: the attraction of the bulge that the Sun and the Moon raise on an
//! elastic Earth.
//!
//! A body of gravitational parameter mu at geocentric position s raises on the Earth the
//! degree-2 tidal potential mu / |s| (R/|s|)^2 P2(cos psi) at its surface (psi the angle from
//! the body); the deformed Earth answers with the external potential
//!
//!   V(r) = k2 mu R^5 / (|s|^3 |r|^3) P2(u),   u = r^ . s^,
//!
//! whose gradient is the acceleration
//!
//!   a = (3 k2 mu R^5 / (2 |s|^3 |r|^4)) [ (1 - 5 u^2) r^ + 2 u s^ ].
//!
//! One frequency-independent Love number k2 = 0.30 (IERS Conventions 2010, Table 6.3:
//! nominal k20 = 0.29525, k21 = 0.29470, k22 = 0.29801 for the anelastic Earth; 0.30190,
//! 0.29830, 0.30102 for the elastic one) and no lag: the degree-2 order dependence and the
//! frequency-dependent corrections are about 1 % of the effect. The term is about 3e-10
//! km/s^2 at 800 km altitude (Moon 2.2, Sun 1.0; it falls as |r|^-4), varies semi-diurnally
//! in the Earth-fixed frame, and is absent from a degree-70 static field: against a
//! precise LEO orbit, a missing tide is the largest term left after the field and the third
//! bodies. Used with a tide-free static field (JGM-3 is tide-free), the permanent part of the
//! tide belongs in the model, as here.

use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};

use super::along_path::{BodyAlongPath, Path};
use super::bodies::ThirdBody;
use super::{ForceModel, R_EARTH, StateContext};

/// The tide's partials are left out (zero): its gradient, about 5 |a| / |r| (5.7e-13 1/s^2
/// at 200 km altitude along the line of the Moon at perigee and the Sun), falls as |r|^-5 like
/// J2's and stays below this fraction of J2's gradient at every radius (5.2e-5 at most,
/// measured by the test `the_tides_gradient_is_below_what_the_partials_neglect` in that
/// geometry), twenty times below the degrees 3..8 (1e-3 of J2's) that the batch's
/// variational equations neglect already ([`crate::inverse`]): the partials steer
/// Gauss-Newton and the known model's jerk (where they are 3e-8 of the whole gradient), the
/// residuals use the whole tide. Their central differences took 12 of a stage's 14
/// evaluations of the tide.
pub const NEGLECTED_GRADIENT: f64 = 1e-4;

/// The degree-2 Love number of the model, dimensionless.
pub const LOVE_K2: f64 = 0.30;

/// The acceleration at `r` of the tide a body of parameter `mu` (km^3/s^2) at `s` raises.
pub fn solid_tide_acceleration(mu: f64, s: &Vector3<f64>, r: &Vector3<f64>) -> Vector3<f64> {
    Raiser::new(mu, s).tide_at(r)
}

/// What a tide's acceleration needs of the body that raises it, made once per epoch: its
/// direction, |s|^3 and the factor 1.5 k2 mu R^5.
#[derive(Debug, Clone, Copy)]
struct Raiser {
    direction: Vector3<f64>,
    cube: f64,
    factor: f64,
}

impl Raiser {
    fn new(mu: f64, s: &Vector3<f64>) -> Raiser {
        let sn = s.norm();
        Raiser {
            direction: s / sn,
            cube: sn * sn * sn,
            factor: 1.5 * LOVE_K2 * mu * R_EARTH.powi(5),
        }
    }

    /// (3 k2 mu R^5 / (2 |s|^3 |r|^4)) [(1 - 5 u^2) r^ + 2 u s^], u = r^ . s^.
    fn tide_at(&self, r: &Vector3<f64>) -> Vector3<f64> {
        let rn = r.norm();
        let rh = r / rn;
        let sh = self.direction;
        let u = rh.dot(&sh);
        let r2 = rn * rn;
        let c = self.factor / (self.cube * r2 * r2);
        c * ((1.0 - 5.0 * u * u) * rh + 2.0 * u * sh)
    }
}

/// The solid tide of the Sun and the Moon (model name `tides`), with the bodies' positions of
/// [`ThirdBody::position`].
#[derive(Debug, Clone, Copy, Default)]
pub struct SolidTides;

/// The tide of two bodies at their positions.
fn both(bodies: &[Raiser; 2], r: &Vector3<f64>) -> Vector3<f64> {
    bodies.iter().map(|b| b.tide_at(r)).sum()
}

impl SolidTides {
    fn bodies(ctx: &StateContext) -> [Raiser; 2] {
        [ThirdBody::sun(), ThirdBody::moon()].map(|b| Raiser::new(b.mu, &b.position(ctx.epoch)))
    }
}

impl ForceModel for SolidTides {
    fn name(&self) -> String {
        "tides".into()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        both(&Self::bodies(ctx), &ctx.r)
    }

    /// Zero ([`NEGLECTED_GRADIENT`]).
    fn partials(&self, _ctx: &StateContext) -> (Matrix3<f64>, Matrix3<f64>) {
        (Matrix3::zeros(), Matrix3::zeros())
    }

    /// The Sun's and the Moon's positions tabulated over the path's span.
    fn along_path(&self, path: &Path) -> Option<Arc<dyn ForceModel>> {
        Some(Arc::new(SolidTidesAlongPath {
            sun: BodyAlongPath::new(ThirdBody::sun(), path),
            moon: BodyAlongPath::new(ThirdBody::moon(), path),
        }))
    }
}

/// [`SolidTides`] with the bodies' positions read from tables ([`BodyAlongPath`]).
struct SolidTidesAlongPath {
    sun: BodyAlongPath,
    moon: BodyAlongPath,
}

impl SolidTidesAlongPath {
    fn bodies(&self, ctx: &StateContext) -> [Raiser; 2] {
        [&self.sun, &self.moon].map(|b| Raiser::new(b.mu(), &b.position(ctx.epoch)))
    }
}

impl ForceModel for SolidTidesAlongPath {
    fn name(&self) -> String {
        "tides".into()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        both(&self.bodies(ctx), &ctx.r)
    }

    /// Zero ([`NEGLECTED_GRADIENT`]).
    fn partials(&self, _ctx: &StateContext) -> (Matrix3<f64>, Matrix3<f64>) {
        (Matrix3::zeros(), Matrix3::zeros())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{MU_MOON, MU_SUN};

    /// The potential the acceleration is the gradient of.
    fn potential(mu: f64, s: &Vector3<f64>, r: &Vector3<f64>) -> f64 {
        let u = r.normalize().dot(&s.normalize());
        LOVE_K2 * mu * R_EARTH.powi(5) / (s.norm().powi(3) * r.norm().powi(3))
            * 0.5
            * (3.0 * u * u - 1.0)
    }

    #[test]
    fn the_acceleration_is_the_gradient_of_the_potential() {
        // Central differences of V with h = 1e-3 km: truncation h^2 V''' / 6 ~ 1e-6 relative
        // (V varies on the scale of |r| = 7000 km), rounding 1e-16 V / h ~ 1e-9 relative.
        let s = Vector3::new(2.1e5, -3.0e5, 1.1e5);
        for r in [
            Vector3::new(7178.0, 0.0, 0.0),
            Vector3::new(-3000.0, 4000.0, 5200.0),
            Vector3::new(100.0, -200.0, -7100.0),
        ] {
            let a = solid_tide_acceleration(MU_MOON, &s, &r);
            let h = 1e-3;
            let g = Vector3::from_fn(|k, _| {
                let mut d = Vector3::zeros();
                d[k] = h;
                (potential(MU_MOON, &s, &(r + d)) - potential(MU_MOON, &s, &(r - d))) / (2.0 * h)
            });
            assert!((a - g).norm() <= 1e-6 * a.norm(), "{a} against {g}");
        }
    }

    /// Sun and Moon where they pull hardest on the bulge's gradient (the Moon at perigee,
    /// the Sun at perihelion in line with it; the state along, across and between their
    /// direction and the pole), from 200 km altitude to GEO: the central differences of the
    /// tide (h = 1e-3 km: truncation ~1e-7 relative, rounding 1e-16 |a| / h ~ 1e-23 /s^2)
    /// against J2's closed-form gradient.
    #[test]
    fn the_tides_gradient_is_below_what_the_partials_neglect() {
        let j2 = crate::dynamics::gravity::Zonal::new(2);
        // The Moon at perigee and the Sun in line with it (the tides add up), at 1 au.
        let (moon, sun) = (
            Vector3::new(356_400.0, 0.0, 0.0),
            Vector3::new(1.471e8, 0.0, 0.0),
        );
        let bodies = [Raiser::new(MU_MOON, &moon), Raiser::new(MU_SUN, &sun)];
        let mut worst: f64 = 0.0;
        for radius in [R_EARTH + 200.0, 7178.0, 26_560.0, 42_164.0] {
            for dir in [
                Vector3::new(1.0, 0.0, 0.0),
                Vector3::new(0.0, 1.0, 0.0),
                Vector3::new(0.6, 0.0, 0.8),
            ] {
                let r = dir * radius;
                let (g, gv) = crate::dynamics::position_partials(&r, |x| both(&bodies, x));
                assert_eq!(gv, Matrix3::zeros());
                let ratio = g.norm() / j2.j2_gradient(&r).norm();
                worst = worst.max(ratio);
            }
        }
        assert!(worst < NEGLECTED_GRADIENT, "{worst:e}");
        // And it is a gradient that the differences see (not zero by accident).
        assert!(worst > 1e-6, "{worst:e}");
        let ctx = StateContext {
            epoch: hifitime::Epoch::from_gregorian_utc_at_midnight(2024, 3, 1),
            t_s: 0.0,
            r: Vector3::new(6578.0, 0.0, 0.0),
            v: Vector3::new(0.0, 7.8, 0.0),
            mass_kg: 500.0,
            arc_km: 0.0,
            angle_rad: 0.0,
        };
        assert_eq!(
            SolidTides.partials(&ctx),
            (Matrix3::zeros(), Matrix3::zeros())
        );
    }

    #[test]
    fn the_tide_at_800_km_is_a_few_1e_10() {
        // Along the Moon's direction (u = 1) the bracket is -4 r^ + 2 s^ = -2 r^: magnitude
        // 3 k2 mu R^5 / (|s|^3 |r|^4). Moon at 384,400 km, r = 7178 km: 3.1e-10 km/s^2; the
        // Sun at 1 au: 1.4e-10 (ratio (mu_s/d_s^3) / (mu_m/d_m^3) = 0.46).
        let r = Vector3::new(7178.0, 0.0, 0.0);
        let moon = solid_tide_acceleration(MU_MOON, &Vector3::new(384_400.0, 0.0, 0.0), &r);
        let sun = solid_tide_acceleration(MU_SUN, &Vector3::new(1.496e8, 0.0, 0.0), &r);
        let expect =
            |mu: f64, d: f64| 3.0 * LOVE_K2 * mu * R_EARTH.powi(5) / (d.powi(3) * 7178f64.powi(4));
        assert!((moon.norm() - expect(MU_MOON, 384_400.0)).abs() < 1e-12 * moon.norm().max(1.0));
        assert!((moon.norm() - 3.1e-10).abs() < 0.1e-10, "{}", moon.norm());
        assert!((sun.norm() - 1.4e-10).abs() < 0.1e-10, "{}", sun.norm());
        // Under the body the satellite sits above the bulge: its pull is toward the Earth.
        assert!(moon.x < 0.0 && sun.x < 0.0);
    }
}
