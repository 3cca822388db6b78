//! `kappa curvature`: the curvature history of each arc, with its plot.

use std::fmt;
use std::path::PathBuf;

use super::fit::{FitInput, fit_input};
use super::{Messages, guard_outputs};
use crate::curvature::{self, CurvatureHistory};
use crate::error::Error;
use crate::output::{self, Filler};
use crate::report;

/// Settings of `curvature`.
#[derive(Debug, Clone)]
pub struct Settings {
    pub input: FitInput,
    /// The table (CSV).
    pub out: PathBuf,
    /// An SVG plot of curvature and radius of curvature against time.
    pub plot: Option<PathBuf>,
}

/// What `curvature` did.
#[derive(Debug, Clone)]
pub struct CurvatureRun {
    pub out: PathBuf,
    pub plot: Option<PathBuf>,
    pub samples: usize,
    /// Samples whose curvature is undefined (zero speed, straight flight).
    pub flagged: usize,
    pub to_stdout: bool,
    pub messages: Messages,
}

impl fmt::Display for CurvatureRun {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "wrote {}{}; {} samples, {} flagged undefined",
            self.out.display(),
            self.plot
                .as_ref()
                .map(|p| format!(" and {}", p.display()))
                .unwrap_or_default(),
            self.samples,
            self.flagged
        )
    }
}

/// Fits the input, computes the curvature history and writes it.
pub fn run(s: &Settings) -> Result<CurvatureRun, Error> {
    let mut outputs = vec![s.out.as_path()];
    outputs.extend(s.plot.as_deref());
    let to_stdout = guard_outputs(&outputs, &s.input.inputs())?;
    let fitted = fit_input(&s.input)?;
    let hist: Vec<CurvatureHistory> = fitted.fits.iter().map(curvature::history).collect();
    let origin = fitted.fits[0].origin;
    let out = s.out.clone();
    let h = &hist;
    let mut files: Vec<(PathBuf, Filler<'_>)> = vec![(
        out.clone(),
        Box::new(move |f| report::tables::write_curvature(f, h, origin, &out)),
    )];
    if let Some(p) = &s.plot {
        files.push(output::text_file(
            p,
            report::plot::curvature_svg(
                &hist,
                &[],
                report::plot::TimeAxis {
                    origin: fitted.origin_stated.then_some(origin),
                },
                p,
            )?,
        ));
    }
    output::write_atomic_all(files)?;
    Ok(CurvatureRun {
        out: s.out.clone(),
        plot: s.plot.clone(),
        samples: hist.iter().map(|h| h.samples.len()).sum(),
        flagged: hist
            .iter()
            .flat_map(|h| &h.samples)
            .filter(|x| x.flag_speed || x.flag_straight)
            .count(),
        to_stdout,
        messages: fitted.messages,
    })
}
