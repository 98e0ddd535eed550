//! A safety wrapper for any controller.

use super::{
    ControlOutput, Controller, FallbackCounts, Fault, Measurement, MeasurementNeeds, is_safe_pwm,
};
use crate::plant::{Gyro, PWM_MAX, PWM_MIN, PWM_NEUTRAL};

/// Makes any [`Controller`] safe to connect to a plant.
///
/// - a non-finite platform reading is not passed on: the last safe output is held and
///   [`Fault::NonFiniteReading`] reported (every controller regulates the platform; a
///   non-finite base reading is passed on, marked by the measurement's validation,
///   [`Measurement::gyro_fault`], so a controller that reads the base holds and one that does
///   not, the PID, goes on; so is a platform reading the measurement bridged with the
///   controller's model, [`Measurement::bridged`]);
/// - a non-finite inner output is replaced by the last safe output ([`Fault::NonFiniteOutput`]);
/// - a finite inner output outside [40, 60] is clamped (counted in
///   [`SafetyGuard::clamp_count`], not a fault).
///
/// The last safe output starts at 50.
#[derive(Debug, Clone)]
pub struct SafetyGuard<C> {
    inner: C,
    last_safe: f64,
    faults: usize,
    clamps: usize,
}

impl<C: Controller> SafetyGuard<C> {
    /// Wraps `inner`.
    pub fn new(inner: C) -> Self {
        Self {
            inner,
            last_safe: PWM_NEUTRAL,
            faults: 0,
            clamps: 0,
        }
    }

    /// The wrapped controller.
    pub fn inner(&self) -> &C {
        &self.inner
    }

    /// The wrapped controller, mutably.
    pub fn inner_mut(&mut self) -> &mut C {
        &mut self.inner
    }

    /// Unwraps the controller.
    pub fn into_inner(self) -> C {
        self.inner
    }

    /// How many finite inner outputs were clamped to [40, 60] since the last reset.
    pub fn clamp_count(&self) -> usize {
        self.clamps
    }

    fn screen(&mut self, out: ControlOutput) -> ControlOutput {
        if !out.pwm.is_finite() {
            self.faults += 1;
            return ControlOutput::faulted(self.last_safe, Fault::NonFiniteOutput);
        }
        let pwm = if is_safe_pwm(out.pwm) {
            out.pwm
        } else {
            self.clamps += 1;
            out.pwm.clamp(PWM_MIN, PWM_MAX)
        };
        self.last_safe = pwm;
        ControlOutput { pwm, ..out }
    }
}

impl<C: Controller> Controller for SafetyGuard<C> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.last_safe = PWM_NEUTRAL;
        self.faults = 0;
        self.clamps = 0;
    }

    fn first_command(&mut self) -> ControlOutput {
        let out = self.inner.first_command();
        self.screen(out)
    }

    fn control(&mut self, measurement: &Measurement) -> ControlOutput {
        if !measurement.readings.y_p.is_finite() && !measurement.bridged(Gyro::Platform) {
            self.faults += 1;
            return ControlOutput::faulted(self.last_safe, Fault::NonFiniteReading);
        }
        let out = self.inner.control(measurement);
        self.screen(out)
    }

    fn needs(&self) -> MeasurementNeeds {
        self.inner.needs()
    }

    fn take_over(&mut self, previous_pwm: f64) {
        self.inner.take_over(previous_pwm);
    }

    fn fallback_counts(&self) -> Option<FallbackCounts> {
        self.inner.fallback_counts()
    }

    /// The guard's own faults plus the inner controller's.
    fn fault_count(&self) -> usize {
        self.faults + self.inner.fault_count()
    }

    fn predicted_platform_rate(&self) -> Option<f64> {
        self.inner
            .predicted_platform_rate()
            .filter(|r| r.is_finite())
    }
}
