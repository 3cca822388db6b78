//! Regression tests for the data-integrity defects of issue 16 in time and CSV handling:
//! UTC around leap seconds, RFC 4180 quoting, epochs with many decimals, frame and centre
//! declarations, velocity units, the gap factor, and the line-length cap.
//!
//! They use only the ingest API that existed before the fixes (`read_bytes`, the writers,
//! `Ephemeris` fields) and the binary, so that each one can be run against the old code,
//! where each fails.

mod common;

use common::{kappa, text};
use kappa::numeric::Tolerance;
use std::path::Path;

use hifitime::{Epoch, TimeScale};
use kappa::ephemeris::IngestError;
use kappa::ephemeris::{self, Ephemeris, Loaded, ReadOptions, csv, oem, read_bytes};
use kappa::input::{InputError, InputErrorKind};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

fn read(name: &str, text: &str) -> Result<Loaded, IngestError> {
    read_bytes(Path::new(name), text.as_bytes(), &ReadOptions::default())
}

fn read_ok(name: &str, text: &str) -> Loaded {
    read(name, text).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

fn input_error(r: Result<Loaded, IngestError>) -> InputError {
    match r {
        Ok(_) => panic!("expected an input error, the read succeeded"),
        Err(e) => e
            .input()
            .unwrap_or_else(|| panic!("expected an input error, got: {e}"))
            .clone(),
    }
}

fn write_csv(e: &[Ephemeris]) -> String {
    let mut out = Vec::new();
    csv::write(&mut out, e, Path::new("mem.csv")).unwrap();
    String::from_utf8(out).unwrap()
}

fn write_oem(e: &[Ephemeris]) -> String {
    let mut out = Vec::new();
    oem::write(&mut out, e, Path::new("mem.oem"), "2026-01-01T00:00:00").unwrap();
    String::from_utf8(out).unwrap()
}

/// Earth's GM, km^3/s^2 (EGM2008 / WGS 84 value 398600.4418).
const MU_KM3_S2: f64 = 398_600.441_8;

/// A circular equatorial orbit of radius `r_km`: position and velocity at `t_s`.
fn circular(r_km: f64, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
    let n = (MU_KM3_S2 / r_km.powi(3)).sqrt();
    let (s, c) = (n * t_s).sin_cos();
    (
        Vector3::new(r_km * c, r_km * s, 0.0),
        Vector3::new(-r_km * n * s, r_km * n * c, 0.0),
    )
}

fn row(label: &str, r: &Vector3<f64>, v: &Vector3<f64>) -> String {
    format!(
        "{label},{:?},{:?},{:?},{:?},{:?},{:?}\n",
        r.x, r.y, r.z, v.x, v.y, v.z
    )
}

/// Every second from 23:59:00 to 00:01:00 across a leap second, 23:59:60 included: 122
/// labels, one SI second apart.
fn labels_across(day: &str, next: &str) -> Vec<String> {
    let mut out: Vec<String> = (0..=60).map(|s| format!("{day}T23:59:{s:02}")).collect();
    out.extend((0..60).map(|s| format!("{next}T00:00:{s:02}")));
    out.push(format!("{next}T00:01:00"));
    out
}

/// The epochs of the OEM data lines, in order.
fn oem_epochs(oem_text: &str) -> Vec<String> {
    let mut inside = false;
    let mut out = Vec::new();
    for l in oem_text.lines() {
        if l.starts_with("META_STOP") {
            inside = true;
        } else if l.starts_with("META_START") || l.starts_with("COVARIANCE") {
            inside = false;
        } else if inside && !l.trim().is_empty() {
            out.push(l.split_whitespace().next().unwrap().to_string());
        }
    }
    out
}

// --- 1. UTC epochs near a leap second -------------------------------------------------

/// Every second from 23:59:00 to 00:01:00 around the 2015-06-30 and 2016-12-31 leap seconds
/// round-trips CSV -> OEM -> CSV exactly, 23:59:60 included: the OEM carries the input's
/// labels (the old code wrote every epoch of the last 36 or 37 s before the leap second one
/// second early and 23:59:60 as 23:59:59), the instants stay one SI second apart, and the
/// OEM written again is the same text.
#[test]
fn every_second_across_two_leap_seconds_round_trips_csv_oem_csv() {
    for (day, next) in [("2015-06-30", "2015-07-01"), ("2016-12-31", "2017-01-01")] {
        let labels = labels_across(day, next);
        let mut text = String::from("# frame: EME2000\n# center: EARTH\nepoch,x,y,z,vx,vy,vz\n");
        for (k, l) in labels.iter().enumerate() {
            let (r, v) = circular(7000.0, k as f64);
            text.push_str(&row(&format!("{l} UTC"), &r, &v));
        }
        let first = read_ok("leap.csv", &text).ephemerides;
        assert_eq!(first[0].len(), 122);
        assert_eq!(first[0].time_scale(), TimeScale::UTC);
        let oem_text = write_oem(&first);
        let expected: Vec<String> = labels.iter().map(|l| format!("{l}.000")).collect();
        assert_eq!(oem_epochs(&oem_text), expected, "OEM epochs\n{oem_text}");
        assert!(oem_text.contains(&format!("START_TIME = {day}T23:59:00.000")));
        assert!(oem_text.contains(&format!("STOP_TIME = {next}T00:01:00.000")));
        let from_oem = read_ok("leap.oem", &oem_text).ephemerides;
        let back = read_ok("back.csv", &write_csv(&from_oem)).ephemerides;
        let origin = first[0].origin;
        for (k, (a, b)) in [&first[0], &from_oem[0], &back[0]]
            .iter()
            .zip([&from_oem[0], &back[0], &first[0]])
            .enumerate()
        {
            assert_eq!(a.time_scale(), TimeScale::UTC, "pass {k}");
            assert_eq!(a.positions, b.positions, "pass {k}");
            for i in 0..a.len() {
                let ta = kappa::time::offset_ns(origin, a.epoch(i)).unwrap();
                let tb = kappa::time::offset_ns(origin, b.epoch(i)).unwrap();
                assert_eq!(ta, i as i64 * 1_000_000_000, "pass {k} sample {i}");
                assert_eq!(ta, tb, "pass {k} sample {i}");
            }
        }
        assert_eq!(write_oem(&back), oem_text, "OEM text is a fixed point");
    }
}

/// The reproduction through the binary: two rows ten seconds before the 2016 leap
/// second keep their labels in the OEM.
#[test]
fn convert_keeps_utc_labels_before_a_leap_second() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("l.csv"),
        "# frame: EME2000\n# center: EARTH\nepoch,x,y,z,vx,vy,vz\n\
         2016-12-31T23:59:50 UTC,7000,0,0,0,7.5,0\n\
         2016-12-31T23:59:51 UTC,7000,7.5,0,0,7.5,0\n",
    )
    .unwrap();
    let out = kappa(&["convert", "l.csv", "l.oem"], dir.path());
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let oem_text = std::fs::read_to_string(dir.path().join("l.oem")).unwrap();
    assert_eq!(
        oem_epochs(&oem_text),
        ["2016-12-31T23:59:50.000", "2016-12-31T23:59:51.000"]
    );
    assert!(oem_text.contains("START_TIME = 2016-12-31T23:59:50.000"));
    let out = kappa(&["inspect", "l.csv"], dir.path());
    let s = text(&out.stdout);
    assert!(
        s.contains("2016-12-31T23:59:50.000 UTC") && s.contains("2016-12-31T23:59:51.000 UTC"),
        "{s}"
    );
}

