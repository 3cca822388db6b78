//! `kappa score`: a recovered hidden acceleration (`accel.csv` of `kappa analyze`, with the
//! `report.json` beside it) against the truth file of `kappa simulate --truth`, checked
//! against limits. Writes nothing; the score is the result (see [`crate::score`] for the
//! definitions).

use std::fmt;
use std::path::{Path, PathBuf};

use serde_json::json;

use crate::error::Error;
use crate::input::{self, InputError, InputErrorKind};
use crate::output::sha256_hex;
use crate::report::provenance::{InputRecord, Provenance};
use crate::score::{
    self, BurnSource, EstimatedBurns, Inputs, LimitCheck, Limits, Region, Score, TIME_MATCH,
};
use crate::simulate;

/// Settings of `score`.
#[derive(Debug, Clone)]
pub struct Settings {
    /// `accel.csv` of `kappa analyze` (`-`: standard input).
    pub accel: PathBuf,
    /// The truth file of `kappa simulate --truth` (`-`: standard input).
    pub truth: PathBuf,
    /// The report whose manoeuvres are the estimated burns. None: the `report.json` beside
    /// `accel` when there is one, else the runs of the `manoeuvre` column.
    pub report: Option<PathBuf>,
    pub limits: Limits,
    /// The command line, for the JSON's provenance.
    pub command_line: Vec<String>,
}

/// A score and where it came from.
#[derive(Debug, Clone)]
pub struct Scored {
    pub provenance: Provenance,
    pub accel: PathBuf,
    pub truth: PathBuf,
    /// The report read, if any.
    pub report: Option<PathBuf>,
    pub limits: Limits,
    pub score: Score,
}

/// The format name and version of the JSON `--json` prints.
pub const FORMAT: &str = "kappa-score";
pub const VERSION: u32 = 1;

impl Scored {
    /// The exit code of `kappa score`: 0 when every given limit holds, 1 when one fails (an
    /// input that cannot be scored is an error, 2).
    pub fn exit_code(&self) -> u8 {
        if self.score.pass { 0 } else { 1 }
    }

    /// The JSON object `--json` prints: provenance (`tool`, `command`, `command_line`,
    /// `inputs`), `format`, `version`, `report`, `settings`, then the [`Score`]'s keys.
    pub fn json(&self) -> serde_json::Value {
        let mut out = self.provenance.json();
        let head = json!({
            "format": FORMAT,
            "version": VERSION,
            "report": self.report.as_ref().map(|p| p.display().to_string()),
            "settings": {
                "limits": self.limits,
                "time_match_s": TIME_MATCH.abs,
            },
        });
        for v in [head, serde_json::to_value(&self.score).expect("plain data")] {
            if let serde_json::Value::Object(m) = v {
                out.extend(m);
            }
        }
        serde_json::Value::Object(out)
    }
}

fn read(path: &Path, expected: &str) -> Result<(String, String), Error> {
    let text = input::read_input_text(path, expected)?;
    let sha = sha256_hex(text.as_bytes());
    Ok((text, sha))
}

