//! The event-locating integration driver: a sum of force models integrated with the one
//! propagator ([`crate::dynamics::propagate`]) from output time to output time, stopping
//! exactly at every breakpoint (burn edges, phase ends) and at every sign change of a
//! switching function (shadow boundaries, events), located by bisection to 1e-6 s.

use differential_equations::ode::ODE;
use hifitime::Epoch;
use nalgebra::Vector3;

use super::SimulateError;
use crate::dynamics::propagate::{Integrator, IntegratorSettings};
use crate::dynamics::{Dynamics, StateContext};

/// State vector of the integrator: position (km), velocity (km/s), mass (kg).
pub type State7 = [f64; 7];

/// [`State7`] and two path quantities integrated alongside so that constraints can depend on
/// them (`kappa control`): the arc length flown (km, d/dt = |v|) and the angle swept by the
/// position vector (rad, d/dt = |r x v| / |r|^2), both from 0. (Runs without constraints keep
/// the 7 components: the integrator's error norm counts every component, so adding two would
/// change their step sequence and their output at the rounding level.)
pub type State9 = [f64; 9];

pub(crate) struct Rhs<'a> {
    pub(crate) models: &'a [&'a Dynamics],
    pub(crate) epoch: Epoch,
}

impl Rhs<'_> {
    pub(crate) fn context(&self, t: f64, y: &[f64]) -> StateContext {
        StateContext::from_state(self.epoch, t, y, y[6])
    }
}

impl<const N: usize> ODE<f64, [f64; N]> for Rhs<'_> {
    fn diff(&self, t: f64, y: &[f64; N], dydt: &mut [f64; N]) {
        let ctx = self.context(t, y);
        let mut a = Vector3::zeros();
        let mut mdot = 0.0;
        for d in self.models {
            a += d.acceleration(&ctx);
            mdot += d.mass_rate(&ctx);
        }
        let mut d = [0.0; N];
        d[..7].copy_from_slice(&[y[3], y[4], y[5], a.x, a.y, a.z, mdot]);
        if N >= 9 {
            let (r, v) = (ctx.r, ctx.v);
            let r2 = r.norm_squared();
            d[7] = v.norm();
            d[8] = if r2 > 0.0 {
                r.cross(&v).norm() / r2
            } else {
                0.0
            };
        }
        *dydt = d;
    }
}

/// An integrated trajectory at the requested output times.
#[derive(Debug, Clone)]
pub struct Trajectory<const N: usize = 7> {
    pub t_s: Vec<f64>,
    pub states: Vec<[f64; N]>,
    /// Accepted integrator steps, function evaluations, and stops at discontinuities.
    pub steps: usize,
    pub evaluations: usize,
    pub stops: usize,
    /// Times (s) where a switching function changed sign (shadow entries and exits).
    pub events_s: Vec<f64>,
}

/// Integrates `models` (summed) from `y0` at `t = 0` (`epoch`) and returns the states at
/// `outputs` (sorted, >= 0). Every output time, every breakpoint (burn edges) and every sign
/// change of the models' switching functions (shadow boundaries) ends an integrator step
/// exactly: outputs are step end points, never interpolated. (The dense output of the DOP853
/// in `differential-equations` 0.7 was measured here to be far less accurate than its steps,
/// 3.6e-5 km against 1.7e-8 km at the step points on a LEO orbit at rtol 1e-12, and its event
/// detection reported spurious events on restarts inside a penumbra; so kappa locates
/// switching times itself, by bisection on re-integrated sub-intervals, to 1e-6 s.)
pub fn integrate<const N: usize>(
    models: &[&Dynamics],
    epoch: Epoch,
    y0: [f64; N],
    outputs: &[f64],
    settings: &IntegratorSettings,
) -> Result<Trajectory<N>, SimulateError> {
    integrate_from(models, epoch, 0.0, y0, outputs, settings)
}