/// A first row at 23:59:60 UTC is accepted (the old code refused it, calling the row's UTC a
/// change of time scale from TAI), keeps the file in UTC, and is written as 23:59:60.
#[test]
fn first_row_inside_a_leap_second_is_accepted() {
    let mut text = String::from("# frame: EME2000\nepoch,x,y,z,vx,vy,vz\n");
    for (k, l) in [
        "2016-12-31T23:59:60.5",
        "2017-01-01T00:00:00.5",
        "2017-01-01T00:00:01.5",
    ]
    .iter()
    .enumerate()
    {
        let (r, v) = circular(7000.0, k as f64);
        text.push_str(&row(&format!("{l} UTC"), &r, &v));
    }
    let l = read_ok("first.csv", &text);
    let e = &l.ephemerides[0];
    assert_eq!(e.time_scale(), TimeScale::UTC);
    let step = e.offsets_ns[1] - e.offsets_ns[0];
    assert_eq!(
        step, 1_000_000_000,
        "one SI second from 23:59:60.5 to 00:00:00.5"
    );
    let oem_text = write_oem(&l.ephemerides);
    assert!(oem_text.contains("TIME_SYSTEM = UTC"), "{oem_text}");
    assert_eq!(
        oem_epochs(&oem_text),
        [
            "2016-12-31T23:59:60.500",
            "2017-01-01T00:00:00.500",
            "2017-01-01T00:00:01.500"
        ]
    );
    // Through CSV (a `t` column from `# epoch:`) and back to the same OEM.
    let back = read_ok("back.csv", &write_csv(&l.ephemerides)).ephemerides;
    assert_eq!(write_oem(&back), oem_text);
}

