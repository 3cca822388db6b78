//! Curvature history of a smooth trajectory: curvature, torsion, radius of curvature, the
//! Frenet frame, the speed rate and the angular-momentum rate, each with its 1-sigma.
//!
//! With T = v/|v|, B = (v x a)/|v x a|, N = B x T (THEORY section 1):
//! kappa = |v x a| / |v|^3 (signed when the arc is near-planar: positive for motion
//! counter-clockwise about the mean angular momentum; see [`from_derivatives`]), tau =
//! ((v x a) . j) / |v x a|^2, rho = 1/|kappa|, speed rate v . a / |v|, and alpha = d|h|/dt =
//! (r x a) . h/|h|. Nothing here depends on the frame: the same code serves inertial, rotating
//! and Hill frames.
//!
//! Uncertainties are propagated linearly from the fit's per-coordinate covariances of
//! (r, v, a, j), with gradients in closed form (central differences where those are not
//! defined; tests check them against each other and against Monte Carlo). Where a quantity is undefined (speed ~ 0: everything; v x a ~ 0: torsion, N, B and
//! a finite radius) the sample is flagged and the value is absent, never NaN.

use nalgebra::{Matrix4, Vector3, Vector4};
use rayon::prelude::*;
use serde::Serialize;

use crate::fit::{Derivatives, SmoothTrajectory};

/// Below this speed (km/s) nothing is defined.
pub const MIN_SPEED_KM_S: f64 = 1e-9;
/// A speed below this many of its per-axis 1-sigma counts as zero: for a body at rest the
/// fitted |v| / sigma follows a chi with 3 degrees of freedom, above 4 with probability 1e-3.
pub const SPEED_SIGMAS: f64 = 4.0;
/// Below this |v x a| / (|v| |a|) the flight is straight: no binormal, no torsion.
pub const STRAIGHT_SINE: f64 = 1e-10;
/// Angle (deg) within which every angular-momentum direction must lie of the mean for the
/// arc to count as near-planar (signed curvature).
pub const PLANAR_DEG: f64 = 2.0;

/// One sample of the history.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurvatureSample {
    pub t_s: f64,
    pub speed_km_s: f64,
    pub speed_rate_km_s2: Option<f64>,
    pub sigma_speed_rate_km_s2: Option<f64>,
    /// 1/km; signed for near-planar arcs.
    pub kappa_1_km: Option<f64>,
    pub sigma_kappa_1_km: Option<f64>,
    pub tau_1_km: Option<f64>,
    pub sigma_tau_1_km: Option<f64>,
    pub rho_km: Option<f64>,
    pub sigma_rho_km: Option<f64>,
    /// d|h|/dt, km^2/s^2.
    pub alpha_km2_s2: Option<f64>,
    pub sigma_alpha_km2_s2: Option<f64>,
    pub tangent: Option<Vector3<f64>>,
    pub normal: Option<Vector3<f64>>,
    pub binormal: Option<Vector3<f64>>,
    /// Speed below MIN_SPEED_KM_S.
    pub flag_speed: bool,
    /// Straight flight: v x a ~ 0.
    pub flag_straight: bool,
    /// Distance from the frame's origin, km (the centre of the central-body templates).
    pub radius_km: f64,
    /// Its 1-sigma, km (from the fit's position covariance; absent without one).
    pub sigma_radius_km: Option<f64>,
    /// Arc length from the arc's first sample, km.
    pub arc_km: f64,
    /// Angle swept by the position vector from the arc's first sample, rad: signed about the
    /// signing axis for near-planar arcs, else the sum of the unsigned step angles.
    pub angle_rad: f64,
}

impl CurvatureSample {
    /// Flag letters for tables: `s` (no speed), `b` (no binormal); empty when all is defined.
    pub fn flags(&self) -> String {
        let mut s = String::new();
        if self.flag_speed {
            s.push('s');
        }
        if self.flag_straight {
            s.push('b');
        }
        s
    }
}

/// The curvature history of an arc.
#[derive(Debug, Clone, Serialize)]
pub struct CurvatureHistory {
    pub object: String,
    pub frame: String,
    pub samples: Vec<CurvatureSample>,
    /// True when the curvature is signed about `mean_h`.
    pub planar: bool,
    /// The signing axis: the mean binormal, oriented along the mean angular momentum.
    pub mean_h: Option<[f64; 3]>,
}

/// State derivatives of one sample, as inputs.
#[derive(Debug, Clone, Copy)]
pub struct Kinematics {
    pub r: Vector3<f64>,
    pub v: Vector3<f64>,
    pub a: Vector3<f64>,
    pub j: Vector3<f64>,
}

