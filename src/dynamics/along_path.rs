//! Known forces along a known path: a high-degree gravity field with its low degrees
//! evaluated where the state is and its high degrees read from a table along the path the
//! object is known to fly ([`FieldAlongPath`]); the Sun and the Moon with their positions
//! read from a table over the path's span ([`BodyAlongPath`]).
//!
//! ## Why
//!
//! An analysis integrates the same orbit many times (the reference-orbit smoothing, every
//! batch fit of detection, edges and attribution), always within metres of the observed
//! positions once the burns are found. A degree-40 field costs ~17 times a degree-8 one
//! (4 us against 0.24 us, [`super::gravity::SphericalHarmonics`]), and it is evaluated at
//! every integrator stage. Its degrees above 8 vary along the path at up to ~40 times the
//! orbital rate, but hardly across it: so kappa evaluates them once, on a grid of a few
//! seconds along the observed path, with their gradient, and adds them by interpolation in
//! time, to first order in the distance from the path, to the degree-8 part evaluated at
//! the actual state.
//!
//! ## Accuracy
//!
//! - Interpolation in time: 10-point Lagrange on a grid of step h = 0.9 / (N (n0 + w_E))
//!   (at most [`NODE_STEP_S`], [`node_step_s`]): a degree-n, order-m term seen from the
//!   orbit varies at up to n times the mean motion n0 plus m times the Earth's rotation
//!   rate w_E, and the interpolant's error in the central interval is about
//!   872 (N (n0 + w_E) h)^10 / 10! = 8.4e-5 of the highest degree N's terms, on terms of at
//!   most 1e-8 km/s^2 (degrees 9..40 at 400 km): 8.4e-13 km/s^2, a bound (the highest
//!   degrees' terms are far below 1e-8). The stencil stays central: within four steps of a
//!   piece's ends, where it would lean to one side (42,900 (N (n0 + w_E) h)^10 / 10! in the
//!   last interval, 49 times the central one), the whole field is evaluated instead. The
//!   rate is the path's largest angular rate, not its mean motion, so that an eccentric
//!   orbit's perigee sets the step. In LEO the step is 18.7 s at degree 40 and 10.7 s at
//!   70. Measured on a 400-km orbit at degree 40 (the whole field
//!   against the table on the path, 4,000 epochs over 3 h, the step varied): 10 points
//!   at 17.7 / 19.9 s 9e-14 / 2.8e-13 km/s^2; 8 points at 9.9 / 15.5 s 1.6e-14 / 3e-13; 6
//!   points, kappa's table before, at 9.9 / 13.3 s 2.8e-13 / 1.6e-12. At this step (18.7
//!   s) the test `on_the_path_the_table_is_the_whole_field` measures 1.5e-13.
//! - Distance from the path: the table holds the high degrees' gradient at each node too
//!   (forward differences, 10-m steps), and adds it times the distance from the path. The
//!   rest is second order: at 400 km, degrees 9..70, 2.5e-14 km/s^2 at 0.3 km, 4.6e-13 at
//!   1 km and 4.3e-12 at [`PATH_TOLERANCE_KM`] (3 km), against 2.7e-10 at 1 km without the
//!   gradient (measured by the test `near_the_path_to_first_order`). A fitted orbit sits
//!   within the noise of the observations (metres); kilometres away, where the fit misses a
//!   burn or has not converged, its misfit is a thousand times the table's error. Farther
//!   than the tolerance (a data gap, the ends, an orbit far from converged) the whole field
//!   is evaluated at the state, as without the table: the result never depends on the
//!   table being right.
//! - Two fields could differ by up to 7e-13 km/s^2: each [`Field`] holds the Earth's
//!   precession-nutation for an hour (3e-8 rad of drift on J2's 1e-5 km/s^2). Measured,
//!   less: the 8-point table above at 9.9 s met the whole field to 1.6e-14 on the path.
//! - The path: the observed positions, interpolated by 8-point Lagrange on the samples
//!   (relative error ~(n0 dt)^8 / 8!: 3 cm at dt = 300 s, the largest spacing used;
//!   none beyond [`MAX_SAMPLE_GAP_S`]). Noise on the positions is a distance from the path
//!   like any other.
//!
//! ## Cost
//!
//! Building the table costs 4 evaluations of the whole field per node (the value and the
//! gradient), in parallel chunks: at degree 40 in LEO, 4,600 nodes per day of arc, 18,500
//! evaluations of about 4 us.
//! After it, an evaluation near the path costs the degree-8 field plus the interpolation.

use hifitime::Epoch;
use nalgebra::{Matrix3, Vector3};

use super::bodies::{ThirdBody, third_body_acceleration};
use super::gravity::{Field, Zonal};
use super::{ForceModel, StateContext};

