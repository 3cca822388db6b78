//! The per-sample accuracy targets of `kappa analyze` (reference-orbit mode, the defaults) on
//! the shipped 1 m fixtures, measured from the CLI as a user's pipeline would: `kappa
//! analyze FIXTURE --out DIR`, then `kappa score DIR/accel.csv TRUTH --json`.
//!
//! RMS is of the 3-D error norm per sample, km/s^2; "clear" regions leave out the samples
//! within 5 s of a true edge (on a sample that falls on an edge the truth is on or off by a
//! convention the data resolve only to the edge's sigma; those samples are the `edges`
//! region, checked on their own).

mod common;

use std::path::Path;
use std::process::Command;

use serde_json::Value;

fn score(name: &str, dir: &Path) -> Value {
    let (v, code) = score_with(name, dir, &[]);
    assert_eq!(code, Some(0), "{name}: score outside its limits: {v}");
    v
}

/// `kappa analyze` of the fixture with extra flags into `dir/NAME`, then its score and the
/// score's exit code (0 within the 5-s edge tolerance, 1 outside it).
fn score_with(name: &str, dir: &Path, flags: &[&str]) -> (Value, Option<i32>) {
    let kappa = common::kappa_bin();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = dir.join(name);
    let run = Command::new(&kappa)
        .arg("analyze")
        .arg(root.join(format!("fixtures/sim/{name}-1m.csv")))
        .arg("--out")
        .arg(&out)
        .args(flags)
        .output()
        .expect("kappa runs");
    assert!(
        run.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let s = Command::new(&kappa)
        .arg("score")
        .arg(out.join("accel.csv"))
        .arg(root.join(format!("fixtures/sim/{name}-truth.csv")))
        .args(["--json", "--edge-tolerance-s", "5"])
        .output()
        .expect("kappa runs");
    assert!(
        matches!(s.status.code(), Some(0 | 1)),
        "{name}: score {:?}: {}",
        s.status,
        String::from_utf8_lossy(&s.stderr)
    );
    (
        serde_json::from_slice(&s.stdout).expect("score JSON"),
        s.status.code(),
    )
}

fn rms(v: &Value, region: &str) -> f64 {
    v["regions"][region]["rms_km_s2"]
        .as_f64()
        .unwrap_or_else(|| panic!("{region}: {}", v["regions"][region]))
}

fn rms_z(v: &Value, region: &str) -> Option<f64> {
    v["regions"][region]["rms_z"].as_f64()
}

/// rms(error/sigma) of a region where the error is mostly noise: 0.8 to 1.25 (the issue's
/// calibration band).
fn calibrated(name: &str, v: &Value, region: &str) {
    let z = rms_z(v, region).unwrap_or_else(|| panic!("{name} {region}: no rms_z"));
    assert!(
        (0.8..=1.25).contains(&z),
        "{name} {region}: rms(error/sigma) {z}"
    );
}

#[test]
fn the_issue_targets_hold_on_the_shipped_fixtures() {
    let dir = tempfile::tempdir().unwrap();

    // Coasting LEO, nothing hidden: nothing retained and no remainder, the estimate is exact.
    let v = score("leo-coast", dir.path());
    assert!(rms(&v, "whole") <= 2e-10, "leo-coast {}", rms(&v, "whole"));

    // Constant RTN on GEO over 3 days: the retained constant-RTN model, to 2e-11.
    let v = score("geo-rtn", dir.path());
    assert!(rms(&v, "whole") <= 2e-11, "geo-rtn {}", rms(&v, "whole"));
    calibrated("geo-rtn", &v, "whole");

    // A 3-h along-track arc: outside <= 3e-10, inside <= 1.5e-10, edges within 5 s.
    let v = score("leo-thrust", dir.path());
    assert!(
        rms(&v, "outside_clear") <= 3e-10,
        "{}",
        rms(&v, "outside_clear")
    );
    assert!(
        rms(&v, "inside_clear") <= 1.5e-10,
        "{}",
        rms(&v, "inside_clear")
    );
    assert_eq!(v["burns"]["found"], 1, "{}", v["burns"]);
    // Inside one burn the error is one constant vector (3 numbers): rms(error/sigma) is
    // sqrt(chi2_3 / 3), below 2.33 with probability 0.999.
    let z = rms_z(&v, "inside_clear").unwrap();
    assert!(z <= 2.33, "leo-thrust inside rms(error/sigma) {z}");
    assert!(
        rms_z(&v, "edges").unwrap() <= 2.0,
        "{}",
        v["regions"]["edges"]
    );

    // The same arc held along the velocity (VNC) and inertially fixed: the local edge fits
    // choose the burn's frame, and the targets of the RTN arc hold.
    for (name, frame) in [
        ("leo-thrust-vnc", "vnc"),
        ("leo-thrust-inertial", "inertial"),
    ] {
        let v = score(name, dir.path());
        assert!(
            rms(&v, "outside_clear") <= 3e-10,
            "{name} {}",
            rms(&v, "outside_clear")
        );
        assert!(
            rms(&v, "inside_clear") <= 1.5e-10,
            "{name} {}",
            rms(&v, "inside_clear")
        );
        assert_eq!(v["burns"]["found"], 1, "{name} {}", v["burns"]);
        assert_eq!(v["burns"]["false"], 0, "{name} {}", v["burns"]);
        let z = rms_z(&v, "inside_clear").unwrap();
        assert!(z <= 2.33, "{name} inside rms(error/sigma) {z}");
        let report: Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join(name).join("report.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(report["manoeuvres"][0]["frame"], frame, "{name}");
        let b = &v["burns"]["matches"][0];
        assert!(
            b["start_error_s"].as_f64().unwrap().abs() <= 5.0,
            "{name} {b}"
        );
        assert!(
            b["stop_error_s"].as_f64().unwrap().abs() <= 5.0,
            "{name} {b}"
        );
    }

    // Three 10-minute burns: outside <= 5e-10, edges within 5 s, delta-V within 1 %, the
    // sigmas calibrated inside and within 2 at the edges.
    let v = score("leo-burns", dir.path());
    assert!(
        rms(&v, "outside_clear") <= 5e-10,
        "{}",
        rms(&v, "outside_clear")
    );
    assert_eq!(v["burns"]["found"], 3, "{}", v["burns"]);
    for b in v["burns"]["matches"].as_array().expect("matches") {
        let dv = b["delta_v_error_percent"].as_f64().expect("dv error");
        assert!(dv.abs() <= 1.0, "{b}");
        assert_eq!(b["edges_within_tolerance"], true, "{b}");
    }
    calibrated("leo-burns", &v, "inside_clear");
    assert!(
        rms_z(&v, "edges").unwrap() <= 2.0,
        "{}",
        v["regions"]["edges"]
    );

    // GNSS with the Sun, the Moon and SRP hidden: <= 5e-10, calibrated.
    let v = score("gnss-srp", dir.path());
    assert!(rms(&v, "whole") <= 5e-10, "gnss-srp {}", rms(&v, "whole"));
    calibrated("gnss-srp", &v, "whole");

    // A smooth signal no candidate describes (sinusoids of 1.3 to 5 h, 4.35e-8 km/s^2 RMS:
    // sqrt((5e-8^2 + 2e-8^2 + 3e-8^2) / 2)): recovered to 10 % of its RMS, calibrated.
    let v = score("leo-smooth", dir.path());
    let signal = ((5e-8f64.powi(2) + 2e-8f64.powi(2) + 3e-8f64.powi(2)) / 2.0).sqrt();
    assert!(
        rms(&v, "whole") <= 0.1 * signal,
        "leo-smooth {} against {}",
        rms(&v, "whole"),
        0.1 * signal
    );
    calibrated("leo-smooth", &v, "whole");
    // And within 3x the noise bound of the window its periods allow: per axis, the window
    // T minimising bias^2 + variance of a local quadratic fit of the positions (1 m, 10 s;
    // variance 720 sigma^2 dt / T^5, THEORY section 8), the oracle that knows the signal.
    let bound = smooth_oracle_bound();
    assert!(
        rms(&v, "whole") <= 3.0 * bound,
        "leo-smooth {} against 3 x {bound}",
        rms(&v, "whole")
    );
}

/// The 3-D noise bound of `leo-smooth` (see its test): per axis, over windows T from 5 to
/// 360 min, the smallest mean squared error of the acceleration of a least-squares quadratic
/// fit to T's positions at its centre, its bias averaged over centres every 5 min, summed
/// over the axes (measured 1.53e-9 km/s^2: along-track T = 25 min, cross-track 42 min).
fn smooth_oracle_bound() -> f64 {
    use nalgebra::{Matrix3, Vector3};
    let (sigma, dt, span) = (1e-3, 10.0, 43200.0);
    // (amplitude km/s^2, period s, phase deg) per RTN axis, as the scenario has them.
    let axes: [&[(f64, f64, f64)]; 2] = [
        &[(5e-8, 10800.0, 20.0), (2e-8, 4680.0, 0.0)],
        &[(3e-8, 18000.0, 60.0)],
    ];
    let mut total = 0.0;
    for terms in axes {
        let accel = |t: f64| -> f64 {
            terms
                .iter()
                .map(|(a, p, ph)| a * (std::f64::consts::TAU * t / p + ph.to_radians()).sin())
                .sum()
        };
        // The position whose second derivative is `accel`.
        let position = |t: f64| -> f64 {
            terms
                .iter()
                .map(|(a, p, ph)| {
                    let w = std::f64::consts::TAU / p;
                    -a / (w * w) * (w * t + ph.to_radians()).sin()
                })
                .sum()
        };
        let mut best = f64::INFINITY;
        for k in 5..=360 {
            let h = 30.0 * k as f64;
            let n = (h / dt).round() as i64;
            let tau: Vec<f64> = (-n..=n).map(|i| i as f64 * dt).collect();
            let mut xtx = Matrix3::zeros();
            for t in &tau {
                let x = Vector3::new(1.0, *t, t * t);
                xtx += x * x.transpose();
            }
            let inv = xtx.try_inverse().expect("quadratic fit");
            // The acceleration 2 c2 as weights on the positions.
            let w: Vec<f64> = tau
                .iter()
                .map(|t| 2.0 * (inv.row(2) * Vector3::new(1.0, *t, t * t))[(0, 0)])
                .collect();
            let var = sigma * sigma * w.iter().map(|x| x * x).sum::<f64>();
            let (mut bias2, mut count) = (0.0, 0.0);
            let mut c = h;
            while c <= span - h {
                let est: f64 = tau.iter().zip(&w).map(|(t, wi)| wi * position(c + t)).sum();
                bias2 += (est - accel(c)).powi(2);
                count += 1.0;
                c += 300.0;
            }
            if count > 0.0 {
                best = best.min(bias2 / count + var);
            }
        }
        total += best;
    }
    total.sqrt()
}

/// The report of the last analysis of a fixture in `dir`.
fn report(name: &str, dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join(name).join("report.json")).unwrap())
        .unwrap()
}

