//! Hidden-acceleration recovery, manoeuvre detection and attribution (THEORY section 8):
//! what `kappa analyze` computes.
//!
//! [`analyze_arc`] on one inertial, Earth-centred arc:
//! 1. the raw estimate: reference-orbit smoothing against the known model (segments of at
//!    least 6 h and one period), h = a - a_model(r) per sample with its sigma;
//! 2. detection ([`detect`]) of candidate intervals on h;
//! 3. confirmation: the candidates as finite burns with held edges in the batch
//!    ([`batch`]), kept by a Wald test at the false-alarm level;
//! 4. edges: each group of burns refitted with free edges on a window of one orbital period
//!    either side, then the whole arc with the edges held there;
//! 5. the remainder (smoothing about the batch orbit) searched again, up to `max_passes`;
//! 6. attribution ([`attribute`]) of what is left by forward selection of force models;
//! 7. the best estimate per sample (the burn inside burns, elsewhere the retained models
//!    plus the smoothed remainder), the curvature history and the fundamental-equation split
//!    of the raw estimate into its normal (curvature) and tangential (speed-rate) parts.

pub mod batch;

pub mod attribute;
pub mod detect;
pub mod generic;
pub mod model;

pub use generic::analyze_generic;

use hifitime::Epoch;
use nalgebra::{Matrix3, Vector3, Vector6};
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF, Normal};

use crate::curvature::{self, CurvatureHistory};
use crate::dynamics::local::{LocalFrame, rtn};
use crate::dynamics::{Dynamics, MU_EARTH, StateContext, kepler};
use crate::ephemeris::{Ephemeris, time};
use crate::fit::reference::{self, Reference, ReferenceSettings};
use crate::fit::{Derivatives, FitError, FitSettings, NoiseEstimate, SmoothTrajectory};
use crate::fundamental::{Tolerance, solve_body};
use batch::{BatchSettings, BatchSolution, Burn, Empirical, Segment};
use detect::{DetectSettings, Detection};

/// Settings of an analysis. Every field is written into the report.
#[derive(Debug, Clone, Serialize)]
pub struct AnalyzeSettings {
    /// The smoothing fit of the residuals.
    pub fit: FitSettings,
    /// The reference-orbit smoothing (window cap, segments of the evidence fit).
    pub reference: ReferenceSettings,
    pub detect: DetectSettings,
    pub batch: BatchSettings,
    /// Length of the batch segments, s (each has its own initial state). Default: the arc
    /// up to max(6 h, 3 orbital periods), then equal segments no longer than that.
    pub segment_s: Option<f64>,
    /// Frame of the finite-burn accelerations. Default RTN.
    pub burn_frame: LocalFrame,
    /// Detection and confirmation passes at most. Default 3.
    pub max_passes: usize,
    /// Candidate force models for attribution. Default: every [`Empirical`] model; drag only
    /// when the arc comes below 1500 km altitude.
    pub candidates: Vec<Empirical>,
    /// Significance level at which a candidate force is retained. Default 1e-3.
    pub attribution_level: f64,
    /// Force models whose parameters are always estimated (`srp` or `drag` named in the
    /// model). Default none.
    pub forced: Vec<Empirical>,
}

impl Default for AnalyzeSettings {
    fn default() -> Self {
        AnalyzeSettings {
            fit: FitSettings {
                target_acceleration: false,
                ..FitSettings::default()
            },
            reference: ReferenceSettings::default(),
            detect: DetectSettings::default(),
            batch: BatchSettings::default(),
            segment_s: None,
            burn_frame: LocalFrame::Rtn,
            max_passes: 3,
            candidates: Empirical::ALL.to_vec(),
            attribution_level: 1e-3,
            forced: Vec::new(),
        }
    }
}

impl AnalyzeSettings {
    /// The defaults of generic mode ([`analyze_generic`]): as [`Default`], with the smoothing
    /// weight chosen for the acceleration, since the raw estimate is the result there.
    pub fn generic() -> Self {
        let mut s = AnalyzeSettings::default();
        s.fit.target_acceleration = true;
        s
    }
}

/// Errors of the inverse stage.
#[derive(Debug, thiserror::Error)]
pub enum InverseError {
    #[error("{object}: integration of the batch orbit failed before t = {t_s} s: {reason}")]
    Integration {
        object: String,
        t_s: f64,
        reason: String,
    },
    #[error("{object}: {quantity} is singular")]
    Singular { object: String, quantity: String },
    #[error("{object}: {observations} observations cannot determine {parameters} batch parameters")]
    TooFewSamples {
        object: String,
        observations: usize,
        parameters: usize,
    },
    #[error(
        "{object}: the batch fit did not converge in {iterations} iterations (RMS position residual {rms_km:.3e} km; last corrections: position {position_km:.3e} km, edge {edge_s:.3e} s)"
    )]
    NotConverged {
        object: String,
        iterations: usize,
        rms_km: f64,
        position_km: f64,
        edge_s: f64,
    },
    #[error("{object}: {what}")]
    Input { object: String, what: String },
    #[error(transparent)]
    Fit(#[from] FitError),
}

