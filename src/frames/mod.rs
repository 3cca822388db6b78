//! Earth orientation: the rotation between the Earth-fixed ITRS and the inertial GCRS
//! (IERS Conventions 2010, CIO-based), and [`Ephemeris::to_inertial`].
//!
//! `r_GCRS = Q(t) R(t) W(t) r_ITRS` with
//! - `Q`: the celestial-to-intermediate matrix from the IAU 2006/2000A CIP coordinates X, Y
//!   (SOFA `xy06`), the CIO locator s (`s06`) and the IERS celestial pole offsets dX, dY;
//! - `R`: the Earth rotation angle from UT1 (`era00`), UT1 = TAI + (UT1-TAI) from the EOP;
//! - `W`: polar motion x_p, y_p with the TIO locator s' (`pom00`, `sp00`).
//!
//! Julian dates are passed to SOFA in two parts (whole days + fraction), computed from
//! hifitime's integer-nanosecond durations: a single-f64 Julian date would jitter the Earth
//! rotation angle by ~4e-11 rad (~1 mm at GNSS radius per 1e-5 s of date resolution) and worse.
//!
//! Velocities include the Earth-rotation term: `v_GCRS = Q R (W v + w x W r)`, with
//! `w = (0, 0, 7.292115146706979e-5 (1 - LOD/86400))` rad/s; accelerations add the Coriolis
//! and centripetal terms. The slow rates of precession-nutation and polar motion are
//! neglected (their effect on velocity is < 1e-9 km/s at GNSS radius).
//!
//! Without EOP (no `--eop`): x_p = y_p = 0, UT1 = UTC, dX = dY = 0. The errors this leaves:
//! polar motion (~0.3 arcsec) omitted adds a spurious acceleration of order
//! w^2 x_p r ~ 2e-10 km/s^2 at GNSS radius (the figure; several per cent of the
//! lunisolar signal), and UT1-UTC (up to 0.9 s) rotates the whole arc about the pole by up to
//! 6.6e-5 rad (1.7 km at GNSS radius, a constant rotation).

pub(crate) mod eop;

use hifitime::{Epoch, TimeScale};
use nalgebra::{Matrix3, Vector3};

pub use eop::{ARCSEC_TO_RAD, EopRow, EopTable, EopValues};

use crate::ephemeris::{Ephemeris, Frame, FrameKind};

/// Nominal Earth rotation rate, rad/s of UT1 (IERS Conventions 2010, eq. 5.15 rate:
/// 2 pi 1.00273781191135448 / 86400).
pub const EARTH_ROTATION_RATE_RAD_S: f64 = 7.292_115_146_706_979e-5;

/// The name kappa gives the inertial frame of [`Ephemeris::to_inertial`].
pub const GCRF: &str = "GCRF";

