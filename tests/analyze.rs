//! The inverse stage (`kappa analyze`): manoeuvres found with their edges, acceleration,
//! direction and delta-V on the simulated fixtures over several noise seeds; no manoeuvre on
//! coasting arcs (Gaussian and heavy-tailed noise) at the stated false-alarm rate; a small
//! constant RTN force on GEO attributed within 3 sigma; the fundamental-equation split.

#![allow(clippy::needless_range_loop)]

mod common;

use kappa::numeric::Tolerance;
use std::path::PathBuf;

use common::assert_close;
use kappa::dynamics::{Dynamics, parse_gravity_models};
use kappa::ephemeris::{Ephemeris, ReadOptions, read};
use kappa::inverse::{AnalyzeSettings, ArcAnalysis, Quiet, analyze_arc};
use kappa::simulate::{Noise, Prepared, run};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::Distribution;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn known(spec: &str) -> Dynamics {
    Dynamics::new(parse_gravity_models(spec).unwrap())
}

/// A fixture scenario simulated with `sigma_km` position noise and `seed`.
fn simulate(name: &str, sigma_km: f64, seed: u64) -> (Prepared, kappa::simulate::Simulated) {
    let path = root().join(format!("fixtures/scenarios/{name}.toml"));
    let p = kappa::simulate::Scenario::read(&path).unwrap();
    let s = run(
        &p,
        &Noise {
            sigma_km,
            seed,
            ..Default::default()
        },
        &path,
    )
    .unwrap();
    (p, s)
}

fn analyze(e: &Ephemeris, model: &str, attribution: bool) -> ArcAnalysis {
    let mut settings = AnalyzeSettings::default();
    if !attribution {
        settings.candidates.clear();
    }
    analyze_arc(e, &known(model), &settings, &Quiet).unwrap()
}

/// Truth of one burn from the simulator's hidden acceleration: (start, stop, mean |a|,
/// delta-V by the trapezoid rule on the output grid, RTN direction at the middle).
struct TruthBurn {
    start_s: f64,
    stop_s: f64,
    mean_accel: f64,
    delta_v: f64,
}

fn truth_burns(p: &Prepared, s: &kappa::simulate::Simulated) -> Vec<TruthBurn> {
    let arcs = p.scenario.hidden.iter().find_map(|h| match h {
        kappa::simulate::Hidden::Thrust { arcs } => Some(arcs.clone()),
        _ => None,
    });
    let arcs = arcs.expect("a thrust scenario");
    arcs.iter()
        .map(|arc| {
            let mean = s.mean_hidden_norm(arc.start_s, arc.stop_s);
            TruthBurn {
                start_s: arc.start_s,
                stop_s: arc.stop_s,
                mean_accel: mean,
                delta_v: mean * (arc.stop_s - arc.start_s),
            }
        })
        .collect()
}

#[test]
fn low_thrust_arc_is_recovered_to_the_issue_targets_over_three_seeds() {
    // Targets (issue 6): start and stop within 30 s, mean acceleration within 0.1 %,
    // direction within 0.1 deg, delta-V within 0.1 %, at 1 m noise and 10 s sampling. The
    // batch estimate's own sigmas are ~0.2 s on the edges and ~5e-6 relative on the
    // acceleration, so the targets are 100 sigma wide: a failure means a bias, not bad luck.
    for seed in [11, 12, 13] {
        let (p, s) = simulate("leo-thrust", 1e-3, seed);
        let truth = truth_burns(&p, &s);
        let a = analyze(&s.ephemeris, "zonal:6", false);
        assert_eq!(a.manoeuvres.len(), 1, "seed {seed}: {:#?}", a.manoeuvres);
        let m = &a.manoeuvres[0];
        let t = &truth[0];
        assert_close("start (s)", t.start_s, m.start_s, Tolerance::new(30.0, 0.0));
        assert_close("stop (s)", t.stop_s, m.stop_s, Tolerance::new(30.0, 0.0));
        assert_close(
            "mean accel",
            t.mean_accel,
            m.mean_accel_km_s2,
            Tolerance::new(0.0, 1e-3),
        );
        assert_close(
            "delta-V",
            t.delta_v,
            m.delta_v_km_s,
            Tolerance::new(0.0, 1e-3),
        );
        let angle = Vector3::from(m.direction_rtn)
            .angle(&Vector3::new(0.0, 1.0, 0.0))
            .to_degrees();
        assert!(angle < 0.1, "seed {seed}: direction off by {angle} deg");
        // The edges are within 5 of their own sigmas (a check of the sigmas themselves).
        assert!((m.start_s - t.start_s).abs() < 5.0 * m.sigma_start_s.max(0.05));
        assert!((m.stop_s - t.stop_s).abs() < 5.0 * m.sigma_stop_s.max(0.05));
    }
}

