//! Generic mode of `analyze`: the hidden acceleration from the generic smoothing fit alone,
//! with no reference orbit and no batch. Its cost is O(N), so it is the mode for long inputs
//! (10^5 to 10^6 samples) and a quick first look. It also applies to trajectories that are
//! not orbits of the known model.
//!
//! 1. The raw estimate: the generic P-spline fit ([`crate::fit::fit_generic`], smoothing
//!    chosen for the acceleration), h = a - a_model(r) per sample with the fit's 1-sigma.
//! 2. Detection ([`super::detect`]) on h in RTN, with the same false-alarm control as the
//!    reference-orbit mode, except within [`END_WINDOWS`] windows of the arc's ends, where
//!    the spline's end effect dominates; a burn there is not searched for.
//! 3. Each candidate re-estimated as a finite burn, constant in RTN, from the series:
//!    - Edges. The smoothed acceleration is the true one convolved with the fit's equivalent
//!      kernel. That kernel is symmetric and integrates to one, so on a burn longer than the
//!      window T a blurred edge crosses half the plateau at the true edge. Each edge is the
//!      half-plateau crossing of h projected on the burn's direction, interpolated between
//!      samples. Its 1-sigma is the projection's sigma over the slope there.
//!    - Delta-V. The integral of h over the burn widened by 3 T either side (the kernel's
//!      support), so the blur loses nothing. The 1-sigma follows from the fit's velocity
//!      sigma at the two ends of the window: the integral of a is a difference of velocities.
//!      The rotation of RTN during the window adds a term of omega^2 W T sigma_v^2.
//!    - The mean acceleration is delta-V over the duration. Its covariance, with the edges',
//!      goes into the same manoeuvre record as the reference mode's. The record's p-value is
//!      the detection's (the chi-square tail of its peak statistic, Bonferroni over all the
//!      places and scales looked at); the Wald statistic of the estimated burn is beside it.
//! 4. Attribution ([`select_series`]): the candidate forces fitted by weighted least squares
//!    to h outside the manoeuvres. The covariance is a batch-means (block) sandwich, because
//!    h's errors are correlated over the window: positively at short lags and negatively
//!    beyond, since their integral is a velocity error. A naive least-squares covariance
//!    would be wrong in either direction.
//!
//! 5. The remainder ([`adaptive_series`]): h less the retained forces, at the resolution the
//!    data support, by Lepski's rule over the raw estimate and its box averages over 2, 4,
//!    8, ... windows (each a difference of the fit's velocities over the box length, so the
//!    spline's acceleration errors inside the box cancel). Where it is not significant (at
//!    the adaptive settings' level per arc) it is zero.
//!
//! The best estimate per sample is the burn inside manoeuvres and, elsewhere, the retained
//! forces plus the significant remainder. Within 3 windows of a manoeuvre only the raw
//! estimate is available, and it still carries the burn's blur: those samples are flagged
//! `w`. Within [`END_WINDOWS`] windows of the arc's ends the raw estimate carries the
//! spline's end effect and only box averages shifted inside the arc are used: flagged `e`.
//! Both are left out of the residual statistics and of attribution.
//! It is less precise than the reference-orbit mode: burns are fitted to the positions
//! jointly with the orbit there, and the remainder's local quadratics have a smaller bias
//! than box averages (on leo-smooth at 1 m, 3.5e-9 against 8.2e-9 km/s^2).

use nalgebra::{DMatrix, DVector, Matrix3, Matrix5, Vector3};
use rayon::prelude::*;
use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor, Normal, StudentsT};

use super::attribute::{Attribution, Parameter};
use super::batch::{Burn, BurnEstimate, Empirical};
use super::detect::{self, Candidate};
use super::{
    AnalyzeSettings, ArcAnalysis, InverseError, Observer, SampleFlags, attribution_candidates,
    evidence, fitted_context, manoeuvre, sigma_to_rtn, summarise_samples,
};
use crate::curvature;
use crate::dynamics::local::LocalFrame;
use crate::dynamics::{Dynamics, StateContext};
use crate::ephemeris::Ephemeris;
use crate::fit::fit_generic;

/// Windows at either end of the arc that detection does not search (see
/// [`analyze_generic`]).
pub const END_WINDOWS: f64 = 2.0;

