//! Frequency response of the gyro's anti-aliasing filter, used to undo its gain and phase lag.

use std::f64::consts::{PI, SQRT_2};

use rustfft::num_complex::Complex;

use super::error::{Result, invalid};

/// The gyro's 2nd-order Butterworth low-pass, discretised by the bilinear transform (no
/// pre-warping) and run at the gyro's internal sample rate (plant.md, "Gyros").
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GyroFilterModel {
    /// Cut-off frequency in Hz. Default: 42.0.
    pub cutoff_hz: f64,
    /// The gyro's internal sample rate in Hz. Default: 1000.0.
    pub sample_rate_hz: f64,
}

impl Default for GyroFilterModel {
    fn default() -> Self {
        Self {
            cutoff_hz: 42.0,
            sample_rate_hz: 1000.0,
        }
    }
}

/// Gain and phase of the gyro filter at one frequency.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterResponse {
    /// |H| (dimensionless, 1 at DC).
    pub gain: f64,
    /// arg H in radians; negative, a lag.
    pub phase_rad: f64,
}

impl GyroFilterModel {
    /// Checks `0 < cutoff_hz < sample_rate_hz / 2`, both finite.
    pub fn validate(&self) -> Result<()> {
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return Err(invalid(
                "gyro_filter.sample_rate_hz",
                self.sample_rate_hz,
                "must be finite and > 0",
            ));
        }
        if !(self.cutoff_hz.is_finite()
            && self.cutoff_hz > 0.0
            && self.cutoff_hz < 0.5 * self.sample_rate_hz)
        {
            return Err(invalid(
                "gyro_filter.cutoff_hz",
                self.cutoff_hz,
                "must be finite, > 0 and below the Nyquist frequency sample_rate_hz / 2",
            ));
        }
        Ok(())
    }

    /// Direct-form coefficients `(c0, c1, c2, a1, a2)` exactly as plant.md defines them:
    /// `y[n] = c0 r[n] + c1 r[n-1] + c2 r[n-2] - a1 y[n-1] - a2 y[n-2]`.
    pub fn coefficients(&self) -> (f64, f64, f64, f64, f64) {
        let k = (PI * self.cutoff_hz / self.sample_rate_hz).tan();
        let norm = 1.0 / (1.0 + SQRT_2 * k + k * k);
        let c0 = k * k * norm;
        let a1 = 2.0 * (k * k - 1.0) * norm;
        let a2 = (1.0 - SQRT_2 * k + k * k) * norm;
        (c0, 2.0 * c0, c0, a1, a2)
    }

    /// Steady-state gain and phase of the filter for a sinusoid of `frequency_hz`.
    pub fn response(&self, frequency_hz: f64) -> FilterResponse {
        let (c0, c1, c2, a1, a2) = self.coefficients();
        let omega = 2.0 * PI * frequency_hz / self.sample_rate_hz;
        let z1 = Complex::from_polar(1.0, -omega);
        let z2 = z1 * z1;
        let h = (c0 + z1 * c1 + z2 * c2) / (1.0 + z1 * a1 + z2 * a2);
        FilterResponse {
            gain: h.norm(),
            phase_rad: h.arg(),
        }
    }
}
