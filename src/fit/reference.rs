//! Reference-orbit mode: fit an orbit of the named dynamics to the arc by batch least squares
//! on its initial state (integrator plus variational equations), then smooth only the
//! residual r_obs - r_ref, which is small and smooth, with the generic P-spline.
//!
//! The fitted trajectory is r = r_ref + dr, v = v_ref + dr', a = a_model(r_ref) + dr''
//! (exact kinematics), jerk = j_ref + dr'''. The hidden acceleration that a later stage takes,
//! a - a_model(r), then carries the gravity-gradient term -G dr of THEORY section 8 by itself.
//!
//! The residual's smoothing weight is the position optimum (UBRE), capped so that the
//! acceleration's effective window T = (720 sigma^2 dt / s_a^2)^(1/5) is at most `window_s`
//! (default 600 s): a coasting arc's residual is pure noise, for which UBRE would smooth
//! without end.

use hifitime::Epoch;
use nalgebra::{Matrix6, Vector3, Vector6};

use super::{
    FitError, FitSettings, INTEGRATOR_RTOL, NoiseEstimate, SmoothTrajectory, fit_generic,
    noise_floor,
};
use crate::dynamics::propagate::{IntegratorSettings, VARIATIONAL_MASS_KG};
use crate::dynamics::{Dynamics, StateContext};
use crate::ephemeris::{Ephemeris, FrameKind};
use crate::numeric::Illinois;
use crate::time::add_ns;

/// Settings of the reference-orbit mode.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReferenceSettings {
    /// Largest effective window of the acceleration, s. Default 600.
    pub window_s: f64,
    /// ... but never less than this many median sample steps. Default 6.
    pub min_window_steps: f64,
    /// Segments are at least this many orbital periods long. Default 1.
    pub min_segment_periods: f64,
    /// Gauss-Newton iterations at most; not converged by then is an error. Default 8.
    pub max_iterations: usize,
    /// Converged when the position correction is below this (km), or below the noise floor
    /// of the input ([`super::NoiseFloor`]: the integrator resolves no better), or, once the
    /// RMS residual has stopped falling, below 1e-2 of its own formal sigma. Default 1e-8.
    pub tolerance_km: f64,
    /// Longer arcs are fitted in equal segments of at most this length, s (a single orbit of
    /// the known model drifts from a real one over days: drag, manoeuvres). Default 21600.
    pub max_segment_s: f64,
    /// A reference orbit whose RMS position residual exceeds this (km) after the iterations
    /// is an error, not a result. Default 50 km.
    pub max_rms_km: f64,
    /// The integrator of the orbit and its variational equations. Default: rtol = atol =
    /// [`INTEGRATOR_RTOL`] (1e-12, the tolerance the noise floor assumes), and the
    /// propagator's defaults otherwise (largest step 600 s, each interval's first step the
    /// interval up to 600 s).
    pub integrator: IntegratorSettings,
}

impl Default for ReferenceSettings {
    fn default() -> Self {
        ReferenceSettings {
            window_s: 600.0,
            min_window_steps: 6.0,
            min_segment_periods: 1.0,
            max_iterations: 8,
            tolerance_km: 1e-8,
            max_segment_s: 21_600.0,
            max_rms_km: 50.0,
            integrator: IntegratorSettings {
                rtol: INTEGRATOR_RTOL,
                atol: INTEGRATOR_RTOL,
                max_step_s: 600.0,
                ..IntegratorSettings::default()
            },
        }
    }
}

/// The fitted reference orbit at the sample times.
#[derive(Debug, Clone)]
pub struct Reference {
    pub t_s: Vec<f64>,
    pub r: Vec<Vector3<f64>>,
    pub v: Vec<Vector3<f64>>,
    /// Model acceleration on the reference, km/s^2.
    pub a: Vec<Vector3<f64>>,
    /// Its time derivative (jerk of the reference), km/s^3.
    pub j: Vec<Vector3<f64>>,
    /// Gauss-Newton iterations used and the RMS position residual, km.
    pub iterations: usize,
    pub rms_residual_km: f64,
    pub model: String,
}

