//! The fault experiment: every sensor fault of a list, repeated through a long closed-loop run,
//! against any controller, scored per fault and controller ([`FaultRow`]).
//!
//! Per run (one fault scenario, one controller): the scenario's [`SensorFault`] is repeated
//! every [`FaultSettings::repeat_every_s`] from its own start until the run ends (each
//! repetition's spikes from the scenario's seed plus the repetition's index), the plant is a
//! [`FaultyGyros`] around the simulator, and every step is recorded: the command, whether it
//! was usable and in time, whether a fault acted on the readings, whether the measurement
//! reported a bad reading, the true angle. The row then says:
//! - **steps without a valid command**: the controller's command was not finite (the loop
//!   then repeats the last valid command to keep the plant running); **invalid commands**:
//!   not finite or outside [40, 60]; **late commands**: the measurement and the controller
//!   call together took longer than the control step (wall clock: on a loaded machine this
//!   counts the machine, so it is reported, not asserted);
//! - **onset to report**: per repetition, the steps from the first reading a fault changed
//!   to the first reading the measurement reported bad (0: that very reading), the largest
//!   over the repetitions; `None` when no repetition was reported at all;
//! - **recovery**: per repetition, the band is the largest |theta| over the
//!   [`FaultSettings::pre_fault_s`] before the fault; recovery is the time from the fault's
//!   end until |theta| is back in the band and stays there for [`FaultSettings::settle_s`]
//!   (0 when it never left); the largest over the repetitions, `None` if one did not recover
//!   before the next repetition (or the end);
//! - **largest PWM jump on recovery**: the largest change of the command between consecutive
//!   steps from the fault's end until the angle settled, beside the largest before the fault
//!   (the controller's ordinary activity).

use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use super::collect::Condition;
use crate::control::{Controller, MeasurementPipeline, MeasurementSettings, is_safe_pwm};
use crate::error::{Result, check};
use crate::estimate::GyroEstimate;
use crate::plant::{
    CONTROL_STEP_S, FaultKind, FaultSchedule, FaultyGyros, Gyro, Intermittent, NoiseSettings,
    PWM_MAX, PWM_MIN, PWM_NEUTRAL, Plant, PlantParams, SensorFault, Simulator,
};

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
        if let Some(every) = self.repeat_every_s {
            check::positive("repeat_every_s", every)?;
            let longest = self
                .scenarios
                .iter()
                .map(|f| f.end_s - f.start_s)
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

    /// The repetitions of `scenario` within the run.
    pub fn occurrences(&self, scenario: &SensorFault) -> Vec<SensorFault> {
        let run_end = self.steps as f64 * CONTROL_STEP_S;
        let mut out = vec![*scenario];
        if let Some(every) = self.repeat_every_s {
            let mut i = 1_u64;
            loop {
                let next = SensorFault {
                    seed: scenario.seed.wrapping_add(i),
                    ..scenario.shifted(i as f64 * every)
                };
                if next.end_s > run_end {
                    break;
                }
                out.push(next);
                i += 1;
            }
        }
        out
    }
}

/// One row of the fault table: one scenario against one controller.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultRow {
    /// The scenario, e.g. `stuck` or `dropout intermittent`.
    pub fault: String,
    /// The failing gyro.
    pub gyro: Gyro,
    /// The controller's name.
    pub controller: String,
    /// Control steps of the run.
    pub steps: usize,
    /// Repetitions of the fault in the run.
    pub occurrences: usize,
    /// Readings a fault changed.
    pub affected_readings: usize,
    /// Of those, reported bad by the measurement.
    pub reported_readings: usize,
    /// Readings reported bad while no fault was on (after a fault's end, e.g. the jump back
    /// from a stuck value, or a false alarm).
    pub reported_outside: usize,
    /// Repetitions whose fault was reported while it was on.
    pub reported_occurrences: usize,
    /// Largest steps from a repetition's first changed reading to its first report; `None`
    /// if no repetition was reported.
    pub onset_to_report_steps: Option<usize>,
    /// Steps whose command was not finite (must be 0).
    pub steps_without_valid_command: usize,
    /// Commands not finite or outside [40, 60] (must be 0).
    pub invalid_commands: usize,
    /// Steps whose measurement and control call took longer than the control step (wall
    /// clock).
    pub late_commands: usize,
    /// Longest measurement and control call, ms (wall clock).
    pub max_step_time_ms: f64,
    /// Repetitions after which |theta| settled back into its pre-fault band.
    pub recovered_occurrences: usize,
    /// Longest recovery, s; `None` if a repetition did not recover.
    pub recovery_s: Option<f64>,
    /// Largest command change between consecutive steps from a fault's end until settled.
    pub max_recovery_jump_pwm: f64,
    /// Largest command change between consecutive steps in the pre-fault windows.
    pub max_pre_fault_jump_pwm: f64,
    /// Largest change, across a repetition (from just before it to its end plus
    /// `settle_s`), of the gyro-integrated angle's error against the true angle, deg: the
    /// platform motion the gyro did not see (a gap in the rate loses the angle for good,
    /// which is why most faults end "not recovered" against the pre-fault band).
    pub angle_error_change_deg: f64,
    /// Mean |theta| over the whole run, deg (true angle at the step ends).
    pub mean_abs_angle_deg: f64,
}

