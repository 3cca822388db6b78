//! The forward engine: zero control for a Keplerian orbit held to its own geometry, the J2
//! part a held circle must cancel, Baumgarte stabilisation, and the CLI.

#![allow(clippy::needless_range_loop)]

mod common;

use std::path::Path;

use kappa::control::run_controlled;
use kappa::dynamics::gravity::Zonal;
use kappa::dynamics::{ForceModel, StateContext};

const CIRCLE: &str = r#"
name = "circle"
epoch = "2024-03-01T00:00:00 UTC"
span_s = 86400.0
step_s = 60.0
known = "KNOWN"
[initial.keplerian]
a_km = 7000.0
e = 0.0
i_deg = 45.0
raan_deg = 0.0
argp_deg = 0.0
nu_deg = 0.0
"#;

#[test]
fn a_keplerian_circle_held_to_its_own_curvature_needs_no_control() {
    let text = CIRCLE.replace("KNOWN", "")
        + "[[constraint]]\ntype = \"curvature\"\nradius_km = 7000.0\n[[constraint]]\ntype = \"angular-momentum-rate\"\nalpha_km2_s2 = 0.0\n";
    let run = run_controlled(Path::new("circle.toml"), &text).unwrap();
    let worst = run.control.iter().map(|u| u.norm()).fold(0.0, f64::max);
    // Two-body gravity is 8.1e-3 km/s^2 here; the control is zero to rounding of that.
    assert!(worst < 1e-14, "largest |u| {worst:e}");
    assert!(run.residual.iter().all(|&r| r < 1e-12));
}

#[test]
fn a_circle_held_under_j2_cancels_exactly_the_j2_it_removes() {
    let text = CIRCLE.replace("KNOWN", "j2")
        + "[[constraint]]\ntype = \"hold-radius\"\nradius_km = 7000.0\nzeta = 1.0\nomega_rad_s = 0.01\n[[constraint]]\ntype = \"hold-plane\"\nzeta = 1.0\nomega_rad_s = 0.01\n[[constraint]]\ntype = \"speed-rate\"\nkm_s2 = 0.0\n";
    let run = run_controlled(Path::new("circle.toml"), &text).unwrap();
    let e = &run.ephemeris;
    let v = e.velocities.as_ref().unwrap();
    let ctx = StateContext {
        epoch: e.epoch(0),
        t_s: 0.0,
        r: e.positions[0],
        v: v[0],
        mass_kg: 1000.0,
        arc_km: 0.0,
        angle_rad: 0.0,
    };
    let aj2 = Zonal::new(2).acceleration(&ctx);
    // On the exact circle the three rows fix q'' to the two-body centripetal acceleration, so
    // u = -a_J2 in all three directions.
    assert!(
        (run.control[0] + aj2).norm() < 1e-15,
        "{} vs {}",
        run.control[0],
        -aj2
    );
    // Along the day the radius stays held.
    let drift = e
        .positions
        .iter()
        .map(|r| (r.norm() - 7000.0).abs())
        .fold(0.0, f64::max);
    assert!(drift < 1e-6, "radius drift {drift:e} km");
}

#[test]
fn baumgarte_stabilisation_reduces_the_radius_drift() {
    let hold = |zeta: f64, omega: f64| {
        let text = CIRCLE.replace("KNOWN", "j2")
            + &format!(
                "[[constraint]]\ntype = \"hold-radius\"\nradius_km = 7000.0\nzeta = {zeta}\nomega_rad_s = {omega}\n[[constraint]]\ntype = \"angular-momentum-rate\"\nalpha_km2_s2 = 0.0\n"
            );
        let run = run_controlled(Path::new("circle.toml"), &text).unwrap();
        let drift = run
            .ephemeris
            .positions
            .iter()
            .map(|r| (r.norm() - 7000.0).abs())
            .fold(0.0, f64::max);
        // The run reports the same drift (its states are the ephemeris's).
        assert_eq!(run.drift.len(), 1);
        let d = &run.drift[0];
        assert_eq!((d.constraint, d.unit, d.zeta), ("hold-radius", "km", zeta));
        assert!(
            (d.max_abs - drift).abs() <= 1e-12 * 7000.0,
            "{} vs {drift}",
            d.max_abs
        );
        assert!(
            run.ephemeris
                .comments
                .iter()
                .any(|c| c.starts_with("drift of hold-radius")),
            "{:?}",
            run.ephemeris.comments
        );
        drift
    };
    let free = hold(0.0, 0.0);
    let held = hold(1.0, 0.01);
    eprintln!("radius drift over a day: unstabilised {free:e} km, stabilised {held:e} km");
    // The acceleration-level constraint integrates its own error (tolerance 1e-12 per step,
    // growing with time); the stabilised one damps it in ~100 s. Measured: 2.6e-9 km against
    // 4.5e-12 km over the day, a factor 570; a factor 10 at least is required.
    assert!(
        held * 10.0 < free.max(1e-300) || held < 1e-9,
        "free {free:e}, held {held:e}"
    );
}

/// Runs `kappa control SCENARIO --out t.csv --control c.csv --plot plots` in a fresh
/// directory, asserts it succeeded, and returns the directory and the standard output.
fn control_cli(scenario: &Path) -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(common::kappa_bin())
        .args([
            "control",
            scenario.to_str().unwrap(),
            "--out",
            "t.csv",
            "--control",
            "c.csv",
            "--plot",
            "plots",
        ])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (dir, String::from_utf8_lossy(&out.stdout).into_owned())
}

