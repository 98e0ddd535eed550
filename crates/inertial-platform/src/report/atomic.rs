//! Crash-safe outputs: a file or a whole directory appears complete or not at all, whatever
//! happens to the process (a panic, `SIGKILL`, a power cut after the rename returned).
//!
//! - [`write_file`]: a single file, written to a temporary name in the same directory, flushed
//!   to disk (`fsync`), renamed over the final name, and the directory flushed too.
//! - [`StagedDir`]: a directory of files that belong together (a dataset's CSV and metadata, a
//!   model's `model.json` and `trees.txt`), built in a hidden sibling directory and swapped in
//!   by one rename, so a reader sees the old set or the new set, never a mix. The command owns
//!   that directory: an existing one may hold only the files the command writes (anything else
//!   is an error before any work, never silently deleted).
//!
//! On Linux an existing directory is replaced by `renameat2(RENAME_EXCHANGE)`, atomic. On other
//! systems it is moved aside and the new one renamed in: a crash between those two renames
//! leaves no directory under the final name (never a partial one) and the old one beside it
//! as `.tmp-TOKEN-NAME.old`.
//!
//! Temporary names are hidden (`.tmp-TOKEN-NAME`); one left by a killed run is never read as
//! output. They belong to a `TempClaim`: the temporary files [`crate::report::OutputDir`]
//! writes into a directory of the user's, and the staging directory of a [`StagedDir`] (a
//! claim in the target's parent). `sweep_dead_temporaries` (run by the next
//! `OutputDir::prepare` of that directory, or [`StagedDir::prepare`] of a target in it)
//! removes those of a claim whose process is gone, never those of a live one; a
//! [`StagedDir::prepare`] while a live run stages the same target is refused
//! ([`ReportError::Busy`]).

use std::fs;
use std::io::{self, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use super::{ReportError, Result};

fn io_error<'a>(
    action: &'static str,
    path: &'a Path,
) -> impl FnOnce(io::Error) -> ReportError + 'a {
    move |source| ReportError::Io {
        action,
        path: path.to_owned(),
        source,
    }
}

/// Flushes a directory's entries (a completed rename) to disk. Best effort where the system
/// cannot open a directory for that (Windows).
pub fn sync_dir(dir: &Path) -> io::Result<()> {
    match fs::File::open(dir) {
        Ok(file) => file.sync_all().or_else(|e| {
            // Some file systems refuse fsync on a directory; the rename itself still happened.
            if e.kind() == io::ErrorKind::InvalidInput || e.kind() == io::ErrorKind::Unsupported {
                Ok(())
            } else {
                Err(e)
            }
        }),
        Err(_) if cfg!(windows) => Ok(()),
        Err(e) => Err(e),
    }
}

