//! The curve families of THEORY section 4 (the paper's Table 2), each with its curvature as a
//! function of its natural parameter and as a function of the state.
//!
//! Every family is placed with its centre (circle, ellipse, hyperbola, spirals, trochoids),
//! focus (conic) or vertex (parabola) at the frame's origin, so its curvature at a point
//! depends on the distance r from the origin alone: the state form `kappa(r)` below is exact
//! on the curve, independent of how the frame is oriented, and smooth in r. Derivations:
//!
//! - ellipse x = a cos t, y = b sin t: r^2 = a^2 cos^2 t + b^2 sin^2 t, so
//!   a^2 sin^2 t + b^2 cos^2 t = a^2 + b^2 - r^2 and kappa = a b / (a^2 + b^2 - r^2)^(3/2);
//! - hyperbola x = a cosh t, y = b sinh t: |kappa| = a b / (r^2 - a^2 + b^2)^(3/2); a branch
//!   travelled counter-clockwise about its centre bends away from it, so the signed value
//!   is negative;
//! - parabola y = a x^2: x^2 = (sqrt(1 + 4 a^2 r^2) - 1) / (2 a^2), kappa = 2a / (1 + 4 a^2 x^2)^(3/2);
//! - conic about its focus r = p / (1 + e cos nu): e cos nu = p/r - 1, so
//!   kappa = (p/r)^3 / (p (2p/r - 1 + e^2)^(3/2));
//! - generalised Archimedean spiral r = c theta^(1/n): theta = (r/c)^n;
//! - logarithmic spiral: kappa = 1 / (r sqrt(1 + b^2));
//! - hypotrochoid z = A e^(it) + H e^(-ikt) (A = a - b, k = A/b, H = h): with u = (1 + k) t,
//!   |z|^2 = A^2 + H^2 + 2 A H cos u, z' x z'' = A^2 - k^3 H^2 + A H k (k - 1) cos u and
//!   |z'|^2 = A^2 + k^2 H^2 - 2 A k H cos u: curvature is a function of cos u, hence of r;
//! - epitrochoid z = A e^(it) - H e^(ikt) (A = a + b, k = A/b): with u = (k - 1) t,
//!   |z|^2 = A^2 + H^2 - 2 A H cos u, z' x z'' = A^2 + k^3 H^2 - A H k (k + 1) cos u and
//!   |z'|^2 = A^2 + k^2 H^2 - 2 A k H cos u.
//!
//! **Direction of travel.** Curvature is signed (THEORY eq. 12) and the values here are for
//! travel counter-clockwise about the frame's +normal, the sense in which the polar angle
//! increases on average (for a trochoid whose parameter runs clockwise, the curve is
//! traversed with t decreasing). Travel the other way flips the sign; a fitted template
//! records the observed sense. A spiral's curvature at r does not depend on whether it is
//! flown outward or inward; the sign of `b` (log spiral) says which, and is taken from the
//! radial motion when fitting.
//!
//! Where r lies outside the curve's range (an ellipse's r outside [b, a], noise near an
//! apsis), the state form takes the nearest point of the range.

use serde::{Deserialize, Serialize};

/// A parametric curve family with its parameters (km, 1/km, or dimensionless).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "family", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Shape {
    /// Circle of radius R about the origin.
    Circle { radius_km: f64 },
    /// Ellipse x = a cos t, y = b sin t about its centre (a >= b > 0).
    Ellipse { a_km: f64, b_km: f64 },
    /// Parabola y = a x^2 with its vertex at the origin (a > 0, 1/km).
    Parabola { a_1_km: f64 },
    /// Hyperbola x = a cosh t, y = b sinh t about its centre (a, b > 0).
    Hyperbola { a_km: f64, b_km: f64 },
    /// Conic r = p / (1 + e cos nu) about its focus (p > 0, e >= 0).
    Conic { p_km: f64, e: f64 },
    /// Generalised Archimedean spiral r = c theta^(1/n), theta > 0 (c > 0, n != 0).
    Archimedean { c_km: f64, n: f64 },
    /// Lituus: r = c theta^(-1/2) (n = -2).
    Lituus { c_km: f64 },
    /// Hyperbolic spiral: r = c / theta (n = -1).
    HyperbolicSpiral { c_km: f64 },
    /// Archimedes' spiral: r = c theta (n = 1).
    ArchimedesSpiral { c_km: f64 },
    /// Fermat's spiral: r = c theta^(1/2) (n = 2).
    FermatSpiral { c_km: f64 },
    /// Logarithmic spiral r = c e^(b theta); flight-path angle atan(b). `c_km` places the
    /// curve (r at theta = 0) and does not change the curvature at a given r.
    LogSpiral { b: f64, c_km: f64 },
    /// Hypotrochoid x = (a-b) cos t + h cos(k t), y = (a-b) sin t - h sin(k t), k = (a-b)/b
    /// (a > b > 0, h > 0).
    Hypotrochoid { a_km: f64, b_km: f64, h_km: f64 },
    /// Epitrochoid x = (a+b) cos t - h cos(k t), y = (a+b) sin t - h sin(k t), k = (a+b)/b
    /// (a, b, h > 0).
    Epitrochoid { a_km: f64, b_km: f64, h_km: f64 },
}

