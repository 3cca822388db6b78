//! The plots of a controlled run: the control acceleration, the curvature history of the
//! flown path, and the distance from the Moon when the scenario has one (the paper's
//! Fig. 10 view).

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::plot;
use crate::control::Controlled;
use crate::curvature::{self, CurvatureHistory, CurvatureSample, Kinematics};
use crate::output::OutputError;

/// The names of the plots a controlled run may write into its plot folder.
pub const NAMES: [&str; 3] = ["control.svg", "curvature.svg", "moon.svg"];

/// The curvature history of a controlled path: from its states and the acceleration it
/// flew (natural plus control), jerk unknown (so no torsion).
pub fn flown_curvature(run: &Controlled) -> CurvatureHistory {
    let e = &run.ephemeris;
    let t = e.times_s();
    let vel = e
        .velocities
        .as_ref()
        .expect("a controlled run carries its velocities");
    let mut samples: Vec<CurvatureSample> = (0..e.len())
        .map(|k| {
            let kin = Kinematics {
                r: e.positions[k],
                v: vel[k],
                a: run.natural[k] + run.control[k],
                j: Vector3::zeros(),
            };
            curvature::sample(t[k], &kin, None, None)
        })
        .collect();
    let kin: Vec<_> = (0..e.len())
        .map(|k| (e.positions[k], vel[k], run.natural[k] + run.control[k]))
        .collect();
    curvature::accumulate_path(&mut samples, &kin, None);
    CurvatureHistory {
        object: e.object.clone(),
        frame: e.frame.name.clone(),
        samples,
        planar: false,
        mean_h: None,
    }
}

/// The plots of `run` for the folder `dir`, as (path, SVG text).
pub fn control_plots(
    run: &Controlled,
    dir: &Path,
    units: plot::AccelUnit,
) -> Result<Vec<(PathBuf, String)>, OutputError> {
    let e = &run.ephemeris;
    let t = e.times_s();
    let axis = plot::TimeAxis {
        origin: Some(e.origin),
    };
    // Auto: by the control's largest magnitude.
    let extent = run
        .control
        .iter()
        .map(|u| u.norm())
        .fold(f64::NAN, f64::max);
    let units = units.settle(extent);
    let f = units.per_km_s2();
    let comp = |k: usize| run.control.iter().map(|u| u[k] * f).collect::<Vec<f64>>();
    let norm: Vec<f64> = run.control.iter().map(|u| u.norm() * f).collect();
    let cpath = dir.join(NAMES[0]);
    let svg = plot::series_svg(
        "control acceleration",
        units.symbol(),
        axis,
        &t,
        &[
            ("ux", comp(0)),
            ("uy", comp(1)),
            ("uz", comp(2)),
            ("|u|", norm),
        ],
        &cpath,
    )?;
    let kpath = dir.join(NAMES[1]);
    let ksvg = plot::curvature_svg(&[flown_curvature(run)], &[], axis, &kpath)?;
    let mut out = vec![(cpath, svg), (kpath, ksvg)];
    if let Some(m) = run.moon {
        let d: Vec<f64> = (0..e.len())
            .map(|k| (e.positions[k] - m.state(t[k]).0).norm())
            .collect();
        let mpath = dir.join(NAMES[2]);
        let msvg = plot::series_svg(
            "distance from the Moon's centre",
            "km",
            axis,
            &t,
            &[("|r - r_moon|", d)],
            &mpath,
        )?;
        out.push((mpath, msvg));
    }
    Ok(out)
}
