//! `collect`: a dataset over conditions and seeds.

use std::io::Write;

use super::args::{CollectArgs, Switch};
use super::config::ConfigFile;
use super::{
    CliError, DATASET_FILE, Failure, METADATA_FILE, controller_of, noise_of, progress_bar,
};
use crate::control::{EmMpc, EmMpcSettings, SafetyGuard};
use crate::experiments::{
    BoxedController, CollectSettings, Condition, ControllerKind, ExcitationSettings, RunContext,
    collect, collect_with,
};
use crate::report::metadata::DatasetMetadata;
use crate::report::{OutputDir, csv};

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
    let out_path = args
        .out
        .clone()
        .or_else(|| config.collect.out.clone())
        .ok_or_else(|| CliError::Missing("--out (or collect.out in the config file)".to_owned()))?;
    let dir = OutputDir::prepare(out_path)?;
    let bar = progress_bar(settings.run_count(), "runs");
    let dataset = if settings.controller.kind == ControllerKind::EmMpc {
        // Each run gets its own controller, seeded by the run's seed.
        let options = args.em_mpc.or(&config.em_mpc);
        let base = options.settings(settings.controller.gains, 0)?;
        let model = options.model(&settings.plant)?;
        let factory = |run: &RunContext| -> crate::Result<BoxedController> {
            let controller = EmMpc::new(
                model.clone(),
                EmMpcSettings {
                    seed: run.run_seed,
                    ..base
                },
            )
            .map_err(|e| crate::Error::InvalidParameter {
                field: "controller",
                value: f64::NAN,
                rule: if matches!(e, crate::control::EmMpcError::InvalidSetting { .. }) {
                    "invalid EM-MPC settings"
                } else {
                    "the EM-MPC could not be built on this model"
                },
            })?;
            Ok(Box::new(SafetyGuard::new(controller)))
        };
        collect_with(&settings, &factory, &|| bar.inc(1)).map_err(CliError::Run)?
    } else {
        collect(&settings, &|| bar.inc(1)).map_err(CliError::Run)?
    };
    bar.finish_and_clear();
    let metadata = DatasetMetadata::new(&dataset, DATASET_FILE);
    // Both files are written to temporary names first and renamed only when both are
    // complete, so a failure leaves neither a dataset without metadata nor the reverse.
    let [data, meta] = dir.write_all_atomic([
        (DATASET_FILE, &mut |w: &mut dyn Write| {
            csv::write_dataset(w, &dataset)
        }),
        (METADATA_FILE, &mut |w: &mut dyn Write| {
            writeln!(w, "{}", metadata.to_json())
        }),
    ])?;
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