/// The family of a shape, without its values: what `--family` names and `auto` tries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    Circle,
    Ellipse,
    Parabola,
    Hyperbola,
    Conic,
    Archimedean,
    Lituus,
    HyperbolicSpiral,
    ArchimedesSpiral,
    FermatSpiral,
    LogSpiral,
    Hypotrochoid,
    Epitrochoid,
}

/// A parameter's description.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ParamInfo {
    pub name: &'static str,
    pub unit: &'static str,
    /// The valid range, as text (`> 0`, `>= 0`, `!= 0`, ...).
    pub range: &'static str,
}

const fn info(name: &'static str, unit: &'static str, range: &'static str) -> ParamInfo {
    ParamInfo { name, unit, range }
}

impl Kind {
    /// Every family, in the order `auto` reports them.
    pub const ALL: [Kind; 13] = [
        Kind::Circle,
        Kind::Ellipse,
        Kind::Parabola,
        Kind::Hyperbola,
        Kind::Conic,
        Kind::Archimedean,
        Kind::Lituus,
        Kind::HyperbolicSpiral,
        Kind::ArchimedesSpiral,
        Kind::FermatSpiral,
        Kind::LogSpiral,
        Kind::Hypotrochoid,
        Kind::Epitrochoid,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Circle => "circle",
            Kind::Ellipse => "ellipse",
            Kind::Parabola => "parabola",
            Kind::Hyperbola => "hyperbola",
            Kind::Conic => "conic",
            Kind::Archimedean => "archimedean",
            Kind::Lituus => "lituus",
            Kind::HyperbolicSpiral => "hyperbolic-spiral",
            Kind::ArchimedesSpiral => "archimedes-spiral",
            Kind::FermatSpiral => "fermat-spiral",
            Kind::LogSpiral => "log-spiral",
            Kind::Hypotrochoid => "hypotrochoid",
            Kind::Epitrochoid => "epitrochoid",
        }
    }

    pub fn parse(s: &str) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.name() == s)
    }

    /// The parameters that determine the curvature (what a fit estimates), in order.
    pub fn params(self) -> &'static [ParamInfo] {
        const R: ParamInfo = info("radius_km", "km", "> 0");
        const A: ParamInfo = info("a_km", "km", "> 0");
        const B: ParamInfo = info("b_km", "km", "> 0");
        const C: ParamInfo = info("c_km", "km", "> 0");
        const H: ParamInfo = info("h_km", "km", "> 0");
        match self {
            Kind::Circle => {
                const P: &[ParamInfo] = &[R];
                P
            }
            Kind::Ellipse => {
                const P: &[ParamInfo] = &[info("a_km", "km", ">= b_km"), B];
                P
            }
            Kind::Parabola => {
                const P: &[ParamInfo] = &[info("a_1_km", "1/km", "> 0")];
                P
            }
            Kind::Hyperbola => {
                const P: &[ParamInfo] = &[A, B];
                P
            }
            Kind::Conic => {
                const P: &[ParamInfo] = &[info("p_km", "km", "> 0"), info("e", "1", ">= 0")];
                P
            }
            Kind::Archimedean => {
                const P: &[ParamInfo] = &[C, info("n", "1", "!= 0")];
                P
            }
            Kind::Lituus | Kind::HyperbolicSpiral | Kind::ArchimedesSpiral | Kind::FermatSpiral => {
                &[C]
            }
            Kind::LogSpiral => {
                const P: &[ParamInfo] = &[info(
                    "b",
                    "1",
                    "any (sign: outward > 0 for counter-clockwise travel)",
                )];
                P
            }
            Kind::Hypotrochoid => {
                const P: &[ParamInfo] = &[info("a_km", "km", "> b_km"), B, H];
                P
            }
            Kind::Epitrochoid => {
                const P: &[ParamInfo] = &[A, B, H];
                P
            }
        }
    }

    /// The shape with these curvature parameters (`values` in the order of [`Self::params`];
    /// the log spiral's placement `c_km` is set by the caller).
    pub fn shape(self, values: &[f64]) -> Shape {
        let v = |i: usize| values[i];
        match self {
            Kind::Circle => Shape::Circle { radius_km: v(0) },
            Kind::Ellipse => Shape::Ellipse {
                a_km: v(0),
                b_km: v(1),
            },
            Kind::Parabola => Shape::Parabola { a_1_km: v(0) },
            Kind::Hyperbola => Shape::Hyperbola {
                a_km: v(0),
                b_km: v(1),
            },
            Kind::Conic => Shape::Conic {
                p_km: v(0),
                e: v(1),
            },
            Kind::Archimedean => Shape::Archimedean {
                c_km: v(0),
                n: v(1),
            },
            Kind::Lituus => Shape::Lituus { c_km: v(0) },
            Kind::HyperbolicSpiral => Shape::HyperbolicSpiral { c_km: v(0) },
            Kind::ArchimedesSpiral => Shape::ArchimedesSpiral { c_km: v(0) },
            Kind::FermatSpiral => Shape::FermatSpiral { c_km: v(0) },
            Kind::LogSpiral => Shape::LogSpiral { b: v(0), c_km: 1.0 },
            Kind::Hypotrochoid => Shape::Hypotrochoid {
                a_km: v(0),
                b_km: v(1),
                h_km: v(2),
            },
            Kind::Epitrochoid => Shape::Epitrochoid {
                a_km: v(0),
                b_km: v(1),
                h_km: v(2),
            },
        }
    }
}

