use kappa::dynamics::{Dynamics, parse_gravity_models};
use kappa::ephemeris::{self, ReadOptions};
use kappa::inverse::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let loaded = ephemeris::read(std::path::Path::new(&args[1]), &ReadOptions::default()).unwrap();
    let e = loaded.ephemerides[0].clone();
    let known = Dynamics::new(parse_gravity_models(&args[2]).unwrap());
    let t = std::time::Instant::now();
    struct P;
    impl Observer for P {
        fn stage(&self, n: &str) {
            eprintln!("  .. {n}");
        }
    }
    let a = analyze_arc(&e, &known, &AnalyzeSettings::default(), &P).unwrap();
    println!("{:?}", t.elapsed());
    println!("window {} noise {:?}", a.window_s, a.noise.sigma_km);
    for d in &a.detection {
        println!(
            "det scale {} tests {} thr {} cands {:?}",
            d.scale,
            d.tests,
            d.threshold,
            d.candidates
                .iter()
                .map(|c| (c.start_s, c.stop_s, c.peak))
                .collect::<Vec<_>>()
        );
    }
    for m in &a.manoeuvres {
        println!("{}", serde_json::to_string(m).unwrap());
    }
    for m in &a.attribution {
        println!("{}", serde_json::to_string(m).unwrap());
    }
    println!("{}", serde_json::to_string(&a.residual).unwrap());
}
