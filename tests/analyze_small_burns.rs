//! Small real-size manoeuvres on a precise LEO orbit (issue 18, item 7): a pair of 1-cm/s
//! burns of 2.5 s, half an orbit apart, on an 800-km orbit sampled every 60 s with 2 cm noise,
//! flown in the JGM-3 70x70 field with the Sun, the Moon and their solid tide
//! (`fixtures/scenarios/leo-doris-impulses.toml`; the file declares no model, so `auto`
//! chooses by the orbit). Against degree 8 the field's error (about 1.5e-8 km/s^2 per axis)
//! hides them; with the defaults both are found, with their delta-V, and nothing else is.
//! The first burn starts on a cut of the raw estimate's 6-h segments (t = 43200 s), where
//! a fit of each segment on its own samples absorbed it whole.

mod common;

use std::path::Path;

use serde_json::Value;

const FIXTURE: &str = "fixtures/sim/leo-doris-impulses-2cm.csv";

fn analyze(extra: &[&str], dir: &Path) -> Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let input = root.join(FIXTURE);
    let out = dir.join("out");
    let mut args = vec![
        "analyze",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let run = common::kappa(&args, dir);
    assert!(run.status.success(), "{}", common::text(&run.stderr));
    serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap()
}

#[test]
fn one_centimetre_per_second_burns_are_found_with_the_default_model() {
    let dir = tempfile::tempdir().unwrap();
    let r = analyze(&[], dir.path());
    assert_eq!(
        r["model_spec"], "field:40,sun,moon,tides",
        "auto's LEO model"
    );
    let m = r["manoeuvres"].as_array().unwrap();
    assert_eq!(m.len(), 2, "the two burns and nothing else: {m:#?}");
    // The true burns: 4.6 N on 1150 kg for 2.5 s (1.0000e-5 km/s less the 5 g of fuel's
    // 4e-6 relative), centred at 43201.25 and 46227.25 s.
    for (b, centre) in m.iter().zip([43_201.25, 46_227.25]) {
        let dv = b["delta_v_km_s"].as_f64().unwrap();
        // The bound, 25 %; the fit's own sigma is 1e-8 km/s (0.1 %).
        assert!((dv - 1.0e-5).abs() <= 0.25e-5, "delta-V {dv} km/s");
        let mid = 0.5 * (b["start_s"].as_f64().unwrap() + b["stop_s"].as_f64().unwrap());
        // A 2.5-s burn between 60-s samples: its time is resolved to a fraction of a step.
        assert!(
            (mid - centre).abs() <= 30.0,
            "centre {mid} s against {centre} s"
        );
        // A listed manoeuvre passed its test at the false-alarm level (1e-3), after the
        // attribution too.
        assert!(b["p_value"].as_f64().unwrap() < 1e-3, "p {}", b["p_value"]);
        let dir_t = b["direction_rtn"][1].as_f64().unwrap();
        assert!(dir_t > 0.99, "along-track: {}", b["direction_rtn"]);
    }
}

#[test]
fn degree_eight_hides_them() {
    // The field's degrees 9 to 70 leave about 1.5e-8 km/s^2 per axis at 800 km: the burns'
    // 1e-5 km/s over the raw window (283 s) is 3.5e-8 km/s^2, not told from that error.
    let dir = tempfile::tempdir().unwrap();
    let r = analyze(&["--model", "field:8"], dir.path());
    assert_eq!(
        r["manoeuvres"].as_array().unwrap().len(),
        0,
        "{:#?}",
        r["manoeuvres"]
    );
    let warn = r.to_string();
    assert!(
        warn.contains("beyond degree 8"),
        "the model warning names the field"
    );
}

/// The first `epochs` epochs of an SP3 file, as an SP3 file: the header's epoch count
/// (columns 33-39 of line 1) set to match and the `EOF` line after the last record.
fn first_epochs(sp3: &str, epochs: usize) -> String {
    let mut out = String::new();
    let mut seen = 0;
    for line in sp3.lines() {
        if line.starts_with('*') {
            seen += 1;
            if seen > epochs {
                break;
            }
        }
        out.push_str(line);
        out.push('\n');
    }
    out.push_str("EOF\n");
    let count = format!("{epochs:>7}");
    out.replace_range(32..39, &count);
    out
}

#[test]
fn a_precise_real_orbits_model_error_is_no_manoeuvre() {
    // The first 12 h of Sentinel-3A's DORIS orbit (60 s, no manoeuvre in its operator's
    // ledger). Against the LEO default the model leaves about 2e-10 km/s^2 (the field's
    // errors, ocean tides, surface forces); a Wald test on the fit's sigmas called two
    // excursions of it burns (0.3 and 0.6 mm/s over 2.3 and 3.6 h); the model-error floor and
    // the delta-V test leave none.
    let dir = tempfile::tempdir().unwrap();
    let real = common::real_data();
    let sp3 = std::fs::read_to_string(real.join("ssas3a20.b18358.e19003.DG_.sp3")).unwrap();
    let cut = dir.path().join("s3a-12h.sp3");
    std::fs::write(&cut, first_epochs(&sp3, 720)).unwrap();
    let out = dir.path().join("out");
    let eop = real.join("eop/finals2000A.all");
    let run = common::kappa(
        &[
            "analyze",
            cut.to_str().unwrap(),
            "--eop",
            eop.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert!(run.status.success(), "{}", common::text(&run.stderr));
    let r: Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(
        r["manoeuvres"].as_array().unwrap().len(),
        0,
        "{:#?}",
        r["manoeuvres"]
    );
    // The bound on what is left outside manoeuvres, 3e-9 km/s^2 per axis (measured
    // 1.7e-10, 8.4e-11, 1.7e-10).
    for (k, x) in r["residual"][0]["accel_rms_rtn_km_s2"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        let x = x.as_f64().unwrap();
        assert!(x <= 3e-9, "axis {k}: {x:e} km/s^2");
    }
}
