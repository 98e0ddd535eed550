//! The error type of the vibration analysis (imports nothing of the crate; the shared
//! settings error comes from `sampo_core`).

/// Everything that can go wrong in the vibration analysis.
///
/// Settings violations name the field; data problems name the offending sample.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum VibrationError {
    /// A settings field holds a value outside its documented range: the workspace's shared
    /// shape, naming the field as written in [`VibrationSettings`](super::VibrationSettings)
    /// (nested fields as `gyro_filter.cutoff_hz`), the value and the rule.
    #[error("invalid value {} for `{}`: {}", .0.value, .0.field(), .0.rule)]
    InvalidSetting(#[from] sampo_core::InvalidSetting),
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

/// The shared [`InvalidSetting`](sampo_core::InvalidSetting) for `field`, its dotted name split
/// into the path (`gyro_filter.cutoff_hz` is `["gyro_filter", "cutoff_hz"]`).
pub(super) fn invalid(
    field: &'static str,
    value: impl Into<sampo_core::SettingValue>,
    rule: &'static str,
) -> VibrationError {
    let mut setting = sampo_core::InvalidSetting::new(field, value, rule);
    setting.path = field.split('.').collect();
    VibrationError::InvalidSetting(setting)
}

/// Result alias of the vibration analysis.
pub type Result<T, E = VibrationError> = std::result::Result<T, E>;
