//! The remainder at the resolution the data support (THEORY section 8): what the batch's
//! burns and retained force models do not explain, estimated per sample on the window the
//! data choose.
//!
//! **Local fits.** About the batch orbit of a segment, the position residual obeys
//! dr'' = G dr + a_rem (G the gravity gradient). On a window of length T, a_rem is modelled as
//! a polynomial of degree `degree` in time along the orbit's RTN axes, and fitted to the
//! residual positions together with a free change of the segment's state: the columns are
//! the position sensitivities of [`super::batch::local_sensitivities`] (6 for the state,
//! 3 per power), which span every such polynomial whatever time it is centred on. The state
//! columns absorb what the orbit's initial state could absorb, so the estimate is free of the
//! batch orbit's own absorption of slow signals, and its covariance says how much of a slow
//! remainder the window can tell from a change of orbit. For T well below an orbital period
//! the variance at the window's centre is THEORY's 720 sigma^2 dt / T^5 for degree 0 and 1
//! (the odd terms decouple), larger by a constant factor for degree 2.
//!
//! **The ladder and the rule.** Windows T_k = T_0 2^k, T_0 = `min_window_steps` median
//! steps, up to the segment. Per sample and per RTN component, Lepski's intersection of
//! confidence intervals: walking up the ladder, the intervals [a_k - gamma s_k, a_k + gamma
//! s_k] keep a common point while the bias of the longer windows stays below their noise; the
//! chosen scale is, among the consistent ones, that of the smallest sigma (the longest, unless
//! a long window cannot separate the remainder from the orbit). Long windows are fitted at
//! centres T/16 apart and interpolated between (the estimate of a window-T fit changes on the
//! scale T).
//!
//! **Significance.** Where the chosen estimate is not significant (chi-square of its three
//! components at `level`, Bonferroni over the arc's independent windows of that length),
//! the remainder is set to zero and the best estimate is the parametric part alone.

use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use rayon::prelude::*;
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::InverseError;
use super::batch::{self, BatchSolution, POWER_UNIT_S};
use crate::dynamics::Dynamics;
use crate::dynamics::local::rtn;
use crate::ephemeris::Ephemeris;

/// Settings of the adaptive remainder. Every field is written into the report.
#[derive(Debug, Clone, Serialize)]
pub struct AdaptiveSettings {
    /// Degree of the local polynomial in time of the remainder, 0..=3. Default 2 (the
    /// centre's bias is of fourth order in T, so smooth signals allow long windows).
    pub degree: usize,
    /// Shortest window, median sample steps. Default 16.
    pub min_window_steps: f64,
    /// Longest window, s; None: the batch segment.
    pub max_window_s: Option<f64>,
    /// Lepski's threshold: a longer window is accepted while its estimate stays within
    /// `kappa` sigmas (of the difference) of every shorter window's. Default 4 (about
    /// sqrt(2 ln n) for the 1e4 to 1e5 comparisons of an arc: a noise excursion seldom stops
    /// the climb).
    pub kappa: f64,
    /// Factor on the chosen window's sigma for the bias the rule lets through. Default 1.2.
    pub widen: f64,
    /// Significance level of a remainder, per arc. Default 1e-3.
    pub level: f64,
}

impl Default for AdaptiveSettings {
    fn default() -> Self {
        AdaptiveSettings {
            degree: 2,
            min_window_steps: 16.0,
            max_window_s: None,
            kappa: 4.0,
            widen: 1.2,
            level: 1e-3,
        }
    }
}

/// The remainder at one sample.
#[derive(Debug, Clone, Copy)]
pub struct RemainderSample {
    /// Estimate, km/s^2, inertial axes (zero where not significant).
    pub a: Vector3<f64>,
    /// Its covariance, inertial, km^2/s^4: the chosen window's, times `widen`^2. Where the
    /// remainder is significant, this is the covariance of the whole best estimate
    /// (parametric part plus remainder): the local fits are made to the positions less the
    /// parametric part and absorb its error.
    pub cov: Matrix3<f64>,
    /// The chosen window, s (the shortest of the three components').
    pub window_s: f64,
    /// Whether the remainder is significant at this sample.
    pub significant: bool,
    /// The chosen estimate over its sigma per RTN axis, before the significance test (about
    /// unit normal where nothing remains).
    pub z_rtn: Vector3<f64>,
}

