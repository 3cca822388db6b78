//! CCSDS OEM in XML form (NDM/XML, versions 2.0 and 3.0), read as a stream of `quick-xml`
//! events: no document tree is built, so the read holds the file's text and the states it
//! has taken, nothing more (a tree of the 15-day ISS OEM, 3 MB of XML, took 17 MB).
//!
//! The `<oem>` element may be the root or sit inside an `<ndm>` combined message (the first
//! one is read; the rest of the document must still be well-formed). Each `<segment>` gives
//! one ephemeris, its `<metadata>` before its `<data>` as the schema orders them; metadata,
//! comments and covariance are kept, and checked, as for KVN ([`super::oem`]: the same
//! keywords, frames, centres, span and optional accelerations). A `units` attribute, when
//! present, must name the standard unit (km, km/s, km/s**2). An element the schema does not
//! place where it stands is an error at its line and column, and so is one given twice where
//! the schema allows one. The predefined entities and character references are resolved. A
//! UTF-8 byte-order mark is skipped; a line longer than [`MAX_LINE_BYTES`] is refused.

use std::borrow::Cow;
use std::cell::Cell;
use std::path::Path;

use nalgebra::Vector3;
use quick_xml::Reader;
use quick_xml::events::{BytesRef, BytesStart, Event};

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
const COV_UNITS: [&str; 6] = [
    "km**2",
    "km**2/s",
    "km**2/s**2",
    "km^2",
    "km^2/s",
    "km^2/s^2",
];

/// An element as it opens: its local name, where its `<` stands, whether it is empty
/// (`<x/>`), and the two attributes the schema gives meaning to.
struct Elem<'a> {
    name: &'a str,
    at: usize,
    empty: bool,
    version: Option<String>,
    units: Option<String>,
}

/// The event stream, with the open elements and a line counter.
struct Xml<'a> {
    path: &'a Path,
    text: &'a str,
    reader: Reader<&'a [u8]>,
    /// The open elements, outermost first: name and byte offset.
    open: Vec<(&'a str, usize)>,
    /// The last position asked for and its 1-based line, so that the next lookup counts
    /// newlines from there (positions are asked for in nearly increasing order).
    cursor: Cell<(usize, usize)>,
}

impl<'a> Xml<'a> {
    fn new(path: &'a Path, text: &'a str) -> Self {
        Xml {
            path,
            text,
            reader: {
                let mut r = Reader::from_str(text);
                // `--` inside a comment is not well-formed XML.
                r.config_mut().check_comments = true;
                r
            },
            open: Vec::new(),
            cursor: Cell::new((0, 1)),
        }
    }

    /// 1-based line and byte column of byte offset `at`.
    fn pos(&self, at: usize) -> (usize, usize) {
        let b = self.text.as_bytes();
        let at = at.min(b.len());
        let (p, line) = self.cursor.get();
        let line = if at >= p {
            line + memchr::memchr_iter(b'\n', &b[p..at]).count()
        } else {
            line - memchr::memchr_iter(b'\n', &b[at..p]).count()
        };
        self.cursor.set((at, line));
        let start = memchr::memrchr(b'\n', &b[..at]).map_or(0, |i| i + 1);
        (line, at - start + 1)
    }

    fn line(&self, e: &Elem) -> usize {
        self.pos(e.at).0
    }

    fn column(&self, e: &Elem) -> Column {
        Column::At {
            column: self.pos(e.at).1,
            name: format!("<{}>", e.name),
        }
    }

    fn err(
        &self,
        kind: InputErrorKind,
        e: &Elem,
        text: &str,
        expected: impl Into<String>,
    ) -> InputError {
        InputError::new(
            kind,
            self.path,
            self.line(e),
            Some(self.column(e)),
            text,
            expected,
        )
    }

