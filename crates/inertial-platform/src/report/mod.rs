//! Writing results: CSV trajectories and datasets ([`csv`]), the JSON run summary
//! ([`summary`]), dataset metadata ([`metadata`]) and SVG/PNG plots (`plot`, feature `plots`).
//!
//! Files are written through [`OutputDir`]: the directory is created and probed for writing
//! before any work starts, and every file is written to a temporary name in the same directory,
//! flushed to disk and renamed into place, so a failure or a crash never leaves a partial file
//! under the final name (and the temporary files a killed run left there are removed by the
//! next run that writes into the directory, those of a live run never). Sets of files that
//! belong together are built in an [`atomic::StagedDir`] and swapped in whole.

pub mod atomic;
pub mod csv;
mod error;
pub mod metadata;
#[cfg(feature = "plots")]
pub mod plot;
pub mod summary;

pub use error::ReportError;

use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

/// `Result` with [`ReportError`].
pub type Result<T> = std::result::Result<T, ReportError>;

/// Longest wait of a set's commit for another run's commit into the same directory (which
/// takes milliseconds: a few removes, renames and flushes): a run stopped while it commits
/// (SIGSTOP) must not hold every other run forever.
const SET_LOCK_WAIT: std::time::Duration = std::time::Duration::from_secs(10);

/// An advisory lock (`flock` on Unix) on the directory `dir` itself, held while a set of files
/// replaces the set of an earlier run, so that two runs committing into the same directory at
/// once put their sets in one after the other: the directory ends with the whole set of the
/// later one. Before, the removes and renames of two `faults` runs could interleave and leave
/// the `faults.md` of one beside the `faults.csv` and `faults.json` of the other (1 of 40
/// pairs started together, 2026-12-25 10:10 UTC).
///
/// Best effort, never an error: where the directory cannot be opened or locked (Windows, a
/// network file system whose locks need a file open for writing) or the lock stays taken for
/// [`SET_LOCK_WAIT`], the set is committed without it, as before.
fn lock_for_set(dir: &Path) -> Option<fs::File> {
    let file = fs::File::open(dir).ok()?;
    let deadline = std::time::Instant::now() + SET_LOCK_WAIT;
    loop {
        match file.try_lock() {
            Ok(()) => return Some(file),
            Err(fs::TryLockError::WouldBlock) if std::time::Instant::now() < deadline => {
                std::thread::sleep(std::time::Duration::from_millis(2));
            }
            Err(_) => return None,
        }
    }
}

/// A writer of one file's contents, for [`OutputDir::write_all_atomic`].
pub type FileWriter<'a> = &'a mut dyn FnMut(&mut dyn Write) -> io::Result<()>;

/// Reads the whole of `path`, which must be a regular file (a symbolic link to one is
/// followed). A directory, a FIFO, a socket or a device is refused before it is opened: opening
/// a FIFO blocks until some other process writes to it, and a device such as `/dev/zero` or
/// `/dev/urandom` never ends, so reading one would hang or fill the memory. The file type is
/// checked again on the opened file (a file replaced by another kind in between is refused
/// too).
///
/// # Errors
/// The `io::Error` of the file system; [`io::ErrorKind::InvalidInput`] saying what the path is
/// ("a directory", "a FIFO (named pipe)", ...) when it is no regular file.
pub fn read_regular_file(path: &Path) -> io::Result<Vec<u8>> {
    use std::io::Read;
    let check = |kind: fs::FileType| {
        if kind.is_file() {
            Ok(())
        } else {
            Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "it is {}, not a regular file (only regular files are read)",
                    file_kind(kind)
                ),
            ))
        }
    };
    check(fs::metadata(path)?.file_type())?;
    let mut file = fs::File::open(path)?;
    check(file.metadata()?.file_type())?;
    let mut bytes = Vec::new();
    file.read_to_end(&mut bytes)?;
    Ok(bytes)
}

/// What a file that is no regular file is, for [`read_regular_file`]'s error.
fn file_kind(kind: fs::FileType) -> &'static str {
    if kind.is_dir() {
        return "a directory";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if kind.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if kind.is_socket() {
            return "a socket";
        }
        if kind.is_char_device() {
            return "a character device";
        }
        if kind.is_block_device() {
            return "a block device";
        }
    }
    "a special file"
}

