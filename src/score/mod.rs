//! Scoring a recovered hidden acceleration against the truth: `accel.csv` (and the
//! `report.json` beside it) of `kappa analyze` compared with the truth file of
//! `kappa simulate --truth`, for regression tests of users' pipelines.
//!
//! Definitions (every acceleration in km/s^2):
//!
//! - Samples are matched by `t` to [`TIME_MATCH`] (1e-6 s). Samples of one file without a
//!   partner in the other are counted (`truth_only`, `estimate_only`), not used.
//! - The error of a sample is e = a_est - a_true (3 components). The RMS of a region is
//!   sqrt(mean over its samples of |e|^2), the 3-D norm.
//! - rms(error/sigma) of a region is sqrt(mean over its samples and axes of (e_i/sigma_i)^2),
//!   sigma_i the estimate's own 1-sigma (`sigma_ax..sigma_az`): 1 for sigmas that are right,
//!   above 1 for over-confident ones. A component with sigma_i = 0 is left out of it: exact
//!   when e_i = 0 too, otherwise infinitely over-confident (counted as `overconfident`; any
//!   `max_rms_z` limit then fails).
//! - Regions: `whole` (every matched sample), `inside` true burns (t in [start, stop) of one,
//!   as the force models apply them), `outside` (the rest), `edges` (within the edge window of
//!   a true start or stop: `edge_tolerance_s` when given, else [`DEFAULT_EDGE_WINDOW_S`]).
//! - Burns: the truth file's (`simulate::read_truth`); the estimated ones from `report.json`
//!   or, without it, from the runs of `accel.csv`'s `manoeuvre` column ([`burns_from_column`],
//!   edges to half a sample). Estimated and true burns are paired by overlap, largest first,
//!   each at most once: pairs are `found`, true burns left over are `missed`, estimated ones
//!   `false`. Per pair: start and stop errors (estimate - truth, s) and the delta-V error
//!   (estimate - truth) / truth in percent.
//!
//! "Outside the limits" is a result ([`Score::pass`]), not an error; an error is an input that
//! cannot be scored ([`ScoreError`]).

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::input::{Column, InputError, InputErrorKind};
use crate::numeric::Tolerance;
use crate::simulate::{Truth, TruthBurn};

mod read;

pub use read::{
    BurnSource, EstimateSample, EstimatedBurn, EstimatedBurns, burns_from_column, read_accel,
    read_report_burns,
};

/// Samples of the two files are the same sample when their `t` agree to this (1e-6 s: the
/// writers print `t` to the nanosecond or as shortest round-trip decimals, so a real pair
/// agrees to ~1e-9 s and neighbours differ by a sample step).
pub const TIME_MATCH: Tolerance = Tolerance::new(1e-6, 0.0);

/// The edge window without an edge tolerance, s: samples this close to a true edge are the
/// `edges` region.
pub const DEFAULT_EDGE_WINDOW_S: f64 = 30.0;

/// Errors of scoring: inputs that cannot be scored, and limits outside their domain.
#[derive(Debug, thiserror::Error)]
pub enum ScoreError {
    /// A file that is not what it should be.
    #[error(transparent)]
    Input(Box<InputError>),
    /// The two files share no sample.
    #[error(
        "{} and {} have no sample in common (t matched to 1e-6 s): {estimate_samples} estimated samples over t = {estimate_span}, {truth_samples} true ones over t = {truth_span}",
        accel.display(),
        truth.display()
    )]
    NoCommonSamples {
        accel: PathBuf,
        truth: PathBuf,
        estimate_samples: usize,
        truth_samples: usize,
        estimate_span: String,
        truth_span: String,
    },
    /// A limit outside its domain.
    #[error("{quantity} is {value}; expected {expected}")]
    Setting {
        quantity: &'static str,
        value: f64,
        expected: &'static str,
    },
    /// A limit that needs the true burns, and a truth file without them.
    #[error(
        "{limit} needs the true burns, and {} lists none (no `# burns:` line: a truth file written before `kappa simulate --truth` wrote its burns; simulate it again)",
        truth.display()
    )]
    NoTruthBurns { limit: &'static str, truth: PathBuf },
    /// `--max-dv-error` and a true burn without its delta-V.
    #[error(
        "--max-dv-error needs every true burn's delta_v_km_s, and burn {index} of {} has none",
        truth.display()
    )]
    NoTrueDeltaV { index: usize, truth: PathBuf },
}