#[test]
fn control_cli_writes_trajectory_history_and_plots() {
    let scenario =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/control/circle-hold-j2.toml");
    let (dir, _) = control_cli(&scenario);
    let c = std::fs::read_to_string(dir.path().join("c.csv")).unwrap();
    assert!(c.contains("t,ux,uy,uz,ur,ut,un,u,dv,rank,residual"));
    assert!(
        dir.path().join("plots/control.svg").exists()
            && dir.path().join("plots/curvature.svg").exists()
    );
    // The J2 held away for a day at 7000 km costs ~1e-5 km/s^2 x 86400 s ~ 0.9 km/s.
    let last: Vec<f64> = c
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    assert!(last[8] > 0.5 && last[8] < 1.5, "dv {}", last[8]);
    // simulate refuses a constrained scenario rather than ignoring the constraints.
    let p = kappa::simulate::Scenario::read(&scenario).unwrap();
    let err = kappa::simulate::run(&p, &kappa::simulate::Noise::default(), &scenario)
        .err()
        .expect("refused");
    assert!(err.to_string().contains("kappa control"), "{err}");
    // No Moon, no moon.svg.
    assert!(!dir.path().join("plots/moon.svg").exists());
}

#[test]
fn control_cli_reports_phases_and_plots_the_distance_from_the_moon() {
    let scenario =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/paper/moonsail-capture.toml");
    let (dir, stdout) = control_cli(&scenario);
    assert!(
        stdout.contains("phase approach circle: t = 0.000000 to ")
            && stdout.contains("(ended by the earth-moon-line event)")
            && stdout.contains("phase insertion spiral:")
            && stdout.contains("moon: phased so that phase insertion spiral starts"),
        "{stdout}"
    );
    assert!(dir.path().join("plots/moon.svg").exists());
    // The trajectory file carries the same lines as comments.
    let t = std::fs::read_to_string(dir.path().join("t.csv")).unwrap();
    assert!(t.contains("# comment phase insertion spiral:"), "{t:.2000}");
}

#[test]
fn a_hill_frame_circle_needs_the_clohessy_wiltshire_closed_form_control() {
    // A chaser held on a 5 km circle about a GEO target, in the target's radial/along-track
    // plane, at a constant rate, under the linear CW dynamics. On rho = R (cos wt, sin wt, 0)
    // the required acceleration is -w^2 rho, so the control is
    // u = -w^2 rho - (3 n^2 x + 2 n y', -2 n x', -n^2 z).
    let (r, w) = (5.0_f64, 2e-4_f64);
    let text = format!(
        r#"
name = "hill-circle"
world = "hill"
epoch = "2024-03-01T00:00:00 UTC"
span_s = 86400.0
step_s = 300.0
[hill]
target_a_km = 42164.17
linear = true
[initial.cartesian]
position_km = [{r}, 0.0, 0.0]
velocity_km_s = [0.0, {v}, 0.0]
[[constraint]]
type = "hold-radius"
radius_km = {r}
zeta = 1.0
omega_rad_s = 0.001
[[constraint]]
type = "hold-plane"
zeta = 1.0
omega_rad_s = 0.001
[[constraint]]
type = "speed-rate"
km_s2 = 0.0
"#,
        v = r * w
    );
    let run = run_controlled(Path::new("hill-circle.toml"), &text).unwrap();
    let n = (kappa::dynamics::MU_EARTH / 42_164.17f64.powi(3)).sqrt();
    let e = &run.ephemeris;
    let vel = e.velocities.as_ref().unwrap();
    let mut worst = 0.0f64;
    for k in 0..e.len() {
        let (p, v) = (e.positions[k], vel[k]);
        let cw = nalgebra::Vector3::new(
            3.0 * n * n * p.x + 2.0 * n * v.y,
            -2.0 * n * v.x,
            -n * n * p.z,
        );
        let expected = -w * w * p - cw;
        worst = worst.max((run.control[k] - expected).norm() / expected.norm());
    }
    // The held circle stays exact to the integration (radius drift < 1e-9 km), so the
    // control matches the closed form to ~1e-9 relative; 1e-6 allowed.
    assert!(worst < 1e-6, "largest relative difference {worst:e}");
    let drift = e
        .positions
        .iter()
        .map(|p| (p.norm() - r).abs())
        .fold(0.0, f64::max);
    assert!(drift < 1e-9, "radius drift {drift:e} km");
}

#[test]
fn a_fixed_hill_offset_needs_the_clohessy_wiltshire_closed_form_control() {
    // Held at rest at an offset (2, -3, 1) km from a GEO target under linear CW: the natural
    // relative acceleration at rest is (3 n^2 x, 0, -n^2 z), so the control is its negative.
    let text = r#"
name = "hill-offset"
world = "hill"
epoch = "2024-03-01T00:00:00 UTC"
span_s = 86400.0
step_s = 600.0
[hill]
target_a_km = 42164.17
linear = true
[initial.cartesian]
position_km = [2.0, -3.0, 1.0]
velocity_km_s = [0.0, 1e-9, 0.0]
[[constraint]]
type = "hold-offset"
offset_km = [2.0, -3.0, 1.0]
zeta = 1.0
omega_rad_s = 0.001
"#;
    let run = run_controlled(Path::new("hill-offset.toml"), text).unwrap();
    let n = (kappa::dynamics::MU_EARTH / 42_164.17f64.powi(3)).sqrt();
    let expected = nalgebra::Vector3::new(-3.0 * n * n * 2.0, 0.0, n * n * 1.0);
    // The initial 1e-9 km/s (needed for an orbit normal) is damped within ~1e4 s; after a
    // half day the state is at rest to rounding and the control equals the closed form to
    // 1e-9 relative (1e-6 allowed).
    for (k, t) in run.ephemeris.times_s().iter().enumerate() {
        if *t >= 43200.0 {
            let u = run.control[k];
            assert!(
                (u - expected).norm() < 1e-6 * expected.norm(),
                "t = {t}: {u:?} vs {expected:?}"
            );
        }
    }
    let d = &run.drift[0];
    assert_eq!(d.constraint, "hold-offset");
    // Drift: at most the initial velocity's excursion before damping, 1e-9 km/s x ~1e3 s.
    assert!(d.max_abs < 1e-5 && d.final_value.abs() < 1e-9, "{d:?}");
}

