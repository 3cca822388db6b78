//! The per-sample second-order cone program, built sparse for clarabel and scaled to O(1).
//!
//! Without a delta-V budget the screening program separates into one small program per
//! sample with the same optimum; a budget adds one coupling constraint whose multiplier does
//! not change the per-sample minimisers (the objective is the engine delta-V itself), so it
//! is either slack or violated by the separable optimum (see [`super`]). Samples are
//! therefore solved in blocks of independent programs stacked block-diagonally into one
//! clarabel problem, which amortises its set-up; a block that is infeasible is re-solved
//! sample by sample to say which samples are.
//!
//! Variables of one sample, divided by its reference acceleration `a_ref` (the largest of
//! |u_min|, the subsystems' radii and the uncertainty margin), present only for the
//! subsystems the capability has: engine `u_e` (3) and its norm bound `t_e`, sail `u_s` (3),
//! tether `u_t` (3), and for the gauge goal the ratio `s`.
//!
//! Constraints (clarabel form `A x + s = b`, `s` in the cone):
//! - zero cone: `W (u_e + u_s + u_t) = W u_min` (the prescribed rows, reduced to an
//!   orthonormal basis `W` of their row space) and `f . u_t = 0` (tether: perpendicular to
//!   the field);
//! - non-negative: `R_e - margin - t_e >= 0` (gauge: `s R_e - margin - t_e >= 0`), per-axis
//!   `lim_i - margin -+ e_i . u_e >= 0`, `away . u_s >= 0` for a 90-degree sail cone, `s >= 0`;
//! - second-order cones: `(t_e, u_e)`, `((away . u_s) / cos(cone), u_s)`,
//!   `(R_s [- margin], u_s)`, `(R_t [- margin], u_t)` (gauge: radii times `s`).
//!
//! The uncertainty margin `z sigma` shrinks the first subsystem present only (engine, else
//! sail, else tether): (E - z sigma B) + S + T lies inside (E + S + T) - z sigma B, so a
//! solution is feasible for every control within z sigma of the required one.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::Vector3;

use super::capability::Limits;
use super::solver::{ClarabelSettings, ClarabelStatus};

/// The prescribed rows of one sample, reduced: the minimum-norm control `u_min = A^+ c` and
/// an orthonormal basis of the row space (the first `rank` of `basis`).
#[derive(Debug, Clone, PartialEq)]
pub struct Prescribed {
    pub u_min: Vector3<f64>,
    pub basis: [Vector3<f64>; 3],
    pub rank: usize,
}

/// What the program minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Goal {
    /// The engine acceleration |u_e| (delta-V per unit time) within the achievable set.
    MinDeltaV,
    /// The smallest scale s of the achievable set that contains a solution: the ratio of
    /// required to available acceleration.
    Gauge,
}

/// One sample's program data.
#[derive(Debug, Clone)]
pub struct SampleProblem<'a> {
    pub prescribed: &'a Prescribed,
    pub limits: &'a Limits,
    /// The uncertainty margin z sigma, km/s^2 (0 without the uncertainty option).
    pub margin: f64,
}

/// A control that the program found, km/s^2, split by subsystem.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Split {
    pub engine: Vector3<f64>,
    pub sail: Vector3<f64>,
    pub tether: Vector3<f64>,
    /// The gauge s (Goal::Gauge), or the largest ratio of the split (Goal::MinDeltaV);
    /// infinite when the gauge program needed its elastic slack (a direction failure).
    pub ratio: f64,
}

/// The outcome of one block.
#[derive(Debug, Clone, PartialEq)]
pub enum BlockOutcome {
    Solved(Vec<Split>),
    /// Clarabel's certificate of primal infeasibility.
    Infeasible,
    /// Any other status (reduced accuracy, iteration or time limit, numerical error).
    Failed(ClarabelStatus),
}

