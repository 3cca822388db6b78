//! Regression tests for the OEM (KVN, XML) and SP3 data-integrity defects of issue 16, one
//! per class: frame names on writing, metadata order and comments, optional accelerations,
//! epochs beyond the nanosecond, byte-order marks, unknown keywords, the segment span,
//! SP3 header counts, epoch grid, unlisted satellites, velocity units, version detection,
//! line caps, and frame and centre names on reading.
//!
//! Every fixture is written inline from the CCSDS 502.0 and SP3-c layouts (the SP3 records
//! are the CODE MGEX file's first ones), or taken from `../shared/data/real` and edited in
//! memory; no fixture file is changed.

mod common;

use kappa::numeric::Tolerance;
use std::path::Path;

use kappa::ephemeris::IngestError;
use kappa::ephemeris::{Ephemeris, Format, FrameKind, Loaded, ReadOptions, oem, read, read_bytes};
use kappa::input::{Column, InputError, InputErrorKind};
use kappa::output::OutputError;

fn load(name: &str, content: &[u8]) -> Loaded {
    read_bytes(Path::new(name), content, &ReadOptions::default())
        .unwrap_or_else(|e| panic!("{name} should read: {e}"))
}

fn fails(name: &str, content: &[u8]) -> InputError {
    match read_bytes(Path::new(name), content, &ReadOptions::default()) {
        Ok(l) => panic!(
            "{name} should fail, read {} ephemerides (warnings {:?})",
            l.ephemerides.len(),
            l.warnings
        ),
        Err(IngestError::Input(e)) => *e,
        Err(other) => panic!("{name}: expected a located input error, got {other}"),
    }
}

/// Kind, line, and a message that names the file and line, quotes `text` and says what
/// was expected.
#[track_caller]
fn check(e: &InputError, kind: InputErrorKind, line: usize, text: &str) {
    let msg = e.to_string();
    assert_eq!(e.kind, kind, "{msg}");
    assert_eq!(e.line, line, "{msg}");
    assert!(
        msg.contains(&format!("{}:{line}", e.path.display())),
        "message names file and line: {msg}"
    );
    assert!(msg.contains(text), "message quotes `{text}`: {msg}");
    assert!(
        msg.contains("expected"),
        "message says what was expected: {msg}"
    );
}

fn write_oem(e: &[Ephemeris]) -> Result<String, OutputError> {
    let mut out = Vec::new();
    oem::write(&mut out, e, Path::new("out.oem"), "2026-01-01T00:00:00")?;
    Ok(String::from_utf8(out).unwrap())
}

fn real(name: &str) -> Vec<u8> {
    std::fs::read(common::real_data().join(name)).unwrap()
}

/// A KVN OEM: header, then one segment with `meta` lines and `data` lines.
fn kvn(meta: &str, data: &str) -> String {
    format!(
        "CCSDS_OEM_VERS = 2.0\nCREATION_DATE = 2024-01-01T00:00:00\nORIGINATOR = me\nMETA_START\n{meta}META_STOP\n{data}"
    )
}

/// Lines 5-11 of [`kvn`]'s output; data start at line 13.
const META: &str = "OBJECT_NAME = SAT\nOBJECT_ID = 1\nCENTER_NAME = EARTH\nREF_FRAME = EME2000\nTIME_SYSTEM = UTC\nSTART_TIME = 2024-01-01T00:00:00\nSTOP_TIME = 2024-01-01T00:02:00\n";
const STATE0: &str = "2024-01-01T00:00:00 7000 0 0 0 7.5 0";
const STATE1: &str = "2024-01-01T00:01:00 7000 450 0 0 7.5 0";
const STATE2: &str = "2024-01-01T00:02:00 7000 900 0 0 7.5 0";

/// An XML OEM with one segment: `meta` elements and `states` (stateVector elements).
fn xml(meta: &str, states: &str) -> String {
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<oem id=\"CCSDS_OEM_VERS\" version=\"2.0\">\n<header>\n<CREATION_DATE>2024-01-01T00:00:00</CREATION_DATE>\n<ORIGINATOR>me</ORIGINATOR>\n</header>\n<body>\n<segment>\n<metadata>\n{meta}</metadata>\n<data>\n{states}</data>\n</segment>\n</body>\n</oem>\n"
    )
}

/// Lines 10-16 of [`xml`]'s output; states start at line 19.
const XML_META: &str = "<OBJECT_NAME>SAT</OBJECT_NAME>\n<OBJECT_ID>1</OBJECT_ID>\n<CENTER_NAME>EARTH</CENTER_NAME>\n<REF_FRAME>EME2000</REF_FRAME>\n<TIME_SYSTEM>UTC</TIME_SYSTEM>\n<START_TIME>2024-01-01T00:00:00</START_TIME>\n<STOP_TIME>2024-01-01T00:02:00</STOP_TIME>\n";

