//! Errors of the command line, each shown as one line.

use std::process::ExitCode;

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
}

impl CliError {
    /// The process exit code: 2 for bad input (config, values, missing options), 1 otherwise.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            Self::Config { .. } | Self::InvalidValue { .. } | Self::Missing(_) => ExitCode::from(2),
            _ => ExitCode::from(1),
        }
    }

    /// Turns a settings error of `command` into one naming the option and config key.
    pub fn from_settings(command: &str, error: crate::Error) -> Self {
        match error {
            crate::Error::InvalidParameter { field, value, rule } => Self::InvalidValue {
                option: option_for_field(command, field),
                value: readable(value),
                rule: rule.to_owned(),
            },
            other => Self::Run(other),
        }
    }
}

/// The option (and config key) of `command` that sets a settings field.
fn option_for_field(command: &str, field: &str) -> String {
    let collect = command == "collect";
    let option = match field {
        // collect takes its conditions as one list, not per-condition options.
        "condition.amplitude_deg" | "condition.frequency_hz" if collect => "conditions",
        "collect.rows" => {
            return "--conditions, --seeds and --duration (config keys collect.conditions, \
                    collect.seeds, collect.duration)"
                .to_owned();
        }
        "condition.amplitude_deg" => "amplitude",
        "condition.frequency_hz" => "frequency",
        "condition.phase_rad" => "phase",
        "duration_s" | "tune_pid.duration_s" => "duration",
        "metric_window.start_s" => "metric-start",
        "metric_window.end_s" => "metric-end",
        "gains.kp" => "kp",
        "gains.ki" => "ki",
        "gains.kd" => "kd",
        "pwm" => "pwm",
        "collect.gain_jitter" => "gain-jitter",
        "collect.seeds" | "tune_pid.seeds" => "seeds",
        "collect.conditions" => "conditions",
        "excitation.step_amplitude_pwm" => "excitation-steps",
        "excitation.noise_amplitude_pwm" => "excitation-noise",
        "excitation.step_hold_min" | "excitation.step_hold_max" => "excitation-hold",
        "excitation.noise_cutoff_hz" => "excitation-cutoff",
        "excitation.start_s" => "excitation-start",
        "tune_pid.kp_grid" => "kp-grid",
        "tune_pid.ki_grid" => "ki-grid",
        "tune_pid.kd_grid" => "kd-grid",
        "tune_pid.refine_budget" => "budget",
        "tune_pid.max_saturated_fraction" => "max-saturation",
        "tune_pid.initial_step_factor" => "initial-step",
        "tune_pid.min_step_factor" => "min-step",
        "tune_pid.divergence_angle_deg" => "divergence-angle",
        "tune_pid.growth_ratio" => "growth-ratio",
        plant_field => return format!("config key plant.{plant_field}"),
    };
    format!("--{option} (config key {command}.{option})")
}

/// `value` as written by a person: plain for moderate magnitudes, in exponent form for huge
/// or tiny ones (so `1e300` is not printed with 300 digits).
fn readable(value: f64) -> String {
    let magnitude = value.abs();
    if value.is_finite() && magnitude != 0.0 && !(1e-4..1e9).contains(&magnitude) {
        format!("{value:e}")
    } else {
        value.to_string()
    }
}
