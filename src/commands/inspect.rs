//! `kappa inspect`: what an ephemeris holds: objects, spans, steps, gaps, frame, centre,
//! time scale, radii, and the file's sha256.

use std::fmt;
use std::path::PathBuf;

use serde::Serialize;

use crate::ephemeris::{
    self, Ephemeris, Format, FrameKind, Gap, GapFactor, IngestError, ReadOptions, StepStats,
};
use crate::input;
use crate::time;

/// Settings of `inspect`.
#[derive(Debug, Clone, Default)]
pub struct Settings {
    /// The files (`-` at most once: standard input).
    pub files: Vec<PathBuf>,
    pub read: ReadOptions,
    /// A gap is a step longer than this many median steps. Default 10.
    pub gap_factor: GapFactor,
}

/// One object of a file.
#[derive(Debug, Clone, Serialize)]
pub struct ObjectSummary {
    pub object: String,
    pub alias: Option<String>,
    pub frame: String,
    pub frame_kind: FrameKind,
    pub center: String,
    pub time_scale: String,
    pub start_epoch: String,
    pub stop_epoch: String,
    pub span_s: f64,
    pub samples: usize,
    pub step: Option<StepStats>,
    pub gaps: Vec<Gap>,
    pub arcs: usize,
    pub velocities: bool,
    pub accelerations: bool,
    pub covariances: usize,
    pub radius_min_km: f64,
    pub radius_max_km: f64,
    pub metadata: Vec<(String, String)>,
}

/// One file.
#[derive(Debug, Clone, Serialize)]
pub struct FileSummary {
    pub file: String,
    pub sha256: String,
    pub format: Format,
    pub objects: Vec<ObjectSummary>,
    pub warnings: Vec<String>,
}

/// The summary of one ephemeris.
pub fn summarise(e: &Ephemeris, gap_factor: GapFactor) -> ObjectSummary {
    let (rmin, rmax) = e.radius_range_km().unwrap_or((0.0, 0.0));
    let step = e.step_stats();
    let gaps = e.gaps_given(gap_factor, step.as_ref());
    let scale = time::scale_name(e.time_scale());
    ObjectSummary {
        object: e.object.clone(),
        alias: e.object_alias.clone(),
        frame: e.frame.name.clone(),
        frame_kind: e.frame.kind,
        center: e.center.clone(),
        time_scale: scale.to_string(),
        start_epoch: format!("{} {scale}", e.epoch_text(0, 3)),
        stop_epoch: format!("{} {scale}", e.epoch_text(e.len() - 1, 3)),
        span_s: (e.offsets_ns[e.len() - 1] - e.offsets_ns[0]) as f64 / 1e9,
        samples: e.len(),
        step,
        arcs: gaps.len() + 1,
        gaps,
        velocities: e.velocities.is_some(),
        accelerations: e.accelerations.is_some(),
        covariances: e.covariances.len(),
        radius_min_km: rmin,
        radius_max_km: rmax,
        metadata: e.metadata.clone(),
    }
}

/// Errors of `inspect`.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    #[error(transparent)]
    Ingest(#[from] IngestError),
    /// Standard input named twice.
    #[error("standard input (`-`) is named {0} times; it can be read once")]
    StdinTwice(usize),
}

/// Reads every file and summarises it.
pub fn run(s: &Settings) -> Result<Vec<FileSummary>, InspectError> {
    let stdin = s.files.iter().filter(|f| input::is_stdin(f)).count();
    if stdin > 1 {
        return Err(InspectError::StdinTwice(stdin));
    }
    let mut out = Vec::with_capacity(s.files.len());
    for path in &s.files {
        let bytes = input::read_input(path).map_err(IngestError::from)?;
        let shown = input::shown(path);
        let (loaded, sha256) =
            crate::output::parse_and_hash(&bytes, |b| ephemeris::read_bytes(&shown, b, &s.read));
        let loaded = loaded?;
        out.push(FileSummary {
            file: shown.display().to_string(),
            sha256,
            format: loaded.format,
            objects: loaded
                .ephemerides
                .iter()
                .map(|e| summarise(e, s.gap_factor))
                .collect(),
            warnings: loaded.warnings,
        });
    }
    Ok(out)
}

/// A number of seconds as the table shows it: whole, or to the millisecond.
fn short(x: f64) -> String {
    if (x - x.round()).abs() < 1e-9 {
        format!("{x:.0}")
    } else {
        format!("{x:.3}")
    }
}

/// The text summary `kappa inspect` prints.
impl fmt::Display for FileSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} ({}, {} object{})",
            self.file,
            self.format.name(),
            self.objects.len(),
            if self.objects.len() == 1 { "" } else { "s" }
        )?;
        let Some(first) = self.objects.first() else {
            return Ok(());
        };
        let uniform = self.objects.iter().all(|o| {
            o.frame == first.frame && o.center == first.center && o.time_scale == first.time_scale
        });
        if uniform {
            writeln!(
                f,
                "  frame {} ({}), centre {}, time scale {}",
                first.frame, first.frame_kind, first.center, first.time_scale
            )?;
        }
        writeln!(
            f,
            "  {:<14} {:>7} {:<27} {:<27} {:>21} {:>5} {:>3} {:>21}",
            "object", "samples", "start", "stop", "step min/med/max s", "gaps", "v/a", "radius km"
        )?;
        for o in &self.objects {
            let step = o
                .step
                .map(|st| {
                    format!(
                        "{}/{}/{}",
                        short(st.min_s),
                        short(st.median_s),
                        short(st.max_s)
                    )
                })
                .unwrap_or_else(|| "-".into());
            let va = format!(
                "{}{}",
                if o.velocities { "v" } else { "-" },
                if o.accelerations { "a" } else { "-" }
            );
            writeln!(
                f,
                "  {:<14} {:>7} {:<27} {:<27} {:>21} {:>5} {:>3} {:>21}",
                o.object,
                o.samples,
                o.start_epoch,
                o.stop_epoch,
                step,
                o.gaps.len(),
                va,
                format!("{:.1}-{:.1}", o.radius_min_km, o.radius_max_km)
            )?;
            if !uniform {
                writeln!(
                    f,
                    "    frame {} ({}), centre {}, time scale {}",
                    o.frame, o.frame_kind, o.center, o.time_scale
                )?;
            }
            for g in o.gaps.iter().take(5) {
                writeln!(
                    f,
                    "    gap of {} s after t = {} s (sample {}): arc split there",
                    short(g.duration_s),
                    short(g.start_s),
                    g.after
                )?;
            }
            if o.gaps.len() > 5 {
                writeln!(f, "    ... {} more gaps", o.gaps.len() - 5)?;
            }
            if o.covariances > 0 {
                writeln!(f, "    {} covariance matrices", o.covariances)?;
            }
        }
        Ok(())
    }
}
