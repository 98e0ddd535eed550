//! The error type of the training module.

/// Everything that can go wrong while building a [`Dataset`](super::Dataset) or fitting a model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TrainError {
    /// A field of [`GbdtParams`](super::GbdtParams) is out of its allowed range: the shared
    /// shape of sampo-core (field, value, rule).
    #[error("invalid parameter {0}")]
    InvalidSetting(#[from] sampo_core::InvalidSetting),
    /// The dataset has no rows.
    #[error("the dataset has no rows")]
    NoRows,
    /// The dataset has no feature columns.
    #[error("the dataset has no features")]
    NoFeatures,
    /// A row has a different number of features than the first row.
    #[error("row {row} has {found} features, expected {expected}")]
    RaggedRow {
        /// Index of the offending row.
        row: usize,
        /// Number of features of the first row.
        expected: usize,
        /// Number of features of this row.
        found: usize,
    },
    /// A column has a different number of rows than the first column.
    #[error("feature column {feature} has {found} rows, expected {expected}")]
    RaggedColumn {
        /// Index of the offending feature column.
        feature: usize,
        /// Number of rows of the first column.
        expected: usize,
        /// Number of rows of this column.
        found: usize,
    },
    /// The flat feature buffer's length is not a multiple of the feature count.
    #[error("{len} feature values do not form rows of {num_features} features")]
    FeatureBufferLength {
        /// Length of the flat buffer.
        len: usize,
        /// Requested number of features per row.
        num_features: usize,
    },
    /// The number of targets differs from the number of rows.
    #[error("{targets} targets for {rows} rows")]
    TargetCount {
        /// Number of feature rows.
        rows: usize,
        /// Number of targets.
        targets: usize,
    },
    /// A target is NaN, infinite, or larger in magnitude than [`MAX_TARGET`](super::MAX_TARGET)
    /// (LightGBM keeps targets and gradients in single precision).
    #[error("target of row {row} is {value}, not a finite number within +-1e30")]
    TargetOutOfRange {
        /// Index of the offending row.
        row: usize,
        /// The value found.
        value: f64,
    },
    /// A feature value is infinite or larger in magnitude than
    /// [`MAX_FEATURE`](super::MAX_FEATURE) (NaN is allowed and means missing).
    #[error("feature {feature} of row {row} is {value}, outside +-1e300")]
    FeatureOutOfRange {
        /// Index of the offending row.
        row: usize,
        /// Index of the offending feature.
        feature: usize,
        /// The value found.
        value: f64,
    },
    /// The number of feature names differs from the number of features.
    #[error("{found} feature names for {expected} features")]
    FeatureNameCount {
        /// Number of features.
        expected: usize,
        /// Number of names given.
        found: usize,
    },
    /// A feature name is empty or holds a space, a line break or a NUL (LightGBM's files separate
    /// names by spaces, one line for all).
    #[error("feature name {index} ({name:?}) is empty or holds a space, line break or NUL")]
    InvalidFeatureName {
        /// Index of the offending name.
        index: usize,
        /// The name given.
        name: String,
    },
    /// The dataset has more rows than the trainer can index (`u32::MAX`).
    #[error("{rows} rows exceed the limit of {limit}")]
    TooManyRows {
        /// Number of rows given.
        rows: usize,
        /// The largest supported number of rows.
        limit: usize,
    },
    /// The validation set's features do not match the training set's.
    #[error("validation set has {found} features, the training set {expected}")]
    ValidationFeatureCount {
        /// Features of the training set.
        expected: usize,
        /// Features of the validation set.
        found: usize,
    },
    /// Early stopping was requested without a validation set.
    #[error("`early_stopping_rounds` is set but no validation set was given")]
    EarlyStoppingWithoutValidation,
}

/// The result type of the training module.
pub type Result<T, E = TrainError> = std::result::Result<T, E>;
