//! `kappa score`: hand-made accel.csv / truth / report.json files whose scores can be worked
//! out by hand (a constant error, a missed burn, a false burn, an edge error, the manoeuvre
//! column without a report), the exit codes 0 / 1 / 2, the truth files' burn lines, and one
//! run of simulate -> analyze -> score end to end.

mod common;

use std::path::Path;
use std::process::Output;

use common::{assert_close, kappa, text};
use kappa::numeric::Tolerance;

fn json(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("stdout is one JSON object ({e}): {}", text(&out.stdout)))
}

/// One row of a hand-made accel.csv.
struct Row {
    t: f64,
    a: [f64; 3],
    sigma: [f64; 3],
    manoeuvre: Option<usize>,
}

/// An accel.csv with `kappa analyze`'s header: the scored columns from `rows`, zeros in the
/// others.
fn accel_csv(rows: &[Row]) -> String {
    let header = kappa::report::ACCEL_HEADER;
    let names: Vec<&str> = header.split(',').collect();
    let mut out = format!("{header}\n");
    for r in rows {
        let fields: Vec<String> = names
            .iter()
            .map(|n| match *n {
                "t" => r.t.to_string(),
                "ax" | "ay" | "az" => r.a[(n.as_bytes()[1] - b'x') as usize].to_string(),
                "sigma_ax" | "sigma_ay" | "sigma_az" => {
                    r.sigma[(n.as_bytes()[7] - b'x') as usize].to_string()
                }
                "flags" => String::new(),
                "manoeuvre" => r.manoeuvre.map(|m| m.to_string()).unwrap_or_default(),
                "arc" => "0".into(),
                "epoch" => "2024-03-01T00:00:00.000 UTC".into(),
                _ => "0".into(),
            })
            .collect();
        out.push_str(&fields.join(","));
        out.push('\n');
    }
    out
}

/// The hand-made case: samples at t = 0, 10, .., 90 s; one true burn of 1e-6 km/s^2 on x
/// over [30, 60) s (delta-V 3e-5 km/s); the estimate is the truth plus (3, 4, 0) e-9 km/s^2
/// at every sample, with sigma 1e-9 on each axis. So |e| = 5e-9 everywhere: the RMS of
/// every region is 5e-9, and rms(error/sigma) = sqrt((9 + 16 + 0) / 3) = 2.887.
fn true_a(t: f64) -> [f64; 3] {
    if (30.0..60.0).contains(&t) {
        [1e-6, 0.0, 0.0]
    } else {
        [0.0; 3]
    }
}

const TIMES: [f64; 10] = [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0];

fn truth_csv(burn_lines: &str) -> String {
    let mut s = format!("# kappa test truth\n{burn_lines}t,ax,ay,az\n");
    for t in TIMES {
        let a = true_a(t);
        s.push_str(&format!("{t},{},{},{}\n", a[0], a[1], a[2]));
    }
    s
}

const ONE_BURN: &str = "# burns: 1\n# burn 0: start_s=30 stop_s=60 delta_v_km_s=3e-5\n";

fn constant_error_rows(manoeuvre: impl Fn(f64) -> Option<usize>) -> Vec<Row> {
    TIMES
        .iter()
        .map(|&t| {
            let a = true_a(t);
            Row {
                t,
                a: [a[0] + 3e-9, a[1] + 4e-9, a[2]],
                sigma: [1e-9; 3],
                manoeuvre: manoeuvre(t),
            }
        })
        .collect()
}

/// Writes accel.csv (and report.json when given) into `dir/out`, and truth.csv into `dir`.
fn case(dir: &Path, rows: &[Row], truth: &str, report: Option<&str>) {
    std::fs::create_dir_all(dir.join("out")).unwrap();
    std::fs::write(dir.join("out/accel.csv"), accel_csv(rows)).unwrap();
    if let Some(r) = report {
        std::fs::write(dir.join("out/report.json"), r).unwrap();
    }
    std::fs::write(dir.join("truth.csv"), truth).unwrap();
}

fn score(dir: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["score", "out/accel.csv", "truth.csv"];
    args.extend(extra);
    kappa(&args, dir)
}

/// Rounding of the hand computations: sums of ten squares of numbers near 1e-9 and 1e-6.
const HAND: Tolerance = Tolerance::new(0.0, 1e-12);