/// Solver statistics, summed over programs.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct SolverStats {
    /// Clarabel programs solved.
    pub programs: usize,
    /// Interior-point iterations, summed and largest.
    pub iterations: u64,
    pub max_iterations: u32,
    /// Time inside clarabel, s.
    pub solve_time_s: f64,
    /// Blocks re-solved sample by sample after an infeasible or failed block.
    pub fallbacks: usize,
    /// Samples whose minimum-delta-V solve failed but whose gauge program found a control
    /// within the limits, which is then used (feasible, not delta-V-optimal).
    pub gauge_substitutions: usize,
    /// Largest violation of a constraint by a returned solution, in physical units
    /// relative to the sample's reference acceleration.
    pub max_violation_rel: f64,
}

impl SolverStats {
    pub fn add(&mut self, o: &SolverStats) {
        self.programs += o.programs;
        self.iterations += o.iterations;
        self.max_iterations = self.max_iterations.max(o.max_iterations);
        self.solve_time_s += o.solve_time_s;
        self.fallbacks += o.fallbacks;
        self.gauge_substitutions += o.gauge_substitutions;
        self.max_violation_rel = self.max_violation_rel.max(o.max_violation_rel);
    }
}

/// The relative safety factor on every limit inside the program: clarabel meets its
/// constraints to its feasibility tolerance (1e-8 on the O(1) scaled problem), so limits
/// tightened by 1e-6 keep every returned solution strictly inside the true limits.
pub const LIMIT_SAFETY: f64 = 1e-6;
/// A returned solution that violates a true limit by more than this, relative to the
/// sample's reference acceleration, is an inaccurate solution (an error).
pub const CHECK_TOLERANCE: f64 = 1e-6;

/// Weight of the elastic slack in the gauge objective (scaled units, where ratios are
/// O(1)): an exact penalty, so the slack is zero whenever the direction constraints can be
/// met, and a positive slack proves they cannot.
pub const ELASTIC_WEIGHT: f64 = 1e3;
/// An elastic slack above this (scaled units) is a direction failure.
pub const ELASTIC_TOLERANCE: f64 = 1e-6;

/// Which subsystem carries the uncertainty margin.
fn margin_carrier(l: &Limits) -> usize {
    if l.engine.is_some() {
        0
    } else if l.sail.is_some() {
        1
    } else {
        2
    }
}

/// The scale of a sample: everything is divided by it before clarabel sees it.
pub fn reference_acceleration(p: &SampleProblem<'_>) -> f64 {
    let l = p.limits;
    let mut a = p.prescribed.u_min.norm().max(p.margin);
    if let Some(e) = &l.engine {
        a = a.max(e.radius);
    }
    if let Some(s) = &l.sail {
        a = a.max(s.radius);
    }
    if let Some(t) = &l.tether {
        a = a.max(t.radius);
    }
    if a > 0.0 { a } else { 1.0 }
}

/// Variable offsets of one sample.
#[derive(Debug, Clone, Copy)]
struct Layout {
    engine: Option<usize>,
    sail: Option<usize>,
    tether: Option<usize>,
    gauge: Option<usize>,
    /// The gauge goal's elastic slack on the direction constraints (sail cone, tether plane).
    elastic: Option<usize>,
    len: usize,
}

fn layout(l: &Limits, goal: Goal) -> Layout {
    let mut n = 0;
    let mut take = |k: usize| {
        let at = n;
        n += k;
        at
    };
    let engine = l.engine.as_ref().map(|_| take(4));
    let sail = l.sail.as_ref().filter(|s| s.radius > 0.0).map(|_| take(3));
    let tether = l
        .tether
        .as_ref()
        .filter(|t| t.radius > 0.0)
        .map(|_| take(3));
    let gauge = (goal == Goal::Gauge).then(|| take(1));
    let elastic = (goal == Goal::Gauge && (sail.is_some() || tether.is_some())).then(|| take(1));
    Layout {
        engine,
        sail,
        tether,
        gauge,
        elastic,
        len: n,
    }
}

/// Triplets and cones of a block, built row by row.
#[derive(Default)]
struct Builder {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    q: Vec<f64>,
}

impl Builder {
    /// Adds one row `b - a . x`, with `terms` (column, coefficient a).
    fn row(&mut self, terms: &[(usize, f64)], b: f64) {
        let r = self.b.len();
        for &(c, v) in terms {
            if v != 0.0 {
                self.rows.push(r);
                self.cols.push(c);
                self.vals.push(v);
            }
        }
        self.b.push(b);
    }