/// One stateVector on one line, with accelerations when `acc`.
fn sv(epoch: &str, y: f64, acc: bool) -> String {
    let a = if acc {
        "<X_DDOT>-0.008</X_DDOT><Y_DDOT>0</Y_DDOT><Z_DDOT>0</Z_DDOT>"
    } else {
        ""
    };
    format!(
        "<stateVector><EPOCH>{epoch}</EPOCH><X>7000</X><Y>{y}</Y><Z>0</Z><X_DOT>0</X_DOT><Y_DOT>7.5</Y_DOT><Z_DOT>0</Z_DOT>{a}</stateVector>\n"
    )
}

/// Two or more epochs of a 3-satellite SP3-c at 300 s (the CODE MGEX file's first records).
/// Line 1 is the header, line 3 the first `+` line; epochs are at lines 23, 27, ...
fn sp3(declared_epochs: usize, declared_sats: usize, epochs: &[&str]) -> String {
    let records = [
        [
            "PG01  21763.265041  12282.864667   9287.201390    -45.650396",
            "PG02 -11581.422746 -21183.154731  11907.458511    124.022071",
            "PG03  14326.680787   5304.600464  21712.550035     64.709248",
        ],
        [
            "PG01  21518.906066  12113.983939   9969.474069    -45.651167",
            "PG02 -11402.963098 -20931.212014  12503.584937    124.023232",
            "PG03  14155.126779   5571.233880  21759.870364     64.709865",
        ],
    ];
    let mut s = format!(
        "#cP2018  5  6  0  0  0.00000000 {declared_epochs:>7} d+D   IGS14 FIT AIUB\n## 2000      0.00000000   300.00000000 58244 0.0000000000000\n+ {declared_sats:>4}   G01G02G03  0  0  0  0  0  0  0  0  0  0  0  0  0  0\n"
    );
    for _ in 0..4 {
        s.push_str("+          0  0  0  0  0  0  0  0  0  0  0  0  0  0  0  0  0\n");
    }
    for _ in 0..5 {
        s.push_str("++         5  5  5  0  0  0  0  0  0  0  0  0  0  0  0  0  0\n");
    }
    s.push_str("%c M  cc GPS ccc cccc cccc cccc cccc ccccc ccccc ccccc ccccc\n");
    s.push_str("%c cc cc ccc ccc cccc cccc cccc cccc ccccc ccccc ccccc ccccc\n");
    s.push_str("%f  1.2500000  1.025000000  0.00000000000  0.000000000000000\n");
    s.push_str("%f  0.0000000  0.000000000  0.00000000000  0.000000000000000\n");
    s.push_str("%i    0    0    0    0      0      0      0      0         0\n");
    s.push_str("%i    0    0    0    0      0      0      0      0         0\n");
    for _ in 0..4 {
        s.push_str("/* CODE MGEX orbits and clocks\n");
    }
    for (k, e) in epochs.iter().enumerate() {
        s.push_str(&format!("*  {e}\n"));
        for r in records[k % 2] {
            s.push_str(r);
            s.push('\n');
        }
    }
    s.push_str("EOF\n");
    s
}

const E0: &str = "2018  5  6  0  0  0.00000000";
const E1: &str = "2018  5  6  0  5  0.00000000";

// ---- Item 5: the OEM writer -------------------------------------------------------------

/// REF_FRAME is written with its SANA name (IGS and SP3 spellings mapped to the ITRF, with
/// a COMMENT naming the input's frame), read back as the same Earth-fixed frame; a frame of
/// which no SANA name is true is refused before anything is written.
#[test]
fn oem_writer_uses_sana_frame_names() {
    // Jason-2, ITR05: the SP3 five-column spelling of ITRF2005.
    let l = load("grgja.sp3", &real("grgja203.b08243.e08247.D_S.sp3"));
    let text = write_oem(&l.ephemerides).unwrap();
    assert!(text.contains("REF_FRAME = ITRF2005\n"), "{}", &text[..800]);
    assert!(
        text.lines()
            .any(|l| l.starts_with("COMMENT") && l.contains("ITR05")),
        "a COMMENT names the input's frame"
    );
    let back = load("back.oem", text.as_bytes());
    assert_eq!(back.ephemerides[0].frame.name, "ITRF2005");
    assert_eq!(back.ephemerides[0].frame.kind, FrameKind::EarthFixed);

    // Sentinel-3A relabelled IGb14: the IGS realisation aligned with ITRF2014.
    let sp3 = String::from_utf8(real("ssas3a20.b18358.e19003.DG_.sp3")).unwrap();
    let igb14 = sp3.replacen("ORBIT ITRF  FIT", "ORBIT IGb14 FIT", 1);
    let l = load("igb14.sp3", igb14.as_bytes());
    assert_eq!(l.ephemerides[0].frame.name, "IGb14");
    let text = write_oem(&l.ephemerides).unwrap();
    assert!(text.contains("REF_FRAME = ITRF2014\n"));
    assert!(!text.contains("REF_FRAME = IGb14"));
    assert!(
        text.lines()
            .any(|l| l.starts_with("COMMENT") && l.contains("IGb14"))
    );

    // WGS84 has no SANA name: refused, with the reason.
    let mut e = l.ephemerides[0].clone();
    e.frame.name = "WGS84".into();
    match write_oem(&[e]) {
        Err(OutputError::Unrepresentable { reason, .. }) => {
            assert!(
                reason.contains("WGS84") && reason.contains("SANA"),
                "{reason}"
            )
        }
        other => panic!("WGS84 should be refused, got {other:?}"),
    }
}