#[test]
fn a_constant_error_gives_its_norm_in_every_region() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let report = r#"{"manoeuvres": [{"start_s": 30.0, "stop_s": 60.0, "delta_v_km_s": 3e-5, "sigma_start_s": 0.5, "sigma_stop_s": 0.5}]}"#;
    case(
        d,
        &constant_error_rows(|_| None),
        &truth_csv(ONE_BURN),
        Some(report),
    );
    let out = score(d, &["--json"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let v = json(&out);
    assert_eq!(v["format"], "kappa-score");
    assert_eq!(v["samples"]["matched"], 10);
    for region in ["whole", "inside", "outside", "edges"] {
        let r = &v["regions"][region];
        assert_close(
            &format!("{region} RMS"),
            5e-9,
            r["rms_km_s2"].as_f64().unwrap(),
            HAND,
        );
        assert_close(
            &format!("{region} rms(error/sigma)"),
            (25.0f64 / 3.0).sqrt(),
            r["rms_z"].as_f64().unwrap(),
            HAND,
        );
    }
    // Inside [30, 60): 30, 40, 50; edges within 30 s (no tolerance given) of 30 or 60: all
    // samples 0 .. 90.
    assert_eq!(v["regions"]["inside"]["samples"], 3);
    assert_eq!(v["regions"]["outside"]["samples"], 7);
    assert_eq!(v["edge_window_s"], 30.0);
    assert_eq!(v["regions"]["edges"]["samples"], 10);
    assert_eq!(v["burns"]["source"], "report");
    assert_eq!(v["burns"]["found"], 1);
    assert_eq!(v["inputs"].as_array().unwrap().len(), 3);
    // The text table says the same.
    let out = score(d, &[]);
    let s = text(&out.stdout);
    assert!(s.contains("5.0000e-9"), "{s}");
    assert!(s.contains("result: pass (no limits given)"), "{s}");
}

#[test]
fn limits_give_exit_0_inside_and_1_outside_and_name_the_failure() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    case(
        d,
        &constant_error_rows(|_| None),
        &truth_csv(ONE_BURN),
        Some(r#"{"manoeuvres": [{"start_s": 30.0, "stop_s": 60.0, "delta_v_km_s": 3e-5}]}"#),
    );
    // RMS 5e-9: a limit 1 % above holds, 1 % below fails.
    let out = score(d, &["--max-rms", "5.05e-9", "--max-rms-z", "3"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stdout));
    let out = score(d, &["--max-rms", "4.95e-9", "--max-inside-rms", "1e-8"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stdout));
    assert!(
        text(&out.stderr).contains("--max-rms"),
        "{}",
        text(&out.stderr)
    );
    assert!(
        text(&out.stdout).contains("FAIL  --max-rms"),
        "{}",
        text(&out.stdout)
    );
    // rms(error/sigma) 2.887: --max-rms-z 2.8 fails, --min-rms-z 2.9 fails.
    for flag in ["--max-rms-z", "--min-rms-z"] {
        let limit = if flag == "--max-rms-z" { "2.8" } else { "2.9" };
        let out = score(d, &[flag, limit, "--json"]);
        assert_eq!(out.status.code(), Some(1), "{flag}");
        assert_eq!(json(&out)["failed"], serde_json::json!([flag]));
    }
}

#[test]
fn a_missed_and_a_false_burn_are_counted_and_fail_their_limits() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Two true burns; the estimate finds the first, misses the second and reports one where
    // there is none.
    let truth = truth_csv(
        "# burns: 2\n# burn 0: start_s=30 stop_s=60 delta_v_km_s=3e-5\n# burn 1: start_s=70 stop_s=75 delta_v_km_s=1e-6\n",
    );
    let report = r#"{"manoeuvres": [
        {"start_s": 30.0, "stop_s": 60.0, "delta_v_km_s": 3e-5},
        {"start_s": 5.0, "stop_s": 12.0, "delta_v_km_s": 1e-6}]}"#;
    case(d, &constant_error_rows(|_| None), &truth, Some(report));
    let out = score(d, &["--json"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "no limits: {}",
        text(&out.stderr)
    );
    let b = &json(&out)["burns"];
    assert_eq!(
        (
            &b["truth"],
            &b["estimated"],
            &b["found"],
            &b["missed"],
            &b["false"]
        ),
        (
            &serde_json::json!(2),
            &serde_json::json!(2),
            &serde_json::json!(1),
            &serde_json::json!(1),
            &serde_json::json!(1)
        )
    );
    assert_eq!(b["missed_truth"], serde_json::json!([1]));
    assert_eq!(b["false_estimates"], serde_json::json!([1]));
    let out = score(d, &["--max-missed", "0", "--max-false", "1"]);
    assert_eq!(out.status.code(), Some(1));
    let s = text(&out.stdout);
    assert!(s.contains("missed: true burn 1, 70 to 75 s"), "{s}");
    assert!(s.contains("false: estimated burn 1, 5 to 12 s"), "{s}");
    assert!(s.contains("FAIL  --max-missed"), "{s}");
    assert!(s.contains("ok    --max-false"), "{s}");
    // A missed burn fails the edge tolerance, whatever the found burns' edges.
    let out = score(d, &["--edge-tolerance-s", "100"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stdout));
}

