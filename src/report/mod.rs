//! Writing outputs: atomically (completely or not at all), never over an input, with the
//! provenance (tool version, input hashes) that makes a run reproducible.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

pub mod plot;
pub mod tables;

use crate::error::OutputError;

/// The tool version written into every output.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Hex sha256 of a file's bytes.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Refuses `out` when it is one of `inputs` (same file after resolving links).
pub fn guard_inputs(out: &Path, inputs: &[PathBuf]) -> Result<(), OutputError> {
    let out_c = fs::canonicalize(out).ok();
    for input in inputs {
        let same = match (&out_c, fs::canonicalize(input).ok()) {
            (Some(a), Some(b)) => *a == b,
            _ => out == input.as_path(),
        };
        if same {
            return Err(OutputError::WouldOverwriteInput {
                path: out.to_path_buf(),
            });
        }
    }
    Ok(())
}

/// Writes a file atomically: the content goes to a temporary file beside `path`, which is
/// renamed over `path` only when `fill` succeeded and the data reached the disk. On error
/// nothing is left behind.
pub fn write_atomic<F>(path: &Path, fill: F) -> Result<(), OutputError>
where
    F: FnOnce(&mut fs::File) -> Result<(), OutputError>,
{
    write_atomic_all(vec![(path.to_path_buf(), Box::new(fill))])
}

/// A file-filling function for [`write_atomic_all`].
pub type Filler<'a> = Box<dyn FnOnce(&mut fs::File) -> Result<(), OutputError> + 'a>;

/// A [`Filler`] that writes `text` to `path` (an SVG, a JSON report), with the I/O error
/// located at `path`.
pub fn text_file(path: &Path, text: String) -> (PathBuf, Filler<'static>) {
    let at = path.to_path_buf();
    (
        path.to_path_buf(),
        Box::new(move |f| {
            f.write_all(text.as_bytes())
                .map_err(|source| OutputError::Io { path: at, source })
        }),
    )
}

/// Writes several files so that either all appear or none: each is filled into a temporary
/// file beside its destination, and only when all succeeded are they renamed into place.
pub fn write_atomic_all(files: Vec<(PathBuf, Filler<'_>)>) -> Result<(), OutputError> {
    let mut temps: Vec<(PathBuf, PathBuf)> = Vec::new();
    let cleanup = |temps: &[(PathBuf, PathBuf)]| {
        for (tmp, _) in temps {
            let _ = fs::remove_file(tmp);
        }
    };
    for (path, fill) in files {
        let io = |source| OutputError::Io {
            path: path.clone(),
            source,
        };
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".into());
        let tmp = dir.join(format!(".{name}.kappa-tmp-{}", std::process::id()));
        let result = (|| {
            let mut f = fs::File::create(&tmp).map_err(io)?;
            fill(&mut f)?;
            f.flush().map_err(io)?;
            f.sync_all().map_err(io)
        })();
        temps.push((tmp, path.clone()));
        if let Err(e) = result {
            cleanup(&temps);
            return Err(e);
        }
    }
    for (tmp, path) in &temps {
        if let Err(source) = fs::rename(tmp, path) {
            cleanup(&temps);
            return Err(OutputError::Io {
                path: path.clone(),
                source,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.csv");
        let r = write_atomic(&p, |f| {
            f.write_all(b"partial").unwrap();
            Err(OutputError::Unrepresentable {
                path: p.clone(),
                format: "csv".into(),
                reason: "test".into(),
            })
        });
        assert!(r.is_err());
        assert!(!p.exists());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn sha256_known_value() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
