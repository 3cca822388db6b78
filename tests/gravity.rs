//! Gravity fields: the readers (GMAT `.cof`, ICGEM `.gfc`) on the shipped JGM-3 and on
//! malformed files, and the normalised spherical-harmonic evaluator checked against an
//! independent potential (finite differences), against the un-normalised Cunningham recursion
//! at degree 8, and against the field's own degree variances (Parseval) at 700 km.

// The Legendre functions are indexed as the equations write them (P[n][m]); the readers'
// errors are the crate's InputError, large by design (see src/lib.rs).
#![allow(clippy::needless_range_loop, clippy::result_large_err)]

mod common;

use kappa::numeric::Tolerance;
use std::path::Path;

use common::assert_close;
use kappa::dynamics::field_file::TideSystem;
use kappa::dynamics::gravity::{Coefficients, SphericalHarmonics, harmonic_acceleration};
use kappa::dynamics::{
    GravityField, MU_EARTH, R_EARTH, parse_gravity_models, parse_gravity_models_with,
};
use kappa::input::InputErrorKind;
use nalgebra::Vector3;
use proptest::prelude::*;

fn jgm3() -> &'static GravityField {
    GravityField::jgm3()
}

/// Fully normalised P_bar_nm(sin phi), [n][m], by the textbook column recursion in
/// latitude (written here independently of the library's Cartesian V/W recursion).
fn legendre(nmax: usize, sin_phi: f64, cos_phi: f64) -> Vec<Vec<f64>> {
    let mut p = vec![vec![0.0; nmax + 1]; nmax + 1];
    p[0][0] = 1.0;
    for m in 1..=nmax {
        let f = if m == 1 {
            3f64.sqrt()
        } else {
            ((2 * m + 1) as f64 / (2 * m) as f64).sqrt()
        };
        p[m][m] = f * cos_phi * p[m - 1][m - 1];
    }
    for m in 0..=nmax {
        for n in (m + 1)..=nmax {
            let (nf, mf) = (n as f64, m as f64);
            let a = ((2.0 * nf + 1.0) * (2.0 * nf - 1.0) / ((nf + mf) * (nf - mf))).sqrt();
            let b = if n >= m + 2 {
                ((2.0 * nf + 1.0) * (nf + mf - 1.0) * (nf - mf - 1.0)
                    / ((2.0 * nf - 3.0) * (nf + mf) * (nf - mf)))
                    .sqrt()
            } else {
                0.0
            };
            let pm2 = if n >= m + 2 { p[n - 2][m] } else { 0.0 };
            p[n][m] = a * sin_phi * p[n - 1][m] - b * pm2;
        }
    }
    p
}

/// The potential energy per unit mass of the degrees lo..=hi of `field`, km^2/s^2, by direct
/// summation in spherical coordinates: Phi = -(GM/r) sum (R/r)^n P_bar_nm (C cos m lambda +
/// S sin m lambda).
fn potential_direct(field: &GravityField, lo: usize, hi: usize, r: &Vector3<f64>) -> f64 {
    potential_and_magnitude(field, lo, hi, r).0
}

/// [`potential_direct`] and the sum of its terms' magnitudes (which bounds its rounding).
fn potential_and_magnitude(
    field: &GravityField,
    lo: usize,
    hi: usize,
    r: &Vector3<f64>,
) -> (f64, f64) {
    let rn = r.norm();
    let p = legendre(hi, r.z / rn, r.x.hypot(r.y) / rn);
    let lon = r.y.atan2(r.x);
    let q = field.radius_km() / rn;
    let (mut u, mut size) = (0.0, 0.0);
    for n in (lo..=hi).rev() {
        let (mut un, mut sn) = (0.0, 0.0);
        for m in 0..=n {
            let (s, c) = (m as f64 * lon).sin_cos();
            let t = p[n][m] * (field.c(n, m) * c + field.s(n, m) * s);
            un += t;
            sn += t.abs();
        }
        u += q.powi(n as i32) * un;
        size += q.powi(n as i32) * sn;
    }
    let f = field.gm_km3_s2() / rn;
    (-f * u, f * size)
}

/// `field` with only the degrees lo..=hi.
fn band(field: &GravityField, lo: usize, hi: usize) -> GravityField {
    let terms: Vec<_> = field.terms().filter(|t| (lo..=hi).contains(&t.0)).collect();
    GravityField::from_terms("band", field.gm_km3_s2(), field.radius_km(), hi, &terms)
}

/// Points at 700 km altitude (and one at 300 km) spread in latitude, with the poles' and
/// equator's neighbourhoods.
fn points() -> Vec<Vector3<f64>> {
    let mut out = Vec::new();
    for (lat, lon, alt) in [
        (0.0f64, 0.0f64, 700.0),
        (23.4, 100.0, 700.0),
        (-51.6, -37.0, 700.0),
        (89.9, 12.0, 700.0),
        (-88.0, 200.0, 700.0),
        (45.0, 271.0, 300.0),
    ] {
        let (la, lo) = (lat.to_radians(), lon.to_radians());
        let r = R_EARTH + alt;
        out.push(Vector3::new(
            r * la.cos() * lo.cos(),
            r * la.cos() * lo.sin(),
            r * la.sin(),
        ));
    }
    out
}

