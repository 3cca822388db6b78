//! `kappa template fit | show | match`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Subcommand, ValueEnum};
use kappa::commands::template::{self, Family, FitSettings, MatchSettings, ShowSettings, Source};
use kappa::template::{Kind, Variable};

use crate::args::{FitOptions, positive};
use crate::{Outcome, summary, tell};

#[derive(Args)]
pub struct TemplateArgs {
    #[command(subcommand)]
    command: TemplateCommand,
}

#[derive(Subcommand)]
enum TemplateCommand {
    /// Fit a template to an ephemeris or a curvature.csv.
    Fit(FitArgs),
    /// Show a template: family, parameters with 1-sigma, ranges, fit; optionally plot it.
    Show(ShowArgs),
    /// Rank a library of templates against an observed arc.
    Match(MatchArgs),
}

/// Where the curvature comes from.
#[derive(Args)]
struct SourceArgs {
    /// Input: an ephemeris (smoothed first, as `kappa curvature` does) or a curvature.csv
    /// written by `kappa curvature` / `kappa analyze`.
    input: PathBuf,
    /// Which arc of the input (0-based) when it has several.
    #[arg(long, default_value_t = 0, value_name = "K")]
    arc: usize,
    /// Keep an Earth-fixed input in its own frame (by default it is taken to the inertial
    /// frame first, where an orbit's shape is a conic: curvature depends on the frame).
    #[arg(long)]
    frame_as_given: bool,
    #[command(flatten)]
    fit: FitOptions,
}

impl SourceArgs {
    fn source(&self) -> Result<Source, kappa::Error> {
        Ok(Source {
            input: self.fit.input(self.input.clone())?,
            arc: self.arc,
            frame_as_given: self.frame_as_given,
        })
    }
}

/// What `template fit` fits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum FamilyArg {
    /// Every curve family, ranked by BIC.
    Auto,
    /// A spline profile of curvature against a variable.
    Profile,
    Circle,
    Ellipse,
    Parabola,
    Hyperbola,
    Conic,
    Archimedean,
    Lituus,
    HyperbolicSpiral,
    ArchimedesSpiral,
    FermatSpiral,
    LogSpiral,
    Hypotrochoid,
    Epitrochoid,
}

impl FamilyArg {
    fn family(self) -> Family {
        match self {
            FamilyArg::Auto => Family::Auto,
            FamilyArg::Profile => Family::Profile,
            other => {
                let name = other
                    .to_possible_value()
                    .expect("every variant has a name")
                    .get_name()
                    .to_string();
                Family::Shape(Kind::parse(&name).expect("the family names are Kind's names"))
            }
        }
    }
}

/// The variable of a profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum VariableArg {
    ArcLength,
    Angle,
    Time,
}

/// Knot placement of a profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum KnotPlacement {
    /// Half even, half where curvature changes.
    Adaptive,
    Uniform,
}

#[derive(Args)]
struct FitArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// auto (every curve family, ranked by BIC), a family name, or profile.
    #[arg(long, default_value = "auto", value_name = "FAMILY")]
    family: FamilyArg,
    /// The variable of a profile.
    #[arg(long, default_value = "arc-length", value_name = "VARIABLE")]
    variable: VariableArg,
    /// Knot intervals of a profile (default: the fewest of n/16, n/8, n/4, n/2, n-5 that
    /// reproduce the curvature within its 1-sigma).
    #[arg(long, value_name = "N")]
    knots: Option<usize>,
    /// Smoothing weight of a profile (default: chosen by UBRE).
    #[arg(long, value_name = "LAMBDA", value_parser = positive)]
    profile_smoothing: Option<f64>,
    /// Knot placement of a profile.
    #[arg(long, default_value = "adaptive", value_name = "PLACEMENT")]
    knot_placement: KnotPlacement,
    /// A name for the template (default: the input's object).
    #[arg(long, value_name = "TEXT")]
    label: Option<String>,
    /// Also plot the observed curvature with the template's (SVG).
    #[arg(long, value_name = "PATH.svg")]
    plot: Option<PathBuf>,
    /// Output template (JSON).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

#[derive(Args)]
struct ShowArgs {
    /// A template file.
    file: PathBuf,
    /// Plot curvature and radius of curvature against the natural parameter or variable.
    #[arg(long, value_name = "PATH.svg")]
    plot: Option<PathBuf>,
}

#[derive(Args)]
struct MatchArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Directory of templates (*.json).
    #[arg(long, value_name = "DIR")]
    library: PathBuf,
    /// Ranking as JSON.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

pub fn run(args: &TemplateArgs) -> Outcome {
    let done = match &args.command {
        TemplateCommand::Fit(a) => template::fit(&FitSettings {
            source: a.source.source()?,
            family: a.family.family(),
            variable: match a.variable {
                VariableArg::ArcLength => Variable::ArcLength,
                VariableArg::Angle => Variable::Angle,
                VariableArg::Time => Variable::Time,
            },
            knots: a.knots,
            profile_smoothing: a.profile_smoothing,
            uniform_knots: a.knot_placement == KnotPlacement::Uniform,
            label: a.label.clone(),
            plot: a.plot.clone(),
            out: a.out.clone(),
        })?,
        TemplateCommand::Show(a) => template::show(&ShowSettings {
            file: a.file.clone(),
            plot: a.plot.clone(),
        })?,
        TemplateCommand::Match(a) => template::match_library(&MatchSettings {
            source: a.source.source()?,
            library: a.library.clone(),
            out: a.out.clone(),
            command_line: crate::command_line(),
        })?,
    };
    tell(&done.messages);
    summary(done.to_stdout, &done);
    Ok(ExitCode::SUCCESS)
}
