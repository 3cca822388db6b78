//! Accuracy of `kappa analyze` on the simulated fixtures, over noise seeds: prints
//! docs/analyze-accuracy.md. Run: `cargo run --release --example analyze_accuracy > docs/analyze-accuracy.md`.

use std::path::Path;

use kappa::dynamics::bodies::ThirdBody;
use kappa::dynamics::{Dynamics, ForceModel, parse_gravity_models};
use kappa::ephemeris::Ephemeris;
use kappa::ephemeris::{ReadOptions, read};
use kappa::inverse::{AnalyzeSettings, ArcAnalysis, Quiet, analyze_arc, analyze_generic};
use kappa::simulate::{Hidden, Noise, Scenario, run};
use nalgebra::Vector3;

/// The scenario simulated with 1 m position noise at `seed`.
fn noisy(p: &kappa::simulate::Prepared, path: &Path, seed: u64) -> kappa::simulate::Simulated {
    run(
        p,
        &Noise {
            sigma_km: 1e-3,
            seed,
            ..Default::default()
        },
        path,
    )
    .unwrap()
}

/// The analysis in one of the two modes, with the default settings (attribution only when
/// `attribution`).
fn analysis(e: &Ephemeris, known: &Dynamics, generic: bool, attribution: bool) -> ArcAnalysis {
    let mut settings = if generic {
        AnalyzeSettings::generic()
    } else {
        AnalyzeSettings::default()
    };
    if !attribution {
        settings.candidates.clear();
    }
    if generic {
        analyze_generic(e, known, &settings, &Quiet).unwrap()
    } else {
        analyze_arc(e, known, &settings, &Quiet).unwrap()
    }
}

const MODES: [(&str, bool); 2] = [("reference-orbit", false), ("generic", true)];

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    println!("# Accuracy of `kappa analyze`\n");
    println!(
        "Regenerate with `cargo run --release --example analyze_accuracy > docs/analyze-accuracy.md`. The per-sample accuracy of `accel.csv` against each fixture's truth (whole arc, inside and outside burns, rms(error/sigma), both modes) is in [analyze-accuracy-samples.md](analyze-accuracy-samples.md), from `fixtures/score-all.sh`.\n"
    );
    println!(
        "Each row: one fixture scenario simulated with 1 m position noise per coordinate at the seed shown, analysed with the default settings against the scenario's known model (zonal:6 for LEO, zonal:4 for GEO), in the default reference-orbit mode and in generic mode (`--mode generic`). The issue's targets are the reference-orbit mode's; generic mode is the O(N) one, its figures are what it reaches. Truth: the simulator's burn edges, and the mean of its hidden acceleration over the burn's output samples (mass flow makes it grow slightly during the burn); delta-V truth = mean |a| x duration.\n"
    );
    println!(
        "| mode | scenario | seed | burn | found | start err (s) | stop err (s) | sigma start/stop (s) | accel err (%) | direction err (deg) | dv err (%) | sigma dv (%) | target |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (mode, generic) in MODES {
        for (name, seeds, target) in [
            (
                "leo-thrust",
                vec![11u64, 12, 13],
                "edges 30 s, a 0.1 %, dir 0.1 deg, dv 0.1 %",
            ),
            ("leo-burns", vec![21, 22], "edges 20 s, dv 1 %"),
        ] {
            let path = root.join(format!("fixtures/scenarios/{name}.toml"));
            let p = Scenario::read(&path).unwrap();
            let arcs = p
                .scenario
                .hidden
                .iter()
                .find_map(|h| match h {
                    Hidden::Thrust { arcs } => Some(arcs.clone()),
                    _ => None,
                })
                .unwrap();
            let known = Dynamics::new(parse_gravity_models(&p.scenario.known).unwrap());
            for seed in seeds {
                let s = noisy(&p, &path, seed);
                let a = analysis(&s.ephemeris, &known, generic, false);
                for (k, arc) in arcs.iter().enumerate() {
                    let mean = s.mean_hidden_norm(arc.start_s, arc.stop_s);
                    let dv = mean * (arc.stop_s - arc.start_s);
                    let dir = Vector3::from(arc.direction).normalize();
                    match a
                        .manoeuvres
                        .iter()
                        .find(|m| m.start_s < arc.stop_s && m.stop_s > arc.start_s)
                    {
                        Some(m) => println!(
                            "| {mode} | {name} | {seed} | {k} | yes | {:+.2} | {:+.2} | {:.2} / {:.2} | {:+.4} | {:.4} | {:+.4} | {:.4} | {target} |",
                            m.start_s - arc.start_s,
                            m.stop_s - arc.stop_s,
                            m.sigma_start_s,
                            m.sigma_stop_s,
                            100.0 * (m.mean_accel_km_s2 - mean) / mean,
                            Vector3::from(m.direction_rtn).angle(&dir).to_degrees(),
                            100.0 * (m.delta_v_km_s - dv) / dv,
                            100.0 * m.sigma_delta_v_km_s / dv
                        ),
                        None => println!(
                            "| {mode} | {name} | {seed} | {k} | NO | | | | | | | | {target} |"
                        ),
                    }
                }
                let extra = a.manoeuvres.len().saturating_sub(arcs.len());
                if extra > 0 {
                    println!("| {mode} | {name} | {seed} | - | {extra} spurious | | | | | | | | |");
                }
            }
        }
    }
    println!("\n## Constant RTN acceleration on GEO (3 days, 300 s sampling, 1 m noise)\n");
    let path = root.join("fixtures/scenarios/geo-rtn.toml");
    let p = Scenario::read(&path).unwrap();
    let known = Dynamics::new(parse_gravity_models("zonal:4").unwrap());
    println!(
        "| mode | seed | a_r (km/s^2) | a_t | a_n | (value - truth)/sigma (r, t, n) | p-value | retained |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let truth = [1e-10, 2e-10, -1e-10];
    for (mode, generic) in MODES {
        for seed in [2u64, 31, 32] {
            let s = noisy(&p, &path, seed);
            let a = analysis(&s.ephemeris, &known, generic, true);
            let c = a
                .attribution
                .iter()
                .find(|x| x.model == "constant-rtn")
                .unwrap();
            let f = |k: usize| {
                format!(
                    "{:.4e} ± {:.1e}",
                    c.parameters[k].value, c.parameters[k].sigma
                )
            };
            let z: Vec<String> = (0..3)
                .map(|k| {
                    format!(
                        "{:+.2}",
                        (c.parameters[k].value - truth[k]) / c.parameters[k].sigma
                    )
                })
                .collect();
            println!(
                "| {mode} | {seed} | {} | {} | {} | {} | {:.1e} | {} |",
                f(0),
                f(1),
                f(2),
                z.join(", "),
                c.p_value,
                c.retained
            );
        }
    }
    println!("\n## Coasting arcs: false alarms\n");
    let path = root.join("fixtures/scenarios/leo-coast.toml");
    let p = Scenario::read(&path).unwrap();
    let known = Dynamics::new(parse_gravity_models("zonal:6").unwrap());
    let trials = 20;
    for (mode, generic) in MODES {
        let mut alarms = 0;
        for seed in 200..200 + trials {
            let s = noisy(&p, &path, seed);
            let a = analysis(&s.ephemeris, &known, generic, false);
            alarms += usize::from(!a.manoeuvres.is_empty());
        }
        println!(
            "{mode} mode: {trials} seeded 6-hour coasting LEO arcs (1 m noise, seeds 200..{}), default false-alarm setting 1e-3 per arc: {alarms} arcs with a reported manoeuvre.\n",
            200 + trials - 1
        );
    }

    real_data(root);
}