/// A manoeuvre: a finite burn fitted jointly with the orbit.
#[derive(Debug, Clone, Serialize)]
pub struct Manoeuvre {
    /// Edges in the time base of `accel.csv`'s `t`, s.
    pub start_s: f64,
    pub stop_s: f64,
    pub start_epoch: String,
    pub stop_epoch: String,
    pub duration_s: f64,
    /// |a|, km/s^2.
    pub mean_accel_km_s2: f64,
    /// Unit vector of the acceleration in RTN.
    pub direction_rtn: [f64; 3],
    /// Acceleration in RTN, km/s^2, and its 1-sigma.
    pub accel_rtn_km_s2: [f64; 3],
    pub sigma_accel_rtn_km_s2: [f64; 3],
    /// |a| times the duration, km/s.
    pub delta_v_km_s: f64,
    pub sigma_start_s: f64,
    pub sigma_stop_s: f64,
    pub sigma_duration_s: f64,
    pub sigma_mean_accel_km_s2: f64,
    /// 1-sigma of the direction (angle), deg.
    pub sigma_direction_deg: f64,
    pub sigma_delta_v_km_s: f64,
    /// Wald statistic a^T C^-1 a / c^2 (3 degrees of freedom; c^2 the detector's scale, the
    /// factor by which the scatter of the raw estimate exceeds its formal sigma) and the
    /// p-value corrected for the number of independent places the detector looked
    /// (Bonferroni).
    pub wald_statistic: f64,
    pub p_value: f64,
    /// The p-value as a two-sided Gaussian significance, sigmas.
    pub significance_sigma: f64,
    /// Whether each edge was estimated (false: it lies at a segment end and was held).
    pub start_estimated: bool,
    pub stop_estimated: bool,
    /// Whether the local fit of the edges converged; false when its 50 iterations ran out
    /// (a burn ending in a sampling gap trades its edge against its acceleration) and its
    /// last iterate stands, or when it failed and the detector's guesses stand.
    pub edges_converged: bool,
}

/// One sample of the recovered hidden acceleration.
#[derive(Debug, Clone)]
pub struct AccelSample {
    pub t_s: f64,
    pub epoch: Epoch,
    /// Best estimate (inertial axes of the input), km/s^2, its 1-sigma and its RTN components.
    pub a: Vector3<f64>,
    pub sigma: Vector3<f64>,
    pub rtn: Vector3<f64>,
    pub sigma_rtn: Vector3<f64>,
    /// The raw per-sample estimate (reference-orbit smoothing against the known model only).
    pub raw: Vector3<f64>,
    pub raw_sigma: Vector3<f64>,
    pub raw_rtn: Vector3<f64>,
    /// The fundamental-equation split of the raw estimate: the part in the normal plane
    /// implied by the observed curvature and the tangential part implied by the observed
    /// speed rate; None where the curvature or the tangent is undefined.
    pub normal_part: Option<Vector3<f64>>,
    pub tangential_part: Option<f64>,
    /// `s`: speed ~ 0, `b`: straight flight (from the curvature history); `w` (generic
    /// mode): outside a manoeuvre but within 3 smoothing windows of it, where the smoothed
    /// estimate still carries the burn's blur.
    pub flags: String,
    /// The manoeuvre (index into `manoeuvres`) active at this sample.
    pub manoeuvre: Option<usize>,
}

/// Summary of what is left.
#[derive(Debug, Clone, Serialize)]
pub struct ResidualSummary {
    /// RMS of the batch fit's position residual per coordinate, km (generic mode: of the
    /// smoothing fit's).
    pub position_rms_km: f64,
    /// A-posteriori sigma of unit weight of the batch, km (generic mode: the smoothing fit's
    /// residual sigma).
    pub sigma_post_km: f64,
    /// Reference-orbit mode only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub batch_iterations: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub batch_parameters: Option<usize>,
    pub observations: usize,
    /// Outside manoeuvres: RMS and mean of the best-estimate hidden acceleration, RTN km/s^2,
    /// and rms(a / sigma) per axis.
    pub accel_rms_rtn_km_s2: [f64; 3],
    pub accel_mean_rtn_km_s2: [f64; 3],
    pub accel_rms_over_sigma_rtn: [f64; 3],
}

/// How the raw estimate and the manoeuvres are obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Smoothing about a fitted orbit of the known model, burns fitted in a batch with the
    /// orbit ([`analyze_arc`]).
    ReferenceOrbit,
    /// The generic smoothing fit alone, burns estimated from the series, O(N)
    /// ([`analyze_generic`]).
    Generic,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::ReferenceOrbit => "reference-orbit",
            Mode::Generic => "generic",
        }
    }
}

/// The analysis of one arc.
#[derive(Debug, Clone)]
pub struct ArcAnalysis {
    pub object: String,
    pub frame: String,
    pub origin: Epoch,
    pub mode: Mode,
    pub samples: Vec<AccelSample>,
    pub curvature: CurvatureHistory,
    pub manoeuvres: Vec<Manoeuvre>,
    pub attribution: Vec<attribute::Attribution>,
    pub detection: Vec<Detection>,
    pub noise: NoiseEstimate,
    pub residual: ResidualSummary,
    /// Batch segments as (start_s, stop_s).
    pub segments_s: Vec<(f64, f64)>,
    /// Effective window of the raw estimate, s.
    pub window_s: f64,
}