/// The largest grid step of the table, s ([`node_step_s`]).
pub const NODE_STEP_S: f64 = 20.0;
/// The largest distance from the path at which the table is used, km.
pub const PATH_TOLERANCE_KM: f64 = 3.0;
/// Step of the forward differences of the high degrees' gradient at the nodes, km. Their
/// truncation error, h/2 of the second derivative, is ~(N/r)^2 h/2 = 1.7e-7 of a degree-N
/// term per km of gradient at N = 40 in LEO (terms of at most 1e-8 km/s^2: 2e-15 km/s^2
/// per km from the path); their rounding, about 1e-17 km/s^2 (the whole field's ~1e-2
/// km/s^2 in the last digits of the difference full - low) over h, 1e-15 per km. Both are
/// far below the second-order rest of the linearisation (module docs): central differences
/// at 100 m, about 50 times more accurate in the gradient, gave 1.3e-14 / 4.4e-13 / 4e-12
/// km/s^2 at 0.3 / 1 / 3 km against these 1.5e-14 / 4.5e-13 / 4.3e-12 (both with the
/// 6-point table of before), at 6 evaluations per node against 3.
const GRADIENT_STEP_KM: f64 = 0.01;
/// The largest spacing of samples the path interpolates across, s; a longer gap ends a piece
/// of the table (the whole field is evaluated inside the gap).
pub const MAX_SAMPLE_GAP_S: f64 = 300.0;
/// The degree of the part evaluated at the state.
pub const LOW_DEGREE: usize = 8;
/// Fields above this degree are tabulated; at or below it the whole field is cheap enough.
pub const TABULATE_ABOVE_DEGREE: usize = 12;
/// Points of the Lagrange interpolation in the table.
const TABLE_POINTS: usize = 10;
/// Points of the Lagrange interpolation of the samples.
const PATH_POINTS: usize = 8;

/// The observed path: sample epochs (absolute) and inertial positions, km.
#[derive(Debug, Clone)]
pub struct Path {
    /// Time origin of `times_s`.
    pub epoch: Epoch,
    /// Seconds from `epoch`, increasing.
    pub times_s: Vec<f64>,
    /// Inertial, Earth-centred positions, km.
    pub positions: Vec<Vector3<f64>>,
}

/// One stretch of the table: nodes `t0 + k h`.
#[derive(Debug, Clone)]
struct Piece {
    t0: f64,
    nodes: Vec<Node>,
}

/// One node of the table: 56 bytes (120 with the acceleration and its gradient in f64 and
/// the gradient whole: on the ISS OEM's 15 days at 240-s sampling, 24 nodes per sample, the
/// table was 2.9 kB of the analysis' 5.1 kB peak heap per sample; 13 nodes per sample
/// now).
#[derive(Debug, Clone, Copy)]
struct Node {
    /// The path's position (f64: it is subtracted from the state's).
    r: Vector3<f64>,
    /// The high degrees' acceleration there, km/s^2, in f32: at most 1e-8 km/s^2 (degrees
    /// 9..70 at 400 km), so rounded to 1e-15, below the table's 1e-13 (module docs).
    high: [f32; 3],
    /// Its gradient, 1/s^2, symmetric and traceless (the Hessian of a potential that is
    /// harmonic outside the Earth, turned into the inertial axes): xx, yy, xy, xz, yz, with
    /// zz = -(xx + yy), the mean of the forward differences' two estimates of each
    /// off-diagonal entry, in f32 (at most ~1e-10 1/s^2 times 3 km from the path: rounded
    /// to 2e-17 km/s^2).
    gradient: [f32; 5],
}

impl Node {
    fn new(r: Vector3<f64>, high: Vector3<f64>, g: Matrix3<f64>) -> Node {
        let off = |i: usize, j: usize| (0.5 * (g[(i, j)] + g[(j, i)])) as f32;
        Node {
            r,
            high: [high.x as f32, high.y as f32, high.z as f32],
            gradient: [
                g[(0, 0)] as f32,
                g[(1, 1)] as f32,
                off(0, 1),
                off(0, 2),
                off(1, 2),
            ],
        }
    }
}

/// The field of degree N > [`TABULATE_ABOVE_DEGREE`] along a [`Path`]: degrees up to
/// [`LOW_DEGREE`] at the state, the rest from the table (module docs). Its name is the
/// field's (`field:40`).
pub struct FieldAlongPath {
    full: Field,
    low: Field,
    /// J2 of the same field, whose partials stand for the low degrees' (as in the batch).
    j2: Zonal,
    epoch: Epoch,
    /// The grid step, s ([`node_step_s`]).
    step_s: f64,
    pieces: Vec<Piece>,
}

/// The grid step for a field of `degree` on a circular orbit of radius `radius_km`: the
/// 10-point Lagrange error 872 (N (n0 + w_E) h)^10 / 10! at 8.4e-5 of the high degrees
/// (N (n0 + w_E) h = 0.9; module docs), at most [`NODE_STEP_S`] and at least 1 s: 18.7 s
/// at degree 40 in LEO, 10.7 s at 70.
pub fn node_step_s(degree: usize, radius_km: f64) -> f64 {
    let n0 = (super::MU_EARTH / radius_km.max(super::R_EARTH).powi(3)).sqrt();
    step_for_rate(degree, n0)
}

/// The grid step for a field of `degree` on a path whose angular rate about the Earth's
/// centre reaches `rate_rad_s` ([`node_step_s`]'s rule with that rate for n0).
fn step_for_rate(degree: usize, rate_rad_s: f64) -> f64 {
    let rate = rate_rad_s + crate::frames::EARTH_ROTATION_RATE_RAD_S;
    (0.9 / (degree as f64 * rate)).clamp(1.0, NODE_STEP_S)
}

/// The largest angular rate of `path` about the Earth's centre, rad/s: the angle between
/// consecutive positions over their interval, across intervals of at most
/// [`MAX_SAMPLE_GAP_S`] (the mean rate over each interval: at 300 s near an eccentric
/// orbit's perigee a little below the peak). None without such an interval.
fn largest_rate(path: &Path) -> Option<f64> {
    let n = path.times_s.len().min(path.positions.len());
    (1..n)
        .filter_map(|k| {
            let dt = path.times_s[k] - path.times_s[k - 1];
            let (a, b) = (&path.positions[k - 1], &path.positions[k]);
            (dt > 0.0 && dt <= MAX_SAMPLE_GAP_S && a.norm() > 0.0 && b.norm() > 0.0)
                .then(|| a.cross(b).norm().atan2(a.dot(b)) / dt)
        })
        .reduce(f64::max)
}