/// Analyses one arc in generic mode (see the module docs).
pub fn analyze_generic(
    e: &Ephemeris,
    known: &Dynamics,
    settings: &AnalyzeSettings,
    observer: &dyn Observer,
) -> Result<ArcAnalysis, InverseError> {
    settings.validate(&e.object)?;
    let t = e.times_s();
    let n = e.len();
    observer.stage("smoothing fit (generic)");
    let fit = fit_generic(e, &settings.fit)?;
    let raw = evidence(e, known, std::slice::from_ref(&fit), None);
    // The fit is in the raw estimate now (its noise estimate too): its memory is freed.
    drop(fit);
    // Every scale and box below is a multiple of the window: it must be a positive length.
    if !(raw.window_s.is_finite() && raw.window_s > 0.0) {
        return Err(InverseError::NoWindow {
            object: e.object.clone(),
            window_s: raw.window_s,
            sigma_km: raw.noise.sigma_km,
        });
    }
    let floor_km = raw.noise.floor.position_km;
    let (frames, raw_rtn, raw_sig_rtn) = raw.in_rtn();
    // The ends: within END_WINDOWS windows of either end the spline's acceleration leans on
    // its penalty's null space (quartics) and its bias exceeds the Bayesian sigma. Measured
    // on 1e6 LEO coast samples at 1 m: both ends, 250 s and 450 s long at a 425 s window,
    // crossed the threshold. Those samples neither trigger nor calibrate the detector.
    let (t_first, t_last) = (t[0], t[n - 1]);
    let end_zone = END_WINDOWS * raw.window_s;
    let ends: Vec<bool> = t
        .iter()
        .map(|x| *x < t_first + end_zone || *x > t_last - end_zone)
        .collect();
    let sigma_v: Vec<Vector3<f64>> = (0..n)
        .map(|i| sigma_to_rtn(&frames[i], &raw.derivatives[i].sigma(1)))
        .collect();
    let rate: Vec<f64> = raw
        .derivatives
        .iter()
        .map(|d| d.r.cross(&d.v).norm() / d.r.norm_squared().max(1e-300))
        .collect();
    let cum = running_integral(&t, &raw_rtn);
    let series = Series {
        t: &t,
        h: &raw_rtn,
        sigma: &raw_sig_rtn,
        sigma_v: &sigma_v,
        rate: &rate,
        cum: &cum,
        window_s: raw.window_s,
    };
    // Detection on the raw series and on its box averages over 2, 4, 8, ... windows (up to
    // an eighth of the arc): a long weak burn that no sample shows stands out in the
    // averages, whose noise is a velocity difference over the box. The false-alarm rate is
    // shared equally between the scales (Bonferroni).
    observer.stage("manoeuvre detection");
    let span = t_last - t_first - 2.0 * end_zone;
    // Doublings of a positive window: at most 64 before any span of doubles is passed.
    let mut scales = vec![raw.window_s];
    while scales.len() < 64 && scales.last().copied().unwrap_or(f64::MAX) * 2.0 <= span / 8.0 {
        scales.push(scales.last().copied().unwrap_or(0.0) * 2.0);
    }
    let per_scale = detect::DetectSettings {
        false_alarm: settings.detect.false_alarm / scales.len() as f64,
        ..settings.detect.clone()
    };
    // The scales are independent: detected in parallel, then merged finest first.
    let detections: Vec<detect::Detection> = scales
        .par_iter()
        .enumerate()
        .map(|(j, &len)| {
            if j == 0 {
                detect::detect(&t, &raw_rtn, &raw_sig_rtn, raw.window_s, &ends, &per_scale)
            } else {
                let (hb, sb, exclude) = series.boxed(len, end_zone, 0..=n - 1);
                detect::detect(&t, &hb, &sb, len, &exclude, &per_scale)
            }
        })
        .collect();
    let mut found: Vec<(Candidate, f64, f64)> = Vec::new();
    for (d, &len) in detections.iter().zip(&scales) {
        for c in &d.candidates {
            // A coarser scale adds only what the finer ones did not find (widened by its box).
            let seen = found
                .iter()
                .any(|(f, ..)| c.start_s <= f.stop_s + len && c.stop_s >= f.start_s - len);
            if !seen {
                found.push((c.clone(), d.tests * scales.len() as f64, d.scale));
            }
        }
    }
    found.sort_by(|a, b| a.0.start_s.total_cmp(&b.0.start_s));
    let mut burns: Vec<(BurnEstimate, f64, f64, f64)> = Vec::new();
    for (k, (c, tests, scale)) in found.iter().enumerate() {
        // The burn's samples may not reach into its neighbours' halves.
        let lo = if k == 0 {
            0
        } else {
            (found[k - 1].0.last + c.first).div_ceil(2)
        };
        let hi = match found.get(k + 1) {
            Some(next) => (c.last + next.0.first) / 2,
            None => n - 1,
        };
        let null = NullIntegrals {
            busy: found
                .iter()
                .map(|(f, ..)| {
                    (
                        f.start_s - 4.0 * raw.window_s,
                        f.stop_s + 4.0 * raw.window_s,
                    )
                })
                .collect(),
            from_s: t_first + end_zone,
            to_s: t_last - end_zone,
        };
        // The detector's test, at the false-alarm level shared by the scales, is the test of
        // a manoeuvre here; the Wald test of the estimated burn is reported with it. (Its
        // delta-V sigma allows for the model's errors integrated over the burn's window, which
        // can exceed the burn while the burn's edges stand out sharply: the ISS reboost
        // against a degree-8 field.)
        if let Some(b) = series_burn(&series, c, lo, hi, *scale, &null, floor_km) {
            let (w, _) = super::wald(&b, *tests, *scale);
            // A burn whose displacement is below the noise floor is rounding, not a burn.
            if w.is_finite() && b.effect_rms_km >= floor_km {
                burns.push((b, *tests, *scale, c.peak));
            }
        }
    }
    // Each manoeuvre's p-value is its detection's: the chi-square(3) tail of its peak
    // statistic, times the places looked at over all scales (Bonferroni). The Wald statistic
    // of the estimated burn is reported beside it.
    let chi3 = ChiSquared::new(3.0).expect("dof 3");
    let manoeuvres: Vec<_> = burns
        .iter()
        .map(|(b, tests, scale, peak)| {
            let mut m = manoeuvre(e, b, *tests, *scale);
            m.p_value = (chi3.sf(*peak) * tests).min(1.0);
            m.significance_sigma = if m.p_value > 0.0 {
                Normal::standard()
                    .inverse_cdf(1.0 - 0.5 * m.p_value)
                    .min(40.0)
            } else {
                40.0
            };
            m
        })
        .collect();
    let burns: Vec<BurnEstimate> = burns.into_iter().map(|x| x.0).collect();
    // Attribution outside the manoeuvres, widened by the kernel's support.
    observer.stage("attribution");
    let margin = 3.0 * raw.window_s;
    let near: Vec<bool> = t
        .iter()
        .map(|x| {
            burns
                .iter()
                .any(|b| *x >= b.burn.start_s - margin && *x <= b.burn.stop_s + margin)
        })
        .collect();
    let free: Vec<bool> = (0..n).map(|i| !near[i] && !ends[i]).collect();
    let contexts = |i: usize| fitted_context(e, i, &raw.derivatives[i]);
    let candidates = attribution_candidates(settings, &raw.derivatives);
    let attribution = select_series(
        &SeriesFit {
            t: &t,
            h: &raw.hidden,
            sigma: &raw.sigma,
            free: &free,
            block_s: (4.0 * raw.window_s).max(10.0 * e.step_stats().map_or(1.0, |s| s.median_s)),
            floor_km,
        },
        &contexts,
        &settings.forced,
        &candidates,
        settings.attribution_level,
    );
    // Step 5: the remainder (what the retained forces leave) at the resolution the data
    // support.
    observer.stage("adaptive remainder");
    let parametric = parametric_series(&attribution, &contexts, n);
    let rem_rtn: Vec<Vector3<f64>> = (0..n)
        .map(|i| raw_rtn[i] - frames[i].transpose() * parametric[i].0)
        .collect();
    let rem_cum = running_integral(&t, &rem_rtn);
    let sigma_x: Vec<Vector3<f64>> = (0..n)
        .map(|i| sigma_to_rtn(&frames[i], &raw.derivatives[i].sigma(0)))
        .collect();
    let remainder = adaptive_series(
        &Series {
            h: &rem_rtn,
            cum: &rem_cum,
            ..series
        },
        &sigma_x,
        &near.iter().map(|x| !x).collect::<Vec<_>>(),
        &ends,
        &settings.adaptive,
    );
    // What neither the known model nor the retained forces explain, on the same samples: the
    // raw estimate less the parametric part over its sigma, and the adaptive remainder at
    // its chosen windows over its sigma before the significance test.
    let mut unexplained = [0.0; 3];
    let mut rem_ratio = [0.0; 3];
    let mut count = 0usize;
    for i in (0..n).filter(|i| free[*i]) {
        for j in 0..3 {
            unexplained[j] += (rem_rtn[i][j] / raw_sig_rtn[i][j].max(1e-300)).powi(2);
            rem_ratio[j] += remainder[i].settled.z[j].powi(2);
        }
        count += 1;
    }
    let unexplained = unexplained.map(|x| (x / count.max(1) as f64).sqrt());
    let rem_ratio = rem_ratio.map(|x| (x / count.max(1) as f64).sqrt());
    // What the per-sample records below do not need is freed before they are built (the
    // peak of the heap).
    drop((
        cum,
        rem_cum,
        sigma_x,
        sigma_v,
        rate,
        rem_rtn,
        raw_rtn,
        raw_sig_rtn,
    ));
    observer.stage("curvature");
    let hist = curvature::from_derivatives(&e.object, &e.frame.name, &raw.derivatives);
    // Each sample on its own (the known model, the Frenet frame, the covariances).
    let samples: Vec<_> = (0..n)
        .into_par_iter()
        .map(|i| {
            let m = frames[i];
            let man = burns
                .iter()
                .position(|b| t[i] >= b.burn.start_s && t[i] <= b.burn.stop_s);
            let (a, sigma) = match man {
                Some(k) => {
                    let b = &burns[k];
                    (
                        m * Vector3::from(b.burn.accel_km_s2),
                        sigma_from_rtn(&m, &Vector3::from(b.sigma_accel_km_s2)),
                    )
                }
                None => {
                    // A significant remainder absorbs the parametric part's error (it is the raw
                    // estimate less that part, averaged), so its covariance is the estimate's.
                    // Elsewhere the estimate is the parametric part, whose error adds to what
                    // could remain unseen, the remainder's covariance at its chosen window.
                    // (The reference-orbit mode takes the parametric part's alone; here its
                    // insignificant samples of gnss-srp, with constant-rtn retained and the Sun
                    // and Moon unmodelled, had rms(error/sigma) 2.1 with it.)
                    let (p, p_cov) = &parametric[i];
                    let r = &remainder[i].settled;
                    let rem_cov = m * r.cov * m.transpose();
                    let cov = if r.significant {
                        rem_cov
                    } else {
                        rem_cov + p_cov
                    };
                    (p + m * r.est, cov.diagonal().map(|x| x.max(0.0).sqrt()))
                }
            };
            let flags = SampleFlags {
                near_manoeuvre: man.is_none() && near[i],
                arc_end: ends[i],
                ..SampleFlags::of_curvature(&hist.samples[i])
            };
            let mut sample = raw.sample(e, i, &hist, &m, (a, sigma), flags, man);
            if man.is_none() {
                sample.window_s = Some(remainder[i].window_s);
                sample.remainder_significant = Some(remainder[i].settled.significant);
            }
            sample
        })
        .collect();
    let mut residual = summarise_samples(&samples, |s| {
        s.manoeuvre.is_none() && !s.flags.near_manoeuvre && !s.flags.arc_end
    });
    residual.unexplained_rms_over_sigma_rtn = Some(unexplained);
    residual.remainder_rms_over_sigma_rtn = Some(rem_ratio);
    residual.position_rms_km = raw.noise.residual_sigma_km;
    residual.sigma_post_km = raw.noise.residual_sigma_km;
    residual.observations = 3 * n;
    // The best estimate outside manoeuvres is what the known model and the retained forces
    // leave: its rms(a / sigma) is the measure of the model's completeness here.
    let perigee = super::result::perigee_altitude_km(&raw.derivatives);
    let retained = super::result::retained_names(&attribution);
    residual.model_warning = super::model_warning(
        &known.name(),
        &retained,
        perigee,
        [0, 1, 2].map(|j| unexplained[j].max(rem_ratio[j])),
    );
    Ok(ArcAnalysis {
        object: e.object.clone(),
        frame: e.frame.name.clone(),
        origin: e.origin,
        mode: super::Mode::Generic,
        samples,
        curvature: hist,
        manoeuvres,
        attribution,
        detection: detections,
        noise: raw.noise,
        residual,
        segments_s: Vec::new(),
        window_s: raw.window_s,
    })
}