/// Where the analysis is, for a progress display.
pub trait Observer: Sync {
    fn stage(&self, _name: &str) {}
}

/// An observer that ignores everything.
pub struct Quiet;
impl Observer for Quiet {}

fn rtn_of(r: &Vector3<f64>, v: &Vector3<f64>) -> Matrix3<f64> {
    rtn(r, v).unwrap_or_else(Matrix3::identity)
}

/// Per-axis 1-sigma rotated to RTN (diagonal propagation).
fn sigma_to_rtn(m: &Matrix3<f64>, s: &Vector3<f64>) -> Vector3<f64> {
    Vector3::from_fn(|k, _| {
        (0..3)
            .map(|j| (m[(j, k)] * s[j]).powi(2))
            .sum::<f64>()
            .sqrt()
    })
}

/// Effective window of a fit: T = (720 sigma^2 dt / s_a^2)^(1/5) (THEORY section 8).
fn window_of(fit: &SmoothTrajectory, d: &[Derivatives]) -> f64 {
    let var = d
        .iter()
        .map(|x| x.sigma(2).norm_squared() / 3.0)
        .sum::<f64>()
        / d.len() as f64;
    reference::effective_window_s(fit.noise.sigma_km, fit.h_s, var)
}

/// The raw estimate: per sample, the smoothed acceleration minus the known model at the
/// smoothed position, with the fit's 1-sigma; also the fits' mean effective window.
pub struct Evidence {
    /// The fitted r, v, a, jerk per sample.
    pub derivatives: Vec<Derivatives>,
    /// a - a_model(r), km/s^2 (inertial), and its 1-sigma per axis.
    pub hidden: Vec<Vector3<f64>>,
    pub sigma: Vec<Vector3<f64>>,
    pub window_s: f64,
    pub noise: NoiseEstimate,
}

/// The raw estimate of step 1: the reference-orbit smoothing of `e` (inertial,
/// Earth-centred) against `known`, with the settings' fit and reference options.
pub fn raw_estimate(
    e: &Ephemeris,
    known: &Dynamics,
    settings: &AnalyzeSettings,
) -> Result<Evidence, InverseError> {
    let fits = reference::fit_segments(e, known, &settings.fit, &settings.reference)?;
    Ok(evidence(e, known, &fits, None))
}

fn evidence(
    e: &Ephemeris,
    known: &Dynamics,
    fits: &[SmoothTrajectory],
    minus: Option<&[Vector3<f64>]>,
) -> Evidence {
    let mut d = Vec::with_capacity(e.len());
    let mut windows = Vec::new();
    for f in fits {
        let part: Vec<Derivatives> = f.samples().collect();
        windows.push((window_of(f, &part), part.len()));
        d.extend(part);
    }
    let mut hidden = Vec::with_capacity(d.len());
    let mut sigma = Vec::with_capacity(d.len());
    for (i, x) in d.iter().enumerate() {
        let mut h = x.a - known.acceleration(&fitted_context(e, i, x));
        if let Some(m) = minus {
            h -= m[i];
        }
        hidden.push(h);
        sigma.push(x.sigma(2));
    }
    let total: usize = windows.iter().map(|w| w.1).sum();
    let window_s = windows.iter().map(|w| w.0 * w.1 as f64).sum::<f64>() / total as f64;
    Evidence {
        derivatives: d,
        hidden,
        sigma,
        window_s,
        noise: fits[0].noise.clone(),
    }
}

impl Evidence {
    /// Per sample: the RTN axes of the fitted state, and the raw estimate and its 1-sigma in
    /// them.
    #[allow(clippy::type_complexity)]
    fn in_rtn(&self) -> (Vec<Matrix3<f64>>, Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let frames: Vec<Matrix3<f64>> = self
            .derivatives
            .iter()
            .map(|x| rtn_of(&x.r, &x.v))
            .collect();
        let h = (0..frames.len())
            .map(|i| frames[i].transpose() * self.hidden[i])
            .collect();
        let s = (0..frames.len())
            .map(|i| sigma_to_rtn(&frames[i], &self.sigma[i]))
            .collect();
        (frames, h, s)
    }

