//! CSV tables of the fit and the curvature history.
//!
//! `fit.csv`: `t,x,y,z,vx,vy,vz,ax,ay,az,jx,jy,jz` then the 1-sigma of each
//! (`sigma_x` .. `sigma_jz`) and `arc`; km, km/s, km/s^2, km/s^3; `t` in seconds from the
//! input's time origin (`# epoch:`).
//!
//! `curvature.csv`: `t,kappa,sigma_kappa,tau,sigma_tau,rho,sigma_rho,speed,speed_rate,
//! sigma_speed_rate,alpha,sigma_alpha,tx,ty,tz,nx,ny,nz,bx,by,bz,flags,arc,r,s,theta,sigma_r`;
//! 1/km, km, km/s, km/s^2, km^2/s^2; `r` the distance from the frame's origin (km) and
//! `sigma_r` its 1-sigma, `s` the arc
//! length and `theta` the swept angle (rad) from the arc's first sample (what curvature
//! templates take as their variables). Undefined values are empty fields and `flags` says why (`s`: speed ~ 0,
//! `b`: straight flight, no binormal).

use std::io::Write;
use std::path::Path;

use hifitime::Epoch;

use crate::curvature::CurvatureHistory;
use crate::fit::SmoothTrajectory;
use crate::output::OutputError;
use crate::time;

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn push(line: &mut String, buf: &mut ryu::Buffer, x: Option<f64>) {
    line.push(',');
    if let Some(v) = x.filter(|v| v.is_finite()) {
        line.push_str(buf.format(v));
    }
}

fn header_comments<W: Write>(
    w: &mut W,
    path: &Path,
    what: &str,
    object: &str,
    frame: &str,
    origin: Epoch,
) -> Result<(), OutputError> {
    let io = io_err(path);
    writeln!(w, "{}", crate::output::TOOL.csv_line(what)).map_err(&io)?;
    let object = crate::ephemeris::csv::header_value("object", object, path)?;
    let frame = crate::ephemeris::csv::header_value("frame", frame, path)?;
    writeln!(w, "# object: {object}").map_err(&io)?;
    writeln!(w, "# frame: {frame}").map_err(&io)?;
    writeln!(
        w,
        "# epoch: {} {}",
        time::format_calendar(origin, 3),
        time::scale_name(origin.time_scale)
    )
    .map_err(&io)?;
    Ok(())
}

/// Writes the fit table of one or more arcs.
/// `integrator` is the reference orbits' (none for generic fits).
pub fn write_fit<W: Write>(
    out: &mut W,
    arcs: &[SmoothTrajectory],
    integrator: Option<&crate::dynamics::IntegratorSettings>,
    path: &Path,
) -> Result<(), OutputError> {
    let io = io_err(path);
    let mut w = std::io::BufWriter::new(out);
    if let Some(f) = arcs.first() {
        header_comments(
            &mut w,
            path,
            "smoothing fit",
            &f.object,
            &f.frame.name,
            f.origin,
        )?;
    }
    if let Some(i) = integrator {
        writeln!(w, "# comment reference-orbit integrator {i}").map_err(&io)?;
    }
    for (k, f) in arcs.iter().enumerate() {
        writeln!(
            w,
            "# comment arc {k}: noise sigma {:.6e} km ({}), residual sigma {:.6e} km, log10 lambda {:.3} ({}; position optimum {:.3}), effective dof {:.1}, {} outliers",
            f.noise.sigma_km, f.noise.method, f.noise.residual_sigma_km, f.log10_lambda, f.lambda_choice, f.log10_lambda_position, f.effective_dof, f.outliers.len()
        )
        .map_err(&io)?;
        for o in &f.outliers {
            writeln!(
                w,
                "# comment arc {k}: outlier at t = {} s (sample {}), {:.1} sigma",
                o.t_s, o.index, o.sigmas
            )
            .map_err(&io)?;
        }
    }
    let names = [
        "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "jx", "jy", "jz",
    ];
    let mut header = String::from("t");
    for n in names {
        header.push(',');
        header.push_str(n);
    }
    for n in names {
        header.push_str(",sigma_");
        header.push_str(n);
    }
    header.push_str(",arc");
    writeln!(w, "{header}").map_err(&io)?;
    let mut buf = ryu::Buffer::new();
    let mut line = String::with_capacity(512);
    for (k, f) in arcs.iter().enumerate() {
        for d in f.samples() {
            line.clear();
            line.push_str(buf.format(d.t_s));
            for v in [d.r, d.v, d.a, d.j] {
                for c in 0..3 {
                    push(&mut line, &mut buf, Some(v[c]));
                }
            }
            for order in 0..4 {
                let s = d.sigma(order);
                for c in 0..3 {
                    push(&mut line, &mut buf, Some(s[c]));
                }
            }
            line.push(',');
            line.push_str(&k.to_string());
            writeln!(w, "{line}").map_err(&io)?;
        }
    }
    w.flush().map_err(&io)
}

