//! Earth gravity: two-body, zonal harmonics, and spherical-harmonic fields (the typed-in
//! EGM2008 to degree and order 8, the built-in JGM-3 to 70, or a field read from a file).
//!
//! Three evaluators, each where it serves best:
//! - [`harmonic_acceleration`]: the un-normalised Cunningham recursion for the V_nm, W_nm
//!   functions (Montenbruck & Gill, *Satellite Orbits*, 2000, sec. 3.2.4-3.2.5, eqs.
//!   3.30-3.33). Exact enough to degree 8 (the typed-in EGM2008, whose results it keeps bit for
//!   bit), but its V_nm grow like (2m-1)!! and its de-normalised C_nm shrink like 1/(n+m)!, so
//!   it loses digits and then overflows at high degree; it is limited to [`MAX_DEGREE`].
//! - [`SphericalHarmonics`]: the same recursion on fully normalised V_nm, W_nm, stable to
//!   [`MAX_EVALUATED_DEGREE`] (every file field and JGM-3).
//! - [`zonal_acceleration`]: columns m = 0 and 1 of the Cunningham recursion only, for the
//!   zonal models [`Zonal`] (`j2`, `zonal:N`): no tesseral recursion and no Earth rotation.

use std::cell::RefCell;
use std::sync::Arc;

use hifitime::Epoch;
use nalgebra::{Matrix3, Vector3};

use super::field_file::GravityField;
use super::{ForceModel, MU_EARTH, R_EARTH, StateContext};
use crate::frames::EarthRotation;

/// EGM2008 fully normalised coefficients (n, m, C_nm, S_nm) to degree and order 8, tide-free,
/// GM = 3.986004415e14 m^3/s^2, a = 6378136.3 m. Source: NGA EGM2008 (Pavlis, Holmes, Kenyon
/// & Factor 2012, JGR 117, B04406), ICGEM file `EGM2008.gfc`.
pub const EGM2008: [(usize, usize, f64, f64); 42] = [
    (2, 0, -0.484165143790815e-03, 0.0),
    (2, 1, -0.206615509074176e-09, 0.138441389137979e-08),
    (2, 2, 0.243938357328313e-05, -0.140027370385934e-05),
    (3, 0, 0.957161207093473e-06, 0.0),
    (3, 1, 0.203046201047864e-05, 0.248200415856872e-06),
    (3, 2, 0.904787894809528e-06, -0.619005475177618e-06),
    (3, 3, 0.721321757121568e-06, 0.141434926192941e-05),
    (4, 0, 0.539965866638991e-06, 0.0),
    (4, 1, -0.536157389388867e-06, -0.473567346518086e-06),
    (4, 2, 0.350501623962649e-06, 0.662480026275829e-06),
    (4, 3, 0.990856766672321e-06, -0.200956723567452e-06),
    (4, 4, -0.188519633023033e-06, 0.308803882149194e-06),
    (5, 0, 0.686702913736681e-07, 0.0),
    (5, 1, -0.629211923042529e-07, -0.943698073395769e-07),
    (5, 2, 0.652078043176164e-06, -0.323353192540522e-06),
    (5, 3, -0.451847152328843e-06, -0.214955408306046e-06),
    (5, 4, -0.295328761175629e-06, 0.498070550102351e-07),
    (5, 5, 0.174811795496002e-06, -0.669379935180165e-06),
    (6, 0, -0.149953927978527e-06, 0.0),
    (6, 1, -0.759210081892527e-07, 0.265122593213647e-07),
    (6, 2, 0.486488924604690e-07, -0.373789324523752e-06),
    (6, 3, 0.572451611175653e-07, 0.895201130010730e-08),
    (6, 4, -0.860237937191611e-07, -0.471425573429095e-06),
    (6, 5, -0.267166423703038e-06, -0.536493151500206e-06),
    (6, 6, 0.947068749756882e-08, -0.237382353351005e-06),
    (7, 0, 0.905120844521618e-07, 0.0),
    (7, 1, 0.280887555776673e-06, 0.951259362869275e-07),
    (7, 2, 0.330407993702235e-06, 0.929969290624092e-07),
    (7, 3, 0.250458409225729e-06, -0.217118287729610e-06),
    (7, 4, -0.274993935591631e-06, -0.124058403514343e-06),
    (7, 5, 0.164773255934658e-08, 0.179281782751438e-07),
    (7, 6, -0.358798423464889e-06, 0.151798257443669e-06),
    (7, 7, 0.150746472872675e-08, 0.241068767286303e-07),
    (8, 0, 0.494756003005199e-07, 0.0),
    (8, 1, 0.231607991248329e-07, 0.588974540927606e-07),
    (8, 2, 0.800143604736599e-07, 0.652805043667369e-07),
    (8, 3, -0.193745381715290e-07, -0.859639339125694e-07),
    (8, 4, -0.244360480007096e-06, 0.698072508472777e-07),
    (8, 5, -0.257011477267991e-07, 0.892034891745881e-07),
    (8, 6, -0.659648680031408e-07, 0.308946730783065e-06),
    (8, 7, 0.672569751771483e-07, 0.748686063738231e-07),
    (8, 8, -0.124022771917136e-06, 0.120551889384997e-06),
];

/// Largest degree of the typed-in EGM2008 field and of the un-normalised
/// [`harmonic_acceleration`] (whose work arrays are fixed at this size).
pub const MAX_DEGREE: usize = 8;

/// Largest degree [`SphericalHarmonics`] evaluates (`field:N` with a file of higher degree
/// stops here). The normalised recursion neither overflows nor loses digits at any degree;
/// its one weakness is underflow of the sectorial V_bar_mm ~ cos^m(phi) below 1e-308, which
/// Holmes & Featherstone (2002, J. Geodesy 76, 279-299) rescale away for degrees in the
/// thousands. Up to degree 360 it happens only within 8 deg of the poles, where the terms it
/// drops are smaller than 1e-100 of the field. Degree 360 resolves 55 km on the ground, far
/// finer than any orbit kappa analyses feels.
pub const MAX_EVALUATED_DEGREE: usize = 360;

/// The de-normalisation factor N_nm = sqrt((2 - d_m0)(2n+1)(n-m)!/(n+m)!), C_nm = N_nm C_bar_nm
/// (Montenbruck & Gill eq. 3.39). For n + m > 170, (n-m)!/(n+m)! leaves the normal f64
/// range: use fully normalised coefficients there.
pub fn normalisation(n: usize, m: usize) -> f64 {
    let mut ratio = 1.0; // (n-m)! / (n+m)!
    for k in (n - m + 1)..=(n + m) {
        ratio /= k as f64;
    }
    let delta = if m == 0 { 1.0 } else { 2.0 };
    (delta * (2 * n + 1) as f64 * ratio).sqrt()
}