    /// The trimmed text of the line holding byte offset `at`.
    fn line_text(&self, at: usize) -> &'a str {
        let b = self.text.as_bytes();
        let at = at.min(b.len());
        let start = memchr::memrchr(b'\n', &b[..at]).map_or(0, |i| i + 1);
        let end = memchr::memchr(b'\n', &b[at..]).map_or(b.len(), |i| at + i);
        self.text[start..end].trim()
    }

    /// An error of XML itself (not of the OEM) at byte offset `at`.
    fn malformed(&self, kind: InputErrorKind, at: usize, expected: String) -> InputError {
        let (line, column) = self.pos(at);
        let found = match self.line_text(at) {
            "" if at >= self.text.len() => "the end of the file",
            text => text,
        };
        InputError::new(
            kind,
            self.path,
            line,
            Some(Column::At {
                column,
                name: "XML".into(),
            }),
            found,
            expected,
        )
    }

    /// The next event and the byte offset where it begins. Keeps the stack of open elements;
    /// the end of the input with elements open is a truncated file.
    fn next(&mut self) -> Result<(Event<'a>, usize), InputError> {
        let at = self.reader.buffer_position() as usize;
        let ev = self.reader.read_event().map_err(|e| {
            // An error the parser met at the end of the input, or in markup or a reference
            // that nothing after it closes (no `>` or `;` follows), is the file ending early;
            // anywhere else the markup is wrong.
            let from = (self.reader.error_position() as usize).min(self.text.len());
            let unclosed = memchr::memchr2(b'>', b';', &self.text.as_bytes()[from..]).is_none();
            let kind = if unclosed || self.reader.buffer_position() as usize >= self.text.len() {
                InputErrorKind::Truncated
            } else {
                InputErrorKind::Malformed
            };
            let why = match std::error::Error::source(&e) {
                Some(inner) => format!("{e}: {inner}"),
                None => e.to_string(),
            };
            self.malformed(
                kind,
                self.reader.error_position() as usize,
                format!("well-formed XML ({why})"),
            )
        })?;
        // Every event is checked where it stands, whether the reader interprets it or passes
        // over it: tags (a name, well-formed attributes, none twice), references (known),
        // declarations (before the root only).
        match &ev {
            Event::Start(s) | Event::Empty(s) => {
                let name = self.name_at(s, at);
                if name.is_empty() {
                    return Err(self.malformed(
                        InputErrorKind::Malformed,
                        at,
                        "well-formed XML (a tag with a name)".into(),
                    ));
                }
                self.check_attributes(s, at)?;
                if matches!(ev, Event::Start(_)) {
                    self.open.push((name, at));
                }
            }
            Event::End(_) => {
                self.open.pop();
            }
            Event::GeneralRef(r) => {
                self.reference(r, at)?;
            }
            Event::Decl(_) | Event::DocType(_) if !self.open.is_empty() => {
                return Err(self.malformed(
                    InputErrorKind::Malformed,
                    at,
                    "well-formed XML (a declaration only before the root element)".into(),
                ));
            }
            Event::Eof => {
                if let Some(&(name, opened)) = self.open.last() {
                    let line = self.pos(opened).0;
                    return Err(self.malformed(
                        InputErrorKind::Truncated,
                        self.text.len(),
                        format!(
                            "</{name}> closing the <{name}> of line {line}: the file ends first"
                        ),
                    ));
                }
            }
            _ => {}
        }
        Ok((ev, at))
    }

    /// The character a reference stands for: a character reference, or one of the five
    /// predefined entities (a document type's own entities are not expanded).
    fn reference(&self, r: &BytesRef, at: usize) -> Result<char, InputError> {
        let c = match r.resolve_char_ref() {
            Ok(Some(c)) => Some(c),
            Ok(None) => match r.as_ref() {
                "lt" => Some('<'),
                "gt" => Some('>'),
                "amp" => Some('&'),
                "apos" => Some('\''),
                "quot" => Some('"'),
                _ => None,
            },
            Err(_) => None,
        };
        c.ok_or_else(|| {
            self.malformed(
                InputErrorKind::Malformed,
                at,
                "a predefined entity (&lt; &gt; &amp; &apos; &quot;) or a character reference"
                    .into(),
            )
        })
    }

    /// Error unless every attribute of the tag at `at` is well-formed, given once, and its
    /// value's references known.
    fn check_attributes(&self, s: &BytesStart, at: usize) -> Result<(), InputError> {
        for a in s.attributes() {
            let a = a.map_err(|err| {
                self.malformed(
                    InputErrorKind::Malformed,
                    at,
                    format!("well-formed XML attributes ({err})"),
                )
            })?;
            a.normalized_value(quick_xml::XmlVersion::Implicit1_0)
                .map_err(|err| {
                    self.malformed(
                        InputErrorKind::Malformed,
                        at,
                        format!("an attribute value with known entities ({err})"),
                    )
                })?;
        }
        Ok(())
    }

    /// The local name (after any namespace prefix) of the tag starting at `at`, borrowed
    /// from the text.
    fn name_at(&self, s: &BytesStart, at: usize) -> &'a str {
        let len = s.name().as_ref().len();
        let full = self.text.get(at + 1..at + 1 + len).unwrap_or("");
        full.rsplit(':').next().unwrap_or(full)
    }

    /// An element from its start tag ([`Xml::next`] checked its attributes already).
    fn elem(&self, s: &BytesStart, at: usize, empty: bool) -> Elem<'a> {
        let mut e = Elem {
            name: self.name_at(s, at),
            at,
            empty,
            version: None,
            units: None,
        };
        for a in s.attributes().flatten() {
            let slot = match a.key.local_name().as_ref() {
                "version" => &mut e.version,
                "units" => &mut e.units,
                _ => continue,
            };
            if let Ok(value) = a.normalized_value(quick_xml::XmlVersion::Implicit1_0) {
                *slot = Some(value.trim().to_string());
            }
        }
        e
    }

    /// The next child element of `parent`, or `None` at its end. Text, comments and
    /// processing instructions between children are passed over.
    fn child(&mut self, parent: &Elem<'a>) -> Result<Option<Elem<'a>>, InputError> {
        if parent.empty {
            return Ok(None);
        }
        loop {
            match self.next()? {
                (Event::Start(s), at) => return Ok(Some(self.elem(&s, at, false))),
                (Event::Empty(s), at) => return Ok(Some(self.elem(&s, at, true))),
                (Event::End(_), _) => return Ok(None),
                _ => {}
            }
        }
    }

    /// The trimmed text of a leaf element, with entities resolved; an element inside it is
    /// an error.
    fn leaf(&mut self, e: &Elem<'a>) -> Result<Cow<'a, str>, InputError> {
        if e.empty {
            return Ok(Cow::Borrowed(""));
        }
        let mut out: Cow<'a, str> = Cow::Borrowed("");
        let append = |out: &mut Cow<'a, str>, piece: Cow<'a, str>| {
            if out.is_empty() {
                *out = piece;
            } else {
                out.to_mut().push_str(&piece);
            }
        };
        loop {
            match self.next()? {
                (Event::Text(t), _) => append(&mut out, t.xml10_content()),
                (Event::CData(c), _) => append(&mut out, c.xml10_content()),
                (Event::GeneralRef(r), at) => {
                    let c = self.reference(&r, at)?;
                    append(&mut out, Cow::Owned(c.to_string()));
                }
                (Event::Start(s) | Event::Empty(s), at) => {
                    let c = self.elem(&s, at, false);
                    return Err(self.err(
                        InputErrorKind::UnknownColumn,
                        &c,
                        c.name,
                        format!("text, not an element, inside <{}>", e.name),
                    ));
                }
                (Event::End(_), _) => break,
                _ => {}
            }
        }
        Ok(match out {
            Cow::Borrowed(s) => Cow::Borrowed(s.trim()),
            Cow::Owned(s) => Cow::Owned(s.trim().to_string()),
        })
    }

    /// Passes over the rest of element `e`, whose start tag was the last event.
    fn skip(&mut self, e: &Elem<'a>) -> Result<(), InputError> {
        if e.empty {
            return Ok(());
        }
        let depth = self.open.len();
        while self.open.len() >= depth {
            self.next()?;
        }
        Ok(())
    }

    /// Error unless `e` is one of `allowed` inside `parent`.
    fn only(&self, parent: &Elem, e: &Elem, allowed: &[&str]) -> Result<(), InputError> {
        if allowed.contains(&e.name) {
            return Ok(());
        }
        Err(self.err(
            InputErrorKind::UnknownColumn,
            e,
            e.name,
            format!("one of {} inside <{}>", allowed.join(", "), parent.name),
        ))
    }

    /// Error when `seen` says `e` came before in `parent`.
    fn once(&self, parent: &Elem, e: &Elem, seen: bool) -> Result<(), InputError> {
        if seen {
            return Err(self.err(
                InputErrorKind::Malformed,
                e,
                e.name,
                format!("one <{}> per <{}>", e.name, parent.name),
            ));
        }
        Ok(())
    }

    /// A number from a leaf element, with its `units` attribute checked.
    fn number(&mut self, e: &Elem<'a>, allowed_units: &[&str]) -> Result<f64, InputError> {
        if let Some(u) = &e.units
            && !allowed_units.iter().any(|a| a.eq_ignore_ascii_case(u))
        {
            return Err(self.err(
                InputErrorKind::Unsupported,
                e,
                u,
                format!("units=\"{}\"", allowed_units[0]),
            ));
        }
        let text = self.leaf(e)?;
        let (line, _) = self.pos(e.at);
        oem::parse_number(self.path, &text, line, self.column(e))
    }
}

/// XML's white space (space, tab, carriage return, line feed; not Unicode's other spaces).
const XML_SPACE: [char; 4] = [' ', '\t', '\r', '\n'];

fn is_space(text: &str) -> bool {
    text.trim_matches(XML_SPACE).is_empty()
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
    let mut x = Xml::new(path, text);
    let root = root(&mut x)?;
    let loaded = if root.name == "oem" {
        read_oem(&mut x, &root)?
    } else {
        // A combined message: the first <oem> at any depth.
        let mut found = None;
        if !root.empty {
            let depth = x.open.len();
            while x.open.len() >= depth {
                match x.next()? {
                    (Event::Start(s), at) if found.is_none() && x.name_at(&s, at) == "oem" => {
                        let e = x.elem(&s, at, false);
                        found = Some(read_oem(&mut x, &e)?);
                    }
                    (Event::Empty(s), at) if found.is_none() && x.name_at(&s, at) == "oem" => {
                        let e = x.elem(&s, at, true);
                        found = Some(read_oem(&mut x, &e)?);
                    }
                    _ => {}
                }
            }
        }
        found.ok_or_else(|| {
            x.err(
                InputErrorKind::MissingColumn,
                &root,
                root.name,
                "an <oem> element",
            )
        })?
    };
    epilogue(&mut x)?;
    Ok(loaded)
}

/// The root element, after the prolog (declaration, comments, processing instructions, a
/// document type).
fn root<'a>(x: &mut Xml<'a>) -> Result<Elem<'a>, InputError> {
    loop {
        match x.next()? {
            (Event::Start(s), at) => return Ok(x.elem(&s, at, false)),
            (Event::Empty(s), at) => return Ok(x.elem(&s, at, true)),
            (Event::Text(t), at) if !is_space(t.as_ref()) => {
                return Err(x.malformed(
                    InputErrorKind::Malformed,
                    at + (t.len() - t.as_ref().trim_start_matches(XML_SPACE).len()),
                    "well-formed XML (text before the root element)".into(),
                ));
            }
            (Event::Eof, at) => {
                return Err(x.malformed(
                    InputErrorKind::Empty,
                    at,
                    "an XML document with a root element".into(),
                ));
            }
            (Event::End(_) | Event::CData(_) | Event::GeneralRef(_), at) => {
                return Err(x.malformed(
                    InputErrorKind::Malformed,
                    at,
                    "well-formed XML (a root element first)".into(),
                ));
            }
            _ => {}
        }
    }
}

