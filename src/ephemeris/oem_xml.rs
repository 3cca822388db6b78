//! CCSDS OEM in XML form (NDM/XML, versions 2.0 and 3.0), read with `roxmltree`.
//!
//! The `<oem>` element may be the root or sit inside an `<ndm>` combined message. Each
//! `<segment>` gives one ephemeris; metadata and covariance are kept as for KVN. A `units`
//! attribute, when present, must name the standard unit (km, km/s, km/s**2).

use std::path::Path;

use hifitime::TimeScale;
use nalgebra::Vector3;
use roxmltree::{Document, Node};

use super::oem::{self, SegmentMeta};
use super::{Covariance, Ephemeris, Format, Loaded};
use crate::error::{Column, IngestError, InputError, InputErrorKind};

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
    let body = child(oem_node, "body").ok_or_else(|| {
        ctx.err(
            InputErrorKind::MissingColumn,
            oem_node,
            "oem",
            "a <body> element",
        )
    })?;
    let mut ephemerides = Vec::new();
    for (index, seg) in elements(body)
        .filter(|n| n.tag_name().name() == "segment")
        .enumerate()
    {
        ephemerides.push(read_segment(&ctx, seg, index)?);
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
        warnings: Vec::new(),
    })
}

fn read_segment(ctx: &Ctx, seg: Node, index: usize) -> Result<Ephemeris, InputError> {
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
    for n in elements(md) {
        let name = n.tag_name().name();
        if name == "COMMENT" {
            meta.comments.push(ctx.text(n).to_string());
        } else {
            meta.items
                .push((name.to_string(), ctx.text(n).to_string(), ctx.pos(n).0));
        }
    }
    let (mut e, scale) = oem::start_segment(ctx.path, &meta, Format::OemXml, index)?;
    let data = child(seg, "data").ok_or_else(|| {
        ctx.err(
            InputErrorKind::MissingColumn,
            seg,
            "segment",
            "a <data> element",
        )
    })?;
    let mut has_acc: Option<bool> = None;
    for n in elements(data) {
        match n.tag_name().name() {
            "COMMENT" => e.comments.push(ctx.text(n).to_string()),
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
                let epoch = epoch_of(ctx, epoch_node, scale)?;
                let mut v = [0.0; 9];
                let mut present = [false; 9];
                for c in elements(n) {
                    let name = c.tag_name().name();
                    if name == "EPOCH" {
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
                match has_acc {
                    None => has_acc = Some(acc),
                    Some(a) if a != acc => {
                        return Err(ctx.err(
                            InputErrorKind::FieldCount,
                            n,
                            "stateVector",
                            "the same elements as the segment's first stateVector (accelerations in all or none)",
                        ));
                    }
                    _ => {}
                }
                let off = offset(ctx, &e, epoch, epoch_node)?;
                e.push(
                    off,
                    Vector3::new(v[0], v[1], v[2]),
                    Some(Vector3::new(v[3], v[4], v[5])),
                    acc.then(|| Vector3::new(v[6], v[7], v[8])),
                    line,
                );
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
                let epoch = epoch_of(ctx, epoch_node, scale)?;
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
                let off = offset(ctx, &e, epoch, epoch_node)?;
                e.covariances.push(Covariance {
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
    if e.is_empty() {
        return Err(ctx.err(
            InputErrorKind::Empty,
            data,
            "data",
            "at least one <stateVector>",
        ));
    }
    e.rebase_to_first();
    Ok(e)
}

fn epoch_of(ctx: &Ctx, n: Node, scale: TimeScale) -> Result<hifitime::Epoch, InputError> {
    let (line, _) = ctx.pos(n);
    oem::parse_epoch(ctx.path, ctx.text(n), line, "EPOCH", scale)
}

fn offset(ctx: &Ctx, e: &Ephemeris, epoch: hifitime::Epoch, n: Node) -> Result<i64, InputError> {
    super::time::offset_ns(e.origin, epoch).ok_or_else(|| {
        ctx.err(
            InputErrorKind::Malformed,
            n,
            ctx.text(n),
            "an epoch within 292 years of START_TIME",
        )
    })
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