/// Un-normalised C, S to degree `nmax` and order `mmax` (both at most [`MAX_DEGREE`]),
/// indexed \[n\]\[m\].
#[derive(Debug, Clone)]
pub struct Coefficients {
    pub c: Vec<Vec<f64>>,
    pub s: Vec<Vec<f64>>,
    pub nmax: usize,
    pub mmax: usize,
}

impl Coefficients {
    /// EGM2008 truncated at degree `nmax`, order `mmax`.
    pub fn egm2008(nmax: usize, mmax: usize) -> Coefficients {
        let mut c = vec![vec![0.0; MAX_DEGREE + 2]; MAX_DEGREE + 2];
        let mut s = c.clone();
        for &(n, m, cn, sn) in &EGM2008 {
            if n <= nmax && m <= mmax {
                let f = normalisation(n, m);
                c[n][m] = cn * f;
                s[n][m] = sn * f;
            }
        }
        Coefficients { c, s, nmax, mmax }
    }

    /// A field's coefficients, de-normalised, truncated at degree `nmax` and order `mmax`.
    ///
    /// # Panics
    /// If `nmax` exceeds [`MAX_DEGREE`] or `mmax` exceeds `nmax`.
    pub fn from_field(field: &GravityField, nmax: usize, mmax: usize) -> Coefficients {
        assert!(
            nmax <= MAX_DEGREE && mmax <= nmax,
            "degree {nmax}, order {mmax}"
        );
        let mut c = vec![vec![0.0; MAX_DEGREE + 2]; MAX_DEGREE + 2];
        let mut s = c.clone();
        for (n, m, cn, sn) in field.terms() {
            if n <= nmax && m <= mmax {
                let f = normalisation(n, m);
                c[n][m] = cn * f;
                s[n][m] = sn * f;
            }
        }
        Coefficients { c, s, nmax, mmax }
    }

    /// The un-normalised zonal J_n = -C_n0.
    pub fn j(&self, n: usize) -> f64 {
        -self.c[n][0]
    }
}

/// Acceleration of the harmonics n = 2..nmax (without the central term) at `r` in the
/// body-fixed frame of the coefficients (Montenbruck & Gill eq. 3.33).
pub fn harmonic_acceleration(
    coef: &Coefficients,
    r: &Vector3<f64>,
    mu: f64,
    radius: f64,
) -> Vector3<f64> {
    let nmax = coef.nmax;
    let size = nmax + 2;
    let mut v = [[0.0f64; MAX_DEGREE + 3]; MAX_DEGREE + 3];
    let mut w = [[0.0f64; MAX_DEGREE + 3]; MAX_DEGREE + 3];
    let r2 = r.norm_squared();
    let rho = radius * radius / r2;
    let (x0, y0, z0) = (radius * r.x / r2, radius * r.y / r2, radius * r.z / r2);
    v[0][0] = radius / r2.sqrt();
    w[0][0] = 0.0;
    for m in 0..size {
        if m > 0 {
            let f = (2 * m - 1) as f64;
            v[m][m] = f * (x0 * v[m - 1][m - 1] - y0 * w[m - 1][m - 1]);
            w[m][m] = f * (x0 * w[m - 1][m - 1] + y0 * v[m - 1][m - 1]);
        }
        if m + 1 < size {
            let f = (2 * m + 1) as f64;
            v[m + 1][m] = f * z0 * v[m][m];
            w[m + 1][m] = f * z0 * w[m][m];
        }
        for n in (m + 2)..size {
            let a = (2 * n - 1) as f64 / (n - m) as f64;
            let b = (n + m - 1) as f64 / (n - m) as f64;
            v[n][m] = a * z0 * v[n - 1][m] - b * rho * v[n - 2][m];
            w[n][m] = a * z0 * w[n - 1][m] - b * rho * w[n - 2][m];
        }
    }
    let (mut ax, mut ay, mut az) = (0.0, 0.0, 0.0);
    for n in 2..=nmax {
        for m in 0..=n.min(coef.mmax) {
            let (c, s) = (coef.c[n][m], coef.s[n][m]);
            if m == 0 {
                ax -= c * v[n + 1][1];
                ay -= c * w[n + 1][1];
                az -= (n + 1) as f64 * c * v[n + 1][0];
            } else {
                let fac = ((n - m + 2) * (n - m + 1)) as f64;
                ax += 0.5 * (-c * v[n + 1][m + 1] - s * w[n + 1][m + 1])
                    + 0.5 * fac * (c * v[n + 1][m - 1] + s * w[n + 1][m - 1]);
                ay += 0.5 * (-c * w[n + 1][m + 1] + s * v[n + 1][m + 1])
                    + 0.5 * fac * (-c * w[n + 1][m - 1] + s * v[n + 1][m - 1]);
                az += (n - m + 1) as f64 * (-c * v[n + 1][m] - s * w[n + 1][m]);
            }
        }
    }
    Vector3::new(ax, ay, az) * (mu / (radius * radius))
}

/// Acceleration of the zonal harmonics n = 2..`c_n0.len() - 1` (un-normalised C_n0 indexed by
/// n; entries 0 and 1 unused) at `r` in a frame whose z axis is the field's pole: columns
/// m = 0 and 1 of the Cunningham recursion (Montenbruck & Gill eqs. 3.30-3.33), the only ones
/// a zonal term reads, generated row by row without storage. The operations are those of
/// [`harmonic_acceleration`] with `mmax = 0`, in the same order, so the two agree bit for bit
/// (tested). The un-normalised zonal recursion is stable at any degree: V_n0 is
/// (R/r)^(n+1) P_n, bounded by 1, and V_n1, W_n1 by n + 1.
pub fn zonal_acceleration(c_n0: &[f64], r: &Vector3<f64>, mu: f64, radius: f64) -> Vector3<f64> {
    let nmax = c_n0.len().saturating_sub(1);
    let r2 = r.norm_squared();
    let rho = radius * radius / r2;
    let (x0, y0, z0) = (radius * r.x / r2, radius * r.y / r2, radius * r.z / r2);
    let v00 = radius / r2.sqrt();
    let w00 = 0.0;
    // Rows k - 2 and k - 1 of column 0 (V) and column 1 (V, W).
    let mut v0 = [v00, 1.0 * z0 * v00];
    let v11 = 1.0 * (x0 * v00 - y0 * w00);
    let w11 = 1.0 * (x0 * w00 + y0 * v00);
    let mut v1 = [v11, 3.0 * z0 * v11];
    let mut w1 = [w11, 3.0 * z0 * w11];
    let (mut ax, mut ay, mut az) = (0.0, 0.0, 0.0);
    for k in 2..=nmax + 1 {
        let a = (2 * k - 1) as f64 / k as f64;
        let b = (k - 1) as f64 / k as f64;
        let v0k = a * z0 * v0[1] - b * rho * v0[0];
        // Column 1, row k: row 2 is the start (3 z0 V_11), held in v1[1]; rows from 3 recur.
        let (v1k, w1k) = if k == 2 {
            (v1[1], w1[1])
        } else {
            let a = (2 * k - 1) as f64 / (k - 1) as f64;
            let b = k as f64 / (k - 1) as f64;
            let v = a * z0 * v1[1] - b * rho * v1[0];
            let w = a * z0 * w1[1] - b * rho * w1[0];
            v1 = [v1[1], v];
            w1 = [w1[1], w];
            (v, w)
        };
        v0 = [v0[1], v0k];
        let n = k - 1;
        if n >= 2 {
            let c = c_n0[n];
            ax -= c * v1k;
            ay -= c * w1k;
            az -= (n + 1) as f64 * c * v0k;
        }
    }
    Vector3::new(ax, ay, az) * (mu / (radius * radius))
}

