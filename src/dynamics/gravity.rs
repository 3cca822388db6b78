//! Earth gravity: two-body, zonal harmonics J2..J6, and the EGM2008 field to degree and
//! order 8.
//!
//! Harmonics are evaluated with the Cunningham recursion for the V_nm, W_nm functions
//! (Montenbruck & Gill, *Satellite Orbits*, 2000, sec. 3.2.4-3.2.5, eqs. 3.30-3.33), which is
//! stable at these degrees; the normalised EGM2008 coefficients are de-normalised once with
//! N_nm = sqrt((2 - d_m0)(2n+1)(n-m)!/(n+m)!).

use std::sync::Mutex;

use hifitime::Epoch;
use nalgebra::{Matrix3, Vector3};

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

/// Largest degree kappa carries.
pub const MAX_DEGREE: usize = 8;

/// The de-normalisation factor N_nm.
pub fn normalisation(n: usize, m: usize) -> f64 {
    let mut ratio = 1.0; // (n-m)! / (n+m)!
    for k in (n - m + 1)..=(n + m) {
        ratio /= k as f64;
    }
    let delta = if m == 0 { 1.0 } else { 2.0 };
    (delta * (2 * n + 1) as f64 * ratio).sqrt()
}

/// Un-normalised C, S to degree `nmax` and order `mmax`, indexed [n][m].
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

/// Zonal harmonics J2..Jn of EGM2008 about the inertial z axis (the Earth's pole, ignoring
/// precession-nutation: the pole of date and the EME2000 z differ by < 0.1 deg over decades,
/// which tilts the J2 force by as much; use [`Field`] when that matters).
#[derive(Debug, Clone)]
pub struct Zonal {
    pub degree: usize,
    coef: Coefficients,
}

impl Zonal {
    /// J2 to J`degree` (2..=6).
    pub fn new(degree: usize) -> Zonal {
        Zonal {
            degree,
            coef: Coefficients::egm2008(degree, 0),
        }
    }

    /// J_n of the model.
    pub fn j(&self, n: usize) -> f64 {
        self.coef.j(n)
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
        harmonic_acceleration(&self.coef, &ctx.r, MU_EARTH, R_EARTH)
    }
}

/// Rotation cache of the [`Field`]: precession-nutation and polar motion change by < 5e-8 rad
/// in an hour (precession 2.8e-8 rad/h, the 18.6-year nutation 2.8e-8 rad/h at most), so they
/// are refreshed hourly; the Earth rotation angle is computed at every call.
#[derive(Debug, Clone, Copy)]
struct RotationCache {
    epoch: Epoch,
    rotation: EarthRotation,
}

/// The EGM2008 field to degree and order `degree` (2..=8) without its central term, evaluated
/// in the Earth-fixed frame (ITRS with UT1 = UTC and no polar motion: simulated and analysed
/// data use the same convention) and rotated to the GCRF.
#[derive(Debug)]
pub struct Field {
    pub degree: usize,
    coef: Coefficients,
    cache: Mutex<Option<RotationCache>>,
}

impl Field {
    /// Degree and order `degree`.
    pub fn new(degree: usize) -> Field {
        Field {
            degree,
            coef: Coefficients::egm2008(degree, degree),
            cache: Mutex::new(None),
        }
    }

    fn rotation(&self, epoch: Epoch) -> EarthRotation {
        let mut guard = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        let fresh = match *guard {
            Some(c) => {
                crate::ephemeris::time::elapsed(c.epoch, epoch)
                    .to_seconds()
                    .abs()
                    <= 3600.0
            }
            None => false,
        };
        let values = EarthRotation::no_eop_values(epoch);
        if !fresh {
            *guard = Some(RotationCache {
                epoch,
                rotation: EarthRotation::at(epoch, &values),
            });
        }
        let mut rot = guard.expect("cache filled").rotation;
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
        m * harmonic_acceleration(&self.coef, &r_fixed, MU_EARTH, R_EARTH)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
