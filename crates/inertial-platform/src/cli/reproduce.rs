//! `reproduce`: every experiment of the paper in one report, whole, as one shard, or merged
//! from shards (thin over [`crate::reproduce`]).

use std::io::Write;
use std::path::PathBuf;

use clap::Args;

use super::{CliError, Failure, progress_bar};
use crate::reproduce::{
    JOBS_FILE, ReproduceError, ReproduceSettings, Shard, check_absent, merge_shards, plan,
    reproduce, reproduce_shard,
};

/// Options of `reproduce` (command line only: the run's settings are the presets).
#[derive(Debug, Clone, Args)]
pub struct ReproduceArgs {
    /// The report directory (must not exist; written under a temporary name, then renamed).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The short run (one seed, half the grid data, a smaller PID search, the hybrid model
    /// only) instead of the full one. On 2 cores the full run took 68 s on a quiet machine
    /// and 6 min at a load of 7, the short one 65 s at that load.
    #[arg(long, conflicts_with = "merge")]
    pub quick: bool,
    /// Run only the I-th of N disjoint parts of the job list (e.g. 2/4) and write its
    /// jobs.json; combine the parts with --merge.
    #[arg(long, value_name = "I/N", conflicts_with = "merge")]
    pub shard: Option<String>,
    /// Combine the shard directories (all N of one run's settings) into the report.
    #[arg(long, value_name = "DIR", num_args = 1..)]
    pub merge: Option<Vec<PathBuf>>,
    /// Seeds of the closed-loop runs, each at most once [default: full 1,2,3; quick 1].
    #[arg(
        long,
        value_name = "S,...",
        value_delimiter = ',',
        conflicts_with = "merge"
    )]
    pub seeds: Option<Vec<u64>>,
    /// Leave out the wall-clock step times (null in results.json), so that the whole report
    /// is bit-identical between runs.
    #[arg(long, conflicts_with = "merge")]
    pub no_timing: bool,
}

fn reproduce_error(e: ReproduceError) -> CliError {
    match e {
        ReproduceError::InvalidShard { value, rule } => CliError::InvalidValue {
            option: "--shard".to_owned(),
            value,
            rule: rule.to_owned(),
        },
        ReproduceError::InvalidSetting(setting) => {
            CliError::from_settings("reproduce", crate::Error::InvalidSetting(*setting))
        }
        other => CliError::Reproduce(Box::new(other)),
    }
}

pub(crate) fn run(args: ReproduceArgs, out: &mut dyn Write) -> Result<(), Failure> {
    check_absent(&args.out).map_err(reproduce_error)?;
    if let Some(dirs) = &args.merge {
        let report = merge_shards(dirs, &args.out).map_err(reproduce_error)?;
        return print_report(out, &report.dir, &report.headline);
    }
    let mut settings = if args.quick {
        ReproduceSettings::quick()
    } else {
        ReproduceSettings::full()
    };
    if let Some(seeds) = &args.seeds {
        settings.seeds = seeds.clone();
    }
    settings.timing = !args.no_timing;
    settings.validate().map_err(reproduce_error)?;
    let shard = args
        .shard
        .as_deref()
        .map(str::parse::<Shard>)
        .transpose()
        .map_err(reproduce_error)?;
    let (jobs, steps) = plan(&settings, shard.unwrap_or(Shard::WHOLE));
    super::note!(
        "reproduce{}: {} jobs{}",
        if args.quick { " --quick" } else { "" },
        jobs.len(),
        shard.map_or(String::new(), |s| format!(" (shard {s})"))
    );
    let bar = progress_bar(steps, "steps");
    let progress = |message: &str| {
        bar.set_message(message.to_owned());
        bar.inc(1);
    };
    match shard {
        Some(shard) => {
            let dir =
                reproduce_shard(&settings, shard, &args.out, &progress).map_err(reproduce_error)?;
            bar.finish_and_clear();
            writeln!(
                out,
                "shard {shard}: {} written; merge every shard with `reproduce --merge DIR... --out REPORT`",
                dir.join(JOBS_FILE).display()
            )?;
            Ok(())
        }
        None => {
            let report = reproduce(&settings, &args.out, &progress).map_err(reproduce_error)?;
            bar.finish_and_clear();
            print_report(out, &report.dir, &report.headline)
        }
    }
}

fn print_report(out: &mut dyn Write, dir: &std::path::Path, headline: &str) -> Result<(), Failure> {
    writeln!(
        out,
        "report: {} (and {}, figures, results.json, CSVs)\n",
        dir.join("report.md").display(),
        dir.join("report.html").display()
    )?;
    writeln!(out, "{headline}")?;
    Ok(())
}