/// A trochoid as two rotating vectors: z = A e^(i t) + s H e^(i w t), with curvature and
/// speed as functions of cos u.
#[derive(Debug, Clone, Copy)]
struct Trochoid {
    big_a: f64,
    big_h: f64,
    k: f64,
    epi: bool,
}

impl Trochoid {
    /// cos u at radius r, clamped to [-1, 1].
    fn cos_u(&self, r: f64) -> f64 {
        let (a, h) = (self.big_a, self.big_h);
        let c = if self.epi {
            (a * a + h * h - r * r) / (2.0 * a * h)
        } else {
            (r * r - a * a - h * h) / (2.0 * a * h)
        };
        c.clamp(-1.0, 1.0)
    }

    /// Curvature for increasing t, as a function of cos u.
    fn kappa_t(&self, cu: f64) -> f64 {
        let (a, h, k) = (self.big_a, self.big_h, self.k);
        let (cross, speed2) = if self.epi {
            (
                a * a + k.powi(3) * h * h - a * h * k * (k + 1.0) * cu,
                a * a + k * k * h * h - 2.0 * a * k * h * cu,
            )
        } else {
            (
                a * a - k.powi(3) * h * h + a * h * k * (k - 1.0) * cu,
                a * a + k * k * h * h - 2.0 * a * k * h * cu,
            )
        };
        cross / speed2.max(f64::MIN_POSITIVE).powf(1.5)
    }

    /// +1 when the polar angle increases on average with t, else -1.
    fn sense(&self) -> f64 {
        let (a, h, k) = (self.big_a, self.big_h, self.k);
        let mean = if self.epi {
            a * a + k * h * h
        } else {
            a * a - k * h * h
        };
        if mean >= 0.0 { 1.0 } else { -1.0 }
    }

