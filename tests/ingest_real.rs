//! Every file in ../shared/data/real is read and checked against PROVENANCE.md: object
//! counts, spans, steps, radii, frames, time scales, velocity units.

mod common;

use common::{assert_close, real_data};
use hifitime::TimeScale;
use kappa::ephemeris::{Ephemeris, Format, FrameKind, Loaded, ReadOptions, read};
use kappa::numeric::Tolerance;

fn load(name: &str) -> Loaded {
    let p = real_data().join(name);
    read(&p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn span_s(e: &Ephemeris) -> f64 {
    (e.offsets_ns[e.len() - 1] - e.offsets_ns[0]) as f64 * 1e-9
}

fn radius(l: &Loaded, prefix: char) -> (f64, f64) {
    l.ephemerides
        .iter()
        .filter(|e| e.object.starts_with(prefix))
        .map(|e| e.radius_range_km().unwrap())
        .fold((f64::MAX, 0.0), |(a, b), (c, d)| (a.min(c), b.max(d)))
}

fn count(l: &Loaded, prefix: char) -> usize {
    l.ephemerides
        .iter()
        .filter(|e| e.object.starts_with(prefix))
        .count()
}

#[test]
fn code_mgex_sp3() {
    let l = load("COD0MGXFIN_20181260000_01D_05M_ORB.SP3");
    assert_eq!(l.format, Format::Sp3);
    assert_eq!(l.ephemerides.len(), 81);
    assert_eq!(
        (
            count(&l, 'G'),
            count(&l, 'R'),
            count(&l, 'E'),
            count(&l, 'C'),
            count(&l, 'J')
        ),
        (32, 21, 17, 9, 2)
    );
    for e in &l.ephemerides {
        assert_eq!(e.frame.name, "IGS14");
        assert_eq!(e.frame.kind, FrameKind::EarthFixed);
        assert_eq!(e.time_scale(), TimeScale::GPST);
        assert!(e.velocities.is_none());
    }
    let g01 = &l.ephemerides[0];
    assert_eq!(g01.object, "G01");
    assert_eq!(g01.len(), 289);
    assert_eq!(span_s(g01), 86_400.0);
    assert_eq!(g01.step_stats().unwrap().median_s, 300.0);
    // PROVENANCE: GPS 25,912 to 27,210 km; Galileo E14/E18 23,361 to 32,594 km (rounded to 1 km).
    let (lo, hi) = radius(&l, 'G');
    assert_close("GPS min radius", 25_912.0, lo, Tolerance::new(1.0, 0.0));
    assert_close("GPS max radius", 27_210.0, hi, Tolerance::new(1.0, 0.0));
    let ecc: Vec<&Ephemeris> = l
        .ephemerides
        .iter()
        .filter(|e| e.object == "E14" || e.object == "E18")
        .collect();
    let lo = ecc
        .iter()
        .map(|e| e.radius_range_km().unwrap().0)
        .fold(f64::MAX, f64::min);
    let hi = ecc
        .iter()
        .map(|e| e.radius_range_km().unwrap().1)
        .fold(0.0, f64::max);
    assert_close("E14/E18 min radius", 23_361.0, lo, Tolerance::new(1.0, 0.0));
    assert_close("E14/E18 max radius", 32_594.0, hi, Tolerance::new(1.0, 0.0));
    let (_, bds) = radius(&l, 'C');
    assert!(
        bds > 41_000.0 && bds < 43_000.0,
        "BeiDou GEO/IGSO about 42,000 km, got {bds}"
    );
}

#[test]
fn esa_rapid_sp3() {
    let l = load("ESA0OPSRAP_20232390000_01D_15M_ORB.SP3");
    assert_eq!(l.ephemerides.len(), 54);
    assert_eq!((count(&l, 'G'), count(&l, 'R')), (32, 22));
    for e in &l.ephemerides {
        assert_eq!(e.frame.name, "ITRF2");
        assert_eq!(e.frame.kind, FrameKind::EarthFixed);
        assert_eq!(e.time_scale(), TimeScale::GPST);
        assert_eq!(e.len(), 96);
        assert_eq!(span_s(e), 23.75 * 3600.0);
        assert_eq!(e.step_stats().unwrap().median_s, 900.0);
    }
}

#[test]
fn grg_two_consecutive_days() {
    let a = load("GRG0MGXFIN_20201760000_01D_15M_ORB.SP3");
    let b = load("GRG0MGXFIN_20201770000_01D_15M_ORB.SP3");
    for l in [&a, &b] {
        assert_eq!(l.ephemerides.len(), 75);
        assert_eq!((count(l, 'E'), count(l, 'G'), count(l, 'R')), (24, 30, 21));
        assert!(
            l.ephemerides
                .iter()
                .all(|e| e.frame.name == "IGb14" && e.len() == 96)
        );
    }
    // Day 177 starts one step (900 s) after day 176 ends, for every satellite in both.
    for ea in &a.ephemerides {
        let eb = b
            .ephemerides
            .iter()
            .find(|e| e.object == ea.object)
            .expect("same satellites on both days");
        let gap = kappa::time::elapsed(ea.epoch(ea.len() - 1), eb.epoch(0)).to_seconds();
        assert_eq!(gap, 900.0, "{}", ea.object);
    }
}

fn doris(name: &str, id: &str, samples: usize, frame: &str, r: (f64, f64), units: &str) {
    let l = load(name);
    assert_eq!(l.ephemerides.len(), 1);
    let e = &l.ephemerides[0];
    assert_eq!(e.object, id);
    assert_eq!(e.len(), samples);
    assert_eq!(e.frame.name, frame);
    assert_eq!(e.time_scale(), TimeScale::TAI);
    assert_eq!(e.step_stats().unwrap().max_s, 60.0, "no gaps");
    assert_eq!(e.meta("VELOCITY_UNITS"), Some(units));
    let (lo, hi) = e.radius_range_km().unwrap();
    assert_close("min radius", r.0, lo, Tolerance::new(1.0, 0.0));
    assert_close("max radius", r.1, hi, Tolerance::new(1.0, 0.0));
    // Velocities in km/s agree with the position differences (60 s chords, Earth-fixed).
    let v = e.velocities.as_ref().unwrap();
    for i in (1..e.len()).step_by(97) {
        let fd = (e.positions[i] - e.positions[i - 1]).norm() / 60.0;
        let mean = 0.5 * (v[i].norm() + v[i - 1].norm());
        // A 60 s chord of a ~6000 s orbit is shorter than the arc by (w dt)^2/24 ~ 4e-3.
        assert_close("speed vs chord", mean, fd, Tolerance::new(0.0, 1e-2));
    }
}

#[test]
fn sentinel3a_sp3_with_velocities() {
    doris(
        "ssas3a20.b18358.e19003.DG_.sp3",
        "L74",
        13_109,
        "ITRF",
        (7_172.0, 7_189.0),
        "dm/s",
    );
}

#[test]
fn jason1_sp3_with_velocities() {
    doris(
        "ssaja102.b03007.e03017.DGS.sp3",
        "L08",
        14_308,
        "ITRF",
        (7_714.0, 7_718.0),
        "dm/s",
    );
}

#[test]
fn jason2_sp3_velocities_in_metres_per_second_are_detected_and_reported() {
    let l = load("grgja203.b08243.e08247.D_S.sp3");
    doris(
        "grgja203.b08243.e08247.D_S.sp3",
        "L27",
        5_406,
        "ITR05",
        (7_715.0, 7_718.0),
        "m/s",
    );
    assert!(
        l.warnings
            .iter()
            .any(|w| w.contains("m/s") && w.contains("not the standard dm/s")),
        "the non-standard unit must be reported: {:?}",
        l.warnings
    );
}

#[test]
fn iss_oem_xml() {
    let l = load("ISS.OEM_J2K_EPH.xml");
    assert_eq!(l.format, Format::OemXml);
    let e = &l.ephemerides[0];
    assert_eq!(e.object, "ISS");
    assert_eq!(e.object_alias.as_deref(), Some("1998-067-A"));
    assert_eq!(e.frame.name, "EME2000");
    assert_eq!(e.frame.kind, FrameKind::Inertial);
    assert_eq!(e.center, "EARTH");
    assert_eq!(e.time_scale(), TimeScale::UTC);
    assert_eq!(e.len(), 5_524);
    assert_eq!(span_s(e), 15.0 * 86_400.0);
    let st = e.step_stats().unwrap();
    assert_eq!(st.median_s, 240.0);
    assert!(st.min_s < 240.0, "irregular steps around events");
    assert!(
        e.comments.iter().any(|c| c.contains("GMT057 Reboost")),
        "event table kept in comments"
    );
    // The reboost window is sampled at 2 s from 2022-057T01:37:00.
    let burn = kappa::time::parse_calendar("2022-057T01:37:00")
        .unwrap()
        .0
        .to_epoch(TimeScale::UTC)
        .unwrap();
    let t0 = kappa::time::offset_ns(e.origin, burn).unwrap() as f64 / 1e9;
    let inside = e
        .times_s()
        .windows(2)
        .filter(|w| w[0] >= t0 && w[1] <= t0 + 236.9 && (w[1] - w[0] - 2.0).abs() < 1e-9)
        .count();
    assert!(
        inside > 100,
        "2 s sampling through the reboost, got {inside} steps"
    );
    let (lo, hi) = e.radius_range_km().unwrap();
    assert!(lo > 6_780.0 && hi < 6_810.0, "ISS radius {lo}..{hi}");
}

#[test]
fn ccsds_samples() {
    let l = load("sample04.oem");
    assert_eq!(l.format, Format::OemKvn);
    assert_eq!(l.ephemerides.len(), 2);
    for e in &l.ephemerides {
        assert_eq!(e.object, "MARS GLOBAL SURVEYOR");
        assert_eq!(e.center, "MARS BARYCENTER");
        assert_eq!(e.len(), 3);
        assert_eq!(e.covariances.len(), 2);
        assert_eq!(e.meta("INTERPOLATION"), Some("HERMITE"));
        assert_eq!(e.meta("INTERPOLATION_DEGREE"), Some("7"));
        assert_eq!(e.covariances[0].matrix[(1, 0)], 4.6189273e-04);
        assert_eq!(e.covariances[0].matrix[(0, 1)], 4.6189273e-04);
        assert_eq!(e.covariances[0].matrix[(5, 5)], 6.2244443e-10);
        assert_eq!(e.step_stats().unwrap().median_s, 60.0);
    }
    let x = load("sample10.oem");
    assert_eq!(x.format, Format::OemXml);
    let e = &x.ephemerides[0];
    assert_eq!(e.len(), 4);
    let a = e.accelerations.as_ref().expect("accelerations kept");
    assert_eq!(a[0].z, -0.159);
    assert_eq!(e.covariances.len(), 1);
    assert_eq!(e.covariances[0].frame.as_deref(), Some("ITRF-97"));
    // Three at 60 s, then one ten days later: one gap, two arcs.
    let (arcs, gaps) = e.split_arcs(kappa::ephemeris::GapFactor::DEFAULT);
    assert_eq!((arcs.len(), gaps.len()), (2, 1));
    assert_eq!(arcs[0].len(), 3);
}