    /// A row whose slack is `expr = const + sum coef x`: clarabel wants b - A x, so A = -coef.
    fn expr(&mut self, constant: f64, terms: &[(usize, f64)]) {
        let neg: Vec<(usize, f64)> = terms.iter().map(|&(c, v)| (c, -v)).collect();
        self.row(&neg, constant);
    }

    fn cone(&mut self, c: SupportedConeT<f64>) {
        match (self.cones.last_mut(), &c) {
            (Some(SupportedConeT::ZeroConeT(n)), SupportedConeT::ZeroConeT(k))
            | (Some(SupportedConeT::NonnegativeConeT(n)), SupportedConeT::NonnegativeConeT(k)) => {
                *n += k
            }
            _ => self.cones.push(c),
        }
    }

    /// A second-order cone (head, v) with head = h0 + hs s and v = vector of a block of 3
    /// variables starting at `col`.
    fn soc(&mut self, h0: f64, head_terms: &[(usize, f64)], col: usize) {
        self.expr(h0, head_terms);
        for i in 0..3 {
            self.expr(0.0, &[(col + i, 1.0)]);
        }
        self.cone(SupportedConeT::SecondOrderConeT(4));
    }

    /// Appends one sample's program with its variables from `base`; returns the scales of
    /// the engine, sail and tether variables (u_i = scale_i x_i).
    fn sample(&mut self, p: &SampleProblem<'_>, goal: Goal, base: usize, lay: &Layout) -> [f64; 3] {
        let a_ref = reference_acceleration(p);
        let l = p.limits;
        // Each subsystem's variable is its acceleration over its own radius, so that every
        // magnitude limit is 1 and holds to clarabel's tolerance relative to that limit.
        let scales = [
            l.engine.as_ref().map_or(1.0, |e| e.radius),
            l.sail.as_ref().map_or(1.0, |s| s.radius),
            l.tether.as_ref().map_or(1.0, |t| t.radius),
        ];
        let one = 1.0 - LIMIT_SAFETY;
        let carrier = margin_carrier(l);
        let m_of = |k: usize| {
            if k == carrier {
                p.margin / scales[k]
            } else {
                0.0
            }
        };
        let s_col = lay.gauge.map(|g| base + g);
        let e_col = lay.elastic.map(|e| base + e);
        // A limit `level` (in the subsystem's units): constant and gauge terms.
        let bound = |level: f64, k: usize| -> (f64, Vec<(usize, f64)>) {
            match s_col {
                Some(s) => (-m_of(k), vec![(s, level * one)]),
                None => (level * one - m_of(k), vec![]),
            }
        };
        let parts = [(lay.engine, 0), (lay.sail, 1), (lay.tether, 2)];
        // Zero cone: prescribed rows (in units of a_ref) and the tether plane.
        let pr = p.prescribed;
        let mut zeros = 0;
        for w in pr.basis.iter().take(pr.rank) {
            let target = w.dot(&pr.u_min) / a_ref;
            let mut terms = Vec::new();
            for (off, k) in parts {
                if let Some(off) = off {
                    for i in 0..3 {
                        terms.push((base + off + i, w[i] * scales[k] / a_ref));
                    }
                }
            }
            self.row(&terms, target);
            zeros += 1;
        }
        if let (Some(off), Some(t), None) = (lay.tether, &l.tether, e_col) {
            let terms: Vec<(usize, f64)> = (0..3).map(|i| (base + off + i, t.field[i])).collect();
            self.row(&terms, 0.0);
            zeros += 1;
        }
        if zeros > 0 {
            self.cone(SupportedConeT::ZeroConeT(zeros));
        }
        // Non-negative rows.
        let mut nonneg = 0;
        if let (Some(off), Some(e)) = (lay.engine, &l.engine) {
            let (c0, mut terms) = bound(1.0, 0);
            terms.push((base + off + 3, -1.0));
            self.expr(c0, &terms);
            nonneg += 1;
            if let Some((axes, lim)) = &e.axes {
                for (i, &lim_i) in lim.iter().enumerate() {
                    let axis = axes.column(i);
                    for sign in [1.0, -1.0] {
                        let (c0, mut terms) = bound(lim_i / e.radius, 0);
                        for j in 0..3 {
                            terms.push((base + off + j, -sign * axis[j]));
                        }
                        self.expr(c0, &terms);
                        nonneg += 1;
                    }
                }
            }
        }
        let elastic_term: Vec<(usize, f64)> = e_col.map(|e| (e, 1.0)).into_iter().collect();
        if let (Some(off), Some(s)) = (lay.sail, &l.sail)
            && s.cos_cone < 1e-12
        {
            let mut terms: Vec<(usize, f64)> =
                (0..3).map(|i| (base + off + i, s.away[i])).collect();
            terms.extend(&elastic_term);
            self.expr(0.0, &terms);
            nonneg += 1;
        }
        if let (Some(off), Some(t), Some(e)) = (lay.tether, &l.tether, e_col) {
            for sign in [1.0, -1.0] {
                let mut terms: Vec<(usize, f64)> = (0..3)
                    .map(|i| (base + off + i, sign * t.field[i]))
                    .collect();
                terms.push((e, 1.0));
                self.expr(0.0, &terms);
                nonneg += 1;
            }
        }
        for col in [s_col, e_col].into_iter().flatten() {
            self.expr(0.0, &[(col, 1.0)]);
            nonneg += 1;
        }
        if nonneg > 0 {
            self.cone(SupportedConeT::NonnegativeConeT(nonneg));
        }
        // Second-order cones.
        if let Some(off) = lay.engine {
            self.soc(0.0, &[(base + off + 3, 1.0)], base + off);
        }
        if let (Some(off), Some(s)) = (lay.sail, &l.sail) {
            if s.cos_cone >= 1e-12 {
                let mut head: Vec<(usize, f64)> = (0..3)
                    .map(|i| (base + off + i, s.away[i] / s.cos_cone))
                    .collect();
                head.extend(&elastic_term);
                self.soc(0.0, &head, base + off);
            }
            let (c0, terms) = bound(1.0, 1);
            self.soc(c0, &terms, base + off);
        }
        if let Some(off) = lay.tether {
            let (c0, terms) = bound(1.0, 2);
            self.soc(c0, &terms, base + off);
        }
        // Objective.
        match (goal, lay.engine, s_col) {
            (Goal::Gauge, _, Some(s)) => {
                self.q[s] = 1.0;
                if let Some(e) = e_col {
                    self.q[e] = ELASTIC_WEIGHT;
                }
            }
            (Goal::MinDeltaV, Some(off), _) => self.q[base + off + 3] = 1.0,
            _ => {}
        }
        scales
    }
}

