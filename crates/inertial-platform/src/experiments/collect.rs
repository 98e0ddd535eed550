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
    /// Give each condition its own random draws: every run's draws (plant, excitation, gain
    /// jitter) come from [`CollectSettings::run_seed`], a hash of the seed and the condition's
    /// amplitude and frequency, so runs sharing a seed at different conditions share no gyro
    /// noise, sensor errors, phase, jitter or excitation. `false` uses the seed itself for every
    /// condition (then a run equals `simulate --seed SEED` with the same controller). Default
    /// `true`.
    pub decorrelate_conditions: bool,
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
            decorrelate_conditions: true,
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
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming the field.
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
        check::distinct_seeds("collect.seeds", &self.seeds)?;
        for condition in &self.conditions {
            condition.vibration().validate()?;
        }
        self.run_settings().validate()?;
        let total_steps = self.run_count().saturating_mul(self.run_settings().steps());
        check::require_over(
            total_steps <= MAX_DATASET_STEPS,
            "collect.rows",
            total_steps as f64,
            "conditions x seeds x steps per run must be at most 5000000 rows",
            &["condition", "collect.seeds", "collect.duration_s"],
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

    /// The seed of every random draw of the run at `condition` with `seed`: `seed` itself
    /// unless [`CollectSettings::decorrelate_conditions`], else
    /// `splitmix(splitmix(splitmix(seed) ^ amplitude bits) ^ frequency bits)` (SplitMix64's
    /// finaliser), which depends on the condition's value, not its place in the list.
    pub fn run_seed(&self, condition: Condition, seed: u64) -> u64 {
        if !self.decorrelate_conditions {
            return seed;
        }
        let a = splitmix64(splitmix64(seed) ^ condition.amplitude_deg.to_bits());
        splitmix64(a ^ condition.frequency_hz.to_bits())
    }

    /// The PID gains of a run whose draws come from `run_seed` (the jitter applied).
    pub fn run_gains(&self, run_seed: u64) -> PidGains {
        jittered_gains(self.controller.gains, self.gain_jitter, run_seed)
    }
}

/// SplitMix64's output function: a bijective 64-bit mix.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// What a controller factory of [`collect_with`] is told about the run to build for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunContext {
    /// Index of the condition in [`CollectSettings::conditions`].
    pub condition_index: usize,
    /// The condition.
    pub condition: Condition,
    /// The seed from [`CollectSettings::seeds`].
    pub seed: u64,
    /// The seed of the run's draws, [`CollectSettings::run_seed`].
    pub run_seed: u64,
}

/// A boxed controller as [`collect_with`] runs it.
pub type BoxedController = Box<dyn Controller + Send>;

/// The factory [`collect`] uses: [`CollectSettings::controller`], with the gain jitter of the
/// run for the PID.
///
/// # Errors
/// From [`ControllerSpec::build`].
pub fn spec_controller(settings: &CollectSettings, run: &RunContext) -> Result<BoxedController> {
    let mut spec = settings.controller;
    if spec.kind == ControllerKind::Pid {
        spec.gains = settings.run_gains(run.run_seed);
    }
    spec.build()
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
    /// The seed of the run's draws ([`CollectSettings::run_seed`]).
    pub run_seed: u64,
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
    /// The name of the controller that ran ([`Controller::name`]); with [`collect_with`] and
    /// a custom factory it is not the one [`CollectSettings::controller`] describes.
    pub controller: String,
    /// The runs.
    pub runs: Vec<CollectedRun>,
}

/// Runs every (condition, seed) pair of `settings` in parallel with the controller of
/// [`CollectSettings::controller`] ([`spec_controller`]); `on_run_done` is called after each
/// run (from the worker threads, e.g. to advance a progress bar).
///
/// # Errors
/// From [`CollectSettings::validate`] or a run.
pub fn collect(settings: &CollectSettings, on_run_done: &(dyn Fn() + Sync)) -> Result<Dataset> {
    collect_runs(
        settings,
        &|run| spec_controller(settings, run),
        true,
        on_run_done,
    )
}

