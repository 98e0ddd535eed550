//! `simulate`: one closed-loop run.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use serde::Deserialize;

use super::args::{ControllerArg, Switch};
use super::config::ConfigFile;
use super::em_mpc::em_mpc_error;
use super::{
    CliError, Failure, TRAJECTORY_STEM, check_controller_options, controller_of, metric_window_of,
    noise_of, prepare_out,
};
use crate::control::{EmMpc, EmMpcStats, MeasurementSettings, RunSettings, SafetyGuard};
use crate::estimate::GyroIntegratorSettings;
use crate::experiments::angle_offset::{AngleOffset, angle_offset};
use crate::experiments::diagnostics::{FrequencyComponent, NEAR_BOUND_PWM, RunDiagnostics};
use crate::experiments::simulate::metric_window_for;
use crate::experiments::{ControllerKind, SimulateSettings, simulate, simulate_with_faults};
use crate::plant::VibrationCondition;
#[cfg(feature = "plots")]
use crate::report::plot;
use crate::report::summary::RunSummary;
use crate::report::{Staged, csv};

/// The settings of `simulate` from the command line over the config file.
pub fn simulate_settings(
    args: &SimulateArgs,
    config: &ConfigFile,
) -> Result<SimulateSettings, CliError> {
    let file = &config.simulate;
    let defaults = SimulateSettings::default();
    let mut condition = VibrationCondition::new(
        args.amplitude
            .or(file.amplitude)
            .unwrap_or(defaults.condition.amplitude_deg),
        args.frequency
            .or(file.frequency)
            .unwrap_or(defaults.condition.frequency_hz),
    );
    if let Some(phase) = args.phase.or(file.phase) {
        condition = condition.with_phase(phase);
    }
    let duration_s = args
        .duration
        .or(file.duration)
        .unwrap_or(defaults.run.duration_s);
    let controller = controller_of(
        args.controller.or(file.controller),
        args.kp.or(file.kp),
        args.ki.or(file.ki),
        args.kd.or(file.kd),
        args.pwm.or(file.pwm),
    );
    let settings = SimulateSettings {
        plant: config.plant,
        condition,
        noise: noise_of(
            args.noise.or(file.noise),
            args.white_noise.or(file.white_noise),
            args.sensor_errors.or(file.sensor_errors),
        ),
        seed: args.seed.or(file.seed).unwrap_or(defaults.seed),
        controller,
        run: RunSettings {
            duration_s,
            metric_window: metric_window_of(
                args.metric_start.or(file.metric_start),
                args.metric_end.or(file.metric_end),
                metric_window_for(duration_s),
            ),
            measurement: MeasurementSettings {
                gyro: GyroIntegratorSettings {
                    calibration_samples: args
                        .gyro_calibration_steps
                        .or(file.gyro_calibration_steps)
                        .unwrap_or(GyroIntegratorSettings::default().calibration_samples),
                    ..GyroIntegratorSettings::default()
                },
                validation: config.validation,
                ..MeasurementSettings::default()
            },
            ..RunSettings::default()
        },
    };
    settings.plant.validate().map_err(CliError::from_plant)?;
    settings
        .validate()
        .map_err(|e| CliError::from_settings("simulate", e))?;
    Ok(settings)
}

