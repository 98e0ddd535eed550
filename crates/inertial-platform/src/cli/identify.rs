//! `identify`: fit a platform model on `collect` datasets and write the model directory.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, ValueEnum};
use serde::Deserialize;

use super::{CliError, Failure};
use crate::identify::{
    CompensationFitSettings, Formulation, IdentifyError, IdentifySettings, MAX_TREES,
    PredictionErrors, fit_compensation, identify, read_dataset, write_model_with,
};
use sampo_trees::train::MAX_LEAVES;

/// `--formulation` (the command line's mirror of [`Formulation`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FormulationArg {
    /// v(k+1) = f(v(k), u(k)) by trees with the paper's settings.
    Paper,
    /// The NARX features (rate, PWM and base-gyro lags, base-rate forecast, angles) by trees
    /// with the paper's settings.
    NarxTrees,
    /// Least squares on the NARX features plus fixed nonlinear features, plus a small boosted
    /// residual.
    Hybrid,
}

impl From<FormulationArg> for Formulation {
    fn from(f: FormulationArg) -> Self {
        match f {
            FormulationArg::Paper => Self::Paper,
            FormulationArg::NarxTrees => Self::NarxTrees,
            FormulationArg::Hybrid => Self::Hybrid,
        }
    }
}

/// Options of `identify` (and the `[identify]` config section).
#[derive(Debug, Clone, Default, Args, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct IdentifyArgs {
    /// Dataset directories written by collect, comma-separated (required here or in the
    /// config).
    #[arg(long, value_name = "DIR[,DIR...]", value_delimiter = ',')]
    pub data: Option<Vec<PathBuf>>,
    /// Output model directory (model.json, trees.txt) (required here or in the config).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Model formulation [default: hybrid].
    #[arg(long, value_enum)]
    pub formulation: Option<FormulationArg>,
    /// Trees of paper / narx-trees (the help states the bounds the settings check).
    #[arg(
        long = "trees",
        id = "trees.n_estimators",
        value_name = "N",
        help = format!("Trees of paper / narx-trees, in 1..={MAX_TREES} [default: 64]")
    )]
    pub trees: Option<usize>,
    /// Leaves per tree of paper / narx-trees (the help states the bounds).
    #[arg(
        long = "leaves",
        id = "trees.num_leaves",
        value_name = "N",
        help = format!("Leaves per tree of paper / narx-trees, in 2..={MAX_LEAVES} [default: 256]")
    )]
    pub leaves: Option<usize>,
    /// Learning rate of paper / narx-trees [default: 0.05].
    #[arg(long = "learning-rate", id = "trees.learning_rate", value_name = "X")]
    pub learning_rate: Option<f64>,
    /// Residual trees of hybrid; 0 = linear only (the help states the bounds).
    #[arg(
        long = "residual-trees",
        id = "residual.n_estimators",
        value_name = "N",
        help = format!("Residual trees of hybrid, in 0..={MAX_TREES}; 0 = linear only [default: 16]")
    )]
    pub residual_trees: Option<usize>,
    /// Leaves per residual tree of hybrid (the help states the bounds).
    #[arg(
        long = "residual-leaves",
        id = "residual.num_leaves",
        value_name = "N",
        help = format!("Leaves per residual tree of hybrid, in 2..={MAX_LEAVES} [default: 127]")
    )]
    pub residual_leaves: Option<usize>,
    /// Learning rate of hybrid's residual trees [default: 0.2].
    #[arg(
        long = "residual-learning-rate",
        id = "residual.learning_rate",
        value_name = "X"
    )]
    pub residual_learning_rate: Option<f64>,
    /// Ridge penalty of hybrid's least squares, on max-abs-scaled columns [default: 0].
    #[arg(long, value_name = "X")]
    pub ridge: Option<f64>,
    /// Runs per (dataset, condition) held out for the errors [default: 1].
    #[arg(long = "held-out", id = "held_out_per_condition", value_name = "N")]
    pub held_out: Option<usize>,
    /// Open-loop horizon of the multi-step errors [default: 6].
    #[arg(long, value_name = "N")]
    pub horizon: Option<usize>,
    /// Seed of the tree training [default: 7].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Datasets of other vibration conditions, comma-separated: fit the paper's compensation
    /// of the model on them and store it in the model directory (compensation.json)
    /// [default: none].
    #[arg(long, value_name = "DIR[,DIR...]", value_delimiter = ',')]
    pub compensation_data: Option<Vec<PathBuf>>,
    /// PWM clusters N_e of the paper's compensation [default: 20].
    #[arg(long, value_name = "N")]
    pub compensation_clusters: Option<usize>,
}

