//! `tune-pid`: a deterministic search for PID gains that minimise the mean |theta| over a few
//! seeds at one vibration condition, so that comparisons are against a well-tuned PID.
//!
//! The search evaluates a coarse grid of (Kp, Ki, Kd) (log-spaced by default), then refines
//! the best acceptable point by a compass (pattern) search in log space: each round tries every
//! gain multiplied and divided by the step factor, moves to the best improvement, and takes the
//! square root of the factor when nothing improves, until the factor falls below
//! `min_step_factor` or the refinement budget is spent. Candidates of a round are evaluated in
//! parallel; ties go to the earlier candidate, so the result does not depend on the thread
//! count.
//!
//! A gain set is rejected when, for any seed, the PWM is saturated for more than
//! `max_saturated_fraction` of the metric window, or when it is unstable: a non-finite or
//! larger-than-`divergence_angle_deg` angle in the window, a mean |theta| in the window's last
//! quarter more than `growth_ratio` times that of its first quarter, or a mean |theta| not
//! below the PWM-held-at-50 baseline.

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::collect::Condition;
use super::controller::ControllerSpec;
use super::simulate::{SimulateSettings, simulate};
use crate::control::{MetricWindow, PidGains, RunSettings};
use crate::error::{Result, check};
use crate::plant::{NoiseSettings, PWM_NEUTRAL, PlantParams};

/// Most seeds a tuning may average over.
pub const MAX_TUNE_SEEDS: usize = 100;
/// Most points of the coarse grid (`kp_grid` x `ki_grid` x `kd_grid`).
pub const MAX_GRID_POINTS: usize = 10_000;
/// Largest refinement budget.
pub const MAX_REFINE_BUDGET: usize = 10_000;

/// Settings of [`tune_pid`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TuneSettings {
    /// The vibration condition. Default (8 deg, 4.8 Hz), the paper's.
    pub condition: Condition,
    /// Seeds averaged over, at most [`MAX_TUNE_SEEDS`]. Default `[1, 2, 3]`.
    pub seeds: Vec<u64>,
    /// Duration of each run, s, in (5, [`MAX_DURATION_S`](crate::control::MAX_DURATION_S)]
    /// (metrics over (5, 14] s). Default 14.
    pub duration_s: f64,
    /// Noise and sensor errors. Default [`NoiseSettings::ON`].
    pub noise: NoiseSettings,
    /// The plant. Default [`PlantParams::default`].
    pub plant: PlantParams,
    /// Where the objective, the saturation and the stability are judged. Default
    /// [`MetricWindow::default`] = (5, 14] s.
    pub metric_window: MetricWindow,
    /// Coarse grid of Kp, PWM/deg (the three grids together at most [`MAX_GRID_POINTS`]
    /// points). Default `[0.25, 0.5, 1, 2, 4]`.
    pub kp_grid: Vec<f64>,
    /// Coarse grid of Ki, PWM/(deg s). Default `[0.0625, 0.25, 1, 4]`.
    pub ki_grid: Vec<f64>,
    /// Coarse grid of Kd, PWM/(deg/s). Default `[0.045, 0.09, 0.18, 0.36]`.
    pub kd_grid: Vec<f64>,
    /// Most gain sets evaluated by the refinement after the grid, at most
    /// [`MAX_REFINE_BUDGET`]. Default 100.
    pub refine_budget: usize,
    /// First multiplicative step of the refinement (> 1). Default 2 (the default Kp and Kd
    /// grid spacing).
    pub initial_step_factor: f64,
    /// The refinement stops when the step factor falls below this (> 1). Default 1.02.
    pub min_step_factor: f64,
    /// Largest accepted fraction of saturated commands in the metric window, per seed.
    /// Default 0.01.
    pub max_saturated_fraction: f64,
    /// An |angle| above this in the metric window marks the gains unstable, deg. Default 20.
    pub divergence_angle_deg: f64,
    /// Largest accepted ratio of the mean |theta| in the last quarter of the metric window to
    /// that in the first quarter (growth = instability). Default 2.
    pub growth_ratio: f64,
}

