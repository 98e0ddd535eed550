//! A state estimate for the EM-MPC: the gyro-integrated platform angle corrected by a Kalman
//! filter that reads the learned model's one-step rate errors ([`AngleFilter`]).
//!
//! The integrated angle `theta_int = theta + delta` carries an offset `delta` that grows from
//! the bias calibration's error `beta` (the mean of a few noisy readings) and the angle random
//! walk of the gyro's white noise. The learned model sees the absolute angle through the
//! stiffness of the cable and gravity: its one-step rate prediction from a state whose angle is
//! off by `delta` is off by `-h delta`, `h` the model's sensitivity to its angle (a finite
//! difference on the model itself). The filter estimates `[delta, beta]` from these errors:
//! state `delta(k+1) = delta(k) + dt beta(k) + w`, `beta` constant (plus an optional drift),
//! measurement the one-step rate error `nu = -h (delta - delta_hat) + v`. Everything it uses
//! comes from the readings and the model: the per-reading noise from the calibration readings
//! (their sample deviation; `beta`'s prior deviation is that over the square root of their
//! count, the random walk's step that times the sample period), the error variance `R` from
//! the running mean square of the errors.
//!
//! With `model_bias` a third state, a slowly moving bias `c` of the model's error, enters the
//! measurement (`nu = -h (delta - delta_hat) + c + v`).
//!
//! It is off by default. Measured (docs/inertial-platform.md, "State estimate"): on the default
//! plant it lowers the mean true angle at (8, 4.8), (6, 4.8) and (5, 3.2) over 9 seeds, though
//! not on every seed; on a lighter plant with a stiffer cable it helps at (8, 4.8) and loses at (6, 4.8).
//! What it sees is mostly the mean of the model's error, which it reads as an offset: with
//! `model_bias`, which tells the two apart through the variation of `h` alone, it corrects
//! almost nothing.

use sampo_core::Dynamics;
use sampo_core::Forecast;
use sampo_core::learned::IntegratedState;
use serde::{Deserialize, Serialize};

use super::compensation::fill_one_step_forecast;
use super::em_mpc::EmMpcError;
use crate::identify::PlatformModel;

/// Settings of the [`AngleFilter`] (`EmMpcSettings::angle_filter`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AngleFilterSettings {
    /// Correct the integrated angle by the filter's offset estimate. Default `false` (the
    /// controller regulates the gyro-integrated angle).
    pub enabled: bool,
    /// Random-walk density of the calibrated bias, deg/s per sqrt(s) (`>= 0`): the gyro's
    /// bias drift, which the calibration readings cannot show. Default 0.
    pub bias_drift_dps_per_sqrt_s: f64,
    /// Step of the finite difference for the model's sensitivity to its angle, deg (`> 0`).
    /// Default 0.01.
    pub sensitivity_step_deg: f64,
    /// Steps over which the error variance `R` is averaged (`>= 1`; an exponential average
    /// after the first `residual_window` errors). Default 200 (4 s).
    pub residual_window: usize,
    /// Errors collected before the filter corrects (`>= 1`; they set `R`). Default 25.
    pub min_residuals: usize,
    /// Estimate a slowly moving bias `c` of the model's one-step error beside the offset
    /// (measurement `nu = -h (delta - delta_hat) + c + v`), so that a model's mean error is
    /// not taken for an angle offset; the offset is then seen through the variation of `h`
    /// (the cable's stiffening over the vibration). Default `false`: measured on the default
    /// plant (docs/inertial-platform.md) the variation carries too little of the offset, and the
    /// filter with this state corrects almost nothing.
    pub model_bias: bool,
}

impl Default for AngleFilterSettings {
    fn default() -> Self {
        Self {
            enabled: false,
            bias_drift_dps_per_sqrt_s: 0.0,
            sensitivity_step_deg: 0.01,
            residual_window: 200,
            min_residuals: 25,
            model_bias: false,
        }
    }
}

impl AngleFilterSettings {
    /// Checks: `bias_drift_dps_per_sqrt_s` finite and `>= 0`, `sensitivity_step_deg` finite
    /// and `> 0`, `residual_window` and `min_residuals` `>= 1`.
    ///
    /// # Errors
    /// [`EmMpcError::InvalidSetting`] naming `angle_filter.<field>`.
    pub fn validate(&self) -> Result<(), EmMpcError> {
        use sampo_core::setting::check;
        let nest = |e: sampo_core::InvalidSetting| {
            let mut path = vec!["angle_filter"];
            path.extend(e.path.iter().copied());
            EmMpcError::InvalidSetting(sampo_core::InvalidSetting { path, ..e })
        };
        check::non_negative("bias_drift_dps_per_sqrt_s", self.bias_drift_dps_per_sqrt_s)
            .map_err(nest)?;
        check::positive("sensitivity_step_deg", self.sensitivity_step_deg).map_err(nest)?;
        check::at_least("residual_window", self.residual_window, 1, "must be >= 1")
            .map_err(nest)?;
        check::at_least("min_residuals", self.min_residuals, 1, "must be >= 1").map_err(nest)?;
        Ok(())
    }
}

