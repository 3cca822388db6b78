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

/// A comma and `x` (shortest round-trip digits), or the comma alone for none or non-finite.
fn push(line: &mut Vec<u8>, buf: &mut ryu::Buffer, x: Option<f64>) {
    line.push(b',');
    if let Some(v) = x.filter(|v| v.is_finite()) {
        line.extend_from_slice(buf.format(v).as_bytes());
    }
}

/// `n` in decimal, as `n.to_string()` writes it (the standard formatter, into the line).
fn push_int(line: &mut Vec<u8>, n: usize) {
    write!(line, "{n}").expect("writing to a Vec cannot fail");
}

/// Rows formatted per batch (the batch being written while the next is formatted).
const BATCH_ROWS: usize = 1 << 14;
/// Rows per parallel piece of a batch.
const PIECE_ROWS: usize = 1 << 11;

/// Writes one line per item of `rows`, made by `line` (without its newline): a batch of rows
/// formatted in parallel pieces while the previous batch is written, the pieces written in
/// order, so the bytes are those of a serial loop. A 1e6-row `accel.csv` (600 MB) took 2.5 s
/// formatted and written a line at a time through an 8-KB buffer, on one core.
fn write_lines<W: Write + Send, T: Sync>(
    w: &mut W,
    rows: &[T],
    path: &Path,
    line: impl Fn(&T, &mut Vec<u8>, &mut ryu::Buffer) + Sync,
) -> Result<(), OutputError> {
    use rayon::prelude::*;
    let format = |batch: &[T]| -> Vec<Vec<u8>> {
        batch
            .par_chunks(PIECE_ROWS)
            .map(|piece| {
                let mut out = Vec::new();
                let mut buf = ryu::Buffer::new();
                for (i, r) in piece.iter().enumerate() {
                    line(r, &mut out, &mut buf);
                    out.push(b'\n');
                    if i == 0 {
                        // Room for the piece at its first line's length, with a tenth more.
                        out.reserve(out.len() * (piece.len() + piece.len() / 10));
                    }
                }
                out
            })
            .collect()
    };
    let io = io_err(path);
    let mut pending: Vec<Vec<u8>> = Vec::new();
    for batch in rows.chunks(BATCH_ROWS) {
        let (next, written) = rayon::join(
            || format(batch),
            || pending.iter().try_for_each(|p| w.write_all(p)),
        );
        written.map_err(&io)?;
        pending = next;
    }
    pending.iter().try_for_each(|p| w.write_all(p)).map_err(&io)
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
pub fn write_fit<W: Write + Send>(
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
    for (k, f) in arcs.iter().enumerate() {
        write_lines(&mut w, &f.sample_times_s, path, |&t, line, buf| {
            let d = f.eval(t).expect("sample times are inside the arc");
            line.extend_from_slice(buf.format(d.t_s).as_bytes());
            for v in [d.r, d.v, d.a, d.j] {
                for c in 0..3 {
                    push(line, buf, Some(v[c]));
                }
            }
            for order in 0..4 {
                let s = d.sigma(order);
                for c in 0..3 {
                    push(line, buf, Some(s[c]));
                }
            }
            line.push(b',');
            push_int(line, k);
        })?;
    }
    w.flush().map_err(&io)
}

/// Writes the curvature table of one or more arcs.
pub fn write_curvature<W: Write + Send>(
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
    for (k, h) in arcs.iter().enumerate() {
        write_lines(&mut w, &h.samples, path, |s, line, buf| {
            line.extend_from_slice(buf.format(s.t_s).as_bytes());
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
                push(line, buf, x);
            }
            for v in [s.tangent, s.normal, s.binormal] {
                for c in 0..3 {
                    push(line, buf, v.map(|v| v[c]));
                }
            }
            line.push(b',');
            line.extend_from_slice(s.flags().as_bytes());
            line.push(b',');
            push_int(line, k);
            for x in [s.radius_km, s.arc_km, s.angle_rad] {
                push(line, buf, Some(x));
            }
            push(line, buf, s.sigma_radius_km);
        })?;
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
pub fn write_accel<W: Write + Send>(
    out: &mut W,
    arcs: &[crate::inverse::ArcAnalysis],
    manoeuvre_offset: &[usize],
    path: &Path,
) -> Result<(), OutputError> {
    let io = io_err(path);
    let mut w = std::io::BufWriter::new(out);
    writeln!(w, "{ACCEL_HEADER}").map_err(&io)?;
    for (k, arc) in arcs.iter().enumerate() {
        let scale = arc.origin.time_scale;
        write_lines(&mut w, &arc.samples, path, |s, line, buf| {
            line.extend_from_slice(buf.format(s.t_s).as_bytes());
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
                push(line, buf, Some(x));
            }
            for x in [
                s.normal_part.map(|v| v.x),
                s.normal_part.map(|v| v.y),
                s.normal_part.map(|v| v.z),
                s.tangential_part,
            ] {
                push(line, buf, x);
            }
            line.push(b',');
            line.extend_from_slice(s.flags.to_string().as_bytes());
            line.push(b',');
            if let Some(m) = s.manoeuvre {
                push_int(line, m + manoeuvre_offset[k]);
            }
            line.push(b',');
            push_int(line, k);
            line.push(b',');
            line.extend_from_slice(time::format_calendar_in(s.epoch, scale, 3).as_bytes());
            line.push(b' ');
            line.extend_from_slice(time::scale_name(scale).as_bytes());
            push(line, buf, s.window_s);
            line.push(b',');
            if let Some(r) = s.remainder_significant {
                line.push(if r { b'1' } else { b'0' });
            }
        })?;
    }
    w.flush().map_err(&io)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers_are_written_as_to_string_writes_them() {
        for n in [0, 7, 9, 10, 99, 100, 12_345, 1 << 40, usize::MAX] {
            let mut line = Vec::new();
            push_int(&mut line, n);
            assert_eq!(line, n.to_string().into_bytes());
        }
    }

    /// Lines formatted in parallel batches come out in order, each once: the same bytes as
    /// a serial loop, over several batches and a partial last one (and no rows at all).
    #[test]
    fn parallel_lines_are_the_serial_lines_in_order() {
        for n in [0, 1, PIECE_ROWS + 1, 3 * BATCH_ROWS + 5] {
            let rows: Vec<f64> = (0..n).map(|i| (i as f64).sqrt() * 1e-7).collect();
            let line = |x: &f64, line: &mut Vec<u8>, buf: &mut ryu::Buffer| {
                line.extend_from_slice(buf.format(*x).as_bytes());
                push(line, buf, Some(-x));
                push(line, buf, (*x > 1e-5).then_some(f64::NAN));
            };
            let mut serial = Vec::new();
            let mut buf = ryu::Buffer::new();
            for x in &rows {
                line(x, &mut serial, &mut buf);
                serial.push(b'\n');
            }
            let mut out = Vec::new();
            write_lines(&mut out, &rows, Path::new("t.csv"), line).unwrap();
            assert_eq!(out.len(), serial.len(), "{n} rows");
            assert!(out == serial, "{n} rows");
        }
    }
}
