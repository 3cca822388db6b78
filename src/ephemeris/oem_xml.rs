//! CCSDS OEM in XML form (NDM/XML, versions 2.0 and 3.0), read with `roxmltree`.
//!
//! The `<oem>` element may be the root or sit inside an `<ndm>` combined message. Each
//! `<segment>` gives one ephemeris; metadata, comments and covariance are kept, and checked,
//! as for KVN ([`super::oem`]: the same keywords, frames, centres, span and optional
//! accelerations). A `units` attribute, when present, must name the standard unit (km, km/s,
//! km/s**2). An element the schema does not place where it stands is an error at its line
//! and column. A UTF-8 byte-order mark is skipped; a line longer than [`MAX_LINE_BYTES`] is
//! refused.

use std::path::Path;

use nalgebra::Vector3;
use roxmltree::{Document, Node};

use super::detect;
use super::oem::{self, SegmentMeta};
use super::{Covariance, Ephemeris, Format, Loaded};
use crate::ephemeris::IngestError;
use crate::input::{Column, InputError, InputErrorKind};

/// Longest XML line kappa reads, bytes. Pretty-printed NDM/XML has one element per line
/// (under 200 characters); a producer may put a whole state vector, or more, on one line,
/// so the cap is generous: 1 MiB, which still bounds what a stream without newlines can
/// make one line. A whole message minified onto one line above that is refused with a hint.
pub const MAX_LINE_BYTES: usize = 1 << 20;

const STATE: [&str; 9] = [
    "X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT", "X_DDOT", "Y_DDOT", "Z_DDOT",
];
const COV_AXES: [&str; 6] = ["X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT"];

struct Ctx<'a> {
    path: &'a Path,
    /// Byte offset of the start of each line (roxmltree's own position lookup scans from
    /// the start of the document, which is quadratic over a file).
    line_starts: Vec<usize>,
}

impl Ctx<'_> {
    fn pos(&self, n: Node) -> (usize, usize) {
        let at = n.range().start;
        let line = self.line_starts.partition_point(|&s| s <= at);
        (line, at - self.line_starts[line - 1] + 1)
    }

    fn err(
        &self,
        kind: InputErrorKind,
        n: Node,
        text: &str,
        expected: impl Into<String>,
    ) -> InputError {
        let (line, col) = self.pos(n);
        InputError::new(
            kind,
            self.path,
            line,
            Some(Column::At {
                column: col,
                name: format!("<{}>", n.tag_name().name()),
            }),
            text,
            expected,
        )
    }

    fn column(&self, n: Node) -> Column {
        Column::At {
            column: self.pos(n).1,
            name: format!("<{}>", n.tag_name().name()),
        }
    }

    /// Error unless every child element of `n` is one of `allowed`.
    fn only(&self, n: Node, allowed: &[&str]) -> Result<(), InputError> {
        for c in elements(n) {
            let name = c.tag_name().name();
            if !allowed.contains(&name) {
                return Err(self.err(
                    InputErrorKind::UnknownColumn,
                    c,
                    name,
                    format!(
                        "one of {} inside <{}>",
                        allowed.join(", "),
                        n.tag_name().name()
                    ),
                ));
            }
        }
        Ok(())
    }

    fn text<'n>(&self, n: Node<'n, '_>) -> &'n str {
        n.text().unwrap_or("").trim()
    }

    fn number(&self, n: Node, allowed_units: &[&str]) -> Result<f64, InputError> {
        if let Some(u) = n.attribute("units")
            && !allowed_units
                .iter()
                .any(|a| a.eq_ignore_ascii_case(u.trim()))
        {
            return Err(self.err(
                InputErrorKind::Unsupported,
                n,
                u,
                format!("units=\"{}\"", allowed_units[0]),
            ));
        }
        let (line, col) = self.pos(n);
        oem::parse_number(
            self.path,
            self.text(n),
            line,
            Column::At {
                column: col,
                name: format!("<{}>", n.tag_name().name()),
            },
        )
    }
}

fn elements<'a, 'i>(n: Node<'a, 'i>) -> impl Iterator<Item = Node<'a, 'i>> {
    n.children().filter(|c| c.is_element())
}

fn child<'a, 'i>(n: Node<'a, 'i>, name: &str) -> Option<Node<'a, 'i>> {
    elements(n).find(|c| c.tag_name().name() == name)
}

fn units_for(name: &str) -> &'static [&'static str] {
    if name.ends_with("_DDOT") {
        &["km/s**2", "km/s^2", "km/s2"]
    } else if name.ends_with("_DOT") {
        &["km/s"]
    } else {
        &["km"]
    }
}