#[test]
fn a_latitude_controlled_orbit_stays_on_its_parallel() {
    // Start at 30 deg N moving east at the local circular speed, hold latitude, radius and speed:
    // a small circle of latitude, which gravity alone cannot keep.
    let (r, lat) = (7000.0_f64, 30.0_f64.to_radians());
    let v = (kappa::dynamics::MU_EARTH / r).sqrt();
    let text = format!(
        r#"
name = "latitude"
epoch = "2024-03-01T00:00:00 UTC"
span_s = 21600.0
step_s = 60.0
[initial.cartesian]
position_km = [{x}, 0.0, {z}]
velocity_km_s = [0.0, {v}, 0.0]
[[constraint]]
type = "hold-latitude"
latitude_deg = 30.0
zeta = 1.0
omega_rad_s = 0.01
[[constraint]]
type = "hold-radius"
radius_km = {r}
zeta = 1.0
omega_rad_s = 0.01
[[constraint]]
type = "speed-rate"
km_s2 = 0.0
"#,
        x = r * lat.cos(),
        z = r * lat.sin()
    );
    let run = run_controlled(Path::new("latitude.toml"), &text).unwrap();
    let drift = run
        .ephemeris
        .positions
        .iter()
        .map(|p| (p.z / p.norm() - lat.sin()).abs())
        .fold(0.0, f64::max);
    assert!(drift < 1e-9, "latitude drift {drift:e}");
    // The control supplies the missing centripetal part along the Earth's axis: |u| is about
    // (v^2 / (r cos lat)) sin(lat) ~ 4.6e-3 km/s^2 in that direction plus the balance of gravity.
    let u0 = run.control[0].norm();
    assert!(u0 > 1e-3 && u0 < 1e-2, "|u| {u0:e}");
}

#[test]
fn the_ed_tether_spiral_case_reaches_about_1700_km_in_5_days() {
    let scenario =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/paper/ed-tether-spiral.toml");
    let run = run_controlled(&scenario, &std::fs::read_to_string(&scenario).unwrap()).unwrap();
    let r_end = run.ephemeris.positions.last().unwrap().norm();
    // docs/paper-cases.md: 8071.7 km after 5 days (1693 km altitude).
    assert!((r_end - 8071.7).abs() < 1.0, "{r_end}");
    // A spiral at circular speed costs exactly the change of circular speed.
    let mu = kappa::dynamics::MU_EARTH;
    let expected = (mu / 7078.1363f64).sqrt() - (mu / r_end).sqrt();
    let dv = *run.delta_v_km_s.last().unwrap();
    assert!(
        (dv - expected).abs() < 0.01 * expected,
        "dv {dv} vs {expected}"
    );
    // The plane stays frozen.
    let n0 = run.ephemeris.positions[0]
        .cross(&run.ephemeris.velocities.as_ref().unwrap()[0])
        .normalize();
    assert!(
        run.ephemeris
            .positions
            .iter()
            .all(|p| (p.dot(&n0)).abs() < 1e-6)
    );
}

#[test]
fn the_leo_to_geo_spiral_costs_the_change_of_circular_speed() {
    // fixtures/paper/leo-geo-spiral.toml: a log spiral flown at circular speed; its delta-V
    // must equal sqrt(mu/r0) - sqrt(mu/r_end) (the control is along-track and the speed stays
    // circular). Integrated at rtol 1e-12 with the trapezoid delta-V at 600 s: 1e-4 relative
    // allowed (the trapezoid's error on the smooth |u| is ~1e-7 of it).
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("fixtures/paper/leo-geo-spiral.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let run = run_controlled(&path, &text).unwrap();
    let mu = kappa::dynamics::MU_EARTH;
    let r_end = run.ephemeris.positions.last().unwrap().norm();
    let expected = (mu / 6578.0).sqrt() - (mu / r_end).sqrt();
    let dv = *run.delta_v_km_s.last().unwrap();
    assert!(
        (dv - expected).abs() < 1e-4 * expected,
        "{dv} vs {expected}"
    );
    // It reaches GEO radius within the last sample's climb (dr/dt there ~ 0.03 km/s x 600 s).
    assert!((r_end - 42164.17).abs() < 40.0, "{r_end}");
}

#[test]
fn the_hill_frame_rendezvous_sequence_runs_its_phases() {
    // fixtures/paper/rpo-hill.toml (Table 8): four phases, 100 km -> 50 km -> 5 km.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("fixtures/paper/rpo-hill.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let run = run_controlled(&path, &text).unwrap();
    let e = &run.ephemeris;
    let radius_at = |t: f64| e.positions[(t / 300.0) as usize].norm();
    // At each phase end the Baumgarte-held radius has settled to rounding (the transients
    // at phase entry decay as exp(-1e-3 t): e^-86 by the end of a phase).
    for (t, r) in [
        (86400.0, 100.0),
        (172800.0, 50.0),
        (259200.0, 50.0),
        (345600.0, 5.0),
    ] {
        assert!(
            (radius_at(t) - r).abs() < 1e-9,
            "t = {t}: {} km",
            radius_at(t)
        );
    }
    // Mid-spiral the radius is the geometric mean of its ends (a log spiral at constant rate).
    assert!((radius_at(129600.0) - (100.0f64 * 50.0).sqrt()).abs() < 1e-6);
    // One drift entry per holonomic constraint and phase: the plane, two holds, two profiles.
    let names: Vec<(&str, Option<&str>)> = run
        .drift
        .iter()
        .map(|d| (d.constraint, d.phase.as_deref()))
        .collect();
    assert_eq!(
        names,
        [
            ("hold-plane", None),
            ("hold-radius", Some("loiter at 100 km")),
            ("radius-profile", Some("spiral 100 to 50 km")),
            ("hold-radius", Some("loiter at 50 km")),
            ("radius-profile", Some("spiral 50 to 5 km")),
        ]
    );
    // A phase list out of order is refused with its line.
    let bad = text.replacen("until_s = 172800.0", "until_s = 1000.0", 1);
    let err = match run_controlled(&path, &bad) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("accepted phases out of order"),
    };
    assert!(
        err.contains("rpo-hill.toml:") && err.contains("increasing order"),
        "{err}"
    );
}

