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
    // Outside the flagged end zones, rms(raw / raw sigma) per RTN axis is 1 within the spread
    // of ~25 independent windows per axis (about 15 %): 0.75-1.3.
    for seed in [51, 52, 53, 54] {
        let (_, s) = simulate("leo-coast", seed);
        let a = generic(&s.ephemeris, "zonal:6");
        assert!(a.manoeuvres.is_empty(), "seed {seed}: {:#?}", a.manoeuvres);
        for (k, z) in a.residual.raw_accel_rms_over_sigma_rtn.iter().enumerate() {
            assert!(
                *z > 0.75 && *z < 1.3,
                "seed {seed} axis {k}: rms(raw/sigma) {z}"
            );
        }
        // The adaptive remainder climbs to windows of 1 to 5 h (the rule finds nothing to
        // stop it), so its rms(remainder / sigma) before the significance test rests on 4 to
        // 20 independent windows per axis: 1 within 0.6-1.5 (measured 0.82-1.32 on these
        // seeds).
        let z = a
            .residual
            .remainder_rms_over_sigma_rtn
            .expect("generic mode sets it");
        assert!(
            z.iter().all(|z| *z > 0.6 && *z < 1.5),
            "seed {seed}: rms(remainder/sigma) {z:?}"
        );
        // The best estimate is zero wherever the remainder is not significant at 1e-3 per
        // arc, so its error (the truth is zero) is the few false remainders: whole-arc RMS
        // below 2e-9 km/s^2, the box average's sigma at 8 windows (sqrt 2 x 3.5e-6 km/s of
        // velocity over 2100 s), against 2e-7 for the raw estimate at its 265-s window
        // (measured 0 to 4.3e-10); and every sample's sigma covers its error (rms 0 to 0.11).
        let n = a.samples.len() as f64;
        let rms = (a.samples.iter().map(|x| x.a.norm_squared()).sum::<f64>() / n).sqrt();
        assert!(rms < 2e-9, "seed {seed}: best-estimate RMS {rms:e}");
        let z2 = a
            .samples
            .iter()
            .map(|x| x.a.component_div(&x.sigma).norm_squared() / 3.0)
            .sum::<f64>()
            / n;
        assert!(
            z2.sqrt() < 1.25,
            "seed {seed}: rms(error/sigma) {}",
            z2.sqrt()
        );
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

#[test]
fn a_smooth_hidden_acceleration_is_resolved_at_the_windows_it_allows() {
    // The smooth along- and cross-track signal of leo-smooth (periods 1 to 6 h, RMS 4.35e-8
    // km/s^2), which no candidate describes. The raw estimate at the fit's 265-s window has
    // an error of 1.6e-7 (3.7x the signal); the box averages the adaptive rule climbs to
    // bring it to 8.2e-9 to 9.0e-9 on seeds 1 to 6, the same on every seed: bias (the
    // reference-orbit mode's local quadratics reach 3.5e-9). Bound: a quarter of the
    // signal's RMS. The sigmas count the bias the rule lets through: rms(error/sigma) 1
    // within 0.8-1.25 (measured 0.96 to 1.10 on seeds 1 to 6).
    for seed in [5, 6] {
        let (_, s) = simulate("leo-smooth", seed);
        let a = generic(&s.ephemeris, "zonal:6");
        assert!(a.manoeuvres.is_empty(), "seed {seed}: {:#?}", a.manoeuvres);
        let n = a.samples.len() as f64;
        let signal = (s.hidden_accel.iter().map(|h| h.norm_squared()).sum::<f64>() / n).sqrt();
        let (mut e2, mut z2) = (0.0, 0.0);
        for (x, h) in a.samples.iter().zip(&s.hidden_accel) {
            let e = x.a - h;
            e2 += e.norm_squared();
            z2 += e.component_div(&x.sigma).norm_squared() / 3.0;
        }
        let (rms, z) = ((e2 / n).sqrt(), (z2 / n).sqrt());
        assert!(
            rms < 0.25 * signal,
            "seed {seed}: error RMS {rms:e} against the signal's {signal:e}"
        );
        assert!(z > 0.8 && z < 1.25, "seed {seed}: rms(error/sigma) {z}");
    }
}
