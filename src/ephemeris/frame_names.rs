//! Frame and centre names: the one classification every reader goes through, and the CCSDS
//! (SANA) names the OEM writer puts in REF_FRAME.
//!
//! A name is either understood (it has a [`FrameKind`] and, when one is true of it, a SANA
//! name) or refused ([`Refusal`]): kappa never carries a frame it cannot place.
//!
//! | the file says                                   | kind        | written as REF_FRAME        |
//! |-------------------------------------------------|-------------|-----------------------------|
//! | EME2000, J2000                                  | inertial    | EME2000                     |
//! | GCRF, GCRS                                      | inertial    | GCRF                        |
//! | ICRF, ICRF2, ICRF3, ICRS                        | inertial    | ICRF                        |
//! | MCI (Mars-centred inertial)                     | inertial    | MCI                         |
//! | ITRF-93, ITRF93, ITRF1993, ITR93                | Earth-fixed | ITRF-93                     |
//! | ITRF-97, ITRF97, ITRF1997, ITR97, IGS97         | Earth-fixed | ITRF-97                     |
//! | ITRF2000, ITRF00, ITR00, IGS00, IGb00           | Earth-fixed | ITRF2000                    |
//! | ITRF2005, ITRF05, ITR05, IGS05                  | Earth-fixed | ITRF2005                    |
//! | ITRF2008, ITRF08, ITR08, IGS08, IGb08           | Earth-fixed | ITRF2008                    |
//! | ITRF2014, ITRF14, ITR14, IGS14, IGb14           | Earth-fixed | ITRF2014                    |
//! | ITRF2020, ITRF20, ITR20, IGS20, IGb20           | Earth-fixed | ITRF2020                    |
//! | ITRF88..ITRF92, ITRF94, ITRF96 (any spelling)   | Earth-fixed | ITRF (no SANA realisation)  |
//! | ITRF, ITRS, ITRF2 (SP3's 5 columns cut it)      | Earth-fixed | ITRF (realisation not given)|
//! | WGS84, WGS-84, ECEF, EFG                        | Earth-fixed | refused: no SANA name       |
//! | CR3BP-..., names with ROTATING                  | rotating    | refused                     |
//! | HILL, RTN, RIC, RSW, LVLH, CW                   | relative    | refused                     |
//! | TEME, TOD, MOD, TDR, GTOD, GRC                  | refused on reading: of-date frames kappa cannot rotate |
//!
//! The SANA spellings (hyphen before the two-digit years 93 and 97, none after 2000) are those
//! of CCSDS 502.0-B-2 annex A and of the SANA registry of reference frames that 502.0-B-3
//! points to. An IGS realisation (IGS14, IGb14) is aligned with its ITRF to the millimetre;
//! it is written as that ITRF with a COMMENT naming the IGS frame. A frame of which no SANA
//! name is true is refused by the writer ([`crate::output::OutputError::Unrepresentable`]):
//! writing the nearest name would state a frame the data are not in. Where only the generic
//! `ITRF` is true (a realisation SANA does not list, or none stated), `ITRF` is written with
//! a COMMENT naming what the input said: less specific, never false.

use super::{Frame, FrameKind};

/// The SANA name the OEM writer uses for a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sana {
    /// The SANA name of this very frame (`J2000` is `EME2000` spelled otherwise).
    Same(&'static str),
    /// The ITRF an IGS realisation is aligned with (IGb14 -> ITRF2014).
    Aligned(&'static str),
    /// Only the generic `ITRF` is true of it: an ITRF realisation SANA does not list, or an
    /// ITRF whose realisation the file does not state.
    GenericItrf,
    /// No SANA name is true of it (WGS84, a bare "Earth-fixed", relative, rotating frames).
    None,
}

/// What kappa understands of a frame name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameClass {
    pub kind: FrameKind,
    pub sana: Sana,
}

/// Why a frame name is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// kappa does not know the name.
    Unknown,
    /// kappa knows the name but cannot use the frame; the reason.
    Unsupported(&'static str),
}

