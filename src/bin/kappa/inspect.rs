//! `kappa inspect FILE... [--json]`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use kappa::commands::inspect::{self, Settings};
use kappa::ephemeris::GapFactor;

use crate::args::{ReadArgs, gap_factor};
use crate::{Outcome, tell};

#[derive(Args)]
pub struct InspectArgs {
    /// Ephemeris files (`-`: standard input).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Machine-readable JSON on stdout instead of the text summary.
    #[arg(long)]
    json: bool,
    /// A gap is a step longer than this many median steps.
    #[arg(long, default_value = "10", value_name = "FACTOR", value_parser = gap_factor)]
    gap_factor: GapFactor,
    #[command(flatten)]
    read: ReadArgs,
}

pub fn run(a: &InspectArgs) -> Outcome {
    let summaries = inspect::run(&Settings {
        files: a.files.clone(),
        read: a.read.options(),
        gap_factor: a.gap_factor,
    })
    .map_err(|e| match e {
        inspect::InspectError::StdinTwice(n) => crate::usage(
            clap::error::ErrorKind::ArgumentConflict,
            format!("standard input (`-`) is named {n} times; it can be read once"),
        ),
        inspect::InspectError::Ingest(e) => e.into(),
    })?;
    for s in &summaries {
        tell(&kappa::commands::Messages {
            warnings: s.warnings.clone(),
            notes: Vec::new(),
        });
    }
    if a.json {
        let text = serde_json::to_string_pretty(&summaries).expect("summary serialises");
        println!("{text}");
    } else {
        for s in &summaries {
            print!("{s}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
