use kappa::dynamics::{gravity::TwoBody, kepler::{self, Elements}, Dynamics, MU_EARTH};
use kappa::simulate::{integrate, IntegratorSettings};
use nalgebra::Vector3;
fn main() {
    let el = Elements { a_km: 7078.0, e: 0.01, i_deg: 51.6, raan_deg: 10.0, argp_deg: 20.0, nu_deg: 0.0 };
    let (r0, v0) = el.to_state(MU_EARTH).unwrap();
    let d = Dynamics::new(vec![Box::new(TwoBody { mu: MU_EARTH })]);
    let epoch = hifitime::Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, hifitime::TimeScale::TT);
    for (rtol, step) in [(1e-12, 10.0), (1e-12, 300.0), (1e-13, 10.0), (1e-11, 10.0)] {
        let outputs: Vec<f64> = (0..=(60000.0/step) as usize).map(|k| k as f64 * step).collect();
        let s = IntegratorSettings { rtol, atol: 1e-12, max_step_s: 600.0 };
        let t0 = std::time::Instant::now();
        let traj = integrate(&[&d], epoch, [r0.x, r0.y, r0.z, v0.x, v0.y, v0.z, 1.0], &outputs, &s).unwrap();
        let el = t0.elapsed();
        let mut worst: f64 = 0.0;
        for (t, y) in traj.t_s.iter().zip(&traj.states) {
            let (rk, _) = kepler::propagate(&r0, &v0, MU_EARTH, *t);
            worst = worst.max((Vector3::new(y[0], y[1], y[2]) - rk).norm());
        }
        println!("rtol {rtol:e} step {step}: worst {worst:e} km, steps {} evals {} in {:?}", traj.steps, traj.evaluations, el);
    }
}