#[test]
fn short_burns_in_three_directions_are_each_found() {
    // Targets: each burn found, start and stop within 20 s, delta-V within 1 %.
    for seed in [21, 22] {
        let (p, s) = simulate("leo-burns", 1e-3, seed);
        let truth = truth_burns(&p, &s);
        let a = analyze(&s.ephemeris, "zonal:6", false);
        assert_eq!(a.manoeuvres.len(), 3, "seed {seed}: {:#?}", a.manoeuvres);
        for (k, (m, t)) in a.manoeuvres.iter().zip(&truth).enumerate() {
            assert_close(
                &format!("burn {k} start"),
                t.start_s,
                m.start_s,
                Tolerance::new(20.0, 0.0),
            );
            assert_close(
                &format!("burn {k} stop"),
                t.stop_s,
                m.stop_s,
                Tolerance::new(20.0, 0.0),
            );
            assert_close(
                &format!("burn {k} dv"),
                t.delta_v,
                m.delta_v_km_s,
                Tolerance::new(0.0, 0.01),
            );
            // Radial, along-track, cross-track in order.
            let dir = Vector3::from(m.direction_rtn);
            assert!(dir[k].abs() > 0.999, "burn {k} direction {dir:?}");
        }
    }
}

#[test]
fn coasting_arcs_show_no_manoeuvre_and_a_hidden_acceleration_consistent_with_zero() {
    for (name, sigma) in [("leo-coast-1m", 1e-3), ("leo-coast-10m", 1e-2)] {
        let path = root().join(format!("fixtures/sim/{name}.csv"));
        let e = read(&path, &ReadOptions::default())
            .unwrap()
            .ephemerides
            .remove(0);
        let a = analyze(&e, "zonal:6", true);
        assert!(a.manoeuvres.is_empty(), "{name}: {:#?}", a.manoeuvres);
        assert!(
            a.attribution.iter().all(|x| !x.retained),
            "{name}: {:#?}",
            a.attribution
        );
        assert_close("noise", sigma, a.noise.sigma_km, Tolerance::new(0.0, 0.05));
        // The raw estimate is zero within its sigma: rms(a / sigma) per RTN axis near 1 (the
        // smoothed samples are correlated over the ~10-minute window, so ~36 independent
        // values: the RMS of 36 unit normals lies in [0.6, 1.4] with probability > 0.999).
        for k in 0..3 {
            let r = a.residual.raw_accel_rms_over_sigma_rtn[k];
            assert!(
                (0.6..1.4).contains(&r),
                "{name}: axis {k} raw rms(a/sigma) {r}"
            );
        }
        // The best estimate: the adaptive remainder is significant nowhere, or almost (its
        // level is 1e-3 per arc, Bonferroni over the windows of the chosen length; 1 % of
        // the samples is a loose bound that a remainder taken for noise would exceed), so
        // it is the parametric part, here nothing.
        let significant = a
            .samples
            .iter()
            .filter(|s| s.remainder_significant == Some(true))
            .count();
        assert!(
            significant * 100 <= a.samples.len(),
            "{name}: {significant} samples with a significant remainder"
        );
        let worst = a
            .samples
            .iter()
            .map(|s| {
                (0..3)
                    .map(|k| (s.rtn[k] / s.sigma_rtn[k]).abs())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        assert!(worst < 5.0, "{name}: largest |a/sigma| {worst}");
    }
}

#[test]
fn the_false_alarm_rate_holds_on_coasting_arcs() {
    // At a false-alarm setting of 0.2 per arc, 12 seeded coasting arcs may raise at most 7
    // alarms: the binomial(12, 0.2) upper tail P(X >= 8) is 6e-4. (The detector is
    // conservative by construction - Bonferroni over windows - so the count is usually 0.)
    let mut alarms = 0;
    let mut settings = AnalyzeSettings::default();
    settings.candidates.clear();
    settings.detect.false_alarm = 0.2;
    for seed in 100..112 {
        let (_, s) = simulate("leo-coast", 1e-3, seed);
        let a = analyze_arc(&s.ephemeris, &known("zonal:6"), &settings, &Quiet).unwrap();
        alarms += usize::from(!a.manoeuvres.is_empty());
    }
    assert!(alarms <= 7, "{alarms} false alarms in 12 arcs at 0.2");
}

#[test]
fn heavy_tailed_noise_raises_no_manoeuvre() {
    // Student-t noise with 3 degrees of freedom (infinite kurtosis), scaled to 1 m, on the
    // noise-free coasting fixture: the Huber fit, the quartile scale and the tail threshold
    // keep the default false-alarm rate (1e-3 per arc) from being breached.
    let path = root().join("fixtures/sim/leo-coast.csv");
    let clean = read(&path, &ReadOptions::default())
        .unwrap()
        .ephemerides
        .remove(0);
    let t3 = rand_distr::StudentT::new(3.0).unwrap();
    for seed in [5u64, 6, 7] {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut e = clean.clone();
        // The noise-free fixture carries exact velocities; drop them with noisy positions.
        e.velocities = None;
        for p in e.positions.iter_mut() {
            for k in 0..3 {
                // t3 has variance 3: divide by sqrt(3) for unit variance, times 1 m.
                p[k] += 1e-3 * t3.sample(&mut rng) / 3f64.sqrt();
            }
        }
        let a = analyze(&e, "zonal:6", false);
        assert!(a.manoeuvres.is_empty(), "seed {seed}: {:#?}", a.manoeuvres);
    }
}

#[test]
fn a_constant_rtn_force_on_geo_is_attributed_within_three_sigma() {
    let path = root().join("fixtures/sim/geo-rtn-1m.csv");
    let e = read(&path, &ReadOptions::default())
        .unwrap()
        .ephemerides
        .remove(0);
    let a = analyze(&e, "zonal:4", true);
    assert!(a.manoeuvres.is_empty(), "{:#?}", a.manoeuvres);
    let c = a
        .attribution
        .iter()
        .find(|x| x.model == "constant-rtn")
        .unwrap();
    assert!(c.retained, "{c:#?}");
    assert!(c.p_value < 1e-6, "{c:#?}");
    let truth = [1e-10, 2e-10, -1e-10];
    for (p, t) in c.parameters.iter().zip(truth) {
        assert!(
            (p.value - t).abs() < 3.0 * p.sigma,
            "{}: {} +- {} vs truth {t}",
            p.name,
            p.value,
            p.sigma
        );
        // A sigma that says something: well below the signal.
        assert!(p.sigma < 0.1 * t.abs(), "{}: sigma {}", p.name, p.sigma);
    }
}

#[test]
fn the_fundamental_equation_split_adds_up_to_the_raw_estimate() {
    // With the complete constraint set (normal plane from the curvature, tangent from the
    // speed rate) the minimum-norm perturbation equals a_obs - a_model (THEORY section 8): the
    // two parts are orthogonal and sum to the raw estimate. Rounding: the model acceleration
    // is ~8e-3 km/s^2, so 1e-16 relative is ~1e-18; the tolerance is 1e-15 km/s^2.
    let path = root().join("fixtures/sim/leo-thrust-1m.csv");
    let e = read(&path, &ReadOptions::default())
        .unwrap()
        .ephemerides
        .remove(0);
    let a = analyze(&e, "zonal:6", false);
    let mut checked = 0;
    for (i, s) in a.samples.iter().enumerate() {
        let (Some(n), Some(t), Some(tan)) = (
            s.normal_part,
            s.tangential_part,
            a.curvature.samples[i].tangent,
        ) else {
            continue;
        };
        let gap = (s.raw - n - tan * t).norm();
        assert!(
            gap < 1e-15,
            "t = {}: raw - normal - tangential = {gap:e}",
            s.t_s
        );
        assert!(
            n.dot(&tan).abs() < 1e-15,
            "t = {}: normal part not normal",
            s.t_s
        );
        checked += 1;
    }
    assert_eq!(checked, a.samples.len());
}