impl Default for TuneSettings {
    fn default() -> Self {
        Self {
            condition: Condition::new(8.0, 4.8),
            seeds: vec![1, 2, 3],
            duration_s: 14.0,
            noise: NoiseSettings::ON,
            plant: PlantParams::default(),
            metric_window: MetricWindow::default(),
            kp_grid: vec![0.25, 0.5, 1.0, 2.0, 4.0],
            ki_grid: vec![0.0625, 0.25, 1.0, 4.0],
            kd_grid: vec![0.045, 0.09, 0.18, 0.36],
            refine_budget: 100,
            initial_step_factor: 2.0,
            min_step_factor: 1.02,
            max_saturated_fraction: 0.01,
            divergence_angle_deg: 20.0,
            growth_ratio: 2.0,
        }
    }
}

impl TuneSettings {
    /// Checks: a valid condition and plant, 1 to [`MAX_TUNE_SEEDS`] seeds, a duration longer
    /// than the metric window's start and at most one hour, a window holding a control step, non-empty grids of finite gains >= 0 with at most
    /// [`MAX_GRID_POINTS`] points, a budget of at most [`MAX_REFINE_BUDGET`], step factors > 1 with `initial >= min`,
    /// `max_saturated_fraction` in [0, 1], `divergence_angle_deg` and `growth_ratio` > 0.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming `tune_pid.<field>`.
    pub fn validate(&self) -> Result<()> {
        self.condition.vibration().validate()?;
        self.plant.validate()?;
        check::require(
            !self.seeds.is_empty(),
            "tune_pid.seeds",
            0.0,
            "must list at least one seed",
        )?;
        check::distinct_seeds("tune_pid.seeds", &self.seeds)?;
        check::finite("tune_pid.duration_s", self.duration_s)?;
        check::require(
            self.duration_s > self.metric_window.start_s,
            "tune_pid.duration_s",
            self.duration_s,
            "must be > the metric window's start (default 5 s)",
        )?;
        check::require(
            self.duration_s <= crate::control::MAX_DURATION_S,
            "tune_pid.duration_s",
            self.duration_s,
            "must be <= 3600 s",
        )?;
        self.run(ControllerSpec::default(), 0).run.validate()?;
        check::require(
            self.seeds.len() <= MAX_TUNE_SEEDS,
            "tune_pid.seeds",
            self.seeds.len() as f64,
            "must list at most 100 seeds",
        )?;
        check::require(
            self.refine_budget <= MAX_REFINE_BUDGET,
            "tune_pid.refine_budget",
            self.refine_budget as f64,
            "must be <= 10000",
        )?;
        for (field, grid) in [
            ("tune_pid.kp_grid", &self.kp_grid),
            ("tune_pid.ki_grid", &self.ki_grid),
            ("tune_pid.kd_grid", &self.kd_grid),
        ] {
            check::require(!grid.is_empty(), field, 0.0, "must list at least one value")?;
            for &gain in grid {
                check::non_negative(field, gain)?;
            }
        }
        let grid_points = self
            .kp_grid
            .len()
            .saturating_mul(self.ki_grid.len())
            .saturating_mul(self.kd_grid.len());
        check::require(
            grid_points <= MAX_GRID_POINTS,
            "tune_pid.kp_grid",
            grid_points as f64,
            "kp_grid x ki_grid x kd_grid must have at most 10000 points",
        )?;
        check::finite("tune_pid.min_step_factor", self.min_step_factor)?;
        check::require(
            self.min_step_factor > 1.0,
            "tune_pid.min_step_factor",
            self.min_step_factor,
            "must be > 1",
        )?;
        check::finite("tune_pid.initial_step_factor", self.initial_step_factor)?;
        check::require(
            self.initial_step_factor >= self.min_step_factor,
            "tune_pid.initial_step_factor",
            self.initial_step_factor,
            "must be >= tune_pid.min_step_factor",
        )?;
        check::non_negative(
            "tune_pid.max_saturated_fraction",
            self.max_saturated_fraction,
        )?;
        check::require(
            self.max_saturated_fraction <= 1.0,
            "tune_pid.max_saturated_fraction",
            self.max_saturated_fraction,
            "must be <= 1",
        )?;
        check::positive("tune_pid.divergence_angle_deg", self.divergence_angle_deg)?;
        check::positive("tune_pid.growth_ratio", self.growth_ratio)
    }

