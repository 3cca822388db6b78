//! The fundamental-equation solver: one call for 1 body (5 rows, one-body path and general
//! solver) and for a 15-body formation (45 coordinates, 30 rows), and a controlled orbit
//! integration (one day, 60 s outputs, radius/plane/speed held against J2).
//!
//! Run: `cargo bench --bench fundamental`.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use kappa::fundamental::{Tolerance, solve, solve_body};
use nalgebra::{DMatrix, DVector, SMatrix, SVector};

fn rng(seed: u64) -> impl FnMut() -> f64 {
    let mut x = seed;
    move || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((x >> 11) as f64) / (1u64 << 53) as f64 - 0.5
    }
}

fn bench(c: &mut Criterion) {
    let mut r = rng(1);
    let tol = Tolerance::default();
    let a1 = SMatrix::<f64, 5, 3>::from_fn(|_, _| r());
    let b1 = SVector::<f64, 5>::from_fn(|_, _| r());
    let q1 = SVector::<f64, 3>::from_fn(|_, _| r());
    c.bench_function("solve_body_5_rows", |b| {
        b.iter(|| black_box(solve_body(&a1, &b1, &q1, &tol)))
    });
    let (m1, ad, bd, qd) = (
        DMatrix::identity(3, 3),
        DMatrix::from_fn(5, 3, |i, j| a1[(i, j)]),
        DVector::from_fn(5, |i, _| b1[i]),
        DVector::from_fn(3, |i, _| q1[i]),
    );
    c.bench_function("solve_general_1_body", |b| {
        b.iter(|| black_box(solve(&m1, &ad, &bd, &qd, &tol).unwrap()))
    });
    let n = 45;
    let a15 = DMatrix::from_fn(30, n, |i, j| {
        if j / 3 == i / 2 || (i + j) % 7 == 0 {
            r()
        } else {
            0.0
        }
    });
    let b15 = DVector::from_fn(30, |_, _| r());
    let q15 = DVector::from_fn(n, |_, _| r());
    let m15 = DMatrix::from_diagonal(&DVector::from_fn(n, |i, _| 100.0 + (i / 3) as f64));
    c.bench_function("solve_general_15_bodies", |b| {
        b.iter(|| black_box(solve(&m15, &a15, &b15, &q15, &tol).unwrap()))
    });
    let scenario =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/control/circle-hold-j2.toml");
    let text = std::fs::read_to_string(&scenario).unwrap();
    let mut g = c.benchmark_group("control");
    g.sample_size(10);
    g.bench_function("circle_hold_j2_1day_60s", |b| {
        b.iter(|| black_box(kappa::control::run_controlled(&scenario, &text).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
