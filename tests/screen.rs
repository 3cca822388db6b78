//! Thrust-feasibility screening: the closed form against the cone program, intervals, the
//! sail cone, the delta-V of shape-only candidates, the mass model.

mod common;

use common::assert_close;
use hifitime::{Epoch, TimeScale, TimeUnits};
use kappa::feasibility::{AxisFrame, PerAxis, Sail};
use kappa::feasibility::{
    Candidate, CandidateKind, Capability, Cause, Demand, Method, ScreenSettings, complete, screen,
};
use kappa::numeric::Tolerance;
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
        origin_stated: true,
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
                    assert_close(
                        &format!("ratio at {k}"),
                        r,
                        cone.ratio[k],
                        Tolerance::new(0.0, 1e-5),
                    );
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
    assert_close(
        "end of the infeasible stretch",
        expected,
        stop,
        Tolerance::new(20.0, 0.0),
    );
}

/// A scenario text: a logarithmic spiral of parameter b from a circular equatorial orbit at
/// 7000 km entered at the local circular speed with its flight-path angle atan(b).
fn log_spiral_scenario(b: f64, span_s: f64, shape_only: bool) -> String {
    let r = 7000.0_f64;
    let s = (MU / r).sqrt();
    let g = b.atan();
    let constraint = if shape_only {
        format!("type = \"curvature\"\nlog_spiral_b = {b:e}")
    } else {
        format!("type = \"log-spiral\"\nb = {b:e}")
    };
    format!(
        "name = \"spiral\"\nepoch = \"2024-03-01T00:00:00 UTC\"\nspan_s = {span_s}\nstep_s = 60.0\nmass_kg = 500.0\nknown = \"\"\n\n[initial.cartesian]\nposition_km = [{r}, 0.0, 0.0]\nvelocity_km_s = [{}, {}, 0.0]\n\n[[constraint]]\n{constraint}\n",
        s * g.sin(),
        s * g.cos()
    )
}

fn scenario_candidate(text: &str) -> Candidate {
    let path = std::path::Path::new("spiral.toml");
    let run = kappa::control::run_controlled(path, text).unwrap();
    Candidate::from_controlled("spiral", &run, &Default::default()).unwrap()
}

/// A family of LEO log spirals under a fixed thrust: the required along-track acceleration
/// at the start is about mu b / (2 r^2), so feasibility ends at b* = 2 r^2 T / (m mu)
/// (4.92e-5 for 0.1 N on 500 kg at 7000 km). Over one orbit the radius grows by
/// ~b 2 pi r (2 km at b*), lowering the need, and the mass falls: the start decides.
#[test]
fn log_spiral_family_feasibility_ends_at_the_closed_form_estimate() {
    let cap = engine(0.1, 500.0);
    let b_star = 2.0 * 7000.0_f64.powi(2) * (0.1 / 500.0 / 1000.0) / MU;
    let mut verdicts = Vec::new();
    for f in [0.5, 0.8, 0.95, 0.99, 1.01, 1.05, 1.2, 2.0] {
        let c = scenario_candidate(&log_spiral_scenario(f * b_star, 6000.0, false));
        let v = screen(&c, &cap, &settings(Method::Auto)).unwrap();
        // The estimate holds to O(b^2) and to the (tiny) radial part of the control.
        assert_close(
            &format!("worst ratio at b = {f} b*"),
            f,
            v.worst_ratio.unwrap(),
            Tolerance::new(0.0, 2e-3),
        );
        verdicts.push((f, v.feasible));
    }
    for (f, ok) in verdicts {
        assert_eq!(ok, f < 1.0, "b = {f} b*");
    }
}