/// Writes `temp` through `write` and flushes it to disk; removes it on failure.
pub(crate) fn write_synced(
    temp: &Path,
    write: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> io::Result<()> {
    let result = (|| {
        let mut file = BufWriter::new(fs::File::create(temp)?);
        write(&mut file)?;
        file.into_inner().map_err(|e| e.into_error())?.sync_all()
    })();
    if result.is_err() {
        let _ = fs::remove_file(temp);
    }
    result
}

/// Renames `temp` to `target` (same directory) and flushes the directory.
pub(crate) fn rename_synced(temp: &Path, target: &Path) -> io::Result<()> {
    fs::rename(temp, target)?;
    sync_dir(target.parent().unwrap_or(Path::new(".")))
}

/// Writes the file `path` through `write`: a temporary file in the same directory, flushed,
/// renamed over `path`, the directory flushed. `path` holds its old content or the new one,
/// never a part.
///
/// # Errors
/// [`ReportError::Io`] naming `path`; the temporary file is removed.
pub fn write_file(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<PathBuf> {
    let name = path
        .file_name()
        .ok_or_else(|| ReportError::Io {
            action: "cannot write",
            path: path.to_owned(),
            source: io::Error::new(io::ErrorKind::InvalidInput, "not a file name"),
        })?
        .to_string_lossy();
    let temp = path.with_file_name(format!(".tmp-{}-{name}", std::process::id()));
    write_synced(&temp, write).map_err(io_error("cannot write", path))?;
    rename_synced(&temp, path).map_err(|e| {
        let _ = fs::remove_file(&temp);
        io_error("cannot write", path)(e)
    })?;
    Ok(path.to_owned())
}

/// A directory being built beside its final place, swapped in whole by [`StagedDir::commit`];
/// dropped uncommitted, it is removed and the final place is untouched.
///
/// The staging directory is `.tmp-TOKEN-NAME` beside the target `NAME`, the temporary of a
/// `TempClaim` in the parent: a killed run's is removed by the next prepare of any target in
/// that directory (or the next [`crate::report::OutputDir`] there), a live run's never.
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    temp: PathBuf,
    committed: bool,
    /// The staging directory's claim, held until it is gone (fields drop after `drop`).
    claim: TempClaim,
}

impl StagedDir {
    /// Checks that `target` is absent or a directory holding only entries named in `owned`
    /// (the files the command writes) and that no other live run is staging it, removes the
    /// temporaries of killed runs beside it, and creates the hidden staging directory in the
    /// same parent (created if needed).
    ///
    /// # Errors
    /// [`ReportError::Io`] naming the path: `target` is a file, holds another entry, or the
    /// parent cannot be written; [`ReportError::Busy`] naming `target` when another run that
    /// is still going stages it (checked after this one's staging directory exists, so of two
    /// runs started together at least one is refused, never neither).
    pub fn prepare(target: &Path, owned: &[&str]) -> Result<Self> {
        let target = absolute_target(target)?;
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let parent = target.parent().unwrap_or(Path::new("/")).to_owned();
        check_replaceable(&target, owned)?;
        sweep_dead_temporaries(&parent);
        fs::create_dir_all(&parent).map_err(io_error("cannot create output directory", &parent))?;
        let claim = TempClaim::acquire(&parent);
        let temp = claim.temp_path(&name);
        fs::create_dir(&temp).map_err(io_error("cannot write in output directory", &parent))?;
        let staged = Self {
            target,
            temp,
            committed: false,
            claim,
        };
        // Dropped on refusal: the staging directory and the claim go.
        if let Some(pid) = live_staging(&parent, &name, Some(&staged.claim.token)) {
            return Err(busy(&staged.target, pid));
        }
        Ok(staged)
    }

    /// The staging directory, where the files are written.
    pub fn path(&self) -> &Path {
        &self.temp
    }

    /// The final directory.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Flushes the staged files and the directory, swaps the staging directory in for the
    /// target, removes the old one; returns the target.
    ///
    /// # Errors
    /// [`ReportError::Io`] naming the target; the target keeps its old content.
    pub fn commit(mut self) -> Result<PathBuf> {
        let fail = |e| io_error("cannot replace output directory", &self.target)(e);
        for entry in fs::read_dir(&self.temp).map_err(fail)? {
            let path = entry.map_err(fail)?.path();
            if path.is_file() {
                fs::File::open(&path)
                    .and_then(|f| f.sync_all())
                    .map_err(fail)?;
            }
        }
        sync_dir(&self.temp).map_err(fail)?;
        swap_in(&self.temp, &self.target).map_err(fail)?;
        self.committed = true;
        let parent = self.target.parent().unwrap_or(Path::new("/"));
        sync_dir(parent).map_err(fail)?;
        // After the swap `temp` holds the old directory (or nothing).
        let _ = fs::remove_dir_all(&self.temp);
        Ok(self.target.clone())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.temp);
        }
    }
}

/// `target` made absolute with a final name (`.` and `..` resolved for an existing path).
fn absolute_target(target: &Path) -> Result<PathBuf> {
    check_not_empty(target)?;
    let invalid = |message: &str| ReportError::Io {
        action: "cannot use as output directory",
        path: target.to_owned(),
        source: io::Error::new(io::ErrorKind::InvalidInput, message.to_owned()),
    };
    let absolute = if target.exists() {
        fs::canonicalize(target).map_err(io_error("cannot resolve", target))?
    } else {
        std::path::absolute(target).map_err(io_error("cannot resolve", target))?
    };
    match absolute.file_name() {
        Some(_) if absolute.parent().is_some() => Ok(absolute),
        _ => Err(invalid(
            "the output directory must have a name and a parent",
        )),
    }
}