/// Points at GEO radius (42,164 km): on the equator, at 10 deg and at 55 deg latitude (an
/// inclined geosynchronous orbit's), where the field's high degrees have fallen by (R/r)^n.
fn geo_points() -> Vec<Vector3<f64>> {
    [(0.0f64, 75.0f64), (10.0, -120.0), (55.0, 10.0)]
        .iter()
        .map(|&(lat, lon)| {
            let (la, lo) = (lat.to_radians(), lon.to_radians());
            42_164.0 * Vector3::new(la.cos() * lo.cos(), la.cos() * lo.sin(), la.sin())
        })
        .collect()
}

/// Phi''' along axis k by a central third difference with step 0.5 km (its own truncation,
/// s^2/4 |Phi^(5)|, is below 1 % of Phi''' for the degrees here: (70 s / r)^2 < 3e-5).
fn third_derivative(f: &dyn Fn(&Vector3<f64>) -> f64, r: &Vector3<f64>, k: usize) -> f64 {
    let s = 0.5;
    let at = |j: f64| {
        let mut p = *r;
        p[k] += j * s;
        f(&p)
    };
    (at(2.0) - 2.0 * at(1.0) + 2.0 * at(-1.0) - at(-2.0)) / (2.0 * s * s * s)
}

/// Points of a Fibonacci lattice on the sphere of radius `r` (nearly equal areas).
fn fibonacci_sphere(count: usize, r: f64) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..count)
        .map(|i| {
            let z = 1.0 - (2 * i + 1) as f64 / count as f64;
            let rho = (1.0 - z * z).sqrt();
            let lon = golden * i as f64;
            Vector3::new(r * rho * lon.cos(), r * rho * lon.sin(), r * z)
        })
        .collect()
}

#[test]
fn independent_legendre_functions_have_their_closed_forms() {
    // P_bar_20 = sqrt(5) (3t^2 - 1)/2, P_bar_22 = sqrt(15)/2 u^2, P_bar_31 = sqrt(42)/4 u
    // (5t^2 - 1) (t = sin phi, u = cos phi; Kaula's normalisation): the recursion and the
    // closed forms agree to rounding, 1e-15.
    let (t, u) = (0.3f64, (1.0f64 - 0.09).sqrt());
    let p = legendre(3, t, u);
    assert_close(
        "P20",
        5f64.sqrt() * (3.0 * t * t - 1.0) / 2.0,
        p[2][0],
        Tolerance::new(1e-15, 0.0),
    );
    assert_close(
        "P22",
        15f64.sqrt() / 2.0 * u * u,
        p[2][2],
        Tolerance::new(1e-15, 0.0),
    );
    let p31 = 42f64.sqrt() / 4.0 * u * (5.0 * t * t - 1.0);
    assert_close("P31", p31, p[3][1], Tolerance::new(1e-15, 0.0));
}

#[test]
fn degree_70_acceleration_is_minus_the_gradient_of_the_potential() {
    // The whole field 2..70 and its tail 9..70 alone (where the high degrees are not hidden
    // under J2), each at 6 points from 300 to 700 km including 0.1 deg from the pole and at 3
    // at GEO radius, against central differences of the direct potential (an independent
    // evaluation: latitude recursion of the fully normalised P_nm, summed term by term) with
    // a 10 m step.
    let tail = band(jgm3(), 9, 70);
    let step = 1e-2;
    for (field, lo) in [(jgm3(), 2), (&tail, 9)] {
        let h = SphericalHarmonics::new(field, 70, 70);
        let phi = |r: &Vector3<f64>| potential_direct(field, lo, 70, r);
        for r in points().into_iter().chain(geo_points()) {
            let a = h.acceleration(&r);
            // Rounding of either potential: each of its ~2500 terms is computed to a few ulp
            // and the sum is dominated by its largest terms, so 16 eps of the sum of the
            // terms' magnitudes bounds it (the library and the direct sum, two different
            // recursions, differ by at most 7.4 eps of it here).
            let rounding = 16.0 * f64::EPSILON * potential_and_magnitude(field, lo, 70, &r).1;
            assert_close(
                "potential",
                phi(&r),
                h.potential(&r),
                Tolerance::new(rounding, 0.0),
            );
            for k in 0..3 {
                let (mut p, mut m) = (r, r);
                p[k] += step;
                m[k] -= step;
                let g = -(phi(&p) - phi(&m)) / (2.0 * step);
                // Central difference: truncation step^2/6 |Phi'''| (Phi''' from a third
                // difference, taken 3 times for the estimate), plus the two potentials'
                // rounding over 2 step. About 1e-9 of |a|; for the tail, 3e-6 of the
                // degree-70 terms' own 1e-11 km/s^2.
                let truncation = step * step / 6.0 * third_derivative(&phi, &r, k).abs();
                let tol = 3.0 * truncation + rounding / step;
                let what = format!("a[{k}] at {r:?}, degrees {lo}..70");
                // The check means something everywhere, GEO included: the tolerance is far
                // below the acceleration it checks.
                assert!(
                    tol < 1e-5 * a.norm(),
                    "{what}: tolerance {tol:e} of |a| {:e}",
                    a.norm()
                );
                assert_close(&what, g, a[k], Tolerance::new(tol, 0.0));
            }
        }
    }
}

