//! CSV ephemerides: reader and writer.
//!
//! Schema (names case-insensitive, any order, a header row required):
//!
//! - time: `t` (seconds from the epoch given by `--epoch`, else by a leading
//!   `# epoch: 2024-03-01T00:00:00 UTC` comment, else 2000-01-01T12:00:00 TT), or `epoch`
//!   (ISO 8601 with a time scale: `2024-03-01T12:00:00.000 UTC`, or a trailing `Z` for UTC);
//! - positions `x,y,z` (km), optional velocities `vx,vy,vz` (km/s) and accelerations
//!   `ax,ay,az` (km/s^2); a unit suffix converts: `x_m`, `x[m]`, `x (m)`, `vx_m_s`, `vx[m/s]`,
//!   `ax_m_s2`, `ax[m/s^2]`, and `_km`, `_km_s`, `_km_s2` for the default units; `t` takes
//!   `s`, `min`, `h` or `d`;
//! - optional `object` for several objects in one file;
//! - comment lines start with `#`; before the header, `# key: value` comments set `epoch`,
//!   `frame`, `center` (or `centre`) and `object`; `# comment TEXT` lines are kept as the
//!   ephemeris' comments (OEM COMMENT lines are written this way).
//!
//! The reader is built for speed on large numeric files: the file is split at line
//! boundaries and the pieces are parsed in parallel straight into preallocated columns, with
//! no allocation per field and fast float parsing (`fast-float2`). Each row is read in one
//! pass: every number is parsed where it stands and must end at the delimiter, so the bytes
//! are not scanned for delimiters first; a line that does not fit that shape (a comment, a
//! blank, padding, quotes, an error) goes to the general path, which splits it into trimmed
//! fields and alone reports errors. Times in `t` are parsed as exact decimals into integer
//! nanoseconds.
//!
//! Fields follow RFC 4180: a field in double quotes may hold the delimiter, `#` and spaces,
//! and `""` inside it stands for one quote. Two limits are kappa's own: a record is one line
//! (a line break inside a quoted field is refused with its line), and a line holds at most
//! [`MAX_LINE_BYTES`] bytes (so that a stream without line breaks is refused rather than
//! read without end). Unquoted fields are trimmed of ASCII whitespace. The writer quotes with
//! the `csv` crate (`push_field`); a header comment value (`# object: ...`) is quoted the
//! same way when it has leading or trailing spaces or starts with a quote, and a name with
//! a line break cannot be written (a comment with line breaks becomes several `# comment`
//! lines).
//!
//! Epochs and times with more than nine decimals of a second are rounded to the nanosecond
//! (ties to even) and the read warns once, with the count and the first line.
//!
//! The frame and centre: the file's declaration (`# frame:`, a `frame` column, `# center:`)
//! names them; [`ReadOptions::frame`] and [`ReadOptions::center`] name them for a file that
//! declares none, and a read where they disagree with the file's declaration is refused
//! (naming both), since one of the two is wrong and kappa cannot tell which. Frame names
//! must be ones kappa understands ([`Frame::parse`]).
//!
//! The reader goes in steps, one (private) module each: `header` reads the comments before
//! the header row and the row itself, `columns` maps the header's names to roles and units
//! and checks them, `origin` settles the time base from the first data row and the options,
//! `rows` reads the data rows in parallel, and `identity` names the frame and centre;
//! [`read`] puts them together into one ephemeris per object. The line splitter is in
//! `fields` and the writer in `write` ([`write()`], `push_field`, [`header_value`]).

mod columns;
mod fields;
mod header;
mod identity;
mod origin;
mod rows;
mod write;

pub use write::{header_value, write};

use std::path::Path;

use columns::Layout;
use header::Preamble;
use origin::TimeBase;
use rows::{Plan, Table};

use super::{Center, Ephemeris, Format, Frame, FrameKind, Loaded, ReadOptions, Source};
use crate::ephemeris::IngestError;
use crate::input::{Column, InputError, InputErrorKind};

