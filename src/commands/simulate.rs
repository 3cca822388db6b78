//! `kappa simulate`: a scenario integrated to an ephemeris (optionally noisy) and the truth
//! of its hidden acceleration, written together or not at all.

use std::fmt;
use std::path::PathBuf;

use super::guard_outputs;
use crate::ephemeris;
use crate::error::Error;
use crate::output::{self, Filler};
use crate::simulate::{self as sim, Noise};

/// Settings of `simulate`.
#[derive(Debug, Clone)]
pub struct Settings {
    pub scenario: PathBuf,
    /// The ephemeris (kappa CSV).
    pub out: PathBuf,
    /// The truth file `t,ax,ay,az` with the true burns (`simulate::write_truth`), if wanted.
    pub truth: Option<PathBuf>,
    /// Noise on the written states (none by default).
    pub noise: Noise,
    /// A gravity-field file for the scenario's `j2`, `zonal:N`, `field:N` (N up to its
    /// degree), recorded in the outputs' comments (`gravity-file sha256 ...`). Default none:
    /// the built-in fields.
    pub gravity: Option<PathBuf>,
}

/// What `simulate` did.
#[derive(Debug, Clone)]
pub struct Simulated {
    pub out: PathBuf,
    pub truth: Option<PathBuf>,
    pub samples: usize,
    pub steps: usize,
    pub stops: usize,
    pub to_stdout: bool,
}

impl fmt::Display for Simulated {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "wrote {} ({} samples{}); {} integrator steps, {} stops at discontinuities",
            self.out.display(),
            self.samples,
            self.truth
                .as_ref()
                .map(|t| format!(", truth {}", t.display()))
                .unwrap_or_default(),
            self.steps,
            self.stops
        )
    }
}

/// Validates the noise, reads the scenario, integrates it and writes the outputs.
pub fn run(s: &Settings) -> Result<Simulated, Error> {
    s.noise.check()?;
    let mut outputs = vec![s.out.as_path()];
    outputs.extend(s.truth.as_deref());
    let mut inputs = vec![s.scenario.clone()];
    inputs.extend(s.gravity.clone());
    let to_stdout = guard_outputs(&outputs, &inputs)?;
    let field = super::read_gravity(s.gravity.as_deref())?;
    let prepared = sim::Scenario::read_with(&s.scenario, field.as_ref())?;
    let mut run = sim::run(&prepared, &s.noise, &s.scenario)?;
    if let Some(f) = &field {
        // Read back by `Ephemeris::declared_gravity_sha256`: `auto` warns when an analysis
        // uses another field than the one the file was made with.
        run.ephemeris.comments.push(format!(
            "gravity-file sha256 {} {} ({})",
            f.sha256().unwrap_or("none"),
            f.name(),
            f.source().display()
        ));
    }
    let out = s.out.clone();
    let eph = std::slice::from_ref(&run.ephemeris);
    let mut files: Vec<(PathBuf, Filler<'_>)> = vec![(
        out.clone(),
        Box::new(|f| ephemeris::csv::write(f, eph, &out)),
    )];
    if let Some(t) = &s.truth {
        let r = &run;
        files.push((t.clone(), Box::new(move |f| sim::write_truth(f, r, t))));
    }
    output::write_atomic_all(files)?;
    Ok(Simulated {
        out: s.out.clone(),
        truth: s.truth.clone(),
        samples: run.ephemeris.len(),
        steps: run.trajectory.steps,
        stops: run.trajectory.stops,
        to_stdout,
    })
}