impl FieldAlongPath {
    /// Tabulates `full` minus its degrees up to [`LOW_DEGREE`] along `path`. `low` is the same
    /// field truncated at [`LOW_DEGREE`], `j2` its J2. Pieces need [`PATH_POINTS`] samples
    /// spaced at most [`MAX_SAMPLE_GAP_S`]. The nodes are computed in parallel, in chunks of
    /// an hour with fields of their own (the Earth's precession-nutation is cached per thread
    /// and hour).
    pub fn new(full: Field, low: Field, j2: Zonal, path: &Path) -> FieldAlongPath {
        let n = path.times_s.len().min(path.positions.len());
        let step_s = match largest_rate(path) {
            Some(rate) => step_for_rate(full.degree, rate),
            None => node_step_s(full.degree, super::R_EARTH),
        };
        let mut pieces = Vec::new();
        let mut start = 0;
        while start < n {
            let mut end = start + 1;
            while end < n && path.times_s[end] - path.times_s[end - 1] <= MAX_SAMPLE_GAP_S {
                end += 1;
            }
            if end - start >= PATH_POINTS {
                pieces.push(Self::piece(&full, path, start, end, step_s));
            }
            start = end;
        }
        FieldAlongPath {
            full,
            low,
            j2,
            // The origin in the counting scale, as the contexts' epochs
            // ([`StateContext::from_state`]): reading a context's time is a subtraction.
            epoch: crate::time::add_ns_counting(path.epoch, 0),
            step_s,
            pieces,
        }
    }

    fn piece(full: &Field, path: &Path, start: usize, end: usize, step_s: f64) -> Piece {
        use rayon::prelude::*;
        let t = &path.times_s[start..end];
        let p = &path.positions[start..end];
        let (t0, t1) = (t[0], t[t.len() - 1]);
        let count = ((t1 - t0) / step_s).floor() as usize + 1;
        let chunk = ((3600.0 / step_s) as usize).max(1);
        // Filled in place, an hour per task: the table at its exact size, once (collecting
        // per-task lists and joining them held it twice, 37 MB for the ISS's 15 days).
        let mut nodes =
            vec![Node::new(Vector3::zeros(), Vector3::zeros(), Matrix3::zeros()); count];
        nodes
            .par_chunks_mut(chunk)
            .enumerate()
            .for_each(|(c, out)| {
                let (full, low) = (full.truncated(full.degree), full.truncated(LOW_DEGREE));
                let start = c * chunk;
                let mut j = t.partition_point(|&x| x <= t0 + start as f64 * step_s);
                j = j.saturating_sub(1);
                for (k, node) in (start..).zip(out.iter_mut()) {
                    let tk = t0 + k as f64 * step_s;
                    while j + 1 < t.len() && t[j + 1] <= tk {
                        j += 1;
                    }
                    // PATH_POINTS samples about tk, inside the piece.
                    let first = (j + 1)
                        .saturating_sub(PATH_POINTS / 2)
                        .min(t.len() - PATH_POINTS);
                    let span = first..first + PATH_POINTS;
                    let rk = lagrange(&t[span.clone()], &p[span], tk);
                    let ctx = StateContext {
                        epoch: crate::time::add_ns(path.epoch, (tk * 1e9).round() as i64),
                        t_s: tk,
                        r: rk,
                        v: Vector3::zeros(),
                        mass_kg: 1.0,
                        arc_km: 0.0,
                        angle_rad: 0.0,
                    };
                    // full.acceleration(c) - low.acceleration(c) at the node's epoch, the
                    // Earth's orientation found once for the four positions (each field's
                    // acceleration is m a_fixed(m^T r) with this m: the same numbers).
                    let m = full.rotation(ctx.epoch).itrs_to_gcrs();
                    let at = |r: &Vector3<f64>| {
                        let fixed = m.transpose() * r;
                        m * full.acceleration_fixed(&fixed) - m * low.acceleration_fixed(&fixed)
                    };
                    let high = at(&ctx.r);
                    let mut g = Matrix3::zeros();
                    for axis in 0..3 {
                        let mut plus = ctx.r;
                        plus[axis] += GRADIENT_STEP_KM;
                        g.set_column(axis, &((at(&plus) - high) / GRADIENT_STEP_KM));
                    }
                    *node = Node::new(rk, high, g);
                }
            });
        Piece { t0, nodes }
    }

    /// The number of table nodes (for reports and tests).
    pub fn nodes(&self) -> usize {
        self.pieces.iter().map(|p| p.nodes.len()).sum()
    }

    /// The table's (path position, high-degree acceleration) at `t` s from the path's
    /// epoch, when `t` lies inside a piece.
    fn lookup(&self, t: f64) -> Option<(Vector3<f64>, Vector3<f64>, Matrix3<f64>)> {
        let k = self.pieces.partition_point(|p| p.t0 <= t).checked_sub(1)?;
        let piece = &self.pieces[k];
        let count = piece.nodes.len();
        let x = (t - piece.t0) / self.step_s;
        if !(0.0..=(count - 1) as f64).contains(&x) || count < TABLE_POINTS {
            return None;
        }
        let i = x.floor() as usize;
        // The central stencil only (module docs): nodes i + 1 - P/2 ..= i + P/2 inside.
        if i + 1 < TABLE_POINTS / 2 || i + TABLE_POINTS / 2 >= count {
            return None;
        }
        let first = i + 1 - TABLE_POINTS / 2;
        let w = uniform_weights::<TABLE_POINTS>(x - first as f64);
        let (mut r, mut a, mut g) = (Vector3::zeros(), [0.0f64; 3], [0.0f64; 5]);
        for (m, wm) in w.iter().enumerate() {
            let node = &piece.nodes[first + m];
            r += node.r * *wm;
            for (x, y) in a.iter_mut().zip(node.high) {
                *x += f64::from(y) * wm;
            }
            for (x, y) in g.iter_mut().zip(node.gradient) {
                *x += f64::from(y) * wm;
            }
        }
        let zz = -(g[0] + g[1]);
        let g = Matrix3::new(g[0], g[2], g[3], g[2], g[1], g[4], g[3], g[4], zz);
        Some((r, Vector3::from(a), g))
    }

