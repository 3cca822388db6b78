//! The choice of smoothing weight (unbiased risk or GCV, then the acceleration criterion) and
//! the robust reweighting: [`fit_generic`].

use nalgebra::Vector3;
use rayon::prelude::*;

use super::noise::{check_sigma, difference_noise, median, noise_floor};
use super::pspline::{Normal, Problem, SampleBasis, Solved, frequentist_ratio, trace};
use super::trajectory::{Outlier, Reweighting, SmoothTrajectory};
use super::{FitError, FitSettings, NoiseEstimate, NoiseMethod, NoiseSource, Smoothing};
use crate::dynamics::{MU_EARTH, kepler};
use crate::ephemeris::{Ephemeris, FrameKind};
use crate::numeric::bspline::{DEGREE, basis, difference_penalty};

/// Huber threshold on the residual norm in sigmas: the 95 % point of the chi distribution
/// with 3 degrees of freedom (2.80), so that 95 % of clean samples keep full weight.
pub const HUBER_CHI3: f64 = 2.8;

/// Minimum number of samples for a fit.
pub const MIN_SAMPLES: usize = 20;

/// Passes of the robust reweighting at most (the first with the weight search): a fixed
/// budget, as Huber's iteratively reweighted least squares is an approximation here, not a
/// solve to convergence. It has settled when no weight moves by 1e-3 (3 to 6 passes on the
/// noisy fixtures). Where it does not settle within the budget the fit stands, and
/// [`SmoothTrajectory::reweighting`] says so with how many weights still move: measured on
/// the ISS OEM, the weights of a segment whose misfit is 200 times its noise estimate
/// oscillate without end (119 still moving after 50 passes), and a robust scale that makes
/// them settle moves the reboost's start by 60 s; an error would refuse an analysis that
/// finds the reboost to 18 s.
pub const ROBUST_PASSES: usize = 5;

/// Arcs longer than this choose their smoothing weight on their central part of this many
/// samples: the criteria are local (per knot), so the weight carries over, and the full arc
/// is then solved once with it.
pub const WEIGHT_SEARCH_SAMPLES: usize = 20_000;

/// Shift (decades) from the position-optimal smoothing weight to the acceleration-optimal
/// one where no Kepler proxy measures it: the median of the shifts the acceleration
/// criterion makes on the Earth-orbit fixtures at 1 m and 10 m noise (measured with exact
/// solves: leo-coast -0.88 / -0.88, leo-burns 1 m -0.79, leo-thrust 10 m -0.88, geo-rtn
/// -0.74 / -0.82, gnss-srp -0.93 / -0.57; `kappa fit` prints both weights). A derivative is
/// estimated best with a lighter weight than the positions, by a factor that depends on the
/// penalty order and the derivative more than on the trajectory.
pub const ACCELERATION_SHIFT_DECADES: f64 = -0.8;