/// The potential energy per unit mass of the zonal harmonics n = 2.. (as in
/// [`zonal_acceleration`]), km^2/s^2: Phi = -(mu/R) sum_n C_n0 V_n0, so that a = -grad Phi.
pub fn zonal_potential(c_n0: &[f64], r: &Vector3<f64>, mu: f64, radius: f64) -> f64 {
    let r2 = r.norm_squared();
    let rho = radius * radius / r2;
    let z0 = radius * r.z / r2;
    let mut v = [radius / r2.sqrt(), 0.0];
    v[1] = z0 * v[0];
    let mut u = 0.0;
    for n in 2..c_n0.len() {
        let a = (2 * n - 1) as f64 / n as f64;
        let b = (n - 1) as f64 / n as f64;
        let vn = a * z0 * v[1] - b * rho * v[0];
        v = [v[1], vn];
        u += c_n0[n] * vn;
    }
    -mu / radius * u
}

/// One coefficient of [`SphericalHarmonics`] with the factors of its acceleration terms
/// folded in (one cache line per term).
#[derive(Debug, Clone, Copy, Default)]
struct Term {
    /// C_bar, S_bar times the factor of the V_(n+1, m+1) terms.
    cu: f64,
    su: f64,
    /// C_bar, S_bar times the factor of the V_(n+1, m-1) terms (0 for m = 0).
    cd: f64,
    sd: f64,
    /// C_bar, S_bar times the factor of the V_(n+1, m) term (z).
    cz: f64,
    sz: f64,
    /// C_bar, S_bar (the potential).
    c: f64,
    s: f64,
}

thread_local! {
    /// Work space of [`SphericalHarmonics`]: four columns of V and W, grown once per thread
    /// to the largest degree met, so that an evaluation allocates nothing.
    static SCRATCH: RefCell<Vec<[f64; 2]>> = const { RefCell::new(Vec::new()) };
}

/// A spherical-harmonic field truncated at a degree and order, evaluated with the Cunningham
/// recursion on fully normalised functions.
///
/// With V_bar_nm + i W_bar_nm = (R/r)^(n+1) P_bar_nm(sin phi) e^(i m lambda) (P_bar fully
/// normalised, P_bar = P / N_nm with N_nm of [`normalisation`]), the recursions of Montenbruck &
/// Gill eqs. 3.30-3.31 become
///
/// ```text
/// V_bar_mm       = f_m (x0 V_bar_m-1,m-1 - y0 W_bar_m-1,m-1),  f_1 = sqrt 3, f_m = sqrt((2m+1)/(2m))
/// V_bar_m+1,m    = sqrt(2m+3) z0 V_bar_mm
/// V_bar_nm       = a_nm z0 V_bar_n-1,m - b_nm rho V_bar_n-2,m
///   a_nm = sqrt((2n-1)(2n+1) / ((n-m)(n+m)))
///   b_nm = sqrt((2n+1)(n+m-1)(n-m-1) / ((2n-3)(n+m)(n-m)))
/// ```
///
/// (x0, y0, z0) = R r / r^2, rho = R^2 / r^2; the W_bar likewise. These are the standard
/// normalised column recursions (the "forward column" method of Holmes & Featherstone 2002,
/// J. Geodesy 76, 279-299, there for P_bar alone) carried on the Cartesian V, W of
/// Cunningham (1970, Celestial Mechanics 2, 207-216) as in Montenbruck & Gill; every
/// |V_bar_nm| stays below sqrt(2(2n+1)) (R/r)^(n+1), so nothing overflows and no digits are
/// lost to de-normalisation. The acceleration, eq. 3.33 with
/// C_nm V_n+1,k = C_bar_nm V_bar_n+1,k N_nm / N_n+1,k:
///
/// ```text
/// m = 0: ax = -g C_bar V_bar_n+1,1,  ay = -g C_bar W_bar_n+1,1,   g = sqrt((2n+1)(n+1)(n+2) / (2(2n+3)))
/// m > 0: ax = -u (C_bar V_bar_n+1,m+1 + S_bar W_bar_n+1,m+1) + d (C_bar V_bar_n+1,m-1 + S_bar W_bar_n+1,m-1)
///        ay =  u (S_bar V_bar_n+1,m+1 - C_bar W_bar_n+1,m+1) + d (S_bar V_bar_n+1,m-1 - C_bar W_bar_n+1,m-1)
///   u = sqrt((2n+1)(n+m+1)(n+m+2) / (2n+3)) / 2,  d = sqrt(k (2n+1)(n-m+1)(n-m+2) / (2n+3)) / 2, k = 2 if m = 1 else 1
/// all m: az = -z (C_bar V_bar_n+1,m + S_bar W_bar_n+1,m),  z = sqrt((2n+1)(n+m+1)(n-m+1) / (2n+3))
/// ```
///
/// times GM / R^2. Columns are generated two at a time in order m = 0, 1, ..., order + 1
/// (their recursions interleaved) and order m's terms are summed once column m + 1 exists, so
/// only four columns are kept (O(degree) work space, per thread, grown once: an evaluation
/// allocates nothing). Cost: about 30 floating-point
/// operations per (n, m), no trigonometry, one square root per evaluation: 0.24 us at degree
/// 8, 12 us at 70, 37 us at 120 (`cargo bench --bench gravity`, a shared 2-core AMD EPYC).
///
/// **GM and R.** The harmonics use the field's own GM and R, to which its C_bar, S_bar refer.
/// kappa's central term is always [`TwoBody`] with [`MU_EARTH`] (one central term for every
/// model list, so that runs with different fields differ only by their harmonics). For a field
/// whose GM differs from MU_EARTH, the sum MU_EARTH/r + harmonics(GM_file, R_file) is the
/// file's own field except for its central term, GM_file/r: in MU_EARTH's terms, the file's
/// C_bar_nm scaled by GM_file / MU_EARTH, each harmonic exactly as the file defines it. The
/// readers admit a GM within 1e-5 of the Earth's (published fields are within 2e-8 of
/// MU_EARTH); a 2e-8 difference is 3e-13 km/s^2 on J2 in LEO, against 1.6e-10 km/s^2 had the
/// central term taken the file's GM instead.
#[derive(Debug, Clone)]
pub struct SphericalHarmonics {
    degree: usize,
    order: usize,
    gm_km3_s2: f64,
    radius_km: f64,
    /// f_k of the sectorial step, k = 0..=order + 1 (entry 0 unused).
    diag: Vec<f64>,
    /// sqrt(2k + 3), k = 0..=order + 1.
    sub: Vec<f64>,
    /// (a_nk, b_nk) for k = 0..=order + 1, n = k + 2..=degree + 1; column k from rec_start[k].
    rec: Vec<(f64, f64)>,
    rec_start: Vec<usize>,
    /// Terms for m = 0..=order, n = m..=degree; column m from term_start[m].
    terms: Vec<Term>,
    term_start: Vec<usize>,
}