/// Checks that [`StagedDir::prepare`] may replace `target`: it is absent, or a directory whose
/// every entry is one of `owned` (or a temporary file of an earlier run), its staging directory
/// can be made beside it (the parent, or the nearest existing directory above, can be
/// written), and no live run is staging it. Commands call it before their work, so a refusal
/// costs nothing.
///
/// # Errors
/// [`ReportError::Io`] naming `target` and the first foreign entry, or the directory that
/// cannot be written; [`ReportError::Busy`] naming `target` and the other run's process id.
pub fn check_replaceable(target: &Path, owned: &[&str]) -> Result<()> {
    check_not_empty(target)?;
    let meta = match fs::symlink_metadata(target) {
        Ok(meta) => meta,
        // Absent: a live run may still be staging it.
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            check_parent_writable(target)?;
            return check_not_staged(target);
        }
        Err(e) => {
            return Err(
                not_a_directory(target).unwrap_or_else(|| io_error("cannot read", target)(e))
            );
        }
    };
    let refuse = |message: String| ReportError::Io {
        action: "will not replace output directory",
        path: target.to_owned(),
        source: io::Error::new(io::ErrorKind::AlreadyExists, message),
    };
    if !meta.is_dir() {
        return Err(refuse("it is not a directory".to_owned()));
    }
    for entry in fs::read_dir(target).map_err(io_error("cannot read", target))? {
        let entry = entry.map_err(io_error("cannot read", target))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let stale = name.starts_with(".tmp-") || name.starts_with(".inertial-platform-probe-");
        if !stale && !owned.contains(&name.as_str()) {
            return Err(refuse(format!(
                "it holds `{name}`, which this command does not write (it replaces the whole \
                 directory, holding only {owned:?}): choose a new or empty directory"
            )));
        }
    }
    check_parent_writable(target)?;
    check_not_staged(target)
}

/// Checks that the staging directory of `target` can be made beside it: a probe file can be
/// created (and is removed again) in its parent, or in the nearest existing directory above
/// it when the parent does not exist yet. So a command that checks its output before the work
/// ([`check_replaceable`]) refuses an output directory in a read-only place at once (exit 2),
/// not after the work: before, `identify --out /sys/kernel/x` fitted the model, then failed
/// with exit 1.
///
/// # Errors
/// [`ReportError::Io`] naming the directory that cannot be written.
fn check_parent_writable(target: &Path) -> Result<()> {
    let parent = target
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let existing = parent
        .ancestors()
        .filter(|p| !p.as_os_str().is_empty())
        .find(|p| fs::metadata(p).is_ok_and(|m| m.is_dir()))
        .unwrap_or(Path::new("."));
    let probe = existing.join(format!(".inertial-platform-probe-{}", std::process::id()));
    match fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(file) => {
            drop(file);
            // Best effort: a probe that cannot be removed is harmless (and skipped as stale).
            let _ = fs::remove_file(&probe);
            Ok(())
        }
        // This process's probe of another output, at the same moment: the place is writable.
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => Ok(()),
        Err(source) => Err(ReportError::Io {
            action: "cannot write in output directory",
            path: existing.to_owned(),
            source,
        }),
    }
}

/// [`ReportError::Busy`] if a live run stages `target` (a [`StagedDir`] of it exists whose
/// claim is held). Commands whose work comes before [`StagedDir::prepare`] call it (through
/// [`check_replaceable`]) before the work; the prepare checks again.
///
/// # Errors
/// As described.
fn check_not_staged(target: &Path) -> Result<()> {
    let (Some(parent), Some(name)) = (target.parent(), target.file_name()) else {
        return Ok(());
    };
    let parent = if parent.as_os_str().is_empty() {
        Path::new(".")
    } else {
        parent
    };
    match live_staging(parent, &name.to_string_lossy(), None) {
        Some(pid) => Err(busy(target, pid)),
        None => Ok(()),
    }
}

