//! The crate's error type.
//!
//! One enum, [`Error`], for everything that can go wrong in sampo-trees; each variant names the
//! field (and for model files the line) at fault. New variants are added as the crate grows, so
//! the enum is `#[non_exhaustive]`.

use std::path::PathBuf;

/// The result type of fallible sampo-trees operations.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in sampo-trees.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },

    /// A LightGBM model file is malformed.
    #[error("line {line}: {field}: {defect}")]
    ModelFile {
        /// 1-based line of the file where the defect is (for a key that is missing: the line
        /// where it was expected at the latest).
        line: usize,
        /// The key at fault, with an index for one entry of an array (e.g. `left_child[3]`).
        field: String,
        /// What is wrong.
        defect: Defect,
    },

    /// A well-formed LightGBM model file uses a feature this crate does not support.
    #[error("line {line}: unsupported: {feature}")]
    Unsupported {
        /// 1-based line of the file that asks for the feature.
        line: usize,
        /// The feature (e.g. `linear trees (is_linear=1)`).
        feature: String,
    },

    /// A tree of an in-memory ensemble breaks an invariant (see [`crate::Tree`]).
    #[error("tree {tree}: {field}: {defect}")]
    InvalidTree {
        /// Index of the tree in the ensemble.
        tree: usize,
        /// The field at fault, with an index for one entry (e.g. `threshold[5]`).
        field: String,
        /// What is wrong.
        defect: Defect,
    },

    /// A field of an in-memory ensemble (not of one tree) is invalid.
    #[error("model: {field}: {defect}")]
    InvalidModel {
        /// The field at fault (e.g. `feature_names[2]`).
        field: String,
        /// What is wrong.
        defect: Defect,
    },

    /// A feature CSV (see [`crate::lightgbm::read_feature_csv`]) is malformed.
    #[error("line {line}: {field}: {defect}")]
    FeatureCsv {
        /// 1-based line of the CSV.
        line: usize,
        /// The column at fault (its name, or `column N` without a header), or `row`.
        field: String,
        /// What is wrong.
        defect: Defect,
    },

    /// A row passed to a checked prediction has the wrong number of values.
    #[error("row has {found} values, the model needs {expected}")]
    RowLength {
        /// Number of features of the model.
        expected: usize,
        /// Number of values in the row.
        found: usize,
    },

    /// Training failed: bad parameters or data (see [`TrainError`](crate::train::TrainError)).
    #[error(transparent)]
    Train(#[from] crate::train::TrainError),

    /// A model could not be compiled for fast inference
    /// (see [`CompileError`](crate::compiled::CompileError)).
    #[error(transparent)]
    Compile(#[from] crate::compiled::CompileError),
}

impl Error {
    /// The invalid setting behind this error, if it is one (training parameters or compile
    /// settings): the shared shape of sampo-core, so a command line maps it to its option by
    /// [`InvalidSetting::field`](sampo_core::InvalidSetting::field).
    pub fn invalid_setting(&self) -> Option<&sampo_core::InvalidSetting> {
        match self {
            Error::Train(crate::train::TrainError::InvalidSetting(e))
            | Error::Compile(crate::compiled::CompileError::InvalidSetting(e)) => Some(e),
            _ => None,
        }
    }
}

/// What is wrong with one field of a model file or of an in-memory tree.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Defect {
    /// The file holds no bytes (or only white space).
    #[error("the file is empty")]
    Empty,
    /// The file is not valid UTF-8.
    #[error("invalid UTF-8")]
    NotUtf8,
    /// The file does not start with LightGBM's `tree` line, or a line has no `key=value` form.
    #[error("{0}")]
    Syntax(String),
    /// A mandatory key is absent.
    #[error("mandatory key is missing")]
    MissingKey,
    /// A key appears twice in the same section.
    #[error("key appears twice")]
    DuplicateKey,
    /// A token is not a number of the expected type.
    #[error("`{0}` is not a valid {1}")]
    BadNumber(String, &'static str),
    /// An array has the wrong number of entries.
    #[error("expected {expected} entries, found {found}")]
    Count {
        /// Entries the other fields require.
        expected: u64,
        /// Entries present.
        found: u64,
    },
    /// A value lies outside its allowed range.
    #[error("{value} is out of range (allowed: {allowed})")]
    OutOfRange {
        /// The value as written.
        value: String,
        /// The allowed range.
        allowed: String,
    },
    /// A value that must be finite (a threshold, a leaf value) is NaN or infinite.
    #[error("{0} is not finite")]
    NonFinite(f64),
    /// A child index points at the root, or at a node another split already points at (a shared
    /// child or a cycle).
    #[error("node {0} is referenced more than once or is the root")]
    SharedChild(i64),
    /// A node cannot be reached from the root (the nodes form a cycle on their own).
    #[error("node {0} is not reachable from the root (cycle)")]
    Unreachable(i64),
    /// A decision type sets bits LightGBM does not define, or the missing-type value 3.
    #[error("decision type {0} has unknown bits")]
    DecisionType(u8),
    /// `cat_boundaries` is not a non-decreasing list from 0 to `cat_threshold`'s length.
    #[error("{0}")]
    CatBoundaries(String),
    /// The file ends before `end of trees`.
    #[error("the file ends before `end of trees`")]
    Truncated,
    /// A name or text field cannot be written to a model file: empty, or holding a character
    /// LightGBM would split it at (see [`write_model`](crate::lightgbm::write_model)).
    #[error(
        "`{0:?}` cannot be written (empty, or holds a space, line break or NUL; an info also white space or `=`)"
    )]
    BadName(String),
    /// The objective line and the output transform disagree.
    #[error("{0}")]
    Inconsistent(String),
}
