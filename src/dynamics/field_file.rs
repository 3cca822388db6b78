//! Gravity-field files: the [`GravityField`] (fully normalised Stokes coefficients with their
//! GM and reference radius) and its readers for GMAT `.cof` and ICGEM `.gfc` files.
//!
//! The JGM-3 field to degree and order 70 is built in ([`GravityField::jgm3`], embedded from
//! `data/gravity/JGM3.cof`; provenance in `data/gravity/PROVENANCE.md`), so kappa needs no
//! file at run time; [`GravityField::read`] takes any other field.
//!
//! ## What the readers accept
//!
//! Both readers take LF or CR LF line ends, lines of at most [`MAX_LINE_CHARS`] characters,
//! fields of degree 2..=[`MAX_FILE_DEGREE`], and refuse, each at its line: a number that
//! does not parse or is not finite, a degree or order beyond the declared ones, `m > n`, an
//! (n, m) given twice, a non-zero S_n0, a C_00 other than 0 or 1 or a non-zero degree-1 term
//! (kappa's central term is GM/r about the geocentre), and a GM or radius that is not the
//! Earth's ([`GM_RELATIVE_RANGE`], [`RADIUS_RELATIVE_RANGE`]: kappa's dynamics are
//! Earth-centred). Every (n, m) with 2 <= n <= degree and m <= min(n, order) must be present
//! (a truncated file is refused, not zero-filled).
//!
//! **GMAT `.cof`** (as GMAT's `GravityFileUtil::ReadCofFile` reads it): a line whose first
//! character is `C` (`COMMENT`, `CCCC...`) or `#` is a comment, a blank line is skipped; the
//! keyword sits in columns 1-8. `POTFIELD`: nmax in columns 9-11, mmax in 12-14, then
//! free-format an integer (unused), GM in m^3/s^2, R in m, and optionally a fourth number
//! (unused). `RECOEF`: n in columns 9-11, m in 12-14, C in 18-38, S in 39-59 (absent on zonal
//! lines); the columns are fixed, so S may touch C with no space. `END` ends the data (nothing
//! after it is read) and is required. kappa refuses what GMAT silently skips: a line with
//! another keyword, text beyond column 59 of a `RECOEF` line, a second `POTFIELD`.
//!
//! **ICGEM `.gfc`** (Barthelmes & Förste, *The ICGEM-format*, GFZ Potsdam, 2011): free text,
//! then the header up to `end_of_head` (`begin_of_head` optional; before it no word is a
//! keyword). Keywords (case-insensitive, first word of a line; other header lines are free
//! text): `product_type` (must be `gravity_field`), `earth_gravity_constant` (m^3/s^2),
//! `radius` (m), `max_degree` (all required), `modelname`, `norm` (`fully_normalized`, the
//! default, or `unnormalized`, then n + m <= 170), `tide_system` (optional; `errors` and
//! `format` are ignored). Data lines `gfc n m C S [sigma...]` (4 to 8 numbers); Fortran `D`
//! exponents are accepted. Time-variable terms (`gfct`, `trnd`, `dot`,
//! `acos`, `asin`) are refused: kappa evaluates static fields only.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use sha2::{Digest, Sha256};

use crate::ephemeris::IngestError;
use crate::input::{Column, InputError, InputErrorKind};

/// The largest degree a field file may declare (EGM2008's 2190; 38 MB of coefficients). The
/// evaluator's own limit is [`super::gravity::MAX_EVALUATED_DEGREE`].
pub const MAX_FILE_DEGREE: usize = 2190;

/// The longest line the readers take, characters (an ICGEM data line is about 130; headers
/// carry rulers of 100 to 200).
pub const MAX_LINE_CHARS: usize = 4096;

/// The Earth's GM a field must carry, m^3/s^2 (EGM2008 / JGM-3: 3.986004415e14) ...
pub const GM_EARTH_M3_S2: f64 = 3.986_004_415e14;
/// ... within this relative range: published Earth fields use 3.98600436e14 (GEM-T2) to
/// 3.986004418e14 (WGS 84, with the atmosphere), within 2e-8 of it; 1e-5 also admits older
/// fields and refuses a GM given in km^3/s^2 or another body's.
pub const GM_RELATIVE_RANGE: f64 = 1e-5;
/// The Earth's reference radius, m (EGM2008 / JGM-3: 6378136.3) ...
pub const RADIUS_EARTH_M: f64 = 6_378_136.3;
/// ... within this relative range: published fields use 6378135 to 6378140 m (within 6e-7);
/// 1e-4 (about 640 m) refuses a radius in km or a mean radius (6371 km).
pub const RADIUS_RELATIVE_RANGE: f64 = 1e-4;