/// Scalar quantities, in a fixed order, for propagation: kappa (signed by `axis` when
/// given), tau, speed rate, alpha, rho.
fn scalars(k: &Kinematics, axis: Option<&Vector3<f64>>) -> [f64; 5] {
    let s = k.v.norm();
    let c = k.v.cross(&k.a);
    let magnitude = c.norm() / (s * s * s);
    let kappa = match axis {
        Some(ax) if c.dot(ax) < 0.0 => -magnitude,
        _ => magnitude,
    };
    [
        kappa,
        torsion(k),
        k.v.dot(&k.a) / s,
        areal(k),
        1.0 / kappa.abs(),
    ]
}

/// The torsion of [`scalars`], tau = (v x a) . j / |v x a|^2: the only one of them that the
/// jerk enters.
fn torsion(k: &Kinematics) -> f64 {
    let c = k.v.cross(&k.a);
    c.dot(&k.j) / c.norm_squared()
}

/// The alpha of [`scalars`], (r x a) . h / |h| with h = r x v: the only one of them that the
/// position enters.
fn areal(k: &Kinematics) -> f64 {
    let h = k.r.cross(&k.v);
    k.r.cross(&k.a).dot(&(h / h.norm()))
}

/// `k` with derivative `order` (0 r, 1 v, 2 a, 3 j) of coordinate `c` moved by `h`.
fn perturbed(k: &Kinematics, order: usize, c: usize, h: f64) -> Kinematics {
    let mut out = *k;
    match order {
        0 => out.r[c] += h,
        1 => out.v[c] += h,
        2 => out.a[c] += h,
        _ => out.j[c] += h,
    }
    out
}

/// The gradients of the five scalars of [`scalars`] with respect to r, v, a and j, in closed
/// form (`[q][order]`, order 0 r, 1 v, 2 a, 3 j), where they are defined: flight not straight
/// (|v x a| above [`STRAIGHT_SINE`] |v| |a|, the sample's flag) and h = r x v not zero. With c = v x a, s = |v|, u = r x a, h^ = h / |h| and u_perp = u - (u . h^) h^:
/// - |kappa| = |c| / s^3: d/dv = (a x c^) / s^3 - 3 |c| v / s^5, d/da = (c^ x v) / s^3;
/// - tau = (c . j) / |c|^2: d/dj = c / |c|^2, d/dv = (a x j) / |c|^2 - 2 (c . j) (a x c) / |c|^4,
///   d/da = (j x v) / |c|^2 - 2 (c . j) (c x v) / |c|^4;
/// - speed rate (v . a) / s: d/dv = a / s - (v . a) v / s^3, d/da = v / s;
/// - alpha = u . h^: d/dr = a x h^ + (v x u_perp) / |h|, d/dv = (u_perp x r) / |h|,
///   d/da = h^ x r;
/// - rho = 1 / |kappa|: -grad |kappa| / kappa^2.
fn gradients(k: &Kinematics, axis: Option<&Vector3<f64>>) -> Option<[[Vector3<f64>; 4]; 5]> {
    let (r, v, a, j) = (&k.r, &k.v, &k.a, &k.j);
    let s = v.norm();
    let c = v.cross(a);
    let cn = c.norm();
    let h = r.cross(v);
    let hn = h.norm();
    // Straight flight (the flag's own test): |v x a| is at its kink, where no gradient
    // describes it; the differences of [`sigmas_by_differences`] serve, as before.
    if !(s > 0.0 && cn > STRAIGHT_SINE * s * a.norm() && cn > 0.0 && hn > 0.0) {
        return None;
    }
    let zero = Vector3::zeros();
    let ch = c / cn;
    let s3 = s * s * s;
    let sign = match axis {
        Some(ax) if c.dot(ax) < 0.0 => -1.0,
        _ => 1.0,
    };
    let mag = cn / s3;
    let dk_v = a.cross(&ch) / s3 - 3.0 * cn * v / (s3 * s * s);
    let dk_a = ch.cross(v) / s3;
    let c2 = cn * cn;
    let cj = c.dot(j);
    let dt_v = a.cross(j) / c2 - 2.0 * cj * a.cross(&c) / (c2 * c2);
    let dt_a = j.cross(v) / c2 - 2.0 * cj * c.cross(v) / (c2 * c2);
    let va = v.dot(a);
    let ds_v = a / s - va * v / s3;
    let ds_a = v / s;
    let hh = h / hn;
    let u = r.cross(a);
    let u_perp = u - u.dot(&hh) * hh;
    let da_r = a.cross(&hh) + v.cross(&u_perp) / hn;
    let da_v = u_perp.cross(r) / hn;
    let da_a = hh.cross(r);
    let inv2 = 1.0 / (mag * mag);
    Some([
        [zero, sign * dk_v, sign * dk_a, zero],
        [zero, dt_v, dt_a, c / c2],
        [zero, ds_v, ds_a, zero],
        [da_r, da_v, da_a, zero],
        [zero, -inv2 * dk_v, -inv2 * dk_a, zero],
    ])
}

