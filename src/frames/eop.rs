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
//! UT1-UTC (the far end of the predictions). Values are interpolated with a 4-point Lagrange
//! polynomial; UT1 is interpolated as UT1-TAI, which has no leap-second steps.

use std::path::Path;

use hifitime::Epoch;

use crate::error::{Column, IngestError, InputError, InputErrorKind};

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
}

fn cols(line: &str, first: usize, last: usize) -> &str {
    line.get(first - 1..last.min(line.len()))
        .unwrap_or("")
        .trim()
}

impl EopTable {
    /// Reads a finals2000A file.
    pub fn read(path: &Path) -> Result<EopTable, IngestError> {
        let bytes = std::fs::read(path).map_err(|source| IngestError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &String::from_utf8_lossy(&bytes))
    }

    /// Parses finals2000A text (`path` is used in messages).
    pub fn parse(path: &Path, text: &str) -> Result<EopTable, IngestError> {
        let mut rows: Vec<EopRow> = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line_no = i + 1;
            if line.trim().is_empty() {
                continue;
            }
            let num = |first: usize,
                       last: usize,
                       name: &str,
                       required: bool|
             -> Result<Option<f64>, InputError> {
                let t = cols(line, first, last);
                if t.is_empty() {
                    if required {
                        return Ok(None);
                    }
                    return Ok(Some(0.0));
                }
                match t.parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(Some(v)),
                    _ => Err(InputError::new(
                        InputErrorKind::Malformed,
                        path,
                        line_no,
                        Some(Column::Chars {
                            first,
                            last,
                            name: name.into(),
                        }),
                        t,
                        "a number in the finals2000A fixed-column format",
                    )),
                }
            };
            let Some(mjd) = num(8, 15, "MJD", true)? else {
                return Err(InputError::new(
                    InputErrorKind::Malformed,
                    path,
                    line_no,
                    None,
                    line,
                    "an MJD in columns 8-15",
                )
                .into());
            };
            let (Some(xp), Some(yp), Some(dut1)) = (
                num(19, 27, "PM-x", true)?,
                num(38, 46, "PM-y", true)?,
                num(59, 68, "UT1-UTC", true)?,
            ) else {
                break;
            };
            let lod_ms = num(80, 86, "LOD", false)?.unwrap_or(0.0);
            let dx = num(98, 106, "dX", false)?.unwrap_or(0.0);
            let dy = num(117, 125, "dY", false)?.unwrap_or(0.0);
            if let Some(prev) = rows.last()
                && (mjd - prev.mjd_utc - 1.0).abs() > 1e-6
            {
                return Err(InputError::new(
                    InputErrorKind::NonMonotonic,
                    path,
                    line_no,
                    Some(Column::Chars {
                        first: 8,
                        last: 15,
                        name: "MJD".into(),
                    }),
                    cols(line, 8, 15),
                    format!("the day after MJD {:.2}", prev.mjd_utc),
                )
                .into());
            }
            let tai_utc = Epoch::from_mjd_utc(mjd).leap_seconds(true).unwrap_or(0.0);
            rows.push(EopRow {
                mjd_utc: mjd,
                xp_arcsec: xp,
                yp_arcsec: yp,
                ut1_minus_tai_s: dut1 - tai_utc,
                lod_s: lod_ms * 1e-3,
                dx_mas: dx,
                dy_mas: dy,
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