/// Fits one arc (generic mode). The ephemeris should be a single arc (see
/// [`Ephemeris::split_arcs`]).
pub fn fit_generic(e: &Ephemeris, settings: &FitSettings) -> Result<SmoothTrajectory, FitError> {
    let n = e.len();
    if n < MIN_SAMPLES {
        return Err(FitError::TooFewSamples {
            object: e.object.clone(),
            found: n,
            needed: MIN_SAMPLES,
        });
    }
    settings.validate(&e.object)?;
    if n > WEIGHT_SEARCH_SAMPLES && settings.log10_lambda.is_none() {
        return fit_central_then_whole(e, settings);
    }
    let t = e.times_s();
    let t0 = t[0];
    let span = t[n - 1] - t0;
    let steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let h = settings.knot_spacing_s.unwrap_or_else(|| median(steps));
    if !(h.is_finite() && h > 0.0) {
        return Err(FitError::BadSetting {
            object: e.object.clone(),
            quantity: "knot spacing (s)".into(),
            value: h,
            expected: "a positive number of seconds".into(),
        });
    }
    // At most N - p - 1 intervals (N - 1 coefficients): the least-squares problem stays
    // overdetermined as lambda -> 0, so that noise-free data can be fitted as closely as the
    // spline allows instead of leaving the end coefficients to the penalty.
    let intervals = ((span / h).ceil() as usize).clamp(1, n - DEGREE - 1);
    let h = span / intervals as f64;
    let mean = e.positions.iter().sum::<Vector3<f64>>() / n as f64;
    let scale = (e
        .positions
        .iter()
        .map(|r| (r - mean).norm_squared())
        .sum::<f64>()
        / n as f64)
        .sqrt()
        .max(1e-3);
    let u: Vec<f64> = t.iter().map(|&ti| (ti - t0) / h).collect();
    let coords = |d: usize| -> Vec<f64> {
        e.positions
            .iter()
            .map(|r| (r[d] - mean[d]) / scale)
            .collect()
    };
    let y = [coords(0), coords(1), coords(2)];

    // Noise: per observation type, estimated (or given) and floored at what the printed
    // digits and the integrator allow (see [`NoiseFloor`]).
    let floor = settings.noise_floor.unwrap_or_else(|| noise_floor(e));
    let (estimate_km, mut method) = match settings.sigma_km {
        Some(s) => (s, NoiseMethod::new(NoiseSource::Given)),
        None => {
            let mut est: Vec<(f64, usize)> = (0..3)
                .into_par_iter()
                .filter_map(|d| {
                    difference_noise(&t, &e.positions.iter().map(|r| r[d]).collect::<Vec<_>>())
                })
                .collect();
            est.sort_by(|a, b| a.0.total_cmp(&b.0));
            match est.get(est.len() / 2) {
                Some(&(s, k)) => (s, NoiseMethod::new(NoiseSource::Differences { order: k })),
                None => (0.0, NoiseMethod::new(NoiseSource::None)),
            }
        }
    };
    check_sigma(&e.object, "position sigma (km)", estimate_km, scale)?;
    // The floor, and 1e-12 of the data's scale (which it exceeds for any orbit): the fit
    // stays well posed on data that the floor does not describe (all at one point).
    let sigma_km = estimate_km.max(floor.position_km).max(1e-12 * scale);
    if sigma_km > estimate_km {
        method.raised_to_floor = true;
    }
    let sigma_s = sigma_km / scale;
    check_sigma(&e.object, "position sigma (km)", sigma_km, scale)?;

    let mut velocity_method = None;
    let vel = match (&e.velocities, settings.use_velocities) {
        (Some(v), true) => {
            let (estimate, how) = match settings.sigma_km_s {
                Some(s) => (Some(s), NoiseMethod::new(NoiseSource::Given)),
                None => {
                    let mut est: Vec<(f64, usize)> = (0..3)
                        .into_par_iter()
                        .filter_map(|d| {
                            difference_noise(&t, &v.iter().map(|x| x[d]).collect::<Vec<_>>())
                        })
                        .collect();
                    est.sort_by(|a, b| a.0.total_cmp(&b.0));
                    match est.get(est.len() / 2) {
                        Some(&(s, k)) => (
                            Some(s),
                            NoiseMethod::new(NoiseSource::Differences { order: k }),
                        ),
                        None => (None, NoiseMethod::new(NoiseSource::None)),
                    }
                }
            };
            match estimate {
                // Velocities whose noise is unknown would get an arbitrary weight against the
                // positions: they are left out, and the estimate says so.
                None => {
                    velocity_method = Some(NoiseMethod::new(NoiseSource::Ignored));
                    None
                }
                Some(sv) => {
                    let unit = scale / h;
                    check_sigma(&e.object, "velocity sigma (km/s)", sv, unit)?;
                    let floor_v = floor.velocity_km_s.unwrap_or(0.0).max(1e-12 * unit);
                    let used = sv.max(floor_v);
                    let mut how = how;
                    if used > sv {
                        how.raised_to_floor = true;
                    }
                    velocity_method = Some(how);
                    // Each type weighted by its own noise: w_v = (sigma_r / sigma_v)^2 in the
                    // scaled units (positions / scale, velocities * h / scale).
                    let sv_scaled = used / unit;
                    let conv = |d: usize| -> Vec<f64> { v.iter().map(|x| x[d] / unit).collect() };
                    Some((
                        [conv(0), conv(1), conv(2)],
                        (sigma_s / sv_scaled).powi(2),
                        used,
                    ))
                }
            }
        }
        _ => None,
    };
    let basis_cache: Vec<SampleBasis> = u
        .par_iter()
        .map(|&x| {
            let (m, b) = basis(x, intervals);
            (m, [b[0], b[1], b[2]])
        })
        .collect();
    let mut problem = Problem {
        basis: basis_cache,
        u,
        y,
        vel: vel.as_ref().map(|(v, w, _)| (v.clone(), *w)),
        weights: vec![1.0; n],
        intervals,
        penalty: difference_penalty(intervals + DEGREE, settings.penalty_order),
        penalty_order: settings.penalty_order,
        sigma_scaled: sigma_s,
        object: &e.object,
    };
    let n_obs = (3 * n * if problem.vel.is_some() { 2 } else { 1 }) as f64;

    // The position weight, searched once, and the robust reweighting.
    let (position, log_lambda_position, outliers, reweighting, normal) =
        weight_and_reweight(&mut problem, settings, sigma_s, n_obs, &t, &e.object)?;
    // The weights' unit, with the final robust weights.
    let base_lambda = trace(&normal.g) / trace(&problem.penalty).max(f64::MIN_POSITIVE);
    // Then the weight for the acceleration, where it is searched for.
    let ((coef, factor, rss, tr), log_lambda, lambda_choice) = acceleration_weight(
        e,
        settings,
        &problem,
        &normal,
        base_lambda,
        (position, log_lambda_position),
        (&t, h, scale, mean, sigma_s),
    )?;
    let dof = (n_obs - 3.0 * tr).max(1.0);
    let residual_sigma_km = (rss / dof).sqrt() * scale;
    Ok(SmoothTrajectory {
        object: e.object.clone(),
        frame: e.frame.clone(),
        center: e.center.clone(),
        origin: e.origin,
        sample_times_s: t,
        t0_s: t0,
        h_s: h,
        intervals,
        mean_km: mean,
        scale_km: scale,
        coef,
        inverse_band: factor.into_selected_inverse(),
        sigma_scaled: sigma_s,
        log10_lambda: log_lambda,
        log10_lambda_position: log_lambda_position,
        lambda_choice,
        effective_dof: tr,
        noise: NoiseEstimate {
            sigma_km,
            method,
            residual_sigma_km,
            sigma_km_s: vel.map(|v| v.2),
            velocity_method,
            floor,
        },
        variance_ratio: frequentist_ratio(&problem, base_lambda * 10f64.powf(log_lambda))?,
        outliers,
        settings: settings.clone(),
        reference: None,
        reweighting,
    })
}

