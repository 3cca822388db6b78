//! Times one generic fit of an ephemeris file: `cargo run --release --example time_fit -- FILE`.
fn main() {
    let path = std::path::PathBuf::from(std::env::args().nth(1).expect("a file"));
    let e = kappa::ephemeris::read(&path, &Default::default())
        .expect("readable")
        .ephemerides
        .remove(0);
    let t = std::time::Instant::now();
    let f = kappa::fit::fit_generic(&e, &Default::default()).expect("fit");
    println!(
        "{} samples: {:?}, log10 lambda {:.2} ({}), noise {:.4e} km",
        e.len(),
        t.elapsed(),
        f.log10_lambda,
        f.lambda_choice,
        f.noise.sigma_km
    );
}
