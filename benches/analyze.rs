//! `analyze` benchmark: the whole inverse pipeline (reference-orbit smoothing, detection,
//! burn confirmation, batch fit with edges, remainder smoothing, attribution over four
//! candidate forces, final smoothing, curvature and the fundamental-equation split) on
//! - the 6-hour three-burn LEO fixture (2161 samples at 10 s, 1 m noise), and
//! - one day of LEO with a 10-minute along-track burn (8641 samples at 10 s, 1 m noise),
//!   in reference-orbit mode against zonal:6.
//!
//! Run: `cargo bench --bench analyze`.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use kappa::dynamics::{Dynamics, parse_gravity_models};
use kappa::ephemeris::{ReadOptions, read};
use kappa::inverse::{AnalyzeSettings, Quiet, analyze_arc};
use kappa::simulate::{Noise, Scenario, run};

const DAY: &str = r#"
name = "bench-leo-day-burn"
epoch = "2024-03-01T00:00:00 UTC"
span_s = 86400.0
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
arcs = [
  { start_s = 40000.0, stop_s = 40600.0, thrust_n = 0.5, isp_s = 300.0, frame = "rtn", direction = [0.0, 1.0, 0.0] },
]
"#;

fn bench(c: &mut Criterion) {
    let known = Dynamics::new(parse_gravity_models("zonal:6").unwrap());
    let settings = AnalyzeSettings::default();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let burns = read(
        &root.join("fixtures/sim/leo-burns-1m.csv"),
        &ReadOptions::default(),
    )
    .unwrap()
    .ephemerides
    .remove(0);
    let p = Scenario::parse(Path::new("bench.toml"), DAY).unwrap();
    let day = run(
        &p,
        &Noise {
            sigma_km: 1e-3,
            seed: 9,
            ..Default::default()
        },
        Path::new("bench.toml"),
    )
    .unwrap()
    .ephemeris;
    let mut g = c.benchmark_group("analyze");
    g.sample_size(10);
    g.bench_function("leo_burns_6h_2161", |b| {
        b.iter(|| black_box(analyze_arc(&burns, &known, &settings, &Quiet).unwrap()))
    });
    g.bench_function("leo_day_8641", |b| {
        b.iter(|| black_box(analyze_arc(&day, &known, &settings, &Quiet).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
