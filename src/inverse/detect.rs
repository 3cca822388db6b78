//! Manoeuvre detection with unknown start and stop times, on the per-sample hidden
//! acceleration h_i (RTN) and its 1-sigma s_i from the reference-orbit smoothing.
//!
//! Statistic: q_i = sum_k (h_ik / s_ik)^2, chi-square with 3 degrees of freedom under "no
//! manoeuvre". Two corrections make the false-alarm rate hold on real data:
//! - scale: the reported sigmas can be off (model errors, coloured noise), so q is divided by
//!   c^2 = max(1, Q25(q) / F^-1(0.25)), the ratio of the series' lower quartile to the
//!   chi-square's. A lower quartile stays clean while manoeuvres cover less than 3/4 of the
//!   arc, and heavy-tailed residuals move it far less than a mean or a maximum. c never makes
//!   the test more sensitive than the fit's own sigmas.
//! - multiplicity: the smoothing correlates samples over its window T, so an arc of span D
//!   holds about n = D / T independent tests; each is run at p = alpha / n (Bonferroni), so
//!   the probability of any false alarm per arc is at most alpha.
//!
//! - heavy tails: the threshold is the larger of the chi-square one and an extrapolation of
//!   the series' own tail (an exponential fitted to the excesses over its 90 % quantile, on
//!   the samples away from the runs above the chi-square threshold). On Gaussian residuals
//!   the two agree within ~10 %; on residuals dominated by unmodelled forces (a predicted ISS
//!   ephemeris against a degree-8 field) the tail's is the larger.
//!
//! A run of samples above the threshold is a candidate. Its edges are first guesses for the
//! finite-burn fit: where the acceleration projected on the run's peak direction falls below
//! half of its peak, extended by one sample. The candidates then go to the batch fit, which
//! estimates the edges to a fraction of a sample and confirms each burn by a Wald test.

use nalgebra::Vector3;
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// Settings of the detector.
#[derive(Debug, Clone, Serialize)]
pub struct DetectSettings {
    /// Probability of reporting a manoeuvre in an arc that has none. Default 1e-3.
    pub false_alarm: f64,
    /// Candidates whose guessed intervals come closer than this (s), or than the smoothing
    /// window if that is longer, are merged: the smoothed acceleration rings on either side of
    /// a strong burn, and two burns closer than the window are not resolved by it anyway (the
    /// batch fit of the merged interval then shows the structure). Default 0.
    pub merge_gap_s: f64,
    /// The model-error floor K: a burn is a manoeuvre only when its delta-V exceeds K times
    /// the delta-V that the known model's own error gives over the burn's duration (or the raw
    /// estimate's window, if longer). The model's error level is the raw estimate's scatter
    /// beyond its sigma, per RTN axis, outside one window of the first candidates, taken in
    /// the burn's direction. Against a complete model that level is zero and the floor
    /// vanishes; against a real orbit it is what the field's, the tides' and the surface
    /// forces' errors leave (about 2e-10 km/s^2 for a precise 800-km orbit against
    /// `field:40,sun,moon`), whose excursions over tens of minutes a Wald test on the fit's
    /// sigmas takes for burns. Default 8; 0 turns it off.
    pub model_floor: f64,
}

impl Default for DetectSettings {
    fn default() -> Self {
        DetectSettings {
            false_alarm: 1e-3,
            merge_gap_s: 0.0,
            model_floor: 8.0,
        }
    }
}

/// A detected candidate: sample indices of its guessed first and last burning samples.
#[derive(Debug, Clone, Serialize)]
pub struct Candidate {
    pub first: usize,
    pub last: usize,
    pub start_s: f64,
    pub stop_s: f64,
    /// Largest statistic in the run (after scaling).
    pub peak: f64,
    /// Unit direction of the peak acceleration (RTN).
    pub direction_rtn: [f64; 3],
    /// Mean acceleration over the guessed interval, RTN km/s^2.
    pub mean_rtn: [f64; 3],
}