    /// The settings of one run of `controller` with `seed`.
    fn run(&self, controller: ControllerSpec, seed: u64) -> SimulateSettings {
        SimulateSettings {
            plant: self.plant,
            condition: self.condition.vibration(),
            noise: self.noise,
            seed,
            controller,
            run: RunSettings {
                duration_s: self.duration_s,
                metric_window: self.metric_window,
                ..RunSettings::default()
            },
        }
    }
}

/// Why a gain set was accepted or rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Verdict {
    /// Acceptable.
    Accepted,
    /// The PWM saturated more than allowed for some seed.
    Saturating,
    /// The angle was non-finite, too large or growing.
    Unstable,
    /// Not better than holding the PWM at 50.
    NotBetterThanBaseline,
}

/// The scores of one gain set (or of the baseline) over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GainEvaluation {
    /// The gains (the baseline's are `None`).
    pub gains: Option<PidGains>,
    /// Mean over the seeds of the mean |theta| over (5, 14] s, deg: the objective.
    pub mean_abs_angle_deg: f64,
    /// The mean |theta| of each seed, deg.
    pub per_seed_mean_abs_angle_deg: Vec<f64>,
    /// Mean over the seeds of the mean |gyro-integrated angle|, deg.
    pub mean_abs_angle_gyro_deg: f64,
    /// Largest saturated fraction over the seeds.
    pub saturated_fraction: f64,
    /// Smallest command in the windows.
    pub pwm_min: f64,
    /// Largest command in the windows.
    pub pwm_max: f64,
    /// Largest |theta| in the windows, deg.
    pub max_abs_angle_deg: f64,
    /// Largest ratio over the seeds of the mean |theta| in the window's last quarter to its
    /// first quarter.
    pub growth_ratio: f64,
    /// The verdict.
    pub verdict: Verdict,
}

impl GainEvaluation {
    /// The objective: the mean |theta| if accepted, +infinity otherwise.
    pub fn objective(&self) -> f64 {
        if self.verdict == Verdict::Accepted {
            self.mean_abs_angle_deg
        } else {
            f64::INFINITY
        }
    }
}

/// What [`tune_pid`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuneOutcome {
    /// The best accepted gains, `None` if no gain set was accepted.
    pub best: Option<GainEvaluation>,
    /// The default PID (0.5, 1.0, 0.18) under the same judgement.
    pub default_pid: GainEvaluation,
    /// The PWM held at 50.
    pub baseline_hold: GainEvaluation,
    /// Gain sets evaluated on the grid.
    pub grid_evaluations: usize,
    /// Gain sets evaluated by the refinement.
    pub refine_evaluations: usize,
    /// Accepted gain sets among all evaluated.
    pub accepted: usize,
}

/// Runs the search of the module doc.
///
/// # Errors
/// From [`TuneSettings::validate`] or a run.
pub fn tune_pid(settings: &TuneSettings) -> Result<TuneOutcome> {
    tune_pid_with_progress(settings, &|| {})
}

/// Most gain sets [`tune_pid`] evaluates: the grid, the refinement budget, and the default PID
/// and the baseline.
pub fn max_evaluations(settings: &TuneSettings) -> usize {
    settings.kp_grid.len() * settings.ki_grid.len() * settings.kd_grid.len()
        + settings.refine_budget
        + 2
}