/// After the root element: nothing but whitespace, comments and processing instructions.
fn epilogue(x: &mut Xml) -> Result<(), InputError> {
    loop {
        match x.next()? {
            (Event::Eof, _) => return Ok(()),
            (Event::Text(t), _) if is_space(t.as_ref()) => {}
            (Event::Comment(_) | Event::PI(_), _) => {}
            (_, at) => {
                let skip = x.text[at..].len() - x.text[at..].trim_start_matches(XML_SPACE).len();
                return Err(x.malformed(
                    InputErrorKind::Malformed,
                    at + skip,
                    "well-formed XML (nothing after the root element)".into(),
                ));
            }
        }
    }
}

fn read_oem<'a>(x: &mut Xml<'a>, oem_elem: &Elem<'a>) -> Result<Loaded, InputError> {
    let version = oem_elem.version.as_deref().unwrap_or("");
    if !oem::VERSIONS.contains(&version) {
        return Err(x.err(
            InputErrorKind::Unsupported,
            oem_elem,
            version,
            format!("an OEM version kappa reads ({})", oem::VERSIONS.join(", ")),
        ));
    }
    let mut header_comments = Vec::new();
    let (mut header_seen, mut body_seen) = (false, false);
    let mut ephemerides = Vec::new();
    let mut warnings = Vec::new();
    while let Some(c) = x.child(oem_elem)? {
        x.only(oem_elem, &c, &["header", "body"])?;
        if c.name == "header" {
            x.once(oem_elem, &c, header_seen)?;
            header_seen = true;
            let mut allowed = vec!["COMMENT"];
            allowed.extend(oem::HEADER_KEYWORDS);
            while let Some(k) = x.child(&c)? {
                x.only(&c, &k, &allowed)?;
                let text = x.leaf(&k)?;
                if k.name == "COMMENT" {
                    header_comments.push(text.into_owned());
                }
            }
        } else {
            x.once(oem_elem, &c, body_seen)?;
            body_seen = true;
            while let Some(seg) = x.child(&c)? {
                x.only(&c, &seg, &["segment"])?;
                let index = ephemerides.len();
                ephemerides.push(read_segment(x, &seg, index, &mut warnings)?);
            }
            if ephemerides.is_empty() {
                return Err(x.err(InputErrorKind::Empty, &c, "body", "at least one <segment>"));
            }
        }
    }
    if !body_seen {
        return Err(x.err(
            InputErrorKind::MissingColumn,
            oem_elem,
            "oem",
            "a <body> element",
        ));
    }
    for e in &mut ephemerides {
        let mut comments = header_comments.clone();
        comments.append(&mut e.comments);
        e.comments = comments;
    }
    Ok(Loaded {
        format: Format::OemXml,
        ephemerides,
        warnings,
    })
}

