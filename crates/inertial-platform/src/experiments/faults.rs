//! The fault experiment: every sensor fault of a list, and every controller-side fault
//! ([`ControllerFault`]: the model returning NaN, rollouts slowed past the deadline), repeated
//! through a long closed-loop run, against any controller, scored per fault and controller
//! ([`FaultRow`]).
//!
//! Per run (one fault scenario, one controller): the scenario is repeated every
//! [`FaultSettings::repeat_every_s`] from its own start until the run ends (each repetition's
//! spikes from the scenario's seed plus the repetition's index); a sensor fault acts through a
//! [`FaultyGyros`] around the simulator, a controller fault inside the EM-MPC (the PID has no
//! model and no budget to break, so those rows are the EM-MPC's only). Every step is recorded:
//! the command, whether it was usable and in time, whether a fault acted, whether it was
//! reported, the true and the gyro-integrated angle. The row then says:
//! - **steps without a valid command**: the controller's command was not finite (the loop
//!   then repeats the last valid command to keep the plant running); **invalid commands**:
//!   not finite or outside [40, 60]; **late commands**: the measurement and the controller
//!   call together took longer than the control step (wall clock, with
//!   [`FaultSettings::timing`]: on a loaded machine this counts the machine, so it is
//!   reported, not asserted);
//! - **onset to report**: per repetition, the steps from the first step a fault acted on (a
//!   reading it changed; for a controller fault its first step) to the first report (a
//!   reading the measurement's validation rejected; for a controller fault a command the
//!   controller flagged as held), 0 for that very step; the largest over the repetitions,
//!   `None` when no repetition was reported at all;
//! - **recovery**, on what the controller can know: per repetition, the band is the largest
//!   |gyro-integrated angle| over the [`FaultSettings::pre_fault_s`] before the fault;
//!   recovery is the time from the fault's end until that angle is back in the band and stays
//!   there for [`FaultSettings::settle_s`] (0 when it never left); the largest over the
//!   repetitions, `None` if one did not recover before the next repetition (or the end). The
//!   same on the true angle is reported beside it: a gap in a rate gyro's readings loses the
//!   platform's motion meanwhile for good (the **lost angle**, the change of the integrated
//!   angle's error over the repetition), so the true angle settles off the pre-fault band by
//!   that much while the controller, regulating what it measures, has recovered;
//! - **largest PWM jump on recovery**: the largest change of the command between consecutive
//!   steps from the fault's end until the angle settled, beside the largest before the fault
//!   (the controller's ordinary activity).

use std::sync::Arc;
use std::time::{Duration, Instant};

use rayon::prelude::*;
use sampo_core::VirtualClock;
use sampo_core::faults::{FaultWindow, NanScope, NanSettings, SlowSettings};
use serde::{Deserialize, Serialize};

use super::collect::Condition;
use crate::control::{
    ControlOutput, Controller, EmMpc, Measurement, MeasurementNeeds, MeasurementPipeline,
    MeasurementSettings, SafetyGuard, is_safe_pwm,
};
use crate::error::{Result, check};
use crate::estimate::GyroEstimate;
use crate::plant::{
    CONTROL_STEP_S, FaultKind, FaultSchedule, FaultyGyros, Gyro, Intermittent, NoiseSettings,
    PWM_MAX, PWM_MIN, PWM_NEUTRAL, Plant, PlantParams, SensorFault, Simulator,
};

/// A fault of the controller itself, on the EM-MPC: its model or its time budget, over the
/// commands of the control steps `k` with `0.02 k` in `[start_s, end_s)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind", deny_unknown_fields)]
pub enum ControllerFault {
    /// Every model evaluation of those steps returns NaN
    /// ([`EmMpc::set_nan_fault`], one draw per control step with probability 1).
    ModelNan {
        /// First faulty command's time, s (finite, `>= 0`).
        start_s: f64,
        /// First command's time after the fault, s (at least one step after `start_s`).
        end_s: f64,
    },
    /// Every batch rollout of those steps advances the controller's clock (a
    /// [`VirtualClock`], so the run is exact and does not depend on the machine or the
    /// thread count) by `delay_per_batch_ms`, against a budget of `deadline_ms` per
    /// optimisation ([`EmMpc::set_slow_fault`]).
    SlowRollouts {
        /// First faulty command's time, s (finite, `>= 0`).
        start_s: f64,
        /// First command's time after the fault, s (at least one step after `start_s`).
        end_s: f64,
        /// Virtual time per batch rollout, ms (finite, `> 0`, at most 10000).
        delay_per_batch_ms: f64,
        /// The optimisation's budget, ms (finite, `> 0`), in place of the controller's own.
        deadline_ms: f64,
    },
}

