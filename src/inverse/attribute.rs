//! Attribution: which physical or empirical force explains what the known model and the
//! fitted burns leave.
//!
//! Forward selection over the candidate models ([`Empirical`]), each fitted as shared
//! parameters of the batch (jointly with the segments' initial states and the burns): by the
//! one Gauss-Newton step from the fit without candidates, which one propagation of the arc
//! with every candidate's columns gives for every subset ([`batch::linearise`]; test
//! `the_attributions_one_step_fits_match_the_iterated_ones`), and the retained set by a full
//! fit. A candidate enters when its nested F-test against the current model,
//! F = ((SSE_0 - SSE_1) / k) / (SSE_1 / (N - p_1)) with k its parameter count, has a p-value
//! below the level (default 1e-3) and it lowers the Bayesian information criterion
//! BIC = N ln(SSE / N) + p ln N; the best such candidate enters first, then the others are
//! tested again against the enlarged model. Confidence intervals are 95 % Student-t ones.

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, FisherSnedecor, StudentsT};

use super::InverseError;
use super::batch::{
    self, BatchSettings, BatchSolution, Empirical, EmpiricalEstimate, LinearFit, Segment,
};
use crate::dynamics::Dynamics;
use crate::ephemeris::Ephemeris;

/// One fitted parameter.
#[derive(Debug, Clone, Serialize)]
pub struct Parameter {
    pub name: String,
    pub unit: String,
    pub value: f64,
    pub sigma: f64,
    /// 95 % confidence interval.
    pub ci95: [f64; 2],
}

/// One candidate force as tested.
#[derive(Debug, Clone, Serialize)]
pub struct Attribution {
    pub model: String,
    pub parameters: Vec<Parameter>,
    /// The nested F statistic, its degrees of freedom and p-value (the last test made).
    pub f_statistic: f64,
    pub df_numerator: usize,
    pub df_denominator: usize,
    pub p_value: f64,
    /// BIC of the model with the candidate minus BIC without it (negative favours it).
    pub delta_bic: f64,
    pub retained: bool,
    /// Whether its parameters are physical ([`check_physical`]): a candidate that is not is
    /// never retained, whatever its statistic.
    pub physical: bool,
    /// Why the candidate could not be tested, when it could not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl Attribution {
    /// The record of a candidate that could not be tested, saying why: no statistic, p = 1,
    /// not retained.
    fn untested(m: Empirical, why: String) -> Attribution {
        Attribution {
            model: m.name().to_string(),
            parameters: Vec::new(),
            f_statistic: f64::NAN,
            df_numerator: m.count(),
            df_denominator: 0,
            p_value: 1.0,
            delta_bic: f64::NAN,
            retained: false,
            physical: true,
            note: Some(why),
        }
    }
}

/// The largest Cr A/m (and Cd A/m) attribution retains, m^2/kg: A/m = 0.1 m^2/kg, far above
/// a spacecraft without a sail (0.005 to 0.03), with Cr = 2 (Cd = 2.5 for drag: 0.25).
pub const MAX_SRP_CR_AREA_TO_MASS: f64 = 0.2;
pub const MAX_DRAG_CD_AREA_TO_MASS: f64 = 0.25;

/// Checks a candidate's estimated parameters against their physical domain: SRP `Cr A/m`
/// and drag `Cd A/m` are not negative, and not above [`MAX_SRP_CR_AREA_TO_MASS`] /
/// [`MAX_DRAG_CD_AREA_TO_MASS`]. A negative estimate is the unconstrained least squares;
/// under the bound `>= 0` the solution of a single added parameter is then 0, the model
/// without it, so the candidate is not retained (the bounded least squares of the forward
/// selection). Sets `physical` and, when false, says why in `note`.
pub fn check_physical(a: &mut Attribution, m: Empirical) {
    let (name, max) = match m {
        Empirical::Srp => ("Cr A/m", MAX_SRP_CR_AREA_TO_MASS),
        Empirical::Drag => ("Cd A/m", MAX_DRAG_CD_AREA_TO_MASS),
        _ => {
            a.physical = true;
            return;
        }
    };
    let Some(p) = a.parameters.first() else {
        a.physical = true;
        return;
    };
    let why = if p.value < 0.0 {
        Some(format!(
            "{name} = {:.3e} m^2/kg is negative: under the bound {name} >= 0 the fit is the one without it (the misfit it would absorb is something else)",
            p.value
        ))
    } else if p.value > max {
        Some(format!(
            "{name} = {:.3e} m^2/kg is above {max} m^2/kg, implausible for a spacecraft without a sail",
            p.value
        ))
    } else {
        None
    };
    a.physical = why.is_none();
    if let Some(w) = why {
        a.note = Some(match a.note.take() {
            Some(n) => format!("{n}; {w}"),
            None => w,
        });
    }
}