/// Per-axis sigmas of a vector given in RTN, in the inertial axes (m the RTN axes).
fn sigma_from_rtn(m: &Matrix3<f64>, s: &Vector3<f64>) -> Vector3<f64> {
    sigma_to_rtn(&m.transpose(), s)
}

/// The RTN series a burn is estimated from.
struct Series<'a> {
    t: &'a [f64],
    /// Hidden acceleration and its 1-sigma, RTN.
    h: &'a [Vector3<f64>],
    sigma: &'a [Vector3<f64>],
    /// 1-sigma of the fitted velocity, RTN.
    sigma_v: &'a [Vector3<f64>],
    /// Angular rate of the RTN frame, |r x v| / r^2, rad/s.
    rate: &'a [f64],
    /// Running integral of h (trapezoid), km/s.
    cum: &'a [Vector3<f64>],
    window_s: f64,
}

impl Series<'_> {
    /// The running integral at time `x` (linear between samples, clamped to the arc).
    fn cum_at(&self, x: f64) -> Vector3<f64> {
        self.cum_near(self.t.partition_point(|v| *v < x), x)
    }

    /// The running integral at `x`, given k, the first sample at or after x.
    fn cum_near(&self, k: usize, x: f64) -> Vector3<f64> {
        let n = self.t.len();
        if k == 0 {
            return self.cum[0];
        }
        if k >= n {
            return self.cum[n - 1];
        }
        let f = (x - self.t[k - 1]) / (self.t[k] - self.t[k - 1]);
        self.cum[k - 1] + f * (self.cum[k] - self.cum[k - 1])
    }

    /// Variance per axis of the integral of h between samples `a` and `b`: the velocity
    /// errors at both ends, plus the rotation of RTN over the span (omega^2 span T sigma_v^2).
    fn integral_variance(&self, a: usize, b: usize) -> Vector3<f64> {
        let (va, vb) = (
            self.sigma_v[a].component_mul(&self.sigma_v[a]),
            self.sigma_v[b].component_mul(&self.sigma_v[b]),
        );
        let w = 0.5 * (self.rate[a] + self.rate[b]);
        let span = (self.t[b] - self.t[a]).abs();
        va + vb + 0.5 * (va + vb) * (w * w * span * self.window_s)
    }

    /// The box average of h over `len` seconds centred on each sample of `range`, its
    /// 1-sigma per axis, and which samples are excluded (the box reaches within `end_zone` of
    /// an end; samples outside `range` are excluded and zero). The box's ends move forward
    /// with the samples, so one sweep finds them.
    #[allow(clippy::type_complexity)]
    fn boxed(
        &self,
        len: f64,
        end_zone: f64,
        range: std::ops::RangeInclusive<usize>,
    ) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>, Vec<bool>) {
        let n = self.t.len();
        let (lo_t, hi_t) = (self.t[0] + end_zone, self.t[n - 1] - end_zone);
        let mut h = vec![Vector3::zeros(); n];
        let mut sd = vec![Vector3::zeros(); n];
        let mut exclude = vec![true; n];
        let first = *range.start();
        let (mut ka, mut kb) = (
            self.t.partition_point(|v| *v < self.t[first] - 0.5 * len),
            self.t.partition_point(|v| *v < self.t[first] + 0.5 * len),
        );
        for i in range {
            let (a, b) = (self.t[i] - 0.5 * len, self.t[i] + 0.5 * len);
            while ka < n && self.t[ka] < a {
                ka += 1;
            }
            while kb < n && self.t[kb] < b {
                kb += 1;
            }
            h[i] = (self.cum_near(kb, b) - self.cum_near(ka, a)) / len;
            sd[i] = self
                .integral_variance(ka.min(n - 1), kb.min(n - 1))
                .map(f64::sqrt)
                / len;
            exclude[i] = a < lo_t || b > hi_t;
        }
        (h, sd, exclude)
    }
}

