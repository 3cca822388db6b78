//! Where outputs go and how they get there: completely or not at all, never over an input,
//! never replacing a special file. A leaf: it imports nothing of the crate.
//!
//! - `-` is standard output (kappa never creates a file named `-`; write `./-` for that).
//! - A symbolic link is followed: the output replaces the link's final target, and the link
//!   stays a link.
//! - A regular file (or a new name) is replaced atomically: the content is written to a
//!   temporary file beside it, flushed to disk and renamed over it.
//! - A FIFO, a character device or a socket (`/dev/stdout`, `/dev/null`, a named pipe) is
//!   written in place: the content is staged in a temporary file first, so that a failure
//!   while producing it writes nothing, and then copied in.
//!
//! A set of outputs ([`write_atomic_all`]) is staged completely before any destination is
//! touched; then streams are written, then the old regular files are moved aside, the new
//! ones renamed in and the old ones removed. A failure during the commit puts the old files
//! back; a process killed during it leaves some of the new files and none of the old ones
//! beside them: never an old file beside a new one. An output folder ([`OutputDir`]) is
//! swapped as a whole in one atomic exchange of directories (Linux `renameat2`), so a
//! reader sees the old set or the new set.
//!
//! Two outputs on one destination (the same path, two links to one file, `-` and
//! `/dev/stdout`) are refused before any work ([`check_distinct`]).

use std::ffi::OsString;
use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The tool that wrote an output.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Tool {
    pub name: &'static str,
    pub version: &'static str,
}

/// kappa, this version: the tool of every output (the provenance of JSON reports, the first
/// line of CSV tables, an OEM's ORIGINATOR).
pub const TOOL: Tool = Tool {
    name: "kappa",
    version: env!("CARGO_PKG_VERSION"),
};

impl Tool {
    /// The first line of a CSV table: `# kappa VERSION what`.
    pub fn csv_line(&self, what: &str) -> String {
        format!("# {} {} {what}", self.name, self.version)
    }
}

/// Errors while writing outputs.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Writing failed; nothing was left at `path`.
    #[error("{}: cannot write: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The output would overwrite an input.
    #[error("{}: refusing to overwrite an input file", path.display())]
    WouldOverwriteInput { path: PathBuf },
    /// The data cannot be represented in the requested format.
    #[error("{}: cannot write as {format}: {reason}", path.display())]
    Unrepresentable {
        path: PathBuf,
        format: String,
        reason: String,
    },
    /// Two outputs of one run reach one destination.
    #[error(
        "{} and {}: two outputs of one run would go to one file; give each its own path",
        first.display(),
        second.display()
    )]
    SamePath { first: PathBuf, second: PathBuf },
    /// An output file's name is a folder.
    #[error("{}: is a folder; expected a file name for this output", path.display())]
    IsDirectory { path: PathBuf },
    /// An output folder's name is a file or a special file.
    #[error("{}: is not a folder; expected a folder (absent, empty, or a previous run's outputs)", path.display())]
    NotAFolder { path: PathBuf },
    /// The folder an output should go into does not exist or is not a folder.
    #[error("{}: the folder {} does not exist (or is not a folder)", path.display(), folder.display())]
    NoFolder { path: PathBuf, folder: PathBuf },
    /// An output folder holds files kappa did not write; replacing it would lose them.
    #[error(
        "{}: the output folder holds `{found}`, which kappa does not write there (it writes {expected}); choose a new or empty folder",
        path.display()
    )]
    FolderInUse {
        path: PathBuf,
        found: String,
        expected: String,
    },
    /// Symbolic links that do not end.
    #[error("{}: more than {limit} symbolic links to follow (a loop?)", path.display())]
    LinkLoop { path: PathBuf, limit: usize },
}

