//! The simulator: integrator accuracy on known solutions, force-model physics, the truth
//! file, noise statistics, and byte-for-byte regeneration of the fixtures.

#![allow(clippy::needless_range_loop)]

mod common;

use kappa::numeric::Tolerance;
use std::path::Path;

use common::assert_close;
use hifitime::{Epoch, TimeScale};
use kappa::dynamics::gravity::{TwoBody, Zonal};
use kappa::dynamics::kepler::Elements;
use kappa::dynamics::nongrav::{Shadow, Srp, sunlit_fraction};
use kappa::dynamics::{Dynamics, MU_EARTH, R_EARTH, StateContext, bodies, kepler};
use kappa::ephemeris::{ReadOptions, read};
use kappa::simulate::{IntegratorSettings, Noise, Scenario, integrate};
use nalgebra::Vector3;

fn epoch() -> Epoch {
    Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, TimeScale::UTC)
}

fn state(el: &Elements, mass: f64) -> kappa::simulate::State7 {
    let (r, v) = el.to_state(MU_EARTH).unwrap();
    [r.x, r.y, r.z, v.x, v.y, v.z, mass]
}

#[test]
fn j2_nodal_regression_matches_the_secular_rate() {
    let el = Elements {
        a_km: 7078.1363,
        e: 0.001,
        i_deg: 60.0,
        raan_deg: 30.0,
        argp_deg: 0.0,
        nu_deg: 0.0,
    };
    let d = Dynamics::new(vec![
        Box::new(TwoBody { mu: MU_EARTH }),
        Box::new(Zonal::new(2)),
    ]);
    let n = (MU_EARTH / el.a_km.powi(3)).sqrt();
    let period = 2.0 * std::f64::consts::PI / n;
    let span = 80.0 * period; // ~5.5 days: the secular drift dwarfs the short-period terms
    let traj = integrate(
        &[&d],
        epoch(),
        state(&el, 1.0),
        &[0.0, span],
        &IntegratorSettings::default(),
    )
    .unwrap();
    let raan = |y: &kappa::simulate::State7| {
        let h = Vector3::new(y[0], y[1], y[2]).cross(&Vector3::new(y[3], y[4], y[5]));
        h.x.atan2(-h.y)
    };
    let drift = (raan(&traj.states[1]) - raan(&traj.states[0])) / span;
    let p = el.a_km * (1.0 - el.e * el.e);
    let j2 = Zonal::new(2).j(2);
    let expected = -1.5 * n * j2 * (R_EARTH / p).powi(2) * (el.i_deg.to_radians()).cos();
    // The issue's bound: 1 %. Osculating versus mean elements differ by O(J2) ~ 1e-3.
    assert_close(
        "nodal rate rad/s",
        expected,
        drift,
        Tolerance::new(0.0, 0.01),
    );
}

#[test]
fn along_track_thrust_raises_a_as_gauss_says() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/scenarios/leo-thrust.toml"),
    )
    .unwrap();
    let text = text.replace("known = \"zonal:6\"", "known = \"\"");
    let p = Scenario::parse(Path::new("leo-thrust.toml"), &text).unwrap();
    let sim = kappa::simulate::run(&p, &Noise::default(), Path::new("mem")).unwrap();
    let a_of = |y: &kappa::simulate::State7| {
        let r = Vector3::new(y[0], y[1], y[2]).norm();
        let v2 = y[3] * y[3] + y[4] * y[4] + y[5] * y[5];
        1.0 / (2.0 / r - v2 / MU_EARTH)
    };
    let k0 = sim
        .trajectory
        .t_s
        .iter()
        .position(|&t| t == 3600.0)
        .unwrap();
    let k1 = sim
        .trajectory
        .t_s
        .iter()
        .position(|&t| t == 14400.0)
        .unwrap();
    let (a0, a1) = (a_of(&sim.truth_states[k0]), a_of(&sim.truth_states[k1]));
    // Gauss: da/dt = 2 a^2 v a_t / mu, for a near-circular orbit 2 a_t / n; with the mass
    // falling from 500 kg at 0.1 N / (1500 s g0), integrate a_t = T/m(t) exactly.
    let mdot = 0.1 / (1500.0 * kappa::dynamics::G0);
    let dt = 10_800.0;
    let mean_accel = 0.1 * 1e-3 / mdot * (500.0f64.ln() - (500.0 - mdot * dt).ln()) / dt;
    let n = (MU_EARTH / a0.powi(3)).sqrt();
    let expected = 2.0 * mean_accel / n * dt;
    // e = 0.001 and the change of n along the way: O(1e-3) of the estimate.
    assert_close("delta a km", expected, a1 - a0, Tolerance::new(0.0, 0.01));
    // Mass bookkeeping.
    assert_close(
        "final mass",
        500.0 - mdot * dt,
        sim.truth_states.last().unwrap()[6],
        Tolerance::new(1e-9, 0.0),
    );
}