    /// The high degrees at `ctx` from the table (to first order in the distance from the
    /// path) and their gradient, or `None` where the table does not apply (outside its
    /// pieces, or farther than [`PATH_TOLERANCE_KM`] from the path).
    pub fn tabulated_high(&self, ctx: &StateContext) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        let t = crate::time::elapsed(self.epoch, ctx.epoch).to_seconds();
        let (r, a, g) = self.lookup(t)?;
        let d = ctx.r - r;
        (d.norm() <= PATH_TOLERANCE_KM).then(|| (a + g * d, g))
    }
}

impl ForceModel for FieldAlongPath {
    fn name(&self) -> String {
        self.full.name()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        match self.tabulated_high(ctx) {
            Some((high, _)) => self.low.acceleration(ctx) + high,
            None => self.full.acceleration(ctx),
        }
    }

    /// Near the path, J2's partials plus the table's gradient of the high degrees: the
    /// degrees 3..8 contribute ~1e-3 of J2's gradient, which the batch's variational
    /// equations neglect for every field already (they slow the Gauss-Newton convergence a
    /// little and move the jerk of the fitted states by ~1e-6 relative). Off the path, the
    /// whole field's.
    fn partials(&self, ctx: &StateContext) -> (Matrix3<f64>, Matrix3<f64>) {
        match self.tabulated_high(ctx) {
            Some((_, g)) => {
                let (gr, gv) = self.j2.partials(ctx);
                (gr + g, gv)
            }
            None => self.full.partials(ctx),
        }
    }
}

/// Grid step of the Sun's and Moon's positions along a path, s.
pub const BODY_STEP_S: f64 = 300.0;
/// Points of the Lagrange interpolation of the Sun's and Moon's positions.
const BODY_POINTS: usize = 4;

/// The Sun or the Moon with its position read from a table over the span of a path: the
/// analytical series (the Moon's is the costlier half of the lunisolar terms) evaluated every
/// [`BODY_STEP_S`] and interpolated by 4-point Lagrange. The Moon moves 8e-4 rad in a step;
/// its series' fastest terms have periods of days: the interpolation error, about
/// (omega h)^4 / 24 = 2e-14 of the distance, is below the series' own rounding (its time
/// argument, f64 seconds from J2000, rounds at ~1e-7 s: 1e-7 km of the Moon's motion, 3e-13
/// of its distance); the two differ by less than 2e-12 of the distance (test
/// `bodies_along_the_path`), 1e-19 km/s^2 on the acceleration. Outside the span the series
/// is evaluated.
pub struct BodyAlongPath {
    body: ThirdBody,
    epoch: Epoch,
    t0: f64,
    positions: Vec<Vector3<f64>>,
    /// What the table's values are a function of ([`LAST_POSITION`]).
    key: TableKey,
}

/// The inputs a [`BodyAlongPath`]'s positions are a function of: its body, its path's epoch
/// (scale and label) and its first node and length. Two tables with one key hold the same
/// numbers (the third-body model's and the solid tides' tables of one analysis).
#[derive(Debug, Clone, Copy, PartialEq)]
struct TableKey {
    body: super::bodies::Body,
    scale: hifitime::TimeScale,
    origin: hifitime::Duration,
    t0_bits: u64,
    len: usize,
}

/// A body's position at an epoch, by the key of the table that gave it.
type LastPosition = Option<(
    TableKey,
    hifitime::TimeScale,
    hifitime::Duration,
    Vector3<f64>,
)>;

thread_local! {
    /// The last position of each body (Sun, Moon) given on this thread: an integrator stage
    /// asks for it up to three times at one epoch (the body's attraction and its partials, the
    /// solid tides' acceleration), each time the same numbers.
    static LAST_POSITION: std::cell::RefCell<[LastPosition; 2]> =
        const { std::cell::RefCell::new([None, None]) };
}

impl BodyAlongPath {
    /// The table over the path's span and 4 steps either side (the interpolation needs 2).
    pub fn new(body: ThirdBody, path: &Path) -> BodyAlongPath {
        let (first, last) = match (path.times_s.first(), path.times_s.last()) {
            (Some(a), Some(b)) => (*a, *b),
            _ => (0.0, 0.0),
        };
        let t0 = first - 4.0 * BODY_STEP_S;
        let count = ((last - first) / BODY_STEP_S).ceil() as usize + 9;
        let positions = (0..count)
            .map(|k| {
                let tk = t0 + k as f64 * BODY_STEP_S;
                body.position(crate::time::add_ns(path.epoch, (tk * 1e9).round() as i64))
            })
            .collect::<Vec<_>>();
        let key = TableKey {
            body: body.body,
            scale: path.epoch.time_scale,
            origin: path.epoch.duration,
            t0_bits: t0.to_bits(),
            len: positions.len(),
        };
        BodyAlongPath {
            key,
            body,
            // The origin in the counting scale, as the contexts' epochs
            // ([`StateContext::from_state`]): reading a context's time is a subtraction.
            epoch: crate::time::add_ns_counting(path.epoch, 0),
            t0,
            positions,
        }
    }