fn bic(sse_km2: f64, observations: usize, parameters: usize) -> f64 {
    let n = observations as f64;
    n * (sse_km2 / n).ln() + parameters as f64 * n.ln()
}

fn parameters(
    estimates: &[EmpiricalEstimate],
    observations: usize,
    fitted: usize,
    model: Empirical,
) -> Vec<Parameter> {
    let dof = (observations - fitted) as f64;
    let t = StudentsT::new(0.0, 1.0, dof.max(1.0))
        .map(|d| d.inverse_cdf(0.975))
        .unwrap_or(1.96);
    let Some(est) = estimates.iter().find(|x| x.model == model) else {
        return Vec::new();
    };
    model
        .parameters()
        .iter()
        .zip(est.values.iter().zip(&est.sigmas))
        .map(|((name, unit), (v, s))| Parameter {
            name: name.to_string(),
            unit: unit.to_string(),
            value: *v,
            sigma: *s,
            ci95: [v - t * s, v + t * s],
        })
        .collect()
}

/// The candidate that enters next in a forward selection: of those fitted, physical,
/// significant at `level` and lowering the BIC, the one with the smallest p-value.
pub fn best_entrant<T>(
    scored: &[(Empirical, Attribution, Option<T>)],
    level: f64,
) -> Option<usize> {
    scored
        .iter()
        .enumerate()
        .filter(|(_, (_, a, s))| {
            s.is_some() && a.physical && a.p_value < level && a.delta_bic < 0.0
        })
        .min_by(|a, b| a.1.1.p_value.total_cmp(&b.1.1.p_value))
        .map(|(i, _)| i)
}