fn read_segment<'a>(
    x: &mut Xml<'a>,
    seg: &Elem<'a>,
    index: usize,
    warnings: &mut Vec<String>,
) -> Result<Ephemeris, InputError> {
    let mut seg_state = None;
    let mut data_seen = false;
    while let Some(c) = x.child(seg)? {
        x.only(seg, &c, &["metadata", "data"])?;
        if c.name == "metadata" {
            x.once(seg, &c, seg_state.is_some())?;
            seg_state = Some(read_metadata(x, &c, index)?);
            continue;
        }
        x.once(seg, &c, data_seen)?;
        data_seen = true;
        let Some(state) = seg_state.as_mut() else {
            return Err(x.err(
                InputErrorKind::MissingColumn,
                &c,
                "data",
                "a <metadata> element before the <data>",
            ));
        };
        read_data(x, &c, state)?;
        if state.eph.is_empty() {
            return Err(x.err(
                InputErrorKind::Empty,
                &c,
                "data",
                "at least one <stateVector>",
            ));
        }
    }
    let missing = if seg_state.is_none() {
        Some("a <metadata> element")
    } else if !data_seen {
        Some("a <data> element")
    } else {
        None
    };
    if let Some(expected) = missing {
        return Err(x.err(InputErrorKind::MissingColumn, seg, "segment", expected));
    }
    seg_state.expect("checked above").finish(warnings)
}

