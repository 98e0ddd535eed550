//! The crate's error type: one variant per kind of invalid input, each naming the field.

use std::sync::Arc;

/// Everything that can be wrong with settings or data handed to sampo-core.
///
/// Running out of iterations or time is not an error: it is a status in the step
/// report.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// `horizon` must be at least 1.
    #[error("horizon must be at least 1")]
    ZeroHorizon,
    /// The control dimension `n_u` must be at least 1.
    #[error("the control dimension must be at least 1")]
    ZeroControlDim,
    /// `samples` (M_s) must be at least 2.
    #[error("samples must be at least 2, got {samples}")]
    TooFewSamples {
        /// The value given.
        samples: usize,
    },
    /// `samples` must fit the 32-bit sample index of the random streams.
    #[error("samples must be at most 2^32 - 1, got {samples}")]
    TooManySamples {
        /// The value given.
        samples: usize,
    },
    /// `iterations` (M_I) must be at least 1.
    #[error("iterations must be at least 1")]
    ZeroIterations,
    /// `batch_size` must be at least 1.
    #[error("batch_size must be at least 1")]
    ZeroBatchSize,
    /// The elite fraction `alpha` must lie in (0, 1].
    #[error("alpha must lie in (0, 1], got {alpha}")]
    InvalidEliteFraction {
        /// The value given.
        alpha: f64,
    },
    /// `ceil(alpha * samples)` must be at least 2.
    #[error("the elite set has {elites} samples (of {samples}); at least 2 are needed")]
    TooFewElites {
        /// Elites implied by `alpha` and `samples`.
        elites: usize,
        /// Samples per iteration.
        samples: usize,
    },
    /// The rank slope `phi` must be finite, `>= 0` and at most
    /// [`max_phi`](crate::weighting::max_phi) (beyond, every weight underflows).
    #[error("phi must be finite, >= 0 and <= ln(1 / f64::MIN_POSITIVE - 1) (~708.4), got {phi}")]
    InvalidPhi {
        /// The value given.
        phi: f64,
    },
    /// The temperature `lambda` must be finite and `> 0`.
    #[error("lambda must be finite and > 0, got {lambda}")]
    InvalidLambda {
        /// The value given.
        lambda: f64,
    },
    /// An initial variance must be finite and `> 0`.
    #[error("initial_variance[{index}] must be finite and > 0, got {value}")]
    NonPositiveVariance {
        /// Input index.
        index: usize,
        /// The value given.
        value: f64,
    },
    /// `min_variance` must be finite and `> 0`.
    #[error("min_variance must be finite and > 0, got {value}")]
    InvalidMinVariance {
        /// The value given.
        value: f64,
    },
    /// A bound is not finite.
    #[error("bounds[{index}] must be finite, got [{lower}, {upper}]")]
    NonFiniteBound {
        /// Input index.
        index: usize,
        /// Lower bound given.
        lower: f64,
        /// Upper bound given.
        upper: f64,
    },
    /// A lower bound exceeds its upper bound.
    #[error("bounds[{index}]: lower {lower} exceeds upper {upper}")]
    InvertedBound {
        /// Input index.
        index: usize,
        /// Lower bound given.
        lower: f64,
        /// Upper bound given.
        upper: f64,
    },
    /// A rate limit must be finite and `> 0`.
    #[error("rate[{index}] must be finite and > 0, got {value}")]
    InvalidRateLimit {
        /// Input index.
        index: usize,
        /// The value given.
        value: f64,
    },
    /// The neutral (fallback) input must lie inside the hard bounds.
    #[error("neutral_input[{index}] = {value} lies outside the hard bounds")]
    NeutralOutsideBounds {
        /// Input index.
        index: usize,
        /// The value given.
        value: f64,
    },
    /// A value that must be finite is not.
    #[error("{field}[{index}] must be finite")]
    NonFinite {
        /// The field.
        field: &'static str,
        /// Index of the first offending element.
        index: usize,
    },
    /// A forecast value is not finite.
    #[error("forecast value {index} is not finite")]
    NonFiniteForecast {
        /// Row-major index of the first offending value.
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
    /// A weight matrix is not square.
    #[error("{field} must be a square matrix (row-major), got {len} elements")]
    NotSquare {
        /// The field.
        field: &'static str,
        /// Number of elements given.
        len: usize,
    },
    /// A weight matrix is not symmetric.
    #[error("{field} is not symmetric at ({row}, {col})")]
    NotSymmetric {
        /// The field.
        field: &'static str,
        /// Row index.
        row: usize,
        /// Column index.
        col: usize,
    },
    /// A weight matrix has a negative diagonal element.
    #[error("{field} has a negative diagonal element at {index}")]
    NegativeWeight {
        /// The field.
        field: &'static str,
        /// Diagonal index.
        index: usize,
    },
    /// The output map has more outputs than supported.
    #[error("{n_y} outputs exceed the supported maximum of {max}")]
    TooManyOutputs {
        /// Outputs requested.
        n_y: usize,
        /// The maximum.
        max: usize,
    },
    /// A dual step size must be finite and `>= 0`.
    #[error("dual step {field} must be finite and >= 0, got {value}")]
    InvalidDualStep {
        /// The field of the schedule.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// The multiplier cap must be finite and `> 0`.
    #[error("max_multiplier must be finite and > 0, got {value}")]
    InvalidMultiplierCap {
        /// The value given.
        value: f64,
    },
    /// The cost threshold must not be NaN.
    #[error("cost_threshold must not be NaN")]
    NanCostThreshold,
    /// The deadline must be positive.
    #[error("the deadline must be positive")]
    ZeroDeadline,
    /// A plugin (your [`Weighting`](crate::Weighting), policy, model, ...) rejected its own
    /// settings with its own error; build it with [`Error::plugin`] and get it back with
    /// [`PluginError::downcast_ref`].
    #[error("{plugin}: {error}")]
    Plugin {
        /// The plugin's name, as it gave it.
        plugin: &'static str,
        /// The plugin's error.
        error: PluginError,
    },
    /// A learned-dynamics spec, recording or learner setting is invalid (see
    /// [`LearnedError`](crate::learned::LearnedError)).
    #[error(transparent)]
    Learned(#[from] crate::learned::LearnedError),
}

/// `Result` with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// A plugin's own error inside [`Error::Plugin`]: shared (so [`Error`] stays `Clone`), compared
/// by identity or, failing that, by message.
#[derive(Clone, Debug)]
pub struct PluginError(Arc<dyn std::error::Error + Send + Sync>);

impl PluginError {
    /// The plugin's error as its own type, if it is a `T`.
    pub fn downcast_ref<T: std::error::Error + 'static>(&self) -> Option<&T> {
        self.0.downcast_ref::<T>()
    }

    /// The plugin's error.
    pub fn get(&self) -> &(dyn std::error::Error + Send + Sync + 'static) {
        &*self.0
    }
}

impl std::fmt::Display for PluginError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl PartialEq for PluginError {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0) || self.0.to_string() == other.0.to_string()
    }
}

impl Error {
    /// A plugin's own error (any `std::error::Error`, or a message), named after the plugin:
    /// what a [`Weighting::validate`](crate::Weighting::validate) of your own returns for a rule
    /// of its own.
    pub fn plugin(
        plugin: &'static str,
        error: impl Into<Box<dyn std::error::Error + Send + Sync>>,
    ) -> Self {
        Error::Plugin {
            plugin,
            error: PluginError(Arc::from(error.into())),
        }
    }

    /// `Ok` when `found == expected`, else [`Error::DimensionMismatch`] naming `field`.
    pub(crate) fn check_dimension(
        field: &'static str,
        expected: usize,
        found: usize,
    ) -> Result<()> {
        if expected == found {
            Ok(())
        } else {
            Err(Error::DimensionMismatch {
                field,
                expected,
                found,
            })
        }
    }
}
