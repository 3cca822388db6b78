//! `kappa screen CANDIDATES... --capability FILE` (the arguments: [`kappa::cli::screen`]).

use std::path::Path;
use std::process::ExitCode;

pub use kappa::cli::screen::ScreenArgs;
use kappa::commands::screen;

use crate::{Outcome, summary, tell};

/// A bar over the candidate files.
struct Bar(indicatif::ProgressBar);

impl screen::Progress for Bar {
    fn total(&self, files: usize) {
        self.0.set_length(files as u64);
    }
    fn started(&self, file: &Path) {
        self.0.set_message(file.display().to_string());
    }
    fn finished(&self, _file: &Path) {
        self.0.inc(1);
    }
}

pub fn run(a: &ScreenArgs) -> Outcome {
    let settings = a.settings(crate::command_line())?;
    let bar = crate::progress_bar(
        a.quiet,
        "screen [{elapsed_precise}] [{bar:30}] {pos}/{len}, ETA {eta}: {wide_msg}",
    );
    let result = screen::run(&settings, &Bar(bar.clone()));
    bar.finish_and_clear();
    let done = result?;
    for w in &done.messages.warnings {
        eprintln!("error: {w}");
    }
    tell(&kappa::commands::Messages {
        warnings: Vec::new(),
        notes: done.messages.notes.clone(),
    });
    summary(done.to_stdout, &done);
    Ok(ExitCode::from(done.exit_code()))
}