/// Reads the three files and scores the estimate.
pub fn run(s: &Settings) -> Result<Scored, Error> {
    s.limits.validate()?;
    if input::is_stdin(&s.accel) && input::is_stdin(&s.truth) {
        return Err(score::ScoreError::from(InputError::new(
            InputErrorKind::Unsupported,
            "<stdin>",
            0,
            None,
            "- for both ACCEL_CSV and TRUTH_CSV",
            "standard input for one of them at most",
        ))
        .into());
    }
    let (accel_text, accel_sha) = read(&s.accel, "an accel.csv written by `kappa analyze`")?;
    let (truth_text, truth_sha) =
        read(&s.truth, "a truth file written by `kappa simulate --truth`")?;
    let accel_path = input::shown(&s.accel);
    let truth_path = input::shown(&s.truth);
    let accel = score::read_accel(&accel_path, &accel_text).map_err(score::ScoreError::from)?;
    let truth = simulate::read_truth(&truth_path, &truth_text).map_err(score::ScoreError::from)?;
    let report = match &s.report {
        Some(r) => Some(r.clone()),
        None if !input::is_stdin(&s.accel) => {
            let beside = s
                .accel
                .parent()
                .unwrap_or(Path::new(""))
                .join("report.json");
            beside.is_file().then_some(beside)
        }
        None => None,
    };
    let mut provenance = Provenance::new("score", &s.command_line)
        .input(InputRecord::new(&accel_path, &accel_sha, "accel"))
        .input(InputRecord::new(&truth_path, &truth_sha, "truth"));
    let burns: EstimatedBurns = match &report {
        Some(r) => {
            let (text, sha) = read(r, "a report.json written by `kappa analyze`")?;
            let shown = input::shown(r);
            provenance = provenance.input(InputRecord::new(&shown, &sha, "report"));
            let burns = score::read_report_burns(&shown, &text).map_err(score::ScoreError::from)?;
            accel
                .check_report(&accel_path, &burns, &shown)
                .map_err(score::ScoreError::from)?;
            burns
        }
        None => score::burns_from_column(&accel.samples),
    };
    let result = score::score(
        &Inputs {
            accel_path: &accel_path,
            truth_path: &truth_path,
            estimate: &accel.samples,
            burns: &burns,
            truth: &truth,
        },
        &s.limits,
    )?;
    Ok(Scored {
        provenance,
        accel: accel_path,
        truth: truth_path,
        report: report.map(|r| input::shown(&r)),
        limits: s.limits.clone(),
        score: result,
    })
}

/// A number as a person reads it: plain between 1e-3 and 1e6 (six significant digits at
/// most, trailing zeros dropped), in exponent form outside.
fn general(x: f64) -> String {
    let a = x.abs();
    if a != 0.0 && !(1e-3..1e6).contains(&a) {
        return format!("{x:.4e}");
    }
    let digits = if a == 0.0 {
        0
    } else {
        (5 - a.log10().floor() as i32).max(0) as usize
    };
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn sci(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| format!("{v:.4e}"))
}

fn fixed(x: Option<f64>, digits: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.digits$}"))
}

fn signed(x: f64, sigma: Option<f64>) -> String {
    match sigma {
        Some(s) => format!("{x:+.3}±{s:.3}"),
        None => format!("{x:+.3}"),
    }
}

fn region_row(f: &mut fmt::Formatter<'_>, name: &str, r: Option<Region>) -> fmt::Result {
    match r {
        Some(r) => writeln!(
            f,
            "  {name:<22} {:>8}  {:<28} {}",
            r.samples,
            sci(r.rms_km_s2),
            fixed(r.rms_z, 3)
        ),
        None => writeln!(
            f,
            "  {name:<22} {:>8}  (the truth file lists no burns)",
            "-"
        ),
    }
}

fn limit_row(f: &mut fmt::Formatter<'_>, c: &LimitCheck) -> fmt::Result {
    writeln!(
        f,
        "  {}  {} {}: {} = {}",
        if c.pass { "ok  " } else { "FAIL" },
        c.flag,
        // The limit as given (shortest round-trip form).
        if (1e-3..1e6).contains(&c.limit.abs()) || c.limit == 0.0 {
            format!("{}", c.limit)
        } else {
            format!("{:e}", c.limit)
        },
        c.what,
        c.value.map_or("none".into(), general)
    )
}

