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
    /// Further inputs drawn on the plot beside `input` (`--with`; needs `plot`).
    pub with: Vec<FitInput>,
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
    let mut inputs = s.input.inputs();
    inputs.extend(s.with.iter().flat_map(FitInput::inputs));
    let to_stdout = guard_outputs(&outputs, &inputs)?;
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
        let svg = if s.with.is_empty() {
            report::plot::curvature_svg(
                &hist,
                &[],
                report::plot::TimeAxis {
                    origin: fitted.origin_stated.then_some(origin),
                },
                p,
            )?
        } else {
            // Each input from its own start, in its own colour, named by its object.
            let mut series = vec![(
                hist.first().map(|h| h.object.clone()).unwrap_or_default(),
                hist.clone(),
            )];
            for w in &s.with {
                let f = fit_input(w)?;
                let h: Vec<CurvatureHistory> = f.fits.iter().map(curvature::history).collect();
                series.push((h.first().map(|h| h.object.clone()).unwrap_or_default(), h));
            }
            report::plot::curvature_overlay_svg(&series, p)?
        };
        files.push(output::text_file(p, svg));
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
