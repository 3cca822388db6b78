//! Earth orientation and the Earth-fixed -> inertial transformation.

mod common;

use common::{assert_close, real_data};
use hifitime::{Epoch, TimeScale};
use kappa::ephemeris::{FrameKind, ReadOptions, read};
use kappa::frames::ARCSEC_TO_RAD;
use kappa::frames::{EarthRotation, EopTable, EopValues};
use kappa::numeric::Tolerance;

fn eop() -> EopTable {
    EopTable::read(&real_data().join("eop/finals2000A.all")).expect("finals2000A.all parses")
}

#[test]
fn eop_nodes_are_the_file_values() {
    let t = eop();
    // Row "18 5 6 58244.00 I  0.073263 ... 0.441099 ... I 0.0976177" of finals2000A.all.
    let v = t
        .at(Epoch::from_gregorian(
            2018,
            5,
            6,
            0,
            0,
            0,
            0,
            TimeScale::UTC,
        ))
        .unwrap();
    assert_close(
        "x_p",
        0.073263 * ARCSEC_TO_RAD,
        v.xp_rad,
        Tolerance::new(1e-15, 0.0),
    );
    assert_close(
        "y_p",
        0.441099 * ARCSEC_TO_RAD,
        v.yp_rad,
        Tolerance::new(1e-15, 0.0),
    );
    // UT1-TAI = (UT1-UTC) - (TAI-UTC = 37 s in 2018).
    assert_close(
        "UT1-TAI",
        0.0976177 - 37.0,
        v.ut1_minus_tai_s,
        Tolerance::new(1e-12, 0.0),
    );
    assert_close("LOD", 0.6567e-3, v.lod_s, Tolerance::new(1e-15, 0.0));
    let (first, last) = t.span_mjd();
    assert_eq!(first, 41684.0, "1973-01-02");
    assert!(last > 61_000.0, "predictions a year ahead");
}

#[test]
fn ut1_interpolation_is_continuous_across_a_leap_second() {
    // 2016-12-31 had a leap second: UT1-UTC jumps by +1 s, UT1-TAI does not.
    let t = eop();
    let before = t
        .at(Epoch::from_gregorian(
            2016,
            12,
            31,
            23,
            59,
            0,
            0,
            TimeScale::UTC,
        ))
        .unwrap();
    let after = t
        .at(Epoch::from_gregorian(
            2017,
            1,
            1,
            0,
            1,
            0,
            0,
            TimeScale::UTC,
        ))
        .unwrap();
    // UT1 drifts by ~1e-3 s/day; two minutes move it by < 1e-5 s.
    assert_close(
        "UT1-TAI across the leap second",
        before.ut1_minus_tai_s,
        after.ut1_minus_tai_s,
        Tolerance::new(1e-5, 0.0),
    );
}

#[test]
fn rotation_matches_sofa_c2t06a_with_hand_made_julian_dates() {
    // The SOFA cookbook's example epoch, 2007 April 5 12h UTC, with its EOP: x_p = 0.0349282",
    // y_p = 0.4833163", UT1-UTC = -0.072073685 s. Julian dates made by hand as the cookbook
    // does (TAI-UTC = 33 s, so TT = UTC + 65.184 s, UT1 = UTC - 0.072073685 s) and passed to
    // SOFA's all-in-one c2t06a; kappa's chain (hifitime epochs, two-part dates, xy06, s06,
    // era00, pom00) must give the same matrix. This pins the time-scale handling: a one
    // second error in UT1 would show as 7e-5 in the elements.
    let e = Epoch::from_gregorian(2007, 4, 5, 12, 0, 0, 0, TimeScale::UTC);
    let xp = 0.0349282 * ARCSEC_TO_RAD;
    let yp = 0.4833163 * ARCSEC_TO_RAD;
    let v = EopValues {
        xp_rad: xp,
        yp_rad: yp,
        ut1_minus_tai_s: -0.072073685 - 33.0,
        ..Default::default()
    };
    let m = EarthRotation::at(e, &v).itrs_to_gcrs().transpose();
    let tt2 = (12.0 * 3600.0 + 65.184) / 86_400.0;
    let ut2 = (12.0 * 3600.0 - 0.072073685) / 86_400.0;
    let sofa = sofars::pnp::c2t06a(2_454_195.5, tt2, 2_454_195.5, ut2, xp, yp);
    for i in 0..3 {
        for j in 0..3 {
            // Different splits of the same dates: agreement to rounding (1e-16 in the date
            // fraction moves the Earth rotation angle by ~6e-11 rad).
            assert_close(
                &format!("rc2t[{i}][{j}]"),
                sofa[i][j],
                m[(i, j)],
                Tolerance::new(1e-10, 0.0),
            );
        }
    }
}

