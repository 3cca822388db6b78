//! The real binary, run in a temporary directory: outputs, messages, exit codes.

mod common;

use std::process::Command;

use common::{kappa, kappa_bin, real_data, text};

#[test]
fn inspect_real_sp3_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let f = real_data().join("COD0MGXFIN_20181260000_01D_05M_ORB.SP3");
    let out = kappa(&["inspect", f.to_str().unwrap()], dir.path());
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    assert!(s.contains("(sp3, 81 objects)"), "{s}");
    assert!(
        s.contains("frame IGS14 (Earth-fixed), centre EARTH, time scale GPS"),
        "{s}"
    );
    assert!(s.contains("G01"), "{s}");
    let out = kappa(&["inspect", "--json", f.to_str().unwrap()], dir.path());
    assert_eq!(out.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON only");
    let objects = v[0]["objects"].as_array().unwrap();
    assert_eq!(objects.len(), 81);
    assert_eq!(objects[0]["samples"], 289);
    assert_eq!(objects[0]["step"]["median_s"], 300.0);
    assert_eq!(objects[0]["frame_kind"], "earth-fixed");
    assert_eq!(
        v[0]["sha256"],
        "6580f53c761f23082defd0d1a56609c4361414bdfdca4e3271204da8ba8eee56"
    );
}

#[test]
fn warnings_go_to_stderr_and_stdout_stays_clean() {
    let dir = tempfile::tempdir().unwrap();
    let f = real_data().join("grgja203.b08243.e08247.D_S.sp3");
    let out = kappa(&["inspect", "--json", f.to_str().unwrap()], dir.path());
    assert_eq!(out.status.code(), Some(0));
    assert!(text(&out.stderr).contains("warning:") && text(&out.stderr).contains("m/s"));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON only");
    assert_eq!(v[0]["warnings"].as_array().unwrap().len(), 1);
}

