//! `generalisation`: the model identified at one condition alone, controlled at others with
//! and without compensation, beside the grid-trained model (everything from scratch).

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, ValueEnum};
use serde::Deserialize;

use super::args::ConditionArg;
use super::config::ConfigFile;
use super::{CliError, Failure, gains_of, prepare_out};
use crate::control::Pid;
use crate::experiments::generalisation::{
    GeneralisationSettings, GeneralisationTest, generalisation, markdown_table,
};
use crate::report::Staged;

/// Name of the rows file written by `generalisation --out`.
pub const ROWS_FILE: &str = "rows.json";
/// Name of the table file written by `generalisation --out`.
pub const TABLE_FILE: &str = "table.md";

/// Options of `generalisation` (and the `[generalisation]` config section; the plant is the
/// `[plant]` section, the EM-MPC's options the `[em-mpc]` section).
#[derive(Debug, Clone, Default, Args, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
// The EM-MPC options that do not apply here stay out of the help (and are refused if given).
#[command(
    mut_arg("model", |a| a.hide(true)),
    mut_arg("compensation_kind", |a| a.hide(true)),
    mut_arg("allow_plant_mismatch", |a| a.hide(true))
)]
pub struct GeneralisationArgs {
    /// A small budget: 3 main seeds of 20 s, the grid's (6, 8) x (3.2, 4.8) corners with 2
    /// seeds of 10 s, 8 PWM clusters, M_s 100 and 3 EM iterations, runs of 10 s [default: off,
    /// 6 main seeds of 30 s, the 16-condition grid with 4 seeds of 14 s, the tuned preset,
    /// runs of 14 s].
    #[arg(long)]
    #[serde(default)]
    pub quick: bool,
    /// Test conditions AMPLITUDE:FREQUENCY (deg in [0, 90], Hz in [0, 50]), comma-separated,
    /// on the unchanged plant [default: 5:3.2, 7:4, 11:5.6 and 8:4.8 with the friction +50 %
    /// from 7 s].
    #[arg(
        long = "at",
        id = "condition.*",
        value_name = "A:F,...",
        value_delimiter = ','
    )]
    pub at: Option<Vec<ConditionArg>>,
    /// Closed-loop seeds, comma-separated, each at most once; each row averages one run per
    /// seed [default: 1,2,3].
    #[arg(long, value_name = "S,...", value_delimiter = ',')]
    pub seeds: Option<Vec<u64>>,
    /// Proportional gain of the PID that runs until the MPC's lock and after a handover,
    /// PWM/deg [default: 4.362, tune-pid's at (8, 4.8) on the default plant].
    #[arg(long, allow_negative_numbers = true)]
    pub kp: Option<f64>,
    /// Integral gain of that PID, PWM/(deg s) [default: 0.0021].
    #[arg(long, allow_negative_numbers = true)]
    pub ki: Option<f64>,
    /// Derivative gain of that PID, PWM/(deg/s) [default: 0.18].
    #[arg(long, allow_negative_numbers = true)]
    pub kd: Option<f64>,
    /// Leaves per residual tree of both models (hybrid) [default: 127].
    #[arg(long = "residual-leaves", id = "residual.num_leaves", value_name = "N")]
    pub residual_leaves: Option<usize>,
    /// Learning rate of both models' residual trees [default: 0.2].
    #[arg(
        long = "residual-learning-rate",
        id = "residual.learning_rate",
        value_name = "X"
    )]
    pub residual_learning_rate: Option<f64>,
    /// Write rows.json (every row with its per-seed figures, diagnostics and adaptive
    /// compensation state) and table.md into DIR (created if needed; checked for writing
    /// before the runs).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print the rows as one JSON array on the last line of stdout instead of the table.
    #[arg(long)]
    #[serde(default)]
    pub json: bool,
    /// The EM-MPC's options (config section `[em-mpc]`) over the experiment's (the tuned
    /// preset, with --quick its M_s and iterations); each row sets its own compensation, and
    /// the models are the experiment's, so --model and --compensation are not taken.
    #[command(flatten)]
    #[serde(skip)]
    pub em_mpc: super::em_mpc::EmMpcArgs,
}