/// The running integral of `h` over the sample times `t` (trapezoid), from zero at the first.
fn running_integral(t: &[f64], h: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    let mut cum = Vec::with_capacity(h.len());
    cum.push(Vector3::zeros());
    for i in 1..h.len() {
        cum.push(cum[i - 1] + 0.5 * (h[i] + h[i - 1]) * (t[i] - t[i - 1]));
    }
    cum
}

/// The retained forces' acceleration at every sample and its covariance, inertial km/s^2:
/// the parametric part of the best estimate (zero when nothing is retained). The covariance
/// takes the parameters' sigmas as independent (the attribution reports no correlations).
fn parametric_series(
    attribution: &[Attribution],
    ctx: &SampleContext,
    n: usize,
) -> Vec<(Vector3<f64>, Matrix3<f64>)> {
    let retained: Vec<(Empirical, &[Parameter])> = attribution
        .iter()
        .filter(|a| a.retained)
        .filter_map(|a| {
            let m = Empirical::ALL.into_iter().find(|m| m.name() == a.model)?;
            Some((m, a.parameters.as_slice()))
        })
        .collect();
    if retained.is_empty() {
        return vec![(Vector3::zeros(), Matrix3::zeros()); n];
    }
    let mut basis = Vec::new();
    (0..n)
        .map(|i| {
            let c = ctx(i);
            let (mut a, mut cov) = (Vector3::zeros(), Matrix3::zeros());
            for (m, parameters) in &retained {
                basis.clear();
                m.basis(&c, &mut basis);
                for (b, p) in basis.iter().zip(*parameters) {
                    a += b * p.value;
                    cov += b * b.transpose() * (p.sigma * p.sigma);
                }
            }
            (a, cov)
        })
        .collect()
}

/// The adaptive remainder at one sample (generic mode), RTN: the rule's tested choice and
/// the window it chose, s.
struct SeriesRemainder {
    settled: super::adaptive::Settled,
    window_s: f64,
}

