//! Errors of the ingest stage.

use std::path::PathBuf;

use crate::input::{InputError, ReadError};

/// Errors of the ingest stage.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A located problem in the file's content.
    #[error("{0}")]
    Input(Box<InputError>),
    /// Fewer samples than the requested stage needs.
    #[error(
        "{}: object {object}: {found} samples, but {purpose} needs at least {needed}",
        path.display()
    )]
    TooFewSamples {
        path: PathBuf,
        object: String,
        found: usize,
        needed: usize,
        purpose: String,
    },
    /// The file holds several objects and the command needs one.
    #[error("{}: holds several objects; pass --object with one of: {available}", path.display())]
    ObjectRequired { path: PathBuf, available: String },
    /// The requested object is not in the file.
    #[error("{}: no object `{object}`; the file holds: {available}", path.display())]
    NoSuchObject {
        path: PathBuf,
        object: String,
        available: String,
    },
}

impl From<InputError> for IngestError {
    fn from(e: InputError) -> Self {
        IngestError::Input(Box::new(e))
    }
}

impl IngestError {
    /// The located input error, if this is one.
    pub fn input(&self) -> Option<&InputError> {
        match self {
            IngestError::Input(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ReadError> for IngestError {
    fn from(e: ReadError) -> Self {
        match e {
            ReadError::Io { path, source } => IngestError::Io { path, source },
            ReadError::Input(b) => IngestError::Input(b),
        }
    }
}