/// The settings of `generalisation` from the command line over the config file.
///
/// # Errors
/// [`CliError::InvalidValue`] naming the option (or the config key), or a `[plant]` key.
pub fn generalisation_settings(
    args: &GeneralisationArgs,
    config: &ConfigFile,
) -> Result<GeneralisationSettings, CliError> {
    let file = &config.generalisation;
    let invalid = |e: crate::Error| CliError::from_settings("generalisation", e);
    config.plant.validate().map_err(CliError::from_plant)?;
    let base = if args.quick || file.quick {
        GeneralisationSettings::quick()
    } else {
        GeneralisationSettings::default()
    };
    let plant = config.plant;
    let mut settings = GeneralisationSettings {
        main: crate::experiments::CollectSettings {
            plant,
            ..base.main.clone()
        },
        grid: crate::experiments::CollectSettings {
            plant,
            ..base.grid.clone()
        },
        plant,
        ..base
    };
    if let Some(at) = args.at.clone().or_else(|| file.at.clone()) {
        if at.is_empty() {
            return Err(CliError::InvalidValue {
                option: "--at (config key generalisation.at)".to_owned(),
                value: "[]".to_owned(),
                rule: "needs at least one condition".to_owned(),
            });
        }
        settings.tests = at
            .iter()
            .map(|c| GeneralisationTest::at(c.0.amplitude_deg, c.0.frequency_hz))
            .collect();
        for test in &settings.tests {
            test.condition.vibration().validate().map_err(invalid)?;
        }
    }
    if let Some(seeds) = args.seeds.clone().or_else(|| file.seeds.clone()) {
        settings.seeds = seeds;
    }
    let gains = gains_of(
        args.kp.or(file.kp),
        args.ki.or(file.ki),
        args.kd.or(file.kd),
        settings.em_mpc.pid,
    );
    Pid::with_gains(gains).map_err(invalid)?;
    if let Some(n) = args.residual_leaves.or(file.residual_leaves) {
        settings.identify.residual.num_leaves = n;
    }
    if let Some(x) = args.residual_learning_rate.or(file.residual_learning_rate) {
        settings.identify.residual.learning_rate = x;
    }
    settings.identify.validate().map_err(|e| match e {
        crate::identify::IdentifyError::InvalidSetting(setting) => {
            invalid(crate::Error::InvalidSetting(*setting))
        }
        other => CliError::Identify(other),
    })?;
    let options = args.em_mpc.or(&config.em_mpc);
    if let Some(dir) = &options.model {
        return Err(CliError::InvalidValue {
            option: "--model (config key em-mpc.model)".to_owned(),
            value: dir.display().to_string(),
            rule: "generalisation identifies its own models; leave it out".to_owned(),
        });
    }
    if options.allow_plant_mismatch {
        return Err(CliError::InvalidValue {
            option: "--allow-plant-mismatch (config key em-mpc.allow-plant-mismatch)".to_owned(),
            value: "true".to_owned(),
            rule: "generalisation identifies its models on its own plant; leave it out".to_owned(),
        });
    }
    if let Some(kind) = options.compensation_kind {
        return Err(CliError::InvalidValue {
            option: "--compensation (config key em-mpc.compensation-kind)".to_owned(),
            value: kind
                .to_possible_value()
                .map_or_else(String::new, |v| v.get_name().to_owned()),
            rule: "each row sets its own compensation; leave it out".to_owned(),
        });
    }
    settings.em_mpc = options.settings_over(crate::control::EmMpcSettings {
        pid: gains,
        ..settings.em_mpc
    })?;
    settings.validate().map_err(invalid)?;
    Ok(settings)
}

