//! Errors of compiling a [`TreeEnsemble`](crate::TreeEnsemble) and of running the compiled form.

/// Why a model could not be compiled, a setting was rejected, or a batch had the wrong shape.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CompileError {
    /// A field of [`CompileSettings`](super::CompileSettings) is out of range: the shared
    /// shape of sampo-core (field, value, rule), as [`TrainError::InvalidSetting`](crate::train::TrainError::InvalidSetting).
    #[error("invalid compile setting {0}")]
    InvalidSetting(#[from] sampo_core::InvalidSetting),
    /// A tree's arrays disagree in length, a child index is out of range, or a node is reached
    /// twice (shared child or cycle).
    #[error("tree {tree}: {message}")]
    TreeShape {
        /// Index of the tree in the model.
        tree: usize,
        /// What is wrong.
        message: String,
    },
    /// A split tests a feature the model does not have.
    #[error(
        "tree {tree} node {node}: split feature {feature} >= number of features {num_features}"
    )]
    FeatureOutOfRange {
        /// Index of the tree in the model.
        tree: usize,
        /// Internal node index in the tree.
        node: usize,
        /// The feature index the node tests.
        feature: u32,
        /// Number of features of the model.
        num_features: usize,
    },
    /// A numerical split has a NaN threshold.
    #[error("tree {tree} node {node}: numerical threshold is NaN")]
    NanThreshold {
        /// Index of the tree in the model.
        tree: usize,
        /// Internal node index in the tree.
        node: usize,
    },
    /// A categorical split's threshold does not index a valid bitset.
    #[error("tree {tree} node {node}: categorical split: {message}")]
    CategoricalSplit {
        /// Index of the tree in the model.
        tree: usize,
        /// Internal node index in the tree.
        node: usize,
        /// What is wrong.
        message: String,
    },
    /// A feature has more unique thresholds than a 16-bit bin index can hold.
    #[error("feature {feature}: {count} unique thresholds, at most {max} are supported")]
    TooManyThresholds {
        /// The feature index.
        feature: usize,
        /// Its number of unique numerical thresholds.
        count: usize,
        /// The supported maximum.
        max: usize,
    },
    /// The model needs more per-row codes (feature views and categorical decisions) than a
    /// 16-bit slot index can address.
    #[error("{count} per-row code slots needed, at most {max} are supported")]
    TooManySlots {
        /// Slots the model needs.
        count: usize,
        /// The supported maximum.
        max: usize,
    },
    /// The model has more nodes than a 32-bit node index can address.
    #[error("{count} nodes in total, at most {max} are supported")]
    TooManyNodes {
        /// Nodes the model has (internal nodes plus leaves, over all trees).
        count: usize,
        /// The supported maximum.
        max: usize,
    },
    /// `rows.len()` is not `out.len() * num_features`.
    #[error(
        "batch shape: rows has {rows_len} values, expected out.len() ({out_len}) x num_features ({num_features})"
    )]
    BatchShape {
        /// Length of the `rows` slice.
        rows_len: usize,
        /// Length of the `out` slice (the number of rows).
        out_len: usize,
        /// Number of features per row the model expects.
        num_features: usize,
    },
}

/// Result alias for the compiled-inference module.
pub type Result<T, E = CompileError> = std::result::Result<T, E>;
