//! The TOML config file: one section per subcommand (the same keys as its options) and a
//! `[plant]` section for the plant parameters (and `[[plant-schedule]]` tables for scripted
//! changes during a `simulate` run; `[[faults]]` tables for the scenarios of `faults` (each
//! its own run), whose options are the `[fault-experiment]` section, and for `simulate` (all
//! in one run); `[generalisation]` for the command of that
//! name). Unknown keys are errors naming the key and
//! line.
//!
//! ```
//! use inertial_platform::cli::config::ConfigFile;
//!
//! let config = ConfigFile::parse("[simulate]\namplitude = 6.0\n[plant]\ninertia = 2e-3\n")?;
//! assert_eq!(config.simulate.amplitude, Some(6.0));
//! assert_eq!(config.plant.inertia, 2e-3);
//! let err = ConfigFile::parse("[simulate]\namplitud = 6.0\n").unwrap_err();
//! assert!(err.to_string().contains("amplitud"));
//! # Ok::<(), inertial_platform::cli::CliError>(())
//! ```

use std::path::Path;

use serde::Deserialize;

use super::CliError;
use super::args::{CollectArgs, SimulateArgs, TuneArgs};
use crate::control::ReadingValidation;
use crate::plant::{PlantParams, PlantSchedule};

/// The parsed config file; absent sections are empty (every option unset) or default.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfigFile {
    /// Worker threads (as `--threads`).
    #[serde(default)]
    pub threads: Option<usize>,
    /// Options of `simulate`.
    #[serde(default)]
    pub simulate: SimulateArgs,
    /// Options of `collect`.
    #[serde(default)]
    pub collect: CollectArgs,
    /// Options of `tune-pid`.
    #[serde(default, rename = "tune-pid")]
    pub tune_pid: TuneArgs,
    /// Plant parameters for every command. Default [`PlantParams::default`].
    #[serde(default)]
    pub plant: PlantParams,
    /// The `[identify]` section.
    #[serde(default)]
    pub identify: super::identify::IdentifyArgs,
    /// `[[plant-schedule]]` tables: scripted parameter changes during a `simulate` run
    /// (`at-s`, `friction-scale`). Default none.
    #[serde(default, rename = "plant-schedule")]
    pub plant_schedule: PlantSchedule,
    /// The `[em-mpc]` section: the EM-MPC options of `simulate` and `collect`.
    #[serde(default, rename = "em-mpc")]
    pub em_mpc: super::em_mpc::EmMpcArgs,
    /// `[[faults]]` tables: the sensor-fault scenarios of `faults` (`kind`, `gyro`,
    /// `start-s`, `end-s`, and what the kind needs; each a run of its own), and the faults
    /// `simulate` injects (all together in its run; they may overlap). Default none (`faults`
    /// then runs its default list, `simulate` none).
    #[serde(default)]
    pub faults: crate::plant::FaultSchedule,
    /// The `[validation]` section: which gyro readings count as bad (missing, non-finite,
    /// jumped, stuck), for `simulate` and `faults`; keys as the fields of
    /// [`ReadingValidation`] (`stuck_steps`, `max_platform_acceleration_dps2`, ...). A plant
    /// with a stronger motor or less inertia than the default needs its own acceleration bound.
    /// Default [`ReadingValidation::default`].
    #[serde(default)]
    pub validation: ReadingValidation,
    /// The `[fault-experiment]` section: the options of `faults`.
    #[serde(default, rename = "fault-experiment")]
    pub fault_experiment: super::faults::FaultsArgs,
    /// The `[generalisation]` section: the options of `generalisation` (its plant is the
    /// `[plant]` section, its EM-MPC options the `[em-mpc]` section).
    #[serde(default)]
    pub generalisation: super::generalisation::GeneralisationArgs,
}

impl ConfigFile {
    /// Reads `path`.
    ///
    /// # Errors
    /// [`CliError::Config`] naming the file (and the line and key for a bad entry).
    pub fn read(path: &Path) -> Result<Self, CliError> {
        let text = std::fs::read_to_string(path).map_err(|e| CliError::Config {
            path: path.display().to_string(),
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(&text).map_err(|e| match e {
            CliError::Config { message, .. } => CliError::Config {
                path: path.display().to_string(),
                message,
            },
            other => other,
        })
    }

    /// Parses config text (errors name the file as `<text>`).
    ///
    /// # Errors
    /// [`CliError::Config`] with the line and the key for a bad entry.
    pub fn parse(text: &str) -> Result<Self, CliError> {
        toml::from_str(text).map_err(|e: toml::de::Error| {
            let line = e
                .span()
                .map(|span| text[..span.start.min(text.len())].matches('\n').count() + 1);
            let message = e.message().trim().replace('\n', " ");
            CliError::Config {
                path: "<text>".to_owned(),
                message: match line {
                    Some(line) => format!("line {line}: {message}"),
                    None => message,
                },
            }
        })
    }
}
