//! Velocities for an ephemeris that has only positions (an SP3 without `V` records), from
//! the generic smoothing fit of each arc: the fit's velocity at every sample, in the
//! ephemeris's own frame (so an Earth-fixed file gets Earth-fixed velocities, as an OEM in
//! that frame holds).

use super::{FitError, FitSettings, MIN_SAMPLES, fit_generic};
use crate::ephemeris::{Ephemeris, GapFactor};

/// What [`with_fitted_velocities`] did: the largest 1-sigma of a fitted velocity
/// component, km/s, and the number of arcs fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FittedVelocities {
    pub max_sigma_km_s: f64,
    pub arcs: usize,
}

/// A copy of `e` whose velocities are the smoothing fit's, arc by arc (arcs split at gaps of
/// more than `gap_factor` median steps, each of at least [`MIN_SAMPLES`]); a comment in the
/// copy says where they came from and how uncertain they are. An ephemeris that has
/// velocities is returned unchanged with `None`.
pub fn with_fitted_velocities(
    e: &Ephemeris,
    gap_factor: GapFactor,
    settings: &FitSettings,
) -> Result<(Ephemeris, Option<FittedVelocities>), FitError> {
    if e.velocities.is_some() {
        return Ok((e.clone(), None));
    }
    let (arcs, _gaps) = e.split_arcs(gap_factor);
    let mut velocities = Vec::with_capacity(e.len());
    let mut max_sigma = 0.0f64;
    for arc in &arcs {
        if arc.len() < MIN_SAMPLES {
            return Err(FitError::TooFewSamples {
                object: e.object.clone(),
                found: arc.len(),
                needed: MIN_SAMPLES,
            });
        }
        let fit = fit_generic(arc, settings)?;
        for k in 0..arc.len() {
            // Every sample time is inside its arc's fit.
            let d = fit
                .eval(arc.t_s(k))
                .expect("a sample time is inside its arc");
            max_sigma = max_sigma.max(d.sigma(1).max());
            velocities.push(d.v);
        }
    }
    let mut out = e.clone();
    out.velocities = Some(velocities);
    out.comments.push(format!(
        "velocities from kappa's smoothing fit of the positions ({} arc{}); largest 1-sigma {:.3e} km/s",
        arcs.len(),
        if arcs.len() == 1 { "" } else { "s" },
        max_sigma
    ));
    Ok((
        out,
        Some(FittedVelocities {
            max_sigma_km_s: max_sigma,
            arcs: arcs.len(),
        }),
    ))
}