/// One window's fit: the polynomial coefficients (RTN, per power) about its centre and their
/// covariance.
struct WindowFit {
    centre_h: f64,
    half_h: f64,
    coef: DVector<f64>,
    cov: DMatrix<f64>,
}

impl WindowFit {
    /// The estimate (RTN) and its covariance at time `u_h` (hours from the segment start):
    /// a = sum_k w^k c_k, C_ab = sum_kj w^k w^j cov(c_ka, c_jb), with w the scaled offset
    /// from the centre (the evaluation row's block structure, not a dense product).
    fn at(&self, u_h: f64, powers: usize) -> (Vector3<f64>, Matrix3<f64>) {
        let w = (u_h - self.centre_h) / self.half_h;
        let mut est = Vector3::zeros();
        let mut cov = Matrix3::zeros();
        let mut wk = 1.0;
        for k in 0..powers {
            for a in 0..3 {
                est[a] += wk * self.coef[3 * k + a];
            }
            let mut wj = 1.0;
            for j in 0..powers {
                let f = wk * wj;
                for a in 0..3 {
                    for b in 0..3 {
                        cov[(a, b)] += f * self.cov[(3 * k + a, 3 * j + b)];
                    }
                }
                wj *= w;
            }
            wk *= w;
        }
        (est, cov)
    }
}

/// One window length's fits on a grid of centres T/16 apart (every sample for short
/// windows), shifted inside the segment at its ends: those the current block of samples
/// needs (the grid points at and after each of its samples' first), made as the sweep over
/// the segment reaches them and dropped behind it.
struct Level {
    /// The centres, hours from the segment start.
    grid: Vec<f64>,
    /// The windows' half length, hours.
    half_h: f64,
    /// The grid index of `fits[0]`.
    first: usize,
    /// The fits at `first..`, None where too few samples or a singular normal matrix.
    fits: VecDeque<Option<WindowFit>>,
}

impl Level {
    /// The grid of a window of `window_h` hours on the sample times `u` (hours).
    fn new(u: &[f64], window_h: f64) -> Self {
        let (u0, u1) = (u[0], u[u.len() - 1]);
        let half = 0.5 * window_h;
        let step = (window_h / 16.0).max(1e-9);
        let (c0, c1) = if u1 - u0 <= window_h {
            let c = 0.5 * (u0 + u1);
            (c, c)
        } else {
            (u0 + half, u1 - half)
        };
        let count = if c1 > c0 {
            (((c1 - c0) / step).ceil() as usize).max(1)
        } else {
            0
        };
        Level {
            grid: (0..=count)
                .map(|m| c0 + (c1 - c0) * m as f64 / count.max(1) as f64)
                .collect(),
            half_h: half.min(0.5 * (u1 - u0)),
            first: 0,
            fits: VecDeque::new(),
        }
    }

    /// The grid index of the fit at or before time `x` (the first where none is before).
    fn index(&self, x: f64) -> usize {
        let grid = &self.grid;
        if grid.len() == 1 {
            0
        } else {
            grid.partition_point(|g| *g <= x).clamp(1, grid.len() - 1) - 1
        }
    }

    /// Drops the fits before grid index `lo`; returns the next index to make.
    fn advance(&mut self, lo: usize) -> usize {
        while self.first < lo && !self.fits.is_empty() {
            self.fits.pop_front();
            self.first += 1;
        }
        if self.fits.is_empty() {
            self.first = lo;
        }
        self.first + self.fits.len()
    }

    /// The fit at grid index `m`, made (see [`Level::advance`]).
    fn fit(&self, m: usize) -> Option<&WindowFit> {
        self.fits.get(m.checked_sub(self.first)?)?.as_ref()
    }

    /// The estimate at time `x` (hours): the fits either side of it interpolated linearly,
    /// or the one there is; None where neither fitted.
    fn at(&self, x: f64, powers: usize) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        let grid = &self.grid;
        let m = self.index(x);
        let (fa, fb) = (self.fit(m), self.fit(m + 1));
        match (fa, fb) {
            (Some(fa), Some(fb)) if grid.len() > 1 => {
                let f = ((x - grid[m]) / (grid[m + 1] - grid[m])).clamp(0.0, 1.0);
                let (ea, ca) = fa.at(x, powers);
                let (eb, cb) = fb.at(x, powers);
                Some((ea * (1.0 - f) + eb * f, ca * (1.0 - f) + cb * f))
            }
            (Some(fa), _) => Some(fa.at(x, powers)),
            (None, Some(fb)) => Some(fb.at(x, powers)),
            (None, None) => None,
        }
    }
}