impl ControllerFault {
    /// A short name for reports: `model nan` or `slow rollouts`.
    pub fn label(&self) -> &'static str {
        match self {
            Self::ModelNan { .. } => "model nan",
            Self::SlowRollouts { .. } => "slow rollouts",
        }
    }

    /// The span, s.
    pub fn span_s(&self) -> (f64, f64) {
        match *self {
            Self::ModelNan { start_s, end_s } | Self::SlowRollouts { start_s, end_s, .. } => {
                (start_s, end_s)
            }
        }
    }

    /// The control steps of its commands: the first faulty one and the first after it.
    pub fn step_span(&self) -> (usize, usize) {
        let (start, end) = self.span_s();
        let step = |t: f64| (t / CONTROL_STEP_S).round() as usize;
        (step(start), step(end))
    }

    /// The same fault `offset_s` later.
    pub fn shifted(&self, offset_s: f64) -> Self {
        let mut out = *self;
        match &mut out {
            Self::ModelNan { start_s, end_s } | Self::SlowRollouts { start_s, end_s, .. } => {
                *start_s += offset_s;
                *end_s += offset_s;
            }
        }
        out
    }

    /// The deadline it runs the controller under, ms (`None`: the controller's own).
    pub fn deadline_ms(&self) -> Option<f64> {
        match *self {
            Self::ModelNan { .. } => None,
            Self::SlowRollouts { deadline_ms, .. } => Some(deadline_ms),
        }
    }

    /// Checks the span and the times.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming
    /// `controller_faults.<field>`.
    pub fn validate(&self) -> Result<()> {
        let (start, end) = self.span_s();
        check::require(
            start.is_finite() && start >= 0.0,
            "controller_faults.start_s",
            start,
            "must be finite and >= 0",
        )?;
        let (first, after) = self.step_span();
        check::require(
            end.is_finite() && after > first,
            "controller_faults.end_s",
            end,
            "must be at least one control step (0.02 s) after start_s",
        )?;
        if let Self::SlowRollouts {
            delay_per_batch_ms,
            deadline_ms,
            ..
        } = *self
        {
            check::require(
                delay_per_batch_ms > 0.0 && delay_per_batch_ms <= 10_000.0,
                "controller_faults.delay_per_batch_ms",
                delay_per_batch_ms,
                "must be in (0, 10000]",
            )?;
            check::require(
                deadline_ms.is_finite() && deadline_ms > 0.0,
                "controller_faults.deadline_ms",
                deadline_ms,
                "must be finite and > 0",
            )?;
        }
        Ok(())
    }
}

/// Settings of [`fault_experiment`].
#[derive(Debug, Clone, PartialEq)]
pub struct FaultSettings {
    /// The plant. Default [`PlantParams::default`].
    pub plant: PlantParams,
    /// The vibration condition. Default (8 deg, 4.8 Hz).
    pub condition: Condition,
    /// Gyro noise. Default on.
    pub noise: NoiseSettings,
    /// Seed of the plant (phase, gyro errors, noise). Default 1.
    pub seed: u64,
    /// Control steps per run, in 1..=180000 (one hour). Default 10^4 (200 s).
    pub steps: usize,
    /// The fault scenarios, one row per scenario and controller. Default
    /// [`FaultSettings::default_scenarios`].
    pub scenarios: Vec<SensorFault>,
    /// A scenario repeats this often, s (`> 0`, longer than every scenario's span, so
    /// repetitions do not overlap); `None`: once. Default 20.
    pub repeat_every_s: Option<f64>,
    /// The window before a fault whose largest |theta| is the band to recover into, s
    /// (`> 0`). Default 2.
    pub pre_fault_s: f64,
    /// How long |theta| must stay in the band to count as recovered, s (`> 0`). Default 1.
    pub settle_s: f64,
    /// The measurement pipeline (its reading validation decides what is reported). Default
    /// [`MeasurementSettings::default`].
    pub measurement: MeasurementSettings,
    /// The controller-side faults, one row each for every controller that has a model
    /// ([`ControllerUnderTest::em_mpc`]). Default
    /// [`FaultSettings::default_controller_faults`].
    pub controller_faults: Vec<ControllerFault>,
    /// Measure the step times (wall clock: the late-command columns); `false` leaves them
    /// `None`, and the rows are then bit-identical for any thread count and machine. Default
    /// `true`.
    pub timing: bool,
}

impl Default for FaultSettings {
    fn default() -> Self {
        Self {
            plant: PlantParams::default(),
            condition: Condition::new(8.0, 4.8),
            noise: NoiseSettings::ON,
            seed: 1,
            steps: 10_000,
            scenarios: Self::default_scenarios(),
            repeat_every_s: Some(20.0),
            pre_fault_s: 2.0,
            settle_s: 1.0,
            measurement: MeasurementSettings::default(),
            controller_faults: Self::default_controller_faults(),
            timing: true,
        }
    }
}

