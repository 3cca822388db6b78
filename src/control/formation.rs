//! A formation flown as one stacked system: the `[formation]` table of a Hill-world scenario
//! places N bodies on concentric rings about the frame's origin (the node) in one disk, and
//! the fundamental equation is solved for all of them at once, with the 3N coordinates
//! stacked, M = diag(m I3) and A the bodies' constraint rows side by side
//! ([`crate::fundamental::solve`], the general solver with its mass matrix). The paper's GEO
//! sparse aperture (THEORY section 7, Table 9) is this: 15 satellites on 5 spokes and rings of
//! 50, 100 and 150 m, each held by one constraint, its ring's curvature 1/R about the disk's
//! normal.
//!
//! The constraints of body i, on a ring of radius R_i in the disk of unit normal n:
//!
//! - `hold = "curvature"` (default, the paper's single constraint): curvature 1/R_i with
//!   binormal n, v x q'' = |v|^3 n / R_i. A planar curve of constant curvature is a circle, so
//!   a body started on its ring stays on it; its speed along the ring is left to the natural
//!   dynamics (the minimum-norm control has no component along the velocity).
//! - `hold = "circle"`: the disk's plane and the ring's radius (both Baumgarte-stabilised)
//!   and the angular rate about n, as the one-ring fixtures `geo-cluster-*m.toml` hold them.

use std::path::Path;

use nalgebra::{DMatrix, DVector, Vector3};

use super::ControlError;
use crate::dynamics::propagate::Integrator;
use crate::dynamics::{Dynamics, R_EARTH, StateContext};
use crate::fundamental::constraints::{self, Baumgarte, Rows};
use crate::fundamental::{Tolerance, solve};
use crate::input::TomlSource;
use crate::simulate::{Prepared, SimulateError, World};

/// Shadow crossings are located to this, s.
const EVENT_TOL_S: f64 = 1e-6;

/// The most switching-function crossings a run may have.
const MAX_EVENTS: usize = 10_000;

/// The largest formation: the stacked solve is dense in 3N (an SVD of a 3N x 3N matrix at
/// every evaluation), so N stays small.
pub const MAX_BODIES: usize = 64;

/// What holds each body on its ring.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Hold {
    /// Curvature 1/R about the disk's normal: the paper's single constraint.
    #[default]
    Curvature,
    /// Plane, radius and angular rate.
    Circle,
}

/// The `[formation]` table.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationSpec {
    /// The rings' radii, km (> 0).
    pub rings_km: Vec<f64>,
    /// Bodies per ring, at equal angles (the spokes; spoke 0 along the disk's first axis).
    pub spokes: usize,
    /// The disk's normal points from the node to the Earth's surface at this latitude on the
    /// node's meridian (deg, in [-90, 90]) ...
    #[serde(default)]
    pub aim_latitude_deg: Option<f64>,
    /// ... or is this vector, in the Hill axes.
    #[serde(default)]
    pub normal: Option<[f64; 3]>,
    /// The bodies' angular rate about the normal at the start, rad/s (default: the frame's
    /// rate, one turn per orbit of the node).
    #[serde(default)]
    pub rate_rad_s: Option<f64>,
    #[serde(default)]
    pub hold: Hold,
    /// Baumgarte gains of `hold = "circle"`.
    #[serde(default = "one")]
    pub zeta: f64,
    #[serde(default = "milli")]
    pub omega_rad_s: f64,
}

fn one() -> f64 {
    1.0
}
fn milli() -> f64 {
    1e-3
}

/// One body of the formation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    pub ring_km: f64,
    pub spoke: usize,
    pub r0: Vector3<f64>,
    pub v0: Vector3<f64>,
}

/// A formation flown.
#[derive(Debug, Clone)]
pub struct FormationRun {
    pub name: String,
    pub bodies: Vec<Body>,
    pub normal: Vector3<f64>,
    pub hold: Hold,
    pub rate_rad_s: f64,
    pub mass_kg: f64,
    /// The known dynamics' name (the Hill world and its perturbations).
    pub known: String,
    pub t_s: Vec<f64>,
    /// states[k][i]: body i at t_s[k], (r, v) in the Hill frame, km and km/s.
    pub states: Vec<Vec<(Vector3<f64>, Vector3<f64>)>>,
    /// control[k][i], km/s^2.
    pub control: Vec<Vec<Vector3<f64>>>,
    /// dv[k][i]: each body's delta-V so far (trapezoid), km/s.
    pub dv: Vec<Vec<f64>>,
    /// The stacked solve's rank and |A q'' - b| at each output time.
    pub rank: Vec<usize>,
    pub residual: Vec<f64>,
    pub steps: usize,
    pub evaluations: usize,
    /// Switching-function crossings (shadow boundaries) located.
    pub events: usize,
}

