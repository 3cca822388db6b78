//! Local orbital frames of a state: RTN (radial, transverse, normal) and VNC (velocity,
//! normal, co-normal). Each is returned as a rotation whose columns are the frame's axes in
//! inertial coordinates, so `inertial = M * local` and `local = M^T * inertial`.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// A local orbital frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LocalFrame {
    /// R = r/|r|, N = h/|h|, T = N x R.
    Rtn,
    /// V = v/|v|, N = h/|h|, C = V x N.
    Vnc,
    /// The inertial axes themselves.
    Inertial,
}

/// RTN axes as columns [R T N]; `None` when r or h vanishes.
pub fn rtn(r: &Vector3<f64>, v: &Vector3<f64>) -> Option<Matrix3<f64>> {
    let h = r.cross(v);
    if r.norm() == 0.0 || h.norm() == 0.0 {
        return None;
    }
    let rh = r.normalize();
    let nh = h.normalize();
    let th = nh.cross(&rh);
    Some(Matrix3::from_columns(&[rh, th, nh]))
}

/// VNC axes as columns [V N C]; `None` when v or h vanishes.
pub fn vnc(r: &Vector3<f64>, v: &Vector3<f64>) -> Option<Matrix3<f64>> {
    let h = r.cross(v);
    if v.norm() == 0.0 || h.norm() == 0.0 {
        return None;
    }
    let vh = v.normalize();
    let nh = h.normalize();
    let ch = vh.cross(&nh);
    Some(Matrix3::from_columns(&[vh, nh, ch]))
}

impl LocalFrame {
    /// The axes of this frame at a state (identity for inertial).
    pub fn axes(self, r: &Vector3<f64>, v: &Vector3<f64>) -> Option<Matrix3<f64>> {
        match self {
            LocalFrame::Rtn => rtn(r, v),
            LocalFrame::Vnc => vnc(r, v),
            LocalFrame::Inertial => Some(Matrix3::identity()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_orthonormal_and_right_handed() {
        let r = Vector3::new(7000.0, 300.0, -200.0);
        let v = Vector3::new(0.1, 7.4, 1.2);
        for m in [rtn(&r, &v).unwrap(), vnc(&r, &v).unwrap()] {
            assert!((m.transpose() * m - Matrix3::identity()).norm() < 1e-15);
            assert!((m.determinant() - 1.0).abs() < 1e-15);
        }
        let m = rtn(&r, &v).unwrap();
        // The velocity has no normal component and a positive transverse one.
        let local = m.transpose() * v;
        assert!(local.z.abs() < 1e-12 && local.y > 0.0);
        assert!(rtn(&r, &(r * 2.0)).is_none(), "radial velocity: h = 0");
    }
}
