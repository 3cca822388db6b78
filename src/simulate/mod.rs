//! Simulation: integrate a scenario's dynamics with DOP853, stopping exactly at
//! discontinuities, and write an ephemeris (optionally noisy) with the truth of its hidden
//! acceleration.
//!
//! A scenario (TOML) names the epoch and time scale, the frame, the initial state (Cartesian
//! or Keplerian), the span and output step, the force models that count as "known" and the
//! hidden forces. The truth at each output time is the sum of the hidden forces evaluated on
//! the noise-free state.
//!
//! ```toml
//! name = "leo-thrust"
//! epoch = "2024-03-01T00:00:00 UTC"
//! frame = "EME2000"
//! span_s = 21600.0
//! step_s = 10.0
//! mass_kg = 500.0
//! known = "zonal:6"                 # two-body is always included
//!
//! [initial.keplerian]                # or [initial.cartesian] position_km, velocity_km_s
//! a_km = 7078.1363
//! e = 0.001
//! i_deg = 98.2
//! raan_deg = 30.0
//! argp_deg = 0.0
//! nu_deg = 0.0
//!
//! [[hidden]]
//! type = "thrust"
//! arcs = [{ start_s = 3600.0, stop_s = 14400.0, thrust_n = 0.1, isp_s = 1500.0, frame = "rtn", direction = [0.0, 1.0, 0.0] }]
//! ```
//!
//! Hidden force types: `thrust` (arcs), `srp` (cr, area_to_mass_m2_kg, shadow =
//! conical|cylindrical|none), `drag` (cd, area_to_mass_m2_kg), `constant-accel` (frame,
//! accel_km_s2, optional start_s, stop_s), `gravity` (spec, e.g. `"sun,moon"`: models that
//! are real but not "known").
//!
//! Worlds (`world`): `earth` (default), `cr3bp` (the Earth-Moon rotating barycentric frame;
//! `[cr3bp] mu` sets the mass parameter; `[initial.normalised]` takes normalised units) and
//! `hill` (`[hill]`: `target_a_km`, `linear`, and for the exact dynamics `j2`, `srp` =
//! {area_m2, cr, shadow}, `perturbations` = differential|absolute, `target_ra_deg`; see
//! [`crate::dynamics::special::HillPerturbations`]). A Hill scenario may hold a
//! `[formation]` instead of `[initial]`: `kappa control` flies it
//! ([`crate::control::formation`]); `simulate` refuses it.

//! The stage is split by idea: `scenario` (the schema and its parsing into [`Prepared`]),
//! `validate` (the domain of every number), `driver` (the event-locating integration
//! driver), this module (the plain simulation: [`run`], noise, [`observed`]) and [`write`]
//! (the tables), `truth` (the true burns, and the truth file read back). Forward control, which flies a scenario's constraints on this driver, is the
//! next stage, `control`.

use std::path::Path;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use crate::dynamics::ForceModel;
use crate::dynamics::propagate::IntegrationError;
use crate::ephemeris::{Ephemeris, Format, Frame, Source};
use crate::input::{InputError, InputErrorKind};

pub(crate) mod driver;
pub(crate) mod scenario;
pub(crate) mod truth;
mod validate;
pub(crate) mod write;

pub use driver::{State7, State9, Trajectory, integrate, integrate_from};
pub use scenario::{
    Hidden, HillTarget, Initial, IntegratorSettings, MoonSpec, Prepared, Scenario, World,
    moon_dynamics,
};
pub use truth::{Truth, TruthBurn, TruthSample, burns, read_truth};
pub use validate::MAX_OUTPUT_SAMPLES;
pub use write::{table_header, write_truth};

/// Errors of the simulation stage.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    /// The scenario file is unreadable or invalid.
    #[error(transparent)]
    Scenario(Box<InputError>),
    /// The integrator failed.
    #[error("integration failed at t = {t_s} s: {source}")]
    Integration {
        t_s: f64,
        #[source]
        source: IntegrationError,
    },
    /// The switching functions changed sign too often between two output times.
    #[error(
        "integration failed at t = {t_s} s: more than {limit} switching events (shadow entries and exits) before t = {target_s} s: the switching functions chatter"
    )]
    Chatter {
        t_s: f64,
        target_s: f64,
        limit: usize,
    },
    /// A setting outside its domain.
    #[error("{quantity} is {value}; expected {expected}")]
    Setting {
        quantity: &'static str,
        value: f64,
        expected: &'static str,
    },
}

impl From<InputError> for SimulateError {
    fn from(e: InputError) -> Self {
        SimulateError::Scenario(Box::new(e))
    }
}

