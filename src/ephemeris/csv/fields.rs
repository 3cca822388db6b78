//! Splitting a CSV line into fields, RFC 4180 style, one line per record.

use crate::input::{InputError, InputErrorKind};
use crate::time::trim_ascii;

/// How a quoted field went wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum QuoteProblem {
    /// No closing quote on the line.
    Unclosed,
    /// Text other than spaces between the closing quote and the delimiter.
    TextAfter,
}

impl QuoteProblem {
    pub(super) fn expected(self) -> &'static str {
        match self {
            QuoteProblem::Unclosed => {
                "a closing quote on the same line (kappa CSV holds one record per line, so a quoted field cannot span lines)"
            }
            QuoteProblem::TextAfter => {
                "the delimiter right after the closing quote (a quote inside a quoted field is written as two quotes)"
            }
        }
    }
}

/// Splits a line (without its line break) into fields at `delim` as RFC 4180 does: a field
/// that starts with a double quote ends at the next lone quote, may hold the delimiter, and
/// has `""` for each quote inside; unquoted fields are trimmed of ASCII whitespace (a quote
/// inside one is kept as text). `f` gets each field's index and text: a slice of the line
/// except for a quoted field with a doubled quote, which is copied once. `bad_quote` makes
/// the error for a quoted field that does not close on the line or is followed by text.
#[inline]
pub(super) fn for_each_field(
    line: &[u8],
    delim: u8,
    mut f: impl FnMut(usize, &[u8]) -> Result<(), InputError>,
    bad_quote: impl Fn(usize, QuoteProblem) -> InputError,
) -> Result<usize, InputError> {
    let mut idx = 0;
    let mut p = 0;
    let mut unescaped = Vec::new();
    loop {
        let mut q = p;
        while q < line.len() && line[q] != delim && line[q].is_ascii_whitespace() {
            q += 1;
        }
        let next = if line.get(q) == Some(&b'"') {
            let mut r = q + 1;
            let mut doubled = false;
            let close = loop {
                let Some(o) = memchr::memchr(b'"', &line[r..]) else {
                    return Err(bad_quote(idx, QuoteProblem::Unclosed));
                };
                if line.get(r + o + 1) == Some(&b'"') {
                    doubled = true;
                    r += o + 2;
                } else {
                    break r + o;
                }
            };
            let mut e = close + 1;
            while e < line.len() && line[e] != delim && line[e].is_ascii_whitespace() {
                e += 1;
            }
            let next = match line.get(e) {
                None => None,
                Some(&c) if c == delim => Some(e + 1),
                Some(_) => return Err(bad_quote(idx, QuoteProblem::TextAfter)),
            };
            let content = &line[q + 1..close];
            if doubled {
                unescaped.clear();
                let mut k = 0;
                while k < content.len() {
                    unescaped.push(content[k]);
                    k += if content[k] == b'"' { 2 } else { 1 };
                }
                f(idx, &unescaped)?;
            } else {
                f(idx, content)?;
            }
            next
        } else {
            let (field, next) = match memchr::memchr(delim, &line[p..]) {
                Some(o) => (&line[p..p + o], Some(p + o + 1)),
                None => (&line[p..], None),
            };
            let field = if field.first().is_some_and(|c| c.is_ascii_whitespace())
                || field.last().is_some_and(|c| c.is_ascii_whitespace())
            {
                trim_ascii(field)
            } else {
                field
            };
            f(idx, field)?;
            next
        };
        idx += 1;
        match next {
            Some(n) => p = n,
            None => return Ok(idx),
        }
    }
}

/// A header comment's value read back: a value in double quotes (as `push_field` writes
/// one) is unquoted; any other text is taken as it is.
pub(super) fn comment_value(v: &str) -> String {
    let b = v.as_bytes();
    if b.first() == Some(&b'"') {
        let mut out = None;
        let ok = for_each_field(
            b,
            0,
            |_, f| {
                out = Some(String::from_utf8_lossy(f).into_owned());
                Ok(())
            },
            |_, _| InputError::new(InputErrorKind::Malformed, "", 0, None, "", ""),
        );
        if ok.is_ok_and(|n| n == 1)
            && let Some(o) = out
        {
            return o;
        }
    }
    v.to_string()
}