impl SphericalHarmonics {
    /// `field` truncated at `degree` and `order`.
    ///
    /// # Panics
    /// If `degree` exceeds the field's degree or [`MAX_EVALUATED_DEGREE`], or `order` exceeds
    /// `degree` (the model parser checks these first).
    pub fn new(field: &GravityField, degree: usize, order: usize) -> SphericalHarmonics {
        assert!(
            degree <= field.degree() && degree <= MAX_EVALUATED_DEGREE && order <= degree,
            "degree {degree}, order {order} of a field of degree {}",
            field.degree()
        );
        let sqrt = |x: f64| x.sqrt();
        let top = degree + 1;
        let kmax = order + 1;
        let mut diag = vec![0.0; kmax + 1];
        let mut sub = vec![0.0; kmax + 1];
        let mut rec = Vec::new();
        let mut rec_start = Vec::with_capacity(kmax + 1);
        for k in 0..=kmax {
            let kf = k as f64;
            diag[k] = match k {
                0 => 0.0,
                1 => sqrt(3.0),
                _ => sqrt((2.0 * kf + 1.0) / (2.0 * kf)),
            };
            sub[k] = sqrt(2.0 * kf + 3.0);
            rec_start.push(rec.len());
            for n in k + 2..=top {
                let (nf, kf) = (n as f64, k as f64);
                let a = sqrt((2.0 * nf - 1.0) * (2.0 * nf + 1.0) / ((nf - kf) * (nf + kf)));
                let b = sqrt(
                    (2.0 * nf + 1.0) * (nf + kf - 1.0) * (nf - kf - 1.0)
                        / ((2.0 * nf - 3.0) * (nf + kf) * (nf - kf)),
                );
                rec.push((a, b));
            }
        }
        let mut terms = Vec::new();
        let mut term_start = Vec::with_capacity(order + 1);
        for m in 0..=order {
            term_start.push(terms.len());
            for n in m..=degree {
                let (c, s) = if n >= 2 {
                    (field.c(n, m), field.s(n, m))
                } else {
                    (0.0, 0.0)
                };
                let (nf, mf) = (n as f64, m as f64);
                let q = (2.0 * nf + 1.0) / (2.0 * nf + 3.0);
                let z = sqrt(q * (nf + mf + 1.0) * (nf - mf + 1.0));
                let (up, down) = if m == 0 {
                    (sqrt(q * (nf + 1.0) * (nf + 2.0) / 2.0), 0.0)
                } else {
                    let k = if m == 1 { 2.0 } else { 1.0 };
                    (
                        0.5 * sqrt(q * (nf + mf + 1.0) * (nf + mf + 2.0)),
                        0.5 * sqrt(k * q * (nf - mf + 1.0) * (nf - mf + 2.0)),
                    )
                };
                terms.push(Term {
                    cu: c * up,
                    su: s * up,
                    cd: c * down,
                    sd: s * down,
                    cz: c * z,
                    sz: s * z,
                    c,
                    s,
                });
            }
        }
        SphericalHarmonics {
            degree,
            order,
            gm_km3_s2: field.gm_km3_s2(),
            radius_km: field.radius_km(),
            diag,
            sub,
            rec,
            rec_start,
            terms,
            term_start,
        }
    }

    /// The degree.
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// The order.
    pub fn order(&self) -> usize {
        self.order
    }

    /// The acceleration of the harmonics n = 2..=degree (without the central term), km/s^2, at
    /// `r` (km) in the field's body-fixed frame.
    pub fn acceleration(&self, r: &Vector3<f64>) -> Vector3<f64> {
        self.with_scratch(|s| self.evaluate::<false>(r, s).0)
    }

    /// The potential energy per unit mass of the harmonics n = 2..=degree, km^2/s^2, at `r`
    /// (km, body-fixed): Phi = -(GM/R) sum (C_bar V_bar_nm + S_bar W_bar_nm), so that the
    /// [`acceleration`](Self::acceleration) is -grad Phi (the geodesists' U is -Phi).
    pub fn potential(&self, r: &Vector3<f64>) -> f64 {
        self.with_scratch(|s| self.evaluate::<true>(r, s).1)
    }

    /// Acceleration and potential together.
    pub fn acceleration_and_potential(&self, r: &Vector3<f64>) -> (Vector3<f64>, f64) {
        self.with_scratch(|s| self.evaluate::<true>(r, s))
    }