/// One ring's account over the run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RingSummary {
    pub ring_km: f64,
    pub bodies: usize,
    /// Delta-V per day, m/s: the ring's mean, least and largest.
    pub dv_per_day_m_s: (f64, f64, f64),
    /// The largest |u|, km/s^2.
    pub u_max: f64,
    /// The largest | |r| - R | and |n . r|, km.
    pub radius_error_km: f64,
    pub plane_error_km: f64,
}

impl FormationRun {
    /// Each ring's delta-V per day, control and geometry errors.
    pub fn rings(&self) -> Vec<RingSummary> {
        let days = self.t_s.last().copied().unwrap_or(0.0) / 86400.0;
        let mut radii: Vec<f64> = self.bodies.iter().map(|b| b.ring_km).collect();
        radii.dedup();
        radii
            .iter()
            .map(|&ring| {
                let ids: Vec<usize> = (0..self.bodies.len())
                    .filter(|&i| self.bodies[i].ring_km == ring)
                    .collect();
                let last = self.dv.last();
                let per_day: Vec<f64> = ids
                    .iter()
                    .map(|&i| last.map_or(0.0, |d| d[i]) * 1e3 / days.max(f64::MIN_POSITIVE))
                    .collect();
                let mean = per_day.iter().sum::<f64>() / per_day.len() as f64;
                let lo = per_day.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = per_day.iter().copied().fold(0.0, f64::max);
                let (mut u_max, mut rad, mut pl) = (0.0f64, 0.0f64, 0.0f64);
                for (k, states) in self.states.iter().enumerate() {
                    for &i in &ids {
                        u_max = u_max.max(self.control[k][i].norm());
                        rad = rad.max((states[i].0.norm() - ring).abs());
                        pl = pl.max(self.normal.dot(&states[i].0).abs());
                    }
                }
                RingSummary {
                    ring_km: ring,
                    bodies: ids.len(),
                    dv_per_day_m_s: (mean, lo, hi),
                    u_max,
                    radius_error_km: rad,
                    plane_error_km: pl,
                }
            })
            .collect()
    }

    /// The slowest body against its start: the least |v| / |v0| over the run, the body and
    /// the time. Curvature alone leaves the speed to the natural forces; near 0 the body
    /// stops on its ring and its curvature rows (v x q'') vanish with v.
    pub fn slowest(&self) -> (f64, usize, f64) {
        let mut worst = (f64::INFINITY, 0, 0.0);
        for (k, states) in self.states.iter().enumerate() {
            for (i, b) in self.bodies.iter().enumerate() {
                let ratio = states[i].1.norm() / b.v0.norm().max(f64::MIN_POSITIVE);
                if ratio < worst.0 {
                    worst = (ratio, i, self.t_s[k]);
                }
            }
        }
        worst
    }

    /// What the run's numbers need said: bodies that left their ring (by more than 1 % of
    /// its radius) or nearly stopped on it (below 1 % of their start speed).
    pub fn notes(&self) -> Vec<String> {
        let mut notes = Vec::new();
        for r in self.rings() {
            if r.radius_error_km > 0.01 * r.ring_km {
                notes.push(format!(
                    "ring {} km: its bodies left it, by up to {:.3e} km: the constraints do not hold it{}",
                    r.ring_km,
                    r.radius_error_km,
                    match self.hold {
                        Hold::Curvature => " (curvature alone leaves the speed along the ring to the natural forces; hold = \"circle\" holds the rate too)",
                        Hold::Circle => "",
                    }
                ));
            }
        }
        let (ratio, body, t) = self.slowest();
        if ratio < 0.01 {
            notes.push(format!(
                "body {body} nearly stopped: {ratio:.3e} of its start speed at t = {t} s, where its curvature constraint degenerates (v x q'' vanishes with v)"
            ));
        }
        notes
    }

