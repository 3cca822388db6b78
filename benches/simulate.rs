//! Simulation benchmark: one day of LEO (700 km, sun-synchronous) with J2..J6, Sun, Moon,
//! cannonball SRP with conical shadow and exponential drag, at 10 s output (8641 states).
//!
//! Run: `cargo bench --bench simulate`.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use kappa::simulate::{Noise, Scenario, run};

const SCENARIO: &str = r#"
name = "bench-leo-day"
epoch = "2024-03-01T00:00:00 UTC"
span_s = 86400.0
step_s = 10.0
mass_kg = 500.0
known = "zonal:6,sun,moon"

[initial.keplerian]
a_km = 7078.1363
e = 0.001
i_deg = 98.19
raan_deg = 30.0
argp_deg = 90.0
nu_deg = 0.0

[[hidden]]
type = "srp"
cr = 1.3
area_to_mass_m2_kg = 0.02
shadow = "conical"

[[hidden]]
type = "drag"
cd = 2.2
area_to_mass_m2_kg = 0.02
"#;

fn bench(c: &mut Criterion) {
    let p = Scenario::parse(Path::new("bench.toml"), SCENARIO).unwrap();
    let sim = run(&p, &Noise::default(), Path::new("bench.toml")).unwrap();
    eprintln!(
        "simulate: {} states, {} integrator steps, {} function evaluations, {} stops (shadow boundaries)",
        sim.ephemeris.len(),
        sim.trajectory.steps,
        sim.trajectory.evaluations,
        sim.trajectory.stops
    );
    let mut g = c.benchmark_group("simulate");
    g.sample_size(10);
    g.bench_function("leo_1day_10s_zonal6_sun_moon_srp_drag", |b| {
        b.iter(|| black_box(run(&p, &Noise::default(), Path::new("bench.toml")).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