/// A state (r, v) and its 6x6 transition matrix from the initial state.
type StateAndStm = crate::dynamics::propagate::StateAndStm;

/// States and state-transition matrices at `times` (seconds from `epoch`, the first 0): the
/// one propagator with the variational equations.
fn propagate_stm(
    models: &Dynamics,
    epoch: Epoch,
    x0: &Vector6<f64>,
    times: &[f64],
    settings: &IntegratorSettings,
) -> Result<Vec<StateAndStm>, FitError> {
    crate::dynamics::propagate::propagate_stm(models, epoch, x0, times, settings).map_err(
        |source| FitError::Integration {
            object: "reference orbit".into(),
            t_s: times.last().copied().unwrap_or(0.0),
            source,
        },
    )
}

/// Fits the reference orbit of `models` to the arc.
pub fn fit_reference_orbit(
    e: &Ephemeris,
    models: &Dynamics,
    settings: &ReferenceSettings,
) -> Result<Reference, FitError> {
    if !e.is_earth_centred() || !matches!(e.frame.kind, FrameKind::Inertial | FrameKind::Unknown) {
        return Err(FitError::BadSetting {
            object: e.object.clone(),
            quantity: format!("frame {} about {}", e.frame.name, e.center),
            value: f64::NAN,
            expected: "an inertial Earth-centred ephemeris for the reference-orbit mode (convert Earth-fixed input with `kappa convert --inertial`)".into(),
        });
    }
    let t: Vec<f64> = e.times_s();
    let t0 = t[0];
    let rel: Vec<f64> = t.iter().map(|x| x - t0).collect();
    let epoch0 = add_ns(e.origin, e.offsets_ns[0]);
    // First guess: position and velocity of a generic fit at the first sample.
    let pilot = fit_generic(
        e,
        &FitSettings {
            target_acceleration: false,
            ..Default::default()
        },
    )?;
    let d0 = pilot.eval(t0).expect("inside the arc");
    let mut x0 = Vector6::new(d0.r.x, d0.r.y, d0.r.z, d0.v.x, d0.v.y, d0.v.z);
    let mut iterations = 0;
    let mut rms = f64::INFINITY;
    let mut states = Vec::new();
    let floor_km = noise_floor(e).position_km;
    let mut converged = false;
    let mut last_correction = f64::INFINITY;
    let mut previous_rms = f64::INFINITY;
    for it in 0..settings.max_iterations {
        iterations = it + 1;
        states = propagate_stm(models, epoch0, &x0, &rel, &settings.integrator)?;
        let mut n = Matrix6::zeros();
        let mut b = Vector6::zeros();
        let mut sse = 0.0;
        for (k, (x, phi)) in states.iter().enumerate() {
            let h = phi.fixed_view::<3, 6>(0, 0).into_owned();
            let y = e.positions[k] - Vector3::new(x[0], x[1], x[2]);
            sse += y.norm_squared();
            n += h.transpose() * h;
            b += h.transpose() * y;
        }
        rms = (sse / (3.0 * e.len() as f64)).sqrt();
        // Column scaling (position and velocity columns differ by ~1e3), then Cholesky.
        let d = Vector6::from_fn(|i, _| 1.0 / n[(i, i)].max(f64::MIN_POSITIVE).sqrt());
        let scaled = Matrix6::from_fn(|i, j| n[(i, j)] * d[i] * d[j]);
        let Some(chol) = scaled.cholesky() else {
            return Err(FitError::Degenerate {
                object: e.object.clone(),
                quantity: "the reference orbit's 6x6 normal matrix".into(),
                detail: format!(
                    "the positions do not determine the initial state (iteration {iterations}, RMS residual {rms:.3e} km)"
                ),
            });
        };
        let dx = chol.solve(&b.component_mul(&d)).component_mul(&d);
        x0 += dx;
        // The position correction against its formal sigma (the RMS residual per coordinate
        // as the noise): a step well inside the uncertainty changes nothing measurable. Only
        // once the residual has stopped falling (by 1e-3 relative): before that the RMS is the
        // first guess's error, not noise, and says nothing of the sigma. Stopped falling is
        // shown by the last iteration's fall, or by this one's linear model: the step lowers
        // the SSE by b.dx to first order, and a fall of at most 2e-3 of the SSE is one of the
        // RMS by at most 1e-3 (the step is then taken by the linear update below, not by
        // another propagation that would only confirm it).
        let settled = (previous_rms - rms).abs() <= 1e-3 * rms || b.dot(&dx).abs() <= 2e-3 * sse;
        previous_rms = rms;
        let inverse = chol.inverse();
        let sigma_pos = (0..3)
            .map(|i| inverse[(i, i)] * d[i] * d[i])
            .sum::<f64>()
            .max(0.0)
            .sqrt()
            * rms;
        last_correction = dx.fixed_rows::<3>(0).norm();
        if last_correction < settings.tolerance_km.max(floor_km)
            || (settled && last_correction < 1e-2 * sigma_pos)
        {
            // The last step by the transition matrices, x + Phi dx: its error is second
            // order in a step below the noise floor or 1e-2 of the position's sigma (a
            // propagation from the corrected state would differ from it by that alone).
            for (x, phi) in states.iter_mut() {
                *x += *phi * dx;
            }
            converged = true;
            break;
        }
    }
    if !converged && rms.is_finite() && rms <= settings.max_rms_km {
        return Err(FitError::NoConvergence {
            object: e.object.clone(),
            what: format!("the reference orbit's Gauss-Newton fit ({})", models.name()),
            iterations,
            detail: format!(
                "the last position correction was {last_correction:.3e} km (tolerance {:.3e} km), RMS residual {rms:.3e} km",
                settings.tolerance_km.max(floor_km)
            ),
        });
    }
    if rms.is_nan() || rms > settings.max_rms_km {
        return Err(FitError::NotConverged {
            object: e.object.clone(),
            iterations,
            rms_km: rms,
            limit_km: settings.max_rms_km,
        });
    }
    let mut r = Vec::with_capacity(t.len());
    let mut v = Vec::with_capacity(t.len());
    let mut a = Vec::with_capacity(t.len());
    let mut j = Vec::with_capacity(t.len());
    for (k, (x, _)) in states.iter().enumerate() {
        let ctx = StateContext::from_state(epoch0, rel[k], x.as_slice(), VARIATIONAL_MASS_KG);
        r.push(ctx.r);
        v.push(ctx.v);
        a.push(models.acceleration(&ctx));
        // Jerk of the reference: (d a / d r) v + (d a / d v) a.
        let (gr, gv) = models.partials(&ctx);
        j.push(gr * ctx.v + gv * models.acceleration(&ctx));
    }
    Ok(Reference {
        t_s: t,
        r,
        v,
        a,
        j,
        iterations,
        rms_residual_km: rms,
        model: models.name(),
    })
}

