//! The `inertial-platform` command: [`args`] (clap), [`config`] (the TOML file), [`error`] and
//! the three commands, which merge command line > config file > defaults, check every value
//! and the output directory before any work, then run and report.

pub mod args;
pub mod config;
pub mod error;

use std::io::{IsTerminal, Write};
use std::path::Path;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

pub use args::Cli;
use args::{CollectArgs, Command, SimulateArgs, Switch, TuneArgs};
use config::ConfigFile;
pub use error::CliError;

use crate::control::{PidGains, RunSettings};
use crate::experiments::simulate::metric_window_for;
use crate::experiments::{
    CollectSettings, Condition, ControllerKind, ControllerSpec, GainEvaluation, SimulateSettings,
    TuneOutcome, TuneSettings, Verdict, collect, simulate, tune_pid_with_progress,
};
use crate::plant::{NoiseSettings, VibrationCondition};
use crate::report::metadata::DatasetMetadata;
use crate::report::summary::RunSummary;
use crate::report::{OutputDir, csv, plot};

/// Name of the trajectory files written by `simulate --out` (`.csv`, `.svg`, `.png`).
pub const TRAJECTORY_STEM: &str = "trajectory";
/// Name of the data file written by `collect`.
pub const DATASET_FILE: &str = "dataset.csv";
/// Name of the metadata file written by `collect`.
pub const METADATA_FILE: &str = "metadata.json";

/// Runs the parsed command line; human-readable output goes to `out` (stdout), progress and
/// notes to stderr.
///
/// # Errors
/// [`CliError`]; see [`CliError::exit_code`].
pub fn run(cli: Cli, out: &mut dyn Write) -> Result<(), CliError> {
    let config = match &cli.config {
        Some(path) => ConfigFile::read(path)?,
        None => ConfigFile::default(),
    };
    if let Some(threads) = cli.threads.or(config.threads) {
        if threads == 0 {
            return Err(CliError::InvalidValue {
                option: "--threads".to_owned(),
                value: "0".to_owned(),
                rule: "must be >= 1".to_owned(),
            });
        }
        // Fails only if a pool already exists (a second call in one process): keep that one.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global();
    }
    let io = |e: std::io::Error| {
        CliError::Report(crate::report::ReportError::Io {
            action: "cannot write to",
            path: "stdout".into(),
            source: e,
        })
    };
    match cli.command {
        Command::Simulate(args) => run_simulate(args, config, out).map_err(|e| e.or_io(io)),
        Command::Collect(args) => run_collect(args, config, out).map_err(|e| e.or_io(io)),
        Command::TunePid(args) => run_tune(args, config, out).map_err(|e| e.or_io(io)),
    }
}

/// An error of a command or of writing its text output.
enum Failure {
    Cli(CliError),
    Stdout(std::io::Error),
}

impl Failure {
    fn or_io(self, io: impl Fn(std::io::Error) -> CliError) -> CliError {
        match self {
            Self::Cli(e) => e,
            Self::Stdout(e) => io(e),
        }
    }
}

impl From<CliError> for Failure {
    fn from(e: CliError) -> Self {
        Self::Cli(e)
    }
}

impl From<std::io::Error> for Failure {
    fn from(e: std::io::Error) -> Self {
        Self::Stdout(e)
    }
}

impl From<crate::report::ReportError> for Failure {
    fn from(e: crate::report::ReportError) -> Self {
        Self::Cli(e.into())
    }
}

fn noise_of(switch: Option<Switch>) -> NoiseSettings {
    match switch {
        Some(Switch::Off) => NoiseSettings::OFF,
        _ => NoiseSettings::ON,
    }
}

fn gains_of(kp: Option<f64>, ki: Option<f64>, kd: Option<f64>, base: PidGains) -> PidGains {
    PidGains {
        kp: kp.unwrap_or(base.kp),
        ki: ki.unwrap_or(base.ki),
        kd: kd.unwrap_or(base.kd),
    }
}

/// Checks the output directory before any work.
fn prepare_out(path: Option<&Path>) -> Result<Option<OutputDir>, CliError> {
    path.map(OutputDir::prepare)
        .transpose()
        .map_err(CliError::from)
}