/// Writes the curvature table of one or more arcs.
pub fn write_curvature<W: Write>(
    out: &mut W,
    arcs: &[CurvatureHistory],
    origin: Epoch,
    path: &Path,
) -> Result<(), OutputError> {
    let io = io_err(path);
    let mut w = std::io::BufWriter::new(out);
    if let Some(h) = arcs.first() {
        header_comments(
            &mut w,
            path,
            "curvature history",
            &h.object,
            &h.frame,
            origin,
        )?;
    }
    for (k, h) in arcs.iter().enumerate() {
        writeln!(
            w,
            "# comment arc {k}: {} curvature{}",
            if h.planar { "signed" } else { "unsigned" },
            h.mean_h
                .map(|m| format!(" about mean h = ({:.9}, {:.9}, {:.9})", m[0], m[1], m[2]))
                .unwrap_or_default()
        )
        .map_err(&io)?;
    }
    writeln!(w, "t,kappa,sigma_kappa,tau,sigma_tau,rho,sigma_rho,speed,speed_rate,sigma_speed_rate,alpha,sigma_alpha,tx,ty,tz,nx,ny,nz,bx,by,bz,flags,arc,r,s,theta,sigma_r").map_err(&io)?;
    let mut buf = ryu::Buffer::new();
    let mut line = String::with_capacity(512);
    for (k, h) in arcs.iter().enumerate() {
        for s in &h.samples {
            line.clear();
            line.push_str(buf.format(s.t_s));
            for x in [
                s.kappa_1_km,
                s.sigma_kappa_1_km,
                s.tau_1_km,
                s.sigma_tau_1_km,
                s.rho_km,
                s.sigma_rho_km,
                Some(s.speed_km_s),
                s.speed_rate_km_s2,
                s.sigma_speed_rate_km_s2,
                s.alpha_km2_s2,
                s.sigma_alpha_km2_s2,
            ] {
                push(&mut line, &mut buf, x);
            }
            for v in [s.tangent, s.normal, s.binormal] {
                for c in 0..3 {
                    push(&mut line, &mut buf, v.map(|v| v[c]));
                }
            }
            line.push(',');
            line.push_str(&s.flags());
            line.push(',');
            line.push_str(&k.to_string());
            for x in [s.radius_km, s.arc_km, s.angle_rad] {
                push(&mut line, &mut buf, Some(x));
            }
            push(&mut line, &mut buf, s.sigma_radius_km);
            writeln!(w, "{line}").map_err(&io)?;
        }
    }
    w.flush().map_err(&io)
}

/// The header of `accel.csv` (the first ten columns are a contract; see `write_accel`).
pub const ACCEL_HEADER: &str = "t,ax,ay,az,sigma_ax,sigma_ay,sigma_az,ar,at,an,sigma_ar,sigma_at,sigma_an,raw_ax,raw_ay,raw_az,raw_sigma_ax,raw_sigma_ay,raw_sigma_az,raw_ar,raw_at,raw_an,normal_ax,normal_ay,normal_az,tangential_a,flags,manoeuvre,arc,epoch,window_s,remainder";

/// Writes `accel.csv`: the header line first (no comment lines, so that any CSV reader takes
/// it), then one row per sample of every arc.
///
/// Columns: `t` (s, the input's `t` when it has one, else from the first epoch); the best
/// estimate of the hidden acceleration `ax..az` (km/s^2, inertial axes of the analysis), its
/// 1-sigma, its RTN components and their 1-sigma; the raw per-sample estimate (`raw_*`); the
/// fundamental-equation split of the raw estimate into the normal-plane part implied by the
/// observed curvature (`normal_a*`) and the tangential part implied by the observed speed rate
/// (`tangential_a`), empty where undefined; `flags` (`s` speed ~ 0, `b` straight flight: the
/// split is undefined there); `manoeuvre` (index into the report's list, empty outside burns);
/// `arc`; `epoch` (calendar, the input's time scale); `window_s` (the window, s, on which the
/// adaptive rule estimated the remainder at this sample: a local fit's in reference-orbit
/// mode, a box average's or the raw estimate's in generic mode) and `remainder` (1 where that
/// remainder is significant and part of the best estimate, 0 where the best estimate is the
/// parametric part alone); both empty inside a generic-mode manoeuvre.
pub fn write_accel<W: Write>(
    out: &mut W,
    arcs: &[crate::inverse::ArcAnalysis],
    manoeuvre_offset: &[usize],
    path: &Path,
) -> Result<(), OutputError> {
    let io = io_err(path);
    let mut w = std::io::BufWriter::new(out);
    writeln!(w, "{ACCEL_HEADER}").map_err(&io)?;
    let mut buf = ryu::Buffer::new();
    let mut line = String::with_capacity(640);
    for (k, arc) in arcs.iter().enumerate() {
        for s in &arc.samples {
            line.clear();
            line.push_str(buf.format(s.t_s));
            let sig_rtn = s.sigma_rtn;
            for x in [
                s.a.x,
                s.a.y,
                s.a.z,
                s.sigma.x,
                s.sigma.y,
                s.sigma.z,
                s.rtn.x,
                s.rtn.y,
                s.rtn.z,
                sig_rtn.x,
                sig_rtn.y,
                sig_rtn.z,
                s.raw.x,
                s.raw.y,
                s.raw.z,
                s.raw_sigma.x,
                s.raw_sigma.y,
                s.raw_sigma.z,
                s.raw_rtn.x,
                s.raw_rtn.y,
                s.raw_rtn.z,
            ] {
                push(&mut line, &mut buf, Some(x));
            }
            for x in [
                s.normal_part.map(|v| v.x),
                s.normal_part.map(|v| v.y),
                s.normal_part.map(|v| v.z),
                s.tangential_part,
            ] {
                push(&mut line, &mut buf, x);
            }
            line.push(',');
            line.push_str(&s.flags.to_string());
            line.push(',');
            if let Some(m) = s.manoeuvre {
                line.push_str(&(m + manoeuvre_offset[k]).to_string());
            }
            line.push(',');
            line.push_str(&k.to_string());
            line.push(',');
            line.push_str(&time::format_calendar_in(s.epoch, arc.origin.time_scale, 3));
            line.push(' ');
            line.push_str(time::scale_name(arc.origin.time_scale));
            push(&mut line, &mut buf, s.window_s);
            line.push(',');
            if let Some(r) = s.remainder_significant {
                line.push(if r { '1' } else { '0' });
            }
            writeln!(w, "{line}").map_err(&io)?;
        }
    }
    w.flush().map_err(&io)?;
    Ok(())
}
