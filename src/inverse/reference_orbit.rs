//! The reference-orbit mode of `analyze` ([`analyze_arc`]): the stages of the module docs of
//! [`crate::inverse`], one method of [`ArcRun`] each.

use nalgebra::{Matrix3, Vector3, Vector6};
use rayon::prelude::*;
use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor, Normal};

use super::adaptive;
use super::batch::{self, BatchSettings, BatchSolution, Burn, Empirical, Segment};
use super::detect::{self, Detection};
use super::evidence::{Evidence, evidence, raw_estimate, sigma_to_rtn};
use super::{
    AccelSample, AnalyzeSettings, ArcAnalysis, InverseError, Manoeuvre, Mode, Observer,
    ResidualSummary, SampleFlags, attribute, summarise_samples,
};
use crate::curvature;
use crate::dynamics::along_path::Path;
use crate::dynamics::local::LocalFrame;
use crate::dynamics::{Dynamics, MU_EARTH, kepler};
use crate::ephemeris::Ephemeris;
use crate::fit::reference::{self, Reference};
use crate::fit::{Derivatives, SmoothTrajectory};
use crate::time;

/// Analyses one arc of an inertial Earth-centred ephemeris against the known model: the
/// stages of the module docs, in order. Stages 3 to 5 repeat, at most `max_passes` times,
/// while the remainder shows candidates the burns do not explain.
pub fn analyze_arc(
    e: &Ephemeris,
    known: &Dynamics,
    settings: &AnalyzeSettings,
    observer: &dyn Observer,
) -> Result<ArcAnalysis, InverseError> {
    settings.validate(&e.object)?;
    // The known model along the observed path: the field's high degrees and the Sun's and
    // Moon's positions tabulated (every later integration stays near the path; off it the
    // whole field is evaluated).
    let along;
    let known = if settings.tabulate_field {
        along = known.along_path(&Path {
            epoch: e.origin,
            times_s: e.times_s(),
            positions: e.positions.clone(),
        });
        &along
    } else {
        known
    };
    // 1. The raw estimate.
    observer.stage("reference-orbit smoothing");
    let raw = raw_estimate(e, known, settings)?;
    // 2. Detection on the raw estimate; its number of tests and scale serve every later test.
    observer.stage("manoeuvre detection");
    let run = ArcRun::new(e, known, settings, raw);
    let first = run.detect(
        &run.raw_rtn,
        &run.raw_sigma_rtn,
        run.raw.window_s,
        &vec![false; e.len()],
    );
    let (tests, inflation) = (first.tests, first.scale);
    let model_error_rtn = run.model_error(&first.candidates);
    let run = ArcRun {
        tests,
        inflation,
        model_error_rtn,
        ..run
    };
    let mut guesses: Vec<(f64, f64)> = first.candidates.iter().map(|c| run.edges_of(c)).collect();
    // Every candidate interval a pass has tested: one found again in the remainder is no
    // fresh evidence (the pass that tested it kept or dropped it on the same data), and
    // testing it again repeated that pass' edge searches and fit for nothing.
    let mut tried: Vec<(f64, f64)> = guesses.clone();
    let mut detections = vec![first];
    let mut solution: Option<BatchSolution> = None;
    let mut edges: Vec<Edges> = Vec::new();
    // The candidates the pass adds to the last one's burns (none in the first).
    let mut fresh: Vec<(f64, f64)> = Vec::new();
    for pass in 0..settings.max_passes.max(1) {
        let bounds = run.segment_bounds(&guesses);
        // 3. Confirmation of the candidates with held edges.
        guesses = run.confirm(&bounds, guesses, pass, observer)?;
        // 4. Their edges on local windows, then the whole arc with the edges held there.
        observer.stage(&format!("burn edges, pass {}", pass + 1));
        let edges_before = std::mem::replace(&mut edges, run.refine_distinct(&guesses));
        if let Some(merged) = merge_pieces(&edges, 3.0 * run.dt_s) {
            let joined = run.refine_distinct(&merged);
            if merge_holds(&edges, &joined, settings.attribution_level) {
                edges = joined;
            }
        }
        guesses = edges.iter().map(|x| x.edges).collect();
        observer.stage(&format!("batch fit, pass {}", pass + 1));
        let sol = run.fit_held(&bounds, &guesses, &edges)?;
        let kept = burn_intervals(&sol);
        // A pass whose fresh candidates all fall keeps the burns the last one kept: its
        // estimates of them are worse, not better (their edges were searched beside
        // candidates the arc's fit then rejected: on the ISS OEM the reboost's duration went
        // 229.0 -> 219.5 -> 234.6 s with two and one such companions of model error, which
        // moved by rounding). The last pass' solution stands, its remainder searched already.
        if let Some(last) = &solution
            && adds_nothing(&burn_intervals(last), &kept, &fresh)
        {
            run.remember_x0(last);
            edges = edges_before;
            break;
        }
        // 5. What the burns do not explain.
        observer.stage("remainder smoothing");
        let next = run.search_remainder(&sol, &kept)?;
        fresh = next
            .candidates
            .iter()
            .map(|c| run.edges_of(c))
            .filter(|g| !tried.iter().any(|t| same_interval(*t, *g)))
            .collect();
        tried.extend(&fresh);
        detections.push(next);
        solution = Some(sol);
        if fresh.is_empty() || pass + 1 == settings.max_passes {
            break;
        }
        guesses = kept;
        guesses.extend(&fresh);
        guesses.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    let sol = solution.expect("one pass at least");
    // 6. Attribution of what is left, with the burns in the model.
    observer.stage("attribution");
    let (mut attribution, mut sol) = run.attribute(sol, &edges)?;
    // A force retained beside a burn can take what made the burn significant: the burns
    // are tested again, and without those that fail the arc is fitted and attributed once
    // more (once: a listed manoeuvre never shows a p above the level it was tested at).
    if let Some(kept) = run.failing_dropped(&sol) {
        let bounds = run.segment_bounds(&kept);
        let held = run.fit_held(&bounds, &kept, &edges)?;
        (attribution, sol) = run.attribute(held, &edges)?;
    }
    // Each burn's adequacy: its sigmas widened by what its residual shows.
    run.adequacy(&mut sol);
    // 7. The best estimate per sample.
    observer.stage("final smoothing");
    run.best_estimate(sol, attribution, detections)
}

/// Whether two intervals (start, stop) overlap: share more than an end.
fn overlap(a: (f64, f64), b: (f64, f64)) -> bool {
    a.0 < b.1 && b.0 < a.1
}

/// Whether two candidate intervals are the same (to a microsecond, as burns are matched to
/// their chosen frames).
fn same_interval(a: (f64, f64), b: (f64, f64)) -> bool {
    (a.0 - b.0).abs() < 1e-6 && (a.1 - b.1).abs() < 1e-6
}

/// What the stages of one arc's analysis share: the arc, the model, the settings, the raw
/// estimate in RTN, and the quantities fixed by the first detection.
struct ArcRun<'a> {
    e: &'a Ephemeris,
    known: &'a Dynamics,
    settings: &'a AnalyzeSettings,
    t: Vec<f64>,
    raw: Evidence,
    /// The RTN axes of each fitted state; the raw estimate and its 1-sigma in them.
    frames: Vec<Matrix3<f64>>,
    raw_rtn: Vec<Vector3<f64>>,
    raw_sigma_rtn: Vec<Vector3<f64>>,
    /// The first detection's number of independent tests (Bonferroni) and scale (the factor
    /// by which the raw estimate's scatter exceeds its sigma): every Wald test uses them.
    tests: f64,
    inflation: f64,
    /// The known model's error level per RTN axis, km/s^2 (see
    /// [`detect::DetectSettings::model_floor`]); zero until the first detection sets it.
    model_error_rtn: Vector3<f64>,
    /// Batch segment length, s; the margin about a burn kept free of cuts and of the
    /// remainder's search, s; the orbital period of the local edge windows, s.
    len_s: f64,
    margin_s: f64,
    period_s: f64,
    /// The frames (and mass flows) the local edge fits chose, by the burns' (start, stop):
    /// the later fits hold each burn in its frame and estimate the mass flow of those whose
    /// local fit retained one.
    burn_frames: std::cell::RefCell<Vec<((f64, f64), BurnForm)>>,
    /// The median sample step, s.
    dt_s: f64,
    /// The last residual smoothing about a batch solution, by [`orbit_key`]: the final
    /// smoothing reuses the remainder search's when attribution left the orbit as it was.
    smoothed: std::cell::RefCell<Option<(Vec<f64>, Vec<SmoothTrajectory>)>>,
    /// The initial state each batch segment (first, end sample) last fitted to: the next
    /// fit of the same segment starts there (from the raw estimate's smoothed state its
    /// first Gauss-Newton iteration only corrects that state: on the ISS OEM the residual
    /// starts at 79 km^2 and falls to 2.3 in one step).
    fitted_x0: std::cell::RefCell<Vec<SegmentState>>,
    /// The batch fits' segment evaluations of this arc ([`batch::SegmentMemo`]): a segment
    /// that starts a pass where it converged in the last is not propagated again.
    memo: batch::SegmentMemo,
}

/// A batch segment's (first, end) samples and the initial state it was fitted to.
type SegmentState = ((usize, usize), Vector6<f64>);