/// The samples whose local fits are made in one parallel sweep: the fits held at once are
/// those of a block per level (some 500 of 0.8 kB each at the default ladder: about one
/// per sample at the shortest window, half that at the next, ...), not the segment's.
const BLOCK_SAMPLES: usize = 256;

/// The remainder of a batch solution at every sample it covers, with the noise `sigma_km`
/// per coordinate.
pub(crate) fn remainder(
    e: &Ephemeris,
    known: &Dynamics,
    sol: &BatchSolution,
    sigma_km: f64,
    settings: &AdaptiveSettings,
    integrator: &crate::dynamics::propagate::IntegratorSettings,
) -> Result<Vec<RemainderSample>, InverseError> {
    let powers = settings.degree + 1;
    let dt = e.step_stats().map(|s| s.median_s).unwrap_or(1.0);
    let span = e.t_s(e.len() - 1) - e.t_s(0);
    let mut out = Vec::with_capacity(sol.r.len());
    let mut at = 0;
    for (s, &(a, b)) in sol.segments.iter().enumerate() {
        let basis = batch::local_sensitivities(e, known, sol, s, powers, integrator)?;
        let t0 = e.t_s(a);
        let u: Vec<f64> = (a..b).map(|i| (e.t_s(i) - t0) / POWER_UNIT_S).collect();
        let y: Vec<Vector3<f64>> = (a..b).map(|i| e.positions[i] - sol.r[at + i - a]).collect();
        let levels = ladder(
            &u,
            dt * settings.min_window_steps,
            settings.max_window_s,
            powers,
        );
        // The fits of every level, made block by block and evaluated per sample as the rule
        // asks (neither stored for the segment nor evaluated per level and sample ahead: that
        // was the analysis' peak heap, 1.1 kB per sample).
        let mut fitted: Vec<Level> = levels
            .iter()
            .map(|t_window| Level::new(&u, t_window / POWER_UNIT_S))
            .collect();
        let mut available = Vec::with_capacity(levels.len());
        let mut todo = Vec::new();
        for k0 in (0..b - a).step_by(BLOCK_SAMPLES) {
            let k1 = (k0 + BLOCK_SAMPLES).min(b - a);
            todo.clear();
            for (l, level) in fitted.iter_mut().enumerate() {
                let lo = level.index(u[k0]);
                let hi = (level.index(u[k1 - 1]) + 1).min(level.grid.len() - 1);
                let next = level.advance(lo);
                todo.extend((next..=hi).map(|m| (l, m)));
            }
            let made: Vec<Option<WindowFit>> = todo
                .par_iter()
                .map(|&(l, m)| {
                    let level = &fitted[l];
                    fit_window(
                        &u,
                        &y,
                        &basis,
                        level.grid[m],
                        level.half_h,
                        powers,
                        sigma_km,
                        WINDOW_BLOCK_SAMPLES,
                    )
                })
                .collect();
            for (&(l, _), fit) in todo.iter().zip(made) {
                fitted[l].fits.push_back(fit);
            }
            for k in k0..k1 {
                available.clear();
                available.extend(
                    fitted
                        .iter()
                        .enumerate()
                        .filter_map(|(l, level)| level.at(u[k], powers).map(|(x, c)| (l, x, c))),
                );
                let Some(choice) = choose_among(&available, settings.kappa) else {
                    return Err(InverseError::Singular {
                        object: e.object.clone(),
                        quantity: format!(
                            "every local remainder fit at sample {} (t = {} s)",
                            a + k,
                            e.t_s(a + k)
                        ),
                    });
                };
                let window_s = levels[choice.level];
                let settled = settle(&choice, window_s, span, settings);
                let i = at + k;
                let m = rtn(&sol.r[i], &sol.v[i]).unwrap_or_else(Matrix3::identity);
                out.push(RemainderSample {
                    a: m * settled.est,
                    cov: m * settled.cov * m.transpose(),
                    window_s,
                    significant: settled.significant,
                    z_rtn: settled.z,
                });
            }
        }
        at += b - a;
    }
    Ok(out)
}

