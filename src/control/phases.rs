//! The phases of a `kappa control` run: each ends at a time, after a duration, or at an
//! event found on the controlled trajectory itself; and a `[moon]` whose state is given at
//! the start of a phase is phased so that the phase starts when the Moon is there.
//!
//! Phases are resolved in order. Phase k starts from the state where phase k-1 ended; its
//! end is its `until_s`, its start plus `for_s`, or the first time its event happens (the
//! controlled motion integrated from its start, the event's switching function checked at
//! every output step and its sign change located by bisection to 1e-6 s, as shadow
//! boundaries are). The run is then integrated once more from the start with every phase end
//! a breakpoint, so the trajectory written is one integration, not a patchwork.

use std::path::Path;

use nalgebra::Vector3;

use super::ControlError;
use super::law::ConstraintControl;
use super::scenario::{About, ControlScenario, Event, Phase, PlaneRef};
use crate::dynamics::bodies::KeplerMoon;
use crate::dynamics::{Dynamics, ForceModel, StateContext};
use crate::input::{InputError, InputErrorKind};
use crate::numeric::Illinois;
use crate::simulate::{State9, integrate_from, moon_dynamics};

/// Tolerance of the Moon's phasing: the phase starts within this of the Moon's reference
/// time (s). The event itself is located to 1e-6 s.
pub const PHASING_TOL_S: f64 = 1e-5;

/// A phase as run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PhaseRun {
    pub name: String,
    pub start_s: f64,
    pub end_s: f64,
    /// The event that ended it, if one did.
    pub event: Option<&'static str>,
    /// Delta-V spent in it, km/s.
    pub delta_v_km_s: f64,
    /// At its start, relative to the scenario's Moon: distance (km), speed (km/s), and the
    /// circular speed sqrt(mu / distance) there (km/s).
    pub moon_distance_km: Option<f64>,
    pub moon_speed_km_s: Option<f64>,
    pub moon_circular_km_s: Option<f64>,
}

impl std::fmt::Display for PhaseRun {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "phase {}: t = {:.6} to {:.6} s{}, delta-V {:.6} km/s",
            self.name,
            self.start_s,
            self.end_s,
            self.event
                .map(|e| format!(" (ended by the {e} event)"))
                .unwrap_or_default(),
            self.delta_v_km_s
        )?;
        if let (Some(d), Some(v), Some(c)) = (
            self.moon_distance_km,
            self.moon_speed_km_s,
            self.moon_circular_km_s,
        ) {
            write!(
                f,
                "; at its start {d:.3} km from the Moon at {v:.6} km/s relative to it (circular speed there {c:.6} km/s, excess {:+.6} km/s)",
                v - c
            )?;
        }
        Ok(())
    }
}

/// Watches an event: no force, one switching function.
struct EventWatch {
    event: Event,
    moon: KeplerMoon,
    normal: Vector3<f64>,
}

impl ForceModel for EventWatch {
    fn name(&self) -> String {
        format!("watch:{}", self.event.name())
    }
    fn acceleration(&self, _ctx: &StateContext) -> Vector3<f64> {
        Vector3::zeros()
    }
    fn switching_functions(&self, ctx: &StateContext) -> Vec<f64> {
        let (m, _) = self.moon.state(ctx.t_s);
        vec![self.event.function(&ctx.r, &m, &self.normal).0]
    }
}

/// The control law of a run: the natural forces (known, hidden and the Moon, shared with
/// the run's own dynamics) and the constraints (the run's from `c`, whose templates are
/// loaded, and `phases`).
pub fn control_law(
    c: &ControlScenario,
    phases: Vec<Phase>,
    normal: Vector3<f64>,
    moon: Option<KeplerMoon>,
) -> ConstraintControl {
    let p = &c.prepared;
    let natural = p.known.clone().with(&p.hidden).with(&moon_dynamics(moon));
    ConstraintControl {
        known: natural,
        world: p.known.clone().with(&moon_dynamics(moon)),
        constraints: c.constraints.clone(),
        phases,
        normal,
        tolerance: crate::fundamental::Tolerance::default(),
        moon,
        actuator: c.actuator,
    }
}

/// Phases resolved up to some index, or the phase whose event did not happen.
pub struct Resolution {
    pub phases: Vec<Phase>,
    /// (phase, from, to): the event of this phase did not happen between these times.
    pub missing: Option<(usize, f64, f64)>,
}

fn degenerate(path: &Path, what: String, expected: &str) -> ControlError {
    ControlError::Scenario(Box::new(InputError::new(
        InputErrorKind::Malformed,
        path,
        0,
        None,
        what,
        expected,
    )))
}