    fn with_scratch<T>(&self, f: impl FnOnce(&mut [[f64; 2]]) -> T) -> T {
        let len = 4 * (self.degree + 2);
        SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut v) => {
                if v.len() < len {
                    v.resize(len, [0.0; 2]);
                }
                f(&mut v[..len])
            }
            // Re-entered on this thread (not done by kappa): a private work space.
            Err(_) => f(&mut vec![[0.0; 2]; len]),
        })
    }

    fn evaluate<const POTENTIAL: bool>(
        &self,
        r: &Vector3<f64>,
        ring: &mut [[f64; 2]],
    ) -> (Vector3<f64>, f64) {
        let top = self.degree + 1;
        let rows = top + 1;
        let re = self.radius_km;
        let r2 = r.norm_squared();
        let rho = re * re / r2;
        let (x0, y0, z0) = (re * r.x / r2, re * r.y / r2, re * r.z / r2);
        let sectorial = |k: usize, [sv, sw]: [f64; 2]| {
            let f = self.diag[k];
            [f * (x0 * sv - y0 * sw), f * (x0 * sw + y0 * sv)]
        };
        // One step of a column's recursion: row n from rows n - 1 (p1) and n - 2 (p2).
        let step = |(an, bn): (f64, f64), p1: [f64; 2], p2: [f64; 2]| {
            let (az0, brho) = (an * z0, bn * rho);
            [az0 * p1[0] - brho * p2[0], az0 * p1[1] - brho * p2[1]]
        };
        let kmax = self.order + 1;
        let mut acc = [0.0f64; 4];
        // Columns k and k + 1 of V, W (pairs) into their slots of a ring of four, their two
        // recursions interleaved (each a chain of dependent products: two at once keep the
        // multipliers busy; every value is made by the same operations as alone), then the
        // orders m = k - 1 and m = k summed in order, each reading columns m - 1..=m + 1.
        let mut s_k = [re / r2.sqrt(), 0.0];
        let mut k = 0;
        while k <= kmax {
            if k > 0 {
                s_k = sectorial(k, s_k);
            }
            // A pair's second column exists up to the order (kmax <= top: it always has its
            // sectorial row).
            let pair = k < kmax;
            let s_next = if pair {
                sectorial(k + 1, s_k)
            } else {
                [0.0; 2]
            };
            // k is even: columns k and k + 1 take slots 0 and 1 or 2 and 3.
            let (x, y) = ring.split_at_mut((k % 4 + 1) * rows);
            let (a, b) = (&mut x[(k % 4) * rows..], &mut y[..rows]);
            a[k] = s_k;
            if pair {
                b[k + 1] = s_next;
            }
            if k < top {
                let f = self.sub[k] * z0;
                let ra = &self.rec[self.rec_start[k]..];
                let (mut p1, mut p2) = ([f * s_k[0], f * s_k[1]], s_k);
                a[k + 1] = p1;
                let mut n = k + 2;
                if n <= top {
                    let next = step(ra[0], p1, p2);
                    a[n] = next;
                    (p2, p1) = (p1, next);
                    if pair {
                        let g = self.sub[k + 1] * z0;
                        let rb = &self.rec[self.rec_start[k + 1]..];
                        let (mut q1, mut q2) = ([g * s_next[0], g * s_next[1]], s_next);
                        b[n] = q1;
                        n += 1;
                        for ((slot_a, slot_b), (&ca, &cb)) in a[n..=top]
                            .iter_mut()
                            .zip(b[n..=top].iter_mut())
                            .zip(ra[1..].iter().zip(rb))
                        {
                            let next = step(ca, p1, p2);
                            *slot_a = next;
                            (p2, p1) = (p1, next);
                            let nb = step(cb, q1, q2);
                            *slot_b = nb;
                            (q2, q1) = (q1, nb);
                        }
                    } else {
                        for (slot, &ca) in a[n + 1..=top].iter_mut().zip(&ra[1..]) {
                            let next = step(ca, p1, p2);
                            *slot = next;
                            (p2, p1) = (p1, next);
                        }
                    }
                }
            }
            if k > 0 {
                self.order_sum::<POTENTIAL>(ring, rows, k - 1, &mut acc);
            }
            if pair {
                self.order_sum::<POTENTIAL>(ring, rows, k, &mut acc);
            }
            // Column k + 1's sectorial value, which the next pair's first step continues.
            s_k = s_next;
            k += 2;
        }
        let [ax, ay, az, u] = acc;
        let g = self.gm_km3_s2 / (re * re);
        (Vector3::new(ax, ay, az) * g, -self.gm_km3_s2 / re * u)
    }

    /// Order m's terms, rows n = max(m, 2)..=degree, added to (ax, ay, az, u): they read rows
    /// n + 1 of columns m - 1, m, m + 1 (and row n of column m for the potential) of the ring
    /// of four.
    #[inline(always)]
    fn order_sum<const POTENTIAL: bool>(
        &self,
        ring: &[[f64; 2]],
        rows: usize,
        m: usize,
        acc: &mut [f64; 4],
    ) {
        let first = m.max(2);
        if first > self.degree {
            return;
        }
        let [mut ax, mut ay, mut az, mut u] = *acc;
        let len = self.degree + 1 - first;
        let slot = |j: usize, row: usize| &ring[(j % 4) * rows + row..][..len];
        let terms = &self.terms[self.term_start[m] + first - m..][..len];
        let (own, mid, hi) = (slot(m, first), slot(m, first + 1), slot(m + 1, first + 1));
        if m == 0 {
            for (((t, o), v0), vp) in terms.iter().zip(own).zip(mid).zip(hi) {
                ax -= t.cu * vp[0];
                ay -= t.cu * vp[1];
                az -= t.cz * v0[0];
                if POTENTIAL {
                    u += t.c * o[0];
                }
            }
        } else {
            let lo = slot(m - 1, first + 1);
            let rows_of_m = terms.iter().zip(own).zip(lo).zip(mid).zip(hi);
            for ((((t, o), vm), v0), vp) in rows_of_m {
                ax += t.cd * vm[0] + t.sd * vm[1] - t.cu * vp[0] - t.su * vp[1];
                ay += t.sd * vm[0] - t.cd * vm[1] + t.su * vp[0] - t.cu * vp[1];
                az -= t.cz * v0[0] + t.sz * v0[1];
                if POTENTIAL {
                    u += t.c * o[0] + t.s * o[1];
                }
            }
        }
        *acc = [ax, ay, az, u];
    }
}

/// Point-mass gravity a = -mu r / |r|^3.
#[derive(Debug, Clone, Copy)]
pub struct TwoBody {
    /// km^3/s^2.
    pub mu: f64,
}

impl ForceModel for TwoBody {
    fn name(&self) -> String {
        "two-body".into()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let r = ctx.r.norm();
        -self.mu / (r * r * r) * ctx.r
    }

    fn partials(&self, ctx: &StateContext) -> (Matrix3<f64>, Matrix3<f64>) {
        let r = ctx.r.norm();
        let u = ctx.r / r;
        let dr = -self.mu / (r * r * r) * (Matrix3::identity() - 3.0 * u * u.transpose());
        (dr, Matrix3::zeros())
    }
}