    /// The body's gravitational parameter, km^3/s^2.
    pub fn mu(&self) -> f64 {
        self.body.mu
    }

    /// The body's position at `epoch`, km: the last one given on this thread when it was of
    /// a table with this one's key at this epoch ([`LAST_POSITION`]), else interpolated.
    pub fn position(&self, epoch: Epoch) -> Vector3<f64> {
        let slot = match self.key.body {
            super::bodies::Body::Sun => 0,
            super::bodies::Body::Moon => 1,
        };
        // Compared and written in place (a copy of the slots is 180 bytes).
        let hit = LAST_POSITION.with_borrow(|last| match &last[slot] {
            Some((key, scale, at, p))
                if *key == self.key && *scale == epoch.time_scale && *at == epoch.duration =>
            {
                Some(*p)
            }
            _ => None,
        });
        if let Some(p) = hit {
            return p;
        }
        let p = self.interpolate(epoch);
        LAST_POSITION.with_borrow_mut(|last| {
            last[slot] = Some((self.key, epoch.time_scale, epoch.duration, p));
        });
        p
    }

    fn interpolate(&self, epoch: Epoch) -> Vector3<f64> {
        const POINTS: usize = BODY_POINTS;
        const BEFORE: f64 = (POINTS / 2 - 1) as f64;
        let t = crate::time::elapsed(self.epoch, epoch).to_seconds();
        let x = (t - self.t0) / BODY_STEP_S;
        let i = x.floor();
        if !(i >= BEFORE && i + ((POINTS / 2) as f64) < self.positions.len() as f64) {
            return self.body.position(epoch);
        }
        let first = i as usize - (POINTS / 2 - 1);
        let w = uniform_weights::<POINTS>(x - first as f64);
        w.iter()
            .zip(&self.positions[first..first + POINTS])
            .map(|(w, p)| p * *w)
            .sum()
    }
}

impl ForceModel for BodyAlongPath {
    fn name(&self) -> String {
        self.body.name()
    }

    fn acceleration(&self, ctx: &StateContext) -> Vector3<f64> {
        third_body_acceleration(self.body.mu, &self.position(ctx.epoch), &ctx.r)
    }

    fn partials(&self, ctx: &StateContext) -> (Matrix3<f64>, Matrix3<f64>) {
        let s = self.position(ctx.epoch);
        (
            super::bodies::third_body_gradient(self.body.mu, &s, &ctx.r),
            Matrix3::zeros(),
        )
    }
}

/// The Lagrange interpolant through (t_k, p_k) at `t`.
fn lagrange(t: &[f64], p: &[Vector3<f64>], x: f64) -> Vector3<f64> {
    let mut out = Vector3::zeros();
    for (k, (tk, pk)) in t.iter().zip(p).enumerate() {
        let mut w = 1.0;
        for (m, tm) in t.iter().enumerate() {
            if m != k {
                w *= (x - tm) / (tk - tm);
            }
        }
        out += pk * w;
    }
    out
}

/// Lagrange weights of `N` nodes at 0, 1, ..., N - 1, at abscissa `x`: w_k = prod_{m != k}
/// (x - m) / prod_{m != k} (k - m), the numerators from prefix and suffix products (3N
/// products, no division; the denominators (-1)^(N-1-k) k! (N-1-k)! are exact in f64).
fn uniform_weights<const N: usize>(x: f64) -> [f64; N] {
    let mut w = [1.0; N];
    // Prefix: w_k = prod_{m < k} (x - m).
    let mut prefix = 1.0;
    for (k, wk) in w.iter_mut().enumerate() {
        *wk = prefix;
        prefix *= x - k as f64;
    }
    // Suffix and denominator.
    let inverse = const { inverse_denominators::<N>() };
    let mut suffix = 1.0;
    for k in (0..N).rev() {
        w[k] *= suffix * inverse[k];
        suffix *= x - k as f64;
    }
    w
}