fn read_metadata<'a>(
    x: &mut Xml<'a>,
    md: &Elem<'a>,
    index: usize,
) -> Result<oem::Segment, InputError> {
    let mut meta = SegmentMeta {
        line: x.line(md),
        ..Default::default()
    };
    let mut columns: Vec<(String, Column)> = Vec::new();
    while let Some(n) = x.child(md)? {
        let text = x.leaf(&n)?;
        if n.name == "COMMENT" {
            meta.comments.push(text.into_owned());
        } else {
            let column = x.column(&n);
            meta.push(x.path, n.name, &text, x.line(&n), column.clone())?;
            columns.push((n.name.to_string(), column));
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
    oem::start_segment(x.path, &meta, Format::OemXml, index, &column_of)
}

fn read_data<'a>(
    x: &mut Xml<'a>,
    data: &Elem<'a>,
    seg_state: &mut oem::Segment,
) -> Result<(), InputError> {
    while let Some(n) = x.child(data)? {
        match n.name {
            "COMMENT" => {
                let text = x.leaf(&n)?;
                seg_state.eph.comments.push(text.into_owned());
            }
            "stateVector" => read_state(x, &n, seg_state)?,
            "covarianceMatrix" => read_covariance(x, &n, seg_state)?,
            other => {
                return Err(x.err(
                    InputErrorKind::UnknownColumn,
                    &n,
                    other,
                    "COMMENT, stateVector or covarianceMatrix",
                ));
            }
        }
    }
    Ok(())
}

fn read_state<'a>(
    x: &mut Xml<'a>,
    n: &Elem<'a>,
    seg_state: &mut oem::Segment,
) -> Result<(), InputError> {
    let mut v = [0.0; 9];
    let mut present = [false; 9];
    let mut epoch: Option<(Elem<'a>, Cow<'a, str>)> = None;
    while let Some(c) = x.child(n)? {
        if c.name == "EPOCH" {
            if epoch.is_some() {
                return Err(x.err(
                    InputErrorKind::Malformed,
                    &c,
                    c.name,
                    "one <EPOCH> per stateVector",
                ));
            }
            let text = x.leaf(&c)?;
            epoch = Some((c, text));
            continue;
        }
        let Some(k) = STATE.iter().position(|&s| s == c.name) else {
            return Err(x.err(
                InputErrorKind::UnknownColumn,
                &c,
                c.name,
                format!("one of EPOCH, {}", STATE.join(", ")),
            ));
        };
        if present[k] {
            return Err(x.err(
                InputErrorKind::Malformed,
                &c,
                c.name,
                format!("one <{}> per stateVector", c.name),
            ));
        }
        v[k] = x.number(&c, units_for(c.name))?;
        present[k] = true;
    }
    let Some((epoch_elem, epoch_text)) = epoch else {
        return Err(x.err(
            InputErrorKind::MissingColumn,
            n,
            "stateVector",
            "an <EPOCH>",
        ));
    };
    if let Some(k) = (0..6).find(|&k| !present[k]) {
        return Err(x.err(
            InputErrorKind::MissingColumn,
            n,
            "stateVector",
            format!("an <{}> element", STATE[k]),
        ));
    }
    let acc = present[6..].iter().any(|&p| p);
    if acc && !present[6..].iter().all(|&p| p) {
        return Err(x.err(
            InputErrorKind::MissingColumn,
            n,
            "stateVector",
            "all of X_DDOT, Y_DDOT, Z_DDOT, or none",
        ));
    }
    let epoch_line = x.line(&epoch_elem);
    let epoch_column = x.column(&epoch_elem);
    let off = seg_state.offset(x.path, &epoch_text, epoch_line, epoch_column.clone())?;
    seg_state.push_state(
        x.path,
        &epoch_text,
        epoch_line,
        epoch_column,
        off,
        [
            Vector3::new(v[0], v[1], v[2]),
            Vector3::new(v[3], v[4], v[5]),
        ],
        acc.then(|| Vector3::new(v[6], v[7], v[8])),
    )?;
    // The sample's line is the stateVector's.
    *seg_state.eph.lines.last_mut().expect("just pushed") = x.line(n) as u32;
    Ok(())
}

