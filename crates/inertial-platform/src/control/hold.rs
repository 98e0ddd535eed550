//! A constant command.

use super::{ControlOutput, Controller, Fault, Measurement};
use crate::error::{Result, check};
use crate::plant::{PWM_MAX, PWM_MIN};

/// Always returns the same PWM (e.g. 50: the motor left idle, the open-loop baseline).
///
/// A non-finite reading is reported as a fault; the output stays the constant.
#[derive(Debug, Clone, PartialEq)]
pub struct Hold {
    pwm: f64,
    faults: usize,
}

impl Hold {
    /// A controller holding `pwm`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`](crate::Error::InvalidParameter) (`pwm`) unless finite and
    /// within [40, 60].
    pub fn new(pwm: f64) -> Result<Self> {
        check::finite("pwm", pwm)?;
        check::require(
            (PWM_MIN..=PWM_MAX).contains(&pwm),
            "pwm",
            pwm,
            "must be within [40, 60]",
        )?;
        Ok(Self { pwm, faults: 0 })
    }

    /// The held command.
    pub fn pwm(&self) -> f64 {
        self.pwm
    }
}

impl Default for Hold {
    /// Holds 50 (zero drive).
    fn default() -> Self {
        Self {
            pwm: crate::plant::PWM_NEUTRAL,
            faults: 0,
        }
    }
}

impl Controller for Hold {
    fn name(&self) -> &str {
        "hold"
    }

    fn reset(&mut self) {
        self.faults = 0;
    }

    fn first_command(&mut self) -> ControlOutput {
        ControlOutput::ok(self.pwm)
    }

    fn control(&mut self, measurement: &Measurement) -> ControlOutput {
        if measurement.is_finite() {
            ControlOutput::ok(self.pwm)
        } else {
            self.faults += 1;
            ControlOutput::faulted(self.pwm, Fault::NonFiniteReading)
        }
    }

    fn fault_count(&self) -> usize {
        self.faults
    }
}