#[test]
fn a_mass_flowing_engine_is_fitted_with_its_specific_impulse() {
    // A monopropellant engine: 0.5 N on 250 kg, Isp 220 s, for 2 h; the acceleration grows
    // by 0.67 % (1.3e-8 km/s^2) over the burn.
    let dir = tempfile::tempdir().unwrap();
    let name = "leo-thrust-massflow";
    let v = score(name, dir.path());
    let r = report(name, dir.path());
    let m = &r["manoeuvres"][0];
    assert_eq!(
        r["manoeuvres"].as_array().unwrap().len(),
        1,
        "{}",
        r["manoeuvres"]
    );
    // beta = mdot / m0 = 0.5 / (220 g0) / 250; its sigma from the fit (9.4e-10 measured).
    let truth = 0.5 / (220.0 * 9.80665) / 250.0;
    let beta = m["mass_flow_per_s"].as_f64().expect("a mass flow retained");
    let sigma = m["sigma_mass_flow_per_s"].as_f64().unwrap();
    assert!(
        (beta - truth).abs() <= 4.0 * sigma,
        "beta {beta} +- {sigma} against {truth}"
    );
    // Isp = |a0| / (beta g0): its relative sigma is beta's (0.1 %); within 4 of them.
    let isp = m["isp_s"].as_f64().unwrap();
    assert!(
        (isp - 220.0).abs() <= 4.0 * 220.0 * sigma / beta,
        "Isp {isp}"
    );
    // Inside the burn: the RTN arc's target, and the sigmas calibrated (719 samples, but one
    // burn: the error is mostly its few parameters', see the leo-thrust case).
    assert!(
        rms(&v, "inside_clear") <= 1.5e-10,
        "{}",
        rms(&v, "inside_clear")
    );
    let z = rms_z(&v, "inside_clear").unwrap();
    assert!(z <= 2.33, "inside rms(error/sigma) {z}");
    assert!(
        rms(&v, "outside_clear") <= 3e-10,
        "{}",
        rms(&v, "outside_clear")
    );
    // Nothing of the burn leaks into attribution.
    let tested = r["attribution"].as_array().expect("attribution");
    assert!(!tested.is_empty());
    for a in tested {
        assert_eq!(a["retained"], false, "{a}");
    }
    // The burn fits like the rest of the arc: its adequacy test passes, sigmas unwidened.
    assert!(m["adequacy_p_value"].as_f64().unwrap() > 1e-3, "{m}");
    assert_eq!(m["sigma_scale"], 1.0, "{m}");

    // Held constant (--no-mass-flow) the same burn leaves 1e-8 km/s^2 inside, a hundred
    // times more, and pulls the edges (measured 7 s and 9 s).
    let (v, _) = score_with(name, dir.path(), &["--no-mass-flow"]);
    assert!(
        rms(&v, "inside_clear") >= 1e-9,
        "{}",
        rms(&v, "inside_clear")
    );
    let r = report(name, dir.path());
    assert!(
        r["manoeuvres"][0]["mass_flow_per_s"].is_null(),
        "{}",
        r["manoeuvres"]
    );
}