/// The effective window of an acceleration estimate: the window T over which a quadratic fit
/// to samples of noise `sigma_km` every `dt_s` would have the per-axis acceleration variance
/// `accel_variance` (km^2/s^4): T = (720 sigma^2 dt / s_a^2)^(1/5) (THEORY section 8).
pub fn effective_window_s(sigma_km: f64, dt_s: f64, accel_variance: f64) -> f64 {
    (720.0 * sigma_km * sigma_km * dt_s / accel_variance).powf(0.2)
}

/// The full reference-orbit fit: reference orbit, then the smoothed residual.
pub fn fit_with_reference(
    e: &Ephemeris,
    models: &Dynamics,
    settings: &FitSettings,
    reference_settings: &ReferenceSettings,
) -> Result<SmoothTrajectory, FitError> {
    let reference = fit_reference_orbit(e, models, reference_settings)?;
    smooth_residual(e, reference, settings, reference_settings)
}

/// Smooths the residual of `e` about a given reference (r, v, a, jerk at the sample times;
/// `a` is whatever acceleration the reference obeys, known forces plus any fitted ones), with
/// the weight rule of [`fit_with_reference`]. The result's acceleration is `a_ref + dr''`.
pub fn smooth_residual(
    e: &Ephemeris,
    reference: Reference,
    settings: &FitSettings,
    reference_settings: &ReferenceSettings,
) -> Result<SmoothTrajectory, FitError> {
    // The residual as an ephemeris about a pseudo-centre (no Kepler proxy for it).
    let mut res = e.clone();
    res.center = "RESIDUAL".into();
    res.velocities = e
        .velocities
        .as_ref()
        .map(|vs| vs.iter().zip(&reference.v).map(|(a, b)| a - b).collect());
    res.positions = e
        .positions
        .iter()
        .zip(&reference.r)
        .map(|(a, b)| a - b)
        .collect();
    // The residual's noise floor is the input's (its digits, its radius), not the residual's.
    let settings = &FitSettings {
        noise_floor: Some(settings.noise_floor.unwrap_or_else(|| noise_floor(e))),
        ..settings.clone()
    };
    let mut fit = fit_generic(
        &res,
        &FitSettings {
            target_acceleration: false,
            ..settings.clone()
        },
    )?;
    // Cap the weight so that the acceleration's effective window stays within window_s.
    let sigma = fit.noise.sigma_km;
    let dt = fit.h_s;
    let window = |f: &SmoothTrajectory| -> f64 {
        // Every sample (ends included, as in docs/accuracy.md's definition of T) up to
        // 20,000, then evenly spread ones.
        let n = f.sample_times_s.len();
        let step = (n / 20_000).max(1);
        let (mut var, mut cnt) = (0.0, 0.0);
        for i in (0..n).step_by(step) {
            let s = f.eval(f.sample_times_s[i]).expect("inside").sigma(2);
            var += s.norm_squared() / 3.0;
            cnt += 1.0;
        }
        effective_window_s(sigma, dt, var / cnt)
    };
    // The cap never goes below a few sample steps: sparser data (GNSS orbits every 15 min)
    // cannot resolve a shorter window at all.
    let cap = reference_settings
        .window_s
        .max(reference_settings.min_window_steps * dt);
    let first = window(&fit);
    if !(first.is_finite() && first > 0.0) {
        return Err(FitError::Degenerate {
            object: e.object.clone(),
            quantity: "the residual fit's acceleration variance".into(),
            detail: format!(
                "its effective window is {first} s (noise {sigma:e} km, log10 lambda {:.2})",
                fit.log10_lambda
            ),
        });
    }
    if first > cap && settings.log10_lambda.is_none() {
        // The weight whose window meets the cap, searched over 20 decades below the first
        // fit's. The trials keep the first fit's noise (their own estimate would be the same
        // numbers at the same cost again).
        let trial_settings = FitSettings {
            target_acceleration: false,
            sigma_km: Some(fit.noise.sigma_km),
            sigma_km_s: fit.noise.sigma_km_s.or(settings.sigma_km_s),
            ..settings.clone()
        };
        let trial = |s: f64| {
            fit_generic(
                &res,
                &FitSettings {
                    log10_lambda: Some(s),
                    ..trial_settings.clone()
                },
            )
        };
        let log_position = fit.log10_lambda_position;
        let noise = fit.noise.clone();
        let (lo, found) = window_weight(fit.log10_lambda, first, cap, &trial, &window)?;
        fit = match found {
            Some(f) => f,
            None => trial(lo)?,
        };
        let reached = window(&fit);
        if reached.is_nan() || reached > cap * (1.0 + 1e-6) {
            return Err(FitError::NoConvergence {
                object: e.object.clone(),
                what: format!(
                    "the search for the residual's smoothing weight (window cap {cap} s)"
                ),
                iterations: WINDOW_SEARCH_ITERATIONS,
                detail: format!(
                    "the lightest weight tried (log10 {lo:.2}) still gives a window of {reached:.1} s"
                ),
            });
        }
        fit.noise = NoiseEstimate {
            residual_sigma_km: fit.noise.residual_sigma_km,
            ..noise
        };
        fit.log10_lambda_position = log_position;
        fit.lambda_choice = format!("window {cap} s");
    } else if settings.log10_lambda.is_none() {
        fit.lambda_choice = "position (residual)".into();
    }
    fit.center = e.center.clone();
    fit.reference = Some(reference);
    fit.settings = settings.clone();
    Ok(fit)
}