/// The remainder series `s.h` (RTN, the raw estimate less the parametric part) at the
/// resolution the data support: Lepski's rule ([`super::adaptive`]) over the raw estimate
/// (the fit's window) and its box averages over 2, 4, 8, ... windows up to the arc.
///
/// A box average is the remainder's integral over the box, a difference of the fit's
/// velocities less the model's integral, over its length: the spline's acceleration inside
/// the box (its end effect included) integrates exactly to that difference. Its variance per
/// axis is (sigma_v(a)^2 + sigma_v(b)^2 + omega^2 (sigma_r(a)^2 + sigma_r(b)^2)) / T^2: the
/// RTN axes rotate over the box, and integrating R(t) dv' by parts twice leaves the end
/// velocities and positions (the remaining integral of R'' dr is smaller by about
/// omega sqrt(W T) sigma_r / sigma_v). The box's ends keep [`BOX_END_WINDOWS`] windows from
/// the arc's ends, where the fit's velocity is biased, and a box spans no sample that is not
/// `usable` (near a manoeuvre, whose blur it would average).
///
/// At a sample of the end zones (`ends`) the raw estimate is left out (its bias exceeds its
/// sigma there, see [`END_WINDOWS`]) and a box that does not fit centred is shifted inside
/// the arc; the rule's comparisons between the levels bound the bias of that offset.
fn adaptive_series(
    s: &Series,
    sigma_x: &[Vector3<f64>],
    usable: &[bool],
    ends: &[bool],
    settings: &super::AdaptiveSettings,
) -> Vec<SeriesRemainder> {
    let n = s.t.len();
    let margin = BOX_END_WINDOWS * s.window_s;
    let (t0, t1) = (s.t[0] + margin, s.t[n - 1] - margin);
    let span = s.t[n - 1] - s.t[0];
    let top = settings.max_window_s.map_or(t1 - t0, |m| m.min(t1 - t0));
    let mut lens = Vec::new();
    let mut len = 2.0 * s.window_s;
    while len <= top && lens.len() < 40 {
        lens.push(len);
        len *= 2.0;
    }
    let mut unusable = vec![0usize; n + 1];
    for i in 0..n {
        unusable[i + 1] = unusable[i] + usize::from(!usable[i]);
    }
    let sq = |v: &Vector3<f64>| v.component_mul(v);
    let raw = |i: usize| (0, s.h[i], Matrix3::from_diagonal(&sq(&s.sigma[i])));
    let first = |x: f64| s.t.partition_point(|v| *v < x);
    // The boxes' first samples at or after their ends, per level: they move forward with the
    // samples (shifted boxes stay put), so a sweep finds them. Runs of samples go in
    // parallel, each sweep starting from a search at its run's first box (the index the
    // sweep from the arc's start would have reached).
    let levels = lens.len();
    (0..n)
        .into_par_iter()
        .with_min_len(4096)
        .map_init(
            || {
                (
                    Vec::with_capacity(levels + 1),
                    vec![0usize; levels],
                    vec![0usize; levels],
                    usize::MAX,
                )
            },
            |(available, ka, kb, next), i| {
                // A run continues where the last sample of this thread's left off; else every
                // level's sweep starts again (usize::MAX: from a search).
                if *next != i {
                    ka.fill(usize::MAX);
                }
                *next = i + 1;
                available.clear();
                if !ends[i] {
                    available.push(raw(i));
                }
                for (l, &len) in lens.iter().enumerate() {
                    let (mut a, mut b) = (s.t[i] - 0.5 * len, s.t[i] + 0.5 * len);
                    if ends[i] && a < t0 {
                        (a, b) = (t0, t0 + len);
                    } else if ends[i] && b > t1 {
                        (a, b) = (t1 - len, t1);
                    }
                    if a < t0 || b > t1 {
                        continue;
                    }
                    if ends[i] || ka[l] == usize::MAX {
                        (ka[l], kb[l]) = (first(a), first(b));
                    } else {
                        while ka[l] < n && s.t[ka[l]] < a {
                            ka[l] += 1;
                        }
                        while kb[l] < n && s.t[kb[l]] < b {
                            kb[l] += 1;
                        }
                    }
                    let (lo, hi) = (ka[l].saturating_sub(1), kb[l].min(n - 1));
                    if unusable[hi + 1] > unusable[lo] {
                        continue;
                    }
                    let (ia, ib) = (ka[l].min(n - 1), hi);
                    let w = 0.5 * (s.rate[ia] + s.rate[ib]);
                    let var = sq(&s.sigma_v[ia])
                        + sq(&s.sigma_v[ib])
                        + (sq(&sigma_x[ia]) + sq(&sigma_x[ib])) * (w * w);
                    let est = (s.cum_near(kb[l], b) - s.cum_near(ka[l], a)) / len;
                    available.push((l + 1, est, Matrix3::from_diagonal(&(var / (len * len)))));
                }
                if available.is_empty() {
                    // An end sample of an arc too short for any box: the raw estimate after
                    // all.
                    available.push(raw(i));
                }
                let mut choice =
                    super::adaptive::choose_among(available, settings.kappa).expect("a level");
                // The rule's bias estimate is the chosen level's difference from the next
                // shorter ones. A box average's bias grows as T^2 (a'' T^2 / 24), so that
                // difference is 3/4 of the chosen level's bias: its square is scaled by
                // (4/3)^2. (The local quadratics of the reference-orbit mode have a T^4 bias:
                // 15/16 of it.)
                choice.bias2 *= 16.0 / 9.0;
                let window_s = if choice.level == 0 {
                    s.window_s
                } else {
                    lens[choice.level - 1]
                };
                SeriesRemainder {
                    settled: super::adaptive::settle(&choice, window_s, span, settings),
                    window_s,
                }
            },
        )
        .collect()
}

/// A box average's ends keep this many raw windows from the arc's ends (see
/// [`adaptive_series`]). Measured on leo-coast at 1 m (265-s window): the fit's velocity
/// error over its sigma has rms 1.7 to 1.9 on the 5 samples (50 s) at either end, 1.0 to 1.4
/// from there to 450 s, 0.96 inside.
const BOX_END_WINDOWS: f64 = 0.25;

/// Where the scatter of the integral of h over burn-free stretches is measured.
struct NullIntegrals {
    /// Candidate intervals widened by 4 windows.
    busy: Vec<(f64, f64)>,
    /// The searched part of the arc.
    from_s: f64,
    to_s: f64,
}

impl NullIntegrals {
    /// Per axis, the mean square of the integral of h over consecutive stretches of `len`
    /// seconds clear of every candidate: the variance of a burn's delta-V from everything
    /// but the burn. None with fewer than 4 such stretches.
    fn variance(&self, s: &Series, len: f64) -> Option<Vector3<f64>> {
        let mut sum = Vector3::zeros();
        let mut count = 0usize;
        let mut a = self.from_s;
        // Each pass moves a forward by len or past a busy interval: bounded by both counts
        // (and a length too short to move a at all is no stretch).
        if !(len > 0.0 && self.from_s + len > self.from_s) {
            return None;
        }
        let most = ((self.to_s - self.from_s) / len).max(0.0) as usize + self.busy.len() + 1;
        let mut passes = 0;
        while a + len <= self.to_s && passes <= most {
            passes += 1;
            let b = a + len;
            match self.busy.iter().find(|(x, y)| a < *y && b > *x) {
                Some((_, y)) => a = a.max(*y),
                None => {
                    let d = s.cum_at(b) - s.cum_at(a);
                    sum += d.component_mul(&d);
                    count += 1;
                    a = b;
                }
            }
        }
        (count >= 4).then(|| sum / count as f64)
    }
}

/// The half-plateau crossing between sample `i` (above `half`) and its neighbour `j`
/// (below) of the series `p` with 1-sigma `sp`: its time and 1-sigma.
fn crossing(t: &[f64], p: &[f64], sp: &[f64], i: usize, j: usize, half: f64) -> (f64, f64) {
    let (pi, pj) = (p[i], p[j]);
    let f = ((pi - half) / (pi - pj)).clamp(0.0, 1.0);
    let tc = t[i] + f * (t[j] - t[i]);
    let slope = ((pi - pj) / (t[j] - t[i])).abs();
    let sigma_p = (1.0 - f) * sp[i] + f * sp[j];
    (tc, sigma_p / slope.max(1e-300))
}

/// Plateau-to-noise ratio the edge search asks of its series (see [`series_burn`]).
const EDGE_SNR: f64 = 30.0;

