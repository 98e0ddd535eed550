//! The error type of the result files (a leaf: it imports nothing of the crate).

use std::io;
use std::path::PathBuf;

/// Everything that can go wrong while writing or reading result files.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    /// A file or directory could not be created, written or read.
    #[error("{action} `{path}`: {source}")]
    Io {
        /// What was being done, e.g. `cannot write`.
        action: &'static str,
        /// The path.
        path: PathBuf,
        /// The underlying error.
        source: io::Error,
    },
    /// Another command that is still running is building the same output directory (a dataset
    /// or model directory, a report): refused, so that neither run breaks the other's.
    #[error(
        "another run (process {pid}) is writing `{path}`: wait until it ends, or choose \
         another output directory"
    )]
    Busy {
        /// The output directory.
        path: PathBuf,
        /// The process id of the other run, as its temporary names give it (of its own PID
        /// namespace or host).
        pid: String,
    },
    /// A plot could not be drawn.
    #[error("cannot draw plot `{path}`: {message}")]
    Plot {
        /// The plot file.
        path: PathBuf,
        /// The drawing backend's message.
        message: String,
    },
    /// A metadata file is not valid.
    #[error("invalid metadata `{path}`: {message}")]
    Metadata {
        /// The metadata file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}
