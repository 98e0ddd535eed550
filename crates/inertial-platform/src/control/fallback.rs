//! Supervision of a controller that may not always be trusted (e.g. a learned-model MPC): it
//! runs only while its preconditions hold; on a bad reading or a bad or late result the last
//! safe command is held for a while, then a trusted fallback (the PID) takes over bumplessly,
//! and the primary returns once the readings have been good again for a while.
//!
//! The decisions are made by one state machine, [`Supervisor`], shared by the generic
//! [`Fallback`] and by [`EmMpc`](super::EmMpc) (which runs its own PID).

use super::{ControlOutput, Controller, Fault, Measurement, MeasurementNeeds, is_safe_pwm};
use crate::error::{Result, check};
use crate::plant::{PWM_MAX, PWM_MIN, PWM_NEUTRAL};

/// Whether a measurement may be used by a controller: the one predicate every supervisor asks
/// ([`Measurement::reading_ok`]: finite, fresh, not stuck, no implausible jump).
pub fn reading_ok(measurement: &Measurement) -> bool {
    measurement.reading_ok()
}

/// The fault to report for a held step: [`Fault::BadReading`] for a finite reading the
/// validation rejected, else `fault`.
pub(crate) fn held_fault(measurement: &Measurement, fault: Fault) -> Fault {
    if fault == Fault::NonFiniteReading && measurement.is_finite() {
        Fault::BadReading
    } else {
        fault
    }
}

/// What a [`Supervisor`] counted since the last reset (reported in
/// [`RunMetrics::fallback`](super::RunMetrics::fallback) and the `--json` line).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct FallbackCounts {
    /// Steps whose command came from the primary controller.
    pub primary_steps: usize,
    /// Steps whose command came from the fallback controller.
    pub fallback_steps: usize,
    /// Steps that held the last safe command (a bad reading, or a bad or late primary result
    /// within the hold time).
    pub held_steps: usize,
    /// Of `held_steps`, those held because the primary's result came after its budget.
    pub held_late: usize,
    /// Hand-overs from the primary to the fallback (the hold time ran out, a lock lost).
    pub handovers: usize,
    /// Returns from the fallback to the primary.
    pub returns_to_primary: usize,
    /// Steps on which the primary ran but returned a non-finite command or reported a fault.
    pub primary_faults: usize,
    /// Steps on which the primary's optimisation overran its budget (its result not used).
    pub overruns: usize,
}

/// When and for how long the supervisor trusts its primary.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FallbackSettings {
    /// The primary acts only while the measurement's vibration estimate is
    /// [`Locked`](crate::vibration::VibrationStatus::Locked) (a model that uses the forecast
    /// is blind without it). Default `true`. ([`EmMpc`](super::EmMpc) always requires it.)
    pub require_lock: bool,
    /// Longest time the last safe command is held after a bad reading or a bad or late primary
    /// result, s, in [0, 1] (0: hand over at once); then the fallback takes over. Default 0.06
    /// (3 control steps: a single late optimisation or glitch does not cost the primary, a
    /// fault that lasts longer than about a third of a 5 Hz vibration period does).
    pub hold_time_s: f64,
    /// Consecutive good readings after a handover before the primary may act again (`>= 1`).
    /// Default 10 (0.2 s).
    pub return_steps: usize,
}

impl Default for FallbackSettings {
    fn default() -> Self {
        Self {
            require_lock: true,
            hold_time_s: 0.06,
            return_steps: 10,
        }
    }
}

impl FallbackSettings {
    /// Checks `hold_time_s` in [0, 1] and `return_steps >= 1`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming the field.
    pub fn validate(&self) -> Result<()> {
        check::non_negative("hold_time_s", self.hold_time_s)?;
        check::require(
            self.hold_time_s <= 1.0,
            "hold_time_s",
            self.hold_time_s,
            "must be <= 1 s",
        )?;
        check::require(
            self.return_steps >= 1,
            "return_steps",
            self.return_steps as f64,
            "must be >= 1",
        )
    }
}