/// A candidate as a finite burn constant in RTN, on samples `lo..=hi` at most (see the
/// module docs). None when the series gives no plateau or no duration.
///
/// The edges are searched on the projection of h on the burn's direction, box-averaged over
/// M seconds: the shortest of 0, T, 2T, 4T, ... (at most half the guessed duration) whose
/// plateau stands EDGE_SNR sigmas above the noise. A box is symmetric, so the half-plateau
/// crossings stay at the edges; it only widens the blur.
fn series_burn(
    s: &Series,
    c: &Candidate,
    lo: usize,
    hi: usize,
    scale: f64,
    null: &NullIntegrals,
    floor_km: f64,
) -> Option<BurnEstimate> {
    let mean = Vector3::from(c.mean_rtn);
    let dir = mean.try_normalize(0.0)?;
    let n = s.t.len();
    let raw_p: Vec<f64> = s.h.iter().map(|x| x.dot(&dir)).collect();
    let raw_sp: Vec<f64> = s
        .sigma
        .iter()
        .map(|x| dir.component_mul(x).norm())
        .collect();
    let median_of = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let guess = mean.norm();
    let duration_guess = (c.stop_s - c.start_s).max(s.window_s);
    let mut width = 0.0;
    let noise_raw = median_of(&mut raw_sp[c.first..=c.last].to_vec());
    if guess < EDGE_SNR * noise_raw {
        let sv = median_of(
            &mut (c.first..=c.last)
                .map(|k| dir.component_mul(&s.sigma_v[k]).norm())
                .collect(),
        );
        let mut m = s.window_s;
        // Doublings of the (positive) window up to half the duration: at most 64.
        let mut doublings = 0;
        while m <= 0.5 * duration_guess && doublings < 64 {
            doublings += 1;
            width = m;
            if guess >= EDGE_SNR * std::f64::consts::SQRT_2 * sv / m {
                break;
            }
            m *= 2.0;
        }
    }
    let (p, sp): (Vec<f64>, Vec<f64>) = if width > 0.0 {
        let (hb, sb, _) = s.boxed(width, 0.0, lo..=hi);
        (
            hb.iter().map(|x| x.dot(&dir)).collect(),
            sb.iter().map(|x| dir.component_mul(x).norm()).collect(),
        )
    } else {
        (raw_p, raw_sp)
    };
    let blur = s.window_s + width;
    // The plateau: the median of the projection over the guessed interval; then again over
    // the interval between the edges, less the blur at either end, when there is one.
    let median = |a: usize, b: usize| median_of(&mut p[a..=b].to_vec());
    let mut level = median(c.first, c.last);
    let mut edges = None;
    for _ in 0..3 {
        if level <= 0.0 {
            return None;
        }
        let half = 0.5 * level;
        let peak = (c.first..=c.last).max_by(|a, b| p[*a].total_cmp(&p[*b]))?;
        let (mut a, mut b) = (peak, peak);
        while a > lo && p[a - 1] > half {
            a -= 1;
        }
        while b < hi && p[b + 1] > half {
            b += 1;
        }
        // An edge that reaches the bound (the arc's end, or half-way to the next candidate)
        // is held there.
        let start = if a > lo {
            (crossing(s.t, &p, &sp, a, a - 1, half), true)
        } else {
            ((s.t[a], 0.0), false)
        };
        let stop = if b < hi {
            (crossing(s.t, &p, &sp, b, b + 1, half), true)
        } else {
            ((s.t[b], 0.0), false)
        };
        edges = Some((start, stop));
        let (t0, t1) = (start.0.0 + blur, stop.0.0 - blur);
        let ia = s.t.partition_point(|x| *x < t0);
        let ib = s.t.partition_point(|x| *x <= t1);
        if ib > ia + 2 {
            level = median(ia, ib - 1);
        } else {
            break;
        }
    }
    let (((t0, s0), start_fitted), ((t1, s1), stop_fitted)) = edges?;
    let duration = t1 - t0;
    if duration.is_nan() || duration <= 0.0 {
        return None;
    }
    // The edges' sigmas: scaled by the detector's factor (the series' scatter over its formal
    // sigma); and a burn shorter than the window is not resolved: its half-plateau width is
    // the window's, and each edge is uncertain by half the difference.
    let unresolved = (0.5 * (s.window_s - duration)).max(0.0);
    let s0 = (s0 * scale.sqrt()).max(unresolved);
    let s1 = (s1 * scale.sqrt()).max(unresolved);
    // Delta-V: the integral of h over the burn widened by 3 windows, within lo..=hi.
    let w = 3.0 * s.window_s;
    let ia = s.t.partition_point(|x| *x < t0 - w).max(lo);
    let ib = (s.t.partition_point(|x| *x <= t1 + w).saturating_sub(1)).min(hi);
    if ib <= ia || ib >= n {
        return None;
    }
    let dv = s.cum[ib] - s.cum[ia];
    // The formal variance, or the scatter of the same integral over burn-free stretches of
    // the arc when that is larger (model errors integrate too: on the ISS ephemeris against a
    // degree-8 field the scatter is the larger).
    let formal = s.integral_variance(ia, ib);
    let var_dv = match null.variance(s, s.t[ib] - s.t[ia]) {
        Some(v) => formal.zip_map(&v, f64::max),
        None => formal,
    };
    let a = dv / duration;
    // Covariance of (a, start, stop): a = dv / (stop - start).
    let mut cov = Matrix5::zeros();
    let var_dur = s0 * s0 + s1 * s1;
    for r in 0..3 {
        for q in 0..3 {
            cov[(r, q)] = a[r] * a[q] * var_dur / (duration * duration);
        }
        cov[(r, r)] += var_dv[r] / (duration * duration);
        cov[(r, 3)] = a[r] / duration * s0 * s0;
        cov[(3, r)] = cov[(r, 3)];
        cov[(r, 4)] = -a[r] / duration * s1 * s1;
        cov[(4, r)] = cov[(r, 4)];
    }
    cov[(3, 3)] = s0 * s0;
    cov[(4, 4)] = s1 * s1;
    Some(BurnEstimate {
        burn: Burn::constant(t0, t1, LocalFrame::Rtn, [a.x, a.y, a.z]),
        sigma_mass_flow_per_s: None,
        sigma_scale: 1.0,
        adequacy_p_value: None,
        sigma_accel_km_s2: [0, 1, 2].map(|k| cov[(k, k)].sqrt()),
        sigma_start_s: s0,
        sigma_stop_s: s1,
        covariance: cov,
        joint_covariance: None,
        start_fitted,
        stop_fitted,
        effect_rms_km: 0.5 * a.norm() * duration * duration,
        floor_km,
        edges_converged: true,
    })
}