/// The names kappa understands, for messages.
pub const UNDERSTOOD: &str = "EME2000 (J2000), GCRF, ICRF, MCI; ITRF-93, ITRF-97, ITRF2000, \
     ITRF2005, ITRF2008, ITRF2014, ITRF2020 (also spelled ITRFyy, ITRyy), ITRF, ITRS; IGS97, \
     IGS00, IGb00, IGS05, IGS08, IGb08, IGS14, IGb14, IGS20, IGb20; WGS84, ECEF, EFG; CR3BP-*, \
     *ROTATING*; HILL, RTN, RIC, RSW, LVLH, CW";

/// ITRF realisations (IERS), by year.
const ITRF_YEARS: [u32; 14] = [
    1988, 1989, 1990, 1991, 1992, 1993, 1994, 1996, 1997, 2000, 2005, 2008, 2014, 2020,
];

/// IGS realisations and the ITRF each is aligned with, by two-digit year: `IGSyy`, `IGbyy`
/// (the "b" frames are the IGS's updated station sets of the same alignment).
const IGS_YEARS: [(&str, u32); 10] = [
    ("IGS97", 1997),
    ("IGS00", 2000),
    ("IGB00", 2000),
    ("IGS05", 2005),
    ("IGS08", 2008),
    ("IGB08", 2008),
    ("IGS14", 2014),
    ("IGB14", 2014),
    ("IGS20", 2020),
    ("IGB20", 2020),
];

/// The SANA name of an ITRF realisation, when SANA lists it.
fn sana_itrf(year: u32) -> Option<&'static str> {
    match year {
        1993 => Some("ITRF-93"),
        1997 => Some("ITRF-97"),
        2000 => Some("ITRF2000"),
        2005 => Some("ITRF2005"),
        2008 => Some("ITRF2008"),
        2014 => Some("ITRF2014"),
        2020 => Some("ITRF2020"),
        _ => None,
    }
}

/// The year of `ITRF-yy`, `ITRFyy`, `ITRFyyyy`, `ITRyy` (upper case), if it is one.
fn itrf_year(n: &str) -> Option<u32> {
    let digits = n
        .strip_prefix("ITRF-")
        .or_else(|| n.strip_prefix("ITRF"))
        .or_else(|| n.strip_prefix("ITR"))?;
    if !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let year = match digits.len() {
        2 => {
            let y: u32 = digits.parse().ok()?;
            if y >= 88 { 1900 + y } else { 2000 + y }
        }
        4 => digits.parse().ok()?,
        _ => return None,
    };
    ITRF_YEARS.contains(&year).then_some(year)
}

/// Classifies a frame name (case-insensitive, surrounding blanks ignored).
pub fn classify(name: &str) -> Result<FrameClass, Refusal> {
    let n = name.trim().to_ascii_uppercase();
    let class = |kind, sana| Ok(FrameClass { kind, sana });
    match n.as_str() {
        "EME2000" | "J2000" => return class(FrameKind::Inertial, Sana::Same("EME2000")),
        "GCRF" | "GCRS" => return class(FrameKind::Inertial, Sana::Same("GCRF")),
        "ICRF" | "ICRF1" | "ICRF2" | "ICRF3" | "ICRS" => {
            return class(FrameKind::Inertial, Sana::Same("ICRF"));
        }
        "MCI" => return class(FrameKind::Inertial, Sana::Same("MCI")),
        "ITRF" | "ITRS" | "ITRF2" => return class(FrameKind::EarthFixed, Sana::GenericItrf),
        "WGS84" | "WGS-84" | "ECEF" | "EFG" => return class(FrameKind::EarthFixed, Sana::None),
        "HILL" | "RTN" | "RIC" | "RSW" | "LVLH" | "CW" => {
            return class(FrameKind::Relative, Sana::None);
        }
        "TEME" => {
            return Err(Refusal::Unsupported(
                "TEME is the frame of SGP4 (TLE) output; kappa has no TEME to GCRF rotation: \
                 convert the states to GCRF or EME2000 first",
            ));
        }
        "TOD" | "MOD" | "TDR" | "GTOD" | "GRC" => {
            return Err(Refusal::Unsupported(
                "an of-date frame (true or mean of date, or Greenwich rotating without polar \
                 motion); kappa has no rotation from it, and taking it as inertial or as the \
                 ITRF would misplace the states by precession, nutation or polar motion",
            ));
        }
        _ => {}
    }
    if let Some(year) = itrf_year(&n) {
        let sana = sana_itrf(year).map_or(Sana::GenericItrf, Sana::Same);
        return class(FrameKind::EarthFixed, sana);
    }
    if let Some(&(_, year)) = IGS_YEARS.iter().find(|(igs, _)| *igs == n) {
        let sana = sana_itrf(year).map_or(Sana::GenericItrf, Sana::Aligned);
        return class(FrameKind::EarthFixed, sana);
    }
    if n.starts_with("CR3BP") || n.contains("ROTATING") {
        return class(FrameKind::Rotating, Sana::None);
    }
    Err(Refusal::Unknown)
}