/// A progress bar on stderr, hidden when stderr is not a terminal.
fn progress_bar(total: usize, unit: &str) -> ProgressBar {
    let target = if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(total as u64), target);
    let template = format!("{{bar:40}} {{pos}}/{{len}} {unit}, {{elapsed}} (eta {{eta}})");
    if let Ok(style) = ProgressStyle::with_template(&template) {
        bar.set_style(style);
    }
    bar
}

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
    let controller = ControllerSpec {
        kind: args
            .controller
            .or(file.controller)
            .unwrap_or(ControllerKind::Pid),
        gains: gains_of(
            args.kp.or(file.kp),
            args.ki.or(file.ki),
            args.kd.or(file.kd),
            PidGains::default(),
        ),
        hold_pwm: args
            .pwm
            .or(file.pwm)
            .unwrap_or(ControllerSpec::default().hold_pwm),
    };
    let settings = SimulateSettings {
        plant: config.plant,
        condition,
        noise: noise_of(args.noise.or(file.noise)),
        seed: args.seed.or(file.seed).unwrap_or(defaults.seed),
        controller,
        run: RunSettings {
            duration_s,
            metric_window: metric_window_for(duration_s),
            ..RunSettings::default()
        },
    };
    settings
        .validate()
        .map_err(|e| CliError::from_settings("simulate", e))?;
    Ok(settings)
}

fn run_simulate(
    args: SimulateArgs,
    config: ConfigFile,
    out: &mut dyn Write,
) -> Result<(), Failure> {
    let settings = simulate_settings(&args, &config)?;
    let json = args.json || config.simulate.json;
    let dir = prepare_out(args.out.as_deref().or(config.simulate.out.as_deref()))?;
    let result = simulate(&settings).map_err(CliError::Run)?;
    let summary = RunSummary::new(&result);
    if let Some(dir) = &dir {
        let csv_path = dir.write_atomic(&format!("{TRAJECTORY_STEM}.csv"), |w| {
            csv::write_trajectory(w, &result.run.trajectory)
        })?;
        let title = format!(
            "{} at A = {} deg, f = {} Hz, seed {}",
            result.controller,
            result.condition.amplitude_deg,
            result.condition.frequency_hz,
            result.seed
        );
        let (svg, png) = plot::write_plots(dir, TRAJECTORY_STEM, &title, &result.run.trajectory)?;
        let summary_path = dir.write_atomic("summary.json", |w| {
            writeln!(w, "{}", summary.to_json_line())
        })?;
        for path in [csv_path, svg, png, summary_path] {
            eprintln!("wrote {}", path.display());
        }
    }
    if json {
        writeln!(out, "{}", summary.to_json_line())?;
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
        writeln!(
            out,
            "  controller step time    median {} us, p99 {} us",
            opt(m.step_time_us_median),
            opt(m.step_time_us_p99)
        )?;
    }
    Ok(())
}

