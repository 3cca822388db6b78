//! The controlled run: phases resolved, the run integrated once under a + u, and its
//! history (control, rank, residual, delta-V), the drift of its holonomic constraints, the
//! phases as run and notes about what the numbers mean.

use std::path::Path;

use nalgebra::Vector3;

use super::ControlError;
use super::law::path_point;
use super::phases::{self, PhaseRun};
use super::scenario::{About, ConstraintSpec, ControlScenario};
use crate::dynamics::propagate::IntegratorSettings;
use crate::dynamics::{Dynamics, MU_EARTH, StateContext};
use crate::ephemeris::{Ephemeris, Format, Frame, Source};
use crate::fundamental::constraints::Rows;
use crate::input::{InputError, InputErrorKind};
use crate::simulate::{State9, Trajectory, World, integrate, integrator_comment, moon_dynamics};

/// What a holonomic constraint leaves after integration: its violation phi along the
/// trajectory, in the constraint's own unit.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Drift {
    pub constraint: &'static str,
    /// The phase it belongs to (its name, or `phase N` from 1), none for the run's own.
    pub phase: Option<String>,
    pub unit: &'static str,
    /// Baumgarte gains (0, 0: unstabilised).
    pub zeta: f64,
    pub omega_rad_s: f64,
    pub max_abs: f64,
    pub max_abs_t_s: f64,
    pub final_value: f64,
}

impl std::fmt::Display for Drift {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "drift of {}{} (Baumgarte zeta {}, omega {} rad/s): largest |phi| {:.3e} {} at t = {} s, final {:.3e} {}",
            self.constraint,
            self.phase
                .as_ref()
                .map(|p| format!(" in {p}"))
                .unwrap_or_default(),
            self.zeta,
            self.omega_rad_s,
            self.max_abs,
            self.unit,
            self.max_abs_t_s,
            self.final_value,
            self.unit
        )
    }
}

/// A controlled run: the trajectory under a + u and the control history.
pub struct Controlled {
    pub ephemeris: Ephemeris,
    /// Control acceleration at each output time, km/s^2 (frame of the scenario).
    pub control: Vec<Vector3<f64>>,
    /// Numerical rank of A and the constraint residual |A q'' - b| at each output time.
    pub rank: Vec<usize>,
    pub residual: Vec<f64>,
    /// Accumulated delta-V, km/s (trapezoidal in time).
    pub delta_v_km_s: Vec<f64>,
    pub trajectory: Trajectory<9>,
    /// The integrator settings the run was flown with (the scenario's `[integrator]`).
    pub integrator: IntegratorSettings,
    /// The constraint rows at each output state and the natural acceleration (known plus
    /// hidden forces) there: the control must satisfy `A u = b - A a_natural`, and the
    /// total acceleration is `natural + control`.
    pub rows: Vec<Rows>,
    pub natural: Vec<Vector3<f64>>,
    /// True for the Earth world (Earth-centred inertial states).
    pub earth_inertial: bool,
    /// The drift each holonomic constraint leaves (Baumgarte-stabilised or not).
    pub drift: Vec<Drift>,
    /// The phases as run (start, end, the event that ended each, delta-V in each).
    pub phases: Vec<PhaseRun>,
    /// The run's Moon (phased, when the scenario asked for it) and what was done.
    pub moon: Option<crate::dynamics::bodies::KeplerMoon>,
    pub notes: Vec<String>,
    /// What the constraints demand at each output time (the minimum-norm control), km/s^2:
    /// `control` itself unless an actuator flies it.
    pub demand: Vec<Vector3<f64>>,
    /// With a tether actuator, its current at each output time, A.
    pub current_a: Option<Vec<f64>>,
    /// What flew the control (`[actuator]`).
    pub actuator: Option<super::Actuator>,
}

/// What a tether actuator fell short of, over a run.
#[derive(Debug, Clone, Copy)]
pub struct TetherShortfall {
    /// The largest current the actuator may draw, A.
    pub current_max_a: f64,
    /// The mean current, A, and the share of the output times at the limit (to 1e-9 A).
    pub mean_current_a: f64,
    pub at_limit: f64,
    /// The largest |demand - u|, km/s^2, where, and the demand there.
    pub worst_km_s2: f64,
    pub worst_t_s: f64,
    pub worst_demand_km_s2: f64,
    /// Time during which the tether gave less than 99 % of the demand's size along it, or
    /// left more than 1 % of the demand unmet: |demand - u| > 0.01 |demand|, s.
    pub short_s: f64,
    /// The delta-V the constraints demanded and the delta-V the tether gave, km/s.
    pub demand_dv_km_s: f64,
    pub flown_dv_km_s: f64,
}

