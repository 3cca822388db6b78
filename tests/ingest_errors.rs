//! One test per class of bad input: each asserts the class, the 1-based line, the column,
//! and that the message names the file, line, column and offending text.

use std::path::Path;

use kappa::ephemeris::IngestError;
use kappa::ephemeris::{Format, ReadOptions, read_bytes};
use kappa::input::{Column, InputError, InputErrorKind};

fn fails(name: &str, content: &str, options: &ReadOptions) -> InputError {
    match read_bytes(Path::new(name), content.as_bytes(), options) {
        Ok(l) => panic!(
            "{name} should fail, read {} ephemerides",
            l.ephemerides.len()
        ),
        Err(IngestError::Input(e)) => *e,
        Err(other) => panic!("{name}: expected a located input error, got {other}"),
    }
}

fn csv_fails(content: &str) -> InputError {
    fails("bad.csv", content, &ReadOptions::default())
}

/// Checks kind, line, column and that the message carries them.
#[track_caller]
fn check(e: &InputError, kind: InputErrorKind, line: usize, column: Option<&str>, text: &str) {
    let msg = e.to_string();
    assert_eq!(e.kind, kind, "{msg}");
    assert_eq!(e.line, line, "{msg}");
    assert!(
        msg.contains(&format!("{}:{line}", e.path.display())),
        "message names file and line: {msg}"
    );
    if let Some(c) = column {
        let col = e.column.as_ref().map(|c| c.to_string()).unwrap_or_default();
        assert!(col.contains(c), "column `{c}` expected in `{col}` ({msg})");
        assert!(msg.contains(c), "message names the column: {msg}");
    }
    assert!(msg.contains(text), "message quotes `{text}`: {msg}");
    assert!(
        msg.contains("expected"),
        "message says what was expected: {msg}"
    );
}

const HEAD: &str = "# epoch: 2024-03-01T00:00:00 UTC\n# frame: EME2000\n";

#[test]
fn missing_column() {
    let e = csv_fails(&format!("{HEAD}t,x,y\n0,7000,0\n"));
    check(&e, InputErrorKind::MissingColumn, 3, None, "t,x,y");
    assert!(e.expected.contains("missing: z"));
    let e = csv_fails(&format!("{HEAD}x,y,z\n7000,0,0\n"));
    check(&e, InputErrorKind::MissingColumn, 3, None, "x,y,z");
    let e = csv_fails("0,7000,0,0\n10,7000,1,0\n");
    check(&e, InputErrorKind::MissingColumn, 1, None, "0,7000,0,0");
    assert!(e.expected.contains("header row"));
}

#[test]
fn missing_oem_keyword() {
    let oem = "CCSDS_OEM_VERS = 2.0\nCREATION_DATE = 2024-01-01T00:00:00\nORIGINATOR = me\nMETA_START\nOBJECT_NAME = SAT\nOBJECT_ID = 1\nCENTER_NAME = EARTH\nTIME_SYSTEM = UTC\nSTART_TIME = 2024-01-01T00:00:00\nSTOP_TIME = 2024-01-01T00:01:00\nMETA_STOP\n2024-01-01T00:00:00 7000 0 0 0 7.5 0\n";
    let e = fails("bad.oem", oem, &ReadOptions::default());
    check(&e, InputErrorKind::MissingColumn, 4, None, "META_START");
    assert!(e.expected.contains("REF_FRAME"));
}

#[test]
fn unknown_column() {
    let e = csv_fails(&format!("{HEAD}t,x,y,z,speed\n0,7000,0,0,7.5\n"));
    check(
        &e,
        InputErrorKind::UnknownColumn,
        3,
        Some("column 5 (speed)"),
        "speed",
    );
    let e = csv_fails(&format!("{HEAD}t,x_ft,y,z\n0,7000,0,0\n"));
    check(
        &e,
        InputErrorKind::UnknownColumn,
        3,
        Some("column 2 (x_ft)"),
        "x_ft",
    );
}

#[test]
fn non_numeric_value() {
    let e = csv_fails(&format!("{HEAD}t,x,y,z\n0,7000,0,0\n10,7000,abc,0\n"));
    check(
        &e,
        InputErrorKind::Malformed,
        5,
        Some("column 3 (y)"),
        "abc",
    );
    let e = csv_fails(&format!("{HEAD}t,x,y,z\n0,7000,0,0\n1O,7000,1,0\n"));
    check(&e, InputErrorKind::Malformed, 5, Some("column 1 (t)"), "1O");
}

