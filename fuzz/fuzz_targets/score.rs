//! Fuzz target: the readers of `kappa score` (accel.csv, the truth file, report.json) must
//! return their value or a located error, never panic or hang; when the input splits (at the
//! first NUL byte) into an accel.csv body and a truth body that both read, the score must be
//! computed or refused with an error.
#![no_main]

use std::path::Path;

use kappa::score::{Inputs, Limits, burns_from_column, read_accel, read_report_burns, score};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (accel_body, truth_body) = text.split_once('\0').unwrap_or((text, text));
    for raw in [accel_body, truth_body] {
        let _ = read_report_burns(Path::new("r.json"), raw);
        let _ = read_accel(Path::new("a.csv"), raw);
        let _ = kappa::simulate::read_truth(Path::new("t.csv"), raw);
    }
    let accel_text = format!("{}\n{accel_body}", kappa::report::ACCEL_HEADER);
    let truth_text = format!("# burns: 1\n# burn 0: start_s=0 stop_s=30\nt,ax,ay,az\n{truth_body}");
    let (Ok(a), Ok(t)) = (
        read_accel(Path::new("a.csv"), &accel_text),
        kappa::simulate::read_truth(Path::new("t.csv"), &truth_text),
    ) else {
        return;
    };
    let burns = burns_from_column(&a.samples);
    let limits = Limits {
        max_rms_km_s2: Some(1.0),
        edge_tolerance_s: Some(1.0),
        max_dv_error_percent: Some(1.0),
        max_rms_z: Some(1.0),
        ..Limits::default()
    };
    let inputs = Inputs {
        accel_path: Path::new("a.csv"),
        truth_path: Path::new("t.csv"),
        estimate: &a.samples,
        burns: &burns,
        truth: &t,
    };
    if let Ok(s) = score(&inputs, &limits) {
        assert_eq!(s.pass, s.failed.is_empty());
        assert_eq!(s.samples.matched, s.regions.whole.samples);
    }
});
