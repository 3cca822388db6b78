//! The smoothing fit and the curvature history: invariants (circle, conic, rotation,
//! translation, time shift, planar torsion, spline derivatives) and statistics (noise
//! estimate, calibration, Monte Carlo check of the propagated sigmas).

#![allow(clippy::needless_range_loop)]

mod common;

use kappa::numeric::Tolerance;
use std::path::Path;

use common::assert_close;
use hifitime::{Epoch, TimeScale};
use kappa::curvature;
use kappa::dynamics::MU_EARTH;
use kappa::dynamics::kepler::{self, Elements};
use kappa::ephemeris::{Ephemeris, Format, Frame, ReadOptions, Source, read};
use kappa::fit::{FitSettings, fit_generic};
use nalgebra::{Rotation3, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

fn ephemeris(name: &str, t: &[f64], r: &[Vector3<f64>]) -> Ephemeris {
    let mut e = Ephemeris::new(
        name,
        Frame::from_name("EME2000"),
        "EARTH",
        Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, TimeScale::UTC),
        Source {
            path: "mem".into(),
            format: Format::Csv,
            segment: 0,
            time_column: None,
        },
    );
    for (ti, ri) in t.iter().zip(r) {
        e.push((ti * 1e9).round() as i64, *ri, None, None, 0);
    }
    e
}

fn kepler_arc(
    el: &Elements,
    n: usize,
    dt: f64,
) -> (Vec<f64>, Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    let (r0, v0) = el.to_state(MU_EARTH).unwrap();
    let t: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
    let (r, v): (Vec<_>, Vec<_>) = t
        .iter()
        .map(|&ti| kepler::propagate(&r0, &v0, MU_EARTH, ti))
        .unzip();
    (t, r, v)
}

fn noisy(r: &[Vector3<f64>], sigma: f64, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let nd = Normal::new(0.0, sigma).unwrap();
    r.iter()
        .map(|x| {
            x + Vector3::new(
                nd.sample(&mut rng),
                nd.sample(&mut rng),
                nd.sample(&mut rng),
            )
        })
        .collect()
}

#[test]
fn circle_curvature_is_one_over_r() {
    let el = Elements {
        a_km: 7000.0,
        e: 0.0,
        i_deg: 30.0,
        raan_deg: 10.0,
        argp_deg: 0.0,
        nu_deg: 0.0,
    };
    let (t, r, _) = kepler_arc(&el, 600, 10.0);
    let f = fit_generic(&ephemeris("circle", &t, &r), &FitSettings::default()).unwrap();
    let h = curvature::history(&f);
    assert!(h.planar);
    let n = h.samples.len();
    for (k, s) in h.samples.iter().enumerate() {
        // Noise-free: the quintic spline reproduces the circle to ~(n dt)^6 inside the arc:
        // 1e-9 relative (measured 3e-11). Within 5 samples of an end the fit leans on the
        // penalty's quartic extrapolation: measured 6e-8 at the last sample; bound 2e-7.
        let tol = if k < 5 || k + 5 >= n { 2e-7 } else { 1e-9 };
        assert_close(
            &format!("kappa at {}", s.t_s),
            1.0 / 7000.0,
            s.kappa_1_km.unwrap(),
            Tolerance::new(0.0, tol),
        );
    }
}

