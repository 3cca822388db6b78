//! Thrust-feasibility screening: the closed form against the cone program, intervals, the
//! sail cone, the delta-V of shape-only candidates, the mass model.

mod common;

use common::assert_close;
use hifitime::{Epoch, TimeScale, TimeUnits};
use kappa::feasibility::capability::{AxisFrame, PerAxis, Sail};
use kappa::feasibility::{
    Candidate, CandidateKind, Capability, Cause, Demand, Method, ScreenSettings, complete, screen,
};
use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const MU: f64 = kappa::dynamics::MU_EARTH;

fn epoch0() -> Epoch {
    Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, TimeScale::UTC)
}

/// A circular equatorial orbit of radius `a`, sampled every `dt` s, demanding `u(k, r, v)`.
fn circular(
    n: usize,
    dt: f64,
    a: f64,
    u: impl Fn(usize, &Vector3<f64>, &Vector3<f64>) -> Vector3<f64>,
) -> Candidate {
    let w = (MU / a.powi(3)).sqrt();
    let samples = (0..n)
        .map(|k| {
            let t = k as f64 * dt;
            let (s, c) = (w * t).sin_cos();
            let r = Vector3::new(a * c, a * s, 0.0);
            let v = Vector3::new(-a * w * s, a * w * c, 0.0);
            Demand {
                t_s: t,
                epoch: epoch0() + t.seconds(),
                r,
                v,
                prescribed: complete(u(k, &r, &v)),
                sigma_km_s2: 0.0,
            }
        })
        .collect();
    Candidate {
        name: "synthetic".into(),
        kind: CandidateKind::Scenario,
        frame: "EME2000".into(),
        earth_inertial: true,
        samples,
    }
}

fn engine(thrust_n: f64, mass_kg: f64) -> Capability {
    Capability {
        max_thrust_n: thrust_n,
        mass_kg,
        isp_s: 3000.0,
        dv_budget_km_s: None,
        sail: None,
        tether: None,
        per_axis: None,
    }
}

fn settings(method: Method) -> ScreenSettings {
    ScreenSettings {
        method,
        ..Default::default()
    }
}

/// On random completely prescribed instances the closed form and the cone program agree
/// sample by sample: feasible exactly when |A^+ c| <= u_max (engine ball), or inside the
/// box, or inside the sail cone and ball. Instances whose ratio lies within 1e-4 of 1 are
/// excluded: the program tightens every limit by LIMIT_SAFETY = 1e-6 and clarabel's
/// tolerance is 1e-8 on the scaled problem, so only such a band could differ.
#[test]
fn closed_form_agrees_with_the_program_on_random_instances() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let caps = {
        let mut boxed = engine(0.2, 400.0);
        boxed.per_axis = Some(PerAxis {
            frame: AxisFrame::Rtn,
            max_n: [0.05, 0.15, 0.1],
        });
        let sail = Capability {
            max_thrust_n: 0.0,
            sail: Some(Sail {
                area_m2: 40_000.0,
                reflectivity: 0.9,
                cone_deg: 55.0,
            }),
            ..engine(0.0, 200.0)
        };
        vec![engine(0.2, 400.0), boxed, sail]
    };
    let mut compared = 0;
    for cap in &caps {
        for _trial in 0..6 {
            let scale: f64 = 5e-7 * rng.random_range(0.3..1.7);
            let dirs: Vec<Vector3<f64>> = (0..200)
                .map(|_| {
                    Vector3::new(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                    ) * scale
                })
                .collect();
            let c = circular(200, 30.0, 7000.0, |k, _, _| dirs[k]);
            let closed = screen(&c, cap, &settings(Method::ClosedForm)).unwrap();
            let cone = screen(&c, cap, &settings(Method::Cone)).unwrap_or_else(|e| {
                panic!("{cap:?}: {e}; closed-form ratio {}", closed.ratio[195])
            });
            assert_eq!(cone.method, Method::Cone);
            for k in 0..c.samples.len() {
                let r = closed.ratio[k];
                if (r - 1.0).abs() < 1e-4 {
                    continue;
                }
                let closed_ok = r <= 1.0;
                let cone_ok = cone.ratio[k] <= 1.0;
                assert_eq!(
                    closed_ok, cone_ok,
                    "sample {k}: closed-form ratio {r}, program ratio {}",
                    cone.ratio[k]
                );
                if r.is_finite() {
                    // The gauge program and the closed form give the same ratio (1e-6:
                    // clarabel's 1e-8 on the scaled problem, plus LIMIT_SAFETY).
                    assert_close(&format!("ratio at {k}"), r, cone.ratio[k], 0.0, 1e-5);
                } else {
                    assert!(cone.ratio[k].is_infinite());
                }
                compared += 1;
            }
        }
    }
    assert!(compared > 3000, "only {compared} samples compared");
}