impl From<InputError> for ScoreError {
    fn from(e: InputError) -> Self {
        ScoreError::Input(Box::new(e))
    }
}

/// The limits a score is checked against; each is checked only when given.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Limits {
    /// Largest whole-arc RMS, km/s^2 (`--max-rms`).
    pub max_rms_km_s2: Option<f64>,
    /// Largest RMS inside true burns, km/s^2 (`--max-inside-rms`).
    pub max_inside_rms_km_s2: Option<f64>,
    /// Largest RMS outside true burns, km/s^2 (`--max-outside-rms`).
    pub max_outside_rms_km_s2: Option<f64>,
    /// Every true burn found with both edges within this, s (`--edge-tolerance-s`); also the
    /// edge window.
    pub edge_tolerance_s: Option<f64>,
    /// Every true burn found with its delta-V within this, percent (`--max-dv-error`).
    pub max_dv_error_percent: Option<f64>,
    /// Largest whole-arc rms(error/sigma), and no over-confident sample (`--max-rms-z`).
    pub max_rms_z: Option<f64>,
    /// Smallest whole-arc rms(error/sigma) (`--min-rms-z`: sigmas not too pessimistic).
    pub min_rms_z: Option<f64>,
    /// Most missed true burns (`--max-missed`).
    pub max_missed: Option<usize>,
    /// Most false burns (`--max-false`).
    pub max_false: Option<usize>,
}

impl Limits {
    /// Refuses a limit that is not finite or is negative, and a `min_rms_z` above
    /// `max_rms_z`.
    pub fn validate(&self) -> Result<(), ScoreError> {
        for (quantity, value) in [
            ("--max-rms (km/s^2)", self.max_rms_km_s2),
            ("--max-inside-rms (km/s^2)", self.max_inside_rms_km_s2),
            ("--max-outside-rms (km/s^2)", self.max_outside_rms_km_s2),
            ("--edge-tolerance-s (s)", self.edge_tolerance_s),
            ("--max-dv-error (%)", self.max_dv_error_percent),
            ("--max-rms-z", self.max_rms_z),
            ("--min-rms-z", self.min_rms_z),
        ] {
            if let Some(v) = value
                && !(v.is_finite() && v >= 0.0)
            {
                return Err(ScoreError::Setting {
                    quantity,
                    value: v,
                    expected: "a finite limit >= 0",
                });
            }
        }
        if let (Some(lo), Some(hi)) = (self.min_rms_z, self.max_rms_z)
            && lo > hi
        {
            return Err(ScoreError::Setting {
                quantity: "--min-rms-z",
                value: lo,
                expected: "at most --max-rms-z",
            });
        }
        Ok(())
    }

    /// The limits that need the true burns, by flag, when given.
    fn needing_burns(&self) -> Option<&'static str> {
        [
            (self.max_inside_rms_km_s2.is_some(), "--max-inside-rms"),
            (self.max_outside_rms_km_s2.is_some(), "--max-outside-rms"),
            (self.edge_tolerance_s.is_some(), "--edge-tolerance-s"),
            (self.max_dv_error_percent.is_some(), "--max-dv-error"),
            (self.max_missed.is_some(), "--max-missed"),
            (self.max_false.is_some(), "--max-false"),
        ]
        .into_iter()
        .find_map(|(given, flag)| given.then_some(flag))
    }
}

/// What is scored: the files' names (for messages) and their contents.
#[derive(Debug, Clone, Copy)]
pub struct Inputs<'a> {
    pub accel_path: &'a Path,
    pub truth_path: &'a Path,
    pub estimate: &'a [EstimateSample],
    pub burns: &'a EstimatedBurns,
    pub truth: &'a Truth,
}

/// How many samples went where.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct SampleCounts {
    /// Samples in both files (the ones scored).
    pub matched: usize,
    /// Truth samples without an estimate, and estimates without a truth sample.
    pub truth_only: usize,
    pub estimate_only: usize,
    /// Matched samples with a sigma of 0 on some axis, and those of them with an error on
    /// such an axis (infinitely over-confident).
    pub zero_sigma: usize,
    pub overconfident: usize,
}