/// The retained attribution models of an analysis, comma-separated (`-` when none).
fn retained(a: &ArcAnalysis) -> String {
    let names: Vec<String> = a
        .attribution
        .iter()
        .filter(|x| x.retained)
        .map(|x| {
            let values: Vec<String> = x
                .parameters
                .iter()
                .map(|p| format!("{} {:.3e}", p.name, p.value))
                .collect();
            format!("{} ({})", x.model, values.join(", "))
        })
        .collect();
    if names.is_empty() {
        "-".into()
    } else {
        names.join("; ")
    }
}

/// The real files of ../shared/data/real: the ISS reboost and the GNSS lunisolar check.
fn real_data(root: &Path) {
    let dir = root.join("../shared/data/real");
    println!("\n## Real data\n");
    let e = read(&dir.join("ISS.OEM_J2K_EPH.xml"), &ReadOptions::default())
        .unwrap()
        .ephemerides
        .remove(0);
    println!(
        "ISS OEM (JSC predicted trajectory, 15 days, 5524 states): the file lists a reboost at 2022-02-26T01:37:00 UTC of 0.4 m/s, and its 2-s sampling spans 236.9 s.\n"
    );
    println!(
        "| mode | model | attribution | manoeuvres | start epoch | duration (s) | delta-V (m/s) | direction RTN | retained |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut windows = Vec::new();
    // The defaults (`kappa analyze FILE --out DIR`: auto's LEO model, attribution), then
    // the degree-8 field of earlier versions, in both modes.
    for (mode, model, generic, attribution) in [
        (
            "reference-orbit",
            kappa::dynamics::auto::LEO_MODEL,
            false,
            true,
        ),
        ("reference-orbit", "field:8", false, false),
        ("generic", "field:8", true, false),
    ] {
        let known = Dynamics::new(parse_gravity_models(model).unwrap());
        let a = analysis(&e, &known, generic, attribution);
        windows.push((mode, a.window_s));
        for m in &a.manoeuvres {
            println!(
                "| {mode} | {model} | {} | {} | {} | {:.1} ± {:.1} | {:.4} ± {:.4} | ({:+.3}, {:+.3}, {:+.3}) | {} |",
                if attribution { "yes" } else { "no" },
                a.manoeuvres.len(),
                m.start_epoch,
                m.duration_s,
                m.sigma_duration_s,
                m.delta_v_km_s * 1e3,
                m.sigma_delta_v_km_s * 1e3,
                m.direction_rtn[0],
                m.direction_rtn[1],
                m.direction_rtn[2],
                retained(&a)
            );
        }
    }
    println!(
        "\nRaw-estimate windows: {}. A burn shorter than the window is not resolved by the generic mode: its edge sigmas say so, and its delta-V comes from a smoothing whose knots sit one median step apart on a file sampled at 2 s only around the events.",
        windows
            .iter()
            .map(|(m, w)| format!("{m} {w:.0} s"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "\nGPS satellites: per satellite, RMS(|hidden| - |a_sun + a_moon|) / RMS(|a_sun + a_moon|) of the raw estimate (reference-orbit smoothing against two-body plus auto's MEO field, degree 12, in the GCRF built with finals2000A), as it is and with a cannonball SRP (conical shadow) removed whose Cr A/m is fitted to what the Sun and Moon leave (linear least squares, held non-negative, as attribution estimates it).\n"
    );
    println!(
        "| file | satellites | mean | worst | SRP removed: mean | worst | Cr A/m (m^2/kg) | worst without EOP |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let eop = kappa::frames::EopTable::read(&dir.join("eop/finals2000A.all")).unwrap();
    let known = Dynamics::new(parse_gravity_models("field:12").unwrap());
    let (sun, moon) = (ThirdBody::sun(), ThirdBody::moon());
    let unit = kappa::dynamics::nongrav::Srp {
        cr: 1.0,
        area_to_mass_m2_kg: 1.0,
        shadow: kappa::dynamics::nongrav::Shadow::Conical,
    };
    for file in [
        "COD0MGXFIN_20181260000_01D_05M_ORB.SP3",
        "ESA0OPSRAP_20232390000_01D_15M_ORB.SP3",
        "GRG0MGXFIN_20201760000_01D_15M_ORB.SP3",
        "GRG0MGXFIN_20201770000_01D_15M_ORB.SP3",
    ] {
        let loaded = read(&dir.join(file), &ReadOptions::default()).unwrap();
        // [raw, SRP removed, raw without EOP], and the fitted Cr A/m.
        let mut stats = [Vec::new(), Vec::new(), Vec::new()];
        let mut cram = Vec::new();
        for use_eop in [true, false] {
            for e in loaded
                .ephemerides
                .iter()
                .filter(|e| e.object.starts_with('G'))
            {
                let (i, _) = e.to_inertial(use_eop.then_some(&eop)).unwrap();
                let raw =
                    kappa::inverse::raw_estimate(&i, &known, &AnalyzeSettings::default()).unwrap();
                let rows: Vec<_> = raw
                    .derivatives
                    .iter()
                    .zip(&raw.hidden)
                    .enumerate()
                    .map(|(j, (d, h))| {
                        let ctx = kappa::inverse::fitted_context(&i, j, d);
                        let tb = sun.acceleration(&ctx) + moon.acceleration(&ctx);
                        (*h, tb, unit.acceleration(&ctx))
                    })
                    .collect();
                let (num, den) = rows.iter().fold((0.0, 0.0), |(n, d), (h, t, u)| {
                    (n + (h - t).dot(u), d + u.norm_squared())
                });
                let c = if den > 0.0 { (num / den).max(0.0) } else { 0.0 };
                let rel = |c: f64| {
                    let (mut se, mut st) = (0.0, 0.0);
                    for (h, tb, u) in &rows {
                        se += ((h - u * c).norm() - tb.norm()).powi(2);
                        st += tb.norm_squared();
                    }
                    (se / st).sqrt()
                };
                if use_eop {
                    stats[0].push(rel(0.0));
                    stats[1].push(rel(c));
                    cram.push(c);
                } else {
                    stats[2].push(rel(0.0));
                }
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let worst = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        let least = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "| {file} | {} | {:.2} % | {:.2} % | {:.2} % | {:.2} % | {:.4} to {:.4} | {:.1} % |",
            stats[0].len(),
            100.0 * mean(&stats[0]),
            100.0 * worst(&stats[0]),
            100.0 * mean(&stats[1]),
            100.0 * worst(&stats[1]),
            least(&cram),
            worst(&cram),
            100.0 * worst(&stats[2])
        );
    }
    println!(
        "\nThe target is 2 % per satellite (issue 18) with the defaults. Against the field alone what is left is mostly SRP (~1e-10 km/s^2 on GPS, 2 % of the Sun's and Moon's 5e-9); with it removed, the field beyond degree 12, solid-Earth tides and the analytical Sun and Moon ephemerides."
    );
}