/// The metadata keep CCSDS 502.0 order (START_TIME, USEABLE_START_TIME, USEABLE_STOP_TIME,
/// STOP_TIME, then INTERPOLATION*), and the input's span: sample04's USEABLE_STOP_TIME lies
/// ten days after its last state, inside its STOP_TIME, and must stay valid when rewritten.
#[test]
fn oem_writer_keeps_ccsds_metadata_order() {
    let l = load("sample04.oem", &real("sample04.oem"));
    let text = write_oem(&l.ephemerides).unwrap();
    let seg = &text[..text.find("META_STOP").unwrap()];
    let at = |k: &str| {
        seg.find(&format!("\n{k} ="))
            .unwrap_or_else(|| panic!("{k} missing:\n{seg}"))
    };
    let order = [
        "OBJECT_NAME",
        "OBJECT_ID",
        "CENTER_NAME",
        "REF_FRAME",
        "TIME_SYSTEM",
        "START_TIME",
        "USEABLE_START_TIME",
        "USEABLE_STOP_TIME",
        "STOP_TIME",
        "INTERPOLATION",
        "INTERPOLATION_DEGREE",
    ];
    for w in order.windows(2) {
        assert!(at(w[0]) < at(w[1]), "{} before {}:\n{seg}", w[0], w[1]);
    }
    assert!(seg.contains("STOP_TIME = 1996-12-28T21:28:00.331"), "{seg}");
    // And what was written reads back, covariances included.
    let back = load("back.oem", text.as_bytes());
    assert_eq!(back.ephemerides.len(), 2);
    assert_eq!(back.ephemerides[0].covariances.len(), 2);
}

/// COMMENT lines of the input's header (KVN and XML) are carried to the output.
#[test]
fn oem_writer_keeps_header_comments() {
    let l = load("sample04.oem", &real("sample04.oem"));
    let text = write_oem(&l.ephemerides).unwrap();
    assert!(
        text.contains("COMMENT Valid example of a double data/covariance block"),
        "{text}"
    );
    let l = load("sample10.oem", &real("sample10.oem"));
    let text = write_oem(&l.ephemerides).unwrap();
    assert!(text.contains("COMMENT THIS EXAMPLE CONFORMS TO FIGURE 5-2 IN 502.0-B-2"));
    assert!(text.contains("COMMENT to be used for DSN scheduling purposes only."));
}

// ---- Item 15: the OEM readers -----------------------------------------------------------

/// CCSDS makes accelerations optional per state line. An ephemeris holds them for every
/// sample or none: they are kept when every state has them, and dropped with a warning
/// naming the lines when only some do (KVN and XML alike).
#[test]
fn oem_accelerations_optional_per_line() {
    let mixed = kvn(
        META,
        &format!("{STATE0} -0.008 0 0\n{STATE1}\n{STATE2} -0.008 0 0\n"),
    );
    let l = load("mixed.oem", mixed.as_bytes());
    let e = &l.ephemerides[0];
    assert_eq!(e.len(), 3);
    assert!(e.accelerations.is_none());
    assert!(
        l.warnings
            .iter()
            .any(|w| w.contains("accelerations") && w.contains("lines 13, 15")),
        "{:?}",
        l.warnings
    );
    let all = kvn(META, &format!("{STATE0} -0.008 0 0\n{STATE1} -0.008 0 0\n"));
    let l = load("all.oem", all.as_bytes());
    assert_eq!(l.ephemerides[0].accelerations.as_ref().unwrap().len(), 2);
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);

    let mixed = xml(
        XML_META,
        &(sv("2024-01-01T00:00:00", 0.0, false) + &sv("2024-01-01T00:01:00", 450.0, true)),
    );
    let l = load("mixed.xml", mixed.as_bytes());
    assert_eq!(l.ephemerides[0].len(), 2);
    assert!(l.ephemerides[0].accelerations.is_none());
    assert!(
        l.warnings
            .iter()
            .any(|w| w.contains("accelerations") && w.contains("line")),
        "{:?}",
        l.warnings
    );
}