/// Which controller may use the step's readings ([`Supervisor::step_with`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadingUse {
    /// The primary may (its readings passed the validation).
    pub primary: bool,
    /// The fallback may (a reading the primary may use, the fallback may use too).
    pub fallback: bool,
}

impl ReadingUse {
    /// Both may, or neither.
    pub fn both(ok: bool) -> Self {
        Self {
            primary: ok,
            fallback: ok,
        }
    }
}

/// How a primary's attempt at a step went, as its supervisor judges it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// A finite command, on time.
    Usable(f64),
    /// The result came after its budget (not used).
    Late,
    /// A non-finite command or a reported fault.
    Failed,
    /// The primary may not act (not locked, not warmed up); it did not run.
    Ineligible,
}

/// What the supervisor decided for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Apply the primary's command.
    Primary(f64),
    /// Hold the last safe command, reporting `fault`.
    Hold(Fault),
    /// Apply the fallback's command; with `handover`, the fallback takes over now and must
    /// start from the last safe command ([`Controller::take_over`]).
    Fallback {
        /// The fallback starts this step.
        handover: bool,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// The fallback acts (at the start, and after a handover).
    Fallback,
    /// The primary acts.
    Primary,
    /// The last safe command is held for `held` steps so far.
    Holding { held: usize },
}

/// The state machine of a supervised primary: hold on a bad reading or a bad or late result
/// for at most [`FallbackSettings::hold_time_s`], then hand over to the fallback, and return to
/// the primary after [`FallbackSettings::return_steps`] good readings. It also keeps the last
/// safe command (finite, in [40, 60]).
///
/// Per step: [`Supervisor::step`] with whether the reading is good, whether the primary could
/// act, and a closure that runs the primary (told whether it resumes after the fallback, so it
/// can reset its warm start) and judges its result; then [`Supervisor::emit`] with the command
/// the action selects.
#[derive(Debug, Clone)]
pub struct Supervisor {
    settings: FallbackSettings,
    mode: Mode,
    /// Good readings in a row.
    good_run: usize,
    /// The fallback has not yet been told to take over (the handover happened on a bad
    /// reading, when it could not run).
    pending_handover: bool,
    /// On the fallback after a handover: the primary waits for `return_steps` good readings
    /// (at the start it may act at once).
    returning: bool,
    last_safe: f64,
    counts: FallbackCounts,
    blend: HandoverBlend,
}

/// Commands kept for [`Supervisor::reference_command`]: 1.28 s, a whole period down to
/// 0.8 Hz.
const REFERENCE_CAPACITY: usize = 64;

/// The smooth handover of [`Supervisor::set_handover_blend`].
#[derive(Debug, Clone)]
struct HandoverBlend {
    /// Time constant, s (0: off).
    time_constant_s: f64,
    /// The commands emitted last (a ring), and how many of them make the reference.
    recent: [f64; REFERENCE_CAPACITY],
    recent_count: usize,
    window: usize,
    /// The offset of the emitted command from the fallback's, decaying.
    offset: f64,
}

impl HandoverBlend {
    fn new() -> Self {
        Self {
            time_constant_s: 0.0,
            recent: [PWM_NEUTRAL; REFERENCE_CAPACITY],
            recent_count: 0,
            window: 1,
            offset: 0.0,
        }
    }

    fn record(&mut self, pwm: f64) {
        self.recent[self.recent_count % REFERENCE_CAPACITY] = pwm;
        self.recent_count = self.recent_count.saturating_add(1);
    }

    /// The command recorded `lag` steps back (1: the newest), for `lag` in
    /// `1..=recent_count.min(REFERENCE_CAPACITY)`.
    fn recorded(&self, lag: usize) -> f64 {
        self.recent[(self.recent_count - lag) % REFERENCE_CAPACITY]
    }

    /// The fraction of an offset left after one step.
    fn decay(&self, sample_period_s: f64) -> f64 {
        if self.time_constant_s > 0.0 {
            (-sample_period_s / self.time_constant_s).exp()
        } else {
            0.0
        }
    }
}