#[test]
fn non_numeric_sp3() {
    let sp3 = sp3_text().replace("PG01  21763.265041", "PG01  21763.2x5041");
    let e = fails("bad.sp3", &sp3, &ReadOptions::default());
    check(
        &e,
        InputErrorKind::Malformed,
        24,
        Some("columns 5-18 (position x)"),
        "21763.2x5041",
    );
}

#[test]
fn nan_and_infinity() {
    let e = csv_fails(&format!("{HEAD}t,x,y,z\n0,7000,0,0\n10,NaN,1,0\n"));
    check(
        &e,
        InputErrorKind::NonFinite,
        5,
        Some("column 2 (x)"),
        "NaN",
    );
    let e = csv_fails(&format!("{HEAD}t,x,y,z\n0,7000,0,inf\n"));
    check(
        &e,
        InputErrorKind::NonFinite,
        4,
        Some("column 4 (z)"),
        "inf",
    );
    let e = csv_fails(&format!("{HEAD}t,x,y,z\nnan,7000,0,0\n"));
    check(
        &e,
        InputErrorKind::NonFinite,
        4,
        Some("column 1 (t)"),
        "nan",
    );
}

#[test]
fn empty_file() {
    for content in ["", "   \n\n", "# just a comment\n"] {
        let e = match read_bytes(
            Path::new("empty.csv"),
            content.as_bytes(),
            &ReadOptions::default(),
        ) {
            Err(IngestError::Input(e)) => e,
            other => panic!("expected an empty-file error, got {other:?}"),
        };
        assert_eq!(e.kind, InputErrorKind::Empty, "{e}");
        assert!(e.to_string().starts_with("empty.csv"), "{e}");
    }
    let e = csv_fails(&format!("{HEAD}t,x,y,z\n"));
    check(&e, InputErrorKind::Empty, 3, None, "t,x,y,z");
    // Only comments after an epoch-column header (a fuzzer find: the single-pass row reader
    // once took the comment for a row and had no epoch origin for it).
    let e = csv_fails("epoch,x,y,z,frame\n#\0");
    check(&e, InputErrorKind::Empty, 1, None, "epoch,x,y,z,frame");
}

#[test]
fn fewer_samples_than_needed() {
    let l = read_bytes(
        Path::new("short.csv"),
        format!("{HEAD}t,x,y,z\n0,7000,0,0\n10,7000,1,0\n").as_bytes(),
        &ReadOptions::default(),
    )
    .unwrap();
    let err = l.ephemerides[0]
        .require_samples(10, "the smoothing fit")
        .unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("short.csv") && msg.contains("2 samples") && msg.contains("at least 10"),
        "{msg}"
    );
}

#[test]
fn non_monotonic_epochs_and_sort() {
    let text = format!("{HEAD}t,x,y,z\n0,7000,0,0\n20,7000,2,0\n10,7000,1,0\n");
    let e = csv_fails(&text);
    check(
        &e,
        InputErrorKind::NonMonotonic,
        6,
        Some("column 1 (t)"),
        "2024-03-01T00:00:10",
    );
    assert!(e.hint.as_deref().unwrap().contains("--sort"));
    let opts = ReadOptions {
        sort: true,
        ..Default::default()
    };
    let l = read_bytes(Path::new("bad.csv"), text.as_bytes(), &opts).unwrap();
    assert_eq!(
        l.ephemerides[0].offsets_ns,
        vec![0, 10_000_000_000, 20_000_000_000]
    );
    assert!(
        l.warnings.iter().any(|w| w.contains("sorted by epoch")),
        "{:?}",
        l.warnings
    );
}

#[test]
fn duplicate_epochs_and_dedupe() {
    let text = format!("{HEAD}t,x,y,z\n0,7000,0,0\n10,7000,1,0\n10,7000,1.001,0\n20,7000,2,0\n");
    let e = csv_fails(&text);
    check(
        &e,
        InputErrorKind::DuplicateEpoch,
        6,
        Some("column 1 (t)"),
        "2024-03-01T00:00:10",
    );
    let opts = ReadOptions {
        dedupe: true,
        ..Default::default()
    };
    let l = read_bytes(Path::new("bad.csv"), text.as_bytes(), &opts).unwrap();
    let eph = &l.ephemerides[0];
    assert_eq!(eph.len(), 3);
    assert_eq!(
        eph.positions[1].y, 1.0,
        "the first sample at the epoch is kept"
    );
    assert!(
        l.warnings.iter().any(|w| w.contains("dropped 1 samples")),
        "{:?}",
        l.warnings
    );
}

