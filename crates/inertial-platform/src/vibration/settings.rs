//! Settings of the vibration estimator.

use super::error::{Result, invalid};
use super::gyro::GyroFilterModel;

/// Fewest samples any window may hold: below this a 3-parameter fit plus a spectral peak is not
/// meaningful.
pub const MIN_WINDOW_LEN: usize = 8;

/// Longest FFT, and so the longest window, samples: 2^18 = 262,144, the next power of two above
/// the samples of the longest closed-loop run (one hour at 50 Hz, 180,000; a window longer than
/// a run holds nothing more). Bounds the estimator's buffers, which grow with it.
pub const MAX_FFT_LEN: usize = 1 << 18;

/// How the [`VibrationEstimator`](super::VibrationEstimator) reads the base gyro and when it
/// trusts its fit. Build with `..Default::default()` and change what you need; the estimator's
/// constructor calls [`validate`](Self::validate).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VibrationSettings {
    /// Time between two base-gyro samples (the control step), seconds. Default: 0.02.
    pub sample_period_s: f64,
    /// Samples kept by [`push`](super::VibrationEstimator::push) and analysed by
    /// [`estimate`](super::VibrationEstimator::estimate). Default: 75 (1.5 s at 50 Hz), long
    /// enough for 3.6 cycles at 2.4 Hz, short enough to track a change within 1.5 s.
    pub window_len: usize,
    /// Fewest samples a window must hold (at least 8). Default: 25 (0.5 s).
    pub min_window_len: usize,
    /// Length of the zero-padded FFT; at least `window_len`, at most [`MAX_FFT_LEN`]
    /// (262,144). Default: 256 (bins of 0.195 Hz at
    /// 50 Hz sampling, 3.4x padding of the default window: the interpolated peak lands well
    /// inside Gauss-Newton's basin of about +-0.33 Hz, half a bin of the unpadded 1.5 s window).
    pub fft_len: usize,
    /// Lowest frequency searched, Hz. Default: 1.5.
    pub min_frequency_hz: f64,
    /// Highest frequency searched, Hz; below the Nyquist frequencies of the samples
    /// (`0.5 / sample_period_s`) and of the gyro (`gyro_filter.sample_rate_hz / 2`).
    /// Default: 20.0.
    pub max_frequency_hz: f64,
    /// Gauss-Newton steps refining the frequency after the spectral estimate (0 = keep the
    /// spectral frequency). Default: 5.
    pub gauss_newton_iterations: usize,
    /// Rate amplitude (deg/s, as the base gyro reports it) below which the base counts as still:
    /// status [`Quiet`](super::VibrationStatus::Quiet). Default: 0.5 (well above the amplitude
    /// a sinusoid fit picks up from the default gyro's noise alone).
    pub quiet_rate_amplitude_dps: f64,
    /// Largest ratio of the fit's residual RMS to the fitted sinusoid's RMS for status
    /// [`Locked`](super::VibrationStatus::Locked). Default: 0.05.
    pub lock_residual_ratio: f64,
    /// Residual RMS (deg/s) always accepted as sensor noise, whatever the ratio; keeps small
    /// vibrations lockable. Default: 0.15 (a few times the default
    /// gyro's noise RMS at 50 Hz).
    pub noise_allowance_dps: f64,
    /// Fewest cycles of the fitted frequency the window must hold for `Locked`. Default: 2.0.
    pub min_cycles: f64,
    /// The base gyro's output range, deg/s: readings with `|y| >=` this are taken as clipped
    /// and left out of the fit (`f64::INFINITY` keeps every reading). Default: 500.0.
    pub gyro_range_dps: f64,
    /// The base gyro's filter, whose gain and lag are undone. Default: 42 Hz at 1 kHz.
    pub gyro_filter: GyroFilterModel,
    /// Longest run of imputed samples in a row
    /// ([`push_imputed`](super::VibrationEstimator::push_imputed): a bad reading replaced by
    /// the prediction of an earlier locked estimate), as a share of `window_len`, in
    /// `[0, 0.5]`; an imputation that would exceed it, or make the imputed samples more than
    /// half of the held ones, is a gap (a non-finite sample) instead. 0: every bad reading is
    /// a gap. Default: 0.1 (7 of the default window's 75 samples, 0.14 s).
    ///
    /// Imputed samples only keep the spectrum's time grid whole: the least-squares fit, its
    /// residual and the status read the measured samples alone (an estimate fitted on its own
    /// predictions would confirm itself). The run bounds what a gap costs: over it the fit is
    /// extrapolated from the measured samples before it, and the imputed samples, which carry
    /// the old estimate's sinusoid in one block, hold at most a fifth of the Hann window's
    /// weight in the spectrum whose peak starts the fit (7 samples at its centre, where the
    /// weight is 1, against 37.5 in all), too little to move its peak to another vibration.
    /// Isolated bad readings between measured ones (a spike train) cost only the samples
    /// they take from the fit: its standard errors grow as `1 / sqrt(1 - share)`, by at most
    /// `sqrt(2)` at the half, and the measured samples stay the majority of the spectrum. A
    /// single bad reading, a spike train or a short stuck run keeps the lock; a longer gap
    /// loses it until it has left the window.
    pub max_imputed_share: f64,
}

