//! An input as the analysis stages need it: read (a file, or standard input for `-`), the
//! object picked, Earth-fixed states taken to the GCRF when the stage integrates inertial
//! dynamics, and the samples split into arcs at gaps.
//!
//! The library never prints: what a user should know (the reader's repairs, a missing EOP
//! table, a gap, a short arc left out) comes back in [`Loaded::warnings`] and
//! [`Loaded::notes`].

use std::path::{Path, PathBuf};

use crate::ephemeris::{self, Ephemeris, Format, FrameKind, GapFactor, IngestError, ReadOptions};
use crate::frames::{EopTable, FrameError};

/// How to load an input.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// How to read the file. Default: [`ReadOptions::default`].
    pub read: ReadOptions,
    /// Only this object (id or name). Default: every object.
    pub object: Option<String>,
    /// Take Earth-fixed states to the GCRF. Default false.
    pub to_inertial: bool,
    /// Earth orientation for that rotation. Default none (UT1 = UTC, no polar motion, with a
    /// warning giving the error that leaves).
    pub eop: Option<EopTable>,
}

/// Errors of loading: reading, selecting, rotating, splitting.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error(transparent)]
    Ingest(#[from] IngestError),
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// No arc of the object is long enough for the stage.
    #[error(
        "{}: object {object}: no arc of at least {needed} samples (the longest has {longest})",
        path.display()
    )]
    NoLongArc {
        path: PathBuf,
        object: String,
        longest: usize,
        needed: usize,
    },
}

/// A loaded input.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The input as messages name it (`<stdin>` for `-`).
    pub path: PathBuf,
    /// Hex sha256 of the input's bytes.
    pub sha256: String,
    pub format: Format,
    /// The chosen objects (one ephemeris per object, per OEM segment), or their arcs after
    /// [`arcs`].
    pub ephemerides: Vec<Ephemeris>,
    /// What the reader decided or repaired, and the consequences of a missing EOP table.
    pub warnings: Vec<String>,
    /// What was done to the data (a rotation to the GCRF).
    pub notes: Vec<String>,
}

/// Reads `path`, picks `options.object` (or keeps every object) and, with
/// `options.to_inertial`, rotates Earth-fixed states to the GCRF.
pub fn objects(path: &Path, options: &LoadOptions) -> Result<Loaded, LoadError> {
    let bytes = crate::input::read_input(path).map_err(IngestError::from)?;
    let shown = crate::input::shown(path);
    let (read, sha256) =
        crate::output::parse_and_hash(&bytes, |b| ephemeris::read_bytes(&shown, b, &options.read));
    let read = read?;
    drop(bytes);
    let format = read.format;
    let mut warnings = read.warnings.clone();
    let mut notes = Vec::new();
    let mut chosen = ephemeris::select(read, options.object.as_deref(), &shown)?;
    if options.to_inertial && chosen.iter().any(|e| e.frame.kind == FrameKind::EarthFixed) {
        let mut rotated = Vec::with_capacity(chosen.len());
        for e in &chosen {
            let (i, note) = e.to_inertial(options.eop.as_ref())?;
            warnings.extend(note.warnings);
            if e.frame.kind == FrameKind::EarthFixed {
                notes.push(format!(
                    "{}: {} rotated from {} to GCRF",
                    shown.display(),
                    e.object,
                    e.frame.name
                ));
            }
            rotated.push(i);
        }
        chosen = rotated;
    }
    Ok(Loaded {
        path: shown,
        sha256,
        format,
        ephemerides: chosen,
        warnings,
        notes,
    })
}

/// [`objects`] for one object, split into arcs at gaps longer than `gap` median steps;
/// arcs shorter than `min_samples` are left out with a warning. Several objects without
/// `options.object` are an error naming them; so is an object without an arc long enough.
pub fn arcs(
    path: &Path,
    options: &LoadOptions,
    gap: GapFactor,
    min_samples: usize,
) -> Result<Loaded, LoadError> {
    let mut loaded = objects(path, options)?;
    let mut names: Vec<&str> = loaded
        .ephemerides
        .iter()
        .map(|e| e.object.as_str())
        .collect();
    names.dedup();
    if names.len() > 1 {
        return Err(IngestError::ObjectRequired {
            path: loaded.path.clone(),
            available: names.join(", "),
        }
        .into());
    }
    let object = names.first().map(|s| s.to_string()).unwrap_or_default();
    let mut out = Vec::new();
    let mut longest = 0;
    for e in std::mem::take(&mut loaded.ephemerides) {
        let (arcs, gaps) = e.split_arcs(gap);
        for g in &gaps {
            loaded.warnings.push(format!(
                "{}: gap of {:.3} s after t = {:.3} s: arcs fitted separately",
                loaded.path.display(),
                g.duration_s,
                g.start_s
            ));
        }
        for arc in arcs {
            longest = longest.max(arc.len());
            if arc.len() < min_samples {
                loaded.warnings.push(format!(
                    "{}: arc of {} samples from t = {:.3} s skipped (the fit needs {min_samples})",
                    loaded.path.display(),
                    arc.len(),
                    arc.t_s(0),
                ));
                continue;
            }
            out.push(arc);
        }
    }
    if out.is_empty() {
        return Err(LoadError::NoLongArc {
            path: loaded.path,
            object,
            longest,
            needed: min_samples,
        });
    }
    loaded.ephemerides = out;
    Ok(loaded)
}