/// The settings of `collect` from the command line over the config file (or from a metadata
/// file with `--from-metadata`).
pub fn collect_settings(
    args: &CollectArgs,
    config: &ConfigFile,
) -> Result<CollectSettings, CliError> {
    if let Some(path) = &args.from_metadata {
        let metadata = DatasetMetadata::read(path)?;
        metadata
            .settings
            .validate()
            .map_err(|e| CliError::from_settings("collect", e))?;
        return Ok(metadata.settings);
    }
    let file = &config.collect;
    let defaults = CollectSettings::default();
    let mut excitation = match args.excitation.or(file.excitation) {
        Some(Switch::Off) => crate::experiments::ExcitationSettings::off(),
        _ => defaults.excitation,
    };
    if args
        .excitation
        .or(file.excitation)
        .is_none_or(Switch::is_on)
    {
        if let Some(a) = args.excitation_steps.or(file.excitation_steps) {
            excitation.step_amplitude_pwm = a;
        }
        if let Some(a) = args.excitation_noise.or(file.excitation_noise) {
            excitation.noise_amplitude_pwm = a;
        }
    }
    if let Some(hold) = args.excitation_hold.or(file.excitation_hold) {
        excitation.step_hold_min = hold.min;
        excitation.step_hold_max = hold.max;
    }
    if let Some(c) = args.excitation_cutoff.or(file.excitation_cutoff) {
        excitation.noise_cutoff_hz = c;
    }
    if let Some(s) = args.excitation_start.or(file.excitation_start) {
        excitation.start_s = s;
    }
    let conditions = args
        .conditions
        .clone()
        .or_else(|| file.conditions.clone())
        .map(|cs| cs.into_iter().map(|c| c.0).collect::<Vec<Condition>>())
        .unwrap_or(defaults.conditions);
    let settings = CollectSettings {
        conditions,
        seeds: args
            .seeds
            .clone()
            .or_else(|| file.seeds.clone())
            .unwrap_or(defaults.seeds),
        duration_s: args
            .duration
            .or(file.duration)
            .unwrap_or(defaults.duration_s),
        controller: ControllerSpec {
            kind: args
                .controller
                .or(file.controller)
                .unwrap_or(ControllerKind::Pid),
            gains: gains_of(
                args.kp.or(file.kp),
                args.ki.or(file.ki),
                args.kd.or(file.kd),
                PidGains::default(),
            ),
            hold_pwm: args
                .pwm
                .or(file.pwm)
                .unwrap_or(defaults.controller.hold_pwm),
        },
        gain_jitter: args
            .gain_jitter
            .or(file.gain_jitter)
            .unwrap_or(defaults.gain_jitter),
        excitation,
        noise: noise_of(args.noise.or(file.noise)),
        plant: config.plant,
    };
    settings
        .validate()
        .map_err(|e| CliError::from_settings("collect", e))?;
    Ok(settings)
}

fn run_collect(args: CollectArgs, config: ConfigFile, out: &mut dyn Write) -> Result<(), Failure> {
    let settings = collect_settings(&args, &config)?;
    let out_path = args
        .out
        .clone()
        .or_else(|| config.collect.out.clone())
        .ok_or_else(|| CliError::Missing("--out (or collect.out in the config file)".to_owned()))?;
    let dir = OutputDir::prepare(out_path)?;
    let bar = progress_bar(settings.run_count(), "runs");
    let dataset = collect(&settings, &|| bar.inc(1)).map_err(CliError::Run)?;
    bar.finish_and_clear();
    let data = dir.write_atomic(DATASET_FILE, |w| csv::write_dataset(w, &dataset))?;
    let metadata = DatasetMetadata::new(&dataset, DATASET_FILE);
    let meta = dir.write_atomic(METADATA_FILE, |w| writeln!(w, "{}", metadata.to_json()))?;
    let rows: usize = dataset.runs.iter().map(|r| r.trajectory.len()).sum();
    writeln!(
        out,
        "collected {} runs ({} conditions x {} seeds), {} rows",
        dataset.runs.len(),
        settings.conditions.len(),
        settings.seeds.len(),
        rows
    )?;
    writeln!(out, "wrote {}", data.display())?;
    writeln!(out, "wrote {}", meta.display())?;
    Ok(())
}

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
        noise: noise_of(args.noise.or(file.noise)),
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
        ..defaults
    };
    settings
        .validate()
        .map_err(|e| CliError::from_settings("tune-pid", e))?;
    Ok(settings)
}

fn run_tune(args: TuneArgs, config: ConfigFile, out: &mut dyn Write) -> Result<(), Failure> {
    let settings = tune_settings(&args, &config)?;
    let json = args.json || config.tune_pid.json;
    eprintln!(
        "tune-pid: {} grid points + up to {} refinement evaluations, {} seeds each",
        settings.kp_grid.len() * settings.ki_grid.len() * settings.kd_grid.len(),
        settings.refine_budget,
        settings.seeds.len()
    );
    let bar = progress_bar(
        crate::experiments::tune_pid::max_evaluations(&settings),
        "gain sets",
    );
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
        "tune-pid at A = {} deg, f = {} Hz, seeds {:?} (mean |theta| over (5, 14] s)",
        settings.condition.amplitude_deg, settings.condition.frequency_hz, settings.seeds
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
