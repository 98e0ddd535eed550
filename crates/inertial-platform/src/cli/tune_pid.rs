//! `tune-pid`: the PID gain search.

use std::io::Write;

use clap::Args;
use serde::Deserialize;

use super::args::Switch;
use super::config::ConfigFile;
use super::{CliError, Failure, metric_window_of, noise_of, progress_bar};
use crate::control::PidGains;
use crate::experiments::tune_pid::max_evaluations;
use crate::experiments::{
    Condition, GainEvaluation, TuneOutcome, TuneSettings, Verdict, tune_pid_with_progress,
};

/// The settings of `tune-pid` from the command line over the config file.
pub fn tune_settings(args: &TuneArgs, config: &ConfigFile) -> Result<TuneSettings, CliError> {
    let file = &config.tune_pid;
    let defaults = TuneSettings::default();
    let settings = TuneSettings {
        condition: Condition::new(
            args.amplitude
                .or(file.amplitude)
                .unwrap_or(defaults.condition.amplitude_deg),
            args.frequency
                .or(file.frequency)
                .unwrap_or(defaults.condition.frequency_hz),
        ),
        seeds: args
            .seeds
            .clone()
            .or_else(|| file.seeds.clone())
            .unwrap_or(defaults.seeds.clone()),
        duration_s: args
            .duration
            .or(file.duration)
            .unwrap_or(defaults.duration_s),
        noise: noise_of(
            args.noise.or(file.noise),
            args.white_noise.or(file.white_noise),
            args.sensor_errors.or(file.sensor_errors),
        ),
        plant: config.plant,
        kp_grid: args
            .kp_grid
            .clone()
            .or_else(|| file.kp_grid.clone())
            .unwrap_or(defaults.kp_grid.clone()),
        ki_grid: args
            .ki_grid
            .clone()
            .or_else(|| file.ki_grid.clone())
            .unwrap_or(defaults.ki_grid.clone()),
        kd_grid: args
            .kd_grid
            .clone()
            .or_else(|| file.kd_grid.clone())
            .unwrap_or(defaults.kd_grid.clone()),
        refine_budget: args
            .budget
            .or(file.budget)
            .unwrap_or(defaults.refine_budget),
        max_saturated_fraction: args
            .max_saturation
            .or(file.max_saturation)
            .unwrap_or(defaults.max_saturated_fraction),
        initial_step_factor: args
            .initial_step
            .or(file.initial_step)
            .unwrap_or(defaults.initial_step_factor),
        min_step_factor: args
            .min_step
            .or(file.min_step)
            .unwrap_or(defaults.min_step_factor),
        divergence_angle_deg: args
            .divergence_angle
            .or(file.divergence_angle)
            .unwrap_or(defaults.divergence_angle_deg),
        growth_ratio: args
            .growth_ratio
            .or(file.growth_ratio)
            .unwrap_or(defaults.growth_ratio),
        metric_window: metric_window_of(
            args.metric_start.or(file.metric_start),
            args.metric_end.or(file.metric_end),
            defaults.metric_window,
        ),
    };
    settings.plant.validate().map_err(CliError::from_plant)?;
    settings
        .validate()
        .map_err(|e| CliError::from_settings("tune-pid", e))?;
    Ok(settings)
}

pub(crate) fn run(args: TuneArgs, config: ConfigFile, out: &mut dyn Write) -> Result<(), Failure> {
    let settings = tune_settings(&args, &config)?;
    let json = args.json || config.tune_pid.json;
    super::note!(
        "tune-pid: {} grid points + up to {} refinement evaluations, {} seeds each",
        settings.kp_grid.len() * settings.ki_grid.len() * settings.kd_grid.len(),
        settings.refine_budget,
        settings.seeds.len()
    );
    let bar = progress_bar(max_evaluations(&settings), "gain sets");
    let outcome = tune_pid_with_progress(&settings, &|| bar.inc(1)).map_err(CliError::Run)?;
    bar.finish_and_clear();
    if json {
        let line = serde_json::json!({
            "amplitude_deg": settings.condition.amplitude_deg,
            "frequency_hz": settings.condition.frequency_hz,
            "seeds": settings.seeds,
            "outcome": outcome,
        });
        writeln!(out, "{line}")?;
    } else {
        write_tune_table(out, &settings, &outcome)?;
    }
    Ok(())
}