#[test]
fn normalised_recursion_matches_cunningham_at_degree_8() {
    // The same coefficients (JGM-3 truncated at 8, and the typed-in EGM2008) through the
    // normalised recursion and the un-normalised Cunningham of Montenbruck & Gill: the two
    // round differently (de-normalisation factors down to 1/16! = 5e-14, other operations in
    // another order), each to a few ulp of the J2-dominated sum; 2e-15 of |a| (measured:
    // 6.5e-16 at most).
    for field in [jgm3().clone(), GravityField::egm2008()] {
        let h = SphericalHarmonics::new(&field, 8, 8);
        let coef = Coefficients::from_field(&field, 8, 8);
        for r in points().into_iter().chain(geo_points()) {
            let a = h.acceleration(&r);
            let b = harmonic_acceleration(&coef, &r, field.gm_km3_s2(), field.radius_km());
            for k in 0..3 {
                let what = format!("{} a[{k}] at {r:?}", field.name());
                assert_close(&what, b[k], a[k], Tolerance::new(2e-15 * b.norm(), 0.0));
            }
        }
    }
    // JGM-3 and EGM2008 are one Earth: to degree 8 their coefficients differ by 1.8e-9
    // (root sum square; 6.5e-10 at most, C_72), so their accelerations by at most about
    // GM/r^2 (R/r)^n (n+1) max|P_nm| |dC| = 8.9e-3 * 0.7 * 9 * 5.5 * 1.8e-9 = 6e-10 km/s^2 at
    // 300 km. A misread file (columns, normalisation) would differ by 1e-6 or more.
    let (j, e) = (
        SphericalHarmonics::new(jgm3(), 8, 8),
        SphericalHarmonics::new(&GravityField::egm2008(), 8, 8),
    );
    for r in points() {
        let d = (j.acceleration(&r) - e.acceleration(&r)).norm();
        assert!(
            d < 6e-10,
            "JGM-3 and EGM2008 to degree 8 differ by {d:e} km/s^2 at {r:?}"
        );
    }
}

#[test]
fn degree_120_is_the_gradient_of_its_potential() {
    // A synthetic field to degree 120 with Kaula-sized coefficients (1e-5/n^2, signs and
    // sizes from a fixed sequence), at 250 km where (R/r)^120 = 1e-2 still leaves the top
    // degrees in: the normalised recursion neither overflows nor loses digits there. Same
    // error budget as at degree 70.
    let mut terms = Vec::new();
    let mut x = 0.5f64;
    for n in 2..=120usize {
        for m in 0..=n {
            x = (x * 3.7 + 0.13).fract();
            let y = (x * 7.3 + 0.71).fract();
            let k = 1e-5 / (n * n) as f64;
            let s = if m == 0 { 0.0 } else { k * (2.0 * y - 1.0) };
            terms.push((n, m, k * (2.0 * x - 1.0), s));
        }
    }
    let field = GravityField::from_terms("synthetic", MU_EARTH, R_EARTH, 120, &terms);
    let h = SphericalHarmonics::new(&field, 120, 120);
    let step = 1e-2;
    let phi = |r: &Vector3<f64>| potential_direct(&field, 2, 120, r);
    for (lat, lon) in [(0.0f64, 10.0f64), (60.0, -100.0), (-89.5, 33.0)] {
        let (la, lo) = (lat.to_radians(), lon.to_radians());
        let rn = R_EARTH + 250.0;
        let r = Vector3::new(
            rn * la.cos() * lo.cos(),
            rn * la.cos() * lo.sin(),
            rn * la.sin(),
        );
        let a = h.acceleration(&r);
        let rounding = 16.0 * f64::EPSILON * potential_and_magnitude(&field, 2, 120, &r).1;
        assert_close(
            "potential, degree 120",
            phi(&r),
            h.potential(&r),
            Tolerance::new(rounding, 0.0),
        );
        for k in 0..3 {
            let (mut p, mut m) = (r, r);
            p[k] += step;
            m[k] -= step;
            let g = -(phi(&p) - phi(&m)) / (2.0 * step);
            let truncation = step * step / 6.0 * third_derivative(&phi, &r, k).abs();
            let tol = 3.0 * truncation + rounding / step;
            assert_close(
                &format!("a[{k}] at lat {lat}, degree 120"),
                g,
                a[k],
                Tolerance::new(tol, 0.0),
            );
        }
    }
}

#[test]
fn harmonics_use_the_fields_own_gm_and_radius() {
    // The same field written for GM' = GM (1 + 3e-8) (each harmonic scales with GM) and for
    // R' = R + 1 km with C'_nm = C_nm (R/R')^n (the same potential): the accelerations scale
    // by GM'/GM and do not change with R, to rounding: 1e-15 of |a| for GM, 4e-15 for R,
    // whose (R/R')^n (powi, up to 5 roundings for n = 20) and re-summed terms add a few ulp.
    let base = band(jgm3(), 2, 20);
    let terms: Vec<_> = base.terms().collect();
    let gm2 = base.gm_km3_s2() * (1.0 + 3e-8);
    let heavier = GravityField::from_terms("gm", gm2, base.radius_km(), 20, &terms);
    let r2 = base.radius_km() + 1.0;
    let q = base.radius_km() / r2;
    let wider: Vec<_> = terms
        .iter()
        .map(|&(n, m, c, s)| (n, m, c * q.powi(n as i32), s * q.powi(n as i32)))
        .collect();
    let wider = GravityField::from_terms("r", base.gm_km3_s2(), r2, 20, &wider);
    let (h, hg, hr) = (
        SphericalHarmonics::new(&base, 20, 20),
        SphericalHarmonics::new(&heavier, 20, 20),
        SphericalHarmonics::new(&wider, 20, 20),
    );
    for r in points() {
        let a = h.acceleration(&r);
        for k in 0..3 {
            let scaled = a[k] * gm2 / base.gm_km3_s2();
            assert_close(
                "GM scaling",
                scaled,
                hg.acceleration(&r)[k],
                Tolerance::new(1e-15 * a.norm(), 0.0),
            );
            assert_close(
                "R invariance",
                a[k],
                hr.acceleration(&r)[k],
                Tolerance::new(4e-15 * a.norm(), 0.0),
            );
        }
    }
}

