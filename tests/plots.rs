//! The plots and pages an analyst looks at (issue 21): calendar time axes, units, the
//! residual and zoom plots, PNG renderings, `--units` on the console, screen's page.

mod common;

use std::path::Path;

use common::{kappa, text};
use resvg::tiny_skia::Pixmap;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn fixture() -> String {
    root()
        .join("fixtures/sim/leo-burns-1m.csv")
        .display()
        .to_string()
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Writes the main job's fixture without its `# epoch:` line to `path` (its t then counts
/// from J2000 TT, no calendar of the data).
fn write_without_epoch(path: &Path) {
    let body: String = read(Path::new(&fixture()))
        .lines()
        .filter(|l| !l.starts_with("# epoch:"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(path, body).unwrap();
}

/// Whether an SVG of plotters holds a text element of exactly `t` (plotters writes the
/// text on its own line).
fn has_text(svg: &str, t: &str) -> bool {
    svg.contains(&format!(">\n{t}\n<"))
}

/// Pixels of a decoded PNG that are not near-white (drawn ink).
fn ink(p: &Pixmap) -> usize {
    p.pixels()
        .iter()
        .filter(|c| c.red() < 200 || c.green() < 200 || c.blue() < 200)
        .count()
}

#[test]
fn analyze_plots_read_in_calendar_time_and_the_units_asked_with_pngs_beside() {
    let dir = tempfile::tempdir().unwrap();
    let out = kappa(
        &[
            "analyze",
            &fixture(),
            "--out",
            "a",
            "--units",
            "m/s2",
            "--plot-format",
            "png",
            "--quiet",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    // The console in the unit asked: the 1 mm/s^2 burns read 1.00e-3 m/s^2.
    assert!(stdout.contains("|a| m/s^2"), "{stdout}");
    assert!(stdout.contains("1.00284e-3±"), "{stdout}");
    assert!(stdout.contains("accel_rtn.png"), "{stdout}");
    let a = dir.path().join("a");
    let report: serde_json::Value = serde_json::from_str(&read(&a.join("report.json"))).unwrap();
    // Files keep km/s^2; the display is recorded.
    assert_eq!(report["units"]["acceleration"], "km/s^2");
    assert_eq!(report["display"]["units"], "m/s2");
    assert_eq!(report["display"]["plot_format"], "svg+png");
    let outputs: Vec<&str> = report["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    for name in [
        "residual.svg",
        "manoeuvres.svg",
        "accel_rtn.png",
        "curvature.png",
        "residual.png",
        "manoeuvres.png",
    ] {
        assert!(outputs.contains(&name), "{name} not in {outputs:?}");
        assert!(a.join(name).is_file(), "{name} missing");
    }
    let rtn = read(&a.join("accel_rtn.svg"));
    // y in the unit asked, x on the file's UTC calendar from the arc's origin, no tick at
    // rounding noise.
    assert!(has_text(&rtn, "m/s^2"), "y label");
    assert!(
        rtn.contains("time, UTC (from 2024-03-01 00:00:00)"),
        "x label"
    );
    for tick in ["00:00", "01:00", "05:00"] {
        assert!(has_text(&rtn, tick), "tick {tick}");
    }
    assert!(!rtn.contains("e-2"), "a tick at rounding noise");
    // One zoom row per manoeuvre, three panels each, each labelled with its delta-V.
    let zoom = read(&a.join("manoeuvres.svg"));
    for k in 0..3 {
        let panels = zoom.matches(&format!("#{k} 0.6")).count();
        assert_eq!(panels, 3, "manoeuvre {k}: {panels} panels");
    }
    // The residual in metres with the noise level, 0.999 m (the fixture's 1 m noise as
    // the differences estimate it).
    let residual = read(&a.join("residual.svg"));
    assert!(residual.contains("O-C (m)"));
    assert!(
        residual.contains("noise +-1 sigma (0.999 m)"),
        "noise level"
    );
    // Each PNG is its SVG's size with ink on it (text and lines drawn with the built-in
    // font: nothing from the system).
    for (png, size) in [
        ("accel_rtn.png", (1000, 960)),
        ("residual.png", (1000, 900)),
    ] {
        let p = Pixmap::decode_png(&std::fs::read(a.join(png)).unwrap()).unwrap();
        assert_eq!((p.width(), p.height()), size, "{png}");
        let share = ink(&p) as f64 / (p.width() * p.height()) as f64;
        assert!(
            share > 0.02 && share < 0.9,
            "{png}: ink on {share:.3} of the page"
        );
    }
}

#[test]
fn auto_units_and_a_file_without_an_epoch_plot_in_hours() {
    let dir = tempfile::tempdir().unwrap();
    // The fixture without its `# epoch:` line: t counts from J2000 TT, which is no calendar
    // of the data, so the axis is hours.
    write_without_epoch(&dir.path().join("t.csv"));
    let out = kappa(&["analyze", "t.csv", "--out", "a", "--quiet"], dir.path());
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    // Under auto the console stays in km/s^2 (scripts read its columns)...
    assert!(text(&out.stdout).contains("|a| km/s^2"));
    // ...and the plots take µm/s^2: the 1e-6 km/s^2 burns are 1000 of them.
    let rtn = read(&dir.path().join("a/accel_rtn.svg"));
    assert!(has_text(&rtn, "µm/s^2"), "auto unit");
    assert!(has_text(&rtn, "1000"), "a tick at 1000 µm/s^2");
    assert!(has_text(&rtn, "time (h)"), "hours without a calendar");
    assert!(!rtn.contains("2000-01-01"), "no J2000 calendar");
    let report: serde_json::Value =
        serde_json::from_str(&read(&dir.path().join("a/report.json"))).unwrap();
    assert_eq!(report["display"]["units"], "um/s2");
    // The page reads its tables in the same unit.
    let page = read(&dir.path().join("a/report.html"));
    assert!(page.contains("|a| (µm/s²)"), "page unit");
}

#[test]
fn a_unit_outside_the_list_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = kappa(
        &["analyze", &fixture(), "--out", "a", "--units", "mm/s2"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(err.contains("mm/s2") && err.contains("um/s2"), "{err}");
    assert!(!dir.path().join("a").exists());
}

#[test]
fn control_plots_take_the_units_and_pngs() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = root().join("fixtures/control/circle-hold-j2.toml");
    let out = kappa(
        &[
            "control",
            scenario.to_str().unwrap(),
            "--out",
            "t.csv",
            "--control",
            "c.csv",
            "--plot",
            "p",
            "--units",
            "um/s2",
            "--plot-format",
            "png",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let svg = read(&dir.path().join("p/control.svg"));
    assert!(has_text(&svg, "µm/s^2"), "control unit");
    assert!(!svg.contains("e-2"), "a tick at rounding noise");
    for png in ["control.png", "curvature.png"] {
        let p =
            Pixmap::decode_png(&std::fs::read(dir.path().join("p").join(png)).unwrap()).unwrap();
        assert!(ink(&p) > 1000, "{png} blank");
    }
}

#[test]
fn a_control_png_over_another_output_is_refused_before_the_run() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("p")).unwrap();
    let scenario = root().join("fixtures/control/circle-hold-j2.toml");
    let out = kappa(
        &[
            "control",
            scenario.to_str().unwrap(),
            "--out",
            "p/control.png",
            "--control",
            "c.csv",
            "--plot",
            "p",
            "--plot-format",
            "png",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(!dir.path().join("c.csv").exists() && !dir.path().join("p/control.png").exists());
}

#[test]
fn screen_writes_a_page_with_each_verdict_and_its_demand_against_capability() {
    let dir = tempfile::tempdir().unwrap();
    let c = |p: &str| root().join(p).display().to_string();
    let out = kappa(
        &[
            "screen",
            &c("fixtures/control/leo-log-spiral.toml"),
            &c("fixtures/control/circle-hold-j2.toml"),
            "--capability",
            &c("fixtures/capability/ion-engine.toml"),
            "--html",
            "s.html",
            "--out",
            "s.json",
        ],
        dir.path(),
    );
    // Both are infeasible for the 0.1 N engine (exit 1).
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    let page = read(&dir.path().join("s.html"));
    let report: serde_json::Value =
        serde_json::from_str(&read(&dir.path().join("s.json"))).unwrap();
    assert!(page.contains("0 of 2 feasible"), "the answer");
    for cand in report["candidates"].as_array().unwrap() {
        let name = cand["name"].as_str().unwrap();
        assert!(
            page.contains(&format!("{name}: infeasible (worst ratio")),
            "{name} plot"
        );
        // The exact worst ratio as the JSON report prints it.
        assert!(
            page.contains(&cand["worst_ratio"].to_string()),
            "{name} ratio"
        );
        let i = &cand["infeasible_intervals"][0];
        assert!(
            page.contains(i["cause"].as_str().unwrap()),
            "{name} worst interval"
        );
    }
    assert_eq!(page.matches("<svg").count(), 2, "one plot per candidate");
    // Scenario candidates have real epochs: the plots read on their UTC calendar.
    assert!(page.contains("time, UTC (from 2024-03-01 00:00:00)"));
    assert!(page.contains("demand and capability") && page.contains("infeasible"));
    // Nothing to fetch (the SVGs' xmlns is a name, not a resource).
    for tag in ["<script", "<link", "<img", "<iframe", "src=", "url("] {
        assert!(!page.contains(tag), "{tag}");
    }
    // The page and the report on one path is refused before any work.
    let out = kappa(
        &[
            "screen",
            &c("fixtures/control/leo-log-spiral.toml"),
            "--capability",
            &c("fixtures/capability/ion-engine.toml"),
            "--html",
            "x",
            "--out",
            "x",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(!dir.path().join("x").exists());
}

#[test]
fn screen_plots_a_candidate_without_an_epoch_in_hours() {
    // The main job's fixture without its `# epoch:` line: no calendar to show (its epochs
    // would be J2000 TT's), so the demand plot reads in hours.
    let dir = tempfile::tempdir().unwrap();
    write_without_epoch(&dir.path().join("t.csv"));
    let cap = root().join("fixtures/capability/ion-engine.toml");
    let out = kappa(
        &[
            "screen",
            "t.csv",
            "--capability",
            cap.to_str().unwrap(),
            "--model",
            "two-body,zonal:6",
            "--html",
            "s.html",
        ],
        dir.path(),
    );
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "{}",
        text(&out.stderr)
    );
    let page = read(&dir.path().join("s.html"));
    assert!(has_text(&page, "time (h)"), "hours");
    assert!(
        !page.contains("(from 2000-01-01"),
        "no J2000 calendar on the plot"
    );
}