    /// The largest angle between two bodies of one spoke, deg, over the run: 0 while the
    /// spokes stay straight.
    pub fn spoke_spread_deg(&self) -> f64 {
        let mut worst = 0.0f64;
        for states in &self.states {
            for s in 0..self.bodies.iter().map(|b| b.spoke + 1).max().unwrap_or(0) {
                let dirs: Vec<Vector3<f64>> = (0..self.bodies.len())
                    .filter(|&i| self.bodies[i].spoke == s)
                    .map(|i| states[i].0.normalize())
                    .collect();
                for a in &dirs {
                    for b in &dirs {
                        worst = worst.max(a.dot(b).clamp(-1.0, 1.0).acos().to_degrees());
                    }
                }
            }
        }
        worst
    }
}

impl std::fmt::Display for FormationRun {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self.bodies.len();
        let rings = self.rings();
        writeln!(
            f,
            "formation {}: {n} bodies ({} rings x {} spokes) flown as one stacked system of {} coordinates (M = diag({} kg I3)); each held by {}; natural forces {}",
            self.name,
            rings.len(),
            n / rings.len().max(1),
            3 * n,
            self.mass_kg,
            match self.hold {
                Hold::Curvature => "its ring's curvature 1/R about the disk's normal",
                Hold::Circle => "the disk's plane, its ring's radius and the angular rate",
            },
            self.known
        )?;
        for r in &rings {
            writeln!(
                f,
                "  ring {} km: delta-V {:.5} m/s per day ({} bodies, {:.5} to {:.5}), largest control {:.3e} km/s^2, largest radius error {:.3e} km, out of the disk {:.3e} km",
                r.ring_km,
                r.dv_per_day_m_s.0,
                r.bodies,
                r.dv_per_day_m_s.1,
                r.dv_per_day_m_s.2,
                r.u_max,
                r.radius_error_km,
                r.plane_error_km
            )?;
        }
        for note in self.notes() {
            writeln!(f, "  {note}")?;
        }
        let worst = self.residual.iter().copied().fold(0.0, f64::max);
        let (lo, hi) = (
            self.rank.iter().copied().min().unwrap_or(0),
            self.rank.iter().copied().max().unwrap_or(0),
        );
        write!(
            f,
            "  stacked solve: rank {lo} to {hi} of {} rows, largest residual {worst:.3e} km/s^2; spokes straight to {:.3e} deg; {} shadow crossings located; {} integrator steps, {} evaluations",
            // Three rows a body either way: v x q'' (rank 2), or plane, radius and rate.
            3 * self.bodies.len(),
            self.spoke_spread_deg(),
            self.events,
            self.steps,
            self.evaluations
        )
    }
}

/// The disk's normal from the node at (a, 0, 0) towards the Earth's surface at `lat` on its
/// meridian, in the Hill axes (the node's orbit is equatorial: z is the pole).
pub fn aim_normal(a_km: f64, lat_deg: f64) -> Vector3<f64> {
    let (s, c) = lat_deg.to_radians().sin_cos();
    Vector3::new(R_EARTH * c - a_km, 0.0, R_EARTH * s).normalize()
}

/// The bodies on their rings: spoke k at angle 2 pi k / spokes from the disk's first axis
/// (the along-track axis less its part along the normal), moving at `rate` about the normal.
pub fn place(spec: &FormationSpec, normal: &Vector3<f64>, rate: f64) -> Vec<Body> {
    let y = Vector3::y();
    let mut e1 = y - normal * normal.dot(&y);
    if e1.norm() < 1e-9 {
        e1 = Vector3::x() - normal * normal.x;
    }
    let e1 = e1.normalize();
    let e2 = normal.cross(&e1);
    let mut out = Vec::new();
    for &ring in &spec.rings_km {
        for k in 0..spec.spokes {
            let psi = std::f64::consts::TAU * k as f64 / spec.spokes as f64;
            let (s, c) = psi.sin_cos();
            out.push(Body {
                ring_km: ring,
                spoke: k,
                r0: ring * (c * e1 + s * e2),
                v0: rate * ring * (-s * e1 + c * e2),
            });
        }
    }
    out
}

/// The stacked right-hand side: the bodies' natural accelerations and the stacked control.
struct Stacked<'a> {
    path: &'a Path,
    known: &'a Dynamics,
    p: &'a Prepared,
    bodies: &'a [Body],
    spec: &'a FormationSpec,
    normal: Vector3<f64>,
    /// The curvature's axis: the normal, signed as the rate.
    binormal: Vector3<f64>,
    rate: f64,
    mass: DMatrix<f64>,
    tol: Tolerance,
}