/// 1-sigma of the five scalars by linear propagation of per-coordinate covariances: with the
/// closed-form [`gradients`] where they are defined, else (straight flight, h = 0) with
/// central differences (steps of 1e-6 of each vector's norm), which agree with them to about
/// 1e-9 relative (a test compares the two).
fn sigmas(k: &Kinematics, cov: &[Matrix4<f64>; 3], hm: Option<&Vector3<f64>>) -> [f64; 5] {
    match gradients(k, hm) {
        Some(g) => {
            let mut var = [0.0f64; 5];
            for (q, gq) in g.iter().enumerate() {
                for (c, cv) in cov.iter().enumerate() {
                    let x = Vector4::new(gq[0][c], gq[1][c], gq[2][c], gq[3][c]);
                    var[q] += (x.transpose() * cv * x)[(0, 0)];
                }
            }
            var.map(|v| v.max(0.0).sqrt())
        }
        None => sigmas_by_differences(k, cov, hm),
    }
}

/// [`sigmas`] with gradients by central differences with steps of 1e-6 of each vector's
/// norm.
fn sigmas_by_differences(
    k: &Kinematics,
    cov: &[Matrix4<f64>; 3],
    hm: Option<&Vector3<f64>>,
) -> [f64; 5] {
    let norms = [k.r.norm(), k.v.norm(), k.a.norm(), k.j.norm()];
    let base = scalars(k, hm);
    // A moved position changes alpha alone, a moved jerk tau alone: the other scalars keep
    // their unperturbed values (bit for bit), so only the one is evaluated again.
    let moved = |order: usize, c: usize, h: f64| -> [f64; 5] {
        let p = perturbed(k, order, c, h);
        let mut f = base;
        match order {
            0 => f[3] = areal(&p),
            3 => f[1] = torsion(&p),
            _ => f = scalars(&p, hm),
        }
        f
    };
    let mut var = [0.0f64; 5];
    for c in 0..3 {
        let mut grad = [Vector4::<f64>::zeros(); 5];
        for order in 0..4 {
            let h = 1e-6 * norms[order].max(1e-300);
            let fp = moved(order, c, h);
            let fm = moved(order, c, -h);
            for q in 0..5 {
                grad[q][order] = (fp[q] - fm[q]) / (2.0 * h);
            }
        }
        for q in 0..5 {
            var[q] += (grad[q].transpose() * cov[c] * grad[q])[(0, 0)];
        }
    }
    var.map(|v| v.max(0.0).sqrt())
}

/// The history at the trajectory's sample times.
pub fn history(traj: &SmoothTrajectory) -> CurvatureHistory {
    let d: Vec<Derivatives> = traj.samples_par();
    from_derivatives(&traj.object, &traj.frame.name, &d)
}

