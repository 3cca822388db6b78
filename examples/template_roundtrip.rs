//! The template round trip, measured: observe the paper's hypotrochoid flight
//! (`fixtures/paper/hypotrochoid.toml`) at 1 m noise, fit its shape template and profile
//! templates of arc length and time, regenerate the flight from each template and the
//! observed first state with the fundamental equation (two-body gravity setting the rate,
//! as in the original), and print the position error against the true flight over time.
//! Run: `cargo run --release --example template_roundtrip` (its output is the table of
//! docs/templates.md).

use std::path::Path;

use kappa::template::{Kind, Observations, Template, Variable, fit};

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let spath = root.join("fixtures/paper/hypotrochoid.toml");
    let text = std::fs::read_to_string(&spath).expect("the paper scenario");
    let truth = kappa::control::run_controlled(&spath, &text).expect("the true flight");
    let noisy = kappa::simulate::observed(&truth.ephemeris, 1e-3, 3).expect("noise");
    let smooth = kappa::fit::fit_generic(&noisy, &kappa::fit::FitSettings::default())
        .expect("smoothing fit");
    let o = Observations::from_history(&kappa::curvature::history(&smooth));
    let first = smooth.eval(smooth.span_s().0).expect("first state");
    let dir = tempfile::tempdir().expect("a temporary directory");
    let shape = fit::fit_shape(Kind::Hypotrochoid, &o).expect("shape fit");
    let mut templates = vec![(
        "hypotrochoid shape".to_string(),
        Template::from_shape(shape.shape),
    )];
    for v in [Variable::ArcLength, Variable::Time] {
        let (p, s) = fit::fit_profile(&o, v, None, None, false).expect("profile fit");
        templates.push((
            format!(
                "{} profile ({} intervals, reduced chi2 {:.2})",
                v.name(),
                p.intervals,
                s.reduced_chi2
            ),
            Template::from_profile(p),
        ));
    }
    let times = [
        0.0, 1800.0, 3600.0, 7200.0, 10800.0, 14400.0, 18000.0, 21600.0,
    ];
    println!(
        "Observed first state error: {:.2e} km (position), {:.2e} km/s (velocity)",
        (first.r - truth.ephemeris.positions[0]).norm(),
        (first.v - truth.ephemeris.velocities.as_ref().expect("velocities")[0]).norm()
    );
    println!();
    print!("| template |");
    for t in times {
        print!(" {:.1} h |", t / 3600.0);
    }
    println!();
    print!("|---|");
    for _ in times {
        print!("---|");
    }
    println!();
    for (k, (name, t)) in templates.iter().enumerate() {
        let file = format!("t{k}.json");
        std::fs::write(dir.path().join(&file), t.to_json()).expect("write");
        let toml = format!(
            "name = \"regenerated\"\nepoch = \"2024-03-01T00:00:00 TT\"\nspan_s = 21600.0\nstep_s = 60.0\nknown = \"\"\n\
             [initial.cartesian]\nposition_km = [{}, {}, {}]\nvelocity_km_s = [{}, {}, {}]\n\
             [[constraint]]\ntype = \"template\"\nfile = \"{file}\"\n",
            first.r.x, first.r.y, first.r.z, first.v.x, first.v.y, first.v.z
        );
        let rpath = dir.path().join(format!("r{k}.toml"));
        std::fs::write(&rpath, &toml).expect("write");
        let regen = kappa::control::run_controlled(&rpath, &toml).expect("regenerated flight");
        print!("| {name} |");
        for tt in times {
            let i = (tt / 60.0) as usize;
            let e = (truth.ephemeris.positions[i] - regen.ephemeris.positions[i]).norm();
            print!(" {e:.3e} |");
        }
        println!();
    }
    println!();
    println!("Position error (km) of the regenerated flight against the true one.");
}