/// The gradient d a / d r of the J2 acceleration, in closed form (the Hessian of the J2
/// potential): with k = -3/2 J2 mu R^2 and a = k (r / r^5 - 5 z^2 r / r^7 + 2 z e_z / r^5),
/// J_ij = k (delta_ij (1 / r^5 - 5 z^2 / r^7) - 5 r_i r_j / r^7 + 35 z^2 r_i r_j / r^9
/// - 10 z (r_i delta_jz + delta_iz r_j) / r^7 + 2 delta_iz delta_jz / r^5). Symmetric.
pub fn j2_gradient(j2: f64, mu: f64, radius: f64, r: &Vector3<f64>) -> Matrix3<f64> {
    let r2 = r.norm_squared();
    let rn = r2.sqrt();
    let r5 = r2 * r2 * rn;
    let r7 = r5 * r2;
    let r9 = r7 * r2;
    let z = r.z;
    let k = -1.5 * j2 * mu * radius * radius;
    let ez = Vector3::z();
    let rr = r * r.transpose();
    let cross = r * ez.transpose() + ez * r.transpose();
    let mut m = Matrix3::identity() * (1.0 / r5 - 5.0 * z * z / r7);
    m += rr * (35.0 * z * z / r9 - 5.0 / r7);
    m -= cross * (10.0 * z / r7);
    m[(2, 2)] += 2.0 / r5;
    m * k
}

/// Zonal harmonics J2..Jn about the inertial z axis (the Earth's pole, ignoring
/// precession-nutation: the pole of date and the EME2000 z differ by < 0.1 deg over decades,
/// which tilts the J2 force by as much; use [`Field`] when that matters). Evaluated by
/// [`zonal_acceleration`]: no Earth rotation and no tesseral recursion.
#[derive(Debug, Clone)]
pub struct Zonal {
    pub degree: usize,
    /// Un-normalised C_n0, n = 0..=degree (0 and 1 unused).
    c_n0: Vec<f64>,
    gm_km3_s2: f64,
    radius_km: f64,
}

impl Zonal {
    /// J2 to J`degree` (2..=6) of the typed-in EGM2008, with [`MU_EARTH`] and [`R_EARTH`].
    pub fn new(degree: usize) -> Zonal {
        let coef = Coefficients::egm2008(degree, 0);
        Zonal {
            degree,
            c_n0: (0..=degree).map(|n| coef.c[n][0]).collect(),
            gm_km3_s2: MU_EARTH,
            radius_km: R_EARTH,
        }
    }

    /// J2 to J`degree` of `field`, with the field's GM and R (see [`SphericalHarmonics`] on
    /// GM).
    ///
    /// # Panics
    /// If `degree` is below 2 or above the field's degree.
    pub fn from_field(field: &GravityField, degree: usize) -> Zonal {
        assert!(
            (2..=field.degree()).contains(&degree),
            "zonal degree {degree}"
        );
        Zonal {
            degree,
            c_n0: (0..=degree)
                .map(|n| field.c(n, 0) * normalisation(n, 0))
                .collect(),
            gm_km3_s2: field.gm_km3_s2(),
            radius_km: field.radius_km(),
        }
    }

    /// J_n of the model.
    pub fn j(&self, n: usize) -> f64 {
        -self.c_n0[n]
    }

    /// The gradient of the model's J2 term alone, in closed form ([`j2_gradient`]).
    pub fn j2_gradient(&self, r: &Vector3<f64>) -> Matrix3<f64> {
        j2_gradient(self.j(2), self.gm_km3_s2, self.radius_km, r)
    }

    /// The potential energy per unit mass of the zonal terms at `ctx`, km^2/s^2 (a = -grad Phi).
    pub fn potential(&self, ctx: &StateContext) -> f64 {
        zonal_potential(&self.c_n0, &ctx.r, self.gm_km3_s2, self.radius_km)
    }
}

impl ForceModel for Zonal {
    fn name(&self) -> String {
        if self.degree == 2 {
            "j2".into()
        } else {
            format!("zonal:{}", self.degree)
        }
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        zonal_acceleration(&self.c_n0, &ctx.r, self.gm_km3_s2, self.radius_km)
    }

    /// J2 alone in closed form; higher degrees by the default's differences in position
    /// only (the field does not depend on velocity).
    fn partials(&self, ctx: &StateContext) -> (Matrix3<f64>, Matrix3<f64>) {
        if self.degree == 2 {
            return (self.j2_gradient(&ctx.r), Matrix3::zeros());
        }
        super::position_partials(&ctx.r, |r| {
            zonal_acceleration(&self.c_n0, r, self.gm_km3_s2, self.radius_km)
        })
    }
}

/// The step of the [`Field`]'s precession-nutation nodes, s: precession-nutation changes by
/// < 5e-8 rad in an hour (precession 2.8e-8 rad/h, the 18.6-year nutation 2.8e-8 rad/h at
/// most), so it is taken at the nearest whole TAI hour (at most 2.5e-8 rad off); the Earth
/// rotation angle is computed at every call. A function of the epoch alone, whatever the
/// order of the calls and the thread (it was a cache refreshed from the first epoch of each
/// hour, which parallel fits at different epochs refilled at every call).
const ROTATION_NODE_S: f64 = 3600.0;

/// The most nodes [`ROTATION_NODES`] keeps per thread (about 170 days of hours, 0.7 MB): an
/// analysis integrates the same span again and again (segments, trials, candidates), and a
/// node's precession-nutation series costs about 1,600 sines and cosines.
const ROTATION_NODES_KEPT: usize = 4096;

thread_local! {
    /// The nodes' rotations computed on this thread (each a pure function of its node),
    /// cleared when it holds [`ROTATION_NODES_KEPT`].
    static ROTATION_NODES: std::cell::RefCell<std::collections::HashMap<i64, EarthRotation>> =
        std::cell::RefCell::new(std::collections::HashMap::new());
    /// The node read last on this thread (consecutive calls nearly always share it).
    static ROTATION_LAST: std::cell::Cell<Option<(i64, EarthRotation)>> =
        const { std::cell::Cell::new(None) };
}

/// A spherical-harmonic field to degree and order `degree` without its central term,
/// evaluated in the Earth-fixed frame (ITRS with UT1 = UTC and no polar motion: simulated and
/// analysed data use the same convention) and rotated to the GCRF.
///
/// [`Field::new`] (degree 2..=8) is the typed-in EGM2008 with the un-normalised
/// [`harmonic_acceleration`], as in earlier versions of kappa, bit for bit; [`Field::from_field`]
/// is any [`GravityField`] with [`SphericalHarmonics`]. The two evaluators agree to 1e-15
/// relative on the same coefficients (test `normalised_recursion_matches_cunningham`).
#[derive(Debug)]
pub struct Field {
    pub degree: usize,
    /// The field's name, for reports.
    field_name: String,
    harmonics: SphericalHarmonics,
    /// The un-normalised coefficients, when the Cunningham evaluator is used.
    cunningham: Option<Coefficients>,
    /// The field the harmonics come from (for [`Field::along_path`]).
    source: Arc<GravityField>,
}