impl Controlled {
    /// With a tether actuator, where and by how much it fell short of the demand.
    pub fn tether_shortfall(&self) -> Option<TetherShortfall> {
        let current = self.current_a.as_ref()?;
        let Some(super::Actuator::Tether { current_max_a, .. }) = self.actuator else {
            return None;
        };
        let t: Vec<f64> = self.ephemeris.times_s();
        let n = t.len();
        let gap: Vec<f64> = (0..n)
            .map(|k| (self.demand[k] - self.control[k]).norm())
            .collect();
        let (mut worst, mut wk) = (0.0, 0);
        for (k, &g) in gap.iter().enumerate() {
            if g > worst {
                (worst, wk) = (g, k);
            }
        }
        let short = |k: usize| gap[k] > 0.01 * self.demand[k].norm();
        let mut short_s = 0.0;
        let (mut d_dv, mut f_dv) = (0.0, 0.0);
        for k in 1..n {
            let dt = t[k] - t[k - 1];
            if short(k) && short(k - 1) {
                short_s += dt;
            }
            d_dv += 0.5 * (self.demand[k].norm() + self.demand[k - 1].norm()) * dt;
            f_dv += 0.5 * (self.control[k].norm() + self.control[k - 1].norm()) * dt;
        }
        Some(TetherShortfall {
            current_max_a,
            mean_current_a: current.iter().sum::<f64>() / n.max(1) as f64,
            at_limit: current
                .iter()
                .filter(|&&i| i >= current_max_a - 1e-9)
                .count() as f64
                / n.max(1) as f64,
            worst_km_s2: worst,
            worst_t_s: t.get(wk).copied().unwrap_or(0.0),
            worst_demand_km_s2: self.demand.get(wk).map_or(0.0, |d| d.norm()),
            short_s,
            demand_dv_km_s: d_dv,
            flown_dv_km_s: f_dv,
        })
    }
}

impl std::fmt::Display for TetherShortfall {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "tether (current within [0, {} A]): mean current {:.4} A, at its limit {:.1} % of the samples; short of the demand (by more than 1 %) for {:.0} s; largest shortfall {:.3e} km/s^2 at t = {} s (demand {:.3e} km/s^2); delta-V demanded {:.6} km/s, flown {:.6} km/s",
            self.current_max_a,
            self.mean_current_a,
            100.0 * self.at_limit,
            self.short_s,
            self.worst_km_s2,
            self.worst_t_s,
            self.worst_demand_km_s2,
            self.demand_dv_km_s,
            self.flown_dv_km_s
        )
    }
}

/// Runs a `kappa control` scenario: phases are resolved (and a `[moon]` phased) on the
/// controlled trajectory, then the run is integrated once with every phase end a breakpoint.
/// The control law and the history each own a copy of the natural dynamics (known, hidden
/// and the Moon), from which they form b - A a (`phases::control_law`).
pub fn run_controlled(path: &Path, text: &str) -> Result<Controlled, ControlError> {
    let c = ControlScenario::parse(path, text)?;
    run(&c, path, text)
}