fn write_tune_table(
    out: &mut dyn Write,
    settings: &TuneSettings,
    outcome: &TuneOutcome,
) -> std::io::Result<()> {
    writeln!(
        out,
        "tune-pid at A = {} deg, f = {} Hz, seeds {:?} (mean |theta| over ({}, {}] s)",
        settings.condition.amplitude_deg,
        settings.condition.frequency_hz,
        settings.seeds,
        settings.metric_window.start_s,
        settings.metric_window.end_s
    )?;
    writeln!(
        out,
        "evaluated {} grid + {} refinement gain sets, {} accepted",
        outcome.grid_evaluations, outcome.refine_evaluations, outcome.accepted
    )?;
    writeln!(
        out,
        "{:<16} {:>8} {:>8} {:>8} {:>12} {:>12} {:>8} {:>14}  verdict",
        "", "kp", "ki", "kd", "mean|theta|", "mean|gyro|", "sat", "PWM range"
    )?;
    let row = |out: &mut dyn Write, name: &str, e: &GainEvaluation, verdict: &str| {
        let g = |f: fn(&PidGains) -> f64| {
            e.gains
                .as_ref()
                .map_or("-".to_owned(), |g| format!("{:.4}", f(g)))
        };
        writeln!(
            out,
            "{:<16} {:>8} {:>8} {:>8} {:>12.4} {:>12.4} {:>8.4} {:>14}  {}",
            name,
            g(|g| g.kp),
            g(|g| g.ki),
            g(|g| g.kd),
            e.mean_abs_angle_deg,
            e.mean_abs_angle_gyro_deg,
            e.saturated_fraction,
            format!("[{:.1}, {:.1}]", e.pwm_min, e.pwm_max),
            verdict
        )
    };
    match &outcome.best {
        Some(best) => row(out, "best", best, verdict_name(best.verdict))?,
        None => writeln!(out, "best             no gain set was accepted")?,
    }
    let default = &outcome.default_pid;
    row(out, "default PID", default, verdict_name(default.verdict))?;
    row(out, "PWM held at 50", &outcome.baseline_hold, "baseline")?;
    Ok(())
}

fn verdict_name(verdict: Verdict) -> &'static str {
    match verdict {
        Verdict::Accepted => "accepted",
        Verdict::Saturating => "saturating",
        Verdict::Unstable => "unstable",
        Verdict::NotBetterThanBaseline => "not better than PWM 50",
    }
}

/// Options of `tune-pid` (and the `[tune-pid]` config section).
#[derive(Debug, Clone, Default, Args, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct TuneArgs {
    /// Vibration amplitude, deg, in [0, 90] [default: 8].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub amplitude: Option<f64>,
    /// Vibration frequency, Hz, in [0, 50] [default: 4.8].
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    pub frequency: Option<f64>,
    /// Seeds averaged over, comma-separated, each at most once, at most 100 [default: 1,2,3].
    #[arg(long, value_name = "S,...", value_delimiter = ',')]
    pub seeds: Option<Vec<u64>>,
    /// Duration of each run, s, in (5, 3600] [default: 14].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Gyro noise and sensor errors [default: on].
    #[arg(long, value_enum, value_name = "on|off")]
    pub noise: Option<Switch>,
    /// White gyro noise alone, overrides --noise [default: as --noise].
    #[arg(long, value_enum, value_name = "on|off")]
    pub white_noise: Option<Switch>,
    /// Gyro sensor errors alone (turn-on bias, scale factor, drift), overrides --noise
    /// [default: as --noise].
    #[arg(long, value_enum, value_name = "on|off")]
    pub sensor_errors: Option<Switch>,
    /// Coarse grid of Kp, comma-separated; the three grids make at most 10000 points
    /// [default: 0.25,0.5,1,2,4].
    #[arg(
        long,
        value_name = "G,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub kp_grid: Option<Vec<f64>>,
    /// Coarse grid of Ki, comma-separated [default: 0.0625,0.25,1,4].
    #[arg(
        long,
        value_name = "G,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub ki_grid: Option<Vec<f64>>,
    /// Coarse grid of Kd, comma-separated [default: 0.045,0.09,0.18,0.36].
    #[arg(
        long,
        value_name = "G,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub kd_grid: Option<Vec<f64>>,
    /// Most gain sets the refinement after the grid may evaluate, at most 10000
    /// [default: 100].
    #[arg(long = "budget", id = "tune_pid.refine_budget", value_name = "N")]
    pub budget: Option<usize>,
    /// Largest accepted saturated fraction of the PWM, per seed [default: 0.01].
    #[arg(
        long = "max-saturation",
        id = "tune_pid.max_saturated_fraction",
        value_name = "FRACTION",
        allow_negative_numbers = true
    )]
    pub max_saturation: Option<f64>,
    /// First multiplicative step of the refinement, > 1 [default: 2].
    #[arg(
        long = "initial-step",
        id = "tune_pid.initial_step_factor",
        value_name = "FACTOR",
        allow_negative_numbers = true
    )]
    pub initial_step: Option<f64>,
    /// The refinement stops below this step factor, > 1 [default: 1.02].
    #[arg(
        long = "min-step",
        id = "tune_pid.min_step_factor",
        value_name = "FACTOR",
        allow_negative_numbers = true
    )]
    pub min_step: Option<f64>,
    /// An |angle| above this in the metric window marks gains unstable, deg [default: 20].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub divergence_angle: Option<f64>,
    /// Largest accepted ratio of the mean |theta| in the window's last quarter to its first
    /// quarter [default: 2].
    #[arg(long, value_name = "RATIO", allow_negative_numbers = true)]
    pub growth_ratio: Option<f64>,
    /// Start of the metric window (exclusive), s [default: 5].
    #[arg(
        long = "metric-start",
        id = "metric_window.start_s",
        value_name = "S",
        allow_negative_numbers = true
    )]
    pub metric_start: Option<f64>,
    /// End of the metric window (inclusive), s [default: 14].
    #[arg(
        long = "metric-end",
        id = "metric_window.end_s",
        value_name = "S",
        allow_negative_numbers = true
    )]
    pub metric_end: Option<f64>,
    /// Print the outcome as one JSON object on the last line of stdout.
    #[arg(long)]
    #[serde(default)]
    pub json: bool,
}