/// 23:59:60 on a day that has no leap second is refused, located (the old code read it as
/// the next midnight).
#[test]
fn leap_second_label_on_a_day_without_one_is_refused() {
    let e = input_error(read(
        "noleap.csv",
        "# frame: EME2000\nepoch,x,y,z\n2016-06-30T23:59:59 UTC,7000,0,0\n\
         2016-06-30T23:59:60 UTC,7000,1,0\n2016-07-01T00:00:01 UTC,7000,2,0\n",
    ));
    assert_eq!(e.kind, InputErrorKind::Malformed);
    assert_eq!(e.line, 4);
    assert_eq!(e.text, "2016-06-30T23:59:60 UTC");
}

// --- 2. RFC 4180 quoting ----------------------------------------------------------------

/// Names with a comma, quotes, `#` and edge spaces survive CSV write -> read, in the
/// `object` column (several objects) and in the `# object:` comment (one object).
#[test]
fn object_names_with_commas_and_quotes_round_trip() {
    let base = read_ok(
        "base.csv",
        "# epoch: 2024-03-01T00:00:00 UTC\n# frame: EME2000\nt,x,y,z\n0,7000,0,0\n10,7000,75,0\n",
    )
    .ephemerides
    .remove(0);
    let names = ["MGS, \"A\"", "#B", "  C  ", "\"D", "E,"];
    let many: Vec<Ephemeris> = names
        .iter()
        .map(|n| {
            let mut e = base.clone();
            e.object = n.to_string();
            e
        })
        .collect();
    let back = read_ok("many.csv", &write_csv(&many)).ephemerides;
    let got: Vec<&str> = back.iter().map(|e| e.object.as_str()).collect();
    assert_eq!(got, names);
    for e in &back {
        assert_eq!(e.len(), 2);
    }
    for n in names {
        let mut one = base.clone();
        one.object = n.to_string();
        let text = write_csv(std::slice::from_ref(&one));
        let back = read_ok("one.csv", &text).ephemerides;
        assert_eq!(back.len(), 1, "{text}");
        assert_eq!(back[0].object, n, "{text}");
    }
}

/// The reader takes RFC 4180 quoted fields: a quoted header name, quoted numbers, and a
/// quoted object with the delimiter and doubled quotes inside.
#[test]
fn reader_takes_rfc4180_quoted_fields() {
    let l = read_ok(
        "quoted.csv",
        "# epoch: 2024-03-01T00:00:00 UTC\n# frame: EME2000\n\
         \"t\",\"x\",y,z,object\n\
         \"0\",\"7000.5\",0,0,\"MGS, \"\"A\"\"\"\n\
         10,7000,75,0,  \"MGS, \"\"A\"\"\"  \n",
    );
    assert_eq!(l.ephemerides.len(), 1);
    let e = &l.ephemerides[0];
    assert_eq!(e.object, "MGS, \"A\"");
    assert_eq!(e.positions[0], Vector3::new(7000.5, 0.0, 0.0));
    assert_eq!(e.offsets_ns, [0, 10_000_000_000]);
}