#[test]
fn shadow_entries_and_exits_are_where_the_sunlit_fraction_switches() {
    // LEO with SRP and a conical shadow: the integrator must stop at each penumbra and umbra
    // boundary. Check against an independent search on the Kepler orbit (SRP moves the
    // satellite by metres per orbit: ~1 ms in boundary time).
    let el = Elements {
        a_km: 7078.1363,
        e: 0.001,
        i_deg: 51.6,
        raan_deg: 0.0,
        argp_deg: 0.0,
        nu_deg: 0.0,
    };
    let srp = Srp {
        cr: 1.3,
        area_to_mass_m2_kg: 0.02,
        shadow: Shadow::Conical,
    };
    let d = Dynamics::new(vec![Box::new(TwoBody { mu: MU_EARTH }), Box::new(srp)]);
    let period = 2.0 * std::f64::consts::PI * (el.a_km.powi(3) / MU_EARTH).sqrt();
    let outputs: Vec<f64> = (0..=(2.0 * period / 60.0) as usize)
        .map(|k| k as f64 * 60.0)
        .collect();
    let traj = integrate(
        &[&d],
        epoch(),
        state(&el, 1.0),
        &outputs,
        &IntegratorSettings::default(),
    )
    .unwrap();
    assert!(
        traj.events_s.len() >= 4,
        "two orbits cross penumbra and umbra twice each: {:?}",
        traj.events_s
    );
    let (r0, v0) = el.to_state(MU_EARTH).unwrap();
    let g = |t: f64| {
        let (r, _) = kepler::propagate(&r0, &v0, MU_EARTH, t);
        let e = kappa::time::add_ns(epoch(), (t * 1e9).round() as i64);
        sunlit_fraction(Shadow::Conical, &r, &bodies::sun_position(e)).1[0]
            * sunlit_fraction(Shadow::Conical, &r, &bodies::sun_position(e)).1[1]
    };
    for &te in &traj.events_s {
        // Bisection on the Kepler orbit in a 2 s bracket (umbra and penumbra edges are ~8 s
        // apart in LEO) around the integrator's event.
        let (mut lo, mut hi) = (te - 1.0, te + 1.0);
        assert!(
            g(lo).signum() != g(hi).signum(),
            "a boundary lies near {te}"
        );
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if g(mid).signum() == g(lo).signum() {
                lo = mid
            } else {
                hi = mid
            }
        }
        assert_close("shadow boundary time s", lo, te, Tolerance::new(0.05, 0.0));
    }
}

