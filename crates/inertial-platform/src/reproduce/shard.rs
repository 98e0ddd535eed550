//! Shards: `--shard I/N` runs every N-th job of the list starting at the I-th; each shard's
//! directory holds `jobs.json` (the fingerprint and the job outputs), and `--merge` checks the
//! fingerprints and combines the outputs into the same report a single run writes.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::error::{ReproduceError, ReproduceResult};
use super::jobs::{Job, JobOutput, job_list};
use super::settings::ReproduceSettings;
use crate::report::atomic::StagedDir;

/// The file of a shard's (or a whole run's) job outputs.
pub const JOBS_FILE: &str = "jobs.json";

/// Version of the `jobs.json` layout.
pub const JOBS_FORMAT: u32 = 1;

/// The `I`-th of `N` disjoint parts of the job list (1-based): jobs `i` with
/// `i mod N = I - 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// `I`, in `1..=count`.
    pub index: usize,
    /// `N >= 1`.
    pub count: usize,
}

impl Shard {
    /// The whole job list (`1/1`).
    pub const WHOLE: Self = Self { index: 1, count: 1 };

    /// Whether job `id` (0-based) belongs to this shard.
    pub fn takes(&self, id: usize) -> bool {
        id % self.count.max(1) == self.index.wrapping_sub(1)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = ReproduceError;

    fn from_str(value: &str) -> ReproduceResult<Self> {
        let invalid = |rule| ReproduceError::InvalidShard {
            value: value.to_owned(),
            rule,
        };
        let (i, n) = value
            .split_once('/')
            .ok_or_else(|| invalid("must be I/N, e.g. 2/4"))?;
        let parse = |s: &str| {
            s.trim()
                .parse::<usize>()
                .map_err(|_| invalid("I and N must be whole numbers"))
        };
        let (index, count) = (parse(i)?, parse(n)?);
        if count == 0 || index == 0 || index > count {
            return Err(invalid("needs 1 <= I <= N"));
        }
        Ok(Self { index, count })
    }
}

/// One job's entry in `jobs.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobEntry {
    /// Index in the full job list.
    pub id: usize,
    /// The job.
    pub job: Job,
    /// Its output.
    pub output: JobOutput,
}

/// The content of `jobs.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobsFile {
    /// [`JOBS_FORMAT`].
    pub format: u32,
    /// The inertial-platform version that made it.
    pub crate_version: String,
    /// The settings.
    pub settings: ReproduceSettings,
    /// Which part of the job list.
    pub shard: Shard,
    /// Length of the full job list.
    pub job_count: usize,
    /// The shard's jobs, by id.
    pub jobs: Vec<JobEntry>,
}

impl JobsFile {
    /// The file of `shard`'s outputs.
    pub fn new(settings: &ReproduceSettings, shard: Shard, mut jobs: Vec<JobEntry>) -> Self {
        jobs.sort_by_key(|e| e.id);
        Self {
            format: JOBS_FORMAT,
            crate_version: env!("CARGO_PKG_VERSION").to_owned(),
            settings: settings.clone(),
            shard,
            job_count: job_list(settings).len(),
            jobs,
        }
    }

    /// The JSON text (pretty, deterministic).
    pub fn to_json(&self) -> String {
        // Serialising plain data to a string cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Parses `text` read from `path`.
    ///
    /// # Errors
    /// [`ReproduceError::NotAShard`] for unreadable JSON or another format.
    pub fn parse(text: &str, path: &Path) -> ReproduceResult<Self> {
        let not_a_shard = |message: String| ReproduceError::NotAShard {
            path: path.to_owned(),
            message,
        };
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| not_a_shard(format!("{JOBS_FILE}: {e}")))?;
        let format = value.get("format").and_then(serde_json::Value::as_u64);
        if format != Some(u64::from(JOBS_FORMAT)) {
            return Err(not_a_shard(format!(
                "{JOBS_FILE} has format {}, this version reads {JOBS_FORMAT}",
                format.map_or("none".to_owned(), |f| f.to_string())
            )));
        }
        serde_json::from_value(value).map_err(|e| not_a_shard(format!("{JOBS_FILE}: {e}")))
    }

    /// Reads `dir/jobs.json`.
    ///
    /// # Errors
    /// [`ReproduceError::NotAShard`] if it is missing or unreadable.
    pub fn read(dir: &Path) -> ReproduceResult<Self> {
        let path = dir.join(JOBS_FILE);
        let not_a_shard = |message: String| ReproduceError::NotAShard {
            path: dir.to_owned(),
            message: format!("cannot read {JOBS_FILE}: {message}"),
        };
        // A regular file only: a FIFO would block the merge, a device never end.
        let bytes =
            crate::report::read_regular_file(&path).map_err(|e| not_a_shard(e.to_string()))?;
        let text = String::from_utf8(bytes)
            .map_err(|e| not_a_shard(format!("not UTF-8 text: {}", e.utf8_error())))?;
        Self::parse(&text, dir)
    }
}

