//! The arguments of `kappa fit` and `kappa curvature` and the settings they make.

use std::path::PathBuf;

use clap::Args;

use super::args::FitOptions;
use crate::commands::{curvature, fit};
use crate::error::Error;

#[derive(Args)]
pub struct FitArgs {
    /// Input ephemeris (`-`: standard input).
    pub file: PathBuf,
    /// Output table (CSV; `-`: standard output).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    #[command(flatten)]
    pub fit: FitOptions,
}

impl FitArgs {
    /// The settings of `fit` (the EOP table read now).
    pub fn settings(&self) -> Result<fit::Settings, Error> {
        Ok(fit::Settings {
            input: self.fit.input(self.file.clone())?,
            out: self.out.clone(),
        })
    }
}

#[derive(Args)]
pub struct CurvatureArgs {
    /// Input ephemeris (`-`: standard input).
    pub file: PathBuf,
    /// Output table (CSV; `-`: standard output).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Also write an SVG plot of curvature and radius of curvature versus time.
    #[arg(long, value_name = "PATH.svg")]
    pub plot: Option<PathBuf>,
    /// A further ephemeris drawn on the plot beside FILE, each fitted as FILE is and drawn
    /// in its own colour from its own start (the paper's Figs. 13-14 view: transfers and
    /// orbits compared); repeat for more. The table holds FILE's history only.
    #[arg(long = "with", value_name = "FILE", requires = "plot")]
    pub with: Vec<PathBuf>,
    #[command(flatten)]
    pub fit: FitOptions,
}

impl CurvatureArgs {
    /// The settings of `curvature` (the EOP table read now).
    pub fn settings(&self) -> Result<curvature::Settings, Error> {
        Ok(curvature::Settings {
            input: self.fit.input(self.file.clone())?,
            out: self.out.clone(),
            plot: self.plot.clone(),
            with: self
                .with
                .iter()
                .map(|f| self.fit.input(f.clone()))
                .collect::<Result<_, _>>()?,
        })
    }
}
