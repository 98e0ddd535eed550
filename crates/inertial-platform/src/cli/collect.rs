//! `collect`: a dataset over conditions and seeds.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use serde::Deserialize;

use super::args::{ConditionArg, ControllerArg, HoldArg, Switch};
use super::config::ConfigFile;
use super::{
    CliError, DATASET_FILE, Failure, METADATA_FILE, controller_of, noise_of, progress_bar,
};
use crate::control::{EmMpc, EmMpcSettings, SafetyGuard};
use crate::experiments::{
    BoxedController, CollectSettings, Condition, ControllerKind, ExcitationSettings, RunContext,
    collect, collect_with,
};
use crate::report::atomic::StagedDir;
use crate::report::metadata::DatasetMetadata;
use crate::report::{OutputDir, csv};

/// The settings of `collect` from the command line over the config file (or from a metadata
/// file with `--from-metadata`).
pub fn collect_settings(
    args: &CollectArgs,
    config: &ConfigFile,
) -> Result<CollectSettings, CliError> {
    if let Some(path) = &args.from_metadata {
        let metadata = DatasetMetadata::read(path).map_err(CliError::Unusable)?;
        metadata
            .settings
            .plant
            .validate()
            .map_err(CliError::from_plant)?;
        metadata
            .settings
            .validate()
            .map_err(|e| CliError::from_settings("collect", e))?;
        return Ok(metadata.settings);
    }
    let file = &config.collect;
    let defaults = CollectSettings::default();
    let mut excitation = match args.excitation.or(file.excitation) {
        Some(Switch::Off) => ExcitationSettings::off(),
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
        controller: controller_of(
            args.controller.or(file.controller),
            args.kp.or(file.kp),
            args.ki.or(file.ki),
            args.kd.or(file.kd),
            args.pwm.or(file.pwm),
        ),
        gain_jitter: args
            .gain_jitter
            .or(file.gain_jitter)
            .unwrap_or(defaults.gain_jitter),
        excitation,
        noise: noise_of(
            args.noise.or(file.noise),
            args.white_noise.or(file.white_noise),
            args.sensor_errors.or(file.sensor_errors),
        ),
        plant: config.plant,
        decorrelate_conditions: args
            .decorrelate
            .or(file.decorrelate)
            .is_none_or(Switch::is_on),
    };
    settings.plant.validate().map_err(CliError::from_plant)?;
    settings
        .validate()
        .map_err(|e| CliError::from_settings("collect", e))?;
    Ok(settings)
}