/// The most trials of [`window_weight`].
const WINDOW_SEARCH_ITERATIONS: usize = 40;

/// The log10 weight at which the residual fit's window meets `cap`, searched below `hi`
/// (whose window `hi_window` exceeds it) over 20 decades: regula falsi on
/// g = ln(window / cap), which is smooth, increasing and close to linear in log10 lambda (the
/// window of a penalised spline grows as a power of lambda), with Illinois' halving of the
/// value kept twice at one end, and a bisection where g is not known at both ends (a trial
/// the factorisation refused). Ends when the bracket is below 1e-4 decade or the feasible
/// end's window is within 1e-5 of the cap, after at most [`WINDOW_SEARCH_ITERATIONS`]
/// trials. Returns the feasible end (window at most `cap`) and its fit when one was made.
/// (It replaced a 30-step bisection to 2e-8 decade: a handful of fits instead of 31, the
/// window the same to 1e-5.)
fn window_weight(
    hi: f64,
    hi_window: f64,
    cap: f64,
    trial: &dyn Fn(f64) -> Result<SmoothTrajectory, FitError>,
    window: &dyn Fn(&SmoothTrajectory) -> f64,
) -> Result<(f64, Option<SmoothTrajectory>), FitError> {
    let g = |w: f64| (w / cap).ln();
    let a = hi - 20.0;
    let mut best: Option<SmoothTrajectory> = None;
    // g at the feasible end `a` itself (the bracket's value there is scaled by the halvings).
    let mut ga = match trial(a) {
        Ok(f) => {
            let v = g(window(&f));
            best = Some(f);
            v
        }
        Err(FitError::Singular { .. } | FitError::NoConvergence { .. }) => f64::NAN,
        Err(e) => return Err(e),
    };
    let mut r = Illinois::new(a, ga, hi, g(hi_window));
    for _ in 0..WINDOW_SEARCH_ITERATIONS {
        if r.b - r.a < 1e-4 || ga > -1e-5 {
            break;
        }
        let width = r.b - r.a;
        let c = if r.fa.is_finite() && r.fb.is_finite() && r.fa < 0.0 && r.fb > 0.0 {
            r.secant().clamp(r.a + 1e-3 * width, r.b - 1e-3 * width)
        } else {
            0.5 * (r.a + r.b)
        };
        match trial(c) {
            Ok(f) => {
                let fc = g(window(&f));
                if fc <= 0.0 {
                    r.replace_a(c, fc);
                    ga = fc;
                    best = Some(f);
                } else {
                    r.replace_b(c, fc);
                }
            }
            // Beyond what the factorisation takes (even smoother).
            Err(FitError::Singular { .. } | FitError::NoConvergence { .. }) => {
                r.replace_b_unknown(c)
            }
            Err(e) => return Err(e),
        }
    }
    Ok((r.a, best))
}