#[test]
fn truth_is_the_hidden_models_on_the_noise_free_states() {
    for name in ["gnss-srp", "geo-rtn"] {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("fixtures/scenarios/{name}.toml"));
        let p = Scenario::read(&path).unwrap();
        let truth = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("fixtures/sim/{name}-truth.csv")),
        )
        .unwrap();
        let eph = &read(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("fixtures/sim/{name}.csv")),
            &ReadOptions::default(),
        )
        .unwrap()
        .ephemerides[0];
        let rows: Vec<Vec<f64>> = truth
            .lines()
            .filter(|l| !l.starts_with('#') && !l.starts_with('t'))
            .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), eph.len());
        let v = eph.velocities.as_ref().unwrap();
        for (k, row) in rows.iter().enumerate() {
            let ctx = StateContext {
                epoch: eph.epoch(k),
                t_s: eph.t_s(k),
                r: eph.positions[k],
                v: v[k],
                mass_kg: p.scenario.mass_kg,
                arc_km: 0.0,
                angle_rad: 0.0,
            };
            let a = p.hidden.acceleration(&ctx);
            // The files hold shortest round-trip floats: equality to the last bit.
            assert_eq!(Vector3::new(row[1], row[2], row[3]), a, "{name} row {k}");
            assert_eq!(row[0], eph.t_s(k));
        }
        if name == "gnss-srp" {
            // Sun + Moon + SRP on a GPS orbit: ~5e-9 km/s^2 lunisolar, ~1e-10 SRP.
            let mean = rows
                .iter()
                .map(|r| (r[1] * r[1] + r[2] * r[2] + r[3] * r[3]).sqrt())
                .sum::<f64>()
                / rows.len() as f64;
            assert!(
                mean > 1e-9 && mean < 1e-8,
                "hidden acceleration magnitude {mean:e}"
            );
        }
    }
}

#[test]
fn position_noise_has_the_requested_sigma() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sim");
    let clean = &read(&dir.join("leo-coast.csv"), &ReadOptions::default())
        .unwrap()
        .ephemerides[0];
    for (file, sigma) in [("leo-coast-1m.csv", 0.001), ("leo-coast-10m.csv", 0.010)] {
        let noisy = &read(&dir.join(file), &ReadOptions::default())
            .unwrap()
            .ephemerides[0];
        assert!(
            noisy.velocities.is_none(),
            "noisy output carries t, x, y, z only"
        );
        let d: Vec<f64> = noisy
            .positions
            .iter()
            .zip(&clean.positions)
            .flat_map(|(a, b)| (a - b).iter().copied().collect::<Vec<_>>())
            .collect();
        let n = d.len() as f64;
        let mean = d.iter().sum::<f64>() / n;
        let sd = (d.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0)).sqrt();
        // 6483 draws: the sample sd has relative sd 1/sqrt(2n) = 0.9 %; 5 of those. The mean
        // has sd sigma/sqrt(n) = 1.2 % of sigma; 5 of those.
        assert_close(
            &format!("{file} sd"),
            sigma,
            sd,
            Tolerance::new(0.0, 5.0 / (2.0 * n).sqrt()),
        );
        assert!(mean.abs() < 5.0 * sigma / n.sqrt(), "{file} mean {mean}");
        let text = std::fs::read_to_string(dir.join(file)).unwrap();
        assert!(text.contains("seed"), "the seed is recorded in the header");
    }
}

#[test]
fn simulate_regenerates_every_fixture_byte_for_byte() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().unwrap();
    let mut checked = 0;
    for entry in std::fs::read_dir(root.join("fixtures/scenarios")).unwrap() {
        let s = entry.unwrap().path();
        let name = s.file_stem().unwrap().to_string_lossy().into_owned();
        let mut runs: Vec<(&str, Vec<&str>)> = vec![
            ("", vec![]),
            ("-1m", vec!["--noise-km", "0.001", "--seed", "1"]),
            ("-10m", vec!["--noise-km", "0.010", "--seed", "2"]),
        ];
        if name == "leo-doris-impulses" {
            runs.push(("-2cm", vec!["--noise-km", "0.00002", "--seed", "3"]));
        }
        for (suffix, extra) in runs {
            let out = tmp.path().join(format!("{name}{suffix}.csv"));
            let truth = tmp.path().join(format!("{name}-truth.csv"));
            let mut args: Vec<String> = vec![
                "simulate".into(),
                s.to_string_lossy().into(),
                "--out".into(),
                out.to_string_lossy().into(),
            ];
            if suffix.is_empty() {
                args.push("--truth".into());
                args.push(truth.to_string_lossy().into());
            }
            args.extend(extra.iter().map(|x| x.to_string()));
            let st = std::process::Command::new(common::kappa_bin())
                .args(&args)
                .output()
                .unwrap();
            assert_eq!(
                st.status.code(),
                Some(0),
                "{}",
                String::from_utf8_lossy(&st.stderr)
            );
            let expect =
                std::fs::read(root.join(format!("fixtures/sim/{name}{suffix}.csv"))).unwrap();
            assert!(
                std::fs::read(&out).unwrap() == expect,
                "fixtures/sim/{name}{suffix}.csv differs; run fixtures/regenerate.sh"
            );
            if suffix.is_empty() {
                let expect =
                    std::fs::read(root.join(format!("fixtures/sim/{name}-truth.csv"))).unwrap();
                assert!(
                    std::fs::read(&truth).unwrap() == expect,
                    "fixtures/sim/{name}-truth.csv differs"
                );
            }
            checked += 1;
        }
        // Every fixture is under 1 MB.
        for f in std::fs::read_dir(root.join("fixtures/sim")).unwrap() {
            assert!(f.unwrap().metadata().unwrap().len() < 1_000_000);
        }
    }
    assert!(checked >= 15, "{checked}");
}