#[test]
fn edge_and_delta_v_errors_are_measured_and_checked() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Start 1.5 s late, stop 2 s early, delta-V 1 % short.
    let report = r#"{"manoeuvres": [{"start_s": 31.5, "stop_s": 58.0, "delta_v_km_s": 2.97e-5, "sigma_start_s": 0.5, "sigma_stop_s": 0.25}]}"#;
    case(
        d,
        &constant_error_rows(|_| None),
        &truth_csv(ONE_BURN),
        Some(report),
    );
    let out = score(
        d,
        &[
            "--edge-tolerance-s",
            "2",
            "--max-dv-error",
            "1.01",
            "--json",
        ],
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stdout));
    let v = json(&out);
    let m = &v["burns"]["matches"][0];
    assert_eq!(m["start_error_s"], 1.5);
    assert_eq!(m["stop_error_s"], -2.0);
    assert_eq!(m["sigma_stop_s"], 0.25);
    assert_close(
        "delta-V error %",
        -1.0,
        m["delta_v_error_percent"].as_f64().unwrap(),
        HAND,
    );
    assert_eq!(m["edges_within_tolerance"], true);
    // The edge window is the tolerance: within 2 s of 30 or 60, the samples 30 and 60.
    assert_eq!(v["regions"]["edges"]["samples"], 2);
    let out = score(d, &["--edge-tolerance-s", "1.9"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stdout));
    let out = score(d, &["--max-dv-error", "0.99", "--json"]);
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(json(&out)["failed"], serde_json::json!(["--max-dv-error"]));
}