impl Default for VibrationSettings {
    fn default() -> Self {
        Self {
            sample_period_s: 0.02,
            window_len: 75,
            min_window_len: 25,
            fft_len: 256,
            min_frequency_hz: 1.5,
            max_frequency_hz: 20.0,
            gauss_newton_iterations: 5,
            quiet_rate_amplitude_dps: 0.5,
            lock_residual_ratio: 0.05,
            noise_allowance_dps: 0.15,
            min_cycles: 2.0,
            gyro_range_dps: 500.0,
            gyro_filter: GyroFilterModel::default(),
            max_imputed_share: 0.1,
        }
    }
}

impl VibrationSettings {
    /// Checks every field; the first violation is returned, naming the field.
    ///
    /// # Errors
    /// [`VibrationError::InvalidSetting`](super::VibrationError::InvalidSetting) naming the
    /// field (`gyro_filter.cutoff_hz` for the nested filter).
    pub fn validate(&self) -> Result<()> {
        self.gyro_filter.validate()?;
        if !(self.sample_period_s.is_finite() && self.sample_period_s > 0.0) {
            return Err(invalid(
                "sample_period_s",
                self.sample_period_s,
                "must be finite and > 0",
            ));
        }
        if self.min_window_len < MIN_WINDOW_LEN {
            return Err(invalid(
                "min_window_len",
                self.min_window_len,
                "must be at least 8",
            ));
        }
        if self.window_len < self.min_window_len {
            return Err(invalid(
                "window_len",
                self.window_len,
                "must be at least min_window_len",
            ));
        }
        if self.fft_len < self.window_len {
            return Err(invalid(
                "fft_len",
                self.fft_len,
                "must be at least window_len",
            ));
        }
        if self.fft_len > MAX_FFT_LEN {
            return Err(invalid(
                "fft_len",
                self.fft_len,
                "must be at most 262144 (2^18; a window longer than the longest run holds nothing more)",
            ));
        }
        let nyquist = 0.5 / self.sample_period_s;
        if !(self.min_frequency_hz.is_finite() && self.min_frequency_hz > 0.0) {
            return Err(invalid(
                "min_frequency_hz",
                self.min_frequency_hz,
                "must be finite and > 0",
            ));
        }
        if !(self.max_frequency_hz.is_finite()
            && self.max_frequency_hz > self.min_frequency_hz
            && self.max_frequency_hz < nyquist
            && self.max_frequency_hz < 0.5 * self.gyro_filter.sample_rate_hz)
        {
            return Err(invalid(
                "max_frequency_hz",
                self.max_frequency_hz,
                "must be finite, above min_frequency_hz and below both 0.5 / sample_period_s \
                 and half the gyro's sample rate",
            ));
        }
        // The search band must contain at least one interior FFT bin.
        let bin_hz = 1.0 / (self.fft_len as f64 * self.sample_period_s);
        if self.max_frequency_hz - self.min_frequency_hz < bin_hz {
            return Err(invalid(
                "max_frequency_hz",
                self.max_frequency_hz,
                "the band min_frequency_hz..max_frequency_hz must span at least one FFT bin",
            ));
        }
        let non_negative = [
            ("quiet_rate_amplitude_dps", self.quiet_rate_amplitude_dps),
            ("noise_allowance_dps", self.noise_allowance_dps),
            ("min_cycles", self.min_cycles),
        ];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(invalid(field, value, "must be finite and >= 0"));
            }
        }
        if self.gyro_range_dps.is_nan() || self.gyro_range_dps <= 0.0 {
            return Err(invalid(
                "gyro_range_dps",
                self.gyro_range_dps,
                "must be > 0 (infinity keeps every reading)",
            ));
        }
        if !(self.max_imputed_share.is_finite() && (0.0..=0.5).contains(&self.max_imputed_share)) {
            return Err(invalid(
                "max_imputed_share",
                self.max_imputed_share,
                "must be finite and in [0, 0.5] (the measured samples must be the majority)",
            ));
        }
        if !(self.lock_residual_ratio.is_finite() && self.lock_residual_ratio > 0.0) {
            return Err(invalid(
                "lock_residual_ratio",
                self.lock_residual_ratio,
                "must be finite and > 0",
            ));
        }
        Ok(())
    }
}