impl Supervisor {
    /// A supervisor starting on the fallback, holding 50.
    ///
    /// # Errors
    /// From [`FallbackSettings::validate`].
    pub fn new(settings: FallbackSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Self {
            settings,
            mode: Mode::Fallback,
            good_run: 0,
            pending_handover: false,
            returning: false,
            last_safe: PWM_NEUTRAL,
            counts: FallbackCounts::default(),
            blend: HandoverBlend::new(),
        })
    }

    /// A smooth handover, for a primary whose commands carry a fast periodic part (an MPC
    /// cancelling a vibration): with `time_constant_s > 0` (finite), a fallback taking over
    /// is started at [`Supervisor::reference_command`] (the mean of the recent commands,
    /// its periodic part averaged out) rather than at the last command, and the difference
    /// is added to its commands, decaying with this time constant, so the first command is
    /// still the last one (bumpless) but the fallback does not keep a momentary value of
    /// that periodic part as its level (the PID's integrator would, for a long time). A hold
    /// that outlasts the hold time (no controller can read the measurement) approaches the
    /// reference the same way instead of holding a momentary value. 0 (the default): the
    /// fallback starts at the last command, a hold holds it.
    pub fn set_handover_blend(&mut self, time_constant_s: f64) {
        self.blend.time_constant_s = if time_constant_s.is_finite() {
            time_constant_s.max(0.0)
        } else {
            0.0
        };
    }

    /// The reference is the mean of the last `steps` commands (at least 1, at most 64; e.g.
    /// one period of the vibration the primary cancels). Default 1 (the last command).
    pub fn set_reference_steps(&mut self, steps: usize) {
        self.blend.window = steps.clamp(1, REFERENCE_CAPACITY);
    }

    /// The mean of the last [`Supervisor::set_reference_steps`] commands emitted (fewer at
    /// the start; the last safe command before the first).
    pub fn reference_command(&self) -> f64 {
        let n = self.blend.window.min(self.blend.recent_count);
        if n == 0 {
            return self.last_safe;
        }
        let sum: f64 = (1..=n).map(|lag| self.blend.recorded(lag)).sum();
        sum / n as f64
    }

    /// The command emitted `lag_steps` steps before the coming one (1: the last; linearly
    /// interpolated between whole steps), from the commands recorded for the reference
    /// (held ones not among them, planned ones are: [`Supervisor::emit_planned`]); `None`
    /// unless `lag_steps` is finite, `>= 1` and that far back is recorded (at most 64
    /// steps).
    pub fn command_before(&self, lag_steps: f64) -> Option<f64> {
        if !(lag_steps.is_finite() && lag_steps >= 1.0) {
            return None;
        }
        let lo = lag_steps.floor() as usize;
        let hi = lo + usize::from(lag_steps > lo as f64);
        if hi > self.blend.recent_count.min(REFERENCE_CAPACITY) {
            return None;
        }
        let w = lag_steps - lo as f64;
        Some(self.blend.recorded(lo) * (1.0 - w) + self.blend.recorded(hi) * w)
    }

    /// Whether a fallback taking over should start at [`Supervisor::reference_command`]
    /// (the blend is on) rather than at [`Supervisor::last_safe`].
    pub fn blends(&self) -> bool {
        self.blend.time_constant_s > 0.0
    }

    /// The command of a fallback step (the fallback's `pwm`; `handover`: it took over this
    /// step, started at [`Supervisor::reference_command`] if [`Supervisor::blends`]): with
    /// the blend on, `pwm` plus the decaying offset (on the handover step the offset is the
    /// last command minus `pwm`, so the command does not jump); then as [`Supervisor::emit`].
    pub fn emit_fallback(
        &mut self,
        pwm: f64,
        handover: bool,
        sample_period_s: f64,
    ) -> ControlOutput {
        if !self.blends() || !pwm.is_finite() {
            return self.emit(pwm);
        }
        self.blend.offset = if handover {
            self.last_safe - pwm
        } else {
            self.blend.offset * self.blend.decay(sample_period_s)
        };
        self.emit(pwm + self.blend.offset)
    }

    /// The command of a held step, reporting `fault`: the last safe command, or, with the
    /// blend on and the hold time used up (the primary has handed over but no controller
    /// can read the measurement), one step closer to [`Supervisor::reference_command`].
    pub fn emit_held(&mut self, fault: Fault, sample_period_s: f64) -> ControlOutput {
        if self.blends() && self.mode == Mode::Fallback && self.returning {
            let reference = self.reference_command();
            let decay = self.blend.decay(sample_period_s);
            self.last_safe = reference + (self.last_safe - reference) * decay;
            self.last_safe = self.last_safe.clamp(PWM_MIN, PWM_MAX);
        }
        // Not recorded: the reference stays the mean of what the controllers commanded.
        ControlOutput::faulted(self.last_safe, fault)
    }

    /// Whether the primary is being held now (a bad reading or a bad or late result within
    /// the hold time; not a hold after the handover).
    pub fn holding_primary(&self) -> bool {
        matches!(self.mode, Mode::Holding { .. })
    }

    /// The command of a step on which the primary is held ([`Supervisor::holding_primary`])
    /// but a command it planned earlier for this step is known (an MPC's last usable plan):
    /// `planned` clamped into [40, 60] becomes the last safe command and counts for the
    /// reference, reported with `fault` (the step is still held: no fresh decision). A
    /// non-finite `planned` holds as [`Supervisor::emit_held`].
    pub fn emit_planned(
        &mut self,
        planned: f64,
        fault: Fault,
        sample_period_s: f64,
    ) -> ControlOutput {
        if !planned.is_finite() || !self.holding_primary() {
            return self.emit_held(fault, sample_period_s);
        }
        self.last_safe = planned.clamp(PWM_MIN, PWM_MAX);
        self.blend.record(self.last_safe);
        ControlOutput::faulted(self.last_safe, fault)
    }

    /// Back to the start (keeps the settings).
    pub fn reset(&mut self) {
        self.mode = Mode::Fallback;
        self.good_run = 0;
        self.pending_handover = false;
        self.returning = false;
        self.last_safe = PWM_NEUTRAL;
        self.counts = FallbackCounts::default();
        self.blend = HandoverBlend {
            time_constant_s: self.blend.time_constant_s,
            ..HandoverBlend::new()
        };
    }

    /// The settings.
    pub fn settings(&self) -> &FallbackSettings {
        &self.settings
    }

    /// The counts since the last reset.
    pub fn counts(&self) -> FallbackCounts {
        self.counts
    }

    /// The last command emitted (finite, in [40, 60]); 50 before the first.
    pub fn last_safe(&self) -> f64 {
        self.last_safe
    }

    /// Whether the primary made the latest command.
    pub fn primary_active(&self) -> bool {
        self.mode == Mode::Primary
    }

    /// Whether the fallback acts now (the start, or after a handover).
    pub fn on_fallback(&self) -> bool {
        self.mode == Mode::Fallback
    }

    /// Records a command made outside the supervisor (e.g. a step-0 command), as the last safe
    /// one if it is safe.
    pub fn note_command(&mut self, pwm: f64) {
        if is_safe_pwm(pwm) {
            self.last_safe = pwm;
        }
    }

    /// Decides one step. `reading_ok`: the measurement may be used ([`reading_ok`]; a bad
    /// one is a hold reported as [`Fault::NonFiniteReading`], which [`Fallback`] and
    /// [`EmMpc`](super::EmMpc) report as [`Fault::BadReading`] for a finite reading);
    /// `primary_ready`: the primary's own preconditions hold (lock, warm-up); `run_primary`
    /// runs it (its argument: it takes over from the fallback) and judges its result. It is
    /// called only when the reading is good, the primary is ready, and (on the fallback after
    /// a handover) the readings have been good for [`FallbackSettings::return_steps`].
    pub fn step(
        &mut self,
        reading_ok: bool,
        sample_period_s: f64,
        primary_ready: bool,
        run_primary: impl FnOnce(bool) -> Verdict,
    ) -> Action {
        self.step_with(
            ReadingUse::both(reading_ok),
            sample_period_s,
            primary_ready,
            run_primary,
        )
    }

    /// [`Supervisor::step`] for a fallback that reads less than the primary (the PID reads
    /// the platform gyro only): on a reading only the fallback may use, the primary is held
    /// as on a bad reading, but once it has handed over the fallback acts instead of a hold.
    pub fn step_with(
        &mut self,
        readings: ReadingUse,
        sample_period_s: f64,
        primary_ready: bool,
        run_primary: impl FnOnce(bool) -> Verdict,
    ) -> Action {
        if !readings.primary {
            self.good_run = 0;
            let holding = matches!(self.mode, Mode::Primary | Mode::Holding { .. })
                && self.hold_one_more(sample_period_s);
            if readings.fallback && !holding {
                return self.fallback_step();
            }
            self.counts.held_steps += 1;
            return Action::Hold(Fault::NonFiniteReading);
        }
        self.good_run += 1;
        let may_run = primary_ready
            && (self.mode != Mode::Fallback
                || !self.returning
                || self.good_run >= self.settings.return_steps);
        let verdict = if may_run {
            run_primary(self.mode == Mode::Fallback)
        } else {
            Verdict::Ineligible
        };
        match verdict {
            Verdict::Usable(pwm) => {
                if self.mode == Mode::Fallback && self.returning {
                    self.counts.returns_to_primary += 1;
                }
                self.mode = Mode::Primary;
                self.pending_handover = false;
                self.returning = false;
                self.counts.primary_steps += 1;
                Action::Primary(pwm)
            }
            Verdict::Late | Verdict::Failed => {
                if verdict == Verdict::Late {
                    self.counts.overruns += 1;
                } else {
                    self.counts.primary_faults += 1;
                }
                if self.mode != Mode::Fallback && self.hold_one_more(sample_period_s) {
                    self.counts.held_steps += 1;
                    if verdict == Verdict::Late {
                        self.counts.held_late += 1;
                        return Action::Hold(Fault::LateResult);
                    }
                    return Action::Hold(Fault::NonFiniteOutput);
                }
                self.fallback_step()
            }
            Verdict::Ineligible => {
                // Not a fault (e.g. the vibration lock lost): nothing to ride out.
                if self.mode != Mode::Fallback {
                    self.hand_over();
                }
                self.fallback_step()
            }
        }
    }

    /// The command of the step (the selected controller's, or the held one), clamped into
    /// [40, 60], its [`source`](ControlOutput::source)
    /// [`CommandSource::Fallback`](super::CommandSource::Fallback) on the fallback
    /// ([`Supervisor::on_fallback`]: the start, after a handover), else
    /// [`CommandSource::Primary`](super::CommandSource::Primary); a non-finite one holds the last safe command and reports
    /// [`Fault::NonFiniteOutput`].
    pub fn emit(&mut self, pwm: f64) -> ControlOutput {
        if pwm.is_finite() {
            self.last_safe = pwm.clamp(PWM_MIN, PWM_MAX);
            self.blend.record(self.last_safe);
            if self.on_fallback() {
                ControlOutput::from_fallback(self.last_safe)
            } else {
                ControlOutput::ok(self.last_safe)
            }
        } else {
            ControlOutput::faulted(self.last_safe, Fault::NonFiniteOutput)
        }
    }

    /// Counts one more held step of the primary; `false` (and the handover made) once the
    /// hold time is used up.
    fn hold_one_more(&mut self, sample_period_s: f64) -> bool {
        let held = match self.mode {
            Mode::Holding { held } => held + 1,
            _ => 1,
        };
        // Whole steps within the hold time (with a margin for the division's rounding).
        let limit = (self.settings.hold_time_s / sample_period_s + 1e-9).floor();
        if (held as f64) <= limit {
            self.mode = Mode::Holding { held };
            true
        } else {
            self.hand_over();
            false
        }
    }

    fn hand_over(&mut self) {
        self.counts.handovers += 1;
        self.mode = Mode::Fallback;
        self.pending_handover = true;
        self.returning = true;
    }

    fn fallback_step(&mut self) -> Action {
        self.counts.fallback_steps += 1;
        Action::Fallback {
            handover: std::mem::take(&mut self.pending_handover),
        }
    }
}