/// The longest line the reader accepts, bytes (64 KiB, newline excluded): far above any
/// ephemeris row (a row of 20 numbers at full precision is under 500 bytes) and small
/// enough that a stream without line breaks is stopped early.
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// What an `epoch` field must be.
const EPOCH_EXPECTED: &str =
    "an ISO 8601 epoch with a time scale, e.g. 2024-03-01T12:00:00.000 UTC or 2024-03-01T12:00:00Z";

/// An epoch error with a hint when the text has a second 60.
fn leap_hint(e: InputError) -> InputError {
    if e.text.contains(":60") {
        e.with_hint(
            "23:59:60 exists only in UTC, at the end of a day with a leap second (1972-2016, IERS Bulletin C)",
        )
    } else {
        e
    }
}

/// The error for a line longer than [`MAX_LINE_BYTES`].
fn too_long(path: &Path, line_no: usize, line: &[u8]) -> InputError {
    let shown = String::from_utf8_lossy(&line[..line.len().min(80)]).into_owned();
    InputError::new(
        InputErrorKind::Malformed,
        path,
        line_no,
        None,
        shown,
        format!(
            "a line of at most {MAX_LINE_BYTES} bytes; this one has {}",
            line.len()
        ),
    )
    .with_hint("is this a CSV ephemeris? a row holds a time and a few numbers")
}

/// Reads a CSV ephemeris from bytes: the preamble and header row, the time base, the rows,
/// the frame and centre, then one ephemeris per object.
pub fn read(path: &Path, bytes: &[u8], options: &ReadOptions) -> Result<Loaded, IngestError> {
    let bytes = bytes.strip_prefix(&[0xEF, 0xBB, 0xBF][..]).unwrap_or(bytes);
    let delim = options.delimiter;
    let preamble = header::read_preamble(path, bytes)?;
    let (header_line, header_text) = (preamble.header_line, preamble.header_text.as_str());
    let layout = Layout::read(path, preamble.header, header_line, header_text, delim)?;
    let data = &bytes[preamble.data_start.min(bytes.len())..];
    let first_line = header_line + 1;
    let base = TimeBase::read(
        path,
        data,
        first_line,
        delim,
        &layout,
        &preamble.meta,
        options,
    )?;
    let plan = Plan {
        path,
        delim,
        columns: &layout.columns,
        time_unit_ns: layout.time_unit_ns(),
        epoch_origin: base.epoch_origin,
        first_frame: base.first_frame.as_ref().map(|(f, _)| f.clone()),
    };
    let table = rows::read_rows(&plan, &layout, data, first_line, base.t_shift_ns)?;
    if table.len() == 0 {
        return Err(InputError::new(
            InputErrorKind::Empty,
            path,
            header_line,
            None,
            header_text,
            "at least one data row after the header",
        )
        .into());
    }
    let frame = frame(path, &layout, &base, &preamble, options)?;
    let center = identity::center_of(
        path,
        preamble.meta.center.as_ref(),
        options.center.as_deref(),
    )?;
    let mut rounding = preamble.rounding;
    rounding.merge(table.rounding);
    let mut warnings = Vec::new();
    warnings.extend(rounding.warning(path));
    if frame.kind == FrameKind::Unknown {
        warnings.push(format!(
            "{}: no frame declared (add `# frame: NAME` or pass --frame); later stages treat it as inertial",
            path.display()
        ));
    }
    let identity = Identity {
        path,
        frame,
        center,
        origin: base.origin.expect("origin set"),
        origin_stated: base.origin_stated,
        preamble: &preamble,
        layout: &layout,
    };
    Ok(Loaded {
        format: Format::Csv,
        ephemerides: identity.ephemerides(table),
        warnings,
    })
}

/// The frame of the file: its `frame` column (the first row's value), its `# frame:`, or
/// the option ([`identity::frame_of`]).
fn frame(
    path: &Path,
    layout: &Layout,
    base: &TimeBase,
    preamble: &Preamble<'_>,
    options: &ReadOptions,
) -> Result<Frame, InputError> {
    let column_frame = base.first_frame.clone().map(|(f, line)| {
        let k = layout.frame_idx.expect("a frame column");
        (
            String::from_utf8_lossy(&f).into_owned(),
            line,
            Column::Field {
                number: k + 1,
                name: layout.columns[k].name.clone(),
            },
        )
    });
    identity::frame_of(
        path,
        column_frame,
        preamble.meta.frame.as_ref(),
        options.frame.as_deref(),
    )
}

