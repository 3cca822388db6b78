//! Force models and local frames: what "known" dynamics means when kappa subtracts gravity
//! from an observed trajectory, and what the simulator integrates.
//!
//! Every model implements [`ForceModel`]: the acceleration (km/s^2) at an epoch, position
//! (km) and velocity (km/s) in an inertial, Earth-centred frame (GCRF ~ EME2000), and
//! optionally its partial derivatives (the reference-orbit fit needs them; the default is a
//! central finite difference). A [`Dynamics`] is a sum of models.
//!
//! Models: [`gravity::TwoBody`], [`gravity::Zonal`] (J2..Jn), [`gravity::Field`] (EGM2008 to
//! degree and order 8, JGM-3 to 70, or a [`GravityField`] read from a GMAT `.cof` or ICGEM
//! `.gfc` file, evaluated in the Earth-fixed frame), [`bodies::ThirdBody`] (Sun, Moon,
//! analytical ephemerides), [`nongrav::Srp`] (cannonball with conical or cylindrical shadow),
//! [`nongrav::Drag`] (exponential atmosphere rotating with the Earth), [`nongrav::Thrust`]
//! (constant or piecewise, RTN or VNC, with mass flow) and [`nongrav::ConstantAccel`].

pub mod along_path;
pub mod auto;
pub mod bodies;
pub mod field_file;
pub mod gravity;
pub mod kepler;
pub mod local;
pub mod magnetic;
pub mod nongrav;
pub mod propagate;
pub mod special;
pub mod tides;

use hifitime::Epoch;
use nalgebra::{Matrix3, Vector3};
use std::sync::Arc;

pub use auto::{ModelChoice, Regime};
pub use field_file::GravityField;
pub use propagate::{IntegrationError, IntegratorSettings};

/// Earth's gravitational parameter, km^3/s^2 (EGM2008: 3.986004415e14 m^3/s^2; Pavlis et al.
/// 2012). The same value is used by every Earth model so that the field is consistent.
pub const MU_EARTH: f64 = 398_600.441_5;
/// Earth's equatorial radius of EGM2008, km (6378136.3 m).
pub const R_EARTH: f64 = 6_378.136_3;
/// Sun's gravitational parameter, km^3/s^2 (IAU 2015 nominal / DE440: 1.32712440041e20 m^3/s^2).
pub const MU_SUN: f64 = 1.327_124_400_41e11;
/// Moon's gravitational parameter, km^3/s^2 (DE440: 4902.800118 km^3/s^2).
pub const MU_MOON: f64 = 4_902.800_118;
/// Astronomical unit, km (IAU 2012 Resolution B2).
pub const AU_KM: f64 = 149_597_870.7;
/// Solar radiation pressure at 1 AU on an absorbing surface, N/m^2 (solar constant
/// 1361 W/m^2 / c; Kopp & Lean 2011).
pub const SOLAR_PRESSURE_1AU: f64 = 4.56e-6;
/// Standard gravity for Isp, m/s^2 (CGPM 1901).
pub const G0: f64 = 9.806_65;
/// Sun radius, km (IAU 2015 nominal).
pub const R_SUN: f64 = 695_700.0;

/// Where and when a force is evaluated.
#[derive(Debug, Clone, Copy)]
pub struct StateContext {
    /// Absolute epoch.
    pub epoch: Epoch,
    /// Seconds from the start of the run (the integrator's variable).
    pub t_s: f64,
    /// Position, km, inertial Earth-centred.
    pub r: Vector3<f64>,
    /// Velocity, km/s.
    pub v: Vector3<f64>,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Arc length flown since the start of the run, km (integrated with the state; 0 where
    /// the context is not an integrator's).
    pub arc_km: f64,
    /// Angle swept by the position vector since the start, rad: the integral of
    /// |r x v| / |r|^2 (the polar angle of planar motion; 0 outside an integrator).
    pub angle_rad: f64,
}

impl StateContext {
    /// The context of an integrator state `y` = (r, v, ...) at `t_s` seconds from `epoch`
    /// (nanosecond-rounded), with the given mass. Its epoch is that instant in `epoch`'s
    /// counting scale (TAI for a UTC `epoch`, [`crate::time::add_ns_counting`]): every model
    /// reads the instant, and one in a counting scale costs no leap-second lookups. A state of 9 components carries the arc
    /// length and the swept angle in `y[7]` and `y[8]` (see [`crate::simulate::State9`]).
    pub fn from_state(epoch: Epoch, t_s: f64, y: &[f64], mass_kg: f64) -> StateContext {
        let (arc_km, angle_rad) = if y.len() >= 9 {
            (y[7], y[8])
        } else {
            (0.0, 0.0)
        };
        StateContext {
            epoch: crate::time::add_ns_counting(epoch, (t_s * 1e9).round() as i64),
            t_s,
            r: Vector3::new(y[0], y[1], y[2]),
            v: Vector3::new(y[3], y[4], y[5]),
            mass_kg,
            arc_km,
            angle_rad,
        }
    }
}

/// A force model. Accelerations are km/s^2 in the inertial Earth-centred frame.
pub trait ForceModel: Send + Sync {
    /// A short name for reports (`two-body`, `zonal:6`, `sun`, ...).
    fn name(&self) -> String;