/// A choice of the rule tested and widened (RTN).
pub(super) struct Settled {
    /// The estimate where significant, else zero.
    pub(super) est: Vector3<f64>,
    /// The chosen window's covariance times `widen`^2, plus the bias the rule let through.
    pub(super) cov: Matrix3<f64>,
    pub(super) significant: bool,
    /// The estimate over its sigma per axis, before the test.
    pub(super) z: Vector3<f64>,
}

/// The significance test of a choice made at `window_s` on a span of `span_s` (chi-square
/// of its three components at `settings.level`, Bonferroni over the span's independent
/// windows of that length) and its covariance widened for the bias.
pub(super) fn settle(
    c: &Choice,
    window_s: f64,
    span_s: f64,
    settings: &AdaptiveSettings,
) -> Settled {
    let chi2 = chi_square(&c.est, &c.cov);
    let windows = (span_s / window_s).max(1.0);
    let p = ChiSquared::new(3.0).expect("dof 3").sf(chi2) * windows;
    let significant = p < settings.level;
    Settled {
        est: if significant { c.est } else { Vector3::zeros() },
        cov: c.cov * (settings.widen * settings.widen) + Matrix3::from_diagonal(&c.bias2),
        significant,
        z: Vector3::from_fn(|i, _| {
            let v = c.cov[(i, i)];
            if v > 0.0 { c.est[i] / v.sqrt() } else { 0.0 }
        }),
    }
}

/// The window lengths of a segment with sample times `u` (hours), s: T_0 2^k below the
/// segment's span, then the span itself (or `max_s`).
fn ladder(u: &[f64], t_min: f64, max_s: Option<f64>, powers: usize) -> Vec<f64> {
    let span = (u[u.len() - 1] - u[0]) * POWER_UNIT_S;
    let top = max_s.map_or(span, |m| m.min(span));
    // A window must hold enough samples for the state and the polynomial.
    let per_axis = 2 + powers + 2;
    let n = u.len() as f64;
    let t_min = t_min.max(span * per_axis as f64 / n.max(1.0));
    let mut out = Vec::new();
    let mut t = t_min;
    while t < top * 0.75 && out.len() < 40 {
        out.push(t);
        t *= 2.0;
    }
    out.push(top.max(t_min.min(top)));
    out
}

/// Samples per block of a window's design in the analysis ([`fit_window`]).
const WINDOW_BLOCK_SAMPLES: usize = 128;