/// An arc longer than [`WEIGHT_SEARCH_SAMPLES`]: the weight searched on its central part,
/// then the whole arc solved once with it (the floor is the whole arc's).
fn fit_central_then_whole(
    e: &Ephemeris,
    settings: &FitSettings,
) -> Result<SmoothTrajectory, FitError> {
    let n = e.len();
    let start = (n - WEIGHT_SEARCH_SAMPLES) / 2;
    let central = e.slice(start, start + WEIGHT_SEARCH_SAMPLES);
    // The floor is the whole arc's (its largest radius, its digits).
    let whole = FitSettings {
        noise_floor: Some(settings.noise_floor.unwrap_or_else(|| noise_floor(e))),
        ..settings.clone()
    };
    let pilot = fit_generic(&central, &whole)?;
    let fixed = FitSettings {
        log10_lambda: Some(pilot.log10_lambda),
        ..whole
    };
    let mut full = fit_generic(e, &fixed)?;
    full.log10_lambda_position = pilot.log10_lambda_position;
    full.lambda_choice = format!(
        "{} (searched on the central {} samples)",
        pilot.lambda_choice, WEIGHT_SEARCH_SAMPLES
    );
    full.settings = settings.clone();
    Ok(full)
}

/// The position smoothing weight (searched on the first pass unless given) and the robust
/// reweighting, for at most [`ROBUST_PASSES`] passes: the solve at the weight, its log10
/// weight, the outliers, how the reweighting ended, and the normal equations of the final
/// weights. Only the last pass's solve is completed with its RSS and tr H.
#[allow(clippy::type_complexity)]
fn weight_and_reweight(
    problem: &mut Problem,
    settings: &FitSettings,
    sigma_s: f64,
    n_obs: f64,
    t: &[f64],
    object: &str,
) -> Result<(Solved, f64, Vec<Outlier>, Reweighting, Normal), FitError> {
    let n = problem.u.len();
    let mut outliers = Vec::new();
    let mut searched: Option<f64> = None;
    let (mut coef, mut factor, mut log_lambda);
    let mut pass = 0;
    let mut reweighting;
    let normal = loop {
        pass += 1;
        let normal = problem.normal_matrix();
        let base = trace(&normal.g) / trace(&problem.penalty).max(f64::MIN_POSITIVE);
        let criterion = |rss: f64, tr: f64| match settings.smoothing {
            Smoothing::Ubre => rss + 2.0 * sigma_s * sigma_s * 3.0 * tr,
            Smoothing::Gcv => n_obs * rss / (n_obs - 3.0 * tr).powi(2),
        };
        // A lambda too small to make the system positive definite (more coefficients than
        // data near the ends) is simply not a candidate.
        let eval = |s: f64| -> Result<f64, FitError> {
            match problem.solve(&normal, base * 10f64.powf(s)) {
                Ok((_, _, rss, tr)) => Ok(criterion(rss, tr)),
                Err(FitError::Singular { .. } | FitError::NoConvergence { .. }) => {
                    Ok(f64::INFINITY)
                }
                Err(e) => Err(e),
            }
        };
        // The weight is searched once, on the first pass; reweighting passes reuse it.
        let start = match settings.log10_lambda.or(searched) {
            Some(fixed) => fixed,
            None => {
                // Coarse grid over 32 decades in steps of 4, then golden section to 0.1
                // decade.
                let grid: Vec<f64> = (0..9).map(|k| -14.0 + 4.0 * k as f64).collect();
                grid_then_golden(&grid, 0.1, object, "the position smoothing weight", eval)?
            }
        };
        // A searched weight at the edge of what the factorisation and the refinement take (a
        // pure-noise residual drives UBRE to the heaviest, noise-free data to the lightest)
        // can fail after reweighting: the nearest weight that does not, a decade at a time
        // either side, at most 12 decades off. A given weight is taken or refused.
        let mut attempt = 0usize;
        log_lambda = start;
        loop {
            match problem.coefficients(&normal, base * 10f64.powf(log_lambda)) {
                Ok(v) => {
                    (coef, factor) = v;
                    searched = Some(log_lambda);
                    break;
                }
                Err(FitError::Singular { .. } | FitError::NoConvergence { .. })
                    if attempt < 24 && settings.log10_lambda.is_none() =>
                {
                    attempt += 1;
                    let step = attempt.div_ceil(2) as f64;
                    log_lambda = if attempt % 2 == 1 {
                        start - step
                    } else {
                        start + step
                    };
                }
                Err(e) => return Err(e),
            }
        }
        // Robust reweighting, until no weight moves by more than 1e-3, for at most
        // ROBUST_PASSES passes.
        let mut changed = 0usize;
        let mut largest_change = 0.0f64;
        outliers.clear();
        let mut new_w = Vec::with_capacity(n);
        // The residual vector's norm in sigmas (chi with 3 degrees of freedom for Gaussian
        // noise; rotation-invariant, unlike the largest component), per sample in parallel.
        let norms: Vec<f64> = (0..n)
            .into_par_iter()
            .map(|i| {
                let (rp, _) = problem.residuals(&coef, i);
                (rp[0] * rp[0] + rp[1] * rp[1] + rp[2] * rp[2]).sqrt() / sigma_s
            })
            .collect();
        for (i, &z) in norms.iter().enumerate() {
            if z > settings.outlier_sigma {
                outliers.push(Outlier {
                    index: i,
                    t_s: t[i],
                    sigmas: z,
                });
            }
            let w = if settings.robust && z > HUBER_CHI3 {
                HUBER_CHI3 / z
            } else {
                1.0
            };
            let change = (w - problem.weights[i]).abs();
            if change > 1e-3 {
                changed += 1;
                largest_change = largest_change.max(change);
            }
            new_w.push(w);
        }
        reweighting = Reweighting {
            passes: pass,
            settled: !settings.robust || changed == 0,
            weights_moving: changed,
            largest_change,
        };
        if reweighting.settled || pass == ROBUST_PASSES {
            break normal;
        }
        problem.weights = new_w;
    };
    let solved = problem.complete(&normal, coef, factor);
    Ok((solved, log_lambda, outliers, reweighting, normal))
}