#[test]
fn ellipse_curvature_matches_the_conic_formula() {
    let el = Elements {
        a_km: 9000.0,
        e: 0.2,
        i_deg: 50.0,
        raan_deg: 40.0,
        argp_deg: 30.0,
        nu_deg: 10.0,
    };
    let (t, r, v) = kepler_arc(&el, 1000, 10.0);
    let f = fit_generic(&ephemeris("ellipse", &t, &r), &FitSettings::default()).unwrap();
    let h = curvature::history(&f);
    let p = el.a_km * (1.0 - el.e * el.e);
    let n = h.samples.len();
    let mut worst_interior = 0.0f64;
    for (k, s) in h.samples.iter().enumerate() {
        // True anomaly from the exact state.
        let ecc = ((v[k].norm_squared() - MU_EARTH / r[k].norm()) * r[k] - r[k].dot(&v[k]) * v[k])
            / MU_EARTH;
        let cosnu = (ecc.dot(&r[k]) / (ecc.norm() * r[k].norm())).clamp(-1.0, 1.0);
        let e = el.e;
        let rho = p * (1.0 + 2.0 * e * cosnu + e * e).powf(1.5) / (1.0 + e * cosnu).powi(3);
        let rel = (s.rho_km.unwrap() - rho).abs() / rho;
        if k >= 5 && k + 5 < n {
            worst_interior = worst_interior.max(rel);
        }
        // Ends: see the circle test; measured 2.3e-6 at the first sample of this e = 0.2 arc.
        assert!(rel < 1e-5, "rho at {}: rel error {rel:e}", s.t_s);
    }
    // Measured 3.5e-8: the noise-free weight still carries a little smoothing bias.
    assert!(
        worst_interior < 1e-7,
        "interior rho rel error {worst_interior:e}"
    );
}

#[test]
fn curvature_is_invariant_under_rotation_translation_and_time_shift() {
    let el = Elements {
        a_km: 7078.0,
        e: 0.001,
        i_deg: 98.0,
        raan_deg: 30.0,
        argp_deg: 0.0,
        nu_deg: 0.0,
    };
    let (t, r, _) = kepler_arc(&el, 800, 10.0);
    let r = noisy(&r, 0.001, 3);
    let rot = Rotation3::from_euler_angles(0.3, -1.1, 2.0);
    let moved: Vec<Vector3<f64>> = r
        .iter()
        .map(|x| rot * x + Vector3::new(120.0, -40.0, 7.5))
        .collect();
    let shifted: Vec<f64> = t.iter().map(|x| x + 12_345.0).collect();
    // With a fixed weight and no reweighting the fit is linear and coordinate-wise identical:
    // exactly equivariant, so the curvature agrees to rounding (the second derivative of
    // 7000 km positions carries ~1e-9 relative rounding). Robust weights would add a
    // threshold that rounding can flip for a sample near it.
    let fixed = FitSettings {
        sigma_km: Some(0.001),
        log10_lambda: Some(9.0),
        robust: false,
        ..Default::default()
    };
    // With the weight searched, the search itself sees rounding-level differences and may
    // settle a few hundredths of a decade apart (a flat criterion): the curvature then agrees
    // within half its sigma.
    let searched = FitSettings {
        sigma_km: Some(0.001),
        target_acceleration: false,
        robust: false,
        ..Default::default()
    };
    for (settings, exact) in [(&fixed, true), (&searched, false)] {
        let base = curvature::history(&fit_generic(&ephemeris("a", &t, &r), settings).unwrap());
        for (name, tt, rr) in [
            ("rotated+translated", &t, &moved),
            ("time-shifted", &shifted, &r),
        ] {
            let other =
                curvature::history(&fit_generic(&ephemeris(name, tt, rr), settings).unwrap());
            for (a, b) in base.samples.iter().zip(&other.samples) {
                let (ka, kb) = (a.kappa_1_km.unwrap().abs(), b.kappa_1_km.unwrap().abs());
                if exact {
                    assert_close(
                        &format!("{name} |kappa| at {}", a.t_s),
                        ka,
                        kb,
                        Tolerance::new(0.0, 1e-8),
                    );
                    assert_close(
                        &format!("{name} sigma kappa"),
                        a.sigma_kappa_1_km.unwrap(),
                        b.sigma_kappa_1_km.unwrap(),
                        Tolerance::new(0.0, 1e-6),
                    );
                } else {
                    assert!(
                        (ka - kb).abs() < 0.5 * a.sigma_kappa_1_km.unwrap(),
                        "{name} at {}: {ka} vs {kb}",
                        a.t_s
                    );
                }
            }
        }
    }
}

