//! Forward control: a scenario's constraints flown with the fundamental equation of
//! constrained motion -> [`Controlled`].
//!
//! At every integrator evaluation the constraint rows of the state give the minimum-norm
//! control u = A^+ (b - A a) (the pure algebra is [`crate::fundamental`]), a the natural
//! dynamics, and the body moves under a + u. The control law is a force model, so the run is
//! integrated by the simulator's event-locating driver ([`crate::simulate::integrate`]) with
//! the scenario's [`crate::dynamics::IntegratorSettings`]; force models are shared
//! (`Arc<dyn ForceModel>`), so the law and the history own copies of the natural dynamics
//! without re-reading anything.
//!
//! The stage, by idea:
//!
//! - `scenario`: the `[[constraint]]` and `[[phase]]` tables of a scenario, read with
//!   located errors, and their domains -> [`ControlScenario`];
//! - `law`: the constraint rows of a state and the control law -> [`ConstraintControl`];
//! - `phases`: the phases' ends resolved on the controlled trajectory (events), and a Moon
//!   phased to a phase's start;
//! - `run`: the controlled run and what it left (drift, phases as run, notes);
//! - [`write`]: the control history table;
//! - [`formation`]: a `[formation]` of bodies on rings, flown as one stacked system.

pub mod formation;
pub(crate) mod law;
pub(crate) mod phases;
pub(crate) mod run;
pub(crate) mod scenario;
pub(crate) mod write;

pub use law::ConstraintControl;
pub use phases::{PHASING_TOL_S, PhaseRun};
pub use run::{Controlled, Drift, TetherShortfall, run_controlled};
pub use scenario::{
    About, Actuator, ConstraintSpec, ControlScenario, Event, Phase, PlaneRef, TemplateAxis,
};
pub use write::write_control;

use crate::input::InputError;
use crate::simulate::SimulateError;

/// Errors of the control stage.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// The scenario's control tables are invalid, or its phases cannot be resolved.
    #[error(transparent)]
    Scenario(Box<InputError>),
    /// The simulation underneath: the scenario's own tables, or the integration.
    #[error(transparent)]
    Simulate(#[from] SimulateError),
    /// A formation's stacked solve failed at a state.
    #[error("{}: the formation at t = {t_s} s: {what}", path.display())]
    Formation {
        path: std::path::PathBuf,
        t_s: f64,
        what: String,
    },
}

impl From<InputError> for ControlError {
    fn from(e: InputError) -> Self {
        ControlError::Scenario(Box::new(e))
    }
}
