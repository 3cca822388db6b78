//! `analyze` in generic mode (`kappa::inverse::analyze_generic`): the generic smoothing fit
//! alone, multi-scale detection, burns estimated from the series, attribution with the
//! block (batch-means) covariance. Its precision is the series': the assertions are in the
//! estimates' own sigmas, checked against the simulator's truth over several seeds.

mod common;

use std::path::PathBuf;

use kappa::dynamics::{Dynamics, parse_gravity_models};
use kappa::ephemeris::{ReadOptions, read};
use kappa::inverse::{AnalyzeSettings, ArcAnalysis, Quiet, analyze_generic};
use kappa::simulate::{Noise, run};
use nalgebra::Vector3;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn generic(e: &kappa::ephemeris::Ephemeris, model: &str) -> ArcAnalysis {
    let settings = AnalyzeSettings::generic();
    let known = Dynamics::new(parse_gravity_models(model).unwrap());
    analyze_generic(e, &known, &settings, &Quiet).unwrap()
}

fn simulate(name: &str, seed: u64) -> (kappa::simulate::Prepared, kappa::simulate::Simulated) {
    let path = root().join(format!("fixtures/scenarios/{name}.toml"));
    let p = kappa::simulate::Scenario::read(&path).unwrap();
    let s = run(
        &p,
        &Noise {
            sigma_km: 1e-3,
            seed,
            ..Default::default()
        },
        &path,
    )
    .unwrap();
    (p, s)
}

fn thrust_arcs(p: &kappa::simulate::Prepared) -> Vec<kappa::dynamics::nongrav::ThrustArc> {
    p.scenario
        .hidden
        .iter()
        .find_map(|h| match h {
            kappa::simulate::Hidden::Thrust { arcs } => Some(arcs.clone()),
            _ => None,
        })
        .expect("a thrust scenario")
}

/// |estimate - truth| within `k` of the estimate's sigma.
fn within(what: &str, truth: f64, value: f64, sigma: f64, k: f64) {
    assert!(
        (value - truth).abs() <= k * sigma,
        "{what}: {value} +- {sigma} vs truth {truth} ({:.1} sigma)",
        (value - truth).abs() / sigma
    );
}

#[test]
fn short_burns_are_found_with_edges_and_delta_v_within_their_sigmas() {
    // Three 10-minute burns of 1e-6 km/s^2 (radial, along-track, cross-track) at 1 m noise.
    // Every estimate within 4 of its own sigma (a 4-sigma miss among the 3 x 3 x 4 checks
    // per seed has probability ~2e-3 when the sigmas are right), and the absolute
    // targets for short burns as a bound on the sigmas themselves: edges within 20 s,
    // delta-V within 1.5 % (the series' delta-V sigma is ~0.9 %).
    for seed in [31, 32, 33] {
        let (p, s) = simulate("leo-burns", seed);
        let a = generic(&s.ephemeris, "zonal:6");
        assert_eq!(a.manoeuvres.len(), 3, "seed {seed}: {:#?}", a.manoeuvres);
        for (k, (m, t)) in a.manoeuvres.iter().zip(thrust_arcs(&p)).enumerate() {
            let mean = s.mean_hidden_norm(t.start_s, t.stop_s);
            let dv = mean * (t.stop_s - t.start_s);
            within(
                &format!("seed {seed} burn {k} start"),
                t.start_s,
                m.start_s,
                m.sigma_start_s,
                4.0,
            );
            within(
                &format!("seed {seed} burn {k} stop"),
                t.stop_s,
                m.stop_s,
                m.sigma_stop_s,
                4.0,
            );
            within(
                &format!("seed {seed} burn {k} dv"),
                dv,
                m.delta_v_km_s,
                m.sigma_delta_v_km_s,
                4.0,
            );
            assert!((m.start_s - t.start_s).abs() < 20.0 && (m.stop_s - t.stop_s).abs() < 20.0);
            assert!(
                (m.delta_v_km_s / dv - 1.0).abs() < 0.015,
                "seed {seed} burn {k}: dv {}",
                m.delta_v_km_s
            );
            let dir = Vector3::from(m.direction_rtn);
            assert!(
                dir[k].abs() > 0.999,
                "seed {seed} burn {k} direction {dir:?}"
            );
            assert!(m.start_estimated && m.stop_estimated);
            // The detection's p-value, over every place and scale looked at.
            assert!(m.p_value < 1e-3, "seed {seed} burn {k}: p {}", m.p_value);
        }
        // The samples inside burns carry the burn; those near them are flagged.
        assert!(a.samples.iter().any(|x| x.flags.near_manoeuvre));
        assert!(a.samples.iter().any(|x| x.flags.arc_end));
    }
}