#[test]
fn scenario_errors_are_located() {
    let bad = "name = \"x\"\nepoch = \"2024-03-01T00:00:00 UTC\"\nspan_s = 100.0\nstep_s = -1.0\n[initial.keplerian]\na_km = 7000.0\ne = 0.0\ni_deg = 0.0\nraan_deg = 0.0\nargp_deg = 0.0\nnu_deg = 0.0\n";
    let err = match Scenario::parse(Path::new("bad.toml"), bad) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("negative step accepted"),
    };
    assert!(
        err.contains("bad.toml:4") && err.contains("step_s > 0"),
        "{err}"
    );
    let bad = bad.replace("step_s = -1.0", "step_s = 10.0\nwarp = 9");
    let err = match Scenario::parse(Path::new("bad.toml"), &bad) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("unknown key accepted"),
    };
    assert!(err.contains("bad.toml:5") && err.contains("warp"), "{err}");
    let bad = bad.replace("warp = 9\n", "known = \"zonal:9\"\n");
    let err = match Scenario::parse(Path::new("bad.toml"), &bad) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("zonal:9 accepted"),
    };
    assert!(
        err.contains("bad.toml:5") && err.contains("degree must be 2..6"),
        "{err}"
    );
}

#[test]
fn cr3bp_conserves_the_jacobi_constant() {
    use kappa::dynamics::special::Cr3bp;
    let sys = Cr3bp::earth_moon();
    let d = Dynamics::new(vec![Box::new(sys)]);
    let (r, v) = sys.to_km(
        &Vector3::new(0.507_849_415, 0.866_025_403_784_439, 0.0),
        &Vector3::zeros(),
    );
    let outputs: Vec<f64> = (0..=90).map(|k| k as f64 * 86_400.0).collect();
    let traj = integrate(
        &[&d],
        epoch(),
        [r.x, r.y, r.z, v.x, v.y, v.z, 1.0],
        &outputs,
        &IntegratorSettings::default(),
    )
    .unwrap();
    let c = |y: &kappa::simulate::State7| {
        let (rn, vn) = sys.to_normalised(
            &Vector3::new(y[0], y[1], y[2]),
            &Vector3::new(y[3], y[4], y[5]),
        );
        sys.jacobi(&rn, &vn)
    };
    let c0 = c(&traj.states[0]);
    for (t, y) in traj.t_s.iter().zip(&traj.states) {
        // The issue's bound, 1e-10 relative, at rtol 1e-12 over 90 days (21 normalised time units).
        assert_close(
            &format!("Jacobi constant at {t} s"),
            c0,
            c(y),
            Tolerance::new(0.0, 1e-10),
        );
    }
    // A tadpole: the libration stays on the L4 side, between the Moon (0 deg) and L3
    // (180 deg) as seen from the barycentre, and at about the Moon's distance.
    for y in &traj.states {
        let (rn, _) = sys.to_normalised(&Vector3::new(y[0], y[1], y[2]), &Vector3::zeros());
        let angle = rn.y.atan2(rn.x).to_degrees();
        assert!(
            angle > 10.0 && angle < 170.0,
            "left the tadpole region: {angle} deg"
        );
        // Measured: 0.897 to 1.065 L over the 90 days.
        assert!((rn.norm() - 1.0).abs() < 0.15, "{}", rn.norm());
    }
}