/// [`integrate`] from the state `y0` at `t0` seconds after `epoch` (outputs >= t0).
pub fn integrate_from<const N: usize>(
    models: &[&Dynamics],
    epoch: Epoch,
    t0: f64,
    y0: [f64; N],
    outputs: &[f64],
    settings: &IntegratorSettings,
) -> Result<Trajectory<N>, SimulateError> {
    let rhs = Rhs { models, epoch };
    let mut integrator = Integrator::new(settings)
        .map_err(|source| SimulateError::Integration { t_s: t0, source })?;
    let end = outputs.last().copied().unwrap_or(t0);
    let tol = 1e-9;
    // Targets: outputs and breakpoints, sorted; `true` marks an output.
    let mut targets: Vec<(f64, bool)> = outputs.iter().map(|&o| (o, true)).collect();
    targets.extend(
        models
            .iter()
            .flat_map(|d| d.breakpoints())
            .filter(|&b| b > t0 && b < end)
            .map(|b| (b, false)),
    );
    targets.sort_by(|a, b| a.0.total_cmp(&b.0));
    let switches = |t: f64, y: &[f64; N]| -> Vec<f64> {
        let ctx = rhs.context(t, y);
        models
            .iter()
            .flat_map(|d| d.switching_functions(&ctx))
            .collect()
    };
    let mut traj = Trajectory {
        t_s: Vec::with_capacity(outputs.len()),
        states: Vec::with_capacity(outputs.len()),
        steps: 0,
        evaluations: 0,
        stops: 0,
        events_s: Vec::new(),
    };
    let mut t = t0;
    let mut y = y0;
    let mut g = switches(t, &y);
    for &(target, is_output) in &targets {
        if target > t + tol {
            let mut y_end = step(&rhs, t, target, &y, &mut integrator)?;
            let mut g_end = switches(target, &y_end);
            // A switching function changed sign: find the first crossing, stop there, go on.
            for events in 0.. {
                if events >= MAX_EVENTS_PER_INTERVAL {
                    return Err(SimulateError::Chatter {
                        t_s: t,
                        target_s: target,
                        limit: MAX_EVENTS_PER_INTERVAL,
                    });
                }
                let changed: Vec<usize> = (0..g.len())
                    .filter(|&k| g[k].signum() != g_end[k].signum() && g[k] != 0.0)
                    .collect();
                if changed.is_empty() {
                    break;
                }
                // The earliest crossing among the functions that changed sign.
                let mut first: Option<(f64, usize)> = None;
                for &k in &changed {
                    let (mut lo, mut hi) = (t, target);
                    let sign = g[k].signum();
                    // To 1e-6 s, or to the resolution of f64 at this time (60 halvings).
                    for _ in 0..60 {
                        if hi - lo <= 1e-6 {
                            break;
                        }
                        let mid = 0.5 * (lo + hi);
                        let ym = step(&rhs, t, mid, &y, &mut integrator)?;
                        if switches(mid, &ym)[k].signum() == sign {
                            lo = mid
                        } else {
                            hi = mid
                        }
                    }
                    if first.is_none_or(|(tf, _)| hi < tf) {
                        first = Some((hi, k));
                    }
                }
                let (hi, k) = first.expect("at least one change");
                let sign = g[k].signum();
                let y_event = step(&rhs, t, hi, &y, &mut integrator)?;
                traj.events_s.push(hi);
                traj.stops += 1;
                t = hi;
                y = y_event;
                g = switches(t, &y);
                // At the crossing the function is ~0: take the side it is heading to.
                g[k] = -sign;
                if target > t + tol {
                    y_end = step(&rhs, t, target, &y, &mut integrator)?;
                    g_end = switches(target, &y_end);
                } else {
                    y_end = y;
                    g_end = g.clone();
                }
            }
            t = target;
            y = y_end;
            g = g_end;
        }
        if is_output {
            traj.t_s.push(target);
            traj.states.push(y);
        } else {
            traj.stops += 1;
        }
    }
    traj.steps = integrator.steps;
    traj.evaluations = integrator.evaluations;
    Ok(traj)
}

/// The most switching events located between two consecutive output times.
const MAX_EVENTS_PER_INTERVAL: usize = 10_000;