#[test]
fn torsion_of_a_planar_arc_is_zero_within_its_sigma() {
    let el = Elements {
        a_km: 7078.0,
        e: 0.001,
        i_deg: 0.0,
        raan_deg: 0.0,
        argp_deg: 0.0,
        nu_deg: 0.0,
    };
    let (t, r, _) = kepler_arc(&el, 1500, 10.0);
    let mut r = noisy(&r, 0.001, 5);
    for x in &mut r {
        x.z = 0.0; // exactly planar, noise in the plane only
    }
    let h = curvature::history(
        &fit_generic(&ephemeris("planar", &t, &r), &FitSettings::default()).unwrap(),
    );
    let within = h
        .samples
        .iter()
        .filter(|s| s.tau_1_km.unwrap().abs() <= 3.0 * s.sigma_tau_1_km.unwrap().max(1e-300))
        .count();
    // Exactly planar input: torsion is zero to rounding, so every sample is inside 3 sigma.
    assert_eq!(within, h.samples.len());
}

#[test]
fn spline_derivatives_match_finite_differences_of_its_values() {
    let e = &read(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fixtures/sim/leo-coast-1m.csv")
            .as_path(),
        &ReadOptions::default(),
    )
    .unwrap()
    .ephemerides[0];
    let f = fit_generic(e, &FitSettings::default()).unwrap();
    let h = 1e-3;
    for &t in &[100.0, 5_000.5, 12_345.6, 21_000.0] {
        let (p, m, c) = (
            f.eval(t + h).unwrap(),
            f.eval(t - h).unwrap(),
            f.eval(t).unwrap(),
        );
        for k in 0..3 {
            // Central differences: O(h^2) ~ 1e-6 s^2 times the next derivative.
            assert_close(
                "v",
                c.v[k],
                (p.r[k] - m.r[k]) / (2.0 * h),
                Tolerance::new(1e-9, 1e-7),
            );
            assert_close(
                "a",
                c.a[k],
                (p.v[k] - m.v[k]) / (2.0 * h),
                Tolerance::new(1e-12, 1e-6),
            );
            assert_close(
                "j",
                c.j[k],
                (p.a[k] - m.a[k]) / (2.0 * h),
                Tolerance::new(1e-14, 1e-5),
            );
        }
    }
    assert!(f.eval(-1.0).is_err() && f.eval(1e9).is_err());
}

/// The exact total acceleration of the `leo-coast` fixture at its output times: the
/// scenario's known and hidden models on the simulator's noise-free states.
fn coast_truth() -> Vec<Vector3<f64>> {
    use kappa::simulate::{Noise, Scenario, run};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let p = Scenario::read(&root.join("fixtures/scenarios/leo-coast.toml")).unwrap();
    run(&p, &Noise::default(), Path::new("truth"))
        .unwrap()
        .total_acceleration(&p)
}

/// RMS per-axis acceleration error, RMS of error/sigma, and the effective window of a fit.
fn acceleration_stats(
    f: &kappa::fit::SmoothTrajectory,
    truth: &[Vector3<f64>],
    sigma: f64,
) -> (f64, f64, f64) {
    let (mut se, mut z2, mut var, mut n) = (0.0, 0.0, 0.0, 0.0);
    for (i, d) in f.samples().enumerate() {
        let err = d.a - truth[i];
        se += err.norm_squared();
        let s = d.sigma(2);
        for k in 0..3 {
            z2 += (err[k] / s[k]).powi(2);
            var += s[k] * s[k];
        }
        n += 3.0;
    }
    let t_eff = (720.0 * sigma * sigma * 10.0 / (var / n)).powf(0.2);
    ((se / n).sqrt(), (z2 / n).sqrt(), t_eff)
}