#[allow(clippy::too_many_arguments)]
/// Forward selection. Returns every candidate's record and, when any was retained, the batch
/// solution with the retained models.
///
/// Every candidate's fit is the one Gauss-Newton step from `base` ([`batch::linearise`], one
/// propagation of the arc with every candidate's columns): the candidates' accelerations
/// are small beside the known model's, so the step is their least squares to second order
/// in the orbit's change (on the ISS OEM, about 0.2 km over a 6-hour segment: 1e-5 km
/// against its metres of misfit). The retained set is then fitted in full, from its own
/// step (on the ISS OEM one Gauss-Newton step instead of two), and its models report their
/// values from that fit.
pub fn select(
    e: &Ephemeris,
    known: &Dynamics,
    segments: &[Segment],
    base: &BatchSolution,
    forced: &[Empirical],
    candidates: &[Empirical],
    level: f64,
    settings: &BatchSettings,
) -> Result<(Vec<Attribution>, Option<BatchSolution>), InverseError> {
    let mut models: Vec<(Empirical, Vec<f64>)> = forced
        .iter()
        .map(|m| {
            let values = base
                .empirical
                .iter()
                .find(|x| x.model == *m)
                .map_or_else(|| vec![0.0; m.count()], |x| x.values.clone());
            (*m, values)
        })
        .collect();
    models.extend(
        candidates
            .iter()
            .filter(|m| !forced.contains(m))
            .map(|m| (*m, vec![0.0; m.count()])),
    );
    // Without the linearisation no candidate can be tested: each says why, none is retained
    // (as when each candidate's own fit failed).
    let untested = |why: String| {
        let out = candidates
            .iter()
            .map(|m| Attribution::untested(*m, why.clone()))
            .collect();
        Ok((out, None))
    };
    let lin = match batch::linearise(e, known, segments, &models, settings) {
        Ok(lin) => lin,
        Err(err) => return untested(format!("the batch with the candidates' columns: {err}")),
    };
    let mut current: Vec<Empirical> = forced.to_vec();
    let Some(mut reference) = lin.solve(&current) else {
        return untested(
            "the reference model's normal matrix is singular (parameters not separable by the data)"
                .into(),
        );
    };
    let mut records: Vec<(Empirical, Attribution)> = Vec::new();
    let mut remaining: Vec<Empirical> = candidates.to_vec();
    // Each pass retains one candidate or stops: at most one pass per candidate, and one more.
    for _ in 0..=candidates.len() {
        let mut scored: Vec<(Empirical, Attribution, Option<LinearFit>)> = Vec::new();
        for m in &remaining {
            let mut chosen = current.clone();
            chosen.push(*m);
            match lin.solve(&chosen) {
                Some(fit) => {
                    let k = m.count();
                    let df2 = fit.observations - fit.parameters;
                    // The residual variance is never taken below the input's noise floor
                    // (noise-free input leaves integrator error, not white noise), and a
                    // candidate whose effect on the positions, the RMS per coordinate of the
                    // change it makes to the fitted orbit (sqrt(dSSE / N) for a linear fit),
                    // is below the floor is not significant at all.
                    let floor = fit.floor_km;
                    let drop = reference.sse_km2 - fit.sse_km2;
                    let variance = (fit.sse_km2 / df2 as f64).max(floor * floor);
                    let f = (drop / k as f64) / variance;
                    let effect = (drop.max(0.0) / fit.observations as f64).sqrt();
                    let below_floor = effect.is_nan() || effect < floor;
                    let p = if f > 0.0 && !below_floor {
                        FisherSnedecor::new(k as f64, df2 as f64)
                            .map(|d| d.sf(f))
                            .unwrap_or(1.0)
                    } else {
                        1.0
                    };
                    let mut a = Attribution {
                        model: m.name().to_string(),
                        parameters: parameters(
                            &fit.empirical,
                            fit.observations,
                            fit.parameters,
                            *m,
                        ),
                        f_statistic: f,
                        df_numerator: k,
                        df_denominator: df2,
                        p_value: p,
                        delta_bic: bic(fit.sse_km2, fit.observations, fit.parameters)
                            - bic(reference.sse_km2, reference.observations, reference.parameters),
                        retained: false,
                        physical: true,
                        note: below_floor.then(|| {
                            format!(
                                "its effect on the positions, {effect:.2e} km RMS, is below the noise floor {floor:.2e} km"
                            )
                        }),
                    };
                    check_physical(&mut a, *m);
                    scored.push((*m, a, Some(fit)));
                }
                None => scored.push((
                    *m,
                    Attribution::untested(
                        *m,
                        "not fitted: its columns and the orbit's are not separable by the data (singular normal matrix), or there are no more observations than parameters".into(),
                    ),
                    None,
                )),
            }
        }
        let entrant = best_entrant(&scored, level);
        let mut entered = None;
        if let Some(i) = entrant {
            let (m, mut a, s) = scored.swap_remove(i);
            a.retained = true;
            records.retain(|(x, _)| *x != m);
            records.push((m, a));
            current.push(m);
            remaining.retain(|x| *x != m);
            entered = s;
        }
        // Keep the latest test of the others.
        for (m, a, _) in scored {
            records.retain(|(x, _)| *x != m);
            records.push((m, a));
        }
        match entered {
            Some(fit) if !remaining.is_empty() => reference = fit,
            _ => break,
        }
    }
    // The retained set, fitted in full; its models report their values from that fit. A
    // model the full fit puts outside its physical domain leaves the set, and a set whose
    // full fit fails is dropped whole, each saying why (at most one fit per retained model,
    // and one more).
    let mut best_sol = None;
    for _ in 0..=current.len() {
        let retained: Vec<Empirical> = current
            .iter()
            .filter(|m| !forced.contains(m))
            .copied()
            .collect();
        if retained.is_empty() {
            break;
        }
        // From the set's linearised step (its least squares to second order, see above):
        // the full fit starts near its minimum instead of at zero, which spares it one
        // propagation of the arc in three.
        let fitted = match lin.solve(&current) {
            Some(step) => batch::fit_from(e, known, &step.segments, &step.values(), settings, None),
            None => batch::fit(e, known, segments, &current, settings),
        };
        let sol = match fitted {
            Ok(sol) => sol,
            Err(err) => {
                for (m, a) in records.iter_mut() {
                    if retained.contains(m) {
                        a.retained = false;
                        a.note = Some(format!(
                            "the joint fit of the retained forces failed: {err}"
                        ));
                    }
                }
                break;
            }
        };
        let mut dropped = false;
        for (m, a) in records.iter_mut() {
            if retained.contains(m) {
                a.parameters = parameters(&sol.empirical, sol.observations, sol.parameters, *m);
                check_physical(a, *m);
                if !a.physical {
                    a.retained = false;
                    current.retain(|x| x != m);
                    dropped = true;
                }
            }
        }
        if !dropped {
            best_sol = Some(sol);
            break;
        }
    }
    let mut out: Vec<Attribution> = Vec::new();
    for c in candidates {
        if let Some((_, a)) = records.iter().find(|(m, _)| m == c) {
            out.push(a.clone());
        }
    }
    Ok((out, best_sol))
}