/// The error statistics of a set of samples.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Region {
    pub samples: usize,
    /// sqrt(mean |a_est - a_true|^2), km/s^2; None without samples.
    pub rms_km_s2: Option<f64>,
    /// sqrt(mean (e_i / sigma_i)^2) over the components with sigma_i > 0; None without any.
    pub rms_z: Option<f64>,
    /// The number of components in `rms_z`.
    pub z_terms: usize,
}

#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    samples: usize,
    e2: f64,
    z2: f64,
    z_terms: usize,
}

impl Sums {
    fn add(&mut self, e2: f64, z2: f64, z_terms: usize) {
        self.samples += 1;
        self.e2 += e2;
        self.z2 += z2;
        self.z_terms += z_terms;
    }

    fn region(&self) -> Region {
        Region {
            samples: self.samples,
            rms_km_s2: (self.samples > 0).then(|| (self.e2 / self.samples as f64).sqrt()),
            rms_z: (self.z_terms > 0).then(|| (self.z2 / self.z_terms as f64).sqrt()),
            z_terms: self.z_terms,
        }
    }
}

/// The regions; those that need the true burns are None without them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Regions {
    pub whole: Region,
    pub inside: Option<Region>,
    pub outside: Option<Region>,
    pub edges: Option<Region>,
    /// `inside` and `outside` without the `edges` samples: where the truth is not ambiguous
    /// at the sample resolution (a sample on a true edge is on or off by a convention the
    /// data cannot resolve to better than the edge's sigma).
    pub inside_clear: Option<Region>,
    pub outside_clear: Option<Region>,
}

/// A true burn and the estimated one paired with it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BurnMatch {
    /// Indices into the true and the estimated burns.
    pub truth: usize,
    pub estimate: usize,
    /// The time both are on, s.
    pub overlap_s: f64,
    pub true_start_s: f64,
    pub true_stop_s: f64,
    pub start_s: f64,
    pub stop_s: f64,
    /// estimate - truth, s.
    pub start_error_s: f64,
    pub stop_error_s: f64,
    /// The estimate's own 1-sigma of its edges (report.json only).
    pub sigma_start_s: Option<f64>,
    pub sigma_stop_s: Option<f64>,
    pub true_delta_v_km_s: Option<f64>,
    pub delta_v_km_s: Option<f64>,
    /// 100 (estimate - truth) / truth; None when either is missing or the truth is 0.
    pub delta_v_error_percent: Option<f64>,
    /// Both edges within the edge tolerance (None without one).
    pub edges_within_tolerance: Option<bool>,
}

/// The burns compared.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BurnScore {
    /// Where the estimated burns came from.
    pub source: BurnSource,
    /// The resolution of the estimated edges when they come from the manoeuvre column (the
    /// median sample spacing; edges are midpoints between samples, to half of it), s.
    pub edge_resolution_s: Option<f64>,
    /// The number of true burns (None: the truth file does not list them).
    pub truth: Option<usize>,
    pub estimated: usize,
    pub found: usize,
    pub missed: usize,
    #[serde(rename = "false")]
    pub false_burns: usize,
    /// The pairs, in the order of the true burns.
    pub matches: Vec<BurnMatch>,
    /// Indices of the missed true burns and of the false estimated ones.
    pub missed_truth: Vec<usize>,
    pub false_estimates: Vec<usize>,
    pub truth_burns: Vec<TruthBurn>,
    pub estimated_burns: Vec<EstimatedBurn>,
}

/// One limit checked.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LimitCheck {
    /// The command-line flag.
    pub flag: &'static str,
    pub limit: f64,
    /// The value compared with it (None: nothing to compare, e.g. a region without samples).
    pub value: Option<f64>,
    pub pass: bool,
    /// What was compared, in words.
    pub what: String,
}

/// The score of an estimate against the truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Score {
    /// Every given limit holds.
    pub pass: bool,
    /// The flags of the limits that failed.
    pub failed: Vec<&'static str>,
    pub samples: SampleCounts,
    /// The half-width of the `edges` region, s.
    pub edge_window_s: f64,
    pub regions: Regions,
    pub burns: BurnScore,
    pub limits: Vec<LimitCheck>,
}