#[test]
fn noise_estimate_accuracy_and_calibration_on_the_leo_fixtures() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sim");
    let truth = coast_truth();
    for (file, sigma) in [("leo-coast-1m.csv", 0.001), ("leo-coast-10m.csv", 0.01)] {
        let e = &read(&dir.join(file), &ReadOptions::default())
            .unwrap()
            .ephemerides[0];
        let f = fit_generic(e, &FitSettings::default()).unwrap();
        // The target: the estimate within 10 % of the true sigma.
        assert_close(
            &format!("{file} noise estimate"),
            sigma,
            f.noise.sigma_km,
            Tolerance::new(0.0, 0.10),
        );
        let (rms, z, t) = acceleration_stats(&f, &truth, sigma);
        eprintln!(
            "{file}: generic: acceleration error {rms:e} km/s^2 per axis, rms(error/sigma) {z:.2}, T {t:.0} s"
        );
        // Generic-mode goal at 1 m, 10 s: 5e-7 overall (measured 1.2e-7); scaled for 10 m.
        assert!(rms < 5e-7 * sigma / 0.001, "{file}: {rms:e}");
        // Calibration, the band (measured 1.01 and 1.12).
        assert!(z > 0.8 && z < 1.25, "{file}: rms(error/sigma) {z}");
    }
}

#[test]
fn propagated_curvature_sigma_agrees_with_monte_carlo() {
    let el = Elements {
        a_km: 7078.0,
        e: 0.001,
        i_deg: 51.6,
        raan_deg: 0.0,
        argp_deg: 0.0,
        nu_deg: 0.0,
    };
    let (t, r, _) = kepler_arc(&el, 300, 10.0);
    let settings = FitSettings {
        sigma_km: Some(0.001),
        target_acceleration: false,
        robust: false,
        ..Default::default()
    };
    let mid = 150;
    let mut values = Vec::new();
    let mut predicted = Vec::new();
    for seed in 0..200 {
        let h = curvature::history(
            &fit_generic(
                &ephemeris("mc", &t, &noisy(&r, 0.001, 1000 + seed)),
                &settings,
            )
            .unwrap(),
        );
        values.push(h.samples[mid].kappa_1_km.unwrap());
        predicted.push(h.samples[mid].sigma_kappa_1_km.unwrap());
    }
    let m = values.iter().sum::<f64>() / 200.0;
    let sd = (values.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 199.0).sqrt();
    let p = predicted.iter().sum::<f64>() / 200.0;
    // 200 trials: the sample sd has 5 % relative sd; 4 of those, and the linearisation of
    // kappa (its second-order terms are ~ (sigma_a / a)^2 ~ 1e-8 here): accept 0.8..1.2.
    let ratio = p / sd;
    eprintln!("curvature sigma: predicted {p:e}, Monte Carlo {sd:e}, ratio {ratio:.3}");
    assert!(ratio > 0.8 && ratio < 1.2, "ratio {ratio}");
}

#[test]
fn straight_flight_and_rest_are_flagged_not_nan() {
    let t: Vec<f64> = (0..50).map(|k| k as f64).collect();
    let line: Vec<Vector3<f64>> = t
        .iter()
        .map(|&x| Vector3::new(7000.0 + x, 0.0, 0.0))
        .collect();
    let h = curvature::history(
        &fit_generic(&ephemeris("line", &t, &line), &FitSettings::default()).unwrap(),
    );
    assert!(
        h.samples
            .iter()
            .all(|s| s.flag_straight && s.tau_1_km.is_none() && s.rho_km.is_none())
    );
    let still: Vec<Vector3<f64>> = t.iter().map(|_| Vector3::new(7000.0, 1.0, 2.0)).collect();
    let h = curvature::history(
        &fit_generic(&ephemeris("still", &t, &still), &FitSettings::default()).unwrap(),
    );
    assert!(
        h.samples
            .iter()
            .all(|s| s.flag_speed && s.kappa_1_km.is_none())
    );
}