// ---------------------------------------------------------------------------------------
// Readers.

fn shipped_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/gravity/JGM3.cof")
}

#[test]
fn shipped_jgm3_is_the_byte_copy_with_its_known_coefficients() {
    // data/gravity/PROVENANCE.md: the sha256 of the shipped copy.
    let sha = "299b9ca1d8e8f1600fe7d4f341793f060724f6cbc4db969a39020b4ba3d5b379";
    assert_eq!(jgm3().sha256(), Some(sha), "the embedded JGM-3");
    let read = GravityField::read(&shipped_path()).unwrap();
    assert_eq!(read.sha256(), Some(sha), "data/gravity/JGM3.cof");
    assert!(read.terms().eq(jgm3().terms()));
    assert_eq!((jgm3().degree(), jgm3().order()), (70, 70));
    assert_eq!(jgm3().name(), "JGM-3");
    // GM = 3.98600441500000e+14 m^3/s^2, R = 6.37813630000000e+06 m (POTFIELD, line 7).
    assert_eq!(jgm3().gm_km3_s2(), 3.986_004_415e14 * 1e-9);
    assert_eq!(jgm3().radius_km(), 6.378_136_3e6 * 1e-3);
    // Quoted from the file; the parse is exact (both sides correctly rounded).
    // Line 8:  `RECOEF    2  0   -4.84165374886470e-04`
    assert_eq!(jgm3().c(2, 0), -4.841_653_748_864_70e-4);
    assert_eq!(jgm3().s(2, 0), 0.0);
    // Line 10: `RECOEF    2  2    2.43926074865630e-06-1.40026639758800e-06` (S touching C)
    assert_eq!(jgm3().c(2, 2), 2.439_260_748_656_30e-6);
    assert_eq!(jgm3().s(2, 2), -1.400_266_397_588_00e-6);
    // Line 2560: `RECOEF   70 70   -6.43069333699900e-10-1.86195961771390e-10`
    assert_eq!(jgm3().c(70, 70), -6.430_693_336_999_00e-10);
    assert_eq!(jgm3().s(70, 70), -1.861_959_617_713_90e-10);
    // Its J2 = -sqrt(5) C20 = 1.08262669e-3 is 5.2e-10 from EGM2008's tide-free J2 (the
    // two fields are 12 years apart); a misread C20 would be off by far more.
    let j2 = -5f64.sqrt() * jgm3().c(2, 0);
    let j2_egm2008 = kappa::dynamics::gravity::Zonal::new(2).j(2);
    assert_close(
        "J2 of JGM-3 against EGM2008's",
        j2_egm2008,
        j2,
        Tolerance::new(1e-9, 0.0),
    );
}

/// JGM-3 to degree 3 as a `.cof`: lines 8-14 of the real file, with its header.
const SMALL_COF: &str = "COMMENT   JGM-3 to degree and order 3, for kappa's tests\n\
CCCCC  lines 8-14 of data/gravity/JGM3.cof\n\
POTFIELD  3  3  1 3.98600441500000e+14 6.37813630000000e+06 1.00000000000000e+00\n\
RECOEF    2  0   -4.84165374886470e-04\n\
RECOEF    2  1   -1.86987640000000e-10 1.19528010000000e-09\n\
RECOEF    2  2    2.43926074865630e-06-1.40026639758800e-06\n\
RECOEF    3  0    9.57170590888000e-07\n\
RECOEF    3  1    2.03013720555300e-06 2.48130798255610e-07\n\
RECOEF    3  2    9.04706341272910e-07-6.18922846478490e-07\n\
RECOEF    3  3    7.21144939823090e-07 1.41420398473540e-06\n\
END\n";

/// The same as an ICGEM file written by hand: Fortran D exponents, other mantissa forms,
/// sigmas on one line, degree 0, a free-text preamble.
const SMALL_GFC: &str = "JGM-3 to degree and order 3, typed for kappa's tests\n\
radius here is free text before begin_of_head, no keyword (lines 8-14 of data/gravity/JGM3.cof)\n\
\n\
begin_of_head ==============================================\n\
product_type              gravity_field\n\
modelname                 JGM-3-test\n\
earth_gravity_constant    0.3986004415D+15\n\
radius                    0.63781363D+07\n\
max_degree                3\n\
norm                      fully_normalized\n\
tide_system               tide_free\n\
errors                    formal\n\
\n\
key    L    M         C                     S\n\
end_of_head ================================================\n\
gfc    0    0  1.0D+00                  0.0D+00\n\
gfc    2    0 -0.484165374886470D-03    0.0D+00\n\
gfc    2    1 -1.86987640000000d-10     1.19528010000000D-09\n\
gfc    2    2  2.43926074865630E-06    -1.40026639758800e-06\n\
gfc    3    0  0.957170590888000D-06    0.0\n\
gfc    3    1  2.03013720555300D-06     2.48130798255610D-07  1.0D-12  1.0D-12\n\
gfc    3    2  9.04706341272910D-07    -6.18922846478490D-07\n\
gfc    3    3  7.21144939823090D-07     1.41420398473540D-06\n";