/// Resolves the ends of phases `0..limit` (all of them with `None`) and their normals about
/// the Moon, for the Moon `moon`.
pub fn resolve(
    c: &ControlScenario,
    path: &Path,
    moon: Option<KeplerMoon>,
    normal: Vector3<f64>,
    y0: State9,
    limit: Option<usize>,
) -> Result<Resolution, ControlError> {
    let p = &c.prepared;
    let s = &p.scenario;
    let mut phases = c.phases.clone();
    let limit = limit.unwrap_or(phases.len()).min(phases.len());
    let moon_dyn = moon_dynamics(moon);
    // The control law with the phases as resolved so far, as a force model.
    let controller = |phases: &[Phase]| -> Result<Dynamics, ControlError> {
        let law = control_law(c, phases.to_vec(), normal, moon);
        Ok(Dynamics::new(vec![Box::new(law)]))
    };
    let (mut t0, mut y) = (0.0, y0);
    for k in 0..limit {
        let label = phases[k].label(k);
        // The plane of the phase's constraints about the origin: given, or the orbit's at
        // the phase's start.
        if let Some(n) = phases[k].plane_normal {
            phases[k].origin_normal = Some(Vector3::from(n).normalize());
        } else if phases[k].plane == PlaneRef::PhaseStart {
            let (r, v) = (
                Vector3::new(y[0], y[1], y[2]),
                Vector3::new(y[3], y[4], y[5]),
            );
            let h = r.cross(&v);
            if h.norm().is_nan() || h.norm() <= 1e-12 * r.norm() * v.norm() {
                return Err(degenerate(
                    path,
                    format!(
                        "phase {label} at t = {t0} s: |r x v| = {:e} km^2/s",
                        h.norm()
                    ),
                    "motion about the origin at the phase's start (not at rest, not radial): plane = \"phase-start\" holds that orbit's plane",
                ));
            }
            phases[k].origin_normal = Some(h.normalize());
        }
        if let Some(m) = moon
            && phases[k]
                .constraint
                .iter()
                .any(|c| c.about() == About::Moon)
        {
            let (dr, dv) = m.relative(
                t0,
                &Vector3::new(y[0], y[1], y[2]),
                &Vector3::new(y[3], y[4], y[5]),
            );
            let h = dr.cross(&dv);
            if h.norm().is_nan() || h.norm() <= 1e-12 * dr.norm() * dv.norm() {
                return Err(degenerate(
                    path,
                    format!(
                        "phase {label} at t = {t0} s: |r x v| relative to the Moon = {:e} km^2/s",
                        h.norm()
                    ),
                    "motion about the Moon at the phase's start (not at rest relative to it, not radial): its constraints about the Moon are about that orbit normal",
                ));
            }
            phases[k].moon_normal = Some(h.normalize());
        }
        let latest = phases[k].latest_end(t0);
        if let Some(l) = latest
            && l <= t0
        {
            return Err(degenerate(
                path,
                format!("phase {label}: until_s = {l} s, but it starts at t = {t0} s"),
                "a phase that ends after it starts",
            ));
        }
        let end = match phases[k].until_event {
            None => latest.expect("a phase without an event has an end (checked at parse)"),
            Some(event) => {
                let Some(m) = moon else {
                    unreachable!("events need a [moon] (checked at parse)")
                };
                let cap = latest.unwrap_or(s.span_s);
                if cap <= t0 {
                    return Ok(Resolution {
                        phases,
                        missing: Some((k, t0, cap)),
                    });
                }
                phases[k].end_s = cap;
                let ctl = controller(&phases)?;
                let watch = Dynamics::new(vec![Box::new(EventWatch {
                    event,
                    moon: m,
                    normal,
                })]);
                let n = ((cap - t0) / s.step_s).ceil() as usize;
                let grid: Vec<f64> = (1..=n)
                    .map(|i| (t0 + i as f64 * s.step_s).min(cap))
                    .collect();
                let models = [&p.known, &p.hidden, &moon_dyn, &ctl, &watch];
                let traj = integrate_from(&models, p.epoch, t0, y, &grid, &s.integrator)?;
                // The first zero on the event's own side (a sine also vanishes opposite),
                // with the state there (the watch adds no force, so it is the state at the
                // phase's end).
                let mut found = None;
                for &te in &traj.events_s {
                    let at = integrate_from(&models, p.epoch, t0, y, &[te], &s.integrator)?;
                    let ye = at.states.last().copied().unwrap_or(y);
                    let (sm, _) = m.state(te);
                    if event
                        .function(&Vector3::new(ye[0], ye[1], ye[2]), &sm, &normal)
                        .1
                    {
                        found = Some((te, ye));
                        break;
                    }
                }
                match found {
                    Some((te, ye)) => {
                        phases[k].end_s = te;
                        (t0, y) = (te, ye);
                        continue;
                    }
                    None => {
                        return Ok(Resolution {
                            phases,
                            missing: Some((k, t0, cap)),
                        });
                    }
                }
            }
        };
        phases[k].end_s = end;
        // The state at the end matters only to a later phase with an event or a Moon.
        let later_needs_state = phases[k + 1..limit].iter().any(|ph| {
            ph.until_event.is_some()
                || ph.constraint.iter().any(|c| c.about() == About::Moon)
                || (ph.plane == PlaneRef::PhaseStart && ph.plane_normal.is_none())
        });
        if !later_needs_state {
            t0 = end;
            continue;
        }
        let ctl = controller(&phases)?;
        let at = integrate_from(
            &[&p.known, &p.hidden, &moon_dyn, &ctl],
            p.epoch,
            t0,
            y,
            &[end],
            &s.integrator,
        )?;
        y = at.states.last().copied().unwrap_or(y);
        t0 = end;
    }
    Ok(Resolution {
        phases,
        missing: None,
    })
}

