//! Reading an input's bytes: a file, or standard input for `-`, with bounds so that an
//! endless stream (`/dev/zero`, `yes`) is an error and not a machine out of memory.
//!
//! Bounds (each reader adds its own, tighter, per-line bound):
//! - [`MAX_INPUT_BYTES`]: 4 GiB per input (a 7-column CSV of 3e7 samples; kappa holds
//!   about 60 bytes per sample beside the file's bytes);
//! - [`MAX_LINE_BYTES`]: 64 MiB without a line end (an XML OEM may be one long line).

use std::io::Read;
use std::path::Path;

use crate::error::{IngestError, InputError, InputErrorKind};

/// The largest input kappa reads, bytes.
pub const MAX_INPUT_BYTES: u64 = 4 << 30;

/// The longest run of bytes without a line end that kappa reads, bytes.
pub const MAX_LINE_BYTES: usize = 64 << 20;

/// Is `path` the name of standard input (`-`)?
pub fn is_stdin(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// The name shown in messages for an input (`<stdin>` for `-`).
pub fn shown(path: &Path) -> std::path::PathBuf {
    if is_stdin(path) {
        "<stdin>".into()
    } else {
        path.to_path_buf()
    }
}

/// Reads the whole input at `path` (`-`: standard input) within the bounds above.
pub fn read_input(path: &Path) -> Result<Vec<u8>, IngestError> {
    let io = |source| IngestError::Io {
        path: shown(path),
        source,
    };
    if is_stdin(path) {
        let stdin = std::io::stdin();
        return read_bounded(path, stdin.lock(), None);
    }
    let file = std::fs::File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if meta.is_dir() {
        return Err(InputError::new(
            InputErrorKind::Unsupported,
            path,
            0,
            None,
            "a folder",
            "a file",
        )
        .into());
    }
    let hint = meta.is_file().then_some(meta.len());
    if let Some(len) = hint
        && len > MAX_INPUT_BYTES
    {
        return Err(too_large(path, len));
    }
    read_bounded(path, file, hint)
}

/// Reads a text input (a scenario, a capability, an EOP table) within the bounds above.
pub fn read_input_text(path: &Path, expected: &str) -> Result<String, IngestError> {
    let bytes = read_input(path)?;
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let bytes = e.as_bytes();
        let line = bytes[..at].iter().filter(|&&b| b == b'\n').count() + 1;
        InputError::new(
            InputErrorKind::Malformed,
            shown(path),
            line,
            None,
            format!("byte 0x{:02x} at offset {at}", bytes[at]),
            format!("UTF-8 text ({expected})"),
        )
        .into()
    })
}

fn too_large(path: &Path, len: u64) -> IngestError {
    InputError::new(
        InputErrorKind::Unsupported,
        shown(path),
        0,
        None,
        format!("{len} bytes or more"),
        format!("an input of at most {MAX_INPUT_BYTES} bytes"),
    )
    .into()
}

fn read_bounded<R: Read>(path: &Path, mut r: R, hint: Option<u64>) -> Result<Vec<u8>, IngestError> {
    let mut out: Vec<u8> = Vec::with_capacity(hint.map_or(1 << 16, |n| n as usize + 1));
    let mut chunk = vec![0u8; 1 << 20];
    // Bytes since the last line end, and the line number it is on.
    let mut run = 0usize;
    let mut lines = 1usize;
    loop {
        let n = match r.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(source) => {
                return Err(IngestError::Io {
                    path: shown(path),
                    source,
                });
            }
        };
        let part = &chunk[..n];
        match memchr::memrchr(b'\n', part) {
            Some(last) => {
                let first = memchr::memchr(b'\n', part).unwrap_or(last);
                if run + first > MAX_LINE_BYTES {
                    return Err(long_line(path, lines));
                }
                lines += memchr::memchr_iter(b'\n', part).count();
                run = n - last - 1;
            }
            None => run += n,
        }
        if run > MAX_LINE_BYTES {
            return Err(long_line(path, lines));
        }
        if out.len() as u64 + n as u64 > MAX_INPUT_BYTES {
            return Err(too_large(path, out.len() as u64 + n as u64));
        }
        out.extend_from_slice(part);
    }
    Ok(out)
}

fn long_line(path: &Path, line: usize) -> IngestError {
    InputError::new(
        InputErrorKind::Malformed,
        shown(path),
        line,
        None,
        format!("more than {MAX_LINE_BYTES} bytes without a line end"),
        "lines of text (is this a binary file or an endless stream such as /dev/zero?)",
    )
    .into()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_line_is_refused_with_its_line() {
        // 2 lines, then zeros without end.
        let head = b"a\nb\n".to_vec();
        let endless = std::io::Cursor::new(head).chain(std::io::repeat(0));
        let e = read_bounded(Path::new("zero"), endless, None).unwrap_err();
        let input = e.input().expect("located");
        assert_eq!(input.line, 3);
        assert!(input.text.contains("without a line end"));
    }

    #[test]
    fn lines_inside_the_bound_are_read_whole() {
        let text = "x,y\n".repeat(300_000);
        let got = read_bounded(Path::new("t"), text.as_bytes(), None).unwrap();
        assert_eq!(got, text.as_bytes());
    }
}
