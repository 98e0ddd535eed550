//! The PID baseline on the integrated platform gyro.

use super::{ControlOutput, Controller, Fault, Measurement};
use crate::error::{Result, check};
use crate::estimate::GyroEstimate;
use crate::plant::{Gyro, PWM_MAX, PWM_MIN, PWM_NEUTRAL};

/// PID gains in PWM per degree (and per degree-second, per degree/second).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PidGains {
    /// Proportional gain `Kp`, PWM/deg. Default 0.5.
    pub kp: f64,
    /// Integral gain `Ki`, PWM/(deg s). Default 1.0.
    pub ki: f64,
    /// Derivative gain `Kd` on the gyro rate, PWM/(deg/s). Default 0.18.
    pub kd: f64,
}

impl Default for PidGains {
    fn default() -> Self {
        Self {
            kp: 0.5,
            ki: 1.0,
            kd: 0.18,
        }
    }
}

impl PidGains {
    /// Checks: every gain finite and >= 0.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming `gains.kp`,
    /// `gains.ki` or `gains.kd`.
    pub fn validate(&self) -> Result<()> {
        check::non_negative("gains.kp", self.kp)?;
        check::non_negative("gains.ki", self.ki)?;
        check::non_negative("gains.kd", self.kd)
    }
}

/// Settings of the [`Pid`].
///
/// The bias calibration and the angle integration are not here: the PID regulates the
/// gyro-integrated angle of the [`Measurement`] it receives (the loop's
/// [`MeasurementSettings::gyro`](super::MeasurementSettings::gyro)).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PidSettings {
    /// The gains. Default [`PidGains::default`] = (0.5, 1.0, 0.18).
    pub gains: PidGains,
}

impl PidSettings {
    /// Checks the gains.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming the field.
    pub fn validate(&self) -> Result<()> {
        self.gains.validate()
    }
}

/// The reference PID: holds 50 while the measurement calibrates the gyro bias, then regulates
/// the measurement's integrated, bias-corrected platform angle to 0 with anti-windup.
///
/// With the measurement's `yc = y_p - bias` and `th` (`th += yc dt`, integrated by the loop),
/// `e = -th`, `u_raw = 50 + Kp e + Ki I - Kd yc`,
/// `u = clip(u_raw, 40, 60)`, then `I += e dt` unless `u_raw` saturated in the direction of `e`.
/// A non-finite platform reading (or a non-finite `u_raw`, possible only with absurd gains or
/// readings) leaves the state untouched and holds the last output, reporting the fault; the
/// base reading is not read, so a fault of the base gyro alone does not stop the law.
/// [`Controller::take_over`] makes the handover from another controller bumpless: the
/// integrator is set so that the next output equals that controller's last command.
#[derive(Debug, Clone, PartialEq)]
pub struct Pid {
    settings: PidSettings,
    integral: f64,
    last_output: f64,
    faults: usize,
    /// The command the next tracked output starts from ([`Controller::take_over`]).
    resume_from: Option<f64>,
}

impl Default for Pid {
    /// The PID with the default gains (0.5, 1.0, 0.18).
    fn default() -> Self {
        Self::new(PidSettings::default()).expect("the default settings are valid")
    }
}

impl Pid {
    /// A PID with `settings`.
    ///
    /// # Errors
    /// From [`PidSettings::validate`].
    pub fn new(settings: PidSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Self {
            settings,
            integral: 0.0,
            last_output: PWM_NEUTRAL,
            faults: 0,
            resume_from: None,
        })
    }

    /// A PID with the given gains.
    ///
    /// # Errors
    /// From [`PidGains::validate`].
    pub fn with_gains(gains: PidGains) -> Result<Self> {
        Self::new(PidSettings { gains })
    }

    /// The settings in use.
    pub fn settings(&self) -> &PidSettings {
        &self.settings
    }

    /// The integrator state `I`, deg s.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Sets the integrator state `I`, deg s (finite; a non-finite value is ignored).
    pub fn set_integral(&mut self, integral: f64) {
        if integral.is_finite() {
            self.integral = integral;
        }
    }

    /// The integrator that makes the law's output `pwm` at error `e` and rate `yc`; `None`
    /// without an integral gain or for a non-finite result.
    fn integral_for(&self, pwm: f64, e: f64, yc: f64) -> Option<f64> {
        let PidGains { kp, ki, kd } = self.settings.gains;
        let integral = (pwm - PWM_NEUTRAL - kp * e + kd * yc) / ki;
        (ki > 0.0 && integral.is_finite()).then_some(integral)
    }
}

impl Controller for Pid {
    fn name(&self) -> &str {
        "pid"
    }

    fn reset(&mut self) {
        self.integral = 0.0;
        self.last_output = PWM_NEUTRAL;
        self.faults = 0;
        self.resume_from = None;
    }

    /// The next tracked output is `previous_pwm` (if finite and in [40, 60]): the integrator
    /// is set for it from that step's error and rate, so the handover does not jump. Without
    /// an integral gain (`ki = 0`) there is nothing to set and the output is the P-D law's.
    fn take_over(&mut self, previous_pwm: f64) {
        if super::is_safe_pwm(previous_pwm) {
            self.resume_from = Some(previous_pwm);
            self.last_output = previous_pwm;
        }
    }

    fn first_command(&mut self) -> ControlOutput {
        self.last_output = PWM_NEUTRAL;
        ControlOutput::ok(PWM_NEUTRAL)
    }

    fn control(&mut self, measurement: &Measurement) -> ControlOutput {
        // The law reads the platform gyro only: a non-finite base reading does not stop it,
        // nor a non-finite platform reading the measurement bridged with a model.
        if !measurement.readings.y_p.is_finite() && !measurement.bridged(Gyro::Platform) {
            self.faults += 1;
            return ControlOutput::faulted(self.last_output, Fault::NonFiniteReading);
        }
        let (yc, th) = match measurement.platform {
            GyroEstimate::Calibrating => {
                self.last_output = PWM_NEUTRAL;
                return ControlOutput::ok(PWM_NEUTRAL);
            }
            GyroEstimate::Tracking {
                rate_dps,
                angle_deg,
            } => (rate_dps, angle_deg),
        };
        let PidGains { kp, ki, kd } = self.settings.gains;
        let dt = measurement.sample_period_s;
        let e = -th;
        if let Some(pwm) = self.resume_from.take()
            && let Some(integral) = self.integral_for(pwm, e, yc)
        {
            // Bumpless: this output is the command the PID takes over from.
            self.integral = integral;
        }
        let u_raw = PWM_NEUTRAL + kp * e + ki * self.integral - kd * yc;
        let next_integral = self.integral + e * dt;
        if !u_raw.is_finite() || !next_integral.is_finite() {
            self.faults += 1;
            return ControlOutput::faulted(self.last_output, Fault::NonFiniteOutput);
        }
        let u = u_raw.clamp(PWM_MIN, PWM_MAX);
        let winding_up = (u_raw > PWM_MAX && e > 0.0) || (u_raw < PWM_MIN && e < 0.0);
        if !winding_up {
            self.integral = next_integral;
        }
        self.last_output = u;
        ControlOutput::ok(u)
    }

    fn fault_count(&self) -> usize {
        self.faults
    }
}