/// The history from fitted derivatives (with covariances).
///
/// Near-planar test and signing axis use the binormals B = (v x a)/|v x a|, which do not
/// depend on the origin: the axis is their mean, oriented along the mean angular momentum
/// (so that motion counter-clockwise about the centre is positive, THEORY eq. 12), and the
/// arc is near-planar when every B lies within `PLANAR_DEG`, or within 3 of its own angular
/// sigma, of it (each B whose v x a is significant: above 3 sigma). The signed curvature is
/// then sign((v x a) . axis) |v x a| / |v|^3: its magnitude is the unsigned curvature.
pub fn from_derivatives(object: &str, frame: &str, d: &[Derivatives]) -> CurvatureHistory {
    // Each binormal with its angular 1-sigma, sigma(v x a) / |v x a| with sigma(v x a) about
    // |v| sigma_a + |a| sigma_v; only those the data determine (|v x a| above 3 sigma) count.
    // Near an inflection (kappa ~ 0), or at low speed, the binormal is mostly noise, and one
    // such sample used to decide the whole arc.
    let (bs, tilt_sigma): (Vec<Vector3<f64>>, Vec<f64>) = d
        .iter()
        .filter_map(|x| {
            let cov = x.covariances();
            let rms = |k: usize| ((0..3).map(|c| cov[c][(k, k)]).sum::<f64>() / 3.0).sqrt();
            let sigma = x.v.norm() * rms(2) + x.a.norm() * rms(1);
            let c = x.v.cross(&x.a);
            (c.norm() > 3.0 * sigma).then(|| (c.normalize(), sigma / c.norm()))
        })
        .unzip();
    let h_sum: Vector3<f64> = d.iter().map(|x| x.r.cross(&x.v)).sum();
    let b_sum: Vector3<f64> = bs.iter().sum();
    let axis = (b_sum.norm() > 0.0).then(|| {
        let a = b_sum.normalize();
        if a.dot(&h_sum) < 0.0 { -a } else { a }
    });
    let planar = match axis {
        Some(m) => bs.iter().zip(&tilt_sigma).all(|(b, s)| {
            b.dot(&m).abs().clamp(-1.0, 1.0).acos().to_degrees()
                <= PLANAR_DEG.max(3.0 * s.to_degrees())
        }),
        None => false,
    };
    let signing = if planar { axis } else { None };
    let mut samples: Vec<CurvatureSample> = d
        .par_iter()
        .map(|x| {
            sample(
                x.t_s,
                &Kinematics {
                    r: x.r,
                    v: x.v,
                    a: x.a,
                    j: x.j,
                },
                Some(&x.covariances()),
                signing.as_ref(),
            )
        })
        .collect();
    let kin: Vec<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> =
        d.iter().map(|x| (x.r, x.v, x.a)).collect();
    accumulate_path(&mut samples, &kin, signing.as_ref());
    CurvatureHistory {
        object: object.to_string(),
        frame: frame.to_string(),
        samples,
        planar,
        mean_h: axis.map(|m| [m.x, m.y, m.z]),
    }
}

/// Fills `arc_km` and `angle_rad` of consecutive samples from their (r, v, a). The arc
/// length uses the Hermite (corrected trapezoid) rule with the speed rate v . a / |v|:
/// ds = h (s0 + s1) / 2 + h^2 (s0' - s1') / 12, fourth order in the step. The swept angle of
/// a step is the exact angle between the two position vectors (atan2 of their cross and dot
/// products), signed about `axis` when one is given.
pub fn accumulate_path(
    samples: &mut [CurvatureSample],
    kin: &[(Vector3<f64>, Vector3<f64>, Vector3<f64>)],
    axis: Option<&Vector3<f64>>,
) {
    let rate = |v: &Vector3<f64>, a: &Vector3<f64>| {
        let s = v.norm();
        if s > 0.0 { v.dot(a) / s } else { 0.0 }
    };
    let (mut arc, mut angle) = (0.0, 0.0);
    for k in 0..samples.len().min(kin.len()) {
        if k > 0 {
            let (r0, v0, a0) = &kin[k - 1];
            let (r1, v1, a1) = &kin[k];
            let h = samples[k].t_s - samples[k - 1].t_s;
            arc += 0.5 * h * (v0.norm() + v1.norm()) + h * h / 12.0 * (rate(v0, a0) - rate(v1, a1));
            let c = r0.cross(r1);
            let step = c.norm().atan2(r0.dot(r1));
            angle += match axis {
                Some(ax) if c.dot(ax) < 0.0 => -step,
                _ => step,
            };
        }
        samples[k].arc_km = arc;
        samples[k].angle_rad = angle;
    }
}

