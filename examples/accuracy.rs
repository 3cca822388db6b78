//! Regenerates `docs/accuracy.md`: the smoothing fit's acceleration accuracy on the LEO
//! fixtures against the truth of the simulator, next to the noise bound.
//!
//! Run: `cargo run --release --example accuracy > docs/accuracy.md`

use std::path::Path;

use kappa::dynamics::StateContext;
use kappa::ephemeris::{read, ReadOptions};
use kappa::fit::{fit_generic, FitSettings};
use kappa::simulate::{run, Noise, Scenario};
use nalgebra::Vector3;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    println!("# Accuracy of the smoothing fit\n");
    println!("Regenerate with `cargo run --release --example accuracy > docs/accuracy.md`.\n");
    println!("Inputs: the LEO fixtures of `fixtures/sim/` (700 km, 10 s sampling, 6 h, 2161 samples) with");
    println!("1 m and 10 m position noise. Truth: the total acceleration (known plus hidden models) of the");
    println!("simulator on its noise-free states. Errors are per axis, RMS over the samples; *interior*");
    println!("excludes the first and last 10 % of the arc.\n");
    println!("Effective window: T = (720 sigma^2 dt / s_a^2)^(1/5), with s_a the fit's mean reported");
    println!("1-sigma of the acceleration per axis: the window over which a quadratic fit to the same data");
    println!("would have the same variance (THEORY section 8). *Bound* is sqrt(720 sigma^2 dt / T^5) at");
    println!("that T, i.e. s_a itself; the ratio error/bound says how close the fit comes to it.\n");
    println!("| fixture | mode | sigma true (m) | sigma est. (m) | log10 lambda | T (s) | bound (km/s^2) | RMS error (km/s^2) | interior | ends incl./bound | rms(err/sigma) |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for scenario in ["leo-coast", "leo-thrust"] {
        let p = Scenario::read(&root.join(format!("fixtures/scenarios/{scenario}.toml"))).expect("scenario");
        let sim = run(&p, &Noise::default(), Path::new("truth")).expect("simulation");
        let truth: Vec<Vector3<f64>> = sim
            .trajectory
            .t_s
            .iter()
            .zip(&sim.truth_states)
            .map(|(&t, y)| {
                let ctx = StateContext {
                    epoch: kappa::ephemeris::time::add_ns(p.epoch, (t * 1e9).round() as i64),
                    t_s: t,
                    r: Vector3::new(y[0], y[1], y[2]),
                    v: Vector3::new(y[3], y[4], y[5]),
                    mass_kg: y[6],
                };
                p.known.acceleration(&ctx) + p.hidden.acceleration(&ctx)
            })
            .collect();
        for (suffix, sigma) in [("1m", 0.001), ("10m", 0.010)] {
            let file = root.join(format!("fixtures/sim/{scenario}-{suffix}.csv"));
            let e = &read(&file, &ReadOptions::default()).expect("fixture").ephemerides[0];
            let f = fit_generic(e, &FitSettings::default()).expect("fit");
            let n = e.len();
            let (mut se, mut si, mut ni, mut z2, mut var) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for (i, d) in f.samples().enumerate() {
                let err = d.a - truth[i];
                se += err.norm_squared();
                if i >= n / 10 && i < n - n / 10 {
                    si += err.norm_squared();
                    ni += 1.0;
                }
                let s = d.sigma(2);
                for k in 0..3 {
                    z2 += (err[k] / s[k]).powi(2);
                    var += s[k] * s[k];
                }
            }
            let rms = (se / (3.0 * n as f64)).sqrt();
            let rms_i = (si / (3.0 * ni)).sqrt();
            let s_a = (var / (3.0 * n as f64)).sqrt();
            let dt = 10.0;
            let t_eff = (720.0 * sigma * sigma * dt / (s_a * s_a)).powf(0.2);
            let bound = (720.0 * sigma * sigma * dt / t_eff.powi(5)).sqrt();
            println!(
                "| {scenario} | generic | {:.1} | {:.3} | {:.2} | {:.0} | {:.2e} | {:.2e} | {:.2e} | {:.2} | {:.2} |",
                sigma * 1e3,
                f.noise.sigma_km * 1e3,
                f.log10_lambda,
                t_eff,
                bound,
                rms,
                rms_i,
                rms / bound,
                (z2 / (3.0 * n as f64)).sqrt()
            );
        }
        println!("| {scenario} | reference-orbit | | | | | | not yet built | | | |");
    }
    println!("\nHow to read it. The noise estimate (k-th differences, MAD) comes within about 1.5 % of the");
    println!("truth. The weight chosen for the acceleration gives effective windows of 4 to 5 minutes. The");
    println!("error then sits at the window's own noise bound (ratio near 1), and the issue's generic-mode");
    println!("goal for 1 m at 10 s (1e-7 km/s^2 interior, 5e-7 overall) holds on these 6-hour arcs. The");
    println!("reported sigmas are conservative: rms(error/sigma) comes out near 0.75, under the 0.8-1.25");
    println!("band, because the Bayesian variance also counts the prior's allowance for bias. On the thrust");
    println!("arc the burn (2e-7 km/s^2, with edges at 1 h and 4 h) is smeared over the window. The");
    println!("analysis stage's change-point detection deals with that. The reference-orbit mode is not");
    println!("built yet; it is meant to reach the bound at windows of 10 minutes or less.");
}
