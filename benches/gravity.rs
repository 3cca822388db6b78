//! Gravity-field evaluations per second, one thread: the normalised spherical harmonics of
//! JGM-3 at degree and order 8, 20, 40 and 70 (and a synthetic degree 120), the
//! un-normalised Cunningham recursion at degree 8 (the typed-in EGM2008's evaluator), the
//! zonal path (`j2`, `zonal:6`, JGM-3's zonals to 70), and the force models as the
//! integrator calls them (`field:8`, `field:70`: with the Earth rotation), and the known
//! model `field:40,sun,moon` whole and along a path (`along_path`). Positions: 64
//! points of a 700 km sphere, cycled. Also checks that an evaluation allocates nothing.
//!
//! Run: `cargo bench --bench gravity`.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use hifitime::{Epoch, TimeScale};
use kappa::dynamics::along_path::Path;
use kappa::dynamics::gravity::{
    Coefficients, Field, SphericalHarmonics, Zonal, harmonic_acceleration,
};
use kappa::dynamics::{
    Dynamics, ForceModel, GravityField, MU_EARTH, R_EARTH, StateContext, parse_gravity_models,
};
use nalgebra::Vector3;

#[path = "common/alloc.rs"]
mod alloc;

const POINTS: usize = 64;

fn points() -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let r = R_EARTH + 700.0;
    (0..POINTS)
        .map(|i| {
            let z = 1.0 - (2 * i + 1) as f64 / POINTS as f64;
            let rho = (1.0 - z * z).sqrt();
            let lon = golden * i as f64;
            Vector3::new(r * rho * lon.cos(), r * rho * lon.sin(), r * z)
        })
        .collect()
}

fn contexts() -> Vec<StateContext> {
    let epoch = Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, TimeScale::UTC);
    points()
        .into_iter()
        .enumerate()
        .map(|(i, r)| StateContext {
            epoch: kappa::time::add_ns(epoch, i as i64 * 10_000_000_000),
            t_s: i as f64 * 10.0,
            r,
            v: Vector3::zeros(),
            mass_kg: 1.0,
            arc_km: 0.0,
            angle_rad: 0.0,
        })
        .collect()
}

fn synthetic_120() -> GravityField {
    let mut terms = Vec::new();
    let mut x = 0.5f64;
    for n in 2..=120usize {
        for m in 0..=n {
            x = (x * 3.7 + 0.13).fract();
            let k = 1e-5 / (n * n) as f64;
            let s = if m == 0 { 0.0 } else { k * (1.0 - 2.0 * x) };
            terms.push((n, m, k * (2.0 * x - 1.0), s));
        }
    }
    GravityField::from_terms("synthetic", MU_EARTH, R_EARTH, 120, &terms)
}

/// Heap bytes taken while evaluating `f` at every point 100 times (after one warm-up pass
/// that grows the per-thread work space).
fn heap_during(f: &dyn Fn(&Vector3<f64>) -> Vector3<f64>, pts: &[Vector3<f64>]) -> usize {
    for p in pts {
        black_box(f(p));
    }
    let base = alloc::reset_peak();
    for _ in 0..100 {
        for p in pts {
            black_box(f(p));
        }
    }
    alloc::peak_since(base)
}