/// One sample from kinematics; `cov` gives uncertainties when present, `hm` the signing axis.
pub fn sample(
    t_s: f64,
    k: &Kinematics,
    cov: Option<&[Matrix4<f64>; 3]>,
    hm: Option<&Vector3<f64>>,
) -> CurvatureSample {
    let s = k.v.norm();
    let c = k.v.cross(&k.a);
    // Speed ~ 0: below MIN_SPEED_KM_S, or (with a covariance) below SPEED_SIGMAS of the
    // velocity's own 1-sigma, where the direction of motion, and so every curvature quantity,
    // is noise (a body starting from rest: kappa ~ 1 / t there).
    let sigma_v = cov.map_or(0.0, |cv| {
        ((0..3).map(|c| cv[c][(1, 1)]).sum::<f64>() / 3.0)
            .max(0.0)
            .sqrt()
    });
    let flag_speed = s.is_nan() || s < MIN_SPEED_KM_S || s < SPEED_SIGMAS * sigma_v;
    let flag_straight = flag_speed || c.norm() <= STRAIGHT_SINE * s * k.a.norm() || c.norm() == 0.0;
    let h = k.r.cross(&k.v);
    let mut out = CurvatureSample {
        t_s,
        speed_km_s: s,
        speed_rate_km_s2: None,
        sigma_speed_rate_km_s2: None,
        kappa_1_km: None,
        sigma_kappa_1_km: None,
        tau_1_km: None,
        sigma_tau_1_km: None,
        rho_km: None,
        sigma_rho_km: None,
        alpha_km2_s2: None,
        sigma_alpha_km2_s2: None,
        tangent: None,
        normal: None,
        binormal: None,
        flag_speed,
        flag_straight,
        radius_km: k.r.norm(),
        sigma_radius_km: cov.map(|cv| {
            let u = k.r / k.r.norm().max(f64::MIN_POSITIVE);
            (0..3)
                .map(|c| u[c] * u[c] * cv[c][(0, 0)])
                .sum::<f64>()
                .max(0.0)
                .sqrt()
        }),
        arc_km: 0.0,
        angle_rad: 0.0,
    };
    if flag_speed {
        return out;
    }
    let q = scalars(k, hm);
    let sg = cov.map(|cv| sigmas(k, cv, hm));
    out.tangent = Some(k.v / s);
    out.speed_rate_km_s2 = Some(q[2]);
    out.sigma_speed_rate_km_s2 = sg.map(|x| x[2]);
    out.kappa_1_km = Some(if flag_straight { 0.0 } else { q[0] });
    out.sigma_kappa_1_km = sg.map(|x| x[0]);
    if h.norm() > 0.0 {
        out.alpha_km2_s2 = Some(q[3]);
        out.sigma_alpha_km2_s2 = sg.map(|x| x[3]);
    }
    if !flag_straight {
        let b = c / c.norm();
        out.binormal = Some(b);
        out.normal = Some(b.cross(&(k.v / s)));
        out.tau_1_km = Some(q[1]);
        out.sigma_tau_1_km = sg.map(|x| x[1]);
        out.rho_km = Some(q[4]);
        out.sigma_rho_km = sg.map(|x| x[4]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_form_sigmas_match_central_differences() {
        // Central differences at steps of 1e-6 of each vector's norm: truncation ~1e-12 and
        // rounding ~eps / 1e-6 = 2e-10 relative, so the two agree to ~1e-9; asserted to 1e-7
        // of each sigma. Cases: a LEO state with a hidden jerk, an eccentric orbit near
        // perigee, a strongly thrusting arc, a general state signed against the axis; with
        // correlated (r, v, a, j) covariances, different per coordinate.
        let cases = [
            (
                Vector3::new(7000.0, 100.0, -50.0),
                Vector3::new(0.1, 7.5, 0.3),
                Vector3::new(-8.1e-3, -1.2e-4, 5e-5),
                Vector3::new(-1e-6, -8.6e-6, 2e-7),
            ),
            (
                Vector3::new(6600.0, 0.0, 0.0),
                Vector3::new(0.0, 10.2, 1.1),
                Vector3::new(-9.1e-3, 0.0, 0.0),
                Vector3::new(0.0, -1.4e-5, -1e-6),
            ),
            (
                Vector3::new(-3000.0, 6000.0, 2000.0),
                Vector3::new(-5.0, -3.0, 4.0),
                Vector3::new(1e-3, -2e-3, 3e-3),
                Vector3::new(2e-6, 1e-6, -3e-6),
            ),
            (
                Vector3::new(1.0, 2.0, 3.0),
                Vector3::new(-0.5, 0.2, 0.1),
                Vector3::new(0.3, 0.4, -0.2),
                Vector3::new(0.01, -0.02, 0.03),
            ),
        ];
        let covariance = |scale: f64| {
            let l = Matrix4::new(
                1e-3, 0.0, 0.0, 0.0, //
                2e-7, 1e-6, 0.0, 0.0, //
                -1e-10, 3e-10, 1e-9, 0.0, //
                1e-13, -2e-13, 4e-13, 1e-12,
            ) * scale;
            l * l.transpose()
        };
        let cov = [covariance(1.0), covariance(2.0), covariance(0.5)];
        for (n, (r, v, a, j)) in cases.iter().enumerate() {
            let k = Kinematics {
                r: *r,
                v: *v,
                a: *a,
                j: *j,
            };
            let axis = (n == 3).then(|| -k.v.cross(&k.a).normalize());
            let closed = sigmas(&k, &cov, axis.as_ref());
            let differences = sigmas_by_differences(&k, &cov, axis.as_ref());
            assert!(gradients(&k, axis.as_ref()).is_some(), "case {n}: defined");
            for q in 0..5 {
                assert!(
                    (closed[q] - differences[q]).abs() <= 1e-7 * differences[q],
                    "case {n}, scalar {q}: {} vs {}",
                    closed[q],
                    differences[q]
                );
            }
        }
    }
}
