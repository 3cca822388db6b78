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
    let read = read(path, options)?;
    if options.to_inertial {
        to_inertial(read, options.eop.as_ref())
    } else {
        Ok(read)
    }
}

/// Reads `path` and picks `options.object` (or keeps every object), in the file's frames.
pub fn read(path: &Path, options: &LoadOptions) -> Result<Loaded, LoadError> {
    let bytes = crate::input::read_input(path).map_err(IngestError::from)?;
    let shown = crate::input::shown(path);
    let (read, sha256) =
        crate::output::parse_and_hash(&bytes, |b| ephemeris::read_bytes(&shown, b, &options.read));
    let read = read?;
    drop(bytes);
    let format = read.format;
    let warnings = read.warnings.clone();
    let chosen = ephemeris::select(read, options.object.as_deref(), &shown)?;
    Ok(Loaded {
        path: shown,
        sha256,
        format,
        ephemerides: chosen,
        warnings,
        notes: Vec::new(),
    })
}

/// Earth-fixed states of `loaded` rotated to the GCRF with `eop` (a note per object
/// rotated; the warnings of a missing table).
pub fn to_inertial(mut loaded: Loaded, eop: Option<&EopTable>) -> Result<Loaded, LoadError> {
    if !loaded
        .ephemerides
        .iter()
        .any(|e| e.frame.kind == FrameKind::EarthFixed)
    {
        return Ok(loaded);
    }
    let mut rotated = Vec::with_capacity(loaded.ephemerides.len());
    for e in &loaded.ephemerides {
        let (i, note) = e.to_inertial(eop)?;
        loaded.warnings.extend(note.warnings);
        if e.frame.kind == FrameKind::EarthFixed {
            loaded.notes.push(format!(
                "{}: {} rotated from {} to GCRF",
                loaded.path.display(),
                e.object,
                e.frame.name
            ));
        }
        rotated.push(i);
    }
    loaded.ephemerides = rotated;
    Ok(loaded)
}

/// The objects of `loaded` in order of first appearance, each with its ephemerides (an
/// OEM may give one object several segments) and the file's path, hash and format; the
/// file's warnings and notes stay with the first.
pub fn by_object(mut loaded: Loaded) -> Vec<Loaded> {
    let mut out: Vec<Loaded> = Vec::new();
    let (mut warnings, mut notes) = (
        std::mem::take(&mut loaded.warnings),
        std::mem::take(&mut loaded.notes),
    );
    for e in std::mem::take(&mut loaded.ephemerides) {
        match out.iter_mut().find(|l| l.ephemerides[0].object == e.object) {
            Some(l) => l.ephemerides.push(e),
            None => out.push(Loaded {
                path: loaded.path.clone(),
                sha256: loaded.sha256.clone(),
                format: loaded.format,
                ephemerides: vec![e],
                warnings: std::mem::take(&mut warnings),
                notes: std::mem::take(&mut notes),
            }),
        }
    }
    out
}

/// The object names of `loaded`, each once, in order of first appearance.
pub fn object_names(loaded: &Loaded) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for e in &loaded.ephemerides {
        if !names.contains(&e.object) {
            names.push(e.object.clone());
        }
    }
    names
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
    // Several objects are refused before any of them is rotated (an SP3 of a constellation
    // would otherwise warn once per satellite first).
    let loaded = read(path, options)?;
    let names = object_names(&loaded);
    if names.len() > 1 {
        return Err(IngestError::ObjectRequired {
            path: loaded.path.clone(),
            available: names.join(", "),
        }
        .into());
    }
    let loaded = if options.to_inertial {
        to_inertial(loaded, options.eop.as_ref())?
    } else {
        loaded
    };
    split(loaded, gap, min_samples)
}

/// One object's ephemerides `loaded` split into arcs at gaps longer than `gap` median
/// steps; arcs shorter than `min_samples` are left out with a warning, and none long enough
/// is an error.
pub fn split(mut loaded: Loaded, gap: GapFactor, min_samples: usize) -> Result<Loaded, LoadError> {
    let object = object_names(&loaded).into_iter().next().unwrap_or_default();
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
