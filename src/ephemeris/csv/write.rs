//! The CSV writer: kappa CSV ephemerides, and the RFC 4180 fields and header comments that
//! other CSV tables of kappa share.

use std::io::Write;
use std::path::Path;

use nalgebra::Vector3;

use crate::ephemeris::{Ephemeris, Frame, FrameKind};
use crate::output::OutputError;
use crate::time::{self, format_seconds_ns};

/// Appends `field` to a CSV line as RFC 4180 requires and kappa's reader reads back to the
/// same text: as it is when it can be, else in double quotes with each quote doubled, by the
/// `csv` crate's writer. It is quoted when it holds a comma, a quote, a line break or `#`
/// (a line starting with `#` would read as a comment), when it is empty, or when it starts
/// or ends with whitespace (unquoted fields are trimmed). For other writers of CSV tables:
/// push each text field with this (numbers need no quoting), separated by `,`.
pub fn push_field(line: &mut String, field: &str) {
    let b = field.as_bytes();
    let edge_space = b.first().is_some_and(u8::is_ascii_whitespace)
        || b.last().is_some_and(u8::is_ascii_whitespace);
    let special = b
        .iter()
        .any(|&c| matches!(c, b',' | b'"' | b'\r' | b'\n' | b'#'));
    if !b.is_empty() && !edge_space && !special {
        line.push_str(field);
        return;
    }
    let mut w = ::csv::WriterBuilder::new()
        .has_headers(false)
        .quote_style(if special {
            ::csv::QuoteStyle::Necessary
        } else {
            ::csv::QuoteStyle::Always
        })
        .comment(Some(b'#'))
        .terminator(::csv::Terminator::Any(b'\n'))
        .from_writer(Vec::with_capacity(b.len() + 8));
    // Writing to a Vec cannot fail, and the text is valid UTF-8 with quotes added.
    let encoded = w
        .write_record([b])
        .ok()
        .and_then(|()| w.into_inner().ok())
        .and_then(|v| String::from_utf8(v).ok());
    match encoded {
        Some(mut text) => {
            text.pop();
            line.push_str(&text);
        }
        None => {
            line.push('"');
            line.push_str(&field.replace('"', "\"\""));
            line.push('"');
        }
    }
}

/// A header comment value as written: as it is, or in quotes (`push_field`) when it
/// starts or ends with whitespace or starts with a quote (the reader trims comment values and
/// unquotes a quoted one); a line break cannot be written in a one-line comment.
pub fn header_value(what: &str, value: &str, path: &Path) -> Result<String, OutputError> {
    if value.contains(['\n', '\r']) {
        return Err(OutputError::Unrepresentable {
            path: path.to_path_buf(),
            format: "csv".into(),
            reason: format!(
                "the {what} {value:?} holds a line break, which a CSV header comment cannot"
            ),
        });
    }
    let b = value.as_bytes();
    if b.is_empty()
        || b[0] == b'"'
        || b[0].is_ascii_whitespace()
        || b[b.len() - 1].is_ascii_whitespace()
    {
        let mut out = String::new();
        let mut w = ::csv::WriterBuilder::new()
            .has_headers(false)
            .quote_style(::csv::QuoteStyle::Always)
            .terminator(::csv::Terminator::Any(b'\n'))
            .from_writer(Vec::new());
        let io = |e: ::csv::Error| OutputError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        };
        w.write_record([b]).map_err(io)?;
        let bytes = w.into_inner().map_err(|e| OutputError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e.to_string()),
        })?;
        out.push_str(String::from_utf8_lossy(&bytes).trim_end_matches('\n'));
        return Ok(out);
    }
    Ok(value.to_string())
}