fn cof(text: &str) -> Result<GravityField, kappa::input::InputError> {
    GravityField::parse_cof(text, Path::new("t.cof"))
}

fn gfc(text: &str) -> Result<GravityField, kappa::input::InputError> {
    GravityField::parse_icgem(text, Path::new("t.gfc"))
}

#[test]
fn the_icgem_file_reads_to_the_same_coefficients_as_the_cof() {
    let (a, b) = (cof(SMALL_COF).unwrap(), gfc(SMALL_GFC).unwrap());
    assert!(
        a.terms().eq(b.terms()),
        "{:?}\n{:?}",
        a.terms().collect::<Vec<_>>(),
        b.terms().collect::<Vec<_>>()
    );
    assert_eq!(
        (a.gm_km3_s2(), a.radius_km()),
        (b.gm_km3_s2(), b.radius_km())
    );
    assert_eq!((b.degree(), b.name()), (3, "JGM-3-test"));
    assert_eq!(b.tide_system(), TideSystem::TideFree);
    // And both are the real file's first coefficients.
    assert!(a.terms().eq(jgm3().terms().take_while(|t| t.0 <= 3)));
    // An unnormalized file: C20 = sqrt(5) C_bar20, C22 = sqrt(5/12)... i.e. N_nm C_bar_nm;
    // read back to C_bar within the rounding of the product and the division (2 ulp).
    let mut un = String::new();
    for line in SMALL_GFC.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        if w.first() == Some(&"norm") {
            un.push_str("norm unnormalized\n");
        } else if w.first() == Some(&"gfc") {
            let (n, m): (usize, usize) = (w[1].parse().unwrap(), w[2].parse().unwrap());
            let f = kappa::dynamics::gravity::normalisation(n, m);
            let c: f64 = w[3].replace(['D', 'd'], "e").parse().unwrap();
            let s: f64 = w[4].replace(['D', 'd'], "e").parse().unwrap();
            un.push_str(&format!("gfc {n} {m} {:e} {:e}\n", c * f, s * f));
        } else {
            un.push_str(line);
            un.push('\n');
        }
    }
    let c = gfc(&un).unwrap();
    for ((n, m, c1, s1), (_, _, c2, s2)) in b.terms().zip(c.terms()) {
        assert_close(&format!("C{n}{m}"), c1, c2, Tolerance::new(0.0, 4.5e-16));
        assert_close(&format!("S{n}{m}"), s1, s2, Tolerance::new(0.0, 4.5e-16));
    }
}

#[test]
fn read_chooses_the_format_by_extension_or_content() {
    let dir = tempfile::tempdir().unwrap();
    let expected = cof(SMALL_COF).unwrap();
    for (name, text) in [
        ("a.cof", SMALL_COF),
        ("b.gfc", SMALL_GFC),
        ("c.txt", SMALL_COF),
        ("d", SMALL_GFC),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let f = GravityField::read(&path).unwrap();
        assert!(f.terms().eq(expected.terms()), "{name}");
        assert_eq!(f.source(), path.as_path());
    }
    let path = dir.path().join("e.txt");
    std::fs::write(&path, "hello\n").unwrap();
    let e = GravityField::read(&path).unwrap_err();
    assert_eq!(e.input().unwrap().kind, InputErrorKind::Unsupported);
    assert!(GravityField::read(&dir.path().join("absent.cof")).is_err());
}

/// `SMALL_COF` with line `line` (1-based) replaced by `by` (`None`: removed).
fn cof_with(line: usize, by: Option<&str>) -> String {
    let mut out = String::new();
    for (i, l) in SMALL_COF.lines().enumerate() {
        if i + 1 == line {
            if let Some(b) = by {
                out.push_str(b);
                out.push('\n');
            }
        } else {
            out.push_str(l);
            out.push('\n');
        }
    }
    out
}

/// `SMALL_GFC` likewise.
fn gfc_with(line: usize, by: Option<&str>) -> String {
    let mut out = String::new();
    for (i, l) in SMALL_GFC.lines().enumerate() {
        if i + 1 == line {
            if let Some(b) = by {
                out.push_str(b);
                out.push('\n');
            }
        } else {
            out.push_str(l);
            out.push('\n');
        }
    }
    out
}

/// Checks a located error: kind, line, the column's display and a piece of the message.
#[track_caller]
fn located(
    result: Result<GravityField, kappa::input::InputError>,
    kind: InputErrorKind,
    line: usize,
    column: Option<&str>,
    says: &str,
) {
    let e = result.expect_err("a malformed file is refused");
    let text = e.to_string();
    assert_eq!((e.kind, e.line), (kind, line), "{text}");
    assert_eq!(
        e.column.as_ref().map(|c| c.to_string()).as_deref(),
        column,
        "{text}"
    );
    assert!(text.contains(says), "`{says}` not in: {text}");
}

