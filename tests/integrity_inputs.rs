//! Inputs that would change the meaning of a run are refused with a located error before
//! any work (issue 16, items 8, 9, 11, 12, 13, 17): forces named twice, impossible Earth
//! orientation values, frames that are not what the run needs, numbers outside their
//! domain, outputs too large to hold.

mod common;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Output;

use common::{kappa, real_data, text};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

/// Asserts a refusal (exit 2) whose message holds every one of `needles`.
#[track_caller]
fn refused(out: &Output, needles: &[&str]) {
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` not in: {err}");
    }
}

#[test]
fn a_force_named_twice_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let input = fixture("sim/leo-coast-1m.csv");
    for (model, clash) in [
        ("zonal:6,zonal:6", "`zonal:6` and `zonal:6`"),
        ("two-body,j2,zonal:6", "`zonal:6` and `j2`"),
        ("j2,j2", "`j2` and `j2`"),
        ("zonal:6,sun,sun", "`sun` and `sun`"),
        ("zonal:6,srp,srp", "`srp` once"),
    ] {
        let out = kappa(
            &[
                "analyze",
                input.to_str().unwrap(),
                "--out",
                "o",
                "--model",
                model,
            ],
            dir.path(),
        );
        refused(&out, &[clash]);
    }
    let out = kappa(
        &[
            "analyze",
            input.to_str().unwrap(),
            "--out",
            "o",
            "--candidates",
            "srp,drag,srp",
        ],
        dir.path(),
    );
    refused(&out, &["each candidate force once"]);
    // A scenario whose hidden gravity repeats a known term.
    let scen = fs::read_to_string(fixture("scenarios/gnss-srp.toml")).unwrap();
    let clash = scen.replace("spec = \"sun,moon\"", "spec = \"zonal:4,moon\"");
    assert_ne!(scen, clash);
    fs::write(dir.path().join("s.toml"), clash).unwrap();
    let out = kappa(&["simulate", "s.toml", "--out", "e.csv"], dir.path());
    refused(&out, &["s.toml:", "both hold the Earth's gravity field"]);
    assert!(!dir.path().join("o").exists() && !dir.path().join("e.csv").exists());
}

/// The real finals2000A file's rows for MJD 58100 to 58129 (December 2017 - January 2018),
/// with `edit` applied to the row of MJD 58110.
fn eop_rows(edit: impl Fn(&str) -> String) -> String {
    let all = fs::read_to_string(real_data().join("eop/finals2000A.all")).unwrap();
    all.lines()
        .filter(|l| {
            let mjd: f64 = l[7..15].trim().parse().unwrap();
            (58100.0..58130.0).contains(&mjd)
        })
        .map(|l| {
            let mjd: f64 = l[7..15].trim().parse().unwrap();
            let l = if mjd == 58110.0 {
                edit(l)
            } else {
                l.to_string()
            };
            l + "\n"
        })
        .collect()
}

#[test]
fn impossible_earth_orientation_values_are_refused_with_their_line() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let input = real_data().join("COD0MGXFIN_20181260000_01D_05M_ORB.SP3");
    let run = |eop: &str| {
        fs::write(d.join("finals.txt"), eop).unwrap();
        kappa(
            &[
                "convert",
                input.to_str().unwrap(),
                "out.csv",
                "--object",
                "G01",
                "--inertial",
                "--eop",
                "finals.txt",
            ],
            d,
        )
    };
    // UT1-UTC = 9.9999999 s (a fill value): columns 59-68 of line 11.
    let out = run(&eop_rows(|l| format!("{}9.9999999{}", &l[..59], &l[68..])));
    refused(&out, &["finals.txt:11", "columns 59-68 (UT1-UTC)", "0.9 s"]);
    // Polar motion of 5 arcsec.
    let out = run(&eop_rows(|l| format!("{}  5.000000{}", &l[..18], &l[27..])));
    refused(&out, &["finals.txt:11", "columns 19-27 (PM-x)"]);
    // A row cut inside UT1-UTC.
    let out = run(&eop_rows(|l| l[..63].to_string()));
    refused(&out, &["finals.txt:11", "cut short", "UT1-UTC"]);
    // A row without UT1-UTC but with polar motion.
    let out = run(&eop_rows(|l| {
        format!("{}{}{}", &l[..58], " ".repeat(10), &l[68..])
    }));
    refused(&out, &["finals.txt:11", "needs all three"]);
    // The real rows are fine, but they do not cover 2018-05-06: the coverage error names the
    // EOP file.
    let out = run(&eop_rows(|l| l.to_string()));
    refused(&out, &["finals.txt", "cover MJD", "sample 0"]);
    assert!(!d.join("out.csv").exists());
}

#[test]
fn a_scenario_frame_that_is_not_inertial_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scen = fs::read_to_string(fixture("scenarios/leo-coast.toml")).unwrap();
    for frame in ["ITRF", "XYZ", "TEME"] {
        let s = scen.replace("frame = \"EME2000\"", &format!("frame = \"{frame}\""));
        fs::write(dir.path().join("s.toml"), s).unwrap();
        let out = kappa(&["simulate", "s.toml", "--out", "e.csv"], dir.path());
        refused(
            &out,
            &["s.toml:4", frame, "an inertial Earth-centred frame"],
        );
    }
}

/// A control scenario: the shipped circle held against J2, with `edit` applied.
fn control_run(dir: &Path, edit: impl Fn(&str) -> String) -> Output {
    let s = fs::read_to_string(fixture("control/circle-hold-j2.toml")).unwrap();
    let edited = edit(&s);
    assert_ne!(s, edited, "the edit changed nothing");
    fs::write(dir.join("c.toml"), edited).unwrap();
    kappa(
        &["control", "c.toml", "--out", "t.csv", "--control", "u.csv"],
        dir,
    )
}

#[test]
fn control_numbers_outside_their_domain_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases: [(&str, &str, &str); 5] = [
        (
            "radius_km = 7000.0",
            "radius_km = -7000.0",
            "radius_km finite and > 0",
        ),
        (
            "radius_km = 7000.0",
            "radius_km = 0.0",
            "radius_km finite and > 0",
        ),
        ("zeta = 1.0", "zeta = -1.0", "a negative gain amplifies"),
        (
            "omega_rad_s = 0.01",
            "omega_rad_s = nan",
            "omega_rad_s finite and >= 0",
        ),
        ("km_s2 = 0.0", "km_s2 = inf", "km_s2 finite"),
    ];
    for (from, to, expected) in cases {
        let out = control_run(d, |s| s.replacen(from, to, 1));
        refused(&out, &["c.toml:", expected]);
    }
    assert!(!d.join("t.csv").exists());
}

#[test]
fn outputs_too_large_to_hold_are_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scen = fs::read_to_string(fixture("scenarios/leo-coast.toml")).unwrap();
    for (from, to) in [
        ("step_s = 10.0", "step_s = 1e-9"),
        ("span_s = 21600.0", "span_s = 1e9"),
    ] {
        fs::write(d.join("s.toml"), scen.replace(from, to)).unwrap();
        let out = kappa(&["simulate", "s.toml", "--out", "e.csv"], d);
        refused(&out, &["s.toml:", "at most 1e7 output samples"]);
    }
    let out = control_run(d, |s| s.replace("step_s = 60.0", "step_s = 1e-9"));
    refused(&out, &["at most 1e7 output samples"]);
}

#[test]
fn numeric_flags_outside_their_domain_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let input = fixture("sim/leo-coast-1m.csv");
    let f = input.to_str().unwrap();
    for sigma in ["1e200", "1e160", "0", "-1", "nan"] {
        let flag = format!("--sigma-km={sigma}");
        let out = kappa(&["analyze", f, "--out", "o", &flag], d);
        refused(&out, &["--sigma-km", "between 1e-12 and 1e3"]);
        let out = kappa(&["fit", f, "--out", "fit.csv", &flag], d);
        assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    }
    for g in ["nan", "-1", "0.5", "inf"] {
        let g = format!("--gap-factor={g}");
        for cmd in [
            vec!["inspect", f, &g],
            vec!["analyze", f, "--out", "o", &g],
            vec!["fit", f, "--out", "fit.csv", &g],
        ] {
            let out = kappa(&cmd, d);
            refused(&out, &["--gap-factor", "a finite factor >= 1"]);
        }
    }
    for (flag, v) in [("--b", "nan"), ("--b", "inf")] {
        let out = kappa(
            &[
                "gte",
                "--radius-km",
                "7000",
                "--family",
                "log-spiral",
                flag,
                v,
            ],
            d,
        );
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(!text(&out.stdout).contains("NaN"), "{}", text(&out.stdout));
    }
    let out = kappa(&["gte", "--radius-km", "nan", "--family", "circle"], d);
    refused(&out, &["radius"]);
    let out = kappa(
        &[
            "gte",
            "--radius-km",
            "7000",
            "--family",
            "conic",
            "--e",
            "0.1",
            "--nu-deg",
            "nan",
        ],
        d,
    );
    refused(&out, &["nu"]);
    assert!(!d.join("o").exists() && !d.join("fit.csv").exists());
}