/// The Moon of a run: as given, or, with `at_phase`, phased so that the named phase starts
/// when the Moon is at its given state. Returns it with a note saying what was done.
pub fn phase_moon(
    c: &ControlScenario,
    path: &Path,
    normal: Vector3<f64>,
    y0: State9,
) -> Result<(Option<KeplerMoon>, Option<String>), ControlError> {
    let p = &c.prepared;
    let s = &p.scenario;
    let (Some(m), Some(name)) = (p.moon, s.moon.as_ref().and_then(|m| m.at_phase.clone())) else {
        return Ok((p.moon, None));
    };
    let idx = c
        .phases
        .iter()
        .position(|ph| ph.name.as_deref() == Some(name.as_str()))
        .expect("at_phase names a phase (checked at parse)");
    if idx == 0 {
        return Ok((
            Some(KeplerMoon { t_ref_s: 0.0, ..m }),
            Some(format!(
                "moon: its given state is at the start of phase {name}, t = 0"
            )),
        ));
    }
    // F(T) = start of the phase with the Moon there at T, minus T. When the event before it
    // does not happen the start is taken as late (F > 0).
    let latest = c.phases[idx - 1].until_s.unwrap_or(s.span_s);
    let start = |t_ref: f64| -> Result<Option<f64>, ControlError> {
        let mm = KeplerMoon {
            t_ref_s: t_ref,
            ..m
        };
        let r = resolve(c, path, Some(mm), normal, y0, Some(idx))?;
        Ok(match r.missing {
            Some(_) => None,
            None => Some(r.phases[idx - 1].end_s),
        })
    };
    let f = |t_ref: f64| -> Result<(f64, bool), ControlError> {
        Ok(match start(t_ref)? {
            Some(st) => (st - t_ref, true),
            None => (latest + 1.0 - t_ref, false),
        })
    };
    // Bracket: the first change from late (F > 0) to early (F < 0) on a scan of [0, latest].
    const SCAN: usize = 16;
    let mut prev = (0.0, f(0.0)?);
    let mut bracket = None;
    for i in 1..=SCAN {
        let t = latest * i as f64 / SCAN as f64;
        let ft = f(t)?;
        if prev.1.0 > 0.0 && ft.0 <= 0.0 && ft.1 {
            bracket = Some((prev.0, prev.1.0, t, ft.0));
            break;
        }
        prev = (t, ft);
    }
    let no_phase = |why: String| {
        degenerate(
            path,
            why,
            "a Moon phasing that starts the phase when the Moon is at its given state (check the [moon] state, the phase's event and its latest end)",
        )
    };
    let Some((a, fa, b, fb)) = bracket else {
        return Err(no_phase(format!(
            "phase {name}: no Moon reference time in 0 to {latest} s makes the phase start then"
        )));
    };
    // Illinois regula falsi on the bracket.
    let mut r = Illinois::new(a, fa, b, fb);
    for _ in 0..200 {
        if (r.b - r.a).abs() < PHASING_TOL_S || r.fb == 0.0 {
            break;
        }
        let c = r.secant();
        let c = if c > r.a.min(r.b) && c < r.a.max(r.b) {
            c
        } else {
            0.5 * (r.a + r.b)
        };
        let (fc, ok) = f(c)?;
        if !ok || fc > 0.0 {
            r.replace_a(c, fc);
        } else {
            r.replace_b(c, fc);
        }
        if fc.abs() < PHASING_TOL_S && ok {
            r.b = c;
            break;
        }
    }
    let t_ref = r.b;
    let (residual, ok) = f(t_ref)?;
    if !(ok && residual.abs() < 1e-3) {
        return Err(no_phase(format!(
            "phase {name}: its start jumps at a Moon reference time of {t_ref:.6} s (start minus reference {residual:e} s): no phasing puts the Moon there"
        )));
    }
    let phased = KeplerMoon {
        t_ref_s: t_ref,
        ..m
    };
    let (sm0, _) = phased.state(0.0);
    Ok((
        Some(phased),
        Some(format!(
            "moon: phased so that phase {name} starts when the Moon is at its given state: t = {t_ref:.6} s (start minus reference {residual:.3e} s); at t = 0 the Moon is at ({:.3}, {:.3}, {:.3}) km",
            sm0.x, sm0.y, sm0.z
        )),
    ))
}
