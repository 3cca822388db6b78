//! The control history table.

use std::io::Write;
use std::path::Path;

use nalgebra::Vector3;

use super::Controlled;
use crate::simulate::{integrator_comment, table_header};
use crate::time;

/// Writes the control history: `t,ux,uy,uz,ur,ut,un,u,dv,rank,residual` (km/s^2, km/s;
/// u in the scenario's frame and in RTN of the controlled state), and with a tether actuator
/// `current_a,demand,shortfall` after them (A; |the minimum-norm demand| and |demand - u|,
/// km/s^2).
pub fn write_control<W: Write>(
    out: &mut W,
    run: &Controlled,
    path: &Path,
) -> Result<(), crate::output::OutputError> {
    let io = |source| crate::output::OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let e = &run.ephemeris;
    let mut w = std::io::BufWriter::new(out);
    table_header(&mut w, "control history", e, path)?;
    writeln!(
        w,
        "# comment {}",
        integrator_comment(&run.integrator, &run.trajectory)
    )
    .map_err(io)?;
    let tether = run.current_a.as_ref();
    writeln!(
        w,
        "t,ux,uy,uz,ur,ut,un,u,dv,rank,residual{}",
        if tether.is_some() {
            ",current_a,demand,shortfall"
        } else {
            ""
        }
    )
    .map_err(io)?;
    let mut b = ryu::Buffer::new();
    let vel = e
        .velocities
        .as_ref()
        .expect("controlled runs carry velocities");
    for k in 0..e.len() {
        let u = run.control[k];
        let rtn = crate::dynamics::local::rtn(&e.positions[k], &vel[k])
            .map(|m| m.transpose() * u)
            .unwrap_or_else(Vector3::zeros);
        let mut line = time::format_seconds_ns(e.offsets_ns[k]);
        for x in [
            u.x,
            u.y,
            u.z,
            rtn.x,
            rtn.y,
            rtn.z,
            u.norm(),
            run.delta_v_km_s[k],
        ] {
            line.push(',');
            line.push_str(b.format(x));
        }
        line.push_str(&format!(",{},", run.rank[k]));
        line.push_str(b.format(run.residual[k]));
        if let Some(i) = tether {
            let d = run.demand[k];
            for x in [i[k], d.norm(), (d - u).norm()] {
                line.push(',');
                line.push_str(b.format(x));
            }
        }
        writeln!(w, "{line}").map_err(io)?;
    }
    w.flush().map_err(io)
}
