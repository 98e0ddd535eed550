//! The error type of the compensation module: one variant per kind of invalid setting or data,
//! each naming the field, condition, cluster or index at fault.

use crate::setting::InvalidSetting;

/// Everything that can be wrong with compensation settings or fitting data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CompensationError {
    /// A setting breaks its rule: sampo-core's shared [`InvalidSetting`] (field, value, rule),
    /// so a command line maps it to its option by the field alone.
    #[error(transparent)]
    InvalidSetting(InvalidSetting),
    /// A value that must be finite is not.
    #[error("{field}[{index}] must be finite")]
    NonFinite {
        /// The field (for per-condition data: `conditions[c].inputs` and so on, see `condition`).
        field: &'static str,
        /// The training condition, when the value belongs to one.
        condition: Option<usize>,
        /// Index of the first offending element.
        index: usize,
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
    /// Too few points (or distinct values) for what was asked.
    #[error("{what}: needs at least {needed}, found {found}")]
    TooFewPoints {
        /// What was being built.
        what: &'static str,
        /// Points needed.
        needed: usize,
        /// Points available.
        found: usize,
    },
    /// A cluster has too few residuals at every training condition for a Gaussian.
    #[error("cluster {cluster} has fewer than {min_points} residuals at every training condition")]
    EmptyCluster {
        /// The cluster (in increasing order of its centre).
        cluster: usize,
        /// The per-condition minimum (`PaperSettings::min_points`).
        min_points: usize,
    },
    /// The polynomial regression of a cluster's means and variances over the conditions is
    /// under-determined: fewer usable conditions than coefficients, or collinear conditions.
    #[error(
        "cluster {cluster}: the regression over {conditions} condition(s) of rank {rank} cannot \
         determine {coefficients} coefficients (add conditions or set ridge > 0)"
    )]
    DegenerateRegression {
        /// The cluster.
        cluster: usize,
        /// Conditions with enough residuals in this cluster.
        conditions: usize,
        /// Numerical rank of the design matrix.
        rank: usize,
        /// Coefficients of the basis.
        coefficients: usize,
    },
    /// No candidate cluster count could be fitted.
    #[error("no candidate cluster count could be fitted (last error: {last})")]
    NoCandidate {
        /// Why the last candidate failed.
        last: Box<CompensationError>,
    },
    /// The condition's features have another length than the training conditions'.
    #[error("condition features: expected {expected}, found {found}")]
    ConditionDimension {
        /// Features per condition at training.
        expected: usize,
        /// Features given.
        found: usize,
    },
    /// The control channel the compensation reads does not exist in the model.
    #[error("control channel {channel} is out of range: the model has {control_dim} input(s)")]
    ChannelOutOfRange {
        /// The channel.
        channel: usize,
        /// The model's control dimension.
        control_dim: usize,
    },
}

impl From<InvalidSetting> for CompensationError {
    fn from(e: InvalidSetting) -> Self {
        CompensationError::InvalidSetting(e)
    }
}

/// `Result` with [`CompensationError`].
pub type CompensationResult<T> = std::result::Result<T, CompensationError>;

/// `Ok` when `value` is finite and `> 0`, else an [`CompensationError::InvalidSetting`].
pub(crate) fn check_positive(field: &'static str, value: f64) -> CompensationResult<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(InvalidSetting::new(field, value, "must be finite and > 0").into())
    }
}

/// The index of the first non-finite value of `values`, as an error naming `field`.
pub(crate) fn check_finite(
    field: &'static str,
    condition: Option<usize>,
    values: &[f64],
) -> CompensationResult<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(CompensationError::NonFinite {
            field,
            condition,
            index,
        }),
        None => Ok(()),
    }
}
