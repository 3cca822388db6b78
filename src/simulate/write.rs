//! The simulator's tables: the truth of the hidden acceleration, and the header that opens
//! every table of a run (the control history's too).

use std::io::Write;
use std::path::Path;

use super::Simulated;
use crate::ephemeris::Ephemeris;
use crate::time;

/// The comment lines that open the simulator's tables: tool, what, object, frame, epoch.
pub fn table_header<W: Write>(
    w: &mut W,
    what: &str,
    e: &Ephemeris,
    path: &Path,
) -> Result<(), crate::output::OutputError> {
    let object = crate::ephemeris::csv::header_value("object", &e.object, path)?;
    let frame = crate::ephemeris::csv::header_value("frame", &e.frame.name, path)?;
    (|| {
        writeln!(w, "{}", crate::output::TOOL.csv_line(what))?;
        writeln!(w, "# object: {object}")?;
        writeln!(w, "# frame: {frame}")?;
        writeln!(
            w,
            "# epoch: {} {}",
            time::format_calendar(e.origin, 3),
            time::scale_name(e.time_scale())
        )
    })()
    .map_err(|source| crate::output::OutputError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes the truth file: `t,ax,ay,az` (km/s^2, output frame) with the ephemeris' header,
/// and the true burns as `# burns: N` and `# burn K: key=value ...` lines before the column
/// header (format: the `truth` module; read back by [`super::read_truth`]).
pub fn write_truth<W: Write>(
    out: &mut W,
    sim: &Simulated,
    path: &Path,
) -> Result<(), crate::output::OutputError> {
    let io = |source| crate::output::OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let e = &sim.ephemeris;
    let mut w = std::io::BufWriter::new(out);
    table_header(&mut w, "truth: hidden acceleration, km/s^2", e, path)?;
    // A comment with line breaks becomes several comment lines, as in the ephemeris.
    for line in e.comments.iter().flat_map(|c| c.lines()) {
        writeln!(w, "# comment {line}").map_err(io)?;
    }
    for line in super::truth::burn_lines(&sim.burns) {
        writeln!(w, "# {line}").map_err(io)?;
    }
    writeln!(w, "t,ax,ay,az").map_err(io)?;
    let mut b = ryu::Buffer::new();
    for (k, a) in sim.hidden_accel.iter().enumerate() {
        let t = time::format_seconds_ns(e.offsets_ns[k]);
        let (x, y, z) = (
            b.format(a.x).to_string(),
            b.format(a.y).to_string(),
            b.format(a.z).to_string(),
        );
        writeln!(w, "{t},{x},{y},{z}").map_err(io)?;
    }
    w.flush().map_err(io)
}
