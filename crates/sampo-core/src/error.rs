//! The crate's error type: one variant per kind of invalid input, each naming the field.

use std::sync::Arc;

use crate::setting::InvalidSetting;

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
    /// A value that must be finite is not.
    #[error("{field}[{index}] must be finite")]
    NonFinite {
        /// The field.
        field: &'static str,
        /// Index of the first offending element.
        index: usize,
    },
    /// A forecast with exogenous inputs has fewer rows than the horizon (row `k` is read at
    /// horizon step `k`).
    #[error("the forecast has {rows} rows, the horizon needs at least {needed}")]
    ForecastTooShort {
        /// The forecast's rows ([`Forecast::horizon`](crate::Forecast::horizon)).
        rows: usize,
        /// The rows the model reads over the horizon
        /// ([`Dynamics::forecast_rows_needed`](crate::Dynamics::forecast_rows_needed): the
        /// horizon, or more for a model that reads ahead).
        needed: usize,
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
    /// A setting breaks its rule (field, value, rule; see [`InvalidSetting`]).
    #[error(transparent)]
    InvalidSetting(#[from] InvalidSetting),
    /// Neither part of an `Intersection` declares its number of inputs.
    #[error("an intersection needs a part that declares its control_dim")]
    UnknownControlDim,
    /// `SafetyNet::from_constraint` on a constraint without a box.
    #[error("the constraint declares no bounds to take the safety net's from")]
    ConstraintWithoutBounds,
    /// The safety net's hard bounds differ from the box the constraint declares.
    #[error("safety bounds[{index}] differ from the constraint's bounds")]
    BoundsDisagree {
        /// The first input whose limits differ.
        index: usize,
    },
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
    /// A compensation setting or its fitting data is invalid (see
    /// [`CompensationError`](crate::compensation::CompensationError)).
    #[error(transparent)]
    Compensation(#[from] crate::compensation::CompensationError),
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
    /// The same error one level down, for nested settings: an [`Error::InvalidSetting`]'s field
    /// becomes `parent.field`; other errors are returned as they are.
    pub fn within(self, parent: &'static str) -> Self {
        match self {
            Error::InvalidSetting(e) => Error::InvalidSetting(e.within(parent)),
            other => other,
        }
    }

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
