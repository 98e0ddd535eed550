//! The error type of the learned-dynamics module: one variant per kind of invalid spec or data,
//! each naming the field, signal or index at fault.

/// Everything that can be wrong with a feature spec, recorded data or learner settings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LearnedError {
    /// The spec selects no feature at all.
    #[error("the feature spec selects no feature")]
    EmptySpec,
    /// The spec has no input signal (the model would not depend on the control).
    #[error("the feature spec has no input signal")]
    NoInputs,
    /// A signal name is empty or has a character other than ASCII letters, digits and `_`.
    #[error("signal name {name:?} must be non-empty ASCII letters, digits or '_'")]
    InvalidSignalName {
        /// The name given.
        name: String,
    },
    /// Two signals share a name (their feature names would collide).
    #[error("signal name {name:?} is used twice")]
    DuplicateSignalName {
        /// The repeated name.
        name: String,
    },
    /// A signal lists the same offset twice.
    #[error("signal {signal:?} lists offset {offset} twice")]
    DuplicateOffset {
        /// The signal.
        signal: String,
        /// The repeated offset.
        offset: i32,
    },
    /// An output or input offset points into the future (`> 0`); only exogenous signals may use
    /// forecasts.
    #[error("signal {signal:?}: offset {offset} > 0 is only allowed for exogenous signals")]
    FutureOffset {
        /// The signal.
        signal: String,
        /// The offending offset.
        offset: i32,
    },
    /// An offset exceeds [`MAX_OFFSET`](crate::learned::MAX_OFFSET) in magnitude.
    #[error("signal {signal:?}: offset {offset} exceeds the maximum magnitude {max}")]
    OffsetTooLarge {
        /// The signal.
        signal: String,
        /// The offending offset.
        offset: i32,
        /// The largest magnitude allowed.
        max: i32,
    },
    /// Two dimensions that must agree do not.
    #[error("{field}: expected {expected} elements, found {found}")]
    DimensionMismatch {
        /// The field whose length is wrong.
        field: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        found: usize,
    },
    /// A value that must be finite is not.
    #[error("{field}[{index}] must be finite")]
    NonFinite {
        /// The field.
        field: &'static str,
        /// Index of the first offending element.
        index: usize,
    },
    /// A feature matrix must have at least one column.
    #[error("a feature matrix needs at least one feature")]
    ZeroFeatures,
    /// No training row could be built: every recording is shorter than the spec's window.
    #[error("no training row: each recording needs at least {needed} samples")]
    NoTrainingRows {
        /// Samples a recording needs to give one row.
        needed: usize,
    },
    /// The requested time index has too little history (or lies past the end) of the recording.
    #[error("time {t} is outside the usable range {min}..={max} of the recording")]
    TimeOutOfRange {
        /// The time requested.
        t: usize,
        /// The first usable time.
        min: usize,
        /// The last usable time.
        max: usize,
    },
    /// The ridge penalty must be finite and `>= 0`.
    #[error("ridge must be finite and >= 0, got {value}")]
    InvalidRidge {
        /// The value given.
        value: f64,
    },
    /// A nonlinear feature refers to a feature column that does not exist.
    #[error("nonlinear[{index}] uses feature {feature}, but rows have {num_features} features")]
    FeatureIndexOutOfRange {
        /// Position in `LinearParams::nonlinear`.
        index: usize,
        /// The feature column referred to.
        feature: usize,
        /// Number of feature columns.
        num_features: usize,
    },
    /// A tanh scale must be finite and non-zero.
    #[error("nonlinear[{index}]: tanh scale must be finite and non-zero, got {scale}")]
    InvalidScale {
        /// Position in `LinearParams::nonlinear`.
        index: usize,
        /// The value given.
        scale: f64,
    },
    /// The least-squares solution is not finite (the data overflow `f64`).
    #[error("the least-squares fit produced a non-finite coefficient")]
    NonFiniteFit,
    /// The regressor expects a different number of features than the spec produces.
    #[error("the regressor takes {regressor} features, the spec produces {spec}")]
    FeatureCountMismatch {
        /// Features the regressor takes.
        regressor: usize,
        /// Features the spec produces.
        spec: usize,
    },
    /// The integration step of an integrated model must be finite and `> 0`.
    #[error("the integration step dt must be finite and > 0, got {dt}")]
    InvalidIntegrationStep {
        /// The value given.
        dt: f64,
    },
    /// A derived feature refers to a feature the spec does not produce.
    #[error(
        "derived feature {derived:?} uses {feature:?}, which the feature spec does not produce"
    )]
    UnknownFeature {
        /// The derived feature.
        derived: String,
        /// The missing feature name.
        feature: String,
    },
}

/// `Result` with [`LearnedError`].
pub type LearnedResult<T> = std::result::Result<T, LearnedError>;
