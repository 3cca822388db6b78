//! Thrust-feasibility screening: the cone program with a sail cone at N = 1e3, 1e4, 1e5
//! samples (a one-day shape-only candidate: two prescribed rows per sample, the sail's
//! cone and magnitude ball), the same with an engine beside the sail at N = 1e5, the
//! closed-form membership check per sample (N = 1e6), and a batch of 1000 short
//! candidates (100 samples, engine with per-axis limits: the cone program).
//!
//! Run: `cargo bench --bench screen`. Iteration counts are printed before each group.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use hifitime::{Epoch, TimeScale, TimeUnits};
use kappa::feasibility::Prescribed;
use kappa::feasibility::{AxisFrame, PerAxis, Sail};
use kappa::feasibility::{
    Candidate, CandidateKind, Capability, Demand, Method, ScreenSettings, closed_form_engine,
    screen,
};
use nalgebra::Vector3;
use rayon::prelude::*;

fn capability(thrust_n: f64, sail: bool) -> Capability {
    Capability {
        max_thrust_n: thrust_n,
        mass_kg: 100.0,
        isp_s: 3000.0,
        dv_budget_km_s: None,
        sail: sail.then_some(Sail {
            area_m2: 10_000.0,
            reflectivity: 0.9,
            cone_deg: 60.0,
        }),
        tether: None,
        per_axis: None,
    }
}

/// A circular orbit of radius `a_km` (inclined 30 degrees) over `span_s`, prescribing two
/// rows per sample (the directions normal to the velocity) at half of what the sail can
/// give along the anti-Sun line: feasible, with the speed left free.
fn candidate(n: usize, a_km: f64, span_s: f64, cap: &Capability) -> Candidate {
    let w = (kappa::dynamics::MU_EARTH / a_km.powi(3)).sqrt();
    let e0 = Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, TimeScale::UTC);
    let (si, ci) = 30f64.to_radians().sin_cos();
    let samples = (0..n)
        .map(|k| {
            let t = k as f64 * span_s / n as f64;
            let (s, c) = (w * t).sin_cos();
            let r = Vector3::new(a_km * c, a_km * s * ci, a_km * s * si);
            let v = Vector3::new(-a_km * w * s, a_km * w * c * ci, a_km * w * c * si);
            let epoch = e0 + t.seconds();
            let l = cap.limits(epoch, &r, &v, cap.mass_kg);
            let u = l
                .sail
                .as_ref()
                .map_or(Vector3::zeros(), |x| x.away * 0.5 * x.radius);
            let vh = v.normalize();
            let h = r.cross(&v).normalize();
            let nrm = h.cross(&vh);
            let u_min = nrm * nrm.dot(&u) + h * h.dot(&u);
            Demand {
                t_s: t,
                epoch,
                r,
                v,
                prescribed: Prescribed {
                    u_min,
                    basis: [nrm, h, vh],
                    rank: 2,
                },
                sigma_km_s2: 0.0,
            }
        })
        .collect();
    Candidate {
        name: format!("bench-{n}"),
        kind: CandidateKind::Scenario,
        frame: "EME2000".into(),
        earth_inertial: true,
        samples,
        origin_stated: true,
    }
}

fn cone() -> ScreenSettings {
    ScreenSettings {
        method: Method::Cone,
        ..Default::default()
    }
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("cone_program_sail");
    g.sample_size(10);
    let sail = capability(0.0, true);
    for n in [1_000, 10_000, 100_000] {
        let cand = candidate(n, 42_164.0, 86_400.0, &sail);
        let v = screen(&cand, &sail, &cone()).unwrap();
        eprintln!(
            "sail N = {n}: feasible {}, programs {}, iterations {} (largest {}), fallbacks {}, max violation {:.1e}",
            v.feasible,
            v.solver.programs,
            v.solver.iterations,
            v.solver.max_iterations,
            v.solver.fallbacks,
            v.solver.max_violation_rel
        );
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(format!("{n}"), |b| {
            b.iter(|| black_box(screen(&cand, &sail, &cone()).unwrap()))
        });
    }
    g.finish();
    let mut g = c.benchmark_group("cone_program_engine_and_sail");
    g.sample_size(10);
    let both = capability(0.01, true);
    let cand = candidate(100_000, 42_164.0, 86_400.0, &both);
    let v = screen(&cand, &both, &cone()).unwrap();
    eprintln!(
        "engine + sail N = 1e5: feasible {}, programs {}, iterations {} (largest {})",
        v.feasible, v.solver.programs, v.solver.iterations, v.solver.max_iterations
    );
    g.throughput(Throughput::Elements(100_000));
    g.bench_function("100000", |b| {
        b.iter(|| black_box(screen(&cand, &both, &cone()).unwrap()))
    });
    g.finish();

    let n = 1_000_000;
    let t: Vec<f64> = (0..n).map(|k| k as f64).collect();
    let u: Vec<f64> = (0..n)
        .map(|k| 1e-7 * (1.0 + 0.5 * ((k % 97) as f64 / 97.0)))
        .collect();
    let margin = vec![0.0; n];
    let mut ratio = vec![0.0; n];
    let mut g = c.benchmark_group("closed_form");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("engine_1e6", |b| {
        b.iter(|| {
            black_box(closed_form_engine(
                &t, &u, &margin, 0.1, 500.0, 29.4, &mut ratio,
            ))
        })
    });
    g.finish();

    let mut axes = capability(0.1, false);
    axes.mass_kg = 500.0;
    axes.per_axis = Some(PerAxis {
        frame: AxisFrame::Rtn,
        max_n: [0.05, 0.1, 0.05],
    });
    let batch: Vec<Candidate> = (0..1000)
        .map(|k| {
            let mut cand = candidate(100, 7000.0 + k as f64, 6000.0, &capability(0.0, true));
            for s in &mut cand.samples {
                s.prescribed.u_min = s.prescribed.basis[0] * 5e-8;
            }
            cand
        })
        .collect();
    let mut g = c.benchmark_group("batch");
    g.sample_size(10);
    g.bench_function("1000_candidates_of_100", |b| {
        b.iter(|| {
            let v: Vec<bool> = batch
                .par_iter()
                .map(|cand| screen(cand, &axes, &cone()).unwrap().feasible)
                .collect();
            black_box(v)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
