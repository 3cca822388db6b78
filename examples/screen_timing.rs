//! Scratch timing of the cone program against block size (not shipped as a figure).
use hifitime::{Epoch, TimeScale, TimeUnits};
use kappa::feasibility::capability::Sail;
use kappa::feasibility::program::Prescribed;
use kappa::feasibility::*;
use nalgebra::Vector3;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|x| x.parse().ok())
        .unwrap_or(10000);
    let block: usize = std::env::args()
        .nth(2)
        .and_then(|x| x.parse().ok())
        .unwrap_or(64);
    let a: f64 = 42164.0;
    let w = (kappa::dynamics::MU_EARTH / a.powi(3)).sqrt();
    let e0 = Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, TimeScale::UTC);
    let samples: Vec<Demand> = (0..n)
        .map(|k| {
            let t = k as f64 * 86400.0 / n as f64;
            let (s, c) = (w * t).sin_cos();
            let r = Vector3::new(a * c, a * s, 0.0);
            let v = Vector3::new(-a * w * s, a * w * c, 0.0);
            let h = r.cross(&v).normalize();
            let vh = v.normalize();
            // Shape only: the in-plane normal component is prescribed (2 rows: h and r x v dirs)
            let nrm = h.cross(&vh);
            Demand {
                t_s: t,
                epoch: e0 + t.seconds(),
                r,
                v,
                prescribed: Prescribed {
                    u_min: nrm * 2e-9 + h * 1e-9,
                    basis: [nrm, h, vh],
                    rank: 2,
                },
                sigma_km_s2: 0.0,
            }
        })
        .collect();
    let c = Candidate {
        name: "t".into(),
        kind: CandidateKind::Scenario,
        frame: "EME2000".into(),
        earth_inertial: true,
        samples,
    };
    let thrust = if std::env::var("KQ_SAILONLY").is_ok() {
        0.0
    } else {
        0.01
    };
    let cap = Capability {
        max_thrust_n: thrust,
        mass_kg: 100.0,
        isp_s: 3000.0,
        dv_budget_km_s: None,
        sail: Some(Sail {
            area_m2: 10000.0,
            reflectivity: 0.9,
            cone_deg: 60.0,
        }),
        tether: None,
        per_axis: None,
    };
    let s = ScreenSettings {
        method: Method::Cone,
        block,
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    let v = screen(&c, &cap, &s).unwrap();
    println!(
        "n {n} block {block}: {:.3} s, feasible {}, iters {} max {}, programs {}, fallbacks {}, clarabel {:.3} s, worst {:?}",
        t0.elapsed().as_secs_f64(),
        v.feasible,
        v.solver.iterations,
        v.solver.max_iterations,
        v.solver.programs,
        v.solver.fallbacks,
        v.solver.solve_time_s,
        v.worst_ratio
    );
}
