//! The `kappa` command: each subcommand parses its arguments into the library's validated
//! settings (`kappa::commands`), calls one library function, prints its summary and maps
//! the result to an exit code: 0 success, 1 `screen`'s "some candidates infeasible" and
//! `score`'s "outside the limits", 2 an error (a command-line mistake is clap's usage
//! error, also 2).

use std::fmt::Display;
use std::process::ExitCode;

use clap::{CommandFactory, Parser, Subcommand};
use kappa::commands::Messages;

mod analyze;
use kappa::cli::args;
mod control;
mod convert;
mod curvature;
mod fit;
mod gte;
mod inspect;
mod score;
mod screen;
mod simulate;
mod template;

#[derive(Parser)]
#[command(
    name = "kappa",
    version,
    about = "Orbit determination and inverse dynamics from curvature (Garber 2012)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Summarise an ephemeris: objects, spans, steps, gaps, frame, centre, time scale, radii.
    Inspect(inspect::InspectArgs),
    /// Convert an ephemeris to CSV or CCSDS OEM (KVN), optionally to an inertial frame.
    Convert(convert::ConvertArgs),
    /// Recover the hidden acceleration of an ephemeris, detect manoeuvres, attribute the rest.
    Analyze(analyze::AnalyzeArgs),
    /// Smoothing fit: r, v, a and jerk with 1-sigma at every sample.
    Fit(fit::FitArgs),
    /// Curvature history: kappa, tau, rho, Frenet frame, speed rate, alpha, with 1-sigma.
    Curvature(curvature::CurvatureArgs),
    /// Curvature templates: fit a curve family or a profile, show one, match a library.
    Template(template::TemplateArgs),
    /// Thrust-feasibility screening of candidate trajectories (a cone program per sample).
    Screen(screen::ScreenArgs),
    /// Simulate a scenario: an ephemeris (optionally noisy) and the truth of its hidden forces.
    Simulate(simulate::SimulateArgs),
    /// Forward control with the fundamental equation: integrate a + u with u = A^+ (b - A a).
    Control(control::ControlArgs),
    /// Generalized Transfer Equation: the speed and delta-V to leave a circle on a target curve.
    Gte(gte::GteArgs),
    /// Score a recovered hidden acceleration (analyze's accel.csv) against a simulation's
    /// truth: RMS errors, rms(error/sigma), burns found, missed and false, edge and delta-V
    /// errors; exit 0 within the given limits, 1 outside them, 2 on bad input.
    #[command(after_help = score::DEFINITIONS)]
    Score(score::ScoreArgs),
}

/// Why a subcommand stopped: a command-line mistake (clap's usage error) or a failed run.
pub enum Failure {
    Usage(clap::Error),
    Run(kappa::Error),
}

impl<E: Into<kappa::Error>> From<E> for Failure {
    fn from(e: E) -> Failure {
        Failure::Run(e.into())
    }
}

/// A command-line mistake that only the combination of flags reveals.
pub fn usage(kind: clap::error::ErrorKind, message: impl Display) -> Failure {
    Failure::Usage(Cli::command().error(kind, message))
}

/// The result of a subcommand.
pub type Outcome = Result<ExitCode, Failure>;

/// Prints a run's warnings and notes on stderr.
pub fn tell(m: &Messages) {
    for w in &m.warnings {
        eprintln!("warning: {w}");
    }
    for n in &m.notes {
        eprintln!("note: {n}");
    }
}

/// Prints a run's summary: on stdout, or on stderr when stdout carries one of its outputs.
pub fn summary(to_stdout: bool, s: &impl Display) {
    if to_stdout {
        eprint!("{s}");
    } else {
        print!("{s}");
    }
}

/// The command line as given, for reports.
pub fn command_line() -> Vec<String> {
    std::env::args().collect()
}

/// A progress display on stderr, hidden with `quiet` or when stderr is not a terminal.
pub(crate) fn progress_bar(quiet: bool, template: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(indicatif::ProgressStyle::with_template(template).expect("valid template"));
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, so printing into a closed pipe (`kappa ... | head`) would panic in
    // println!. The default action ends the process quietly, as for other Unix tools; output
    // files are written before the summary, each complete or not at all.
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to its default before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // Large blocks reused rather than mapped and unmapped per pass (see the function).
    kappa::cli::allocator::configure_allocator();
    let cli = Cli::parse();
    let outcome = match &cli.command {
        Command::Inspect(a) => inspect::run(a),
        Command::Convert(a) => convert::run(a),
        Command::Analyze(a) => analyze::run(a),
        Command::Fit(a) => fit::run(a),
        Command::Curvature(a) => curvature::run(a),
        Command::Template(a) => template::run(a),
        Command::Screen(a) => screen::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Control(a) => control::run(a),
        Command::Gte(a) => gte::run(a),
        Command::Score(a) => score::run(a),
    };
    match outcome {
        Ok(code) => code,
        Err(Failure::Usage(e)) => e.exit(),
        Err(Failure::Run(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