fn read_covariance<'a>(
    x: &mut Xml<'a>,
    n: &Elem<'a>,
    seg_state: &mut oem::Segment,
) -> Result<(), InputError> {
    let mut epoch: Option<(Elem<'a>, Cow<'a, str>)> = None;
    let mut frame = None;
    let mut values = [f64::NAN; 21];
    while let Some(c) = x.child(n)? {
        match c.name {
            "EPOCH" => {
                x.once(n, &c, epoch.is_some())?;
                let text = x.leaf(&c)?;
                epoch = Some((c, text));
            }
            "COV_REF_FRAME" => {
                x.once(n, &c, frame.is_some())?;
                frame = Some(x.leaf(&c)?.into_owned());
            }
            "COMMENT" => x.skip(&c)?,
            name => {
                let idx = covariance_index(name).ok_or_else(|| {
                    x.err(
                        InputErrorKind::UnknownColumn,
                        &c,
                        name,
                        "a covariance element such as CX_X, CY_X, CZ_DOT_Z_DOT",
                    )
                })?;
                x.once(n, &c, !values[idx].is_nan())?;
                values[idx] = x.number(&c, &COV_UNITS)?;
            }
        }
    }
    let Some((epoch_elem, epoch_text)) = epoch else {
        return Err(x.err(
            InputErrorKind::MissingColumn,
            n,
            "covarianceMatrix",
            "an <EPOCH>",
        ));
    };
    let off = seg_state.offset(
        x.path,
        &epoch_text,
        x.line(&epoch_elem),
        x.column(&epoch_elem),
    )?;
    if let Some(k) = values.iter().position(|v| v.is_nan()) {
        return Err(x.err(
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
        line: x.line(n),
    });
    Ok(())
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