/// Hex sha256 of a file's bytes.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::{Digest, Sha256};
    let digest = Sha256::digest(bytes);
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// `parse(bytes)` and the hex sha256 of `bytes`, the hash computed alongside the parse on
/// another core (the hash runs at about 1 GB/s with the CPU's SHA extensions; on one core it
/// was a third of `kappa inspect` on a 123-MB CSV).
pub fn parse_and_hash<T: Send>(bytes: &[u8], parse: impl FnOnce(&[u8]) -> T + Send) -> (T, String) {
    rayon::join(|| parse(bytes), || sha256_hex(bytes))
}

/// Symbolic links followed before a destination is given up as a loop (Linux's own limit).
const MAX_LINKS: usize = 40;

/// Fault injection for the tests of atomicity: with `KAPPA_TEST_ABORT_AFTER_RENAMES=N` the
/// process aborts right after the N-th rename of a commit (as a `kill -9` would stop it).
pub const ABORT_AFTER_RENAMES_ENV: &str = "KAPPA_TEST_ABORT_AFTER_RENAMES";

/// Where one output goes, once links are followed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Destination {
    /// Standard output (`-`).
    Stdout,
    /// A regular file, existing or new: replaced atomically by a rename.
    Replace(PathBuf),
    /// A FIFO, device or socket: written in place.
    Stream(PathBuf),
}

impl Destination {
    /// The path to show in messages.
    pub fn display_path(&self) -> PathBuf {
        match self {
            Destination::Stdout => PathBuf::from("-"),
            Destination::Replace(p) | Destination::Stream(p) => p.clone(),
        }
    }
}

/// Is this the name of standard input or output?
pub fn is_std_stream(path: &Path) -> bool {
    path.as_os_str() == "-"
}

fn io_error(path: &Path, source: io::Error) -> OutputError {
    OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Follows symbolic links from `path` to the final name (which need not exist).
fn follow_links(path: &Path) -> Result<PathBuf, OutputError> {
    let mut p = path.to_path_buf();
    for _ in 0..MAX_LINKS {
        match fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let target = fs::read_link(&p).map_err(|e| io_error(&p, e))?;
                p = if target.is_absolute() {
                    target
                } else {
                    p.parent().unwrap_or(Path::new("")).join(target)
                };
            }
            _ => return Ok(p),
        }
    }
    Err(OutputError::LinkLoop {
        path: path.to_path_buf(),
        limit: MAX_LINKS,
    })
}

/// The folder a new file at `path` would go into.
fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Resolves an output path to its destination, refusing a folder or a missing parent
/// folder before any work is done.
pub fn resolve(path: &Path) -> Result<Destination, OutputError> {
    if is_std_stream(path) {
        return Ok(Destination::Stdout);
    }
    let target = follow_links(path)?;
    match fs::metadata(&target) {
        Ok(m) if m.is_dir() => Err(OutputError::IsDirectory {
            path: path.to_path_buf(),
        }),
        Ok(m) if m.is_file() => Ok(Destination::Replace(target)),
        Ok(_) => Ok(Destination::Stream(target)),
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            let dir = parent_dir(&target);
            match fs::metadata(&dir) {
                Ok(m) if m.is_dir() => Ok(Destination::Replace(target)),
                _ => Err(OutputError::NoFolder {
                    path: path.to_path_buf(),
                    folder: dir,
                }),
            }
        }
        Err(e) => Err(io_error(path, e)),
    }
}

/// What identifies a destination: its device and inode when it exists, else its
/// canonical folder and name.
#[derive(Debug, PartialEq, Eq)]
enum Identity {
    Inode(u64, u64),
    Path(PathBuf),
    Stdout,
}

#[cfg(unix)]
fn inode(m: &fs::Metadata) -> Identity {
    use std::os::unix::fs::MetadataExt;
    Identity::Inode(m.dev(), m.ino())
}