#[test]
fn without_a_report_the_burns_come_from_the_manoeuvre_column() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Samples 30, 40, 50 marked: edges at the midpoints 25 and 55 (resolution 10 s).
    let rows = constant_error_rows(|t| (30.0..60.0).contains(&t).then_some(0));
    case(d, &rows, &truth_csv(ONE_BURN), None);
    let out = score(d, &["--json"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let v = json(&out);
    assert_eq!(v["report"], serde_json::Value::Null);
    let b = &v["burns"];
    assert_eq!(b["source"], "manoeuvre-column");
    assert_eq!(b["edge_resolution_s"], 10.0);
    assert_eq!(b["matches"][0]["start_error_s"], -5.0);
    assert_eq!(b["matches"][0]["stop_error_s"], -5.0);
    let s = text(&score(d, &[]).stdout);
    assert!(s.contains("manoeuvre column"), "{s}");
    // An explicit report that does not match the column is refused.
    std::fs::write(d.join("other.json"), r#"{"manoeuvres": []}"#).unwrap();
    let out = score(d, &["--report", "other.json"]);
    assert_eq!(out.status.code(), Some(2));
    let e = text(&out.stderr);
    assert!(
        e.contains("out/accel.csv:5") && e.contains("manoeuvre"),
        "{e}"
    );
}

#[test]
fn unmatched_samples_are_counted_not_dropped() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut rows = constant_error_rows(|_| None);
    rows.remove(9);
    rows.push(Row {
        t: 95.0,
        a: [0.0; 3],
        sigma: [1e-9; 3],
        manoeuvre: None,
    });
    case(
        d,
        &rows,
        &truth_csv(ONE_BURN),
        Some(r#"{"manoeuvres": []}"#),
    );
    let v = json(&score(d, &["--json"]));
    assert_eq!(v["samples"]["matched"], 9);
    assert_eq!(v["samples"]["truth_only"], 1);
    assert_eq!(v["samples"]["estimate_only"], 1);
    let s = text(&score(d, &[]).stdout);
    assert!(
        s.contains("1 only in the truth, 1 only in the estimate"),
        "{s}"
    );
}

#[test]
fn bad_input_exits_2_with_a_located_message() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    case(
        d,
        &constant_error_rows(|_| None),
        &truth_csv(ONE_BURN),
        None,
    );
    let expect_2 = |args: &[&str], needles: &[&str]| {
        let out = kappa(args, d);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            text(&out.stdout)
        );
        let e = text(&out.stderr);
        for n in needles {
            assert!(e.contains(n), "{args:?}: `{n}` not in: {e}");
        }
        assert!(out.stdout.is_empty(), "{args:?}: nothing on stdout");
    };
    expect_2(&["score", "missing.csv", "truth.csv"], &["missing.csv"]);
    expect_2(&["score", "out/accel.csv", "missing.csv"], &["missing.csv"]);
    // Limits outside their domain are command-line errors.
    expect_2(
        &["score", "out/accel.csv", "truth.csv", "--max-rms", "nan"],
        &["--max-rms", "nan"],
    );
    expect_2(
        &[
            "score",
            "out/accel.csv",
            "truth.csv",
            "--edge-tolerance-s=-1",
        ],
        &["--edge-tolerance-s"],
    );
    expect_2(
        &["score", "out/accel.csv", "truth.csv", "--max-rms-z", "inf"],
        &["--max-rms-z"],
    );
    // A bad field: file, line, column and text.
    // Line 4 is the sample at t = 20 s; its field 2 (ax) made unreadable.
    let good = accel_csv(&constant_error_rows(|_| None));
    let mut lines: Vec<String> = good.lines().map(str::to_string).collect();
    let mut fields: Vec<&str> = lines[3].split(',').collect();
    fields[1] = "1.5e-9x";
    lines[3] = fields.join(",");
    std::fs::write(d.join("bad.csv"), lines.join("\n") + "\n").unwrap();
    expect_2(
        &["score", "bad.csv", "truth.csv"],
        &["bad.csv:4", "column 2 (ax)", "1.5e-9x"],
    );
    // A truth file without its columns, and one whose burn count is wrong.
    std::fs::write(d.join("t2.csv"), "t,ax,ay\n0,0,0\n").unwrap();
    expect_2(&["score", "out/accel.csv", "t2.csv"], &["t2.csv:1", "az"]);
    std::fs::write(
        d.join("t3.csv"),
        truth_csv("# burns: 2\n# burn 0: start_s=1 stop_s=2\n"),
    )
    .unwrap();
    expect_2(
        &["score", "out/accel.csv", "t3.csv"],
        &["t3.csv:2", "burns: 2"],
    );
    // No sample in common.
    let far: Vec<Row> = constant_error_rows(|_| None)
        .into_iter()
        .map(|r| Row {
            t: r.t + 1000.0,
            ..r
        })
        .collect();
    std::fs::write(d.join("far.csv"), accel_csv(&far)).unwrap();
    expect_2(&["score", "far.csv", "truth.csv"], &["no sample in common"]);
    // A burn limit and a truth file that does not list its burns (an older one).
    std::fs::write(d.join("old.csv"), truth_csv("")).unwrap();
    expect_2(
        &["score", "out/accel.csv", "old.csv", "--max-missed", "0"],
        &["--max-missed", "lists none"],
    );
    // A broken report.json.
    std::fs::write(d.join("broken.json"), "{\n \"manoeuvres\": [1,\n").unwrap();
    expect_2(
        &[
            "score",
            "out/accel.csv",
            "truth.csv",
            "--report",
            "broken.json",
        ],
        &["broken.json:3"],
    );
}