/// Combines shard files (given with their directories) into the whole run's file: the same
/// version, settings and shard count, every shard exactly once, each job the one the settings'
/// job list has at its id.
///
/// # Errors
/// [`ReproduceError::ShardMismatch`], [`ReproduceError::DuplicateShard`],
/// [`ReproduceError::MissingShards`] or [`ReproduceError::NotAShard`].
pub fn merge(shards: Vec<(PathBuf, JobsFile)>) -> ReproduceResult<JobsFile> {
    let Some((first_dir, first)) = shards.first().cloned() else {
        return Err(ReproduceError::MissingShards {
            count: 0,
            missing: Vec::new(),
        });
    };
    let settings_text = |f: &JobsFile| serde_json::to_string(&f.settings).unwrap_or_default();
    let first_settings = settings_text(&first);
    let mut seen: Vec<Option<PathBuf>> = vec![None; first.shard.count];
    let expected = job_list(&first.settings);
    let mut entries = Vec::new();
    for (dir, file) in shards {
        let mismatch = |field, expected: String, found: String| ReproduceError::ShardMismatch {
            path: dir.clone(),
            field,
            detail: format!("`{}` has {expected}, this one {found}", first_dir.display()),
        };
        if file.crate_version != first.crate_version {
            return Err(mismatch(
                "crate version",
                first.crate_version.clone(),
                file.crate_version.clone(),
            ));
        }
        if settings_text(&file) != first_settings {
            return Err(mismatch(
                "settings",
                "those of the first shard".to_owned(),
                "different".to_owned(),
            ));
        }
        if file.shard.count != first.shard.count {
            return Err(mismatch(
                "shard count",
                first.shard.count.to_string(),
                file.shard.count.to_string(),
            ));
        }
        if file.job_count != expected.len() {
            return Err(mismatch(
                "job list",
                format!("{} jobs", expected.len()),
                format!("{} jobs", file.job_count),
            ));
        }
        let slot = file
            .shard
            .index
            .checked_sub(1)
            .and_then(|i| seen.get_mut(i))
            .ok_or_else(|| ReproduceError::NotAShard {
                path: dir.clone(),
                message: format!("shard {} is out of range", file.shard),
            })?;
        if let Some(previous) = slot.replace(dir.clone()) {
            return Err(ReproduceError::DuplicateShard {
                index: file.shard.index,
                count: file.shard.count,
                first: previous,
                second: dir,
            });
        }
        let wanted: Vec<usize> = (0..expected.len())
            .filter(|&i| file.shard.takes(i))
            .collect();
        let ids: Vec<usize> = file.jobs.iter().map(|e| e.id).collect();
        let jobs_match = file.jobs.iter().all(|e| expected.get(e.id) == Some(&e.job));
        if ids != wanted || !jobs_match {
            return Err(mismatch(
                "job list",
                format!("jobs {wanted:?} of the settings' list"),
                format!("jobs {ids:?}"),
            ));
        }
        entries.extend(file.jobs);
    }
    let missing: Vec<usize> = seen
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_none())
        .map(|(i, _)| i + 1)
        .collect();
    if !missing.is_empty() {
        return Err(ReproduceError::MissingShards {
            count: first.shard.count,
            missing,
        });
    }
    Ok(JobsFile::new(&first.settings, Shard::WHOLE, entries))
}

/// A report directory written under a temporary name beside its target and renamed into place
/// by [`NewDir::finish`]; dropped unfinished, it is removed. Unlike a dataset or a model (a
/// [`StagedDir`] may replace those), a report is never replaced: the target must not exist.
#[derive(Debug)]
pub struct NewDir {
    staged: StagedDir,
}

impl NewDir {
    /// Fails if `target` exists; else creates the temporary directory.
    ///
    /// # Errors
    /// [`ReproduceError::OutputExists`] or an I/O error creating it.
    pub fn begin(target: &Path) -> ReproduceResult<Self> {
        check_absent(target)?;
        Ok(Self {
            staged: StagedDir::prepare(target, &[])?,
        })
    }

    /// The temporary directory to write into.
    pub fn path(&self) -> &Path {
        self.staged.path()
    }

    /// Flushes the files and renames the directory into place.
    ///
    /// # Errors
    /// [`ReproduceError::OutputExists`] if the target appeared meanwhile, or the rename's error.
    pub fn finish(self) -> ReproduceResult<PathBuf> {
        check_absent(self.staged.target())?;
        Ok(self.staged.commit()?)
    }
}

/// [`ReproduceError::OutputExists`] if `path` exists.
///
/// # Errors
/// As described.
pub fn check_absent(path: &Path) -> ReproduceResult<()> {
    if path.exists() {
        return Err(ReproduceError::OutputExists {
            path: path.to_owned(),
        });
    }
    Ok(())
}