fn identity(dest: &Destination) -> Identity {
    match dest {
        Destination::Stdout => {
            #[cfg(unix)]
            {
                use std::os::fd::AsFd;
                if let Ok(fd) = io::stdout().as_fd().try_clone_to_owned()
                    && let Ok(m) = fs::File::from(fd).metadata()
                {
                    return inode(&m);
                }
            }
            Identity::Stdout
        }
        Destination::Replace(p) | Destination::Stream(p) => {
            #[cfg(unix)]
            if let Ok(m) = fs::metadata(p) {
                return inode(&m);
            }
            let dir = fs::canonicalize(parent_dir(p)).unwrap_or_else(|_| parent_dir(p));
            Identity::Path(dir.join(p.file_name().unwrap_or_default()))
        }
    }
}

/// Resolves every output and refuses two that reach one destination (the same path, two
/// links to one file, `-` and `/dev/stdout`), naming both as given.
pub fn check_distinct(outputs: &[&Path]) -> Result<Vec<Destination>, OutputError> {
    let mut seen: Vec<(Identity, &Path)> = Vec::with_capacity(outputs.len());
    let mut dests = Vec::with_capacity(outputs.len());
    for &path in outputs {
        let dest = resolve(path)?;
        let id = identity(&dest);
        if let Some((_, first)) = seen.iter().find(|(other, _)| *other == id) {
            return Err(OutputError::SamePath {
                first: first.to_path_buf(),
                second: path.to_path_buf(),
            });
        }
        seen.push((id, path));
        dests.push(dest);
    }
    Ok(dests)
}

/// Refuses `out` when it is one of `inputs` (the same file after following links; `-` as
/// an input is standard input and never clashes with an output).
pub fn guard_inputs(out: &Path, inputs: &[PathBuf]) -> Result<(), OutputError> {
    if is_std_stream(out) {
        return Ok(());
    }
    let out_id = identity(&resolve(out).unwrap_or(Destination::Replace(out.to_path_buf())));
    for input in inputs.iter().filter(|i| !is_std_stream(i)) {
        let in_id = identity(&Destination::Replace(
            follow_links(input).unwrap_or(input.clone()),
        ));
        if in_id == out_id || out == input.as_path() {
            return Err(OutputError::WouldOverwriteInput {
                path: out.to_path_buf(),
            });
        }
    }
    Ok(())
}

/// A file-filling function for [`write_atomic_all`].
pub type Filler<'a> = Box<dyn FnOnce(&mut fs::File) -> Result<(), OutputError> + Send + 'a>;

/// A [`Filler`] that writes `text` to `path` (an SVG, a JSON report), with the I/O error
/// located at `path`.
pub fn text_file(path: &Path, text: String) -> (PathBuf, Filler<'static>) {
    bytes_file(path, text.into_bytes())
}

/// A [`Filler`] that writes `bytes` to `path` (a PNG), with the I/O error located at `path`.
pub fn bytes_file(path: &Path, bytes: Vec<u8>) -> (PathBuf, Filler<'static>) {
    let at = path.to_path_buf();
    (
        path.to_path_buf(),
        Box::new(move |f| f.write_all(&bytes).map_err(|e| io_error(&at, e))),
    )
}

/// Writes one output completely or not at all (see the module docs).
pub fn write_atomic<F>(path: &Path, fill: F) -> Result<(), OutputError>
where
    F: FnOnce(&mut fs::File) -> Result<(), OutputError> + Send,
{
    write_atomic_all(vec![(path.to_path_buf(), Box::new(fill))])
}

static STAGE_COUNTER: AtomicUsize = AtomicUsize::new(0);

/// A fresh name `.NAME.kappa-WHAT-PID-N` in `dir`.
fn sibling_name(dir: &Path, name: &std::ffi::OsStr, what: &str) -> PathBuf {
    let n = STAGE_COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut s = OsString::from(".");
    s.push(name);
    s.push(format!(".kappa-{what}-{}-{n}", std::process::id()));
    dir.join(s)
}

/// A staged output: its content in a temporary file, and where it goes.
struct Staged {
    dest: Destination,
    temp: PathBuf,
    shown: PathBuf,
}