pub(crate) fn run(
    args: SimulateArgs,
    config: ConfigFile,
    out: &mut dyn Write,
) -> Result<(), Failure> {
    let settings = simulate_settings(&args, &config)?;
    check_controller_options(
        settings.controller.kind,
        &args.em_mpc,
        args.pwm,
        [("kp", args.kp), ("ki", args.ki), ("kd", args.kd)],
    )?;
    let json = args.json || config.simulate.json;
    let dir = prepare_out(args.out.as_deref().or(config.simulate.out.as_deref()))?;
    let (result, em_mpc) = if settings.controller.kind == ControllerKind::EmMpc {
        let options = args.em_mpc.or(&config.em_mpc);
        let mpc_settings = options.settings(settings.controller.gains, settings.seed)?;
        let (model, paper) = options.model_with_compensation(&settings.plant)?;
        let mut controller = SafetyGuard::new(
            EmMpc::with_compensation(model, paper, mpc_settings).map_err(em_mpc_error)?,
        );
        let result = simulate_with_faults(
            &settings,
            &config.plant_schedule,
            &config.faults,
            &mut controller,
        )
        .map_err(CliError::Run)?;
        (result, Some(controller.inner().stats()))
    } else if config.plant_schedule.is_empty() && config.faults.is_empty() {
        (simulate(&settings).map_err(CliError::Run)?, None)
    } else {
        let mut controller = settings.controller.build().map_err(CliError::Run)?;
        let result = simulate_with_faults(
            &settings,
            &config.plant_schedule,
            &config.faults,
            &mut *controller,
        )
        .map_err(CliError::Run)?;
        (result, None)
    };
    let summary = RunSummary::new(&result);
    let diagnostics = RunDiagnostics::new(
        &result.run.trajectory,
        settings.run.metric_window,
        settings.condition.frequency_hz,
    );
    let offset = if args.angle_offset || config.simulate.angle_offset {
        Some(angle_offset(&settings, &config.plant_schedule, &result).map_err(CliError::Run)?)
    } else {
        None
    };
    let json_line = summary_line(
        &summary,
        diagnostics.as_ref(),
        offset.as_ref().map(Option::as_ref),
        em_mpc.as_ref(),
    );
    if let Some(dir) = &dir {
        // Every file goes to a temporary name first; all are renamed only when all are
        // complete, so a failure leaves no trajectory without its plots or summary.
        let csv_name = format!("{TRAJECTORY_STEM}.csv");
        let mut staged = Staged::default();
        let csv_temp = dir.write_temp(&csv_name, |w| {
            csv::write_trajectory(w, &result.run.trajectory)
        })?;
        staged.push(csv_temp, &csv_name);
        // Without the `plots` feature the directory gets the CSV and the summary alone.
        #[cfg(feature = "plots")]
        {
            let title = format!(
                "{} at A = {} deg, f = {} Hz, seed {}",
                result.controller,
                result.condition.amplitude_deg,
                result.condition.frequency_hz,
                result.seed
            );
            plot::stage_plots(
                dir,
                &mut staged,
                TRAJECTORY_STEM,
                &title,
                &result.run.trajectory,
            )?;
        }
        let summary_temp = dir
            .write_temp("summary.json", |w| writeln!(w, "{json_line}"))
            .inspect_err(|_| staged.discard())?;
        staged.push(summary_temp, "summary.json");
        for path in dir.commit_all(staged)? {
            super::note!("wrote {}", path.display());
        }
    }
    if json {
        writeln!(out, "{json_line}")?;
    } else {
        let m = &result.run.metrics;
        let window = settings.run.metric_window;
        writeln!(
            out,
            "{} at A = {} deg, f = {} Hz, seed {} (phase {:.4} rad), metrics over ({}, {}] s:",
            summary.controller,
            summary.amplitude_deg,
            summary.frequency_hz,
            summary.seed,
            result.condition.phase_rad.unwrap_or(0.0),
            window.start_s,
            window.end_s
        )?;
        let opt = |x: Option<f64>| x.map_or("n/a".to_owned(), |v| format!("{v:.6}"));
        writeln!(
            out,
            "  mean |theta|            {} deg",
            opt(m.mean_abs_angle_deg)
        )?;
        writeln!(
            out,
            "  mean |gyro angle|       {:.6} deg",
            m.mean_abs_angle_gyro_deg
        )?;
        writeln!(
            out,
            "  PWM range               [{}, {}]",
            m.pwm_min, m.pwm_max
        )?;
        writeln!(out, "  saturated fraction      {:.4}", m.saturated_fraction)?;
        if let Some(d) = &diagnostics {
            writeln!(
                out,
                "  PWM near a bound        {:.4} of the steps (within {NEAR_BOUND_PWM}), RMS change {:.3} per step",
                d.near_bound_fraction, d.pwm_change_rms
            )?;
            let at = |c: Option<FrequencyComponent>, unit: &str| {
                c.map_or("n/a".to_owned(), |c| {
                    format!("{:.4} {unit} at {:+.1} deg", c.amplitude, c.phase_deg)
                })
            };
            writeln!(
                out,
                "  {:<24}PWM {}, theta {} (phase against the base angle's)",
                format!("at {} Hz", d.frequency_hz),
                at(d.pwm, "PWM"),
                at(d.angle_deg, "deg")
            )?;
        }
        if let Some(offset) = &offset {
            writeln!(
                out,
                "  angle offset            {}",
                offset.map_or("n/a".to_owned(), |o| format!(
                    "{:+.4} deg (true - integrated) = calibration {:+.4} + sampling {:+.4} + rest {:+.4}; bias error {:+.5} deg/s",
                    o.offset_deg, o.calibration_deg, o.sampling_deg, o.rest_deg, o.bias_error_dps
                ))
            )?;
        }
        writeln!(
            out,
            "  controller step time    median {} us, p99 {} us",
            opt(m.step_time_us_median),
            opt(m.step_time_us_p99)
        )?;
        if let Some(stats) = &em_mpc {
            writeln!(
                out,
                "  EM-MPC                  {:.1} % of steps, {:.3} ms per optimisation, {} numerical errors, {} lock losses",
                100.0 * stats.mpc_fraction(),
                1e3 * stats.mean_mpc_time_s(),
                stats.numerical_errors,
                stats.lock_losses
            )?;
            if let Some(f) = &m.fallback {
                writeln!(
                    out,
                    "  guard                   {} held ({} late), {} handovers to the PID, {} returns, {} overruns, {} deadline stops",
                    f.held_steps,
                    f.held_late,
                    f.handovers,
                    f.returns_to_primary,
                    f.overruns,
                    stats.deadline_stops
                )?;
            }
            if let Some(c) = &stats.compensation {
                let trial = c.trial.map_or("no trial".to_owned(), |t| {
                    let off = t
                        .off_blocks_remaining
                        .map_or(String::new(), |n| format!(" for {n} more blocks"));
                    format!(
                        "trial won {} lost {}, {}{off}",
                        t.wins,
                        t.losses,
                        t.phase.name()
                    )
                });
                writeln!(
                    out,
                    "  adaptive compensation   gain {:.3}, explains {:.3} of the one-step error energy, {}, {}",
                    c.gain,
                    c.explained,
                    if c.applied { "applied" } else { "not applied" },
                    trial
                )?;
            }
        }
    }
    Ok(())
}

