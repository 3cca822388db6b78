//! `--model auto`: the known forces a careful analyst would subtract from an Earth orbit,
//! chosen from the orbit itself, or the model a file declares it was made with.
//!
//! ## The rules
//!
//! A file that declares its model (the `known` comment `kappa simulate` writes: `# comment
//! known two-body,zonal:6` in CSV, `COMMENT known ...` in OEM; see
//! [`Ephemeris::declared_model`]) is analysed against that model, so that a simulated fixture
//! means under `auto` what it meant when it was made. Otherwise, from the osculating orbit of
//! the arc's initial state ([`initial_state`]; two-body elements with [`super::MU_EARTH`]):
//!
//! | regime | condition                                        | model                     |
//! |--------|--------------------------------------------------|---------------------------|
//! | LEO    | perigee altitude < 2000 km                       | `field:40,sun,moon,tides` |
//! | GEO    | otherwise, period 23..=25 h and e < 0.1          | `field:8,sun,moon`        |
//! | MEO    | otherwise, period < 20 h (GNSS, ...)             | `field:12,sun,moon`       |
//! | other  | otherwise (HEO, 20-23 h or > 25 h, cislunar, unbound) | `field:12,sun,moon`  |
//!
//! Why these degrees: the terms of degree n of the field fall as (R/r)^(n+2). In LEO, Kaula's
//! rule (sigma_n ~ 1e-5/n^2 per coefficient) leaves ~2e-9 km/s^2 in degree 40 at 400 km and
//! ~1e-10 at 800 km, which is the size of the forces attribution looks for, so the field goes
//! to degree 40 (JGM-3, the built-in field, goes to 70). At 2000 km perigee the degree-13
//! terms are below 1e-12 km/s^2, at GNSS radii below 1e-17: degree 12 leaves nothing there.
//! At GEO, degree 8 is already far below the Sun's and Moon's perturbations and below SRP
//! (~1e-10 km/s^2). The Sun and Moon (1e-9 km/s^2 in LEO, 5e-9 at GNSS, 1e-8 at GEO) are
//! always known. In LEO the solid Earth tide they raise (`tides`, about 3e-10 km/s^2 at
//! 800 km, falling as r^-4: 1e-12 at GNSS radii) is known too: against a precise 800-km
//! orbit (Sentinel-3A's 9-day DORIS SP3) it takes the RMS of what is left outside
//! manoeuvres from (2.42, 1.07, 1.78)e-10 to (1.70, 0.81, 1.68)e-10 km/s^2 in RTN. Drag and SRP stay attribution candidates (drag only below 1500 km, as the
//! candidates always are): they are estimated when the data show them, not assumed.
//!
//! The choice is one per object: `kappa analyze` resolves it from the first arc of its
//! object and uses it for every arc, so that the arcs of one object share their model;
//! `kappa screen` resolves it per object of each candidate file.

use nalgebra::Vector3;
use serde::Serialize;

use super::{GravityField, ModelSpecError, R_EARTH, parse_gravity_models_with};
use crate::ephemeris::{Ephemeris, FrameKind};

/// The word that asks for the automatic choice.
pub const AUTO: &str = "auto";

/// The model of a LEO: perigee altitude below [`LEO_PERIGEE_ALTITUDE_KM`].
pub const LEO_MODEL: &str = "field:40,sun,moon,tides";
/// The model of a MEO (period below [`MEO_PERIOD_H`]) and of any other orbit the rules do not
/// name (HEO, cislunar, unbound).
pub const MEO_MODEL: &str = "field:12,sun,moon";
/// The model of a GEO: period within [`GEO_PERIOD_H`] and eccentricity below
/// [`GEO_ECCENTRICITY`].
pub const GEO_MODEL: &str = "field:8,sun,moon";
/// The model of the orbits no other rule names.
pub const OTHER_MODEL: &str = MEO_MODEL;

/// Perigee altitude below which an orbit is a LEO, km (above, drag is negligible and the
/// field's degrees above 12 are below 1e-12 km/s^2).
pub const LEO_PERIGEE_ALTITUDE_KM: f64 = 2000.0;
/// Period below which an orbit above the LEO perigee is a MEO, hours.
pub const MEO_PERIOD_H: f64 = 20.0;
/// The periods of a GEO, hours (the sidereal day is 23.934 h).
pub const GEO_PERIOD_H: (f64, f64) = (23.0, 25.0);
/// The eccentricity below which a 24-hour orbit is a GEO (above: an inclined, eccentric
/// geosynchronous orbit, treated as "other").
pub const GEO_ECCENTRICITY: f64 = 0.1;

/// Whether a model list asks for the automatic choice.
pub fn is_auto(spec: &str) -> bool {
    spec.trim().eq_ignore_ascii_case(AUTO)
}

/// The orbit class of the rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Regime {
    Leo,
    Meo,
    Geo,
    Other,
}

