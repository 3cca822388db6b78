//! # kappa: orbit determination and inverse dynamics from curvature
//!
//! kappa takes an ephemeris (CSV, CCSDS OEM, SP3) and asks what hidden acceleration acted on
//! the object, when, how large, in which direction and how sure we are; and, for candidate
//! trajectories, whether a propulsion system can fly them. The method is Garber's (2012):
//! describe a trajectory by its curvature history and invert the Udwadia-Kalaba fundamental
//! equation of constrained motion.
//!
//! ## The method in a page
//!
//! Curvature of a trajectory with velocity `v` and acceleration `a`:
//! `kappa = |v x a| / |v|^3`, signed about the angular momentum for planar motion; torsion
//! `tau = ((v x a) . j) / |v x a|^2` with jerk `j`.
//!
//! The fundamental equation: an unconstrained system `M q'' = F` subject to constraints
//! `A(q, q', t) q'' = b(q, q', t)` moves as
//!
//! ```text
//! q'' = a + M^(-1/2) (A M^(-1/2))^+ (b - A a),    a = M^(-1) F
//! ```
//!
//! and `u = A^+ (b - A a)` (for `M = m I`) is the minimum-norm acceleration that makes the
//! body satisfy the constraints. Forward, the constraints prescribe a curvature history and
//! `u` is the control; inverse, the constraints are the observed curvature and rate and `u`
//! is the hidden perturbation relative to a dynamics model.
//!
//! Thrust feasibility is a second-order cone program ([`feasibility`]):
//!
//! ```text
//! minimise   sum_k |u_e,k| dt_k                       (engine delta-V)
//! subject to A_k (u_e,k + u_s,k + u_t,k) = c_k        (the rows the candidate prescribes)
//!            |u_e,k| <= T / m_k, |e_i . u_e,k| <= F_i / m_k     (engine, per-axis limits)
//!            u_s,k . s_k >= |u_s,k| cos(theta), |u_s,k| <= a_sail,k   (sail cone)
//!            u_t,k . B_k = 0, |u_t,k| <= I L |B_k| / m_k              (tether)
//!            sum_k |u_e,k| dt_k <= dV_budget
//! ```
//!
//! It separates into one small program per sample (the budget's multiplier leaves the
//! per-sample minimisers unchanged), each scaled to O(1) and solved by clarabel.
//!
//! ## Pipeline and modules
//!
//! In the order of the pipeline; each stage imports only the stages above it
//! (`ARCHITECTURE.md`, checked by `tests/architecture.rs`).
//!
//! | rank | stage | module | produces |
//! |---|---|---|---|
//! | 0 | leaves | [`input`], [`numeric`], [`output`], [`time`] | located input errors; Tolerance, SVD, banded solvers, B-splines; atomic outputs; epochs and scales |
//! | 1 | ingest | [`ephemeris`] | [`ephemeris::Ephemeris`] from CSV, OEM, SP3; the writers |
//! | 2 | Earth orientation | [`frames`] | ITRS <-> GCRS rotation, [`ephemeris::Ephemeris::to_inertial`] |
//! | 3 | loading | [`load`] | the objects and arcs of an input, inertial |
//! | 4 | force models | [`dynamics`] | accelerations, partials, local frames, the one propagator |
//! | 5 | smoothing fit | [`fit`] | [`fit::SmoothTrajectory`]: r, v, a, jerk with sigmas |
//! | 6 | curvature | [`curvature`] | kappa, tau, rho, Frenet frame, alpha |
//! | 7 | templates | [`template`] | curve families and profiles fitted to a history |
//! | 8 | fundamental equation | [`fundamental`] | constraint rows and forces, GTE |
//! | 9 | simulation | [`simulate`] | ephemerides with truth |
//! | 10 | forward control | [`control`] | controlled runs: trajectory, control history, drift |
//! | 11 | inverse problem | [`inverse`] | hidden acceleration, manoeuvres, attribution |
//! | 12 | feasibility | [`feasibility`] | verdicts with intervals and margins |
//! | 13 | outputs | [`report`] | provenance, tables, report.json, plots |
//! | 14 | scoring | [`score`] | an analysis' accel.csv and report.json against a simulation's truth |
//! | 15 | errors | [`error`] | the aggregate of every stage's error (for the command layer) |
//! | 16 | commands | [`commands`] | the library side of each subcommand |
//! | 17 | arguments | [`cli`] | the command-line arguments the binary and the Python package share |
//!
//! Units: km, s, kg everywhere inside; frames and time scales are explicit
//! ([`ephemeris::Frame`], [`hifitime::Epoch`]).
//!
//! ## Example
//!
//! ```
//! use kappa::ephemeris::{read_bytes, ReadOptions};
//! use std::path::Path;
//!
//! let csv = "# epoch: 2024-03-01T00:00:00 UTC\n# frame: EME2000\nt,x,y,z\n0,7000,0,0\n10,6999.6,75,0\n";
//! let loaded = read_bytes(Path::new("inline.csv"), csv.as_bytes(), &ReadOptions::default()).unwrap();
//! let e = &loaded.ephemerides[0];
//! assert_eq!(e.len(), 2);
//! assert_eq!(e.step_stats().unwrap().median_s, 10.0);
//! ```

// Input errors carry the path, the offending text and what was expected, so they are large;
// they are built only on the cold path, and boxing every one would only add allocations.
#![allow(clippy::result_large_err)]
// Numerical code indexes arrays as the equations do (V[n][m], C[n][m]); iterator rewrites
// would hide the recursions.
#![allow(clippy::needless_range_loop)]

// Leaves: they import nothing of the crate.
pub mod input;
pub mod numeric;
pub mod output;
pub mod time;

// Stages in pipeline order, each importing only those above it (ARCHITECTURE.md).
pub mod ephemeris;

pub mod frames;

pub mod load;

pub mod dynamics;

pub mod fit;

pub mod curvature;

pub mod template;

pub mod fundamental;

pub mod simulate;

pub mod control;

pub mod inverse;

pub mod feasibility;

pub mod report;

pub mod score;

// The aggregate of every stage's error: imported by no stage, only by the command layer.
pub mod error;

// The library side of the command line: settings in, outputs written, summaries out.
pub mod commands;

pub mod cli;

pub use error::{Error, Result};
