//! Supervision of a controller that may not always be trusted (e.g. a learned-model MPC): it
//! runs only while its preconditions hold, and a trusted fallback (the PID) takes over
//! otherwise.

use super::{ControlOutput, Controller, Fault, Measurement, MeasurementNeeds, is_safe_pwm};
use crate::plant::{PWM_MAX, PWM_MIN, PWM_NEUTRAL};

/// What the [`Fallback`] counted since the last reset (reported in
/// [`RunMetrics::fallback`](super::RunMetrics::fallback)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct FallbackCounts {
    /// Steps whose command came from the primary controller.
    pub primary_steps: usize,
    /// Steps whose command came from the fallback controller.
    pub fallback_steps: usize,
    /// Steps that held the last safe command because a reading was not finite.
    pub held_steps: usize,
    /// Hand-overs from the primary to the fallback (a lock lost, a primary fault).
    pub handovers: usize,
    /// Steps on which the primary was eligible but returned a non-finite command or reported
    /// a fault; the fallback's command was used.
    pub primary_faults: usize,
}

/// When the [`Fallback`] lets its primary controller act.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FallbackSettings {
    /// The primary acts only while the measurement's vibration estimate is
    /// [`Locked`](crate::vibration::VibrationStatus::Locked) (a model that uses the forecast
    /// is blind without it). Default `true`.
    pub require_lock: bool,
}

impl Default for FallbackSettings {
    fn default() -> Self {
        Self { require_lock: true }
    }
}

/// Runs `primary` while it may act and `fallback` otherwise; never emits a non-finite PWM or
/// one outside [40, 60].
///
/// Every step:
/// - a non-finite reading: neither controller acts; the last safe command is held and
///   [`Fault::NonFiniteReading`] reported (the vibration estimate then stays unlocked until the
///   reading has left its window, so the fallback acts next);
/// - otherwise the fallback always runs (so its state, e.g. the PID's integrator, is current
///   when it takes over); the primary runs when it may (the vibration locked, if
///   [`FallbackSettings::require_lock`]) and its command is used if finite and without a
///   fault, else the fallback's ([`FallbackCounts::primary_faults`]);
/// - when the primary takes over it is told the last command ([`Controller::take_over`]) so it
///   can start bumpless;
/// - the command is clamped to [40, 60]; a non-finite one (a broken fallback) holds the last
///   safe command with [`Fault::NonFiniteOutput`].
#[derive(Debug, Clone)]
pub struct Fallback<P, F> {
    primary: P,
    fallback: F,
    settings: FallbackSettings,
    primary_active: bool,
    last_safe: f64,
    counts: FallbackCounts,
    faults: usize,
}

impl<P: Controller, F: Controller> Fallback<P, F> {
    /// `primary` supervised, with `fallback` taking over when it may not act.
    pub fn new(primary: P, fallback: F, settings: FallbackSettings) -> Self {
        Self {
            primary,
            fallback,
            settings,
            primary_active: false,
            last_safe: PWM_NEUTRAL,
            counts: FallbackCounts::default(),
            faults: 0,
        }
    }

    /// The primary controller.
    pub fn primary(&self) -> &P {
        &self.primary
    }

    /// The fallback controller.
    pub fn fallback(&self) -> &F {
        &self.fallback
    }

    /// Whether the primary made the latest command.
    pub fn primary_active(&self) -> bool {
        self.primary_active
    }

    /// The counts since the last reset.
    pub fn counts(&self) -> FallbackCounts {
        self.counts
    }

    /// The primary's command if it may act and gives a usable one.
    fn primary_command(&mut self, measurement: &Measurement) -> Option<f64> {
        let may_act = !self.settings.require_lock || measurement.locked_vibration().is_some();
        if !may_act {
            return None;
        }
        if !self.primary_active {
            self.primary.take_over(self.last_safe);
        }
        let out = self.primary.control(measurement);
        if out.pwm.is_finite() && out.fault.is_none() {
            Some(out.pwm)
        } else {
            self.counts.primary_faults += 1;
            None
        }
    }

    fn emit(&mut self, pwm: f64) -> ControlOutput {
        if pwm.is_finite() {
            self.last_safe = pwm.clamp(PWM_MIN, PWM_MAX);
            ControlOutput::ok(self.last_safe)
        } else {
            self.faults += 1;
            ControlOutput::faulted(self.last_safe, Fault::NonFiniteOutput)
        }
    }
}

impl<P: Controller, F: Controller> Controller for Fallback<P, F> {
    fn name(&self) -> &str {
        self.primary.name()
    }

    fn reset(&mut self) {
        self.primary.reset();
        self.fallback.reset();
        self.primary_active = false;
        self.last_safe = PWM_NEUTRAL;
        self.counts = FallbackCounts::default();
        self.faults = 0;
    }

    fn first_command(&mut self) -> ControlOutput {
        // No measurement yet: the fallback starts (the primary cannot be locked).
        let out = self.fallback.first_command();
        self.primary.first_command();
        self.primary_active = false;
        self.counts.fallback_steps += 1;
        self.emit(out.pwm)
    }

    fn control(&mut self, measurement: &Measurement) -> ControlOutput {
        if !measurement.is_finite() {
            self.counts.held_steps += 1;
            self.faults += 1;
            return ControlOutput::faulted(self.last_safe, Fault::NonFiniteReading);
        }
        let fallback = self.fallback.control(measurement);
        match self.primary_command(measurement) {
            Some(pwm) => {
                self.primary_active = true;
                self.counts.primary_steps += 1;
                self.emit(pwm)
            }
            None => {
                if self.primary_active {
                    self.counts.handovers += 1;
                }
                self.primary_active = false;
                self.counts.fallback_steps += 1;
                self.emit(fallback.pwm)
            }
        }
    }

    fn needs(&self) -> MeasurementNeeds {
        let lock = MeasurementNeeds {
            vibration: self.settings.require_lock,
            ..MeasurementNeeds::default()
        };
        self.primary
            .needs()
            .union(self.fallback.needs())
            .union(lock)
    }

    fn take_over(&mut self, previous_pwm: f64) {
        if is_safe_pwm(previous_pwm) {
            self.last_safe = previous_pwm;
        }
        self.fallback.take_over(previous_pwm);
    }

    /// The supervisor's own faults (held steps, non-finite commands); the primary's and the
    /// fallback's faults are replaced by a safe command and counted in [`FallbackCounts`].
    fn fault_count(&self) -> usize {
        self.faults
    }

    fn fallback_counts(&self) -> Option<FallbackCounts> {
        Some(self.counts)
    }
}
