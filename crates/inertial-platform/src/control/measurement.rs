//! One measurement per control step: everything a controller may need from the two gyro
//! readings, computed once by the loop and handed to every controller.
//!
//! [`MeasurementPipeline::update`] turns the readings that close step `k - 1` into a
//! [`Measurement`] for the command of step `k`: the raw readings, the bias-corrected rates and
//! gyro-integrated angles of the platform and the base ([`IntegratedAngles`]), and, when the
//! controller asks for it ([`Controller::needs`](super::Controller::needs)), the base-vibration
//! estimate and its [`HorizonForecast`]. No controller integrates a gyro or runs a vibration
//! estimator of its own, so two controllers compared on one run see the same numbers, and a
//! fallback controller continues from the same state as the one it replaces.

use crate::error::Result;
use crate::estimate::{GyroEstimate, GyroIntegratorSettings, IntegratedAngles};
use crate::plant::GyroReadings;
use crate::vibration::{
    HorizonForecast, VibrationEstimate, VibrationEstimator, VibrationSettings, VibrationStatus,
};

/// What a controller asks the loop to compute besides the gyro angles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MeasurementNeeds {
    /// Estimate the base vibration every step. Default `false` (the PID and `Hold` do not
    /// need it, and it is the costly part).
    pub vibration: bool,
    /// Rows of the base-motion forecast ([`Measurement::forecast`]); row `j` is `j` steps
    /// after the readings (see [`Forecast`](sampo_core::Forecast) for the convention). A
    /// model reading one row ahead over a horizon `N` needs `N + 1`. Default 0; more than 0
    /// implies `vibration`.
    pub forecast_rows: usize,
}

impl MeasurementNeeds {
    /// The union of two controllers' needs (e.g. an MPC and the PID it falls back to).
    pub fn union(self, other: Self) -> Self {
        Self {
            vibration: self.vibration || other.vibration,
            forecast_rows: self.forecast_rows.max(other.forecast_rows),
        }
    }

    fn wants_vibration(&self) -> bool {
        self.vibration || self.forecast_rows > 0
    }
}

/// Settings of a [`MeasurementPipeline`].
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeasurementSettings {
    /// Bias calibration and integration of both gyro channels. Default
    /// [`GyroIntegratorSettings::default`] (bias from the readings of steps 0..93, 0.02 s).
    pub gyro: GyroIntegratorSettings,
    /// The base-vibration estimator (used only when a controller needs it). Default
    /// [`VibrationSettings::default`].
    pub vibration: VibrationSettings,
}

impl MeasurementSettings {
    /// Checks both parts.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`](crate::Error::InvalidParameter) for the gyro settings,
    /// [`Error::Vibration`](crate::Error::Vibration) for the vibration settings.
    pub fn validate(&self) -> Result<()> {
        self.gyro.validate()?;
        self.vibration.validate()?;
        Ok(())
    }
}

/// What the controller of step `k` knows: the readings that closed step `k - 1` and what the
/// loop derived from them.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurement {
    /// The step the command is for (`k >= 1`).
    pub k: usize,
    /// The raw readings.
    pub readings: GyroReadings,
    /// Time between readings, s (the control step).
    pub sample_period_s: f64,
    /// Platform gyro: calibrating, or the bias-corrected rate (deg/s) and integrated angle
    /// (deg). On a non-finite reading the angle is held and the rate is 0.
    pub platform: GyroEstimate,
    /// Base gyro (`y_p + y_b`), as `platform`.
    pub base: GyroEstimate,
    /// The base-vibration estimate, when a controller asked for it and the estimator's window
    /// holds enough finite readings (`None` otherwise, e.g. for 1.5 s after a non-finite
    /// reading, which stays in the window).
    pub vibration: Option<VibrationEstimate>,
    forecast: HorizonForecast,
}

impl Measurement {
    /// Whether both readings are finite; a controller must not use a non-finite one.
    pub fn is_finite(&self) -> bool {
        self.readings.is_finite()
    }