    fn point(&self, t: f64) -> (f64, f64) {
        let (a, h, k) = (self.big_a, self.big_h, self.k);
        if self.epi {
            (
                a * t.cos() - h * (k * t).cos(),
                a * t.sin() - h * (k * t).sin(),
            )
        } else {
            (
                a * t.cos() + h * (k * t).cos(),
                a * t.sin() - h * (k * t).sin(),
            )
        }
    }

    fn u_of_t(&self, t: f64) -> f64 {
        if self.epi {
            (self.k - 1.0) * t
        } else {
            (1.0 + self.k) * t
        }
    }
}

fn archimedean_kappa(c: f64, n: f64, theta: f64) -> f64 {
    let m = 1.0 / n;
    let r = c * theta.powf(m);
    theta * (theta * theta + m * (m + 1.0)) / (r * (theta * theta + m * m).powf(1.5))
}

impl Shape {
    pub fn kind(&self) -> Kind {
        match self {
            Shape::Circle { .. } => Kind::Circle,
            Shape::Ellipse { .. } => Kind::Ellipse,
            Shape::Parabola { .. } => Kind::Parabola,
            Shape::Hyperbola { .. } => Kind::Hyperbola,
            Shape::Conic { .. } => Kind::Conic,
            Shape::Archimedean { .. } => Kind::Archimedean,
            Shape::Lituus { .. } => Kind::Lituus,
            Shape::HyperbolicSpiral { .. } => Kind::HyperbolicSpiral,
            Shape::ArchimedesSpiral { .. } => Kind::ArchimedesSpiral,
            Shape::FermatSpiral { .. } => Kind::FermatSpiral,
            Shape::LogSpiral { .. } => Kind::LogSpiral,
            Shape::Hypotrochoid { .. } => Kind::Hypotrochoid,
            Shape::Epitrochoid { .. } => Kind::Epitrochoid,
        }
    }

    /// The curvature parameters, in the order of [`Kind::params`].
    pub fn values(&self) -> Vec<f64> {
        match *self {
            Shape::Circle { radius_km } => vec![radius_km],
            Shape::Ellipse { a_km, b_km } | Shape::Hyperbola { a_km, b_km } => vec![a_km, b_km],
            Shape::Parabola { a_1_km } => vec![a_1_km],
            Shape::Conic { p_km, e } => vec![p_km, e],
            Shape::Archimedean { c_km, n } => vec![c_km, n],
            Shape::Lituus { c_km }
            | Shape::HyperbolicSpiral { c_km }
            | Shape::ArchimedesSpiral { c_km }
            | Shape::FermatSpiral { c_km } => vec![c_km],
            Shape::LogSpiral { b, .. } => vec![b],
            Shape::Hypotrochoid { a_km, b_km, h_km } | Shape::Epitrochoid { a_km, b_km, h_km } => {
                vec![a_km, b_km, h_km]
            }
        }
    }

    /// (c, n) of the Archimedean spirals.
    fn archimedean(&self) -> Option<(f64, f64)> {
        match *self {
            Shape::Archimedean { c_km, n } => Some((c_km, n)),
            Shape::Lituus { c_km } => Some((c_km, -2.0)),
            Shape::HyperbolicSpiral { c_km } => Some((c_km, -1.0)),
            Shape::ArchimedesSpiral { c_km } => Some((c_km, 1.0)),
            Shape::FermatSpiral { c_km } => Some((c_km, 2.0)),
            _ => None,
        }
    }

    fn trochoid(&self) -> Option<Trochoid> {
        match *self {
            Shape::Hypotrochoid { a_km, b_km, h_km } => Some(Trochoid {
                big_a: a_km - b_km,
                big_h: h_km,
                k: (a_km - b_km) / b_km,
                epi: false,
            }),
            Shape::Epitrochoid { a_km, b_km, h_km } => Some(Trochoid {
                big_a: a_km + b_km,
                big_h: h_km,
                k: (a_km + b_km) / b_km,
                epi: true,
            }),
            _ => None,
        }
    }

