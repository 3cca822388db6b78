//! The crate's error type: one variant per stage, each wrapping that stage's enum.
//!
//! Each stage's own error enum lives in the stage; this module only gathers them. No
//! library module imports it. Input errors carry what a person needs to fix the file
//! ([`crate::input::InputError`]). "Infeasible" and "no manoeuvre found" are results, not
//! errors.

/// Top-level error of the library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading an input's bytes (a scenario, a capability, an EOP table).
    #[error(transparent)]
    Read(#[from] crate::input::ReadError),
    /// Loading an input for a stage: reading, selecting, rotating, splitting into arcs.
    #[error(transparent)]
    Load(#[from] crate::load::LoadError),
    /// Reading or validating an ephemeris.
    #[error(transparent)]
    Ingest(#[from] crate::ephemeris::IngestError),
    /// A force-model list (`--model`, a scenario's `known`).
    #[error(transparent)]
    Model(#[from] crate::dynamics::ModelSpecError),
    /// Keplerian elements that give no state.
    #[error(transparent)]
    Elements(#[from] crate::dynamics::kepler::ElementsError),
    /// The fundamental-equation solver.
    #[error(transparent)]
    Fundamental(#[from] crate::fundamental::FundamentalError),
    /// The Generalized Transfer Equation.
    #[error(transparent)]
    Gte(#[from] crate::fundamental::gte::GteError),
    /// Earth orientation data and frame transformations.
    #[error(transparent)]
    Frame(#[from] crate::frames::FrameError),
    /// Writing outputs.
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    /// Simulation (scenario or integration).
    #[error(transparent)]
    Simulate(#[from] crate::simulate::SimulateError),
    /// Forward control (its scenario tables, its phases, its run).
    #[error(transparent)]
    Control(#[from] crate::control::ControlError),
    /// The smoothing fit.
    #[error(transparent)]
    Fit(#[from] crate::fit::FitError),
    /// Hidden-acceleration recovery, manoeuvre detection, attribution.
    #[error(transparent)]
    Inverse(#[from] crate::inverse::InverseError),
    /// Curvature templates: reading, fitting, using.
    #[error(transparent)]
    Template(#[from] crate::template::TemplateError),
    /// Thrust-feasibility screening (never an "infeasible" verdict, which is a result).
    #[error(transparent)]
    Feasibility(#[from] crate::feasibility::FeasibilityError),
    /// Scoring an estimate against the truth (never "outside the limits", which is a result).
    #[error(transparent)]
    Score(#[from] crate::score::ScoreError),
}

/// Result alias of the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// The located input error (file, line, column, the offending text, what was expected)
    /// that this error carries, if any.
    pub fn input(&self) -> Option<&crate::input::InputError> {
        use crate::frames::FrameError;
        use crate::input::ReadError;
        use crate::load::LoadError;
        match self {
            Error::Read(ReadError::Input(e)) => Some(e),
            Error::Ingest(e) | Error::Load(LoadError::Ingest(e)) => e.input(),
            Error::Frame(FrameError::Eop(e))
            | Error::Load(LoadError::Frame(FrameError::Eop(e))) => e.input(),
            Error::Simulate(crate::simulate::SimulateError::Scenario(e))
            | Error::Control(crate::control::ControlError::Scenario(e))
            | Error::Score(crate::score::ScoreError::Input(e))
            | Error::Template(crate::template::TemplateError::Input(e)) => Some(e),
            _ => None,
        }
    }
}