/// Finished temporary files waiting to be renamed into place together by
/// [`OutputDir::commit_all`].
#[derive(Debug, Default)]
pub struct Staged {
    files: Vec<(PathBuf, String)>,
}

impl Staged {
    /// Adds the temporary file `temp` that becomes `name`.
    pub fn push(&mut self, temp: PathBuf, name: &str) {
        self.files.push((temp, name.to_owned()));
    }

    /// Removes every staged temporary file (after a failure).
    pub fn discard(&mut self) {
        for (temp, _) in self.files.drain(..) {
            let _ = fs::remove_file(temp);
        }
    }
}

/// A directory checked to be writable, in which files are written atomically.
///
/// The temporary files belong to a claim (`atomic::TempClaim`: named `.tmp-TOKEN-NAME`, and
/// a lock file `.tmp-TOKEN.lock` held locked while they exist), taken when the first is named
/// and released (the lock file removed) once a commit leaves none; clones share it. A process
/// killed while writing leaves its claim unlocked: the next [`OutputDir::prepare`] of the
/// directory removes its files (`atomic::sweep_dead_temporaries`).
#[derive(Debug, Clone)]
pub struct OutputDir {
    path: PathBuf,
    claim: Arc<Mutex<Option<atomic::TempClaim>>>,
}

impl PartialEq for OutputDir {
    fn eq(&self, other: &Self) -> bool {
        self.path == other.path
    }
}

impl Eq for OutputDir {}