    /// Checks every parameter against its range; the message names the parameter, its value
    /// and what was expected.
    pub fn validate(&self) -> Result<(), String> {
        let bad = |name: &str, v: f64, want: &str| Err(format!("{name} = {v}: expected {want}"));
        for (p, v) in self.kind().params().iter().zip(self.values()) {
            if !v.is_finite() {
                return bad(p.name, v, "a finite number");
            }
        }
        match *self {
            Shape::Circle { radius_km } if radius_km <= 0.0 => bad("radius_km", radius_km, "> 0"),
            Shape::Ellipse { a_km, b_km } if !(b_km > 0.0 && a_km >= b_km) => {
                bad("b_km", b_km, "0 < b_km <= a_km")
            }
            Shape::Hyperbola { a_km, b_km } if !(a_km > 0.0 && b_km > 0.0) => {
                bad("a_km, b_km", a_km.min(b_km), "> 0")
            }
            Shape::Parabola { a_1_km } if a_1_km <= 0.0 => bad("a_1_km", a_1_km, "> 0"),
            Shape::Conic { p_km, .. } if p_km <= 0.0 => bad("p_km", p_km, "> 0"),
            Shape::Conic { e, .. } if e < 0.0 => bad("e", e, ">= 0"),
            Shape::LogSpiral { c_km, .. } if !(c_km > 0.0 && c_km.is_finite()) => {
                bad("c_km", c_km, "> 0")
            }
            Shape::Hypotrochoid { a_km, b_km, h_km }
                if !(b_km > 0.0 && a_km > b_km && h_km > 0.0) =>
            {
                bad("a_km, b_km, h_km", a_km, "a_km > b_km > 0 and h_km > 0")
            }
            Shape::Epitrochoid { a_km, b_km, h_km }
                if !(a_km > 0.0 && b_km > 0.0 && h_km > 0.0) =>
            {
                bad("a_km, b_km, h_km", a_km.min(b_km).min(h_km), "> 0")
            }
            _ => match self.archimedean() {
                Some((c, _)) if c <= 0.0 => bad("c_km", c, "> 0"),
                Some((_, n)) if n == 0.0 => bad("n", n, "!= 0"),
                _ => Ok(()),
            },
        }
    }

    /// The range of distances from the origin the curve covers (km; the upper end may be
    /// infinite).
    pub fn radius_range(&self) -> (f64, f64) {
        match *self {
            Shape::Circle { radius_km } => (radius_km, radius_km),
            Shape::Ellipse { a_km, b_km } => (b_km.min(a_km), a_km.max(b_km)),
            Shape::Parabola { .. } => (0.0, f64::INFINITY),
            Shape::Hyperbola { a_km, .. } => (a_km, f64::INFINITY),
            Shape::Conic { p_km, e } => (
                p_km / (1.0 + e),
                if e < 1.0 {
                    p_km / (1.0 - e)
                } else {
                    f64::INFINITY
                },
            ),
            Shape::LogSpiral { .. } => (0.0, f64::INFINITY),
            _ => match (self.archimedean(), self.trochoid()) {
                (Some(_), _) => (0.0, f64::INFINITY),
                (_, Some(tr)) => ((tr.big_a - tr.big_h).abs(), tr.big_a + tr.big_h),
                _ => (0.0, f64::INFINITY),
            },
        }
    }

    /// Curvature (1/km, counter-clockwise travel) at distance `r_km` from the origin; r is
    /// first brought into [`Self::radius_range`].
    pub fn kappa_at_radius(&self, r_km: f64) -> f64 {
        let (lo, hi) = self.radius_range();
        // max/min rather than clamp: never a panic, whatever the parameters.
        let r = r_km.max(lo).min(hi);
        match *self {
            Shape::Circle { radius_km } => 1.0 / radius_km,
            Shape::Ellipse { a_km: a, b_km: b } => {
                a * b / (a * a + b * b - r * r).max(f64::MIN_POSITIVE).powf(1.5)
            }
            Shape::Hyperbola { a_km: a, b_km: b } => -a * b / (r * r - a * a + b * b).powf(1.5),
            Shape::Parabola { a_1_km: a } => {
                let x2 = 2.0 * r * r / (1.0 + (1.0 + 4.0 * a * a * r * r).sqrt());
                2.0 * a / (1.0 + 4.0 * a * a * x2).powf(1.5)
            }
            Shape::Conic { p_km: p, e } => {
                let q = p / r;
                q.powi(3) / (p * (2.0 * q - 1.0 + e * e).max(f64::MIN_POSITIVE).powf(1.5))
            }
            Shape::LogSpiral { b, .. } => 1.0 / (r * (1.0 + b * b).sqrt()),
            _ => {
                if let Some((c, n)) = self.archimedean() {
                    archimedean_kappa(c, n, (r / c).powf(n))
                } else if let Some(tr) = self.trochoid() {
                    tr.sense() * tr.kappa_t(tr.cos_u(r))
                } else {
                    unreachable!("every shape is handled")
                }
            }
        }
    }