#[test]
fn the_geo_cluster_rings_cost_the_closed_form_delta_v_per_day() {
    // The paper's Table 9 cluster, one satellite per ring (fixtures/paper/geo-cluster-*.toml):
    // a circle of radius R about the node, in a disk tilted phi from the y-z plane (normal
    // towards 30 deg N), turning at the node's mean motion n. Along that circle the
    // Clohessy-Wiltshire control is u = n^2 R (sin(nt) (2 + 4 sin phi), -cos(nt) (1 + 2 sin
    // phi), 0), so the day's delta-V is n^2 R times the integral of its norm. The exact
    // relative dynamics differ from CW by ~R / a = 4e-6; the integration and the Baumgarte
    // terms by far less: 1e-4 allowed. The cost is linear in R.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let n = (kappa::dynamics::MU_EARTH / 42_164.17f64.powi(3)).sqrt();
    let re = kappa::dynamics::R_EARTH;
    let phi = (re * 0.5).atan2(42_164.17 - re * 30f64.to_radians().cos());
    let (a, b) = (2.0 + 4.0 * phi.sin(), 1.0 + 2.0 * phi.sin());
    // Simpson's rule on 20000 intervals over one day.
    let m = 20_000;
    let h = 86_400.0 / m as f64;
    let integral: f64 = (0..=m)
        .map(|k| {
            let t = k as f64 * h;
            let w = if k == 0 || k == m {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            };
            w * ((a * (n * t).sin()).powi(2) + (b * (n * t).cos()).powi(2)).sqrt()
        })
        .sum::<f64>()
        * h
        / 3.0;
    let mut per_metre = Vec::new();
    for ring in [50, 100, 150] {
        let path = root.join(format!("fixtures/paper/geo-cluster-{ring}m.toml"));
        let run = run_controlled(&path, &std::fs::read_to_string(&path).unwrap()).unwrap();
        let dv = *run.delta_v_km_s.last().unwrap();
        let r_km = ring as f64 * 1e-3;
        let expected = n * n * r_km * integral;
        assert!(
            (dv / expected - 1.0).abs() < 1e-4,
            "ring {ring} m: {dv:e} km/s vs closed form {expected:e}"
        );
        per_metre.push(dv / ring as f64);
    }
    assert!(
        (per_metre[2] / per_metre[0] - 1.0).abs() < 1e-4,
        "{per_metre:?}"
    );
    // J2 and SRP act on the node and the satellites alike; what differs is their change
    // across the ring. For J2: |a_J2(node + d) - a_J2(node)| with |d| = 150 m, over a day,
    // is below 1e-4 of the outer ring's cost. (SRP on identical satellites differs only
    // with their orientation to the Sun, which the paper does not give.)
    let zonal = Zonal::new(2);
    let node = nalgebra::Vector3::new(42_164.17, 0.0, 0.0);
    let ctx = |r: nalgebra::Vector3<f64>| StateContext {
        epoch: hifitime::Epoch::from_gregorian_utc_at_midnight(2024, 3, 1),
        t_s: 0.0,
        r,
        v: nalgebra::Vector3::new(0.0, 3.0747, 0.0),
        mass_kg: 100.0,
        arc_km: 0.0,
        angle_rad: 0.0,
    };
    let worst = [
        nalgebra::Vector3::new(0.15, 0.0, 0.0),
        nalgebra::Vector3::new(0.0, 0.15, 0.0),
        nalgebra::Vector3::new(0.0, 0.0, 0.15),
    ]
    .iter()
    .map(|d| (zonal.acceleration(&ctx(node + d)) - zonal.acceleration(&ctx(node))).norm())
    .fold(0.0, f64::max);
    let outer = per_metre[2] * 150.0;
    assert!(worst * 86_400.0 < 1e-4 * outer, "{worst:e} km/s^2");
}

/// The Moon's state and the vehicle's relative to it at `t` (the run's phased Moon).
fn relative_to_moon(
    run: &kappa::control::Controlled,
    k: usize,
) -> (
    nalgebra::Vector3<f64>,
    nalgebra::Vector3<f64>,
    nalgebra::Vector3<f64>,
) {
    let e = &run.ephemeris;
    let t = e.offsets_ns[k] as f64 * 1e-9;
    let (sm, sv) = run.moon.expect("a moon").state(t);
    let vel = e.velocities.as_ref().unwrap();
    (sm, e.positions[k] - sm, vel[k] - sv)
}