impl Field {
    /// The typed-in EGM2008 to degree and order `degree` (2..=8).
    pub fn new(degree: usize) -> Field {
        let egm = GravityField::egm2008();
        Field {
            degree,
            field_name: egm.name().into(),
            harmonics: SphericalHarmonics::new(&egm, degree, degree),
            cunningham: Some(Coefficients::egm2008(degree, degree)),
            source: Arc::new(egm),
        }
    }

    /// `field` to degree and order `degree`, with the field's GM and R.
    ///
    /// # Panics
    /// If `degree` exceeds the field's degree or [`MAX_EVALUATED_DEGREE`].
    pub fn from_field(field: &GravityField, degree: usize) -> Field {
        Field::of_shared(Arc::new(field.clone()), degree)
    }

    fn of_shared(field: Arc<GravityField>, degree: usize) -> Field {
        Field {
            degree,
            field_name: field.name().into(),
            harmonics: SphericalHarmonics::new(&field, degree, degree.min(field.order())),
            cunningham: None,
            source: field,
        }
    }

    /// The same field truncated at `degree` (at most this one's), sharing its coefficients.
    pub fn truncated(&self, degree: usize) -> Field {
        match self.cunningham {
            Some(_) => Field::new(degree.min(self.degree)),
            None => Field::of_shared(self.source.clone(), degree.min(self.degree)),
        }
    }

    /// The name of the field (`EGM2008 (degree 8, typed in)`, `JGM-3`, a file's model name).
    pub fn field_name(&self) -> &str {
        &self.field_name
    }

    /// The acceleration at `r` (km) in the Earth-fixed frame, km/s^2, Earth-fixed.
    pub fn acceleration_fixed(&self, r: &Vector3<f64>) -> Vector3<f64> {
        match &self.cunningham {
            Some(coef) => harmonic_acceleration(coef, r, MU_EARTH, R_EARTH),
            None => self.harmonics.acceleration(r),
        }
    }

    /// The potential energy per unit mass of the harmonics at `ctx`, km^2/s^2 (a = -grad Phi;
    /// the central term is [`TwoBody`]'s, -mu/r).
    pub fn potential(&self, ctx: &StateContext) -> f64 {
        let m = self.rotation(ctx.epoch).itrs_to_gcrs();
        self.harmonics.potential(&(m.transpose() * ctx.r))
    }

    /// The Earth's orientation at `epoch` (the same for every field: its precession-nutation
    /// kept per thread and hour, its rotation angle computed at the epoch).
    pub(crate) fn rotation(&self, epoch: Epoch) -> EarthRotation {
        let node = (epoch.to_tai_seconds() / ROTATION_NODE_S).round() as i64;
        let last = ROTATION_LAST.get().filter(|(k, _)| *k == node);
        let mut rot = last.map(|(_, r)| r).unwrap_or_else(|| {
            ROTATION_NODES.with_borrow_mut(|nodes| {
                if let Some(r) = nodes.get(&node) {
                    ROTATION_LAST.set(Some((node, *r)));
                    return *r;
                }
                if nodes.len() >= ROTATION_NODES_KEPT {
                    nodes.clear();
                }
                let at = Epoch::from_tai_seconds(node as f64 * ROTATION_NODE_S);
                let r = EarthRotation::at(at, &EarthRotation::no_eop_values(at));
                nodes.insert(node, r);
                ROTATION_LAST.set(Some((node, r)));
                r
            })
        });
        let values = EarthRotation::no_eop_values(epoch);
        rot.era = EarthRotation::earth_rotation_angle(epoch, &values);
        rot
    }
}

impl ForceModel for Field {
    fn name(&self) -> String {
        format!("field:{}", self.degree)
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        let m = self.rotation(ctx.epoch).itrs_to_gcrs();
        let r_fixed = m.transpose() * ctx.r;
        m * self.acceleration_fixed(&r_fixed)
    }

    /// A field above [`super::along_path::TABULATE_ABOVE_DEGREE`] tabulated along `path`.
    fn along_path(&self, path: &super::along_path::Path) -> Option<Arc<dyn ForceModel>> {
        use super::along_path::{FieldAlongPath, LOW_DEGREE, TABULATE_ABOVE_DEGREE};
        (self.degree > TABULATE_ABOVE_DEGREE).then(|| {
            Arc::new(FieldAlongPath::new(
                self.truncated(self.degree),
                self.truncated(LOW_DEGREE),
                Zonal::from_field(&self.source, 2),
                path,
            )) as Arc<dyn ForceModel>
        })
    }

