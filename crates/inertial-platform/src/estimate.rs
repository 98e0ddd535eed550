//! Gyro-bias calibration and integrated angles, as a real rig would measure them.
//!
//! The base is still for the first 2 s of every run, so the mean of the first readings is the
//! gyro's bias; afterwards the bias-corrected rate is integrated with the control step.
//!
//! ```
//! use inertial_platform::estimate::{GyroEstimate, GyroIntegrator, GyroIntegratorSettings};
//!
//! let settings = GyroIntegratorSettings { calibration_samples: 2, sample_period_s: 0.02 };
//! let mut integrator = GyroIntegrator::new(settings)?;
//! integrator.update(0.1);
//! integrator.update(0.3); // bias = 0.2
//! let estimate = integrator.update(1.2);
//! assert_eq!(estimate, GyroEstimate::Tracking { rate_dps: 1.0, angle_deg: 0.02 });
//! # Ok::<(), inertial_platform::Error>(())
//! ```

use crate::error::{Result, check};
use crate::plant::{CONTROL_STEP_S, GyroReadings};

/// Settings of a [`GyroIntegrator`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GyroIntegratorSettings {
    /// Number of readings averaged into the bias before integration starts. Default 94 (the
    /// readings of steps 0..93, all inside the 2 s quiet period).
    pub calibration_samples: usize,
    /// Time between readings, s. Default 0.02 (the control step).
    pub sample_period_s: f64,
}

impl Default for GyroIntegratorSettings {
    fn default() -> Self {
        Self {
            calibration_samples: 94,
            sample_period_s: CONTROL_STEP_S,
        }
    }
}

impl GyroIntegratorSettings {
    /// Checks: `sample_period_s` finite and > 0.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming the field.
    pub fn validate(&self) -> Result<()> {
        check::positive("sample_period_s", self.sample_period_s)
    }
}

/// What a [`GyroIntegrator`] knows after a reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GyroEstimate {
    /// Still averaging the bias.
    Calibrating,
    /// Bias known: the bias-corrected rate (deg/s) and the integrated angle (deg).
    Tracking {
        /// `y - bias`, deg/s.
        rate_dps: f64,
        /// The integrated angle after this reading, deg.
        angle_deg: f64,
    },
}

/// Bias calibration followed by rectangular integration of one gyro channel.
///
/// The first `calibration_samples` readings form the bias (their running mean); each later
/// reading `y` gives `rate = y - bias` and `angle += rate * sample_period_s`. A non-finite
/// reading counts as a missing sample: it uses up a calibration slot without entering the mean
/// (if every slot was missing the bias is 0), and while tracking it leaves the angle unchanged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroIntegrator {
    settings: GyroIntegratorSettings,
    seen: usize,
    bias_sum: f64,
    bias_count: usize,
    bias: f64,
    angle_deg: f64,
}