/// Runs `primary` while it may act and `fallback` otherwise; never emits a non-finite PWM or
/// one outside [40, 60].
///
/// Every step, as the [`Supervisor`] decides:
/// - a bad reading ([`reading_ok`]): neither controller acts; the last safe command is held
///   and [`Fault::NonFiniteReading`] reported (if the primary was acting, the hold time runs);
/// - the primary runs when it may (the vibration locked, if [`FallbackSettings::require_lock`];
///   after a handover only once the readings have been good for `return_steps`); when it takes
///   over it is told the last command ([`Controller::take_over`]); its command is used if
///   finite and without a fault; otherwise the last safe command is held for at most
///   `hold_time_s`, then the fallback takes over, told the last command so it starts bumpless
///   (the PID sets its integrator so that its first output is that command);
/// - the fallback runs every step with a good reading, so its state is current;
/// - the command is clamped to [40, 60]; a non-finite one (a broken fallback) holds the last
///   safe command with [`Fault::NonFiniteOutput`].
#[derive(Debug, Clone)]
pub struct Fallback<P, F> {
    primary: P,
    fallback: F,
    supervisor: Supervisor,
    faults: usize,
}

impl<P: Controller, F: Controller> Fallback<P, F> {
    /// `primary` supervised, with `fallback` taking over when it may not act.
    ///
    /// # Errors
    /// From [`FallbackSettings::validate`].
    pub fn new(primary: P, fallback: F, settings: FallbackSettings) -> Result<Self> {
        Ok(Self {
            primary,
            fallback,
            supervisor: Supervisor::new(settings)?,
            faults: 0,
        })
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
        self.supervisor.primary_active()
    }

