//! `faults`: every sensor fault against the PID and (with `--model`) the EM-MPC, as a table.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use serde::Deserialize;

use super::config::ConfigFile;
use super::em_mpc::em_mpc_error;
use super::{CliError, Failure, gains_of, prepare_out};
use crate::control::{
    Controller, EmMpc, EmMpcSettings, MeasurementSettings, Pid, PidGains, SafetyGuard,
};
use crate::experiments::faults::{CSV_HEADER, csv_row, markdown_table};
use crate::experiments::{
    Condition, ControllerUnderTest, FaultRow, FaultSettings, fault_experiment,
};
use crate::report::Staged;

/// Options of `faults` (and the `[fault-experiment]` config section; the scenarios are the
/// `[[faults]]` tables).
#[derive(Debug, Clone, Default, Args, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct FaultsArgs {
    /// Control steps per run, in 1..=180000 [default: 10000, 200 s].
    #[arg(long, value_name = "N")]
    pub steps: Option<usize>,
    /// Repeat each fault this often through the run, s; 0 = once [default: 20].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub repeat_every: Option<f64>,
    /// Vibration amplitude, deg, in [0, 90] [default: 8].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub amplitude: Option<f64>,
    /// Vibration frequency, Hz, in [0, 50] [default: 4.8].
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    pub frequency: Option<f64>,
    /// Seed of the plant [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// PID proportional gain, PWM/deg [default: 0.5].
    #[arg(long, allow_negative_numbers = true)]
    pub kp: Option<f64>,
    /// PID integral gain, PWM/(deg s) [default: 1.0].
    #[arg(long, allow_negative_numbers = true)]
    pub ki: Option<f64>,
    /// PID derivative gain, PWM/(deg/s) [default: 0.18].
    #[arg(long, allow_negative_numbers = true)]
    pub kd: Option<f64>,
    /// Write faults.md, faults.csv and faults.json into DIR (created if needed; checked for
    /// writing before the runs).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print the rows as one JSON array on the last line of stdout instead of the table.
    #[arg(long)]
    #[serde(default)]
    pub json: bool,
    /// The EM-MPC's options (config section `[em-mpc]`); without --model only the PID runs.
    #[command(flatten)]
    #[serde(skip)]
    pub em_mpc: super::em_mpc::EmMpcArgs,
}

/// The settings of `faults` from the command line over the config file.
///
/// # Errors
/// [`CliError::InvalidValue`] naming the option, or a `[plant]` key.
pub fn faults_settings(args: &FaultsArgs, config: &ConfigFile) -> Result<FaultSettings, CliError> {
    let file = &config.fault_experiment;
    let defaults = FaultSettings::default();
    let repeat = args
        .repeat_every
        .or(file.repeat_every)
        .map_or(defaults.repeat_every_s, |s| (s != 0.0).then_some(s));
    let settings = FaultSettings {
        plant: config.plant,
        condition: Condition::new(
            args.amplitude
                .or(file.amplitude)
                .unwrap_or(defaults.condition.amplitude_deg),
            args.frequency
                .or(file.frequency)
                .unwrap_or(defaults.condition.frequency_hz),
        ),
        seed: args.seed.or(file.seed).unwrap_or(defaults.seed),
        steps: args.steps.or(file.steps).unwrap_or(defaults.steps),
        scenarios: if config.faults.is_empty() {
            defaults.scenarios.clone()
        } else {
            config.faults.faults.clone()
        },
        repeat_every_s: repeat,
        measurement: MeasurementSettings {
            validation: config.validation,
            ..defaults.measurement
        },
        ..defaults
    };
    settings.plant.validate().map_err(CliError::from_plant)?;
    settings
        .validate()
        .map_err(|e| CliError::from_settings("faults", e))?;
    Ok(settings)
}