/// The weight for the acceleration (see the module docs) in place of the position choice
/// `position` (its solve and log10 weight), when the weight is searched for and the
/// acceleration is the target; `arc` is (times, knot spacing, position scale, mean, sigma in
/// scaled units). Returns the solve, its log10 weight and how it was chosen.
fn acceleration_weight(
    e: &Ephemeris,
    settings: &FitSettings,
    problem: &Problem,
    normal: &Normal,
    base_lambda: f64,
    position: (Solved, f64),
    arc: (&[f64], f64, f64, Vector3<f64>, f64),
) -> Result<(Solved, f64, String), FitError> {
    let ((mut coef, mut factor, mut rss, mut tr), mut log_lambda) = position;
    let (t, h, scale, mean, sigma_s) = arc;
    let mut lambda_choice = if settings.log10_lambda.is_some() {
        "fixed".to_string()
    } else {
        "position".to_string()
    };
    if settings.log10_lambda.is_none() && settings.target_acceleration {
        let earth_orbit = e.is_earth_centred()
            && matches!(e.frame.kind, FrameKind::Inertial | FrameKind::Unknown);
        let proxy = if earth_orbit {
            acceleration_lambda(
                problem,
                normal,
                base_lambda,
                log_lambda,
                &coef,
                t,
                h,
                scale,
                mean,
                sigma_s,
            )?
        } else {
            None
        };
        // Without a Kepler proxy (other centres and frames, or an arc that is not a bound
        // orbit): the position choice shifted by the median shift the criterion makes on
        // Earth orbits.
        let (choice, s_best) = match proxy {
            Some(s) => ("acceleration", s),
            None => (
                "acceleration (position optimum shifted by the Earth-orbit median)",
                log_lambda + ACCELERATION_SHIFT_DECADES,
            ),
        };
        // The acceleration criterion takes two-body gravity as its proxy. On a trajectory
        // far from an orbit (a strongly controlled flight) that proxy is wrong and can ask
        // for a weight that no longer fits the positions, or that the factorisation
        // refuses: keep the position choice then. Accepted: a residual sum of squares at
        // most 4 times the position choice's (an rms residual at most twice).
        match problem.solve(normal, base_lambda * 10f64.powf(s_best)) {
            Ok(v) if v.2 <= 4.0 * rss => {
                log_lambda = s_best;
                (coef, factor, rss, tr) = v;
                lambda_choice = choice.to_string();
            }
            Ok(_) => {
                lambda_choice =
                    "position (the acceleration criterion's weight did not fit the positions)"
                        .to_string()
            }
            Err(FitError::Singular { .. } | FitError::NoConvergence { .. }) => {
                lambda_choice =
                    "position (the acceleration criterion's weight was singular)".to_string()
            }
            Err(e) => return Err(e),
        }
    }
    Ok(((coef, factor, rss, tr), log_lambda, lambda_choice))
}