/// What the filter did in a run (diagnostics of [`super::EmMpcStats`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct AngleFilterStats {
    /// Corrections applied (steps with an update).
    pub updates: usize,
    /// The last offset estimate, deg (subtracted from the integrated angle).
    pub offset_deg: f64,
    /// Its standard deviation, deg.
    pub offset_sd_deg: f64,
    /// The bias estimate, deg/s.
    pub bias_dps: f64,
    /// The prior deviation of the calibrated bias, deg/s (from the calibration readings).
    pub bias_prior_sd_dps: f64,
    /// The estimated bias of the model's one-step error, deg/s (0 unless `model_bias`).
    pub model_bias_dps: f64,
}

/// The Kalman filter of the integrated angle's offset (module docs).
#[derive(Debug, Clone)]
pub struct AngleFilter {
    settings: AngleFilterSettings,
    sample_period_s: f64,
    /// Calibration readings: count, mean and sum of squared deviations (Welford).
    calibration: (usize, f64, f64),
    /// `[delta, beta, c]` (c the model's error bias) and its covariance; `None` before the
    /// first tracked reading.
    estimate: Option<([f64; 3], [[f64; 3]; 3])>,
    /// Running mean square of the one-step errors and their count.
    residual_ms: f64,
    residuals: usize,
    /// Per-step variance of the angle random walk, deg^2.
    walk_variance: f64,
    scratch: IntegratedState,
    scratch_shifted: IntegratedState,
    forecast: Forecast,
    stats: AngleFilterStats,
}

impl AngleFilter {
    /// A filter for `model`'s states, readings every `sample_period_s`.
    ///
    /// # Errors
    /// From [`AngleFilterSettings::validate`].
    pub fn new(
        settings: AngleFilterSettings,
        model: &PlatformModel,
        state: &IntegratedState,
        sample_period_s: f64,
    ) -> Result<Self, EmMpcError> {
        settings.validate()?;
        let n_e = model.spec().narx.num_exogenous();
        let forecast = if n_e == 0 {
            Forecast::none()
        } else {
            Forecast::zeros(model.forecast_rows_needed(1), n_e)
        };
        Ok(Self {
            settings,
            sample_period_s,
            calibration: (0, 0.0, 0.0),
            estimate: None,
            residual_ms: 0.0,
            residuals: 0,
            walk_variance: 0.0,
            scratch: state.clone(),
            scratch_shifted: state.clone(),
            forecast,
            stats: AngleFilterStats::default(),
        })
    }

    /// Whether the filter corrects the angle.
    pub fn enabled(&self) -> bool {
        self.settings.enabled
    }

    /// Forgets everything but the settings and buffers.
    pub fn reset(&mut self) {
        self.calibration = (0, 0.0, 0.0);
        self.estimate = None;
        self.residual_ms = 0.0;
        self.residuals = 0;
        self.walk_variance = 0.0;
        self.stats = AngleFilterStats::default();
    }

    /// The run's diagnostics.
    pub fn stats(&self) -> AngleFilterStats {
        self.stats
    }

    /// Feeds a good platform reading of the bias calibration (deg/s).
    pub fn calibration_reading(&mut self, reading_dps: f64) {
        if !self.settings.enabled || !reading_dps.is_finite() {
            return;
        }
        let (n, mean, m2) = &mut self.calibration;
        *n += 1;
        let d = reading_dps - *mean;
        *mean += d / *n as f64;
        *m2 += d * (reading_dps - *mean);
    }

    /// The current offset estimate `delta_hat`, deg (0 before the first update).
    pub fn offset_deg(&self) -> f64 {
        self.estimate.map_or(0.0, |(x, _)| x[0])
    }

