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
    /// An option that the command would ignore: it belongs to a controller that does not run
    /// (`simulate --model DIR` without `--controller em-mpc`).
    #[error("{option} is used only with {needs}: give {needs}, or leave {option} out")]
    Conflict {
        /// The option given, e.g. `--model`.
        option: String,
        /// What it needs, e.g. `--controller em-mpc`.
        needs: String,
    },
    /// A file or directory named by an option or the config file cannot be used: an input
    /// that cannot be read, an output directory that cannot be created or written. Checked
    /// before any work.
    #[error("{0}")]
    Unusable(ReportError),
    /// A run failed.
    #[error("{0}")]
    Run(#[from] crate::Error),
    /// Writing or reading a result file failed.
    #[error("{0}")]
    Report(#[from] ReportError),
    /// Reading a dataset, identifying or reading a model failed.
    #[error("{0}")]
    Identify(#[from] crate::identify::IdentifyError),
    /// The EM-MPC's model was identified on another plant (an
    /// [`IdentifyError::PlantMismatch`](crate::identify::IdentifyError::PlantMismatch)); the
    /// message names the option that runs it anyway.
    #[error("{0} (--allow-plant-mismatch runs it anyway)")]
    PlantMismatch(crate::identify::IdentifyError),
    /// The EM-MPC could not be built from valid settings (the optimiser's pieces, the model's
    /// initial state, a platform part).
    #[error("{}", em_mpc_message(.0))]
    EmMpc(Box<crate::control::EmMpcError>),
    /// `reproduce` failed (an existing report directory, shards that do not belong
    /// together, a run that failed).
    #[cfg(feature = "plots")]
    #[error("{0}")]
    Reproduce(#[from] Box<crate::reproduce::ReproduceError>),
}

impl CliError {
    /// The process exit code (`inertial-platform --help` documents them, [`EXIT_STATUS`]): 2
    /// for bad input, caught before any work (the config file, an option's value, a missing
    /// or ignored option, a file or directory given that cannot be used: a dataset, model or
    /// metadata file that cannot be read or is invalid, a model of another plant, an output
    /// directory that cannot be made or that another running command is writing), 1 for a run
    /// that failed (a simulation, an identification, writing the results).
    pub fn exit_code(&self) -> ExitCode {
        match self {
            Self::Config { .. }
            | Self::InvalidValue { .. }
            | Self::Missing(_)
            | Self::Conflict { .. }
            | Self::Unusable(_)
            | Self::PlantMismatch(_) => ExitCode::from(2),
            Self::Identify(e) if is_bad_input(e) => ExitCode::from(2),
            #[cfg(feature = "plots")]
            Self::Reproduce(e) if e.is_bad_input() => ExitCode::from(2),
            _ => ExitCode::from(1),
        }
    }

    /// Turns a settings error of `command` into one naming the option and config key, found
    /// from the error's field in the clap definition: the option that declares the field as its
    /// id, or the one named after the field's last segment in kebab case without the unit
    /// suffix (`tune_pid.divergence_angle_deg` is `--divergence-angle`).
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

/// The exit status of the command, as `inertial-platform --help` shows it.
pub const EXIT_STATUS: &str = "Exit status:
  0  success
  1  the run failed (a simulation, an identification, writing the results)
  2  bad input, and no result is written: an option or config key (unknown, invalid,
     missing, or one the command would ignore), or a file or directory given that cannot
     be used (a dataset, model or metadata file that cannot be read or is invalid, a model
     of another plant, an output directory that cannot be made or that another running
     command is writing); the message names it
A reader of the text output that stops early (... | head -1) changes nothing: the command
finishes its run and files, drops the rest of its text, and exits as above.";

/// Whether an identify error is the input's (a dataset or model given that cannot be read,
/// is invalid or does not fit) rather than a failed fit.
fn is_bad_input(e: &crate::identify::IdentifyError) -> bool {
    use crate::identify::IdentifyError as E;
    matches!(
        e,
        E::Io { .. }
            | E::Metadata(_)
            | E::Csv { .. }
            | E::Model { .. }
            | E::PlantMismatch { .. }
            | E::FormulationMismatch { .. }
            | E::InvalidSetting(_)
            | E::Data(_)
    )
}

/// An EM-MPC error as one line that says it is the EM-MPC's.
fn em_mpc_message(e: &crate::control::EmMpcError) -> String {
    let text = e.to_string();
    if text.starts_with("EM-MPC") {
        text
    } else {
        format!("EM-MPC: {text}")
    }
}

/// Units the settings' field names carry and the options leave out (`duration_s` is set by
/// `--duration`).
const UNIT_SUFFIXES: [&str; 4] = ["_s", "_deg", "_hz", "_rad"];

/// The option (and config key) of `command` that sets the field of `setting`, asked of the
/// clap definition (so a new option needs no entry here): see [`long_option_of`].
fn option_for(command: &str, setting: &InvalidSetting) -> String {
    let field = setting.path.join(".");
    // A rule over a quantity no one option sets (`collect.rows`): the options of the
    // settings that make it.
    if long_option_of(command, &field).is_none() {
        let options: Vec<String> = setting
            .involves
            .iter()
            .filter_map(|path| long_option_of(command, &path.join(".")))
            .collect();
        if let Some((last, rest)) = options.split_last().filter(|_| options.len() > 1) {
            let keys: Vec<String> = options.iter().map(|o| format!("{command}.{o}")).collect();
            let rest: Vec<String> = rest.iter().map(|o| format!("--{o}")).collect();
            return format!(
                "{} and --{last} (config keys {})",
                rest.join(", "),
                keys.join(", ")
            );
        }
    }
    // The `[validation]` section has no options: its keys are its fields.
    if field.starts_with("validation.") {
        return format!("config key {field}");
    }
    match long_option_of(command, &field) {
        Some(option) => format!("--{option} (config key {command}.{option})"),
        None => format!("setting `{}`", setting.field()),
    }
}

/// The long option of the subcommand `command` that sets the settings field `field`:
/// - the option whose clap id is the field: an option named apart from its field declares the
///   field as its id (`#[arg(long = "leaves", id = "trees.num_leaves")]`); a `MIN:MAX` option's
///   id is the pair's field without `_min` / `_max`; an option that sets a whole nested struct
///   has the id `struct.*` (collect's `--conditions`, id `condition.*`), which also names
///   the struct as a whole (`condition`);
/// - else the option named after the field's last segment (kebab case, unit suffix dropped:
///   `tune_pid.divergence_angle_deg` is `--divergence-angle`) if its id is that plain name:
///   an option that declared another field (`--learning-rate` sets `trees.learning_rate`)
///   does not also claim `residual.learning_rate`.
fn long_option_of(command: &str, field: &str) -> Option<String> {
    let last = field.rsplit('.').next().unwrap_or(field);
    let bare = UNIT_SUFFIXES
        .iter()
        .find_map(|unit| last.strip_suffix(unit))
        .unwrap_or(last);
    declared_or_named(command, field, &[bare.replace('_', "-")])
}

/// The long option of `command` whose clap id is `field` (see [`long_option_of`]), else the
/// first of `names` that `command` has with a plain id (one that declares no other field).
pub(crate) fn declared_or_named(command: &str, field: &str, names: &[String]) -> Option<String> {
    let cli = Cli::command();
    let sub = cli.find_subcommand(command)?;
    let pair = field
        .strip_suffix("_min")
        .or_else(|| field.strip_suffix("_max"));
    let whole = field
        .rsplit_once('.')
        .map(|(parent, _)| format!("{parent}.*"));
    let declared = sub.get_arguments().find(|arg| {
        let id = arg.get_id().as_str();
        id == field
            || pair == Some(id)
            || whole.as_deref() == Some(id)
            || id.strip_suffix(".*") == Some(field)
    });
    if let Some(arg) = declared {
        return arg.get_long().map(str::to_owned);
    }
    names.iter().find_map(|name| {
        sub.get_arguments()
            .find(|arg| {
                arg.get_long() == Some(name.as_str()) && !arg.get_id().as_str().contains('.')
            })
            .and_then(|arg| arg.get_long().map(str::to_owned))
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