impl<'a> ArcRun<'a> {
    fn new(
        e: &'a Ephemeris,
        known: &'a Dynamics,
        settings: &'a AnalyzeSettings,
        raw: Evidence,
    ) -> Self {
        let (frames, raw_rtn, raw_sigma_rtn) = raw.in_rtn();
        let dt = e.step_stats().map(|s| s.median_s).unwrap_or(1.0);
        let orbit_period = kepler::period_s(&raw.derivatives[0].r, &raw.derivatives[0].v, MU_EARTH);
        let len_s = settings
            .segment_s
            .unwrap_or_else(|| (3.0 * orbit_period.unwrap_or(0.0)).max(21_600.0));
        let margin_s = raw.window_s.max(3.0 * dt);
        ArcRun {
            e,
            known,
            settings,
            t: e.times_s(),
            frames,
            raw_rtn,
            raw_sigma_rtn,
            tests: 1.0,
            inflation: 1.0,
            model_error_rtn: Vector3::zeros(),
            len_s,
            margin_s,
            period_s: orbit_period.unwrap_or(5400.0),
            burn_frames: std::cell::RefCell::new(Vec::new()),
            dt_s: dt,
            smoothed: std::cell::RefCell::new(None),
            fitted_x0: std::cell::RefCell::new(Vec::new()),
            memo: batch::SegmentMemo::default(),
            raw,
        }
    }

    fn detect(
        &self,
        h_rtn: &[Vector3<f64>],
        sigma_rtn: &[Vector3<f64>],
        window_s: f64,
        exclude: &[bool],
    ) -> Detection {
        detect::detect(
            &self.t,
            h_rtn,
            sigma_rtn,
            window_s,
            exclude,
            &self.settings.detect,
        )
    }

    /// First guesses of a candidate's edges: half-way to the neighbouring samples.
    fn edges_of(&self, c: &detect::Candidate) -> (f64, f64) {
        let (t, n) = (&self.t, self.t.len());
        let before = if c.first > 0 { t[c.first - 1] } else { t[0] };
        let after = if c.last + 1 < n {
            t[c.last + 1]
        } else {
            t[n - 1]
        };
        (0.5 * (before + c.start_s), 0.5 * (c.stop_s + after))
    }

    /// Whether a burn's Wald test passes the false-alarm level and its delta-V clears the
    /// model-error floor.
    fn significant(&self, b: &batch::BurnEstimate) -> bool {
        wald(b, self.tests, self.inflation).1 < self.settings.detect.false_alarm
            && delta_v_wald(b, self.tests, self.inflation) < self.settings.detect.false_alarm
            && self.above_model_floor(&b.burn)
    }

    /// The known model's error level per RTN axis: from the raw estimate on the samples
    /// farther than one raw window from every candidate, its lower quartile of squares over
    /// the chi-square(1)'s (0.1015; the detector's scale, robust to the part of a long burn the
    /// first candidates missed, up to three quarters of the samples) less the median
    /// variance.
    fn model_error(&self, candidates: &[detect::Candidate]) -> Vector3<f64> {
        let w = self.raw.window_s;
        let mut squares: [Vec<f64>; 3] = Default::default();
        let mut variances: [Vec<f64>; 3] = Default::default();
        for (i, t) in self.t.iter().enumerate() {
            if candidates
                .iter()
                .any(|c| *t >= c.start_s - w && *t <= c.stop_s + w)
            {
                continue;
            }
            for k in 0..3 {
                squares[k].push(self.raw_rtn[i][k].powi(2));
                variances[k].push(self.raw_sigma_rtn[i][k].powi(2));
            }
        }
        let quantile = |v: &mut Vec<f64>, p: f64| -> f64 {
            if v.is_empty() {
                return 0.0;
            }
            v.sort_by(f64::total_cmp);
            v[((v.len() - 1) as f64 * p).round() as usize]
        };
        Vector3::from_fn(|k, _| {
            let q25 = quantile(&mut squares[k], 0.25) / CHI2_1_Q25;
            let var = quantile(&mut variances[k], 0.5);
            (q25 - var).max(0.0).sqrt()
        })
    }

    /// Whether a burn's delta-V exceeds [`detect::DetectSettings::model_floor`] times the
    /// model error's over max(duration, raw window), in the burn's direction (RTN burns; a
    /// burn in other axes is held to the largest axis' level).
    fn above_model_floor(&self, burn: &batch::Burn) -> bool {
        let k = self.settings.detect.model_floor;
        let a = Vector3::from(burn.accel_km_s2) * burn.delta_v_factor();
        let duration = burn.stop_s - burn.start_s;
        let m = &self.model_error_rtn;
        let level = match burn.frame {
            LocalFrame::Rtn if a.norm() > 0.0 => {
                let u = a / a.norm();
                u.component_mul(m).norm()
            }
            _ => m.max(),
        };
        a.norm() * duration >= k * level * duration.max(self.raw.window_s)
    }

    /// Each burn's adequacy test: the position residual of the samples inside it against
    /// the arc's a-posteriori variance, chi-square with 3 degrees of freedom per sample. A
    /// burn whose model leaves more than the rest of the arc (a frame or a mass flow that no
    /// fit chose, a thrust that varies) fails at the attribution level, and its sigmas are
    /// widened by sqrt(chi2 / dof) (the Birge ratio); the Wald tests keep the fit's.
    fn adequacy(&self, sol: &mut BatchSolution) {
        let first = sol.segments.first().map_or(0, |s| s.0);
        let var = sol.sigma_post_km.powi(2);
        if var <= 0.0 {
            return;
        }
        let level = self.settings.attribution_level;
        for list in sol.burns.iter_mut() {
            for b in list.iter_mut() {
                let (mut chi2, mut n) = (0.0, 0usize);
                for (i, t) in self.t.iter().enumerate() {
                    if *t < b.burn.start_s || *t > b.burn.stop_s || i < first {
                        continue;
                    }
                    let k = i - first;
                    if k >= sol.r.len() {
                        break;
                    }
                    chi2 += (self.e.positions[i] - sol.r[k]).norm_squared() / var;
                    n += 1;
                }
                if n < 2 {
                    continue;
                }
                let (p, scale) = adequacy_scale(chi2, 3.0 * n as f64, level);
                b.adequacy_p_value = Some(p);
                b.sigma_scale = scale;
            }
        }
    }

    /// The batch settings with the burn edges held.
    fn held_edges(&self) -> BatchSettings {
        BatchSettings {
            fit_edges: false,
            ..self.settings.batch.clone()
        }
    }

    /// The batch segments, their cuts kept a margin away from the guessed burns.
    fn segment_bounds(&self, guesses: &[(f64, f64)]) -> Vec<(usize, usize)> {
        let busy: Vec<(f64, f64)> = guesses
            .iter()
            .map(|(a, b)| (a - self.margin_s, b + self.margin_s))
            .collect();
        segment_bounds(&self.t, self.len_s, &busy)
    }

    fn segments(&self, bounds: &[(usize, usize)], guesses: &[(f64, f64)]) -> Vec<Segment> {
        let chosen = self.burn_frames.borrow();
        let frame_of = |a: f64, b: f64| {
            chosen
                .iter()
                .find(|(x, _)| same_interval(*x, (a, b)))
                .map_or(
                    BurnForm {
                        frame: self.settings.burn_frame,
                        mass_flow_per_s: None,
                    },
                    |(_, f)| *f,
                )
        };
        let mut segments = make_segments(self.e, &self.raw.derivatives, bounds, guesses, &frame_of);
        let fitted = self.fitted_x0.borrow();
        for s in &mut segments {
            if let Some((_, x0)) = fitted.iter().find(|(k, _)| *k == (s.start, s.end)) {
                s.x0 = *x0;
            }
        }
        segments
    }

    /// Records the initial states of a solution's segments (see `fitted_x0`).
    fn remember_x0(&self, sol: &BatchSolution) {
        let mut fitted = self.fitted_x0.borrow_mut();
        for (k, x0) in sol.segments.iter().zip(&sol.x0) {
            match fitted.iter_mut().find(|(j, _)| j == k) {
                Some(entry) => entry.1 = *x0,
                None => fitted.push((*k, *x0)),
            }
        }
    }

    /// Stage 3: the segments with candidates fitted with the edges held (linear in the burn
    /// accelerations, so it converges in two or three iterations); the burns whose Wald test
    /// (covariance inflated by the detector's scale) passes are kept.
    fn confirm(
        &self,
        bounds: &[(usize, usize)],
        guesses: Vec<(f64, f64)>,
        pass: usize,
        observer: &dyn Observer,
    ) -> Result<Vec<(f64, f64)>, InverseError> {
        let busy: Vec<Segment> = self
            .segments(bounds, &guesses)
            .into_iter()
            .filter(|s| !s.burns.is_empty())
            .collect();
        if busy.is_empty() {
            return Ok(guesses);
        }
        observer.stage(&format!("burn confirmation, pass {}", pass + 1));
        let held = batch::fit_with(
            self.e,
            self.known,
            &busy,
            &self.settings.forced,
            &self.held_edges(),
            Some(&self.memo),
        )?;
        self.remember_x0(&held);
        Ok(held
            .burns
            .iter()
            .flatten()
            .filter(|b| self.significant(b))
            .map(|b| (b.burn.start_s, b.burn.stop_s))
            .collect())
    }

