//! The library side of each `kappa` subcommand: a validated settings value in, the outputs
//! written (completely or not at all), a summary out. The binary parses arguments into these
//! settings, calls one `run`, prints the summary and maps the result to an exit code; the
//! same calls serve any other front end.
//!
//! Every `run` checks its outputs before any work ([`guard_outputs`]) and returns what the
//! user should know ([`Messages`]) instead of printing it: the library never prints.

use std::path::{Path, PathBuf};

use crate::output::{self, OutputError};

pub mod analyze;
pub mod control;
pub mod convert;
pub mod curvature;
pub mod fit;
pub mod gte;
pub mod inspect;
pub mod score;
pub mod screen;
pub mod simulate;
pub mod template;

/// What a command tells its user besides its result: warnings (the reader's repairs, a
/// missing EOP table, a skipped arc) and notes (what was done to the data).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Messages {
    pub warnings: Vec<String>,
    pub notes: Vec<String>,
}

impl Messages {
    /// Appends another set.
    pub fn extend(&mut self, other: Messages) {
        self.warnings.extend(other.warnings);
        self.notes.extend(other.notes);
    }
}

/// Checks a run's outputs before any work: none is an input, a folder or without its
/// folder, and no two reach one destination. Returns whether one of them is standard
/// output (`-`), where the caller then must not print its summary.
pub fn guard_outputs(outputs: &[&Path], inputs: &[PathBuf]) -> Result<bool, OutputError> {
    for o in outputs {
        output::guard_inputs(o, inputs)?;
    }
    output::check_distinct(outputs)?;
    Ok(outputs.iter().any(|o| output::is_std_stream(o)))
}
