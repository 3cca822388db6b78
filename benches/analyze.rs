//! `analyze` benchmark: the whole inverse pipeline (reference-orbit smoothing, detection,
//! burn confirmation, edge search, batch fit with edges, remainder smoothing, attribution over
//! four candidate forces, final smoothing, curvature and the fundamental-equation split), in
//! reference-orbit mode against zonal:6, on
//! - the 6-hour three-burn LEO fixture (2161 samples at 10 s, 1 m noise),
//! - a 12-hour coasting LEO (4321 samples at 10 s, 1 m noise),
//! - one day of LEO with a 10-minute along-track burn (8641 samples at 10 s, 1 m noise),
//!
//! and end to end as `kappa analyze` runs it (reading, the model `auto` chooses, writing the
//! five outputs) on the ISS OEM of `../shared/data/real/` with the default model (5524
//! states, 15 days, a reboost; `field:40,sun,moon,tides`). Then in generic mode (generic
//! smoothing, multi-scale detection, burns from the series, attribution with the block
//! covariance, curvature and the split) on 1e4, 1e5 and 1e6 samples of LEO at 10 s with 1 m
//! noise and the three 10-minute burns of the fixture, against zonal:6. It prints the peak
//! heap of one analysis of every case, and per sample (for the ISS OEM also of its read
//! alone).
//!
//! Run: `cargo bench --bench analyze` (one group: `cargo bench --bench analyze -- iss`).

use std::hint::black_box;
use std::path::Path;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use kappa::commands::analyze::{self, Settings};
use kappa::dynamics::{Dynamics, parse_gravity_models};
use kappa::ephemeris::{GapFactor, ReadOptions, read};
use kappa::inverse::{AnalyzeSettings, Mode, Quiet, analyze_arc, analyze_generic};
use kappa::load::LoadOptions;
use kappa::simulate::{Noise, Scenario, run};

#[path = "common/alloc.rs"]
mod alloc;

/// The peak heap of one run of `f`, in bytes, printed per sample.
fn peak_heap<T>(name: &str, samples: usize, f: impl FnOnce() -> T) -> T {
    let base = alloc::reset_peak();
    let out = f();
    let peak = alloc::peak_since(base);
    eprintln!(
        "{name}: peak heap {:.1} MB = {:.0} bytes/sample",
        peak as f64 / 1e6,
        peak as f64 / samples as f64
    );
    out
}

/// A LEO at 10 s over `span_s` (the 12-hour coast, and the day, with `hidden` appended).
fn leo(name: &str, span_s: f64, hidden: &str) -> String {
    format!(
        r#"
name = "{name}"
epoch = "2024-03-01T00:00:00 UTC"
span_s = {span_s:.1}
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
{hidden}"#
    )
}

/// The day's 10-minute along-track burn.
const DAY_BURN: &str = r#"
[[hidden]]
type = "thrust"
arcs = [
  { start_s = 40000.0, stop_s = 40600.0, thrust_n = 0.5, isp_s = 300.0, frame = "rtn", direction = [0.0, 1.0, 0.0] },
]
"#;

fn bench(c: &mut Criterion) {
    // The binary's allocator settings, so that the benchmark times what `kappa analyze` does.
    kappa::cli::allocator::configure_allocator();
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
    let simulated = |text: &str| {
        let p = Scenario::parse(Path::new("bench.toml"), text).unwrap();
        run(
            &p,
            &Noise {
                sigma_km: 1e-3,
                seed: 9,
                ..Default::default()
            },
            Path::new("bench.toml"),
        )
        .unwrap()
        .ephemeris
    };
    let coast = simulated(&leo("bench-leo-coast-12h", 43200.0, ""));
    let day = simulated(&leo("bench-leo-day-burn", 86400.0, DAY_BURN));
    let mut g = c.benchmark_group("analyze");
    g.sample_size(10);
    for (name, e) in [
        ("leo_burns_6h_2161", &burns),
        ("leo_coast_12h_4321", &coast),
        ("leo_day_8641", &day),
    ] {
        peak_heap(name, e.len(), || {
            analyze_arc(e, &known, &settings, &Quiet).unwrap()
        });
        g.bench_function(name, |b| {
            b.iter(|| black_box(analyze_arc(e, &known, &settings, &Quiet).unwrap()))
        });
    }
    g.finish();
    // The ISS OEM end to end, as `kappa analyze FILE --out DIR` runs it.
    let iss = root.join("../shared/data/real/ISS.OEM_J2K_EPH.xml");
    assert!(
        iss.exists(),
        "{} is missing: the benchmark needs ../shared/data/real beside the repository",
        iss.display()
    );
    let out = tempfile::tempdir().unwrap();
    let command = Settings {
        input: iss.clone(),
        out: out.path().join("iss"),
        load: LoadOptions::default(),
        gap_factor: GapFactor::DEFAULT,
        model: "auto".into(),
        gravity: None,
        mode: Mode::ReferenceOrbit,
        analysis: AnalyzeSettings::default(),
        command_line: vec!["kappa".into(), "analyze".into()],
        display: Default::default(),
    };
    // The read alone (the file's text and the states: the XML is read as a stream of
    // events), the part of the run's peak that is the input's, not the analysis'.
    peak_heap("iss_oem_read_only_5524", 5524, || {
        read(&iss, &ReadOptions::default()).unwrap()
    });
    let first = peak_heap("iss_oem_default_5524", 5524, || {
        analyze::run(&command, &Quiet).unwrap()
    });
    eprintln!(
        "iss_oem_default_5524: model {}, {} manoeuvre(s)",
        first.model,
        first
            .results
            .iter()
            .map(|r| r.manoeuvres.len())
            .sum::<usize>()
    );
    let mut g = c.benchmark_group("analyze_iss");
    g.sample_size(10);
    g.bench_function("iss_oem_default_5524", |b| {
        b.iter(|| black_box(analyze::run(&command, &Quiet).unwrap()))
    });
    g.finish();
    // Generic mode: the fixture's scenario stretched to n samples.
    let scenario = std::fs::read_to_string(root.join("fixtures/scenarios/leo-burns.toml")).unwrap();
    let generic = AnalyzeSettings::generic();
    let mut g = c.benchmark_group("analyze_generic");
    g.sample_size(10);
    for n in [10_000usize, 100_000, 1_000_000] {
        let text = scenario.replace(
            "span_s = 21600.0",
            &format!("span_s = {:.1}", (n - 1) as f64 * 10.0),
        );
        let p = Scenario::parse(Path::new("bench.toml"), &text).unwrap();
        let e = run(
            &p,
            &Noise {
                sigma_km: 1e-3,
                seed: 5,
                ..Default::default()
            },
            Path::new("bench.toml"),
        )
        .unwrap()
        .ephemeris;
        assert_eq!(e.len(), n);
        let base = alloc::reset_peak();
        let a = analyze_generic(&e, &known, &generic, &Quiet).unwrap();
        let peak = alloc::peak_since(base);
        eprintln!(
            "generic n = {n}: {} manoeuvres, window {:.0} s; peak heap {:.1} MB = {:.0} bytes/sample",
            a.manoeuvres.len(),
            a.window_s,
            peak as f64 / 1e6,
            peak as f64 / n as f64
        );
        drop(a);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &e, |b, e| {
            b.iter(|| black_box(analyze_generic(e, &known, &generic, &Quiet).unwrap()))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
