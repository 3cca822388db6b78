//! Times repeated reads of one file (a quick check between benchmark runs):
//! `cargo run --release --example time_read -- FILE [REPEATS]`.
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = std::path::Path::new(&args[1]);
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let bytes = std::fs::read(path).expect("readable file");
    let options = kappa::ephemeris::ReadOptions::default();
    let mut best = f64::INFINITY;
    for _ in 0..n {
        let t = std::time::Instant::now();
        let l = kappa::ephemeris::read_bytes(path, &bytes, &options).expect("valid file");
        best = best.min(t.elapsed().as_secs_f64());
        std::hint::black_box(l);
    }
    println!(
        "best of {n}: {:.1} ms, {:.0} MB/s",
        best * 1e3,
        bytes.len() as f64 / best / 1e6
    );
}