/// [`collect`] with any [`Controller`]: `make_controller` builds a fresh controller for each
/// run (it may depend on the run, e.g. on its seed). [`CollectSettings::controller`] and
/// `gain_jitter` are then only used if the factory uses them (as [`spec_controller`] does);
/// the dataset records the controller's name and `gains` is `None` for its runs.
/// Regenerating such a dataset needs the same factory.
///
/// ```
/// use inertial_platform::control::Hold;
/// use inertial_platform::experiments::collect::{CollectSettings, Condition, collect_with};
///
/// let settings = CollectSettings {
///     conditions: vec![Condition::new(6.0, 4.8)],
///     seeds: vec![1],
///     duration_s: 1.0,
///     ..CollectSettings::default()
/// };
/// let dataset = collect_with(&settings, &|_run| Ok(Box::new(Hold::new(52.0)?)), &|| {})?;
/// assert_eq!(dataset.controller, "hold");
/// # Ok::<(), inertial_platform::Error>(())
/// ```
///
/// # Errors
/// From [`CollectSettings::validate`], the factory or a run.
pub fn collect_with<F>(
    settings: &CollectSettings,
    make_controller: &F,
    on_run_done: &(dyn Fn() + Sync),
) -> Result<Dataset>
where
    F: Fn(&RunContext) -> Result<BoxedController> + Sync,
{
    collect_runs(settings, make_controller, false, on_run_done)
}

/// [`collect_with`]; `spec_gains` records the jittered PID gains of each run (the factory is
/// [`spec_controller`]).
fn collect_runs<F>(
    settings: &CollectSettings,
    make_controller: &F,
    spec_gains: bool,
    on_run_done: &(dyn Fn() + Sync),
) -> Result<Dataset>
where
    F: Fn(&RunContext) -> Result<BoxedController> + Sync,
{
    settings.validate()?;
    let jobs: Vec<RunContext> = settings
        .conditions
        .iter()
        .enumerate()
        .flat_map(|(condition_index, &condition)| {
            settings.seeds.iter().map(move |&seed| RunContext {
                condition_index,
                condition,
                seed,
                run_seed: settings.run_seed(condition, seed),
            })
        })
        .collect();
    let runs = jobs
        .into_par_iter()
        .map(|job| {
            let run = collect_run(settings, &job, make_controller(&job)?, spec_gains);
            on_run_done();
            run
        })
        .collect::<Result<Vec<_>>>()?;
    let controller = runs
        .first()
        .map(|(name, _)| name.clone())
        .unwrap_or_default();
    Ok(Dataset {
        settings: settings.clone(),
        controller,
        runs: runs.into_iter().map(|(_, run)| run).collect(),
    })
}

/// One run of [`collect_with`]; returns the controller's name and the run.
fn collect_run(
    settings: &CollectSettings,
    job: &RunContext,
    inner: BoxedController,
    spec_gains: bool,
) -> Result<(String, CollectedRun)> {
    let seed = job.run_seed;
    let mut plant = Simulator::new(
        settings.plant,
        job.condition.vibration(),
        settings.noise,
        seed,
    )?;
    let name = inner.name().to_owned();
    let gains = (spec_gains && settings.controller.kind == ControllerKind::Pid)
        .then(|| settings.run_gains(seed));
    let output = if settings.excitation.is_off() {
        let mut controller = inner;
        run_closed_loop(&mut plant, &mut controller, &settings.run_settings())?
    } else {
        let mut controller = Excited::new(inner, settings.excitation, seed)?;
        run_closed_loop(&mut plant, &mut controller, &settings.run_settings())?
    };
    Ok((
        name,
        CollectedRun {
            condition: job.condition,
            seed: job.seed,
            run_seed: seed,
            phase_rad: plant.base_motion().phase_rad(),
            gains,
            metrics: output.metrics,
            trajectory: output.trajectory,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn too_many_rows_names_the_settings_that_make_them() {
        let settings = CollectSettings {
            duration_s: 3000.0,
            ..CollectSettings::default()
        };
        let Err(crate::Error::InvalidSetting(e)) = settings.validate() else {
            panic!("16 conditions x 4 seeds x 150000 steps must be refused");
        };
        assert_eq!(e.field(), "collect.rows");
        assert_eq!(
            e.involved_fields(),
            ["condition", "collect.seeds", "collect.duration_s"]
        );
    }
}