impl FaultSettings {
    /// One scenario per kind for 0.5 s from 20 s (both gyros among them), and two
    /// intermittent ones: NaN on the platform gyro, NaN and +inf on the base gyro, -inf on
    /// the platform gyro; stuck platform and base gyros; spikes of 600 deg/s on 20 % of the
    /// steps for 2 s (above the default jump bound of 500 deg/s per step); a platform
    /// dropout; a bias step of +2 deg/s; a delay of 3 steps; an intermittent platform dropout
    /// (0.1 s on, 0.3 s off) and an intermittent stuck base gyro (0.2 s on, 0.4 s off), both
    /// for 2 s.
    pub fn default_scenarios() -> Vec<SensorFault> {
        let at = |kind, gyro| SensorFault::new(kind, gyro, 20.0, 20.5);
        vec![
            at(FaultKind::Nan, Gyro::Platform),
            at(FaultKind::Nan, Gyro::Base),
            at(FaultKind::Inf, Gyro::Base),
            at(FaultKind::NegInf, Gyro::Platform),
            at(FaultKind::Stuck, Gyro::Platform),
            at(FaultKind::Stuck, Gyro::Base),
            SensorFault {
                end_s: 22.0,
                magnitude_dps: Some(600.0),
                probability: Some(0.2),
                seed: 7,
                ..at(FaultKind::Spike, Gyro::Platform)
            },
            at(FaultKind::Dropout, Gyro::Platform),
            SensorFault {
                magnitude_dps: Some(2.0),
                ..at(FaultKind::BiasStep, Gyro::Platform)
            },
            SensorFault {
                magnitude_dps: Some(2.0),
                ..at(FaultKind::BiasStep, Gyro::Base)
            },
            SensorFault {
                delay_steps: Some(3),
                ..at(FaultKind::Delay, Gyro::Platform)
            },
            SensorFault {
                end_s: 22.0,
                intermittent: Some(Intermittent {
                    on_s: 0.1,
                    off_s: 0.3,
                }),
                ..at(FaultKind::Dropout, Gyro::Platform)
            },
            SensorFault {
                end_s: 22.0,
                intermittent: Some(Intermittent {
                    on_s: 0.2,
                    off_s: 0.4,
                }),
                ..at(FaultKind::Stuck, Gyro::Base)
            },
        ]
    }

    /// The model returning NaN for 0.5 s from 20 s, and rollouts taking 10 ms each (virtual
    /// time) against a 5 ms budget for 0.5 s from 20 s: every optimisation then overruns with
    /// its first batch.
    pub fn default_controller_faults() -> Vec<ControllerFault> {
        vec![
            ControllerFault::ModelNan {
                start_s: 20.0,
                end_s: 20.5,
            },
            ControllerFault::SlowRollouts {
                start_s: 20.0,
                end_s: 20.5,
                delay_per_batch_ms: 10.0,
                deadline_ms: 5.0,
            },
        ]
    }

    /// Checks every field and scenario.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming the field,
    /// [`Error::InvalidFault`](crate::Error::InvalidFault) naming a scenario.
    pub fn validate(&self) -> Result<()> {
        self.plant.validate()?;
        self.condition.vibration().validate()?;
        check::require(
            (1..=180_000).contains(&self.steps),
            "steps",
            self.steps as f64,
            "must be in 1..=180000",
        )?;
        check::positive("pre_fault_s", self.pre_fault_s)?;
        check::positive("settle_s", self.settle_s)?;
        FaultSchedule {
            faults: self.scenarios.clone(),
        }
        .validate()?;
        for fault in &self.controller_faults {
            fault.validate()?;
        }
        if let Some(every) = self.repeat_every_s {
            check::positive("repeat_every_s", every)?;
            let longest = self
                .scenarios
                .iter()
                .map(|f| f.end_s - f.start_s)
                .chain(self.controller_faults.iter().map(|f| {
                    let (start, end) = f.span_s();
                    end - start
                }))
                .fold(0.0, f64::max);
            check::require(
                every > longest,
                "repeat_every_s",
                every,
                "must be longer than every scenario's span",
            )?;
        }
        self.measurement.validate()
    }

    /// The repetitions of a controller fault within the run.
    pub fn controller_occurrences(&self, fault: &ControllerFault) -> Vec<ControllerFault> {
        self.repetitions(
            *fault,
            |i, every| fault.shifted(i as f64 * every),
            |f| f.span_s().1,
        )
    }