/// The least-squares fit of the state change and the centred polynomial on the samples
/// within `half_h` hours of `centre_h`, its design reduced `block` samples at a time
/// ([`WINDOW_BLOCK_SAMPLES`] in the analysis); None when the window holds too few samples or
/// its normal matrix is singular.
#[allow(clippy::too_many_arguments)]
fn fit_window(
    u: &[f64],
    y: &[Vector3<f64>],
    basis: &batch::Sensitivities,
    centre_h: f64,
    half_h: f64,
    powers: usize,
    sigma_km: f64,
    block: usize,
) -> Option<WindowFit> {
    let eps = 1e-9 * half_h.max(1e-9);
    let i0 = u.partition_point(|x| *x < centre_h - half_h - eps);
    let i1 = u.partition_point(|x| *x <= centre_h + half_h + eps);
    let p = 6 + 3 * powers;
    if 3 * (i1 - i0) < 2 * p {
        return None;
    }
    // Binomial re-centring: the response to w^k, w = (u - c) / h, from the responses to u^q.
    let mut mix = vec![vec![0.0; powers]; powers];
    for (k, row) in mix.iter_mut().enumerate() {
        for (q, x) in row.iter_mut().enumerate().take(k + 1) {
            *x = binomial(k, q) * (-centre_h).powi((k - q) as i32) / half_h.powi(k as i32);
        }
    }
    // Re-based on the anchor sample nearest the centre (the columns from the segment's start
    // mix the state's directions and carry the homogeneous response accumulated since then):
    // the state columns become Phi(t, t_m) and the forced ones start from zero at t_m. The
    // fit is the same whatever t_m (a change of the state's coordinates); near the window
    // its columns are well conditioned. Anchors are 4 samples apart, a window holds at
    // least 4 + 2 powers samples (10 at the default degree).
    let m = basis.anchor_near((u.partition_point(|x| *x < centre_h)).clamp(i0, i1 - 1));
    let full_m = basis
        .full(m)
        .expect("anchor_near gives an anchor of the segment");
    let inv_m = full_m.columns(0, 6).into_owned().lu().try_inverse()?;
    let forced_m = &inv_m * full_m.columns(6, 3 * powers);
    // The re-based, re-centred columns as one change of coordinates T (p x p) of a sample's
    // raw rows [Phi | S]: the state's Phi inv_m, the power k's sum over q <= k of
    // mix[k][q] (S_q - Phi forced_m_q) (per axis).
    let mut change = DMatrix::<f64>::zeros(p, p);
    change.view_mut((0, 0), (6, 6)).copy_from(&inv_m);
    for (k, row) in mix.iter().enumerate() {
        for a in 0..3 {
            let c = 6 + 3 * k + a;
            for (q, w) in row.iter().enumerate().take(k + 1) {
                change[(6 + 3 * q + a, c)] += w;
                for j in 0..6 {
                    change[(j, c)] -= w * forced_m[(j, 3 * q + a)];
                }
            }
        }
    }
    // The design [A | obs] reduced to its triangle block by block: Householder reflections
    // of the triangle so far stacked on the next block's rows, in place (the normal
    // equations would square a condition number that reaches 1e7 on short windows; the
    // whole design at once held 0.8 MB per fit of the 6-h fixture's longest window, 3 MB on
    // a day). The last column carries Q^T obs.
    let cols = p + 1;
    let block_rows = 3 * block;
    let ld = cols + block_rows.min(3 * (i1 - i0));
    let mut work = DMatrix::<f64>::zeros(ld, cols);
    let t = change.as_slice();
    let mut top = 0;
    let mut at = i0;
    while at < i1 {
        let end = (at + block).min(i1);
        let rows = top + 3 * (end - at);
        let data = work.as_mut_slice();
        for i in at..end {
            // Column-major 3 x p: entry (r, j) at 3 j + r.
            let s = basis.position_slice(i);
            let row = top + 3 * (i - at);
            // T's rows below the state's are zero in the state's columns, and in a power's
            // column nonzero only on its axis' powers up to its own.
            for c in 0..p {
                let tc = &t[c * p..(c + 1) * p];
                let (k, a) = ((c.max(6) - 6) / 3, (c.max(6) - 6) % 3);
                for r in 0..3 {
                    let mut v = 0.0;
                    for (j, w) in tc[..6].iter().enumerate() {
                        v += s[3 * j + r] * w;
                    }
                    if c >= 6 {
                        for q in 0..=k {
                            let j = 6 + 3 * q + a;
                            v += s[3 * j + r] * tc[j];
                        }
                    }
                    data[c * ld + row + r] = v;
                }
            }
            for r in 0..3 {
                data[p * ld + row + r] = y[i][r];
            }
        }
        top = crate::numeric::triangularize(&mut work, rows);
        at = end;
    }
    if top < cols {
        return None;
    }
    // Column scaling of the triangle (its columns have the design's norms), then the
    // coefficients and their covariance from it.
    let scale: Vec<f64> = (0..p)
        .map(|j| {
            let d = work.view((0, j), (j + 1, 1)).norm();
            if d > 0.0 { 1.0 / d } else { 0.0 }
        })
        .collect();
    if scale.contains(&0.0) {
        return None;
    }
    let mut r = work.view((0, 0), (p, p)).into_owned();
    for (j, sc) in scale.iter().enumerate() {
        r.column_mut(j).scale_mut(*sc);
    }
    if (0..p).any(|j| r[(j, j)].abs() < 1e-12 * r[(0, 0)].abs().max(1e-300)) {
        return None;
    }
    let qty = work.view((0, p), (p, 1)).into_owned();
    let z = r.solve_upper_triangular(&qty)?;
    let r_inv = r.solve_upper_triangular(&DMatrix::identity(p, p))?;
    let inv = &r_inv * r_inv.transpose();
    let q = 3 * powers;
    let coef = DVector::from_fn(q, |i, _| z[6 + i] * scale[6 + i]);
    let var = sigma_km * sigma_km;
    let cov = DMatrix::from_fn(q, q, |i, j| {
        inv[(6 + i, 6 + j)] * scale[6 + i] * scale[6 + j] * var
    });
    if !coef.iter().chain(cov.iter()).all(|x| x.is_finite()) {
        return None;
    }
    Some(WindowFit {
        centre_h,
        half_h,
        coef,
        cov,
    })
}

fn binomial(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |acc, j| acc * (n - j) as f64 / (j + 1) as f64)
}