#[test]
fn reference_orbit_mode_reaches_the_noise_bound_on_the_coast_fixture() {
    use kappa::dynamics::{Dynamics, parse_gravity_models};
    use kappa::fit::{ReferenceSettings, fit_segments};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let truth = coast_truth();
    let known = Dynamics::new(parse_gravity_models("zonal:6").unwrap());
    for (file, sigma) in [("leo-coast-1m.csv", 0.001), ("leo-coast-10m.csv", 0.01)] {
        let e = &read(
            &root.join("fixtures/sim").join(file),
            &ReadOptions::default(),
        )
        .unwrap()
        .ephemerides[0];
        let fits = fit_segments(
            e,
            &known,
            &FitSettings::default(),
            &ReferenceSettings::default(),
        )
        .unwrap();
        assert_eq!(fits.len(), 1, "a 6 h arc is one segment");
        let f = &fits[0];
        assert_close(
            &format!("{file} noise estimate"),
            sigma,
            f.noise.sigma_km,
            Tolerance::new(0.0, 0.10),
        );
        let (rms, z, t_eff) = acceleration_stats(f, &truth, sigma);
        let bound = (720.0 * sigma * sigma * 10.0 / t_eff.powi(5)).sqrt();
        eprintln!(
            "{file}: reference-orbit mode: RMS {rms:e} km/s^2, T {t_eff:.0} s, bound {bound:e}, rms(error/sigma) {z:.2}"
        );
        // The targets: within 2x of the bound at an effective window of 10 minutes or
        // shorter (measured 1.08 and 1.11 of the bound at T = 600 s; the cap uses the
        // estimated sigma, which moves T by (sigma / sigma_est)^(2/5): 620 s allowed), and
        // calibrated sigmas (measured 0.92 and 1.14).
        assert!(rms <= 2.0 * bound, "{file}: {rms:e} vs bound {bound:e}");
        assert!(t_eff <= 620.0, "{file}: T = {t_eff}");
        assert!(z > 0.8 && z < 1.25, "{file}: rms(error/sigma) {z}");
    }
}

#[test]
fn targets_hold_over_several_seeds() {
    use kappa::dynamics::{Dynamics, parse_gravity_models};
    use kappa::fit::{ReferenceSettings, fit_segments};
    use kappa::simulate::{Noise, Scenario, run};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let p = Scenario::read(&root.join("fixtures/scenarios/leo-coast.toml")).unwrap();
    let truth = coast_truth();
    let known = Dynamics::new(parse_gravity_models("zonal:6").unwrap());
    let sigma = 0.001;
    for seed in 11..16 {
        let sim = run(
            &p,
            &Noise {
                sigma_km: sigma,
                seed,
                ..Default::default()
            },
            Path::new("seeded"),
        )
        .unwrap();
        let e = &sim.ephemeris;
        let generic = fit_generic(e, &FitSettings::default()).unwrap();
        // 6483 coordinates: the MAD-based estimate has ~1.5 % relative sd; 10 % is > 6 sd.
        assert_close(
            &format!("seed {seed} noise"),
            sigma,
            generic.noise.sigma_km,
            Tolerance::new(0.0, 0.10),
        );
        let (_, z, _) = acceleration_stats(&generic, &truth, sigma);
        // rms(error/sigma) over 6483 correlated errors (about 25 independent windows per
        // axis): its own spread is ~10 %; the band 0.8-1.25 is the issue's.
        assert!(
            z > 0.8 && z < 1.25,
            "seed {seed}: generic rms(error/sigma) {z}"
        );
        let f = &fit_segments(
            e,
            &known,
            &FitSettings::default(),
            &ReferenceSettings::default(),
        )
        .unwrap()[0];
        let (rms, z, t_eff) = acceleration_stats(f, &truth, sigma);
        let bound = (720.0 * sigma * sigma * 10.0 / t_eff.powi(5)).sqrt();
        // T is capped at 600 s with the estimated sigma; with the true one it moves by
        // (sigma / sigma_est)^(2/5): 1 % for a 2.5 % estimate error. 620 s allowed.
        assert!(
            rms <= 2.0 * bound && t_eff <= 620.0,
            "seed {seed}: {rms:e} vs {bound:e} at T {t_eff}"
        );
        assert!(
            z > 0.8 && z < 1.25,
            "seed {seed}: reference rms(error/sigma) {z}"
        );
    }
}