#[test]
fn clohessy_wiltshire_closed_form_matches_integration_and_the_exact_dynamics() {
    use kappa::dynamics::special::Hill;
    let a = 42_164.17;
    let lin = Hill {
        a_km: a,
        mu: MU_EARTH,
        linear: true,
    };
    let exact = Hill {
        a_km: a,
        mu: MU_EARTH,
        linear: false,
    };
    let (r0, v0) = (
        Vector3::new(1.0, -2.0, 0.5),
        Vector3::new(1e-5, -2e-4, 3e-5),
    );
    let outputs: Vec<f64> = (0..=24).map(|k| k as f64 * 3600.0).collect();
    let y0 = [r0.x, r0.y, r0.z, v0.x, v0.y, v0.z, 1.0];
    let d_lin = Dynamics::new(vec![Box::new(lin)]);
    let d_ex = Dynamics::new(vec![Box::new(exact)]);
    let tl = integrate(
        &[&d_lin],
        epoch(),
        y0,
        &outputs,
        &IntegratorSettings::default(),
    )
    .unwrap();
    let te = integrate(
        &[&d_ex],
        epoch(),
        y0,
        &outputs,
        &IntegratorSettings::default(),
    )
    .unwrap();
    for k in 0..outputs.len() {
        let (rc, _) = lin.cw_solution(&r0, &v0, outputs[k]);
        let yl = &tl.states[k];
        let rl = Vector3::new(yl[0], yl[1], yl[2]);
        // Integration of the linear equations against their closed form: tolerance-level.
        assert!(
            (rl - rc).norm() < 1e-8,
            "t {}: {}",
            outputs[k],
            (rl - rc).norm()
        );
        // The exact relative dynamics depart from CW by O(rho^2 / a): a few metres at most
        // for a 2 km separation over a day (rho^2/a = 1e-4 km, grown by the drift terms).
        let ye = &te.states[k];
        let re = Vector3::new(ye[0], ye[1], ye[2]);
        assert!(
            (re - rc).norm() < 5e-3,
            "t {}: exact vs CW {}",
            outputs[k],
            (re - rc).norm()
        );
    }
}

#[test]
fn earth_fixed_integration_with_rotation_terms_matches_inertial() {
    use kappa::dynamics::special::RotatingFrame;
    let w = Vector3::new(0.0, 0.0, kappa::frames::EARTH_ROTATION_RATE_RAD_S);
    let el = Elements {
        a_km: 7000.0,
        e: 0.01,
        i_deg: 40.0,
        raan_deg: 0.0,
        argp_deg: 0.0,
        nu_deg: 0.0,
    };
    let (r0, v0) = el.to_state(MU_EARTH).unwrap();
    // Frames coincide at t = 0; the rotating velocity lacks w x r.
    let vr0 = v0 - w.cross(&r0);
    let outputs: Vec<f64> = (0..=12).map(|k| k as f64 * 600.0).collect();
    let inertial = Dynamics::new(vec![Box::new(TwoBody { mu: MU_EARTH })]);
    let rotating = Dynamics::new(vec![
        Box::new(TwoBody { mu: MU_EARTH }),
        Box::new(RotatingFrame { omega_rad_s: w }),
    ]);
    let ti = integrate(
        &[&inertial],
        epoch(),
        [r0.x, r0.y, r0.z, v0.x, v0.y, v0.z, 1.0],
        &outputs,
        &IntegratorSettings::default(),
    )
    .unwrap();
    let tr = integrate(
        &[&rotating],
        epoch(),
        [r0.x, r0.y, r0.z, vr0.x, vr0.y, vr0.z, 1.0],
        &outputs,
        &IntegratorSettings::default(),
    )
    .unwrap();
    for k in 0..outputs.len() {
        let th = w.z * outputs[k];
        let (s, c) = th.sin_cos();
        let y = &tr.states[k];
        let back = Vector3::new(c * y[0] - s * y[1], s * y[0] + c * y[1], y[2]);
        let yi = &ti.states[k];
        assert!(
            (back - Vector3::new(yi[0], yi[1], yi[2])).norm() < 1e-7,
            "t {}",
            outputs[k]
        );
    }
}

