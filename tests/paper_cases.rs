//! `docs/paper-cases.md` against the scenarios' own outputs: every kappa figure the page
//! states is recomputed here from `kappa control` / `kappa gte` on `fixtures/paper/`, formatted
//! as the page prints it, and must appear in the page, so that the page cannot go stale.

mod common;

use std::path::{Path, PathBuf};

use common::{kappa, text};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn page() -> String {
    std::fs::read_to_string(root().join("docs/paper-cases.md")).unwrap()
}

/// The rows of a kappa CSV (comments skipped) as (header, rows of numbers).
fn table(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

fn column(t: &(Vec<String>, Vec<Vec<f64>>), name: &str) -> Vec<f64> {
    let k = t.0.iter().position(|h| h == name).unwrap();
    t.1.iter().map(|r| r[k]).collect()
}

/// A controlled run of `fixtures/paper/NAME.toml`: its summary, trajectory and control.
struct Run {
    summary: String,
    trajectory: (Vec<String>, Vec<Vec<f64>>),
    control: (Vec<String>, Vec<Vec<f64>>),
}

impl Run {
    fn new(name: &str, dir: &Path) -> Run {
        let scenario: PathBuf = root().join("fixtures/paper").join(format!("{name}.toml"));
        Run::at(&scenario, name, dir)
    }

    /// The run of the scenario file `scenario`, its outputs named after `name` in `dir`.
    fn at(scenario: &Path, name: &str, dir: &Path) -> Run {
        let (out, ctl) = (format!("{name}.csv"), format!("{name}-control.csv"));
        let o = kappa(
            &[
                "control",
                scenario.to_str().unwrap(),
                "--out",
                &out,
                "--control",
                &ctl,
            ],
            dir,
        );
        assert_eq!(o.status.code(), Some(0), "{name}: {}", text(&o.stderr));
        Run {
            summary: text(&o.stdout),
            trajectory: table(&dir.join(out)),
            control: table(&dir.join(ctl)),
        }
    }

    /// The run's delta-V, km/s (the control history's last `dv`).
    fn delta_v(&self) -> f64 {
        *column(&self.control, "dv").last().unwrap()
    }

    /// The largest |u|, km/s^2.
    fn u_max(&self) -> f64 {
        column(&self.control, "u").into_iter().fold(0.0, f64::max)
    }

    /// |r| of the state at `t` (a sample), km.
    fn radius_at(&self, t: f64) -> f64 {
        let r = self
            .trajectory
            .1
            .iter()
            .find(|r| (r[0] - t).abs() < 1e-6)
            .unwrap_or_else(|| panic!("no sample at t = {t} s"));
        (r[1] * r[1] + r[2] * r[2] + r[3] * r[3]).sqrt()
    }

    /// |r| of the last state, km.
    fn final_radius(&self) -> f64 {
        let r = self.trajectory.1.last().unwrap();
        (r[1] * r[1] + r[2] * r[2] + r[3] * r[3]).sqrt()
    }

    /// The delta-V of the phase named `name` (the summary's phase line), km/s.
    fn phase_dv(&self, name: &str) -> f64 {
        let line = self
            .summary
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("phase {name}:")))
            .unwrap_or_else(|| panic!("no phase {name} in\n{}", self.summary));
        let after = line.split("delta-V ").nth(1).unwrap();
        after.split(' ').next().unwrap().parse().unwrap()
    }

    /// The cumulative delta-V at `t` (linear between samples), km/s.
    fn dv_at(&self, t: f64) -> f64 {
        let (ts, dv) = (column(&self.control, "t"), column(&self.control, "dv"));
        let k = ts.partition_point(|x| *x < t).clamp(1, ts.len() - 1);
        let f = (t - ts[k - 1]) / (ts[k] - ts[k - 1]);
        dv[k - 1] + f * (dv[k] - dv[k - 1])
    }
}

/// Asserts that the page holds each of `texts`.
fn holds(page: &str, case: &str, texts: &[String]) {
    for t in texts {
        assert!(
            page.contains(t.as_str()),
            "docs/paper-cases.md ({case}) should say `{t}` (the scenario's output now)"
        );
    }
}