#[test]
fn leo_in_gcrf_has_consistent_velocities_and_nearly_constant_energy() {
    let l = read(
        &real_data().join("ssas3a20.b18358.e19003.DG_.sp3"),
        &ReadOptions::default(),
    )
    .unwrap();
    let itrf = &l.ephemerides[0];
    let (gcrf, note) = itrf.to_inertial(Some(&eop())).unwrap();
    assert!(note.used_eop && note.warnings.is_empty());
    assert_eq!(gcrf.frame.kind, FrameKind::Inertial);
    let v = gcrf.velocities.as_ref().unwrap();
    let mu = 398_600.441_8;
    let energy = |i: usize| 0.5 * v[i].norm_squared() - mu / gcrf.positions[i].norm();
    let e0 = energy(0);
    let mut worst_fd = 0.0f64;
    let mut worst_e = 0.0f64;
    for i in (1..gcrf.len() - 1).step_by(7) {
        let fd = (gcrf.positions[i + 1] - gcrf.positions[i - 1]) / 120.0;
        worst_fd = worst_fd.max((fd - v[i]).norm() / v[i].norm());
        worst_e = worst_e.max(((energy(i) - e0) / e0).abs());
    }
    // Central differences over +-60 s on a 6000 s orbit err by (n dt)^2 / 6 = 6.6e-4; the
    // Earth-rotation term, if wrong, would show as ~0.5 km/s (7 %).
    assert!(
        worst_fd < 1.0e-3,
        "velocity vs central difference of GCRF positions: {worst_fd:e}"
    );
    // J2 makes the two-body energy oscillate by ~ J2 mu Re^2 / r^3 / |E| ~ 2e-3 relative;
    // in the Earth-fixed frame it would vary by ~15 %.
    assert!(
        worst_e < 3.0e-3,
        "two-body energy variation in GCRF: {worst_e:e}"
    );
}

#[test]
fn gnss_without_eop_differs_by_the_ut1_and_polar_motion_rotation() {
    let l = read(
        &real_data().join("COD0MGXFIN_20181260000_01D_05M_ORB.SP3"),
        &ReadOptions::default(),
    )
    .unwrap();
    let g01 = &l.ephemerides[0];
    let (with, _) = g01.to_inertial(Some(&eop())).unwrap();
    let (without, note) = g01.to_inertial(None).unwrap();
    assert!(!note.used_eop);
    assert!(
        note.warnings[0].contains("no Earth orientation data"),
        "{:?}",
        note.warnings
    );
    let t = eop();
    for i in [0, 144, 288] {
        let v = t.at(g01.epoch(i)).unwrap();
        let dut1 = v.ut1_minus_tai_s + 37.0;
        let r = &g01.positions[i];
        let rxy = (r.x * r.x + r.y * r.y).sqrt();
        // Rotation by w dUT1 about the pole plus the polar-motion tilt (x_p, y_p) of r.
        let spin = kappa::frames::EARTH_ROTATION_RATE_RAD_S * 86_400.0
            / (2.0 * std::f64::consts::PI)
            * 2.0
            * std::f64::consts::PI
            / 86_400.0
            * dut1;
        let spin = spin * 1.002_737_811_911_354_5 * rxy;
        let tilt = (v.xp_rad.powi(2) + v.yp_rad.powi(2)).sqrt() * r.norm();
        let d = (with.positions[i] - without.positions[i]).norm();
        assert!(
            d <= spin + tilt + 1e-3 && d >= (spin - tilt).abs() - 1e-3,
            "sample {i}: difference {d} km, spin {spin}, tilt {tilt}"
        );
    }
}

#[test]
fn eop_coverage_is_checked() {
    let l = read(
        &real_data().join("ssaja102.b03007.e03017.DGS.sp3"),
        &ReadOptions::default(),
    )
    .unwrap();
    let mut t = eop();
    t.rows.retain(|r| r.mjd_utc < 52_650.0); // ends 2003-01-09, inside the 2003-01-07..17 arc
    let err = l.ephemerides[0].to_inertial(Some(&t)).unwrap_err();
    assert!(
        err.to_string().contains("Earth orientation data cover"),
        "{err}"
    );
}