/// The [`Frame`] of an understood name: the name as the file gives it, and its kind.
pub fn frame(name: &str) -> Result<Frame, Refusal> {
    classify(name).map(|c| Frame {
        name: name.trim().to_string(),
        kind: c.kind,
    })
}

/// What a reader says is expected instead of a refused frame name.
pub fn expected(refusal: Refusal) -> String {
    match refusal {
        Refusal::Unknown => format!("a frame kappa understands: {UNDERSTOOD}"),
        Refusal::Unsupported(why) => format!("a frame kappa can use ({why})"),
    }
}

/// The REF_FRAME an OEM writer puts for `name`, and a COMMENT saying what the input named
/// when that differs; `Err` with the reason when no SANA name is true of the frame.
pub fn sana_for_writing(name: &str) -> Result<(&'static str, Option<String>), String> {
    let class = classify(name).map_err(|r| match r {
        Refusal::Unknown => format!(
            "frame `{name}` is not one kappa understands ({UNDERSTOOD}); declare it (CSV: \
             `# frame:` or --frame)"
        ),
        Refusal::Unsupported(why) => format!("frame `{name}`: {why}"),
    })?;
    let given = name.trim();
    match class.sana {
        Sana::Same(s) if s == given => Ok((s, None)),
        Sana::Same(s) => Ok((s, Some(format!("REF_FRAME {s} is the input's {given}")))),
        Sana::Aligned(s) => Ok((
            s,
            Some(format!(
                "REF_FRAME {s} stands for the input's {given}, the IGS realisation aligned with {s}"
            )),
        )),
        Sana::GenericItrf if given == "ITRF" => Ok(("ITRF", None)),
        Sana::GenericItrf => Ok((
            "ITRF",
            Some(format!(
                "REF_FRAME ITRF stands for the input's {given} (an ITRF realisation with no SANA name, or none stated)"
            )),
        )),
        Sana::None => Err(format!(
            "frame `{given}` ({}) has no CCSDS (SANA) name; OEM REF_FRAME takes EME2000, GCRF, \
             ICRF, MCI or an ITRF (ITRF-93, ITRF-97, ITRF2000, ITRF2005, ITRF2008, ITRF2014, \
             ITRF2020, ITRF); write CSV, or convert Earth-fixed states with --inertial",
            class.kind
        )),
    }
}

/// The centres kappa understands, for messages.
pub const CENTERS: &str = "SUN, MERCURY, VENUS, EARTH, MOON, MARS, JUPITER, SATURN, URANUS, \
     NEPTUNE, PLUTO, <planet> BARYCENTER, EARTH-MOON BARYCENTER (EARTH BARYCENTER, EMB), \
     SOLAR SYSTEM BARYCENTER (SSB)";

const BODIES: [&str; 11] = [
    "SUN", "MERCURY", "VENUS", "EARTH", "MOON", "MARS", "JUPITER", "SATURN", "URANUS", "NEPTUNE",
    "PLUTO",
];

/// Whether kappa understands a centre name (case-insensitive): a major body of the solar
/// system, a planet's barycentre, the Earth-Moon or the solar-system barycentre.
pub fn center_known(name: &str) -> bool {
    let n = name.trim().to_ascii_uppercase();
    if BODIES.contains(&n.as_str()) {
        return true;
    }
    if matches!(
        n.as_str(),
        "EARTH-MOON BARYCENTER" | "EMB" | "SOLAR SYSTEM BARYCENTER" | "SSB"
    ) {
        return true;
    }
    n.strip_suffix(" BARYCENTER")
        .is_some_and(|b| BODIES[1..].contains(&b) && b != "MOON")
}