/// The settings of `identify` from the command line over the config file.
///
/// # Errors
/// [`CliError::InvalidValue`] naming the option of an invalid setting.
pub fn identify_settings(
    args: &IdentifyArgs,
    file: &IdentifyArgs,
) -> Result<IdentifySettings, CliError> {
    let mut s = IdentifySettings::default();
    if let Some(f) = args.formulation.or(file.formulation) {
        s.formulation = f.into();
    }
    if let Some(n) = args.trees.or(file.trees) {
        s.trees.n_estimators = n;
    }
    if let Some(n) = args.leaves.or(file.leaves) {
        s.trees.num_leaves = n;
    }
    if let Some(x) = args.learning_rate.or(file.learning_rate) {
        s.trees.learning_rate = x;
    }
    if let Some(n) = args.residual_trees.or(file.residual_trees) {
        s.residual.n_estimators = n;
    }
    if let Some(n) = args.residual_leaves.or(file.residual_leaves) {
        s.residual.num_leaves = n;
    }
    if let Some(x) = args.residual_learning_rate.or(file.residual_learning_rate) {
        s.residual.learning_rate = x;
    }
    if let Some(x) = args.ridge.or(file.ridge) {
        s.ridge = x;
    }
    if let Some(n) = args.held_out.or(file.held_out) {
        s.held_out_per_condition = n;
    }
    if let Some(n) = args.horizon.or(file.horizon) {
        s.horizon = n;
    }
    if let Some(n) = args.seed.or(file.seed) {
        s.seed = n;
    }
    s.validate().map_err(|e| match e {
        crate::identify::IdentifyError::InvalidSetting(setting) => {
            CliError::from_settings("identify", crate::Error::InvalidSetting(*setting))
        }
        other => CliError::Identify(other),
    })?;
    Ok(s)
}

fn errors_line(name: &str, e: &PredictionErrors) -> String {
    format!(
        "  {name:<22} 1-step {:>8.4} deg/s {:>9.5} deg   {}-step {:>8.4} deg/s {:>9.5} deg",
        e.one_step_rate_dps,
        e.one_step_angle_deg,
        e.horizon,
        e.horizon_rate_dps,
        e.horizon_angle_deg
    )
}

/// Refuses a held-out count that leaves no run for training (every (dataset, condition) has at
/// most that many runs), naming the option and config key the user sets it with; the
/// identification itself refuses it too, naming its settings field, which a user of the
/// command never typed.
///
/// # Errors
/// [`CliError::InvalidValue`] for `--held-out`.
fn check_held_out(
    datasets: &[crate::identify::LoadedDataset],
    held_out: usize,
) -> Result<(), CliError> {
    let most = datasets
        .iter()
        .flat_map(|d| {
            d.runs.iter().map(|run| {
                d.runs
                    .iter()
                    .filter(|r| r.condition == run.condition)
                    .count()
            })
        })
        .max();
    match most {
        Some(most) if most <= held_out => Err(CliError::InvalidValue {
            option: "--held-out (config key identify.held-out)".to_owned(),
            value: held_out.to_string(),
            rule: format!(
                "every run would be held out, none left for training: the data have at most \
                 {most} run(s) per condition and dataset; give at most {}, or collect more \
                 seeds per condition",
                most - 1
            ),
        }),
        _ => Ok(()),
    }
}