impl OutputDir {
    /// Creates `path` (and its parents) if needed, removes the temporary files a killed run
    /// left there (those of a live run stay) and checks that a file can be written in it.
    ///
    /// # Errors
    /// [`ReportError::Io`] naming the path when it is empty, or cannot be created or written.
    pub fn prepare(path: impl Into<PathBuf>) -> Result<Self> {
        let path = path.into();
        atomic::check_not_empty(&path)?;
        fs::create_dir_all(&path).map_err(|source| {
            atomic::not_a_directory(&path).unwrap_or_else(|| ReportError::Io {
                action: "cannot create output directory",
                path: path.clone(),
                source,
            })
        })?;
        atomic::sweep_dead_temporaries(&path);
        let probe = path.join(format!(".inertial-platform-probe-{}", std::process::id()));
        fs::write(&probe, b"").map_err(|source| ReportError::Io {
            action: "cannot write in output directory",
            path: path.clone(),
            source,
        })?;
        // Best effort: a probe that cannot be removed is harmless.
        let _ = fs::remove_file(&probe);
        Ok(Self {
            path,
            claim: Arc::default(),
        })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The path of `name` inside the directory.
    pub fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// The temporary path used while `name` is written (hidden, `.tmp-TOKEN-NAME`, the same
    /// extension as `name`, so backends that pick the format from the extension still work).
    /// Takes this directory's claim on its temporary files if it holds none.
    pub fn temp_file(&self, name: &str) -> PathBuf {
        let mut claim = self.claim.lock().unwrap_or_else(PoisonError::into_inner);
        claim
            .get_or_insert_with(|| atomic::TempClaim::acquire(&self.path))
            .temp_path(name)
    }

    /// Releases the claim on the temporary files (removing its lock file) when none is left,
    /// so a directory staged for a swap holds only the final files.
    fn release_claim_if_done(&self) {
        let mut claim = self.claim.lock().unwrap_or_else(PoisonError::into_inner);
        if claim.as_ref().is_some_and(|c| !c.has_temporaries()) {
            *claim = None;
        }
    }

    /// Writes `name` through `write` to a temporary file, then renames it into place; returns
    /// the final path.
    ///
    /// # Errors
    /// [`ReportError::Io`] naming the file.
    pub fn write_atomic(
        &self,
        name: &str,
        write: impl FnOnce(&mut dyn Write) -> io::Result<()>,
    ) -> Result<PathBuf> {
        let temp = self.write_temp(name, write)?;
        self.commit(&temp, name)
    }

    /// Writes several files, each through its writer to a temporary file; only when all are
    /// complete are they renamed into place (in order). Returns the final paths.
    ///
    /// If a write fails, every temporary file is removed and no final name is touched. If a
    /// rename fails, the files already renamed by this call are removed again.
    ///
    /// # Errors
    /// [`ReportError::Io`] naming the file that failed.
    pub fn write_all_atomic<const N: usize>(
        &self,
        files: [(&str, FileWriter<'_>); N],
    ) -> Result<[PathBuf; N]> {
        let mut staged = Staged::default();
        for (name, write) in files {
            let temp = self.write_temp(name, write).inspect_err(|_| {
                staged.discard();
                self.release_claim_if_done();
            })?;
            staged.push(temp, name);
        }
        let done = self.commit_all(staged)?;
        // `done` holds exactly N paths here.
        done.try_into().map_err(|_| ReportError::Io {
            action: "cannot write",
            path: self.path.clone(),
            source: io::Error::other("internal: file count mismatch"),
        })
    }

    /// Writes `name` through `write` to its temporary file (removed again on failure) and
    /// returns that file, not yet renamed; see [`OutputDir::commit_all`].
    ///
    /// # Errors
    /// [`ReportError::Io`] naming the final file.
    pub fn write_temp(
        &self,
        name: &str,
        write: impl FnOnce(&mut dyn Write) -> io::Result<()>,
    ) -> Result<PathBuf> {
        let temp = self.temp_file(name);
        atomic::write_synced(&temp, write).map_err(|source| {
            // The failed temporary file is gone: nothing else may be left of this claim.
            self.release_claim_if_done();
            ReportError::Io {
                action: "cannot write",
                path: self.file(name),
                source,
            }
        })?;
        Ok(temp)
    }

    /// Renames every staged file into place, in order; returns the final paths. If a rename
    /// fails, the files this call already renamed and the remaining temporary files are
    /// removed, so either all files appear or none.
    ///
    /// A set of several files replaces the files of an earlier run under the same names: those
    /// are removed first (and the directory flushed), so a crash between the renames leaves
    /// files of the new run and missing ones, never a new file beside an old one of another
    /// run (before, a SIGKILL there left e.g. a new `faults.md` beside the old `faults.json`).
    /// Two runs committing sets into the directory at once take turns (a lock on the
    /// directory, `lock_for_set`): it ends with the whole set of one of them.
    ///
    /// # Errors
    /// [`ReportError::Io`] naming the file that failed.
    pub fn commit_all(&self, staged: Staged) -> Result<Vec<PathBuf>> {
        let done = self.replace_all(staged);
        self.release_claim_if_done();
        done
    }

    /// [`OutputDir::commit_all`] but the claim's release.
    fn replace_all(&self, mut staged: Staged) -> Result<Vec<PathBuf>> {
        // Held until the set is in place (dropped at the end of this function).
        let _set_lock = (staged.files.len() > 1).then(|| lock_for_set(&self.path));
        if staged.files.len() > 1 {
            for (_, name) in &staged.files {
                let target = self.file(name);
                match fs::remove_file(&target) {
                    Ok(()) => {}
                    Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                    Err(source) => {
                        staged.discard();
                        return Err(ReportError::Io {
                            action: "cannot replace",
                            path: target,
                            source,
                        });
                    }
                }
            }
            if let Err(source) = atomic::sync_dir(&self.path) {
                staged.discard();
                return Err(ReportError::Io {
                    action: "cannot write",
                    path: self.path.clone(),
                    source,
                });
            }
        }
        let mut done: Vec<PathBuf> = Vec::with_capacity(staged.files.len());
        for (i, (temp, name)) in staged.files.iter().enumerate() {
            match self.rename_into_place(temp, name) {
                Ok(path) => done.push(path),
                Err(e) => {
                    for path in &done {
                        let _ = fs::remove_file(path);
                    }
                    for (temp, _) in &staged.files[i + 1..] {
                        let _ = fs::remove_file(temp);
                    }
                    return Err(e);
                }
            }
        }
        Ok(done)
    }

    /// Renames a finished temporary file to `name` and flushes the directory; returns the
    /// final path.
    ///
    /// # Errors
    /// [`ReportError::Io`] naming the file.
    pub fn commit(&self, temp: &Path, name: &str) -> Result<PathBuf> {
        let done = self.rename_into_place(temp, name);
        self.release_claim_if_done();
        done
    }

    /// The rename of [`OutputDir::commit`].
    fn rename_into_place(&self, temp: &Path, name: &str) -> Result<PathBuf> {
        let target = self.file(name);
        atomic::rename_synced(temp, &target).map_err(|source| {
            let _ = fs::remove_file(temp);
            ReportError::Io {
                action: "cannot write",
                path: target.clone(),
                source,
            }
        })?;
        Ok(target)
    }
}
