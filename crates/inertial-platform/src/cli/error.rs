//! Errors of the command line, each shown as one line.

use std::process::ExitCode;

use clap::CommandFactory;
use sampo_core::{InvalidSetting, SettingValue};

use super::args::Cli;
use crate::report::ReportError;

/// Why a command failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CliError {
    /// The config file could not be read or has a bad entry (e.g. an unknown key).
    #[error("config file `{path}`: {message}")]
    Config {
        /// The file.
        path: String,
        /// What is wrong, naming the line and key when known.
        message: String,
    },
    /// An option (or its config key) has an invalid value.
    #[error("invalid value {value} for {option}: {rule}")]
    InvalidValue {
        /// The option and config key, e.g. `--amplitude (simulate.amplitude)`.
        option: String,
        /// The value.
        value: String,
        /// The rule it breaks.
        rule: String,
    },
    /// A required option is missing.
    #[error("missing {0}")]
    Missing(String),
    /// A run failed.
    #[error("{0}")]
    Run(#[from] crate::Error),
    /// Writing or reading a result file failed.
    #[error("{0}")]
    Report(#[from] ReportError),
    /// Reading a dataset, identifying or reading a model failed.
    #[error("{0}")]
    Identify(#[from] crate::identify::IdentifyError),
    /// `reproduce` failed (an existing report directory, shards that do not belong
    /// together, a run that failed).
    #[cfg(feature = "plots")]
    #[error("{0}")]
    Reproduce(#[from] Box<crate::reproduce::ReproduceError>),
}

impl CliError {
    /// The process exit code: 2 for bad input (config, values, missing options), 1 otherwise.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            Self::Config { .. } | Self::InvalidValue { .. } | Self::Missing(_) => ExitCode::from(2),
            #[cfg(feature = "plots")]
            Self::Reproduce(e) if e.is_bad_input() => ExitCode::from(2),
            _ => ExitCode::from(1),
        }
    }

    /// Turns a settings error of `command` into one naming the option and config key, derived
    /// from the error's field: its last segment in kebab case without the unit suffix
    /// (`tune_pid.divergence_angle_deg` is `--divergence-angle`), or, for the few options named
    /// apart from their field, a short list of those.
    pub fn from_settings(command: &str, error: crate::Error) -> Self {
        match error {
            crate::Error::InvalidSetting(setting) => {
                Self::invalid(option_for(command, &setting), &setting)
            }
            other => Self::Run(other),
        }
    }

    /// Turns an error of the plant parameters (the config file's `[plant]` section) into one
    /// naming the config key `plant.<field>`.
    pub fn from_plant(error: crate::Error) -> Self {
        match error {
            crate::Error::InvalidSetting(setting) => {
                let setting = setting.within("plant");
                Self::invalid(format!("config key {}", setting.field()), &setting)
            }
            other => Self::Run(other),
        }
    }

    fn invalid(option: String, setting: &InvalidSetting) -> Self {
        Self::InvalidValue {
            option,
            value: readable(&setting.value),
            rule: setting.rule.to_owned(),
        }
    }
}

/// Units the settings' field names carry and the options leave out (`duration_s` is set by
/// `--duration`).
const UNIT_SUFFIXES: [&str; 4] = ["_s", "_deg", "_hz", "_rad"];

/// The option (and config key) of `command` that sets the field of `setting`: the last segment
/// of the field in kebab case, without its unit suffix, when `command` has that option (asked of
/// the clap definition, so a new option needs no entry here); otherwise one of the few options
/// named apart from their field.
fn option_for(command: &str, setting: &InvalidSetting) -> String {
    let field = setting.path.join(".");
    let last = setting.path.last().copied().unwrap_or_default();
    let bare = UNIT_SUFFIXES
        .iter()
        .find_map(|unit| last.strip_suffix(unit))
        .unwrap_or(last);
    let derived = bare.replace('_', "-");
    // A renamed field first: a nested field's last segment can be another field's option
    // (`residual.learning_rate` is not `--learning-rate`).
    let option = match renamed(command, &field) {
        Renamed::Option(option) => option.to_owned(),
        Renamed::Text(text) => return text.to_owned(),
        Renamed::None
            if command_has_option(command, &derived) && !nested_apart(command, &field) =>
        {
            derived
        }
        Renamed::None => return format!("setting `{}`", setting.field()),
    };
    format!("--{option} (config key {command}.{option})")
}

/// A nested field that no option of `command` sets although its last segment names one.
fn nested_apart(command: &str, field: &str) -> bool {
    command == "identify" && field.starts_with("residual.")
}

enum Renamed {
    Option(&'static str),
    Text(&'static str),
    None,
}

/// The options whose name is not their field's: shortened, or one option setting several
/// fields.
fn renamed(command: &str, field: &str) -> Renamed {
    let option = match field {
        // collect takes its conditions as one list, not per-condition options.
        "condition.amplitude_deg" | "condition.frequency_hz" if command == "collect" => {
            "conditions"
        }
        "collect.rows" => {
            return Renamed::Text(
                "--conditions, --seeds and --duration (config keys collect.conditions, \
                 collect.seeds, collect.duration)",
            );
        }
        "metric_window.start_s" => "metric-start",
        "metric_window.end_s" => "metric-end",
        "excitation.step_amplitude_pwm" => "excitation-steps",
        "excitation.noise_amplitude_pwm" => "excitation-noise",
        "excitation.step_hold_min" | "excitation.step_hold_max" => "excitation-hold",
        "excitation.noise_cutoff_hz" => "excitation-cutoff",
        "excitation.start_s" => "excitation-start",
        "tune_pid.refine_budget" => "budget",
        "tune_pid.max_saturated_fraction" => "max-saturation",
        "tune_pid.initial_step_factor" => "initial-step",
        "tune_pid.min_step_factor" => "min-step",
        // identify's tree options set the main trees; the residual has only its count.
        "trees.n_estimators" if command == "identify" => "trees",
        "trees.num_leaves" if command == "identify" => "leaves",
        "residual.n_estimators" if command == "identify" => "residual-trees",
        "held_out_per_condition" if command == "identify" => "held-out",
        _ => return Renamed::None,
    };
    Renamed::Option(option)
}

/// Whether the subcommand `command` has the long option `--option`.
fn command_has_option(command: &str, option: &str) -> bool {
    Cli::command().find_subcommand(command).is_some_and(|sub| {
        sub.get_arguments()
            .any(|arg| arg.get_long() == Some(option))
    })
}

/// `value` as written by a person: plain for moderate magnitudes, in exponent form for huge
/// or tiny ones (so `1e300` is not printed with 300 digits).
fn readable(value: &SettingValue) -> String {
    match *value {
        SettingValue::Real(value) => {
            let magnitude = value.abs();
            if value.is_finite() && magnitude != 0.0 && !(1e-4..1e9).contains(&magnitude) {
                format!("{value:e}")
            } else {
                value.to_string()
            }
        }
        ref other => other.to_string(),
    }
}