    /// The record of sample `i`: the best estimate `best` (a, sigma; inertial axes) in
    /// inertial and RTN axes (`m` the RTN axes), this raw estimate beside it, and the
    /// fundamental-equation split of the raw estimate.
    #[allow(clippy::too_many_arguments)]
    fn sample(
        &self,
        e: &Ephemeris,
        i: usize,
        known: &Dynamics,
        hist: &CurvatureHistory,
        m: &Matrix3<f64>,
        best: (Vector3<f64>, Vector3<f64>),
        flags: String,
        manoeuvre: Option<usize>,
    ) -> AccelSample {
        let (a, sigma) = best;
        let d = &self.derivatives[i];
        let (normal_part, tangential_part) = fundamental_split(
            known,
            &fitted_context(e, i, d),
            d,
            &hist.samples[i],
            &Tolerance::default(),
        );
        AccelSample {
            t_s: d.t_s,
            epoch: e.epoch(i),
            a,
            sigma,
            rtn: m.transpose() * a,
            sigma_rtn: sigma_to_rtn(m, &sigma),
            raw: self.hidden[i],
            raw_sigma: self.sigma[i],
            raw_rtn: m.transpose() * self.hidden[i],
            normal_part,
            tangential_part,
            flags,
            manoeuvre,
        }
    }
}

/// The state context of sample `i` of `e` at its fitted state `d` (mass and path unused by
/// the analysis' force models).
pub fn fitted_context(e: &Ephemeris, i: usize, d: &Derivatives) -> StateContext {
    StateContext {
        epoch: e.epoch(i),
        t_s: d.t_s,
        r: d.r,
        v: d.v,
        mass_kg: 1000.0,
        arc_km: 0.0,
        angle_rad: 0.0,
    }
}

/// The candidate forces attribution tests: the settings' candidates not already forced, drag
/// only when the arc comes below 1500 km altitude.
fn attribution_candidates(settings: &AnalyzeSettings, d: &[Derivatives]) -> Vec<Empirical> {
    settings
        .candidates
        .iter()
        .copied()
        .filter(|m| !settings.forced.contains(m))
        .filter(|m| {
            *m != Empirical::Drag
                || d.iter()
                    .any(|x| x.r.norm() - crate::dynamics::R_EARTH < 1500.0)
        })
        .collect()
}

/// Cuts the arc into batch segments no longer than `len_s`, moving cuts out of the
/// intervals `busy` (guessed burns with a margin).
fn segment_bounds(t: &[f64], len_s: f64, busy: &[(f64, f64)]) -> Vec<(usize, usize)> {
    let n = t.len();
    let span = t[n - 1] - t[0];
    let parts = ((span / len_s).ceil() as usize).max(1);
    let mut cuts = Vec::new();
    for p in 1..parts {
        let mut tc = t[0] + span * p as f64 / parts as f64;
        for (a, b) in busy {
            if tc > *a && tc < *b {
                tc = *b;
            }
        }
        let i = t.partition_point(|x| *x < tc);
        // Keep segments of at least 50 samples.
        let last = cuts.last().copied().unwrap_or(0);
        if i >= last + 50 && i + 50 <= n {
            cuts.push(i);
        }
    }
    let mut out = Vec::new();
    let mut start = 0;
    for c in cuts {
        out.push((start, c));
        start = c;
    }
    out.push((start, n));
    out
}

