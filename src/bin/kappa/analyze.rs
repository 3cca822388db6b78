//! `kappa analyze FILE --out DIR`, and the batch `kappa analyze FILE... [--all-objects |
//! --object ID...] --out DIR [--jobs N] [--resume]` (the arguments: [`kappa::cli::analyze`]).

use std::process::ExitCode;

pub use kappa::cli::analyze::AnalyzeArgs;
use kappa::commands::analyze::{self, Settings};
use kappa::commands::batch;
use kappa::inverse::Observer;

use crate::{Outcome, tell};

/// The progress of the analysis on stderr: the elapsed time, the stage, and with several
/// arcs a bar over them with an ETA.
struct Progress(indicatif::ProgressBar);

impl Observer for Progress {
    fn stage(&self, name: &str) {
        self.0.set_message(name.to_string());
    }
    fn arc(&self, index: usize, count: usize) {
        if count > 1 && self.0.length() != Some(count as u64) {
            self.0.set_length(count as u64);
            self.0.set_style(
                indicatif::ProgressStyle::with_template(
                    "{spinner} analyze [{elapsed_precise}] [{bar:25}] arc {pos}/{len}, ETA {eta}: {wide_msg}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
        }
        self.0.set_position(index as u64);
    }
}

pub fn run(a: &AnalyzeArgs) -> Outcome {
    let settings = a.settings(crate::command_line())?;
    if a.is_batch() {
        return run_batch(a, settings);
    }
    if let Some(n) = a.jobs {
        // The analysis' own threads; the global pool starts only here.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(n as usize)
            .build_global();
    }
    let bar = crate::progress_bar(a.quiet, "{spinner} analyze [{elapsed_precise}] {wide_msg}");
    let result = analyze::run(&settings, &Progress(bar.clone()));
    bar.finish_and_clear();
    let done = result?;
    tell(&done.messages);
    print!("{done}");
    Ok(ExitCode::SUCCESS)
}

/// The progress of a batch: a bar over objects with an ETA.
struct BatchProgress(indicatif::ProgressBar);

impl Observer for BatchProgress {
    fn arc(&self, done: usize, count: usize) {
        self.0.set_length(count as u64);
        self.0.set_position(done as u64);
    }
}

/// Warnings of one file beyond this many are counted, not printed (all are in
/// summary.json).
const WARNINGS_SHOWN: usize = 5;

fn run_batch(a: &AnalyzeArgs, settings: Settings) -> Outcome {
    let bs = a.batch_settings(settings);
    let bar = crate::progress_bar(
        a.quiet,
        "{spinner} analyze [{elapsed_precise}] [{bar:25}] {pos}/{len} objects, ETA {eta}",
    );
    let result = batch::run(&bs, &BatchProgress(bar.clone()));
    bar.finish_and_clear();
    let done = match result {
        Ok(d) => d,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    for (file, m) in &done.messages {
        for w in m.warnings.iter().take(WARNINGS_SHOWN) {
            eprintln!("warning: {w}");
        }
        if m.warnings.len() > WARNINGS_SHOWN {
            eprintln!(
                "warning: {file}: {} more warnings (all in {})",
                m.warnings.len() - WARNINGS_SHOWN,
                done.out.join(batch::SUMMARY_OUTPUTS[1]).display()
            );
        }
        for n in &m.notes {
            eprintln!("note: {n}");
        }
    }
    print!("{}", batch::Table(&done));
    Ok(if done.failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