/// The built-in JGM-3 file (GMAT `.cof`, 154,795 bytes; see `data/gravity/PROVENANCE.md`).
const JGM3_COF: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/data/gravity/JGM3.cof"
));

/// The name under which the built-in JGM-3 shows in messages.
const JGM3_SOURCE: &str = "data/gravity/JGM3.cof (built in)";

/// The tide system of a field's C_20 (kappa records it and converts nothing).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TideSystem {
    /// Without the permanent tide (JGM-3, EGM2008 as typed in).
    TideFree,
    /// With the permanent direct tide's indirect part (IERS convention).
    ZeroTide,
    /// With the whole permanent tide.
    MeanTide,
    /// Not stated by the file.
    Unknown,
}

/// The file format a [`GravityField`] was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldFormat {
    /// GMAT `.cof`.
    Cof,
    /// ICGEM `.gfc`.
    Icgem,
    /// Typed into kappa's source (EGM2008 to degree 8).
    Source,
}

/// A gravity field: fully normalised Stokes coefficients C_nm, S_nm (Kaula's normalisation,
/// no Condon-Shortley phase) to `degree` and `order`, with the field's own GM and reference
/// radius, which its harmonics use (see [`super::gravity::SphericalHarmonics`]).
#[derive(Debug, Clone, PartialEq)]
pub struct GravityField {
    name: String,
    source: PathBuf,
    format: FieldFormat,
    gm_km3_s2: f64,
    radius_km: f64,
    degree: usize,
    order: usize,
    tide_system: TideSystem,
    sha256: Option<String>,
    /// Packed by rows: (n, m) at n (n + 1) / 2 + m, n <= degree; 0 where m > order.
    c: Vec<f64>,
    s: Vec<f64>,
}

/// Index of (n, m) in the row-packed coefficient arrays.
fn packed(n: usize, m: usize) -> usize {
    n * (n + 1) / 2 + m
}