#[test]
fn bad_input_exits_2_with_a_located_message() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("bad.csv"),
        "# frame: EME2000\nt,x,y,z\n0,7000,0,0\n10,7000,zz,0\n",
    )
    .unwrap();
    let out = kappa(&["inspect", "bad.csv"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    let e = text(&out.stderr);
    assert!(
        e.contains("bad.csv:4") && e.contains("column 3 (y)") && e.contains("`zz`"),
        "{e}"
    );
    assert!(out.stdout.is_empty());
    assert!(!e.contains("panicked"));
}

#[test]
fn missing_file_and_bad_flags_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = kappa(&["inspect", "nope.csv"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("nope.csv"));
    let f = real_data().join("sample04.oem");
    let out = kappa(
        &["inspect", "--format", "fits", f.to_str().unwrap()],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("--format"),
        "{}",
        text(&out.stderr)
    );
    let out = kappa(
        &["inspect", "--no-such-flag", f.to_str().unwrap()],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn convert_round_trips_and_writes_atomically() {
    let dir = tempfile::tempdir().unwrap();
    let f = real_data().join("ISS.OEM_J2K_EPH.xml");
    let out = kappa(&["convert", f.to_str().unwrap(), "iss.oem"], dir.path());
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let out = kappa(&["convert", "iss.oem", "iss.csv"], dir.path());
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let out = kappa(&["convert", "iss.csv", "iss2.csv"], dir.path());
    assert_eq!(out.status.code(), Some(0));
    let a = std::fs::read(dir.path().join("iss.csv")).unwrap();
    let b = std::fs::read(dir.path().join("iss2.csv")).unwrap();
    assert_eq!(a, b, "CSV -> CSV is a fixed point");
    // No temporary files are left behind.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains("kappa-tmp")), "{names:?}");
}

#[test]
fn convert_never_overwrites_its_input_and_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let src = real_data().join("sample04.oem");
    std::fs::copy(&src, dir.path().join("in.oem")).unwrap();
    let out = kappa(&["convert", "in.oem", "in.oem"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("refusing to overwrite an input"));
    assert_eq!(
        std::fs::read(dir.path().join("in.oem")).unwrap(),
        std::fs::read(&src).unwrap()
    );
    // Positions-only SP3 cannot be an OEM: error, and no output file at all.
    let sp3 = real_data().join("ESA0OPSRAP_20232390000_01D_15M_ORB.SP3");
    let out = kappa(&["convert", sp3.to_str().unwrap(), "out.oem"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("no velocities"));
    assert!(!dir.path().join("out.oem").exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn convert_one_object_to_inertial() {
    let dir = tempfile::tempdir().unwrap();
    let sp3 = real_data().join("COD0MGXFIN_20181260000_01D_05M_ORB.SP3");
    let eop = real_data().join("eop/finals2000A.all");
    let out = kappa(
        &[
            "convert",
            sp3.to_str().unwrap(),
            "g05.csv",
            "--object",
            "G05",
            "--inertial",
            "--eop",
            eop.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let csv = std::fs::read_to_string(dir.path().join("g05.csv")).unwrap();
    assert!(
        csv.contains("# object: G05") && csv.contains("# frame: GCRF"),
        "{csv:.300}"
    );
    assert_eq!(csv.lines().filter(|l| !l.starts_with('#')).count(), 290);
    let out = kappa(
        &["convert", sp3.to_str().unwrap(), "x.csv", "--object", "G99"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("no object `G99`"));
}

#[test]
fn an_unknown_template_subcommand_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = kappa(&["template", "x"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    // clap names the subcommands there are.
    let err = text(&out.stderr);
    assert!(
        err.contains("unrecognized subcommand") && err.contains("'x'"),
        "{err}"
    );
}

#[test]
fn the_readme_main_command_runs_on_the_shipped_fixture() {
    // The README's main command: kappa analyze on the three-burn LEO fixture.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let fixture = root.join("fixtures/sim/leo-burns-1m.csv");
    let out_dir = dir.path().join("out");
    let out = kappa(
        &[
            "analyze",
            fixture.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ],
        root,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("manoeuvres: 3"), "{stdout}");
    for name in [
        "accel.csv",
        "curvature.csv",
        "report.json",
        "accel_rtn.svg",
        "curvature.svg",
        "report.html",
    ] {
        assert!(out_dir.join(name).is_file(), "{name} missing");
    }
    let accel = std::fs::read_to_string(out_dir.join("accel.csv")).unwrap();
    let mut lines = accel.lines();
    assert!(
        lines
            .next()
            .unwrap()
            .starts_with("t,ax,ay,az,sigma_ax,sigma_ay,sigma_az,ar,at,an"),
        "the header is the first line"
    );
    assert_eq!(lines.count(), 2161);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap())
            .unwrap();
    let m = report["manoeuvres"].as_array().unwrap();
    assert_eq!(m.len(), 3);
    for key in [
        "start_s",
        "stop_s",
        "start_epoch",
        "duration_s",
        "mean_accel_km_s2",
        "direction_rtn",
        "delta_v_km_s",
        "sigma_delta_v_km_s",
        "p_value",
    ] {
        assert!(!m[0][key].is_null(), "manoeuvre key {key}");
    }
    assert_eq!(report["attribution"].as_array().unwrap().len(), 4);
    assert_eq!(
        report["inputs"][0]["sha256"].as_str().unwrap().len(),
        64,
        "input hash"
    );
    assert!(report["settings"]["detect"]["false_alarm"].as_f64() == Some(1e-3));
}

#[test]
fn analyze_in_generic_mode_writes_the_same_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let fixture = root.join("fixtures/sim/leo-burns-1m.csv");
    let out = kappa(
        &[
            "analyze",
            fixture.to_str().unwrap(),
            "--mode",
            "generic",
            "--out",
            "g",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("generic mode") && stdout.contains("manoeuvres: 3"),
        "{stdout}"
    );
    for f in [
        "accel.csv",
        "curvature.csv",
        "report.json",
        "accel_rtn.svg",
        "curvature.svg",
        "report.html",
    ] {
        assert!(dir.path().join("g").join(f).exists(), "{f}");
    }
    let accel = std::fs::read_to_string(dir.path().join("g/accel.csv")).unwrap();
    assert!(accel.starts_with("t,ax,ay,az,sigma_ax,sigma_ay,sigma_az,ar,at,an"));
    // The end zones and the blur around burns are flagged.
    assert!(accel.lines().any(|l| l.contains(",e,") || l.contains("e,")));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("g/report.json")).unwrap())
            .unwrap();
    assert_eq!(report["mode"], "generic");
    assert_eq!(report["manoeuvres"].as_array().unwrap().len(), 3);
    assert!(report["residual"][0].get("batch_iterations").is_none());
    // More than one detection scale.
    assert!(report["arcs"][0]["detection"].as_array().unwrap().len() > 1);
    let out = kappa(
        &[
            "analyze",
            fixture.to_str().unwrap(),
            "--mode",
            "batch",
            "--out",
            "h",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("batch"));
    assert!(!dir.path().join("h").exists());
}

#[test]
fn analyze_bad_input_exits_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("bad.csv"),
        "t,x,y,z\n0,7000,0,0\n10,7000,abc,0\n",
    )
    .unwrap();
    let out = kappa(&["analyze", "bad.csv", "--out", "out"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(err.contains("bad.csv:3") && err.contains("abc"), "{err}");
    assert!(
        !dir.path().join("out").exists(),
        "no output directory on error"
    );
    let out = kappa(
        &["analyze", "bad.csv", "--out", "out", "--model", "zonal:9"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("zonal:9"));
}

#[test]
fn fit_and_curvature_run_on_fixtures_and_real_files() {
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let fixture = root.join("fixtures/sim/leo-thrust-1m.csv");
    let out = kappa(
        &["fit", fixture.to_str().unwrap(), "--out", "fit.csv"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let fit = std::fs::read_to_string(dir.path().join("fit.csv")).unwrap();
    let header = fit.lines().find(|l| l.starts_with("t,")).unwrap();
    assert!(
        header.starts_with("t,x,y,z,vx,vy,vz,ax,ay,az,jx,jy,jz,sigma_x"),
        "{header}"
    );
    assert_eq!(fit.lines().filter(|l| !l.starts_with('#')).count(), 2162);
    let out = kappa(
        &[
            "curvature",
            fixture.to_str().unwrap(),
            "--out",
            "c.csv",
            "--plot",
            "c.svg",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let c = std::fs::read_to_string(dir.path().join("c.csv")).unwrap();
    assert!(c.contains("t,kappa,sigma_kappa,tau,sigma_tau,rho,sigma_rho,speed,speed_rate"));
    assert!(
        std::fs::read_to_string(dir.path().join("c.svg"))
            .unwrap()
            .starts_with("<svg")
    );
    // Real files: the ISS OEM, a DORIS SP3 with velocities, one GNSS satellite.
    for (file, extra) in [
        ("ISS.OEM_J2K_EPH.xml", vec![]),
        ("ssas3a20.b18358.e19003.DG_.sp3", vec![]),
        (
            "COD0MGXFIN_20181260000_01D_05M_ORB.SP3",
            vec!["--object", "G05"],
        ),
    ] {
        let f = real_data().join(file);
        let mut args = vec!["curvature", f.to_str().unwrap(), "--out", "real.csv"];
        args.extend(extra);
        let out = kappa(&args, dir.path());
        assert_eq!(out.status.code(), Some(0), "{file}: {}", text(&out.stderr));
    }
    // Several objects and no --object: a clear error.
    let f = real_data().join("COD0MGXFIN_20181260000_01D_05M_ORB.SP3");
    let out = kappa(&["fit", f.to_str().unwrap(), "--out", "x.csv"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("pass --object"),
        "{}",
        text(&out.stderr)
    );
    assert!(!dir.path().join("x.csv").exists());
    // The reference-orbit mode.
    let out = kappa(
        &[
            "fit",
            fixture.to_str().unwrap(),
            "--model",
            "zonal:6",
            "--out",
            "y.csv",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("reference orbit leo-thrust: model two-body,zonal:6"),
        "{}",
        text(&out.stderr)
    );
    let out = kappa(
        &[
            "fit",
            fixture.to_str().unwrap(),
            "--model",
            "zonal:9",
            "--out",
            "z.csv",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("degree must be 2..6"),
        "{}",
        text(&out.stderr)
    );
    // Earth-fixed input in reference-orbit mode is rotated to the GCRF first (with the EOP),
    // and long arcs are fitted in 6 h segments: a GNSS day is four.
    let sp3 = real_data().join("COD0MGXFIN_20181260000_01D_05M_ORB.SP3");
    let eop = real_data().join("eop/finals2000A.all");
    let out = kappa(
        &[
            "fit",
            sp3.to_str().unwrap(),
            "--object",
            "G05",
            "--model",
            "field:8,sun,moon",
            "--eop",
            eop.to_str().unwrap(),
            "--out",
            "w.csv",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("rotated from IGS14 to GCRF"),
        "{}",
        text(&out.stderr)
    );
    let w = std::fs::read_to_string(dir.path().join("w.csv")).unwrap();
    assert!(w.contains("# frame: GCRF"));
    let arcs: std::collections::BTreeSet<String> = w
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('t'))
        .map(|l| l.rsplit(',').next().unwrap().to_string())
        .collect();
    // One day of a 12-hour orbit: segments of at least one period, so two.
    assert_eq!(arcs.len(), 2);
}

#[test]
fn gte_reproduces_table_6() {
    let dir = tempfile::tempdir().unwrap();
    let out = kappa(
        &[
            "gte",
            "--radius-km",
            "6578",
            "--family",
            "conic",
            "--e",
            "0.73",
            "--mu",
            "398600",
            "--json",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let t = &v["transfer"];
    assert!((t["kappa_f_1_km"].as_f64().unwrap() - 8.7879e-5).abs() < 1e-4 * 8.7879e-5);
    assert!((t["speed_f_km_s"].as_f64().unwrap() - 10.24).abs() < 0.005);
    assert!((t["speed_change_km_s"].as_f64().unwrap() - 2.45).abs() < 0.005);
    let out = kappa(
        &["gte", "--radius-km", "6578", "--family", "conic"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("--e"));
}

fn write(dir: &std::path::Path, name: &str, body: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, body).unwrap();
    p
}

/// An observed low-thrust arc (0.1 N on 500 kg for 3 h, 1 m noise) screened from the CLI:
/// a 0.2 N engine flies it (exit 0); a 0.075 N one does not, exactly during the burn, by
/// the ratio 0.1 / 0.075 (exit 1); the JSON and CSV contracts hold; a batch with a bad
/// capability value is an error with its location (exit 2) and writes nothing.
#[test]
fn screen_exit_codes_reports_and_intervals() {
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let fixture = root.join("fixtures/sim/leo-thrust-1m.csv");
    let f = fixture.to_str().unwrap();
    let big = write(
        dir.path(),
        "big.toml",
        "max_thrust_n = 0.2\nmass_kg = 500.0\nisp_s = 1500.0\n",
    );
    let small = write(
        dir.path(),
        "small.toml",
        "max_thrust_n = 0.075\nmass_kg = 500.0\nisp_s = 1500.0\n",
    );
    let out = kappa(
        &["screen", f, "--capability", big.to_str().unwrap()],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(
        text(&out.stdout).contains("1 of 1 candidates feasible"),
        "{}",
        text(&out.stdout)
    );
    let out = kappa(
        &[
            "screen",
            f,
            "--capability",
            small.to_str().unwrap(),
            "--out",
            "screen.json",
            "--csv",
            "table.csv",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("screen.json")).unwrap()).unwrap();
    for key in [
        "tool",
        "version",
        "inputs",
        "capability",
        "settings",
        "summary",
        "candidates",
    ] {
        assert!(v.get(key).is_some(), "report.json lacks {key}");
    }
    assert_eq!(v["inputs"][0]["sha256"].as_str().unwrap().len(), 64);
    // The one provenance record: the command line as given and the same inputs.
    assert_eq!(v["provenance"]["command"], "screen");
    assert_eq!(v["provenance"]["command_line"][1], "screen");
    assert_eq!(v["provenance"]["inputs"], v["inputs"]);
    assert_eq!(v["provenance"]["tool"]["version"], v["version"]);
    let c = &v["candidates"][0];
    assert_eq!(c["verdict"], "infeasible");
    let iv = c["infeasible_intervals"].as_array().unwrap();
    let span = |i: &serde_json::Value| {
        (
            i["start_s"].as_f64().unwrap(),
            i["stop_s"].as_f64().unwrap(),
        )
    };
    // The burn is 3600-14400 s and the best estimate holds its edges to about a second
    // (docs/analyze-accuracy.md); 10 s sampling.
    let burn: Vec<&serde_json::Value> = iv
        .iter()
        .filter(|i| span(i).0 < 14400.0 && span(i).1 > 3600.0)
        .collect();
    assert_eq!(burn.len(), 1, "{iv:?}");
    let (start, stop) = span(burn[0]);
    assert!(
        (start - 3600.0).abs() <= 10.0 && (stop - 14400.0).abs() <= 10.0,
        "{start} {stop}"
    );
    // Elsewhere the best estimate is the smoothed remainder, whose sigma at the arc's two
    // ends is 5e-8 to 9e-8 km/s^2 per axis over the first and last minute (60 % of the
    // limit): a demand there may exceed the limit; nowhere else.
    for i in iv
        .iter()
        .filter(|i| span(i).1 < 3600.0 || span(i).0 > 14400.0)
    {
        let (a, b) = span(i);
        assert!(
            b <= 120.0 || a >= 21600.0 - 120.0,
            "an interval away from the ends: {a} {b}"
        );
    }
    // Ratio 0.1 / 0.075 at the start of the burn (3 h of 0.1 N at Isp 1500 s burns 0.07 kg
    // of 500 kg, 1.5e-4 of the ratio): 1.3333 to within the estimate's 0.1 % accuracy.
    let worst = burn[0]["worst_ratio"].as_f64().unwrap();
    assert!((worst - 4.0 / 3.0).abs() < 2e-3, "worst ratio {worst}");
    assert!(c["margin"].as_f64().unwrap() < 0.0);
    let csv = std::fs::read_to_string(dir.path().join("table.csv")).unwrap();
    assert!(
        csv.starts_with("candidate,path,kind,verdict,margin,worst_ratio,"),
        "{csv}"
    );
    assert!(
        csv.lines()
            .nth(1)
            .unwrap()
            .contains(",ephemeris,infeasible,"),
        "{csv}"
    );
    // A bad value: error with the file, line and key; exit 2; no output written.
    let bad = write(
        dir.path(),
        "bad.toml",
        "max_thrust_n = 0.1\nmass_kg = -5.0\nisp_s = 300.0\n",
    );
    let out = kappa(
        &[
            "screen",
            f,
            "--capability",
            bad.to_str().unwrap(),
            "--out",
            "bad.json",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("bad.toml:2:") && err.contains("`-5`") && err.contains("mass_kg > 0"),
        "{err}"
    );
    assert!(!dir.path().join("bad.json").exists());
}

/// A directory is a batch: scenario candidates sorted feasible first by margin; one
/// infeasible candidate makes the exit code 1.
#[test]
fn screen_a_directory_batch_of_scenarios() {
    let dir = tempfile::tempdir().unwrap();
    let batch = dir.path().join("batch");
    std::fs::create_dir(&batch).unwrap();
    let mu = 398_600.441_5_f64;
    for (name, b) in [("gentle", 1e-5), ("steep", 2e-4), ("middle", 3e-5)] {
        let r = 7000.0_f64;
        let (s, g) = ((mu / r).sqrt(), f64::atan(b));
        write(
            &batch,
            &format!("{name}.toml"),
            &format!(
                "name = \"{name}\"\nepoch = \"2024-03-01T00:00:00 UTC\"\nspan_s = 3000.0\nstep_s = 60.0\n\n[initial.cartesian]\nposition_km = [{r}, 0.0, 0.0]\nvelocity_km_s = [{}, {}, 0.0]\n\n[[constraint]]\ntype = \"log-spiral\"\nb = {b:e}\n",
                s * g.sin(),
                s * g.cos()
            ),
        );
    }
    let cap = write(
        dir.path(),
        "cap.toml",
        "max_thrust_n = 0.1\nmass_kg = 500.0\nisp_s = 3000.0\n",
    );
    let out = kappa(
        &[
            "screen",
            "batch",
            "--capability",
            cap.to_str().unwrap(),
            "--out",
            "s.json",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("s.json")).unwrap()).unwrap();
    let names: Vec<&str> = v["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    // b* = 4.9e-5 for 0.1 N on 500 kg at 7000 km: gentle (margin 0.8) before middle (0.4),
    // then steep (ratio 4).
    assert_eq!(names, ["gentle", "middle", "steep"]);
    assert_eq!(v["summary"]["feasible"], 2);
    assert_eq!(v["summary"]["infeasible"], 1);
}

#[test]
fn template_fit_show_match_and_use_as_constraint() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scenario = root.join("fixtures/paper/hypotrochoid.toml");
    // Observe the paper's hypotrochoid flight at 1 m noise.
    let out = kappa(
        &[
            "control",
            scenario.to_str().unwrap(),
            "--out",
            "obs.csv",
            "--control",
            "u.csv",
            "--noise-km",
            "0.001",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    // Fit: auto picks the hypotrochoid and recovers a, b, h within 3 sigma.
    let out = kappa(
        &[
            "template",
            "fit",
            "obs.csv",
            "--out",
            "fitted.json",
            "--plot",
            "fit.svg",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(
        text(&out.stdout).contains("hypotrochoid template"),
        "{}",
        text(&out.stdout)
    );
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("fitted.json")).unwrap()).unwrap();
    assert_eq!(t["format"], "kappa-template");
    assert_eq!(t["shape"]["family"], "hypotrochoid");
    assert_eq!(t["ranking"][0]["family"], "hypotrochoid");
    for (k, truth) in [20000.0, 8000.0, 20000.0].iter().enumerate() {
        let p = &t["parameters"][k];
        let (v, s) = (p["value"].as_f64().unwrap(), p["sigma"].as_f64().unwrap());
        assert!((v - truth).abs() <= 3.0 * s, "{}: {v} +- {s}", p["name"]);
    }
    assert!(d.join("fit.svg").exists());
    // The same fit from the curvature.csv of the same smoothing: the same parameters (the
    // table's shortest round-trip floats carry every bit the fit used).
    let out = kappa(&["curvature", "obs.csv", "--out", "curv.csv"], d);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let out = kappa(
        &["template", "fit", "curv.csv", "--out", "from-csv.json"],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("from-csv.json")).unwrap()).unwrap();
    assert_eq!(c["shape"]["family"], "hypotrochoid");
    assert_eq!(c["signed"], true);
    for k in 0..3 {
        let (a, b) = (
            t["parameters"][k]["value"].as_f64().unwrap(),
            c["parameters"][k]["value"].as_f64().unwrap(),
        );
        assert!((a - b).abs() < 1e-9 * a, "parameter {k}: {a} vs {b}");
    }
    // Show, with its plot.
    let out = kappa(
        &["template", "show", "fitted.json", "--plot", "show.svg"],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("h_km"), "{}", text(&out.stdout));
    assert!(
        std::fs::read_to_string(d.join("show.svg"))
            .unwrap()
            .contains("<svg")
    );
    // Match against the shipped library: the paper's template first.
    let lib = root.join("fixtures/templates");
    let out = kappa(
        &[
            "template",
            "match",
            "obs.csv",
            "--library",
            lib.to_str().unwrap(),
            "--out",
            "rank.json",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("rank.json")).unwrap()).unwrap();
    assert_eq!(r["ranking"][0]["label"], "paper-table-3-hypotrochoid");
    assert_eq!(r["ranking"].as_array().unwrap().len(), 4);
    // A profile template, flown by `kappa control` from a state of the observed arc.
    let out = kappa(
        &[
            "template",
            "fit",
            "obs.csv",
            "--family",
            "profile",
            "--variable",
            "time",
            "--out",
            "prof.json",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let scen = write(
        d,
        "regen.toml",
        "name = \"regen\"\nepoch = \"2024-03-01T00:00:00 TT\"\nspan_s = 3600.0\nstep_s = 60.0\nknown = \"\"\n\
         [initial.cartesian]\nposition_km = [32000.0, 0.0, 0.0]\nvelocity_km_s = [0.0, 3.52, 0.0]\n\
         [[constraint]]\ntype = \"template\"\nfile = \"prof.json\"\n",
    );
    let out = kappa(
        &[
            "control",
            scen.to_str().unwrap(),
            "--out",
            "regen.csv",
            "--control",
            "regen-u.csv",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    // Screening accepts the template scenario as a candidate: the ion engine cannot fly it.
    let cap = root.join("fixtures/capability/ion-engine.toml");
    let out = kappa(
        &[
            "screen",
            scenario.to_str().unwrap(),
            "--capability",
            cap.to_str().unwrap(),
        ],
        d,
    );
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    // Errors: a malformed curvature.csv (file, line, column, text), an unknown family, a bad
    // template file, a scenario naming a missing template.
    write(
        d,
        "bad-curv.csv",
        "# kappa 0.1.0 curvature history\nt,kappa,sigma_kappa,flags,arc,r,s,theta\n0,1e-4,1e-9,,0,7000,0,0\n60,abc,1e-9,,0,7000,1,0.01\n",
    );
    let out = kappa(&["template", "fit", "bad-curv.csv", "--out", "y.json"], d);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("bad-curv.csv:4") && err.contains("kappa") && err.contains("abc"),
        "{err}"
    );
    assert!(!d.join("y.json").exists());
    let out = kappa(
        &[
            "template", "fit", "obs.csv", "--family", "blob", "--out", "x.json",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("log-spiral"),
        "{}",
        text(&out.stderr)
    );
    assert!(!d.join("x.json").exists());
    write(
        d,
        "bad.json",
        "{\n  \"format\": \"kappa-template\",\n  \"version\": 1,\n  \"shape\": { \"family\": \"circle\", \"radius_km\": -5 }\n}\n",
    );
    let out = kappa(&["template", "show", "bad.json"], d);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("bad.json:4:"),
        "{}",
        text(&out.stderr)
    );
    let scen = write(
        d,
        "missing.toml",
        "name = \"m\"\nepoch = \"2024-03-01T00:00:00 TT\"\nspan_s = 60.0\nstep_s = 60.0\nknown = \"\"\n\
         [initial.cartesian]\nposition_km = [32000.0, 0.0, 0.0]\nvelocity_km_s = [0.0, 3.52, 0.0]\n\
         [[constraint]]\ntype = \"template\"\nfile = \"nowhere.json\"\n",
    );
    let out = kappa(
        &[
            "control",
            scen.to_str().unwrap(),
            "--out",
            "m.csv",
            "--control",
            "mu.csv",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("nowhere.json"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn a_closed_stdout_ends_quietly_without_a_panic() {
    // `kappa control ... | head -c 1`: head closes the pipe after one byte, and kappa's
    // summary lines then go nowhere. The process must end (SIGPIPE, as other Unix tools)
    // without a panic message.
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let scenario = root.join("fixtures/paper/geo-cluster-150m.toml");
    let script = format!(
        "'{}' control '{}' --out t.csv --control c.csv | head -c 1 > /dev/null",
        kappa_bin().display(),
        scenario.display()
    );
    let out = Command::new("sh")
        .arg("-c")
        .arg(&script)
        .current_dir(dir.path())
        .output()
        .unwrap();
    let err = text(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    // The outputs were written before the summary.
    assert!(dir.path().join("t.csv").exists() && dir.path().join("c.csv").exists());
}