#[test]
fn a_long_weak_arc_is_found_by_the_averaged_scales() {
    // The 3-hour along-track arc of 2e-7 km/s^2: about 3 sigma per sample, so the raw scale
    // misses it and the box averages find it. Edges and delta-V within 4 sigma; direction
    // within 4 sigma of along-track (sigma ~0.05 deg).
    for seed in [41, 42] {
        let (p, s) = simulate("leo-thrust", seed);
        let a = generic(&s.ephemeris, "zonal:6");
        assert_eq!(a.manoeuvres.len(), 1, "seed {seed}: {:#?}", a.manoeuvres);
        let m = &a.manoeuvres[0];
        let t = &thrust_arcs(&p)[0];
        let mean = s.mean_hidden_norm(t.start_s, t.stop_s);
        within("start", t.start_s, m.start_s, m.sigma_start_s, 4.0);
        within("stop", t.stop_s, m.stop_s, m.sigma_stop_s, 4.0);
        within(
            "mean accel",
            mean,
            m.mean_accel_km_s2,
            m.sigma_mean_accel_km_s2,
            4.0,
        );
        within(
            "delta-V",
            mean * (t.stop_s - t.start_s),
            m.delta_v_km_s,
            m.sigma_delta_v_km_s,
            4.0,
        );
        let angle = Vector3::from(m.direction_rtn)
            .angle(&Vector3::new(0.0, 1.0, 0.0))
            .to_degrees();
        assert!(
            angle < 4.0 * m.sigma_direction_deg.max(0.01),
            "direction off by {angle} deg"
        );
        // More than one scale was searched.
        assert!(a.detection.len() > 2, "{}", a.detection.len());
    }
}

#[test]
fn coasting_arcs_raise_no_manoeuvre_and_their_residual_is_calibrated() {
    // Default false-alarm rate 1e-3 per arc: 4 seeds raise one with probability < 4e-3.
    // Outside the flagged end zones, rms(hidden / sigma) per RTN axis is 1 within the spread
    // of ~25 independent windows per axis (about 15 %): 0.75-1.3.
    for seed in [51, 52, 53, 54] {
        let (_, s) = simulate("leo-coast", seed);
        let a = generic(&s.ephemeris, "zonal:6");
        assert!(a.manoeuvres.is_empty(), "seed {seed}: {:#?}", a.manoeuvres);
        for (k, z) in a.residual.accel_rms_over_sigma_rtn.iter().enumerate() {
            assert!(
                *z > 0.75 && *z < 1.3,
                "seed {seed} axis {k}: rms(a/sigma) {z}"
            );
        }
        // No force is attributed to a coasting arc at the default level 1e-3.
        assert!(
            a.attribution.iter().all(|x| !x.retained),
            "{:#?}",
            a.attribution
        );
    }
}

#[test]
fn a_constant_rtn_force_on_geo_is_attributed_within_three_sigma() {
    let e = read(
        &root().join("fixtures/sim/geo-rtn-1m.csv"),
        &ReadOptions::default(),
    )
    .unwrap()
    .ephemerides
    .remove(0);
    let a = generic(&e, "zonal:4");
    assert!(a.manoeuvres.is_empty(), "{:#?}", a.manoeuvres);
    let c = a
        .attribution
        .iter()
        .find(|x| x.model == "constant-rtn")
        .unwrap();
    assert!(c.retained && c.p_value < 1e-6, "{c:#?}");
    for (p, t) in c.parameters.iter().zip([1e-10, 2e-10, -1e-10]) {
        within(&p.name, t, p.value, p.sigma, 3.0);
        assert!(p.sigma < 0.2 * t.abs(), "{}: sigma {}", p.name, p.sigma);
    }
    let once = a
        .attribution
        .iter()
        .find(|x| x.model == "once-per-rev-rtn")
        .unwrap();
    assert!(!once.retained, "{once:#?}");
}