    /// The natural parameter's name and unit.
    pub fn parameter(&self) -> (&'static str, &'static str) {
        match self {
            Shape::Circle { .. } => ("s", "km"),
            Shape::Parabola { .. } => ("x", "km"),
            Shape::Conic { .. } => ("nu", "rad"),
            Shape::LogSpiral { .. } => ("theta", "rad"),
            _ if self.archimedean().is_some() => ("theta", "rad"),
            _ => ("t", "rad"),
        }
    }

    /// A range of the natural parameter that shows the curve (one revolution, or the part
    /// of an open curve within a few times its scale).
    pub fn parameter_range(&self) -> (f64, f64) {
        use std::f64::consts::PI;
        match *self {
            Shape::Circle { radius_km } => (0.0, 2.0 * PI * radius_km),
            Shape::Ellipse { .. } => (0.0, 2.0 * PI),
            Shape::Parabola { a_1_km } => (-2.0 / a_1_km, 2.0 / a_1_km),
            Shape::Hyperbola { .. } => (-2.0, 2.0),
            Shape::Conic { e, .. } => {
                if e < 1.0 {
                    (-PI, PI)
                } else {
                    let lim = (-1.0 / e).acos() * 0.95;
                    (-lim, lim)
                }
            }
            Shape::LogSpiral { .. } => (0.0, 4.0 * PI),
            _ => match self.trochoid() {
                // Closed after 2 pi b / gcd; show two turns of the generating circle.
                Some(_) => (0.0, 4.0 * PI),
                None => (0.05, 4.0 * PI),
            },
        }
    }

    /// Curvature (1/km, counter-clockwise travel) at the natural parameter `u`.
    pub fn kappa_at_parameter(&self, u: f64) -> f64 {
        match *self {
            Shape::Circle { radius_km } => 1.0 / radius_km,
            Shape::Ellipse { a_km: a, b_km: b } => {
                a * b / (a * a * u.sin().powi(2) + b * b * u.cos().powi(2)).powf(1.5)
            }
            Shape::Hyperbola { a_km: a, b_km: b } => {
                -a * b / (a * a * u.sinh().powi(2) + b * b * u.cosh().powi(2)).powf(1.5)
            }
            Shape::Parabola { a_1_km: a } => 2.0 * a / (1.0 + 4.0 * a * a * u * u).powf(1.5),
            Shape::Conic { p_km: p, e } => {
                let k = 1.0 + e * u.cos();
                k.powi(3) / (p * (1.0 + 2.0 * e * u.cos() + e * e).powf(1.5))
            }
            Shape::LogSpiral { b, c_km } => 1.0 / (c_km * (b * u).exp() * (1.0 + b * b).sqrt()),
            _ => {
                if let Some((c, n)) = self.archimedean() {
                    archimedean_kappa(c, n, u)
                } else if let Some(tr) = self.trochoid() {
                    tr.sense() * tr.kappa_t(tr.u_of_t(u).cos())
                } else {
                    unreachable!("every shape is handled")
                }
            }
        }
    }

    /// The point (x, y) of the canonical curve at the natural parameter `u` (km).
    pub fn point(&self, u: f64) -> (f64, f64) {
        match *self {
            Shape::Circle { radius_km: r } => (r * (u / r).cos(), r * (u / r).sin()),
            Shape::Ellipse { a_km: a, b_km: b } => (a * u.cos(), b * u.sin()),
            Shape::Hyperbola { a_km: a, b_km: b } => (a * u.cosh(), b * u.sinh()),
            Shape::Parabola { a_1_km: a } => (u, a * u * u),
            Shape::Conic { p_km: p, e } => {
                let r = p / (1.0 + e * u.cos());
                (r * u.cos(), r * u.sin())
            }
            Shape::LogSpiral { b, c_km } => {
                let r = c_km * (b * u).exp();
                (r * u.cos(), r * u.sin())
            }
            _ => {
                if let Some((c, n)) = self.archimedean() {
                    let r = c * u.powf(1.0 / n);
                    (r * u.cos(), r * u.sin())
                } else if let Some(tr) = self.trochoid() {
                    tr.point(u)
                } else {
                    unreachable!("every shape is handled")
                }
            }
        }
    }

