//! Format detection from content (the extension is not trusted).
//!
//! - SP3: the first line is `#` + a version letter + `P` or `V` + a 4-digit year. Any letter
//!   counts, so that `#eP2024...` reaches the SP3 reader and is refused there as an
//!   unsupported version at line 1 (not read as a CSV whose `#` lines are comments).
//! - OEM KVN: the first keyword line is `CCSDS_OEM_VERS = ...`.
//! - OEM XML: the document starts with `<` and has an `<oem` element.
//! - CSV: anything else whose first non-comment line is a header row with an `x` column.

use std::path::Path;

use super::Format;
use crate::input::{Column, InputError, InputErrorKind};

/// True when the bytes hold nothing but whitespace.
pub fn is_blank(bytes: &[u8]) -> bool {
    bytes.iter().all(|b| b.is_ascii_whitespace())
}

/// The bytes without a leading UTF-8 byte-order mark.
pub fn strip_bom(b: &[u8]) -> &[u8] {
    b.strip_prefix(&[0xEF, 0xBB, 0xBF][..]).unwrap_or(b)
}

/// Error at the first line longer than `cap` bytes (`what` names the format and its cap's
/// reason, for the message). One pass with `memchr` over the bytes, before any parsing, so
/// that a hostile line (a stream of NULs, a file with no newline) is refused by its number.
pub fn check_line_lengths(
    path: &Path,
    bytes: &[u8],
    cap: usize,
    what: &str,
) -> Result<(), InputError> {
    let mut start = 0;
    let ends = memchr::memchr_iter(b'\n', bytes).chain(std::iter::once(bytes.len()));
    for (line, end) in (1..).zip(ends) {
        if end - start > cap {
            let head = String::from_utf8_lossy(&bytes[start..start + 60]);
            return Err(InputError::new(
                InputErrorKind::Malformed,
                path,
                line,
                Some(Column::Chars {
                    first: cap + 1,
                    last: end - start,
                    name: "line length".into(),
                }),
                head.escape_debug().to_string(),
                format!(
                    "a line of at most {cap} bytes ({what}); this one has {}",
                    end - start
                ),
            ));
        }
        start = end + 1;
    }
    Ok(())
}

/// Detects the format of `bytes`.
pub fn detect(path: &Path, bytes: &[u8]) -> Result<Format, InputError> {
    let b = strip_bom(bytes);
    let start = b.iter().position(|c| !c.is_ascii_whitespace()).unwrap_or(0);
    let head = &b[start..b.len().min(start + 4096)];
    let first_line = head.split(|&c| c == b'\n').next().unwrap_or(b"");
    if first_line.len() >= 7
        && first_line[0] == b'#'
        && first_line[1].is_ascii_alphabetic()
        && matches!(first_line[2], b'P' | b'V')
        && first_line[3..7].iter().all(u8::is_ascii_digit)
    {
        return Ok(Format::Sp3);
    }
    if head.first() == Some(&b'<') {
        let text = String::from_utf8_lossy(&b[start..b.len().min(start + 65536)]);
        if text.contains("<oem") {
            return Ok(Format::OemXml);
        }
        return Err(InputError::new(
            InputErrorKind::Unsupported,
            path,
            1,
            None,
            String::from_utf8_lossy(first_line).trim(),
            "an XML document with an <oem> element (CCSDS OEM XML)",
        ));
    }
    for line in head.split(|&c| c == b'\n') {
        let t = String::from_utf8_lossy(line);
        let t = t.trim();
        if t.is_empty() || t.starts_with("COMMENT") {
            continue;
        }
        if t.starts_with("CCSDS_OEM_VERS") {
            return Ok(Format::OemKvn);
        }
        break;
    }
    Ok(Format::Csv)
}