#[test]
fn mixed_time_scales_and_frames() {
    let e = csv_fails(
        "epoch,x,y,z\n2024-03-01T00:00:00 UTC,7000,0,0\n2024-03-01T00:00:10 TAI,7000,1,0\n",
    );
    check(
        &e,
        InputErrorKind::Mixed,
        3,
        Some("column 1 (epoch)"),
        "2024-03-01T00:00:10 TAI",
    );
    let e = csv_fails("t,frame,x,y,z\n0,EME2000,7000,0,0\n10,ITRF,7000,1,0\n");
    check(
        &e,
        InputErrorKind::Mixed,
        3,
        Some("column 2 (frame)"),
        "ITRF",
    );
}

#[test]
fn implausible_radius_points_to_the_unit_suffix() {
    // Metres in a column read as km.
    let e = csv_fails(&format!("{HEAD}t,x,y,z\n0,7000000,0,0\n"));
    check(
        &e,
        InputErrorKind::ImplausibleRadius,
        4,
        None,
        "|r| = 7.000000e6 km",
    );
    assert!(e.hint.as_deref().unwrap().contains("x_m"), "{e}");
    // Too small to be a position about Earth's centre in km.
    let e = csv_fails(&format!("{HEAD}t,x,y,z\n0,7.0,0,0\n"));
    check(
        &e,
        InputErrorKind::ImplausibleRadius,
        4,
        None,
        "|r| = 7.000000 km",
    );
    assert!(e.hint.as_deref().unwrap().contains("unit"), "{e}");
    // The same numbers in a declared relative frame are fine.
    let ok = read_bytes(
        Path::new("hill.csv"),
        b"# frame: HILL\nt,x,y,z\n0,7.0,0,0\n",
        &ReadOptions::default(),
    );
    assert!(ok.is_ok());
}

#[test]
fn truncated_files() {
    let e = csv_fails(&format!("{HEAD}t,x,y,z\n0,7000,0,0\n10,7000,1"));
    check(&e, InputErrorKind::Truncated, 5, None, "10,7000,1");
    let sp3 = sp3_text();
    let cut = &sp3[..sp3.find("EOF").unwrap()];
    let e = fails("cut.sp3", cut, &ReadOptions::default());
    assert_eq!(e.kind, InputErrorKind::Truncated, "{e}");
    assert!(e.to_string().contains("EOF"), "{e}");
    let xml = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/real/sample10.oem"),
    )
    .expect("../shared/data/real/sample10.oem is needed by this test");
    let cut = &xml[..xml.len() / 2];
    let e = fails("cut.xml", cut, &ReadOptions::default());
    assert_eq!(e.kind, InputErrorKind::Truncated, "{e}");
    let kvn = "CCSDS_OEM_VERS = 2.0\nMETA_START\nOBJECT_NAME = SAT\n";
    let e = fails("cut.oem", kvn, &ReadOptions::default());
    assert_eq!(e.kind, InputErrorKind::Truncated, "{e}");
    assert!(e.to_string().contains("META_STOP"), "{e}");
}

#[test]
fn too_many_and_too_few_fields() {
    let e = csv_fails(&format!("{HEAD}t,x,y,z\n0,7000,0,0\n10,7000,1,0,5\n"));
    check(&e, InputErrorKind::FieldCount, 5, None, "10,7000,1,0,5");
    assert!(e.expected.contains("4 fields") && e.expected.contains("found 5"));
    let e = csv_fails(&format!("{HEAD}t,x,y,z\n0,7000,0\n10,7000,1,0\n"));
    check(&e, InputErrorKind::FieldCount, 4, None, "0,7000,0");
    let oem = good_oem().replace("7000 0 0 0 7.5 0\n2024", "7000 0 0 0 7.5\n2024");
    let e = fails("bad.oem", &oem, &ReadOptions::default());
    check(
        &e,
        InputErrorKind::FieldCount,
        12,
        None,
        "2024-01-01T00:00:00 7000 0 0 0 7.5",
    );
}