/// Quintic Hermite interpolation of the reference between samples k and k+1: value and the
/// first three derivatives at `t`, from position, velocity and acceleration at both ends.
pub fn hermite(reference: &Reference, t: f64) -> [Vector3<f64>; 4] {
    let ts = &reference.t_s;
    let k = match ts.binary_search_by(|x| x.total_cmp(&t)) {
        Ok(k) => {
            return [
                reference.r[k],
                reference.v[k],
                reference.a[k],
                reference.j[k],
            ];
        }
        Err(0) => 0,
        Err(k) if k >= ts.len() => ts.len() - 2,
        Err(k) => k - 1,
    };
    let (t0, t1) = (ts[k], ts[k + 1]);
    let h = t1 - t0;
    let s = (t - t0) / h;
    let (p0, v0, a0) = (reference.r[k], reference.v[k] * h, reference.a[k] * h * h);
    let (p1, v1, a1) = (
        reference.r[k + 1],
        reference.v[k + 1] * h,
        reference.a[k + 1] * h * h,
    );
    // Quintic Hermite basis and its derivatives in s.
    let b = |s: f64| -> [[f64; 6]; 4] {
        let (s2, s3, s4, s5) = (s * s, s * s * s, s.powi(4), s.powi(5));
        [
            [
                1.0 - 10.0 * s3 + 15.0 * s4 - 6.0 * s5,
                s - 6.0 * s3 + 8.0 * s4 - 3.0 * s5,
                0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5,
                10.0 * s3 - 15.0 * s4 + 6.0 * s5,
                -4.0 * s3 + 7.0 * s4 - 3.0 * s5,
                0.5 * s3 - s4 + 0.5 * s5,
            ],
            [
                -30.0 * s2 + 60.0 * s3 - 30.0 * s4,
                1.0 - 18.0 * s2 + 32.0 * s3 - 15.0 * s4,
                s - 4.5 * s2 + 6.0 * s3 - 2.5 * s4,
                30.0 * s2 - 60.0 * s3 + 30.0 * s4,
                -12.0 * s2 + 28.0 * s3 - 15.0 * s4,
                1.5 * s2 - 4.0 * s3 + 2.5 * s4,
            ],
            [
                -60.0 * s + 180.0 * s2 - 120.0 * s3,
                -36.0 * s + 96.0 * s2 - 60.0 * s3,
                1.0 - 9.0 * s + 18.0 * s2 - 10.0 * s3,
                60.0 * s - 180.0 * s2 + 120.0 * s3,
                -24.0 * s + 84.0 * s2 - 60.0 * s3,
                3.0 * s - 12.0 * s2 + 10.0 * s3,
            ],
            [
                -60.0 + 360.0 * s - 360.0 * s2,
                -36.0 + 192.0 * s - 180.0 * s2,
                -9.0 + 36.0 * s - 30.0 * s2,
                60.0 - 360.0 * s + 360.0 * s2,
                -24.0 + 168.0 * s - 180.0 * s2,
                3.0 - 24.0 * s + 30.0 * s2,
            ],
        ]
    };
    let w = b(s);
    let mut out = [Vector3::zeros(); 4];
    for d in 0..4 {
        let c = &w[d];
        out[d] = (p0 * c[0] + v0 * c[1] + a0 * c[2] + p1 * c[3] + v1 * c[4] + a1 * c[5])
            / h.powi(d as i32);
    }
    out
}

