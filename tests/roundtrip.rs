//! Read -> write -> read round trips, exact at the written precision, for CSV and OEM KVN
//! (property tests over random ephemerides), and on the real files.

mod common;

use std::path::Path;

use hifitime::{Epoch, TimeScale};
use kappa::ephemeris::{
    self, Covariance, Ephemeris, Format, Frame, ReadOptions, Source, csv, oem, read_bytes,
};
use nalgebra::{Matrix6, Vector3};
use proptest::prelude::*;

fn write_csv(e: &[Ephemeris]) -> Vec<u8> {
    let mut out = Vec::new();
    csv::write(&mut out, e, Path::new("mem.csv")).unwrap();
    out
}

fn write_oem(e: &[Ephemeris]) -> Vec<u8> {
    let mut out = Vec::new();
    oem::write(&mut out, e, Path::new("mem.oem"), "2026-01-01T00:00:00").unwrap();
    out
}

fn reread(bytes: &[u8], name: &str) -> Vec<Ephemeris> {
    read_bytes(Path::new(name), bytes, &ReadOptions::default())
        .unwrap_or_else(|e| panic!("{e}\n{}", String::from_utf8_lossy(bytes)))
        .ephemerides
}

/// Same absolute epochs, states, identity; exact.
fn same(a: &Ephemeris, b: &Ephemeris) -> Result<(), TestCaseError> {
    prop_assert_eq!(&a.object, &b.object);
    prop_assert_eq!(&a.frame.name, &b.frame.name);
    prop_assert_eq!(&a.center, &b.center);
    prop_assert_eq!(a.time_scale(), b.time_scale());
    prop_assert_eq!(a.len(), b.len());
    for i in 0..a.len() {
        // Absolute epochs compared as elapsed TAI nanoseconds from a's origin.
        let ta = kappa::time::offset_ns(a.origin, a.epoch(i));
        let tb = kappa::time::offset_ns(a.origin, b.epoch(i));
        prop_assert_eq!(ta, tb, "epoch {}: {} vs {}", i, a.epoch(i), b.epoch(i));
    }
    prop_assert_eq!(&a.positions, &b.positions);
    prop_assert_eq!(&a.velocities, &b.velocities);
    prop_assert_eq!(&a.accelerations, &b.accelerations);
    Ok(())
}

fn scale_strategy() -> impl Strategy<Value = TimeScale> {
    prop_oneof![
        Just(TimeScale::UTC),
        Just(TimeScale::TAI),
        Just(TimeScale::TT),
        Just(TimeScale::GPST),
        Just(TimeScale::TDB)
    ]
}

/// A coordinate of an Earth orbit (|component| up to 1e5 km) with full-precision digits.
fn coord() -> impl Strategy<Value = f64> {
    (-1.0e5f64..1.0e5).prop_map(|x| if x.abs() < 1e-300 { 1.0 } else { x })
}