/// What every ephemeris of the file shares.
struct Identity<'a> {
    path: &'a Path,
    frame: Frame,
    center: Center,
    origin: hifitime::Epoch,
    /// Whether the file or the options gave the origin (else J2000 TT).
    origin_stated: bool,
    preamble: &'a Preamble<'a>,
    layout: &'a Layout,
}

impl Identity<'_> {
    /// An empty ephemeris of `object`, the file's `segment`-th.
    fn ephemeris(&self, object: String, segment: usize) -> Ephemeris {
        let mut e = Ephemeris::new(
            object,
            self.frame.clone(),
            self.center.clone(),
            self.origin,
            Source {
                path: self.path.to_path_buf(),
                format: Format::Csv,
                segment,
                time_column: Some(self.layout.time_column()),
            },
        );
        e.native_time = self.layout.has_t;
        e.origin_stated = self.origin_stated;
        e.comments = self.preamble.meta.comments.clone();
        e
    }

    /// The object of a file without an `object` column: `# object:`, else the file name.
    fn default_object(&self) -> String {
        self.preamble.meta.object.clone().unwrap_or_else(|| {
            self.path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "object".into())
        })
    }

    /// The table as one ephemeris per object, in order of first appearance (an `epoch`
    /// file's rebased to its first sample).
    fn ephemerides(&self, table: Table) -> Vec<Ephemeris> {
        let Layout {
            has_vel,
            has_acc,
            has_object,
            ..
        } = *self.layout;
        let mut ephemerides = Vec::new();
        if !has_object || table.names.len() == 1 {
            let object = if has_object {
                String::from_utf8_lossy(&table.names[0]).into_owned()
            } else {
                self.default_object()
            };
            let mut e = self.ephemeris(object, 0);
            e.offsets_ns = table.offsets;
            e.positions = table.positions;
            e.velocities = has_vel.then_some(table.velocities);
            e.accelerations = has_acc.then_some(table.accelerations);
            e.lines = table.lines;
            ephemerides.push(e);
        } else {
            for (g, nm) in table.names.iter().enumerate() {
                let mut e = self.ephemeris(String::from_utf8_lossy(nm).into_owned(), g);
                for i in (0..table.len()).filter(|&i| table.objects[i] as usize == g) {
                    e.push(
                        table.offsets[i],
                        table.positions[i],
                        has_vel.then(|| table.velocities[i]),
                        has_acc.then(|| table.accelerations[i]),
                        table.lines[i] as usize,
                    );
                }
                ephemerides.push(e);
            }
        }
        if self.layout.has_epoch {
            for e in &mut ephemerides {
                e.rebase_to_first();
            }
        }
        ephemerides
    }
}

#[cfg(test)]
mod tests {
    use super::columns::normalise_unit;
    use super::fields::{comment_value, for_each_field};
    use super::*;
    use crate::input::InputErrorKind;
    use hifitime::TimeScale;
    use nalgebra::Vector3;

    fn read_str(s: &str) -> Result<Loaded, IngestError> {
        read(Path::new("test.csv"), s.as_bytes(), &ReadOptions::default())
    }

    #[test]
    fn units_and_names() {
        let l = read_str("# epoch: 2024-03-01T00:00:00 UTC\n# frame: EME2000\nT,X_m,y[m],Z (m),VX_m_s,vy[km/s],vz\n0,7000000,0,0,0,7.5,0\n10,7000000,75000,0,0,7.5,0\n").unwrap();
        let e = &l.ephemerides[0];
        assert_eq!(e.positions[1], Vector3::new(7000.0, 75.0, 0.0));
        assert_eq!(
            e.velocities.as_ref().unwrap()[0],
            Vector3::new(0.0, 7.5, 0.0)
        );
        assert_eq!(e.offsets_ns[1], 10_000_000_000);
        assert_eq!(e.frame.kind, super::super::FrameKind::Inertial);
        assert_eq!(e.time_scale(), TimeScale::UTC);
    }