    /// The (start, stop) of a solution's significant burns when some burn is not; None when
    /// every one is.
    fn failing_dropped(&self, sol: &BatchSolution) -> Option<Vec<(f64, f64)>> {
        let burns = || sol.burns.iter().flatten();
        if burns().all(|b| self.significant(b)) {
            return None;
        }
        Some(
            burns()
                .filter(|b| self.significant(b))
                .map(|b| (b.burn.start_s, b.burn.stop_s))
                .collect(),
        )
    }

    /// Stage 4, first half: the edges, on local windows of one orbital period either side of
    /// each group of burns (a long segment lets the known model's errors pull the edges).
    fn refine_edges(&self, guesses: &[(f64, f64)]) -> Vec<Edges> {
        let edges = refine_edges(
            self.e,
            self.known,
            &self.raw.derivatives,
            guesses,
            self.period_s,
            self.raw.window_s,
            self.settings,
        );
        self.burn_frames.borrow_mut().extend(edges.iter().map(|x| {
            (
                x.edges,
                BurnForm {
                    frame: x.frame,
                    mass_flow_per_s: x.mass_flow_per_s,
                },
            )
        }));
        edges
    }

    /// Stage 4's edge search with its burns distinct: edges of different groups that
    /// overlap describe one burn (see [`distinct_burns`]), which is fitted once more as one
    /// burn over their union (a long burn whose detected pieces lie more than a period
    /// apart, one piece's widened window reaching the other, keeps its whole length); what
    /// still overlaps after that is dropped by [`distinct_burns`].
    fn refine_distinct(&self, guesses: &[(f64, f64)]) -> Vec<Edges> {
        let edges = self.refine_edges(guesses);
        let clusters = overlapping_clusters(&edges);
        if clusters.is_empty() || edges.len() != guesses.len() {
            return distinct_burns(edges, guesses);
        }
        let unions: Vec<(f64, f64)> = clusters.iter().map(|c| c.1).collect();
        let clustered: Vec<usize> = clusters.iter().flat_map(|c| c.0.iter().copied()).collect();
        let mut out: Vec<(Edges, (f64, f64))> = edges
            .into_iter()
            .zip(guesses.iter().copied())
            .enumerate()
            .filter(|(i, _)| !clustered.contains(i))
            .map(|(_, x)| x)
            .collect();
        // (The refitted burns' groups numbered after the guesses', so that each group's
        // local fit is still counted once by `merge_holds`.)
        for (mut e, u) in self.refine_edges(&unions).into_iter().zip(unions) {
            e.group += guesses.len();
            out.push((e, u));
        }
        out.sort_by(|a, b| a.0.edges.0.total_cmp(&b.0.edges.0));
        let (edges, guesses): (Vec<Edges>, Vec<(f64, f64)>) = out.into_iter().unzip();
        distinct_burns(edges, &guesses)
    }

    /// Stage 4, second half: the whole arc with the edges held where the local fits put
    /// them; burns no longer significant with their edges estimated are dropped and the arc
    /// fitted again without them.
    fn fit_held(
        &self,
        bounds: &[(usize, usize)],
        guesses: &[(f64, f64)],
        edges: &[Edges],
    ) -> Result<BatchSolution, InverseError> {
        let fit = |guesses: &[(f64, f64)]| -> Result<BatchSolution, InverseError> {
            // Each burn starts from the acceleration its edge search estimated (in the
            // same frame): from zero the first Gauss-Newton iteration only finds it (on the
            // ISS OEM the arc's residual starts at 8e3 km^2 and falls to 2.3 in one step).
            let mut segments = self.segments(bounds, guesses);
            for b in segments.iter_mut().flat_map(|s| s.burns.iter_mut()) {
                if let Some(x) = edges
                    .iter()
                    .find(|x| same_interval(x.edges, (b.start_s, b.stop_s)) && x.frame == b.frame)
                {
                    b.accel_km_s2 = x.accel;
                }
            }
            let mut sol = batch::fit_with(
                self.e,
                self.known,
                &segments,
                &self.settings.forced,
                &self.held_edges(),
                Some(&self.memo),
            )?;
            attach_edges(&mut sol, edges);
            self.remember_x0(&sol);
            Ok(sol)
        };
        let sol = fit(guesses)?;
        match self.failing_dropped(&sol) {
            None => Ok(sol),
            Some(kept) => fit(&kept),
        }
    }

    /// [`smooth_about`] the solution, or the last smoothing when it was about the same orbit.
    fn smooth_about(&self, sol: &BatchSolution) -> Result<Vec<SmoothTrajectory>, InverseError> {
        let key = orbit_key(sol);
        if let Some((k, fits)) = self.smoothed.borrow().as_ref()
            && *k == key
        {
            return Ok(fits.clone());
        }
        let fits = smooth_about(self.e, sol, self.known, self.settings)?;
        *self.smoothed.borrow_mut() = Some((key, fits.clone()));
        Ok(fits)
    }

    /// The fits about `sol` for their last use: taken from the cache (which is left empty),
    /// else computed.
    fn take_smoothed(&self, sol: &BatchSolution) -> Result<Vec<SmoothTrajectory>, InverseError> {
        let cached = self.smoothed.borrow_mut().take();
        match cached {
            Some((k, fits)) if k == orbit_key(sol) => Ok(fits),
            // A cache about another orbit goes before the new fits are made.
            stale => {
                drop(stale);
                smooth_about(self.e, sol, self.known, self.settings)
            }
        }
    }

    /// Stage 5: the residual smoothed about the batch orbit and searched again, away from
    /// the kept burns (a margin either side).
    fn search_remainder(
        &self,
        sol: &BatchSolution,
        kept: &[(f64, f64)],
    ) -> Result<Detection, InverseError> {
        let n = self.t.len();
        let fits = self.smooth_about(sol)?;
        let rem = evidence(self.e, self.known, &fits, Some(&sol.a_hidden));
        let exclude: Vec<bool> = self
            .t
            .iter()
            .map(|x| {
                kept.iter()
                    .any(|(a, b)| *x >= a - self.margin_s && *x <= b + self.margin_s)
            })
            .collect();
        let rtn: Vec<Vector3<f64>> = (0..n)
            .map(|i| self.frames[i].transpose() * rem.hidden[i])
            .collect();
        let sigma: Vec<Vector3<f64>> = (0..n)
            .map(|i| sigma_to_rtn(&self.frames[i], &rem.sigma[i]))
            .collect();
        Ok(self.detect(&rtn, &sigma, rem.window_s, &exclude))
    }