fn bench(c: &mut Criterion) {
    let pts = points();
    let jgm3 = GravityField::jgm3();
    let synthetic = synthetic_120();

    let mut g = c.benchmark_group("harmonics_normalised");
    g.throughput(Throughput::Elements(POINTS as u64));
    for degree in [8usize, 20, 40, 70, 120] {
        let field = if degree <= 70 { jgm3 } else { &synthetic };
        let h = SphericalHarmonics::new(field, degree, degree);
        let heap = heap_during(&|r| h.acceleration(r), &pts);
        eprintln!("degree {degree}: heap taken by 6400 evaluations: {heap} bytes");
        g.bench_with_input(BenchmarkId::from_parameter(degree), &h, |b, h| {
            b.iter(|| {
                for p in &pts {
                    black_box(h.acceleration(black_box(p)));
                }
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("harmonics_cunningham");
    g.throughput(Throughput::Elements(POINTS as u64));
    let coef = Coefficients::egm2008(8, 8);
    g.bench_function("8", |b| {
        b.iter(|| {
            for p in &pts {
                black_box(harmonic_acceleration(
                    &coef,
                    black_box(p),
                    MU_EARTH,
                    R_EARTH,
                ));
            }
        })
    });
    g.finish();

    let ctxs = contexts();
    let mut g = c.benchmark_group("zonal");
    g.throughput(Throughput::Elements(POINTS as u64));
    for (name, z) in [
        ("j2", Zonal::new(2)),
        ("zonal6", Zonal::new(6)),
        ("jgm3_zonal70", Zonal::from_field(jgm3, 70)),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                for c in &ctxs {
                    black_box(z.acceleration(black_box(c)));
                }
            })
        });
    }
    // What zonal:6 cost before: the full recursion with mmax = 0.
    let coef = Coefficients::egm2008(6, 0);
    g.bench_function("zonal6_full_recursion", |b| {
        b.iter(|| {
            for p in &pts {
                black_box(harmonic_acceleration(
                    &coef,
                    black_box(p),
                    MU_EARTH,
                    R_EARTH,
                ));
            }
        })
    });
    g.finish();

    let mut g = c.benchmark_group("field_model");
    g.throughput(Throughput::Elements(POINTS as u64));
    for (name, f) in [
        ("field8_egm2008", Field::new(8)),
        ("field70_jgm3", Field::from_field(jgm3, 70)),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                for c in &ctxs {
                    black_box(f.acceleration(black_box(c)));
                }
            })
        });
    }
    g.finish();

    // The known model along a path (kappa::dynamics::along_path) against the whole one, at
    // 64 states of a circular 700-km orbit between the samples of its path, 1 m off it.
    let (path, on_orbit) = orbit_path();
    let mut g = c.benchmark_group("along_path");
    g.throughput(Throughput::Elements(POINTS as u64));
    let whole = Dynamics::new(parse_gravity_models("field:40,sun,moon").expect("a model"));
    let along = whole.along_path(&path);
    for (name, d) in [
        ("field40_sun_moon", &whole),
        ("field40_sun_moon_along_path", &along),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                for c in &on_orbit {
                    black_box(d.acceleration(black_box(c)));
                }
            })
        });
    }
    g.finish();
}

/// A circular 700-km orbit at 51.6 deg sampled every 10 s for 3 h, and 64 states on it 1 m
/// off the path, between samples.
fn orbit_path() -> (Path, Vec<StateContext>) {
    let epoch = Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, TimeScale::UTC);
    let a = R_EARTH + 700.0;
    let n0 = (MU_EARTH / (a * a * a)).sqrt();
    let inc = 51.6_f64.to_radians();
    let at = |t: f64| {
        let u = n0 * t;
        Vector3::new(
            a * u.cos(),
            a * u.sin() * inc.cos(),
            a * u.sin() * inc.sin(),
        )
    };
    let times_s: Vec<f64> = (0..=1080).map(|k| k as f64 * 10.0).collect();
    let positions = times_s.iter().map(|&t| at(t)).collect();
    let states = (0..POINTS)
        .map(|i| {
            let t = 600.0 + i as f64 * 137.3;
            StateContext {
                epoch: kappa::time::add_ns(epoch, (t * 1e9) as i64),
                t_s: t,
                r: at(t) + Vector3::new(1e-3, 0.0, 0.0),
                v: Vector3::zeros(),
                mass_kg: 1.0,
                arc_km: 0.0,
                angle_rad: 0.0,
            }
        })
        .collect();
    (
        Path {
            epoch,
            times_s,
            positions,
        },
        states,
    )
}

criterion_group!(benches, bench);
criterion_main!(benches);