fn stage(path: &Path, dest: Destination, fill: Filler<'_>) -> Result<Staged, OutputError> {
    let temp = match &dest {
        Destination::Replace(p) => sibling_name(
            &parent_dir(p),
            p.file_name().unwrap_or_else(|| "out".as_ref()),
            "tmp",
        ),
        Destination::Stdout | Destination::Stream(_) => {
            sibling_name(&std::env::temp_dir(), "stage".as_ref(), "stage")
        }
    };
    let staged = Staged {
        dest,
        temp,
        shown: path.to_path_buf(),
    };
    let result = (|| {
        let mut f = fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&staged.temp)
            .map_err(|e| io_error(path, e))?;
        fill(&mut f)?;
        f.flush().map_err(|e| io_error(path, e))?;
        if matches!(staged.dest, Destination::Replace(_)) {
            f.sync_all().map_err(|e| io_error(path, e))?;
        }
        Ok(())
    })();
    match result {
        Ok(()) => Ok(staged),
        Err(e) => {
            let _ = fs::remove_file(&staged.temp);
            Err(e)
        }
    }
}

/// Copies a staged stream output to its destination.
fn deliver_stream(s: &Staged) -> Result<(), OutputError> {
    let mut src = fs::File::open(&s.temp).map_err(|e| io_error(&s.shown, e))?;
    match &s.dest {
        Destination::Stdout => {
            let out = io::stdout();
            let mut lock = out.lock();
            io::copy(&mut src, &mut lock).map_err(|e| io_error(&s.shown, e))?;
            lock.flush().map_err(|e| io_error(&s.shown, e))
        }
        Destination::Stream(p) => {
            let mut dst = fs::OpenOptions::new()
                .write(true)
                .open(p)
                .map_err(|e| io_error(&s.shown, e))?;
            io::copy(&mut src, &mut dst).map_err(|e| io_error(&s.shown, e))?;
            dst.flush().map_err(|e| io_error(&s.shown, e))
        }
        Destination::Replace(_) => Ok(()),
    }
}

/// The rename counter behind [`ABORT_AFTER_RENAMES_ENV`].
struct RenameFault {
    abort_after: Option<usize>,
    done: usize,
}

impl RenameFault {
    fn from_env() -> Self {
        RenameFault {
            abort_after: std::env::var(ABORT_AFTER_RENAMES_ENV)
                .ok()
                .and_then(|v| v.parse().ok()),
            done: 0,
        }
    }

    fn renamed(&mut self) {
        self.done += 1;
        if self.abort_after == Some(self.done) {
            std::process::abort();
        }
    }
}