/// The series that attribution fits: hidden acceleration h and its 1-sigma per sample
/// (inertial axes), which samples are free of manoeuvres, and the block length of the
/// batch-means covariance.
pub struct SeriesFit<'a> {
    pub t: &'a [f64],
    pub h: &'a [Vector3<f64>],
    pub sigma: &'a [Vector3<f64>],
    pub free: &'a [bool],
    pub block_s: f64,
    /// The input's noise floor, km ([`crate::fit::NoiseFloor`]): a candidate whose
    /// acceleration displaces the positions by less over the arc is not significant.
    pub floor_km: f64,
}

/// Per block of the series: X^T X and X^T y of the whitened rows, over every parameter of
/// `models`.
struct Blocks {
    xtx: Vec<DMatrix<f64>>,
    xty: Vec<DVector<f64>>,
}

/// The state context of a sample by its index (shared by threads).
pub type SampleContext<'a> = dyn Fn(usize) -> StateContext + Sync + 'a;

fn accumulate(s: &SeriesFit, ctx: &SampleContext, models: &[Empirical]) -> Blocks {
    let p: usize = models.iter().map(|m| m.count()).sum();
    let t0 = s.t.first().copied().unwrap_or(0.0);
    // Each block's samples: from its first free sample to its last (the others skipped).
    let mut ranges: Vec<std::ops::Range<usize>> = Vec::new();
    let mut current: Option<i64> = None;
    for i in (0..s.t.len()).filter(|&i| s.free[i]) {
        let b = ((s.t[i] - t0) / s.block_s).floor() as i64;
        match ranges.last_mut() {
            Some(r) if current == Some(b) => r.end = i + 1,
            _ => {
                current = Some(b);
                ranges.push(i..i + 1);
            }
        }
    }
    // The blocks are independent: accumulated in parallel, each in sample order.
    let (xtx, xty) = ranges
        .into_par_iter()
        .map(|range| {
            let mut xtx = DMatrix::zeros(p, p);
            let mut xty = DVector::zeros(p);
            let mut basis = Vec::with_capacity(p);
            for i in range.filter(|&i| s.free[i]) {
                let c = ctx(i);
                basis.clear();
                for m in models {
                    m.basis(&c, &mut basis);
                }
                for axis in 0..3 {
                    let w = 1.0 / s.sigma[i][axis].max(1e-300);
                    let y = s.h[i][axis] * w;
                    for a in 0..p {
                        let xa = basis[a][axis] * w;
                        xty[a] += xa * y;
                        for q in 0..=a {
                            xtx[(a, q)] += xa * basis[q][axis] * w;
                        }
                    }
                }
            }
            for a in 0..p {
                for q in 0..a {
                    xtx[(q, a)] = xtx[(a, q)];
                }
            }
            (xtx, xty)
        })
        .unzip();
    Blocks { xtx, xty }
}

/// A fit of the parameters `cols` (indices into the accumulated set): estimates and their
/// sandwich covariance. None when the normal matrix is singular.
struct SubFit {
    beta: DVector<f64>,
    cov: DMatrix<f64>,
}

fn sub_fit(b: &Blocks, cols: &[usize]) -> Option<SubFit> {
    let p = cols.len();
    let nb = b.xty.len();
    let pick = |m: &DMatrix<f64>| DMatrix::from_fn(p, p, |r, c| m[(cols[r], cols[c])]);
    let pickv = |v: &DVector<f64>| DVector::from_fn(p, |r, _| v[cols[r]]);
    let a: DMatrix<f64> = b
        .xtx
        .iter()
        .map(pick)
        .fold(DMatrix::zeros(p, p), |x, y| x + y);
    let g: DVector<f64> = b
        .xty
        .iter()
        .map(pickv)
        .fold(DVector::zeros(p), |x, y| x + y);
    let chol = a.clone().cholesky()?;
    let beta = chol.solve(&g);
    let mut meat = DMatrix::zeros(p, p);
    for k in 0..nb {
        let score = pickv(&b.xty[k]) - pick(&b.xtx[k]) * &beta;
        meat += &score * score.transpose();
    }
    if nb > p {
        meat *= nb as f64 / (nb - p) as f64;
    }
    let ainv = chol.inverse();
    let cov = &ainv * meat * &ainv;
    Some(SubFit { beta, cov })
}

/// Samples at most over which [`displacement`] averages a candidate's acceleration.
const DISPLACEMENT_SAMPLES: usize = 2000;

/// The displacement a candidate force with parameters `beta` makes over the free part of the
/// arc: 1/2 rms|a| D^2, D the span of the free samples, rms over (at most
/// [`DISPLACEMENT_SAMPLES`] evenly spread) free samples. An upper bound on what it can do to
/// the positions (a fitted orbit absorbs part of it): below the noise floor it cannot be
/// significant.
fn displacement(s: &SeriesFit, ctx: &SampleContext, m: Empirical, beta: &[f64]) -> f64 {
    let free: Vec<usize> = (0..s.t.len()).filter(|&i| s.free[i]).collect();
    let (Some(&first), Some(&last)) = (free.first(), free.last()) else {
        return 0.0;
    };
    let span = s.t[last] - s.t[first];
    let stride = (free.len() / DISPLACEMENT_SAMPLES).max(1);
    let (mut sum, mut count) = (0.0, 0.0);
    let mut basis = Vec::with_capacity(beta.len());
    for &i in free.iter().step_by(stride) {
        basis.clear();
        m.basis(&ctx(i), &mut basis);
        let a: Vector3<f64> = basis.iter().zip(beta).map(|(b, x)| b * *x).sum();
        sum += a.norm_squared();
        count += 1.0;
    }
    0.5 * (sum / count).sqrt() * span * span
}