/// Flies a parsed control scenario (`path` and `text` for messages).
pub fn run(c: &ControlScenario, path: &Path, text: &str) -> Result<Controlled, ControlError> {
    let p = &c.prepared;
    if p.scenario.formation.is_some() {
        let (l, col) = crate::input::TomlSource {
            path,
            text,
            what: "scenario",
        }
        .find("[formation]");
        return Err(ControlError::Scenario(Box::new(InputError::new(
            InputErrorKind::Unsupported,
            path,
            l,
            Some(crate::input::Column::At {
                column: col,
                name: "formation".into(),
            }),
            "[formation]",
            "a one-body scenario: a [formation] is flown by `kappa control` alone (not screened or flown as one body)",
        ))));
    }
    if c.constraints.is_empty() && c.phases.iter().all(|ph| ph.constraint.is_empty()) {
        return Err(ControlError::Scenario(Box::new(InputError::new(
            InputErrorKind::MissingColumn,
            path,
            0,
            None,
            "",
            "at least one [[constraint]] (or [[phase.constraint]]) for `kappa control`",
        ))));
    }
    let s = &p.scenario;
    let h0 = p.r0.cross(&p.v0);
    if h0.norm() <= 1e-12 * p.r0.norm() * p.v0.norm() || h0.norm() == 0.0 || h0.norm().is_nan() {
        let (l, c) = crate::input::TomlSource {
            path,
            text,
            what: "scenario",
        }
        .find("[initial");
        return Err(ControlError::Scenario(Box::new(InputError::new(
            InputErrorKind::Malformed,
            path,
            l,
            Some(crate::input::Column::At {
                column: c,
                name: "initial".into(),
            }),
            format!("r0 x v0 = {:e} km^2/s", h0.norm()),
            "an initial state with an orbit normal (r x v != 0: not at rest, not moving radially); the planar constraints are about that normal",
        ))));
    }
    let normal = h0.normalize();
    let y0: State9 = [
        p.r0.x, p.r0.y, p.r0.z, p.v0.x, p.v0.y, p.v0.z, s.mass_kg, 0.0, 0.0,
    ];
    // The Moon's phasing, then every phase's end on the controlled trajectory.
    let (moon, moon_note) = phases::phase_moon(c, path, normal, y0)?;
    let resolved = phases::resolve(c, path, moon, normal, y0, None)?;
    if let Some((k, from, to)) = resolved.missing {
        let ph = &c.phases[k];
        return Err(ControlError::Scenario(Box::new(InputError::new(
            InputErrorKind::Malformed,
            path,
            0,
            None,
            format!(
                "phase {}: no {} event between t = {from} and {to} s",
                ph.label(k),
                ph.until_event.map_or("", |e| e.name())
            ),
            "an event within the phase's latest end (until_s, for_s, or the scenario's span_s)",
        ))));
    }
    let run_phases = resolved.phases;
    // The run ends at span_s, or where the last phase ends if a duration or an event ends it.
    let run_end = match run_phases.last() {
        Some(last) if last.for_s.is_some() || last.until_event.is_some() => {
            s.span_s.min(last.end_s)
        }
        _ => s.span_s,
    };
    let n = (run_end / s.step_s).floor() as usize + 1;
    let mut outputs: Vec<f64> = (0..n).map(|k| k as f64 * s.step_s).collect();
    // Phase ends are samples too (the control changes there), and so is the run's end.
    outputs.extend(
        run_phases
            .iter()
            .map(|ph| ph.end_s)
            .chain(std::iter::once(run_end))
            .filter(|&t| t > 0.0 && t <= run_end),
    );
    outputs.sort_by(f64::total_cmp);
    outputs.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
    let control = Dynamics::new(vec![Box::new(phases::control_law(
        c,
        run_phases.clone(),
        normal,
        moon,
    ))]);
    let moon_dyn = moon_dynamics(moon);
    let traj = integrate(
        &[&p.known, &p.hidden, &moon_dyn, &control],
        p.epoch,
        y0,
        &outputs,
        &s.integrator,
    )?;
    let context = |t: f64, y: &State9| StateContext::from_state(p.epoch, t, y, y[6]);
    // The same control law, evaluated again at the output states for the history.
    let law = phases::control_law(c, run_phases.clone(), normal, moon);
    let (mut u, mut rank, mut residual, mut dv) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut rows, mut naturals) = (Vec::new(), Vec::new());
    let (mut demand, mut current) = (Vec::new(), Vec::new());
    let (world_frame, center) = p.frame_and_center();
    let mut e = Ephemeris::new(
        s.name.clone(),
        Frame::from_name(world_frame),
        center,
        p.epoch,
        Source {
            path: path.to_path_buf(),
            format: Format::Csv,
            segment: 0,
            time_column: None,
        },
    );
    e.native_time = true;
    // |u| just after the previous sample, for the trapezoid: at a phase end, the next
    // phase's control (the law evaluated a nanosecond on).
    let mut u_after_prev = 0.0;
    for (k, (&t, y)) in traj.t_s.iter().zip(&traj.states).enumerate() {
        let ctx = context(t, y);
        let (detail, rows_k, _) = law.detail_with_rows(&ctx);
        let (uk, rk, res) = (detail.u, detail.rank, detail.residual);
        demand.push(detail.demand);
        if let Some(i) = detail.current_a {
            current.push(i);
        }
        let natural =
            p.known.acceleration(&ctx) + p.hidden.acceleration(&ctx) + moon_dyn.acceleration(&ctx);
        let prev = dv.last().copied().unwrap_or(0.0);
        let step = if k == 0 {
            0.0
        } else {
            0.5 * (u_after_prev + uk.norm()) * (t - traj.t_s[k - 1])
        };
        u_after_prev = if run_phases.iter().any(|ph| (ph.end_s - t).abs() < 1e-6) {
            let mut after = ctx;
            after.t_s = t + 1e-9;
            law.control(&after).0.norm()
        } else {
            uk.norm()
        };
        dv.push(prev + step);
        u.push(uk);
        rows.push(rows_k);
        naturals.push(natural);
        rank.push(rk);
        residual.push(res);
        e.push((t * 1e9).round() as i64, ctx.r, Some(ctx.v), None, 0);
    }
    // Every constraint with the window where it is active: the run's throughout, a phase's
    // from the previous phase's end (exclusive) to its own (inclusive).
    // With the plane each is held about.
    type Window<'a> = (&'a ConstraintSpec, f64, f64, Option<String>, Vector3<f64>);
    let mut windows: Vec<Window> = c
        .constraints
        .iter()
        .map(|c| (c, f64::NEG_INFINITY, f64::INFINITY, None, normal))
        .collect();
    let mut from = f64::NEG_INFINITY;
    for (k, ph) in run_phases.iter().enumerate() {
        let label = ph.label(k);
        let plane = ph.origin_normal.unwrap_or(normal);
        windows.extend(
            ph.constraint
                .iter()
                .map(|c| (c, from, ph.end_s, Some(label.clone()), plane)),
        );
        from = ph.end_s;
    }
    e.comments = vec![
        format!("scenario {}", s.name),
        format!(
            "controlled by {} constraints{}; natural forces {}",
            windows.len(),
            if c.phases.is_empty() {
                String::new()
            } else {
                format!(" in {} phases", c.phases.len())
            },
            law.known.name()
        ),
        integrator_comment(&s.integrator, &traj),
    ];
    // The drift each holonomic constraint leaves while it is active.
    let mut drift = Vec::new();
    for (spec, lo, hi, label, plane) in &windows {
        let (lo, hi) = (*lo, *hi);
        let mut d: Option<Drift> = None;
        for (tk, y) in traj.t_s.iter().zip(&traj.states) {
            if !(*tk > lo && *tk <= hi) {
                continue;
            }
            // Measured about the constraint's own centre.
            let mut r = Vector3::new(y[0], y[1], y[2]);
            if spec.about() == About::Moon
                && let Some(m) = moon
            {
                r -= m.state(*tk).0;
            }
            if let Some((name, unit, phi, zeta, omega)) = spec.violation(&r, plane, *tk) {
                let e = d.get_or_insert(Drift {
                    constraint: name,
                    phase: label.clone(),
                    unit,
                    zeta,
                    omega_rad_s: omega,
                    max_abs: 0.0,
                    max_abs_t_s: 0.0,
                    final_value: 0.0,
                });
                if phi.abs() > e.max_abs {
                    e.max_abs = phi.abs();
                    e.max_abs_t_s = *tk;
                }
                e.final_value = phi;
            }
        }
        if let Some(d) = d {
            e.comments.push(d.to_string());
            drift.push(d);
        }
    }
    // A template evaluated outside its range takes its nearest end: say where that happened.
    for &(spec, lo, hi, _, _) in &windows {
        if let ConstraintSpec::Template {
            file,
            offset,
            loaded: Some(t),
            ..
        } = spec
        {
            let outside: Vec<f64> = traj
                .t_s
                .iter()
                .zip(&traj.states)
                .filter(|(tk, _)| **tk > lo && **tk <= hi)
                .filter(|(tk, y)| {
                    let ctx = context(**tk, y);
                    !t.in_range(&path_point(&ctx), *offset)
                })
                .map(|(tk, _)| *tk)
                .collect();
            if let (Some(first), Some(last)) = (outside.first(), outside.last()) {
                e.comments.push(format!(
                    "template {}: {} of {} samples outside its range (t = {first} to {last} s); its nearest end was used there",
                    file.display(),
                    outside.len(),
                    traj.t_s.len()
                ));
            }
        }
    }
    // The phases as run, with the delta-V of each and, about a Moon, the arrival there.
    let sample_at = |t: f64| traj.t_s.iter().position(|&tk| (tk - t).abs() < 1e-6);
    let mut phase_runs = Vec::with_capacity(run_phases.len());
    let mut start = 0.0;
    for (k, ph) in run_phases.iter().enumerate() {
        if start >= run_end {
            break;
        }
        let end = ph.end_s.min(run_end);
        let (i0, i1) = (sample_at(start), sample_at(end));
        let mut pr = PhaseRun {
            name: ph.label(k),
            start_s: start,
            end_s: ph.end_s,
            event: ph
                .until_event
                .filter(|_| ph.end_s < ph.latest_end(start).unwrap_or(f64::INFINITY))
                .map(|e| e.name()),
            delta_v_km_s: match (i0, i1) {
                (Some(a), Some(b)) => dv[b] - dv[a],
                _ => f64::NAN,
            },
            moon_distance_km: None,
            moon_speed_km_s: None,
            moon_circular_km_s: None,
        };
        if let (Some(m), Some(a)) = (moon, i0) {
            let vel = e
                .velocities
                .as_ref()
                .expect("controlled runs carry velocities");
            let (dr, dv) = m.relative(start, &e.positions[a], &vel[a]);
            let d = dr.norm();
            pr.moon_distance_km = Some(d);
            pr.moon_speed_km_s = Some(dv.norm());
            pr.moon_circular_km_s = Some((m.mu / d).sqrt());
        }
        e.comments.push(pr.to_string());
        phase_runs.push(pr);
        start = ph.end_s;
    }
    let mut notes: Vec<String> = moon_note.into_iter().collect();
    // A log spiral entered off the spiral drifts: its constraints fix the curvature and the
    // rate of |h|, not |h| itself, so say so where a window of one starts off it.
    for &(spec, lo, _, ref label, _) in &windows {
        let ConstraintSpec::LogSpiral {
            b, about, gain_1_s, ..
        } = *spec
        else {
            continue;
        };
        let start = lo.max(0.0);
        let Some(k) = sample_at(start) else { continue };
        let vel = e
            .velocities
            .as_ref()
            .expect("controlled runs carry velocities");
        let (mut r, mut v, mut mu) = (e.positions[k], vel[k], MU_EARTH);
        if about == About::Moon
            && let Some(m) = moon
        {
            (r, v) = m.relative(start, &r, &v);
            mu = m.mu;
        }
        let gamma = (r.dot(&v) / (r.norm() * v.norm())).asin();
        let speed = v.norm() / (mu / r.norm()).sqrt();
        if gain_1_s == 0.0 && ((gamma - b.atan()).abs() > 1e-4 || (speed - 1.0).abs() > 1e-4) {
            notes.push(format!(
                "log-spiral b = {b}{}: entered off the spiral at t = {start} s (flight-path angle {:.4} deg against atan b = {:.4} deg, speed {speed:.6} of circular); its constraints hold the curvature and the rate of |h|, not |h|, so the error stays or grows: enter on it (kappa gte gives the burn) or set gain_1_s",
                label.as_ref().map(|l| format!(" in {l}")).unwrap_or_default(),
                gamma.to_degrees(),
                b.atan().to_degrees()
            ));
        }
    }
    e.comments.extend(notes.iter().cloned());
    Ok(Controlled {
        ephemeris: e,
        control: u,
        rank,
        residual,
        delta_v_km_s: dv,
        trajectory: traj,
        rows,
        natural: naturals,
        earth_inertial: s.world == World::Earth,
        integrator: s.integrator,
        drift,
        phases: phase_runs,
        moon,
        notes,
        demand,
        current_a: c.actuator.is_some().then_some(current),
        actuator: c.actuator,
    })
}