/// A quoted field that does not close on its line is refused at that line, saying why (a
/// record is one line in kappa CSV).
#[test]
fn quoted_field_across_lines_is_refused_at_its_line() {
    let e = input_error(read(
        "multiline.csv",
        "# frame: EME2000\nt,x,y,z,object\n0,7000,0,0,A\n10,7000,75,0,\"B\nC\"\n",
    ));
    assert_eq!(e.kind, InputErrorKind::Malformed);
    assert_eq!(e.line, 4);
    assert!(e.expected.contains("closing quote"), "{e}");
}

/// A name with a line break cannot be written into a one-line CSV comment or field: the
/// writer refuses it rather than writing a file that reads back differently.
#[test]
fn object_name_with_a_line_break_is_refused_by_the_writer() {
    let mut e = read_ok(
        "base.csv",
        "# epoch: 2024-03-01T00:00:00 UTC\n# frame: EME2000\nt,x,y,z\n0,7000,0,0\n",
    )
    .ephemerides
    .remove(0);
    e.object = "A\nB".into();
    let mut out = Vec::new();
    let r = csv::write(&mut out, std::slice::from_ref(&e), Path::new("nl.csv"));
    let err = r.expect_err("a line break in a name is refused");
    assert!(err.to_string().contains("line break"), "{err}");
}

// --- 3. More than nine decimals -------------------------------------------------------

/// Epochs with more than nine decimals are rounded to the nanosecond, ties to even, and the
/// read warns once with the count and the first line (the old code refused them).
#[test]
fn epochs_with_many_decimals_are_rounded_and_reported() {
    let l = read_ok(
        "many.csv",
        "# frame: EME2000\nepoch,x,y,z\n\
         2024-03-01T00:00:00.0000000000 UTC,7000,0,0\n\
         2024-03-01T00:00:10.0000000005 UTC,7000,75,0\n\
         2024-03-01T00:00:20.0000000015 UTC,7000,150,0\n\
         2024-03-01T00:00:30.00000000049999 UTC,7000,225,0\n",
    );
    let e = &l.ephemerides[0];
    // 10.0000000005 s is a tie: to the even nanosecond, 0; 20.0000000015 s to 2 ns.
    assert_eq!(
        e.offsets_ns,
        [0, 10_000_000_000, 20_000_000_002, 30_000_000_000]
    );
    let w: Vec<&String> = l
        .warnings
        .iter()
        .filter(|w| w.contains("rounded"))
        .collect();
    assert_eq!(w.len(), 1, "{:?}", l.warnings);
    assert!(
        w[0].contains("3 epochs") && w[0].contains("first at line 4"),
        "{}",
        w[0]
    );
}

/// The same for a `t` column, and a `t` in days keeps the nanosecond (the old code kept nine
/// decimals of the unit: 86 us for days) and rounds ties to even.
#[test]
fn times_with_many_decimals_are_rounded_exactly_in_any_unit() {
    let l = read_ok(
        "t.csv",
        "# epoch: 2024-03-01T00:00:00 TAI\n# frame: EME2000\nt,x,y,z\n\
         0.0000000005,7000,0,0\n0.0000000015,7000,1,0\n",
    );
    assert_eq!(l.ephemerides[0].offsets_ns, [0, 2]);
    assert!(
        l.warnings.iter().any(|w| w.contains("2 epochs")),
        "{:?}",
        l.warnings
    );
    // 1/86400 d = 0.0000115740740740... d: one second to the nanosecond.
    let l = read_ok(
        "td.csv",
        "# epoch: 2024-03-01T00:00:00 TAI\n# frame: EME2000\nt_d,x,y,z\n\
         0,7000,0,0\n0.0000115740740741,7000,1,0\n",
    );
    assert_eq!(l.ephemerides[0].offsets_ns, [0, 1_000_000_000]);
}

// --- 4. Frames and centres ------------------------------------------------------------

