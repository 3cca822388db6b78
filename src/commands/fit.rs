//! `kappa fit`: the smoothing fit of each arc of an input, and the fitting of an input that
//! `curvature` and `template` share.

use std::fmt;
use std::path::PathBuf;

use super::{Messages, guard_outputs};
use crate::dynamics::{self, Dynamics};
use crate::ephemeris::GapFactor;
use crate::error::Error;
use crate::fit::{self, FitSettings, SmoothTrajectory};
use crate::load::{self, LoadOptions};

/// An input to fit: where, how to read it, and how to fit it.
#[derive(Debug, Clone)]
pub struct FitInput {
    pub input: PathBuf,
    /// How to read, which object; Earth-fixed input goes to the GCRF when `load.to_inertial`
    /// or a model is given (the reference orbit's dynamics are inertial).
    pub load: LoadOptions,
    /// Gaps that split the arcs. Default 10 median steps.
    pub gap_factor: GapFactor,
    /// Known dynamics for the reference-orbit mode (`--model` syntax), or the generic fit.
    pub model: Option<String>,
    pub fit: FitSettings,
}

impl FitInput {
    /// `input`, read and fitted with the defaults (generic mode).
    pub fn new(input: PathBuf) -> FitInput {
        FitInput {
            input,
            load: LoadOptions::default(),
            gap_factor: GapFactor::DEFAULT,
            model: None,
            fit: FitSettings::default(),
        }
    }
}

/// The fits of an input's arcs.
#[derive(Debug, Clone)]
pub struct Fitted {
    pub fits: Vec<SmoothTrajectory>,
    /// Hex sha256 of the input's bytes.
    pub sha256: String,
    pub messages: Messages,
    /// The integrator of the reference orbits (with a model), for the table's header.
    pub integrator: Option<dynamics::IntegratorSettings>,
}

/// Reads the input, splits it into arcs and fits each: about an orbit of the model when one
/// is given (in segments of at most 6 h), else generically.
pub fn fit_input(s: &FitInput) -> Result<Fitted, Error> {
    let known = match &s.model {
        Some(spec) => Some(Dynamics::new(dynamics::parse_gravity_models(spec)?)),
        None => None,
    };
    let options = LoadOptions {
        to_inertial: s.load.to_inertial || known.is_some(),
        ..s.load.clone()
    };
    let loaded = load::arcs(&s.input, &options, s.gap_factor, fit::MIN_SAMPLES)?;
    let mut messages = Messages {
        warnings: loaded.warnings,
        notes: loaded.notes,
    };
    let mut fits = Vec::new();
    let reference = fit::reference::ReferenceSettings::default();
    for arc in &loaded.ephemerides {
        match &known {
            Some(models) => fits.extend(fit::reference::fit_segments(
                arc, models, &s.fit, &reference,
            )?),
            None => fits.push(fit::fit_generic(arc, &s.fit)?),
        }
    }
    for f in &fits {
        if let Some(r) = &f.reference {
            messages.notes.push(format!(
                "reference orbit {}: model {}, {} Gauss-Newton iterations, RMS position residual {:.3e} km, integrator {}",
                f.object, r.model, r.iterations, r.rms_residual_km, reference.integrator
            ));
        }
        messages.notes.push(format!(
            "fit {}: noise {:.3e} km ({}), residual {:.3e} km, log10 lambda {:.2} ({}), dof {:.1}, {} outliers",
            f.object,
            f.noise.sigma_km,
            f.noise.method,
            f.noise.residual_sigma_km,
            f.log10_lambda,
            f.lambda_choice,
            f.effective_dof,
            f.outliers.len()
        ));
    }
    Ok(Fitted {
        fits,
        sha256: loaded.sha256,
        messages,
        integrator: known.is_some().then_some(reference.integrator),
    })
}

/// Settings of `fit`.
#[derive(Debug, Clone)]
pub struct Settings {
    pub input: FitInput,
    /// The table (CSV).
    pub out: PathBuf,
}

/// What `fit` did.
#[derive(Debug, Clone)]
pub struct FitRun {
    pub out: PathBuf,
    pub arcs: usize,
    pub to_stdout: bool,
    pub messages: Messages,
}

impl fmt::Display for FitRun {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "wrote {}", self.out.display())
    }
}

/// Fits the input and writes the table.
pub fn run(s: &Settings) -> Result<FitRun, Error> {
    let to_stdout = guard_outputs(&[&s.out], std::slice::from_ref(&s.input.input))?;
    let fitted = fit_input(&s.input)?;
    let out = &s.out;
    crate::output::write_atomic(out, |f| {
        crate::report::tables::write_fit(f, &fitted.fits, fitted.integrator.as_ref(), out)
    })?;
    Ok(FitRun {
        out: s.out.clone(),
        arcs: fitted.fits.len(),
        to_stdout,
        messages: fitted.messages,
    })
}
