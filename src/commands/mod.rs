//! The library side of each `kappa` subcommand: a validated settings value in, the outputs
//! written (completely or not at all), a summary out. The binary parses arguments into these
//! settings, calls one `run`, prints the summary and maps the result to an exit code; the
//! same calls serve any other front end.
//!
//! Every `run` checks its outputs before any work ([`guard_outputs`]) and returns what the
//! user should know ([`Messages`]) instead of printing it: the library never prints.

use std::path::{Path, PathBuf};

use crate::dynamics::{GravityField, ModelChoice};
use crate::ephemeris::{Ephemeris, IngestError};
use crate::output::{self, OutputError};

pub mod analyze;
pub mod batch;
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

/// Reads the gravity-field file of `--gravity` (GMAT `.cof` or ICGEM `.gfc`); `None`: the
/// built-in fields (the typed-in EGM2008 to degree 8, the built-in JGM-3 to 70).
pub fn read_gravity(path: Option<&Path>) -> Result<Option<GravityField>, IngestError> {
    path.map(GravityField::read).transpose()
}

/// What the console says of a model choice: a note with the model and why, and a warning
/// when the file declares a gravity file other than the one in use.
pub fn choice_messages(
    choice: &ModelChoice,
    arc: &Ephemeris,
    field: Option<&GravityField>,
) -> Messages {
    let mut m = Messages::default();
    m.notes
        .push(format!("{}: {}", arc.object, choice.describe()));
    // Without --gravity, j2, zonal:N and field:2..8 are the typed-in EGM2008 even when the
    // file was made with JGM3.cof itself: any declared file then differs.
    if let Some(declared) = arc.declared_gravity_sha256()
        && field.and_then(GravityField::sha256) != Some(declared)
    {
        let used = match field {
            Some(f) => format!(
                "{} ({}, sha256 {})",
                f.name(),
                f.source().display(),
                f.sha256().unwrap_or("none")
            ),
            None => "the built-in fields".to_string(),
        };
        m.warnings.push(format!(
            "{} was made with the gravity file of sha256 {declared}, and this run uses {used}: pass that file with --gravity",
            arc.object
        ));
    }
    m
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