/// Epochs with more than nine decimals of seconds are rounded to the nanosecond (half up)
/// and the read says so, in KVN and XML.
#[test]
fn oem_epochs_beyond_nanosecond_are_rounded_and_reported() {
    let text = kvn(
        META,
        &format!("{STATE0}\n2024-01-01T00:00:59.9999999996 7000 450 0 0 7.5 0\n"),
    );
    let l = load("ns.oem", text.as_bytes());
    let e = &l.ephemerides[0];
    // Exactly 60 s after the first state: 59.9999999996 s rounds to 60.000000000 s.
    assert_eq!(e.offsets_ns[1] - e.offsets_ns[0], 60_000_000_000);
    assert!(
        l.warnings
            .iter()
            .any(|w| w.contains("rounded") && w.contains("line 14")),
        "{:?}",
        l.warnings
    );
    let text = xml(
        XML_META,
        &(sv("2024-01-01T00:00:00", 0.0, false)
            + &sv("2024-01-01T00:01:00.1234567894", 450.0, false)),
    );
    let l = load("ns.xml", text.as_bytes());
    let e = &l.ephemerides[0];
    assert_eq!(e.offsets_ns[1] - e.offsets_ns[0], 60_123_456_789);
    assert!(l.warnings.iter().any(|w| w.contains("rounded")));
}

/// A UTF-8 byte-order mark is skipped (as CSV does), in KVN, XML and SP3.
#[test]
fn oem_and_sp3_byte_order_mark_is_skipped() {
    let bom = |s: &str| [&[0xEF, 0xBB, 0xBF][..], s.as_bytes()].concat();
    let l = load(
        "bom.oem",
        &bom(&kvn(META, &format!("{STATE0}\n{STATE1}\n"))),
    );
    assert_eq!((l.format, l.ephemerides[0].len()), (Format::OemKvn, 2));
    let text = xml(XML_META, &sv("2024-01-01T00:00:00", 0.0, false));
    let l = load("bom.xml", &bom(&text));
    assert_eq!(l.format, Format::OemXml);
    let l = load("bom.sp3", &bom(&sp3(2, 3, &[E0, E1])));
    assert_eq!((l.format, l.ephemerides.len()), (Format::Sp3, 3));
}

/// A keyword (KVN) or element (XML) the standard does not define where it stands is refused
/// with its line, and so is a metadata keyword given twice.
#[test]
fn oem_unknown_keywords_are_refused_with_their_line() {
    let text = kvn(
        &format!("{META}WRONG_KEYWORD = 123\n"),
        &format!("{STATE0}\n"),
    );
    let e = fails("wrong.oem", text.as_bytes());
    check(&e, InputErrorKind::UnknownColumn, 12, "WRONG_KEYWORD");
    assert!(e.expected.contains("USEABLE_START_TIME"), "{e}");
    // In the header too.
    let text = kvn(META, &format!("{STATE0}\n")).replace(
        "ORIGINATOR = me\n",
        "ORIGINATOR = me\nMESSAGE_ID = 7\nORIGINATR = typo\n",
    );
    let e = fails("wrong_header.oem", text.as_bytes());
    check(&e, InputErrorKind::UnknownColumn, 5, "ORIGINATR");
    // A keyword twice: which would count?
    let text = kvn(
        &format!("{META}REF_FRAME = ITRF2014\n"),
        &format!("{STATE0}\n"),
    );
    let e = fails("twice.oem", text.as_bytes());
    check(&e, InputErrorKind::Malformed, 12, "REF_FRAME = ITRF2014");
    // XML: an unknown element in the metadata, and in the segment.
    let text = xml(
        &format!("{XML_META}<WRONG_KEYWORD>123</WRONG_KEYWORD>\n"),
        &sv("2024-01-01T00:00:00", 0.0, false),
    );
    let e = fails("wrong.xml", text.as_bytes());
    check(&e, InputErrorKind::UnknownColumn, 17, "WRONG_KEYWORD");
    let text = xml(XML_META, &sv("2024-01-01T00:00:00", 0.0, false))
        .replace("</data>\n", "</data>\n<extra/>\n");
    let e = fails("extra.xml", text.as_bytes());
    check(&e, InputErrorKind::UnknownColumn, 21, "extra");
}