/// The LEO orbit of the fixtures (`fixtures/scenarios/leo-*.toml`): 700 km, sun-synchronous.
fn fixture_leo() -> Elements {
    Elements {
        a_km: 7078.1363,
        e: 0.001,
        i_deg: 98.19,
        raan_deg: 30.0,
        argp_deg: 90.0,
        nu_deg: 0.0,
    }
}

#[test]
fn generic_mode_without_tuning_on_1e4_samples_of_leo() {
    // The goal: 1e4 samples, 1 m, 10 s LEO, no hand tuning: acceleration error at
    // most 1e-7 km/s^2 RMS in the interior and 5e-7 overall. Truth: -mu r/|r|^3 of the
    // Kepler orbit sampled.
    let el = fixture_leo();
    let (t, r, _) = kepler_arc(&el, 10_000, 10.0);
    let f = fit_generic(
        &ephemeris("leo-1e4", &t, &noisy(&r, 0.001, 77)),
        &FitSettings::default(),
    )
    .unwrap();
    let n = t.len();
    let (mut se, mut si, mut ni) = (0.0, 0.0, 0.0);
    for (i, d) in f.samples().enumerate() {
        let truth = -MU_EARTH / r[i].norm().powi(3) * r[i];
        let e2 = (d.a - truth).norm_squared() / 3.0;
        se += e2;
        if i >= n / 10 && i < n - n / 10 {
            si += e2;
            ni += 1.0;
        }
    }
    let (overall, interior) = ((se / n as f64).sqrt(), (si / ni).sqrt());
    eprintln!("1e4 samples: acceleration RMS interior {interior:e}, overall {overall:e} km/s^2");
    assert!(interior <= 1e-7, "interior {interior:e}");
    assert!(overall <= 5e-7, "overall {overall:e}");
}

#[test]
fn heavy_weights_fit_long_arcs_to_the_noise() {
    // 2e4 LEO samples at 1 m, 10 s, with the weights the fit chooses on such arcs held fixed
    // (log10 lambda 9 to 9.4). With exact solves the residual sigma is the noise's,
    // sqrt(RSS / (N - tr H)) ~ 1 m within its own spread (~0.4 % on 6e4 coordinates), and the
    // RSS grows with lambda. Before the solves were refined, rounding in the penalty made the
    // residual 1.12 m at 9.4 and the RSS not monotonic (src/fit/mod.rs): 1 % is allowed.
    let el = fixture_leo();
    let (t, r, _) = kepler_arc(&el, 20_000, 10.0);
    let e = ephemeris("leo-2e4", &t, &noisy(&r, 0.001, 78));
    let mut last_rss = 0.0;
    for l in [9.0, 9.2, 9.4] {
        let f = fit_generic(
            &e,
            &FitSettings {
                log10_lambda: Some(l),
                sigma_km: Some(0.001),
                robust: false,
                ..FitSettings::default()
            },
        )
        .unwrap();
        let s = f.noise.residual_sigma_km;
        assert!(
            (s / 0.001 - 1.0).abs() < 0.01,
            "log10 lambda {l}: residual {s:e} km"
        );
        let rss = s * s * (3.0 * t.len() as f64 - 3.0 * f.effective_dof);
        assert!(
            rss >= last_rss,
            "RSS fell from {last_rss:e} to {rss:e} at {l}"
        );
        last_rss = rss;
    }
}