    /// The vibration estimate if it is [`VibrationStatus::Locked`].
    pub fn locked_vibration(&self) -> Option<&VibrationEstimate> {
        self.vibration
            .as_ref()
            .filter(|e| e.status == VibrationStatus::Locked)
    }

    /// The base-motion forecast from [`Measurement::vibration`] (row `j` is `j` steps after
    /// the readings; row 0 is the estimate at the readings themselves), with the rows the
    /// controller asked for; all zero while `vibration` is `None`.
    pub fn forecast(&self) -> &HorizonForecast {
        &self.forecast
    }
}

/// Computes one [`Measurement`] per control step. Every buffer is allocated by
/// [`new`](Self::new); [`update`](Self::update) does not allocate.
#[derive(Debug, Clone)]
pub struct MeasurementPipeline {
    angles: IntegratedAngles,
    vibration: Option<VibrationEstimator>,
    measurement: Measurement,
}

impl MeasurementPipeline {
    /// A pipeline computing what `needs` asks for.
    ///
    /// # Errors
    /// From [`MeasurementSettings::validate`].
    pub fn new(settings: MeasurementSettings, needs: MeasurementNeeds) -> Result<Self> {
        settings.validate()?;
        let vibration = needs
            .wants_vibration()
            .then(|| VibrationEstimator::new(settings.vibration))
            .transpose()?;
        Ok(Self {
            angles: IntegratedAngles::new(settings.gyro)?,
            vibration,
            measurement: Measurement {
                k: 0,
                readings: GyroReadings { y_p: 0.0, y_b: 0.0 },
                sample_period_s: settings.gyro.sample_period_s,
                platform: GyroEstimate::Calibrating,
                base: GyroEstimate::Calibrating,
                vibration: None,
                forecast: HorizonForecast::new(needs.forecast_rows),
            },
        })
    }

    /// Forgets every reading (keeps the settings and the buffers).
    pub fn reset(&mut self) {
        self.angles.reset();
        if let Some(estimator) = &mut self.vibration {
            estimator.clear();
        }
        let m = &mut self.measurement;
        m.k = 0;
        m.readings = GyroReadings { y_p: 0.0, y_b: 0.0 };
        m.platform = GyroEstimate::Calibrating;
        m.base = GyroEstimate::Calibrating;
        m.vibration = None;
        m.forecast.clear();
    }

    /// The latest measurement.
    pub fn measurement(&self) -> &Measurement {
        &self.measurement
    }

    /// Takes the readings that closed step `k - 1` and returns the measurement for step `k`.
    ///
    /// A non-finite reading does not enter the gyro integrators (no calibration slot is used,
    /// the angles are held), so the angles stay those of the finite readings; it does enter
    /// the vibration window (its time base must stay right), which yields no estimate until
    /// it has left the window.
    pub fn update(&mut self, readings: GyroReadings, k: usize) -> &Measurement {
        let m = &mut self.measurement;
        m.k = k;
        m.readings = readings;
        if readings.is_finite() {
            (m.platform, m.base) = self.angles.update(readings);
        } else {
            m.platform = held(m.platform);
            m.base = held(m.base);
        }
        if let Some(estimator) = &mut self.vibration {
            estimator.push(readings.base_rate());
            m.vibration = estimator.estimate().ok();
            match &m.vibration {
                Some(estimate) => estimate.forecast_into(&mut m.forecast),
                None => m.forecast.clear(),
            }
        }
        &self.measurement
    }
}

/// The estimate after a missing reading: the angle held, no rate.
fn held(estimate: GyroEstimate) -> GyroEstimate {
    match estimate {
        GyroEstimate::Calibrating => GyroEstimate::Calibrating,
        GyroEstimate::Tracking { angle_deg, .. } => GyroEstimate::Tracking {
            rate_dps: 0.0,
            angle_deg,
        },
    }
}
