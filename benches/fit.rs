//! Smoothing fit (generic mode, including the choice of the smoothing weight) and curvature
//! history for 1e4, 1e5 and 1e6 samples of a LEO orbit at 10 s with 1 m noise, one thread.
//!
//! Run: `cargo bench --bench fit`.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use hifitime::{Epoch, TimeScale};
use kappa::dynamics::MU_EARTH;
use kappa::dynamics::kepler::{self, Elements};
use kappa::ephemeris::{Ephemeris, Format, Frame, Source};
use kappa::fit::{FitSettings, fit_generic};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

#[path = "common/alloc.rs"]
mod alloc;

fn arc(n: usize) -> Ephemeris {
    let el = Elements {
        a_km: 7078.1363,
        e: 0.001,
        i_deg: 98.19,
        raan_deg: 30.0,
        argp_deg: 90.0,
        nu_deg: 0.0,
    };
    let (r0, v0) = el.to_state(MU_EARTH).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let nd = Normal::new(0.0, 0.001).unwrap();
    let mut e = Ephemeris::new(
        "bench",
        Frame::from_name("EME2000"),
        "EARTH",
        Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, TimeScale::UTC),
        Source {
            path: "bench".into(),
            format: Format::Csv,
            segment: 0,
            time_column: None,
        },
    );
    for k in 0..n {
        let t = k as f64 * 10.0;
        let (r, _) = kepler::propagate(&r0, &v0, MU_EARTH, t);
        let noise = Vector3::new(
            nd.sample(&mut rng),
            nd.sample(&mut rng),
            nd.sample(&mut rng),
        );
        e.push(k as i64 * 10_000_000_000, r + noise, None, None, 0);
    }
    e
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("fit_generic");
    g.sample_size(10);
    for n in [10_000usize, 100_000, 1_000_000] {
        let e = arc(n);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &e, |b, e| {
            b.iter(|| black_box(fit_generic(e, &FitSettings::default()).unwrap()))
        });
        let base = alloc::reset_peak();
        let f = fit_generic(&e, &FitSettings::default()).unwrap();
        let peak = alloc::peak_since(base);
        eprintln!(
            "n = {n}: log10 lambda {:.2} ({}), dof {:.0}, noise {:.4e} km; peak heap of the fit {:.1} MB = {:.0} bytes/sample",
            f.log10_lambda,
            f.lambda_choice,
            f.effective_dof,
            f.noise.sigma_km,
            peak as f64 / 1e6,
            peak as f64 / n as f64
        );
    }
    g.finish();
    let mut g = c.benchmark_group("curvature");
    g.sample_size(10);
    for n in [10_000usize, 100_000, 1_000_000] {
        let f = fit_generic(&arc(n), &FitSettings::default()).unwrap();
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &f, |b, f| {
            b.iter(|| black_box(kappa::curvature::history(f)))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