/// A demand that exceeds the engine on two known stretches is infeasible on exactly those.
#[test]
fn infeasible_stretches_are_reported_with_their_intervals() {
    let cap = engine(0.1, 500.0); // 2e-7 km/s^2
    let c = circular(300, 10.0, 7000.0, |k, _, v| {
        let over = (50..80).contains(&k) || (200..=230).contains(&k);
        v.normalize() * if over { 3e-7 } else { 1e-7 }
    });
    for method in [Method::ClosedForm, Method::Cone] {
        let v = screen(&c, &cap, &settings(method)).unwrap();
        assert!(!v.feasible);
        let iv: Vec<(f64, f64, usize)> = v
            .infeasible_intervals
            .iter()
            .map(|i| (i.start_s, i.stop_s, i.samples))
            .collect();
        assert_eq!(
            iv,
            vec![(500.0, 790.0, 30), (2000.0, 2300.0, 31)],
            "{method:?}"
        );
        for i in &v.infeasible_intervals {
            assert_eq!(i.cause, Cause::Magnitude);
        }
        // The ratio at the worst sample: 3e-7 m / T with the mass after the control's own
        // delta-V (1e-7..3e-7 km/s^2 for < 3000 s, at most 0.6 m/s on c = 29.4 km/s).
        let worst = v.worst_ratio.unwrap();
        assert!(worst > 1.49 && worst <= 1.5, "worst ratio {worst}");
        assert!(v.margin.unwrap() < 0.0);
    }
}

/// A sail never thrusts sunward: a demand towards the Sun is infeasible whatever its size,
/// with an infinite ratio (direction), while the same demand away from the Sun is fine.
#[test]
fn the_sail_cone_rejects_sunward_demands() {
    let cap = Capability {
        max_thrust_n: 0.0,
        sail: Some(Sail {
            area_m2: 10_000.0,
            reflectivity: 0.9,
            cone_deg: 60.0,
        }),
        ..engine(0.0, 100.0)
    };
    let sun = kappa::dynamics::bodies::sun_position(epoch0());
    // A high orbit (GEO-like, 42164 km) over 1 h stays sunlit here.
    let toward = circular(20, 180.0, 42_164.0, |_, r, _| (sun - r).normalize() * 1e-9);
    let away = circular(20, 180.0, 42_164.0, |_, r, _| (r - sun).normalize() * 1e-9);
    for method in [Method::ClosedForm, Method::Cone] {
        let v = screen(&toward, &cap, &settings(method)).unwrap();
        assert!(!v.feasible, "{method:?}");
        assert_eq!(v.worst_ratio, None);
        assert_eq!(v.infeasible_intervals.len(), 1);
        assert_eq!(v.infeasible_intervals[0].cause, Cause::Direction);
        let ok = screen(&away, &cap, &settings(method)).unwrap();
        assert!(ok.feasible, "{method:?}: {:?}", ok.worst_ratio);
    }
}

/// The rocket equation: the same thrust limit becomes reachable as mass is spent. A demand
/// of exactly T/m(t) for the mass the demand itself leaves is feasible to the last sample,
/// while the same demand at the initial mass's limit plus 0.1 % fails at the start only.
#[test]
fn the_limit_grows_as_propellant_is_spent() {
    let cap = Capability {
        isp_s: 300.0,
        ..engine(1.0, 100.0)
    };
    let c_km_s = kappa::dynamics::G0 * 300.0 / 1000.0;
    // |u| = T / m(t) with m(t) = m0 - T t / c (constant thrust): the delta-V to t is
    // c ln(m0 / m(t)), so the closed form's mass equals this m(t) to the trapezoid error.
    let mdot = 1.0 / (c_km_s * 1000.0);
    let demand = |t: f64| 1.0 / (100.0 - mdot * t) / 1000.0 * (1.0 - 1e-6);
    let c = circular(2000, 10.0, 7000.0, |k, _, v| {
        v.normalize() * demand(k as f64 * 10.0)
    });
    let v = screen(&c, &cap, &settings(Method::ClosedForm)).unwrap();
    // Trapezoid error of the delta-V over 20000 s: below 1e-9 relative here.
    assert!(v.feasible, "worst {:?} at {}", v.worst_ratio, v.worst_t_s);
    let flat = circular(2000, 10.0, 7000.0, |_, _, v| v.normalize() * 1.001e-5);
    let f = screen(&flat, &cap, &settings(Method::ClosedForm)).unwrap();
    assert!(!f.feasible);
    assert_eq!(f.infeasible_intervals.len(), 1);
    assert_eq!(f.infeasible_intervals[0].start_s, 0.0);
    // 1.001e-5 * m(t) <= 1e-5 once 0.1 % of the mass is gone: after ~0.1 kg at 0.34 g/s.
    let stop = f.infeasible_intervals[0].stop_s;
    // m(t) = m0 exp(-a t / c) reaches m0 / 1.001 at t = c ln(1.001) / a (10 s sampling).
    let expected = c_km_s * 1.001_f64.ln() / 1.001e-5;
    assert_close("end of the infeasible stretch", expected, stop, 20.0, 0.0);
}