pub(crate) fn run(
    args: GeneralisationArgs,
    config: ConfigFile,
    out: &mut dyn Write,
) -> Result<(), Failure> {
    let settings = generalisation_settings(&args, &config)?;
    let file = &config.generalisation;
    let json = args.json || file.json;
    let dir = prepare_out(args.out.as_deref().or(file.out.as_deref()))?;
    super::note!(
        "generalisation: {} tests x {} rows x {} seeds, after collecting {} + {} runs and \
         identifying two models",
        settings.tests.len(),
        settings.rows.len(),
        settings.seeds.len(),
        settings.main.conditions.len() * settings.main.seeds.len(),
        settings.grid.conditions.len() * settings.grid.seeds.len(),
    );
    let started = std::time::Instant::now();
    let report = generalisation(&settings, &|stage| {
        super::note!("[{:>6.1} s] {stage}", started.elapsed().as_secs_f64());
    })
    .map_err(CliError::Run)?;
    let table = markdown_table(&report.rows);
    if let Some(dir) = &dir {
        let rows = serde_json::to_string_pretty(&report.rows).unwrap_or_default();
        let mut staged = Staged::default();
        let temp = dir.write_temp(ROWS_FILE, |w| writeln!(w, "{rows}"))?;
        staged.push(temp, ROWS_FILE);
        let temp = dir
            .write_temp(TABLE_FILE, |w| write!(w, "{table}"))
            .inspect_err(|_| staged.discard())?;
        staged.push(temp, TABLE_FILE);
        for path in dir.commit_all(staged)? {
            super::note!("wrote {}", path.display());
        }
    }
    if json {
        writeln!(
            out,
            "{}",
            serde_json::to_string(&report.rows).unwrap_or_default()
        )?;
    } else {
        write!(out, "{table}")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;
    use crate::cli::Cli;
    use crate::cli::args::Command;

    fn parse(args: &[&str]) -> Result<GeneralisationArgs, clap::Error> {
        let cli = Cli::try_parse_from(
            std::iter::once("inertial-platform")
                .chain(std::iter::once("generalisation"))
                .chain(args.iter().copied()),
        )?;
        match cli.command {
            Command::Generalisation(args) => Ok(args),
            other => panic!("parsed as {other:?}"),
        }
    }

    fn settings(args: &[&str], config: &str) -> Result<GeneralisationSettings, CliError> {
        let config = ConfigFile::parse(config)?;
        generalisation_settings(&parse(args).unwrap(), &config)
    }

    fn error_of(args: &[&str], config: &str) -> String {
        settings(args, config).unwrap_err().to_string()
    }

    #[test]
    fn no_options_are_the_experiments_defaults_and_quick_its_small_budget() {
        assert_eq!(
            settings(&[], "").unwrap(),
            GeneralisationSettings::default()
        );
        assert_eq!(
            settings(&["--quick"], "").unwrap(),
            GeneralisationSettings::quick()
        );
        assert_eq!(
            settings(&[], "[generalisation]\nquick = true\n").unwrap(),
            GeneralisationSettings::quick()
        );
    }

    #[test]
    fn options_land_in_their_fields_over_the_config_file() {
        let file = "[generalisation]\nat = [\"9:5.6\"]\nseeds = [4]\nkp = 3.0\n\
                    residual-leaves = 15\n[em-mpc]\nmpc-samples = 60\n\
                    compensation-guard = \"off\"\n";
        let s = settings(
            &[
                "--quick",
                "--at",
                "5:3.2,11:4",
                "--residual-learning-rate",
                "0.1",
                "--compensation-p-change",
                "0.01",
                "--mpc-samples",
                "70",
            ],
            file,
        )
        .unwrap();
        let labels: Vec<&str> = s.tests.iter().map(|t| t.label.as_str()).collect();
        assert_eq!(labels, ["(5, 3.2)", "(11, 4)"]);
        assert!(s.tests.iter().all(|t| t.schedule.is_empty()));
        assert_eq!(s.seeds, [4]);
        assert_eq!(s.em_mpc.pid.kp, 3.0);
        assert_eq!(
            s.em_mpc.pid.ki,
            GeneralisationSettings::default().em_mpc.pid.ki
        );
        assert_eq!(s.identify.residual.num_leaves, 15);
        assert_eq!(s.identify.residual.learning_rate, 0.1);
        assert_eq!(s.em_mpc.samples, 70);
        // --quick's iterations stay under the options that do not touch them.
        assert_eq!(
            s.em_mpc.iterations,
            GeneralisationSettings::quick().em_mpc.iterations
        );
        assert!(!s.em_mpc.compensation.guard);
        assert_eq!(s.em_mpc.compensation.p_change, Some(0.01));
    }

    #[test]
    fn the_plant_section_reaches_every_part() {
        let s = settings(&["--quick"], "[plant]\ninertia = 1.0e-3\n").unwrap();
        assert_eq!(s.plant.inertia, 1.0e-3);
        assert_eq!(s.main.plant, s.plant);
        assert_eq!(s.grid.plant, s.plant);
        let e = error_of(&[], "[plant]\ninertia = -1.0\n");
        assert!(e.contains("plant.inertia"), "{e}");
    }

    #[test]
    fn bad_at_is_a_parse_error_naming_the_option() {
        for bad in ["5", "5:x", "a:3.2", "5:3.2,7"] {
            let e = parse(&["--at", bad]).unwrap_err();
            assert_eq!(e.kind(), clap::error::ErrorKind::ValueValidation, "{bad}");
            assert!(e.to_string().contains("--at"), "{bad}: {e}");
        }
        for (bad, rule) in [("100:3.2", "90"), ("5:-1", "")] {
            let e = error_of(&["--at", bad], "");
            assert!(
                e.contains("--at (config key generalisation.at)"),
                "{bad}: {e}"
            );
            assert!(e.contains(rule), "{bad}: {e}");
        }
        let e = error_of(&[], "[generalisation]\nat = []\n");
        assert!(e.contains("generalisation.at"), "{e}");
    }

    #[test]
    fn bad_values_name_their_option_and_config_key() {
        for (args, config, named) in [
            (
                vec!["--residual-leaves", "1"],
                "",
                "--residual-leaves (config key generalisation.residual-leaves)",
            ),
            (
                vec![],
                "[generalisation]\nresidual-learning-rate = -0.1\n",
                "--residual-learning-rate (config key generalisation.residual-learning-rate)",
            ),
            (
                vec!["--kp", "-1"],
                "",
                "--kp (config key generalisation.kp)",
            ),
            (vec!["--mpc-samples", "1"], "", "--mpc-samples"),
            (vec!["--model", "m"], "", "--model"),
            (vec!["--compensation", "paper"], "", "--compensation"),
            (
                vec!["--allow-plant-mismatch"],
                "",
                "--allow-plant-mismatch (config key em-mpc.allow-plant-mismatch)",
            ),
            (
                vec![],
                "[em-mpc]\nallow-plant-mismatch = true\n",
                "--allow-plant-mismatch (config key em-mpc.allow-plant-mismatch)",
            ),
            (vec![], "[generalisation]\nseeds = []\n", "seeds"),
        ] {
            let e = settings(&args, config).unwrap_err();
            assert!(
                matches!(e, CliError::InvalidValue { .. }),
                "{args:?} {config}: {e}"
            );
            assert!(e.to_string().contains(named), "{args:?} {config}: {e}");
        }
        let e = error_of(&[], "[generalisation]\nquik = true\n");
        assert!(e.contains("quik"), "{e}");
    }
}