/// Shape only (the curvature rows, speed free) needs no more delta-V than the full
/// log-spiral constraint set's minimum-norm control along the same states, in the closed
/// form and in the cone program.
#[test]
fn shape_only_needs_no_more_delta_v_than_the_full_set() {
    let b = 3e-5;
    let text = log_spiral_scenario(b, 6000.0, false);
    let run = kappa::control::run_controlled(std::path::Path::new("s.toml"), &text).unwrap();
    let full = Candidate::from_controlled("full", &run, &Default::default()).unwrap();
    // The same states with only the curvature rows.
    let mut shape = full.clone();
    for (k, s) in shape.samples.iter_mut().enumerate() {
        let (r, v) = (run.ephemeris.positions[k], s.v);
        let normal = Vector3::z();
        let kappa = 1.0 / (r.norm() * (1.0 + b * b).sqrt());
        let mut rows = kappa::fundamental::constraints::curvature_with_binormal(&v, kappa, &normal);
        let a = run.natural[k];
        for (row, rhs) in rows.a.iter().zip(rows.b.iter_mut()) {
            *rhs -= (row * a)[(0, 0)];
        }
        // The terms of c are |v|^3 kappa and |v| |a| (per unit row): rounding is 1e-16 of them.
        let scale = v.norm().powi(3) * kappa / v.norm() + a.norm();
        s.prescribed = kappa::feasibility::prescribe(&rows, scale, &Default::default()).unwrap();
        assert_eq!(s.prescribed.rank, 2);
    }
    let mut cap = engine(0.1, 500.0);
    cap.per_axis = Some(PerAxis {
        frame: AxisFrame::Rtn,
        max_n: [0.1, 0.1, 0.1],
    });
    let dv_full = screen(&full, &cap, &settings(Method::Cone))
        .unwrap()
        .delta_v_km_s;
    let dv_shape = screen(&shape, &cap, &settings(Method::Cone))
        .unwrap()
        .delta_v_km_s;
    let dv_shape_closed = screen(&shape, &engine(0.1, 500.0), &settings(Method::ClosedForm))
        .unwrap()
        .delta_v_km_s;
    assert!(dv_full > 0.0);
    // 1e-6 relative: the program's tolerance on |u_e| (LIMIT_SAFETY and clarabel's 1e-8).
    assert!(
        dv_shape <= dv_full * (1.0 + 1e-6),
        "shape {dv_shape} full {dv_full}"
    );
    assert!(dv_shape_closed <= dv_full * (1.0 + 1e-12));
    // Freeing the speed removes the along-track part: far less delta-V.
    assert!(dv_shape < 0.5 * dv_full, "shape {dv_shape} full {dv_full}");
}