    /// The default's differences in position with the Earth rotation computed once.
    fn partials(&self, ctx: &StateContext) -> (Matrix3<f64>, Matrix3<f64>) {
        let m = self.rotation(ctx.epoch).itrs_to_gcrs();
        super::position_partials(&ctx.r, |r| {
            let r_fixed = m.transpose() * r;
            m * self.acceleration_fixed(&r_fixed)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed-form J2 gradient against the central differences of the J2 acceleration
    /// that the partials used before (their truncation and rounding error is below 1e-6 of
    /// |J| at these radii).
    #[test]
    fn the_j2_gradient_in_closed_form_matches_differences() {
        let z = Zonal::new(2);
        for r in [
            Vector3::new(7000.0, 0.0, 0.0),
            Vector3::new(3000.0, -4000.0, 5000.0),
            Vector3::new(-100.0, 200.0, -6900.0),
        ] {
            let exact = z.j2_gradient(&r);
            let fd = super::super::position_partials(&r, |r| {
                zonal_acceleration(&z.c_n0, r, z.gm_km3_s2, z.radius_km)
            })
            .0;
            let err = (exact - fd).norm() / exact.norm();
            assert!(err < 1e-6, "at {r:?}: relative error {err:e}");
            assert!((exact - exact.transpose()).norm() <= 1e-15 * exact.norm());
        }
    }

    fn ctx(r: Vector3<f64>) -> StateContext {
        StateContext {
            epoch: Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, hifitime::TimeScale::TT),
            t_s: 0.0,
            r,
            v: Vector3::zeros(),
            mass_kg: 1.0,
            arc_km: 0.0,
            angle_rad: 0.0,
        }
    }

    #[test]
    fn j2_matches_the_closed_form() {
        let z = Zonal::new(2);
        let r = Vector3::new(5000.0, 3000.0, 4000.0);
        let a = z.acceleration(&ctx(r));
        let (x, y, zz) = (r.x, r.y, r.z);
        let rn = r.norm();
        let k = -1.5 * z.j(2) * MU_EARTH * R_EARTH * R_EARTH / rn.powi(5);
        let f = 5.0 * zz * zz / (rn * rn);
        let expected = Vector3::new(k * x * (1.0 - f), k * y * (1.0 - f), k * zz * (3.0 - f));
        // Recursion and closed form differ only by rounding (~1e-16 relative).
        assert!(
            (a - expected).norm() < 1e-14 * expected.norm(),
            "{a} vs {expected}"
        );
        // EGM2008 tide-free: J2 = -sqrt(5) C20 = 1.0826261738522e-3 (THEORY's 1.08262668e-3 is
        // the zero-tide value; the 5e-10 difference is the permanent tide).
        assert!((z.j(2) - 1.082_626_173_852_2e-3).abs() < 1e-15);
    }

    fn sample_points() -> Vec<Vector3<f64>> {
        vec![
            Vector3::new(5000.0, 3000.0, 4000.0),
            Vector3::new(-6678.0, 10.0, -1.0),
            Vector3::new(0.3, -0.2, 7000.0),
            Vector3::new(-26_000.0, 12_000.0, -9_000.0),
            Vector3::new(4000.0, -5200.0, 2500.0),
        ]
    }

    #[test]
    fn zonal_path_is_bit_identical_to_the_full_recursion() {
        // The zonal models of earlier versions ran harmonic_acceleration with mmax = 0; the
        // dedicated path does the same operations in the same order on columns 0 and 1.
        for degree in 2..=MAX_DEGREE {
            let coef = Coefficients::egm2008(degree, 0);
            let z = Zonal::new(degree);
            for r in sample_points() {
                let a = z.acceleration(&ctx(r));
                let b = harmonic_acceleration(&coef, &r, MU_EARTH, R_EARTH);
                for k in 0..3 {
                    assert_eq!(a[k].to_bits(), b[k].to_bits(), "degree {degree}, {r}");
                }
            }
        }
        // The typed-in field:N keeps harmonic_acceleration on EGM2008 (bit for bit by
        // construction); its normalised evaluator serves the potential only.
        let f = Field::new(8);
        let r = Vector3::new(5000.0, 3000.0, 4000.0);
        let b = harmonic_acceleration(&Coefficients::egm2008(8, 8), &r, MU_EARTH, R_EARTH);
        assert_eq!(f.acceleration_fixed(&r), b);
    }

    #[test]
    fn zonal_path_is_stable_at_degree_70() {
        // JGM-3's zonals to degree 70 by the un-normalised zonal path and by the normalised
        // evaluator on the zonal-only field: both are stable recursions, rounding apart
        // (1e-15 of |a|).
        let jgm3 = GravityField::jgm3();
        let zonal_terms: Vec<_> = jgm3.terms().filter(|t| t.1 == 0).collect();
        let zonal_field = GravityField::from_terms(
            "zonal",
            jgm3.gm_km3_s2(),
            jgm3.radius_km(),
            70,
            &zonal_terms,
        );
        let h = SphericalHarmonics::new(&zonal_field, 70, 70);
        let z = Zonal::from_field(jgm3, 70);
        for r in sample_points() {
            let (a, b) = (z.acceleration(&ctx(r)), h.acceleration(&r));
            assert!((a - b).norm() <= 1e-15 * b.norm(), "{a} vs {b} at {r}");
            // The potential to 1e-15 of the J2 term's size, mu J2 / r (the sum itself can be
            // much smaller where P_2 crosses zero).
            let (pa, pb) = (z.potential(&ctx(r)), h.potential(&r));
            let scale = MU_EARTH * z.j(2) / r.norm();
            assert!((pa - pb).abs() <= 1e-15 * scale, "{pa} vs {pb} at {r}");
        }
    }

    #[test]
    fn harmonics_are_the_gradient_of_the_potential() {
        // Potential by direct summation with un-normalised Legendre functions for n <= 4.
        let coef = Coefficients::egm2008(4, 4);
        let potential = |r: &Vector3<f64>| {
            let rn = r.norm();
            let sinphi = r.z / rn;
            let lon = r.y.atan2(r.x);
            let p = legendre(4, sinphi);
            let mut u = 0.0;
            for n in 2..=4 {
                for m in 0..=n {
                    let ml = m as f64 * lon;
                    u += (R_EARTH / rn).powi(n as i32)
                        * p[n][m]
                        * (coef.c[n][m] * ml.cos() + coef.s[n][m] * ml.sin());
                }
            }
            MU_EARTH / rn * u
        };
        let r = Vector3::new(4000.0, -5200.0, 2500.0);
        let a = harmonic_acceleration(&coef, &r, MU_EARTH, R_EARTH);
        let h = 1e-2;
        for k in 0..3 {
            let mut p = r;
            let mut m = r;
            p[k] += h;
            m[k] -= h;
            let g = (potential(&p) - potential(&m)) / (2.0 * h);
            // Central difference error ~ h^2 |U'''| ~ 1e-4 * 1e-9 relative to a ~ 1e-5.
            assert!((g - a[k]).abs() < 1e-12, "component {k}: {g} vs {}", a[k]);
        }
    }

    /// Un-normalised associated Legendre P_nm(sin phi) (without Condon-Shortley phase).
    fn legendre(nmax: usize, x: f64) -> Vec<Vec<f64>> {
        let mut p = vec![vec![0.0; nmax + 1]; nmax + 1];
        let c = (1.0 - x * x).sqrt();
        p[0][0] = 1.0;
        for m in 1..=nmax {
            p[m][m] = (2 * m - 1) as f64 * c * p[m - 1][m - 1];
        }
        for m in 0..nmax {
            p[m + 1][m] = (2 * m + 1) as f64 * x * p[m][m];
        }
        for m in 0..=nmax {
            for n in (m + 2)..=nmax {
                p[n][m] = ((2 * n - 1) as f64 * x * p[n - 1][m] - (n + m - 1) as f64 * p[n - 2][m])
                    / (n - m) as f64;
            }
        }
        p
    }

    #[test]
    fn two_body_partials_match_finite_differences() {
        let tb = TwoBody { mu: MU_EARTH };
        let c = ctx(Vector3::new(7000.0, 100.0, -300.0));
        let (analytic, _) = tb.partials(&c);
        let mut numeric = Matrix3::zeros();
        for k in 0..3 {
            let mut p = c;
            let mut m = c;
            p.r[k] += 1e-3;
            m.r[k] -= 1e-3;
            numeric.set_column(k, &((tb.acceleration(&p) - tb.acceleration(&m)) / 2e-3));
        }
        assert!((analytic - numeric).norm() < 1e-12 * analytic.norm() * 1e3);
    }
}