/// A frame option that disagrees with the file's `# frame:` is refused at the declaration,
/// naming both (the old code let `--frame ITRF` silently turn an EME2000 file Earth-fixed).
#[test]
fn frame_option_disagreeing_with_the_file_is_refused() {
    let text = "# epoch: 2024-03-01T00:00:00 UTC\n# frame: EME2000\nt,x,y,z\n0,7000,0,0\n";
    let opts = ReadOptions {
        frame: Some("ITRF".into()),
        ..ReadOptions::default()
    };
    let e = input_error(read_bytes(Path::new("f.csv"), text.as_bytes(), &opts));
    assert_eq!(e.kind, InputErrorKind::Mixed);
    assert_eq!(e.line, 2);
    assert_eq!(e.text, "EME2000");
    assert!(e.expected.contains("ITRF"), "{e}");
    // The same name (any case) is no disagreement; a file without a declaration takes it.
    let same = ReadOptions {
        frame: Some("eme2000".into()),
        ..ReadOptions::default()
    };
    let l = read_bytes(Path::new("f.csv"), text.as_bytes(), &same).unwrap();
    assert_eq!(l.ephemerides[0].frame.name, "EME2000");
    let bare = "# epoch: 2024-03-01T00:00:00 UTC\nt,x,y,z\n0,7000,0,0\n";
    let l = read_bytes(Path::new("f.csv"), bare.as_bytes(), &opts).unwrap();
    assert_eq!(l.ephemerides[0].frame.name, "ITRF");
    assert_eq!(
        l.ephemerides[0].frame.kind,
        kappa::ephemeris::FrameKind::EarthFixed
    );
}

/// The same for the centre option against `# center:`.
#[test]
fn center_option_disagreeing_with_the_file_is_refused() {
    let text =
        "# epoch: 2024-03-01T00:00:00 UTC\n# frame: EME2000\n# center: MOON\nt,x,y,z\n0,7000,0,0\n";
    let opts = ReadOptions {
        center: Some("EARTH".into()),
        ..ReadOptions::default()
    };
    let e = input_error(read_bytes(Path::new("c.csv"), text.as_bytes(), &opts));
    assert_eq!(e.kind, InputErrorKind::Mixed);
    assert_eq!(e.line, 3);
    assert_eq!(e.text, "MOON");
}

/// A `frame` column that disagrees with `# frame:` is refused at the first row.
#[test]
fn frame_column_disagreeing_with_the_comment_is_refused() {
    let e = input_error(read(
        "fc.csv",
        "# frame: EME2000\nt,x,y,z,frame\n0,7000,0,0,ITRF\n",
    ));
    assert_eq!(e.kind, InputErrorKind::Mixed);
    assert_eq!(e.line, 3);
    assert_eq!(e.text, "ITRF");
}

/// TEME is refused as unsupported, with the advice, rather than read as inertial.
#[test]
fn teme_is_refused() {
    let e = input_error(read(
        "teme.csv",
        "# epoch: 2024-03-01T00:00:00 UTC\n# frame: TEME\nt,x,y,z\n0,7000,0,0\n",
    ));
    assert_eq!(e.kind, InputErrorKind::Unsupported);
    assert_eq!(e.line, 2);
    assert_eq!(e.text, "TEME");
    assert!(
        e.to_string().contains(
            "kappa has no TEME to GCRF rotation: convert the states to GCRF or EME2000 first"
        ),
        "{e}"
    );
}

/// A frame name kappa does not know is refused, in a comment or a column, naming the line,
/// the text and the names kappa understands (the old code classified it `unknown` and
/// treated it as inertial).
#[test]
fn unknown_frame_names_are_refused_with_the_known_ones() {
    let e = input_error(read(
        "u.csv",
        "# epoch: 2024-03-01T00:00:00 UTC\n# frame: MARSIAU\nt,x,y,z\n0,7000,0,0\n",
    ));
    assert_eq!((e.line, e.text.as_str()), (2, "MARSIAU"));
    assert!(
        e.expected.contains("EME2000") && e.expected.contains("ITRF"),
        "{e}"
    );
    let e = input_error(read("u.csv", "t,x,y,z,frame\n0,7000,0,0,TOD\n"));
    assert_eq!((e.line, e.text.as_str()), (2, "TOD"));
    assert!(e.to_string().contains("column 5 (frame)"), "{e}");
    let opts = ReadOptions {
        frame: Some("GALACTIC".into()),
        ..ReadOptions::default()
    };
    let r = read_bytes(Path::new("u.csv"), b"t,x,y,z\n0,7000,0,0\n", &opts);
    assert_eq!(input_error(r).text, "GALACTIC");
}

// --- 5. Velocity units ----------------------------------------------------------------