/// Writes several outputs so that either all appear or none (see the module docs).
pub fn write_atomic_all(files: Vec<(PathBuf, Filler<'_>)>) -> Result<(), OutputError> {
    let paths: Vec<&Path> = files.iter().map(|(p, _)| p.as_path()).collect();
    let dests = check_distinct(&paths)?;
    let mut staged: Vec<Staged> = Vec::with_capacity(files.len());
    let discard = |staged: &[Staged]| {
        for s in staged {
            let _ = fs::remove_file(&s.temp);
        }
    };
    for ((path, fill), dest) in files.into_iter().zip(dests) {
        match stage(&path, dest, fill) {
            Ok(s) => staged.push(s),
            Err(e) => {
                discard(&staged);
                return Err(e);
            }
        }
    }
    // Streams first: they cannot be taken back, so nothing else has changed if one fails.
    for s in staged
        .iter()
        .filter(|s| !matches!(s.dest, Destination::Replace(_)))
    {
        if let Err(e) = deliver_stream(s) {
            discard(&staged);
            return Err(e);
        }
    }
    let result = commit_replacements(&staged);
    discard(&staged);
    result
}

/// Moves the old files aside, renames the new ones in and removes the old ones; on a
/// failure, puts the old ones back.
fn commit_replacements(staged: &[Staged]) -> Result<(), OutputError> {
    let mut fault = RenameFault::from_env();
    let targets: Vec<(&Staged, &Path)> = staged
        .iter()
        .filter_map(|s| match &s.dest {
            Destination::Replace(p) => Some((s, p.as_path())),
            _ => None,
        })
        .collect();
    // With one file the rename alone is atomic; with several the old ones go first, so that
    // an interrupted commit never leaves an old file beside a new one.
    let mut aside: Vec<(PathBuf, &Path)> = Vec::new();
    let restore = |aside: &[(PathBuf, &Path)]| {
        for (old, p) in aside {
            let _ = fs::rename(old, p);
        }
    };
    if targets.len() > 1 {
        for (s, p) in &targets {
            if fs::symlink_metadata(p).is_ok() {
                let old = sibling_name(&parent_dir(p), p.file_name().unwrap_or_default(), "old");
                if let Err(e) = fs::rename(p, &old) {
                    restore(&aside);
                    return Err(io_error(&s.shown, e));
                }
                fault.renamed();
                aside.push((old, p));
            }
        }
    }
    let mut placed: Vec<&Path> = Vec::new();
    for (s, p) in &targets {
        if let Err(e) = fs::rename(&s.temp, p) {
            for q in &placed {
                let _ = fs::remove_file(q);
            }
            restore(&aside);
            return Err(io_error(&s.shown, e));
        }
        fault.renamed();
        placed.push(p);
    }
    for (old, _) in &aside {
        let _ = fs::remove_file(old);
    }
    Ok(())
}

/// An output folder checked before any work: absent (it will be created), empty, or
/// holding only files of the names kappa writes there (a previous run's set, which is
/// replaced as a whole).
#[derive(Debug, Clone)]
pub struct OutputDir {
    /// The folder as the user named it.
    pub shown: PathBuf,
    /// The folder after following links: where the swap happens.
    target: PathBuf,
    /// The names kappa may find there.
    names: Vec<String>,
}

impl OutputDir {
    /// Checks `dir` as an output folder for files named `names`; refuses a file in the way,
    /// a folder holding anything else, or a missing parent folder.
    pub fn prepare(dir: &Path, names: &[&str]) -> Result<OutputDir, OutputError> {
        let target = follow_links(dir)?;
        let out = OutputDir {
            shown: dir.to_path_buf(),
            target,
            names: names.iter().map(|s| s.to_string()).collect(),
        };
        out.check()?;
        Ok(out)
    }

    /// The path of one file of the set, as the user would name it.
    pub fn file(&self, name: &str) -> PathBuf {
        self.shown.join(name)
    }

    fn check(&self) -> Result<(), OutputError> {
        match fs::metadata(&self.target) {
            Ok(m) if m.is_dir() => {
                let entries = fs::read_dir(&self.target).map_err(|e| io_error(&self.shown, e))?;
                for entry in entries {
                    let entry = entry.map_err(|e| io_error(&self.shown, e))?;
                    let name = entry.file_name().to_string_lossy().into_owned();
                    let is_file = entry.file_type().map(|t| t.is_file()).unwrap_or(false);
                    if !(is_file && self.names.contains(&name)) {
                        return Err(OutputError::FolderInUse {
                            path: self.shown.clone(),
                            found: name,
                            expected: self.names.join(", "),
                        });
                    }
                }
                Ok(())
            }
            Ok(_) => Err(OutputError::NotAFolder {
                path: self.shown.clone(),
            }),
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                // The nearest existing ancestor must be a folder; the rest is created.
                let mut up = parent_dir(&self.target);
                loop {
                    match fs::metadata(&up) {
                        Ok(m) if m.is_dir() => return Ok(()),
                        Ok(_) => {
                            return Err(OutputError::NoFolder {
                                path: self.shown.clone(),
                                folder: up,
                            });
                        }
                        Err(_) => match up.parent() {
                            Some(p) if !p.as_os_str().is_empty() => up = p.to_path_buf(),
                            _ => return Ok(()),
                        },
                    }
                }
            }
            Err(e) => Err(io_error(&self.shown, e)),
        }
    }

    /// Writes the set into a fresh folder beside the target and swaps it in whole.
    pub fn write(&self, files: Vec<(&str, Filler<'_>)>) -> Result<(), OutputError> {
        for (name, _) in &files {
            debug_assert!(self.names.iter().any(|n| n == name), "{name} not declared");
        }
        // The world may have changed while the analysis ran.
        self.check()?;
        let parent = parent_dir(&self.target);
        fs::create_dir_all(&parent).map_err(|e| io_error(&self.shown, e))?;
        let stage_dir = sibling_name(
            &parent,
            self.target.file_name().unwrap_or_else(|| "out".as_ref()),
            "tmp",
        );
        fs::create_dir(&stage_dir).map_err(|e| io_error(&self.shown, e))?;
        // The files are independent: filled (formatted, written, synced) in parallel.
        let filled = (|| {
            use rayon::prelude::*;
            files.into_par_iter().try_for_each(|(name, fill)| {
                let path = stage_dir.join(name);
                let mut f = fs::OpenOptions::new()
                    .write(true)
                    .create_new(true)
                    .open(&path)
                    .map_err(|e| io_error(&self.file(name), e))?;
                fill(&mut f)?;
                f.flush().map_err(|e| io_error(&self.file(name), e))?;
                f.sync_all().map_err(|e| io_error(&self.file(name), e))
            })?;
            sync_dir(&stage_dir);
            Ok(())
        })();
        if let Err(e) = filled {
            let _ = fs::remove_dir_all(&stage_dir);
            return Err(e);
        }
        let mut fault = RenameFault::from_env();
        let swapped = if fs::symlink_metadata(&self.target).is_ok() {
            exchange(&stage_dir, &self.target, &mut fault)
        } else {
            fs::rename(&stage_dir, &self.target).map(|()| fault.renamed())
        };
        match swapped {
            Ok(()) => {
                // The stage folder now holds the previous set (or nothing).
                let _ = fs::remove_dir_all(&stage_dir);
                sync_dir(&parent);
                Ok(())
            }
            Err(e) => {
                let _ = fs::remove_dir_all(&stage_dir);
                Err(io_error(&self.shown, e))
            }
        }
    }
}

fn sync_dir(dir: &Path) {
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

/// Swaps two folders in one step (Linux `renameat2(RENAME_EXCHANGE)`); elsewhere, or on a
/// file system without it, in two renames.
fn exchange(a: &Path, b: &Path, fault: &mut RenameFault) -> io::Result<()> {
    #[cfg(target_os = "linux")]
    {
        use std::ffi::CString;
        use std::os::unix::ffi::OsStrExt;
        let ca = CString::new(a.as_os_str().as_bytes())?;
        let cb = CString::new(b.as_os_str().as_bytes())?;
        // SAFETY: two valid NUL-terminated paths relative to the working directory.
        let rc = unsafe {
            libc::renameat2(
                libc::AT_FDCWD,
                ca.as_ptr(),
                libc::AT_FDCWD,
                cb.as_ptr(),
                libc::RENAME_EXCHANGE,
            )
        };
        if rc == 0 {
            fault.renamed();
            return Ok(());
        }
        let err = io::Error::last_os_error();
        if !matches!(err.raw_os_error(), Some(libc::EINVAL) | Some(libc::ENOSYS)) {
            return Err(err);
        }
    }
    // Two renames: the old folder aside, the new one in, the old one to the stage name.
    let parent = parent_dir(b);
    let old = sibling_name(&parent, b.file_name().unwrap_or_default(), "old");
    fs::rename(b, &old)?;
    fault.renamed();
    if let Err(e) = fs::rename(a, b) {
        let _ = fs::rename(&old, b);
        return Err(e);
    }
    fault.renamed();
    fs::rename(&old, a)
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
    fn a_symlink_stays_a_link_and_its_target_is_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("real.csv");
        let link = dir.path().join("link.csv");
        fs::write(&target, "old").unwrap();
        std::os::unix::fs::symlink("real.csv", &link).unwrap();
        write_atomic(&link, |f| {
            f.write_all(b"new").map_err(|e| io_error(&link, e))
        })
        .unwrap();
        assert!(
            fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(fs::read_to_string(&target).unwrap(), "new");
        // A dangling link: its target is created.
        let dangling = dir.path().join("dangling.csv");
        std::os::unix::fs::symlink("made.csv", &dangling).unwrap();
        write_atomic(&dangling, |f| {
            f.write_all(b"x").map_err(|e| io_error(&dangling, e))
        })
        .unwrap();
        assert_eq!(
            fs::read_to_string(dir.path().join("made.csv")).unwrap(),
            "x"
        );
        assert!(
            fs::symlink_metadata(&dangling)
                .unwrap()
                .file_type()
                .is_symlink()
        );
    }

    #[test]
    fn a_link_loop_is_an_error_not_a_hang() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a");
        let b = dir.path().join("b");
        std::os::unix::fs::symlink(&b, &a).unwrap();
        std::os::unix::fs::symlink(&a, &b).unwrap();
        assert!(matches!(resolve(&a), Err(OutputError::LinkLoop { .. })));
    }

    #[test]
    fn two_names_of_one_file_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.csv");
        fs::write(&p, "").unwrap();
        let link = dir.path().join("y.csv");
        std::os::unix::fs::symlink(&p, &link).unwrap();
        let dotted = dir.path().join(".").join("x.csv");
        for other in [&p, &link, &dotted] {
            assert!(matches!(
                check_distinct(&[&p, other]),
                Err(OutputError::SamePath { .. })
            ));
        }
        // Two new names in one folder, spelled differently.
        let n1 = dir.path().join("new.csv");
        let n2 = dir.path().join("sub/../new.csv");
        fs::create_dir(dir.path().join("sub")).unwrap();
        assert!(check_distinct(&[&n1, &n2]).is_err());
        assert!(check_distinct(&[&n1, &p]).is_ok());
    }

    #[test]
    fn a_folder_or_a_missing_folder_is_refused_before_work() {
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(
            resolve(dir.path()),
            Err(OutputError::IsDirectory { .. })
        ));
        assert!(matches!(
            resolve(&dir.path().join("nope/x.csv")),
            Err(OutputError::NoFolder { .. })
        ));
    }

    #[test]
    fn an_output_folder_with_foreign_files_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        fs::create_dir(&out).unwrap();
        fs::write(out.join("accel.csv"), "old").unwrap();
        assert!(OutputDir::prepare(&out, &["accel.csv"]).is_ok());
        fs::write(out.join("notes.txt"), "mine").unwrap();
        assert!(matches!(
            OutputDir::prepare(&out, &["accel.csv"]),
            Err(OutputError::FolderInUse { .. })
        ));
        let file = dir.path().join("file");
        fs::write(&file, "").unwrap();
        assert!(matches!(
            OutputDir::prepare(&file, &["accel.csv"]),
            Err(OutputError::NotAFolder { .. })
        ));
    }

    fn fill(bytes: &'static [u8]) -> Filler<'static> {
        Box::new(move |f: &mut fs::File| {
            f.write_all(bytes).map_err(|e| io_error(Path::new("t"), e))
        })
    }

    #[test]
    fn an_output_folder_is_swapped_whole() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("a/b/out");
        let names = ["one.txt", "two.txt"];
        let set = OutputDir::prepare(&out, &names).unwrap();
        set.write(vec![("one.txt", fill(b"1")), ("two.txt", fill(b"2"))])
            .unwrap();
        assert_eq!(fs::read_to_string(out.join("two.txt")).unwrap(), "2");
        // A second set with one file fewer replaces the first whole.
        let set = OutputDir::prepare(&out, &names).unwrap();
        set.write(vec![("one.txt", fill(b"new"))]).unwrap();
        assert_eq!(fs::read_to_string(out.join("one.txt")).unwrap(), "new");
        assert!(!out.join("two.txt").exists());
        // Nothing is left beside it.
        let left: Vec<_> = fs::read_dir(dir.path().join("a/b")).unwrap().collect();
        assert_eq!(left.len(), 1);
    }
}
