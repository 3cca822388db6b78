//! IERS Earth orientation parameters from a `finals2000A` file (IERS Rapid Service /
//! Prediction Centre, IAU 2000A series), fixed columns as in its ReadMe:
//!
//! | columns | field | unit |
//! |---|---|---|
//! | 8-15 | MJD (UTC) | d |
//! | 19-27 | PM-x (Bulletin A) | arcsec |
//! | 38-46 | PM-y (Bulletin A) | arcsec |
//! | 59-68 | UT1-UTC (Bulletin A) | s |
//! | 80-86 | LOD (Bulletin A, not always filled) | ms |
//! | 98-106 | dX wrt IAU 2000A (Bulletin A) | mas |
//! | 117-125 | dY wrt IAU 2000A (Bulletin A) | mas |
//!
//! Rows are daily at 0h UTC. The table stops at the first row without polar motion or
//! UT1-UTC (the far end of the predictions). Each row is validated: complete fields, and
//! |PM| <= 1 arcsec, |UT1-UTC| <= 0.9 s, |LOD| <= 10 ms, |dX|, |dY| <= 50 mas (far outside
//! what the Earth has done since 1973; they catch fill values such as 9.9999999). Values are interpolated with a 4-point Lagrange
//! polynomial; UT1 is interpolated as UT1-TAI, which has no leap-second steps.

use std::path::Path;

use hifitime::Epoch;

use crate::ephemeris::IngestError;
use crate::input::{Column, InputError, InputErrorKind};

/// Arcseconds to radians.
pub const ARCSEC_TO_RAD: f64 = std::f64::consts::PI / (180.0 * 3600.0);

/// One day's values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EopRow {
    pub mjd_utc: f64,
    pub xp_arcsec: f64,
    pub yp_arcsec: f64,
    /// UT1 - TAI, s (UT1-UTC from the file minus TAI-UTC from the leap-second table).
    pub ut1_minus_tai_s: f64,
    /// Excess length of day, s (0 where the file leaves it blank).
    pub lod_s: f64,
    /// Celestial pole offsets dX, dY, mas (0 where blank).
    pub dx_mas: f64,
    pub dy_mas: f64,
}

/// Interpolated values at one epoch, in radians and seconds.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EopValues {
    pub xp_rad: f64,
    pub yp_rad: f64,
    pub ut1_minus_tai_s: f64,
    pub lod_s: f64,
    pub dx_rad: f64,
    pub dy_rad: f64,
}

/// A table of daily Earth orientation parameters.
#[derive(Debug, Clone)]
pub struct EopTable {
    pub rows: Vec<EopRow>,
    pub path: std::path::PathBuf,
    /// Hex sha256 of the file's text, for provenance.
    pub sha256: String,
}

/// A fixed-column field of a finals2000A row and the bound of its absolute value.
struct Field {
    first: usize,
    last: usize,
    name: &'static str,
    unit: &'static str,
    bound: f64,
    why: &'static str,
}

const MJD_FIELD: Field = Field {
    first: 8,
    last: 15,
    name: "MJD",
    unit: "d",
    bound: f64::INFINITY,
    why: "",
};

/// The Bulletin A fields kappa reads, in order PM-x, PM-y, UT1-UTC, LOD, dX, dY, with the
/// physical bounds of their absolute values. The bounds are far outside what the Earth has
/// done (the IERS finals2000A.all of 1973-2026 in `../shared/data/real/eop` reaches 0.33" and
/// 0.60" of polar motion, 0.81 s of UT1-UTC, 4.0 ms of LOD, 8.7 and 3.5 mas of dX, dY) and
/// catch fill values such as 9.9999999.
const FIELDS: [Field; 6] = [
    Field {
        first: 19,
        last: 27,
        name: "PM-x",
        unit: "arcsec",
        bound: 1.0,
        why: "the pole wanders within about 0.6 arcsec",
    },
    Field {
        first: 38,
        last: 46,
        name: "PM-y",
        unit: "arcsec",
        bound: 1.0,
        why: "the pole wanders within about 0.6 arcsec",
    },
    Field {
        first: 59,
        last: 68,
        name: "UT1-UTC",
        unit: "s",
        bound: 0.9,
        why: "leap seconds keep |UT1-UTC| below 0.9 s",
    },
    Field {
        first: 80,
        last: 86,
        name: "LOD",
        unit: "ms",
        bound: 10.0,
        why: "the excess length of day stays within a few ms",
    },
    Field {
        first: 98,
        last: 106,
        name: "dX",
        unit: "mas",
        bound: 50.0,
        why: "celestial pole offsets stay within tens of mas",
    },
    Field {
        first: 117,
        last: 125,
        name: "dY",
        unit: "mas",
        bound: 50.0,
        why: "celestial pole offsets stay within tens of mas",
    },
];