/// What the stacked solve gave at one state.
struct Solved {
    u: Vec<Vector3<f64>>,
    rank: usize,
    residual: f64,
}

impl Stacked<'_> {
    fn rows(&self, body: &Body, r: &Vector3<f64>, v: &Vector3<f64>) -> Rows {
        match self.spec.hold {
            Hold::Curvature => {
                constraints::curvature_with_binormal(v, 1.0 / body.ring_km, &self.binormal)
            }
            Hold::Circle => {
                let g = Baumgarte {
                    zeta: self.spec.zeta,
                    omega_rad_s: self.spec.omega_rad_s,
                };
                Rows::stack(&[
                    constraints::hold_plane(r, v, &self.normal, g),
                    constraints::hold_radius(r, v, body.ring_km, g),
                    constraints::angular_rate(r, v, &self.normal, self.rate, 0.0),
                ])
            }
        }
    }

    /// The natural accelerations and the stacked solve at (t, y).
    fn solve(&self, t: f64, y: &[f64]) -> Result<(Vec<Vector3<f64>>, Solved), ControlError> {
        let n = self.bodies.len();
        let mut natural = Vec::with_capacity(n);
        let mut blocks = Vec::with_capacity(n);
        for (i, body) in self.bodies.iter().enumerate() {
            let yi = &y[6 * i..6 * i + 6];
            let ctx = StateContext::from_state(self.p.epoch, t, yi, self.p.scenario.mass_kg);
            natural.push(self.known.acceleration(&ctx));
            blocks.push(self.rows(body, &ctx.r, &ctx.v));
        }
        let k: usize = blocks.iter().map(|b| b.a.len()).sum();
        let mut a = DMatrix::zeros(k, 3 * n);
        let mut b = DVector::zeros(k);
        let mut row = 0;
        for (i, blk) in blocks.iter().enumerate() {
            for (r, &bi) in blk.a.iter().zip(&blk.b) {
                for c in 0..3 {
                    a[(row, 3 * i + c)] = r[c];
                }
                b[row] = bi;
                row += 1;
            }
        }
        let acc = DVector::from_iterator(3 * n, natural.iter().flat_map(|x| x.iter().copied()));
        let s = solve(&self.mass, &a, &b, &acc, &self.tol).map_err(|source| {
            ControlError::Formation {
                path: self.path.to_path_buf(),
                t_s: t,
                what: source.to_string(),
            }
        })?;
        let u = (0..n)
            .map(|i| Vector3::new(s.control[3 * i], s.control[3 * i + 1], s.control[3 * i + 2]))
            .collect();
        Ok((
            natural,
            Solved {
                u,
                rank: s.rank,
                residual: s.residual,
            },
        ))
    }
}

/// The integrator's view: a failed solve stops the run with its error, kept here.
struct Rhs<'a> {
    stacked: &'a Stacked<'a>,
    failure: std::cell::RefCell<Option<ControlError>>,
}

impl differential_equations::ode::ODE<f64, Vec<f64>> for Rhs<'_> {
    fn diff(&self, t: f64, y: &Vec<f64>, dydt: &mut Vec<f64>) {
        match self.stacked.solve(t, y) {
            Ok((natural, s)) => {
                for i in 0..self.stacked.bodies.len() {
                    let a = natural[i] + s.u[i];
                    dydt[6 * i..6 * i + 3].copy_from_slice(&y[6 * i + 3..6 * i + 6]);
                    dydt[6 * i + 3] = a.x;
                    dydt[6 * i + 4] = a.y;
                    dydt[6 * i + 5] = a.z;
                }
            }
            Err(e) => {
                // A NaN derivative makes the step fail; the error is reported, not the NaN.
                dydt.iter_mut().for_each(|d| *d = f64::NAN);
                self.failure.borrow_mut().get_or_insert(e);
            }
        }
    }
}