/// The XML reader reads a stream of events, not a document tree: it keeps the schema's
/// order (metadata before data) and its counts (one body, one EPOCH), resolves entities,
/// and refuses what is not well-formed XML at its line, including a file that ends inside a
/// state or has anything but comments after the root element.
#[test]
fn oem_xml_is_read_in_schema_order_and_well_formed() {
    let two = sv("2024-01-01T00:00:00", 0.0, false) + &sv("2024-01-01T00:01:00", 450.0, false);
    // Entities and character references in text.
    let text = xml(XML_META, &two).replacen(
        "<data>\n",
        "<data>\n<COMMENT>a &amp; b &lt;c&gt; &#x41;&#66;</COMMENT>\n",
        1,
    );
    let l = load("entities.xml", text.as_bytes());
    assert!(
        l.ephemerides[0]
            .comments
            .iter()
            .any(|c| c == "a & b <c> AB"),
        "{:?}",
        l.ephemerides[0].comments
    );
    // An unknown entity is refused at its line.
    let e = fails("entity.xml", text.replacen("&amp;", "&nbsp;", 1).as_bytes());
    check(&e, InputErrorKind::Malformed, 19, "<COMMENT>");
    // The data before the metadata: refused at the <data> (line 9 once the metadata moved).
    let meta = format!("<metadata>\n{XML_META}</metadata>\n");
    let text = xml(XML_META, &two).replacen(&meta, "", 1).replacen(
        "</data>\n",
        &format!("</data>\n{meta}"),
        1,
    );
    let e = fails("order.xml", text.as_bytes());
    check(&e, InputErrorKind::MissingColumn, 9, "data");
    assert!(e.expected.contains("<metadata>"), "{e}");
    // A second body (line 24, after the first's end).
    let text = xml(XML_META, &two).replacen("</body>\n", "</body>\n<body/>\n", 1);
    let e = fails("bodies.xml", text.as_bytes());
    check(&e, InputErrorKind::Malformed, 24, "body");
    // Two EPOCHs in one stateVector (line 20).
    let text = xml(XML_META, &two).replacen(
        "<EPOCH>2024-01-01T00:01:00</EPOCH>",
        "<EPOCH>2024-01-01T00:01:00</EPOCH><EPOCH>2024-01-01T00:01:00</EPOCH>",
        1,
    );
    let e = fails("epochs.xml", text.as_bytes());
    check(&e, InputErrorKind::Malformed, 20, "EPOCH");
    // A mismatched end tag, at its line.
    let text = xml(XML_META, &two).replacen("<X>7000</X>", "<X>7000</Y>", 1);
    let e = fails("mismatch.xml", text.as_bytes());
    check(&e, InputErrorKind::Malformed, 19, "<stateVector>");
    // Text after the root element (line 25).
    let text = xml(XML_META, &two) + "junk\n";
    let e = fails("after.xml", text.as_bytes());
    check(&e, InputErrorKind::Malformed, 25, "junk");
    // Every event is checked, also where the reader passes over it: a reference between
    // elements (line 18, after <data>), an attribute given twice on an element that is not
    // read, `--` inside a comment, a declaration inside the root.
    for (name, from, to, line) in [
        ("ref.xml", "<data>\n", "<data>&bogus;\n", 18),
        ("attr.xml", "<body>", "<body a=\"1\" a=\"2\">", 7),
        ("comment.xml", "<data>\n", "<data>\n<!-- a -- b -->\n", 19),
        ("decl.xml", "<body>", "<?xml version=\"1.0\"?><body>", 7),
    ] {
        let text = xml(XML_META, &two).replacen(from, to, 1);
        let e = fails(name, text.as_bytes());
        assert_eq!(
            (e.kind, e.line),
            (InputErrorKind::Malformed, line),
            "{name}: {e}"
        );
    }
    // Markup that is complete but wrong is malformed, not truncated; a file that ends
    // inside a reference or a `<!` is truncated.
    let e = fails(
        "bang.xml",
        xml(XML_META, &two)
            .replacen("<data>\n", "<data>\n<!-x-->\n", 1)
            .as_bytes(),
    );
    assert_eq!(e.kind, InputErrorKind::Malformed, "{e}");
    let full = xml(XML_META, &two);
    for tail in ["<COMMENT>a &am", "<!"] {
        let cut = format!("{}{tail}", &full[..full.find("<stateVector>").unwrap()]);
        let e = fails("cut_ref.xml", cut.as_bytes());
        assert_eq!(e.kind, InputErrorKind::Truncated, "{tail}: {e}");
    }
    // The file ends inside the second state, after its <Y> opened: truncated, and the
    // message names the element left open and its line.
    let full = xml(XML_META, &two);
    let cut = &full[..full.find("<Y>450").unwrap() + 3];
    let e = fails("cut.xml", cut.as_bytes());
    assert_eq!(e.kind, InputErrorKind::Truncated, "{e}");
    assert!(
        e.to_string().contains("</Y>") && e.to_string().contains("line 20"),
        "{e}"
    );
    // And inside a tag.
    let cut = &full[..full.find("<Y>450").unwrap() + 2];
    let e = fails("cut_tag.xml", cut.as_bytes());
    assert_eq!(e.kind, InputErrorKind::Truncated, "{e}");
    assert_eq!(e.line, 20, "{e}");
}