fn cols(line: &str, first: usize, last: usize) -> &str {
    line.get(first - 1..last.min(line.len()))
        .unwrap_or("")
        .trim()
}

impl EopTable {
    /// Reads a finals2000A file (`-`: standard input).
    pub fn read(path: &Path) -> Result<EopTable, IngestError> {
        let text = crate::input::read_input_text(path, "an IERS finals2000A file")?;
        Self::parse(&crate::input::shown(path), &text)
    }

    /// Parses finals2000A text (`path` is used in messages).
    ///
    /// Every row is checked: its fields complete (a line may end only where a field ends,
    /// since the format's numbers are right-justified), its values within the physical
    /// bounds listed in the module docs, its MJD the day after the previous row's. The table ends at
    /// the first row whose polar motion and UT1-UTC are all blank (the far end of the
    /// predictions); a row with some of them only, or data after that end, is an error.
    pub fn parse(path: &Path, text: &str) -> Result<EopTable, IngestError> {
        let mut rows: Vec<EopRow> = Vec::new();
        let mut ended_at: Option<usize> = None;
        let body = text.strip_prefix('\u{feff}').unwrap_or(text);
        for (i, line) in body.lines().enumerate() {
            let line_no = i + 1;
            if line.trim().is_empty() {
                continue;
            }
            let at = |f: &Field| {
                Some(Column::Chars {
                    first: f.first,
                    last: f.last,
                    name: f.name.into(),
                })
            };
            let err = |kind, f: &Field, text: &str, expected: String| -> IngestError {
                InputError::new(kind, path, line_no, at(f), text, expected).into()
            };
            // A line cut inside a field would read a truncated number.
            let used = line.trim_end().len();
            if let Some(f) = FIELDS.iter().find(|f| {
                used >= f.first && used < f.last && !cols(line, f.first, f.last).is_empty()
            }) {
                return Err(err(
                    InputErrorKind::Truncated,
                    f,
                    cols(line, f.first, used),
                    format!(
                        "the whole field in columns {}-{} (the row is cut short)",
                        f.first, f.last
                    ),
                ));
            }
            let mut values = [None; 6];
            for (k, f) in FIELDS.iter().enumerate() {
                let t = cols(line, f.first, f.last);
                if t.is_empty() {
                    continue;
                }
                let v = match t.parse::<f64>() {
                    Ok(v) if v.is_finite() => v,
                    _ => {
                        return Err(err(
                            InputErrorKind::Malformed,
                            f,
                            t,
                            "a number in the finals2000A fixed-column format".into(),
                        ));
                    }
                };
                if v.abs() > f.bound {
                    return Err(err(
                        InputErrorKind::Malformed,
                        f,
                        t,
                        format!("|{}| <= {} {} ({})", f.name, f.bound, f.unit, f.why),
                    ));
                }
                values[k] = Some(v);
            }
            let mjd_field = &MJD_FIELD;
            let mjd_text = cols(line, mjd_field.first, mjd_field.last);
            let mjd = match mjd_text.parse::<f64>() {
                Ok(v) if v.is_finite() && v > 0.0 => v,
                _ => {
                    return Err(err(
                        InputErrorKind::Malformed,
                        mjd_field,
                        if mjd_text.is_empty() { line } else { mjd_text },
                        "an MJD in columns 8-15".into(),
                    ));
                }
            };
            let [xp, yp, dut1, lod_ms, dx, dy] = values;
            let required = [xp, yp, dut1];
            let present = required.iter().filter(|v| v.is_some()).count();
            if present == 0 {
                // The end of the predictions: only the date from here on.
                ended_at.get_or_insert(line_no);
                continue;
            }
            if let Some(end) = ended_at {
                return Err(err(
                    InputErrorKind::Malformed,
                    mjd_field,
                    mjd_text,
                    format!("no data after line {end}, where polar motion and UT1-UTC ended"),
                ));
            }
            if present < 3 {
                let k = required.iter().position(|v| v.is_none()).unwrap_or(0);
                let f = &FIELDS[k];
                return Err(err(
                    InputErrorKind::Truncated,
                    f,
                    "",
                    format!(
                        "{} in columns {}-{} (a row with some of PM-x, PM-y, UT1-UTC needs all three)",
                        f.name, f.first, f.last
                    ),
                ));
            }
            if let Some(prev) = rows.last()
                && (mjd - prev.mjd_utc - 1.0).abs() > 1e-6
            {
                return Err(err(
                    InputErrorKind::NonMonotonic,
                    mjd_field,
                    mjd_text,
                    format!("the day after MJD {:.2}", prev.mjd_utc),
                ));
            }
            let tai_utc = Epoch::from_mjd_utc(mjd).leap_seconds(true).unwrap_or(0.0);
            rows.push(EopRow {
                mjd_utc: mjd,
                xp_arcsec: xp.unwrap_or(0.0),
                yp_arcsec: yp.unwrap_or(0.0),
                ut1_minus_tai_s: dut1.unwrap_or(0.0) - tai_utc,
                lod_s: lod_ms.unwrap_or(0.0) * 1e-3,
                dx_mas: dx.unwrap_or(0.0),
                dy_mas: dy.unwrap_or(0.0),
            });
        }
        if rows.len() < 4 {
            return Err(InputError::new(
                InputErrorKind::Empty,
                path,
                0,
                None,
                format!("{} rows", rows.len()),
                "at least 4 daily rows of finals2000A data",
            )
            .into());
        }
        Ok(EopTable {
            rows,
            path: path.to_path_buf(),
            sha256: crate::output::sha256_hex(text.as_bytes()),
        })
    }