    /// The acceleration.
    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64>;

    /// Mass flow, kg/s (negative when mass is expelled). Default 0.
    fn mass_rate(&self, _ctx: &StateContext) -> f64 {
        0.0
    }

    /// Partial derivatives (d a / d r, d a / d v). The default is a central difference with
    /// steps of 1e-3 km and 1e-6 km/s, accurate to ~1e-6 relative for the smooth models.
    fn partials(&self, ctx: &StateContext) -> (Matrix3<f64>, Matrix3<f64>) {
        let mut dr = Matrix3::zeros();
        let mut dv = Matrix3::zeros();
        for k in 0..3 {
            let (hr, hv) = (1e-3, 1e-6);
            let mut p = *ctx;
            let mut m = *ctx;
            p.r[k] += hr;
            m.r[k] -= hr;
            dr.set_column(
                k,
                &((self.acceleration(&p) - self.acceleration(&m)) / (2.0 * hr)),
            );
            let mut p = *ctx;
            let mut m = *ctx;
            p.v[k] += hv;
            m.v[k] -= hv;
            dv.set_column(
                k,
                &((self.acceleration(&p) - self.acceleration(&m)) / (2.0 * hv)),
            );
        }
        (dr, dv)
    }

    /// Times (s from the run start) where the force is discontinuous (burn edges); the
    /// integrator stops exactly there.
    fn breakpoints(&self) -> Vec<f64> {
        Vec::new()
    }

    /// The model along a known path ([`along_path`]): a cheaper equal within its stated
    /// accuracy, or `None` (the default) to keep this one.
    fn along_path(&self, _path: &along_path::Path) -> Option<Arc<dyn ForceModel>> {
        None
    }

    /// Functions of the state whose signs change where the force is discontinuous (or has a
    /// kink) in a state-dependent way: shadow boundaries. Empty when there are none.
    fn switching_functions(&self, _ctx: &StateContext) -> Vec<f64> {
        Vec::new()
    }
}

/// The partials of an acceleration `a(r)` that does not depend on the velocity: d a / d r by
/// the central differences of [`ForceModel::partials`]'s default (steps 1e-3 km, the same
/// numbers bit for bit), d a / d v = 0 (which the default's velocity differences give
/// exactly), from 6 evaluations instead of 12. A model whose evaluation has an expensive
/// part that depends on the epoch only (the Earth rotation, a body's ephemeris) does it once
/// and passes the rest as `a`.
pub(crate) fn position_partials(
    r: &Vector3<f64>,
    a: impl Fn(&Vector3<f64>) -> Vector3<f64>,
) -> (Matrix3<f64>, Matrix3<f64>) {
    let mut dr = Matrix3::zeros();
    let hr = 1e-3;
    for k in 0..3 {
        let (mut p, mut m) = (*r, *r);
        p[k] += hr;
        m[k] -= hr;
        dr.set_column(k, &((a(&p) - a(&m)) / (2.0 * hr)));
    }
    (dr, Matrix3::zeros())
}

/// A sum of force models.
#[derive(Clone, Default)]
pub struct Dynamics {
    /// Shared, so that a copy of the dynamics (a control law's, a phase's) costs a few
    /// reference counts, not a rebuild.
    pub models: Vec<Arc<dyn ForceModel>>,
}

impl Dynamics {
    /// A sum of the given models.
    pub fn new(models: Vec<Box<dyn ForceModel>>) -> Dynamics {
        Dynamics {
            models: models.into_iter().map(Arc::from).collect(),
        }
    }