/// The streaming XML reader on every prefix of a document and on the document with each
/// byte replaced by a character that changes its markup (`<`, `&`, `"`, `/`, a multi-byte
/// letter): never a panic, never a read of a partial document; each failure a located
/// error within the text (its line at most the text's last).
#[test]
fn oem_xml_prefixes_and_mangled_bytes_fail_located() {
    let full = xml(
        XML_META,
        &(sv("2024-01-01T00:00:00", 0.0, true) + &sv("2024-01-01T00:01:00", 450.0, true)),
    );
    let end = full.find("</oem>").unwrap() + "</oem>".len();
    let lines = |t: &str| t.split('\n').count();
    let located = |name: &str, text: &str| match read_bytes(
        Path::new(name),
        text.as_bytes(),
        &ReadOptions {
            format: Some(Format::OemXml),
            ..Default::default()
        },
    ) {
        Ok(l) => Some(l),
        Err(IngestError::Input(e)) => {
            assert!(
                e.line >= 1 && e.line <= lines(text),
                "{name}: line {} of {}: {e}",
                e.line,
                lines(text)
            );
            None
        }
        Err(other) => panic!("{name}: expected a located input error, got {other}"),
    };
    // (An empty input is refused before any reader, at line 0.)
    for cut in 1..full.len() {
        let read = located(&format!("cut{cut}.xml"), &full[..cut]);
        assert_eq!(read.is_some(), cut >= end, "cut at {cut} of {}", full.len());
    }
    for at in 0..full.len() {
        for c in ["<", "&", "\"", "/", "\u{e9}"] {
            let mut text = full.clone();
            text.replace_range(at..at + 1, c);
            if let Some(l) = located(&format!("mangled{at}.xml"), &text) {
                // A change that leaves a valid OEM (inside a comment-free value, e.g. the
                // object's name) still reads one segment of two states.
                assert_eq!(l.ephemerides.len(), 1, "byte {at} as {c}");
            }
        }
    }
}

/// CCSDS 502.0 puts every state of a segment within [START_TIME, STOP_TIME], and the
/// USEABLE_* times within them: a state outside is an error at its line (KVN and XML), a
/// USEABLE_* time outside at its own line.
#[test]
fn oem_states_outside_start_stop_are_refused() {
    let after = "2024-01-01T00:03:00 7000 1350 0 0 7.5 0";
    let e = fails(
        "late.oem",
        kvn(META, &format!("{STATE0}\n{STATE1}\n{after}\n")).as_bytes(),
    );
    check(&e, InputErrorKind::Malformed, 15, "2024-01-01T00:03:00");
    assert!(e.expected.contains("STOP_TIME (line 11)"), "{e}");
    let early = META.replace(
        "START_TIME = 2024-01-01T00:00:00",
        "START_TIME = 2024-01-01T00:00:30",
    );
    let e = fails(
        "early.oem",
        kvn(&early, &format!("{STATE0}\n{STATE1}\n")).as_bytes(),
    );
    check(&e, InputErrorKind::Malformed, 13, "2024-01-01T00:00:00");
    let useable = format!("{META}USEABLE_STOP_TIME = 2024-01-01T00:05:00\n");
    let e = fails(
        "useable.oem",
        kvn(&useable, &format!("{STATE0}\n")).as_bytes(),
    );
    check(&e, InputErrorKind::Malformed, 12, "2024-01-01T00:05:00");
    let e = fails(
        "late.xml",
        xml(
            XML_META,
            &(sv("2024-01-01T00:00:00", 0.0, false) + &sv("2024-01-01T00:03:00", 1350.0, false)),
        )
        .as_bytes(),
    );
    check(&e, InputErrorKind::Malformed, 20, "2024-01-01T00:03:00");
}

// ---- Item 16: the SP3 reader ------------------------------------------------------------

/// Velocities are in dm/s by the standard: with no two epochs closer than 30 minutes to
/// check them against the positions, dm/s is assumed, not refused as ambiguous.
#[test]
fn sp3_velocities_without_close_epochs_default_to_dm_s() {
    let text = String::from_utf8(real("ssas3a20.b18358.e19003.DG_.sp3")).unwrap();
    // The first two epochs, then one an hour after the first (the header's interval made
    // 3600 s and its count 2 to match).
    let lines: Vec<&str> = text.lines().collect();
    let first = lines.iter().position(|l| l.starts_with('*')).unwrap();
    let mut s = String::new();
    for (i, l) in lines[..first].iter().enumerate() {
        let l = match i {
            0 => l.replacen("  13109 ORBIT", "      2 ORBIT", 1),
            1 => l.replacen("    60.00000000", "  3600.00000000", 1),
            _ => l.to_string(),
        };
        s.push_str(&l);
        s.push('\n');
    }
    for l in &lines[first..first + 3] {
        s.push_str(l);
        s.push('\n');
    }
    let hour = first + 3 * 60;
    assert!(
        lines[hour].starts_with("*  2018 12 24 22 56"),
        "{}",
        lines[hour]
    );
    for l in &lines[hour..hour + 3] {
        s.push_str(l);
        s.push('\n');
    }
    s.push_str("EOF\n");
    let l = load("hourly.sp3", s.as_bytes());
    let e = &l.ephemerides[0];
    let raw = 59518.998110f64.hypot(11168.857706).hypot(-44673.836982);
    // dm/s: 1e-4 km/s per unit; |v| = 7.5 km/s for Sentinel-3A at 800 km.
    common::assert_close(
        "|v| km/s",
        raw * 1e-4,
        e.velocities.as_ref().unwrap()[0].norm(),
        Tolerance::new(1e-12, 0.0),
    );
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);
}