    #[test]
    fn epoch_column_and_objects() {
        let l = read_str("epoch,object,x,y,z\n2024-03-01T12:00:00Z,A,7000,0,0\n2024-03-01T12:00:00Z,B,0,7000,0\n2024-03-01T12:00:10.5Z,A,7000,1,0\n").unwrap();
        assert_eq!(l.ephemerides.len(), 2);
        let a = &l.ephemerides[0];
        assert_eq!(a.object, "A");
        assert_eq!(a.offsets_ns, vec![0, 10_500_000_000]);
        assert_eq!(a.lines, vec![2, 4]);
    }

    #[test]
    fn mixed_time_scales_rejected() {
        let e = read_str(
            "epoch,x,y,z\n2024-03-01T12:00:00 UTC,7000,0,0\n2024-03-01T12:00:10 TAI,7000,1,0\n",
        )
        .unwrap_err();
        let e = e.input().unwrap();
        assert_eq!(e.kind, InputErrorKind::Mixed);
        assert_eq!(e.line, 3);
    }

    #[test]
    fn fields_are_quoted_only_when_needed() {
        let q = |f: &str| {
            let mut s = String::new();
            super::write::push_field(&mut s, f);
            s
        };
        assert_eq!(q("SAT1"), "SAT1");
        assert_eq!(q("MGS, \"A\""), "\"MGS, \"\"A\"\"\"");
        assert_eq!(q("#B"), "\"#B\"");
        assert_eq!(q(" C"), "\" C\"");
        assert_eq!(q(""), "\"\"");
        for f in ["SAT1", "MGS, \"A\"", "#B", " C ", "", "\"", "a\"b"] {
            let mut got = Vec::new();
            let n = for_each_field(
                q(f).as_bytes(),
                b',',
                |_, x| {
                    got.push(String::from_utf8(x.to_vec()).unwrap());
                    Ok(())
                },
                |_, p| panic!("{f:?}: {p:?}"),
            )
            .unwrap();
            assert_eq!((n, got[0].as_str()), (1, f));
            assert_eq!(
                comment_value(&header_value("x", f, Path::new("m")).unwrap()),
                f
            );
        }
    }

    #[test]
    fn quoting_errors_are_told_apart() {
        let split = |line: &str| {
            for_each_field(
                line.as_bytes(),
                b',',
                |_, _| Ok(()),
                |idx, p| {
                    InputError::new(
                        InputErrorKind::Malformed,
                        "m",
                        1,
                        None,
                        format!("{idx}"),
                        p.expected(),
                    )
                },
            )
        };
        assert_eq!(split("a, \"b,c\" ,d").unwrap(), 3);
        let e = split("a,\"b").unwrap_err();
        assert!(e.expected.contains("same line") && e.text == "1");
        let e = split("a,\"b\"c,d").unwrap_err();
        assert!(e.expected.contains("two quotes") && e.text == "1");
    }

    #[test]
    fn tab_delimited_fields_keep_their_tabs_apart() {
        let mut got = Vec::new();
        let n = for_each_field(
            b" 1\t\"a\tb\"\t 3 ",
            b'\t',
            |_, x| {
                got.push(x.to_vec());
                Ok(())
            },
            |_, p| panic!("{p:?}"),
        )
        .unwrap();
        assert_eq!(n, 3);
        assert_eq!(got, [b"1".to_vec(), b"a\tb".to_vec(), b"3".to_vec()]);
    }

    #[test]
    fn normalised_units() {
        assert_eq!(normalise_unit("m_s"), "m/s");
        assert_eq!(normalise_unit("m_s2"), "m/s^2");
        assert_eq!(normalise_unit("km/s^2"), "km/s^2");
        assert_eq!(normalise_unit("m"), "m");
    }
}