impl GravityField {
    /// The built-in JGM-3 field, degree and order 70 (parsed once, on first use).
    pub fn jgm3() -> &'static GravityField {
        static FIELD: OnceLock<GravityField> = OnceLock::new();
        FIELD.get_or_init(|| {
            let mut f = GravityField::parse_cof(JGM3_COF, Path::new(JGM3_SOURCE))
                .expect("the built-in JGM-3 file parses (tested)");
            f.name = "JGM-3".into();
            f
        })
    }

    /// The typed-in EGM2008 field to degree and order 8 ([`super::gravity::EGM2008`]) with
    /// GM = [`super::MU_EARTH`] and R = [`super::R_EARTH`].
    pub fn egm2008() -> GravityField {
        GravityField::from_terms(
            "EGM2008 (degree 8, typed in)",
            super::MU_EARTH,
            super::R_EARTH,
            super::gravity::MAX_DEGREE,
            &super::gravity::EGM2008,
        )
    }

    /// A field from fully normalised terms (n, m, C_nm, S_nm); absent terms are zero, terms of
    /// degree below 2 or above `degree` are ignored. No plausibility check: this is for
    /// fields built in code (tests, synthetic fields), not for files.
    pub fn from_terms(
        name: &str,
        gm_km3_s2: f64,
        radius_km: f64,
        degree: usize,
        terms: &[(usize, usize, f64, f64)],
    ) -> GravityField {
        let len = packed(degree, degree) + 1;
        let (mut c, mut s) = (vec![0.0; len], vec![0.0; len]);
        for &(n, m, cn, sn) in terms {
            if (2..=degree).contains(&n) && m <= n {
                c[packed(n, m)] = cn;
                s[packed(n, m)] = sn;
            }
        }
        GravityField {
            name: name.into(),
            source: PathBuf::from("(built in code)"),
            format: FieldFormat::Source,
            gm_km3_s2,
            radius_km,
            degree,
            order: degree,
            tide_system: TideSystem::TideFree,
            sha256: None,
            c,
            s,
        }
    }

    /// Reads a field file (`-`: standard input): GMAT `.cof` or ICGEM `.gfc`, chosen by the
    /// extension, else by the content (a `POTFIELD` line, or an `end_of_head` line).
    pub fn read(path: &Path) -> Result<GravityField, IngestError> {
        let what = "a gravity-field file (GMAT .cof or ICGEM .gfc)";
        let text = crate::input::read_input_text(path, what)?;
        let shown = crate::input::shown(path);
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let format = match ext.as_deref() {
            Some("cof") => Some(FieldFormat::Cof),
            Some("gfc") => Some(FieldFormat::Icgem),
            _ => sniff(&text),
        };
        let field = match format {
            Some(FieldFormat::Cof) => GravityField::parse_cof(&text, &shown)?,
            Some(FieldFormat::Icgem) => GravityField::parse_icgem(&text, &shown)?,
            _ => {
                return Err(InputError::new(
                    InputErrorKind::Unsupported,
                    shown,
                    0,
                    None,
                    "neither a POTFIELD line nor an end_of_head line",
                    what,
                )
                .with_hint("name the file *.cof or *.gfc")
                .into());
            }
        };
        Ok(field)
    }

    /// Parses the text of a GMAT `.cof` file; `path` is for messages.
    pub fn parse_cof(text: &str, path: &Path) -> Result<GravityField, InputError> {
        parse_cof(text, path)
    }

    /// Parses the text of an ICGEM `.gfc` file; `path` is for messages.
    pub fn parse_icgem(text: &str, path: &Path) -> Result<GravityField, InputError> {
        parse_icgem(text, path)
    }

    /// The model's name (ICGEM `modelname`, `JGM-3`, or the file's stem).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Where the field came from (the file as given, or a note for built-in fields).
    pub fn source(&self) -> &Path {
        &self.source
    }

    /// The format it was read from.
    pub fn format(&self) -> FieldFormat {
        self.format
    }

    /// The field's GM, km^3/s^2.
    pub fn gm_km3_s2(&self) -> f64 {
        self.gm_km3_s2
    }

    /// The field's reference radius, km.
    pub fn radius_km(&self) -> f64 {
        self.radius_km
    }

    /// The largest degree.
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// The largest order.
    pub fn order(&self) -> usize {
        self.order
    }

    /// The tide system of C_20.
    pub fn tide_system(&self) -> TideSystem {
        self.tide_system
    }

    /// The sha256 (lower-case hex) of the file's text, for reports; `None` for fields built in
    /// code.
    pub fn sha256(&self) -> Option<&str> {
        self.sha256.as_deref()
    }

    /// Fully normalised C_nm (0 beyond the degree or order).
    pub fn c(&self, n: usize, m: usize) -> f64 {
        if n <= self.degree && m <= n {
            self.c[packed(n, m)]
        } else {
            0.0
        }
    }

    /// Fully normalised S_nm (0 beyond the degree or order).
    pub fn s(&self, n: usize, m: usize) -> f64 {
        if n <= self.degree && m <= n {
            self.s[packed(n, m)]
        } else {
            0.0
        }
    }

    /// The terms (n, m, C_nm, S_nm) with n >= 2, by degree then order.
    pub fn terms(&self) -> impl Iterator<Item = (usize, usize, f64, f64)> + '_ {
        (2..=self.degree).flat_map(move |n| {
            (0..=n.min(self.order)).map(move |m| (n, m, self.c(n, m), self.s(n, m)))
        })
    }
}

/// A format guess from the content: the first keyword line decides.
fn sniff(text: &str) -> Option<FieldFormat> {
    for line in text.lines().take(10_000) {
        let word = line.split_whitespace().next().unwrap_or("");
        if word == "POTFIELD" {
            return Some(FieldFormat::Cof);
        }
        if word.eq_ignore_ascii_case("end_of_head") {
            return Some(FieldFormat::Icgem);
        }
    }
    None
}

