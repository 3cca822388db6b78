//! The estimate's files read back: `accel.csv` (its `t`, `ax..az`, `sigma_ax..sigma_az`,
//! `manoeuvre` and `arc` columns; see `report::tables::write_accel`) and the `manoeuvres` of
//! `report.json` (`report::analysis::report_json`), or the burns that the `manoeuvre` column
//! marks when there is no report.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use crate::input::{Column, CsvTable, InputError, InputErrorKind};

const ACCEL_FILE: &str = "an accel.csv written by `kappa analyze`";

/// One sample of `accel.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimateSample {
    pub t_s: f64,
    /// The best estimate of the hidden acceleration and its 1-sigma, km/s^2.
    pub a: [f64; 3],
    pub sigma: [f64; 3],
    /// The manoeuvre active at the sample (index into the report's list).
    pub manoeuvre: Option<usize>,
    pub arc: usize,
    /// The 1-based line in the file.
    pub line: usize,
}

/// `accel.csv` read back.
#[derive(Debug, Clone, PartialEq)]
pub struct Accel {
    pub samples: Vec<EstimateSample>,
    /// The 0-based field of the `manoeuvre` column, when there is one.
    pub manoeuvre_column: Option<usize>,
}

/// Reads `accel.csv` (`path` names it in messages). Required columns: `t`, `ax`, `ay`, `az`,
/// `sigma_ax`, `sigma_ay`, `sigma_az` (finite; sigmas >= 0); optional: `manoeuvre` (an index
/// or empty), `arc` (an index; 0 without the column). Other columns are not read.
pub fn read_accel(path: &Path, text: &str) -> Result<Accel, InputError> {
    let table = CsvTable::new(path, text, ACCEL_FILE)?;
    let mut cols = [0usize; 7];
    for (c, name) in cols
        .iter_mut()
        .zip(["t", "ax", "ay", "az", "sigma_ax", "sigma_ay", "sigma_az"])
    {
        *c = table.require(name, ACCEL_FILE)?;
    }
    let manoeuvre = table.column("manoeuvre");
    let arc = table.column("arc");
    let index =
        |r: &crate::input::Row, k: usize, what: &str| -> Result<Option<usize>, InputError> {
            let f = r.text(k);
            if f.is_empty() {
                return Ok(None);
            }
            f.parse::<usize>().map(Some).map_err(|_| {
                r.error(
                    k,
                    InputErrorKind::Malformed,
                    format!("{what} (an integer >= 0)"),
                )
            })
        };
    let mut samples = Vec::new();
    table.for_each_row(|r| -> Result<(), InputError> {
        let mut v = [0.0; 7];
        for (x, &c) in v.iter_mut().zip(&cols) {
            *x = r.number(c)?;
        }
        for k in 4..7 {
            if v[k] < 0.0 {
                return Err(r.error(cols[k], InputErrorKind::Malformed, "a 1-sigma >= 0"));
            }
        }
        samples.push(EstimateSample {
            t_s: v[0],
            a: [v[1], v[2], v[3]],
            sigma: [v[4], v[5], v[6]],
            manoeuvre: match manoeuvre {
                Some(k) => index(r, k, "a manoeuvre index, or empty outside manoeuvres")?,
                None => None,
            },
            arc: match arc {
                Some(k) => index(r, k, "an arc index")?.unwrap_or(0),
                None => 0,
            },
            line: r.line(),
        });
        Ok(())
    })?;
    Ok(Accel {
        samples,
        manoeuvre_column: manoeuvre,
    })
}

/// Where the estimated burns come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BurnSource {
    /// The `manoeuvres` of `report.json`: the analysis' own edges and delta-V.
    Report,
    /// The runs of `accel.csv`'s `manoeuvre` column (edges to half a sample).
    ManoeuvreColumn,
}

/// One estimated burn.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EstimatedBurn {
    pub start_s: f64,
    pub stop_s: f64,
    /// km/s.
    pub delta_v_km_s: Option<f64>,
    /// The 1-sigma the analysis gives (report.json only).
    pub sigma_start_s: Option<f64>,
    pub sigma_stop_s: Option<f64>,
    pub sigma_delta_v_km_s: Option<f64>,
    pub arc: Option<usize>,
}

/// The estimated burns and where they come from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EstimatedBurns {
    pub source: BurnSource,
    /// From the manoeuvre column: the median sample spacing, s (edges are good to half of
    /// it).
    pub edge_resolution_s: Option<f64>,
    pub burns: Vec<EstimatedBurn>,
}

const REPORT_FILE: &str = "a report.json written by `kappa analyze`, with its `manoeuvres` list";