#[test]
fn unsupported_time_system_and_version() {
    let oem = good_oem().replace("TIME_SYSTEM = UTC", "TIME_SYSTEM = MET");
    let e = fails("bad.oem", &oem, &ReadOptions::default());
    check(
        &e,
        InputErrorKind::Unsupported,
        8,
        Some("TIME_SYSTEM"),
        "MET",
    );
    let oem = good_oem().replace("CCSDS_OEM_VERS = 2.0", "CCSDS_OEM_VERS = 9.9");
    let e = fails("bad.oem", &oem, &ReadOptions::default());
    check(
        &e,
        InputErrorKind::Unsupported,
        1,
        Some("CCSDS_OEM_VERS"),
        "9.9",
    );
}

#[test]
fn bad_epoch_text() {
    let oem = good_oem().replace("2024-01-01T00:01:00 7000", "2024-01-01T00:61:00 7000");
    let e = fails("bad.oem", &oem, &ReadOptions::default());
    check(
        &e,
        InputErrorKind::Malformed,
        13,
        Some("EPOCH"),
        "2024-01-01T00:61:00",
    );
    let e =
        csv_fails("epoch,x,y,z\n2024-03-01T00:00:00 UTC,7000,0,0\n2024-03-01 00:00:10,7000,1,0\n");
    check(
        &e,
        InputErrorKind::Malformed,
        3,
        Some("column 1 (epoch)"),
        "2024-03-01 00:00:10",
    );
}

#[test]
fn xml_errors_are_located() {
    let xml = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/real/sample10.oem"),
    )
    .expect("../shared/data/real/sample10.oem is needed by this test");
    let bad = xml.replacen("<Y>-280.0</Y>", "<Y>-28o.0</Y>", 1);
    let e = fails("bad.xml", &bad, &ReadOptions::default());
    assert_eq!(e.kind, InputErrorKind::Malformed);
    assert_eq!(e.line, 30, "{e}");
    assert!(
        matches!(&e.column, Some(Column::At { name, .. }) if name == "<Y>"),
        "{e}"
    );
    assert!(e.to_string().contains("-28o.0"));
}

#[test]
fn sp3_velocity_units_default_to_the_standard_and_can_be_forced() {
    // A single epoch cannot say which unit velocities are in: the SP3 standard's dm/s is
    // assumed, without a warning (issue 16: it used to be refused as "ambiguous units").
    let one = "#cV2018 12 24 21 56  0.00000000       1 ORBIT ITRF  FIT CNES\n## 2033 165360.00000000    60.00000000 58476 0.9138888888889\n+    1   L74  0  0  0  0  0  0  0  0  0  0  0  0  0  0  0  0\n%c L  cc TAI ccc cccc cccc cccc cccc ccccc ccccc ccccc ccccc\n*  2018 12 24 21 56  0.00000000\nPL74  -4380.408826    769.413868  -5647.173482 999999.999999\nVL74  59518.998110  11168.857706 -44673.836982 999999.999999\nEOF\n";
    let raw = nalgebra::Vector3::new(59518.998110, 11168.857706, -44673.836982);
    let l = read_bytes(
        Path::new("one.sp3"),
        one.as_bytes(),
        &ReadOptions::default(),
    )
    .unwrap();
    assert_eq!(l.ephemerides[0].velocities.as_ref().unwrap()[0], raw * 1e-4);
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);
    let opts = ReadOptions {
        velocity_units: Some(kappa::ephemeris::VelocityUnits::MPerS),
        ..Default::default()
    };
    let l = read_bytes(Path::new("one.sp3"), one.as_bytes(), &opts).unwrap();
    assert_eq!(l.ephemerides[0].velocities.as_ref().unwrap()[0], raw * 1e-3);
}