    /// Stage 6: forward selection of the candidate forces with the burns in the model (their
    /// edges where the burn fit put them); returns the attribution and the solution with the
    /// retained forces.
    fn attribute(
        &self,
        mut sol: BatchSolution,
        edges: &[Edges],
    ) -> Result<(Vec<attribute::Attribution>, BatchSolution), InverseError> {
        let candidates = attribution_candidates(self.settings, &self.raw.derivatives);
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
            self.e,
            self.known,
            &segments,
            &sol,
            &self.settings.forced,
            &candidates,
            self.settings.attribution_level,
            &self.held_edges(),
        )?;
        if let Some(s) = retained {
            sol = s;
            attach_edges(&mut sol, edges);
        }
        Ok((attribution, sol))
    }

    /// A manoeuvre of a burn held in VNC or inertial axes: its acceleration, direction and
    /// sigmas turned into the RTN axes of the orbit at the burn's middle.
    fn to_rtn(&self, sol: &BatchSolution, m: &mut Manoeuvre) {
        let mid = 0.5 * (m.start_s + m.stop_s);
        let i = self.t.partition_point(|x| *x < mid).min(self.t.len() - 1);
        let (r, v) = (sol.r[i], sol.v[i]);
        let (Some(f), Some(q)) = (m.frame.axes(&r, &v), LocalFrame::Rtn.axes(&r, &v)) else {
            return;
        };
        let rot = q.transpose() * f;
        let a = rot * Vector3::from(m.accel_frame_km_s2);
        let sigma = sigma_to_rtn(&rot.transpose(), &Vector3::from(m.sigma_accel_rtn_km_s2));
        let dir = if a.norm() > 0.0 { a / a.norm() } else { a };
        m.accel_rtn_km_s2 = [a.x, a.y, a.z];
        m.direction_rtn = [dir.x, dir.y, dir.z];
        m.sigma_accel_rtn_km_s2 = [sigma.x, sigma.y, sigma.z];
    }

    /// The residual summary: the batch's figures, the sample statistics outside manoeuvres,
    /// and what neither the known model nor the parametric part explains, with the warning
    /// when that is above [`super::result::MODEL_WARNING_RATIO`].
    fn summarise(
        &self,
        sol: &BatchSolution,
        samples: &[AccelSample],
        remainder: &[adaptive::RemainderSample],
        attribution: &[attribute::Attribution],
    ) -> ResidualSummary {
        let retained = super::result::retained_names(attribution);
        let mut sum = [0.0; 3];
        let mut rem = [0.0; 3];
        let mut count = 0usize;
        // The raw estimate smears a burn over its window: samples within one raw window of a
        // manoeuvre sample say nothing of the model's completeness.
        let burn_times: Vec<f64> = (0..samples.len())
            .filter(|&i| samples[i].manoeuvre.is_some())
            .map(|i| self.e.t_s(i))
            .collect();
        let near_burn = |t: f64| {
            let k = burn_times.partition_point(|&b| b < t);
            [k.checked_sub(1), Some(k)]
                .into_iter()
                .flatten()
                .filter_map(|k| burn_times.get(k))
                .any(|&b| (b - t).abs() <= self.raw.window_s)
        };
        for (i, s) in samples.iter().enumerate() {
            if s.manoeuvre.is_some() || near_burn(self.e.t_s(i)) {
                continue;
            }
            let parametric = self.frames[i].transpose() * sol.a_hidden[i];
            for j in 0..3 {
                sum[j] += ((s.raw_rtn[j] - parametric[j]) / s.raw_sigma_rtn[j].max(1e-300)).powi(2);
                rem[j] += remainder[i].z_rtn[j].powi(2);
            }
            count += 1;
        }
        let unexplained = sum.map(|x| (x / count.max(1) as f64).sqrt());
        let remainder_ratio = rem.map(|x| (x / count.max(1) as f64).sqrt());
        let worst = [0, 1, 2].map(|j| unexplained[j].max(remainder_ratio[j]));
        let perigee = super::result::perigee_altitude_km(&self.raw.derivatives);
        ResidualSummary {
            position_rms_km: (sol.sse_km2 / sol.observations as f64).sqrt(),
            sigma_post_km: sol.sigma_post_km,
            batch_iterations: Some(sol.iterations),
            batch_parameters: Some(sol.parameters),
            observations: sol.observations,
            unexplained_rms_over_sigma_rtn: Some(unexplained),
            remainder_rms_over_sigma_rtn: Some(remainder_ratio),
            model_warning: super::result::model_warning(
                &self.known.name(),
                &retained,
                perigee,
                worst,
            ),
            ..summarise_samples(samples, |s| s.manoeuvre.is_none())
        }
    }

    /// Stage 7: the best estimate per sample (the burn inside burns, elsewhere the retained
    /// models plus the smoothed remainder), the curvature history and the manoeuvres.
    fn best_estimate(
        &self,
        sol: BatchSolution,
        attribution: Vec<attribute::Attribution>,
        detection: Vec<Detection>,
    ) -> Result<ArcAnalysis, InverseError> {
        let (e, n, t) = (self.e, self.t.len(), &self.t);
        // The curvature history of the orbit smoothed about the batch solution (its
        // derivatives only: the best estimate itself comes from the adaptive remainder). The
        // fits, their derivatives and the cache go before the remainder's local fits: the
        // analysis' last use of them, and its peak heap.
        let hist = {
            let fits = self.take_smoothed(&sol)?;
            let smoothed: Vec<Derivatives> = fits.iter().flat_map(|f| f.samples_par()).collect();
            curvature::from_derivatives(&e.object, &e.frame.name, &smoothed)
        };
        let manoeuvres: Vec<Manoeuvre> = sol
            .burns
            .iter()
            .flatten()
            .map(|b| {
                let mut m = manoeuvre(e, b, self.tests, self.inflation);
                if b.burn.frame != LocalFrame::Rtn {
                    self.to_rtn(&sol, &mut m);
                }
                m
            })
            .collect();
        let burn_index: Vec<(usize, usize)> = sol
            .burns
            .iter()
            .enumerate()
            .flat_map(|(s, list)| (0..list.len()).map(move |b| (s, b)))
            .collect();
        let remainder = adaptive::remainder(
            e,
            self.known,
            &sol,
            self.raw.noise.sigma_km,
            &self.settings.adaptive,
            &self.settings.batch.integrator,
        )?;
        let mut samples = Vec::with_capacity(n);
        for i in 0..n {
            let man = sol.active_burn[i].and_then(|sb| burn_index.iter().position(|x| *x == sb));
            let rem = &remainder[i];
            let edge_var = edge_variance(&sol, i, t[i]);
            // A significant remainder is fitted to the positions less the parametric part, so
            // it absorbs that part's error: its own variance is the estimate's. Elsewhere the
            // estimate is the parametric part, with its variance; where no parametric term
            // acts (nothing retained, no burn) that is zero by construction, and the sigma is
            // the remainder's at its chosen window: the size of what could remain unseen.
            let parametric = burn_variance(&sol, i, t[i]);
            let var = if rem.significant || parametric == Vector3::zeros() {
                rem.cov.diagonal()
            } else {
                parametric
            } + edge_var;
            let a = sol.a_hidden[i] + rem.a;
            let mut sample = self.raw.sample(
                e,
                i,
                &hist,
                &self.frames[i],
                (a, var.map(|x| x.max(0.0).sqrt())),
                SampleFlags::of_curvature(&hist.samples[i]),
                man,
            );
            sample.window_s = Some(rem.window_s);
            sample.remainder_significant = Some(rem.significant);
            sample.oc_rtn_km = self.frames[i].transpose() * (e.positions[i] - sol.r[i]);
            samples.push(sample);
        }
        let residual = self.summarise(&sol, &samples, &remainder, &attribution);
        Ok(ArcAnalysis {
            object: e.object.clone(),
            frame: e.frame.name.clone(),
            origin: e.origin,
            mode: Mode::ReferenceOrbit,
            samples,
            curvature: hist,
            manoeuvres,
            attribution,
            detection,
            noise: self.raw.noise.clone(),
            residual,
            segments_s: sol
                .segments
                .iter()
                .map(|(a, b)| (t[*a], t[*b - 1]))
                .collect(),
            window_s: self.raw.window_s,
        })
    }
}

/// What fixes a batch solution's orbit: its segments, their initial states, the burns
/// (edges, acceleration, frame, mass flow) and the empirical forces' values, as numbers.
fn orbit_key(sol: &BatchSolution) -> Vec<f64> {
    let mut key = Vec::new();
    for ((a, b), x0) in sol.segments.iter().zip(&sol.x0) {
        key.extend([*a as f64, *b as f64]);
        key.extend(x0.iter());
    }
    for b in sol.burns.iter().flatten() {
        let burn = &b.burn;
        key.extend([burn.start_s, burn.stop_s, burn.frame as u8 as f64]);
        key.extend(burn.accel_km_s2);
        key.push(burn.mass_flow_per_s.unwrap_or(-1.0));
    }
    for x in &sol.empirical {
        key.push(x.model as u8 as f64);
        key.extend(&x.values);
    }
    key
}

/// Whether a pass that added the candidates `fresh` to the last pass' burns `last` and kept
/// `kept` (each list in time order) kept the same burns: as many, each overlapping its
/// counterpart, and no fresh candidate inside one (a fresh piece of a burn that the pass
/// joined to it, as an inertial burn that RTN detection saw in pieces, is a new estimate).
fn adds_nothing(last: &[(f64, f64)], kept: &[(f64, f64)], fresh: &[(f64, f64)]) -> bool {
    last.len() == kept.len()
        && last.iter().zip(kept).all(|(a, b)| overlap(*a, *b))
        && !fresh.iter().any(|f| kept.iter().any(|k| overlap(*f, *k)))
}

/// The (start, stop) of every burn of a solution, s.
fn burn_intervals(sol: &BatchSolution) -> Vec<(f64, f64)> {
    sol.burns
        .iter()
        .flatten()
        .map(|b| (b.burn.start_s, b.burn.stop_s))
        .collect()
}

