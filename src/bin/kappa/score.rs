//! `kappa score ACCEL_CSV TRUTH_CSV [--json] [--max-rms X] [--edge-tolerance-s S] ...`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use kappa::commands::score::{self, Settings};
use kappa::score::Limits;

use crate::Outcome;
use crate::args::non_negative;

/// The definitions, printed after the flags in `--help`.
pub const DEFINITIONS: &str = "\
Definitions (accelerations in km/s^2): samples of the two files are matched by t (to 1e-6 s);
unmatched ones are counted, not scored. e = a_est - a_true per sample (ax, ay, az of accel.csv
against the truth's). RMS = sqrt(mean over samples of |e|^2), the 3-D norm. rms(error/sigma) =
sqrt(mean over samples and axes of (e_i / sigma_i)^2) with accel.csv's sigma_ax..sigma_az; an
axis with sigma 0 is left out (exact when its error is 0 too, otherwise over-confident: counted,
and --max-rms-z fails). Regions: the whole arc; inside the true burns (t in [start, stop));
outside them; within the edge window of a true edge (--edge-tolerance-s, or 30 s without it).
True burns: the truth file's `# burn` lines. Estimated burns: the manoeuvres of the report.json
beside ACCEL_CSV (or --report), else the runs of accel.csv's manoeuvre column (edges half-way
between samples). Burns are paired by overlap; unpaired true burns are missed, unpaired
estimated ones false. Edge errors and delta-V errors are estimate - truth (delta-V in % of the
truth).
Exit status: 0 when every given limit holds, 1 when one fails (listed), 2 on bad input.";

#[derive(Args)]
pub struct ScoreArgs {
    /// accel.csv written by `kappa analyze` (`-`: standard input).
    accel_csv: PathBuf,
    /// Truth file written by `kappa simulate --truth` (`-`: standard input).
    truth_csv: PathBuf,
    /// One JSON object on stdout instead of the table (its keys: docs/score.md).
    #[arg(long)]
    json: bool,
    /// Fail when the whole-arc RMS |a_est - a_true| exceeds X, km/s^2.
    #[arg(long, value_name = "X", value_parser = non_negative)]
    max_rms: Option<f64>,
    /// Fail when the RMS inside the true burns exceeds X, km/s^2.
    #[arg(long, value_name = "X", value_parser = non_negative)]
    max_inside_rms: Option<f64>,
    /// Fail when the RMS outside the true burns exceeds X, km/s^2.
    #[arg(long, value_name = "X", value_parser = non_negative)]
    max_outside_rms: Option<f64>,
    /// Fail unless every true burn is found with both edges within S seconds of the truth;
    /// also the half-width of the edge region (default 30 s).
    #[arg(long, value_name = "S", value_parser = non_negative)]
    edge_tolerance_s: Option<f64>,
    /// Fail unless every true burn is found with its delta-V within PCT percent of the truth.
    #[arg(long, value_name = "PCT", value_parser = non_negative)]
    max_dv_error: Option<f64>,
    /// Fail when the whole-arc rms(error/sigma) exceeds Z (sigmas too small), or when a
    /// sample has sigma 0 and an error.
    #[arg(long, value_name = "Z", value_parser = non_negative)]
    max_rms_z: Option<f64>,
    /// Fail when the whole-arc rms(error/sigma) is below Z (sigmas too large).
    #[arg(long, value_name = "Z", value_parser = non_negative)]
    min_rms_z: Option<f64>,
    /// Fail when more than N true burns are missed.
    #[arg(long, value_name = "N")]
    max_missed: Option<usize>,
    /// Fail when more than N estimated burns are false (overlap no true burn).
    #[arg(long, value_name = "N")]
    max_false: Option<usize>,
    /// The report.json whose manoeuvres are the estimated burns (default: the one beside
    /// ACCEL_CSV, when there is one; else the manoeuvre column).
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
}

pub fn run(a: &ScoreArgs) -> Outcome {
    let done = score::run(&Settings {
        accel: a.accel_csv.clone(),
        truth: a.truth_csv.clone(),
        report: a.report.clone(),
        limits: Limits {
            max_rms_km_s2: a.max_rms,
            max_inside_rms_km_s2: a.max_inside_rms,
            max_outside_rms_km_s2: a.max_outside_rms,
            edge_tolerance_s: a.edge_tolerance_s,
            max_dv_error_percent: a.max_dv_error,
            max_rms_z: a.max_rms_z,
            min_rms_z: a.min_rms_z,
            max_missed: a.max_missed,
            max_false: a.max_false,
        },
        command_line: crate::command_line(),
    })?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&done.json()).expect("JSON of plain data")
        );
    } else {
        print!("{done}");
    }
    if !done.score.pass {
        eprintln!(
            "kappa score: outside the limits: {}",
            done.score.failed.join(", ")
        );
    }
    Ok(ExitCode::from(done.exit_code()))
}