/// What the detector measured.
#[derive(Debug, Clone, Serialize)]
pub struct Detection {
    pub candidates: Vec<Candidate>,
    /// Scale c^2 applied to the statistic.
    pub scale: f64,
    /// Independent tests n and the per-test level alpha / n.
    pub tests: f64,
    pub per_test_level: f64,
    /// Threshold on q / c^2: the larger of the Gaussian one (chi-square) and the empirical
    /// tail's.
    pub threshold: f64,
    pub gaussian_threshold: f64,
    pub tail_threshold: f64,
}

/// Chi-square(3) quantile at probability 0.25.
fn chi3_q25() -> f64 {
    ChiSquared::new(3.0).expect("dof 3").inverse_cdf(0.25)
}

/// Detects candidates. `t` are sample times (s), `h` and `s` the RTN hidden acceleration and
/// its 1-sigma per axis, `window_s` the smoothing's effective window, `exclude` marks samples
/// already explained (inside fitted burns), which neither trigger nor calibrate.
pub fn detect(
    t: &[f64],
    h: &[Vector3<f64>],
    s: &[Vector3<f64>],
    window_s: f64,
    exclude: &[bool],
    settings: &DetectSettings,
) -> Detection {
    let n = t.len();
    let q: Vec<f64> = (0..n)
        .map(|i| {
            (0..3)
                .map(|k| {
                    let sk = s[i][k].max(1e-300);
                    (h[i][k] / sk).powi(2)
                })
                .sum()
        })
        .collect();
    // Order statistics by selection, not a sort: the same elements (a total order).
    let mut free: Vec<f64> = (0..n).filter(|&i| !exclude[i]).map(|i| q[i]).collect();
    let q25 = if free.is_empty() {
        chi3_q25()
    } else {
        let k = free.len() / 4;
        *free.select_nth_unstable_by(k, f64::total_cmp).1
    };
    let scale = (q25 / chi3_q25()).max(1.0);
    let span = t.last().copied().unwrap_or(0.0) - t.first().copied().unwrap_or(0.0);
    let tests = (span / window_s.max(1e-9)).max(1.0);
    let per_test_level = settings.false_alarm / tests;
    let gaussian = ChiSquared::new(3.0)
        .expect("dof 3")
        .inverse_cdf(1.0 - per_test_level);
    // The empirical tail: outside the runs above the Gaussian threshold (with a margin of one
    // window), P(q > x) ~ 0.1 exp(-(x - u) / beta) above the 90 % quantile u, beta the mean
    // excess (the exponential tail of a chi-square, heavier for heavy-tailed residuals).
    let mut quiet = vec![true; n];
    for i in 0..n {
        if exclude[i] || q[i] / scale > gaussian {
            let lo = t[i] - window_s;
            let hi = t[i] + window_s;
            let a = t.partition_point(|x| *x < lo);
            let b = t.partition_point(|x| *x <= hi);
            quiet[a..b].iter_mut().for_each(|x| *x = false);
        }
    }
    let mut rest: Vec<f64> = (0..n).filter(|&i| quiet[i]).map(|i| q[i] / scale).collect();
    let tail = if rest.len() >= 100 {
        // The 90 % quantile by selection; the excesses above it summed in ascending order,
        // as from a full sort (only the upper tenth is sorted).
        let k = rest.len() * 9 / 10;
        let (_, &mut u, upper) = rest.select_nth_unstable_by(k, f64::total_cmp);
        upper.sort_by(f64::total_cmp);
        let ex: Vec<f64> = upper.iter().filter(|x| **x > u).map(|x| x - u).collect();
        let beta = ex.iter().sum::<f64>() / ex.len().max(1) as f64;
        u + beta * (0.1 / per_test_level).ln()
    } else {
        gaussian
    };
    let threshold = gaussian.max(tail);
    let above: Vec<bool> = (0..n)
        .map(|i| !exclude[i] && q[i] / scale > threshold)
        .collect();
    let mut candidates: Vec<Candidate> = Vec::new();
    let mut i = 0;
    while i < n {
        if !above[i] {
            i += 1;
            continue;
        }
        let mut j = i;
        while j + 1 < n && above[j + 1] {
            j += 1;
        }
        let peak_i = (i..=j)
            .max_by(|a, b| q[*a].total_cmp(&q[*b]))
            .expect("non-empty run");
        let dir = h[peak_i].normalize();
        let proj = |k: usize| h[k].dot(&dir);
        let half = 0.5 * proj(peak_i);
        let (mut a, mut b) = (peak_i, peak_i);
        while a > 0 && !exclude[a - 1] && proj(a - 1) > half {
            a -= 1;
        }
        while b + 1 < n && !exclude[b + 1] && proj(b + 1) > half {
            b += 1;
        }
        let mean = (a..=b).map(|k| h[k]).sum::<Vector3<f64>>() / (b - a + 1) as f64;
        candidates.push(Candidate {
            first: a,
            last: b,
            start_s: t[a],
            stop_s: t[b],
            peak: q[peak_i] / scale,
            direction_rtn: [dir.x, dir.y, dir.z],
            mean_rtn: [mean.x, mean.y, mean.z],
        });
        i = j.max(b) + 1;
    }
    // Merge candidates closer than the window (or merge_gap_s).
    let mut merged: Vec<Candidate> = Vec::new();
    for c in candidates {
        match merged.last_mut() {
            Some(m) if c.start_s <= m.stop_s + settings.merge_gap_s.max(window_s) => {
                // A run with a tenth of its neighbour's peak is the neighbour's side lobe: the
                // neighbour's edges stand. Otherwise the union.
                if c.peak < 0.1 * m.peak {
                    continue;
                }
                if m.peak < 0.1 * c.peak {
                    *m = c;
                    continue;
                }
                m.last = m.last.max(c.last);
                m.stop_s = m.stop_s.max(c.stop_s);
                if c.peak > m.peak {
                    m.peak = c.peak;
                    m.direction_rtn = c.direction_rtn;
                }
            }
            _ => merged.push(c),
        }
    }
    Detection {
        candidates: merged,
        scale,
        tests,
        per_test_level,
        threshold,
        gaussian_threshold: gaussian,
        tail_threshold: tail,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_is_found_between_its_edges_and_noise_alone_is_not() {
        // White unit noise (a deterministic pseudo-random sequence) plus a step of 20 sigma
        // along T from sample 400 to 600; window 1 sample. The threshold at alpha 1e-3 over
        // 1000 tests is chi2_3^-1(1 - 1e-6) = 30.7, so the noise alone (|q| ~ 3) never
        // crosses it and the step (q ~ 400) always does.
        let n = 1000;
        let t: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let mut state = 12345u64;
        let mut unif = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let h: Vec<Vector3<f64>> = (0..n)
            .map(|i| {
                let step = if (400..600).contains(&i) { 20.0 } else { 0.0 };
                Vector3::new(unif() * 3.4, unif() * 3.4 + step, unif() * 3.4)
            })
            .collect();
        let s = vec![Vector3::new(1.0, 1.0, 1.0); n];
        let exclude = vec![false; n];
        let d = detect(&t, &h, &s, 1.0, &exclude, &DetectSettings::default());
        assert_eq!(d.candidates.len(), 1, "{d:?}");
        let c = &d.candidates[0];
        assert_eq!((c.first, c.last), (400, 599));
        assert!(c.direction_rtn[1] > 0.99);
        let quiet: Vec<Vector3<f64>> = h
            .iter()
            .enumerate()
            .map(|(i, v)| {
                if (400..600).contains(&i) {
                    Vector3::new(v.x, v.y - 20.0, v.z)
                } else {
                    *v
                }
            })
            .collect();
        let d = detect(&t, &quiet, &s, 1.0, &exclude, &DetectSettings::default());
        assert!(d.candidates.is_empty(), "{d:?}");
    }
}
