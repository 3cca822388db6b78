//! Smoothing fit (generic mode, including the choice of the smoothing weight) and curvature
//! history for 1e4, 1e5 and 1e6 samples of a LEO orbit at 10 s with 1 m noise, one thread.
//!
//! Run: `cargo bench --bench fit`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::hint::black_box;
use std::sync::atomic::{AtomicUsize, Ordering};

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use hifitime::{Epoch, TimeScale};
use kappa::dynamics::MU_EARTH;
use kappa::dynamics::kepler::{self, Elements};
use kappa::ephemeris::{Ephemeris, Format, Frame, Source};
use kappa::fit::{FitSettings, fit_generic};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

struct Counting;
static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = CURRENT.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        CURRENT.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
        let base = CURRENT.load(Ordering::Relaxed);
        PEAK.store(base, Ordering::Relaxed);
        let f = fit_generic(&e, &FitSettings::default()).unwrap();
        let peak = PEAK.load(Ordering::Relaxed) - base;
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