/// Refuses an empty output path (a config file's `out = ""`: the command line refuses an
/// empty value itself), which would otherwise resolve to the working directory for some
/// writes and fail others after the work.
///
/// # Errors
/// [`ReportError::Io`] naming the empty path.
pub(crate) fn check_not_empty(path: &Path) -> Result<()> {
    if path.as_os_str().is_empty() {
        return Err(ReportError::Io {
            action: "cannot use as output directory",
            path: path.to_owned(),
            source: io::Error::new(io::ErrorKind::InvalidInput, "the path is empty"),
        });
    }
    Ok(())
}

/// The error for an output directory `path` that cannot be one because it, or a directory it
/// would be made in, exists and is not a directory (a file): naming which. `None` when the
/// first existing one of them is a directory.
pub(crate) fn not_a_directory(path: &Path) -> Option<ReportError> {
    let blocking = path
        .ancestors()
        .filter(|p| !p.as_os_str().is_empty())
        .find_map(|p| fs::metadata(p).ok().map(|meta| (p, meta.is_dir())))
        .and_then(|(p, is_dir)| (!is_dir).then_some(p))?;
    let message = if blocking == path {
        "it is not a directory".to_owned()
    } else {
        format!("`{}` is not a directory", blocking.display())
    };
    Some(ReportError::Io {
        action: "cannot use as output directory",
        path: path.to_owned(),
        source: io::Error::new(io::ErrorKind::NotADirectory, message),
    })
}

fn busy(target: &Path, pid: String) -> ReportError {
    ReportError::Busy {
        path: target.to_owned(),
        pid,
    }
}

/// The process id of a live run (other than the claim `own`) whose staging directory of the
/// target `name` is in `dir`: a directory `.tmp-TOKEN-NAME` whose claim's lock is held.
fn live_staging(dir: &Path, name: &str, own: Option<&str>) -> Option<String> {
    let entries = fs::read_dir(dir).ok()?;
    entries.flatten().find_map(|entry| {
        let file_name = entry.file_name().into_string().ok()?;
        let (token, staged) = file_name.strip_prefix(TEMP_PREFIX)?.split_once('-')?;
        let is_dir = fs::symlink_metadata(entry.path()).is_ok_and(|m| m.is_dir());
        if staged != name || !is_token(token) || own == Some(token) || !is_dir {
            return None;
        }
        matches!(inspect_claim(dir, token), ClaimLock::Live).then(|| {
            token
                .split_once('.')
                .map_or(token, |(pid, _)| pid)
                .to_owned()
        })
    })
}

/// Puts the directory `temp` at `target`: a plain rename when `target` is absent, else an
/// exchange (Linux) or move-aside-and-rename; afterwards `temp` holds the old directory.
fn swap_in(temp: &Path, target: &Path) -> io::Result<()> {
    if fs::symlink_metadata(target).is_err() {
        return fs::rename(temp, target);
    }
    exchange(temp, target)
}

#[cfg(any(target_os = "linux", target_os = "android"))]
fn exchange(temp: &Path, target: &Path) -> io::Result<()> {
    use rustix::fs::{CWD, RenameFlags, renameat_with};
    renameat_with(CWD, temp, CWD, target, RenameFlags::EXCHANGE).map_err(io::Error::from)
}

#[cfg(not(any(target_os = "linux", target_os = "android")))]
fn exchange(temp: &Path, target: &Path) -> io::Result<()> {
    // `.tmp-TOKEN-NAME.old`: still a temporary of the claim, swept if a crash leaves it.
    let mut aside_name = temp.file_name().unwrap_or_default().to_owned();
    aside_name.push(".old");
    let aside = temp.with_file_name(aside_name);
    fs::rename(target, &aside)?;
    if let Err(e) = fs::rename(temp, target) {
        let _ = fs::rename(&aside, target);
        return Err(e);
    }
    // Leave the old directory where `commit` removes it.
    fs::rename(&aside, temp)
}

/// The prefix of the temporary files of a [`TempClaim`] and of its lock file.
pub(crate) const TEMP_PREFIX: &str = ".tmp-";