impl Regime {
    /// The name in messages.
    pub fn name(self) -> &'static str {
        match self {
            Regime::Leo => "LEO",
            Regime::Meo => "MEO",
            Regime::Geo => "GEO",
            Regime::Other => "other",
        }
    }

    /// The model list of the regime.
    pub fn model(self) -> &'static str {
        match self {
            Regime::Leo => LEO_MODEL,
            Regime::Meo => MEO_MODEL,
            Regime::Geo => GEO_MODEL,
            Regime::Other => OTHER_MODEL,
        }
    }
}

/// The osculating two-body orbit of a state, what the rules look at.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Orbit {
    /// Perigee radius minus [`R_EARTH`], km (p / (1 + e): also for unbound orbits).
    pub perigee_altitude_km: f64,
    /// The period, s; `None` for an unbound state.
    pub period_s: Option<f64>,
    pub eccentricity: f64,
}

impl Orbit {
    /// The osculating orbit of (r km, v km/s) about a body of parameter `mu` (km^3/s^2),
    /// inertial axes.
    pub fn of_state(r: &Vector3<f64>, v: &Vector3<f64>, mu: f64) -> Orbit {
        let h = r.cross(v);
        let e_vec = v.cross(&h) / mu - r / r.norm();
        let e = e_vec.norm();
        let p = h.norm_squared() / mu;
        Orbit {
            perigee_altitude_km: p / (1.0 + e) - R_EARTH,
            period_s: super::kepler::period_s(r, v, mu),
            eccentricity: e,
        }
    }

    /// The regime of the rules (module docs).
    pub fn regime(&self) -> Regime {
        let hours = self.period_s.map(|p| p / 3600.0);
        if self.perigee_altitude_km < LEO_PERIGEE_ALTITUDE_KM {
            Regime::Leo
        } else if hours.is_some_and(|h| (GEO_PERIOD_H.0..=GEO_PERIOD_H.1).contains(&h))
            && self.eccentricity < GEO_ECCENTRICITY
        {
            Regime::Geo
        } else if hours.is_some_and(|h| h < MEO_PERIOD_H) {
            Regime::Meo
        } else {
            Regime::Other
        }
    }

    /// The orbit in words: `perigee 412 km, period 1.54 h, e 0.0011`.
    pub fn describe(&self) -> String {
        format!(
            "perigee altitude {:.0} km, period {}, e {:.4}",
            self.perigee_altitude_km,
            self.period_s
                .map_or("none (unbound)".to_string(), |p| format!(
                    "{:.2} h",
                    p / 3600.0
                )),
            self.eccentricity
        )
    }
}

/// The model of a run and why: what `report.json` records as `settings.model_choice`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelChoice {
    /// The `--model` as given (`auto`, or a list).
    pub requested: String,
    /// The model list used (`--model` syntax).
    pub model: String,
    /// Why: `given`, `declared by the file`, or the regime and its numbers (`LEO: perigee
    /// altitude 412 km, ...`).
    pub reason: String,
    /// The regime of the rules, when they chose.
    pub regime: Option<Regime>,
    /// The osculating orbit of the initial state, when the arc is an Earth orbit in inertial
    /// axes (also when the model was given or declared, for the record).
    pub perigee_altitude_km: Option<f64>,
    pub period_s: Option<f64>,
    pub eccentricity: Option<f64>,
}

impl ModelChoice {
    /// The line the console shows: `model field:40,sun,moon,tides (auto: LEO: perigee ...)`.
    pub fn describe(&self) -> String {
        if self.requested == self.model {
            format!("model {} (given)", self.model)
        } else {
            format!("model {} ({}: {})", self.model, self.requested, self.reason)
        }
    }
}

/// The initial state of an arc: the first sample's position and velocity, or, when the file
/// has no velocities, the third sample's position with the derivative there of the Lagrange
/// polynomial through the first five samples (any spacing; relative error about
/// (omega h)^4 / 30: 1e-4 for the ISS at 240 s steps). `None` for fewer than two samples.
pub fn initial_state(e: &Ephemeris) -> Option<(Vector3<f64>, Vector3<f64>)> {
    if let Some(v) = e.velocities.as_ref().and_then(|v| v.first()) {
        return Some((*e.positions.first()?, *v));
    }
    let n = e.len().min(5);
    if n < 2 {
        return None;
    }
    let k = (n - 1) / 2;
    let t: Vec<f64> = (0..n).map(|i| e.t_s(i)).collect();
    let mut v = Vector3::zeros();
    for j in 0..n {
        // L_j'(t_k) of the Lagrange basis on t_0..t_{n-1}.
        let w = if j == k {
            (0..n)
                .filter(|&i| i != k)
                .map(|i| 1.0 / (t[k] - t[i]))
                .sum()
        } else {
            let mut w = 1.0 / (t[j] - t[k]);
            for i in (0..n).filter(|&i| i != j && i != k) {
                w *= (t[k] - t[i]) / (t[j] - t[i]);
            }
            w
        };
        v += w * e.positions[j];
    }
    Some((e.positions[k], v))
}