    /// A sum of shared models.
    pub fn from_shared(models: Vec<Arc<dyn ForceModel>>) -> Dynamics {
        Dynamics { models }
    }

    /// This sum and `other`'s models.
    pub fn with(mut self, other: &Dynamics) -> Dynamics {
        self.models.extend(other.models.iter().cloned());
        self
    }

    /// The same sum with each model replaced by its cheaper equal along `path`, where it has
    /// one ([`ForceModel::along_path`]: a high-degree field, the Sun, the Moon).
    pub fn along_path(&self, path: &along_path::Path) -> Dynamics {
        Dynamics {
            models: self
                .models
                .iter()
                .map(|m| m.along_path(path).unwrap_or_else(|| m.clone()))
                .collect(),
        }
    }

    /// Total acceleration.
    pub fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        self.models.iter().map(|m| m.acceleration(ctx)).sum()
    }

    /// Total partial derivatives (d a / d r, d a / d v): the sum of the models' own.
    pub fn partials(&self, ctx: &StateContext) -> (Matrix3<f64>, Matrix3<f64>) {
        let (mut gr, mut gv) = (Matrix3::zeros(), Matrix3::zeros());
        for m in &self.models {
            let (r, v) = m.partials(ctx);
            gr += r;
            gv += v;
        }
        (gr, gv)
    }

    /// Total mass flow.
    pub fn mass_rate(&self, ctx: &StateContext) -> f64 {
        self.models.iter().map(|m| m.mass_rate(ctx)).sum()
    }

    /// Names of the models, joined by commas.
    pub fn name(&self) -> String {
        self.models
            .iter()
            .map(|m| m.name())
            .collect::<Vec<_>>()
            .join(",")
    }

    /// All breakpoints, sorted.
    pub fn breakpoints(&self) -> Vec<f64> {
        let mut b: Vec<f64> = self.models.iter().flat_map(|m| m.breakpoints()).collect();
        b.sort_by(f64::total_cmp);
        b.dedup();
        b
    }

    /// All the models' switching functions, in a fixed order.
    pub fn switching_functions(&self, ctx: &StateContext) -> Vec<f64> {
        self.models
            .iter()
            .flat_map(|m| m.switching_functions(ctx))
            .collect()
    }
}

/// Errors of a model specification (`--model` text or a scenario's model list).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "model `{text}`: {reason}; known: two-body, j2, zonal:N (2..6), field:N (2..70, or up to the degree of the gravity file in use), sun, moon, tides (the solid Earth tide of the Sun and the Moon)"
)]
pub struct ModelSpecError {
    pub text: String,
    pub reason: String,
}

/// The force a model-list entry stands for, for the overlap check: the Earth's field beyond
/// two-body, or a third body. `None` for two-body and for names the parser refuses anyway.
fn model_term(raw: &str) -> Option<&'static str> {
    let lower = raw.to_ascii_lowercase();
    let name = lower.split_once(':').map_or(lower.as_str(), |(n, _)| n);
    match name {
        "j2" | "zonal" | "field" => Some("Earth's gravity field beyond two-body"),
        "sun" => Some("Sun's attraction"),
        "moon" => Some("Moon's attraction"),
        "tides" => Some("solid Earth tide"),
        _ => None,
    }
}

/// Refuses two model lists that name one force (a scenario's `known` and a `[[hidden]]`
/// gravity term): the force would be counted twice.
pub fn check_disjoint_models(first: &str, second: &str) -> Result<(), ModelSpecError> {
    let items = |s: &str| -> Vec<String> {
        s.split(',')
            .map(str::trim)
            .filter(|x| !x.is_empty())
            .map(String::from)
            .collect()
    };
    for a in items(first) {
        for b in items(second) {
            if let (Some(ta), Some(tb)) = (model_term(&a), model_term(&b))
                && ta == tb
            {
                return Err(ModelSpecError {
                    text: b.clone(),
                    reason: format!(
                        "`{b}` and `{a}` (in the other list) both hold the {ta}: name each force once"
                    ),
                });
            }
        }
    }
    Ok(())
}