/// 1 / prod_{m != k, m < N} (k - m) = (-1)^(N-1-k) / (k! (N-1-k)!), for each k.
const fn inverse_denominators<const N: usize>() -> [f64; N] {
    let mut out = [0.0; N];
    let mut k = 0;
    while k < N {
        let mut d = 1.0;
        let mut m = 0;
        while m < N {
            if m != k {
                d *= k as f64 - m as f64;
            }
            m += 1;
        }
        out[k] = 1.0 / d;
        k += 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{GravityField, MU_EARTH};
    use hifitime::TimeScale;

    /// A circular 400-km orbit at 51.6 deg sampled every `dt` s for `span` s.
    fn path(dt: f64, span: f64) -> (Path, impl Fn(f64) -> Vector3<f64>) {
        let a: f64 = 6378.0 + 400.0;
        let n0 = (MU_EARTH / a.powi(3)).sqrt();
        let inc = 51.6_f64.to_radians();
        let at = move |t: f64| {
            let u = n0 * t;
            Vector3::new(
                a * u.cos(),
                a * u.sin() * inc.cos(),
                a * u.sin() * inc.sin(),
            )
        };
        let times_s: Vec<f64> = (0..=(span / dt) as usize).map(|k| k as f64 * dt).collect();
        let positions = times_s.iter().map(|&t| at(t)).collect();
        (
            Path {
                epoch: Epoch::from_gregorian(2022, 2, 26, 0, 0, 0, 0, TimeScale::UTC),
                times_s,
                positions,
            },
            at,
        )
    }

    fn ctx(p: &Path, t: f64, r: Vector3<f64>) -> StateContext {
        StateContext {
            epoch: crate::time::add_ns(p.epoch, (t * 1e9).round() as i64),
            t_s: t,
            r,
            v: Vector3::zeros(),
            mass_kg: 1.0,
            arc_km: 0.0,
            angle_rad: 0.0,
        }
    }

    fn j2() -> Zonal {
        Zonal::from_field(GravityField::jgm3(), 2)
    }

    fn fields(degree: usize) -> (Field, Field) {
        let f = GravityField::jgm3();
        (
            Field::from_field(f, degree),
            Field::from_field(f, LOW_DEGREE),
        )
    }

    /// On the path, between nodes and between samples, the table gives the whole field to
    /// 5e-13 km/s^2 (an empirical bound, over three times the measured 1.5e-13 at degree 40
    /// and 2e-14 at 70; the module docs' Lagrange bound, 8.4e-13, takes every high degree's
    /// terms at 1e-8 km/s^2), with samples 60 s apart (the SP3 spacing) and 10 s apart.
    #[test]
    fn on_the_path_the_table_is_the_whole_field() {
        for (degree, dt) in [(40, 10.0), (40, 60.0), (70, 60.0)] {
            let (p, at) = path(dt, 3.0 * 3600.0);
            let (full, low) = fields(degree);
            let table = FieldAlongPath::new(fields(degree).0, low, j2(), &p);
            let mut worst: f64 = 0.0;
            for k in 0..2000 {
                let t = 300.0 + k as f64 * 4.567;
                let c = ctx(&p, t, at(t));
                assert!(table.tabulated_high(&c).is_some(), "t = {t}: on the path");
                worst = worst.max((table.acceleration(&c) - full.acceleration(&c)).norm());
            }
            assert!(worst < 5e-13, "degree {degree}, dt {dt}: worst {worst:e}");
        }
    }

    /// Near the path, to first order: the table's high degrees against the whole field's
    /// minus the low ones, at 400 km, degrees 9..70, on the path and 0.3 to 3 km off it
    /// ([`PATH_TOLERANCE_KM`]) in four directions. On the path the worst is 1.9e-14 km/s^2
    /// (asserted below 1e-12, the bound of the two fields' Earth rotations). Off it the
    /// linearisation adds its second-order rest, measured: the module docs' figures,
    /// asserted with 50 % margin.
    /// Without the gradient 1 km would cost 2.7e-10.
    #[test]
    fn near_the_path_to_first_order() {
        let (p, at) = path(10.0, 6000.0);
        let (full, low) = fields(70);
        let table = FieldAlongPath::new(fields(70).0, low, j2(), &p);
        let worst = |dist: f64, gradient: bool| {
            let mut w: f64 = 0.0;
            for k in 0..200 {
                let t = 100.0 + k as f64 * 29.0;
                for d in [Vector3::x(), Vector3::y(), Vector3::z(), -Vector3::x()] {
                    let c = ctx(&p, t, at(t) + d * dist);
                    let (high, g) = table.tabulated_high(&c).expect("within the tolerance");
                    let high = if gradient { high } else { high - g * d * dist };
                    let exact = full.acceleration(&c) - table.low.acceleration(&c);
                    w = w.max((high - exact).norm());
                }
            }
            w
        };
        let on = worst(0.0, true);
        assert!(on < 1e-12, "on the path: {on:e}");
        for (dist, bound) in [(0.3, 4e-14), (1.0, 7e-13), (2.99, 6e-12)] {
            let rest = worst(dist, true) - on;
            eprintln!("{dist} km: {rest:e} beyond the on-path {on:e}");
            assert!(
                rest < bound,
                "{dist} km: {rest:e} beyond the on-path {on:e}"
            );
        }
        let zeroth = worst(1.0, false);
        assert!(zeroth > 2e-10, "without the gradient {zeroth:e}");
    }

    /// A node holds the high degrees' acceleration to f32's relative 6e-8 and their gradient
    /// as the symmetric mean of the differenced one (a potential's Hessian; the forward
    /// differences' asymmetry is their truncation error, 1.7e-7 relative) without its zz
    /// entry, which the trace gives back (the potential is harmonic); 56 bytes with its
    /// alignment.
    #[test]
    fn a_node_keeps_its_acceleration_in_f32_and_its_gradient_symmetric() {
        assert_eq!(std::mem::size_of::<Node>(), 56);
        let high = Vector3::new(3.1e-9, -7.7e-9, 1.3e-10);
        let g = Matrix3::new(
            2e-11,
            3e-12,
            -4e-12,
            3.000001e-12,
            -1e-11,
            5e-12,
            -4.000002e-12,
            5e-12,
            -1e-11,
        );
        let node = Node::new(Vector3::new(7000.0, 0.0, 0.0), high, g);
        for k in 0..3 {
            let back = f64::from(node.high[k]);
            assert!(
                (back - high[k]).abs() <= 6e-8 * high[k].abs(),
                "{k}: {back}"
            );
        }
        let sym = 0.5 * (g + g.transpose());
        let entries = [(0, 0), (1, 1), (0, 1), (0, 2), (1, 2)];
        for (x, (i, j)) in node.gradient.iter().zip(entries) {
            let want = sym[(i, j)];
            assert!(
                (f64::from(*x) - want).abs() <= 6e-8 * want.abs(),
                "({i}, {j})"
            );
        }
        // Read back through a piece of the table: the whole symmetric matrix, zz from the
        // trace (the example's is zero).
        let table = FieldAlongPath {
            full: fields(12).0,
            low: fields(12).1,
            j2: j2(),
            epoch: Epoch::from_gregorian(2022, 2, 26, 0, 0, 0, 0, TimeScale::UTC),
            step_s: 1.0,
            pieces: vec![Piece {
                t0: 0.0,
                nodes: vec![node; 2 * TABLE_POINTS],
            }],
        };
        let (_, a, back) = table
            .lookup(TABLE_POINTS as f64 - 0.5)
            .expect("inside the piece");
        assert!((a - high).norm() <= 6e-8 * high.norm(), "{a}");
        assert!(
            (back - sym).norm() <= 1e-7 * sym.norm(),
            "{back} against {sym}"
        );
    }

    /// The step follows the path's fastest point: on a 200 x 35,786 km transfer orbit,
    /// sampled every 10 s, the largest angular rate is the perigee's, h / r_p^2 (to the
    /// chord's averaging over a sample step, (w dt)^2 / 24 ~ 1e-5 relative), 9.4 times the
    /// mean motion, and the table's step is the rule's at that rate.
    #[test]
    fn an_eccentric_orbits_perigee_sets_the_step() {
        let earth = crate::dynamics::R_EARTH;
        let (rp, ra) = (earth + 200.0, earth + 35_786.0);
        let a = 0.5 * (rp + ra);
        let e = (ra - rp) / (ra + rp);
        let n0 = (MU_EARTH / a.powi(3)).sqrt();
        // Two-body motion from perigee at t = 0.
        let (r0, v0) = crate::dynamics::kepler::Elements {
            a_km: a,
            e,
            i_deg: 0.0,
            raan_deg: 0.0,
            argp_deg: 0.0,
            nu_deg: 0.0,
        }
        .to_state(MU_EARTH)
        .expect("an ellipse");
        let at = |t: f64| crate::dynamics::kepler::propagate(&r0, &v0, MU_EARTH, t).0;
        let times_s: Vec<f64> = (-300..=300).map(|k| k as f64 * 10.0).collect();
        let p = Path {
            epoch: Epoch::from_gregorian(2022, 2, 26, 0, 0, 0, 0, TimeScale::UTC),
            positions: times_s.iter().map(|&t| at(t)).collect(),
            times_s,
        };
        let h = (MU_EARTH * a * (1.0 - e * e)).sqrt();
        let perigee = h / (rp * rp);
        let rate = largest_rate(&p).expect("samples 10 s apart");
        assert!(
            (rate / perigee - 1.0).abs() < 1e-4,
            "{rate} against {perigee}"
        );
        assert!(rate > 9.0 * n0, "the perigee's rate, not the mean motion");
        // 0.9 / (40 (1.556e-3 + 7.29e-5)) = 13.8 s, below even a circular orbit's at the
        // perigee radius (its rate is sqrt(1 + e) = 1.32 times the circular one's).
        let step = step_for_rate(40, rate);
        let want = 0.9 / (40.0 * (perigee + crate::frames::EARTH_ROTATION_RATE_RAD_S));
        assert!((step / want - 1.0).abs() < 1e-4, "{step} against {want}");
        assert!(step < node_step_s(40, rp), "{step}");
    }

    /// Off the path, in a gap and outside the pieces, the whole field is evaluated exactly.
    #[test]
    fn off_the_path_the_whole_field() {
        let (mut p, at) = path(60.0, 3.0 * 3600.0);
        // A gap of 600 s from sample 60 (3600 s) on.
        p.times_s.drain(60..70);
        p.positions.drain(60..70);
        let (full, low) = fields(40);
        let table = FieldAlongPath::new(fields(40).0, low, j2(), &p);
        for (t, r) in [
            (1000.0, at(1000.0) + Vector3::new(0.0, 0.0, 3.5)),
            (3900.0, at(3900.0)),
            (-100.0, at(-100.0)),
            (4.0 * 3600.0, at(4.0 * 3600.0)),
        ] {
            let c = ctx(&p, t, r);
            assert!(table.tabulated_high(&c).is_none(), "t = {t}");
            assert_eq!(table.acceleration(&c), full.acceleration(&c), "t = {t}");
        }
        // 3 h in two pieces (0..=3540 s and 4200..=10800 s), at the step of degree 40 at
        // 400 km (18.68 s: 0.9 / (40 (1.1314e-3 + 7.292e-5)) rad/s).
        let h = node_step_s(40, 6778.0);
        assert!((h - 18.68).abs() < 0.01, "{h}");
        let count = |span: f64| (span / h).floor() as usize + 1;
        assert_eq!(table.nodes(), count(3540.0) + count(6600.0));
        // Within four steps of a piece's ends the stencil would lean to one side: the whole
        // field there; five steps in, the table. The first piece's last node is at
        // (count - 1) h.
        let last = (count(3540.0) - 1) as f64 * h;
        for (t, tabulated) in [
            (0.5 * h, false),
            (3.9 * h, false),
            (4.1 * h, true),
            (last - 3.9 * h, false),
            (last - 4.1 * h, true),
            (4200.0 + 2.0 * h, false),
            (4200.0 + 4.5 * h, true),
        ] {
            let c = ctx(&p, t, at(t));
            assert_eq!(table.tabulated_high(&c).is_some(), tabulated, "t = {t}");
            if !tabulated {
                assert_eq!(table.acceleration(&c), full.acceleration(&c), "t = {t}");
            }
        }
    }

    /// The tabulated Sun and Moon against their series, at 1,000 times over three days of a
    /// path and outside it: within 2e-12 of the distance inside (the series' rounding, see
    /// [`BodyAlongPath`]; measured 7.6e-13 for the Moon), exactly the series outside.
    #[test]
    fn bodies_along_the_path() {
        let (p, _) = path(60.0, 3.0 * 86400.0);
        for body in [ThirdBody::sun(), ThirdBody::moon()] {
            let table = BodyAlongPath::new(body, &p);
            let mut worst: f64 = 0.0;
            for k in 0..1000 {
                let t = k as f64 * 259.3;
                let epoch = crate::time::add_ns(p.epoch, (t * 1e9).round() as i64);
                let exact = body.position(epoch);
                worst = worst.max((table.position(epoch) - exact).norm() / exact.norm());
            }
            assert!(worst < 2e-12, "{}: {worst:e}", body.name());
            let outside = crate::time::add_ns(p.epoch, -86_400_000_000_000);
            assert_eq!(table.position(outside), body.position(outside));
        }
    }

    /// The last position served again only by a table with the same key at the same epoch:
    /// a second table of the same body over the same path (the solid tides') gets it, one
    /// over a shifted path, the other body and the same instant labelled in another scale
    /// get their own interpolation, bit for bit what a fresh table gives.
    #[test]
    fn a_bodys_last_position_serves_only_its_key_and_epoch() {
        let (p, _) = path(60.0, 3.0 * 86400.0);
        let mut shifted = p.clone();
        shifted.times_s.iter_mut().for_each(|t| *t += 1000.0);
        // The Moon's: its interpolation error (2e-14 of 4e5 km) is above f64's resolution, so
        // tables over different nodes differ in their last bits and serving one for another
        // would show.
        let (moon, twin, other) = (
            BodyAlongPath::new(ThirdBody::moon(), &p),
            BodyAlongPath::new(ThirdBody::moon(), &p),
            BodyAlongPath::new(ThirdBody::moon(), &shifted),
        );
        let sun = BodyAlongPath::new(ThirdBody::sun(), &p);
        // A table one day shorter: the same nodes, but past its end the series itself.
        let mut short = p.clone();
        let keep = short.times_s.partition_point(|t| *t <= 2.0 * 86400.0);
        short.times_s.truncate(keep);
        short.positions.truncate(keep);
        let short = BodyAlongPath::new(ThirdBody::moon(), &short);
        assert_eq!(moon.key, twin.key);
        assert_ne!(moon.key, other.key);
        assert_ne!(moon.key, short.key);
        let (mut differ, mut past_short) = (0, 0);
        for k in 0..70 {
            let epoch = crate::time::add_ns(p.epoch, (k as f64 * 3709.3 * 1e9).round() as i64);
            let fresh = moon.interpolate(epoch);
            assert_eq!(moon.position(epoch), fresh);
            assert_eq!(twin.position(epoch), fresh, "the twin, from the cache");
            assert_eq!(
                other.position(epoch),
                other.interpolate(epoch),
                "a shifted path"
            );
            assert_eq!(
                moon.position(epoch),
                fresh,
                "again, after the shifted table"
            );
            assert_eq!(
                short.position(epoch),
                short.interpolate(epoch),
                "a shorter table"
            );
            assert_eq!(sun.position(epoch), sun.interpolate(epoch), "the Sun");
            assert_eq!(moon.position(epoch), fresh, "the Moon kept beside the Sun");
            differ += usize::from(other.interpolate(epoch) != fresh);
            past_short += usize::from(short.interpolate(epoch) != fresh);
            // One label in two scales (TT and TAI, 32.184 s apart): two instants, neither
            // served for the other.
            let (tt, tai) = (
                Epoch::from_duration(epoch.duration, TimeScale::TT),
                Epoch::from_duration(epoch.duration, TimeScale::TAI),
            );
            assert_eq!(moon.position(tt), moon.interpolate(tt), "a TT label");
            assert_eq!(
                moon.position(tai),
                moon.interpolate(tai),
                "the same TAI label"
            );
            assert_ne!(moon.interpolate(tt), moon.interpolate(tai));
        }
        assert!(
            differ > 35,
            "the shifted table differs at {differ} of 70 epochs only"
        );
        assert!(
            past_short > 5,
            "the shorter table differs at {past_short} epochs only"
        );
    }

    /// The weights from prefix and suffix products against the product formula, and
    /// polynomials of degree below N reproduced: at 201 abscissae over the nodes and half a
    /// step beyond, the two agree to 1e-14 relative (each product of 9 factors rounds at
    /// ~1e-15 of it), and sum_k w_k k^j = x^j to 16 ulps of the largest of its terms' sum of
    /// magnitudes (j <= 9: terms up to 9^9 = 4e8 times the weights cancel to x^j).
    #[test]
    fn lagrange_weights_match_the_product_formula() {
        const N: usize = TABLE_POINTS;
        for i in 0..=200 {
            let x = -0.5 + i as f64 * (N as f64) / 200.0;
            let w = uniform_weights::<N>(x);
            for (k, wk) in w.iter().enumerate() {
                let mut direct = 1.0;
                for m in 0..N {
                    if m != k {
                        direct *= (x - m as f64) / (k as f64 - m as f64);
                    }
                }
                assert!(
                    (wk - direct).abs() <= 1e-14 * direct.abs().max(1.0),
                    "x {x} k {k}: {wk} vs {direct}"
                );
            }
            for j in 0..N as i32 {
                let sum: f64 = w
                    .iter()
                    .enumerate()
                    .map(|(k, wk)| wk * (k as f64).powi(j))
                    .sum();
                let exact = x.powi(j);
                let magnitude: f64 = w
                    .iter()
                    .enumerate()
                    .map(|(k, wk)| (wk * (k as f64).powi(j)).abs())
                    .sum();
                assert!(
                    (sum - exact).abs() <= 16.0 * f64::EPSILON * magnitude.max(1.0),
                    "x {x} j {j}: {sum} vs {exact}"
                );
            }
        }
    }
}