/// The order of samples by `t`, after checking that no two are the same sample.
fn sorted_by_t(
    t: impl Fn(usize) -> f64,
    line: impl Fn(usize) -> usize,
    n: usize,
    path: &Path,
) -> Result<Vec<usize>, InputError> {
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| t(a).total_cmp(&t(b)));
    for w in order.windows(2) {
        if TIME_MATCH.admits(t(w[0]), t(w[1])) {
            let (first, second) = if line(w[0]) < line(w[1]) {
                (w[0], w[1])
            } else {
                (w[1], w[0])
            };
            return Err(InputError::new(
                InputErrorKind::DuplicateEpoch,
                path,
                line(second),
                Some(Column::Field {
                    number: 1,
                    name: "t".into(),
                }),
                t(second).to_string(),
                format!(
                    "a t that differs by more than 1e-6 s from every other (line {} has t = {})",
                    line(first),
                    t(first)
                ),
            ));
        }
    }
    Ok(order)
}

fn span(t: impl Iterator<Item = f64>) -> String {
    let (lo, hi) = t.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    });
    if lo <= hi {
        format!("[{lo}, {hi}] s")
    } else {
        "(none)".into()
    }
}

/// Pairs estimated and true burns by overlap, largest first, each at most once.
fn pair_burns(truth: &[TruthBurn], est: &[EstimatedBurn]) -> Vec<(usize, usize, f64)> {
    let mut pairs = Vec::new();
    for (i, t) in truth.iter().enumerate() {
        for (j, e) in est.iter().enumerate() {
            let overlap = t.stop_s.min(e.stop_s) - t.start_s.max(e.start_s);
            if overlap > 0.0 {
                pairs.push((i, j, overlap));
            }
        }
    }
    pairs.sort_by(|a, b| b.2.total_cmp(&a.2).then(a.0.cmp(&b.0)).then(a.1.cmp(&b.1)));
    let (mut used_t, mut used_e) = (vec![false; truth.len()], vec![false; est.len()]);
    let mut out = Vec::new();
    for (i, j, o) in pairs {
        if !used_t[i] && !used_e[j] {
            used_t[i] = true;
            used_e[j] = true;
            out.push((i, j, o));
        }
    }
    out.sort_by_key(|p| p.0);
    out
}

fn burn_score(
    truth: Option<&[TruthBurn]>,
    est: &EstimatedBurns,
    tolerance_s: Option<f64>,
) -> BurnScore {
    let truth_burns = truth.unwrap_or(&[]);
    let pairs = pair_burns(truth_burns, &est.burns);
    let matches: Vec<BurnMatch> = pairs
        .iter()
        .map(|&(i, j, overlap_s)| {
            let (t, e) = (&truth_burns[i], &est.burns[j]);
            let (start_error_s, stop_error_s) = (e.start_s - t.start_s, e.stop_s - t.stop_s);
            let delta_v_error_percent = match (e.delta_v_km_s, t.delta_v_km_s) {
                (Some(dv), Some(tv)) if tv != 0.0 => Some(100.0 * (dv - tv) / tv),
                _ => None,
            };
            BurnMatch {
                truth: i,
                estimate: j,
                overlap_s,
                true_start_s: t.start_s,
                true_stop_s: t.stop_s,
                start_s: e.start_s,
                stop_s: e.stop_s,
                start_error_s,
                stop_error_s,
                sigma_start_s: e.sigma_start_s,
                sigma_stop_s: e.sigma_stop_s,
                true_delta_v_km_s: t.delta_v_km_s,
                delta_v_km_s: e.delta_v_km_s,
                delta_v_error_percent,
                edges_within_tolerance: tolerance_s
                    .map(|tol| start_error_s.abs() <= tol && stop_error_s.abs() <= tol),
            }
        })
        .collect();
    let missed_truth: Vec<usize> = (0..truth_burns.len())
        .filter(|i| !pairs.iter().any(|p| p.0 == *i))
        .collect();
    let false_estimates: Vec<usize> = if truth.is_some() {
        (0..est.burns.len())
            .filter(|j| !pairs.iter().any(|p| p.1 == *j))
            .collect()
    } else {
        Vec::new()
    };
    BurnScore {
        source: est.source,
        edge_resolution_s: est.edge_resolution_s,
        truth: truth.map(<[TruthBurn]>::len),
        estimated: est.burns.len(),
        found: matches.len(),
        missed: missed_truth.len(),
        false_burns: false_estimates.len(),
        matches,
        missed_truth,
        false_estimates,
        truth_burns: truth_burns.to_vec(),
        estimated_burns: est.burns.clone(),
    }
}