/// The JSON summary line: the summary, the run's `diagnostics` (null without a recorded step
/// in the window), with `--angle-offset` its `angle_offset` (null when there is nothing to
/// split), and the EM-MPC's figures when it ran (fraction of steps under MPC, mean
/// optimisation time, numerical errors, ...; the state estimate's and the adaptive
/// compensation's state when they are on).
fn summary_line(
    summary: &RunSummary,
    diagnostics: Option<&RunDiagnostics>,
    offset: Option<Option<&AngleOffset>>,
    em_mpc: Option<&EmMpcStats>,
) -> String {
    let mut value = serde_json::to_value(summary).unwrap_or_default();
    if let serde_json::Value::Object(map) = &mut value {
        map.insert(
            "diagnostics".to_owned(),
            serde_json::to_value(diagnostics).unwrap_or_default(),
        );
        if let Some(offset) = offset {
            map.insert(
                "angle_offset".to_owned(),
                serde_json::to_value(offset).unwrap_or_default(),
            );
        }
    }
    let Some(stats) = em_mpc else {
        return value.to_string();
    };
    if let serde_json::Value::Object(map) = &mut value {
        map.insert("mpc_fraction".to_owned(), stats.mpc_fraction().into());
        map.insert(
            "mpc_time_ms_mean".to_owned(),
            (1e3 * stats.mean_mpc_time_s()).into(),
        );
        map.insert("numerical_errors".to_owned(), stats.numerical_errors.into());
        map.insert("lock_losses".to_owned(), stats.lock_losses.into());
        map.insert("deadline_stops".to_owned(), stats.deadline_stops.into());
        map.insert("overruns".to_owned(), stats.overruns.into());
        if let Some(filter) = &stats.angle_filter {
            map.insert(
                "angle_filter".to_owned(),
                serde_json::to_value(filter).unwrap_or_default(),
            );
        }
        if let Some(compensation) = &stats.compensation {
            map.insert(
                "compensation".to_owned(),
                serde_json::to_value(compensation).unwrap_or_default(),
            );
        }
    }
    value.to_string()
}

