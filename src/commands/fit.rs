//! `kappa fit`: the smoothing fit of each arc of an input, and the fitting of an input that
//! `curvature` and `template` share.

use std::fmt;
use std::path::PathBuf;

use super::{Messages, guard_outputs};
use crate::dynamics::{self, Dynamics, ModelChoice};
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
    /// Known dynamics for the reference-orbit mode (`--model` syntax, or `auto`:
    /// [`dynamics::auto`], resolved from the object's first arc), or the generic fit.
    pub model: Option<String>,
    /// A gravity-field file for `j2`, `zonal:N`, `field:N` (N up to its degree). Default
    /// none: the built-in fields.
    pub gravity: Option<PathBuf>,
    pub fit: FitSettings,
}

impl FitInput {
    /// The files this input reads: the ephemeris and the gravity file (outputs must not
    /// overwrite either).
    pub fn inputs(&self) -> Vec<PathBuf> {
        let mut v = vec![self.input.clone()];
        v.extend(self.gravity.clone());
        v
    }

    /// `input`, read and fitted with the defaults (generic mode).
    pub fn new(input: PathBuf) -> FitInput {
        FitInput {
            input,
            load: LoadOptions::default(),
            gap_factor: GapFactor::DEFAULT,
            model: None,
            gravity: None,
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
    /// The model asked for and the one used (with a model).
    pub choice: Option<ModelChoice>,
    /// Whether the input gave its time origin ([`crate::ephemeris::Ephemeris::origin_stated`]).
    pub origin_stated: bool,
}

/// Reads the input, splits it into arcs and fits each: about an orbit of the model when one
/// is given (in segments of at most 6 h), else generically.
pub fn fit_input(s: &FitInput) -> Result<Fitted, Error> {
    let field = super::read_gravity(s.gravity.as_deref())?;
    // A list is checked before any work; `auto` once the arcs are read.
    if let Some(spec) = &s.model
        && !dynamics::auto::is_auto(spec)
    {
        dynamics::parse_gravity_models_with(spec, field.as_ref())?;
    }
    let options = LoadOptions {
        to_inertial: s.load.to_inertial || s.model.is_some(),
        ..s.load.clone()
    };
    let loaded = load::arcs(&s.input, &options, s.gap_factor, fit::MIN_SAMPLES)?;
    let mut messages = Messages {
        warnings: loaded.warnings,
        notes: loaded.notes,
    };
    let mut choice = None;
    let origin_stated = loaded.ephemerides[0].origin_stated;
    let known = match &s.model {
        Some(spec) => {
            let arc = &loaded.ephemerides[0];
            let c = dynamics::auto::resolve(spec, arc, field.as_ref())?;
            let known = Dynamics::new(dynamics::parse_gravity_models_with(
                &c.model,
                field.as_ref(),
            )?);
            messages.extend(super::choice_messages(&c, arc, field.as_ref()));
            choice = Some(c);
            Some(known)
        }
        None => None,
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
        choice,
        origin_stated,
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
    let to_stdout = guard_outputs(&[&s.out], &s.input.inputs())?;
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