#[test]
fn malformed_cof_files_give_located_errors() {
    use InputErrorKind::*;
    let potfield = |gm: &str, r: &str| format!("POTFIELD  3  3  1 {gm} {r} 1.00000000000000e+00");
    let bad = "RECOEF    2  2    2.43926074865630x-06-1.40026639758800e-06";
    located(
        cof(&cof_with(6, Some(bad))),
        Malformed,
        6,
        Some("columns 18-38 (C)"),
        "`2.43926074865630x-06`",
    );
    let bad_s = "RECOEF    2  2    2.43926074865630e-06-1.4002663975880Oe-06";
    located(
        cof(&cof_with(6, Some(bad_s))),
        Malformed,
        6,
        Some("columns 39-59 (S)"),
        "S_nm",
    );
    let m_over_n = "RECOEF    2  3    2.43926074865630e-06-1.40026639758800e-06";
    located(
        cof(&cof_with(6, Some(m_over_n))),
        Malformed,
        6,
        Some("columns 12-14 (m)"),
        "m <= n = 2",
    );
    let twice = "RECOEF    2  0   -4.84165374886470e-04";
    located(
        cof(&cof_with(5, Some(twice))),
        Malformed,
        5,
        Some("columns 12-14 (m)"),
        "already at line 4",
    );
    located(cof(&cof_with(11, None)), Truncated, 10, None, "an END line");
    located(
        cof(&cof_with(10, None)),
        Truncated,
        3,
        None,
        "(3, 3) is missing",
    );
    let gm_km = potfield("3.98600441500000e+05", "6.37813630000000e+06");
    located(
        cof(&cof_with(3, Some(&gm_km))),
        Unsupported,
        3,
        Some("column 5 (GM, m^3/s^2)"),
        "hint: this is km^3/s^2",
    );
    let moon = potfield("4.90280011800000e+12", "1.73800000000000e+06");
    located(
        cof(&cof_with(3, Some(&moon))),
        Unsupported,
        3,
        Some("column 5 (GM, m^3/s^2)"),
        "Earth-centred",
    );
    let r_km = potfield("3.98600441500000e+14", "6.37813630000000e+03");
    located(
        cof(&cof_with(3, Some(&r_km))),
        Unsupported,
        3,
        Some("column 6 (R, m)"),
        "hint: this is km",
    );
    let deeper = "RECOEF    4  0    5.39777068357300e-07";
    located(
        cof(&cof_with(10, Some(deeper))),
        Unsupported,
        10,
        Some("columns 9-11 (n)"),
        "at most 3",
    );
    let nan = format!(
        "RECOEF    3  3   {:>21}{:>21}",
        "NaN", "1.41420398473540e-06"
    );
    located(
        cof(&cof_with(10, Some(&nan))),
        NonFinite,
        10,
        Some("columns 18-38 (C)"),
        "finite",
    );
    let s_zonal = "RECOEF    3  0    9.57170590888000e-07 1.00000000000000e-09";
    located(
        cof(&cof_with(7, Some(s_zonal))),
        Malformed,
        7,
        Some("columns 39-59 (S)"),
        "S_30 = 0",
    );
    let other = "DOTCOEF   2  0    1.16275534000000e-11";
    located(
        cof(&cof_with(5, Some(other))),
        Malformed,
        5,
        Some("columns 1-8 (keyword)"),
        "POTFIELD, RECOEF or END",
    );
    located(
        cof(&cof_with(3, None)),
        Malformed,
        3,
        None,
        "a POTFIELD line before",
    );
    let deg = "POTFIELD  1  1  1 3.98600441500000e+14 6.37813630000000e+06 1.00000000000000e+00";
    located(
        cof(&cof_with(3, Some(deg))),
        Unsupported,
        3,
        Some("columns 9-11 (n)"),
        "2..2190",
    );
    let long = format!(
        "RECOEF    2  0   -4.84165374886470e-04 {}",
        "x".repeat(5000)
    );
    located(
        cof(&cof_with(4, Some(&long))),
        Malformed,
        4,
        None,
        "at most 4096 characters",
    );
    let trailing = format!("{:<59}junk", "RECOEF    2  0   -4.84165374886470e-04");
    located(
        cof(&cof_with(4, Some(&trailing))),
        Malformed,
        4,
        Some("columns 60-63 (beyond S)"),
        "nothing after column 59",
    );
    // CR LF line ends (as in the shipped file) and a # comment are accepted.
    let crlf = cof_with(2, Some("# a hash comment")).replace('\n', "\r\n");
    assert!(
        cof(&crlf)
            .unwrap()
            .terms()
            .eq(cof(SMALL_COF).unwrap().terms())
    );
}