/// The candidate forces attribution tests: the settings' candidates not already forced, drag
/// only when the arc comes below 1500 km altitude.
pub(crate) fn attribution_candidates(
    settings: &AnalyzeSettings,
    d: &[Derivatives],
) -> Vec<Empirical> {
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

/// How a burn is held in the fits: its frame, and its mass flow (a first guess, 1/s) when
/// it is estimated.
#[derive(Debug, Clone, Copy)]
struct BurnForm {
    frame: LocalFrame,
    mass_flow_per_s: Option<f64>,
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
    /// The frame the burn's acceleration is constant in: of the settings' `burn_frames`,
    /// the one whose local fit leaves the smallest residual (the same number of parameters
    /// in each, so the smallest residual is also the smallest BIC).
    frame: LocalFrame,
    /// The acceleration the local fit estimated, in `frame`, km/s^2.
    accel: [f64; 3],
    /// The local fit of the burn's group: the index of its first burn among the guesses,
    /// its residual sum of squares (km^2) and its degrees of freedom (None when the fit
    /// failed).
    group: usize,
    fit: Option<(f64, usize)>,
    /// The mass flow over the ignition mass, 1/s, when the local fits retained one (see
    /// `mass_flow_tested`).
    mass_flow_per_s: Option<f64>,
}

/// The clusters of edges joined by overlaps between different groups (each cluster's
/// members, in order, and the union of their intervals); edges that overlap no other group's
/// are in none.
fn overlapping_clusters(edges: &[Edges]) -> Vec<(Vec<usize>, (f64, f64))> {
    let n = edges.len();
    let mut root: Vec<usize> = (0..n).collect();
    fn find(root: &mut [usize], mut i: usize) -> usize {
        while root[i] != i {
            root[i] = root[root[i]];
            i = root[i];
        }
        i
    }
    for i in 0..n {
        for j in i + 1..n {
            if edges[i].group != edges[j].group && overlap(edges[i].edges, edges[j].edges) {
                let (a, b) = (find(&mut root, i), find(&mut root, j));
                root[a.max(b)] = a.min(b);
            }
        }
    }
    let mut clusters: Vec<(Vec<usize>, (f64, f64))> = Vec::new();
    for i in 0..n {
        let r = find(&mut root, i);
        if r == i {
            let members: Vec<usize> = (0..n).filter(|&k| find(&mut root, k) == i).collect();
            if members.len() > 1 {
                let start = members
                    .iter()
                    .map(|&k| edges[k].edges.0)
                    .fold(f64::INFINITY, f64::min);
                let stop = members
                    .iter()
                    .map(|&k| edges[k].edges.1)
                    .fold(f64::NEG_INFINITY, f64::max);
                clusters.push((members, (start, stop)));
            }
        }
    }
    clusters
}

/// Edges of different local fits (groups) that overlap describe one burn: a candidate's
/// window, widened past an edge its fit pinned on the window's end, can take in a
/// neighbouring burn, and its edges then converge on that burn instead of its own. (On the
/// ISS OEM a candidate of model error 6,100 s after the reboost did so after a change of
/// rounding in the edge fits' normal matrix; the arc's fit, given two burns on one interval,
/// could tell neither apart, dropped both and lost the reboost.) [`ArcRun::refine_distinct`]
/// fits such a cluster again as one burn over its union; what overlaps still is settled
/// here: of overlapping edges, those that moved least from their guess (`guesses`, one per
/// edge) stand, the others are dropped; overlaps within one group, fitted together, are
/// left to that fit.
fn distinct_burns(edges: Vec<Edges>, guesses: &[(f64, f64)]) -> Vec<Edges> {
    if edges.len() != guesses.len() {
        return edges;
    }
    let moved = |i: usize| {
        let (e, g) = (edges[i].edges, guesses[i]);
        (e.0 - g.0).abs() + (e.1 - g.1).abs()
    };
    let mut order: Vec<usize> = (0..edges.len()).collect();
    order.sort_by(|&a, &b| moved(a).total_cmp(&moved(b)).then(a.cmp(&b)));
    let mut keep = vec![false; edges.len()];
    for &i in &order {
        keep[i] = !(0..edges.len()).any(|j| {
            keep[j] && edges[j].group != edges[i].group && overlap(edges[i].edges, edges[j].edges)
        });
    }
    edges
        .into_iter()
        .zip(keep)
        .filter_map(|(e, k)| k.then_some(e))
        .collect()
}

/// Merges neighbouring burns that are one burn cut in pieces: the same frame, a gap below
/// `gap_s` (or below three of their edge sigmas) and accelerations that agree within five
/// sigmas of their difference on every axis. (A long burn that the RTN detection saw as
/// changing, e.g. one held inertially, is confirmed in pieces.) Returns the merged guesses
/// when anything merged.
fn merge_pieces(edges: &[Edges], gap_s: f64) -> Option<Vec<(f64, f64)>> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut merged = false;
    let mut k = 0;
    while k < edges.len() {
        let (start, mut stop) = edges[k].edges;
        let mut last = k;
        while last + 1 < edges.len() {
            let (a, b) = (&edges[last], &edges[last + 1]);
            let (Some(ca), Some(cb)) = (a.covariance, b.covariance) else {
                break;
            };
            let edge_sigma = ca[(4, 4)].max(0.0).sqrt() + cb[(3, 3)].max(0.0).sqrt();
            let close = b.edges.0 - a.edges.1 <= gap_s.max(3.0 * edge_sigma);
            let agree = (0..3).all(|i| {
                let s = (ca[(i, i)] + cb[(i, i)]).max(0.0).sqrt();
                (a.accel[i] - b.accel[i]).abs() <= 5.0 * s
            });
            let same_form =
                a.frame == b.frame && a.mass_flow_per_s.is_none() && b.mass_flow_per_s.is_none();
            if !(close && agree && same_form) {
                break;
            }
            stop = b.edges.1;
            last += 1;
            merged = true;
        }
        out.push((start, stop));
        k = last + 1;
    }
    merged.then_some(out)
}

/// Whether burns merged by [`merge_pieces`] fit as well as their pieces: the local fits'
/// pooled residual variance (sum of SSE over sum of degrees of freedom, over each call's
/// groups) with the merged burns is not above the pieces' by more than the F test at `level`
/// allows. The merged burns are the pieces' model with fewer parameters over about the same
/// windows; where they do not fit (on the ISS OEM, pieces whose edge sigmas were long made
/// one 4-hour burn whose residual was 2,000 times the pieces'), the pieces stand. A fit that
/// failed on either side keeps the pieces.
fn merge_holds(pieces: &[Edges], joined: &[Edges], level: f64) -> bool {
    let pooled = |edges: &[Edges]| -> Option<(f64, usize)> {
        let mut seen = Vec::new();
        let (mut sse, mut dof) = (0.0, 0);
        for e in edges {
            let (s, d) = e.fit?;
            if !seen.contains(&e.group) {
                seen.push(e.group);
                sse += s;
                dof += d;
            }
        }
        (dof > 0).then_some((sse, dof))
    };
    let (Some((sp, dp)), Some((sj, dj))) = (pooled(pieces), pooled(joined)) else {
        return false;
    };
    let ratio = (sj / dj as f64) / (sp / dp as f64).max(f64::MIN_POSITIVE);
    let critical = FisherSnedecor::new(dj as f64, dp as f64)
        .map(|d| d.inverse_cdf(1.0 - level))
        .unwrap_or(f64::INFINITY);
    ratio <= critical
}

/// The adequacy test of a fit's part: the p-value of `chi2` with `dof` degrees of freedom
/// (upper tail), and the factor its sigmas are widened by: sqrt(chi2 / dof) (the Birge
/// ratio) when the test fails at `level`, else 1.
fn adequacy_scale(chi2: f64, dof: f64, level: f64) -> (f64, f64) {
    let p = ChiSquared::new(dof).map_or(1.0, |d| d.sf(chi2));
    let scale = if p < level && chi2 > dof {
        (chi2 / dof).sqrt()
    } else {
        1.0
    };
    (p, scale)
}

/// The lower quartile of the chi-square distribution with one degree of freedom.
const CHI2_1_Q25: f64 = 0.101_531;

/// The times a local edge window is widened past an edge pinned on its end (see
/// `refine_edges`). Each widening adds an orbital period on the pinned side, which covered
/// the inertial arc's burn (seed 101: RTN detection saw 22 min of it); sixteen let a weak
/// candidate of model error on the 12-h Sentinel-3A cut grow its window, each fit costlier
/// than the last (8 CPU-minutes, 2.4 GB, against 1m51 with one).
const MAX_WIDENINGS: usize = 1;

/// A guessed burn over at most this many samples is not resolved by the sampling (see
/// `refine_edges`).
const UNRESOLVED_SAMPLES: usize = 6;

