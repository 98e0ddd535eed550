//! `tune-pid`: the PID gain search.

use std::io::Write;

use super::args::TuneArgs;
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
    settings
        .validate()
        .map_err(|e| CliError::from_settings("tune-pid", e))?;
    Ok(settings)
}

pub(crate) fn run(args: TuneArgs, config: ConfigFile, out: &mut dyn Write) -> Result<(), Failure> {
    let settings = tune_settings(&args, &config)?;
    let json = args.json || config.tune_pid.json;
    eprintln!(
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