#[test]
fn malformed_icgem_files_give_located_errors() {
    use InputErrorKind::*;
    let no_end = SMALL_GFC.replace("end_of_head", "end_of_header");
    located(gfc(&no_end), Truncated, 23, None, "an end_of_head line");
    located(
        gfc(&gfc_with(7, None)),
        MissingColumn,
        14,
        None,
        "`earth_gravity_constant`",
    );
    let gm = "earth_gravity_constant    0.3986004415D+06";
    located(
        gfc(&gfc_with(7, Some(gm))),
        Unsupported,
        7,
        Some("column 2 (value)"),
        "Earth-centred",
    );
    let product = "product_type              topography";
    located(
        gfc(&gfc_with(5, Some(product))),
        Unsupported,
        5,
        Some("column 2 (value)"),
        "gravity_field",
    );
    let gfct = "gfct   2    0 -0.484165374886470D-03    0.0D+00  0.0 0.0 20050101.0000";
    located(
        gfc(&gfc_with(16, Some(gfct))),
        Unsupported,
        16,
        Some("column 1 (key)"),
        "time-variable",
    );
    let bad = "gfc    2    2  2.43926074865630E-06    -1.40026639758800f-06";
    located(
        gfc(&gfc_with(19, Some(bad))),
        Malformed,
        19,
        Some("column 5 (S)"),
        "`-1.40026639758800f-06`",
    );
    let twice = "gfc    2    1 -1.86987640000000d-10     1.19528010000000D-09";
    located(
        gfc(&gfc_with(19, Some(twice))),
        Malformed,
        19,
        Some("column 3 (m)"),
        "already at line 18",
    );
    let m_over_n = "gfc    3    4  7.21144939823090D-07     1.41420398473540D-06";
    located(
        gfc(&gfc_with(23, Some(m_over_n))),
        Malformed,
        23,
        Some("column 3 (m)"),
        "m <= n = 3",
    );
    located(
        gfc(&gfc_with(23, None)),
        Truncated,
        9,
        None,
        "(3, 3) is missing",
    );
    let c00 = "gfc    0    0  0.9D+00                  0.0D+00";
    located(
        gfc(&gfc_with(16, Some(c00))),
        Unsupported,
        16,
        Some("column 4 (C)"),
        "C_00 = 1",
    );
    let c10 = "gfc    1    0  1.0D-10                  0.0D+00";
    located(
        gfc(&gfc_with(16, Some(c10))),
        Unsupported,
        16,
        Some("column 4 (C)"),
        "geocentric",
    );
    let short = "gfc    2    1 -1.86987640000000d-10";
    located(
        gfc(&gfc_with(18, Some(short))),
        FieldCount,
        18,
        None,
        "gfc n m C S",
    );
    let norm = "norm                      geodesy_4pi";
    located(
        gfc(&gfc_with(10, Some(norm))),
        Unsupported,
        10,
        Some("column 2 (value)"),
        "fully_normalized",
    );
    let degree = "max_degree                100000";
    located(
        gfc(&gfc_with(9, Some(degree))),
        Unsupported,
        9,
        Some("column 2 (value)"),
        "2..2190",
    );
}

// ---------------------------------------------------------------------------------------
// Model lists.

#[test]
fn field_degree_follows_the_field_in_use() {
    // Without a file: 2..8 the typed-in EGM2008, 9..70 the built-in JGM-3.
    for spec in ["field:2", "field:8", "field:9", "field:70"] {
        let models = parse_gravity_models(spec).unwrap();
        assert_eq!(models[1].name(), spec);
    }
    let e = parse_gravity_models("field:71").err().unwrap();
    assert!(e.reason.contains("degree must be 2..70"), "{e}");
    // field:8 is the EGM2008 of earlier versions (its evaluator and coefficients are
    // unchanged: tested bit for bit in the unit tests); field:9 is JGM-3, which to degree 8
    // differs from it by < 6e-10 km/s^2 and adds 1e-9-sized degree 9.
    // With a file: its degree, and its own coefficients in j2, zonal:N and field:N.
    let small = gfc(SMALL_GFC).unwrap();
    assert!(parse_gravity_models_with("field:3,sun", Some(&small)).is_ok());
    let e = parse_gravity_models_with("field:4", Some(&small))
        .err()
        .unwrap();
    assert!(
        e.reason
            .contains("degree must be 2..3 (the degree of JGM-3-test in t.gfc)"),
        "{e}"
    );
    let e = parse_gravity_models_with("zonal:4", Some(&small))
        .err()
        .unwrap();
    assert!(e.reason.contains("degree must be 2..3"), "{e}");
    assert!(parse_gravity_models_with("zonal:3", Some(&small)).is_ok());
    // The overlap check is kept.
    let e = parse_gravity_models_with("field:3,j2", Some(&small))
        .err()
        .unwrap();
    assert!(e.reason.contains("name each force once"), "{e}");
    // j2 from the file is JGM-3's J2, not EGM2008's: they differ by the 2.3e-10 of C20 times
    // sqrt(5); the accelerations by as much relative.
    let ctx = kappa::dynamics::StateContext {
        epoch: hifitime::Epoch::from_gregorian_utc_at_midnight(2024, 3, 1),
        t_s: 0.0,
        r: Vector3::new(5000.0, 3000.0, 4000.0),
        v: Vector3::zeros(),
        mass_kg: 1.0,
        arc_km: 0.0,
        angle_rad: 0.0,
    };
    let from_file = parse_gravity_models_with("j2", Some(&small)).unwrap()[1].acceleration(&ctx);
    let typed = parse_gravity_models("j2").unwrap()[1].acceleration(&ctx);
    let j2_file = -5f64.sqrt() * small.c(2, 0);
    let j2_egm = kappa::dynamics::gravity::Zonal::new(2).j(2);
    for k in 0..3 {
        assert_close(
            "J2 from the file",
            typed[k] * j2_file / j2_egm,
            from_file[k],
            Tolerance::new(1e-15 * typed.norm(), 0.0),
        );
    }
}