/// Scores an estimate against the truth and checks the limits (validated first).
pub fn score(input: &Inputs, limits: &Limits) -> Result<Score, ScoreError> {
    limits.validate()?;
    let (est, truth) = (input.estimate, input.truth);
    let truth_burns = truth.burns.as_deref();
    if truth_burns.is_none()
        && let Some(limit) = limits.needing_burns()
    {
        return Err(ScoreError::NoTruthBurns {
            limit,
            truth: input.truth_path.to_path_buf(),
        });
    }
    if limits.max_dv_error_percent.is_some()
        && let Some(index) = truth_burns
            .unwrap_or(&[])
            .iter()
            .position(|b| b.delta_v_km_s.is_none())
    {
        return Err(ScoreError::NoTrueDeltaV {
            index,
            truth: input.truth_path.to_path_buf(),
        });
    }
    let oe = sorted_by_t(|k| est[k].t_s, |k| est[k].line, est.len(), input.accel_path)?;
    let ot = sorted_by_t(
        |k| truth.samples[k].t_s,
        |k| truth.samples[k].line,
        truth.samples.len(),
        input.truth_path,
    )?;
    // The pairs, by a merge of the two orders.
    let mut pairs = Vec::new();
    let (mut i, mut j) = (0, 0);
    while i < oe.len() && j < ot.len() {
        let (te, tt) = (est[oe[i]].t_s, truth.samples[ot[j]].t_s);
        if TIME_MATCH.admits(tt, te) {
            pairs.push((oe[i], ot[j]));
            i += 1;
            j += 1;
        } else if te < tt {
            i += 1;
        } else {
            j += 1;
        }
    }
    if pairs.is_empty() {
        return Err(ScoreError::NoCommonSamples {
            accel: input.accel_path.to_path_buf(),
            truth: input.truth_path.to_path_buf(),
            estimate_samples: est.len(),
            truth_samples: truth.samples.len(),
            estimate_span: span(est.iter().map(|s| s.t_s)),
            truth_span: span(truth.samples.iter().map(|s| s.t_s)),
        });
    }
    let edge_window_s = limits.edge_tolerance_s.unwrap_or(DEFAULT_EDGE_WINDOW_S);
    let mut counts = SampleCounts {
        matched: pairs.len(),
        truth_only: truth.samples.len() - pairs.len(),
        estimate_only: est.len() - pairs.len(),
        ..SampleCounts::default()
    };
    let (mut whole, mut inside, mut outside, mut edges) = (
        Sums::default(),
        Sums::default(),
        Sums::default(),
        Sums::default(),
    );
    let (mut inside_clear, mut outside_clear) = (Sums::default(), Sums::default());
    for &(k, m) in &pairs {
        let (s, t) = (&est[k], &truth.samples[m]);
        let mut e2 = 0.0;
        let mut z2 = 0.0;
        let mut terms = 0;
        let (mut zero, mut over) = (false, false);
        for c in 0..3 {
            let e = s.a[c] - t.a[c];
            e2 += e * e;
            if s.sigma[c] > 0.0 {
                z2 += (e / s.sigma[c]).powi(2);
                terms += 1;
            } else {
                zero = true;
                over |= e != 0.0;
            }
        }
        counts.zero_sigma += usize::from(zero);
        counts.overconfident += usize::from(over);
        Sums::add(&mut whole, e2, z2, terms);
        if let Some(burns) = truth_burns {
            let t_s = t.t_s;
            let within = burns.iter().any(|b| t_s >= b.start_s && t_s < b.stop_s);
            if within {
                Sums::add(&mut inside, e2, z2, terms);
            } else {
                Sums::add(&mut outside, e2, z2, terms);
            }
            if burns.iter().any(|b| {
                (t_s - b.start_s).abs() <= edge_window_s || (t_s - b.stop_s).abs() <= edge_window_s
            }) {
                Sums::add(&mut edges, e2, z2, terms);
            } else if within {
                Sums::add(&mut inside_clear, e2, z2, terms);
            } else {
                Sums::add(&mut outside_clear, e2, z2, terms);
            }
        }
    }
    let known = truth_burns.is_some();
    let regions = Regions {
        whole: whole.region(),
        inside: known.then(|| inside.region()),
        outside: known.then(|| outside.region()),
        edges: known.then(|| edges.region()),
        inside_clear: known.then(|| inside_clear.region()),
        outside_clear: known.then(|| outside_clear.region()),
    };
    let burns = burn_score(truth_burns, input.burns, limits.edge_tolerance_s);
    let checks = check_limits(limits, &regions, &counts, &burns);
    let failed: Vec<&'static str> = checks.iter().filter(|c| !c.pass).map(|c| c.flag).collect();
    Ok(Score {
        pass: failed.is_empty(),
        failed,
        samples: counts,
        edge_window_s,
        regions,
        burns,
        limits: checks,
    })
}