/// The orbit of an arc's initial state, when the arc is an Earth orbit in inertial axes (an
/// Earth-fixed, rotating or relative frame gives no orbit: its velocities are not inertial).
pub fn arc_orbit(e: &Ephemeris) -> Option<Orbit> {
    let inertial = matches!(e.frame.kind, FrameKind::Inertial | FrameKind::Unknown);
    if !e.is_earth_centred() || !inertial {
        return None;
    }
    let (r, v) = initial_state(e)?;
    let o = Orbit::of_state(&r, &v, super::MU_EARTH);
    o.perigee_altitude_km.is_finite().then_some(o)
}

/// Resolves `requested` (`auto` or a model list) for the object whose first arc is `arc`,
/// with the gravity field in use (`None`: the built-in fields).
///
/// A list is used as given. `auto` takes the model the arc's file declares when it has one,
/// else the rules' (module docs). Refused: a declared model the field in use cannot give (a
/// degree beyond it, a name `--model` does not know, such as `cr3bp`), and `auto` for an arc
/// that is not an Earth orbit in inertial axes (the rules are about Earth orbits). The
/// returned model is a list, never checked here for anything but the declared case: the
/// caller parses it as it parses any list.
pub fn resolve(
    requested: &str,
    arc: &Ephemeris,
    field: Option<&GravityField>,
) -> Result<ModelChoice, ModelSpecError> {
    let orbit = arc_orbit(arc);
    let choice = |model: &str, reason: String, regime: Option<Regime>| ModelChoice {
        requested: requested.trim().to_string(),
        model: model.to_string(),
        reason,
        regime,
        perigee_altitude_km: orbit.map(|o| o.perigee_altitude_km),
        period_s: orbit.and_then(|o| o.period_s),
        eccentricity: orbit.map(|o| o.eccentricity),
    };
    if !is_auto(requested) {
        return Ok(choice(requested.trim(), "given".into(), None));
    }
    if let Some(declared) = arc.declared_model() {
        return match parse_gravity_models_with(declared, field) {
            Ok(_) => Ok(choice(declared, "declared by the file".into(), None)),
            Err(e) => Err(ModelSpecError {
                text: AUTO.into(),
                reason: format!(
                    "{} declares the model `{declared}` (its `known` comment), which cannot be used: {}; pass --model (and --gravity for a field of its own)",
                    arc.object, e.reason
                ),
            }),
        };
    }
    let Some(o) = orbit else {
        return Err(ModelSpecError {
            text: AUTO.into(),
            reason: format!(
                "the rules choose the forces of an Earth orbit, and {} is in {} about {}; pass --model",
                arc.object, arc.frame.name, arc.center
            ),
        });
    };
    let regime = o.regime();
    Ok(choice(
        regime.model(),
        format!("{}: {}", regime.name(), o.describe()),
        Some(regime),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::MU_EARTH;

    /// A state at perigee of an orbit of perigee altitude `hp` km and eccentricity `e`.
    fn at_perigee(hp: f64, e: f64) -> (Vector3<f64>, Vector3<f64>) {
        let rp = R_EARTH + hp;
        let a = rp / (1.0 - e);
        let v = (MU_EARTH * (2.0 / rp - 1.0 / a)).sqrt();
        (
            Vector3::new(rp, 0.0, 0.0),
            Vector3::new(0.0, v * 0.8, v * 0.6),
        )
    }

    #[test]
    fn the_rules_name_leo_meo_geo_and_the_rest() {
        let geo_alt = (MU_EARTH * (86_164.1 / std::f64::consts::TAU).powi(2)).cbrt() - R_EARTH;
        for (hp, e, regime) in [
            (400.0, 0.001, Regime::Leo),
            (1336.0, 0.0, Regime::Leo),
            // Molniya: perigee in LEO, so the field to degree 40.
            (600.0, 0.74, Regime::Leo),
            (1999.0, 0.0, Regime::Leo),
            (2001.0, 0.0, Regime::Meo),
            (20_200.0, 0.01, Regime::Meo),
            (geo_alt, 0.0002, Regime::Geo),
            // A geosynchronous but eccentric orbit (a Tundra): other.
            ((geo_alt + R_EARTH) * 0.75 - R_EARTH, 0.25, Regime::Other),
            // 22 h, circular: neither MEO nor GEO.
            (33_500.0, 0.0, Regime::Other),
            // Cislunar and unbound.
            (300_000.0, 0.1, Regime::Other),
            (5000.0, 1.5, Regime::Other),
        ] {
            let (r, v) = at_perigee(hp, e);
            let o = Orbit::of_state(&r, &v, MU_EARTH);
            assert!(
                (o.perigee_altitude_km - hp).abs() < 1e-6 * (R_EARTH + hp),
                "{hp} {e}: {o:?}"
            );
            assert!((o.eccentricity - e).abs() < 1e-9, "{hp} {e}: {o:?}");
            assert_eq!(o.regime(), regime, "{hp} km, e {e}: {}", o.describe());
        }
        assert!(is_auto("auto") && is_auto(" AUTO ") && !is_auto("auto,sun"));
    }
}