#[test]
fn degrees_9_to_70_carry_about_3e_8_km_s2_at_700_km() {
    let r = R_EARTH + 700.0;
    let tail = band(jgm3(), 9, 70);
    let h = SphericalHarmonics::new(&tail, 70, 70);
    let pts = fibonacci_sphere(1500, r);
    let rms = (pts
        .iter()
        .map(|p| h.acceleration(p).norm_squared())
        .sum::<f64>()
        / pts.len() as f64)
        .sqrt();
    // Parseval: the mean over the sphere of |grad Phi_n|^2 is (n+1)(2n+1)/r^2 <Phi_n^2>, and
    // <Phi_n^2> = (GM/r)^2 (R/r)^(2n) sum_m (C_nm^2 + S_nm^2) for fully normalised
    // coefficients; degrees are orthogonal. An independent check of every degree's
    // normalisation.
    let (g, q) = (jgm3().gm_km3_s2() / (r * r), jgm3().radius_km() / r);
    let (mut parseval, mut kaula) = (0.0, 0.0);
    for n in 9..=70usize {
        let nf = n as f64;
        let power: f64 = (0..=n)
            .map(|m| jgm3().c(n, m).powi(2) + jgm3().s(n, m).powi(2))
            .sum();
        let geometry = g * g * q.powi(2 * n as i32) * (nf + 1.0) * (2.0 * nf + 1.0);
        parseval += geometry * power;
        // Kaula's rule: each coefficient ~ 1e-5 / n^2 (Kaula 1966, Theory of Satellite
        // Geodesy).
        kaula += geometry * (2.0 * nf + 1.0) * (1e-5 / (nf * nf)).powi(2);
    }
    let (parseval, kaula) = (parseval.sqrt(), kaula.sqrt());
    // Both 3.128e-8 km/s^2. The 1500-point lattice integrates |a|^2 (harmonics to degree
    // 140, damped by (R/r)^(2n)) to 4e-5 (6000 and 24000 points agree with Parseval to
    // 1e-5); 1e-3 is the tolerance.
    assert_close(
        "RMS of degrees 9..70 at 700 km, against Parseval",
        parseval,
        rms,
        Tolerance::new(0.0, 1e-3),
    );
    // Kaula's rule (4.5e-8 here) is an order of magnitude; the real field is within a
    // factor 3 of it.
    assert!(
        rms > kaula / 3.0 && rms < kaula * 3.0,
        "rms {rms:e}, Kaula {kaula:e}"
    );
    // The issue's "~1e-8 km/s^2" (for degrees 9-30 at 800 km, which are 2.6e-8 on the same
    // lattice): of order 1e-8.
    assert!((1e-8..1e-7).contains(&rms), "rms {rms:e}");
}

// ---------------------------------------------------------------------------------------
// Property tests of the readers.

/// A coefficient as a `.cof` writes it: 15 significant digits, `d.dddddddddddddde-XX`.
fn coefficient_text() -> impl Strategy<Value = String> {
    (any::<bool>(), 1u64..10, 0u64..10u64.pow(14), 3u32..13).prop_map(|(neg, lead, rest, exp)| {
        format!("{}{lead}.{rest:014}e-{exp:02}", if neg { "-" } else { "" })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Random coefficients written as a `.cof` (fixed columns, S touching C when signed) and
    /// as an ICGEM file (D exponents) read to the same values, which are the correctly
    /// rounded values of the written text.
    #[test]
    fn cof_and_icgem_read_the_same_coefficients(
        degree in 2usize..6,
        texts in proptest::collection::vec((coefficient_text(), coefficient_text()), 21),
    ) {
        let mut cof_text = String::from(
            "POTFIELD  5  5  1 3.98600441500000e+14 6.37813630000000e+06 1.00000000000000e+00\n",
        );
        cof_text = cof_text.replacen("  5  5", &format!("{degree:>3}{degree:>3}"), 1);
        let mut gfc_text = String::from(
            "product_type gravity_field\nearth_gravity_constant 3.986004415D+14\n\
             radius 6.3781363D+06\n",
        );
        gfc_text.push_str(&format!("max_degree {degree}\nend_of_head\n"));
        let mut expected = Vec::new();
        let mut k = 0;
        for n in 2..=degree {
            for m in 0..=n {
                let (c, s) = &texts[k % texts.len()];
                k += 1;
                let s = if m == 0 { "" } else { s.as_str() };
                cof_text.push_str(&format!("RECOEF  {n:>3}{m:>3}   {c:>21}{s:>21}\n"));
                let sd = if m == 0 { "0.0".to_string() } else { s.replace('e', "D") };
                gfc_text.push_str(&format!("gfc {n} {m} {} {sd}\n", c.replace('e', "d")));
                let sv = if m == 0 { 0.0 } else { s.parse::<f64>().unwrap() };
                expected.push((n, m, c.parse::<f64>().unwrap(), sv));
            }
        }
        cof_text.push_str("END\n");
        let a = cof(&cof_text).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let b = gfc(&gfc_text).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(a.terms().collect::<Vec<_>>(), expected.clone());
        prop_assert_eq!(b.terms().collect::<Vec<_>>(), expected);
    }

    /// Any one-byte change or lost line in a valid file gives a field or a located error,
    /// never a panic; an error names a line of the file.
    #[test]
    fn damaged_files_never_panic(at in 0usize..2000, byte in 0u8..128, drop_line in any::<bool>()) {
        for (text, parse) in [
            (SMALL_COF, cof as fn(&str) -> Result<GravityField, kappa::input::InputError>),
            (SMALL_GFC, gfc),
        ] {
            let damaged = if drop_line {
                let lines: Vec<&str> = text.lines().collect();
                let skip = at % lines.len();
                lines.iter().enumerate().filter(|(i, _)| *i != skip).map(|(_, l)| format!("{l}\n")).collect()
            } else {
                let mut b = text.as_bytes().to_vec();
                let i = at % b.len();
                b[i] = byte;
                String::from_utf8(b).unwrap()
            };
            if let Err(e) = parse(&damaged) {
                prop_assert!(e.line <= damaged.lines().count() + 1, "{}", e);
            }
        }
    }
}