/// What a claim's lock file holds. A sweep removes only lock files holding exactly this (and
/// the temporary files named by their token), never another file of the directory.
const CLAIM_MARK: &[u8] = b"inertial-platform: the temporary files of a running command\n";

/// A run's claim on its temporary files (or a [`StagedDir`]'s staging directory) in a
/// directory: they are named `.tmp-TOKEN-NAME`, where TOKEN is the process id, a dot and a
/// random hexadecimal number, made unique in the directory by the lock file `.tmp-TOKEN.lock`
/// (created new), which the claim holds locked while its temporaries may exist and removes
/// after them.
///
/// The lock is an advisory file lock (`flock` on Unix, `LockFileEx` on Windows) that the system
/// releases when the process ends, however it ends (a panic, `SIGKILL`): so
/// [`sweep_dead_temporaries`] tells a dead run's files from a live one's by whether it can take
/// the lock, not by the process id (which another process may reuse, and which tells nothing
/// about a process in another PID namespace or on another host sharing the directory). Where
/// files cannot be locked, the claim has no lock file: its temporary files, if a crash leaves
/// them, are never swept.
#[derive(Debug)]
pub(crate) struct TempClaim {
    dir: PathBuf,
    token: String,
    /// The locked lock file; `None` where files cannot be locked (or it could not be created).
    lock: Option<fs::File>,
}

/// A random number, different on every call (std's hash keys are seeded from the system's
/// randomness).
fn random_u32() -> u32 {
    use std::hash::{BuildHasher, Hasher};
    let mut hasher = std::collections::hash_map::RandomState::new().build_hasher();
    hasher.write_u128(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos()),
    );
    hasher.finish() as u32
}

/// Whether `token` has the form of a claim's token: decimal digits, a dot, hexadecimal digits.
fn is_token(token: &str) -> bool {
    token.split_once('.').is_some_and(|(pid, random)| {
        !pid.is_empty()
            && !random.is_empty()
            && pid.bytes().all(|b| b.is_ascii_digit())
            && random.bytes().all(|b| b.is_ascii_hexdigit())
    })
}

fn lock_path(dir: &Path, token: &str) -> PathBuf {
    dir.join(format!("{TEMP_PREFIX}{token}.lock"))
}

impl TempClaim {
    /// Creates and locks a new lock file in `dir`. Never fails: where the lock file cannot be
    /// created or locked, the claim has none (and writing the temporary files will report
    /// the directory's error).
    pub(crate) fn acquire(dir: &Path) -> Self {
        let mut token = String::new();
        for _ in 0..16 {
            token = format!("{}.{:x}", std::process::id(), random_u32());
            let path = lock_path(dir, &token);
            let file = match fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(file) => file,
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(_) => break,
            };
            // Blocks only while a sweep that opened the new, still empty file looks at it (it
            // finds no mark and lets go); the mark is written only under the lock, so no sweep
            // can remove the file before it is held.
            let held = file.lock().is_ok() && (&file).write_all(CLAIM_MARK).is_ok();
            if held {
                return Self {
                    dir: dir.to_owned(),
                    token,
                    lock: Some(file),
                };
            }
            drop(file);
            let _ = fs::remove_file(&path);
            break;
        }
        Self {
            dir: dir.to_owned(),
            token,
            lock: None,
        }
    }

    /// The temporary path of the final file `name`: `.tmp-TOKEN-NAME` (the same extension as
    /// `name`, so backends that pick the format from the extension still work).
    pub(crate) fn temp_path(&self, name: &str) -> PathBuf {
        self.dir.join(format!("{TEMP_PREFIX}{}-{name}", self.token))
    }

    /// Whether a temporary file of this claim exists (or the directory cannot be read).
    pub(crate) fn has_temporaries(&self) -> bool {
        let prefix = format!("{TEMP_PREFIX}{}-", self.token);
        fs::read_dir(&self.dir).map_or(true, |entries| {
            entries
                .flatten()
                .any(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        })
    }
}