/// Solves a block of independent sample programs as one clarabel problem, with `settings`.
/// `accurate` turns on clarabel's iterative refinement of the KKT solves (about 1.5 times
/// the cost; the fast solve is checked in physical units and retried accurately when it
/// fails the check).
pub fn solve_block(
    problems: &[SampleProblem<'_>],
    goal: Goal,
    settings: &ClarabelSettings,
    accurate: bool,
    stats: &mut SolverStats,
) -> BlockOutcome {
    let layouts: Vec<Layout> = problems.iter().map(|p| layout(p.limits, goal)).collect();
    let n: usize = layouts.iter().map(|l| l.len).sum();
    let mut bld = Builder {
        q: vec![0.0; n],
        ..Default::default()
    };
    let mut bases = Vec::with_capacity(problems.len());
    let mut refs = Vec::with_capacity(problems.len());
    let mut base = 0;
    for (p, lay) in problems.iter().zip(&layouts) {
        bases.push(base);
        refs.push(bld.sample(p, goal, base, lay));
        base += lay.len;
    }
    let m = bld.b.len();
    if n == 0 {
        // Nothing to choose: every sample has no subsystem able to act.
        return BlockOutcome::Failed(ClarabelStatus::Unsolved);
    }
    let a = CscMatrix::new_from_triplets(m, n, bld.rows, bld.cols, bld.vals);
    let p = CscMatrix::zeros((n, n));
    let clarabel_settings = settings.to_clarabel(accurate);
    let mut solver = match DefaultSolver::new(&p, &bld.q, &a, &bld.b, &bld.cones, clarabel_settings)
    {
        Ok(s) => s,
        Err(_) => return BlockOutcome::Failed(ClarabelStatus::NumericalError),
    };
    solver.solve();
    let sol = &solver.solution;
    stats.programs += 1;
    stats.iterations += u64::from(sol.iterations);
    stats.max_iterations = stats.max_iterations.max(sol.iterations);
    stats.solve_time_s += sol.solve_time;
    match sol.status {
        SolverStatus::Solved => {}
        SolverStatus::PrimalInfeasible => return BlockOutcome::Infeasible,
        other => return BlockOutcome::Failed(other.into()),
    }
    let splits = problems
        .iter()
        .zip(&layouts)
        .zip(bases.iter().zip(&refs))
        .map(|((p, lay), (&base, &a_ref))| {
            let v3 = |off: Option<usize>, k: usize| {
                off.map_or(Vector3::zeros(), |o| {
                    Vector3::new(sol.x[base + o], sol.x[base + o + 1], sol.x[base + o + 2])
                        * a_ref[k]
                })
            };
            let mut split = Split {
                engine: v3(lay.engine, 0),
                sail: v3(lay.sail, 1),
                tether: v3(lay.tether, 2),
                ratio: 0.0,
            };
            split.ratio = match (lay.gauge, lay.elastic) {
                (Some(_), Some(e)) if sol.x[base + e] > ELASTIC_TOLERANCE => f64::INFINITY,
                (Some(g), _) => sol.x[base + g],
                (None, _) => split_ratio(&split, p),
            };
            split
        })
        .collect();
    BlockOutcome::Solved(splits)
}

/// The largest ratio of used to available acceleration of a split (the margin counted on
/// its carrier); infinite when a part lies outside its direction constraint.
pub fn split_ratio(s: &Split, p: &SampleProblem<'_>) -> f64 {
    let l = p.limits;
    let carrier = margin_carrier(l);
    let m_of = |k: usize| if k == carrier { p.margin } else { 0.0 };
    let ratio = |x: f64, lim: f64| {
        if x <= 0.0 {
            0.0
        } else if lim > 0.0 {
            x / lim
        } else {
            f64::INFINITY
        }
    };
    let mut worst: f64 = 0.0;
    if let Some(e) = &l.engine {
        worst = worst.max(ratio(s.engine.norm() + m_of(0), e.radius));
        if let Some((axes, lim)) = &e.axes {
            for (i, &lim_i) in lim.iter().enumerate() {
                let along = axes.column(i).dot(&s.engine).abs();
                worst = worst.max(ratio(along + m_of(0), lim_i));
            }
        }
    }
    if let Some(sl) = &l.sail {
        worst = worst.max(ratio(s.sail.norm() + m_of(1), sl.radius));
    }
    if let Some(t) = &l.tether {
        worst = worst.max(ratio(s.tether.norm() + m_of(2), t.radius));
    }
    worst
}

/// The largest violation, relative to the sample's reference acceleration, of a split
/// against the true constraints of its sample (prescribed rows, pointing cone, tether
/// plane; magnitude limits are measured by the ratio instead).
pub fn violation(s: &Split, p: &SampleProblem<'_>) -> f64 {
    let a_ref = reference_acceleration(p);
    let total = s.engine + s.sail + s.tether;
    let pr = p.prescribed;
    let mut worst: f64 = 0.0;
    for w in pr.basis.iter().take(pr.rank) {
        worst = worst.max((w.dot(&total) - w.dot(&pr.u_min)).abs());
    }
    if let Some(sl) = &p.limits.sail {
        worst = worst.max(sl.cos_cone * s.sail.norm() - sl.away.dot(&s.sail));
    }
    if let Some(t) = &p.limits.tether {
        worst = worst.max(t.field.dot(&s.tether).abs());
    }
    worst / a_ref
}