#[test]
fn the_moonsail_capture_phases_the_moon_and_inserts_at_the_earth_moon_line() {
    // The paper's Table 5 (fixtures/paper/moonsail-capture.toml): hold the Earth-centred
    // circle R = 376310 km until the Earth-Moon line, then circle the Moon at its local
    // circular speed. The Moon's state at insertion is the paper's, so kappa phases it.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("fixtures/paper/moonsail-capture.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let run = run_controlled(&path, &text).unwrap();
    let e = &run.ephemeris;
    assert_eq!(run.phases.len(), 2);
    let (approach, insertion) = (&run.phases[0], &run.phases[1]);
    assert_eq!(approach.event, Some("earth-moon-line"));
    let t_ins = approach.end_s;
    assert_eq!(insertion.start_s, t_ins);
    // The phasing: the Moon is at its given state when the approach ends. The root is found
    // to PHASING_TOL_S, so the Moon is within its speed times that of the given position.
    let moon = run.moon.unwrap();
    assert!((moon.t_ref_s - t_ins).abs() <= kappa::control::PHASING_TOL_S);
    let (sm, sv) = moon.state(t_ins);
    assert!((sm - nalgebra::Vector3::new(382_050.0, 0.0, 0.0)).norm() < 1.1e-5 * 1.0215);
    assert!((sv - nalgebra::Vector3::new(0.0, 1.021_429_85, 0.0)).norm() < 1e-9);
    // The insertion state is a sample, on the Earth-Moon line: the event is located to
    // 1e-6 s, in which the vehicle moves 2.2e-6 km across the line.
    let k_ins = e
        .offsets_ns
        .iter()
        .position(|&ns| (ns as f64 * 1e-9 - t_ins).abs() < 1e-6)
        .expect("the insertion is a sample");
    let r_ins = e.positions[k_ins];
    assert!(sm.cross(&r_ins).norm() / sm.norm() < 1e-5, "{r_ins}");
    assert!(r_ins.dot(&sm) > 0.0);
    // Curvature alone keeps the approach on a circle of radius R through the initial state,
    // whose centre is off the Earth's by |r0| - R (0.202 km) and R gamma0 (0.353 km, the
    // printed state's flight-path angle): |r| stays within their sum of R.
    let (r0, v0) = (e.positions[0], e.velocities.as_ref().unwrap()[0]);
    let gamma0 = (r0.dot(&v0) / (r0.norm() * v0.norm())).asin();
    let bound = (r0.norm() - 376_310.0).abs() + 376_310.0 * gamma0.abs() + 1e-3;
    for k in 0..=k_ins {
        let dr = e.positions[k].norm() - 376_310.0;
        assert!(
            dr.abs() <= bound,
            "sample {k}: |r| - R = {dr} km, bound {bound}"
        );
    }
    // So the insertion is where the approach circle meets the Earth-Moon line: 382050 -
    // 376310 = 5740 km from the Moon, within the same bound (the paper: 4000 km altitude).
    let d_ins = insertion.moon_distance_km.unwrap();
    assert!((d_ins - 5740.0).abs() <= bound, "{d_ins}");
    let (_, dr, dv) = relative_to_moon(&run, k_ins);
    assert!((dr.norm() - d_ins).abs() < 1e-9);
    assert!((dv.norm() - insertion.moon_speed_km_s.unwrap()).abs() < 1e-12);
    // About the Moon the vehicle moves clockwise (it overtakes the Moon from the inside), so
    // the insertion circle is about -z.
    assert!(dr.cross(&dv).z < 0.0);
    // After 48 h (48 time constants of the speed correction, e^-48 of the arrival's excess
    // left) the vehicle circles the Moon: |h| = sqrt(mu d) to 1e-6 (the radial velocity
    // of the neutrally stable circle is what is left), the distance within 1 km of the
    // insertion's (measured 0.27 km: a circle held by curvature alone keeps any
    // flight-path error it is given).
    let last = e.len() - 1;
    assert!((e.offsets_ns[last] as f64 * 1e-9 - (t_ins + 172_800.0)).abs() < 1e-6);
    let (_, dr, dv) = relative_to_moon(&run, last);
    let h_spiral = (moon.mu * dr.norm()).sqrt();
    assert!(
        (dr.cross(&dv).norm() / h_spiral - 1.0).abs() < 1e-6,
        "{}",
        dr.cross(&dv).norm() / h_spiral
    );
    for k in k_ins..e.len() {
        let (_, dr, _) = relative_to_moon(&run, k);
        assert!(
            (dr.norm() - d_ins).abs() < 1.0,
            "sample {k}: {} km",
            dr.norm()
        );
    }
    // The constraints are met throughout, and the phases' delta-V add up to the run's.
    assert!(run.residual.iter().all(|&r| r < 1e-12));
    let total = run.delta_v_km_s[last];
    assert!((approach.delta_v_km_s + insertion.delta_v_km_s - total).abs() < 1e-12);
    // The approach must cancel the Moon's pull across the circle: its control grows as the
    // Moon nears, largest at insertion.
    let u_ins = run.control[k_ins].norm();
    assert!(run.control[..k_ins].iter().all(|u| u.norm() <= u_ins));
}

#[test]
fn a_radius_held_about_the_moon_reports_its_drift_about_the_moon() {
    // The capture with its lunar circle also held by a stabilised radius about the Moon at
    // the insertion distance: the drift reported is |r - r_moon| - R, which the hold keeps
    // within the 1 km the circle alone keeps (not the 3.8e5 km of |r| about the Earth).
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("fixtures/paper/moonsail-capture.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let held = format!(
        "{text}\n[[phase.constraint]]\ntype = \"hold-radius\"\nabout = \"moon\"\nradius_km = 5739.93\nzeta = 1.0\nomega_rad_s = 0.001\n"
    );
    let run = run_controlled(&path, &held).unwrap();
    let d = run
        .drift
        .iter()
        .find(|d| d.constraint == "hold-radius")
        .expect("a hold-radius drift");
    assert_eq!(d.phase.as_deref(), Some("insertion spiral"));
    assert!(d.max_abs < 1.0, "{d}");
}

#[test]
fn the_moonsail_capture_with_the_printed_b_leaves_the_moon() {
    // moonsail-capture-b05.toml: the insertion spiral's b as printed, 0.5, about the orbit
    // normal relative to the Moon: an outward spiral at 26.6 deg of flight-path angle.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("fixtures/paper/moonsail-capture-b05.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let run = run_controlled(&path, &text).unwrap();
    let d_ins = run.phases[1].moon_distance_km.unwrap();
    let last = run.ephemeris.len() - 1;
    let (_, dr, dv) = relative_to_moon(&run, last);
    assert!(dr.norm() > 5.0 * d_ins, "{} km", dr.norm());
    assert!(dr.dot(&dv) > 0.0, "moving outward at the end");
    assert!(run.residual.iter().all(|&r| r < 1e-12));
}