impl Drop for TempClaim {
    /// Removes the claim's remaining temporary files (those of a failed write that were not
    /// discarded), then its lock file.
    fn drop(&mut self) {
        let Some(lock) = self.lock.take() else {
            return;
        };
        let prefix = format!("{TEMP_PREFIX}{}-", self.token);
        if let Ok(entries) = fs::read_dir(&self.dir) {
            for entry in entries.flatten() {
                if entry.file_name().to_string_lossy().starts_with(&prefix) {
                    let _ = remove_temporary(&entry.path());
                }
            }
        }
        let _ = fs::remove_file(lock_path(&self.dir, &self.token));
        drop(lock);
    }
}

/// Whether `path` still names the file `file` is open on (not another file created under the
/// same name since). Where that cannot be told (not Unix), true.
fn same_file(file: &fs::File, path: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (file.metadata(), fs::symlink_metadata(path)) {
            (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = (file, path);
        true
    }
}

/// Removes a claim's temporary: a file, or a staging directory with its content (a symbolic
/// link is removed, not followed).
fn remove_temporary(path: &Path) -> io::Result<()> {
    if fs::symlink_metadata(path)?.is_dir() {
        fs::remove_dir_all(path)
    } else {
        fs::remove_file(path)
    }
}

/// What the lock file of a claim tells of its run.
enum ClaimLock {
    /// Held by a live process.
    Live,
    /// Its run is gone: the file (holding the claim mark) is now locked by this process, until
    /// it is dropped.
    Dead(fs::File),
    /// Missing, unmarked, or its lock cannot be tried (no file locks): cannot tell.
    Unknown,
}

/// Looks at the lock file `.tmp-TOKEN.lock` of the claim `token` in `dir`.
fn inspect_claim(dir: &Path, token: &str) -> ClaimLock {
    let path = lock_path(dir, token);
    // Read and write: an exclusive lock on a network file system (emulated by a POSIX lock)
    // needs a file open for writing. Nothing is written.
    let Ok(file) = fs::OpenOptions::new().read(true).write(true).open(&path) else {
        return ClaimLock::Unknown;
    };
    match file.try_lock() {
        Ok(()) => {}
        Err(fs::TryLockError::WouldBlock) => return ClaimLock::Live,
        Err(fs::TryLockError::Error(_)) => return ClaimLock::Unknown,
    }
    let mut mark = Vec::new();
    let marked = (&file)
        .take(CLAIM_MARK.len() as u64 + 1)
        .read_to_end(&mut mark)
        .is_ok()
        && mark == CLAIM_MARK;
    // A sweep beside this one may have removed the file while this one waited.
    if marked && same_file(&file, &path) {
        ClaimLock::Dead(file)
    } else {
        ClaimLock::Unknown
    }
}

/// Removes from `dir` the temporaries of runs that are gone: for every lock file
/// `.tmp-TOKEN.lock` (TOKEN of a [`TempClaim`]'s form) that holds the claim mark and can be
/// locked, the files and staging directories `.tmp-TOKEN-*`, then the lock file. A lock file
/// held by a live process (of this or another PID namespace or host, a concurrent run into the
/// same directory), one without the mark, temporaries without a lock file (of a version before
/// claims, or of a system without file locks) and every other entry are left. Best effort:
/// returns how many entries it removed; one it cannot read, lock or remove stays.
pub(crate) fn sweep_dead_temporaries(dir: &Path) -> usize {
    let Ok(entries) = fs::read_dir(dir) else {
        return 0;
    };
    let names: Vec<String> = entries
        .flatten()
        .filter_map(|e| e.file_name().into_string().ok())
        .collect();
    let mut removed = 0;
    for name in &names {
        let Some(token) = name
            .strip_prefix(TEMP_PREFIX)
            .and_then(|rest| rest.strip_suffix(".lock"))
            .filter(|token| is_token(token))
        else {
            continue;
        };
        let ClaimLock::Dead(lock) = inspect_claim(dir, token) else {
            continue;
        };
        let prefix = format!("{TEMP_PREFIX}{token}-");
        for temp in names.iter().filter(|n| n.starts_with(&prefix)) {
            removed += usize::from(remove_temporary(&dir.join(temp)).is_ok());
        }
        removed += usize::from(fs::remove_file(lock_path(dir, token)).is_ok());
        drop(lock);
    }
    removed
}