fn mat(m: [[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::new(
        m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
    )
}

/// A two-part Julian date (days + fraction of day) of `epoch` counted in a uniform scale
/// whose reading at `j2000` is 2451545.0, plus `extra_s` seconds.
fn two_part_jd(epoch: Epoch, j2000: Epoch, extra_s: f64) -> (f64, f64) {
    let ns = crate::time::elapsed(j2000, epoch).total_nanoseconds();
    let day = 86_400_000_000_000i128;
    let whole = ns.div_euclid(day);
    let rem = ns.rem_euclid(day);
    (
        2_451_545.0 + whole as f64,
        (rem as f64 / 1e9 + extra_s) / 86_400.0,
    )
}

/// J2000 in TT and in TAI, built once: the calendar conversion cost as much as the rest of
/// the Earth rotation angle, which a gravity field asks for at every integrator stage.
static TT_J2000: std::sync::LazyLock<Epoch> =
    std::sync::LazyLock::new(|| Epoch::from_gregorian(2000, 1, 1, 12, 0, 0, 0, TimeScale::TT));
static TAI_J2000: std::sync::LazyLock<Epoch> =
    std::sync::LazyLock::new(|| Epoch::from_gregorian(2000, 1, 1, 12, 0, 0, 0, TimeScale::TAI));

/// The ITRS -> GCRS rotation at one epoch, split as SOFA does.
#[derive(Debug, Clone, Copy)]
pub struct EarthRotation {
    /// Celestial-to-intermediate matrix Q^T (GCRS -> CIRS).
    pub rc2i: Matrix3<f64>,
    /// Earth rotation angle, rad.
    pub era: f64,
    /// Polar motion matrix W^T (TIRS -> ITRS).
    pub rpom: Matrix3<f64>,
    /// Earth rotation rate, rad/s (LOD-corrected).
    pub omega: f64,
}

impl EarthRotation {
    /// The rotation at `epoch` (any time scale) with the given EOP values (zeros when none).
    pub fn at(epoch: Epoch, eop: &EopValues) -> EarthRotation {
        let (tt1, tt2) = two_part_jd(epoch, *TT_J2000, 0.0);
        let (x, y) = sofars::pnp::xy06(tt1, tt2);
        let s = sofars::pnp::s06(tt1, tt2, x, y);
        let rc2i = mat(sofars::pnp::c2ixys(x + eop.dx_rad, y + eop.dy_rad, s));
        let era = Self::earth_rotation_angle(epoch, eop);
        let sp = sofars::pnp::sp00(tt1, tt2);
        let rpom = mat(sofars::pnp::pom00(eop.xp_rad, eop.yp_rad, sp));
        EarthRotation {
            rc2i,
            era,
            rpom,
            omega: EARTH_ROTATION_RATE_RAD_S * (1.0 - eop.lod_s / 86_400.0),
        }
    }

    /// The Earth rotation angle (rad) at `epoch`, from UT1 = TAI + (UT1-TAI) (SOFA `era00`).
    pub fn earth_rotation_angle(epoch: Epoch, eop: &EopValues) -> f64 {
        let (ut1, ut2) = two_part_jd(epoch, *TAI_J2000, eop.ut1_minus_tai_s);
        sofars::erst::era00(ut1, ut2)
    }

    /// Values with no EOP: UT1 = UTC (UT1-TAI = -(TAI-UTC)), no polar motion.
    pub fn no_eop_values(epoch: Epoch) -> EopValues {
        EopValues {
            ut1_minus_tai_s: -(crate::time::tai_minus_utc_s(epoch).unwrap_or(0) as f64),
            ..Default::default()
        }
    }

    fn r3_inverse(&self) -> Matrix3<f64> {
        // R3(era)^T: rotation by +era about z, TIRS -> CIRS.
        let (s, c) = self.era.sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    }

    /// The full ITRS -> GCRS matrix.
    pub fn itrs_to_gcrs(&self) -> Matrix3<f64> {
        self.rc2i.transpose() * self.r3_inverse() * self.rpom.transpose()
    }

    /// Transforms a position, and optionally velocity and acceleration, from ITRS to GCRS.
    pub fn to_gcrs(
        &self,
        r: &Vector3<f64>,
        v: Option<&Vector3<f64>>,
        a: Option<&Vector3<f64>>,
    ) -> (Vector3<f64>, Option<Vector3<f64>>, Option<Vector3<f64>>) {
        let w = self.rpom.transpose();
        let q = self.rc2i.transpose() * self.r3_inverse();
        let omega = Vector3::new(0.0, 0.0, self.omega);
        let r_t = w * r;
        let v_t = v.map(|v| w * v);
        let r_i = q * r_t;
        let v_i = v_t.map(|vt| q * (vt + omega.cross(&r_t)));
        let a_i = match (a, v_t) {
            (Some(a), Some(vt)) => {
                let a_t = w * a;
                Some(q * (a_t + 2.0 * omega.cross(&vt) + omega.cross(&omega.cross(&r_t))))
            }
            _ => None,
        };
        (r_i, v_i, a_i)
    }
}

impl EarthRotation {
    /// The inverse of [`EarthRotation::to_gcrs`]: GCRS position and velocity to ITRS.
    pub fn to_itrs(
        &self,
        r: &Vector3<f64>,
        v: Option<&Vector3<f64>>,
    ) -> (Vector3<f64>, Option<Vector3<f64>>) {
        let w = self.rpom.transpose();
        let q = self.rc2i.transpose() * self.r3_inverse();
        let omega = Vector3::new(0.0, 0.0, self.omega);
        let r_t = q.transpose() * r;
        let v_t = v.map(|v| q.transpose() * v - omega.cross(&r_t));
        (w.transpose() * r_t, v_t.map(|vt| w.transpose() * vt))
    }
}

/// What [`Ephemeris::to_inertial`] did, for the report.
#[derive(Debug, Clone, PartialEq)]
pub struct InertialNote {
    /// Whether Earth orientation data were used.
    pub used_eop: bool,
    /// Messages for the user (missing EOP and its consequences).
    pub warnings: Vec<String>,
}

impl Ephemeris {
    /// The same trajectory in an inertial frame. Inertial input is returned unchanged;
    /// Earth-fixed input (ITRF, IGS, WGS84) is rotated to the GCRF with IAU 2006/2000A
    /// precession-nutation, the Earth rotation angle from UT1 and polar motion, taking
    /// UT1-UTC, x_p, y_p, LOD and dX, dY from `eop` (see the module docs for what is lost
    /// without it). Covariances are not rotated and are dropped from Earth-fixed input.
    pub fn to_inertial(
        &self,
        eop: Option<&EopTable>,
    ) -> Result<(Ephemeris, InertialNote), FrameError> {
        match self.frame.kind {
            FrameKind::Inertial => {
                return Ok((
                    self.clone(),
                    InertialNote {
                        used_eop: false,
                        warnings: Vec::new(),
                    },
                ));
            }
            FrameKind::EarthFixed => {}
            kind => {
                return Err(FrameError::NoInertial {
                    frame: self.frame.name.clone(),
                    kind: kind.to_string(),
                });
            }
        }
        let mut warnings = Vec::new();
        if eop.is_none() {
            warnings.push(format!(
                "{}: {}: no Earth orientation data (--eop): polar motion and UT1-UTC taken as zero; \
                 this adds a spurious acceleration of ~2e-10 km/s^2 at GNSS radius and rotates the arc about the pole by up to 7e-5 rad",
                self.source.path.display(),
                self.object
            ));
        }
        let mut out = self.clone();
        out.frame = Frame {
            name: GCRF.to_string(),
            kind: FrameKind::Inertial,
        };
        out.covariances.clear();
        let n = self.len();
        let mut vel = self.velocities.as_ref().map(|_| Vec::with_capacity(n));
        let mut acc = self.accelerations.as_ref().map(|_| Vec::with_capacity(n));
        for i in 0..n {
            let epoch = self.epoch(i);
            let values = match eop {
                Some(t) => t.at(epoch).ok_or_else(|| {
                    let (first_mjd, last_mjd) = t.span_mjd();
                    FrameError::EopCoverage {
                        eop: t.path.clone(),
                        sample: i,
                        epoch,
                        mjd: epoch.to_mjd_utc_days(),
                        first_mjd: first_mjd + 1.0,
                        last_mjd: last_mjd - 2.0,
                    }
                })?,
                None => EarthRotation::no_eop_values(epoch),
            };
            let rot = EarthRotation::at(epoch, &values);
            let v = self.velocities.as_ref().map(|v| &v[i]);
            let a = self.accelerations.as_ref().map(|a| &a[i]);
            let (r_i, v_i, a_i) = rot.to_gcrs(&self.positions[i], v, a);
            out.positions[i] = r_i;
            if let (Some(vs), Some(vi)) = (vel.as_mut(), v_i) {
                vs.push(vi);
            }
            if let (Some(acs), Some(ai)) = (acc.as_mut(), a_i) {
                acs.push(ai);
            }
        }
        out.velocities = vel;
        if self.accelerations.is_some() && self.velocities.is_none() {
            warnings.push(format!(
                "{}: {}: accelerations dropped (rotating them needs velocities)",
                self.source.path.display(),
                self.object
            ));
            out.accelerations = None;
        } else {
            out.accelerations = acc;
        }
        Ok((
            out,
            InertialNote {
                used_eop: eop.is_some(),
                warnings,
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_is_orthonormal_and_matches_sofa_c2t06a() {
        let e = Epoch::from_gregorian(2018, 5, 6, 12, 0, 0, 0, TimeScale::GPST);
        let v = EopValues {
            xp_rad: 0.073 * eop::ARCSEC_TO_RAD,
            yp_rad: 0.441 * eop::ARCSEC_TO_RAD,
            ut1_minus_tai_s: 0.0976 - 37.0,
            ..Default::default()
        };
        let rot = EarthRotation::at(e, &v);
        let m = rot.itrs_to_gcrs();
        assert!((m * m.transpose() - Matrix3::identity()).norm() < 1e-14);
        // Cross-check against SOFA's all-in-one c2t06a (same model, no dX, dY).
        let tt = Epoch::from_gregorian(2000, 1, 1, 12, 0, 0, 0, TimeScale::TT);
        let tai = Epoch::from_gregorian(2000, 1, 1, 12, 0, 0, 0, TimeScale::TAI);
        let (a, b) = two_part_jd(e, tt, 0.0);
        let (c, d) = two_part_jd(e, tai, v.ut1_minus_tai_s);
        let c2t = mat(sofars::pnp::c2t06a(a, b, c, d, v.xp_rad, v.yp_rad));
        // c2t06a builds X, Y from the full precession-nutation matrix; xy06 evaluates the
        // series for X, Y directly. SOFA states they agree to ~1 microarcsecond (5e-12 rad).
        let diff = (c2t.transpose() - m).norm();
        assert!(diff < 1e-11, "{diff:e}");
    }

    #[test]
    fn itrs_gcrs_round_trip() {
        let e = Epoch::from_gregorian(2019, 1, 1, 3, 0, 0, 0, TimeScale::TAI);
        let v = EopValues {
            xp_rad: 1e-6,
            yp_rad: 2e-6,
            ut1_minus_tai_s: -37.2,
            ..Default::default()
        };
        let rot = EarthRotation::at(e, &v);
        let (r, vel) = (
            Vector3::new(-4380.4, 769.4, -5647.2),
            Vector3::new(5.95, 1.12, -4.47),
        );
        let (ri, vi, _) = rot.to_gcrs(&r, Some(&vel), None);
        let (rb, vb) = rot.to_itrs(&ri, vi.as_ref());
        assert!((rb - r).norm() < 1e-9 && (vb.unwrap() - vel).norm() < 1e-12);
    }

    #[test]
    fn earth_fixed_rest_point_moves_with_the_earth_in_gcrs() {
        // A point at rest on the equator in ITRS moves at w R in the GCRS.
        let e = Epoch::from_gregorian(2020, 6, 24, 0, 0, 0, 0, TimeScale::UTC);
        let rot = EarthRotation::at(e, &EarthRotation::no_eop_values(e));
        let r = Vector3::new(6378.137, 0.0, 0.0);
        let (_, v, a) = rot.to_gcrs(&r, Some(&Vector3::zeros()), Some(&Vector3::zeros()));
        let speed = v.unwrap().norm();
        assert!((speed - EARTH_ROTATION_RATE_RAD_S * 6378.137).abs() < 1e-12);
        let acc = a.unwrap().norm();
        let expected = EARTH_ROTATION_RATE_RAD_S.powi(2) * 6378.137;
        assert!((acc - expected).abs() < 1e-15 * 1e3);
    }
}

/// Errors of Earth orientation data and frame transformations.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The EOP file could not be read or parsed.
    #[error(transparent)]
    Eop(#[from] crate::ephemeris::IngestError),
    /// The EOP table does not cover an epoch that needs it.
    #[error(
        "{}: the Earth orientation data cover MJD {first_mjd:.1} to {last_mjd:.1} (UTC) but sample {sample} is at MJD {mjd:.5} ({epoch}); use a finals2000A file that spans the arc with a day to spare on each side",
        eop.display()
    )]
    EopCoverage {
        eop: std::path::PathBuf,
        sample: usize,
        epoch: hifitime::Epoch,
        mjd: f64,
        first_mjd: f64,
        last_mjd: f64,
    },
    /// No transformation exists from this frame to an inertial one.
    #[error(
        "frame `{frame}` ({kind}) has no transformation to an inertial frame; kappa knows Earth-fixed (ITRF, IGS, WGS84) and inertial (EME2000, GCRF, ICRF) frames"
    )]
    NoInertial { frame: String, kind: String },
}