#[test]
fn an_inertial_burn_the_detector_sees_in_part_is_fitted_whole() {
    // The inertially fixed 3-h arc at seed 101: RTN detection saw its first 22 minutes, the
    // local edge window (one period past that) pinned the stop on its end, and the burn was
    // lost to attribution (constant and once-per-rev RTN, 0.38 km position RMS). The window
    // is now widened past a pinned edge.
    let kappa = common::kappa_bin();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("inertial-101.csv");
    let sim = Command::new(&kappa)
        .arg("simulate")
        .arg(root.join("fixtures/scenarios/leo-thrust-inertial.toml"))
        .arg("--out")
        .arg(&input)
        .args(["--noise-km", "0.001", "--seed", "101"])
        .output()
        .expect("kappa runs");
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let out = dir.path().join("out");
    let run = Command::new(&kappa)
        .arg("analyze")
        .arg(&input)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("kappa runs");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let s = Command::new(&kappa)
        .arg("score")
        .arg(out.join("accel.csv"))
        .arg(root.join("fixtures/sim/leo-thrust-inertial-truth.csv"))
        .args(["--json", "--edge-tolerance-s", "5"])
        .output()
        .expect("kappa runs");
    assert_eq!(
        s.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&s.stderr)
    );
    let v: Value = serde_json::from_slice(&s.stdout).unwrap();
    assert_eq!(v["burns"]["found"], 1, "{}", v["burns"]);
    assert_eq!(v["burns"]["false"], 0, "{}", v["burns"]);
    // The RTN arc's targets (measured 3.9e-11 inside, 5.0e-11 outside).
    assert!(
        rms(&v, "inside_clear") <= 1.5e-10,
        "{}",
        rms(&v, "inside_clear")
    );
    assert!(
        rms(&v, "outside_clear") <= 3e-10,
        "{}",
        rms(&v, "outside_clear")
    );
}
