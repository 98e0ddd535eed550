//! Forecast of the base motion over the MPC horizon.

use super::estimate::VibrationEstimate;

/// Caller-owned forecast arrays over a horizon of `N` control steps.
///
/// Entry `j` (0-based) is the value at `(j + 1) * sample_period_s` after the estimate's last
/// sample, i.e. at the end of horizon step `j` when the last sample is the reading the MPC
/// acts on. Allocate once with [`new`](Self::new); [`VibrationEstimate::forecast_into`]
/// overwrites it without allocating.
#[derive(Debug, Clone, PartialEq)]
pub struct HorizonForecast {
    angle_deg: Vec<f64>,
    rate_dps: Vec<f64>,
    measured_rate_dps: Vec<f64>,
}

impl HorizonForecast {
    /// Zero forecast over `horizon` steps.
    pub fn new(horizon: usize) -> Self {
        Self {
            angle_deg: vec![0.0; horizon],
            rate_dps: vec![0.0; horizon],
            measured_rate_dps: vec![0.0; horizon],
        }
    }

    /// Number of horizon steps.
    pub fn horizon(&self) -> usize {
        self.angle_deg.len()
    }

    /// Forecast base angle, deg (zero-mean; the still base's angle is 0).
    pub fn angle_deg(&self) -> &[f64] {
        &self.angle_deg
    }

    /// Forecast true base rate, deg/s (gyro filter lag and gain undone, bias removed).
    pub fn rate_dps(&self) -> &[f64] {
        &self.rate_dps
    }

    /// Forecast base-gyro reading (`y_p + y_b`), deg/s: the filtered, biased rate the gyro will
    /// report, for models trained on readings.
    pub fn measured_rate_dps(&self) -> &[f64] {
        &self.measured_rate_dps
    }
}

impl VibrationEstimate {
    /// Fills `forecast` from this estimate (see [`HorizonForecast`] for the time of each entry).
    ///
    /// Behaviour by status: `Quiet` forecasts a still base (angle and rate 0, readings at the
    /// fitted offset); `Settling` and `Locked` both extrapolate the fitted sinusoid, and only
    /// `Locked` meets the documented accuracy, so consumers should check
    /// [`status`](VibrationEstimate::status).
    pub fn forecast_into(&self, forecast: &mut HorizonForecast) {
        let outputs = forecast
            .angle_deg
            .iter_mut()
            .zip(forecast.rate_dps.iter_mut())
            .zip(forecast.measured_rate_dps.iter_mut());
        for (j, ((angle, rate), measured)) in outputs.enumerate() {
            let tau = (j + 1) as f64 * self.sample_period_s;
            *angle = self.angle_at(tau);
            *rate = self.rate_at(tau);
            *measured = self.measured_rate_at(tau);
        }
    }
}