/// Reads an OEM in XML form.
pub fn read(path: &Path, bytes: &[u8]) -> Result<Loaded, IngestError> {
    let bytes = detect::strip_bom(bytes);
    detect::check_line_lengths(
        path,
        bytes,
        MAX_LINE_BYTES,
        "pretty-print the XML, e.g. with `xmllint --format`",
    )?;
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let upto = &bytes[..e.valid_up_to()];
        let line = upto.iter().filter(|&&c| c == b'\n').count() + 1;
        InputError::new(
            InputErrorKind::Malformed,
            path,
            line,
            None,
            "<invalid UTF-8>",
            "UTF-8 text",
        )
    })?;
    let doc = Document::parse(text).map_err(|e| {
        let p = e.pos();
        let kind = match e {
            roxmltree::Error::UnexpectedEndOfStream | roxmltree::Error::UnclosedRootNode => {
                InputErrorKind::Truncated
            }
            _ => InputErrorKind::Malformed,
        };
        let line_text = text
            .lines()
            .nth((p.row as usize).saturating_sub(1))
            .unwrap_or("")
            .trim();
        InputError::new(
            kind,
            path,
            p.row as usize,
            Some(Column::At {
                column: p.col as usize,
                name: "XML".into(),
            }),
            line_text,
            format!("well-formed XML ({e})"),
        )
    })?;
    let mut line_starts = vec![0];
    line_starts.extend(memchr::memchr_iter(b'\n', bytes).map(|p| p + 1));
    let ctx = Ctx { path, line_starts };
    let root = doc.root_element();
    let oem_node = if root.tag_name().name() == "oem" {
        root
    } else {
        root.descendants()
            .find(|n| n.is_element() && n.tag_name().name() == "oem")
            .ok_or_else(|| {
                ctx.err(
                    InputErrorKind::MissingColumn,
                    root,
                    root.tag_name().name(),
                    "an <oem> element",
                )
            })?
    };
    let version = oem_node.attribute("version").unwrap_or("");
    if !oem::VERSIONS.contains(&version) {
        return Err(ctx
            .err(
                InputErrorKind::Unsupported,
                oem_node,
                version,
                format!("an OEM version kappa reads ({})", oem::VERSIONS.join(", ")),
            )
            .into());
    }
    ctx.only(oem_node, &["header", "body"])?;
    let mut header_comments = Vec::new();
    if let Some(header) = child(oem_node, "header") {
        let mut allowed = vec!["COMMENT"];
        allowed.extend(oem::HEADER_KEYWORDS);
        ctx.only(header, &allowed)?;
        header_comments = elements(header)
            .filter(|n| n.tag_name().name() == "COMMENT")
            .map(|n| ctx.text(n).to_string())
            .collect();
    }
    let body = child(oem_node, "body").ok_or_else(|| {
        ctx.err(
            InputErrorKind::MissingColumn,
            oem_node,
            "oem",
            "a <body> element",
        )
    })?;
    ctx.only(body, &["segment"])?;
    let mut ephemerides = Vec::new();
    let mut warnings = Vec::new();
    for (index, seg) in elements(body).enumerate() {
        let mut e = read_segment(&ctx, seg, index, &mut warnings)?;
        let mut comments = header_comments.clone();
        comments.append(&mut e.comments);
        e.comments = comments;
        ephemerides.push(e);
    }
    if ephemerides.is_empty() {
        return Err(ctx
            .err(
                InputErrorKind::Empty,
                body,
                "body",
                "at least one <segment>",
            )
            .into());
    }
    Ok(Loaded {
        format: Format::OemXml,
        ephemerides,
        warnings,
    })
}