#[test]
fn the_gte_cases_print_what_the_page_shows() {
    let dir = tempfile::tempdir().unwrap();
    let page = page();
    let cases: [&[&str]; 4] = [
        &["--radius-km", "6578", "--family", "conic", "--e", "0.73"],
        &[
            "--radius-km",
            "6578",
            "--family",
            "log-spiral",
            "--b",
            "0.1",
        ],
        // Between two curves: the Hohmann apogee and the b = 0.1 spiral arriving at GEO.
        &[
            "--radius-km",
            "42164",
            "--from",
            "conic",
            "--from-e",
            "0.7301",
            "--from-nu-deg",
            "180",
            "--family",
            "circle",
        ],
        &[
            "--radius-km",
            "42164",
            "--from",
            "log-spiral",
            "--from-b",
            "0.1",
            "--family",
            "circle",
        ],
    ];
    for args in cases {
        let mut all = vec!["gte"];
        all.extend(args);
        all.extend(["--mu", "398600"]);
        let o = kappa(&all, dir.path());
        assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
        let lines: Vec<String> = text(&o.stdout).lines().map(str::to_string).collect();
        holds(&page, "GTE", &lines);
    }
}

#[test]
fn the_control_cases_state_their_scenarios_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let page = page();

    // LEO to GEO, b = 0.01 and b = 0.1.
    let s = Run::new("leo-geo-spiral", d);
    holds(
        &page,
        "LEO-GEO spiral",
        &[
            format!("It reaches {:.1} km after 857400 s", s.final_radius()),
            format!("The delta-V is {:.3} km/s", s.delta_v()),
        ],
    );
    let s = Run::new("leo-geo-spiral-b01", d);
    holds(
        &page,
        "LEO-GEO spiral b = 0.1",
        &[
            format!("reaches {:.1} km after 86160 s", s.final_radius()),
            format!("costs {:.3} km/s", s.delta_v()),
            format!("{:.2e} km/s^2 at departure", column(&s.control, "u")[0]),
        ],
    );

    // ED tether spiral.
    let s = Run::new("ed-tether-spiral", d);
    holds(
        &page,
        "ED tether spiral",
        &[
            format!("final radius of {:.1} km", s.final_radius()),
            format!("a delta-V of {:.3} km/s", s.delta_v()),
            format!("largest control of {:.2e} km/s^2", s.u_max()),
        ],
    );

    // The ED-tether sequence: flown by the tether (its shortfall line as printed), and with
    // any acceleration (the same file without its [actuator] table).
    let s = Run::new("ed-tether-sequence", d);
    let line = s
        .summary
        .lines()
        .find(|l| l.contains("tether (current within"))
        .expect("the tether's report");
    holds(
        &page,
        "ED-tether sequence",
        &[
            line.to_string(),
            format!("it ends at {:.1} km", s.final_radius()),
            format!(
                "raised: {:.1} to {:.1} km over the spiral",
                s.radius_at(194_400.0),
                s.radius_at(626_400.0)
            ),
        ],
    );
    let toml =
        std::fs::read_to_string(root().join("fixtures/paper/ed-tether-sequence.toml")).unwrap();
    let ideal: String = toml
        .lines()
        .filter(|l| {
            !(l.starts_with("[actuator]")
                || l.starts_with("type = \"tether\"")
                || l.starts_with("length_m")
                || l.starts_with("current_max_a"))
        })
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(d.join("ed-tether-sequence-ideal.toml"), ideal).unwrap();
    let s = Run::at(&d.join("ed-tether-sequence-ideal.toml"), "ideal", d);
    let mut texts: Vec<String> = ["free flight", "circularise", "spiral", "hold"]
        .iter()
        .map(|p| format!("| {p} | {:.4} |", s.phase_dv(p)))
        .collect();
    texts.push(format!("and ends at {:.1} km", s.final_radius()));
    let spiral: Vec<f64> = column(&s.control, "t")
        .iter()
        .zip(column(&s.control, "u"))
        .filter(|(t, _)| **t > 194_400.0 && **t <= 626_400.0)
        .map(|(_, u)| u)
        .collect();
    texts.push(format!(
        "control averages\n{:.2e} km/s^2",
        spiral.iter().sum::<f64>() / spiral.len() as f64
    ));
    holds(&page, "ED-tether sequence, any acceleration", &texts);
    // What screen says of the spiral and of that sequence.
    let cap = root().join("fixtures/capability/ed-tether.toml");
    let spiral_file = root().join("fixtures/paper/ed-tether-spiral.toml");
    let o = kappa(
        &[
            "screen",
            spiral_file.to_str().unwrap(),
            d.join("ed-tether-sequence-ideal.toml").to_str().unwrap(),
            "--capability",
            cap.to_str().unwrap(),
            "--out",
            "screen.json",
        ],
        d,
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("screen.json")).unwrap()).unwrap();
    for c in report["candidates"].as_array().unwrap() {
        let m = c["magnitude_ratio"].as_f64().unwrap();
        holds(
            &page,
            "ED-tether screen",
            &[format!("magnitude ratio of {m:.2}")],
        );
    }

    // The rendezvous sequence, per phase and in all.
    let s = Run::new("rpo-hill", d);
    let mut texts: Vec<String> = [
        "loiter at 100 km",
        "spiral 100 to 50 km",
        "loiter at 50 km",
        "spiral 50 to 5 km",
    ]
    .iter()
    .map(|p| format!("| {p} ("))
    .collect();
    for p in [
        "loiter at 100 km",
        "spiral 100 to 50 km",
        "loiter at 50 km",
        "spiral 50 to 5 km",
    ] {
        texts.push(format!("h) | {:.4} |", s.phase_dv(p)));
    }
    texts.push(format!("That is {:.3} km/s in all", s.delta_v()));
    holds(&page, "RPO", &texts);

    // The GEO cluster's rings: one day each.
    for ring in [50, 100, 150] {
        let s = Run::new(&format!("geo-cluster-{ring}m"), d);
        let t = column(&s.control, "t");
        assert_eq!(*t.last().unwrap(), 86400.0);
        holds(
            &page,
            "GEO cluster",
            &[format!(
                "| {ring} m | {:.5} | {:.2e} |",
                s.delta_v() * 1e3,
                s.u_max()
            )],
        );
    }

    // MoonSail capture and departure.
    let s = Run::new("moonsail-capture", d);
    let approach = s.phase_dv("approach circle");
    let end = s
        .summary
        .lines()
        .find(|l| l.contains("phase approach circle:"))
        .and_then(|l| l.split(" to ").nth(1))
        .and_then(|x| x.split(' ').next())
        .and_then(|x| x.parse::<f64>().ok())
        .unwrap();
    let last9 = s.dv_at(end) - s.dv_at(end - 9.0 * 3600.0);
    // The inertial speed at insertion (the page's account of the retrograde capture).
    let at = s
        .trajectory
        .1
        .iter()
        .find(|r| (r[0] - end).abs() < 1e-6)
        .expect("the insertion is a sample");
    let speed = (at[4] * at[4] + at[5] * at[5] + at[6] * at[6]).sqrt();
    holds(
        &page,
        "MoonSail capture",
        &[
            format!("t = {end:.2} s"),
            format!("moving along +y at {speed:.3} km/s"),
            format!("let it speed up to\n  {speed:.3} km/s"),
            format!("{approach:.3} km/s, {last9:.3} km/s of it in the last 9 h"),
            format!(
                "{:.0} % of the approach's delta-V",
                100.0 * last9 / approach
            ),
            format!(
                "| insertion-phase delta-V (48 h) | {:.3} km/s |",
                s.phase_dv("insertion spiral")
            ),
            format!("| total delta-V | {:.3} km/s |", s.delta_v()),
        ],
    );
    let s = Run::new("moonsail-departure", d);
    holds(
        &page,
        "MoonSail departure",
        &[
            format!("After a year the vehicle is at {:.1} km", s.final_radius()),
            format!("The year costs {:.3} km/s", s.delta_v()),
        ],
    );
}