/// Reads the `[formation]` table of `p` (its scenario at `path`, text `text`).
fn read_spec(p: &Prepared, path: &Path, text: &str) -> Result<FormationSpec, ControlError> {
    let src = TomlSource {
        path,
        text,
        what: "scenario",
    };
    let invalid = |why: String| -> ControlError {
        src.error_at_key(
            "[formation]",
            "[formation]",
            format!("a valid [formation] table{why}"),
        )
        .into()
    };
    let value = p
        .scenario
        .formation
        .clone()
        .ok_or_else(|| invalid(String::new()))?;
    let spec: FormationSpec = value
        .try_into()
        .map_err(|e: toml::de::Error| invalid(format!(": {}", e.message())))?;
    let fail = |key: &str, found: String, expected: &str| -> ControlError {
        src.error_at_key(key, &found, expected).into()
    };
    if p.scenario.world != World::Hill {
        return Err(fail(
            "world",
            "not hill".into(),
            "a [formation] in world = \"hill\"",
        ));
    }
    // What a formation does not fly is refused, not ignored.
    let s = &p.scenario;
    for (table, given) in [
        ("[[constraint]]", !s.constraint.is_empty()),
        ("[[phase]]", !s.phase.is_empty()),
        ("[actuator]", s.actuator.is_some()),
        ("[[hidden]]", !s.hidden.is_empty()),
    ] {
        if given {
            return Err(fail(
                table,
                table.into(),
                "a [formation] without it: the formation's constraints are its hold, and hidden forces, phases and actuators are for one body",
            ));
        }
    }
    if spec.rings_km.is_empty() || spec.rings_km.iter().any(|r| !(r.is_finite() && *r > 0.0)) {
        return Err(fail(
            "rings_km",
            format!("{:?}", spec.rings_km),
            "one or more ring radii, each finite and > 0 km",
        ));
    }
    let mut sorted = spec.rings_km.clone();
    sorted.sort_by(f64::total_cmp);
    if sorted.windows(2).any(|w| w[0] == w[1]) {
        return Err(fail(
            "rings_km",
            format!("{:?}", spec.rings_km),
            "distinct ring radii (a ring listed twice would place bodies on each other)",
        ));
    }
    let n = spec.rings_km.len() * spec.spokes;
    if spec.spokes == 0 || n > MAX_BODIES {
        return Err(fail(
            "spokes",
            spec.spokes.to_string(),
            "at least one spoke, and at most 64 bodies (rings x spokes)",
        ));
    }
    match (spec.aim_latitude_deg, spec.normal) {
        (Some(l), None) if (-90.0..=90.0).contains(&l) => {}
        (None, Some(v)) if v.iter().all(|x| x.is_finite()) && Vector3::from(v).norm() > 0.0 => {}
        _ => {
            return Err(fail(
                "[formation]",
                format!(
                    "aim_latitude_deg {:?}, normal {:?}",
                    spec.aim_latitude_deg, spec.normal
                ),
                "one of aim_latitude_deg (in [-90, 90]) or normal (a finite non-zero vector)",
            ));
        }
    }
    if let Some(w) = spec.rate_rad_s
        && !(w.is_finite() && (w != 0.0 || spec.hold == Hold::Circle))
    {
        return Err(fail(
            "rate_rad_s",
            w.to_string(),
            "a finite rate_rad_s, not 0 with hold = \"curvature\" (a body at rest has no curvature)",
        ));
    }
    if !(spec.zeta.is_finite()
        && spec.zeta >= 0.0
        && spec.omega_rad_s.is_finite()
        && spec.omega_rad_s >= 0.0)
    {
        return Err(fail(
            "zeta",
            format!("zeta {}, omega_rad_s {}", spec.zeta, spec.omega_rad_s),
            "Baumgarte gains zeta >= 0 and omega_rad_s >= 0, finite",
        ));
    }
    Ok(spec)
}