/// [`tune_pid`], calling `on_evaluation` after each gain set is scored (from worker threads;
/// at most [`max_evaluations`] times).
///
/// # Errors
/// From [`TuneSettings::validate`] or a run.
pub fn tune_pid_with_progress(
    settings: &TuneSettings,
    on_evaluation: &(dyn Fn() + Sync),
) -> Result<TuneOutcome> {
    settings.validate()?;
    let baseline = evaluate(settings, ControllerSpec::hold(PWM_NEUTRAL), None)?;
    on_evaluation();
    let baseline_mean = baseline.mean_abs_angle_deg;
    let default_pid = evaluate_gains(settings, PidGains::default(), baseline_mean)?;
    on_evaluation();

    let mut cache: BTreeMap<[u64; 3], GainEvaluation> = BTreeMap::new();
    let mut grid = Vec::new();
    for &kp in &settings.kp_grid {
        for &ki in &settings.ki_grid {
            for &kd in &settings.kd_grid {
                grid.push(PidGains { kp, ki, kd });
            }
        }
    }
    let grid_evaluations = evaluate_new(settings, &grid, baseline_mean, &mut cache, on_evaluation)?;

    let mut best = grid
        .iter()
        .filter_map(|g| cache.get(&key(g)))
        .filter(|e| e.verdict == Verdict::Accepted)
        .min_by(|a, b| a.objective().total_cmp(&b.objective()))
        .cloned();

    let mut refine_evaluations = 0;
    let mut step = settings.initial_step_factor;
    while let Some(current) = best.clone() {
        let remaining = settings.refine_budget - refine_evaluations;
        if step < settings.min_step_factor || remaining == 0 {
            break;
        }
        let Some(centre) = current.gains else { break };
        let mut candidates: Vec<PidGains> = neighbours(centre, step)
            .into_iter()
            .filter(|g| !cache.contains_key(&key(g)))
            .collect();
        candidates.truncate(remaining);
        refine_evaluations += evaluate_new(
            settings,
            &candidates,
            baseline_mean,
            &mut cache,
            on_evaluation,
        )?;
        let improved = neighbours(centre, step)
            .iter()
            .filter_map(|g| cache.get(&key(g)))
            .filter(|e| e.objective() < current.objective())
            .min_by(|a, b| a.objective().total_cmp(&b.objective()))
            .cloned();
        match improved {
            Some(better) => best = Some(better),
            None => step = step.sqrt(),
        }
    }
    let accepted = cache
        .values()
        .filter(|e| e.verdict == Verdict::Accepted)
        .count();
    Ok(TuneOutcome {
        best,
        default_pid,
        baseline_hold: baseline,
        grid_evaluations,
        refine_evaluations,
        accepted,
    })
}

/// The six compass neighbours of `centre`: each gain times and divided by `step`.
fn neighbours(centre: PidGains, step: f64) -> Vec<PidGains> {
    let mut out = Vec::with_capacity(6);
    for axis in 0..3 {
        for factor in [step, 1.0 / step] {
            let mut g = centre;
            match axis {
                0 => g.kp *= factor,
                1 => g.ki *= factor,
                _ => g.kd *= factor,
            }
            out.push(g);
        }
    }
    out
}

fn key(gains: &PidGains) -> [u64; 3] {
    [gains.kp.to_bits(), gains.ki.to_bits(), gains.kd.to_bits()]
}

/// Evaluates the gain sets of `candidates` not yet in `cache` (in parallel) and stores them;
/// returns how many were evaluated.
fn evaluate_new(
    settings: &TuneSettings,
    candidates: &[PidGains],
    baseline_mean: f64,
    cache: &mut BTreeMap<[u64; 3], GainEvaluation>,
    on_evaluation: &(dyn Fn() + Sync),
) -> Result<usize> {
    let mut fresh: Vec<PidGains> = Vec::with_capacity(candidates.len());
    for g in candidates {
        if !cache.contains_key(&key(g)) && !fresh.iter().any(|f| key(f) == key(g)) {
            fresh.push(*g);
        }
    }
    let evaluations = fresh
        .par_iter()
        .map(|&g| {
            let e = evaluate_gains(settings, g, baseline_mean);
            on_evaluation();
            e
        })
        .collect::<Result<Vec<_>>>()?;
    let count = evaluations.len();
    for (g, e) in fresh.iter().zip(evaluations) {
        cache.insert(key(g), e);
    }
    Ok(count)
}