/// A first line `#` + letter + P/V + year is SP3: a version other than a-d is reported
/// there, at line 1 column 2, not as a CSV error further down.
#[test]
fn sp3_unknown_version_is_reported_at_line_1() {
    for v in ['e', 'z'] {
        let text = sp3(2, 3, &[E0, E1]).replacen("#cP", &format!("#{v}P"), 1);
        let e = fails("v.sp3", text.as_bytes());
        check(&e, InputErrorKind::Unsupported, 1, &v.to_string());
        assert!(
            matches!(&e.column, Some(Column::At { column: 2, .. })),
            "{e}"
        );
        assert!(e.expected.contains("a, b, c or d"), "{e}");
    }
}

/// The header's number of epochs and of satellites must be the file's: each mismatch is an
/// error at the header line, not a warning.
#[test]
fn sp3_header_counts_must_match() {
    let e = fails("epochs.sp3", sp3(192, 3, &[E0, E1]).as_bytes());
    check(&e, InputErrorKind::Malformed, 1, "192");
    assert!(
        matches!(
            &e.column,
            Some(Column::Chars {
                first: 33,
                last: 39,
                ..
            })
        ),
        "{e}"
    );
    assert!(e.expected.contains('2'), "{e}");
    let e = fails("sats.sp3", sp3(2, 4, &[E0, E1]).as_bytes());
    check(&e, InputErrorKind::Malformed, 3, "4");
    assert!(e.expected.contains("(3)"), "{e}");
}

/// Every epoch lies on the header's grid start + k x interval; one off it is refused at its
/// line. The tolerance is the SP3 print precision: 1e-8 s for an epoch and for the start,
/// plus k x 0.5e-8 s for the interval, so 1e-8 s off at k = 1 (tolerance 1.5e-8 s) passes
/// and 1 s off does not.
#[test]
fn sp3_epoch_off_the_interval_grid_is_refused() {
    let e = fails(
        "grid.sp3",
        sp3(2, 3, &[E0, "2018  5  6  0  5  1.00000000"]).as_bytes(),
    );
    check(
        &e,
        InputErrorKind::Malformed,
        27,
        "2018  5  6  0  5  1.00000000",
    );
    assert!(e.expected.contains("300 s"), "{e}");
    let l = load(
        "near.sp3",
        sp3(2, 3, &[E0, "2018  5  6  0  5  0.00000001"]).as_bytes(),
    );
    assert_eq!(l.ephemerides[0].len(), 2);
    // An epoch before the header's start is off the grid too (k < 0).
    let e = fails(
        "before.sp3",
        sp3(2, 3, &["2018  5  5 23 55  0.00000000", E0]).as_bytes(),
    );
    check(&e, InputErrorKind::Malformed, 23, "2018  5  5 23 55");
}

/// Records of a satellite the header does not list are skipped, and the warning names the
/// satellite and its lines; the listed satellites read as before.
#[test]
fn sp3_unlisted_satellite_records_are_skipped_with_a_warning() {
    let text = sp3(2, 3, &[E0, E1]).replace(
        "PG03  14155.126779",
        "PG04  14000.000000   5000.000000  21000.000000      1.000000\nPG03  14155.126779",
    );
    let l = load("extra.sp3", text.as_bytes());
    assert_eq!(l.ephemerides.len(), 3);
    assert!(
        l.ephemerides
            .iter()
            .all(|e| e.object != "G04" && e.len() == 2)
    );
    assert!(
        l.warnings
            .iter()
            .any(|w| w.contains("G04") && w.contains("line 30")),
        "{:?}",
        l.warnings
    );
}

// ---- Item 14 (part): line caps ----------------------------------------------------------

/// A line longer than the reader's cap is an error with its number (KVN 64 KiB, XML 1 MiB,
/// SP3 4 KiB), before the content is parsed: a stream of NULs without a newline is refused
/// at line 1 whatever the format.
#[test]
fn overlong_lines_are_refused_with_their_number() {
    let long = format!("COMMENT {}\n", "x".repeat(70 * 1024));
    let text = kvn(META, &format!("{STATE0}\n")).replacen(
        "ORIGINATOR = me\n",
        &format!("ORIGINATOR = me\n{long}"),
        1,
    );
    let e = fails("long.oem", text.as_bytes());
    check(&e, InputErrorKind::Malformed, 4, "COMMENT xxx");
    let text = sp3(2, 3, &[E0, E1]).replacen(
        "/* CODE MGEX orbits and clocks\n",
        &format!("/* {}\n", "y".repeat(5000)),
        1,
    );
    let e = fails("long.sp3", text.as_bytes());
    check(&e, InputErrorKind::Malformed, 19, "/* yyy");
    let text = xml(XML_META, &sv("2024-01-01T00:00:00", 0.0, false)).replacen(
        "<data>\n",
        &format!("<data>\n<COMMENT>{}</COMMENT>\n", "z".repeat(1 << 21)),
        1,
    );
    let e = fails("long.xml", text.as_bytes());
    check(&e, InputErrorKind::Malformed, 19, "<COMMENT>zzz");
    let zeros = vec![0u8; 2 << 20];
    for format in [Format::OemKvn, Format::OemXml, Format::Sp3] {
        let opts = ReadOptions {
            format: Some(format),
            ..Default::default()
        };
        match read_bytes(Path::new("zeros"), &zeros, &opts) {
            Err(IngestError::Input(e)) => assert_eq!(e.line, 1, "{format:?}: {e}"),
            other => panic!("{format:?}: expected a located error, got {other:?}"),
        }
    }
}