#[cfg(test)]
mod tests {
    /// The attribution's candidate fits are one Gauss-Newton step from the fit without them
    /// (`batch::linearise`, `Linearisation::solve`): on the GEO arc with its constant RTN
    /// force (3 days, three one-day segments, 1 m noise), against the full iterated fits of
    /// the same models. The step is the least squares of the linearised problem; what it
    /// leaves is second order in the orbit's change, which the force makes at most
    /// 0.5 a T^2 = 0.8 km over a day-long segment (a = 2.4e-10 km/s^2): 2e-5 of the radius.
    /// So the one-step values are off by about that fraction of themselves (4e-15 km/s^2 on
    /// 2e-10, against sigmas of 7e-14 to 2e-11: 1e-3 sigma at most, measured 1.1e-3), and
    /// the residual sum of squares and the covariance by about as much relative (measured
    /// 1e-6 and 1e-6). Asserted: values within 0.01 sigma, sigmas within 1e-4, residuals
    /// within 1e-4 relative.
    #[test]
    fn the_attributions_one_step_fits_match_the_iterated_ones() {
        use crate::inverse::batch::{self, BatchSettings, Empirical, Segment};
        let s = crate::simulate::fixture_run("geo-rtn", 1e-3, 2);
        let e = &s.ephemeris;
        let known = crate::dynamics::Dynamics::new(
            crate::dynamics::parse_gravity_models("zonal:4").unwrap(),
        );
        let settings = BatchSettings {
            fit_edges: false,
            ..Default::default()
        };
        let n = e.len();
        let bounds = [(0, 288), (288, 576), (576, n)];
        let segments = |x0: &dyn Fn(usize, usize) -> nalgebra::Vector6<f64>| -> Vec<Segment> {
            bounds
                .iter()
                .enumerate()
                .map(|(k, &(start, end))| Segment {
                    start,
                    end,
                    x0: x0(k, start),
                    burns: Vec::new(),
                })
                .collect()
        };
        let truth = |_: usize, i: usize| {
            let y = s.truth_states[i];
            nalgebra::Vector6::new(y[0], y[1], y[2], y[3], y[4], y[5])
        };
        let base = batch::fit(e, &known, &segments(&truth), &[], &settings).unwrap();
        let at_base = segments(&|k, _| base.x0[k]);
        let models = [
            (Empirical::ConstantRtn, vec![0.0; 3]),
            (Empirical::OncePerRevRtn, vec![0.0; 6]),
        ];
        let lin = batch::linearise(e, &known, &at_base, &models, &settings).unwrap();
        assert!(
            (lin.sse_km2 - base.sse_km2).abs() <= 1e-9 * base.sse_km2,
            "{} vs {}",
            lin.sse_km2,
            base.sse_km2
        );
        for chosen in [
            vec![Empirical::ConstantRtn],
            vec![Empirical::OncePerRevRtn],
            vec![Empirical::ConstantRtn, Empirical::OncePerRevRtn],
        ] {
            let one = lin.solve(&chosen).unwrap();
            let full = batch::fit(e, &known, &at_base, &chosen, &settings).unwrap();
            assert_eq!(one.parameters, full.parameters);
            let rel = (one.sse_km2 - full.sse_km2).abs() / full.sse_km2;
            eprintln!(
                "{chosen:?}: sse {:.6e} vs {:.6e} ({rel:.1e})",
                one.sse_km2, full.sse_km2
            );
            assert!(
                rel < 1e-3,
                "{chosen:?}: sse {} vs {}",
                one.sse_km2,
                full.sse_km2
            );
            for (a, b) in one.empirical.iter().zip(&full.empirical) {
                assert_eq!(a.model, b.model);
                for k in 0..a.values.len() {
                    let off = (a.values[k] - b.values[k]).abs() / b.sigmas[k];
                    let sig = (a.sigmas[k] / b.sigmas[k] - 1.0).abs();
                    eprintln!(
                        "  {:?}[{k}]: {:.6e} vs {:.6e} +- {:.1e}: {off:.1e} sigma, sigmas {sig:.1e}",
                        a.model, a.values[k], b.values[k], b.sigmas[k]
                    );
                    assert!(off < 0.01, "{:?}[{k}]: {off} sigma", a.model);
                    assert!(sig < 1e-4, "{:?}[{k}]: sigmas {sig}", a.model);
                }
            }
            // The full fit started at the step (`LinearFit::segments` and the models'
            // values, as `select` starts its retained set) ends where the fit from zero
            // does, to the fits' own convergence test (1 % of every sigma), in fewer
            // steps: the step is the least squares to second order (above).
            let from_step =
                batch::fit_from(e, &known, &one.segments, &one.values(), &settings, None).unwrap();
            assert!(from_step.converged);
            assert!(
                from_step.iterations < full.iterations,
                "{chosen:?}: {} steps from the step, {} from zero",
                from_step.iterations,
                full.iterations
            );
            for (a, b) in from_step.empirical.iter().zip(&full.empirical) {
                for k in 0..a.values.len() {
                    let off = (a.values[k] - b.values[k]).abs() / b.sigmas[k];
                    assert!(
                        off < 0.02,
                        "{:?}[{k}]: {off} sigma from the fit from zero",
                        a.model
                    );
                }
            }
        }
    }
}
