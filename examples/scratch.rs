use kappa::ephemeris::{read, ReadOptions};
use kappa::fit::{fit_generic, FitSettings};
use std::path::Path;
fn main() {
    for name in ["leo-coast-1m", "leo-coast-10m", "leo-thrust-1m"] {
        let e = &read(Path::new(&format!("fixtures/sim/{name}.csv")), &ReadOptions::default()).unwrap().ephemerides[0];
        let base = name.rsplit_once('-').unwrap().0;
        let clean = &read(Path::new(&format!("fixtures/sim/{base}.csv")), &ReadOptions::default()).unwrap().ephemerides[0];
        // true acceleration: finite differences of clean velocities are not available; use the model: two-body+J2..6 + hidden
        let t0 = std::time::Instant::now();
        let f = fit_generic(e, &FitSettings { penalty_order: std::env::var("Q").map(|q| q.parse().unwrap()).unwrap_or(5), ..Default::default() }).unwrap();
        let dt = t0.elapsed();
        let v = clean.velocities.as_ref().unwrap();
        let mut sse_v = 0.0; let mut sse_a = 0.0; let mut z2 = 0.0; let mut cnt = 0.0; let mut sse_ai = 0.0; let mut cnti = 0.0; let nn = clean.len();
        for (i, d) in f.samples().enumerate() {
            sse_v += (d.v - v[i]).norm_squared();
            // truth accel: central diff of clean velocity (10 s): error ~ (n dt)^2/6 * a ~ 1.6e-5 relative
            if i > 0 && i + 1 < clean.len() {
                let a_fd = (v[i + 1] - v[i - 1]) / 20.0;
                sse_a += (d.a - a_fd).norm_squared();
                if i > nn / 10 && i < nn - nn / 10 { sse_ai += (d.a - a_fd).norm_squared(); cnti += 1.0; }
                let s = d.sigma(2);
                for k in 0..3 { z2 += ((d.a[k] - a_fd[k]) / s[k]).powi(2); }
                cnt += 1.0;
            }
        }
        let n = f.sample_times_s.len() as f64;
        println!("{name}: sigma {:.4e} lambda 1e{:.2} dof {:.1} | v rms {:.3e} km/s, a rms {:.3e} km/s2 interior {:.3e}, rms z {:.2} ({:?})",
            f.noise.sigma_km, f.log10_lambda, f.effective_dof, (sse_v / n).sqrt(), (sse_a / cnt).sqrt(), (sse_ai / cnti).sqrt(), (z2 / (3.0 * cnt)).sqrt(), dt);
    }
}