// ---- Item 11 (part): frame and centre names ---------------------------------------------

/// REF_FRAME, CENTER_NAME and the SP3 coordinate system are understood or refused at their
/// line, with what kappa understands: unknown names, TEME and of-date frames, unknown
/// centres, an Earth-fixed frame about Mars.
#[test]
fn frame_and_centre_names_are_understood_or_refused() {
    for (from, to, line, text) in [
        ("REF_FRAME = EME2000", "REF_FRAME = WRONG", 8, "WRONG"),
        ("REF_FRAME = EME2000", "REF_FRAME = TEME", 8, "TEME"),
        ("REF_FRAME = EME2000", "REF_FRAME = TOD", 8, "TOD"),
        ("CENTER_NAME = EARTH", "CENTER_NAME = NOWHERE", 7, "NOWHERE"),
    ] {
        let e = fails(
            "frame.oem",
            kvn(&META.replace(from, to), &format!("{STATE0}\n")).as_bytes(),
        );
        check(&e, InputErrorKind::Unsupported, line, text);
    }
    let e = fails(
        "unknown.oem",
        kvn(&META.replace("EME2000", "WRONG"), &format!("{STATE0}\n")).as_bytes(),
    );
    assert!(
        e.expected.contains("ITRF2014") && e.expected.contains("IGb14"),
        "{e}"
    );
    // An Earth-fixed frame about Mars: refused at CENTER_NAME.
    let mars = META
        .replace("EME2000", "ITRF2014")
        .replace("CENTER_NAME = EARTH", "CENTER_NAME = MARS");
    let e = fails("mars.oem", kvn(&mars, &format!("{STATE0}\n")).as_bytes());
    check(&e, InputErrorKind::Unsupported, 7, "MARS");
    // SANA and IGS spellings are understood, as Earth-fixed frames.
    for name in ["ITRF-97", "ITRF2020", "IGS20"] {
        let l = load(
            "itrf.oem",
            kvn(&META.replace("EME2000", name), &format!("{STATE0}\n")).as_bytes(),
        );
        assert_eq!(l.ephemerides[0].frame.kind, FrameKind::EarthFixed, "{name}");
    }
    // XML takes the same names.
    let e = fails(
        "frame.xml",
        xml(
            &XML_META.replace("EME2000", "WRONG"),
            &sv("2024-01-01T00:00:00", 0.0, false),
        )
        .as_bytes(),
    );
    check(&e, InputErrorKind::Unsupported, 13, "WRONG");
    // SP3: the coordinate system in columns 47-51 of line 1.
    let e = fails(
        "frame.sp3",
        sp3(2, 3, &[E0, E1])
            .replacen("IGS14", "XYZ12", 1)
            .as_bytes(),
    );
    check(&e, InputErrorKind::Unsupported, 1, "XYZ12");
    assert!(
        matches!(
            &e.column,
            Some(Column::Chars {
                first: 47,
                last: 51,
                ..
            })
        ),
        "{e}"
    );
}

/// Every real file still reads, without a warning except the documented m/s velocities of
/// the GRGS Jason-2 file.
#[test]
fn real_files_still_read() {
    let dir = common::real_data();
    for name in [
        "COD0MGXFIN_20181260000_01D_05M_ORB.SP3",
        "ESA0OPSRAP_20232390000_01D_15M_ORB.SP3",
        "GRG0MGXFIN_20201760000_01D_15M_ORB.SP3",
        "GRG0MGXFIN_20201770000_01D_15M_ORB.SP3",
        "ISS.OEM_J2K_EPH.xml",
        "grgja203.b08243.e08247.D_S.sp3",
        "sample04.oem",
        "sample10.oem",
        "ssaja102.b03007.e03017.DGS.sp3",
        "ssas3a20.b18358.e19003.DG_.sp3",
    ] {
        let l = read(&dir.join(name), &ReadOptions::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let expected = usize::from(name.starts_with("grgja"));
        assert_eq!(l.warnings.len(), expected, "{name}: {:?}", l.warnings);
    }
}