/// Flies the formation of a Hill-world scenario: the bodies placed on their rings and the
/// stacked system integrated once, the control solved for all bodies together at every
/// evaluation; each output time is a step end.
pub fn run(p: &Prepared, path: &Path, text: &str) -> Result<FormationRun, ControlError> {
    let spec = read_spec(p, path, text)?;
    let s = &p.scenario;
    let a_km = s.hill.map_or(0.0, |h| h.target_a_km);
    let normal = match (spec.aim_latitude_deg, spec.normal) {
        (Some(l), _) => aim_normal(a_km, l),
        (None, Some(v)) => Vector3::from(v).normalize(),
        _ => unreachable!("read_spec checked one of them"),
    };
    let frame_rate = s.hill.map_or(0.0, |h| h.frame_rate());
    let rate = spec.rate_rad_s.unwrap_or(frame_rate);
    let bodies = place(&spec, &normal, rate);
    // Curvature about the normal the bodies turn about: +n for a positive rate.
    let binormal = normal * rate.signum();
    let n = bodies.len();
    let known = p.known.clone().with(&p.hidden);
    let stacked = Stacked {
        path,
        known: &known,
        p,
        bodies: &bodies,
        spec: &spec,
        normal,
        binormal,
        rate,
        mass: DMatrix::identity(3 * n, 3 * n) * s.mass_kg,
        tol: Tolerance::default(),
    };
    let rhs = Rhs {
        stacked: &stacked,
        failure: std::cell::RefCell::new(None),
    };
    let count = (s.span_s / s.step_s).floor() as usize + 1;
    let outputs: Vec<f64> = (0..count).map(|k| k as f64 * s.step_s).collect();
    let mut integrator = Integrator::new(&s.integrator)
        .map_err(|source| SimulateError::Integration { t_s: 0.0, source })?;
    let mut y: Vec<f64> = bodies
        .iter()
        .flat_map(|b| [b.r0.x, b.r0.y, b.r0.z, b.v0.x, b.v0.y, b.v0.z])
        .collect();
    let mut run = FormationRun {
        name: s.name.clone(),
        bodies: bodies.clone(),
        normal,
        hold: spec.hold,
        rate_rad_s: rate,
        mass_kg: s.mass_kg,
        known: known.name(),
        t_s: Vec::with_capacity(count),
        states: Vec::with_capacity(count),
        control: Vec::with_capacity(count),
        dv: Vec::with_capacity(count),
        rank: Vec::with_capacity(count),
        residual: Vec::with_capacity(count),
        steps: 0,
        evaluations: 0,
        events: 0,
    };
    let mut advance = |t0: f64, t1: f64, y0: Vec<f64>| -> Result<Vec<f64>, ControlError> {
        integrator.advance(&rhs, t0, t1, y0).map_err(|source| {
            rhs.failure
                .borrow_mut()
                .take()
                .unwrap_or(ControlError::Simulate(SimulateError::Integration {
                    t_s: t0,
                    source,
                }))
        })
    };
    // The bodies' switching functions (shadow boundaries): a step that changes the sign of
    // one is cut at the first crossing, located by bisection to EVENT_TOL_S, as the
    // one-body driver does.
    let switches = |t: f64, y: &[f64]| -> Vec<f64> {
        (0..n)
            .flat_map(|i| {
                let ctx = StateContext::from_state(p.epoch, t, &y[6 * i..6 * i + 6], s.mass_kg);
                known.switching_functions(&ctx)
            })
            .collect()
    };
    let changed = |a: &[f64], b: &[f64]| a.iter().zip(b).any(|(x, y)| x.signum() != y.signum());
    let mut t = 0.0;
    let mut events = 0usize;
    for &target in &outputs {
        while target > t {
            let g0 = switches(t, &y);
            let y1 = advance(t, target, y.clone())?;
            if !changed(&g0, &switches(target, &y1)) {
                (t, y) = (target, y1);
                break;
            }
            events += 1;
            if events > MAX_EVENTS {
                return Err(ControlError::Formation {
                    path: path.to_path_buf(),
                    t_s: t,
                    what: format!(
                        "more than {MAX_EVENTS} shadow crossings: a switching function chatters"
                    ),
                });
            }
            let (mut lo, mut hi) = (t, target);
            for _ in 0..64 {
                if hi - lo <= EVENT_TOL_S {
                    break;
                }
                let mid = 0.5 * (lo + hi);
                let ym = advance(t, mid, y.clone())?;
                if changed(&g0, &switches(mid, &ym)) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            // Past the crossing: the next interval starts on the other side of it.
            y = advance(t, hi, y.clone())?;
            t = hi;
        }
        let (_, solved) = stacked.solve(t, &y)?;
        let states = (0..n)
            .map(|i| {
                (
                    Vector3::new(y[6 * i], y[6 * i + 1], y[6 * i + 2]),
                    Vector3::new(y[6 * i + 3], y[6 * i + 4], y[6 * i + 5]),
                )
            })
            .collect();
        let dv = match (run.dv.last(), run.control.last(), run.t_s.last()) {
            (Some(prev), Some(u_prev), Some(&t_prev)) => (0..n)
                .map(|i| prev[i] + 0.5 * (u_prev[i].norm() + solved.u[i].norm()) * (t - t_prev))
                .collect(),
            _ => vec![0.0; n],
        };
        run.t_s.push(t);
        run.states.push(states);
        run.control.push(solved.u);
        run.dv.push(dv);
        run.rank.push(solved.rank);
        run.residual.push(solved.residual);
    }
    run.events = events;
    run.steps = integrator.steps;
    run.evaluations = integrator.evaluations;
    Ok(run)
}

/// Writes the formation's trajectory: `t,body,ring_km,spoke,x,y,z,vx,vy,vz` (Hill frame, km,
/// km/s), after comment lines naming the scenario, frame and epoch.
pub fn write_trajectory<W: std::io::Write>(
    w: &mut W,
    run: &FormationRun,
    epoch: &str,
) -> std::io::Result<()> {
    writeln!(w, "# kappa 0.1.0 formation trajectory")?;
    writeln!(w, "# object: {}", run.name)?;
    writeln!(
        w,
        "# frame: HILL (x radial out, y along-track, z orbit normal), km, km/s"
    )?;
    writeln!(w, "# epoch: {epoch}")?;
    writeln!(w, "t,body,ring_km,spoke,x,y,z,vx,vy,vz")?;
    for (k, &t) in run.t_s.iter().enumerate() {
        for (i, b) in run.bodies.iter().enumerate() {
            let (r, v) = run.states[k][i];
            writeln!(
                w,
                "{t},{i},{},{},{},{},{},{},{},{}",
                b.ring_km, b.spoke, r.x, r.y, r.z, v.x, v.y, v.z
            )?;
        }
    }
    Ok(())
}

/// Writes the formation's control history: `t,body,ux,uy,uz,u,dv` (km/s^2, km/s), then the
/// stacked solve's `rank,residual` at that time.
pub fn write_control<W: std::io::Write>(w: &mut W, run: &FormationRun) -> std::io::Result<()> {
    writeln!(w, "# kappa 0.1.0 formation control history")?;
    writeln!(w, "# object: {}", run.name)?;
    writeln!(w, "# frame: HILL, km/s^2; dv per body, km/s")?;
    writeln!(w, "t,body,ux,uy,uz,u,dv,rank,residual")?;
    for (k, &t) in run.t_s.iter().enumerate() {
        for i in 0..run.bodies.len() {
            let u = run.control[k][i];
            writeln!(
                w,
                "{t},{i},{},{},{},{},{},{},{}",
                u.x,
                u.y,
                u.z,
                u.norm(),
                run.dv[k][i],
                run.rank[k],
                run.residual[k]
            )?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_disk_aims_at_30_deg_north_and_the_bodies_start_on_their_rings() {
        let n = aim_normal(42164.17, 30.0);
        // From the node towards the Earth: 4.974 deg from nadir (-x), towards north (+z).
        let from_nadir = n.dot(&-Vector3::x()).acos().to_degrees();
        assert!((from_nadir - 4.974).abs() < 5e-4, "{from_nadir}");
        assert!(n.z > 0.0 && n.y == 0.0);
        let spec: FormationSpec =
            toml::from_str("rings_km = [0.05, 0.1, 0.15]\nspokes = 5\naim_latitude_deg = 30.0\n")
                .unwrap();
        let w = 7.29e-5;
        let bodies = place(&spec, &n, w);
        assert_eq!(bodies.len(), 15);
        for b in &bodies {
            assert!((b.r0.norm() - b.ring_km).abs() < 1e-15);
            assert!(b.r0.dot(&n).abs() < 1e-15 && b.v0.dot(&n).abs() < 1e-18);
            // Moving about +n at the rate: r x v = w R^2 n.
            assert!((b.r0.cross(&b.v0) - n * (w * b.ring_km * b.ring_km)).norm() < 1e-20);
        }
        // Spokes at 72 deg, the same direction on every ring.
        let (a, c) = (bodies[1].r0.normalize(), bodies[11].r0.normalize());
        assert!((a - c).norm() < 1e-12);
        let turn = bodies[0].r0.normalize().dot(&a).acos().to_degrees();
        assert!((turn - 72.0).abs() < 1e-9, "{turn}");
    }
}
