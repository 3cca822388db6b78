//! Regenerates `docs/accuracy.md`: the smoothing fit's acceleration accuracy on the LEO
//! fixtures against the truth of the simulator, next to the noise bound.
//!
//! Run: `cargo run --release --example accuracy > docs/accuracy.md`

use std::path::Path;

use kappa::dynamics::{Dynamics, parse_gravity_models};
use kappa::ephemeris::{ReadOptions, read};
use kappa::fit::{FitSettings, SmoothTrajectory, fit_generic};
use kappa::fit::{ReferenceSettings, fit_segments};
use kappa::simulate::{Noise, Scenario, run};
use nalgebra::Vector3;

fn row(
    scenario: &str,
    mode: &str,
    sigma: f64,
    f: &SmoothTrajectory,
    truth: &[Vector3<f64>],
    n: usize,
) {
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
        "| {scenario} | {mode} | {:.1} | {:.3} | {:.2} | {:.0} | {:.2e} | {:.2e} | {:.2e} | {:.2} | {:.2} |",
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

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    println!("# Accuracy of the smoothing fit\n");
    println!("Regenerate with `cargo run --release --example accuracy > docs/accuracy.md`.\n");
    println!(
        "The accuracy of `kappa analyze` (manoeuvres, attribution, false alarms) is in [analyze-accuracy.md](analyze-accuracy.md).\n"
    );
    println!(
        "Inputs: the LEO fixtures of `fixtures/sim/` (700 km, 10 s sampling, 6 h, 2161 samples) with"
    );
    println!(
        "1 m and 10 m position noise. Truth: the total acceleration (known plus hidden models) of the"
    );
    println!(
        "simulator on its noise-free states. Errors are per axis, RMS over the samples; *interior*"
    );
    println!("excludes the first and last 10 % of the arc.\n");
    println!(
        "Effective window: T = (720 sigma^2 dt / s_a^2)^(1/5), with s_a the fit's mean reported"
    );
    println!(
        "1-sigma of the acceleration per axis: the window over which a quadratic fit to the same data"
    );
    println!(
        "would have the same variance (THEORY section 8). *Bound* is sqrt(720 sigma^2 dt / T^5) at"
    );
    println!(
        "that T, i.e. s_a itself; the ratio error/bound says how close the fit comes to it.\n"
    );
    println!(
        "| fixture | mode | sigma true (m) | sigma est. (m) | log10 lambda | T (s) | bound (km/s^2) | RMS error (km/s^2) | interior | ends incl./bound | rms(err/sigma) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for scenario in ["leo-coast", "leo-thrust"] {
        let p = Scenario::read(&root.join(format!("fixtures/scenarios/{scenario}.toml")))
            .expect("scenario");
        let sim = run(&p, &Noise::default(), Path::new("truth")).expect("simulation");
        let truth = sim.total_acceleration(&p);
        for (suffix, sigma) in [("1m", 0.001), ("10m", 0.010)] {
            let file = root.join(format!("fixtures/sim/{scenario}-{suffix}.csv"));
            let e = &read(&file, &ReadOptions::default())
                .expect("fixture")
                .ephemerides[0];
            let generic = fit_generic(e, &FitSettings::default()).expect("fit");
            let known = Dynamics::new(parse_gravity_models("zonal:6").expect("model"));
            let reference = fit_segments(
                e,
                &known,
                &FitSettings::default(),
                &ReferenceSettings::default(),
            )
            .expect("reference fit")
            .remove(0);
            for (mode, f) in [("generic", &generic), ("reference-orbit", &reference)] {
                row(scenario, mode, sigma, f, &truth, e.len());
            }
        }
    }
    println!(
        "\nReference-orbit mode: an orbit of the known model (two-body + J2..J6, the scenarios'"
    );
    println!("known forces) is fitted to the arc by batch least squares on its initial state");
    println!(
        "(DOP853 with variational equations). Only the residual is smoothed. Its weight is the"
    );
    println!("position optimum, capped so that the effective window stays at 600 s or less.\n");
    let text = "How to read it. The noise estimate (k-th differences, MAD) comes within about \
1.5 % of the truth. Generic mode: the weight chosen for the acceleration gives windows of \
4.4 minutes at 1 m and 6.4 minutes at 10 m. In the interior the error is 0.8 of that window's \
bound; the ends, where the spline's derivatives lean on its penalty, bring the whole arc to \
1.5 to 1.6 times the bound. The generic-mode goal for 1 m at 10 s (1e-7 km/s^2 interior, 5e-7 \
overall) holds on these 6-hour arcs, and rms(error/sigma) is 0.99 to 1.02. Reference-orbit \
mode: the coast arc's error is within 1.1 of the bound at windows of 10 minutes (the window \
is capped at 600 s on subsampled sigmas; T here counts the ends' larger sigmas too), which \
meets the issue's target, within 2x of the bound at 10 minutes or shorter. On the thrust \
arc at 1 m the residual carries the burn, and at the capped window its edges at 1 h and 4 h \
are smeared: the error is 1.8 times the bound and rms(error/sigma) 1.31, the burn's blur, \
which the sigma does not count. The analysis stage fits the burn itself (analyze-accuracy.md). \
Everywhere else rms(error/sigma) is 0.92 to 1.14, inside the issue's 0.8-1.25 band.";
    println!("{text}");
}