pub(crate) fn run(
    args: CollectArgs,
    config: ConfigFile,
    out: &mut dyn Write,
) -> Result<(), Failure> {
    let settings = collect_settings(&args, &config)?;
    super::check_controller_options(
        settings.controller.kind,
        &args.em_mpc,
        args.pwm,
        [("kp", args.kp), ("ki", args.ki), ("kd", args.kd)],
    )?;
    let out_path = args
        .out
        .clone()
        .or_else(|| config.collect.out.clone())
        .ok_or_else(|| CliError::Missing("--out (or collect.out in the config file)".to_owned()))?;
    // The dataset directory is built beside its place and swapped in whole when complete: a
    // crash leaves the old dataset or the new one (checked here, before the work).
    let staged = StagedDir::prepare(&out_path, &[DATASET_FILE, METADATA_FILE])
        .map_err(CliError::Unusable)?;
    let dir = OutputDir::prepare(staged.path()).map_err(CliError::Unusable)?;
    let bar = progress_bar(settings.run_count(), "runs");
    let dataset = if settings.controller.kind == ControllerKind::EmMpc {
        // Each run gets its own controller, seeded by the run's seed.
        let options = args.em_mpc.or(&config.em_mpc);
        let base = options.settings(settings.controller.gains, 0)?;
        let (model, paper) = options.model_with_compensation(&settings.plant)?;
        let factory = |run: &RunContext| -> crate::Result<BoxedController> {
            let controller = EmMpc::with_compensation(
                model.clone(),
                paper.clone(),
                EmMpcSettings {
                    seed: run.run_seed,
                    ..base
                },
            )
            .map_err(|e| {
                let rule = if matches!(e, crate::control::EmMpcError::InvalidSetting(_)) {
                    "invalid EM-MPC settings"
                } else {
                    "the EM-MPC could not be built on this model"
                };
                crate::Error::InvalidSetting(sampo_core::InvalidSetting::new(
                    "controller",
                    e.to_string(),
                    rule,
                ))
            })?;
            Ok(Box::new(SafetyGuard::new(controller)))
        };
        collect_with(&settings, &factory, &|| bar.inc(1)).map_err(CliError::Run)?
    } else {
        collect(&settings, &|| bar.inc(1)).map_err(CliError::Run)?
    };
    bar.finish_and_clear();
    let metadata = DatasetMetadata::new(&dataset, DATASET_FILE);
    dir.write_all_atomic([
        (DATASET_FILE, &mut |w: &mut dyn Write| {
            csv::write_dataset(w, &dataset)
        }),
        (METADATA_FILE, &mut |w: &mut dyn Write| {
            writeln!(w, "{}", metadata.to_json())
        }),
    ])?;
    staged.commit()?;
    let (data, meta) = (out_path.join(DATASET_FILE), out_path.join(METADATA_FILE));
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

/// Options of `collect` (and the `[collect]` config section).
#[derive(Debug, Clone, Default, Args, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct CollectArgs {
    /// Output directory for dataset.csv and metadata.json (required here or in the config).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Regenerate the dataset described by a metadata.json (its settings replace every other
    /// setting, which may then not be given).
    #[arg(long, value_name = "FILE", conflicts_with_all = [
        "condition.*", "seeds", "duration", "controller", "kp", "ki", "kd", "pwm", "gain_jitter",
        "excitation", "excitation.step_amplitude_pwm", "excitation.noise_amplitude_pwm", "excitation.step_hold",
        "excitation.noise_cutoff_hz", "excitation.start_s", "noise", "white_noise", "sensor_errors",
        "decorrelate",
    ])]
    #[serde(skip)]
    pub from_metadata: Option<PathBuf>,
    /// Vibration conditions AMPLITUDE:FREQUENCY (deg in [0, 90], Hz in [0, 50]),
    /// comma-separated [default: 8:4.8 then the grid
    /// {4,6,8,10} x {2.4,3.2,4.8,6.4}, 16 conditions].
    #[arg(
        long = "conditions",
        id = "condition.*",
        value_name = "A:F,...",
        value_delimiter = ','
    )]
    pub conditions: Option<Vec<ConditionArg>>,
    /// Seeds, comma-separated, each at most once; one run per condition and seed [default:
    /// 1,2,3,4].
    #[arg(long, value_name = "S,...", value_delimiter = ',')]
    pub seeds: Option<Vec<u64>>,
    /// Duration of each run, s, at most 3600; conditions x seeds x steps at most 5,000,000
    /// rows [default: 14].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Controller [default: pid].
    #[arg(long, value_enum)]
    pub controller: Option<ControllerArg>,
    /// PID proportional gain before jitter, PWM/deg [default: 0.5].
    #[arg(long, allow_negative_numbers = true)]
    pub kp: Option<f64>,
    /// PID integral gain before jitter, PWM/(deg s) [default: 1.0].
    #[arg(long, allow_negative_numbers = true)]
    pub ki: Option<f64>,
    /// PID derivative gain before jitter, PWM/(deg/s) [default: 0.18].
    #[arg(long, allow_negative_numbers = true)]
    pub kd: Option<f64>,
    /// Command of the hold controller, PWM in [40, 60] [default: 50].
    #[arg(long, allow_negative_numbers = true)]
    pub pwm: Option<f64>,
    /// Relative PID gain jitter per run, in [0, 1): gains times 1 + jitter * U[-1, 1) drawn
    /// from the seed [default: 0.2].
    #[arg(long, allow_negative_numbers = true)]
    pub gain_jitter: Option<f64>,
    /// PWM excitation added to the controller's output [default: on]; off ignores
    /// --excitation-steps and --excitation-noise.
    #[arg(long, value_enum, value_name = "on|off")]
    pub excitation: Option<Switch>,
    /// Half-range of the excitation's random step levels, PWM [default: 2].
    #[arg(
        long = "excitation-steps",
        id = "excitation.step_amplitude_pwm",
        value_name = "PWM",
        allow_negative_numbers = true
    )]
    pub excitation_steps: Option<f64>,
    /// Standard deviation of the excitation's band-limited noise, PWM [default: 1].
    #[arg(
        long = "excitation-noise",
        id = "excitation.noise_amplitude_pwm",
        value_name = "PWM",
        allow_negative_numbers = true
    )]
    pub excitation_noise: Option<f64>,
    /// Hold length of a step level, MIN:MAX control steps [default: 2:10].
    #[arg(
        long = "excitation-hold",
        id = "excitation.step_hold",
        value_name = "MIN:MAX"
    )]
    pub excitation_hold: Option<HoldArg>,
    /// Cut-off of the noise's low-pass, Hz in (0, 25) [default: 5].
    #[arg(
        long = "excitation-cutoff",
        id = "excitation.noise_cutoff_hz",
        value_name = "HZ",
        allow_negative_numbers = true
    )]
    pub excitation_cutoff: Option<f64>,
    /// Excitation starts at this time, s [default: 2, after the PID's bias calibration].
    #[arg(
        long = "excitation-start",
        id = "excitation.start_s",
        value_name = "S",
        allow_negative_numbers = true
    )]
    pub excitation_start: Option<f64>,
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
    /// Own random draws per condition: each run's draws come from a hash of its seed and
    /// condition; off uses the seed itself, so runs with one seed share noise, phase,
    /// jitter and excitation across conditions [default: on].
    #[arg(long, value_enum, value_name = "on|off")]
    pub decorrelate: Option<Switch>,
    /// The EM-MPC's options (config section `[em-mpc]`).
    #[command(flatten)]
    #[serde(skip)]
    pub em_mpc: super::em_mpc::EmMpcArgs,
}