fn check_limits(
    limits: &Limits,
    regions: &Regions,
    counts: &SampleCounts,
    burns: &BurnScore,
) -> Vec<LimitCheck> {
    let mut out = Vec::new();
    // A region without samples passes its limit: there is nothing to exceed it.
    let mut rms = |flag, limit: Option<f64>, region: Option<Region>, name: &str| {
        if let Some(limit) = limit {
            let value = region.and_then(|r| r.rms_km_s2);
            out.push(LimitCheck {
                flag,
                limit,
                value,
                pass: value.is_none_or(|v| v <= limit),
                what: format!("{name} RMS |a_est - a_true|, km/s^2"),
            });
        }
    };
    rms(
        "--max-rms",
        limits.max_rms_km_s2,
        Some(regions.whole),
        "whole-arc",
    );
    rms(
        "--max-inside-rms",
        limits.max_inside_rms_km_s2,
        regions.inside,
        "inside-burn",
    );
    rms(
        "--max-outside-rms",
        limits.max_outside_rms_km_s2,
        regions.outside,
        "outside-burn",
    );
    if let Some(tol) = limits.edge_tolerance_s {
        let worst = burns
            .matches
            .iter()
            .map(|m| m.start_error_s.abs().max(m.stop_error_s.abs()))
            .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))));
        out.push(LimitCheck {
            flag: "--edge-tolerance-s",
            limit: tol,
            value: worst,
            pass: burns.missed == 0 && worst.is_none_or(|w| w <= tol),
            what: format!(
                "largest |edge error| of the found burns, s ({} missed)",
                burns.missed
            ),
        });
    }
    if let Some(limit) = limits.max_dv_error_percent {
        let worst = burns
            .matches
            .iter()
            .map(|m| m.delta_v_error_percent.map_or(f64::INFINITY, f64::abs))
            .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))));
        out.push(LimitCheck {
            flag: "--max-dv-error",
            limit,
            value: worst.filter(|w| w.is_finite()),
            pass: burns.missed == 0 && worst.is_none_or(|w| w <= limit),
            what: format!(
                "largest |delta-V error| of the found burns, % ({} missed{})",
                burns.missed,
                if worst == Some(f64::INFINITY) {
                    ", and an estimate without a delta-V"
                } else {
                    ""
                }
            ),
        });
    }
    let z = regions.whole.rms_z;
    if let Some(limit) = limits.max_rms_z {
        out.push(LimitCheck {
            flag: "--max-rms-z",
            limit,
            value: z,
            pass: counts.overconfident == 0 && z.is_none_or(|z| z <= limit),
            what: format!(
                "whole-arc rms(error/sigma) ({} over-confident samples: sigma 0, error not)",
                counts.overconfident
            ),
        });
    }
    if let Some(limit) = limits.min_rms_z {
        out.push(LimitCheck {
            flag: "--min-rms-z",
            limit,
            value: z,
            pass: z.is_none_or(|z| z >= limit),
            what: "whole-arc rms(error/sigma)".into(),
        });
    }
    for (flag, limit, value, what) in [
        (
            "--max-missed",
            limits.max_missed,
            burns.missed,
            "missed true burns",
        ),
        (
            "--max-false",
            limits.max_false,
            burns.false_burns,
            "false burns",
        ),
    ] {
        if let Some(limit) = limit {
            out.push(LimitCheck {
                flag,
                limit: limit as f64,
                value: Some(value as f64),
                pass: value <= limit,
                what: what.into(),
            });
        }
    }
    out
}

#[cfg(test)]
mod tests;