/// Whether a frame may be used about a centre: Earth-fixed frames and the GCRF are
/// geocentric, MCI is about Mars; the others go with any centre. `Err` says what is needed.
pub fn check_center(frame: &str, center: &str) -> Result<(), String> {
    let Ok(class) = classify(frame) else {
        return Ok(());
    };
    let c = center.trim().to_ascii_uppercase();
    let f = frame.trim().to_ascii_uppercase();
    let needed = if class.kind == FrameKind::EarthFixed || matches!(f.as_str(), "GCRF" | "GCRS") {
        "EARTH"
    } else if f == "MCI" {
        "MARS"
    } else {
        return Ok(());
    };
    if c == needed {
        Ok(())
    } else {
        Err(format!(
            "CENTER_NAME {needed} for frame {} (it is centred there)",
            frame.trim()
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn igs_names_map_to_sana_itrf() {
        for (igs, sana) in [
            ("IGS05", "ITRF2005"),
            ("IGS08", "ITRF2008"),
            ("IGb08", "ITRF2008"),
            ("IGS14", "ITRF2014"),
            ("IGb14", "ITRF2014"),
            ("IGS20", "ITRF2020"),
            ("IGb20", "ITRF2020"),
        ] {
            let c = classify(igs).unwrap();
            assert_eq!(c.kind, FrameKind::EarthFixed, "{igs}");
            assert_eq!(c.sana, Sana::Aligned(sana), "{igs}");
            let (w, note) = sana_for_writing(igs).unwrap();
            assert_eq!(w, sana);
            assert!(note.unwrap().contains(igs));
        }
    }

    #[test]
    fn itrf_spellings_agree() {
        for (name, sana) in [
            ("ITR05", "ITRF2005"),
            ("ITRF05", "ITRF2005"),
            ("ITRF2005", "ITRF2005"),
            ("ITRF97", "ITRF-97"),
            ("ITRF-97", "ITRF-97"),
            ("ITRF1997", "ITRF-97"),
            ("ITR93", "ITRF-93"),
            ("itrf2014", "ITRF2014"),
            ("ITRF2020", "ITRF2020"),
        ] {
            assert_eq!(
                classify(name).unwrap().sana,
                Sana::Same(sana),
                "{name} should be {sana}"
            );
        }
        // SANA names are written unchanged, without a comment.
        assert_eq!(sana_for_writing("ITRF-97").unwrap(), ("ITRF-97", None));
        assert_eq!(sana_for_writing("EME2000").unwrap(), ("EME2000", None));
        assert_eq!(sana_for_writing("J2000").unwrap().0, "EME2000");
    }

    #[test]
    fn generic_itrf_and_refusals() {
        assert_eq!(classify("ITRF2").unwrap().sana, Sana::GenericItrf);
        assert_eq!(classify("ITRF94").unwrap().sana, Sana::GenericItrf);
        assert_eq!(sana_for_writing("ITRF").unwrap(), ("ITRF", None));
        assert!(
            sana_for_writing("ITRF2")
                .unwrap()
                .1
                .unwrap()
                .contains("ITRF2")
        );
        assert!(sana_for_writing("WGS84").is_err());
        assert!(sana_for_writing("RTN").is_err());
        assert!(sana_for_writing("CR3BP-EARTH-MOON").is_err());
        assert!(matches!(classify("TEME"), Err(Refusal::Unsupported(_))));
        assert!(matches!(classify("TOD"), Err(Refusal::Unsupported(_))));
        for bad in ["ITRF2011", "IGS15", "ITRFXYZ", "WRONG", "", "ITR"] {
            assert_eq!(classify(bad), Err(Refusal::Unknown), "{bad}");
        }
    }

    #[test]
    fn centres() {
        for c in [
            "EARTH",
            "mars barycenter",
            "SOLAR SYSTEM BARYCENTER",
            "EARTH-MOON BARYCENTER",
            "MOON",
        ] {
            assert!(center_known(c), "{c}");
        }
        for c in ["MOON BARYCENTER", "SUN BARYCENTER", "TARGET", "", "EARTHX"] {
            assert!(!center_known(c), "{c}");
        }
        assert!(check_center("ITRF2014", "EARTH").is_ok());
        assert!(check_center("IGb14", "MARS").is_err());
        assert!(check_center("EME2000", "MARS BARYCENTER").is_ok());
        assert!(check_center("GCRF", "MOON").is_err());
    }
}
