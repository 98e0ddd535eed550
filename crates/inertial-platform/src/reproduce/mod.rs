//! `reproduce`: every experiment of the paper from scratch, in one report (feature `plots`).
//!
//! - [`settings`]: [`ReproduceSettings`] with the [`full`](ReproduceSettings::full) and
//!   [`quick`](ReproduceSettings::quick) presets.
//! - [`jobs`]: the job list (PID searches, identifications, closed-loop runs per row and seed,
//!   learning curves, the fault section's runs: one per fault and controller) and what each
//!   job returns; each job is pure in the settings and the artifacts it names, so its output
//!   does not depend on the shard or the thread count.
//! - [`run`]: a shard's artifacts (datasets, models, tuned gains, recorded situations) and jobs.
//! - [`shard`]: `--shard I/N`, the `jobs.json` file, [`merge`] with its checks, and
//!   [`NewDir`] (a directory written under a temporary name and renamed into place).
//! - [`results`]: the rows of `results.json`; [`write`](mod@write): the report itself.
//!
//! A whole run and a merge of shards go through the same path (job outputs -> `jobs.json` text
//! -> parsed -> report), so a merged report is byte-identical to a single run's.
//!
//! ```no_run
//! use inertial_platform::reproduce::{ReproduceSettings, reproduce};
//!
//! let done = reproduce(&ReproduceSettings::quick(), "out/report".as_ref(), &|_| {})?;
//! println!("{}\n{}", done.dir.display(), done.headline);
//! # Ok::<(), inertial_platform::reproduce::ReproduceError>(())
//! ```

pub mod error;
pub mod jobs;
pub mod results;
pub mod run;
pub mod settings;
pub mod shard;
pub mod write;

use std::path::{Path, PathBuf};

pub use error::{ReproduceError, ReproduceResult};
pub use run::{plan, run_shard};
pub use settings::{
    FaultSection, FrictionChange, PAPER_CONDITION, ReproduceSettings, SweepSettings,
};
pub use shard::{JOBS_FILE, JobEntry, JobsFile, NewDir, Shard, check_absent, merge};

/// A finished report.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The report directory.
    pub dir: PathBuf,
    /// The table of the paper's numbers beside ours (Markdown).
    pub headline: String,
}

fn entries(outputs: Vec<(usize, jobs::Job, jobs::JobOutput)>) -> Vec<JobEntry> {
    outputs
        .into_iter()
        .map(|(id, job, output)| JobEntry { id, job, output })
        .collect()
}

/// Writes the report of `file` (the whole job list) into a new directory `out`.
fn finish(file: &JobsFile, out: &Path) -> ReproduceResult<Report> {
    // Through the JSON text, as a merge reads it, so both paths see the same values.
    let file = JobsFile::parse(&file.to_json(), out)?;
    let dir = NewDir::begin(out)?;
    let headline = write::write_report(dir.path(), &file)?;
    Ok(Report {
        dir: dir.finish()?,
        headline,
    })
}

/// Runs every job and writes the report into `out`, which must not exist (it is written under
/// a temporary name and renamed into place when complete). `progress` is called after each
/// artifact and job.
///
/// # Errors
/// [`ReproduceError::OutputExists`], invalid settings, or the first failing step.
pub fn reproduce(
    settings: &ReproduceSettings,
    out: &Path,
    progress: &(dyn Fn(&str) + Sync),
) -> ReproduceResult<Report> {
    check_absent(out)?;
    let outputs = run_shard(settings, Shard::WHOLE, progress)?;
    finish(
        &JobsFile::new(settings, Shard::WHOLE, entries(outputs)),
        out,
    )
}

/// Runs the jobs of `shard` and writes their `jobs.json` into `out` (must not exist).
///
/// # Errors
/// As [`reproduce`].
pub fn reproduce_shard(
    settings: &ReproduceSettings,
    shard: Shard,
    out: &Path,
    progress: &(dyn Fn(&str) + Sync),
) -> ReproduceResult<PathBuf> {
    check_absent(out)?;
    let outputs = run_shard(settings, shard, progress)?;
    let file = JobsFile::new(settings, shard, entries(outputs));
    let dir = NewDir::begin(out)?;
    let out_dir = crate::report::OutputDir::prepare(dir.path())?;
    out_dir.write_atomic(JOBS_FILE, |w| w.write_all(file.to_json().as_bytes()))?;
    dir.finish()
}

/// Merges the shards in `dirs` into the report `out` (must not exist): the same report a
/// single run with their settings writes.
///
/// # Errors
/// [`ReproduceError::OutputExists`], an unreadable shard, or shards that do not make one
/// complete run ([`merge`]).
pub fn merge_shards(dirs: &[PathBuf], out: &Path) -> ReproduceResult<Report> {
    check_absent(out)?;
    let shards = dirs
        .iter()
        .map(|d| Ok((d.clone(), JobsFile::read(d)?)))
        .collect::<ReproduceResult<Vec<_>>>()?;
    finish(&merge(shards)?, out)
}