/// Reads the `manoeuvres` of a `report.json` (`path` names it in messages): `start_s`,
/// `stop_s` (required, finite, stop >= start), `delta_v_km_s`, `sigma_start_s`,
/// `sigma_stop_s`, `sigma_delta_v_km_s`, `arc` (optional).
pub fn read_report_burns(path: &Path, text: &str) -> Result<EstimatedBurns, InputError> {
    let json: serde_json::Value = serde_json::from_str(text).map_err(|e| {
        let line = text.lines().nth(e.line().saturating_sub(1)).unwrap_or("");
        InputError::new(
            InputErrorKind::Malformed,
            path,
            e.line(),
            Some(Column::At {
                // serde_json says column 0 at the end of the text.
                column: e.column().max(1),
                name: "JSON".into(),
            }),
            line.trim(),
            format!("{REPORT_FILE} ({e})"),
        )
    })?;
    let bad = |found: String, expected: &str| {
        InputError::new(
            InputErrorKind::Malformed,
            path,
            0,
            None,
            found,
            format!("{expected} ({REPORT_FILE})"),
        )
    };
    let Some(list) = json.get("manoeuvres").and_then(|m| m.as_array()) else {
        return Err(InputError::new(
            InputErrorKind::MissingColumn,
            path,
            0,
            None,
            "no `manoeuvres` list",
            REPORT_FILE,
        ));
    };
    let mut burns = Vec::with_capacity(list.len());
    for (k, m) in list.iter().enumerate() {
        let number = |key: &str, required: bool| -> Result<Option<f64>, InputError> {
            match m.get(key) {
                None | Some(serde_json::Value::Null) if !required => Ok(None),
                Some(v) if v.as_f64().is_some_and(f64::is_finite) => Ok(v.as_f64()),
                other => Err(bad(
                    format!(
                        "manoeuvres[{k}].{key} = {}",
                        other.map_or("(absent)".to_string(), |v| v.to_string())
                    ),
                    "a finite number",
                )),
            }
        };
        let start_s = number("start_s", true)?.expect("required");
        let stop_s = number("stop_s", true)?.expect("required");
        if stop_s < start_s {
            return Err(bad(
                format!("manoeuvres[{k}]: start_s = {start_s}, stop_s = {stop_s}"),
                "stop_s >= start_s",
            ));
        }
        burns.push(EstimatedBurn {
            start_s,
            stop_s,
            delta_v_km_s: number("delta_v_km_s", false)?,
            sigma_start_s: number("sigma_start_s", false)?,
            sigma_stop_s: number("sigma_stop_s", false)?,
            sigma_delta_v_km_s: number("sigma_delta_v_km_s", false)?,
            arc: m.get("arc").and_then(|a| a.as_u64()).map(|a| a as usize),
        });
    }
    Ok(EstimatedBurns {
        source: BurnSource::Report,
        edge_resolution_s: None,
        burns,
    })
}

impl Accel {
    /// Checks that a report's burns can be the ones `accel.csv` marks: every index of the
    /// `manoeuvre` column names one of them (`accel_path` and `report` for the message).
    pub fn check_report(
        &self,
        accel_path: &Path,
        burns: &EstimatedBurns,
        report: &Path,
    ) -> Result<(), InputError> {
        let n = burns.burns.len();
        match (
            self.samples
                .iter()
                .find(|s| s.manoeuvre.is_some_and(|m| m >= n)),
            self.manoeuvre_column,
        ) {
            (Some(s), Some(col)) => Err(InputError::new(
                InputErrorKind::Malformed,
                accel_path,
                s.line,
                Some(Column::Field {
                    number: col + 1,
                    name: "manoeuvre".into(),
                }),
                s.manoeuvre.map(|m| m.to_string()).unwrap_or_default(),
                format!(
                    "a manoeuvre index below {n}, the number of manoeuvres in {} (is that report of another run? name the right one with --report)",
                    report.display()
                ),
            )),
            _ => Ok(()),
        }
    }
}

/// The median spacing of consecutive samples (in `t` order) of one arc, s.
fn median_step(sorted: &[&EstimateSample]) -> Option<f64> {
    let mut steps: Vec<f64> = sorted
        .windows(2)
        .filter(|w| w[0].arc == w[1].arc)
        .map(|w| w[1].t_s - w[0].t_s)
        .collect();
    if steps.is_empty() {
        return None;
    }
    steps.sort_by(f64::total_cmp);
    Some(steps[steps.len() / 2])
}

/// The burns the `manoeuvre` column marks, one per index: edges at the midpoints between the
/// first (last) marked sample and the unmarked one before (after) it in the same arc, or at
/// the marked sample itself at an arc's end; delta-V the mean |a| over the marked samples
/// times the duration (as the analysis defines it). Good to half a sample spacing.
pub fn burns_from_column(samples: &[EstimateSample]) -> EstimatedBurns {
    let mut sorted: Vec<&EstimateSample> = samples.iter().collect();
    sorted.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    let mut runs: BTreeMap<usize, (usize, usize, f64, usize)> = BTreeMap::new();
    for (k, s) in sorted.iter().enumerate() {
        if let Some(m) = s.manoeuvre {
            let norm = (s.a[0] * s.a[0] + s.a[1] * s.a[1] + s.a[2] * s.a[2]).sqrt();
            let run = runs.entry(m).or_insert((k, k, 0.0, 0));
            run.1 = k;
            run.2 += norm;
            run.3 += 1;
        }
    }
    let burns = runs
        .values()
        .map(|&(first, last, sum, count)| {
            let (a, b) = (sorted[first], sorted[last]);
            let start_s = match first.checked_sub(1).map(|p| sorted[p]) {
                Some(p) if p.arc == a.arc => 0.5 * (p.t_s + a.t_s),
                _ => a.t_s,
            };
            let stop_s = match sorted.get(last + 1) {
                Some(n) if n.arc == b.arc => 0.5 * (b.t_s + n.t_s),
                _ => b.t_s,
            };
            EstimatedBurn {
                start_s,
                stop_s,
                delta_v_km_s: Some(sum / count as f64 * (stop_s - start_s)),
                sigma_start_s: None,
                sigma_stop_s: None,
                sigma_delta_v_km_s: None,
                arc: Some(a.arc),
            }
        })
        .collect();
    EstimatedBurns {
        source: BurnSource::ManoeuvreColumn,
        edge_resolution_s: median_step(&sorted),
        burns,
    }
}