/// Estimates the edges of the burns on windows of `period` either side of each group of
/// burns, a burn joining the group when it starts within `period` of the group's last
/// burn's end, inside that burn's window (one batch segment per group, edges free).
fn refine_edges(
    e: &Ephemeris,
    known: &Dynamics,
    d: &[Derivatives],
    guesses: &[(f64, f64)],
    period: f64,
    raw_window_s: f64,
    settings: &AnalyzeSettings,
) -> Vec<Edges> {
    let n = e.len();
    let t0 = e.t_s(0);
    let t1 = e.t_s(n - 1);
    let mut groups = Vec::new();
    let mut k = 0;
    while k < guesses.len() {
        let mut last = k;
        while last + 1 < guesses.len() && guesses[last + 1].0 <= guesses[last].1 + period {
            last += 1;
        }
        groups.push((k, last));
        k = last + 1;
    }
    // The groups are independent (each its own window and fits, from the guesses alone):
    // fitted in parallel, their edges in the groups' order.
    let per_group = |&(k, last): &(usize, usize)| -> Vec<Edges> {
        let mut out: Vec<Edges> = Vec::with_capacity(last + 1 - k);
        // The window is widened past an edge that the fit pins on its end (a burn longer than
        // the detector's first piece of it, e.g. one held inertially that RTN detection saw
        // only in part: its stop at the window's end left the burn unfitted), at most
        // MAX_WIDENINGS times. The mass flow is tried on the last window's fit only.
        let mut group: Vec<(f64, f64)> = guesses[k..=last].to_vec();
        let mut widenings = 0;
        let mut frames = vec![settings.burn_frame];
        for f in &settings.burn_frames {
            if !frames.contains(f) {
                frames.push(*f);
            }
        }
        let best = loop {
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
                    .map(|(a, b)| Burn::constant(*a, *b, settings.burn_frame, [0.0; 3]))
                    .collect(),
            };
            // The edges of a burn that ends in a sampling gap trade against its acceleration
            // and converge slowly: the last iterate stands after 50 iterations.
            let local_settings = BatchSettings {
                max_iterations: 50,
                accept_unconverged: true,
                ..settings.batch.clone()
            };
            let fit_below = |segment: &Segment, target: Option<f64>| {
                batch::fit(
                    &local,
                    known,
                    std::slice::from_ref(segment),
                    &settings.forced,
                    &BatchSettings {
                        abandon_above_km2: target,
                        ..local_settings.clone()
                    },
                )
                .ok()
            };
            let fit = |segment: &Segment| fit_below(segment, None);
            // A burn that neither the raw estimate nor the sampling resolves (guessed shorter
            // than the raw window and over a few samples) may be an impulse between two samples: the fit from the guessed interval then shrinks
            // it slowly (each edge crossing a sample bends the residual), so it also starts from
            // one sample step at the guess's centre, and the smallest residual decides.
            let step = local.step_stats().map_or(1.0, |s| s.median_s);
            let mut starts = vec![segment.clone()];
            let times = local.times_s();
            let unresolved = |a: f64, b: f64| {
                b - a <= raw_window_s
                    && times.iter().filter(|t| **t > a && **t < b).count() <= UNRESOLVED_SAMPLES
            };
            if widenings == 0 && group.iter().any(|(a, b)| unresolved(*a, *b)) {
                let mut short = segment.clone();
                for b in &mut short.burns {
                    if unresolved(b.start_s, b.stop_s) {
                        let centre = 0.5 * (b.start_s + b.stop_s);
                        b.start_s = (centre - 0.5 * step).max(w0);
                        b.stop_s = (centre + 0.5 * step).min(w1);
                    }
                }
                // (A guess of one sample step about its centre already is that start.)
                if short.burns != segment.burns {
                    starts.push(short);
                }
            }
            // The main frame from the guessed interval first; then, in parallel, the other
            // frames and the short start (in the main frame only: a frame is not told apart on
            // a burn of one sample step), each abandoned when it cannot get below the first's
            // residual (it would not be chosen).
            let with_frame = |start: &Segment, f: LocalFrame| {
                let mut segment = start.clone();
                for b in &mut segment.burns {
                    b.frame = f;
                }
                segment
            };
            let first = with_frame(&starts[0], frames[0]);
            let mut fits: Vec<(BatchSolution, Segment, bool)> = Vec::new();
            if let Some(sol) = fit(&first) {
                fits.push((sol, first, false));
            }
            let target = fits.first().filter(|f| f.0.converged).map(|f| f.0.sse_km2);
            let rest: Vec<Segment> = frames[1..]
                .iter()
                .map(|f| with_frame(&starts[0], *f))
                .chain(starts[1..].iter().map(|s| with_frame(s, frames[0])))
                .collect();
            let solved: Vec<Option<BatchSolution>> = rest
                .par_iter()
                .map(|segment| fit_below(segment, target))
                .collect();
            for (sol, segment) in solved.into_iter().zip(rest) {
                if let Some(sol) = sol {
                    fits.push((sol, segment, false));
                }
            }
            // An iterate that has not converged is no minimum: the smallest such residual, while
            // it is below every converged one, is resumed once from where it stopped (edges that
            // cross a dense stretch of samples can take longer). Resuming every frame's fit
            // doubled the cost of the edge search for nothing.
            for _ in 0..fits.len() {
                let best_converged = fits
                    .iter()
                    .filter(|(s, _, _)| s.converged)
                    .map(|(s, _, _)| s.sse_km2)
                    .fold(f64::INFINITY, f64::min);
                let Some((sol, segment, resumed)) = fits
                    .iter_mut()
                    .filter(|(s, _, r)| !s.converged && !*r && s.sse_km2 < best_converged)
                    .min_by(|a, b| a.0.sse_km2.total_cmp(&b.0.sse_km2))
                else {
                    break;
                };
                *resumed = true;
                for (b, x) in segment.burns.iter_mut().zip(&sol.burns[0]) {
                    (b.start_s, b.stop_s) = (x.burn.start_s, x.burn.stop_s);
                    b.accel_km_s2 = x.burn.accel_km_s2;
                }
                segment.x0 = sol.x0[0];
                if let Some(again) = fit(segment)
                    && (again.converged || again.sse_km2 < sol.sse_km2)
                {
                    *sol = again;
                }
            }
            // The smallest residual among the converged fits (a frame's unconverged iterate is no
            // minimum to compare); among all when none converged.
            let any_converged = fits.iter().any(|f| f.0.converged);
            let best = fits
                .into_iter()
                .map(|f| f.0)
                .filter(|f| f.converged || !any_converged)
                .min_by(|a, b| a.sse_km2.total_cmp(&b.sse_km2));
            let pinned = best.as_ref().is_some_and(|sol| {
                let mut moved = false;
                for (g, b) in group.iter_mut().zip(&sol.burns[0]) {
                    if b.burn.stop_s >= w1 - step && w1 < t1 - step {
                        *g = (g.0, w1);
                        moved = true;
                    }
                    if b.burn.start_s <= w0 + step && w0 > t0 + step {
                        *g = (w0, g.1);
                        moved = true;
                    }
                }
                moved
            });
            if !pinned || widenings == MAX_WIDENINGS {
                break best.map(|sol| {
                    let resolved = |b: &batch::BurnEstimate| {
                        settings.mass_flow
                            && !unresolved(b.burn.start_s, b.burn.stop_s)
                            && wald(b, 1.0, 1.0).0 >= MASS_FLOW_MIN_WALD
                    };
                    mass_flow_tested(sol, resolved, &fit)
                });
            }
            // A widened window is fitted in the frame the pinned fit chose, from the guesses
            // alone (each widening costs one fit, not one per frame and start).
            if let Some(f) = best.as_ref().and_then(|sol| sol.burns[0].first()) {
                frames = vec![f.burn.frame];
            }
            widenings += 1;
        };
        match best {
            Some(sol) => out.extend(sol.burns[0].iter().map(|b| Edges {
                group: k,
                fit: Some((sol.sse_km2, sol.observations - sol.parameters)),
                edges: (b.burn.start_s, b.burn.stop_s),
                covariance: Some(b.covariance),
                converged: sol.converged,
                frame: b.burn.frame,
                accel: b.burn.accel_km_s2,
                mass_flow_per_s: b.burn.mass_flow_per_s,
            })),
            None => out.extend(group.iter().map(|g| Edges {
                group: k,
                fit: None,
                edges: *g,
                covariance: None,
                converged: false,
                frame: settings.burn_frame,
                accel: [0.0; 3],
                mass_flow_per_s: None,
            })),
        }
        out
    };
    groups
        .par_iter()
        .map(per_group)
        .collect::<Vec<_>>()
        .into_iter()
        .flatten()
        .collect()
}

/// The mass flow's model choice: kept when beta / sigma exceeds this, sqrt(2), where it
/// lowers Akaike's criterion (chi2 falls by more than 2 for one parameter). The mass flow
/// describes a burn, it claims nothing new: the criterion is the one of estimation accuracy,
/// not a detection test. (At the attribution level, 3.09 one-sided, the 3-h 0.1 N arc at
/// Isp 1500 s, z ~ 2.7, kept its constant fit, whose bias left the in-burn rms(error/sigma)
/// at 1.38 pooled over 8 seeds, 0.87 with this rule, 0.82 for the same arc without mass
/// flow; `fixtures/burn-calibration.sh`.)
const MASS_FLOW_Z: f64 = std::f64::consts::SQRT_2;

/// A burn's mass flow is tried only when its acceleration stands this far above its sigma
/// (Wald statistic |a|^2 / sigma^2, so 100 sigmas): a mass flow changes the acceleration by
/// beta T, 1e-4 to 1e-2 of it, which a weaker burn cannot show. (A weak candidate of model
/// error, hours long on a precise real orbit, made the trial's fit run 4x longer for
/// nothing.)
const MASS_FLOW_MIN_WALD: f64 = 1e4;

