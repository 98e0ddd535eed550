//! The error of `reproduce`.

use std::path::PathBuf;

use crate::control::EmMpcError;
use crate::identify::IdentifyError;
use crate::report::ReportError;

/// Why a `reproduce` run, shard or merge failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReproduceError {
    /// A setting breaks its rule (the shared shape: field, value, rule).
    #[error("invalid reproduce setting {0}")]
    InvalidSetting(Box<sampo_core::InvalidSetting>),
    /// `--shard` is not `I/N` with `1 <= I <= N`.
    #[error("invalid shard `{value}`: {rule}")]
    InvalidShard {
        /// What was given.
        value: String,
        /// The rule it breaks.
        rule: &'static str,
    },
    /// The report directory exists already (nothing is overwritten).
    #[error("`{path}` exists already: choose another --out or remove it (nothing was written)")]
    OutputExists {
        /// The directory.
        path: PathBuf,
    },
    /// A directory given to `--merge` holds no readable shard.
    #[error("`{path}` is not a reproduce shard: {message}")]
    NotAShard {
        /// The directory.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Two shards were made with different settings, versions or shard counts.
    #[error("`{path}` does not belong with the first shard: its {field} differs ({detail})")]
    ShardMismatch {
        /// The shard that differs.
        path: PathBuf,
        /// What differs (`crate version`, `settings`, `shard count`, `job list`).
        field: &'static str,
        /// The first shard's directory and value beside this shard's.
        detail: String,
    },
    /// Shards of the job list are missing.
    #[error("shard(s) {} of {count} missing: give every shard's directory to --merge", list(.missing))]
    MissingShards {
        /// The shard count.
        count: usize,
        /// The missing shards (1-based).
        missing: Vec<usize>,
    },
    /// The same shard was given twice.
    #[error("shard {index}/{count} given twice: `{first}` and `{second}`")]
    DuplicateShard {
        /// The shard (1-based).
        index: usize,
        /// The shard count.
        count: usize,
        /// Its first directory.
        first: PathBuf,
        /// Its second directory.
        second: PathBuf,
    },
    /// A learning curve's cold plan from a recorded situation ran no iteration.
    #[error(
        "learning curve {sweep}: the cold plan from situation {situation} of seed {seed} was rejected before its first iteration"
    )]
    PlanFailed {
        /// The sweep and its value.
        sweep: String,
        /// The seed of the run the situation was recorded in.
        seed: u64,
        /// The situation's index within that run.
        situation: usize,
    },
    /// A simulation, PID search or setting of the platform failed.
    #[error(transparent)]
    Run(Box<crate::Error>),
    /// The identification failed.
    #[error(transparent)]
    Identify(Box<IdentifyError>),
    /// The EM-MPC rejected its settings or model.
    #[error(transparent)]
    EmMpc(Box<EmMpcError>),
    /// Writing the report failed.
    #[error(transparent)]
    Report(Box<ReportError>),
}

// The wrapped errors are boxed so that `ReproduceError` stays small (clippy's
// `result_large_err`); `?` still converts them.
macro_rules! boxed_from {
    ($($variant:ident($source:ty)),*) => {$(
        impl From<$source> for ReproduceError {
            fn from(source: $source) -> Self {
                Self::$variant(Box::new(source))
            }
        }
    )*};
}
boxed_from!(
    Run(crate::Error),
    Identify(IdentifyError),
    EmMpc(EmMpcError),
    Report(ReportError)
);

impl ReproduceError {
    /// Whether the error is the caller's input (settings, shard, directories) rather than a
    /// failed run: the command line exits with 2 for these.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            Self::InvalidSetting(_)
                | Self::InvalidShard { .. }
                | Self::OutputExists { .. }
                | Self::NotAShard { .. }
                | Self::ShardMismatch { .. }
                | Self::MissingShards { .. }
                | Self::DuplicateShard { .. }
        )
    }
}

fn list(items: &[usize]) -> String {
    items
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

/// The result of `reproduce`'s functions.
pub type ReproduceResult<T> = std::result::Result<T, ReproduceError>;

impl From<sampo_core::InvalidSetting> for ReproduceError {
    fn from(setting: sampo_core::InvalidSetting) -> Self {
        // Boxed: the shared shape is large next to the other variants.
        ReproduceError::InvalidSetting(Box::new(setting))
    }
}