#[test]
fn sp3_missing_positions_are_not_the_origin() {
    let sp3 = sp3_text().replace(
        "PG02 -11581.422746 -21183.154731  11907.458511",
        "PG02      0.000000      0.000000      0.000000",
    );
    let l = read_bytes(
        Path::new("gap.sp3"),
        sp3.as_bytes(),
        &ReadOptions::default(),
    )
    .unwrap();
    let g02 = l.ephemerides.iter().find(|e| e.object == "G02").unwrap();
    assert_eq!(g02.len(), 1, "the 0.000000 record is dropped");
    assert!(g02.positions.iter().all(|r| r.norm() > 20_000.0));
    assert!(
        l.warnings
            .iter()
            .any(|w| w.contains("G02") && w.contains("skipped")),
        "{:?}",
        l.warnings
    );
}

#[test]
fn format_is_detected_from_content_not_extension() {
    let l = read_bytes(
        Path::new("looks_like.csv"),
        sp3_text().as_bytes(),
        &ReadOptions::default(),
    )
    .unwrap();
    assert_eq!(l.format, Format::Sp3);
    let l = read_bytes(
        Path::new("looks_like.sp3"),
        good_oem().as_bytes(),
        &ReadOptions::default(),
    )
    .unwrap();
    assert_eq!(l.format, Format::OemKvn);
    // Forcing a wrong format gives that format's error, located.
    let opts = ReadOptions {
        format: Some(Format::Csv),
        ..Default::default()
    };
    let e = fails("forced.csv", &good_oem(), &opts);
    assert_eq!(e.line, 1, "{e}");
}

fn good_oem() -> String {
    "CCSDS_OEM_VERS = 2.0\nCREATION_DATE = 2024-01-01T00:00:00\nORIGINATOR = me\nMETA_START\nOBJECT_NAME = SAT\nOBJECT_ID = 1\nCENTER_NAME = EARTH\nTIME_SYSTEM = UTC\nREF_FRAME = EME2000\nSTART_TIME = 2024-01-01T00:00:00\nMETA_STOP\n2024-01-01T00:00:00 7000 0 0 0 7.5 0\n2024-01-01T00:01:00 7000 450 0 0 7.5 0\n".to_string()
}

/// Two epochs of a 3-satellite SP3-c (from the CODE file's first records).
fn sp3_text() -> String {
    let mut s = String::new();
    s.push_str("#cP2018  5  6  0  0  0.00000000       2 d+D   IGS14 FIT AIUB\n");
    s.push_str("## 2000      0.00000000   300.00000000 58244 0.0000000000000\n");
    s.push_str("+    3   G01G02G03  0  0  0  0  0  0  0  0  0  0  0  0  0  0\n");
    for _ in 0..4 {
        s.push_str("+          0  0  0  0  0  0  0  0  0  0  0  0  0  0  0  0  0\n");
    }
    for _ in 0..5 {
        s.push_str("++         5  5  5  0  0  0  0  0  0  0  0  0  0  0  0  0  0\n");
    }
    s.push_str("%c M  cc GPS ccc cccc cccc cccc cccc ccccc ccccc ccccc ccccc\n");
    s.push_str("%c cc cc ccc ccc cccc cccc cccc cccc ccccc ccccc ccccc ccccc\n");
    s.push_str("%f  1.2500000  1.025000000  0.00000000000  0.000000000000000\n");
    s.push_str("%f  0.0000000  0.000000000  0.00000000000  0.000000000000000\n");
    s.push_str("%i    0    0    0    0      0      0      0      0         0\n");
    s.push_str("%i    0    0    0    0      0      0      0      0         0\n");
    s.push_str("/* CODE MGEX orbits and clocks\n");
    s.push_str("/* of DOY 18126\n");
    s.push_str("/*\n");
    s.push_str("/* PCV:IGS14      OL/AL:FES2004  NONE     YN ORB:CoN CLK:CoN\n");
    s.push_str("*  2018  5  6  0  0  0.00000000\n");
    s.push_str("PG01  21763.265041  12282.864667   9287.201390    -45.650396\n");
    s.push_str("PG02 -11581.422746 -21183.154731  11907.458511    124.022071\n");
    s.push_str("PG03  14326.680787   5304.600464  21712.550035     64.709248\n");
    s.push_str("*  2018  5  6  0  5  0.00000000\n");
    s.push_str("PG01  21518.906066  12113.983939   9969.474069    -45.651167\n");
    s.push_str("PG02 -11402.963098 -20931.212014  12503.584937    124.023232\n");
    s.push_str("PG03  14155.126779   5571.233880  21759.870364     64.709865\n");
    s.push_str("EOF\n");
    s
}