impl GyroIntegrator {
    /// A fresh integrator.
    ///
    /// # Errors
    /// From [`GyroIntegratorSettings::validate`].
    pub fn new(settings: GyroIntegratorSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Self::new_unchecked(settings))
    }

    /// The settings in use.
    pub fn settings(&self) -> &GyroIntegratorSettings {
        &self.settings
    }

    /// Forgets everything (bias, angle, count).
    pub fn reset(&mut self) {
        *self = Self::new_unchecked(self.settings);
    }

    fn new_unchecked(settings: GyroIntegratorSettings) -> Self {
        Self {
            settings,
            seen: 0,
            bias_sum: 0.0,
            bias_count: 0,
            bias: 0.0,
            angle_deg: 0.0,
        }
    }

    /// Feeds one reading (deg/s).
    pub fn update(&mut self, reading_dps: f64) -> GyroEstimate {
        let finite = reading_dps.is_finite();
        if self.seen < self.settings.calibration_samples {
            self.seen += 1;
            if finite {
                self.bias_sum += reading_dps;
                self.bias_count += 1;
                self.bias = self.bias_sum / self.bias_count as f64;
            }
            return GyroEstimate::Calibrating;
        }
        self.seen = self.seen.saturating_add(1);
        if !finite {
            return GyroEstimate::Tracking {
                rate_dps: 0.0,
                angle_deg: self.angle_deg,
            };
        }
        let rate_dps = reading_dps - self.bias;
        self.angle_deg += rate_dps * self.settings.sample_period_s;
        GyroEstimate::Tracking {
            rate_dps,
            angle_deg: self.angle_deg,
        }
    }

    /// Integrates a predicted reading (deg/s) in place of a missing one: as
    /// [`update`](Self::update) while tracking; during the calibration, or for a non-finite
    /// prediction, the estimate stays as it is (a prediction never enters the bias).
    pub fn bridge(&mut self, predicted_reading_dps: f64) -> GyroEstimate {
        if !self.is_tracking() || !predicted_reading_dps.is_finite() {
            return self.held();
        }
        self.update(predicted_reading_dps)
    }

    /// Takes back the integration of the last `steps` readings, each `reading_dps` (readings
    /// found bad after they were integrated, e.g. a gyro found frozen at that value); at most
    /// the readings integrated since the calibration.
    pub fn retract(&mut self, reading_dps: f64, steps: usize) -> GyroEstimate {
        let tracked = self.seen.saturating_sub(self.settings.calibration_samples);
        let steps = steps.min(tracked);
        if steps > 0 && reading_dps.is_finite() {
            let rate_dps = reading_dps - self.bias;
            self.angle_deg -= rate_dps * self.settings.sample_period_s * steps as f64;
        }
        self.held()
    }

    /// The estimate without a new reading: the angle held, no rate (`Calibrating` before the
    /// first tracked reading).
    fn held(&self) -> GyroEstimate {
        if self.is_tracking() {
            GyroEstimate::Tracking {
                rate_dps: 0.0,
                angle_deg: self.angle_deg,
            }
        } else {
            GyroEstimate::Calibrating
        }
    }

    /// The bias estimate so far, deg/s.
    pub fn bias_dps(&self) -> f64 {
        self.bias
    }

    /// Whether calibration is over (at least one reading has been integrated).
    pub fn is_tracking(&self) -> bool {
        self.seen > self.settings.calibration_samples
    }

    /// The integrated angle, deg (0 during calibration).
    pub fn angle_deg(&self) -> f64 {
        self.angle_deg
    }
}

/// Integrated platform and base angles from the two gyro channels (the base channel is
/// `y_p + y_b`), each with its own bias calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntegratedAngles {
    /// The platform gyro `y_p`.
    pub platform: GyroIntegrator,
    /// The base gyro `y_p + y_b`.
    pub base: GyroIntegrator,
}

impl IntegratedAngles {
    /// Both channels with the same settings.
    ///
    /// # Errors
    /// From [`GyroIntegratorSettings::validate`].
    pub fn new(settings: GyroIntegratorSettings) -> Result<Self> {
        Ok(Self {
            platform: GyroIntegrator::new(settings)?,
            base: GyroIntegrator::new(settings)?,
        })
    }

    /// Feeds one pair of readings; returns the (platform, base) estimates.
    pub fn update(&mut self, readings: GyroReadings) -> (GyroEstimate, GyroEstimate) {
        (
            self.platform.update(readings.y_p),
            self.base.update(readings.base_rate()),
        )
    }

    /// Forgets both channels.
    pub fn reset(&mut self) {
        self.platform.reset();
        self.base.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_readings_do_not_enter_the_bias() {
        let settings = GyroIntegratorSettings {
            calibration_samples: 3,
            sample_period_s: 0.5,
        };
        let mut g = GyroIntegrator::new(settings).unwrap();
        assert_eq!(g.update(1.0), GyroEstimate::Calibrating);
        assert_eq!(g.update(f64::NAN), GyroEstimate::Calibrating);
        assert_eq!(g.update(3.0), GyroEstimate::Calibrating);
        assert_eq!(g.bias_dps(), 2.0);
        assert!(!g.is_tracking());
        assert_eq!(
            g.update(4.0),
            GyroEstimate::Tracking {
                rate_dps: 2.0,
                angle_deg: 1.0
            }
        );
        assert_eq!(
            g.update(f64::INFINITY),
            GyroEstimate::Tracking {
                rate_dps: 0.0,
                angle_deg: 1.0
            }
        );
        assert!(g.is_tracking());
        g.reset();
        assert_eq!(g.angle_deg(), 0.0);
        assert_eq!(g.update(5.0), GyroEstimate::Calibrating);
    }
}