/// Analyses one arc of an inertial Earth-centred ephemeris against the known model.
pub fn analyze_arc(
    e: &Ephemeris,
    known: &Dynamics,
    settings: &AnalyzeSettings,
    observer: &dyn Observer,
) -> Result<ArcAnalysis, InverseError> {
    check_settings(e, settings)?;
    let t: Vec<f64> = e.times_s();
    let n = e.len();
    observer.stage("reference-orbit smoothing");
    let raw = raw_estimate(e, known, settings)?;
    let (frames, raw_rtn, raw_sig_rtn) = raw.in_rtn();
    observer.stage("manoeuvre detection");
    let mut detections = Vec::new();
    let first = detect::detect(
        &t,
        &raw_rtn,
        &raw_sig_rtn,
        raw.window_s,
        &vec![false; n],
        &settings.detect,
    );
    let tests = first.tests;
    let inflation = first.scale;
    let dt = e.step_stats().map(|s| s.median_s).unwrap_or(1.0);
    // First guesses of the edges: half-way to the neighbouring samples.
    let edges_of = |c: &detect::Candidate| {
        let before = if c.first > 0 { t[c.first - 1] } else { t[0] };
        let after = if c.last + 1 < n {
            t[c.last + 1]
        } else {
            t[n - 1]
        };
        (0.5 * (before + c.start_s), 0.5 * (c.stop_s + after))
    };
    let mut guesses: Vec<(f64, f64)> = first.candidates.iter().map(edges_of).collect();
    detections.push(first);
    // Batch segments.
    let orbit_period = kepler::period_s(&raw.derivatives[0].r, &raw.derivatives[0].v, MU_EARTH);
    let len_s = settings
        .segment_s
        .unwrap_or_else(|| (3.0 * orbit_period.unwrap_or(0.0)).max(21_600.0));
    let margin = raw.window_s.max(3.0 * dt);
    let period = orbit_period.unwrap_or(5400.0);
    let mut solution: Option<BatchSolution> = None;
    let mut edges: Vec<Edges> = Vec::new();
    for pass in 0..settings.max_passes.max(1) {
        let busy: Vec<(f64, f64)> = guesses
            .iter()
            .map(|(a, b)| (a - margin, b + margin))
            .collect();
        let bounds = segment_bounds(&t, len_s, &busy);
        // Confirmation: the segments with candidates, edges held (linear in the burn
        // accelerations, so it converges in two or three iterations), then a Wald test of
        // each burn with its covariance inflated by the detector's scale.
        let segments = make_segments(e, &raw.derivatives, &bounds, &guesses, settings.burn_frame);
        let busy_segments: Vec<Segment> = segments
            .iter()
            .filter(|s| !s.burns.is_empty())
            .cloned()
            .collect();
        if !busy_segments.is_empty() {
            observer.stage(&format!("burn confirmation, pass {}", pass + 1));
            let held = batch::fit(
                e,
                known,
                &busy_segments,
                &settings.forced,
                &BatchSettings {
                    fit_edges: false,
                    ..settings.batch.clone()
                },
            )?;
            guesses = held
                .burns
                .iter()
                .flatten()
                .filter(|b| wald(b, tests, inflation).1 < settings.detect.false_alarm)
                .map(|b| (b.burn.start_s, b.burn.stop_s))
                .collect();
        }
        // The edges, on local windows of one orbital period either side of each group of
        // burns (a long segment lets the known model's errors pull the edges), then the whole
        // arc with the edges held there.
        observer.stage(&format!("burn edges, pass {}", pass + 1));
        edges = refine_edges(e, known, &raw.derivatives, &guesses, period, settings);
        guesses = edges.iter().map(|x| x.edges).collect();
        let segments = make_segments(e, &raw.derivatives, &bounds, &guesses, settings.burn_frame);
        observer.stage(&format!("batch fit, pass {}", pass + 1));
        let held_edges = BatchSettings {
            fit_edges: false,
            ..settings.batch.clone()
        };
        let mut sol = batch::fit(e, known, &segments, &settings.forced, &held_edges)?;
        attach_edges(&mut sol, &edges);
        // With their edges estimated, burns are tested again; those no longer significant go.
        let significant =
            |b: &batch::BurnEstimate| wald(b, tests, inflation).1 < settings.detect.false_alarm;
        if sol.burns.iter().flatten().any(|b| !significant(b)) {
            guesses = sol
                .burns
                .iter()
                .flatten()
                .filter(|b| significant(b))
                .map(|b| (b.burn.start_s, b.burn.stop_s))
                .collect();
            let segments =
                make_segments(e, &raw.derivatives, &bounds, &guesses, settings.burn_frame);
            sol = batch::fit(e, known, &segments, &settings.forced, &held_edges)?;
            attach_edges(&mut sol, &edges);
        }
        let kept: Vec<(f64, f64)> = sol
            .burns
            .iter()
            .flatten()
            .map(|b| (b.burn.start_s, b.burn.stop_s))
            .collect();
        // Look for what the burns do not explain.
        observer.stage("remainder smoothing");
        let rem_fits = smooth_about(e, &sol, known, settings)?;
        let rem = evidence(e, known, &rem_fits, Some(&sol.a_hidden));
        let exclude: Vec<bool> = t
            .iter()
            .map(|x| {
                kept.iter()
                    .any(|(a, b)| *x >= a - margin && *x <= b + margin)
            })
            .collect();
        let rem_rtn: Vec<Vector3<f64>> = (0..n)
            .map(|i| frames[i].transpose() * rem.hidden[i])
            .collect();
        let rem_sig: Vec<Vector3<f64>> = (0..n)
            .map(|i| sigma_to_rtn(&frames[i], &rem.sigma[i]))
            .collect();
        let next = detect::detect(
            &t,
            &rem_rtn,
            &rem_sig,
            rem.window_s,
            &exclude,
            &settings.detect,
        );
        let fresh: Vec<(f64, f64)> = next.candidates.iter().map(edges_of).collect();
        detections.push(next);
        solution = Some(sol);
        if fresh.is_empty() || pass + 1 == settings.max_passes {
            break;
        }
        guesses = kept.clone();
        guesses.extend(fresh);
        guesses.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    let mut sol = solution.expect("one pass at least");
    // Attribution of what is left, with the burns in the model.
    observer.stage("attribution");
    let candidates = attribution_candidates(settings, &raw.derivatives);
    let segments: Vec<Segment> = sol
        .segments
        .iter()
        .enumerate()
        .map(|(s, (a, b))| Segment {
            start: *a,
            end: *b,
            x0: sol.x0[s],
            burns: sol.burns[s].iter().map(|x| x.burn).collect(),
        })
        .collect();
    let (attribution, retained) = attribute::select(
        e,
        known,
        &segments,
        &sol,
        &settings.forced,
        &candidates,
        settings.attribution_level,
        // The burn edges stay where the burn fit put them.
        &BatchSettings {
            fit_edges: false,
            ..settings.batch.clone()
        },
    )?;
    if let Some(s) = retained {
        sol = s;
        attach_edges(&mut sol, &edges);
    }
    // The best estimate: the fitted models plus the smoothed remainder.
    observer.stage("final smoothing");
    let fin_fits = smooth_about(e, &sol, known, settings)?;
    let fin = evidence(e, known, &fin_fits, None);
    let hist = curvature::from_derivatives(&e.object, &e.frame.name, &fin.derivatives);
    let manoeuvres: Vec<Manoeuvre> = sol
        .burns
        .iter()
        .flatten()
        .map(|b| manoeuvre(e, b, tests, inflation))
        .collect();
    let burn_index: Vec<(usize, usize)> = sol
        .burns
        .iter()
        .enumerate()
        .flat_map(|(s, list)| (0..list.len()).map(move |b| (s, b)))
        .collect();
    let mut samples = Vec::with_capacity(n);
    for i in 0..n {
        let m = frames[i];
        let man = sol.active_burn[i].and_then(|sb| burn_index.iter().position(|x| *x == sb));
        let (a, sigma) = match man {
            Some(_) => (sol.a_hidden[i], sol.sigma_hidden[i]),
            None => (
                fin.hidden[i],
                (fin.sigma[i].component_mul(&fin.sigma[i])
                    + sol.sigma_hidden[i].component_mul(&sol.sigma_hidden[i]))
                .map(f64::sqrt),
            ),
        };
        samples.push(raw.sample(
            e,
            i,
            known,
            &hist,
            &m,
            (a, sigma),
            hist.samples[i].flags(),
            man,
        ));
    }
    let residual = summarise(&sol, &samples);
    Ok(ArcAnalysis {
        object: e.object.clone(),
        frame: e.frame.name.clone(),
        origin: e.origin,
        mode: Mode::ReferenceOrbit,
        samples,
        curvature: hist,
        manoeuvres,
        attribution,
        detection: detections,
        noise: raw.noise,
        residual,
        segments_s: sol
            .segments
            .iter()
            .map(|(a, b)| (t[*a], t[*b - 1]))
            .collect(),
        window_s: raw.window_s,
    })
}

/// A burn's edges as refined on its local window, with their covariance (s^2).
struct Edges {
    edges: (f64, f64),
    /// Covariance of (a1, a2, a3, start, stop) from the local fit, where the edges and the
    /// acceleration were estimated together (their correlation makes delta-V far better
    /// determined than either); None when the local fit failed and the guesses stand.
    covariance: Option<nalgebra::Matrix5<f64>>,
    /// Whether the local fit converged (see [`Manoeuvre::edges_converged`]).
    converged: bool,
}

/// Estimates the edges of the burns on windows of `period` either side of each group of
/// burns whose windows overlap (one batch segment per group, edges free).
fn refine_edges(
    e: &Ephemeris,
    known: &Dynamics,
    d: &[Derivatives],
    guesses: &[(f64, f64)],
    period: f64,
    settings: &AnalyzeSettings,
) -> Vec<Edges> {
    let mut out: Vec<Edges> = Vec::with_capacity(guesses.len());
    let n = e.len();
    let t0 = e.t_s(0);
    let t1 = e.t_s(n - 1);
    let mut k = 0;
    while k < guesses.len() {
        let mut last = k;
        while last + 1 < guesses.len() && guesses[last + 1].0 - period <= guesses[last].1 + period {
            last += 1;
        }
        let group = &guesses[k..=last];
        let (w0, w1) = (
            (group[0].0 - period).max(t0),
            (group[group.len() - 1].1 + period).min(t1),
        );
        let i0 = e.offsets_ns.partition_point(|o| (*o as f64) / 1e9 < w0);
        let i1 = e.offsets_ns.partition_point(|o| (*o as f64) / 1e9 <= w1);
        let local = e.slice(i0, i1);
        let segment = Segment {
            start: 0,
            end: local.len(),
            x0: Vector6::new(
                d[i0].r.x, d[i0].r.y, d[i0].r.z, d[i0].v.x, d[i0].v.y, d[i0].v.z,
            ),
            burns: group
                .iter()
                .map(|(a, b)| Burn {
                    start_s: *a,
                    stop_s: *b,
                    frame: settings.burn_frame,
                    accel_km_s2: [0.0; 3],
                })
                .collect(),
        };
        // The edges of a burn that ends in a sampling gap trade against its acceleration
        // and converge slowly: the last iterate stands after 50 iterations.
        let local_settings = BatchSettings {
            max_iterations: 50,
            accept_unconverged: true,
            ..settings.batch.clone()
        };
        match batch::fit(&local, known, &[segment], &settings.forced, &local_settings) {
            Ok(sol) => out.extend(sol.burns[0].iter().map(|b| Edges {
                edges: (b.burn.start_s, b.burn.stop_s),
                covariance: Some(b.covariance),
                converged: sol.converged,
            })),
            Err(_) => out.extend(group.iter().map(|g| Edges {
                edges: *g,
                covariance: None,
                converged: false,
            })),
        }
        k = last + 1;
    }
    out
}

/// Puts the local fits' edge covariances into the burns of a held-edge solution.
fn attach_edges(sol: &mut BatchSolution, edges: &[Edges]) {
    for b in sol.burns.iter_mut().flatten() {
        let Some(x) = edges.iter().find(|x| {
            (x.edges.0 - b.burn.start_s).abs() < 1e-6 && (x.edges.1 - b.burn.stop_s).abs() < 1e-6
        }) else {
            continue;
        };
        b.edges_converged = x.converged;
        if let Some(c) = x.covariance {
            // The reported sigmas come from the local joint fit of acceleration and edges;
            // the Wald test keeps the arc fit's acceleration block at the held edges.
            b.joint_covariance = Some(c);
            b.sigma_accel_km_s2 = [0, 1, 2].map(|k| c[(k, k)].max(0.0).sqrt());
            b.sigma_start_s = c[(3, 3)].max(0.0).sqrt();
            b.sigma_stop_s = c[(4, 4)].max(0.0).sqrt();
            b.start_fitted = c[(3, 3)] > 0.0;
            b.stop_fitted = c[(4, 4)] > 0.0;
        }
    }
}

fn make_segments(
    e: &Ephemeris,
    d: &[Derivatives],
    bounds: &[(usize, usize)],
    guesses: &[(f64, f64)],
    frame: LocalFrame,
) -> Vec<Segment> {
    bounds
        .iter()
        .map(|(a, b)| {
            let (t0, t1) = (e.t_s(*a), e.t_s(*b - 1));
            Segment {
                start: *a,
                end: *b,
                x0: Vector6::new(
                    d[*a].r.x, d[*a].r.y, d[*a].r.z, d[*a].v.x, d[*a].v.y, d[*a].v.z,
                ),
                burns: guesses
                    .iter()
                    .filter(|(s, p)| *p > t0 && *s < t1)
                    .map(|(s, p)| Burn {
                        start_s: s.max(t0),
                        stop_s: p.min(t1),
                        frame,
                        accel_km_s2: [0.0; 3],
                    })
                    .collect(),
            }
        })
        .collect()
}

/// Smooths the residual about the batch solution, segment by segment.
fn smooth_about(
    e: &Ephemeris,
    sol: &BatchSolution,
    known: &Dynamics,
    settings: &AnalyzeSettings,
) -> Result<Vec<SmoothTrajectory>, InverseError> {
    let mut out = Vec::new();
    let mut at = 0;
    for (a, b) in &sol.segments {
        let part = e.slice(*a, *b);
        let k = b - a;
        let reference = Reference {
            t_s: part.times_s(),
            r: sol.r[at..at + k].to_vec(),
            v: sol.v[at..at + k].to_vec(),
            a: (at..at + k)
                .map(|i| sol.a_known[i] + sol.a_hidden[i])
                .collect(),
            j: sol.jerk[at..at + k].to_vec(),
            iterations: sol.iterations,
            rms_residual_km: sol.sigma_post_km,
            model: known.name(),
        };
        out.push(reference::smooth_residual(
            &part,
            reference,
            &settings.fit,
            &settings.reference,
        )?);
        at += k;
    }
    Ok(out)
}

/// Wald statistic of a burn's acceleration and its scan-corrected p-value. A burn whose
/// effect on the positions is below the input's noise floor ([`crate::fit::NoiseFloor`]) gets
/// p = 1: no statistic makes rounding or integrator error significant.
fn wald(b: &batch::BurnEstimate, tests: f64, inflation: f64) -> (f64, f64) {
    let c = b.covariance.fixed_view::<3, 3>(0, 0).into_owned();
    let a = Vector3::from(b.burn.accel_km_s2);
    let w = match c.try_inverse() {
        Some(ci) => (a.transpose() * ci * a)[(0, 0)] / inflation,
        None => 0.0,
    };
    if b.effect_rms_km.is_nan() || b.effect_rms_km < b.floor_km {
        return (w, 1.0);
    }
    let p = ChiSquared::new(3.0).expect("dof 3").sf(w);
    (w, (p * tests).min(1.0))
}

/// Refuses the settings' noise levels whose squares overflow or underflow (see
/// [`crate::fit::check_sigma`]), at the entry of an analysis.
pub(crate) fn check_settings(
    e: &Ephemeris,
    settings: &AnalyzeSettings,
) -> Result<(), InverseError> {
    if let Some(s) = settings.fit.sigma_km {
        crate::fit::check_sigma(&e.object, "position sigma (km)", s, 1.0)?;
    }
    if let Some(s) = settings.fit.sigma_km_s {
        crate::fit::check_sigma(&e.object, "velocity sigma (km/s)", s, 1.0)?;
    }
    Ok(())
}

fn manoeuvre(e: &Ephemeris, b: &batch::BurnEstimate, tests: f64, inflation: f64) -> Manoeuvre {
    let burn = &b.burn;
    let a = Vector3::from(burn.accel_km_s2);
    let mag = a.norm();
    let dir = if mag > 0.0 { a / mag } else { a };
    let c = b.joint_covariance.as_ref().unwrap_or(&b.covariance);
    let ca = c.fixed_view::<3, 3>(0, 0).into_owned();
    let var_mag = (dir.transpose() * ca * dir)[(0, 0)].max(0.0);
    // Direction: the covariance of a projected on the plane normal to it, over |a|^2.
    let p = Matrix3::identity() - dir * dir.transpose();
    let var_dir = (p * ca * p).trace() / (mag * mag).max(1e-300);
    let duration = burn.stop_s - burn.start_s;
    let var_dur = (c[(3, 3)] + c[(4, 4)] - 2.0 * c[(3, 4)]).max(0.0);
    // dv = |a| T: gradient (dir T, -|a|, +|a|) over (a, start, stop).
    let g = nalgebra::Vector5::new(
        dir.x * duration,
        dir.y * duration,
        dir.z * duration,
        -mag,
        mag,
    );
    let var_dv = (g.transpose() * c * g)[(0, 0)].max(0.0);
    let (w, p_value) = wald(b, tests, inflation);
    let sig = if p_value > 0.0 {
        Normal::standard().inverse_cdf(1.0 - 0.5 * p_value)
    } else {
        f64::INFINITY
    };
    let epoch_of = |ts: f64| time::format_epoch(time::add_ns(e.origin, (ts * 1e9).round() as i64));
    Manoeuvre {
        start_s: burn.start_s,
        stop_s: burn.stop_s,
        start_epoch: epoch_of(burn.start_s),
        stop_epoch: epoch_of(burn.stop_s),
        duration_s: duration,
        mean_accel_km_s2: mag,
        direction_rtn: [dir.x, dir.y, dir.z],
        accel_rtn_km_s2: burn.accel_km_s2,
        sigma_accel_rtn_km_s2: b.sigma_accel_km_s2,
        delta_v_km_s: mag * duration,
        sigma_start_s: b.sigma_start_s,
        sigma_stop_s: b.sigma_stop_s,
        sigma_duration_s: var_dur.sqrt(),
        sigma_mean_accel_km_s2: var_mag.sqrt(),
        sigma_direction_deg: var_dir.sqrt().to_degrees(),
        sigma_delta_v_km_s: var_dv.sqrt(),
        wald_statistic: w,
        p_value,
        significance_sigma: sig.min(40.0),
        start_estimated: b.start_fitted,
        stop_estimated: b.stop_fitted,
        edges_converged: b.edges_converged,
    }
}

/// The fundamental-equation split of the raw estimate at one sample: the control that the
/// observed curvature (normal plane) and the observed speed rate (tangent) each demand
/// against the known model at the fitted state; None where the tangent, or for the normal
/// part the curvature, is undefined.
fn fundamental_split(
    known: &Dynamics,
    ctx: &StateContext,
    d: &Derivatives,
    cs: &curvature::CurvatureSample,
    tol: &Tolerance,
) -> (Option<Vector3<f64>>, Option<f64>) {
    let Some(tan) = cs.tangent else {
        return (None, None);
    };
    let a_model = known.acceleration(ctx);
    let rate = nalgebra::SMatrix::<f64, 1, 3>::from_row_slice(tan.as_slice());
    let (u, _, _) = solve_body::<1>(
        &rate,
        &nalgebra::SVector::<f64, 1>::new(tan.dot(&d.a)),
        &a_model,
        tol,
    );
    let tangential = Some(u.dot(&tan));
    if cs.flag_straight {
        return (None, tangential);
    }
    // Shape rows: the normal-plane projector P = I - t t^T, b = P a_obs (the observed
    // kappa |v|^2 N).
    let p = Matrix3::identity() - tan * tan.transpose();
    let (u, _, _) = solve_body::<3>(&p, &(p * d.a), &a_model, tol);
    (Some(u), tangential)
}

fn summarise(sol: &BatchSolution, samples: &[AccelSample]) -> ResidualSummary {
    ResidualSummary {
        position_rms_km: (sol.sse_km2 / sol.observations as f64).sqrt(),
        sigma_post_km: sol.sigma_post_km,
        batch_iterations: Some(sol.iterations),
        batch_parameters: Some(sol.parameters),
        observations: sol.observations,
        ..summarise_samples(samples, |s| s.manoeuvre.is_none())
    }
}

/// The acceleration statistics over the samples `keep` accepts, outside manoeuvres (position
/// fields left at zero).
fn summarise_samples(
    samples: &[AccelSample],
    keep: impl Fn(&AccelSample) -> bool,
) -> ResidualSummary {
    let free: Vec<&AccelSample> = samples.iter().filter(|s| keep(s)).collect();
    let k = free.len().max(1) as f64;
    let mut rms = [0.0; 3];
    let mut mean = [0.0; 3];
    let mut ratio = [0.0; 3];
    for s in &free {
        for j in 0..3 {
            rms[j] += s.rtn[j] * s.rtn[j];
            mean[j] += s.rtn[j];
            ratio[j] += (s.rtn[j] / s.sigma_rtn[j].max(1e-300)).powi(2);
        }
    }
    ResidualSummary {
        position_rms_km: 0.0,
        sigma_post_km: 0.0,
        batch_iterations: None,
        batch_parameters: None,
        observations: 0,
        accel_rms_rtn_km_s2: rms.map(|x| (x / k).sqrt()),
        accel_mean_rtn_km_s2: mean.map(|x| x / k),
        accel_rms_over_sigma_rtn: ratio.map(|x| (x / k).sqrt()),
    }
}