/// Golden-section steps at most in [`grid_then_golden`]: the bracket shrinks by 0.618 a step,
/// so 200 steps take any bracket of doubles below any positive tolerance.
const GOLDEN_STEPS: usize = 200;

/// Minimises `f` over a coarse `grid` (sorted), then by golden section in the bracket around
/// the best grid point, down to a bracket of `tol`; returns the bracket's midpoint when the
/// two last points, which straddle it, are admissible (their criteria finite: the weights the
/// factorisation takes form an interval, so the midpoint is one of them), else the best
/// point evaluated: at the edge of what the factorisation takes, the midpoint could be
/// refused. An error when no grid point is admissible (all infinite), naming `what`.
fn grid_then_golden(
    grid: &[f64],
    tol: f64,
    object: &str,
    what: &str,
    f: impl Fn(f64) -> Result<f64, FitError> + Sync,
) -> Result<f64, FitError> {
    // The grid's points are independent: evaluated in parallel (the first error in grid
    // order is the one returned, as from a serial scan).
    let values = grid
        .par_iter()
        .map(|&x| f(x))
        .collect::<Vec<_>>()
        .into_iter()
        .collect::<Result<Vec<f64>, FitError>>()?;
    let best = (0..grid.len())
        .min_by(|&a, &b| values[a].total_cmp(&values[b]))
        .unwrap_or(0);
    if !values[best].is_finite() {
        return Err(FitError::NoConvergence {
            object: object.to_string(),
            what: format!("the search for {what}"),
            iterations: grid.len(),
            detail: format!(
                "no weight on the grid {:?} (log10, relative to tr G / tr P) gave a finite criterion: the factorisation refused every one",
                [grid[0], grid[grid.len() - 1]]
            ),
        });
    }
    let (mut best_x, mut best_f) = (grid[best], values[best]);
    let (mut lo, mut hi) = (
        grid[best.saturating_sub(1)],
        grid[(best + 1).min(grid.len() - 1)],
    );
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = hi - phi * (hi - lo);
    let mut x2 = lo + phi * (hi - lo);
    let (f1, f2) = rayon::join(|| f(x1), || f(x2));
    let (mut f1, mut f2) = (f1?, f2?);
    let mut steps = 0;
    loop {
        for (x, v) in [(x1, f1), (x2, f2)] {
            if v < best_f {
                (best_x, best_f) = (x, v);
            }
        }
        if hi - lo <= tol {
            break;
        }
        steps += 1;
        if steps > GOLDEN_STEPS {
            return Err(FitError::NoConvergence {
                object: object.to_string(),
                what: format!("the golden-section search for {what}"),
                iterations: GOLDEN_STEPS,
                detail: format!("the bracket [{lo}, {hi}] is still wider than {tol}"),
            });
        }
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - phi * (hi - lo);
            f1 = f(x1)?;
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + phi * (hi - lo);
            f2 = f(x2)?;
        }
    }
    Ok(if f1.is_finite() && f2.is_finite() {
        0.5 * (lo + hi)
    } else {
        best_x
    })
}