#[test]
fn a_scenario_moon_carries_a_lunar_orbiter_along_its_kepler_orbit() {
    // A [moon] on its circular Earth orbit (the MoonSail Moon), and a vehicle on a circle of
    // d = 2000 km about it. After one lunar period (2 pi sqrt(d^3 / mu_Moon) = 8026 s) the
    // vehicle is back where it started relative to the Moon, up to the Earth's tide
    // (2 mu_E d / R^3 = 2.9e-8 km/s^2, over T^2 = 6.4e7 s^2: about 2 km; measured 0.18 km):
    // 20 km allowed. A
    // static Moon, a Moon moving the wrong way or a wrong sign of its pull would leave the
    // vehicle thousands of km off (the Moon moves 8200 km in that time).
    let (d, mu_m) = (2000.0f64, 4902.78f64);
    let (big_r, w) = (382_050.0f64, 1.021_429_85f64 / 382_050.0);
    let vc = (mu_m / d).sqrt();
    let period = 2.0 * std::f64::consts::PI * (d.powi(3) / mu_m).sqrt();
    let text = format!(
        r#"name = "lunar-orbiter"
epoch = "2024-03-01T00:00:00 UTC"
span_s = {period}
step_s = {period}
known = ""
[initial.cartesian]
position_km = [{}, 0.0, 0.0]
velocity_km_s = [0.0, {}, 0.0]
[moon]
position_km = [{big_r}, 0.0, 0.0]
velocity_km_s = [0.0, 1.02142985, 0.0]
mu_km3_s2 = {mu_m}
"#,
        big_r + d,
        1.021_429_85 + vc
    );
    let path = Path::new("lunar-orbiter.toml");
    let p = Scenario::parse(path, &text).unwrap();
    let sim = kappa::simulate::run(&p, &Noise::default(), path).unwrap();
    let e = &sim.ephemeris;
    let last = e.len() - 1;
    let t = e.offsets_ns[last] as f64 * 1e-9;
    assert!((t - period).abs() < 1e-6);
    let moon = Vector3::new(big_r * (w * t).cos(), big_r * (w * t).sin(), 0.0);
    let rel = e.positions[last] - moon;
    assert!(
        (rel - Vector3::new(d, 0.0, 0.0)).norm() < 20.0,
        "relative position after one lunar period: {rel}"
    );
    // A Moon given at the start of a phase the scenario does not have is refused (and
    // `kappa simulate` refuses phases).
    let phased = text.replace("mu_km3_s2", "at_phase = \"x\"\nmu_km3_s2");
    let err = Scenario::parse(path, &phased)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        err.contains("lunar-orbiter.toml:") && err.contains("[[phase]]"),
        "{err}"
    );
}