/// The header comment that records a run's integrator: the method, the tolerances, and
/// every other setting that is not its default (the defaults are the tool version's, whose
/// name heads the file), then what the run spent.
pub fn integrator_comment<const N: usize>(
    settings: &IntegratorSettings,
    traj: &Trajectory<N>,
) -> String {
    let d = IntegratorSettings::default();
    let mut extra = String::new();
    if let Some(h0) = settings.initial_step_s {
        extra.push_str(&format!(" initial_step_s {h0}"));
    }
    if settings.max_step_s != d.max_step_s {
        extra.push_str(&format!(" max_step_s {}", settings.max_step_s));
    }
    if settings.max_steps != d.max_steps {
        extra.push_str(&format!(" max_steps {}", settings.max_steps));
    }
    format!(
        "integrator {} rtol {:e} atol {:e}{extra}, {} steps, {} evaluations, {} stops at discontinuities",
        settings.method.name(),
        settings.rtol,
        settings.atol,
        traj.steps,
        traj.evaluations,
        traj.stops
    )
}

/// Output of a simulation.
pub struct Simulated {
    /// The (possibly noisy) ephemeris.
    pub ephemeris: Ephemeris,
    /// Noise-free states.
    pub truth_states: Vec<State7>,
    /// Hidden acceleration at each output time, km/s^2.
    pub hidden_accel: Vec<Vector3<f64>>,
    /// The true burns over the output span (see [`burns`]).
    pub burns: Vec<TruthBurn>,
    pub trajectory: Trajectory,
}

impl Simulated {
    /// The mean |hidden acceleration| over the output times in [start_s, stop_s), km/s^2
    /// (the truth of a burn's mean acceleration); NaN-free: 0 when no output falls inside.
    pub fn mean_hidden_norm(&self, start_s: f64, stop_s: f64) -> f64 {
        let inside: Vec<f64> = self
            .trajectory
            .t_s
            .iter()
            .zip(&self.hidden_accel)
            .filter(|(t, _)| **t >= start_s && **t < stop_s)
            .map(|(_, a)| a.norm())
            .collect();
        if inside.is_empty() {
            0.0
        } else {
            inside.iter().sum::<f64>() / inside.len() as f64
        }
    }

    /// The total acceleration, known plus hidden forces, on the noise-free states at the
    /// output times (km/s^2): the truth against which fitted accelerations are measured.
    pub fn total_acceleration(&self, p: &Prepared) -> Vec<Vector3<f64>> {
        let rhs = driver::Rhs {
            models: &[&p.known, &p.hidden],
            epoch: p.epoch,
        };
        self.trajectory
            .t_s
            .iter()
            .zip(&self.truth_states)
            .map(|(&t, y)| {
                let ctx = rhs.context(t, y);
                p.known.acceleration(&ctx)
                    + p.hidden.acceleration(&ctx)
                    + p.moon.map_or(Vector3::zeros(), |m| m.acceleration(&ctx))
            })
            .collect()
    }
}

/// Noise to add to the output.
#[derive(Debug, Clone, Copy, Default)]
pub struct Noise {
    /// 1-sigma on each position coordinate, km.
    pub sigma_km: f64,
    /// 1-sigma on each velocity coordinate, km/s (only with `velocities`).
    pub sigma_km_s: f64,
    pub seed: u64,
    /// Write velocities even when noisy.
    pub velocities: bool,
}

impl Noise {
    /// Refuses a sigma that is negative or not finite.
    pub fn check(&self) -> Result<(), SimulateError> {
        for (quantity, value) in [
            ("position noise sigma (km)", self.sigma_km),
            ("velocity noise sigma (km/s)", self.sigma_km_s),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SimulateError::Setting {
                    quantity,
                    value,
                    expected: "a finite sigma >= 0",
                });
            }
        }
        Ok(())
    }
}

/// An observed copy of a trajectory: Gaussian noise of 1-sigma `sigma_km` on each position
/// coordinate (ChaCha8 from `seed`), velocities dropped (they would not be observed with the
/// same precision), and a comment saying so. `sigma_km = 0` returns the trajectory unchanged.
pub fn observed(e: &Ephemeris, sigma_km: f64, seed: u64) -> Result<Ephemeris, SimulateError> {
    if sigma_km == 0.0 {
        return Ok(e.clone());
    }
    let noise = Normal::new(0.0, sigma_km).map_err(|err| {
        SimulateError::Scenario(Box::new(InputError::new(
            InputErrorKind::Malformed,
            "--noise-km",
            0,
            None,
            sigma_km.to_string(),
            format!("a noise 1-sigma >= 0 km ({err})"),
        )))
    })?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = e.clone();
    for r in &mut out.positions {
        *r += Vector3::new(
            noise.sample(&mut rng),
            noise.sample(&mut rng),
            noise.sample(&mut rng),
        );
    }
    out.velocities = None;
    out.comments.push(format!(
        "noise sigma_km {sigma_km} sigma_km_s 0 seed {seed}"
    ));
    Ok(out)
}