pub(crate) fn run(
    args: FaultsArgs,
    config: ConfigFile,
    out: &mut dyn Write,
) -> Result<(), Failure> {
    let settings = faults_settings(&args, &config)?;
    let file = &config.fault_experiment;
    let json = args.json || file.json;
    let dir = prepare_out(args.out.as_deref().or(file.out.as_deref()))?;
    let gains = gains_of(
        args.kp.or(file.kp),
        args.ki.or(file.ki),
        args.kd.or(file.kd),
        PidGains::default(),
    );
    Pid::with_gains(gains).map_err(|e| CliError::from_settings("faults", e))?;
    let pid = move || -> crate::Result<Box<dyn Controller>> {
        Ok(Box::new(SafetyGuard::new(Pid::with_gains(gains)?)))
    };
    let options = args.em_mpc.or(&config.em_mpc);
    let model = match options.model {
        Some(_) => {
            let mpc_settings = options.settings(gains, settings.seed)?;
            let (model, paper) = options.model_with_compensation(&settings.plant)?;
            // Built once here so a bad combination is an error before the runs.
            EmMpc::with_compensation(model.clone(), paper.clone(), mpc_settings)
                .map_err(em_mpc_error)?;
            Some((model, paper, mpc_settings))
        }
        None => {
            super::note!("note: no --model given, so the EM-MPC rows are left out");
            None
        }
    };
    let mpc_factory = model.map(|(model, paper, mpc_settings)| {
        move |deadline_ms: Option<f64>| -> crate::Result<EmMpc> {
            let settings = EmMpcSettings {
                deadline_ms: deadline_ms.or(mpc_settings.deadline_ms),
                ..mpc_settings
            };
            EmMpc::with_compensation(model.clone(), paper.clone(), settings)
                // Built once before the runs with the same inputs (a deadline only adds a
                // budget), so this does not fail.
                .map_err(|e| {
                    crate::Error::InvalidSetting(sampo_core::InvalidSetting::new(
                        "em_mpc",
                        e.to_string(),
                        "the EM-MPC could not be built",
                    ))
                })
        }
    });
    let guarded = mpc_factory.as_ref().map(|factory| {
        move || -> crate::Result<Box<dyn Controller>> {
            Ok(Box::new(SafetyGuard::new(factory(None)?)))
        }
    });
    let mut controllers = vec![ControllerUnderTest {
        name: "pid".to_owned(),
        build: &pid,
        em_mpc: None,
    }];
    if let (Some(factory), Some(guarded)) = (&mpc_factory, &guarded) {
        controllers.push(ControllerUnderTest {
            name: "em-mpc".to_owned(),
            build: guarded,
            em_mpc: Some(factory),
        });
    }
    let rows = fault_experiment(&settings, &controllers).map_err(CliError::Run)?;
    let table = markdown_table(&rows);
    let rows_json = serde_json::to_string(&rows).unwrap_or_default();
    if let Some(dir) = &dir {
        let mut staged = Staged::default();
        let md = dir.write_temp("faults.md", |w| {
            write!(w, "{}", heading(&settings) + &table)
        })?;
        staged.push(md, "faults.md");
        let csv = dir
            .write_temp("faults.csv", |w| write_csv(w, &rows))
            .inspect_err(|_| staged.discard())?;
        staged.push(csv, "faults.csv");
        let js = dir
            .write_temp("faults.json", |w| writeln!(w, "{rows_json}"))
            .inspect_err(|_| staged.discard())?;
        staged.push(js, "faults.json");
        for path in dir.commit_all(staged)? {
            super::note!("wrote {}", path.display());
        }
    }
    if json {
        writeln!(out, "{rows_json}")?;
    } else {
        write!(out, "{}{table}", heading(&settings))?;
    }
    Ok(())
}

fn write_csv(w: &mut dyn Write, rows: &[FaultRow]) -> std::io::Result<()> {
    writeln!(w, "{CSV_HEADER}")?;
    for r in rows {
        writeln!(w, "{}", csv_row(r))?;
    }
    Ok(())
}

fn heading(settings: &FaultSettings) -> String {
    let repeat = settings
        .repeat_every_s
        .map_or("once".to_owned(), |s| format!("every {s} s"));
    format!(
        "Sensor and controller faults at A = {} deg, f = {} Hz, seed {}: {} control steps per \
         run, each fault {repeat}. Recovery is on the gyro-integrated angle (what the controller \
         regulates); the true angle's is beside it, and the lost angle is what the gyro did not \
         see. The controller faults run on the EM-MPC only.\n\n",
        settings.condition.amplitude_deg,
        settings.condition.frequency_hz,
        settings.seed,
        settings.steps,
    )
}