#[test]
fn phases_by_duration_run_as_phases_by_time() {
    // The rendezvous sequence with each phase's until_s rewritten as its for_s: the same
    // ends, so the same integration, bit for bit.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("fixtures/paper/rpo-hill.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut by_duration = text.clone();
    for (until, dur) in [
        ("until_s = 86400.0", "for_s = 86400.0"),
        ("until_s = 172800.0", "for_s = 86400.0"),
        ("until_s = 259200.0", "for_s = 86400.0"),
        ("until_s = 345600.0", "for_s = 86400.0"),
    ] {
        assert!(by_duration.contains(until));
        by_duration = by_duration.replacen(until, dur, 1);
    }
    let a = run_controlled(&path, &text).unwrap();
    let b = run_controlled(&path, &by_duration).unwrap();
    assert_eq!(a.ephemeris.positions, b.ephemeris.positions);
    assert_eq!(a.control, b.control);
    let ends: Vec<f64> = b.phases.iter().map(|p| p.end_s).collect();
    assert_eq!(ends, [86400.0, 172800.0, 259200.0, 345600.0]);
}

#[test]
fn bad_phases_and_moons_are_refused_with_their_place() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("fixtures/paper/moonsail-capture.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let refused = |t: &str| match run_controlled(&path, t) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("accepted:\n{t}"),
    };
    // Two ends for one phase.
    let err = refused(&text.replacen("for_s = 172800.0", "for_s = 172800.0\nuntil_s = 3e5", 1));
    assert!(
        err.contains("moonsail-capture.toml:") && err.contains("one end"),
        "{err}"
    );
    // Constraints about a Moon the scenario does not have, and an event that needs one.
    let no_moon = {
        let a = text.find("[moon]").unwrap();
        let b = text.find("[[phase]]").unwrap();
        format!("{}{}", &text[..a], &text[b..])
    };
    let err = refused(&no_moon);
    assert!(err.contains("[moon]"), "{err}");
    // An approach that cannot reach the line before its latest end: no phasing exists.
    let err = refused(&text.replacen("until_s = 250000.0", "until_s = 1000.0", 1));
    assert!(err.contains("no Moon reference time"), "{err}");
    // With the Moon given at t = 0 instead, the event simply does not happen in time.
    let fixed = text.replacen("at_phase = \"insertion spiral\"", "at_s = 0.0", 1);
    let err = refused(&fixed.replacen("until_s = 250000.0", "until_s = 1000.0", 1));
    assert!(err.contains("no earth-moon-line event"), "{err}");
    // A phasing that names no phase.
    let err = refused(&text.replacen("at_phase = \"insertion spiral\"", "at_phase = \"x\"", 1));
    assert!(
        err.contains("at_phase") || err.contains("[[phase]]"),
        "{err}"
    );
}

