//! Accuracy of `kappa analyze` on the simulated fixtures, over noise seeds: prints
//! docs/analyze-accuracy.md. Run: `cargo run --release --example analyze_accuracy > docs/analyze-accuracy.md`.

use std::path::Path;

use kappa::dynamics::{Dynamics, parse_gravity_models};
use kappa::inverse::{AnalyzeSettings, Quiet, analyze_arc};
use kappa::simulate::{Hidden, Noise, Scenario, run};
use nalgebra::Vector3;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    println!("# Accuracy of `kappa analyze`\n");
    println!(
        "Regenerate with `cargo run --release --example analyze_accuracy > docs/analyze-accuracy.md`.\n"
    );
    println!(
        "Each row: one fixture scenario simulated with 1 m position noise per coordinate at the seed shown, analysed with the default settings against the scenario's known model (zonal:6 for LEO, zonal:4 for GEO). Truth: the simulator's burn edges, and the mean of its hidden acceleration over the burn's output samples (mass flow makes it grow slightly during the burn); delta-V truth = mean |a| x duration.\n"
    );
    println!(
        "| scenario | seed | burn | found | start err (s) | stop err (s) | sigma start/stop (s) | accel err (%) | direction err (deg) | dv err (%) | target |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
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
            let s = run(
                &p,
                &Noise {
                    sigma_km: 1e-3,
                    seed,
                    ..Default::default()
                },
                &path,
            )
            .unwrap();
            let mut settings = AnalyzeSettings::default();
            settings.candidates.clear();
            let a = analyze_arc(&s.ephemeris, &known, &settings, &Quiet).unwrap();
            let t = &s.trajectory.t_s;
            for (k, arc) in arcs.iter().enumerate() {
                let inside: Vec<usize> = (0..t.len())
                    .filter(|&i| t[i] >= arc.start_s && t[i] < arc.stop_s)
                    .collect();
                let mean = inside
                    .iter()
                    .map(|&i| s.hidden_accel[i].norm())
                    .sum::<f64>()
                    / inside.len() as f64;
                let dv = mean * (arc.stop_s - arc.start_s);
                let dir = Vector3::from(arc.direction).normalize();
                match a
                    .manoeuvres
                    .iter()
                    .find(|m| m.start_s < arc.stop_s && m.stop_s > arc.start_s)
                {
                    Some(m) => println!(
                        "| {name} | {seed} | {k} | yes | {:+.2} | {:+.2} | {:.2} / {:.2} | {:+.4} | {:.4} | {:+.4} | {target} |",
                        m.start_s - arc.start_s,
                        m.stop_s - arc.stop_s,
                        m.sigma_start_s,
                        m.sigma_stop_s,
                        100.0 * (m.mean_accel_km_s2 - mean) / mean,
                        Vector3::from(m.direction_rtn).angle(&dir).to_degrees(),
                        100.0 * (m.delta_v_km_s - dv) / dv
                    ),
                    None => println!("| {name} | {seed} | {k} | NO | | | | | | | {target} |"),
                }
            }
            let extra = a.manoeuvres.len().saturating_sub(arcs.len());
            if extra > 0 {
                println!("| {name} | {seed} | - | {extra} spurious | | | | | | | |");
            }
        }
    }
    println!("\n## Constant RTN acceleration on GEO (3 days, 300 s sampling, 1 m noise)\n");
    let path = root.join("fixtures/scenarios/geo-rtn.toml");
    let p = Scenario::read(&path).unwrap();
    let known = Dynamics::new(parse_gravity_models("zonal:4").unwrap());
    println!(
        "| seed | a_r (km/s^2) | a_t | a_n | (value - truth)/sigma (r, t, n) | p-value | retained |"
    );
    println!("|---|---|---|---|---|---|---|");
    let truth = [1e-10, 2e-10, -1e-10];
    for seed in [2u64, 31, 32] {
        let s = run(
            &p,
            &Noise {
                sigma_km: 1e-3,
                seed,
                ..Default::default()
            },
            &path,
        )
        .unwrap();
        let a = analyze_arc(&s.ephemeris, &known, &AnalyzeSettings::default(), &Quiet).unwrap();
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
            "| {seed} | {} | {} | {} | {} | {:.1e} | {} |",
            f(0),
            f(1),
            f(2),
            z.join(", "),
            c.p_value,
            c.retained
        );
    }
    println!("\n## Coasting arcs: false alarms\n");
    let path = root.join("fixtures/scenarios/leo-coast.toml");
    let p = Scenario::read(&path).unwrap();
    let known = Dynamics::new(parse_gravity_models("zonal:6").unwrap());
    let mut settings = AnalyzeSettings::default();
    settings.candidates.clear();
    let mut alarms = 0;
    let trials = 20;
    for seed in 200..200 + trials {
        let s = run(
            &p,
            &Noise {
                sigma_km: 1e-3,
                seed,
                ..Default::default()
            },
            &path,
        )
        .unwrap();
        let a = analyze_arc(&s.ephemeris, &known, &settings, &Quiet).unwrap();
        alarms += usize::from(!a.manoeuvres.is_empty());
    }
    println!(
        "{trials} seeded 6-hour coasting LEO arcs (1 m noise, seeds 200..{}), default false-alarm setting 1e-3 per arc: {alarms} arcs with a reported manoeuvre.",
        200 + trials - 1
    );
}
