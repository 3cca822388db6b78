//! `kappa convert`: an ephemeris to kappa CSV or CCSDS OEM 2.0 KVN, optionally with the
//! smoothing fit's velocities and in the GCRF.

use std::fmt;
use std::path::{Path, PathBuf};

use super::{Messages, guard_outputs};
use crate::ephemeris::{self, GapFactor};
use crate::error::Error;
use crate::frames::EopTable;
use crate::load::{self, LoadOptions};
use crate::time;

/// What `convert` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputFormat {
    Csv,
    Oem,
}

impl OutputFormat {
    /// The format an output name implies: `.csv`, or `.oem` / `.kvn` (any case).
    pub fn for_path(path: &Path) -> Option<OutputFormat> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("csv") => Some(OutputFormat::Csv),
            Some("oem") | Some("kvn") => Some(OutputFormat::Oem),
            _ => None,
        }
    }
}

/// Settings of `convert`.
#[derive(Debug, Clone)]
pub struct Settings {
    pub input: PathBuf,
    pub output: PathBuf,
    pub format: OutputFormat,
    /// How to read, which object, and whether to rotate Earth-fixed input to the GCRF (with
    /// the EOP table when given).
    pub load: LoadOptions,
    /// Give positions-only input the smoothing fit's velocities.
    pub velocities_from_fit: bool,
    /// Gaps that split the arcs fitted for those velocities. Default 10 median steps.
    pub gap_factor: GapFactor,
}

impl Settings {
    /// Settings for `input` to `output` in `format`, everything else at its default.
    pub fn new(input: PathBuf, output: PathBuf, format: OutputFormat) -> Settings {
        Settings {
            input,
            output,
            format,
            load: LoadOptions::default(),
            velocities_from_fit: false,
            gap_factor: GapFactor::DEFAULT,
        }
    }

    /// With the EOP table of `path` for the rotation.
    pub fn eop(mut self, table: Option<EopTable>) -> Settings {
        self.load.eop = table;
        self
    }
}

/// What `convert` did.
#[derive(Debug, Clone)]
pub struct Converted {
    pub output: PathBuf,
    pub objects: usize,
    pub to_stdout: bool,
    pub messages: Messages,
}

impl fmt::Display for Converted {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "wrote {} ({} object{})",
            self.output.display(),
            self.objects,
            if self.objects == 1 { "" } else { "s" }
        )
    }
}

/// Reads, converts and writes.
pub fn run(s: &Settings) -> Result<Converted, Error> {
    let to_stdout = guard_outputs(&[&s.output], std::slice::from_ref(&s.input))?;
    let loaded = load::objects(
        &s.input,
        &LoadOptions {
            to_inertial: false,
            ..s.load.clone()
        },
    )?;
    let mut messages = Messages {
        warnings: loaded.warnings,
        notes: loaded.notes,
    };
    let mut chosen = loaded.ephemerides;
    if s.velocities_from_fit {
        let settings = crate::fit::FitSettings::default();
        let mut out = Vec::with_capacity(chosen.len());
        for e in &chosen {
            let (with, note) =
                crate::fit::velocities::with_fitted_velocities(e, s.gap_factor, &settings)?;
            if let Some(n) = note {
                messages.notes.push(format!(
                    "{}: velocities from the smoothing fit ({} arc{}), largest 1-sigma {:.3e} km/s",
                    e.object,
                    n.arcs,
                    if n.arcs == 1 { "" } else { "s" },
                    n.max_sigma_km_s
                ));
            }
            out.push(with);
        }
        chosen = out;
    }
    // The rotation after the fit: velocities fitted in the Earth-fixed frame are rotated
    // with the positions.
    if s.load.to_inertial {
        let mut out = Vec::with_capacity(chosen.len());
        for e in &chosen {
            let (i, note) = e.to_inertial(s.load.eop.as_ref())?;
            messages.warnings.extend(note.warnings);
            out.push(i);
        }
        chosen = out;
    }
    let path: &Path = &s.output;
    match s.format {
        OutputFormat::Csv => {
            crate::output::write_atomic(path, |f| ephemeris::csv::write(f, &chosen, path))?
        }
        OutputFormat::Oem => {
            // The clock, on the UTC calendar of kappa's leap-second table, to the second.
            let now = hifitime::Epoch::now()
                .map(|e| {
                    let tai = time::to_tai(e).round(hifitime::Unit::Second * 1);
                    time::format_calendar_in(tai, hifitime::TimeScale::UTC, 0)
                })
                .unwrap_or_default();
            crate::output::write_atomic(path, |f| ephemeris::oem::write(f, &chosen, path, &now))?
        }
    }
    Ok(Converted {
        output: s.output.clone(),
        objects: chosen.len(),
        to_stdout,
        messages,
    })
}
