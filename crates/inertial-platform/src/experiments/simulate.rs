//! One closed-loop experiment: a controller against the simulator at one vibration condition
//! and seed.
//!
//! ```
//! use inertial_platform::experiments::simulate::{SimulateSettings, simulate};
//!
//! let mut settings = SimulateSettings::default(); // PID at (8 deg, 4.8 Hz), seed 1
//! settings.run.duration_s = 6.0;
//! let result = simulate(&settings)?;
//! assert_eq!(result.controller, "pid");
//! assert!(result.run.metrics.mean_abs_angle_deg.unwrap() < 3.0);
//! # Ok::<(), inertial_platform::Error>(())
//! ```

use super::controller::ControllerSpec;
use crate::control::{MetricWindow, RunOutput, RunSettings, run_closed_loop};
use crate::error::Result;
use crate::plant::{
    FaultSchedule, FaultyGyros, NoiseSettings, PlantParams, PlantSchedule, ScheduledSimulator,
    Simulator, VibrationCondition,
};

/// The metric window for a run of `duration_s`: the standard (5, 14] s clipped to the run, or
/// the run's second half for runs not longer than 5 s.
pub fn metric_window_for(duration_s: f64) -> MetricWindow {
    let standard = MetricWindow::default();
    if duration_s > standard.start_s {
        MetricWindow {
            start_s: standard.start_s,
            end_s: duration_s.min(standard.end_s),
        }
    } else {
        MetricWindow {
            start_s: 0.5 * duration_s,
            end_s: duration_s,
        }
    }
}

/// Settings of [`simulate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulateSettings {
    /// The plant. Default [`PlantParams::default`].
    pub plant: PlantParams,
    /// The base vibration. Default (8 deg, 4.8 Hz), phase drawn from the seed.
    pub condition: VibrationCondition,
    /// Noise and sensor errors. Default [`NoiseSettings::ON`].
    pub noise: NoiseSettings,
    /// Seed of the run's random draws. Default 1.
    pub seed: u64,
    /// The controller. Default [`ControllerSpec::default`] (PID, default gains).
    pub controller: ControllerSpec,
    /// Duration, metric window and recording. Default [`RunSettings::default`] (14 s, metrics
    /// over (5, 14] s).
    pub run: RunSettings,
}

impl Default for SimulateSettings {
    fn default() -> Self {
        Self {
            plant: PlantParams::default(),
            condition: VibrationCondition::default(),
            noise: NoiseSettings::ON,
            seed: 1,
            controller: ControllerSpec::default(),
            run: RunSettings::default(),
        }
    }
}

impl SimulateSettings {
    /// Checks every part.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming the first invalid field.
    pub fn validate(&self) -> Result<()> {
        self.plant.validate()?;
        self.condition.validate()?;
        self.controller.validate()?;
        self.run.validate()
    }
}

/// The result of [`simulate`].
#[derive(Debug, Clone, PartialEq)]
pub struct SimulateResult {
    /// The controller's name, e.g. `pid`.
    pub controller: String,
    /// The condition with the phase that was used (drawn or given), rad.
    pub condition: VibrationCondition,
    /// The seed.
    pub seed: u64,
    /// Trajectory and metrics.
    pub run: RunOutput,
}

/// Runs one closed-loop experiment.
///
/// # Errors
/// From [`SimulateSettings::validate`] and the closed loop.
pub fn simulate(settings: &SimulateSettings) -> Result<SimulateResult> {
    settings.validate()?;
    let mut controller = settings.controller.build()?;
    simulate_with(settings, &mut controller)
}

/// [`simulate`] with any controller (`settings.controller` is not used).
///
/// # Errors
/// From [`SimulateSettings::validate`] or the run.
pub fn simulate_with(
    settings: &SimulateSettings,
    controller: &mut dyn crate::control::Controller,
) -> Result<SimulateResult> {
    settings.validate()?;
    let mut plant = Simulator::new(
        settings.plant,
        settings.condition,
        settings.noise,
        settings.seed,
    )?;
    let run = run_closed_loop(&mut plant, controller, &settings.run)?;
    Ok(SimulateResult {
        controller: controller.name().to_owned(),
        condition: settings
            .condition
            .with_phase(plant.base_motion().phase_rad()),
        seed: settings.seed,
        run,
    })
}

/// [`simulate_with`] on a plant whose parameters follow `schedule` (e.g. friction +50 % at
/// half the run); an empty schedule gives the same run as [`simulate_with`].
///
/// # Errors
/// From [`SimulateSettings::validate`], [`PlantSchedule::validate`] or the run.
pub fn simulate_with_schedule(
    settings: &SimulateSettings,
    schedule: &PlantSchedule,
    controller: &mut dyn crate::control::Controller,
) -> Result<SimulateResult> {
    let mut plant = scheduled_plant(settings, schedule)?;
    let run = run_closed_loop(&mut plant, controller, &settings.run)?;
    Ok(result(settings, controller, plant.simulator(), run))
}

/// The validated settings' simulator, its parameters following `schedule`.
fn scheduled_plant(
    settings: &SimulateSettings,
    schedule: &PlantSchedule,
) -> Result<ScheduledSimulator> {
    settings.validate()?;
    let sim = Simulator::new(
        settings.plant,
        settings.condition,
        settings.noise,
        settings.seed,
    )?;
    ScheduledSimulator::new(sim, schedule.clone())
}

/// The result of `run` on `sim` (the condition with the phase the simulator drew).
fn result(
    settings: &SimulateSettings,
    controller: &dyn crate::control::Controller,
    sim: &Simulator,
    run: RunOutput,
) -> SimulateResult {
    SimulateResult {
        controller: controller.name().to_owned(),
        condition: settings.condition.with_phase(sim.base_motion().phase_rad()),
        seed: settings.seed,
        run,
    }
}

/// [`simulate_with_schedule`] with sensor faults on the gyros (`faults`, e.g. the config
/// file's `[[faults]]` tables, applied together: they may overlap, on either gyro): the
/// readings change, never the platform. An empty `faults` gives the same run as
/// [`simulate_with_schedule`].
///
/// # Errors
/// From [`SimulateSettings::validate`], [`PlantSchedule::validate`],
/// [`FaultSchedule::validate`] or the run.
pub fn simulate_with_faults(
    settings: &SimulateSettings,
    schedule: &PlantSchedule,
    faults: &FaultSchedule,
    controller: &mut dyn crate::control::Controller,
) -> Result<SimulateResult> {
    if faults.is_empty() {
        return simulate_with_schedule(settings, schedule, controller);
    }
    let mut plant = FaultyGyros::new(scheduled_plant(settings, schedule)?, faults.clone())?;
    let run = run_closed_loop(&mut plant, controller, &settings.run)?;
    Ok(result(settings, controller, plant.inner().simulator(), run))
}