fn read_segment(
    ctx: &Ctx,
    seg: Node,
    index: usize,
    warnings: &mut Vec<String>,
) -> Result<Ephemeris, InputError> {
    ctx.only(seg, &["metadata", "data"])?;
    let md = child(seg, "metadata").ok_or_else(|| {
        ctx.err(
            InputErrorKind::MissingColumn,
            seg,
            "segment",
            "a <metadata> element",
        )
    })?;
    let mut meta = SegmentMeta {
        line: ctx.pos(md).0,
        ..Default::default()
    };
    let mut columns: Vec<(String, Column)> = Vec::new();
    for n in elements(md) {
        let name = n.tag_name().name();
        if name == "COMMENT" {
            meta.comments.push(ctx.text(n).to_string());
        } else {
            meta.push(ctx.path, name, ctx.text(n), ctx.pos(n).0, ctx.column(n))?;
            columns.push((name.to_string(), ctx.column(n)));
        }
    }
    let column_of = |key: &str| {
        columns
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, c)| c.clone())
            .unwrap_or(Column::At {
                column: 1,
                name: format!("<{key}>"),
            })
    };
    let mut seg_state = oem::start_segment(ctx.path, &meta, Format::OemXml, index, &column_of)?;
    let data = child(seg, "data").ok_or_else(|| {
        ctx.err(
            InputErrorKind::MissingColumn,
            seg,
            "segment",
            "a <data> element",
        )
    })?;
    for n in elements(data) {
        match n.tag_name().name() {
            "COMMENT" => seg_state.eph.comments.push(ctx.text(n).to_string()),
            "stateVector" => {
                let (line, _) = ctx.pos(n);
                let epoch_node = child(n, "EPOCH").ok_or_else(|| {
                    ctx.err(
                        InputErrorKind::MissingColumn,
                        n,
                        "stateVector",
                        "an <EPOCH>",
                    )
                })?;
                let mut v = [0.0; 9];
                let mut present = [false; 9];
                let mut epochs = 0;
                for c in elements(n) {
                    let name = c.tag_name().name();
                    if name == "EPOCH" {
                        epochs += 1;
                        if epochs > 1 {
                            return Err(ctx.err(
                                InputErrorKind::Malformed,
                                c,
                                name,
                                "one <EPOCH> per stateVector",
                            ));
                        }
                        continue;
                    }
                    let Some(k) = STATE.iter().position(|&s| s == name) else {
                        return Err(ctx.err(
                            InputErrorKind::UnknownColumn,
                            c,
                            name,
                            format!("one of EPOCH, {}", STATE.join(", ")),
                        ));
                    };
                    if present[k] {
                        return Err(ctx.err(
                            InputErrorKind::Malformed,
                            c,
                            name,
                            format!("one <{name}> per stateVector"),
                        ));
                    }
                    v[k] = ctx.number(c, units_for(name))?;
                    present[k] = true;
                }
                if let Some(k) = (0..6).find(|&k| !present[k]) {
                    return Err(ctx.err(
                        InputErrorKind::MissingColumn,
                        n,
                        "stateVector",
                        format!("an <{}> element", STATE[k]),
                    ));
                }
                let acc = present[6..].iter().any(|&p| p);
                if acc && !present[6..].iter().all(|&p| p) {
                    return Err(ctx.err(
                        InputErrorKind::MissingColumn,
                        n,
                        "stateVector",
                        "all of X_DDOT, Y_DDOT, Z_DDOT, or none",
                    ));
                }
                let (epoch_line, _) = ctx.pos(epoch_node);
                let epoch_text = ctx.text(epoch_node);
                let off =
                    seg_state.offset(ctx.path, epoch_text, epoch_line, ctx.column(epoch_node))?;
                seg_state.push_state(
                    ctx.path,
                    epoch_text,
                    epoch_line,
                    ctx.column(epoch_node),
                    off,
                    [
                        Vector3::new(v[0], v[1], v[2]),
                        Vector3::new(v[3], v[4], v[5]),
                    ],
                    acc.then(|| Vector3::new(v[6], v[7], v[8])),
                )?;
                // The sample's line is the stateVector's.
                *seg_state.eph.lines.last_mut().expect("just pushed") = line as u32;
            }
            "covarianceMatrix" => {
                let (line, _) = ctx.pos(n);
                let epoch_node = child(n, "EPOCH").ok_or_else(|| {
                    ctx.err(
                        InputErrorKind::MissingColumn,
                        n,
                        "covarianceMatrix",
                        "an <EPOCH>",
                    )
                })?;
                let (epoch_line, _) = ctx.pos(epoch_node);
                let off = seg_state.offset(
                    ctx.path,
                    ctx.text(epoch_node),
                    epoch_line,
                    ctx.column(epoch_node),
                )?;
                let frame = child(n, "COV_REF_FRAME").map(|f| ctx.text(f).to_string());
                let mut values = [f64::NAN; 21];
                for c in elements(n) {
                    let name = c.tag_name().name();
                    if matches!(name, "EPOCH" | "COV_REF_FRAME" | "COMMENT") {
                        continue;
                    }
                    let idx = covariance_index(name).ok_or_else(|| {
                        ctx.err(
                            InputErrorKind::UnknownColumn,
                            c,
                            name,
                            "a covariance element such as CX_X, CY_X, CZ_DOT_Z_DOT",
                        )
                    })?;
                    values[idx] = ctx.number(
                        c,
                        &[
                            "km**2",
                            "km**2/s",
                            "km**2/s**2",
                            "km^2",
                            "km^2/s",
                            "km^2/s^2",
                        ],
                    )?;
                }
                if let Some(k) = values.iter().position(|v| v.is_nan()) {
                    return Err(ctx.err(
                        InputErrorKind::MissingColumn,
                        n,
                        "covarianceMatrix",
                        format!(
                            "all 21 lower-triangular elements (missing {})",
                            covariance_name(k)
                        ),
                    ));
                }
                seg_state.eph.covariances.push(Covariance {
                    offset_ns: off,
                    frame,
                    matrix: oem::lower_triangular(&values),
                    line,
                });
            }
            other => {
                return Err(ctx.err(
                    InputErrorKind::UnknownColumn,
                    n,
                    other,
                    "COMMENT, stateVector or covarianceMatrix",
                ));
            }
        }
    }
    if seg_state.eph.is_empty() {
        return Err(ctx.err(
            InputErrorKind::Empty,
            data,
            "data",
            "at least one <stateVector>",
        ));
    }
    seg_state.finish(warnings)
}

/// Index in row-major lower-triangular order of `C<row>_<col>`.
fn covariance_index(name: &str) -> Option<usize> {
    (0..21).find(|&k| covariance_name(k) == name)
}

fn covariance_name(k: usize) -> String {
    // Row-major lower triangle: k = i (i + 1) / 2 + j with j <= i.
    let i = (0..6).rev().find(|&i| i * (i + 1) / 2 <= k).unwrap_or(0);
    let j = k - i * (i + 1) / 2;
    format!("C{}_{}", COV_AXES[i], COV_AXES[j.min(i)])
}
