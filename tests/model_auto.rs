//! The model of a run (issue 18 item 5): `--model auto` resolved from the orbit or from the
//! model the file declares, and `--gravity FILE` (GMAT `.cof`, ICGEM `.gfc`) for the field's
//! coefficients; both recorded in `report.json`.

mod common;

use std::path::{Path, PathBuf};

use common::{kappa, text};

use kappa::dynamics::auto::{self, Regime};
use kappa::ephemeris::{Ephemeris, ReadOptions, read};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

fn ephemeris(name: &str) -> Ephemeris {
    read(&fixture(name), &ReadOptions::default())
        .unwrap()
        .ephemerides
        .remove(0)
}

fn report(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

/// A copy of a fixture without its `known` comment: a file that declares no model.
fn undeclared(name: &str, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(fixture(name)).unwrap();
    let kept: String = text
        .lines()
        .filter(|l| !l.starts_with("# comment known"))
        .map(|l| format!("{l}\n"))
        .collect();
    let out = dir.join(Path::new(name).file_name().unwrap());
    std::fs::write(&out, kept).unwrap();
    out
}

#[test]
fn auto_takes_the_declared_model_else_the_orbits() {
    // The fixtures declare the scenario's known model (kappa simulate's `known` comment):
    // auto uses it, so that they mean what they meant with the old zonal:6 default. Without
    // the declaration the rules decide, from the velocities of the file (the noise-free
    // fixtures) or from a Lagrange derivative of the positions (the 1 m ones).
    for (name, declared, regime) in [
        ("sim/leo-coast.csv", "two-body,zonal:6", Regime::Leo),
        ("sim/leo-burns-1m.csv", "two-body,zonal:6", Regime::Leo),
        ("sim/gnss-srp.csv", "two-body,zonal:6", Regime::Meo),
        ("sim/gnss-srp-1m.csv", "two-body,zonal:6", Regime::Meo),
        ("sim/geo-rtn.csv", "two-body,zonal:4", Regime::Geo),
        ("sim/geo-rtn-10m.csv", "two-body,zonal:4", Regime::Geo),
    ] {
        let mut e = ephemeris(name);
        assert_eq!(e.declared_model(), Some(declared), "{name}");
        let c = auto::resolve("auto", &e, None).unwrap();
        assert_eq!(
            (c.model.as_str(), c.reason.as_str()),
            (declared, "declared by the file"),
            "{name}"
        );
        assert_eq!(c.regime, None);
        e.comments.clear();
        let c = auto::resolve("auto", &e, None).unwrap();
        assert_eq!(c.regime, Some(regime), "{name}: {c:?}");
        assert_eq!(c.model, regime.model(), "{name}");
        assert!(c.reason.starts_with(regime.name()), "{name}: {}", c.reason);
        // The orbit's numbers: 700 km LEO (perigee 693 km at e = 0.001), the GPS-like MEO at
        // 20,200 km, GEO (the sidereal day; e below 1e-3). The positions-only fixtures' 5-point
        // derivative changes them by < 1e-3.
        let (hp, period_h) = (c.perigee_altitude_km.unwrap(), c.period_s.unwrap() / 3600.0);
        let (hp_range, period_range) = match regime {
            Regime::Leo => ((685.0, 700.0), (1.64, 1.66)),
            Regime::Meo => ((19_500.0, 20_500.0), (11.8, 12.1)),
            _ => ((35_700.0, 35_800.0), (23.9, 23.97)),
        };
        assert!(hp > hp_range.0 && hp < hp_range.1, "{name}: perigee {hp}");
        assert!(
            period_h > period_range.0 && period_h < period_range.1,
            "{name}: period {period_h} h"
        );
    }
    // A list is used as given, with the orbit recorded.
    let e = ephemeris("sim/leo-coast.csv");
    let c = auto::resolve("field:8,sun", &e, None).unwrap();
    assert_eq!(
        (c.model.as_str(), c.reason.as_str()),
        ("field:8,sun", "given")
    );
    assert!(c.perigee_altitude_km.is_some());
    // A declared model that --model cannot express, and an orbit that is not the Earth's, are
    // refused with what to do.
    for name in ["sim/cr3bp-tadpole.csv", "sim/hill-ellipse.csv"] {
        let mut e = ephemeris(name);
        let err = auto::resolve("auto", &e, None).unwrap_err().to_string();
        assert!(
            err.contains("declares the model") && err.contains("pass --model"),
            "{name}: {err}"
        );
        e.comments.clear();
        let err = auto::resolve("auto", &e, None).unwrap_err().to_string();
        assert!(
            err.contains("Earth orbit") && err.contains("pass --model"),
            "{name}: {err}"
        );
    }
}

#[test]
fn the_declaration_survives_conversion_to_oem() {
    // OEM keeps the CSV's `# comment` lines as COMMENT lines, and its reader gives them back.
    let dir = tempfile::tempdir().unwrap();
    let f = fixture("sim/leo-coast.csv");
    let out = kappa(&["convert", f.to_str().unwrap(), "x.oem"], dir.path());
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let oem = std::fs::read_to_string(dir.path().join("x.oem")).unwrap();
    assert!(oem.contains("COMMENT known two-body,zonal:6"), "{oem}");
    let e = read(&dir.path().join("x.oem"), &ReadOptions::default())
        .unwrap()
        .ephemerides
        .remove(0);
    assert_eq!(e.declared_model(), Some("two-body,zonal:6"));
}

#[test]
fn report_json_records_the_choice_and_the_console_prints_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Declared: the README's main job keeps its model.
    let f = fixture("sim/leo-coast-1m.csv");
    let out = kappa(
        &[
            "analyze",
            f.to_str().unwrap(),
            "--mode",
            "generic",
            "--out",
            "a",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr)
            .contains("note: leo-coast: model two-body,zonal:6 (auto: declared by the file)"),
        "{}",
        text(&out.stderr)
    );
    let r = report(&d.join("a"));
    let c = &r["settings"]["model_choice"];
    assert_eq!(c["requested"], "auto");
    assert_eq!(c["model"], "two-body,zonal:6");
    assert_eq!(c["reason"], "declared by the file");
    assert_eq!(r["model"], "two-body,zonal:6");
    assert_eq!(r["model_spec"], "two-body,zonal:6");
    assert_eq!(r["settings"]["gravity"]["file"], serde_json::Value::Null);
    // Undeclared: the LEO rule, its numbers, and the resolved model in the old keys.
    let g = undeclared("sim/leo-coast-1m.csv", d);
    let out = kappa(
        &[
            "analyze",
            g.to_str().unwrap(),
            "--mode",
            "generic",
            "--out",
            "b",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let err = text(&out.stderr);
    assert!(
        err.contains("model field:40,sun,moon,tides (auto: LEO: perigee altitude 69"),
        "{err}"
    );
    let r = report(&d.join("b"));
    let c = &r["settings"]["model_choice"];
    assert_eq!(c["requested"], "auto");
    assert_eq!(c["model"], "field:40,sun,moon,tides");
    assert_eq!(c["regime"], "leo");
    assert!(
        c["reason"]
            .as_str()
            .unwrap()
            .starts_with("LEO: perigee altitude")
    );
    let hp = c["perigee_altitude_km"].as_f64().unwrap();
    assert!(hp > 685.0 && hp < 700.0, "{hp}");
    assert!(c["period_s"].as_f64().unwrap() > 5900.0);
    assert!(c["eccentricity"].as_f64().unwrap() < 0.01);
    assert_eq!(r["model"], "two-body,field:40,sun,moon,tides");
    assert_eq!(r["model_spec"], "field:40,sun,moon,tides");
    // Given: recorded as given.
    let out = kappa(
        &[
            "analyze",
            g.to_str().unwrap(),
            "--mode",
            "generic",
            "--model",
            "zonal:6",
            "--out",
            "c",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let c = &report(&d.join("c"))["settings"]["model_choice"];
    assert_eq!(
        (c["requested"].as_str(), c["reason"].as_str()),
        (Some("zonal:6"), Some("given"))
    );
}

/// JGM-3 to degree and order 3, as a GMAT `.cof` (lines 8-14 of data/gravity/JGM3.cof).
const SMALL_COF: &str = "COMMENT   JGM-3 to degree and order 3, for kappa's tests\n\
POTFIELD  3  3  1 3.98600441500000e+14 6.37813630000000e+06 1.00000000000000e+00\n\
RECOEF    2  0   -4.84165374886470e-04\n\
RECOEF    2  1   -1.86987640000000e-10 1.19528010000000e-09\n\
RECOEF    2  2    2.43926074865630e-06-1.40026639758800e-06\n\
RECOEF    3  0    9.57170590888000e-07\n\
RECOEF    3  1    2.03013720555300e-06 2.48130798255610e-07\n\
RECOEF    3  2    9.04706341272910e-07-6.18922846478490e-07\n\
RECOEF    3  3    7.21144939823090e-07 1.41420398473540e-06\n\
END\n";

/// The same field as an ICGEM `.gfc`.
const SMALL_GFC: &str = "begin_of_head\n\
product_type              gravity_field\n\
modelname                 JGM-3-degree-3\n\
earth_gravity_constant    0.3986004415D+15\n\
radius                    0.63781363D+07\n\
max_degree                3\n\
norm                      fully_normalized\n\
tide_system               tide_free\n\
end_of_head\n\
gfc    2    0 -0.484165374886470D-03    0.0D+00\n\
gfc    2    1 -1.86987640000000d-10     1.19528010000000D-09\n\
gfc    2    2  2.43926074865630E-06    -1.40026639758800e-06\n\
gfc    3    0  0.957170590888000D-06    0.0\n\
gfc    3    1  2.03013720555300D-06     2.48130798255610D-07\n\
gfc    3    2  9.04706341272910D-07    -6.18922846478490D-07\n\
gfc    3    3  7.21144939823090D-07     1.41420398473540D-06\n";

fn sha256_hex(bytes: &[u8]) -> String {
    kappa::report::sha256_hex(bytes)
}

#[test]
fn gravity_files_give_field_n_to_their_degree_and_are_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("small.cof"), SMALL_COF).unwrap();
    std::fs::write(d.join("small.gfc"), SMALL_GFC).unwrap();
    let f = fixture("sim/leo-coast-1m.csv");
    let f = f.to_str().unwrap();
    for (file, name) in [("small.cof", "small"), ("small.gfc", "JGM-3-degree-3")] {
        let out_dir = format!("out-{file}");
        let out = kappa(
            &[
                "analyze",
                f,
                "--mode",
                "generic",
                "--model",
                "field:3,sun",
                "--gravity",
                file,
                "--out",
                &out_dir,
            ],
            d,
        );
        assert_eq!(out.status.code(), Some(0), "{file}: {}", text(&out.stderr));
        let r = report(&d.join(&out_dir));
        let g = &r["settings"]["gravity"];
        let sha = sha256_hex(&std::fs::read(d.join(file)).unwrap());
        assert_eq!(g["file"], file);
        assert_eq!(g["sha256"], sha.as_str());
        assert_eq!(g["name"], name);
        assert_eq!(g["degree"], 3);
        assert!(
            r["inputs"]
                .as_array()
                .unwrap()
                .iter()
                .any(|i| i["role"] == "gravity" && i["sha256"] == sha.as_str()),
            "{}",
            r["inputs"]
        );
        assert_eq!(r["model"], "two-body,field:3,sun");
        // Beyond the file's degree: refused before any work, naming the file.
        for (cmd, model) in [
            ("analyze", "field:4"),
            ("fit", "zonal:4"),
            ("analyze", "zonal:4,sun"),
        ] {
            let mut args = vec![cmd, f, "--model", model, "--gravity", file];
            args.extend(if cmd == "fit" {
                ["--out", "x.csv"]
            } else {
                ["--out", "x"]
            });
            let out = kappa(&args, d);
            let err = text(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{cmd} {model} {file}: {err}");
            assert!(
                err.contains(&format!(
                    "degree must be 2..3 (the degree of {name} in {file})"
                )),
                "{cmd} {model} {file}: {err}"
            );
            assert!(!d.join("x").exists() && !d.join("x.csv").exists());
        }
    }
    // fit takes the file too (its reference orbit from the file's field).
    let out = kappa(
        &[
            "fit",
            f,
            "--model",
            "zonal:3",
            "--gravity",
            "small.gfc",
            "--out",
            "fit.csv",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("reference orbit leo-coast: model two-body,zonal:3"),
        "{}",
        text(&out.stderr)
    );
    // A damaged file: a located error (file, line, what was expected), nothing written.
    let bad = SMALL_COF.replace(
        "RECOEF    3  1    2.03013720555300e-06",
        "RECOEF    3  1    2.03O13720555300e-06",
    );
    std::fs::write(d.join("bad.cof"), bad).unwrap();
    let out = kappa(&["analyze", f, "--gravity", "bad.cof", "--out", "y"], d);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.cof:7") && err.contains("2.03O13720555300e-06"),
        "{err}"
    );
    assert!(!d.join("y").exists());
    let out = kappa(&["analyze", f, "--gravity", "none.gfc", "--out", "y"], d);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("none.gfc"),
        "{}",
        text(&out.stderr)
    );
}

/// A field to degree 75: JGM-3's 2..70 and small made-up terms of degrees 71..75, as ICGEM.
fn degree_75_gfc() -> String {
    let mut s = String::from(
        "begin_of_head\nproduct_type gravity_field\nmodelname JGM-3-plus\nearth_gravity_constant 3.986004415e14\nradius 6378136.3\nmax_degree 75\nend_of_head\n",
    );
    for (n, m, c, sn) in kappa::dynamics::GravityField::jgm3().terms() {
        s += &format!("gfc {n} {m} {c:e} {sn:e}\n");
    }
    for n in 71..=75usize {
        for m in 0..=n {
            let c = 1e-9 / (n + m + 1) as f64;
            let sn = if m == 0 { 0.0 } else { -c / 2.0 };
            s += &format!("gfc {n} {m} {c:e} {sn:e}\n");
        }
    }
    s
}

#[test]
fn a_field_beyond_the_built_in_degree_passes_through_simulate_and_auto() {
    // field:75 is beyond the built-in JGM-3 (70): refused without --gravity, taken with a
    // file of degree 75. simulate records the file's sha256; auto then takes the declared
    // field:75 with the file, refuses it without, and warns when the file differs.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("big.gfc"), degree_75_gfc()).unwrap();
    std::fs::write(d.join("small.cof"), SMALL_COF).unwrap();
    let scenario = std::fs::read_to_string(fixture("scenarios/leo-coast.toml"))
        .unwrap()
        .replace("span_s = 21600.0", "span_s = 600.0")
        .replace("known = \"zonal:6\"", "known = \"field:75\"");
    std::fs::write(d.join("s.toml"), scenario).unwrap();
    let out = kappa(&["simulate", "s.toml", "--out", "e.csv"], d);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("2..70"), "{}", text(&out.stderr));
    let out = kappa(
        &[
            "simulate",
            "s.toml",
            "--gravity",
            "big.gfc",
            "--out",
            "e.csv",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let csv = std::fs::read_to_string(d.join("e.csv")).unwrap();
    let sha = sha256_hex(&std::fs::read(d.join("big.gfc")).unwrap());
    assert!(csv.contains("# comment known two-body,field:75"), "{csv}");
    assert!(
        csv.contains(&format!("# comment gravity-file sha256 {sha}")),
        "{csv}"
    );
    let out = kappa(
        &[
            "analyze",
            "e.csv",
            "--mode",
            "generic",
            "--gravity",
            "big.gfc",
            "--out",
            "a",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(
        !text(&out.stderr).contains("warning"),
        "{}",
        text(&out.stderr)
    );
    assert_eq!(report(&d.join("a"))["model"], "two-body,field:75");
    let out = kappa(&["analyze", "e.csv", "--mode", "generic", "--out", "b"], d);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("declares the model `two-body,field:75`") && err.contains("--gravity"),
        "{err}"
    );
    // A list given with --model field:75 gets past the command line's check to the file's.
    let out = kappa(
        &[
            "analyze",
            "e.csv",
            "--mode",
            "generic",
            "--model",
            "field:75,sun",
            "--gravity",
            "big.gfc",
            "--out",
            "c",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    // Another file than the one the data were made with: a warning naming both.
    let e = read(&d.join("e.csv"), &ReadOptions::default())
        .unwrap()
        .ephemerides
        .remove(0);
    assert_eq!(e.declared_gravity_sha256(), Some(sha.as_str()));
    let out = kappa(
        &[
            "analyze",
            "e.csv",
            "--mode",
            "generic",
            "--model",
            "zonal:3",
            "--gravity",
            "small.cof",
            "--out",
            "d",
        ],
        d,
    );
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(
        err.contains(&format!("made with the gravity file of sha256 {sha}"))
            && err.contains("small.cof"),
        "{err}"
    );
}

#[test]
fn field_8_from_the_shipped_file_is_todays_field_8_to_their_difference() {
    // `--gravity data/gravity/JGM3.cof --model field:8` (JGM-3 through the normalised
    // recursion, with the Earth rotation) against today's `field:8` (the typed-in EGM2008,
    // Cunningham): the two Earths differ to degree 8 by < 6e-10 km/s^2 at 300 km (tests/gravity.rs
    // `normalised_recursion_matches_cunningham_at_degree_8`), and a misread file or a wrong
    // rotation would differ by 1e-6 or more. The shipped file is the one the binary embeds.
    use kappa::dynamics::{
        GravityField, StateContext, parse_gravity_models, parse_gravity_models_with,
    };
    let shipped = GravityField::read(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/gravity/JGM3.cof"),
    )
    .unwrap();
    assert_eq!(shipped.sha256(), GravityField::jgm3().sha256());
    let from_file = parse_gravity_models_with("field:8", Some(&shipped)).unwrap();
    let today = parse_gravity_models("field:8").unwrap();
    let epoch = hifitime::Epoch::from_gregorian_utc_at_midnight(2024, 3, 1);
    for (k, r) in [
        nalgebra::Vector3::new(6678.0, 0.0, 0.0),
        nalgebra::Vector3::new(3000.0, -4000.0, 4500.0),
        nalgebra::Vector3::new(10.0, 20.0, 7078.0),
        nalgebra::Vector3::new(-30_000.0, 29_000.0, 1000.0),
    ]
    .into_iter()
    .enumerate()
    {
        let ctx = StateContext {
            epoch: kappa::time::add_ns(epoch, k as i64 * 3_600_000_000_000),
            t_s: 0.0,
            r,
            v: nalgebra::Vector3::zeros(),
            mass_kg: 1.0,
            arc_km: 0.0,
            angle_rad: 0.0,
        };
        let (a, b) = (from_file[1].acceleration(&ctx), today[1].acceleration(&ctx));
        let d = (a - b).norm();
        assert!(d < 6e-10, "{r:?}: {d:e} km/s^2 of {:e}", b.norm());
        assert!(b.norm() > 1e-9, "{r:?}: the field is there");
    }
}