prop_compose! {
    fn ephemeris_strategy(with_vel: bool)(
        n in 1usize..40,
        scale in scale_strategy(),
        start_s in 0i64..(30 * 365 * 86_400),
        start_ns in 0i64..1_000_000_000,
        steps in proptest::collection::vec(1i64..100_000_000_000, 40),
        pos in proptest::collection::vec((coord(), coord(), coord()), 40),
        vel in proptest::collection::vec((-10.0f64..10.0, -10.0f64..10.0, -10.0f64..10.0), 40),
        acc in proptest::collection::vec((-1e-2f64..1e-2, -1e-2f64..1e-2, -1e-2f64..1e-2), 40),
        has_vel in any::<bool>(),
        has_acc in any::<bool>(),
        object in "[A-Z][A-Z0-9-]{0,8}",
    ) -> Ephemeris {
        let origin = Epoch::from_gregorian(1995, 1, 1, 0, 0, 0, 0, scale)
            + hifitime::Duration::from_total_nanoseconds(i128::from(start_s) * 1_000_000_000 + i128::from(start_ns));
        let mut e = Ephemeris::new(object, Frame::from_name("EME2000"), "EARTH", origin, Source {
            path: "mem".into(), format: Format::Csv, segment: 0, time_column: None,
        });
        let mut t = 0i64;
        let vel_on = with_vel || has_vel;
        for i in 0..n {
            let mut r = Vector3::new(pos[i].0, pos[i].1, pos[i].2);
            if r.norm() < 200.0 { r.x += 7000.0; }
            e.push(
                t,
                r,
                vel_on.then(|| Vector3::new(vel[i].0, vel[i].1, vel[i].2)),
                (vel_on && has_acc).then(|| Vector3::new(acc[i].0, acc[i].1, acc[i].2)),
                0,
            );
            t += steps[i];
        }
        e
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn csv_round_trip_exact(e in ephemeris_strategy(false)) {
        let once = reread(&write_csv(std::slice::from_ref(&e)), "a.csv");
        prop_assert_eq!(once.len(), 1);
        same(&e, &once[0])?;
        // And the written text is a fixed point.
        let text1 = write_csv(&once);
        let twice = reread(&text1, "b.csv");
        prop_assert_eq!(write_csv(&twice), text1);
    }

    #[test]
    fn oem_round_trip_exact(mut e in ephemeris_strategy(true), cov in proptest::collection::vec(-1.0f64..1.0, 21)) {
        let m = oem_matrix(&cov);
        e.covariances.push(Covariance { offset_ns: 0, frame: Some("RTN".into()), matrix: m, line: 0 });
        let once = reread(&write_oem(std::slice::from_ref(&e)), "a.oem");
        prop_assert_eq!(once.len(), 1);
        same(&e, &once[0])?;
        prop_assert_eq!(once[0].covariances.len(), 1);
        prop_assert_eq!(once[0].covariances[0].matrix, m);
        prop_assert_eq!(once[0].covariances[0].frame.as_deref(), Some("RTN"));
    }

    #[test]
    fn multi_object_csv_round_trip(a in ephemeris_strategy(true), mut b in ephemeris_strategy(true)) {
        prop_assume!(a.object != b.object);
        // One CSV holds one time scale and one set of columns.
        b.origin = b.origin.to_time_scale(a.time_scale());
        if a.accelerations.is_none() {
            b.accelerations = None;
        } else if b.accelerations.is_none() {
            b.accelerations = Some(vec![Vector3::new(1e-3, 0.0, 0.0); b.len()]);
        }
        let back = reread(&write_csv(&[a.clone(), b.clone()]), "m.csv");
        prop_assert_eq!(back.len(), 2);
        same(&a, &back[0])?;
        same(&b, &back[1])?;
    }
}

fn oem_matrix(v: &[f64]) -> Matrix6<f64> {
    oem::lower_triangular(v)
}

#[test]
fn real_files_round_trip_through_csv_and_oem() {
    let dir = common::real_data();
    for name in [
        "ISS.OEM_J2K_EPH.xml",
        "sample04.oem",
        "sample10.oem",
        "ssas3a20.b18358.e19003.DG_.sp3",
        "COD0MGXFIN_20181260000_01D_05M_ORB.SP3",
    ] {
        let l = ephemeris::read(&dir.join(name), &ReadOptions::default()).unwrap();
        // Objects sharing frame, centre and scale go to one CSV.
        let back = reread(&write_csv(&l.ephemerides), "rt.csv");
        if name == "sample04.oem" {
            // Two segments of one object: a CSV keys samples by object, so they merge.
            assert_eq!(back.len(), 1);
            assert_eq!(back[0].len(), 6);
        } else {
            assert_eq!(back.len(), l.ephemerides.len(), "{name}");
            for (a, b) in l.ephemerides.iter().zip(&back) {
                same(a, b).unwrap_or_else(|e| panic!("{name} {}: {e}", a.object));
            }
        }
        if l.ephemerides.iter().all(|e| e.velocities.is_some()) {
            let back = reread(&write_oem(&l.ephemerides), "rt.oem");
            for (a, b) in l.ephemerides.iter().zip(&back) {
                same(a, b).unwrap_or_else(|e| panic!("{name} {}: {e}", a.object));
                assert_eq!(a.covariances.len(), b.covariances.len());
                for (ca, cb) in a.covariances.iter().zip(&b.covariances) {
                    assert_eq!(ca.matrix, cb.matrix);
                    assert_eq!(
                        kappa::time::add_ns(a.origin, ca.offset_ns),
                        kappa::time::add_ns(b.origin, cb.offset_ns)
                    );
                }
            }
        }
    }
}

/// One number as a CSV field, in one of the spellings a producer might use.
fn spelled(x: f64, style: u8) -> String {
    match style % 4 {
        0 => format!("{x:?}"),
        1 => format!("{x:e}"),
        2 => format!("{x:.6}"),
        _ => format!("{:+.17e}", x),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// The reader's single-pass path (numbers parsed in place, each ending at the delimiter)
    /// and its general path (line split first, fields trimmed and unquoted) must read the
    /// same rows to the same bits. Padding every field with a space sends every line down
    /// the general path, and so does quoting every field (RFC 4180, `""` for a quote); the
    /// plain file goes down the fast one wherever it can. Object names with the delimiter,
    /// quotes or `#` are quoted in the plain file as the writer quotes them. Times are
    /// integer nanoseconds in both, so they compare exactly too.
    #[test]
    fn single_pass_and_general_paths_agree(
        rows in proptest::collection::vec(
            (0u64..10_000_000_000_000, any::<u8>(), (coord(), coord(), coord()),
             (-10.0f64..10.0, -10.0f64..10.0, -10.0f64..10.0), 0u8..8, any::<u8>()),
            1..30),
        crlf in any::<bool>(),
        final_newline in any::<bool>(),
        with_object in any::<bool>(),
    ) {
        let eol = if crlf { "\r\n" } else { "\n" };
        let header = if with_object { "t,x,y,z,vx,vy,vz,object" } else { "t,x,y,z,vx,vy,vz" };
        let mut plain = format!("# frame: EME2000{eol}{header}{eol}");
        let mut padded = plain.clone();
        let mut quoted = plain.clone();
        let mut t_ns = 0u64;
        for (k, (step, style, p, v, obj, tstyle)) in rows.iter().enumerate() {
            // Strictly increasing as written: at least 2 ns apart (a tenth digit or a tie may
            // round the previous one up by 1 ns), and a whole-second spelling moves the time
            // up to its next whole second (truncating it could go back past the previous row).
            t_ns += step + 2;
            if tstyle % 5 == 0 {
                t_ns = t_ns.div_ceil(1_000_000_000) * 1_000_000_000;
            }
            // Whole seconds, nine fraction digits, a tenth digit that rounds, a tie that
            // rounds to even, or nanoseconds with an exponent.
            let t = match tstyle % 5 {
                0 => format!("{}", t_ns / 1_000_000_000),
                1 => format!("{}.{:09}", t_ns / 1_000_000_000, t_ns % 1_000_000_000),
                2 => format!("{}.{:09}7", t_ns / 1_000_000_000, t_ns % 1_000_000_000),
                3 => format!("{}.{:09}50", t_ns / 1_000_000_000, t_ns % 1_000_000_000),
                _ => format!("{t_ns}e-9"),
            };
            let mut fields = vec![t];
            for (j, x) in [p.0, p.1, p.2, v.0, v.1, v.2].into_iter().enumerate() {
                fields.push(spelled(x, style.wrapping_add(j as u8)));
            }
            let end = if k + 1 < rows.len() || final_newline { eol } else { "" };
            let quote = |f: &str| format!("\"{}\"", f.replace('"', "\"\""));
            let mut plain_fields = fields.clone();
            if with_object {
                let name = ["SAT", "SAT, \"A\"", "#SAT", "SAT,"][*obj as usize % 4].to_string()
                    + &obj.to_string();
                // Quoted where RFC 4180 (or a leading `#`) needs it, as the writer does.
                let written = if name.contains([',', '"', '#']) { quote(&name) } else { name.clone() };
                plain_fields.push(written);
                fields.push(name);
            }
            plain.push_str(&plain_fields.join(","));
            plain.push_str(end);
            let pad: Vec<String> = fields.iter().map(|f| format!(" {} ", quote(f))).collect();
            padded.push_str(&pad.join(","));
            padded.push_str(end);
            let all: Vec<String> = fields.iter().map(|f| quote(f)).collect();
            quoted.push_str(&all.join(","));
            quoted.push_str(end);
            if k % 7 == 3 && !end.is_empty() {
                for text in [&mut plain, &mut padded, &mut quoted] {
                    text.push_str(&format!("# a comment{eol}{eol}"));
                }
            }
        }
        let a = reread(plain.as_bytes(), "fast.csv");
        for other in [&padded, &quoted] {
            let b = reread(other.as_bytes(), "fast.csv");
            prop_assert_eq!(a.len(), b.len());
            for (ea, eb) in a.iter().zip(&b) {
                same(ea, eb)?;
                prop_assert_eq!(&ea.lines, &eb.lines);
            }
        }
    }
}
