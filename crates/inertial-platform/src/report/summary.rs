//! The one-line JSON summary of a `simulate` run.

use serde::Serialize;

use crate::control::FallbackCounts;
use crate::experiments::SimulateResult;

/// The keys printed by `simulate --json` (metrics over (5, 14] s; the gyro angle is the
/// integrated bias-corrected platform gyro; step times are the controller's call times).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// Controller name, e.g. `pid`.
    pub controller: String,
    /// Vibration amplitude, deg.
    pub amplitude_deg: f64,
    /// Vibration frequency, Hz.
    pub frequency_hz: f64,
    /// Seed of the run.
    pub seed: u64,
    /// Mean |true angle|, deg (`null` if the plant does not know it).
    pub mean_abs_angle_deg: Option<f64>,
    /// Mean |gyro-integrated angle|, deg.
    pub mean_abs_angle_gyro_deg: f64,
    /// Smallest command.
    pub pwm_min: f64,
    /// Largest command.
    pub pwm_max: f64,
    /// Fraction of commands at 40 or 60.
    pub saturated_fraction: f64,
    /// Median controller call time, microseconds.
    pub step_time_us_median: Option<f64>,
    /// 99th percentile of the controller call time, microseconds.
    pub step_time_us_p99: Option<f64>,
    /// What a supervising fallback counted (absent for an unsupervised controller).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fallback: Option<FallbackCounts>,
}

impl RunSummary {
    /// The summary of `result`.
    pub fn new(result: &SimulateResult) -> Self {
        let m = &result.run.metrics;
        Self {
            controller: result.controller.clone(),
            amplitude_deg: result.condition.amplitude_deg,
            frequency_hz: result.condition.frequency_hz,
            seed: result.seed,
            mean_abs_angle_deg: m.mean_abs_angle_deg,
            mean_abs_angle_gyro_deg: m.mean_abs_angle_gyro_deg,
            pwm_min: m.pwm_min,
            pwm_max: m.pwm_max,
            saturated_fraction: m.saturated_fraction,
            step_time_us_median: m.step_time_us_median,
            step_time_us_p99: m.step_time_us_p99,
            fallback: m.fallback,
        }
    }

    /// The summary as one line of JSON.
    pub fn to_json_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
    }
}
