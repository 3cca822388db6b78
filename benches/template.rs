//! Curvature templates: `auto` (all 13 families) on the paper's hypotrochoid observed at
//! 1 m (361 samples), one family on the same, and a profile of the CR3BP tadpole fixture
//! (2161 samples, knot count chosen by the data, which takes every rung up to n - 5).
//!
//! Run: `cargo bench --bench template`.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use kappa::template::{Kind, Observations, Variable, fit};

fn observations_of(e: &kappa::ephemeris::Ephemeris) -> Observations {
    let smooth = kappa::fit::fit_generic(e, &kappa::fit::FitSettings::default()).unwrap();
    Observations::from_history(&kappa::curvature::history(&smooth))
}

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let spath = root.join("fixtures/paper/hypotrochoid.toml");
    let text = std::fs::read_to_string(&spath).unwrap();
    let truth = kappa::control::run_controlled(&spath, &text).unwrap();
    let noisy = kappa::simulate::observed(&truth.ephemeris, 1e-3, 1).unwrap();
    let hypo = observations_of(&noisy);
    let tadpole = kappa::ephemeris::read(
        &root.join("fixtures/sim/cr3bp-tadpole-1m.csv"),
        &Default::default(),
    )
    .unwrap()
    .ephemerides
    .remove(0);
    let cr3bp = observations_of(&tadpole);
    let mut g = c.benchmark_group("template");
    g.sample_size(10);
    g.bench_function("auto_13_families_361_samples", |b| {
        b.iter(|| black_box(fit::fit_auto(&Kind::ALL, &hypo).unwrap()))
    });
    g.bench_function("hypotrochoid_361_samples", |b| {
        b.iter(|| black_box(fit::fit_shape(Kind::Hypotrochoid, &hypo).unwrap()))
    });
    g.bench_function("profile_arc_length_2161_samples", |b| {
        b.iter(|| {
            black_box(fit::fit_profile(&cr3bp, Variable::ArcLength, None, None, false).unwrap())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