pub(crate) fn run(
    args: IdentifyArgs,
    config: super::config::ConfigFile,
    out: &mut dyn Write,
) -> Result<(), Failure> {
    let file = &config.identify;
    let settings = identify_settings(&args, file)?;
    let data = args
        .data
        .clone()
        .or_else(|| file.data.clone())
        .filter(|d| !d.is_empty())
        .ok_or_else(|| {
            CliError::Missing("--data (or identify.data in the config file)".to_owned())
        })?;
    let out_dir = args
        .out
        .clone()
        .or_else(|| file.out.clone())
        .ok_or_else(|| {
            CliError::Missing("--out (or identify.out in the config file)".to_owned())
        })?;
    // Refuse an output directory holding other files before the fit, not after.
    crate::report::atomic::check_replaceable(&out_dir, &crate::identify::model_dir::OWNED_FILES)
        .map_err(CliError::Unusable)?;
    let datasets = data
        .iter()
        .map(|d| read_dataset(d))
        .collect::<Result<Vec<_>, _>>()
        .map_err(CliError::Identify)?;
    check_held_out(&datasets, settings.held_out_per_condition)?;
    let identified = identify(&datasets, &settings).map_err(CliError::Identify)?;
    let compensation_data = args
        .compensation_data
        .clone()
        .or_else(|| file.compensation_data.clone())
        .filter(|d| !d.is_empty());
    let compensation = match compensation_data {
        None => None,
        Some(dirs) => {
            let mut fit = CompensationFitSettings::default();
            if let Some(n) = args.compensation_clusters.or(file.compensation_clusters) {
                if n == 0 {
                    return Err(CliError::InvalidValue {
                        option: "--compensation-clusters (identify.compensation-clusters)"
                            .to_owned(),
                        value: n.to_string(),
                        rule: "must be >= 1".to_owned(),
                    }
                    .into());
                }
                fit.clusters = n;
            }
            let data = dirs
                .iter()
                .map(|d| read_dataset(d))
                .collect::<Result<Vec<_>, _>>()
                .map_err(CliError::Identify)?;
            if let Some(other) = data
                .iter()
                .find(|d| d.metadata.settings.plant != identified.record.plant)
            {
                return Err(CliError::Identify(IdentifyError::Data(format!(
                    "compensation data `{}` was collected on another plant than the model's data",
                    other.dir.display()
                )))
                .into());
            }
            Some(
                fit_compensation(&identified.model, &data, settings.gyro, &fit)
                    .map_err(CliError::Identify)?,
            )
        }
    };
    // Writing the model is the run's last step: its failure is the run's (exit 1), not the
    // input's (the directory was checked above).
    let paths =
        write_model_with(&out_dir, &identified, compensation.as_ref()).map_err(|e| match e {
            IdentifyError::Metadata(report) => CliError::Report(report),
            other => CliError::Identify(other),
        })?;
    let r = &identified.record;
    let runs = r.runs.len();
    let held = r.runs.iter().filter(|x| x.held_out).count();
    writeln!(
        out,
        "identified `{}` on {} rows of {} runs ({} held out) in {:.1} s",
        settings.formulation.name(),
        r.training_rows,
        runs - held,
        held,
        r.fit_time_s
    )?;
    writeln!(out, "{}", errors_line("held out", &r.held_out))?;
    writeln!(
        out,
        "{}",
        errors_line("persistence, held out", &r.persistence)
    )?;
    writeln!(out, "{}", errors_line("training", &r.training))?;
    if let Some(c) = &compensation {
        writeln!(
            out,
            "  compensation           {} PWM clusters, {} conditions, {} residuals",
            c.paper.num_clusters(),
            c.conditions.len(),
            c.residuals_per_condition.iter().sum::<usize>()
        )?;
    }
    for path in paths {
        writeln!(out, "wrote {}", path.display())?;
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The help of `command`'s option `id`.
    pub(crate) fn help_of(command: &str, id: &str) -> String {
        use clap::CommandFactory;
        let mut cli = crate::cli::Cli::command();
        cli.build();
        let sub = cli.find_subcommand(command).expect("the command");
        let arg = sub.get_arguments().find(|a| a.get_id() == id);
        arg.and_then(|a| a.get_help())
            .map(ToString::to_string)
            .unwrap_or_else(|| panic!("{command} has no help for {id}"))
    }

    /// The help of each tree option states the range the settings check accepts: both ends
    /// accepted, one beyond either end refused naming the option.
    #[test]
    fn the_tree_options_help_states_the_bounds_the_settings_check() {
        type Set = fn(&mut IdentifyArgs, usize);
        let cases: [(&str, &str, usize, usize, Set); 4] = [
            ("trees.n_estimators", "--trees", 1, MAX_TREES, |a, n| {
                a.trees = Some(n)
            }),
            ("trees.num_leaves", "--leaves", 2, MAX_LEAVES, |a, n| {
                a.leaves = Some(n)
            }),
            (
                "residual.n_estimators",
                "--residual-trees",
                0,
                MAX_TREES,
                |a, n| a.residual_trees = Some(n),
            ),
            (
                "residual.num_leaves",
                "--residual-leaves",
                2,
                MAX_LEAVES,
                |a, n| a.residual_leaves = Some(n),
            ),
        ];
        for (id, option, lo, hi, set) in cases {
            let help = help_of("identify", id);
            assert!(help.contains(&format!("in {lo}..={hi}")), "{id}: {help}");
            let settings = |n| {
                let mut args = IdentifyArgs::default();
                set(&mut args, n);
                identify_settings(&args, &IdentifyArgs::default())
            };
            assert!(settings(lo).is_ok() && settings(hi).is_ok(), "{id}");
            let beyond = [lo.checked_sub(1), Some(hi + 1)];
            for n in beyond.into_iter().flatten() {
                let err = settings(n).unwrap_err().to_string();
                assert!(err.contains(option), "{id} = {n}: {err}");
            }
        }
    }

    #[test]
    fn residual_options_land_in_their_fields_over_the_config_file() {
        let defaults = identify_settings(&IdentifyArgs::default(), &IdentifyArgs::default())
            .unwrap()
            .residual;
        assert_eq!(defaults, crate::identify::TreeSettings::residual());
        let file = IdentifyArgs {
            residual_trees: Some(8),
            residual_leaves: Some(63),
            residual_learning_rate: Some(0.3),
            ..IdentifyArgs::default()
        };
        let from_file = identify_settings(&IdentifyArgs::default(), &file)
            .unwrap()
            .residual;
        assert_eq!(
            (
                from_file.n_estimators,
                from_file.num_leaves,
                from_file.learning_rate
            ),
            (8, 63, 0.3)
        );
        let args = IdentifyArgs {
            residual_leaves: Some(15),
            residual_learning_rate: Some(0.05),
            ..IdentifyArgs::default()
        };
        let both = identify_settings(&args, &file).unwrap().residual;
        assert_eq!(
            (both.n_estimators, both.num_leaves, both.learning_rate),
            (8, 15, 0.05)
        );
        // The paper / narx-trees trees keep their own settings.
        let trees = identify_settings(&args, &file).unwrap().trees;
        assert_eq!(trees, crate::identify::TreeSettings::paper());
    }
}
