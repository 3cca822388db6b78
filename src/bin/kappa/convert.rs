//! `kappa convert IN OUT`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use kappa::commands::convert::{self, OutputFormat, Settings};
use kappa::ephemeris::GapFactor;

use crate::args::{ReadArgs, gap_factor};
use crate::{Outcome, tell};

/// Output formats of `--to`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ToArg {
    Csv,
    Oem,
}

#[derive(Args)]
pub struct ConvertArgs {
    /// Input ephemeris (`-`: standard input).
    input: PathBuf,
    /// Output file (`-`: standard output); the format follows --to, else the extension
    /// (.csv, or .oem/.kvn).
    output: PathBuf,
    /// Only this object (id or name).
    #[arg(long, value_name = "ID")]
    object: Option<String>,
    /// Output format.
    #[arg(long, value_name = "FORMAT")]
    to: Option<ToArg>,
    /// Rotate Earth-fixed input to the inertial GCRF (use --eop for full accuracy).
    #[arg(long)]
    inertial: bool,
    /// Give a positions-only input (an SP3 without velocity records) the velocities of the
    /// smoothing fit of its positions (in the input's frame; a header comment gives their
    /// largest 1-sigma). OEM needs velocities; this is how to write one from such a file.
    #[arg(long)]
    velocities_from_fit: bool,
    /// A gap longer than this many median steps splits the arcs fitted for
    /// --velocities-from-fit.
    #[arg(long, default_value = "10", value_name = "FACTOR", value_parser = gap_factor)]
    gap_factor: GapFactor,
    #[command(flatten)]
    read: ReadArgs,
}

pub fn run(a: &ConvertArgs) -> Outcome {
    let format = match a.to {
        Some(ToArg::Csv) => OutputFormat::Csv,
        Some(ToArg::Oem) => OutputFormat::Oem,
        None => OutputFormat::for_path(&a.output).ok_or_else(|| {
            crate::usage(
                clap::error::ErrorKind::MissingRequiredArgument,
                format!(
                    "`{}`: the output format cannot be told from the name; give an output ending .csv, .oem or .kvn, or --to csv|oem",
                    a.output.display()
                ),
            )
        })?,
    };
    let mut s = Settings::new(a.input.clone(), a.output.clone(), format);
    s.load = a.read.load(a.object.clone())?;
    s.load.to_inertial = a.inertial;
    s.velocities_from_fit = a.velocities_from_fit;
    s.gap_factor = a.gap_factor;
    let done = convert::run(&s)?;
    tell(&done.messages);
    // The summary goes to stderr: stdout may be the output.
    eprint!("{done}");
    Ok(ExitCode::SUCCESS)
}