fn leo_csv(n: usize, step_s: f64, velocity_factor: f64, noise_km: f64, seed: u64) -> String {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, noise_km.max(f64::MIN_POSITIVE)).unwrap();
    let mut text =
        String::from("# epoch: 2024-03-01T00:00:00 UTC\n# frame: EME2000\nt,x,y,z,vx,vy,vz\n");
    for k in 0..n {
        let t = k as f64 * step_s;
        let (mut r, v) = circular(7078.0, t);
        if noise_km > 0.0 {
            r += Vector3::new(
                noise.sample(&mut rng),
                noise.sample(&mut rng),
                noise.sample(&mut rng),
            );
        }
        let v = v * velocity_factor;
        text.push_str(&row(&format!("{t}"), &r, &v));
    }
    text
}

/// Velocities in m/s under a km/s header are refused at the first sample checked (line 5:
/// the second row), with the factor (the old code read them and every fit sample became an
/// outlier).
#[test]
fn velocities_in_m_s_under_a_km_s_header_are_refused() {
    let e = input_error(read("ms.csv", &leo_csv(200, 10.0, 1000.0, 0.0, 1)));
    assert_eq!(e.kind, InputErrorKind::AmbiguousUnits);
    assert_eq!(e.line, 5);
    assert!(e.to_string().contains("1000"), "{e}");
    // The same file with the unit named in the header is read.
    let named = leo_csv(200, 10.0, 1000.0, 0.0, 1).replace("vx,vy,vz", "vx_m_s,vy_m_s,vz_m_s");
    read_ok("named.csv", &named);
}

/// The check runs for OEM too.
#[test]
fn oem_velocities_in_the_wrong_unit_are_refused() {
    let good = read_ok("good.csv", &leo_csv(50, 60.0, 1.0, 0.0, 1)).ephemerides;
    let mut bad = good.clone();
    for v in bad[0].velocities.as_mut().unwrap() {
        *v *= 1000.0;
    }
    let e = input_error(read("bad.oem", &write_oem(&bad)));
    assert_eq!(e.kind, InputErrorKind::AmbiguousUnits);
    read_ok("good.oem", &write_oem(&good));
}

/// Correct velocities with noisy positions pass: 1 m noise at 10 s steps (chords of 75 km
/// turn by 0.011 rad; the noise adds ~2e-5 rad and ~1e-5 relative to the difference, far
/// inside the check's factor of 2), and at 1 s steps (noise ~1e-4 relative). A slow object
/// whose position differences are all noise (a stationary point with zero velocities)
/// decides nothing and passes.
#[test]
fn noisy_positions_do_not_trigger_the_velocity_check() {
    for (step, seed) in [(10.0, 7), (1.0, 8)] {
        read_ok("noisy.csv", &leo_csv(2000, step, 1.0, 1e-3, seed));
        // The check does decide on such data: the same file in m/s is refused.
        let e = input_error(read("noisy.csv", &leo_csv(2000, step, 1000.0, 1e-3, seed)));
        assert_eq!(e.kind, InputErrorKind::AmbiguousUnits);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let noise = Normal::new(0.0, 1e-3).unwrap();
    let mut text =
        String::from("# epoch: 2024-03-01T00:00:00 UTC\n# frame: ITRF\nt,x,y,z,vx,vy,vz\n");
    for k in 0..500 {
        let r = Vector3::new(6378.0, 0.0, 0.0)
            + Vector3::new(
                noise.sample(&mut rng),
                noise.sample(&mut rng),
                noise.sample(&mut rng),
            );
        text.push_str(&row(&format!("{}", k * 10), &r, &Vector3::zeros()));
    }
    read_ok("station.csv", &text);
}

// --- 6. Gap factor --------------------------------------------------------------------

/// `--gap-factor nan`, `-1` and `0.5` are refused (the old code accepted them and found no
/// gaps, or made half the steps gaps); 1 and 10 work.
#[test]
fn gap_factor_must_be_finite_and_at_least_one() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("g.csv"),
        "# epoch: 2024-03-01T00:00:00 UTC\n# frame: EME2000\nt,x,y,z\n\
         0,7000,0,0\n10,7000,75,0\n20,7000,150,0\n1000,7000,225,0\n",
    )
    .unwrap();
    for bad in ["nan", "-1", "0.5", "inf"] {
        let out = kappa(
            &["inspect", "g.csv", &format!("--gap-factor={bad}")],
            dir.path(),
        );
        assert_eq!(out.status.code(), Some(2), "{bad}: {}", text(&out.stdout));
        assert!(
            text(&out.stderr).contains("--gap-factor"),
            "{}",
            text(&out.stderr)
        );
    }
    for good in ["1", "10"] {
        let out = kappa(
            &["inspect", "g.csv", &format!("--gap-factor={good}")],
            dir.path(),
        );
        assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    }
}