/// Scores and judges one gain set as [`tune_pid`] does (against the PWM-held-at-50 baseline,
/// which is evaluated first).
///
/// # Errors
/// From [`TuneSettings::validate`], [`PidGains`] validation or a run.
pub fn evaluate_pid(settings: &TuneSettings, gains: PidGains) -> Result<GainEvaluation> {
    settings.validate()?;
    let baseline = evaluate(settings, ControllerSpec::hold(PWM_NEUTRAL), None)?;
    evaluate_gains(settings, gains, baseline.mean_abs_angle_deg)
}

fn evaluate_gains(
    settings: &TuneSettings,
    gains: PidGains,
    baseline_mean: f64,
) -> Result<GainEvaluation> {
    evaluate(settings, ControllerSpec::pid(gains), Some(baseline_mean))
}

/// Scores `controller` over the seeds; `baseline_mean` (if given) is the mean |theta| the
/// gains must beat.
fn evaluate(
    settings: &TuneSettings,
    controller: ControllerSpec,
    baseline_mean: Option<f64>,
) -> Result<GainEvaluation> {
    let runs = settings
        .seeds
        .par_iter()
        .map(|&seed| simulate(&settings.run(controller, seed)))
        .collect::<Result<Vec<_>>>()?;
    let n = runs.len() as f64;
    let mut per_seed = Vec::with_capacity(runs.len());
    let (mut gyro_sum, mut saturated, mut max_abs, mut growth) = (0.0, 0.0_f64, 0.0_f64, 0.0_f64);
    let (mut pwm_min, mut pwm_max) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut finite = true;
    let window = settings.metric_window;
    for result in &runs {
        let m = &result.run.metrics;
        let mean = m.mean_abs_angle_deg.unwrap_or(f64::NAN);
        finite &= mean.is_finite();
        per_seed.push(mean);
        gyro_sum += m.mean_abs_angle_gyro_deg;
        saturated = saturated.max(m.saturated_fraction);
        pwm_min = pwm_min.min(m.pwm_min);
        pwm_max = pwm_max.max(m.pwm_max);
        let in_window: Vec<f64> = result
            .run
            .trajectory
            .iter()
            .filter(|r| r.t_s > window.start_s + 1e-9 && r.t_s <= window.end_s + 1e-9)
            .map(|r| r.theta_deg.unwrap_or(f64::NAN).abs())
            .collect();
        let run_max = m.max_abs_angle_deg.unwrap_or(f64::NAN);
        finite &= run_max.is_finite() && in_window.iter().all(|a| a.is_finite());
        max_abs = max_abs.max(run_max);
        let quarter = (in_window.len() / 4).max(1);
        let mean_of = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len().max(1) as f64;
        let first = mean_of(&in_window[..quarter.min(in_window.len())]);
        let last = mean_of(&in_window[in_window.len().saturating_sub(quarter)..]);
        growth = growth.max(if first > 0.0 { last / first } else { 1.0 });
    }
    let mean = per_seed.iter().sum::<f64>() / n;
    let verdict =
        if !finite || max_abs > settings.divergence_angle_deg || growth > settings.growth_ratio {
            Verdict::Unstable
        } else if saturated > settings.max_saturated_fraction {
            Verdict::Saturating
        } else if baseline_mean.is_some_and(|b| mean >= b) {
            Verdict::NotBetterThanBaseline
        } else {
            Verdict::Accepted
        };
    Ok(GainEvaluation {
        gains: baseline_mean.map(|_| controller.gains),
        mean_abs_angle_deg: mean,
        per_seed_mean_abs_angle_deg: per_seed,
        mean_abs_angle_gyro_deg: gyro_sum / n,
        saturated_fraction: saturated,
        pwm_min,
        pwm_max,
        max_abs_angle_deg: max_abs,
        growth_ratio: growth,
        verdict,
    })
}