    /// The counts since the last reset.
    pub fn counts(&self) -> FallbackCounts {
        self.supervisor.counts()
    }
}

impl<P: Controller, F: Controller> Controller for Fallback<P, F> {
    fn name(&self) -> &str {
        self.primary.name()
    }

    fn reset(&mut self) {
        self.primary.reset();
        self.fallback.reset();
        self.supervisor.reset();
        self.faults = 0;
    }

    fn first_command(&mut self) -> ControlOutput {
        // No measurement yet: the fallback starts (the primary cannot be locked).
        let out = self.fallback.first_command();
        self.primary.first_command();
        self.supervisor.counts.fallback_steps += 1;
        self.emit(out.pwm)
    }

    fn control(&mut self, measurement: &Measurement) -> ControlOutput {
        let ok = reading_ok(measurement);
        let ready =
            !self.supervisor.settings.require_lock || measurement.locked_vibration().is_some();
        let last_safe = self.supervisor.last_safe();
        let primary = &mut self.primary;
        let action = self
            .supervisor
            .step(ok, measurement.sample_period_s, ready, |resuming| {
                if resuming {
                    primary.take_over(last_safe);
                }
                let out = primary.control(measurement);
                if out.pwm.is_finite() && out.fault.is_none() {
                    Verdict::Usable(out.pwm)
                } else {
                    Verdict::Failed
                }
            });
        if let Action::Fallback { handover: true } = action {
            self.fallback.take_over(last_safe);
        }
        let fallback = ok.then(|| self.fallback.control(measurement));
        match (action, fallback) {
            (Action::Primary(pwm), _) => self.emit(pwm),
            (Action::Fallback { .. }, Some(out)) => self.emit(out.pwm),
            (Action::Hold(fault), _) => {
                self.faults += 1;
                ControlOutput::faulted(last_safe, held_fault(measurement, fault))
            }
            // Not reached: a bad reading is a hold.
            (Action::Fallback { .. }, None) => {
                self.faults += 1;
                ControlOutput::faulted(last_safe, Fault::NonFiniteReading)
            }
        }
    }

