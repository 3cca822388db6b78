//! The domain of every number of a scenario: finite, of the right sign, within range, and
//! outputs of a size that can be held. A value outside its domain is a located error, never
//! a run that integrates nonsense, hangs or exhausts memory. (The numbers of a control
//! scenario's constraints are checked by the control stage.)

use nalgebra::Vector3;

use super::{Hidden, Initial, Scenario, World};
use crate::input::{InputError, TomlSource};

/// The most output samples a scenario may ask for (`span_s / step_s + 1`): the trajectory,
/// the ephemeris and the truth take about 200 bytes a sample in memory, so 2 GB at this
/// bound.
pub const MAX_OUTPUT_SAMPLES: f64 = 1e7;

/// One number and its domain.
pub(crate) struct Check<'a> {
    pub key: &'a str,
    pub value: f64,
    pub ok: bool,
    pub expected: &'a str,
}

/// A value that must be finite and > 0.
pub(crate) fn positive<'a>(key: &'a str, value: f64) -> Check<'a> {
    Check {
        key,
        value,
        ok: value.is_finite() && value > 0.0,
        expected: "> 0 and finite",
    }
}

/// A value that must be finite and >= 0.
pub(crate) fn non_negative<'a>(key: &'a str, value: f64) -> Check<'a> {
    Check {
        key,
        value,
        ok: value.is_finite() && value >= 0.0,
        expected: ">= 0 and finite",
    }
}

/// A value that must be finite.
pub(crate) fn finite<'a>(key: &'a str, value: f64) -> Check<'a> {
    Check {
        key,
        value,
        ok: value.is_finite(),
        expected: "finite",
    }
}

/// The first failed check as a located error.
pub(crate) fn first_failure(src: &TomlSource, checks: &[Check]) -> Result<(), InputError> {
    match checks.iter().find(|c| !c.ok) {
        None => Ok(()),
        Some(c) => Err(src.error_at_key(
            c.key,
            &c.value.to_string(),
            format!("{} {}", c.key, c.expected),
        )),
    }
}

/// Checks the numbers of a scenario that the schema alone cannot (see the module docs).
pub(crate) fn numbers(scenario: &Scenario, src: &TomlSource) -> Result<(), InputError> {
    let s = scenario;
    let i = &s.integrator;
    let mut checks = vec![
        positive("span_s", s.span_s),
        positive("step_s", s.step_s),
        positive("mass_kg", s.mass_kg),
    ];
    // The integrator's own domain (rtol, atol, initial_step_s, max_step_s, max_steps), at
    // its place among the others.
    if let Err(e) = i.validate() {
        checks.push(Check {
            key: e.key,
            value: e.value,
            ok: false,
            expected: e.expected,
        });
    }
    let samples = (s.span_s / s.step_s).floor() + 1.0;
    checks.push(Check {
        key: "step_s",
        value: s.step_s,
        ok: samples <= MAX_OUTPUT_SAMPLES,
        expected: "giving at most 1e7 output samples over span_s (span_s / step_s + 1)",
    });
    match &s.initial {
        None => {}
        Some(Initial::Cartesian {
            position_km,
            velocity_km_s,
        }) => {
            for x in position_km {
                checks.push(finite("position_km", *x));
            }
            for x in velocity_km_s {
                checks.push(finite("velocity_km_s", *x));
            }
            checks.push(Check {
                key: "position_km",
                value: Vector3::from(*position_km).norm(),
                ok: Vector3::from(*position_km).norm() > 0.0 || s.world == World::Hill,
                expected: "away from the centre (|r| > 0)",
            });
        }
        Some(Initial::Normalised { position, velocity }) => {
            for x in position.iter().chain(velocity) {
                checks.push(finite("normalised", *x));
            }
        }
        Some(Initial::Keplerian(el)) => {
            for (key, v) in [
                ("i_deg", el.i_deg),
                ("raan_deg", el.raan_deg),
                ("argp_deg", el.argp_deg),
                ("nu_deg", el.nu_deg),
            ] {
                checks.push(finite(key, v));
            }
            checks.push(positive("a_km", el.a_km));
        }
    }
    first_failure(src, &checks)?;
    for h in &s.hidden {
        first_failure(src, &hidden_checks(h))?;
    }
    Ok(())
}

fn hidden_checks(h: &Hidden) -> Vec<Check<'static>> {
    match h {
        Hidden::Thrust { arcs } => arcs
            .iter()
            .flat_map(|a| {
                let d = Vector3::from(a.direction);
                vec![
                    finite("start_s", a.start_s),
                    finite("stop_s", a.stop_s),
                    non_negative("thrust_n", a.thrust_n),
                    Check {
                        key: "isp_s",
                        value: a.isp_s.unwrap_or(1.0),
                        ok: a.isp_s.is_none_or(|x| x > 0.0 && !x.is_nan()),
                        expected: "> 0 (or absent, or inf: no mass flow)",
                    },
                    Check {
                        key: "direction",
                        value: d.norm(),
                        ok: d.iter().all(|x| x.is_finite()) && d.norm() > 0.0,
                        expected: "finite and non-zero",
                    },
                ]
            })
            .collect(),
        Hidden::Srp(p) => vec![
            non_negative("cr", p.cr),
            non_negative("area_to_mass_m2_kg", p.area_to_mass_m2_kg),
        ],
        Hidden::Drag(d) => vec![
            non_negative("cd", d.cd),
            non_negative("area_to_mass_m2_kg", d.area_to_mass_m2_kg),
        ],
        Hidden::ConstantAccel(c) => {
            let mut v: Vec<Check> = c
                .accel_km_s2
                .iter()
                .map(|x| finite("accel_km_s2", *x))
                .collect();
            v.extend(c.start_s.map(|x| finite("start_s", x)));
            v.extend(c.stop_s.map(|x| finite("stop_s", x)));
            v
        }
        Hidden::Harmonic(h) => {
            let mut v = Vec::new();
            for k in &h.terms {
                v.push(Check {
                    key: "axis",
                    value: k.axis as f64,
                    ok: k.axis < 3,
                    expected: "0, 1 or 2",
                });
                v.push(finite("amplitude_km_s2", k.amplitude_km_s2));
                v.push(positive("period_s", k.period_s));
                v.push(finite("phase_deg", k.phase_deg));
            }
            v
        }
        Hidden::Sail(p) => {
            let mut v = vec![
                positive("area_m2", p.area_m2),
                Check {
                    key: "reflectivity",
                    value: p.reflectivity,
                    ok: (0.0..=1.0).contains(&p.reflectivity),
                    expected: "in [0, 1]",
                },
            ];
            if let crate::dynamics::nongrav::SailNormal::Cone { cone_deg } = p.normal {
                v.push(Check {
                    key: "cone_deg",
                    value: cone_deg,
                    ok: (-90.0..=90.0).contains(&cone_deg),
                    expected: "in [-90, 90] deg",
                });
            }
            v
        }
        Hidden::Cr3bpSail(c) => vec![finite("sun_angle_deg", c.sun_angle_deg)],
        Hidden::Tether(t) => vec![
            positive("length_m", t.length_m),
            finite("current_a", t.current_a),
        ],
        Hidden::Gravity { .. } => Vec::new(),
    }
}