#[test]
fn the_figs_13_14_view_draws_both_transfers_and_the_geo_circle_on_one_plot() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let f = |n: &str| root().join("fixtures/paper").join(n).display().to_string();
    for args in [
        vec![
            "control",
            &f("leo-geo-spiral-b01.toml"),
            "--out",
            "sp01.csv",
            "--control",
            "c.csv",
        ],
        vec!["simulate", &f("leo-geo-hohmann.toml"), "--out", "ho.csv"],
        vec!["simulate", &f("geo-circle.toml"), "--out", "geo.csv"],
    ] {
        let o = kappa(&args, d);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", text(&o.stderr));
    }
    let o = kappa(
        &[
            "curvature",
            "sp01.csv",
            "--out",
            "k.csv",
            "--plot",
            "fig.svg",
            "--with",
            "ho.csv",
            "--with",
            "geo.csv",
        ],
        d,
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let svg = std::fs::read_to_string(d.join("fig.svg")).unwrap();
    // Each input named in the legend of both panels.
    for name in ["leo-geo-spiral-b01", "leo-geo-hohmann", "geo-circle"] {
        assert_eq!(svg.matches(&format!(">\n{name}\n<")).count(), 2, "{name}");
    }
    // The table holds the first input's history only: its 1437 samples.
    let k_csv = std::fs::read_to_string(d.join("k.csv")).unwrap();
    let rows = k_csv.lines().filter(|l| !l.starts_with('#')).count() - 1;
    assert_eq!(rows, 1437);
    // The page's numbers: the GEO circle's flat curvature and the Hohmann's extremes.
    let page = page();
    let geo = table(&d.join("geo.csv"));
    let r = geo.1[0][1].hypot(geo.1[0][2]);
    holds(
        &page,
        "Figs. 13-14",
        &[format!("1/42164 =\n{:.3e} 1/km", 1.0 / r)],
    );
    // --with needs --plot.
    let o = kappa(
        &[
            "curvature",
            "sp01.csv",
            "--out",
            "k2.csv",
            "--with",
            "ho.csv",
        ],
        d,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(!d.join("k2.csv").exists());
}

/// The sail's acceleration (1 + rho) P A / m of the paper's LightSail (35 m^2, 10 kg,
/// reflectivity 0.999, P = 4.56 uPa), km/s^2.
const LIGHTSAIL_KM_S2: f64 = (1.0 + 0.999) * 4.56e-6 * 35.0 / 10.0 * 1e-3;

/// The largest distance between a flight (hourly) and its natural arc (10-minute samples:
/// every sixth is at the flight's times), km.
fn largest_departure(flight: &Run, natural: &(Vec<String>, Vec<Vec<f64>>)) -> (f64, f64) {
    let (mut worst, mut at) = (0.0, 0.0);
    for r in &flight.trajectory.1 {
        let k = natural
            .1
            .iter()
            .position(|n| (n[0] - r[0]).abs() < 1e-6)
            .unwrap_or_else(|| panic!("no natural sample at t = {} s", r[0]));
        let n = &natural.1[k];
        let d = ((r[1] - n[1]).powi(2) + (r[2] - n[2]).powi(2) + (r[3] - n[3]).powi(2)).sqrt();
        if d > worst {
            (worst, at) = (d, r[0]);
        }
    }
    (worst, at)
}

#[test]
fn the_cislunar_horseshoe_and_resonant_orbits_are_flown_against_the_sail() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let page = page();
    let cr = kappa::dynamics::special::Cr3bp::earth_moon();
    let l = cr.length_km;
    let mu = 1.0 / 82.314;
    // The Sun's direction in the rotating frame (the sail's sun_angle_deg = 0).
    let synodic = 1.0 / cr.time_s - std::f64::consts::TAU / (365.25636 * 86400.0);
    for (name, knots) in [("cr3bp-horseshoe", "8000"), ("cr3bp-resonant-2-1", "4000")] {
        // The natural arc, and its profile fitted again: the committed template is what
        // these commands make, byte for byte.
        let natural = format!("{name}-natural.csv");
        let toml = root().join(format!("fixtures/paper/{name}-natural.toml"));
        let o = kappa(&["simulate", toml.to_str().unwrap(), "--out", &natural], d);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
        let profile = format!("{name}-profile.json");
        let label = format!("{name}-natural");
        let o = kappa(
            &[
                "template",
                "fit",
                &natural,
                "--family",
                "profile",
                "--variable",
                "arc-length",
                "--knots",
                knots,
                "--label",
                &label,
                "--out",
                &profile,
            ],
            d,
        );
        assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
        let committed =
            std::fs::read_to_string(root().join(format!("fixtures/paper/{name}-profile.json")))
                .unwrap();
        assert!(
            std::fs::read_to_string(d.join(&profile)).unwrap() == committed,
            "fixtures/paper/{name}-profile.json is not what `kappa template fit` makes of the natural arc now"
        );
        let nat = table(&d.join(&natural));
        let sail = Run::new(name, d);
        let base = Run::new(&format!("{name}-baseline"), d);
        let (dev, dev_t) = largest_departure(&base, &nat);
        let (sail_dev, _) = largest_departure(&sail, &nat);
        let span = *column(&sail.control, "t").last().unwrap();
        // With the natural speed held, the control cancels the sail: |u| = a_sail up to the
        // profile's own error, whose delta-V the baseline measures.
        let excess = (sail.delta_v() - LIGHTSAIL_KM_S2 * span).abs();
        assert!(
            excess <= 1.5 * base.delta_v(),
            "{name}: delta-V {} against the sail's {} (baseline {})",
            sail.delta_v(),
            LIGHTSAIL_KM_S2 * span,
            base.delta_v()
        );
        // The two flights follow the same path: the sail's push changes neither.
        assert!(
            (sail_dev - dev).abs() < 0.05 * dev,
            "{name}: {sail_dev} against {dev}"
        );
        // Sunward: the share of the samples where the control is within 10 deg of the Sun.
        let (ux, uy, u, t) = (
            column(&sail.control, "ux"),
            column(&sail.control, "uy"),
            column(&sail.control, "u"),
            column(&sail.control, "t"),
        );
        let sunward = (0..u.len())
            .filter(|&k| {
                let th = -synodic * t[k];
                (ux[k] * th.cos() + uy[k] * th.sin()) / u[k] > 10f64.to_radians().cos()
            })
            .count() as f64
            / u.len() as f64;
        let above =
            u.iter().filter(|&&x| x > 1.01 * LIGHTSAIL_KM_S2).count() as f64 / u.len() as f64;
        holds(
            &page,
            name,
            &[
                format!("`{name}.toml`: {:.4} km/s", sail.delta_v()),
                format!("{:.4} km/s of the sail's own", LIGHTSAIL_KM_S2 * span),
                format!("baseline {:.2} m/s", 1e3 * base.delta_v()),
                format!(
                    "within {:.0} km of the natural arc (day {:.1})",
                    dev,
                    dev_t / 86400.0
                ),
                format!("largest control {:.2e} km/s^2", sail.u_max()),
                format!("within 10 deg of the Sun at {:.1} %", 100.0 * sunward),
                format!("above 1.01 times the sail's at {:.1} %", 100.0 * above),
            ],
        );
        // The natural arcs are what the page says they are.
        let (x, y) = (column(&nat, "x"), column(&nat, "y"));
        let (xn, yn): (Vec<f64>, Vec<f64>) = (
            x.iter().map(|v| v / l).collect(),
            y.iter().map(|v| v / l).collect(),
        );
        let moon = |k: usize| ((xn[k] - 1.0 + mu).powi(2) + yn[k].powi(2)).sqrt();
        let closest = (0..xn.len()).map(moon).fold(f64::INFINITY, f64::min);
        if name == "cr3bp-horseshoe" {
            // It turns back 0.400 L from the Moon and is back at its start after one period.
            assert!((closest - 0.400).abs() < 5e-4, "{closest}");
            let (x0, y0) = (xn[0], yn[0]);
            let back = (xn.len() - 12..xn.len())
                .map(|k| ((xn[k] - x0).powi(2) + (yn[k] - y0).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min);
            assert!(back * l < 1000.0, "{} km from its start", back * l);
        } else {
            // Turns about the Moon before L1, then about the Earth before it is back.
            let ang = |cx: f64, k: usize| (yn[k]).atan2(xn[k] - cx);
            let turns = |cx: f64, from: usize, to: usize| {
                let mut total = 0.0;
                for k in from + 1..=to {
                    let mut dth = ang(cx, k) - ang(cx, k - 1);
                    dth -= std::f64::consts::TAU * (dth / std::f64::consts::TAU).round();
                    total += dth;
                }
                total / std::f64::consts::TAU
            };
            let l1 = 0.836_924_888;
            let out = (1..xn.len()).find(|&k| xn[k] < l1 - 0.03).unwrap();
            let back = (out..xn.len()).find(|&k| moon(k) < 0.17).unwrap();
            let (tm, te) = (turns(1.0 - mu, 0, out).abs(), turns(-mu, out, back).abs());
            assert!(
                (2.0..3.0).contains(&tm) && (te - 4.0).abs() < 0.05,
                "{tm} {te}"
            );
            holds(
                &page,
                name,
                &[format!(
                    "leaves through L1 at day {:.1} after {tm:.2} turns about the Moon, turns {te:.2} times about the Earth and is back by the Moon at day {:.1}",
                    out as f64 / 144.0,
                    back as f64 / 144.0
                )],
            );
        }
    }
}

/// The per-day delta-V of each ring in a formation's summary (`ring R km: delta-V X m/s per
/// day (N bodies, LO to HI)`): (R, mean, lo, hi).
fn ring_lines(summary: &str) -> Vec<(f64, f64, f64, f64)> {
    summary
        .lines()
        .filter_map(|l| {
            let l = l.trim_start().strip_prefix("ring ")?;
            let (r, rest) = l.split_once(" km: delta-V ")?;
            let (mean, rest) = rest.split_once(" m/s per day (")?;
            let (_, rest) = rest.split_once(" bodies, ")?;
            let (lo, rest) = rest.split_once(" to ")?;
            let hi = rest.split(')').next()?;
            Some((
                r.parse().ok()?,
                mean.parse().ok()?,
                lo.parse().ok()?,
                hi.parse().ok()?,
            ))
        })
        .collect()
}

#[test]
fn the_geo_cluster_is_flown_as_one_stacked_system_under_both_readings() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let page = page();
    // The paper's single constraint, J2 and SRP differential: the cost is linear in R (the
    // relative dynamics are linear at 150 m to 1e-6) and the spokes stay straight.
    let diff = Run::new("geo-cluster-15", d);
    let rings = ring_lines(&diff.summary);
    assert_eq!(rings.len(), 3, "{}", diff.summary);
    // Each ring's mean delta-V from the history (bodies 5k to 5k + 4 are ring k), km/s.
    let ring_dv = |run: &Run| -> Vec<f64> {
        let (body, dv) = (column(&run.control, "body"), column(&run.control, "dv"));
        let n = body.len();
        (0..3)
            .map(|k| (0..5).map(|j| dv[n - 15 + 5 * k + j]).sum::<f64>() / 5.0)
            .collect()
    };
    let exact = ring_dv(&diff);
    for (k, &r) in [0.05, 0.10, 0.15].iter().enumerate() {
        let ratio = exact[k] / r / (exact[0] / 0.05);
        assert!(
            (ratio - 1.0).abs() < 1e-6,
            "{r} km: {} km/s is not linear in R ({ratio})",
            exact[k]
        );
    }
    let spread: f64 = diff
        .summary
        .split("spokes straight to ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap();
    assert!(spread < 0.002, "spokes spread {spread} deg");
    // On the rings and in the disk to 1e-13 km (each ring line's largest errors).
    let errors = |summary: &str, key: &str| -> Vec<f64> {
        summary
            .lines()
            .filter_map(|l| l.split(key).nth(1))
            .filter_map(|s| s.trim_start().split([' ', ',']).next()?.parse().ok())
            .collect()
    };
    for e in errors(&diff.summary, "largest radius error")
        .into_iter()
        .chain(errors(&diff.summary, "out of the disk"))
    {
        assert!(e < 1e-13, "{e} km in\n{}", diff.summary);
    }
    // The spring eclipse season at GEO: the shadow's boundaries were crossed and located.
    let crossings: usize = diff
        .summary
        .split("; ")
        .find_map(|s| s.strip_suffix(" shadow crossings located"))
        .and_then(|s| s.parse().ok())
        .unwrap();
    assert!(crossings > 0, "{}", diff.summary);
    assert!(
        diff.summary.contains("rank 30 to 30 of 45 rows"),
        "{}",
        diff.summary
    );
    // The stacked solver against the one-body one: without J2 and SRP, ring 150 m's spoke 0
    // starts where geo-cluster-150m.toml does, under the same constraints.
    let text = std::fs::read_to_string(root().join("fixtures/paper/geo-cluster-15-absolute.toml"))
        .unwrap()
        .replace("j2 = true\n", "")
        .replace("perturbations = \"absolute\"\n", "")
        .replace("srp = { area_m2 = 1.0, cr = 1.5 }\n", "");
    let plain = d.join("plain.toml");
    std::fs::write(&plain, text).unwrap();
    let stacked = Run::at(&plain, "plain", d);
    let single = Run::new("geo-cluster-150m", d);
    let (body, dv) = (
        column(&stacked.control, "body"),
        column(&stacked.control, "dv"),
    );
    let last_10 = body
        .iter()
        .zip(&dv)
        .filter(|(b, _)| **b == 10.0)
        .map(|(_, v)| *v)
        .next_back()
        .unwrap();
    // Both integrated at rtol 1e-12: they agree far below the 1e-6 asked.
    assert!(
        (last_10 / single.delta_v() - 1.0).abs() < 1e-6,
        "stacked {last_10} km/s, one body {} km/s",
        single.delta_v()
    );
    // Absolute: each satellite cancels the whole J2, a_J2 = 3/2 J2 mu R_E^2 / a^4 at the
    // equator, constant in the Hill frame. By the triangle inequality its day's delta-V is
    // a_J2 x 1 day to within the rest of its control: the geometry (the same hold without
    // J2 and SRP: the plain run's largest of the ring) and the SRP (P cr A / m x 1 day).
    let abs = Run::new("geo-cluster-15-absolute", d);
    let j2 = kappa::dynamics::gravity::Zonal::new(2).j(2);
    let (mu, re, a) = (
        kappa::dynamics::MU_EARTH,
        kappa::dynamics::R_EARTH,
        42164.17f64,
    );
    let a_j2 = 1.5 * j2 * mu * re * re / a.powi(4);
    let srp = 4.56e-6 * 1.5 * (1.0 / 100.0) * 1e-3;
    let day_j2 = a_j2 * 86400.0 * 1e3;
    let abs_rings = ring_lines(&abs.summary);
    let plain_rings = ring_lines(&stacked.summary);
    for (&(r, mean, lo, hi), &(_, _, _, geometry)) in abs_rings.iter().zip(&plain_rings) {
        let bound = geometry + srp * 86400.0 * 1e3;
        assert!(
            (lo - day_j2).abs() <= bound && (hi - day_j2).abs() <= bound,
            "{r} km: {mean} m/s per day against the J2's {day_j2} (bound {bound})"
        );
    }
    // The paper's single constraint under the absolute reading: the bodies leave their rings.
    let text = std::fs::read_to_string(root().join("fixtures/paper/geo-cluster-15-absolute.toml"))
        .unwrap()
        .replace("hold = \"circle\"", "hold = \"curvature\"");
    let lost = d.join("abs-curvature.toml");
    std::fs::write(&lost, text).unwrap();
    let curv = Run::at(&lost, "abs-curvature", d);
    assert!(
        curv.summary.contains("its bodies left it") && curv.summary.contains("nearly stopped"),
        "{}",
        curv.summary
    );
    let left: f64 = curv
        .summary
        .lines()
        .filter_map(|l| l.split("its bodies left it, by up to ").nth(1))
        .filter_map(|s| s.split(' ').next()?.parse().ok())
        .fold(0.0, f64::max);
    holds(
        &page,
        "GEO cluster, curvature alone",
        &[format!("{left:.2} km. kappa reports both")],
    );
    let fmt = |x: &(f64, f64, f64, f64)| {
        format!(
            "| {:.0} m | {:.5} ({:.5} to {:.5}) |",
            x.0 * 1e3,
            x.1,
            x.2,
            x.3
        )
    };
    let mut texts: Vec<String> = rings.iter().map(fmt).collect();
    texts.extend(abs_rings.iter().map(fmt));
    texts.push(format!("a_J2 x 1 day = {day_j2:.4} m/s"));
    holds(&page, "GEO cluster, stacked", &texts);
}