fn sha256_hex(text: &str) -> String {
    Sha256::digest(text.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A number of a field file: Fortran `D` exponents accepted; `None` if it does not parse.
fn parse_real(text: &str) -> Option<f64> {
    let t = text.trim();
    if t.is_empty() {
        return None;
    }
    if t.contains(['d', 'D']) {
        t.replace(['d', 'D'], "e").parse().ok()
    } else {
        t.parse().ok()
    }
}

/// The lines of a text with 1-based numbers, LF or CR LF stripped, each within [`MAX_LINE_CHARS`].
fn numbered_lines<'a>(
    text: &'a str,
    path: &'a Path,
) -> impl Iterator<Item = Result<(usize, &'a str), InputError>> + 'a {
    text.split_inclusive('\n').enumerate().map(move |(i, raw)| {
        let line = raw.strip_suffix('\n').unwrap_or(raw);
        let line = line.strip_suffix('\r').unwrap_or(line);
        if line.len() > MAX_LINE_CHARS {
            Err(InputError::new(
                InputErrorKind::Malformed,
                path,
                i + 1,
                None,
                format!("{} bytes", line.len()),
                format!("a line of at most {MAX_LINE_CHARS} characters"),
            ))
        } else {
            Ok((i + 1, line))
        }
    })
}

/// Where a value sits in a line, for messages.
#[derive(Clone, Copy)]
enum At {
    /// Fixed columns, 1-based inclusive (`.cof`).
    Chars(usize, usize, &'static str),
    /// A whitespace-delimited field, 1-based (`.gfc`).
    Field(usize, &'static str),
}

impl At {
    fn column(self) -> Column {
        match self {
            At::Chars(first, last, name) => Column::Chars {
                first,
                last,
                name: name.into(),
            },
            At::Field(number, name) => Column::Field {
                number,
                name: name.into(),
            },
        }
    }
}

/// The coefficients as they are read, with the checks every format shares.
struct Builder<'a> {
    path: &'a Path,
    degree: usize,
    order: usize,
    /// The line that declared degree and order, and its text, for completeness errors.
    declared: (usize, String),
    c: Vec<f64>,
    s: Vec<f64>,
    /// The line of each (n, m) seen (0: not yet).
    seen: Vec<usize>,
    /// The line of each degree-0 and degree-1 term seen (checked, then dropped), packed.
    low: Vec<usize>,
}

impl<'a> Builder<'a> {
    /// A builder for `degree` and `order` declared at `line` (whose text is `text`).
    fn new(
        path: &'a Path,
        degree: usize,
        order: usize,
        line: usize,
        text: &str,
        at: (At, At),
    ) -> Result<Builder<'a>, InputError> {
        let err = |at: At, found: String, expected: String| {
            InputError::new(
                InputErrorKind::Unsupported,
                path,
                line,
                Some(at.column()),
                found,
                expected,
            )
        };
        if !(2..=MAX_FILE_DEGREE).contains(&degree) {
            return Err(err(
                at.0,
                degree.to_string(),
                format!("a maximum degree of 2..{MAX_FILE_DEGREE}"),
            ));
        }
        if order > degree {
            return Err(err(
                at.1,
                order.to_string(),
                format!("a maximum order of at most the maximum degree {degree}"),
            ));
        }
        let len = packed(degree, degree) + 1;
        Ok(Builder {
            path,
            degree,
            order,
            declared: (line, text.to_string()),
            c: vec![0.0; len],
            s: vec![0.0; len],
            seen: vec![0; len],
            low: vec![0; 3],
        })
    }

    fn error(
        &self,
        kind: InputErrorKind,
        line: usize,
        at: At,
        found: &str,
        expected: String,
    ) -> InputError {
        InputError::new(kind, self.path, line, Some(at.column()), found, expected)
    }

    /// Records (n, m, C, S) read at `line`; `at` locates n, m, C, S in the line.
    #[allow(clippy::too_many_arguments)]
    fn insert(
        &mut self,
        line: usize,
        n: usize,
        m: usize,
        c: f64,
        s: f64,
        texts: [&str; 4],
        at: [At; 4],
    ) -> Result<(), InputError> {
        use InputErrorKind::{Malformed, NonFinite, Unsupported};
        if n > self.degree {
            return Err(self.error(
                Unsupported,
                line,
                at[0],
                texts[0],
                format!(
                    "a degree of at most {} (declared at line {})",
                    self.degree, self.declared.0
                ),
            ));
        }
        if m > n {
            return Err(self.error(
                Malformed,
                line,
                at[1],
                texts[1],
                format!("an order m <= n = {n}"),
            ));
        }
        if m > self.order {
            return Err(self.error(
                Unsupported,
                line,
                at[1],
                texts[1],
                format!(
                    "an order of at most {} (declared at line {})",
                    self.order, self.declared.0
                ),
            ));
        }
        for (k, v) in [(2, c), (3, s)] {
            if !v.is_finite() {
                return Err(self.error(NonFinite, line, at[k], texts[k], "a finite number".into()));
            }
        }
        let first = if n < 2 {
            &mut self.low[packed(n, m)]
        } else {
            &mut self.seen[packed(n, m)]
        };
        if *first != 0 {
            let before = *first;
            return Err(self.error(
                Malformed,
                line,
                at[1],
                &format!("(n, m) = ({n}, {m})"),
                format!("each (n, m) once; ({n}, {m}) is already at line {before}"),
            ));
        }
        *first = line;
        if m == 0 && s != 0.0 {
            return Err(self.error(
                Malformed,
                line,
                at[3],
                texts[3],
                format!("S_{n}0 = 0 (a zonal term has no sine part)"),
            ));
        }
        match n {
            0 if c != 0.0 && c != 1.0 => {
                return Err(self.error(
                    Unsupported,
                    line,
                    at[2],
                    texts[2],
                    "C_00 = 1 or 0 (kappa's central term is GM/r; a C_00 that scales GM is not supported)".into(),
                ));
            }
            1 if c != 0.0 || s != 0.0 => {
                let k = if c != 0.0 { 2 } else { 3 };
                return Err(self.error(
                    Unsupported,
                    line,
                    at[k],
                    texts[k],
                    "zero degree-1 terms (kappa's frames are geocentric: the field's origin is the centre of mass)".into(),
                ));
            }
            0 | 1 => {}
            _ => {
                self.c[packed(n, m)] = c;
                self.s[packed(n, m)] = s;
            }
        }
        Ok(())
    }

    /// Checks completeness, GM and R, and builds the field.
    #[allow(clippy::too_many_arguments)]
    fn finish(
        self,
        text: &str,
        name: String,
        format: FieldFormat,
        gm_m3_s2: (f64, usize, At, &str),
        radius_m: (f64, usize, At, &str),
        tide_system: TideSystem,
    ) -> Result<GravityField, InputError> {
        let (gm, gm_line, gm_at, gm_text) = gm_m3_s2;
        if !(gm / GM_EARTH_M3_S2 - 1.0).abs().le(&GM_RELATIVE_RANGE) {
            let mut e = self.error(
                InputErrorKind::Unsupported,
                gm_line,
                gm_at,
                gm_text,
                format!(
                    "the Earth's GM in m^3/s^2, {GM_EARTH_M3_S2:e} within {GM_RELATIVE_RANGE:e} relative (kappa's dynamics are Earth-centred)"
                ),
            );
            if (gm * 1e9 / GM_EARTH_M3_S2 - 1.0).abs() <= GM_RELATIVE_RANGE {
                e = e.with_hint("this is km^3/s^2; the format wants m^3/s^2");
            }
            return Err(e);
        }
        let (radius, r_line, r_at, r_text) = radius_m;
        if !(radius / RADIUS_EARTH_M - 1.0)
            .abs()
            .le(&RADIUS_RELATIVE_RANGE)
        {
            let mut e = self.error(
                InputErrorKind::Unsupported,
                r_line,
                r_at,
                r_text,
                format!(
                    "the Earth's equatorial radius in m, {RADIUS_EARTH_M} within {RADIUS_RELATIVE_RANGE:e} relative"
                ),
            );
            if (radius * 1e3 / RADIUS_EARTH_M - 1.0).abs() <= RADIUS_RELATIVE_RANGE {
                e = e.with_hint("this is km; the format wants m");
            }
            return Err(e);
        }
        for n in 2..=self.degree {
            for m in 0..=n.min(self.order) {
                if self.seen[packed(n, m)] == 0 {
                    return Err(InputError::new(
                        InputErrorKind::Truncated,
                        self.path,
                        self.declared.0,
                        None,
                        &self.declared.1,
                        format!(
                            "a coefficient line for every (n, m) with 2 <= n <= {}, m <= min(n, {}): ({n}, {m}) is missing",
                            self.degree, self.order
                        ),
                    ));
                }
            }
        }
        Ok(GravityField {
            name,
            source: self.path.to_path_buf(),
            format,
            gm_km3_s2: gm * 1e-9,
            radius_km: radius * 1e-3,
            degree: self.degree,
            order: self.order,
            tide_system,
            sha256: Some(sha256_hex(text)),
            c: self.c,
            s: self.s,
        })
    }
}

/// The file's stem, as a model name when the file gives none.
fn stem(path: &Path) -> String {
    path.file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("gravity field")
        .to_string()
}

fn parse_cof(text: &str, path: &Path) -> Result<GravityField, InputError> {
    use InputErrorKind::{Malformed, MissingColumn, Truncated};
    const N: At = At::Chars(9, 11, "n");
    const M: At = At::Chars(12, 14, "m");
    const C: At = At::Chars(18, 38, "C");
    const S: At = At::Chars(39, 59, "S");
    let err = |kind, line, at: Option<At>, found: &str, expected: &str| {
        InputError::new(kind, path, line, at.map(At::column), found, expected)
    };
    /// Columns first..=last (1-based) of an ASCII line, or "" beyond its end.
    fn slice(line: &str, first: usize, last: usize) -> &str {
        let end = last.min(line.len());
        if first > end {
            ""
        } else {
            &line[first - 1..end]
        }
    }
    let mut builder: Option<(Builder, f64, f64, usize, String)> = None;
    let mut ended = false;
    let mut last_line = 0;
    for item in numbered_lines(text, path) {
        let (number, line) = item?;
        last_line = number;
        if line.trim().is_empty() || line.starts_with('C') || line.starts_with('#') {
            continue;
        }
        if !line.is_ascii() {
            return Err(err(
                Malformed,
                number,
                None,
                line,
                "ASCII text (a .cof file has fixed columns)",
            ));
        }
        let keyword = slice(line, 1, 8).trim();
        match keyword {
            "END" => {
                ended = true;
                break;
            }
            "POTFIELD" => {
                if builder.is_some() {
                    return Err(err(
                        Malformed,
                        number,
                        None,
                        line,
                        "one POTFIELD line (the field's header)",
                    ));
                }
                let int = |at: At| -> Result<usize, InputError> {
                    let At::Chars(first, last, _) = at else {
                        unreachable!()
                    };
                    let t = slice(line, first, last);
                    t.trim()
                        .parse()
                        .map_err(|_| err(Malformed, number, Some(at), t, "an unsigned integer"))
                };
                let (nmax, mmax) = (int(N)?, int(M)?);
                let rest = slice(line, 15, line.len().max(15));
                let words: Vec<&str> = rest.split_whitespace().collect();
                let gm_at = At::Field(5, "GM, m^3/s^2");
                let r_at = At::Field(6, "R, m");
                let real = |k: usize, at: At| -> Result<f64, InputError> {
                    let t = words.get(k).copied().ok_or_else(|| {
                        err(
                            MissingColumn,
                            number,
                            Some(at),
                            line,
                            "POTFIELD nmax mmax 1 GM[m^3/s^2] R[m] 1.0",
                        )
                    })?;
                    parse_real(t)
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| err(Malformed, number, Some(at), t, "a finite number"))
                };
                let gm = real(1, gm_at)?;
                let radius = real(2, r_at)?;
                let b = Builder::new(path, nmax, mmax, number, line, (N, M))?;
                builder = Some((b, gm, radius, number, line.to_string()));
            }
            "RECOEF" => {
                let Some((b, ..)) = builder.as_mut() else {
                    return Err(err(
                        Malformed,
                        number,
                        None,
                        line,
                        "a POTFIELD line before the first RECOEF line",
                    ));
                };
                let texts = [
                    slice(line, 9, 11).trim(),
                    slice(line, 12, 14).trim(),
                    slice(line, 18, 38).trim(),
                    slice(line, 39, 59).trim(),
                ];
                let int = |k: usize, at: At| -> Result<usize, InputError> {
                    texts[k].parse().map_err(|_| {
                        err(Malformed, number, Some(at), texts[k], "an unsigned integer")
                    })
                };
                let (n, m) = (int(0, N)?, int(1, M)?);
                if !slice(line, 15, 17).trim().is_empty() {
                    return Err(err(
                        Malformed,
                        number,
                        Some(At::Chars(15, 17, "blank")),
                        slice(line, 15, 17),
                        "blanks in columns 15-17 (n in 9-11, m in 12-14, C in 18-38)",
                    ));
                }
                let c = parse_real(texts[2]).ok_or_else(|| {
                    err(
                        Malformed,
                        number,
                        Some(C),
                        texts[2],
                        "a number (C_nm) in columns 18-38",
                    )
                })?;
                let s = if texts[3].is_empty() {
                    0.0
                } else {
                    parse_real(texts[3]).ok_or_else(|| {
                        err(
                            Malformed,
                            number,
                            Some(S),
                            texts[3],
                            "a number (S_nm) in columns 39-59",
                        )
                    })?
                };
                if line.len() > 59 && !line[59..].trim().is_empty() {
                    return Err(err(
                        Malformed,
                        number,
                        Some(At::Chars(60, line.len(), "beyond S")),
                        &line[59..],
                        "nothing after column 59 of a RECOEF line",
                    ));
                }
                b.insert(number, n, m, c, s, texts, [N, M, C, S])?;
            }
            _ => {
                return Err(err(
                    Malformed,
                    number,
                    Some(At::Chars(1, 8, "keyword")),
                    keyword,
                    "POTFIELD, RECOEF or END in columns 1-8, or a comment line starting with C or #",
                ));
            }
        }
    }
    let Some((b, gm, radius, line, header)) = builder else {
        return Err(err(
            Truncated,
            last_line,
            None,
            "end of file",
            "a POTFIELD line (GMAT .cof header)",
        ));
    };
    if !ended {
        return Err(err(
            Truncated,
            last_line,
            None,
            "end of file",
            "an END line after the last RECOEF line",
        ));
    }
    let words: Vec<&str> = header[14..].split_whitespace().collect();
    b.finish(
        text,
        stem(path),
        FieldFormat::Cof,
        (gm, line, At::Field(5, "GM, m^3/s^2"), words[1]),
        (radius, line, At::Field(6, "R, m"), words[2]),
        TideSystem::Unknown,
    )
}

fn parse_icgem(text: &str, path: &Path) -> Result<GravityField, InputError> {
    use InputErrorKind::{Malformed, MissingColumn, Truncated, Unsupported};
    let err = |kind, line, at: Option<At>, found: &str, expected: &str| {
        InputError::new(kind, path, line, at.map(At::column), found, expected)
    };
    let value = At::Field(2, "value");
    let mut lines = numbered_lines(text, path);
    // Header: keyword -> (line number, value text).
    let mut keys: Vec<(&'static str, usize, String)> = Vec::new();
    const KNOWN: [&str; 8] = [
        "product_type",
        "modelname",
        "earth_gravity_constant",
        "radius",
        "max_degree",
        "norm",
        "tide_system",
        "errors",
    ];
    let mut head_end = None;
    let mut last_line = 0;
    for item in lines.by_ref() {
        let (number, line) = item?;
        last_line = number;
        let mut words = line.split_whitespace();
        let Some(word) = words.next() else { continue };
        let lower = word.to_ascii_lowercase();
        if lower == "end_of_head" {
            head_end = Some(number);
            break;
        }
        // The text before `begin_of_head` is free: a word there is not a keyword.
        if lower == "begin_of_head" {
            keys.clear();
            continue;
        }
        if let Some(&k) = KNOWN.iter().find(|&&k| k == lower) {
            if let Some((_, first, _)) = keys.iter().find(|(key, ..)| *key == k) {
                return Err(err(
                    Malformed,
                    number,
                    Some(At::Field(1, "keyword")),
                    line,
                    &format!("each header keyword once; {k} is already at line {first}"),
                ));
            }
            let v = words.next().unwrap_or("").to_string();
            keys.push((k, number, v));
        }
    }
    let Some(head_end) = head_end else {
        return Err(err(
            Truncated,
            last_line,
            None,
            "end of file",
            "an end_of_head line closing the ICGEM header",
        ));
    };
    let get = |k: &str| keys.iter().find(|(key, ..)| *key == k);
    let required = |k: &str| {
        get(k).ok_or_else(|| {
            err(
                MissingColumn,
                head_end,
                None,
                "end_of_head",
                &format!("a `{k}` keyword in the header (before end_of_head)"),
            )
        })
    };
    let (_, line, v) = required("product_type")?;
    if !v.eq_ignore_ascii_case("gravity_field") {
        return Err(err(
            Unsupported,
            *line,
            Some(value),
            v,
            "product_type gravity_field",
        ));
    }
    let real = |k: &str| -> Result<(f64, usize, &str), InputError> {
        let (_, line, v) = required(k)?;
        let x = parse_real(v)
            .filter(|x| x.is_finite())
            .ok_or_else(|| err(Malformed, *line, Some(value), v, "a finite number"))?;
        Ok((x, *line, v.as_str()))
    };
    let gm = real("earth_gravity_constant")?;
    let radius = real("radius")?;
    let (_, degree_line, degree_text) = required("max_degree")?;
    let degree: usize = degree_text.parse().map_err(|_| {
        err(
            Malformed,
            *degree_line,
            Some(value),
            degree_text,
            "an unsigned integer",
        )
    })?;
    let unnormalised = match get("norm") {
        None => false,
        Some((_, line, v)) => match v.to_ascii_lowercase().as_str() {
            "fully_normalized" => false,
            "unnormalized" => true,
            _ => {
                return Err(err(
                    Unsupported,
                    *line,
                    Some(value),
                    v,
                    "norm fully_normalized or unnormalized",
                ));
            }
        },
    };
    let tide_system = match get("tide_system").map(|(_, _, v)| v.to_ascii_lowercase()) {
        Some(v) if v == "tide_free" => TideSystem::TideFree,
        Some(v) if v == "zero_tide" => TideSystem::ZeroTide,
        Some(v) if v == "mean_tide" => TideSystem::MeanTide,
        _ => TideSystem::Unknown,
    };
    let name = get("modelname").map_or_else(|| stem(path), |(_, _, v)| v.clone());
    let declared_text = format!("max_degree {degree_text}");
    let mut b = Builder::new(
        path,
        degree,
        degree,
        *degree_line,
        &declared_text,
        (value, value),
    )?;
    const FIELDS: [At; 4] = [
        At::Field(2, "n"),
        At::Field(3, "m"),
        At::Field(4, "C"),
        At::Field(5, "S"),
    ];
    for item in lines {
        let (number, line) = item?;
        let words: Vec<&str> = line.split_whitespace().collect();
        let Some(&key) = words.first() else { continue };
        match key.to_ascii_lowercase().as_str() {
            "gfc" => {}
            "gfct" | "trnd" | "dot" | "acos" | "asin" => {
                return Err(err(
                    Unsupported,
                    number,
                    Some(At::Field(1, "key")),
                    key,
                    "static coefficients (gfc): kappa does not evaluate time-variable terms",
                )
                .with_hint("use a static field, or a field evaluated at one epoch (ICGEM's calculation service)"));
            }
            _ => {
                return Err(err(
                    Malformed,
                    number,
                    Some(At::Field(1, "key")),
                    key,
                    "a data line `gfc n m C S [sigma_C sigma_S]`",
                ));
            }
        }
        if !(5..=9).contains(&words.len()) {
            return Err(err(
                InputErrorKind::FieldCount,
                number,
                None,
                line,
                "gfc n m C S, then up to 4 sigmas",
            ));
        }
        let int = |k: usize| -> Result<usize, InputError> {
            words[k + 1].parse().map_err(|_| {
                err(
                    Malformed,
                    number,
                    Some(FIELDS[k]),
                    words[k + 1],
                    "an unsigned integer",
                )
            })
        };
        let real = |k: usize, at: At| -> Result<f64, InputError> {
            parse_real(words[k])
                .ok_or_else(|| err(Malformed, number, Some(at), words[k], "a number"))
        };
        let (n, m) = (int(0)?, int(1)?);
        let (mut c, mut s) = (real(3, FIELDS[2])?, real(4, FIELDS[3])?);
        for (k, w) in words.iter().enumerate().skip(5) {
            parse_real(w).ok_or_else(|| {
                err(
                    Malformed,
                    number,
                    Some(At::Field(k + 1, "sigma")),
                    w,
                    "a number",
                )
            })?;
        }
        if unnormalised && n <= degree && m <= n {
            // C = N_nm C_bar (Montenbruck & Gill eq. 3.39). (n-m)!/(n+m)! leaves the normal
            // f64 range beyond n + m = 170 (1/171! < 1e-308).
            if n + m > 170 {
                return Err(err(
                    Unsupported,
                    number,
                    Some(FIELDS[0]),
                    words[1],
                    "unnormalized coefficients with n + m <= 170 (beyond, N_nm is out of the f64 range); use a fully_normalized file",
                ));
            }
            let f = super::gravity::normalisation(n, m);
            c /= f;
            s /= f;
        }
        b.insert(
            number,
            n,
            m,
            c,
            s,
            [words[1], words[2], words[3], words[4]],
            FIELDS,
        )?;
    }
    b.finish(
        text,
        name,
        FieldFormat::Icgem,
        (gm.0, gm.1, value, gm.2),
        (radius.0, radius.1, value, radius.2),
        tide_system,
    )
}