/// Forward selection of force models fitted to the series (generic mode): a candidate
/// enters when its Wald test W with the batch-means covariance, as Hotelling's T^2 scaled to
/// F(k, nb - p - k + 1) with nb blocks and p parameters in the enlarged model, has a p-value
/// below `level`, and it lowers the BIC: Delta BIC = k ln nb - W, the Wald statistic
/// standing for the likelihood ratio under the sandwich covariance and the blocks for the
/// independent observations. (A BIC from the weighted SSE would weigh the candidate against
/// the per-sample noise, most of which lies at periods shorter than the window and says
/// nothing about a slow force.) The best such candidate enters first.
pub fn select_series(
    s: &SeriesFit,
    ctx: &SampleContext,
    forced: &[Empirical],
    candidates: &[Empirical],
    level: f64,
) -> Vec<Attribution> {
    let mut models: Vec<Empirical> = forced.to_vec();
    models.extend(candidates.iter().filter(|m| !forced.contains(m)));
    let blocks = accumulate(s, ctx, &models);
    let nb = blocks.xty.len();
    let mut offsets = Vec::with_capacity(models.len());
    let mut o = 0;
    for m in &models {
        offsets.push(o);
        o += m.count();
    }
    let cols_of = |set: &[Empirical]| -> Vec<usize> {
        set.iter()
            .flat_map(|m| {
                let k = models.iter().position(|x| x == m).expect("accumulated");
                offsets[k]..offsets[k] + m.count()
            })
            .collect()
    };
    let untestable = |m: Empirical, why: String| Attribution {
        model: m.name().to_string(),
        parameters: Vec::new(),
        f_statistic: 0.0,
        df_numerator: m.count(),
        df_denominator: 0,
        p_value: 1.0,
        delta_bic: 0.0,
        retained: false,
        physical: true,
        note: Some(why),
    };
    let params = |f: &SubFit, cols: &[usize], m: Empirical, dof: f64| -> Vec<Parameter> {
        let tq = StudentsT::new(0.0, 1.0, dof.max(1.0))
            .map(|d| d.inverse_cdf(0.975))
            .unwrap_or(1.96);
        let first = cols_of(&[m])[0];
        let at = cols.iter().position(|c| *c == first).expect("in the fit");
        m.parameters()
            .iter()
            .enumerate()
            .map(|(j, (name, unit))| {
                let v = f.beta[at + j];
                let sd = f.cov[(at + j, at + j)].max(0.0).sqrt();
                Parameter {
                    name: name.to_string(),
                    unit: unit.to_string(),
                    value: v,
                    sigma: sd,
                    ci95: [v - tq * sd, v + tq * sd],
                }
            })
            .collect()
    };
    let mut current: Vec<Empirical> = forced.to_vec();
    let mut records: Vec<(Empirical, Attribution)> = Vec::new();
    let mut remaining: Vec<Empirical> = candidates
        .iter()
        .copied()
        .filter(|m| !forced.contains(m))
        .collect();
    let mut base = sub_fit(&blocks, &cols_of(&current));
    loop {
        let mut scored: Vec<(Empirical, Attribution, Option<SubFit>)> = Vec::new();
        for &m in &remaining {
            let mut set = current.clone();
            set.push(m);
            let cols = cols_of(&set);
            let p = cols.len();
            let k = m.count();
            if nb < p + k + 2 {
                scored.push((
                    m,
                    untestable(
                        m,
                        format!(
                            "{nb} blocks of {:.0} s cannot test {p} parameters (the arc is too short for generic-mode attribution)",
                            s.block_s
                        ),
                    ),
                    None,
                ));
                continue;
            }
            let Some(f) = sub_fit(&blocks, &cols) else {
                scored.push((
                    m,
                    untestable(m, "its parameters are not separable from the others' on this arc (singular normal matrix)".into()),
                    None,
                ));
                continue;
            };
            let at = cols.len() - k;
            let bm = f.beta.rows(at, k).into_owned();
            let cm = f.cov.view((at, at), (k, k)).into_owned();
            let w = cm
                .clone()
                .cholesky()
                .map(|c| bm.dot(&c.solve(&bm)))
                .unwrap_or(0.0);
            let nu = (nb - p) as f64;
            let df2 = nu - k as f64 + 1.0;
            let fstat = w * df2 / (nu * k as f64);
            let effect = displacement(s, ctx, m, bm.as_slice());
            let below_floor = effect.is_nan() || effect < s.floor_km;
            let pv = if below_floor {
                1.0
            } else {
                FisherSnedecor::new(k as f64, df2)
                    .map(|d| d.sf(fstat))
                    .unwrap_or(1.0)
            };
            let mut a = Attribution {
                model: m.name().to_string(),
                parameters: params(&f, &cols, m, nu),
                f_statistic: fstat,
                df_numerator: k,
                df_denominator: df2 as usize,
                p_value: pv,
                delta_bic: k as f64 * (nb as f64).ln() - w,
                retained: false,
                physical: true,
                note: below_floor.then(|| {
                    format!(
                        "its displacement over the arc, {effect:.2e} km, is below the noise floor {:.2e} km",
                        s.floor_km
                    )
                }),
            };
            super::attribute::check_physical(&mut a, m);
            scored.push((m, a, Some(f)));
        }
        let pick = super::attribute::best_entrant(&scored, level);
        let done = pick.is_none();
        if let Some(i) = pick {
            let (m, mut a, f) = scored.swap_remove(i);
            a.retained = true;
            current.push(m);
            remaining.retain(|x| *x != m);
            records.retain(|(x, _)| *x != m);
            records.push((m, a));
            base = f;
        }
        for (m, a, _) in scored {
            records.retain(|(x, _)| *x != m);
            records.push((m, a));
        }
        if done || remaining.is_empty() {
            break;
        }
    }
    // Retained models report their values from the final joint fit; forced ones too.
    if let Some(f) = &base {
        let cols = cols_of(&current);
        let dof = nb as f64 - cols.len() as f64;
        for (m, a) in records.iter_mut() {
            if a.retained {
                a.parameters = params(f, &cols, *m, dof);
            }
        }
        for m in forced {
            records.push((
                *m,
                Attribution {
                    model: m.name().to_string(),
                    parameters: params(f, &cols, *m, dof),
                    f_statistic: 0.0,
                    df_numerator: m.count(),
                    df_denominator: 0,
                    p_value: 0.0,
                    delta_bic: 0.0,
                    retained: true,
                    physical: true,
                    note: Some("named in the model: always estimated".into()),
                },
            ));
        }
    }
    let mut out = Vec::new();
    for c in forced.iter().chain(candidates) {
        if let Some((_, a)) = records.iter().find(|(m, _)| m == c)
            && !out.iter().any(|x: &Attribution| x.model == a.model)
        {
            out.push(a.clone());
        }
    }
    out
}