#[test]
fn a_hidden_tether_pushes_with_its_current_across_the_field() {
    // `kappa simulate` with a tether of 3 km carrying 0.5 A on 300 kg: the truth at each
    // sample is horizontal and perpendicular to the field (to rounding), non-zero, and within
    // I L 2 B0 (R/r)^3 / m (the dipole's largest |B| at that radius is the pole's).
    let dir = tempfile::tempdir().unwrap();
    let scenario = r#"name = "tether"
epoch = "2024-03-01T00:00:00 UTC"
span_s = 6000.0
step_s = 60.0
mass_kg = 300.0
[initial.cartesian]
position_km = [7078.1363, 0.0, 0.0]
velocity_km_s = [0.0, 5.306332127728183, 5.306332127728182]
[[hidden]]
type = "tether"
length_m = 3000.0
current_a = 0.5
"#;
    std::fs::write(dir.path().join("t.toml"), scenario).unwrap();
    let out = common::kappa(
        &[
            "simulate",
            "t.toml",
            "--out",
            "t.csv",
            "--truth",
            "truth.csv",
            "--velocities",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", common::text(&out.stderr));
    let eph = &read(&dir.path().join("t.csv"), &ReadOptions::default())
        .unwrap()
        .ephemerides[0];
    let truth = std::fs::read_to_string(dir.path().join("truth.csv")).unwrap();
    let rows: Vec<Vec<f64>> = truth
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('t'))
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), eph.len());
    for (k, row) in rows.iter().enumerate() {
        let a = Vector3::new(row[1], row[2], row[3]);
        let r = eph.positions[k];
        let b = kappa::dynamics::magnetic::dipole_field(eph.epoch(k), &r);
        let bound = 0.5 * 3000.0 * 2.0 * 2.9805e-5 * (6371.2 / r.norm()).powi(3) / 300.0 * 1e-3;
        assert!(a.norm() <= bound && a.norm() > 0.0, "row {k}: {a}");
        assert!(
            a.dot(&r).abs() < 1e-12 * a.norm() * r.norm(),
            "row {k}: not horizontal"
        );
        assert!(
            a.dot(&b).abs() < 1e-12 * a.norm() * b.norm(),
            "row {k}: along the field"
        );
    }
    // A tether with no length is refused at its key.
    std::fs::write(
        dir.path().join("bad.toml"),
        scenario.replace("length_m = 3000.0", "length_m = 0.0"),
    )
    .unwrap();
    let out = common::kappa(&["simulate", "bad.toml", "--out", "b.csv"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(common::text(&out.stderr).contains("length_m"));
}

#[test]
fn a_cr3bp_mass_parameter_is_used_and_checked() {
    let dir = tempfile::tempdir().unwrap();
    let body = "world = \"cr3bp\"\nepoch = \"2024-03-01T00:00:00 TT\"\nspan_s = 864000.0\nstep_s = 86400.0\n";
    let write = |name: &str, extra: &str| {
        let p = dir.path().join(format!("{name}.toml"));
        std::fs::write(
            &p,
            format!(
                "name = \"{name}\"\n{body}{extra}[initial.normalised]\nposition = [0.5, 0.8, 0.0]\nvelocity = [0.0, 0.0, 0.0]\n"
            ),
        )
        .unwrap();
        p
    };
    // The same start under two mass parameters: the orbits differ (the Moon pulls harder).
    let mut finals = Vec::new();
    for (name, extra) in [
        ("dflt", ""),
        ("paper", "[cr3bp]\nmu = 0.012148601695944799\n"),
    ] {
        let p = write(name, extra);
        let out = dir.path().join(format!("{name}.csv"));
        let o = common::kappa(
            &[
                "simulate",
                p.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            dir.path(),
        );
        assert_eq!(o.status.code(), Some(0), "{}", common::text(&o.stderr));
        finals.push(
            std::fs::read_to_string(&out)
                .unwrap()
                .lines()
                .last()
                .unwrap()
                .to_string(),
        );
    }
    assert_ne!(finals[0], finals[1], "[cr3bp] mu changed nothing");
    // Outside (0, 0.5], or in another world: refused with the line and what is expected.
    for (name, extra, expected) in [
        ("big", "[cr3bp]\nmu = 0.7\n", "[cr3bp] mu in (0, 0.5]"),
        ("neg", "[cr3bp]\nmu = -0.01\n", "[cr3bp] mu in (0, 0.5]"),
    ] {
        let p = write(name, extra);
        let o = common::kappa(
            &["simulate", p.to_str().unwrap(), "--out", "x.csv"],
            dir.path(),
        );
        let err = common::text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(expected) && err.contains(":7:"), "{err}");
    }
    let p = dir.path().join("earth.toml");
    std::fs::write(
        &p,
        "name = \"e\"\nepoch = \"2024-03-01T00:00:00 UTC\"\nspan_s = 60.0\nstep_s = 60.0\n[cr3bp]\nmu = 0.01\n[initial.cartesian]\nposition_km = [7000.0, 0.0, 0.0]\nvelocity_km_s = [0.0, 7.5, 0.0]\n",
    )
    .unwrap();
    let o = common::kappa(
        &["simulate", p.to_str().unwrap(), "--out", "y.csv"],
        dir.path(),
    );
    let err = common::text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("[cr3bp] only with world = \"cr3bp\""), "{err}");
}