/// Parses a known-model list such as `two-body`, `j2`, `zonal:6,sun,moon`, `field:8,sun,moon`
/// with kappa's built-in fields ([`parse_gravity_models_with`] without a field).
pub fn parse_gravity_models(spec: &str) -> Result<Vec<Box<dyn ForceModel>>, ModelSpecError> {
    parse_gravity_models_with(spec, None)
}

/// Parses a known-model list. Two-body ([`MU_EARTH`]) is always included; `j2` means
/// `zonal:2`.
///
/// The Earth's field beyond two-body:
/// - without `field`: `j2` and `zonal:N` (2..=6) are the typed-in EGM2008 zonals; `field:N` is
///   the typed-in EGM2008 for N <= 8 (evaluated as in earlier versions, bit for bit) and the
///   built-in JGM-3 ([`GravityField::jgm3`]) for 8 < N <= 70;
/// - with `field` (a file, [`GravityField::read`]): `j2`, `zonal:N` and `field:N` all take
///   its coefficients, GM and R, with N up to its degree (`field:N` also up to
///   [`gravity::MAX_EVALUATED_DEGREE`]); a larger N is refused.
///
/// Each force enters once: the Earth's field beyond two-body is one of `j2`, `zonal:N`,
/// `field:N` (each holds J2), and `sun` and `moon` at most once each; a list that names a
/// force twice (`zonal:6,zonal:6`, `j2,zonal:6`, `sun,sun`) is refused, since it would count
/// that force twice. (`two-body` may be repeated: it is always there once.)
pub fn parse_gravity_models_with(
    spec: &str,
    field: Option<&GravityField>,
) -> Result<Vec<Box<dyn ForceModel>>, ModelSpecError> {
    let mut models: Vec<Box<dyn ForceModel>> = vec![Box::new(gravity::TwoBody { mu: MU_EARTH })];
    let mut seen: Vec<(&'static str, String)> = Vec::new();
    for raw in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        if let Some(term) = model_term(raw) {
            if let Some((_, first)) = seen.iter().find(|(t, _)| *t == term) {
                return Err(ModelSpecError {
                    text: raw.to_string(),
                    reason: format!(
                        "`{raw}` and `{first}` both hold the {term}: name each force once"
                    ),
                });
            }
            seen.push((term, raw.to_string()));
        }
        let lower = raw.to_ascii_lowercase();
        let err = |reason: &str| ModelSpecError {
            text: raw.to_string(),
            reason: reason.to_string(),
        };
        let (name, arg) = match lower.split_once(':') {
            Some((n, a)) => (n.to_string(), Some(a.to_string())),
            None => (lower.clone(), None),
        };
        let degree = |lo: usize, hi: usize, why: &str| -> Result<usize, ModelSpecError> {
            let a = arg
                .as_deref()
                .ok_or_else(|| err("needs a degree, e.g. zonal:6"))?;
            let n: usize = a
                .parse()
                .map_err(|_| err("the degree must be an integer"))?;
            if !(lo..=hi).contains(&n) {
                return Err(err(&format!("degree must be {lo}..{hi}{why}")));
            }
            Ok(n)
        };
        // "(the degree of JGM-3 in data/gravity/JGM3.cof)", for the refusals with a file.
        let of_file = |f: &GravityField, limit: usize| {
            if limit < f.degree() {
                format!(
                    " (kappa evaluates fields to degree {limit}; {} in {} has {})",
                    f.name(),
                    f.source().display(),
                    f.degree()
                )
            } else {
                format!(" (the degree of {} in {})", f.name(), f.source().display())
            }
        };
        match (name.as_str(), field) {
            ("two-body" | "twobody" | "kepler", _) => {}
            ("j2", None) => models.push(Box::new(gravity::Zonal::new(2))),
            ("j2", Some(f)) => models.push(Box::new(gravity::Zonal::from_field(f, 2))),
            ("zonal", None) => models.push(Box::new(gravity::Zonal::new(degree(2, 6, "")?))),
            ("zonal", Some(f)) => {
                let n = degree(2, f.degree(), &of_file(f, f.degree()))?;
                models.push(Box::new(gravity::Zonal::from_field(f, n)));
            }
            ("field", None) => {
                let jgm3 = GravityField::jgm3();
                let why = " (2..8: EGM2008 as typed in; 9..70: the built-in JGM-3)";
                let n = degree(2, jgm3.degree(), why)?;
                if n <= gravity::MAX_DEGREE {
                    models.push(Box::new(gravity::Field::new(n)));
                } else {
                    models.push(Box::new(gravity::Field::from_field(jgm3, n)));
                }
            }
            ("field", Some(f)) => {
                let hi = f.degree().min(gravity::MAX_EVALUATED_DEGREE);
                let n = degree(2, hi, &of_file(f, hi))?;
                models.push(Box::new(gravity::Field::from_field(f, n)));
            }
            ("sun", _) => models.push(Box::new(bodies::ThirdBody::sun())),
            ("moon", _) => models.push(Box::new(bodies::ThirdBody::moon())),
            ("tides", _) => models.push(Box::new(tides::SolidTides)),
            _ => return Err(err("unknown model")),
        }
    }
    Ok(models)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A model seen through its acceleration only: the trait's default partials.
    struct DefaultPartials<'a>(&'a dyn ForceModel);

    impl ForceModel for DefaultPartials<'_> {
        fn name(&self) -> String {
            self.0.name()
        }
        fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
            self.0.acceleration(ctx)
        }
    }

    #[test]
    fn position_only_partials_are_the_defaults_bit_for_bit() {
        // The field and zonal partials skip the velocity differences (exactly zero) and do
        // the epoch's rotation once: the same numbers as before. The third bodies' (and
        // J2's) are in closed form: the defaults' differences agree to 1e-4 of the gradient
        // (the Sun's tidal gradient, 4e-14 /s^2, is a difference of accelerations of 6e-6
        // km/s^2 whose rounding leaves the differences 1.5e-5 off).
        let models: Vec<Box<dyn ForceModel>> = vec![
            Box::new(gravity::Zonal::new(6)),
            Box::new(gravity::Field::new(8)),
            Box::new(gravity::Field::from_field(GravityField::jgm3(), 40)),
            Box::new(bodies::ThirdBody::sun()),
            Box::new(bodies::ThirdBody::moon()),
        ];
        let epoch = Epoch::from_gregorian_utc_at_midnight(2024, 3, 1);
        for (k, r) in [
            Vector3::new(6778.0, 10.0, -20.0),
            Vector3::new(-3000.0, 5000.0, 4000.0),
            Vector3::new(20_000.0, 10_000.0, 15_000.0),
        ]
        .into_iter()
        .enumerate()
        {
            let ctx = StateContext {
                epoch: crate::time::add_ns(epoch, k as i64 * 5_000_000_000_000),
                t_s: 0.0,
                r,
                v: Vector3::new(1.0, 7.0, -0.5),
                mass_kg: 500.0,
                arc_km: 0.0,
                angle_rad: 0.0,
            };
            for m in &models {
                let fast = m.partials(&ctx);
                let default = DefaultPartials(m.as_ref()).partials(&ctx);
                if m.name() == "sun" || m.name() == "moon" {
                    let err = (fast.0 - default.0).norm() / fast.0.norm();
                    assert!(err < 1e-4, "{} at {r:?}: {err:e}", m.name());
                } else {
                    assert_eq!(fast, default, "{} at {r:?}", m.name());
                }
                assert_eq!(fast.1, Matrix3::zeros());
            }
        }
    }

    #[test]
    fn a_force_named_twice_is_refused() {
        for spec in [
            "zonal:6,zonal:6",
            "two-body,j2,zonal:6",
            "j2,j2",
            "field:8,zonal:4",
            "sun,moon,SUN",
            "moon, moon",
        ] {
            let e = parse_gravity_models(spec).err();
            assert!(
                e.as_ref()
                    .is_some_and(|e| e.reason.contains("name each force once")),
                "{spec}: {e:?}"
            );
        }
        for spec in [
            "two-body,two-body",
            "two-body,zonal:6,sun,moon",
            "field:8,sun",
        ] {
            assert!(parse_gravity_models(spec).is_ok(), "{spec}");
        }
        assert!(check_disjoint_models("zonal:6", "sun,moon").is_ok());
        assert!(check_disjoint_models("zonal:6,sun", "sun").is_err());
        assert!(check_disjoint_models("j2", "field:8").is_err());
    }
}