    /// One tracked step: propagates the estimate, and when `before` is a measured state with
    /// filled lags (`valid`) updates it with the model's one-step error against `rate_dps`
    /// (`applied` the PWM of the step, `exogenous_before`/`after` the base signals at its
    /// start and end). Returns the corrected angle `angle_deg - delta_hat`.
    #[allow(clippy::too_many_arguments)]
    pub fn correct(
        &mut self,
        model: &PlatformModel,
        before: &IntegratedState,
        applied: f64,
        exogenous_before: &[f64],
        exogenous_after: &[f64],
        rate_dps: f64,
        angle_deg: f64,
        valid: bool,
    ) -> f64 {
        if !self.settings.enabled {
            return angle_deg;
        }
        let dt = self.sample_period_s;
        let (mut x, mut p) = match self.estimate {
            Some(e) => e,
            None => {
                let (n, _, m2) = self.calibration;
                let reading_var = if n >= 2 { m2 / (n - 1) as f64 } else { 0.0 };
                let bias_var = if n >= 1 { reading_var / n as f64 } else { 0.0 };
                self.walk_variance = reading_var * dt * dt;
                self.stats.bias_prior_sd_dps = bias_var.sqrt();
                let mut p = [[0.0; 3]; 3];
                p[1][1] = bias_var;
                ([0.0; 3], p)
            }
        };
        // Predict: delta += dt beta (+ walk), beta += drift, the model's bias c drifts.
        let f = [[1.0, dt, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        x[0] += dt * x[1];
        let mut fp = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                fp[i][j] = (0..3).map(|l| f[i][l] * p[l][j]).sum();
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                p[i][j] = (0..3).map(|l| fp[i][l] * f[j][l]).sum();
            }
        }
        p[0][0] += self.walk_variance;
        p[1][1] += self.settings.bias_drift_dps_per_sqrt_s.powi(2) * dt;
        if self.settings.model_bias && self.residuals >= self.settings.min_residuals {
            // The bias may move over about one averaging window.
            p[2][2] += self.residual_ms / self.settings.residual_window as f64;
        }
        if valid
            && let Some((nu, h)) = self.one_step_error(
                model,
                before,
                applied,
                exogenous_before,
                exogenous_after,
                rate_dps,
            )
        {
            self.residuals += 1;
            let weight = 1.0 / self.residuals.min(self.settings.residual_window) as f64;
            self.residual_ms += weight * (nu * nu - self.residual_ms);
            if self.residuals == self.settings.min_residuals && self.settings.model_bias {
                // The bias's prior: as large as the errors themselves.
                p[2][2] = self.residual_ms;
            }
            if self.residuals >= self.settings.min_residuals && self.residual_ms > 0.0 {
                // Innovation nu (the error from the estimate) with H = [-h, 0, 1 or 0].
                let hv = [-h, 0.0, if self.settings.model_bias { 1.0 } else { 0.0 }];
                let ph: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| p[i][j] * hv[j]).sum());
                let s = (0..3).map(|i| hv[i] * ph[i]).sum::<f64>() + self.residual_ms;
                let innovation = nu - hv[2] * x[2];
                let k: [f64; 3] = std::array::from_fn(|i| ph[i] / s);
                for i in 0..3 {
                    x[i] += k[i] * innovation;
                }
                // P -= K (H P); H P is ph transposed (P symmetric).
                for i in 0..3 {
                    for j in 0..3 {
                        p[i][j] -= k[i] * ph[j];
                    }
                }
                self.stats.updates += 1;
            }
        }
        if !(x.iter().all(|v| v.is_finite()) && p.iter().flatten().all(|v| v.is_finite())) {
            // A non-finite model output must not reach the angle: start over from the prior.
            self.estimate = None;
            return angle_deg;
        }
        self.estimate = Some((x, p));
        self.stats.offset_deg = x[0];
        self.stats.offset_sd_deg = p[0][0].max(0.0).sqrt();
        self.stats.bias_dps = x[1];
        self.stats.model_bias_dps = x[2];
        angle_deg - x[0]
    }

    /// The model's one-step rate error from `before` and its sensitivity to the angle,
    /// `None` if either is not finite.
    fn one_step_error(
        &mut self,
        model: &PlatformModel,
        before: &IntegratedState,
        applied: f64,
        exogenous_before: &[f64],
        exogenous_after: &[f64],
        rate_dps: f64,
    ) -> Option<(f64, f64)> {
        fill_one_step_forecast(&mut self.forecast, exogenous_before, exogenous_after);
        let eps = self.settings.sensitivity_step_deg;
        self.scratch.clone_from(before);
        self.scratch_shifted.clone_from(before);
        self.scratch_shifted.integral += eps;
        model.step(&mut self.scratch, &[applied], 0, &self.forecast);
        model.step(&mut self.scratch_shifted, &[applied], 0, &self.forecast);
        let predicted = self.scratch.output();
        let h = (self.scratch_shifted.output() - predicted) / eps;
        let nu = rate_dps - predicted;
        (nu.is_finite() && h.is_finite()).then_some((nu, h))
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    use sampo_core::learned::LinearModel;

    use super::*;
    use crate::identify::{PlatformRegressor, narx_spec};

    /// A model whose rate increment is `stiffness * rel(k)` (deg/s per deg and step).
    fn stiff_model(stiffness: f64) -> PlatformModel {
        let spec = narx_spec();
        let probe = PlatformModel::new(
            spec.clone(),
            PlatformRegressor::Linear(
                LinearModel::new(vec![0.0; spec.num_features()], 0.0, vec![], vec![]).unwrap(),
            ),
        )
        .unwrap();
        let rel = probe
            .feature_names()
            .iter()
            .position(|n| n == "rel(k)")
            .unwrap();
        let mut w = vec![0.0; spec.num_features()];
        w[rel] = stiffness;
        let linear = LinearModel::new(w, 0.0, vec![], vec![]).unwrap();
        PlatformModel::new(spec, PlatformRegressor::Linear(linear)).unwrap()
    }

    /// The plant is the model plus white process noise, the gyro reads its rate plus a
    /// calibration error; returns the mean |angle error| over the last half of the run for
    /// the integrated and for the filter's corrected angle.
    fn run(enabled: bool, seed: u64) -> (f64, f64) {
        let model = stiff_model(-0.5);
        let settings = AngleFilterSettings {
            enabled,
            ..AngleFilterSettings::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let reading_noise = Normal::new(0.0, 0.5).unwrap();
        let process = Normal::new(0.0, 0.2).unwrap();
        let dt = 0.02;
        let mut state = model
            .constant_state(0.0, &[50.0], &[0.0, 0.0], 0.0)
            .unwrap();
        let mut filter = AngleFilter::new(settings, &model, &state, dt).unwrap();
        // Calibration at rest: the bias estimate's error is the mean of the readings' noise.
        let readings: Vec<f64> = (0..94).map(|_| reading_noise.sample(&mut rng)).collect();
        for &r in &readings {
            filter.calibration_reading(r);
        }
        let bias_error = readings.iter().sum::<f64>() / 94.0;
        let (mut theta, mut v, mut theta_int) = (0.0, 0.0, 0.0);
        let (mut err_int, mut err_filter, mut n) = (0.0, 0.0, 0);
        let steps = 2000;
        for k in 0..steps {
            // A slow base motion so that rel(k) and the angle part.
            let a = 2.0 * (0.01 * k as f64).sin();
            let a_next = 2.0 * (0.01 * (k + 1) as f64).sin();
            v += -0.5 * (theta - a) + process.sample(&mut rng);
            theta += dt * v;
            let measured = v - bias_error + reading_noise.sample(&mut rng);
            theta_int += dt * measured;
            let corrected = filter.correct(
                &model,
                &state,
                50.0,
                &[0.0, a],
                &[0.0, a_next],
                measured,
                theta_int,
                k >= 4,
            );
            model
                .observe(&mut state, &[50.0], &[0.0, a], measured, corrected)
                .unwrap();
            if k >= steps / 2 {
                err_int += (theta_int - theta).abs();
                err_filter += (corrected - theta).abs();
                n += 1;
            }
        }
        (err_int / n as f64, err_filter / n as f64)
    }

    #[test]
    fn the_filter_removes_most_of_a_calibration_error_a_stiff_model_can_see() {
        for seed in 0..3 {
            let (integrated, filtered) = run(true, seed);
            assert!(
                integrated > 0.05,
                "seed {seed}: integrated error {integrated}"
            );
            assert!(
                filtered < 0.25 * integrated,
                "seed {seed}: filtered {filtered} against integrated {integrated}"
            );
        }
    }

    #[test]
    fn off_it_returns_the_integrated_angle() {
        let (integrated, filtered) = run(false, 7);
        assert_eq!(integrated, filtered);
    }

    #[test]
    fn invalid_settings_name_their_field() {
        let bad = [
            AngleFilterSettings {
                bias_drift_dps_per_sqrt_s: -1.0,
                ..Default::default()
            },
            AngleFilterSettings {
                sensitivity_step_deg: 0.0,
                ..Default::default()
            },
            AngleFilterSettings {
                residual_window: 0,
                ..Default::default()
            },
            AngleFilterSettings {
                min_residuals: 0,
                ..Default::default()
            },
        ];
        let fields = bad.map(|s| match s.validate() {
            Err(EmMpcError::InvalidSetting(e)) => e.path.join("."),
            other => panic!("{other:?}"),
        });
        assert_eq!(
            fields,
            [
                "angle_filter.bias_drift_dps_per_sqrt_s",
                "angle_filter.sensitivity_step_deg",
                "angle_filter.residual_window",
                "angle_filter.min_residuals"
            ]
        );
    }
}