    fn needs(&self) -> MeasurementNeeds {
        let lock = MeasurementNeeds {
            vibration: self.supervisor.settings.require_lock,
            ..MeasurementNeeds::default()
        };
        self.primary
            .needs()
            .union(self.fallback.needs())
            .union(lock)
    }

    fn take_over(&mut self, previous_pwm: f64) {
        self.supervisor.note_command(previous_pwm);
        self.fallback.take_over(previous_pwm);
    }

    /// The supervisor's own faults (held steps, non-finite commands); the primary's and the
    /// fallback's faults are replaced by a safe command and counted in [`FallbackCounts`].
    fn fault_count(&self) -> usize {
        self.faults
    }

    fn fallback_counts(&self) -> Option<FallbackCounts> {
        Some(self.supervisor.counts())
    }

    /// The primary's prediction, else the fallback's.
    fn predicted_platform_rate(&self) -> Option<f64> {
        self.primary
            .predicted_platform_rate()
            .or_else(|| self.fallback.predicted_platform_rate())
    }
}

impl<P: Controller, F: Controller> Fallback<P, F> {
    fn emit(&mut self, pwm: f64) -> ControlOutput {
        let out = self.supervisor.emit(pwm);
        self.faults += usize::from(out.fault.is_some());
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_of_a_period_before_is_interpolated_from_the_recorded_ones() {
        let mut s = Supervisor::new(FallbackSettings::default()).unwrap();
        assert_eq!(s.command_before(1.0), None);
        for pwm in [41.0, 43.0, 47.0, 55.0] {
            s.emit(pwm);
        }
        assert_eq!(s.command_before(1.0), Some(55.0));
        assert_eq!(s.command_before(4.0), Some(41.0));
        // 2.25 steps back: a quarter of the way from 47 to 43.
        assert_eq!(s.command_before(2.25), Some(46.0));
        for lag in [0.5, 4.5, 5.0, f64::NAN, f64::INFINITY] {
            assert_eq!(s.command_before(lag), None, "{lag}");
        }
        // The ring keeps 64: 63 steps back is known after 100 commands, the oldest recorded.
        for i in 0..100 {
            s.emit(40.0 + 0.1 * f64::from(i));
        }
        assert_eq!(s.command_before(64.0), Some(40.0 + 0.1 * 36.0));
        assert_eq!(s.command_before(64.5), None);
    }

    #[test]
    fn a_planned_command_is_used_only_while_the_primary_is_held() {
        let mut s = Supervisor::new(FallbackSettings::default()).unwrap();
        s.emit(45.0);
        // On the fallback (the start): a plan is not the primary's to follow; the last is held.
        let out = s.emit_planned(52.0, Fault::NonFiniteOutput, 0.02);
        assert_eq!(out, ControlOutput::faulted(45.0, Fault::NonFiniteOutput));
        // The primary acts, then fails: held, following the plan (clamped into [40, 60]).
        assert_eq!(
            s.step(true, 0.02, true, |_| Verdict::Usable(48.0)),
            Action::Primary(48.0)
        );
        s.emit(48.0);
        let action = s.step(true, 0.02, true, |_| Verdict::Failed);
        assert_eq!(action, Action::Hold(Fault::NonFiniteOutput));
        assert!(s.holding_primary());
        let out = s.emit_planned(63.0, Fault::NonFiniteOutput, 0.02);
        assert_eq!(out, ControlOutput::faulted(60.0, Fault::NonFiniteOutput));
        assert_eq!((s.last_safe(), s.command_before(1.0)), (60.0, Some(60.0)));
        // A non-finite plan holds the last safe command.
        let out = s.emit_planned(f64::NAN, Fault::NonFiniteOutput, 0.02);
        assert_eq!(out, ControlOutput::faulted(60.0, Fault::NonFiniteOutput));
    }
}