#[test]
fn the_shipped_truth_files_list_their_scenarios_burns_with_the_exact_delta_v() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (name, count) in [
        ("leo-burns", 3),
        ("leo-thrust", 1),
        ("leo-coast", 0),
        ("geo-rtn", 0),
        ("gnss-srp", 0),
    ] {
        let path = root.join(format!("fixtures/sim/{name}-truth.csv"));
        let truth =
            kappa::simulate::read_truth(&path, &std::fs::read_to_string(&path).unwrap()).unwrap();
        let burns = truth.burns.expect("the truth lists its burns");
        assert_eq!(burns.len(), count, "{name}");
        let p =
            kappa::simulate::Scenario::read(&root.join(format!("fixtures/scenarios/{name}.toml")))
                .unwrap();
        let arcs: Vec<_> = p
            .scenario
            .hidden
            .iter()
            .flat_map(|h| match h {
                kappa::simulate::Hidden::Thrust { arcs } => arcs.clone(),
                _ => vec![],
            })
            .collect();
        for (b, arc) in burns.iter().zip(&arcs) {
            assert_eq!((b.start_s, b.stop_s), (arc.start_s, arc.stop_s), "{name}");
            // The exact integral of |a| against the truth's own samples: the left Riemann
            // sum over the 10 s grid (the edges are on it) is short by h/2 (a_stop -
            // a_start), 2e-4 relative growth of |a| (mass flow) times 1/2 over 60 samples:
            // ~2e-6 relative; 1e-5 allows five times that.
            let h = 10.0;
            let sum: f64 = truth
                .samples
                .iter()
                .filter(|s| s.t_s >= b.start_s && s.t_s < b.stop_s)
                .map(|s| (s.a[0].powi(2) + s.a[1].powi(2) + s.a[2].powi(2)).sqrt() * h)
                .sum();
            assert_close(
                &format!("{name} delta-V"),
                b.delta_v_km_s.unwrap(),
                sum,
                Tolerance::new(0.0, 1e-5),
            );
            assert!(
                sum < b.delta_v_km_s.unwrap(),
                "|a| grows: the left sum is short"
            );
        }
    }
}

#[test]
fn simulate_analyze_score_finds_the_burn_with_edges_within_their_sigmas() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Two hours of LEO (the leo-burns orbit) at 10 s with one 10-minute along-track burn of
    // 1e-6 km/s^2 whose edges are off the sample grid; 1 m noise.
    std::fs::write(
        d.join("one.toml"),
        r#"name = "score-one-burn"
epoch = "2024-03-01T00:00:00 UTC"
frame = "EME2000"
span_s = 7200.0
step_s = 10.0
mass_kg = 500.0
known = "zonal:6"

[initial.keplerian]
a_km = 7078.1363
e = 0.001
i_deg = 98.19
raan_deg = 30.0
argp_deg = 90.0
nu_deg = 0.0

[[hidden]]
type = "thrust"
arcs = [{ start_s = 3005.0, stop_s = 3605.0, thrust_n = 0.5, isp_s = 300.0, frame = "rtn", direction = [0.0, 1.0, 0.0] }]
"#,
    )
    .unwrap();
    let out = kappa(
        &[
            "simulate",
            "one.toml",
            "--out",
            "one.csv",
            "--truth",
            "truth.csv",
            "--noise-km",
            "0.001",
            "--seed",
            "5",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let out = kappa(&["analyze", "one.csv", "--out", "out"], d);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let out = score(d, &["--json", "--max-missed", "0", "--max-false", "0"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stdout));
    let v = json(&out);
    assert_eq!(v["samples"]["matched"], 721);
    assert_eq!(v["samples"]["truth_only"], 0);
    assert_eq!(v["burns"]["source"], "report");
    let m = &v["burns"]["matches"][0];
    // Each edge within 5 of its own sigma plus half a sample (10 s / 2): the report's
    // sigmas are what the analysis claims, so a miss beyond them is a bias, and half a
    // sample covers an edge the fit cannot place inside the grid.
    let mut worst: f64 = 0.0;
    for (err, sigma) in [
        ("start_error_s", "sigma_start_s"),
        ("stop_error_s", "sigma_stop_s"),
    ] {
        let (e, s) = (m[err].as_f64().unwrap(), m[sigma].as_f64().unwrap());
        let tol = 5.0 * s + 5.0;
        assert!(e.abs() <= tol, "{err} {e} s, sigma {s} s: beyond {tol} s");
        worst = worst.max(tol);
    }
    // The same through the exit code: the tolerance holds, and a tolerance below the
    // errors fails.
    let tol = format!("{worst}");
    let out = score(d, &["--edge-tolerance-s", &tol]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stdout));
    let tight = 0.5
        * m["start_error_s"]
            .as_f64()
            .unwrap()
            .abs()
            .max(m["stop_error_s"].as_f64().unwrap().abs());
    let out = score(d, &["--edge-tolerance-s", &format!("{tight}")]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stdout));
    // Delta-V within 1 % (the analysis' targets are 0.1 % at this noise).
    let dv = m["delta_v_error_percent"].as_f64().unwrap();
    assert!(dv.abs() < 1.0, "delta-V error {dv} %");
    // Outside the burn the truth is 0: the RMS there is the noise of the estimate, well
    // below the burn's 1e-6 km/s^2 (the analysis reports ~2e-8 at 1 m noise).
    let outside = v["regions"]["outside"]["rms_km_s2"].as_f64().unwrap();
    assert!(outside < 1e-7, "outside RMS {outside:e}");
}