/// The paper's ED-tether transfer (Table 7: 700 -> 1700 km log spiral, b = 3.17e-4, plane
/// held, 5 days) against 3 km of tether at 1 A on 300 kg: infeasible over the whole arc.
/// The plane hold and the spiral need force along the field, which a tether cannot give,
/// and even ignoring direction the demand is several times I L |B| / m.
#[test]
fn the_paper_tether_case_is_infeasible_by_direction_and_magnitude() {
    let path = std::path::Path::new("fixtures/paper/ed-tether-spiral.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let run = kappa::control::run_controlled(path, &text).unwrap();
    let c = Candidate::from_controlled("ed-tether", &run, &Default::default()).unwrap();
    let cap =
        Capability::from_file(std::path::Path::new("fixtures/capability/ed-tether.toml")).unwrap();
    let v = screen(&c, &cap, &settings(Method::Auto)).unwrap();
    assert!(!v.feasible);
    assert_eq!(v.infeasible_intervals.len(), 1);
    assert_eq!(v.infeasible_intervals[0].cause, Cause::Direction);
    assert_eq!(v.infeasible_intervals[0].samples, c.samples.len());
    // mu b / (2 r^2) at 7078 km is 1.26e-6 km/s^2; I L |B| / m is 2.3e-7 to 4.6e-7 there
    // (|B| 23-46 uT): a ratio of 2.7 to 5.5 at the start, more as the field weakens (r^-3)
    // faster than the need (r^-2).
    assert!(
        v.magnitude_ratio > 2.7,
        "magnitude ratio {}",
        v.magnitude_ratio
    );
}

/// A delta-V budget spent before the end makes the rest infeasible (cause budget), from
/// the sample where the cumulative delta-V crosses it.
#[test]
fn a_spent_budget_is_an_infeasible_interval() {
    let mut cap = engine(0.1, 500.0);
    // 1e-7 km/s^2 for 3000 s is 0.3 m/s; a 0.2 m/s budget runs out at 2000 s.
    cap.dv_budget_km_s = Some(2e-4);
    let c = circular(301, 10.0, 7000.0, |_, _, v| v.normalize() * 1e-7);
    for method in [Method::ClosedForm, Method::Cone] {
        let v = screen(&c, &cap, &settings(method)).unwrap();
        assert!(!v.feasible);
        assert_eq!(v.infeasible_intervals.len(), 1);
        let i = &v.infeasible_intervals[0];
        assert_eq!(i.cause, Cause::Budget);
        assert_eq!(i.start_s, 2010.0, "{method:?}");
        assert_eq!(i.stop_s, 3000.0);
        assert_close("delta-V", 3e-4, v.delta_v_km_s, Tolerance::new(0.0, 1e-6));
        assert!(v.dv_margin_km_s.unwrap() < 0.0);
        // The acceleration itself is within the engine's reach.
        assert!(v.worst_ratio.unwrap() < 0.51);
    }
}

/// The uncertainty-aware check: a demand at 90 % of the limit with a 1-sigma of 8 % of the
/// limit passes as a point value but fails at 95 % confidence (0.90 + 1.645 * 0.08 = 1.03),
/// and passes at 80 % (0.90 + 0.842 * 0.08 = 0.967), in both methods.
#[test]
fn confidence_demands_the_sigma_margin() {
    let cap = engine(0.1, 500.0); // 2e-7 km/s^2
    let mut c = circular(50, 10.0, 7000.0, |_, _, v| v.normalize() * 1.8e-7);
    for s in &mut c.samples {
        s.sigma_km_s2 = 0.16e-7;
    }
    for method in [Method::ClosedForm, Method::Cone] {
        let at = |confidence: Option<f64>| {
            let s = ScreenSettings {
                confidence,
                method,
                ..Default::default()
            };
            screen(&c, &cap, &s).unwrap()
        };
        assert!(at(None).feasible);
        let strict = at(Some(0.95));
        assert!(!strict.feasible, "{method:?}");
        assert_close("z at 95 %", 1.6448536, strict.z, Tolerance::new(1e-6, 0.0));
        // Ratio (|u| + z sigma) m / T, the mass barely changed (0.09 mm/s spent).
        assert_close(
            "ratio at 95 %",
            0.9 + 1.6448536 * 0.08,
            strict.worst_ratio.unwrap(),
            Tolerance::new(0.0, 1e-5),
        );
        assert!(at(Some(0.8)).feasible, "{method:?}");
    }
}

/// Regression: rows that are dependent (the curvature's [v]x) agree along an integrated
/// trajectory only to the integrator's drift (2e-9 of their terms after 18 minutes here);
/// that must not be called an inconsistent constraint set, while a real contradiction is.
#[test]
fn integrator_drift_is_not_an_inconsistency_but_a_contradiction_is() {
    let path = std::path::Path::new("fixtures/control/leo-log-spiral.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let run = kappa::control::run_controlled(path, &text).unwrap();
    let c = Candidate::from_controlled("leo-log-spiral", &run, &Default::default()).unwrap();
    assert_eq!(c.samples.len(), run.ephemeris.len());
    // Two rows demanding different speed rates along the same direction: a contradiction.
    let v = Vector3::new(0.0, 7.5, 0.0);
    let rows = kappa::fundamental::constraints::Rows::stack(&[
        kappa::fundamental::constraints::speed_rate(&v, 1e-7),
        kappa::fundamental::constraints::speed_rate(&v, 2e-7),
    ]);
    let err = kappa::feasibility::prescribe(&rows, 2e-7, &Default::default()).unwrap_err();
    assert!(err.0 > 1e-8, "residual {err:?}");
}
