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
use super::args::{CollectArgs, NotWhole, SimulateArgs, TuneArgs};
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
        let unreadable = |message: String| CliError::Config {
            path: path.display().to_string(),
            message: format!("cannot read: {message}"),
        };
        // A regular file only: a FIFO would block, a device such as /dev/zero never end.
        let bytes =
            crate::report::read_regular_file(path).map_err(|e| unreadable(e.to_string()))?;
        let text = String::from_utf8(bytes)
            .map_err(|e| unreadable(format!("not UTF-8 text: {}", e.utf8_error())))?;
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
    /// [`CliError::Config`] with the line and the key for a bad entry; a whole-number key
    /// given anything else says so as the command line does (`line 2: invalid value 1.5 for
    /// seed: not a whole number >= 0 (e.g. 3)`; negative, too large), not in serde's words.
    pub fn parse(text: &str) -> Result<Self, CliError> {
        toml::from_str(text).map_err(|e: toml::de::Error| {
            let line = e
                .span()
                .map(|span| text[..span.start.min(text.len())].matches('\n').count() + 1);
            let mut message = e.message().trim().replace('\n', " ");
            if let Some(reason) = not_whole(&message) {
                let (key, value) = e.span().map_or((None, None), |span| written_at(text, span));
                message = match (key, value) {
                    (Some(key), Some(value)) => {
                        format!("invalid value {value} for {key}: {reason}")
                    }
                    (None, Some(value)) => format!("invalid value {value}: {reason}"),
                    (Some(key), None) => format!("invalid value for {key}: {reason}"),
                    (None, None) => reason.to_string(),
                };
            }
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

/// The reason, in the command line's words, when serde refused a value for a whole-number
/// key (its message ends "expected u64", "expected usize", ...); `None` for any other error.
fn not_whole(message: &str) -> Option<NotWhole> {
    let max = [
        ("u8", u64::from(u8::MAX)),
        ("u16", u64::from(u16::MAX)),
        ("u32", u64::from(u32::MAX)),
        ("u64", u64::MAX),
        ("usize", usize::MAX as u64),
    ]
    .into_iter()
    .find_map(|(name, max)| {
        message
            .ends_with(&format!(", expected {name}"))
            .then_some(max)
    })?;
    // serde: "invalid value: integer `-1`", "invalid type: integer `1e20` as i128" (beyond
    // i64), "invalid type: floating point `1.5`", "invalid type: string \"3\"", ...
    let integer = message
        .strip_prefix("invalid value: integer `")
        .or_else(|| message.strip_prefix("invalid type: integer `"));
    Some(match integer {
        Some(rest) if rest.starts_with('-') => NotWhole::Negative,
        Some(_) => NotWhole::TooLarge(max.to_string()),
        None => NotWhole::Other,
    })
}

/// The key (as written, quotes removed) and the value text of the entry whose value lies at
/// `span` of `text`: the key is the last `key =` before it on its line (an inline table's or
/// an array's entry too); `None` for what cannot be found.
fn written_at(text: &str, span: std::ops::Range<usize>) -> (Option<String>, Option<String>) {
    let (start, end) = (span.start.min(text.len()), span.end.min(text.len()));
    let value = text
        .get(start..end)
        .map(str::trim)
        .filter(|v| !v.is_empty() && !v.contains('\n'))
        .map(str::to_owned);
    let line_start = text
        .get(..start)
        .and_then(|before| before.rfind('\n'))
        .map_or(0, |i| i + 1);
    let key = text.get(line_start..start).and_then(|before| {
        let before = &before[..before.rfind('=')?];
        let key = before
            .rsplit(['{', ','])
            .next()?
            .trim()
            .trim_matches(|c| c == '"' || c == '\'');
        (!key.is_empty()).then(|| key.to_owned())
    });
    (key, value)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(text: &str) -> String {
        ConfigFile::parse(text).unwrap_err().to_string()
    }

    /// A whole-number key with another value says so in the command line's words, with the
    /// line, the key and the value as written; any section (an options section, the top
    /// level, `[validation]`, a `[[faults]]` table, an inline table, an array).
    #[test]
    fn a_whole_number_key_given_something_else_names_its_line_key_and_value() {
        let cases = [
            (
                "[simulate]\nseed = -1\n",
                "line 2: invalid value -1 for seed: negative: give a whole number >= 0 (e.g. 3)",
            ),
            (
                "[simulate]\n\nseed = 1.5\n",
                "line 3: invalid value 1.5 for seed: not a whole number >= 0 (e.g. 3)",
            ),
            (
                "[simulate]\nseed = \"3\"\n",
                "line 2: invalid value \"3\" for seed: not a whole number >= 0 (e.g. 3)",
            ),
            (
                "[simulate]\nseed = true\n",
                "line 2: invalid value true for seed: not a whole number >= 0 (e.g. 3)",
            ),
            (
                "[simulate]\nseed = 99999999999999999999\n",
                "line 2: invalid value 99999999999999999999 for seed: too large: a whole number \
                 from 0 to 18446744073709551615",
            ),
            (
                "threads = -2\n",
                "line 1: invalid value -2 for threads: negative: give a whole number >= 0 (e.g. 3)",
            ),
            (
                "[validation]\nstuck_steps = 2.5\n",
                "line 2: invalid value 2.5 for stuck_steps: not a whole number >= 0 (e.g. 3)",
            ),
            (
                "[[faults]]\nkind = \"delay\"\ngyro = \"platform\"\nstart-s = 1.0\n\
                 end-s = 2.0\ndelay-steps = -4\n",
                "line 6: invalid value -4 for delay-steps: negative: give a whole number >= 0 \
                 (e.g. 3)",
            ),
            (
                "[tune-pid]\nseeds = [1, 2.5]\n",
                "line 2: invalid value 2.5 for seeds: not a whole number >= 0 (e.g. 3)",
            ),
            (
                "[em-mpc]\nmpc-samples = 1e3\n",
                "line 2: invalid value 1e3 for mpc-samples: not a whole number >= 0 (e.g. 3)",
            ),
        ];
        for (text, expected) in cases {
            assert_eq!(
                message(text),
                format!("config file `<text>`: {expected}"),
                "{text}"
            );
        }
        // Other errors keep their wording.
        let unknown = message("[simulate]\nseeed = 1\n");
        assert!(
            unknown.contains("line 2: unknown field `seeed`"),
            "{unknown}"
        );
        let real = message("[simulate]\namplitude = \"x\"\n");
        assert!(real.contains("expected f64"), "{real}");
    }

    #[test]
    fn the_reason_follows_serdes_wording_for_each_integer_type() {
        let reason = |m: &str| not_whole(m).map(|r| r.to_string());
        assert_eq!(
            reason("invalid value: integer `70000`, expected u16").as_deref(),
            Some("too large: a whole number from 0 to 65535")
        );
        assert_eq!(
            reason("invalid value: integer `-1`, expected u32").as_deref(),
            Some("negative: give a whole number >= 0 (e.g. 3)")
        );
        assert_eq!(reason("invalid type: string \"x\", expected f64"), None);
        assert_eq!(reason("unknown field `x`, expected one of `a`, `b`"), None);
    }
}
