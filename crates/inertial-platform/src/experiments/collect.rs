//! Data collection: a controller plus an optional excitation over a list of vibration
//! conditions and seeds, one record per control step.
//!
//! Runs are independent and may run in parallel (rayon); the result is ordered by condition,
//! then seed, and does not depend on the thread count.
//!
//! ```
//! use inertial_platform::experiments::collect::{CollectSettings, Condition, collect};
//!
//! let settings = CollectSettings {
//!     conditions: vec![Condition::new(6.0, 4.8)],
//!     seeds: vec![1, 2],
//!     duration_s: 3.0,
//!     ..CollectSettings::default()
//! };
//! let dataset = collect(&settings, &|| {})?;
//! assert_eq!(dataset.runs.len(), 2);
//! assert_eq!(dataset.runs[0].trajectory.len(), 150);
//! # Ok::<(), inertial_platform::Error>(())
//! ```

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::controller::{ControllerKind, ControllerSpec};
use super::excitation::{ExcitationSettings, Excited};
use super::simulate::metric_window_for;
use crate::control::{
    Controller, MetricWindow, PidGains, RunMetrics, RunSettings, StepRecord, run_closed_loop,
};
use crate::error::{Result, check};
use crate::plant::{NoiseSettings, PlantParams, Simulator, VibrationCondition};

/// The random stream of the PID gain jitter (stream 0 is the simulator's, 1 the excitation's).
pub const GAIN_JITTER_STREAM: u64 = 2;

/// Most control steps (CSV rows) a dataset may hold: runs x steps per run. Five million rows
/// are about 0.5 GB of CSV and of records in memory.
pub const MAX_DATASET_STEPS: usize = 5_000_000;

/// A vibration condition of the dataset; the phase is drawn from each run's seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Condition {
    /// Amplitude, deg.
    pub amplitude_deg: f64,
    /// Frequency, Hz.
    pub frequency_hz: f64,
}

impl Condition {
    /// `(amplitude_deg, frequency_hz)`.
    pub fn new(amplitude_deg: f64, frequency_hz: f64) -> Self {
        Self {
            amplitude_deg,
            frequency_hz,
        }
    }

    /// The simulator's condition (phase drawn from the seed).
    pub fn vibration(&self) -> VibrationCondition {
        VibrationCondition::new(self.amplitude_deg, self.frequency_hz)
    }

    /// The default dataset: the paper's condition (8, 4.8) first, then the grid
    /// A in {4, 6, 8, 10} deg x f in {2.4, 3.2, 4.8, 6.4} Hz in row order without repeating
    /// (8, 4.8): 16 conditions.
    pub fn default_dataset() -> Vec<Self> {
        let paper = Self::new(8.0, 4.8);
        let mut conditions = vec![paper];
        for amplitude in [4.0, 6.0, 8.0, 10.0] {
            for frequency in [2.4, 3.2, 4.8, 6.4] {
                let c = Self::new(amplitude, frequency);
                if c != paper {
                    conditions.push(c);
                }
            }
        }
        conditions
    }
}

/// Settings of [`collect`]: everything needed to regenerate a dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CollectSettings {
    /// The vibration conditions. Default [`Condition::default_dataset`] (16 conditions).
    pub conditions: Vec<Condition>,
    /// The seeds, one run per condition and seed. Default `[1, 2, 3, 4]`.
    pub seeds: Vec<u64>,
    /// Duration of each run, s. Default 14.
    pub duration_s: f64,
    /// The controller. Default the PID with the default gains.
    pub controller: ControllerSpec,
    /// Relative PID gain jitter: each gain of a run is multiplied by `1 + gain_jitter * x`
    /// with `x` uniform in [-1, 1) drawn from the run's seed (in the order kp, ki, kd), in
    /// [0, 1); 0 = no jitter, ignored for other controllers. Default 0.2.
    pub gain_jitter: f64,
    /// The PWM excitation added to the controller's output. Default
    /// [`ExcitationSettings::default`] (steps of up to +-2 PWM, noise of sd 1 PWM, from 2 s).
    pub excitation: ExcitationSettings,
    /// Noise and sensor errors. Default [`NoiseSettings::ON`].
    pub noise: NoiseSettings,
    /// The plant. Default [`PlantParams::default`].
    pub plant: PlantParams,
}

impl Default for CollectSettings {
    fn default() -> Self {
        Self {
            conditions: Condition::default_dataset(),
            seeds: vec![1, 2, 3, 4],
            duration_s: 14.0,
            controller: ControllerSpec::default(),
            gain_jitter: 0.2,
            excitation: ExcitationSettings::default(),
            noise: NoiseSettings::ON,
            plant: PlantParams::default(),
        }
    }
}

