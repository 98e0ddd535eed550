//! Forecast of the base motion over the MPC horizon.

use sampo_core::Forecast;

use super::error::{Result, VibrationError};
use super::estimate::VibrationEstimate;

/// A base-motion signal that can fill a column of an MPC [`Forecast`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub enum BaseSignal {
    /// Base angle, deg ([`HorizonForecast::angle_deg`]).
    AngleDeg,
    /// True base rate, deg/s ([`HorizonForecast::rate_dps`]).
    RateDps,
    /// Expected base-gyro reading, deg/s ([`HorizonForecast::measured_rate_dps`]).
    MeasuredRateDps,
}

/// Caller-owned forecast arrays over the rows of a horizon.
///
/// Row `j` (0-based) is the value at `j * sample_period_s` after the estimate's last sample:
/// row 0 is the estimate at the last sample (the reading the MPC acts on), row `j` the value
/// `j` control steps later, as the rows of a [`Forecast`] (whose docs define the convention).
/// A model that reads one row ahead over a horizon of `N` steps needs `N + 1` rows. Allocate
/// once with [`new`](Self::new); [`VibrationEstimate::forecast_into`] overwrites it without
/// allocating.
#[derive(Debug, Clone, PartialEq)]
pub struct HorizonForecast {
    angle_deg: Vec<f64>,
    rate_dps: Vec<f64>,
    measured_rate_dps: Vec<f64>,
}

impl HorizonForecast {
    /// Zero forecast of `rows` rows (times `0, 1, ..., rows - 1` steps after the last sample).
    pub fn new(rows: usize) -> Self {
        Self {
            angle_deg: vec![0.0; rows],
            rate_dps: vec![0.0; rows],
            measured_rate_dps: vec![0.0; rows],
        }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.angle_deg.len()
    }

    /// Sets every row to 0 (no forecast).
    pub fn clear(&mut self) {
        for column in [
            &mut self.angle_deg,
            &mut self.rate_dps,
            &mut self.measured_rate_dps,
        ] {
            column.fill(0.0);
        }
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
            let tau = j as f64 * self.sample_period_s;
            *angle = self.angle_at(tau);
            *rate = self.rate_at(tau);
            *measured = self.measured_rate_at(tau);
        }
    }
}

impl VibrationEstimate {
    /// Fills the exogenous [`Forecast`] of `sampo-core`: row `k` gets, in the order of
    /// `signals`, the values at horizon time `k` (`k * sample_period_s` after the last sample;
    /// row 0 is the estimate at the last sample), the convention of [`Forecast`], as in
    /// [`HorizonForecast`]. Does not allocate.
    ///
    /// # Errors
    /// [`VibrationError::ForecastColumns`] if `forecast.n_exo() != signals.len()`.
    pub fn fill_exogenous(&self, forecast: &mut Forecast, signals: &[BaseSignal]) -> Result<()> {
        if forecast.n_exo() != signals.len() {
            return Err(VibrationError::ForecastColumns {
                signals: signals.len(),
                n_exo: forecast.n_exo(),
            });
        }
        if signals.is_empty() {
            return Ok(());
        }
        for (k, row) in forecast
            .as_mut_slice()
            .chunks_exact_mut(signals.len())
            .enumerate()
        {
            let tau = k as f64 * self.sample_period_s;
            for (value, signal) in row.iter_mut().zip(signals) {
                *value = match signal {
                    BaseSignal::AngleDeg => self.angle_at(tau),
                    BaseSignal::RateDps => self.rate_at(tau),
                    BaseSignal::MeasuredRateDps => self.measured_rate_at(tau),
                };
            }
        }
        Ok(())
    }
}
