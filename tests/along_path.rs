//! The known model along the observed path (`kappa::dynamics::along_path`) changes nothing an
//! analysis computes: the raw estimate of a 3-h LEO arc against `field:40,sun,moon`, with the
//! field's high degrees and the Sun's and Moon's positions tabulated and without.

use std::path::Path;

use kappa::dynamics::along_path::Path as Track;
use kappa::dynamics::{Dynamics, parse_gravity_models};
use kappa::ephemeris::{ReadOptions, read};
use kappa::inverse::{AnalyzeSettings, raw_estimate};

/// The reference-orbit smoothing integrates the orbit of each segment tens of times with the
/// model; the two models differ by at most 3e-13 km/s^2 on and near the path (the module's
/// tests) and the raw estimate is linear in the model's acceleration, with sigmas of ~1e-9
/// km/s^2 at its window. Tolerance: 1e-12 km/s^2 (three times the model's difference, which
/// the fit passes through with a gain of about 1), and 1e-3 of each sample's sigma.
#[test]
fn the_raw_estimate_is_the_same_with_the_tables() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sim/leo-coast-1m.csv");
    let e = read(&file, &ReadOptions::default())
        .expect("the shipped fixture reads")
        .ephemerides
        .remove(0);
    let e = e.slice(0, 1081); // 3 h at 10 s
    let exact = Dynamics::new(parse_gravity_models("field:40,sun,moon").expect("a model"));
    let along = exact.along_path(&Track {
        epoch: e.origin,
        times_s: e.times_s(),
        positions: e.positions.clone(),
    });
    assert_eq!(
        along.name(),
        exact.name(),
        "the tabulated model keeps its name"
    );
    let settings = AnalyzeSettings::default();
    let a = raw_estimate(&e, &exact, &settings).expect("the exact raw estimate");
    let b = raw_estimate(&e, &along, &settings).expect("the tabulated raw estimate");
    assert_eq!(a.hidden.len(), b.hidden.len());
    let mut worst: f64 = 0.0;
    for (i, (x, y)) in a.hidden.iter().zip(&b.hidden).enumerate() {
        let d = (x - y).abs();
        for k in 0..3 {
            let bound = 1e-12 + 1e-3 * a.sigma[i][k];
            assert!(
                d[k] <= bound,
                "sample {i} axis {k}: {:e} against {:e} (bound {bound:e})",
                x[k],
                y[k]
            );
        }
        worst = worst.max(d.amax());
    }
    eprintln!("worst difference {worst:e} km/s^2");
}