impl CollectSettings {
    /// Checks: at least one condition and one seed, every condition valid, a valid duration
    /// (at least one control step, at most one hour), at most [`MAX_DATASET_STEPS`] rows in
    /// all, `gain_jitter` in [0, 1), valid controller, excitation and
    /// plant.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`](crate::Error::InvalidParameter) naming the field.
    pub fn validate(&self) -> Result<()> {
        check::require(
            !self.conditions.is_empty(),
            "collect.conditions",
            0.0,
            "must list at least one condition",
        )?;
        check::require(
            !self.seeds.is_empty(),
            "collect.seeds",
            0.0,
            "must list at least one seed",
        )?;
        for condition in &self.conditions {
            condition.vibration().validate()?;
        }
        self.run_settings().validate()?;
        let total_steps = self.run_count().saturating_mul(self.run_settings().steps());
        check::require(
            total_steps <= MAX_DATASET_STEPS,
            "collect.rows",
            total_steps as f64,
            "conditions x seeds x steps per run must be at most 5000000 rows",
        )?;
        check::non_negative("collect.gain_jitter", self.gain_jitter)?;
        check::below("collect.gain_jitter", self.gain_jitter, 1.0, "must be < 1")?;
        self.controller.validate()?;
        self.excitation.validate()?;
        self.plant.validate()
    }

    /// The closed-loop settings of every run: the duration, the
    /// [`CollectSettings::metric_window`], the trajectory recorded.
    pub fn run_settings(&self) -> RunSettings {
        RunSettings {
            duration_s: self.duration_s,
            metric_window: self.metric_window(),
            record_trajectory: true,
            ..RunSettings::default()
        }
    }

    /// The metric window of each run: [`metric_window_for`] the duration.
    pub fn metric_window(&self) -> MetricWindow {
        metric_window_for(self.duration_s)
    }

    /// Number of runs: conditions x seeds.
    pub fn run_count(&self) -> usize {
        self.conditions.len().saturating_mul(self.seeds.len())
    }

    /// The PID gains of the run with `seed` (the jitter applied).
    pub fn run_gains(&self, seed: u64) -> PidGains {
        jittered_gains(self.controller.gains, self.gain_jitter, seed)
    }
}

/// `gains` with each gain multiplied by `1 + jitter * x`, `x` uniform in [-1, 1) drawn in the
/// order kp, ki, kd from `seed` (stream [`GAIN_JITTER_STREAM`]). No draws for `jitter == 0`.
pub fn jittered_gains(gains: PidGains, jitter: f64, seed: u64) -> PidGains {
    if jitter == 0.0 {
        return gains;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(GAIN_JITTER_STREAM);
    let mut factor = || 1.0 + jitter * rng.random_range(-1.0..1.0);
    PidGains {
        kp: gains.kp * factor(),
        ki: gains.ki * factor(),
        kd: gains.kd * factor(),
    }
}

/// One run of a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectedRun {
    /// The condition.
    pub condition: Condition,
    /// The seed.
    pub seed: u64,
    /// The drawn phase of the base vibration, rad.
    pub phase_rad: f64,
    /// The PID gains used (after jitter); `None` for other controllers.
    pub gains: Option<PidGains>,
    /// Scores of the run.
    pub metrics: RunMetrics,
    /// One record per control step.
    pub trajectory: Vec<StepRecord>,
}

/// A collected dataset: the settings and the runs, ordered by condition, then seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// The settings that produced it.
    pub settings: CollectSettings,
    /// The runs.
    pub runs: Vec<CollectedRun>,
}

/// Runs every (condition, seed) pair of `settings` in parallel; `on_run_done` is called after
/// each run (from the worker threads, e.g. to advance a progress bar).
///
/// # Errors
/// From [`CollectSettings::validate`] or a run.
pub fn collect(settings: &CollectSettings, on_run_done: &(dyn Fn() + Sync)) -> Result<Dataset> {
    settings.validate()?;
    let jobs: Vec<(Condition, u64)> = settings
        .conditions
        .iter()
        .flat_map(|&c| settings.seeds.iter().map(move |&s| (c, s)))
        .collect();
    let runs = jobs
        .into_par_iter()
        .map(|(condition, seed)| {
            let run = collect_run(settings, condition, seed);
            on_run_done();
            run
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Dataset {
        settings: settings.clone(),
        runs,
    })
}

/// One run of [`collect`].
fn collect_run(
    settings: &CollectSettings,
    condition: Condition,
    seed: u64,
) -> Result<CollectedRun> {
    let mut plant = Simulator::new(settings.plant, condition.vibration(), settings.noise, seed)?;
    let mut spec = settings.controller;
    let gains = (spec.kind == ControllerKind::Pid).then(|| settings.run_gains(seed));
    if let Some(gains) = gains {
        spec.gains = gains;
    }
    let inner: Box<dyn Controller + Send> = spec.build()?;
    let output = if settings.excitation.is_off() {
        let mut controller = inner;
        run_closed_loop(&mut plant, &mut controller, &settings.run_settings())?
    } else {
        let mut controller = Excited::new(inner, settings.excitation, seed)?;
        run_closed_loop(&mut plant, &mut controller, &settings.run_settings())?
    };
    Ok(CollectedRun {
        condition,
        seed,
        phase_rad: plant.base_motion().phase_rad(),
        gains,
        metrics: output.metrics,
        trajectory: output.trajectory,
    })
}
