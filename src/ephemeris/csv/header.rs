//! The preamble of a CSV ephemeris: the comment lines before the header row (`# epoch:`,
//! `# frame:`, `# center:`, `# object:`, `# comment`), and the header row itself.

use std::path::Path;

use hifitime::{Epoch, TimeScale};

use super::fields::comment_value;
use super::{MAX_LINE_BYTES, too_long};
use crate::input::{Column, InputError, InputErrorKind};
use crate::time::{self, RoundingTally, trim_ascii};

/// Header comments that set metadata.
#[derive(Debug, Default)]
pub(super) struct HeaderMeta {
    /// The `# epoch:` instant, the scale it names, and its line.
    pub(super) epoch: Option<(Epoch, TimeScale, usize)>,
    /// Values of `# frame:`, `# center:`, `# object:` with their lines.
    pub(super) frame: Option<(String, usize)>,
    pub(super) center: Option<(String, usize)>,
    pub(super) object: Option<String>,
    pub(super) comments: Vec<String>,
}

/// What comes before the data rows.
#[derive(Debug)]
pub(super) struct Preamble<'b> {
    pub(super) meta: HeaderMeta,
    /// The header row, without its line break.
    pub(super) header: &'b [u8],
    /// The header row as text, for messages.
    pub(super) header_text: String,
    /// The header row's 1-based line.
    pub(super) header_line: usize,
    /// The byte offset where the data rows start.
    pub(super) data_start: usize,
    /// The `# epoch:` comment, when it was rounded to the nanosecond.
    pub(super) rounding: RoundingTally,
}

/// Reads the comment lines up to the header row (the first line that is neither blank nor
/// a comment); a file without one is empty.
pub(super) fn read_preamble<'b>(path: &Path, bytes: &'b [u8]) -> Result<Preamble<'b>, InputError> {
    let mut meta = HeaderMeta::default();
    let mut rounding = RoundingTally::default();
    let mut line_no = 0usize;
    let mut pos = 0usize;
    while pos < bytes.len() {
        let end = memchr::memchr(b'\n', &bytes[pos..]).map_or(bytes.len(), |p| pos + p);
        let line = &bytes[pos..end];
        pos = (end + 1).min(bytes.len());
        line_no += 1;
        if line.strip_suffix(b"\r").unwrap_or(line).len() > MAX_LINE_BYTES {
            return Err(too_long(path, line_no, line));
        }
        let t = trim_ascii(line);
        if t.is_empty() {
            continue;
        }
        if t[0] == b'#' {
            read_comment(path, &t[1..], line_no, &mut meta, &mut rounding)?;
            continue;
        }
        let header = line.strip_suffix(b"\r").unwrap_or(line);
        return Ok(Preamble {
            meta,
            header,
            header_text: String::from_utf8_lossy(header).into_owned(),
            header_line: line_no,
            data_start: pos,
            rounding,
        });
    }
    Err(InputError::new(
        InputErrorKind::Empty,
        path,
        line_no,
        None,
        "",
        "a header row naming the columns (t or epoch, x, y, z, ...)",
    ))
}

/// One comment line before the header (`body` without its `#`): a `key: value` that sets
/// metadata, a `comment TEXT` kept as the ephemeris' comment, or anything else, ignored.
fn read_comment(
    path: &Path,
    body: &[u8],
    line_no: usize,
    meta: &mut HeaderMeta,
    rounding: &mut RoundingTally,
) -> Result<(), InputError> {
    let text = String::from_utf8_lossy(body).trim().to_string();
    if let Some((k, v)) = text.split_once(':') {
        let v = v.trim().to_string();
        match k.trim().to_ascii_lowercase().as_str() {
            "epoch" => {
                let e = time::parse_scaled_epoch(&v).ok_or_else(|| {
                    InputError::new(
                        InputErrorKind::Malformed,
                        path,
                        line_no,
                        Some(Column::At {
                            column: 1,
                            name: "# epoch".into(),
                        }),
                        &v,
                        "an ISO 8601 epoch with a time scale, e.g. 2024-03-01T00:00:00 UTC",
                    )
                })?;
                if e.rounded {
                    rounding.note(line_no);
                }
                meta.epoch = Some((e.epoch, e.scale, line_no));
            }
            "frame" => meta.frame = Some((comment_value(&v), line_no)),
            "center" | "centre" => meta.center = Some((comment_value(&v), line_no)),
            "object" => meta.object = Some(comment_value(&v)),
            _ => {}
        }
    }
    if let Some(c) = text
        .strip_prefix("comment ")
        .or(text.strip_prefix("comment"))
    {
        meta.comments.push(c.to_string());
    }
    Ok(())
}