    /// First and last MJD (UTC) covered.
    pub fn span_mjd(&self) -> (f64, f64) {
        (self.rows[0].mjd_utc, self.rows[self.rows.len() - 1].mjd_utc)
    }

    /// Values at an epoch, or `None` outside the table (with one day of margin needed on each
    /// side for the 4-point interpolation).
    pub fn at(&self, epoch: Epoch) -> Option<EopValues> {
        let mjd = epoch.to_mjd_utc_days();
        let (first, last) = self.span_mjd();
        if mjd < first + 1.0 || mjd > last - 2.0 {
            return None;
        }
        let i = (mjd - first).floor() as usize;
        let i0 = i - 1;
        let r = &self.rows[i0..i0 + 4];
        let x = mjd - r[1].mjd_utc;
        // Lagrange weights on nodes -1, 0, 1, 2.
        let w = [
            -x * (x - 1.0) * (x - 2.0) / 6.0,
            (x + 1.0) * (x - 1.0) * (x - 2.0) / 2.0,
            -(x + 1.0) * x * (x - 2.0) / 2.0,
            (x + 1.0) * x * (x - 1.0) / 6.0,
        ];
        let interp =
            |f: fn(&EopRow) -> f64| r.iter().zip(&w).map(|(row, wk)| f(row) * wk).sum::<f64>();
        Some(EopValues {
            xp_rad: interp(|r| r.xp_arcsec) * ARCSEC_TO_RAD,
            yp_rad: interp(|r| r.yp_arcsec) * ARCSEC_TO_RAD,
            ut1_minus_tai_s: interp(|r| r.ut1_minus_tai_s),
            lod_s: interp(|r| r.lod_s),
            dx_rad: interp(|r| r.dx_mas) * 1e-3 * ARCSEC_TO_RAD,
            dy_rad: interp(|r| r.dy_mas) * 1e-3 * ARCSEC_TO_RAD,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_reproduces_nodes_and_cubics() {
        let rows: Vec<EopRow> = (0..10)
            .map(|k| {
                let d = k as f64;
                EopRow {
                    mjd_utc: 58000.0 + d,
                    xp_arcsec: 0.1 + 0.01 * d - 0.001 * d * d + 1e-4 * d * d * d,
                    yp_arcsec: 0.3,
                    ut1_minus_tai_s: -37.0 + 0.001 * d,
                    lod_s: 0.0,
                    dx_mas: 0.0,
                    dy_mas: 0.0,
                }
            })
            .collect();
        let t = EopTable {
            rows,
            path: "mem".into(),
            sha256: String::new(),
        };
        let e = Epoch::from_mjd_utc(58003.25);
        let v = t.at(e).unwrap();
        let d: f64 = 3.25;
        let xp = 0.1 + 0.01 * d - 0.001 * d * d + 1e-4 * d * d * d;
        // A cubic is reproduced exactly by 4-point Lagrange interpolation (to rounding).
        assert!((v.xp_rad / ARCSEC_TO_RAD - xp).abs() < 1e-12);
        assert!((v.ut1_minus_tai_s - (-37.0 + 0.001 * d)).abs() < 1e-9);
        assert!(t.at(Epoch::from_mjd_utc(58000.5)).is_none());
    }
}