impl fmt::Display for Scored {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = &self.score;
        let b = &s.burns;
        writeln!(
            f,
            "kappa score: {} against {}",
            self.accel.display(),
            self.truth.display()
        )?;
        let n = &s.samples;
        writeln!(
            f,
            "samples: {} matched by t (to 1e-6 s); {} only in the truth, {} only in the estimate; {} with a zero sigma, {} of them over-confident (an error where sigma = 0)",
            n.matched, n.truth_only, n.estimate_only, n.zero_sigma, n.overconfident
        )?;
        writeln!(
            f,
            "  {:<22} {:>8}  {:<28} rms(error/sigma)",
            "region", "samples", "RMS |a_est - a_true| km/s^2"
        )?;
        region_row(f, "whole arc", Some(s.regions.whole))?;
        region_row(f, "inside true burns", s.regions.inside)?;
        region_row(f, "outside true burns", s.regions.outside)?;
        region_row(f, "  inside, off the edges", s.regions.inside_clear)?;
        region_row(f, "  outside, off the edges", s.regions.outside_clear)?;
        region_row(
            f,
            &format!("within {} s of an edge", general(s.edge_window_s)),
            s.regions.edges,
        )?;
        match b.source {
            BurnSource::Report => writeln!(
                f,
                "estimated burns: {} from {}",
                b.estimated,
                self.report
                    .as_ref()
                    .map_or("report.json".into(), |p| p.display().to_string())
            )?,
            BurnSource::ManoeuvreColumn => writeln!(
                f,
                "estimated burns: {} from the manoeuvre column of {} (no report.json: edges at midpoints between samples, good to half the sample spacing{})",
                b.estimated,
                self.accel.display(),
                b.edge_resolution_s
                    .map(|h| format!(": {} s", general(h / 2.0)))
                    .unwrap_or_default()
            )?,
        }
        let Some(truth) = b.truth else {
            return writeln!(
                f,
                "true burns: not listed in {} (no `# burns:` line), so none found, missed or false",
                self.truth.display()
            )
            .and_then(|()| limits(f, s));
        };
        writeln!(
            f,
            "burns: {truth} true, {} estimated: {} found, {} missed, {} false",
            b.estimated, b.found, b.missed, b.false_burns
        )?;
        if !b.matches.is_empty() {
            writeln!(
                f,
                "  {:>4} {:>4}  {:>12} {:>16}  {:>12} {:>16}  {:>12} {:>12} {:>9}",
                "true",
                "est",
                "true start s",
                "start error s",
                "true stop s",
                "stop error s",
                "true dv km/s",
                "dv km/s",
                "dv err %"
            )?;
            for m in &b.matches {
                writeln!(
                    f,
                    "  {:>4} {:>4}  {:>12.3} {:>16}  {:>12.3} {:>16}  {:>12} {:>12} {:>9}{}",
                    m.truth,
                    m.estimate,
                    m.true_start_s,
                    signed(m.start_error_s, m.sigma_start_s),
                    m.true_stop_s,
                    signed(m.stop_error_s, m.sigma_stop_s),
                    sci(m.true_delta_v_km_s),
                    sci(m.delta_v_km_s),
                    m.delta_v_error_percent
                        .map_or("-".into(), |p| format!("{p:+.3}")),
                    match m.edges_within_tolerance {
                        Some(false) => "  edges outside the tolerance",
                        _ => "",
                    }
                )?;
            }
        }
        for &i in &b.missed_truth {
            let t = &b.truth_burns[i];
            writeln!(
                f,
                "  missed: true burn {i}, {} to {} s",
                general(t.start_s),
                general(t.stop_s)
            )?;
        }
        for &j in &b.false_estimates {
            let e = &b.estimated_burns[j];
            writeln!(
                f,
                "  false: estimated burn {j}, {} to {} s",
                general(e.start_s),
                general(e.stop_s)
            )?;
        }
        limits(f, s)
    }
}

fn limits(f: &mut fmt::Formatter<'_>, s: &Score) -> fmt::Result {
    if s.limits.is_empty() {
        return writeln!(f, "result: pass (no limits given)");
    }
    writeln!(f, "limits:")?;
    for c in &s.limits {
        limit_row(f, c)?;
    }
    if s.pass {
        writeln!(f, "result: pass ({} limits hold)", s.limits.len())
    } else {
        writeln!(f, "result: FAIL ({})", s.failed.join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::general;

    #[test]
    fn numbers_read_plainly_in_the_middle_and_in_exponent_form_outside() {
        assert_eq!(general(0.0), "0");
        assert_eq!(general(10.0), "10");
        assert_eq!(general(1.2575941), "1.25759");
        assert_eq!(general(15600.0), "15600");
        assert_eq!(general(-0.0481), "-0.0481");
        assert_eq!(general(1e-7), "1.0000e-7");
        assert_eq!(general(4.108061e-8), "4.1081e-8");
        assert_eq!(general(123.6708), "123.671");
    }
}