/// Options of `simulate` (and the `[simulate]` config section).
#[derive(Debug, Clone, Default, Args, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct SimulateArgs {
    /// Controller [default: pid].
    #[arg(long, value_enum)]
    pub controller: Option<ControllerArg>,
    /// Vibration amplitude, deg, in [0, 90] [default: 8].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub amplitude: Option<f64>,
    /// Vibration frequency, Hz, in [0, 50] [default: 4.8].
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    pub frequency: Option<f64>,
    /// Vibration phase, rad [default: drawn from the seed].
    #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
    pub phase: Option<f64>,
    /// Seed of the run's random draws [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Duration, s, at most 3600 [default: 14]; metrics over (5, 14] s clipped to the run
    /// (the second half for runs of 5 s or less) unless --metric-start/--metric-end say
    /// otherwise.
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
    /// PID proportional gain, PWM/deg [default: 0.5].
    #[arg(long, allow_negative_numbers = true)]
    pub kp: Option<f64>,
    /// PID integral gain, PWM/(deg s) [default: 1.0].
    #[arg(long, allow_negative_numbers = true)]
    pub ki: Option<f64>,
    /// PID derivative gain, PWM/(deg/s) [default: 0.18].
    #[arg(long, allow_negative_numbers = true)]
    pub kd: Option<f64>,
    /// Command of the hold controller, PWM in [40, 60] [default: 50].
    #[arg(long, allow_negative_numbers = true)]
    pub pwm: Option<f64>,
    /// Start of the metric window (exclusive), s [default: 5, or half the run for runs of
    /// 5 s or less].
    #[arg(
        long = "metric-start",
        id = "metric_window.start_s",
        value_name = "S",
        allow_negative_numbers = true
    )]
    pub metric_start: Option<f64>,
    /// End of the metric window (inclusive), s [default: min(14, duration)].
    #[arg(
        long = "metric-end",
        id = "metric_window.end_s",
        value_name = "S",
        allow_negative_numbers = true
    )]
    pub metric_end: Option<f64>,
    /// Gyro readings averaged into the bias before the gyro-integrated angles start: the
    /// angles every controller regulates (the PID holds 50 meanwhile) and
    /// mean_abs_angle_gyro_deg [default: 94, the readings of steps 0..93].
    #[arg(long, value_name = "N")]
    pub gyro_calibration_steps: Option<usize>,
    /// Split the angle offset (true minus gyro-integrated platform angle, mean over the metric
    /// window) into the bias calibration's error, the rate sampling (a replay of the run's
    /// commands without gyro errors) and the rest; adds the key angle_offset to the JSON line
    /// (two open-loop replays of the run, about a third of its time with the EM-MPC).
    #[arg(long)]
    #[serde(default)]
    pub angle_offset: bool,
    /// Write trajectory.csv, trajectory.svg, trajectory.png and summary.json into DIR
    /// (created if needed; checked for writing before the run).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print the metrics as one JSON object on the last line of stdout, with the run's
    /// diagnostics (PWM near the bounds, RMS change, components at the vibration frequency)
    /// and, for the EM-MPC, the adaptive compensation's state.
    #[arg(long)]
    #[serde(default)]
    pub json: bool,
    /// The EM-MPC's options (config section `[em-mpc]`).
    #[command(flatten)]
    #[serde(skip)]
    pub em_mpc: super::em_mpc::EmMpcArgs,
}