/// The reference-orbit fit of an arc in segments of at most `max_segment_s` (see
/// [`ReferenceSettings`]); each segment gets its own reference orbit and residual fit.
pub fn fit_segments(
    e: &Ephemeris,
    models: &Dynamics,
    settings: &FitSettings,
    reference_settings: &ReferenceSettings,
) -> Result<Vec<SmoothTrajectory>, FitError> {
    let n = e.len();
    let span = e.t_s(n - 1) - e.t_s(0);
    // Segments span at least `min_segment_periods` orbital periods (vis-viva on the first
    // two samples' chord: a GNSS orbit of 12 h sampled every 15 min needs a whole
    // revolution per segment, a LEO arc does not).
    let period = {
        let dt = e.t_s(1) - e.t_s(0);
        let v = (e.positions[1] - e.positions[0]) / dt;
        let r = 0.5 * (e.positions[1] + e.positions[0]);
        crate::dynamics::kepler::period_s(&r, &v, crate::dynamics::MU_EARTH).unwrap_or(0.0)
    };
    let segment = reference_settings
        .max_segment_s
        .max(reference_settings.min_segment_periods * period);
    // Equal segments no shorter than `segment` (within 1e-6 for spans that divide evenly).
    let parts = ((span / segment + 1e-6).floor() as usize).max(1);
    // Each segment is fitted with an overlap of half an orbital period (at most a quarter
    // of the segment) into its neighbours and keeps only its own samples: a velocity change
    // at a cut would otherwise be absorbed whole by the two orbits on either side of it (an
    // impulse on a cut vanished from the estimate), and the smoothing's end effects stay
    // out of every kept sample.
    let overlap_s = (0.5 * period).min(0.25 * segment);
    let index_of = |t: f64| e.offsets_ns.partition_point(|&o| (o as f64) / 1e9 < t);
    let ends: Vec<usize> = (1..=parts)
        .map(|p| {
            if p == parts {
                n
            } else {
                index_of(e.t_s(0) + span * p as f64 / parts as f64)
            }
        })
        .collect();
    // The segments are independent: fitted in parallel, kept in order.
    use rayon::prelude::*;
    (0..parts)
        .into_par_iter()
        .map(|p| {
            let (start, end) = (if p == 0 { 0 } else { ends[p - 1] }, ends[p]);
            let (first, last) = if parts == 1 {
                (start, end)
            } else {
                (
                    index_of(e.t_s(start) - overlap_s),
                    index_of(e.t_s(end - 1) + overlap_s + 1e-6).max(end),
                )
            };
            let mut fit =
                fit_with_reference(&e.slice(first, last), models, settings, reference_settings)?;
            fit.keep_samples(start - first, end - first);
            Ok(fit)
        })
        .collect::<Vec<Result<SmoothTrajectory, FitError>>>()
        // The first failing segment's error, whichever thread met it first.
        .into_iter()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::parse_gravity_models;

    #[test]
    fn the_last_step_by_the_transition_matrices_is_the_propagated_orbit() {
        // The shipped 6-h coasting LEO with 1 m noise, fitted with its own model (zonal:6).
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sim/leo-coast-1m.csv");
        let read = crate::ephemeris::read(&path, &crate::ephemeris::ReadOptions::default());
        let e = &read.unwrap().ephemerides[0];
        let known = Dynamics::new(parse_gravity_models("zonal:6").unwrap());
        let settings = ReferenceSettings::default();
        let reference = fit_reference_orbit(e, &known, &settings).unwrap();
        // The first guess (a P-spline's state) is off by metres: two steps take it to the
        // minimum and the third's is below 1e-2 sigma, taken by the transition matrices.
        // One propagation per iteration, none after them to confirm the last step.
        assert!(
            reference.iterations <= 3,
            "{} iterations",
            reference.iterations
        );
        // The same integration from the fitted initial state (Phi(t0) = I: the state at the
        // first sample is it) against the states the linear update gave: they differ by the
        // update's second-order term (a step below 1e-2 of a position sigma of ~5e-5 km:
        // below 1e-12 km) and by the integrator's error, bounded by the noise floor's rtol R
        // (7.1e-9 km on this orbit). Measured 4.2e-10 km. (A propagation without the
        // variational equations takes other steps: 4e-8 km from either on another noise
        // realisation of this scenario.)
        let x0 = Vector6::new(
            reference.r[0].x,
            reference.r[0].y,
            reference.r[0].z,
            reference.v[0].x,
            reference.v[0].y,
            reference.v[0].z,
        );
        let rel: Vec<f64> = reference.t_s.iter().map(|t| t - reference.t_s[0]).collect();
        let epoch0 = add_ns(e.origin, e.offsets_ns[0]);
        let again = propagate_stm(&known, epoch0, &x0, &rel, &settings.integrator).unwrap();
        let floor = noise_floor(e).position_km;
        let worst = again
            .iter()
            .zip(&reference.r)
            .map(|((x, _), r)| (Vector3::new(x[0], x[1], x[2]) - r).norm())
            .fold(0.0, f64::max);
        assert!(
            worst <= floor,
            "{worst:e} km against the floor {floor:e} km"
        );
    }
}