    /// +1 when the curve is traversed counter-clockwise (as [`Self::kappa_at_parameter`]
    /// assumes) with the natural parameter increasing, -1 when with it decreasing.
    pub fn parameter_sense(&self) -> f64 {
        match self.trochoid() {
            Some(tr) => tr.sense(),
            None => 1.0,
        }
    }

    /// The hypotrochoid in its canonical representation. (A, H, k) and (H, A, 1/k) trace the
    /// same curve (the roles of the two rotating vectors swap), so a fit reports the one with
    /// k >= 1, i.e. a >= 2 b; other shapes are returned unchanged.
    pub fn canonical(&self) -> Shape {
        match *self {
            Shape::Hypotrochoid { a_km, b_km, h_km } => {
                let (big_a, k) = (a_km - b_km, (a_km - b_km) / b_km);
                if k >= 1.0 {
                    *self
                } else {
                    // A' = H, H' = A, k' = 1/k: b' = A'/k' = H k, a' = A' + b'.
                    let b2 = h_km * k;
                    Shape::Hypotrochoid {
                        a_km: h_km + b2,
                        b_km: b2,
                        h_km: big_a,
                    }
                }
            }
            Shape::Ellipse { a_km, b_km } if b_km > a_km => Shape::Ellipse {
                a_km: b_km,
                b_km: a_km,
            },
            _ => *self,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn examples() -> Vec<Shape> {
        vec![
            Shape::Circle { radius_km: 7000.0 },
            Shape::Ellipse {
                a_km: 9000.0,
                b_km: 6000.0,
            },
            Shape::Parabola { a_1_km: 1e-4 },
            Shape::Hyperbola {
                a_km: 7000.0,
                b_km: 4000.0,
            },
            Shape::Conic {
                p_km: 8000.0,
                e: 0.3,
            },
            Shape::Conic {
                p_km: 8000.0,
                e: 1.6,
            },
            Shape::Archimedean {
                c_km: 3000.0,
                n: 1.5,
            },
            Shape::Lituus { c_km: 8000.0 },
            Shape::HyperbolicSpiral { c_km: 20000.0 },
            Shape::ArchimedesSpiral { c_km: 2000.0 },
            Shape::FermatSpiral { c_km: 5000.0 },
            Shape::LogSpiral {
                b: 0.1,
                c_km: 6578.0,
            },
            Shape::Hypotrochoid {
                a_km: 20000.0,
                b_km: 8000.0,
                h_km: 20000.0,
            },
            Shape::Epitrochoid {
                a_km: 20000.0,
                b_km: 5000.0,
                h_km: 3000.0,
            },
        ]
    }

    /// Signed curvature of the canonical curve by central differences of `point`, for travel
    /// with the parameter increasing, times the parameter sense.
    fn numeric_kappa(s: &Shape, u: f64) -> f64 {
        let (u0, u1) = s.parameter_range();
        let h = 2e-5 * ((u1 - u0) / std::f64::consts::TAU).max(1.0);
        let p = |x: f64| s.point(x);
        let (x0, y0) = p(u - h);
        let (x1, y1) = p(u);
        let (x2, y2) = p(u + h);
        let (dx, dy) = ((x2 - x0) / (2.0 * h), (y2 - y0) / (2.0 * h));
        let (ddx, ddy) = (
            (x2 - 2.0 * x1 + x0) / (h * h),
            (y2 - 2.0 * y1 + y0) / (h * h),
        );
        s.parameter_sense() * (dx * ddy - dy * ddx) / (dx * dx + dy * dy).powf(1.5)
    }

    #[test]
    fn parameter_form_matches_the_geometry_of_the_points() {
        for s in examples() {
            s.validate().unwrap();
            let (u0, u1) = s.parameter_range();
            for i in 1..40 {
                let u = u0 + (u1 - u0) * i as f64 / 40.0;
                let (k, kn) = (s.kappa_at_parameter(u), numeric_kappa(&s, u));
                // Central differences at step h = 2e-5 of the parameter's scale: truncation ~(k h)^2 (k the
                // fastest harmonic, 5 here), rounding ~1e-16 |p| / h^2 against the second derivative.
                assert!(
                    (k - kn).abs() <= 1e-5 * k.abs().max(1e-3 / s.radius_range().0.max(1000.0)),
                    "{s:?} at u = {u}: {k} vs {kn}"
                );
            }
        }
    }

    #[test]
    fn state_form_equals_parameter_form_on_the_curve() {
        for s in examples() {
            let (u0, u1) = s.parameter_range();
            for i in 1..40 {
                let u = u0 + (u1 - u0) * i as f64 / 40.0;
                let (x, y) = s.point(u);
                let r = x.hypot(y);
                let (kp, kr) = (s.kappa_at_parameter(u), s.kappa_at_radius(r));
                // Both closed forms in f64: agreement to ~1e-12 relative, except where the
                // state form's cos u is ill-conditioned (|cos u| ~ 1), allowed 1e-7.
                assert!(
                    (kp - kr).abs() <= 1e-7 * kp.abs().max(1e-12),
                    "{s:?} at u = {u} (r = {r}): parameter {kp}, state {kr}"
                );
            }
        }
    }

    #[test]
    fn reference_values() {
        // THEORY section 4: circle 1/R; conic at periapsis rho = p; log spiral 1/(r sqrt(1+b^2)).
        let c = Shape::Circle { radius_km: 6578.0 };
        assert_eq!(c.kappa_at_radius(1.0), 1.0 / 6578.0);
        let conic = Shape::Conic {
            p_km: 6578.0 * 1.73,
            e: 0.73,
        };
        let k = conic.kappa_at_radius(6578.0);
        // Table 6, case 1: kappa_f = 1/(r (1+e)) exactly (closed forms in f64: 1e-15), which
        // the paper prints as 8.7879e-5 1/km (8.78739e-5: 6e-5 relative, its last digit).
        assert!((k * 6578.0 * 1.73 - 1.0).abs() < 1e-14, "{k}");
        assert!((k - 8.7879e-5).abs() < 1e-4 * k, "{k}");
        assert!((conic.kappa_at_parameter(0.0) - 1.0 / (6578.0 * 1.73)).abs() < 1e-18);
        let ls = Shape::LogSpiral {
            b: 0.1,
            c_km: 6578.0,
        };
        assert!((ls.kappa_at_radius(6578.0) - 1.5127e-4).abs() < 5e-9);
    }

    #[test]
    fn canonical_hypotrochoid_traces_the_same_curve() {
        // (A, H, k) = (12000, 20000, 1.5) against its swap (20000, 12000, 2/3).
        let s = Shape::Hypotrochoid {
            a_km: 50000.0,
            b_km: 30000.0,
            h_km: 12000.0,
        };
        let c = s.canonical();
        assert_eq!(
            c,
            Shape::Hypotrochoid {
                a_km: 20000.0,
                b_km: 8000.0,
                h_km: 20000.0
            }
        );
        for r in [9000.0, 15000.0, 25000.0, 31000.0] {
            let (a, b) = (s.kappa_at_radius(r), c.kappa_at_radius(r));
            assert!((a - b).abs() < 1e-12 * a.abs(), "{r}: {a} vs {b}");
        }
        assert_eq!(s.radius_range(), c.radius_range());
    }

    #[test]
    fn validation_names_the_parameter() {
        let e = Shape::Ellipse {
            a_km: 1.0,
            b_km: 2.0,
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("b_km = 2"), "{e}");
        let e = Shape::Archimedean { c_km: 1.0, n: 0.0 }
            .validate()
            .unwrap_err();
        assert!(e.contains("n = 0"), "{e}");
        assert!(
            Shape::Conic {
                p_km: 1.0,
                e: f64::NAN
            }
            .validate()
            .is_err()
        );
    }
}