/// Writes ephemerides as kappa CSV: `# object/frame/center/epoch` comments, a `t` column
/// (exact decimal seconds from `# epoch`), positions, and velocities and accelerations when
/// every ephemeris has them; an `object` column when there are several objects. Floats are
/// written in their shortest form that reads back to the same `f64`; object names are
/// quoted as RFC 4180 needs (`push_field`). A name (object, frame, centre) with a line
/// break is refused; a comment with line breaks is written as one `# comment` line each.
pub fn write<W: Write>(
    out: &mut W,
    ephemerides: &[Ephemeris],
    path: &Path,
) -> Result<(), OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let first = ephemerides
        .first()
        .ok_or_else(|| OutputError::Unrepresentable {
            path: path.to_path_buf(),
            format: "csv".into(),
            reason: "no ephemeris to write".into(),
        })?;
    for e in ephemerides {
        if e.time_scale() != first.time_scale()
            || e.frame.name != first.frame.name
            || e.center != first.center
        {
            return Err(OutputError::Unrepresentable {
                path: path.to_path_buf(),
                format: "csv".into(),
                reason: format!(
                    "objects {} and {} differ in frame, centre or time scale; write them to separate files",
                    first.object, e.object
                ),
            });
        }
    }
    let origin = ephemerides
        .iter()
        .map(|e| e.origin)
        .min_by(|a, b| a.partial_cmp(b).unwrap())
        .unwrap();
    let scale = first.time_scale();
    let multi = ephemerides.len() > 1;
    let has_vel = ephemerides.iter().all(|e| e.velocities.is_some());
    let has_acc = ephemerides.iter().all(|e| e.accelerations.is_some());
    let frame = header_value("frame name", &first.frame.name, path)?;
    let center = header_value("centre name", &first.center, path)?;
    // Each object's name as its field (or header value), encoded once.
    let mut names = Vec::with_capacity(ephemerides.len());
    for e in ephemerides {
        let checked = header_value("object name", &e.object, path)?;
        names.push(if multi {
            let mut f = String::new();
            push_field(&mut f, &e.object);
            f
        } else {
            checked
        });
    }
    let mut w = std::io::BufWriter::with_capacity(1 << 20, out);
    writeln!(w, "{}", crate::output::TOOL.csv_line("ephemeris")).map_err(io)?;
    if !multi {
        writeln!(w, "# object: {}", names[0]).map_err(io)?;
        for c in &first.comments {
            for l in c.split(['\n', '\r']).filter(|l| !l.is_empty()) {
                writeln!(w, "# comment {l}").map_err(io)?;
            }
        }
    }
    if first.frame.kind != FrameKind::Unknown || first.frame.name != Frame::UNSPECIFIED {
        writeln!(w, "# frame: {frame}").map_err(io)?;
    }
    writeln!(w, "# center: {center}").map_err(io)?;
    writeln!(
        w,
        "# epoch: {} {}",
        time::format_calendar_in(origin, scale, 3),
        time::scale_name(scale)
    )
    .map_err(io)?;
    let mut header = String::new();
    if multi {
        header.push_str("object,");
    }
    header.push_str("t,x,y,z");
    if has_vel {
        header.push_str(",vx,vy,vz");
    }
    if has_acc {
        header.push_str(",ax,ay,az");
    }
    writeln!(w, "{header}").map_err(io)?;
    let mut buf = ryu::Buffer::new();
    let mut line = String::with_capacity(256);
    for (e, name) in ephemerides.iter().zip(&names) {
        let shift = time::offset_ns(origin, e.origin).unwrap_or(0);
        for i in 0..e.len() {
            line.clear();
            if multi {
                line.push_str(name);
                line.push(',');
            }
            line.push_str(&format_seconds_ns(e.offsets_ns[i] + shift));
            let mut push3 = |v: &Vector3<f64>, line: &mut String| {
                for k in 0..3 {
                    line.push(',');
                    line.push_str(buf.format(v[k]));
                }
            };
            push3(&e.positions[i], &mut line);
            if has_vel {
                push3(&e.velocities.as_ref().unwrap()[i], &mut line);
            }
            if has_acc {
                push3(&e.accelerations.as_ref().unwrap()[i], &mut line);
            }
            line.push('\n');
            w.write_all(line.as_bytes()).map_err(io)?;
        }
    }
    w.flush().map_err(io)?;
    Ok(())
}