/// Any text through the three readers and, when two of them accept it, through the score:
/// a value or a located error, never a panic (the fuzz target `score` does the same with
/// coverage guidance).
fn score_any(accel_body: &str, truth_body: &str) {
    use kappa::score::{Inputs, Limits, burns_from_column, read_accel, read_report_burns};
    let header = kappa::report::ACCEL_HEADER;
    let accel_text = format!("{header}\n{accel_body}");
    let truth_text = format!("# burns: 1\n# burn 0: start_s=0 stop_s=30\nt,ax,ay,az\n{truth_body}");
    for raw in [accel_body, truth_body] {
        let _ = read_report_burns(Path::new("r.json"), raw);
        let _ = read_accel(Path::new("a.csv"), raw);
        let _ = kappa::simulate::read_truth(Path::new("t.csv"), raw);
    }
    if let (Ok(a), Ok(t)) = (
        read_accel(Path::new("a.csv"), &accel_text),
        kappa::simulate::read_truth(Path::new("t.csv"), &truth_text),
    ) {
        let burns = burns_from_column(&a.samples);
        let limits = Limits {
            max_rms_km_s2: Some(1.0),
            edge_tolerance_s: Some(1.0),
            max_dv_error_percent: Some(1.0),
            max_rms_z: Some(1.0),
            ..Limits::default()
        };
        let inputs = Inputs {
            accel_path: Path::new("a.csv"),
            truth_path: Path::new("t.csv"),
            estimate: &a.samples,
            burns: &burns,
            truth: &t,
        };
        if let Ok(s) = kappa::score::score(&inputs, &limits) {
            let v = serde_json::to_value(&s).unwrap();
            assert!(v.is_object());
        }
    }
}

proptest::proptest! {
    #[test]
    fn any_text_gives_a_score_or_a_located_error(body in "[-0-9eE+.,#: a-z_\n]{0,300}") {
        score_any(&body, &body);
    }

    #[test]
    fn any_rows_of_numbers_give_a_score_or_a_located_error(
        rows in proptest::collection::vec(
            (-1e3f64..1e3, -1.0f64..1.0, 0.0f64..1.0, proptest::option::of(0usize..3)),
            0..20,
        )
    ) {
        // Valid rows for both files (accel.csv: t, ax, sigma_ax, manoeuvre, zeros else;
        // the truth: t, ax / 2): the score runs on them (sigma 0, burns from the column,
        // repeated t refused as a located error).
        let ncols = kappa::report::ACCEL_HEADER.split(',').count();
        let (mut body, mut truth) = (String::new(), String::new());
        for (t, a, s, m) in &rows {
            truth.push_str(&format!("{t},{},0,0\n", a * 0.5));
            let mut f = vec!["0".to_string(); ncols];
            f[0] = t.to_string();
            f[1] = a.to_string();
            f[4] = s.to_string();
            f[ncols - 3] = m.map(|m| m.to_string()).unwrap_or_default();
            body.push_str(&f.join(","));
            body.push('\n');
        }
        score_any(&body, &truth);
    }
}
