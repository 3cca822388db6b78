//! Attribution: which physical or empirical force explains what the known model and the
//! fitted burns leave.
//!
//! Forward selection over the candidate models ([`Empirical`]), each fitted as shared
//! parameters of the batch (jointly with the segments' initial states and the burns). A
//! candidate enters when its nested F-test against the current model,
//! F = ((SSE_0 - SSE_1) / k) / (SSE_1 / (N - p_1)) with k its parameter count, has a p-value
//! below the level (default 1e-3) and it lowers the Bayesian information criterion
//! BIC = N ln(SSE / N) + p ln N; the best such candidate enters first, then the others are
//! tested again against the enlarged model. Confidence intervals are 95 % Student-t ones.

use rayon::prelude::*;
use serde::Serialize;
use statrs::distribution::{ContinuousCDF, FisherSnedecor, StudentsT};

use super::InverseError;
use super::batch::{self, BatchSettings, BatchSolution, Empirical, Segment};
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

fn bic(sol: &BatchSolution) -> f64 {
    let n = sol.observations as f64;
    n * (sol.sse_km2 / n).ln() + sol.parameters as f64 * n.ln()
}

fn parameters(sol: &BatchSolution, model: Empirical) -> Vec<Parameter> {
    let dof = (sol.observations - sol.parameters) as f64;
    let t = StudentsT::new(0.0, 1.0, dof.max(1.0))
        .map(|d| d.inverse_cdf(0.975))
        .unwrap_or(1.96);
    let Some(est) = sol.empirical.iter().find(|x| x.model == model) else {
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
    let mut current: Vec<Empirical> = forced.to_vec();
    let mut best_sol: Option<BatchSolution> = None;
    let mut records: Vec<(Empirical, Attribution)> = Vec::new();
    let mut remaining: Vec<Empirical> = candidates.to_vec();
    // Each pass retains one candidate or stops: at most one pass per candidate, and one more.
    for _ in 0..=candidates.len() {
        let reference = best_sol.as_ref().unwrap_or(base);
        // The candidates' fits are independent: in parallel, in the candidates' order.
        let trials: Vec<(Empirical, Result<BatchSolution, InverseError>)> = remaining
            .par_iter()
            .map(|m| {
                let mut models = current.clone();
                models.push(*m);
                (*m, batch::fit(e, known, segments, &models, settings))
            })
            .collect();
        let mut scored: Vec<(Empirical, Attribution, Option<BatchSolution>)> = Vec::new();
        for (m, r) in trials {
            match r {
                Ok(sol) => {
                    let k = m.count();
                    let df2 = sol.observations - sol.parameters;
                    // The residual variance is never taken below the input's noise floor
                    // (noise-free input leaves integrator error, not white noise), and a
                    // candidate whose effect on the positions, the RMS per coordinate of the
                    // change it makes to the fitted orbit (sqrt(dSSE / N) for a linear fit),
                    // is below the floor is not significant at all.
                    let floor = sol.floor_km;
                    let drop = reference.sse_km2 - sol.sse_km2;
                    let variance = (sol.sse_km2 / df2 as f64).max(floor * floor);
                    let f = (drop / k as f64) / variance;
                    let effect = (drop.max(0.0) / sol.observations as f64).sqrt();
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
                        parameters: parameters(&sol, m),
                        f_statistic: f,
                        df_numerator: k,
                        df_denominator: df2,
                        p_value: p,
                        delta_bic: bic(&sol) - bic(reference),
                        retained: false,
                        physical: true,
                        note: below_floor.then(|| {
                            format!(
                                "its effect on the positions, {effect:.2e} km RMS, is below the noise floor {floor:.2e} km"
                            )
                        }),
                    };
                    check_physical(&mut a, m);
                    scored.push((m, a, Some(sol)));
                }
                Err(err) => scored.push((
                    m,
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
                        note: Some(err.to_string()),
                    },
                    None,
                )),
            }
        }
        match best_entrant(&scored, level) {
            Some(i) => {
                let (m, mut a, s) = scored.swap_remove(i);
                a.retained = true;
                records.retain(|(x, _)| *x != m);
                records.push((m, a));
                current.push(m);
                best_sol = s;
                remaining.retain(|x| *x != m);
                // Keep the latest test of the others.
                for (m, a, _) in scored {
                    records.retain(|(x, _)| *x != m);
                    records.push((m, a));
                }
                if remaining.is_empty() {
                    break;
                }
            }
            None => {
                for (m, a, _) in scored {
                    records.retain(|(x, _)| *x != m);
                    records.push((m, a));
                }
                break;
            }
        }
    }
    // Retained models report their values from the final joint solution.
    if let Some(sol) = &best_sol {
        for (m, a) in records.iter_mut() {
            if a.retained {
                a.parameters = parameters(sol, *m);
            }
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