/// Lepski's choice at one sample, per RTN component, among the estimates `available` there
/// (level, estimate, covariance; shortest window first): among the levels whose estimate
/// agrees with every shorter level's within `kappa` sigmas of their difference (nested
/// windows: var(a_j - a_l) = |s_j^2 - s_l^2|), the one of the smallest sigma. Returns the
/// estimate, its covariance (the chosen levels' variances, and their covariances where two
/// components chose the same level), the shortest chosen level and the bias estimate; None
/// when nothing is available.
pub(super) fn choose_among(
    available: &[(usize, Vector3<f64>, Matrix3<f64>)],
    kappa: f64,
) -> Option<Choice> {
    let mut chosen = [usize::MAX; 3];
    let mut bias2 = Vector3::zeros();
    // The test |a - b| <= kappa sqrt(var) compared squared (both sides are non-negative): no
    // square root per pair of levels, the rule's cost at every sample.
    let kappa2 = kappa * kappa;
    for (c, pick) in chosen.iter_mut().enumerate() {
        let mut best = f64::INFINITY;
        for (i, (_, a, cov)) in available.iter().enumerate() {
            let s2 = cov[(c, c)].max(0.0);
            // Only a smaller sigma can be chosen: the agreement is asked of those alone.
            if s2 >= best {
                continue;
            }
            let agrees = available[..i].iter().all(|(_, b, cb)| {
                let t2 = cb[(c, c)].max(0.0);
                let var = (t2 - s2).abs().max(1e-3 * (t2 + s2));
                let d = a[c] - b[c];
                d * d <= kappa2 * var
            });
            if agrees {
                best = s2;
                *pick = i;
                // The bias the rule let through, estimated from the two next shorter windows:
                // the larger squared difference less its expected noise (floored at 0).
                bias2[c] = available[i.saturating_sub(2)..i]
                    .iter()
                    .map(|(_, b, cb)| {
                        let t2 = cb[(c, c)].max(0.0);
                        ((a[c] - b[c]).powi(2) - (t2 - s2).abs()).max(0.0)
                    })
                    .fold(0.0, f64::max);
            }
        }
    }
    if chosen.contains(&usize::MAX) {
        return None;
    }
    let mut est = Vector3::zeros();
    let mut cov = Matrix3::zeros();
    for i in 0..3 {
        let (_, a, c) = &available[chosen[i]];
        est[i] = a[i];
        for j in 0..3 {
            if chosen[j] == chosen[i] {
                cov[(i, j)] = c[(i, j)];
            }
        }
    }
    Some(Choice {
        est,
        cov,
        level: chosen.iter().map(|i| available[*i].0).min().expect("three"),
        bias2,
    })
}

/// The rule's choice at one sample: the estimate (RTN), its noise covariance, the shortest
/// chosen level, and the squared bias estimated per component.
pub(super) struct Choice {
    pub(super) est: Vector3<f64>,
    pub(super) cov: Matrix3<f64>,
    pub(super) level: usize,
    pub(super) bias2: Vector3<f64>,
}