/// The mass flow as a model choice: the local solution `sol` fitted again with a mass-flow
/// parameter on each resolved burn (`resolved`); a burn keeps it when its estimate is
/// positive (a thrusting engine only loses mass) and beta / sigma exceeds [`MASS_FLOW_Z`].
/// When only some pass, the fit is made once more with theirs alone. Returns `sol`
/// unchanged when none passes or a fit fails.
fn mass_flow_tested(
    sol: BatchSolution,
    resolved: impl Fn(&batch::BurnEstimate) -> bool,
    fit: &dyn Fn(&Segment) -> Option<BatchSolution>,
) -> BatchSolution {
    let z = MASS_FLOW_Z;
    let segment_of = |sol: &BatchSolution, flow: &dyn Fn(usize, &Burn) -> bool| Segment {
        start: sol.segments[0].0,
        end: sol.segments[0].1,
        x0: sol.x0[0],
        burns: sol.burns[0]
            .iter()
            .enumerate()
            .map(|(k, b)| Burn {
                mass_flow_per_s: flow(k, &b.burn).then(|| b.burn.mass_flow_per_s.unwrap_or(0.0)),
                ..b.burn
            })
            .collect(),
    };
    let tried: Vec<bool> = sol.burns[0].iter().map(&resolved).collect();
    if !tried.iter().any(|x| *x) {
        return sol;
    }
    let Some(trial) = fit(&segment_of(&sol, &|k, _| tried[k])) else {
        return sol;
    };
    let passes = |b: &batch::BurnEstimate| match (b.burn.mass_flow_per_s, b.sigma_mass_flow_per_s) {
        (Some(beta), Some(sigma)) => beta > 0.0 && sigma > 0.0 && beta / sigma > z,
        _ => false,
    };
    let kept: Vec<bool> = trial.burns[0].iter().map(passes).collect();
    if !kept.iter().any(|k| *k) {
        return sol;
    }
    if kept == tried {
        return trial;
    }
    fit(&segment_of(&trial, &|k, _| kept[k])).unwrap_or(sol)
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
    frame_of: &dyn Fn(f64, f64) -> BurnForm,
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
                    .map(|(s, p)| {
                        let form = frame_of(*s, *p);
                        Burn {
                            mass_flow_per_s: form.mass_flow_per_s,
                            ..Burn::constant(s.max(t0), p.min(t1), form.frame, [0.0; 3])
                        }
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
    // The segments are independent: smoothed in parallel, kept in order (the first
    // failing segment's error). They tile the solution's samples from its first segment's
    // start.
    let first = sol.segments.first().map_or(0, |s| s.0);
    sol.segments
        .par_iter()
        .map(|&(a, b)| {
            let at = a - first;
            let part = e.slice(a, b);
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
            reference::smooth_residual(&part, reference, &settings.fit, &settings.reference)
                .map_err(InverseError::from)
        })
        .collect::<Vec<_>>()
        .into_iter()
        .collect()
}

/// Wald statistic of a burn's acceleration and its scan-corrected p-value. A burn whose
/// effect on the positions is below the input's noise floor ([`crate::fit::NoiseFloor`]) gets
/// p = 1: no statistic makes rounding or integrator error significant.
pub(crate) fn wald(b: &batch::BurnEstimate, tests: f64, inflation: f64) -> (f64, f64) {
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

/// The Wald test of a burn's delta-V a (stop - start) with the covariance of the local
/// joint fit of its acceleration and edges, corrected like [`wald`]: with its edges uncertain
/// a short burn's acceleration can be large while its delta-V, the quantity the data tell,
/// is not told from zero. 0 (no test) without a joint covariance.
fn delta_v_wald(b: &batch::BurnEstimate, tests: f64, inflation: f64) -> f64 {
    let Some(c) = &b.joint_covariance else {
        return 0.0;
    };
    let a = Vector3::from(b.burn.accel_km_s2) * b.burn.delta_v_factor();
    let duration = b.burn.stop_s - b.burn.start_s;
    let mut j = nalgebra::SMatrix::<f64, 3, 5>::zeros();
    for k in 0..3 {
        j[(k, k)] = duration;
        j[(k, 3)] = -a[k];
        j[(k, 4)] = a[k];
    }
    let v = j * c * j.transpose();
    let dv = a * duration;
    let w = match v.try_inverse() {
        Some(vi) => (dv.transpose() * vi * dv)[(0, 0)] / inflation,
        None => return 1.0,
    };
    (ChiSquared::new(3.0).expect("dof 3").sf(w) * tests).min(1.0)
}

pub(crate) fn manoeuvre(
    e: &Ephemeris,
    b: &batch::BurnEstimate,
    tests: f64,
    inflation: f64,
) -> Manoeuvre {
    let burn = &b.burn;
    // With mass flow the acceleration grows from its ignition value: the reported one is the
    // mean over the burn (delta-V over duration), factor f times the ignition value.
    let f = burn.delta_v_factor();
    let a0 = Vector3::from(burn.accel_km_s2);
    let a = a0 * f;
    let mag = a.norm();
    let dir = if mag > 0.0 { a / mag } else { a };
    // Every sigma widened by the burn's adequacy scale (the Wald test keeps the fit's).
    let c = b.joint_covariance.as_ref().unwrap_or(&b.covariance) * b.sigma_scale.powi(2);
    let ca = c.fixed_view::<3, 3>(0, 0).into_owned() * (f * f);
    let var_mag = (dir.transpose() * ca * dir)[(0, 0)].max(0.0);
    // Direction: the covariance of a projected on the plane normal to it, over |a|^2.
    let p = Matrix3::identity() - dir * dir.transpose();
    let var_dir = (p * ca * p).trace() / (mag * mag).max(1e-300);
    let duration = burn.stop_s - burn.start_s;
    let var_dur = (c[(3, 3)] + c[(4, 4)] - 2.0 * c[(3, 4)]).max(0.0);
    // dv = |a0| f T: gradient (dir f T, -|a|, +|a|) over (a0, start, stop), and the mass
    // flow's own part d(dv)/d(beta) sigma_beta, taken as independent of the rest.
    let g = nalgebra::Vector5::new(
        dir.x * duration * f,
        dir.y * duration * f,
        dir.z * duration * f,
        -mag,
        mag,
    );
    let sigma_beta = b.sigma_mass_flow_per_s.map(|x| x * b.sigma_scale);
    let var_flow = match (burn.mass_flow_per_s, sigma_beta) {
        (Some(beta), Some(sb)) => {
            let h = (1e-3 * sb).max(1e-12 / duration.max(1.0));
            let dv = |x: f64| {
                Burn {
                    mass_flow_per_s: Some(x.max(0.0)),
                    ..*burn
                }
                .delta_v_km_s()
            };
            let d = (dv(beta + h) - dv((beta - h).max(0.0))) / (beta + h - (beta - h).max(0.0));
            (d * sb).powi(2)
        }
        _ => 0.0,
    };
    let var_dv = (g.transpose() * c * g)[(0, 0)].max(0.0) + var_flow;
    let (w, p_value) = wald(b, tests, inflation);
    let sig = if p_value > 0.0 {
        Normal::standard().inverse_cdf(1.0 - 0.5 * p_value)
    } else {
        f64::INFINITY
    };
    let epoch_of = |ts: f64| time::add_ns(e.origin, (ts * 1e9).round() as i64);
    Manoeuvre {
        start_s: burn.start_s,
        stop_s: burn.stop_s,
        start_epoch: epoch_of(burn.start_s),
        stop_epoch: epoch_of(burn.stop_s),
        duration_s: duration,
        mean_accel_km_s2: mag,
        direction_rtn: [dir.x, dir.y, dir.z],
        accel_rtn_km_s2: [a.x, a.y, a.z],
        sigma_accel_rtn_km_s2: b.sigma_accel_km_s2.map(|x| x * f * b.sigma_scale),
        frame: burn.frame,
        accel_frame_km_s2: [a.x, a.y, a.z],
        delta_v_km_s: mag * duration,
        sigma_start_s: b.sigma_start_s * b.sigma_scale,
        sigma_stop_s: b.sigma_stop_s * b.sigma_scale,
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
        mass_flow_per_s: burn.mass_flow_per_s,
        sigma_mass_flow_per_s: sigma_beta,
        isp_s: burn
            .mass_flow_per_s
            .filter(|beta| *beta > 0.0)
            .map(|beta| a0.norm() * 1e3 / (beta * crate::dynamics::G0)),
        sigma_scale: b.sigma_scale,
        adequacy_p_value: b.adequacy_p_value,
    }
}

/// The variance per inertial axis, at time `t`, that the burns' edge uncertainties add: a
/// sample within an edge's sigma of it may fall on either side of the true edge, where the
/// acceleration is the burn's or nothing; with p the probability that the true edge lies on
/// the other side of `t` (normal edge error), the expected squared error is p a_burn^2.
fn edge_variance(sol: &BatchSolution, i: usize, t: f64) -> Vector3<f64> {
    let normal = Normal::standard();
    let mut var = Vector3::zeros();
    for list in &sol.burns {
        for b in list {
            for (edge, sigma) in [
                (b.burn.start_s, b.sigma_start_s),
                (b.burn.stop_s, b.sigma_stop_s),
            ] {
                if sigma.is_nan() || sigma <= 0.0 || (t - edge).abs() > 8.0 * sigma {
                    continue;
                }
                let p = normal.cdf(-(t - edge).abs() / sigma);
                let a = b.burn.accel_at(edge, &sol.r[i], &sol.v[i]);
                var += a.component_mul(&a) * p;
            }
        }
    }
    var
}

/// The variance per inertial axis of the parametric part at sample `i`: the held-edge
/// solution's, except that inside a burn whose edges a local joint fit estimated, the burn's
/// acceleration block is that fit's (acceleration and duration trade against each other
/// there; the held-edge covariance knows nothing of it).
fn burn_variance(sol: &BatchSolution, i: usize, t: f64) -> Vector3<f64> {
    let held = sol.sigma_hidden[i].component_mul(&sol.sigma_hidden[i]);
    let Some((s, b)) = sol.active_burn[i] else {
        return held;
    };
    let burn = &sol.burns[s][b];
    let scale2 = burn.sigma_scale.powi(2);
    let Some(m) = burn.burn.frame.axes(&sol.r[i], &sol.v[i]) else {
        return held;
    };
    // The acceleration block at this sample: the components' times the mass-flow growth.
    let g2 = burn.burn.growth(t).powi(2);
    let inertial = |c: &nalgebra::Matrix5<f64>| {
        let block = c.fixed_view::<3, 3>(0, 0).into_owned();
        (m * block * m.transpose()).diagonal() * g2
    };
    let own = inertial(&burn.covariance);
    let block = burn.joint_covariance.as_ref().map_or(own, inertial);
    // The held block replaced by the joint fit's, widened by the burn's adequacy scale.
    (held - own + block * scale2).map(|x| x.max(0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A converged RTN burn over `edges` of local fit `group`, without covariance or fit.
    fn edge(group: usize, edges: (f64, f64)) -> Edges {
        Edges {
            edges,
            covariance: None,
            converged: true,
            frame: LocalFrame::Rtn,
            accel: [0.0; 3],
            mass_flow_per_s: None,
            group,
            fit: None,
        }
    }

    /// A pass adds nothing when its fresh candidates fell and the burns are the last pass':
    /// the ISS OEM's second pass (its reboost re-estimated beside two candidates of model
    /// error, both dropped). Not when a fresh candidate joined a burn (the inertial fixture's
    /// second pass: three RTN pieces fitted as one burn over the first's), nor when a burn
    /// was added or dropped, nor when a burn moved off its last estimate.
    #[test]
    fn a_pass_whose_fresh_candidates_fall_adds_nothing() {
        let reboost = [(1_258_624.1, 1_258_853.1)];
        let again = [(1_258_629.3, 1_258_848.9)];
        let fresh = [(1_262_336.9, 1_262_576.9), (1_264_976.9, 1_265_216.9)];
        assert!(adds_nothing(&reboost, &again, &fresh));
        assert!(adds_nothing(&reboost, &again, &[]));
        // The inertial burn: 9,826-11,408 s, then the pieces 4,835-6,995 and 12,005-13,245 s
        // joined into 3,600-14,400 s.
        let first = [(9_825.7, 11_408.3)];
        let joined = [(3_600.0, 14_400.0)];
        let pieces = [(4_835.0, 6_995.0), (12_005.0, 13_245.0)];
        assert!(!adds_nothing(&first, &joined, &pieces));
        // A fresh burn kept; the last one's burn dropped; a burn elsewhere.
        let two = [reboost[0], fresh[0]];
        assert!(!adds_nothing(&reboost, &two, &fresh));
        assert!(!adds_nothing(&two, &reboost, &fresh));
        assert!(!adds_nothing(
            &reboost,
            &[(1_258_900.0, 1_259_100.0)],
            &fresh
        ));
    }

    /// Edges of another group that moved onto a burn are that burn: the ISS OEM's case (the
    /// reboost's edges refined 0.4 s and 0.7 s from its guess; a candidate of model error
    /// 6,100 s later, a group of its own, whose edges moved onto the reboost) keeps the
    /// reboost alone. Overlaps within one group, and edges that do not overlap, stand.
    #[test]
    fn a_candidate_whose_edges_moved_onto_another_burn_is_that_burn() {
        let guesses = [(1_258_624.06, 1_258_853.07), (1_264_976.87, 1_265_216.87)];
        let refined = vec![
            edge(0, (1_258_623.63, 1_258_853.78)),
            edge(1, (1_258_641.75, 1_258_862.68)),
        ];
        let kept = distinct_burns(refined, &guesses);
        assert_eq!(kept.len(), 1);
        assert_eq!(kept[0].edges, (1_258_623.63, 1_258_853.78));
        // The same order of priority whichever comes first in time.
        let guesses = [(1_000.0, 1_200.0), (9_000.0, 9_300.0)];
        let refined = vec![edge(0, (8_950.0, 9_250.0)), edge(1, (9_001.0, 9_299.0))];
        let kept = distinct_burns(refined, &guesses);
        assert_eq!(kept.len(), 1);
        assert_eq!(kept[0].group, 1);
        // One group's overlapping pieces, and disjoint burns, all stand.
        let refined = vec![edge(0, (1_000.0, 1_300.0)), edge(0, (1_250.0, 1_400.0))];
        assert_eq!(
            distinct_burns(refined, &[(1_000.0, 1_200.0), (1_300.0, 1_400.0)]).len(),
            2
        );
        let refined = vec![edge(0, (1_000.0, 1_200.0)), edge(1, (9_000.0, 9_300.0))];
        assert_eq!(distinct_burns(refined, &guesses).len(), 2);
    }

    /// The clusters that are fitted again as one burn: overlaps between groups, chained
    /// (0 overlaps 1, 1 overlaps 2: one cluster over the union), never within a group alone.
    #[test]
    fn overlapping_groups_form_one_cluster_over_their_union() {
        let edges = [
            edge(0, (100.0, 300.0)),
            edge(1, (250.0, 500.0)),
            edge(2, (450.0, 900.0)),
            edge(3, (2_000.0, 2_100.0)),
            edge(4, (5_000.0, 5_200.0)),
            edge(4, (5_100.0, 5_300.0)),
        ];
        let c = overlapping_clusters(&edges);
        assert_eq!(c, vec![(vec![0, 1, 2], (100.0, 900.0))]);
        assert!(overlapping_clusters(&edges[3..]).is_empty());
    }

    /// Merged burns stand only where they fit about as well as their pieces: the pooled
    /// variance of the groups (each group counted once) within the F test's 1e-3 quantile
    /// (about 1.07 at 10^4 and 10^4 degrees of freedom). The ISS case: pieces at 3.1e-3 km^2
    /// over 10^4 degrees of freedom, the merged burn at 5.97: refused. Equal variances (a
    /// burn that was one burn): merged. A failed fit on either side: the pieces stand.
    #[test]
    fn merged_burns_must_fit_as_well_as_their_pieces() {
        let edge = |group: usize, fit: Option<(f64, usize)>| Edges {
            fit,
            ..edge(group, (0.0, 1.0))
        };
        let pieces = [
            edge(0, Some((3.1e-3, 10_000))),
            edge(0, Some((3.1e-3, 10_000))),
        ];
        assert!(!merge_holds(
            &pieces,
            &[edge(0, Some((5.97, 10_002)))],
            1e-3
        ));
        assert!(merge_holds(
            &pieces,
            &[edge(0, Some((3.1e-3, 10_002)))],
            1e-3
        ));
        // 3 % more variance is within the quantile; 10 % is not.
        assert!(merge_holds(
            &pieces,
            &[edge(0, Some((3.2e-3, 10_002)))],
            1e-3
        ));
        assert!(!merge_holds(
            &pieces,
            &[edge(0, Some((3.41e-3, 10_002)))],
            1e-3
        ));
        // Two groups pooled: (1e-3 + 2e-3) / (5000 + 5000) against one merged group.
        let two = [edge(0, Some((1e-3, 5_000))), edge(3, Some((2e-3, 5_000)))];
        assert!(merge_holds(&two, &[edge(0, Some((3e-3, 10_000)))], 1e-3));
        assert!(!merge_holds(&two, &[edge(0, None)], 1e-3));
        assert!(!merge_holds(
            &[edge(0, None)],
            &[edge(0, Some((3e-3, 10_000)))],
            1e-3
        ));
    }

    #[test]
    fn a_burn_that_fits_like_the_arc_keeps_its_sigmas_and_one_that_does_not_is_widened() {
        // 300 samples (900 degrees of freedom): chi2 at its mean passes, p ~ 0.5.
        let (p, scale) = adequacy_scale(900.0, 900.0, 1e-3);
        assert!((p - 0.5).abs() < 0.02 && scale == 1.0, "{p} {scale}");
        // Twice the variance: p ~ 1e-80, every sigma widened by sqrt(2).
        let (p, scale) = adequacy_scale(1800.0, 900.0, 1e-3);
        assert!(
            p < 1e-30 && (scale - 2f64.sqrt()).abs() < 1e-12,
            "{p} {scale}"
        );
        // 10 % above the mean at 900 dof is 2.1 sigma (p ~ 0.02): passes at 1e-3.
        let (p, scale) = adequacy_scale(990.0, 900.0, 1e-3);
        assert!(p > 1e-3 && p < 0.05 && scale == 1.0, "{p} {scale}");
    }

    #[test]
    fn the_rocket_equation_gives_the_delta_v_of_a_mass_flowing_burn() {
        // 0.5 N on 250 kg at Isp 220 s for 7200 s: beta = mdot / m0.
        let beta = 0.5 / (220.0 * crate::dynamics::G0) / 250.0;
        let b = Burn {
            mass_flow_per_s: Some(beta),
            ..Burn::constant(0.0, 7200.0, LocalFrame::Rtn, [0.0, 2e-6, 0.0])
        };
        // dv = ve ln(m0 / m1), ve = Isp g0 (km/s).
        let ve = 220.0 * crate::dynamics::G0 * 1e-3;
        let dv = ve * (1.0 / (1.0 - beta * 7200.0)).ln();
        assert!(
            (b.delta_v_km_s() - dv).abs() < 1e-15 * dv.max(1.0),
            "{} {dv}",
            b.delta_v_km_s()
        );
        // The acceleration at cut-off is a0 m0 / m1.
        assert!((b.growth(7200.0) - 1.0 / (1.0 - beta * 7200.0)).abs() < 1e-15);
        // Without mass flow: |a| T.
        let c = Burn::constant(0.0, 7200.0, LocalFrame::Rtn, [0.0, 2e-6, 0.0]);
        assert_eq!(c.delta_v_km_s(), 2e-6 * 7200.0);
    }
}