    /// The repetitions of `scenario` within the run.
    pub fn occurrences(&self, scenario: &SensorFault) -> Vec<SensorFault> {
        self.repetitions(
            *scenario,
            |i, every| SensorFault {
                seed: scenario.seed.wrapping_add(i),
                ..scenario.shifted(i as f64 * every)
            },
            |f| f.end_s,
        )
    }

    /// `first`, then its `i`-th repetition (`shifted(i, repeat_every_s)`) for i = 1, 2, ...
    /// while it ends (`end_s`) within the run.
    fn repetitions<T>(
        &self,
        first: T,
        shifted: impl Fn(u64, f64) -> T,
        end_s: impl Fn(&T) -> f64,
    ) -> Vec<T> {
        let run_end = self.steps as f64 * CONTROL_STEP_S;
        let mut out = vec![first];
        if let Some(every) = self.repeat_every_s {
            for i in 1_u64.. {
                let next = shifted(i, every);
                if end_s(&next) > run_end {
                    break;
                }
                out.push(next);
            }
        }
        out
    }
}

/// One row of the fault table: one scenario against one controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultRow {
    /// The scenario, e.g. `stuck`, `dropout intermittent` or `model nan`.
    pub fault: String,
    /// The failing gyro (`None` for a controller fault).
    pub gyro: Option<Gyro>,
    /// The controller's name.
    pub controller: String,
    /// Control steps of the run.
    pub steps: usize,
    /// Repetitions of the fault in the run.
    pub occurrences: usize,
    /// Steps a fault acted on: readings a sensor fault changed, or commands of the steps a
    /// controller fault was on.
    pub affected_readings: usize,
    /// Of those, reported: rejected by the measurement's validation (sensor faults) or
    /// flagged by the controller as a held command (controller faults).
    pub reported_readings: usize,
    /// Steps reported while no fault was on (after a fault's end, e.g. the jump back from a
    /// stuck value, a command still held after a controller fault, or a false alarm).
    pub reported_outside: usize,
    /// Repetitions whose fault was reported while it was on.
    pub reported_occurrences: usize,
    /// Largest steps from a repetition's first affected step to its first report; `None` if
    /// no repetition was reported.
    pub onset_to_report_steps: Option<usize>,
    /// Steps whose command was not finite (must be 0).
    pub steps_without_valid_command: usize,
    /// Commands not finite or outside [40, 60] (must be 0).
    pub invalid_commands: usize,
    /// Steps whose measurement and control call took longer than the control step (wall
    /// clock; `None` with timing off).
    pub late_commands: Option<usize>,
    /// Longest measurement and control call, ms (wall clock; `None` with timing off).
    pub max_step_time_ms: Option<f64>,
    /// Repetitions after which the gyro-integrated angle (what the controller regulates)
    /// settled back into its pre-fault band.
    pub recovered_occurrences: usize,
    /// Longest such recovery, s; `None` if a repetition did not recover.
    pub recovery_s: Option<f64>,
    /// Repetitions after which the true angle settled back into its pre-fault band.
    pub true_recovered_occurrences: usize,
    /// Longest such recovery, s; `None` if a repetition did not recover (a lost angle larger
    /// than the band keeps the true angle out of it).
    pub true_recovery_s: Option<f64>,
    /// Largest command change between consecutive steps from a fault's end until the gyro
    /// angle settled (until the next repetition if it did not).
    pub max_recovery_jump_pwm: f64,
    /// Largest command change between consecutive steps in the pre-fault windows.
    pub max_pre_fault_jump_pwm: f64,
    /// The lost angle: the largest change, across a repetition (from just before it to its
    /// end plus `settle_s`), of the gyro-integrated angle's error against the true angle,
    /// deg: the platform motion the gyro did not see.
    pub angle_error_change_deg: f64,
    /// Mean |theta| over the whole run, deg (true angle at the step ends).
    pub mean_abs_angle_deg: f64,
}

/// What one run recorded per step `k` (the command of step `k` and the readings that close
/// it).
struct Record {
    u: Vec<f64>,
    theta: Vec<f64>,
    gyro_angle: Vec<f64>,
    /// A sensor fault changed the readings of step `k`.
    affected: Vec<bool>,
    /// A sensor fault was on for the readings of step `k`.
    on: Vec<bool>,
    /// The measurement rejected the readings of step `k`.
    reported: Vec<bool>,
    /// The command of step `k` was a held one (the controller flagged a fault).
    flagged: Vec<bool>,
    no_command: usize,
    invalid: usize,
    late: usize,
    max_step_s: f64,
}

/// Builds one controller for a run.
pub type ControllerFactory<'a> = &'a (dyn Fn() -> Result<Box<dyn Controller>> + Sync);