/// The smoothing weight that minimises the mean squared acceleration error, bias plus
/// variance. The bias of each candidate is measured exactly on a proxy: the Kepler orbit
/// through the position-optimal fit's state at mid-arc, sampled at the data times, smoothed
/// with the candidate and compared with its own -mu r/|r|^3 (ends included). The variance is
/// the Bayesian variance of the fitted acceleration. Searched from the position optimum up
/// by 12 decades. Returns None when the proxy cannot be built (a non-elliptic state).
#[allow(clippy::too_many_arguments)]
fn acceleration_lambda(
    problem: &Problem,
    normal: &Normal,
    base: f64,
    s0: f64,
    pilot: &[Vec<f64>; 3],
    t: &[f64],
    h: f64,
    scale: f64,
    mean: Vector3<f64>,
    sigma_s: f64,
) -> Result<Option<f64>, FitError> {
    let n = t.len();
    let mid = n / 2;
    let (m, b) = basis(problem.u[mid], problem.intervals);
    let val = |k: usize, d: usize| -> f64 { (0..=DEGREE).map(|r| b[k][r] * pilot[d][m + r]).sum() };
    let r_mid = Vector3::new(val(0, 0), val(0, 1), val(0, 2)) * scale + mean;
    let v_mid = Vector3::new(val(1, 0), val(1, 1), val(1, 2)) * (scale / h);
    let energy = 0.5 * v_mid.norm_squared() - MU_EARTH / r_mid.norm();
    if energy.is_nan() || energy >= 0.0 || r_mid.norm() < 100.0 {
        return Ok(None);
    }
    let mut proxy_y = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
    let mut proxy_v = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
    let mut proxy_a = Vec::with_capacity(n);
    for i in 0..n {
        let (r, v) = kepler::propagate(&r_mid, &v_mid, MU_EARTH, t[i] - t[mid]);
        for d in 0..3 {
            proxy_y[d][i] = (r[d] - mean[d]) / scale;
            proxy_v[d][i] = v[d] * h / scale;
        }
        proxy_a.push(-MU_EARTH / r.norm().powi(3) * r);
    }
    let wv = problem.vel.as_ref().map(|(_, w)| *w);
    let k = problem.n_coef();
    let mut rhs = [vec![0.0; k], vec![0.0; k], vec![0.0; k]];
    for i in 0..n {
        let (m, b) = &problem.basis[i];
        let m = *m;
        let w = problem.weights[i];
        for a in 0..=DEGREE {
            for d in 0..3 {
                let mut x = w * b[0][a] * proxy_y[d][i];
                if let Some(wv) = wv {
                    x += w * wv * b[1][a] * proxy_v[d][i];
                }
                rhs[d][m + a] += x;
            }
        }
    }
    let acc_factor = scale / (h * h);
    let risk = |s: f64| -> Result<f64, FitError> {
        let lambda = base * 10f64.powf(s);
        let f = match problem.factor(normal, lambda) {
            Ok(f) => f,
            Err(_) => return Ok(f64::INFINITY),
        };
        let c = match problem.solve_with(&f, &normal.g, &rhs, lambda) {
            Ok(c) => c,
            Err(FitError::NoConvergence { .. }) => return Ok(f64::INFINITY),
            Err(e) => return Err(e),
        };
        let inv = f.selected_inverse();
        let mut total = 0.0;
        for i in 0..n {
            let (m, b) = &problem.basis[i];
            let m = *m;
            let mut var = 0.0;
            for r in 0..=DEGREE {
                for q in 0..=DEGREE {
                    var += b[2][r] * inv.get(m + r, m + q) * b[2][q];
                }
            }
            for d in 0..3 {
                let fit: f64 =
                    (0..=DEGREE).map(|r| b[2][r] * c[d][m + r]).sum::<f64>() * acc_factor;
                let bias = fit - proxy_a[i][d];
                total += bias * bias + sigma_s * sigma_s * var * acc_factor * acc_factor;
            }
        }
        Ok(total / n as f64)
    };
    // From 4 decades lighter than the position choice to 8 heavier: with exact solves the
    // two choices can be close, and the acceleration's can be the lighter (the ends, where
    // the bias of a heavy weight grows fastest, count in the mean).
    let grid: Vec<f64> = (-2..=4).map(|k| s0 + 2.0 * k as f64).collect();
    Ok(Some(grid_then_golden(
        &grid,
        0.1,
        problem.object,
        "the acceleration smoothing weight",
        risk,
    )?))
}