/// One integration from `t0` to `t1`, returning the state at `t1` exactly.
fn step<const N: usize>(
    rhs: &Rhs,
    t0: f64,
    t1: f64,
    y0: &[f64; N],
    integrator: &mut Integrator,
) -> Result<[f64; N], SimulateError> {
    integrator
        .advance(rhs, t0, t1, *y0)
        .map_err(|source| SimulateError::Integration { t_s: t0, source })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::MU_EARTH;
    use crate::dynamics::gravity::TwoBody;
    use crate::dynamics::kepler;
    use crate::dynamics::kepler::Elements;

    fn two_body() -> Dynamics {
        Dynamics::new(vec![Box::new(TwoBody { mu: MU_EARTH })])
    }

    #[test]
    fn two_body_matches_kepler_and_conserves_integrals() {
        let el = Elements {
            a_km: 7078.0,
            e: 0.01,
            i_deg: 51.6,
            raan_deg: 10.0,
            argp_deg: 20.0,
            nu_deg: 0.0,
        };
        let (r0, v0) = el.to_state(MU_EARTH).unwrap();
        let period = 2.0 * std::f64::consts::PI * (el.a_km.powi(3) / MU_EARTH).sqrt();
        let outputs: Vec<f64> = (0..=100).map(|k| k as f64 * period / 10.0).collect();
        let d = two_body();
        let epoch = Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, hifitime::TimeScale::TT);
        let traj = integrate(
            &[&d],
            epoch,
            [r0.x, r0.y, r0.z, v0.x, v0.y, v0.z, 1.0, 0.0, 0.0],
            &outputs,
            &IntegratorSettings::default(),
        )
        .unwrap();
        let energy = |y: &State9| {
            0.5 * (y[3] * y[3] + y[4] * y[4] + y[5] * y[5])
                - MU_EARTH / (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt()
        };
        let h = |y: &State9| {
            Vector3::new(y[0], y[1], y[2])
                .cross(&Vector3::new(y[3], y[4], y[5]))
                .norm()
        };
        let (e0, h0) = (energy(&traj.states[0]), h(&traj.states[0]));
        for (t, y) in traj.t_s.iter().zip(&traj.states) {
            // Ten orbits at rtol 1e-12: integrals to 1e-12 relative (the target).
            assert!(
                ((energy(y) - e0) / e0).abs() < 1e-12,
                "energy at {t}: {:e}",
                (energy(y) - e0) / e0
            );
            assert!(((h(y) - h0) / h0).abs() < 1e-12, "h at {t}");
            let (rk, _) = kepler::propagate(&r0, &v0, MU_EARTH, *t);
            // Position error grows ~linearly; 1e-12 relative per orbit is ~7e-8 km after ten.
            assert!(
                (Vector3::new(y[0], y[1], y[2]) - rk).norm() < 1e-6,
                "position at {t}: {}",
                (Vector3::new(y[0], y[1], y[2]) - rk).norm()
            );
        }
        // The path quantities: after k whole orbits the swept angle is 2 pi k, and the arc
        // length k times the ellipse's perimeter (Simpson's rule over the eccentric anomaly
        // with 2000 intervals: error ~1e-13 relative for this smooth periodic integrand).
        let (a, e) = (el.a_km, el.e);
        let b = a * (1.0 - e * e).sqrt();
        let n = 2000;
        let f = |u: f64| (a * a * u.sin().powi(2) + b * b * u.cos().powi(2)).sqrt();
        let hstep = 2.0 * std::f64::consts::PI / n as f64;
        let perimeter = (0..n)
            .map(|i| {
                let u = i as f64 * hstep;
                hstep / 6.0 * (f(u) + 4.0 * f(u + 0.5 * hstep) + f(u + hstep))
            })
            .sum::<f64>();
        for k in 1..=10 {
            let y = &traj.states[10 * k];
            let turns = k as f64;
            // Integrated at rtol 1e-12 over k orbits: 1e-10 relative leaves margin.
            assert!(
                (y[8] - 2.0 * std::f64::consts::PI * turns).abs() < 1e-10 * y[8],
                "angle after {k} orbits: {}",
                y[8]
            );
            assert!(
                (y[7] - perimeter * turns).abs() < 1e-10 * y[7],
                "arc after {k} orbits: {} vs {}",
                y[7],
                perimeter * turns
            );
        }
    }
}