#[test]
fn the_moonsail_departure_spiral_follows_its_closed_form_despite_the_moon() {
    // fixtures/paper/moonsail-departure.toml: from GEO (entered on the spiral by the GTE's
    // 9.22 m/s), the log spiral b = 0.003 at circular speed for a year, the paper's Moon
    // pulling. At circular speed the radius obeys (2/3)(r^1.5 - r0^1.5) = sin(atan b)
    // sqrt(mu) t whatever else acts, since the control enforces the geometry; the
    // integrator's 1e-12 tolerance over 8766 hourly samples allows 1e-8 relative (measured
    // 1.5e-10).
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("fixtures/paper/moonsail-departure.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let run = run_controlled(&path, &text).unwrap();
    let e = &run.ephemeris;
    let mu = kappa::dynamics::MU_EARTH;
    let g = 0.003f64.atan();
    let r0 = e.positions[0].norm();
    for (k, p) in e.positions.iter().enumerate() {
        let t = e.offsets_ns[k] as f64 * 1e-9;
        let rc = (r0.powf(1.5) + 1.5 * g.sin() * mu.sqrt() * t).powf(2.0 / 3.0);
        assert!(
            (p.norm() / rc - 1.0).abs() < 1e-8,
            "t = {t}: {} vs {rc}",
            p.norm()
        );
    }
    // Without the Moon the delta-V is the change of circular speed between the end radii
    // (1e-4 as for the LEO-GEO spiral); the Moon's pull, cancelled where the constraints
    // see it, costs more.
    let r1 = e.positions.last().unwrap().norm();
    let dv_circular = (mu / r0).sqrt() - (mu / r1).sqrt();
    let no_moon = {
        let a = text.find("[moon]").unwrap();
        let b = text.find("[[constraint]]").unwrap();
        format!("{}{}", &text[..a], &text[b..])
    };
    let free = run_controlled(&path, &no_moon).unwrap();
    let dv_free = *free.delta_v_km_s.last().unwrap();
    assert!(
        (dv_free / dv_circular - 1.0).abs() < 1e-4,
        "{dv_free} vs {dv_circular}"
    );
    assert!(*run.delta_v_km_s.last().unwrap() > dv_free);
    // Entered on the spiral, no warning; from the paper's circular GEO state, one, and the
    // cost it warns of (|h| runs away while the path turns to atan b).
    assert!(!run.notes.iter().any(|n| n.contains("off the spiral")));
    let circular = no_moon.replacen(
        "velocity_km_s = [0.009224449602647023, 3.0748165342156746, 0.0]",
        "velocity_km_s = [0.0, 3.074829, 0.0]",
        1,
    );
    assert_ne!(circular, no_moon);
    let off = run_controlled(&path, &circular).unwrap();
    assert!(
        off.notes
            .iter()
            .any(|n| n.contains("entered off the spiral")),
        "{:?}",
        off.notes
    );
    assert!(*off.delta_v_km_s.last().unwrap() > 100.0 * dv_free);
}

/// A 45 deg circular orbit at 700 km under J2 for a day, then `phase`'s tables.
fn after_a_day_of_j2(phase: &str, extra: &str) -> String {
    format!(
        r#"name = "plane-after-j2"
epoch = "2024-03-01T00:00:00 UTC"
span_s = 108000.0
step_s = 600.0
mass_kg = 300.0
known = "j2"
{extra}
[initial.cartesian]
position_km = [7078.1363, 0.0, 0.0]
velocity_km_s = [0.0, 5.306332127728183, 5.306332127728182]

[[phase]]
name = "free"
for_s = 86400.0

[[phase]]
name = "frozen"
for_s = 21600.0
{phase}
[[phase.constraint]]
type = "hold-plane"
zeta = 1.0
omega_rad_s = 0.001
"#
    )
}

#[test]
fn a_phase_freezes_the_plane_it_starts_in_not_the_initial_one() {
    // After a day of J2 the node of a 45 deg orbit at 700 km has regressed by
    // 1.5 n J2 (R/a)^2 cos i = 4.89 deg, which turns the normal by sin i times that, 3.46 deg.
    // `plane = "phase-start"` holds the plane as it is then: the hold needs no correction
    // (drift at rounding), the normal stays where J2 left it, 3.46 deg (to 0.1 deg: J2's
    // short-period terms) from the initial one. The initial plane, held from the same
    // state, starts that far off and is pulled back: its drift is the whole offset.
    let path = Path::new("plane.toml");
    let run = run_controlled(path, &after_a_day_of_j2("plane = \"phase-start\"", "")).unwrap();
    let e = &run.ephemeris;
    let v = e.velocities.as_ref().unwrap();
    let n0 = e.positions[0].cross(&v[0]).normalize();
    let k_start = e
        .offsets_ns
        .iter()
        .position(|&ns| ns == 86_400_000_000_000)
        .unwrap();
    let n_start = e.positions[k_start].cross(&v[k_start]).normalize();
    let last = e.len() - 1;
    let n_end = e.positions[last].cross(&v[last]).normalize();
    let turned = n0.dot(&n_start).clamp(-1.0, 1.0).acos().to_degrees();
    let expected = 4.89 * 45.0_f64.to_radians().sin();
    assert!(
        (turned - expected).abs() < 0.1,
        "the normal turned by {turned} deg"
    );
    let held = n_start.dot(&n_end).clamp(-1.0, 1.0).acos().to_degrees();
    assert!(held < 1e-6, "the frozen plane moved by {held} deg");
    let d = run
        .drift
        .iter()
        .find(|d| d.constraint == "hold-plane")
        .unwrap();
    assert!(d.max_abs < 1e-6, "{d}");
    // The initial plane instead: the drift reported is the distance from that plane J2 made,
    // tens of km or more (at most r sin(3.46 deg) = 426 km, where the state is farthest from
    // the line of the two planes).
    let run = run_controlled(path, &after_a_day_of_j2("", "")).unwrap();
    let d = run
        .drift
        .iter()
        .find(|d| d.constraint == "hold-plane")
        .unwrap();
    let offset = 7078.2 * turned.to_radians().sin();
    assert!(
        d.max_abs > 10.0 && d.max_abs <= offset,
        "{d} against {offset} km"
    );
    // A given normal: the initial one, given, is the default's run exactly.
    let given = format!("plane_normal = [{}, {}, {}]", n0.x, n0.y, n0.z);
    let run_given = run_controlled(path, &after_a_day_of_j2(&given, "")).unwrap();
    let last = run.ephemeris.len() - 1;
    assert!((run_given.ephemeris.positions[last] - run.ephemeris.positions[last]).norm() < 1e-6);
}

#[test]
fn a_tether_flies_only_its_current_and_reports_what_it_misses() {
    // The same day, then the frozen plane flown by a 3 km, 1 A tether on 300 kg: its control
    // is I L (B x r^) / m with I in [0, 1 A], never larger than I_max L |B| / m (|B| at most
    // 2 B0 (R/r)^3, the pole's), horizontal (|u . r^| at rounding), and the report counts
    // the samples where it fell short of the demand.
    let path = Path::new("tether.toml");
    let actuator = "[actuator]\ntype = \"tether\"\nlength_m = 3000.0\ncurrent_max_a = 1.0\n";
    let run = run_controlled(
        path,
        &after_a_day_of_j2("plane = \"phase-start\"", actuator),
    )
    .unwrap();
    let current = run
        .current_a
        .as_ref()
        .expect("a tether run records its current");
    let e = &run.ephemeris;
    for k in 0..e.len() {
        assert!(
            (0.0..=1.0).contains(&current[k]),
            "sample {k}: {} A",
            current[k]
        );
        let r = e.positions[k];
        let b_max = 2.0 * 2.9805e-5 * (6371.2 / r.norm()).powi(3);
        let u = run.control[k];
        assert!(u.norm() <= current[k] * 3000.0 * b_max / 300.0 * 1e-3 * (1.0 + 1e-12));
        assert!(u.dot(&r).abs() <= 1e-12 * u.norm() * r.norm() + 1e-300);
    }
    // No constraint in the free day: no current, no shortfall there.
    assert!(current[..144].iter().all(|&i| i == 0.0));
    let short = run.tether_shortfall().unwrap();
    assert!(short.short_s > 0.0 && short.worst_km_s2 > 0.0, "{short}");
    assert!(short.flown_dv_km_s < short.demand_dv_km_s);
    // Without a tether the demand is flown: the shortfall report is absent.
    let run = run_controlled(path, &after_a_day_of_j2("plane = \"phase-start\"", "")).unwrap();
    assert!(run.current_a.is_none() && run.tether_shortfall().is_none());
}

#[test]
fn a_tether_outside_its_domain_is_refused_at_its_key() {
    let path = Path::new("bad.toml");
    for (actuator, key) in [
        (
            "[actuator]\ntype = \"tether\"\nlength_m = -1.0\ncurrent_max_a = 1.0\n",
            "length_m",
        ),
        (
            "[actuator]\ntype = \"tether\"\nlength_m = 3000.0\ncurrent_max_a = nan\n",
            "current_max_a",
        ),
    ] {
        let e = run_controlled(path, &after_a_day_of_j2("", actuator))
            .err()
            .expect("refused")
            .to_string();
        assert!(e.contains(key), "{e}");
    }
}

#[test]
fn a_formation_refuses_what_it_cannot_fly_with_the_line_and_what_is_expected() {
    let dir = tempfile::tempdir().unwrap();
    let control = |p: &Path, extra: &[&str]| {
        let mut args = vec![
            "control",
            p.to_str().unwrap(),
            "--out",
            "t.csv",
            "--control",
            "c.csv",
        ];
        args.extend_from_slice(extra);
        common::kappa(&args, dir.path())
    };
    let head = "name = \"f\"\nworld = \"hill\"\nepoch = \"2024-03-01T00:00:00 UTC\"\nspan_s = 600.0\nstep_s = 300.0\n[hill]\ntarget_a_km = 42164.17\n";
    let cases: [(&str, String, &str); 10] = [
        (
            "a ring twice",
            format!("{head}[formation]\nrings_km = [0.05, 0.1, 0.05]\nspokes = 5\naim_latitude_deg = 30.0\n"),
            "distinct ring radii",
        ),
        (
            "at rest under curvature",
            format!("{head}[formation]\nrings_km = [0.05]\nspokes = 5\naim_latitude_deg = 30.0\nrate_rad_s = 0.0\n"),
            "not 0 with hold = \"curvature\"",
        ),
        (
            "a hidden force",
            format!("{head}[[hidden]]\ntype = \"constant-accel\"\naccel_km_s2 = [1e-9, 0.0, 0.0]\nframe = \"inertial\"\n[formation]\nrings_km = [0.05]\nspokes = 5\naim_latitude_deg = 30.0\n"),
            "a [formation] without it",
        ),
        (
            "a reading of nothing",
            format!("{head}perturbations = \"absolute\"\n[formation]\nrings_km = [0.05]\nspokes = 5\naim_latitude_deg = 30.0\n"),
            "perturbations only with j2 = true or an srp table",
        ),
        (
            "negative ring",
            format!("{head}[formation]\nrings_km = [0.05, -0.1]\nspokes = 5\naim_latitude_deg = 30.0\n"),
            "each finite and > 0 km",
        ),
        (
            "no spokes",
            format!("{head}[formation]\nrings_km = [0.05]\nspokes = 0\naim_latitude_deg = 30.0\n"),
            "at least one spoke",
        ),
        (
            "two normals",
            format!("{head}[formation]\nrings_km = [0.05]\nspokes = 3\naim_latitude_deg = 30.0\nnormal = [0.0, 0.0, 1.0]\n"),
            "one of aim_latitude_deg",
        ),
        (
            "latitude",
            format!("{head}[formation]\nrings_km = [0.05]\nspokes = 3\naim_latitude_deg = 95.0\n"),
            "one of aim_latitude_deg (in [-90, 90])",
        ),
        (
            "with an initial state",
            format!("{head}[initial.cartesian]\nposition_km = [0.0, 0.1, 0.0]\nvelocity_km_s = [0.0, 0.0, 0.0]\n[formation]\nrings_km = [0.05]\nspokes = 3\naim_latitude_deg = 30.0\n"),
            "no [initial] table with a [formation]",
        ),
        (
            "earth world",
            "name = \"f\"\nepoch = \"2024-03-01T00:00:00 UTC\"\nspan_s = 600.0\nstep_s = 300.0\n[formation]\nrings_km = [0.05]\nspokes = 3\naim_latitude_deg = 30.0\n".to_string(),
            "a [formation] only with world = \"hill\"",
        ),
    ];
    for (what, text, expected) in cases {
        let p = dir.path().join("f.toml");
        std::fs::write(&p, text).unwrap();
        let o = control(&p, &[]);
        let err = common::text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(
            err.contains(expected) && err.contains("f.toml:"),
            "{what}: {err}"
        );
        assert!(
            !dir.path().join("t.csv").exists(),
            "{what}: an output was written"
        );
    }
    // A formation flies; --plot is refused before anything is written.
    let p = dir.path().join("ok.toml");
    std::fs::write(
        &p,
        format!("{head}[formation]\nrings_km = [0.05]\nspokes = 3\naim_latitude_deg = 30.0\n"),
    )
    .unwrap();
    let o = control(&p, &["--plot", "pl"]);
    assert_eq!(o.status.code(), Some(2), "{}", common::text(&o.stderr));
    assert!(!dir.path().join("t.csv").exists());
    let o = control(&p, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", common::text(&o.stderr));
    let out = common::text(&o.stdout);
    assert!(out.contains("3 bodies (1 rings x 3 spokes)"), "{out}");
    // `screen` takes one body: it says so for a formation.
    let cap = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/capability/ion-engine.toml");
    let o = common::kappa(
        &[
            "screen",
            p.to_str().unwrap(),
            "--capability",
            cap.to_str().unwrap(),
        ],
        dir.path(),
    );
    let err = common::text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("a [formation] is flown by `kappa control` alone"),
        "{err}"
    );
    let t = std::fs::read_to_string(dir.path().join("t.csv")).unwrap();
    // 3 output times x 3 bodies after the header.
    assert_eq!(
        t.lines().filter(|l| !l.starts_with('#')).count(),
        1 + 9,
        "{t}"
    );
}
