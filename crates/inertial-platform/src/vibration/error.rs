//! The error type of the vibration analysis.

/// Everything that can go wrong in the vibration analysis.
///
/// Settings violations name the field; data problems name the offending sample.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum VibrationError {
    /// A settings field holds a value outside its documented range.
    #[error("invalid value {value} for `{field}`: {rule}")]
    InvalidSetting {
        /// The field's name, as written in [`VibrationSettings`](super::VibrationSettings)
        /// (nested fields as `gyro_filter.cutoff_hz`).
        field: &'static str,
        /// The rejected value (integers converted to `f64`).
        value: f64,
        /// The rule it broke, e.g. `must be finite and > 0`.
        rule: &'static str,
    },
    /// The window holds too few samples for a spectrum and a fit.
    #[error("vibration window holds {samples} samples, at least {required} are needed")]
    WindowTooShort {
        /// Samples available.
        samples: usize,
        /// Samples required (`min_window_len`).
        required: usize,
    },
    /// The window holds more samples than the FFT buffer.
    #[error("vibration window holds {samples} samples, at most {max} (fft_len) fit")]
    WindowTooLong {
        /// Samples given.
        samples: usize,
        /// The FFT length the estimator was built with.
        max: usize,
    },
    /// A sample in the window is NaN or infinite.
    #[error("base-gyro sample {index} of the window (0 = oldest) is not finite: {value}")]
    NonFiniteSample {
        /// Position in the window, 0 = oldest.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// An MPC forecast has a different number of exogenous columns than signals requested.
    #[error("forecast has {n_exo} exogenous columns but {signals} base signals were requested")]
    ForecastColumns {
        /// Signals requested.
        signals: usize,
        /// Columns of the forecast.
        n_exo: usize,
    },
    /// The window's values are finite but so large that the fit overflowed.
    #[error("vibration fit produced a non-finite {quantity} (samples too large?)")]
    NumericalFailure {
        /// Which result was not finite.
        quantity: &'static str,
    },
}

/// Result alias of the vibration analysis.
pub type Result<T, E = VibrationError> = std::result::Result<T, E>;