/// The chi-square of an estimate against its covariance (per axis where it is singular).
pub(super) fn chi_square(a: &Vector3<f64>, cov: &Matrix3<f64>) -> f64 {
    match cov.try_inverse() {
        Some(ci) => (a.transpose() * ci * a)[(0, 0)].max(0.0),
        None => (0..3)
            .map(|i| {
                let v = cov[(i, i)];
                if v > 0.0 { a[i] * a[i] / v } else { 0.0 }
            })
            .sum(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binomials_are_pascal_s() {
        assert_eq!(binomial(4, 2), 6.0);
        assert_eq!(binomial(3, 0), 1.0);
        assert_eq!(binomial(5, 5), 1.0);
    }

    #[test]
    fn the_ladder_doubles_up_to_the_span() {
        let u: Vec<f64> = (0..2161).map(|i| i as f64 * 10.0 / 3600.0).collect();
        let l = ladder(&u, 160.0, None, 3);
        assert_eq!(l[0], 160.0);
        assert!(l.windows(2).all(|w| w[1] > w[0]));
        assert!((l[l.len() - 1] - 21600.0).abs() < 1e-6, "{l:?}");
    }

    /// A window's fit does not depend on how its design is reduced: blocks of 128 and of 7
    /// samples against the whole design at once agree to rounding (1e-9 of the coefficients
    /// and of the variances: a condition number of ~1e3 at 1e-16 each). The basis: free
    /// flight (Phi = [[I, tI], [0, I]]) and the responses t^(k+2) / ((k+1)(k+2)) to
    /// accelerations t^k per axis, on 1000 samples a minute apart (a segment of 16.65 h); the
    /// observations a quadratic acceleration's response plus a deterministic wiggle.
    #[test]
    fn a_window_fit_is_the_same_whatever_its_blocks() {
        let powers = 3;
        let cols = 6 + 3 * powers;
        let n = 1000;
        let u: Vec<f64> = (0..n).map(|i| i as f64 / 60.0).collect();
        let mats: Vec<DMatrix<f64>> = u
            .iter()
            .map(|&t| {
                DMatrix::from_fn(6, cols, |i, j| {
                    if j < 6 {
                        let (ri, rj) = (i % 3, j % 3);
                        if ri != rj {
                            0.0
                        } else if i < 3 && j >= 3 {
                            t
                        } else if (i < 3) == (j < 3) {
                            1.0
                        } else {
                            0.0
                        }
                    } else {
                        let (k, axis) = ((j - 6) / 3, (j - 6) % 3);
                        let k = k as i32;
                        if i % 3 != axis {
                            0.0
                        } else if i < 3 {
                            t.powi(k + 2) / ((k + 1) * (k + 2)) as f64
                        } else {
                            t.powi(k + 1) / (k + 1) as f64
                        }
                    }
                })
            })
            .collect();
        let basis = batch::Sensitivities::from_matrices(cols, &mats);
        let y: Vec<Vector3<f64>> = u
            .iter()
            .enumerate()
            .map(|(i, &t)| {
                let wiggle = 1e-3 * ((i * 7919 % 1000) as f64 / 1000.0 - 0.5);
                Vector3::new(0.1 + 0.02 * t * t, -0.3 * t, 1e-3 * t.powi(4) / 12.0)
                    + Vector3::repeat(wiggle)
            })
            .collect();
        let fit = |block| fit_window(&u, &y, &basis, 8.0, 6.0, powers, 1e-3, block).expect("a fit");
        let whole = fit(n);
        // 128 and 7 leave a partial last block (721 samples); 1 and 5 start from blocks of
        // fewer rows than columns (3 and 15 against 16).
        for block in [128, 7, 5, 1] {
            let f = fit(block);
            for (a, b) in f.coef.iter().zip(whole.coef.iter()) {
                assert!((a - b).abs() <= 1e-9 * whole.coef.amax(), "{a} {b}");
            }
            for (a, b) in f.cov.iter().zip(whole.cov.iter()) {
                assert!((a - b).abs() <= 1e-9 * whole.cov.amax(), "{a} {b}");
            }
        }
        // The accelerations recovered (km/h^2; coefficients of w^k, w = (u - 8) / 6): along
        // x the constant 0.04 of 0.02 u^2; along z 1e-3 u^2 = 1e-3 (64 + 96 w + 36 w^2). The
        // wiggle (1e-3 km peak to peak) leaves up to 2.3e-5 km/h^2 on each (measured).
        for (i, truth) in [(0, 0.04), (2, 0.064), (5, 0.096), (8, 0.036), (1, 0.0)] {
            assert!(
                (whole.coef[i] - truth).abs() < 1e-4,
                "{i}: {}",
                whole.coef[i]
            );
        }
    }

    #[test]
    fn the_rule_keeps_the_longest_window_that_agrees_with_the_shorter_ones() {
        let level = |a: f64, s: f64| (Vector3::repeat(a), Matrix3::identity() * s * s);
        // Consistent up to the third level; the fourth departs from the third by 10 sigma of
        // their difference (sqrt(1 - 0.25)).
        let levels = [
            level(0.0, 4.0),
            level(1.0, 2.0),
            level(0.5, 1.0),
            level(10.0, 0.5),
        ];
        let available: Vec<_> = levels
            .iter()
            .enumerate()
            .map(|(l, x)| (l, x.0, x.1))
            .collect();
        let c = choose_among(&available, 4.0).expect("a choice");
        assert_eq!(c.level, 2);
        assert_eq!(c.est, Vector3::repeat(0.5));
        assert_eq!(c.cov[(0, 0)], 1.0);
        // The bias from the second level: 0.5^2 less the noise of the difference (4 - 1).
        assert_eq!(c.bias2[0], 0.0);
    }
}