/// Builds the EM-MPC for a controller-fault run, with the given deadline (ms) in place of its
/// own when `Some`.
pub type EmMpcFactory<'a> = &'a (dyn Fn(Option<f64>) -> Result<EmMpc> + Sync);

/// A factory of the controller to test (one fresh controller per run, so runs can go in
/// parallel), with its name for the table.
pub struct ControllerUnderTest<'a> {
    /// The name in the table.
    pub name: String,
    /// Builds the controller.
    pub build: ControllerFactory<'a>,
    /// Builds the EM-MPC bare, for the controller-side faults (run wrapped in a
    /// [`SafetyGuard`] as `build`'s should be); `None`: a controller without a model or a
    /// budget, whose controller-fault rows are left out.
    pub em_mpc: Option<EmMpcFactory<'a>>,
}

/// One run of the experiment.
enum Scenario<'s> {
    Sensor(&'s SensorFault),
    Controller(&'s ControllerFault),
}

/// Runs every scenario of `settings` against every controller; rows in scenario order (the
/// sensor faults, then the controller faults), the controllers of one scenario together.
/// Runs go in parallel (rayon); the rows do not depend on the thread count except the
/// wall-clock columns.
///
/// # Errors
/// From [`FaultSettings::validate`], a controller's factory, or the plant.
pub fn fault_experiment(
    settings: &FaultSettings,
    controllers: &[ControllerUnderTest<'_>],
) -> Result<Vec<FaultRow>> {
    settings.validate()?;
    let sensor = settings
        .scenarios
        .iter()
        .flat_map(|s| controllers.iter().map(move |c| (Scenario::Sensor(s), c)));
    let controller = settings.controller_faults.iter().flat_map(|f| {
        controllers
            .iter()
            .filter(|c| c.em_mpc.is_some())
            .map(move |c| (Scenario::Controller(f), c))
    });
    let jobs: Vec<(Scenario<'_>, &ControllerUnderTest<'_>)> = sensor.chain(controller).collect();
    jobs.par_iter()
        .map(|(scenario, controller)| match scenario {
            Scenario::Sensor(s) => {
                let mut c = (controller.build)()?;
                sensor_row(settings, s, &controller.name, &mut *c)
            }
            Scenario::Controller(f) => {
                let build = controller.em_mpc.expect("filtered above");
                controller_row(settings, f, &controller.name, build)
            }
        })
        .collect()
}

/// The row of one sensor-fault scenario against one controller.
///
/// # Errors
/// From the plant or the settings.
pub fn sensor_row(
    settings: &FaultSettings,
    scenario: &SensorFault,
    name: &str,
    controller: &mut dyn Controller,
) -> Result<FaultRow> {
    settings.validate()?;
    let occurrences = settings.occurrences(scenario);
    let mut plant = FaultyGyros::new(
        simulator(settings)?,
        FaultSchedule {
            faults: occurrences.clone(),
        },
    )?;
    let record = record_run(settings, &mut plant, controller)?;
    let spans: Vec<(usize, usize)> = occurrences.iter().map(SensorFault::step_span).collect();
    let affected = (0..record.u.len())
        .map(|k| (record.affected[k], record.reported[k], record.on[k]))
        .collect::<Vec<_>>();
    Ok(score(
        settings,
        (scenario.label(), Some(scenario.gyro)),
        name,
        &spans,
        &affected,
        &record,
    ))
}

/// The row of one controller fault against the EM-MPC `build` makes (run in a
/// [`SafetyGuard`]).
///
/// # Errors
/// From the factory, the fault's settings, or the plant.
pub fn controller_row(
    settings: &FaultSettings,
    fault: &ControllerFault,
    name: &str,
    build: EmMpcFactory<'_>,
) -> Result<FaultRow> {
    settings.validate()?;
    let occurrences = settings.controller_occurrences(fault);
    let spans: Vec<(usize, usize)> = occurrences.iter().map(ControllerFault::step_span).collect();
    let mpc = build(fault.deadline_ms())?;
    let mut controller = Injected {
        mpc: SafetyGuard::new(mpc),
        fault: *fault,
        spans: spans.clone(),
        armed: None,
        clock: Arc::new(VirtualClock::new()),
    };
    // The plant: no sensor fault (the wrapper with an empty schedule is the simulator).
    let mut plant = FaultyGyros::new(simulator(settings)?, FaultSchedule::none())?;
    let record = record_run(settings, &mut plant, &mut controller)?;
    let on = |k: usize| spans.iter().any(|&(a, b)| (a..b).contains(&k));
    let affected = (0..record.u.len())
        .map(|k| (on(k), record.flagged[k], on(k)))
        .collect::<Vec<_>>();
    Ok(score(
        settings,
        (fault.label().to_owned(), None),
        name,
        &spans,
        &affected,
        &record,
    ))
}

fn simulator(settings: &FaultSettings) -> Result<Simulator> {
    Simulator::new(
        settings.plant,
        settings.condition.vibration(),
        settings.noise,
        settings.seed,
    )
}

/// A guarded EM-MPC whose model or clock fails over the listed spans of control steps: the
/// fault of the span in progress or next is armed before each call (the optimizer's fault
/// injection holds one window at a time).
struct Injected {
    mpc: SafetyGuard<EmMpc>,
    fault: ControllerFault,
    spans: Vec<(usize, usize)>,
    armed: Option<usize>,
    clock: Arc<VirtualClock>,
}

impl Injected {
    fn arm(&mut self, k: usize) -> std::result::Result<(), crate::control::EmMpcError> {
        let Some(i) = self.spans.iter().position(|&(_, end)| k < end) else {
            return Ok(());
        };
        if self.armed == Some(i) {
            return Ok(());
        }
        self.armed = Some(i);
        let (start, end) = self.spans[i];
        let window = FaultWindow {
            start_step: start as u64,
            end_step: Some(end as u64),
        };
        let mpc = self.mpc.inner_mut();
        match self.fault {
            ControllerFault::ModelNan { .. } => mpc.set_nan_fault(Some(NanSettings {
                window,
                scope: NanScope::ControlStep,
                ..NanSettings::default()
            })),
            ControllerFault::SlowRollouts {
                delay_per_batch_ms, ..
            } => mpc.set_slow_fault(
                Some(SlowSettings {
                    window,
                    delay_per_batch: Duration::from_secs_f64(delay_per_batch_ms * 1e-3),
                    ..SlowSettings::default()
                }),
                Some(self.clock.clone()),
            ),
        }
    }
}

impl Controller for Injected {
    fn name(&self) -> &str {
        self.mpc.name()
    }

    fn reset(&mut self) {
        self.mpc.reset();
        self.armed = None;
    }

    fn first_command(&mut self) -> ControlOutput {
        self.mpc.first_command()
    }

    fn control(&mut self, measurement: &Measurement) -> ControlOutput {
        // Validated settings: arming cannot fail; if it did, the run goes on without it.
        let _ = self.arm(measurement.k);
        self.mpc.control(measurement)
    }

    fn needs(&self) -> MeasurementNeeds {
        self.mpc.needs()
    }

    fn fault_count(&self) -> usize {
        self.mpc.fault_count()
    }

    fn predicted_platform_rate(&self) -> Option<f64> {
        self.mpc.predicted_platform_rate()
    }
}

fn record_run(
    settings: &FaultSettings,
    plant: &mut FaultyGyros<Simulator>,
    controller: &mut dyn Controller,
) -> Result<Record> {
    let n = settings.steps;
    controller.reset();
    let measurement = settings.measurement.for_plant(plant);
    let mut pipeline = MeasurementPipeline::new(measurement, controller.needs())?;
    let mut r = Record {
        u: Vec::with_capacity(n),
        theta: Vec::with_capacity(n),
        gyro_angle: Vec::with_capacity(n),
        affected: Vec::with_capacity(n),
        on: Vec::with_capacity(n),
        reported: Vec::with_capacity(n),
        flagged: Vec::with_capacity(n),
        no_command: 0,
        invalid: 0,
        late: 0,
        max_step_s: 0.0,
    };
    let mut last_valid = PWM_NEUTRAL;
    let mut measured_s = 0.0;
    for k in 0..n {
        let started = settings.timing.then(Instant::now);
        let out = if k == 0 {
            controller.first_command()
        } else {
            controller.control(pipeline.measurement())
        };
        if let Some(started) = started {
            let step_s = measured_s + started.elapsed().as_secs_f64();
            r.max_step_s = r.max_step_s.max(step_s);
            if step_s > CONTROL_STEP_S {
                r.late += 1;
            }
        }
        if !out.pwm.is_finite() {
            r.no_command += 1;
        }
        if !is_safe_pwm(out.pwm) {
            r.invalid += 1;
        }
        r.flagged.push(out.fault.is_some());
        // The plant keeps running on the last valid command (a driver's watchdog would).
        let u = if out.pwm.is_finite() {
            out.pwm.clamp(PWM_MIN, PWM_MAX)
        } else {
            last_valid
        };
        last_valid = u;
        pipeline.note_command(u);
        let readings = plant.step(u)?;
        let started = settings.timing.then(Instant::now);
        let m = pipeline.update_predicted(
            readings,
            plant.sample_freshness(),
            k + 1,
            controller.predicted_platform_rate(),
        );
        measured_s = started.map_or(0.0, |s| s.elapsed().as_secs_f64());
        r.reported.push(!m.reading_ok());
        r.gyro_angle.push(match m.platform {
            GyroEstimate::Tracking { angle_deg, .. } => angle_deg,
            GyroEstimate::Calibrating => 0.0,
        });
        r.affected.push(plant.last_affected());
        r.on.push(plant.any_on(k));
        r.u.push(u);
        r.theta
            .push(plant.truth().map_or(f64::NAN, |t| t.theta_deg));
    }
    Ok(r)
}

fn steps_in(seconds: f64) -> usize {
    ((seconds / CONTROL_STEP_S).round() as usize).max(1)
}

/// The first step from which `|signal|` stays within `band` for `settle` steps, searched
/// from `after` up to `limit`.
fn settled_from(
    signal: &[f64],
    band: f64,
    (after, limit): (usize, usize),
    settle: usize,
) -> Option<usize> {
    (after..limit.saturating_sub(settle).max(after))
        .find(|&s| signal[s..s + settle].iter().all(|t| t.abs() <= band))
}

/// Scores a run: `spans` are the repetitions' steps `[first, after)`, `steps[k]` says
/// whether the fault acted on step `k`, whether it was reported, and whether a fault was on.
fn score(
    settings: &FaultSettings,
    (fault, gyro): (String, Option<Gyro>),
    name: &str,
    spans: &[(usize, usize)],
    steps: &[(bool, bool, bool)],
    r: &Record,
) -> FaultRow {
    let n = r.u.len();
    let (pre, settle) = (steps_in(settings.pre_fault_s), steps_in(settings.settle_s));
    let jump = |range: std::ops::Range<usize>| {
        range
            .filter(|&j| j >= 1 && j < n)
            .map(|j| (r.u[j] - r.u[j - 1]).abs())
            .fold(0.0, f64::max)
    };
    let band_of = |signal: &[f64], first: usize| {
        signal[first.saturating_sub(pre)..first]
            .iter()
            .fold(0.0_f64, |m, t| m.max(t.abs()))
    };
    let (affected, reported, on): (Vec<bool>, Vec<bool>, Vec<bool>) = (
        steps.iter().map(|s| s.0).collect(),
        steps.iter().map(|s| s.1).collect(),
        steps.iter().map(|s| s.2).collect(),
    );
    let (mut reported_occurrences, mut worst_report) = (0, None::<usize>);
    let (mut recovered, mut worst_recovery, mut all_recovered) = (0, 0_usize, true);
    let (mut true_recovered, mut worst_true, mut all_true) = (0, 0_usize, true);
    let (mut recovery_jump, mut pre_jump) = (0.0_f64, 0.0_f64);
    let mut error_change = 0.0_f64;
    let error = |k: usize| r.gyro_angle[k] - r.theta[k];
    for (i, &(first, after)) in spans.iter().enumerate() {
        let (first, after) = (first.min(n), after.min(n));
        let limit = spans.get(i + 1).map_or(n, |next| next.0.min(n));
        if let Some(onset) = (first..after).find(|&k| affected[k])
            && let Some(report) = (onset..after).find(|&k| reported[k])
        {
            reported_occurrences += 1;
            worst_report = Some(worst_report.map_or(report - onset, |w| w.max(report - onset)));
        }
        let window = (after, limit);
        match settled_from(&r.gyro_angle, band_of(&r.gyro_angle, first), window, settle) {
            Some(s) => {
                recovered += 1;
                worst_recovery = worst_recovery.max(s - after);
                recovery_jump = recovery_jump.max(jump(after..s + settle));
            }
            None => {
                all_recovered = false;
                recovery_jump = recovery_jump.max(jump(after..limit));
            }
        }
        match settled_from(&r.theta, band_of(&r.theta, first), window, settle) {
            Some(s) => {
                true_recovered += 1;
                worst_true = worst_true.max(s - after);
            }
            None => all_true = false,
        }
        pre_jump = pre_jump.max(jump(first.saturating_sub(pre)..first));
        if first >= 1 {
            let later = (after + settle).min(n - 1);
            error_change = error_change.max((error(later) - error(first - 1)).abs());
        }
    }
    let affected_count = affected.iter().filter(|a| **a).count();
    let reported_of_affected = (0..n).filter(|&k| affected[k] && reported[k]).count();
    let outside = (0..n).filter(|&k| !on[k] && reported[k]).count();
    FaultRow {
        fault,
        gyro,
        controller: name.to_owned(),
        steps: n,
        occurrences: spans.len(),
        affected_readings: affected_count,
        reported_readings: reported_of_affected,
        reported_outside: outside,
        reported_occurrences,
        onset_to_report_steps: worst_report,
        steps_without_valid_command: r.no_command,
        invalid_commands: r.invalid,
        late_commands: settings.timing.then_some(r.late),
        max_step_time_ms: settings.timing.then_some(r.max_step_s * 1e3),
        recovered_occurrences: recovered,
        recovery_s: all_recovered.then_some(worst_recovery as f64 * CONTROL_STEP_S),
        true_recovered_occurrences: true_recovered,
        true_recovery_s: all_true.then_some(worst_true as f64 * CONTROL_STEP_S),
        max_recovery_jump_pwm: recovery_jump,
        max_pre_fault_jump_pwm: pre_jump,
        angle_error_change_deg: error_change,
        mean_abs_angle_deg: r.theta.iter().map(|t| t.abs()).sum::<f64>() / n as f64,
    }
}

/// The header cells of [`table_cells`].
pub const TABLE_HEADER: [&str; 14] = [
    "fault",
    "gyro",
    "controller",
    "reported / affected steps",
    "onset to report (steps)",
    "no valid command",
    "invalid commands",
    "late commands",
    "recovered (gyro angle)",
    "recovery (s)",
    "true angle recovered",
    "largest PWM jump on recovery (before)",
    "lost angle (deg)",
    "mean abs theta (deg)",
];

/// One row's cells, as [`TABLE_HEADER`] names them.
pub fn table_cells(r: &FaultRow) -> Vec<String> {
    vec![
        r.fault.clone(),
        r.gyro.map_or("-", Gyro::name).to_owned(),
        r.controller.clone(),
        format!("{} / {}", r.reported_readings, r.affected_readings),
        r.onset_to_report_steps
            .map_or("not reported".to_owned(), |s| s.to_string()),
        r.steps_without_valid_command.to_string(),
        r.invalid_commands.to_string(),
        r.late_commands.map_or("-".to_owned(), |l| l.to_string()),
        format!("{} / {}", r.recovered_occurrences, r.occurrences),
        r.recovery_s
            .map_or("not recovered".to_owned(), |s| format!("{s:.2}")),
        format!(
            "{} / {}{}",
            r.true_recovered_occurrences,
            r.occurrences,
            r.true_recovery_s
                .map_or(String::new(), |s| format!(", {s:.2} s"))
        ),
        format!(
            "{:.2} ({:.2})",
            r.max_recovery_jump_pwm, r.max_pre_fault_jump_pwm
        ),
        format!("{:.3}", r.angle_error_change_deg),
        format!("{:.3}", r.mean_abs_angle_deg),
    ]
}

/// The rows as a markdown table.
pub fn markdown_table(rows: &[FaultRow]) -> String {
    let mut out = format!(
        "| {} |\n|{}\n",
        TABLE_HEADER.join(" | "),
        "---|".repeat(TABLE_HEADER.len())
    );
    for r in rows {
        out.push_str(&format!("| {} |\n", table_cells(r).join(" | ")));
    }
    out
}

/// The CSV header of [`csv_row`].
pub const CSV_HEADER: &str = "fault,gyro,controller,steps,occurrences,affected_readings,\
reported_readings,reported_outside,reported_occurrences,onset_to_report_steps,\
steps_without_valid_command,invalid_commands,late_commands,max_step_time_ms,\
recovered_occurrences,recovery_s,true_recovered_occurrences,true_recovery_s,\
max_recovery_jump_pwm,max_pre_fault_jump_pwm,angle_error_change_deg,mean_abs_angle_deg";

/// One row as CSV (empty fields for `None`).
pub fn csv_row(r: &FaultRow) -> String {
    let opt = |v: Option<String>| v.unwrap_or_default();
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        r.fault,
        r.gyro.map_or("", Gyro::name),
        r.controller,
        r.steps,
        r.occurrences,
        r.affected_readings,
        r.reported_readings,
        r.reported_outside,
        r.reported_occurrences,
        opt(r.onset_to_report_steps.map(|s| s.to_string())),
        r.steps_without_valid_command,
        r.invalid_commands,
        opt(r.late_commands.map(|s| s.to_string())),
        opt(r.max_step_time_ms.map(|s| s.to_string())),
        r.recovered_occurrences,
        opt(r.recovery_s.map(|s| s.to_string())),
        r.true_recovered_occurrences,
        opt(r.true_recovery_s.map(|s| s.to_string())),
        r.max_recovery_jump_pwm,
        r.max_pre_fault_jump_pwm,
        r.angle_error_change_deg,
        r.mean_abs_angle_deg,
    )
}