// --- 7. Line length -------------------------------------------------------------------

/// A line longer than 64 KiB is refused with its number, in the data and before the header,
/// and a stream of bytes without a line break stops at the first line.
#[test]
fn overlong_lines_are_refused_with_their_number() {
    let long = format!("10{},7000,1,0\n", " ".repeat(70_000));
    let text = format!("# frame: EME2000\nt,x,y,z\n0,7000,0,0\n{long}");
    let e = input_error(read("long.csv", &text));
    assert_eq!(e.line, 4);
    assert!(e.expected.contains("65536"), "{e}");
    let e = input_error(read(
        "zeros.csv",
        &format!("t,x,y,z\n{}", "0".repeat(1 << 20)),
    ));
    assert_eq!(e.line, 2);
    assert!(e.expected.contains("65536"), "{e}");
    let opts = ReadOptions {
        format: Some(ephemeris::Format::Csv),
        ..ReadOptions::default()
    };
    let zeros = vec![0u8; 1 << 20];
    let e = input_error(read_bytes(Path::new("/dev/zero"), &zeros, &opts));
    assert_eq!(e.line, 1);
    assert!(e.expected.contains("65536"), "{e}");
}

/// A sanity check of the helpers above: the orbit is circular to rounding.
#[test]
fn circular_orbit_helper_is_circular() {
    let (r, v) = circular(7000.0, 1234.5);
    common::assert_close("radius", 7000.0, r.norm(), Tolerance::new(1e-9, 0.0));
    // |v| = sqrt(mu / r); f64 rounding only.
    common::assert_close(
        "speed",
        (MU_KM3_S2 / 7000.0).sqrt(),
        v.norm(),
        Tolerance::new(0.0, 1e-14),
    );
    let _ = Epoch::from_gregorian(2024, 1, 1, 0, 0, 0, 0, TimeScale::UTC);
}

/// Without EOP, UT1 is taken as UTC, so UT1-TAI is -(TAI-UTC): -36 s ten seconds before the
/// 2016 leap second (hifitime's leap-second count, which the old code used, is already 37
/// there, turning the Earth by one second too many: 0.5 km at a LEO radius).
#[test]
fn no_eop_ut1_is_utc_right_up_to_a_leap_second() {
    let before = kappa::time::parse_epoch_with_scale("2016-12-31T23:59:50 UTC").unwrap();
    let after = kappa::time::parse_epoch_with_scale("2017-01-01T00:00:10 UTC").unwrap();
    for (epoch, tai_minus_utc) in [(before, 36.0), (after, 37.0)] {
        let v = kappa::frames::EarthRotation::no_eop_values(epoch);
        assert_eq!(v.ut1_minus_tai_s, -tai_minus_utc, "{epoch}");
    }
}

/// A step longer than an i64 of nanoseconds (t from -9e9 s to +9e9 s) gives step
/// statistics and a velocity check instead of an overflow (a panic in debug builds, a
/// wrapped step in release).
#[test]
fn a_time_span_beyond_i64_nanoseconds_does_not_overflow() {
    let l = read_ok(
        "span.csv",
        "# epoch: 2024-03-01T00:00:00 TAI\n# frame: EME2000\nt,x,y,z,vx,vy,vz\n\
         -9e9,7000,0,0,0,7.5,0\n9e9,0,7000,0,-7.5,0,0\n9.2e9,-7000,0,0,0,-7.5,0\n",
    );
    let st = l.ephemerides[0].step_stats().unwrap();
    // Steps of 1.8e10 s and 2e8 s; as f64 from exact i128 differences.
    assert_eq!((st.min_s, st.max_s), (2e8, 1.8e10));
}
