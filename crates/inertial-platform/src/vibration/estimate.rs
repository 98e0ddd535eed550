//! The result of one analysis: the fitted base vibration, its status and quality.

use std::f64::consts::TAU;

/// How far the estimate can be trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum VibrationStatus {
    /// The fitted rate amplitude is below `quiet_rate_amplitude_dps`: the base is still (or the
    /// vibration is lost in sensor noise). Forecasts are zero.
    Quiet,
    /// A vibration is present but the window does not look like one steady sinusoid: the
    /// residual is above both `lock_residual_ratio` x the fitted RMS and
    /// `noise_allowance_dps`, the window holds fewer than `min_cycles` cycles, or the peak sits
    /// on the edge of the frequency band, or more than half the readings are clipped. Happens while the vibration ramps in or changes, until
    /// the window holds only the new steady motion.
    Settling,
    /// One steady sinusoid explains the window up to noise.
    Locked,
}

/// Diagnostics of the fit behind an estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VibrationQuality {
    /// Frequency of the interpolated FFT peak before Gauss-Newton refinement, Hz.
    pub spectral_frequency_hz: f64,
    /// Accepted Gauss-Newton steps.
    pub gauss_newton_steps: usize,
    /// RMS of the fit residual over the samples the fit used (neither clipped nor imputed),
    /// deg/s.
    pub residual_rms_dps: f64,
    /// `residual_rms_dps` divided by the RMS of the fitted sinusoid (as read by the gyro):
    /// far below the default lock threshold 0.05 for a steady vibration, much larger while
    /// the vibration ramps in. Large but finite when the fitted amplitude is 0.
    pub residual_ratio: f64,
    /// Change of the fitted amplitude from the older to the newer half of the window, relative
    /// to the whole window's amplitude (same frequency): about 0 when the window lies inside
    /// steady vibration, clearly positive while it ramps in, negative while it decays.
    pub envelope_change: f64,
    /// Cycles of the fitted frequency the window spans.
    pub cycles_in_window: f64,
    /// The spectral peak lies on the edge of the searched band.
    pub peak_at_band_edge: bool,
    /// Samples in the analysed window.
    pub window_samples: usize,
    /// Measured samples at or beyond the gyro's range (`gyro_range_dps`), left out of the fit.
    pub clipped_samples: usize,
    /// Imputed samples in the window ([`push_imputed`](super::VibrationEstimator::push_imputed):
    /// predictions standing in for bad readings), left out of the fit, of `residual_rms_dps`
    /// and of the status, which describe the measured samples only; counted in
    /// `window_samples` and `cycles_in_window` (they keep the time grid).
    pub imputed_samples: usize,
}

/// The base vibration fitted to the latest window, with times relative to the window's last
/// sample (`tau = 0`):
/// `theta_b(tau) = amplitude_deg * sin(2 pi frequency_hz tau + phase_rad)` and
/// `omega_b(tau) = rate_amplitude_dps * cos(2 pi frequency_hz tau + phase_rad)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VibrationEstimate {
    /// Trust level; see [`VibrationStatus`].
    pub status: VibrationStatus,
    /// Vibration frequency, Hz.
    pub frequency_hz: f64,
    /// Base-angle amplitude A, deg.
    pub amplitude_deg: f64,
    /// Base-rate amplitude `2 pi f A`, deg/s (gyro filter gain undone).
    pub rate_amplitude_dps: f64,
    /// Phase of the base angle at the last sample, rad in `[0, 2 pi)` (gyro lag undone).
    pub phase_rad: f64,
    /// Constant part of the readings (gyro bias plus drift), deg/s.
    pub offset_dps: f64,
    /// Gyro filter gain at `frequency_hz`, by which the readings were divided.
    pub gyro_gain: f64,
    /// Gyro filter phase at `frequency_hz` (negative: a lag), rad, which was added back.
    pub gyro_phase_rad: f64,
    /// Time between samples, s (the forecast's step).
    pub sample_period_s: f64,
    /// Fit diagnostics.
    pub quality: VibrationQuality,
}

impl VibrationEstimate {
    fn is_still(&self) -> bool {
        self.status == VibrationStatus::Quiet
    }

    /// Base angle, deg, at `tau_s` seconds after the last sample (0 when `Quiet`).
    pub fn angle_at(&self, tau_s: f64) -> f64 {
        if self.is_still() {
            return 0.0;
        }
        self.amplitude_deg * (TAU * self.frequency_hz * tau_s + self.phase_rad).sin()
    }

    /// True base rate, deg/s, at `tau_s` seconds after the last sample (0 when `Quiet`).
    pub fn rate_at(&self, tau_s: f64) -> f64 {
        if self.is_still() {
            return 0.0;
        }
        self.rate_amplitude_dps * (TAU * self.frequency_hz * tau_s + self.phase_rad).cos()
    }

    /// The base gyro's reading, deg/s, expected at `tau_s` seconds after the last sample:
    /// the rate through the filter's gain and lag plus the offset (the offset alone when
    /// `Quiet`).
    pub fn measured_rate_at(&self, tau_s: f64) -> f64 {
        if self.is_still() {
            return self.offset_dps;
        }
        let phase = TAU * self.frequency_hz * tau_s + self.phase_rad + self.gyro_phase_rad;
        self.offset_dps + self.gyro_gain * self.rate_amplitude_dps * phase.cos()
    }
}