/// What one run recorded per step.
struct Record {
    u: Vec<f64>,
    theta: Vec<f64>,
    gyro_angle: Vec<f64>,
    affected: Vec<bool>,
    on: Vec<bool>,
    reported: Vec<bool>,
    no_command: usize,
    invalid: usize,
    late: usize,
    max_step_s: f64,
}

/// A factory of the controller to test (one fresh controller per run, so runs can go in
/// parallel), with its name for the table.
pub struct ControllerUnderTest<'a> {
    /// The name in the table.
    pub name: String,
    /// Builds the controller.
    pub build: &'a (dyn Fn() -> Result<Box<dyn Controller>> + Sync),
}

/// Runs every scenario of `settings` against every controller; rows in scenario order, the
/// controllers of one scenario together. Runs go in parallel (rayon); the rows do not depend
/// on the thread count except the wall-clock columns.
///
/// # Errors
/// From [`FaultSettings::validate`], a controller's factory, or the plant.
pub fn fault_experiment(
    settings: &FaultSettings,
    controllers: &[ControllerUnderTest<'_>],
) -> Result<Vec<FaultRow>> {
    settings.validate()?;
    let jobs: Vec<(&SensorFault, &ControllerUnderTest<'_>)> = settings
        .scenarios
        .iter()
        .flat_map(|s| controllers.iter().map(move |c| (s, c)))
        .collect();
    jobs.par_iter()
        .map(|(scenario, controller)| {
            let mut c = (controller.build)()?;
            run_scenario(settings, scenario, &controller.name, &mut *c)
        })
        .collect()
}

fn run_scenario(
    settings: &FaultSettings,
    scenario: &SensorFault,
    name: &str,
    controller: &mut dyn Controller,
) -> Result<FaultRow> {
    let occurrences = settings.occurrences(scenario);
    let sim = Simulator::new(
        settings.plant,
        settings.condition.vibration(),
        settings.noise,
        settings.seed,
    )?;
    let mut plant = FaultyGyros::new(
        sim,
        FaultSchedule {
            faults: occurrences.clone(),
        },
    )?;
    let record = record_run(settings, &mut plant, controller)?;
    Ok(score(settings, scenario, name, &occurrences, &record))
}

fn record_run(
    settings: &FaultSettings,
    plant: &mut FaultyGyros<Simulator>,
    controller: &mut dyn Controller,
) -> Result<Record> {
    let n = settings.steps;
    controller.reset();
    let mut pipeline = MeasurementPipeline::new(settings.measurement, controller.needs())?;
    let mut r = Record {
        u: Vec::with_capacity(n),
        theta: Vec::with_capacity(n),
        gyro_angle: Vec::with_capacity(n),
        affected: Vec::with_capacity(n),
        on: Vec::with_capacity(n),
        reported: Vec::with_capacity(n),
        no_command: 0,
        invalid: 0,
        late: 0,
        max_step_s: 0.0,
    };
    let mut last_valid = PWM_NEUTRAL;
    let mut measured_s = 0.0;
    for k in 0..n {
        let started = Instant::now();
        let out = if k == 0 {
            controller.first_command()
        } else {
            controller.control(pipeline.measurement())
        };
        let step_s = measured_s + started.elapsed().as_secs_f64();
        r.max_step_s = r.max_step_s.max(step_s);
        if step_s > CONTROL_STEP_S {
            r.late += 1;
        }
        if !out.pwm.is_finite() {
            r.no_command += 1;
        }
        if !is_safe_pwm(out.pwm) {
            r.invalid += 1;
        }
        // The plant keeps running on the last valid command (a driver's watchdog would).
        let u = if out.pwm.is_finite() {
            out.pwm.clamp(PWM_MIN, PWM_MAX)
        } else {
            last_valid
        };
        last_valid = u;
        let readings = plant.step(u)?;
        let started = Instant::now();
        let m = pipeline.update_sample(readings, plant.sample_freshness(), k + 1);
        measured_s = started.elapsed().as_secs_f64();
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

fn score(
    settings: &FaultSettings,
    scenario: &SensorFault,
    name: &str,
    occurrences: &[SensorFault],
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
    let (mut reported_occurrences, mut worst_report) = (0, None::<usize>);
    let (mut recovered, mut worst_recovery, mut all_recovered) = (0, 0_usize, true);
    let (mut recovery_jump, mut pre_jump) = (0.0_f64, 0.0_f64);
    let mut error_change = 0.0_f64;
    let error = |k: usize| r.gyro_angle[k] - r.theta[k];
    for (i, fault) in occurrences.iter().enumerate() {
        let (first, after) = fault.step_span();
        let (first, after) = (first.min(n), after.min(n));
        let limit = occurrences
            .get(i + 1)
            .map_or(n, |next| next.step_span().0.min(n));
        if let Some(onset) = (first..after).find(|&k| r.affected[k])
            && let Some(report) = (onset..after).find(|&k| r.reported[k])
        {
            reported_occurrences += 1;
            worst_report = Some(worst_report.map_or(report - onset, |w| w.max(report - onset)));
        }
        let band = r.theta[first.saturating_sub(pre)..first]
            .iter()
            .fold(0.0_f64, |m, t| m.max(t.abs()));
        let settled_from = (after..limit.saturating_sub(settle).max(after))
            .find(|&s| r.theta[s..s + settle].iter().all(|t| t.abs() <= band));
        match settled_from {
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
        pre_jump = pre_jump.max(jump(first.saturating_sub(pre)..first));
        if first >= 1 {
            let later = (after + settle).min(n - 1);
            error_change = error_change.max((error(later) - error(first - 1)).abs());
        }
    }
    let affected = r.affected.iter().filter(|a| **a).count();
    let reported_of_affected = (0..n).filter(|&k| r.affected[k] && r.reported[k]).count();
    let outside = (0..n).filter(|&k| !r.on[k] && r.reported[k]).count();
    FaultRow {
        fault: scenario.label(),
        gyro: scenario.gyro,
        controller: name.to_owned(),
        steps: n,
        occurrences: occurrences.len(),
        affected_readings: affected,
        reported_readings: reported_of_affected,
        reported_outside: outside,
        reported_occurrences,
        onset_to_report_steps: worst_report,
        steps_without_valid_command: r.no_command,
        invalid_commands: r.invalid,
        late_commands: r.late,
        max_step_time_ms: r.max_step_s * 1e3,
        recovered_occurrences: recovered,
        recovery_s: all_recovered.then_some(worst_recovery as f64 * CONTROL_STEP_S),
        max_recovery_jump_pwm: recovery_jump,
        max_pre_fault_jump_pwm: pre_jump,
        angle_error_change_deg: error_change,
        mean_abs_angle_deg: r.theta.iter().map(|t| t.abs()).sum::<f64>() / n as f64,
    }
}

/// The rows as a markdown table.
pub fn markdown_table(rows: &[FaultRow]) -> String {
    let mut out = String::from(
        "| fault | gyro | controller | reported / affected readings | onset to report (steps) \
         | no valid command | invalid commands | late commands | recovered | recovery (s) \
         | largest PWM jump on recovery (before) | gyro angle error change (deg) \
         | mean abs theta (deg) |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        out.push_str(&format!(
            "| {} | {} | {} | {} / {} | {} | {} | {} | {} | {} / {} | {} | {:.2} ({:.2}) | {:.3} \
             | {:.3} |\n",
            r.fault,
            r.gyro.name(),
            r.controller,
            r.reported_readings,
            r.affected_readings,
            r.onset_to_report_steps
                .map_or("not reported".to_owned(), |s| s.to_string()),
            r.steps_without_valid_command,
            r.invalid_commands,
            r.late_commands,
            r.recovered_occurrences,
            r.occurrences,
            r.recovery_s
                .map_or("not recovered".to_owned(), |s| format!("{s:.2}")),
            r.max_recovery_jump_pwm,
            r.max_pre_fault_jump_pwm,
            r.angle_error_change_deg,
            r.mean_abs_angle_deg,
        ));
    }
    out
}

/// The CSV header of [`csv_row`].
pub const CSV_HEADER: &str = "fault,gyro,controller,steps,occurrences,affected_readings,\
reported_readings,reported_outside,reported_occurrences,onset_to_report_steps,\
steps_without_valid_command,invalid_commands,late_commands,max_step_time_ms,\
recovered_occurrences,recovery_s,max_recovery_jump_pwm,max_pre_fault_jump_pwm,\
angle_error_change_deg,mean_abs_angle_deg";

/// One row as CSV (empty fields for `None`).
pub fn csv_row(r: &FaultRow) -> String {
    let opt = |v: Option<String>| v.unwrap_or_default();
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        r.fault,
        r.gyro.name(),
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
        r.late_commands,
        r.max_step_time_ms,
        r.recovered_occurrences,
        opt(r.recovery_s.map(|s| s.to_string())),
        r.max_recovery_jump_pwm,
        r.max_pre_fault_jump_pwm,
        r.angle_error_change_deg,
        r.mean_abs_angle_deg,
    )
}