/// Runs a prepared scenario.
pub fn run(p: &Prepared, noise: &Noise, source: &Path) -> Result<Simulated, SimulateError> {
    let s = &p.scenario;
    if !s.constraint.is_empty()
        || !s.phase.is_empty()
        || s.actuator.is_some()
        || s.formation.is_some()
    {
        return Err(SimulateError::Scenario(Box::new(InputError::new(
            InputErrorKind::Unsupported,
            source,
            0,
            None,
            "[[constraint]], [[phase]], [actuator] or [formation]",
            "a scenario without constraints for `kappa simulate` (run constrained scenarios with `kappa control`)",
        ))));
    }
    let n = (s.span_s / s.step_s).floor() as usize + 1;
    let outputs: Vec<f64> = (0..n).map(|k| k as f64 * s.step_s).collect();
    let y0: State7 = [p.r0.x, p.r0.y, p.r0.z, p.v0.x, p.v0.y, p.v0.z, s.mass_kg];
    let moon = moon_dynamics(p.moon);
    let traj = integrate(
        &[&p.known, &p.hidden, &moon],
        p.epoch,
        y0,
        &outputs,
        &s.integrator,
    )?;
    let rhs = driver::Rhs {
        models: &[&p.hidden],
        epoch: p.epoch,
    };
    let hidden_accel: Vec<Vector3<f64>> = traj
        .t_s
        .iter()
        .zip(&traj.states)
        .map(|(&t, y)| p.hidden.acceleration(&rhs.context(t, y)))
        .collect();
    let (frame, center) = p.frame_and_center();
    let mut e = Ephemeris::new(
        s.name.clone(),
        Frame::from_name(frame),
        center,
        p.epoch,
        Source {
            path: source.to_path_buf(),
            format: Format::Csv,
            segment: 0,
            time_column: None,
        },
    );
    e.native_time = true;
    let noisy = noise.sigma_km > 0.0 || noise.sigma_km_s > 0.0;
    let with_vel = !noisy || noise.velocities;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(noise.seed);
    // Noise::check refused non-finite and negative sigmas.
    noise.check()?;
    let pos_noise = Normal::new(0.0, noise.sigma_km).expect("a checked sigma");
    let vel_noise = Normal::new(0.0, noise.sigma_km_s).expect("a checked sigma");
    for (&t, y) in traj.t_s.iter().zip(&traj.states) {
        let mut r = Vector3::new(y[0], y[1], y[2]);
        let mut v = Vector3::new(y[3], y[4], y[5]);
        if noise.sigma_km > 0.0 {
            r += Vector3::new(
                pos_noise.sample(&mut rng),
                pos_noise.sample(&mut rng),
                pos_noise.sample(&mut rng),
            );
        }
        if with_vel && noise.sigma_km_s > 0.0 {
            v += Vector3::new(
                vel_noise.sample(&mut rng),
                vel_noise.sample(&mut rng),
                vel_noise.sample(&mut rng),
            );
        }
        e.push((t * 1e9).round() as i64, r, with_vel.then_some(v), None, 0);
    }
    e.comments = vec![
        format!("scenario {}", s.name),
        if s.declare_known {
            format!("known {}", p.known.name())
        } else {
            format!("known-undeclared {}", p.known.name())
        },
        format!(
            "hidden {}",
            if p.hidden.models.is_empty() {
                "none".to_string()
            } else {
                p.hidden.name()
            }
        ),
        format!(
            "noise sigma_km {} sigma_km_s {} seed {}",
            noise.sigma_km, noise.sigma_km_s, noise.seed
        ),
        integrator_comment(&s.integrator, &traj),
    ];
    Ok(Simulated {
        ephemeris: e,
        truth_states: traj.states.clone(),
        hidden_accel,
        burns: burns(p, outputs.last().copied().unwrap_or(0.0)),
        trajectory: traj,
    })
}

/// A shipped scenario (`fixtures/scenarios/NAME.toml`) run with position noise `sigma_km`
/// at `seed`: the unit tests' simulated arcs.
#[cfg(test)]
pub(crate) fn fixture_run(name: &str, sigma_km: f64, seed: u64) -> Simulated {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("fixtures/scenarios/{name}.toml"));
    let scenario = Scenario::read(&path).unwrap();
    let noise = Noise {
        sigma_km,
        seed,
        ..Default::default()
    };
    run(&scenario, &noise, &path).unwrap()
}
