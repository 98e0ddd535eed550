//! The command line (clap derive): the top level, the subcommand list and the value types the
//! subcommands share. Each subcommand's options struct lives in its own module (e.g.
//! [`SimulateArgs`] in `cli/simulate.rs`) and is also its section of the TOML config file (same
//! names, kebab-case), so the file can set every option; every field is optional so "not given"
//! can fall back to the file, then to the default named in the help.
//!
//! Help text is for the terminal: doc comments here are plain text, without rustdoc links.

use std::path::PathBuf;
use std::str::FromStr;

use clap::{Parser, Subcommand, ValueEnum};
use serde::Deserialize;

pub use super::collect::CollectArgs;
pub use super::simulate::SimulateArgs;
pub use super::tune_pid::TuneArgs;
use crate::experiments::{Condition, ControllerKind};

/// Simulated inertially stabilised platform: closed-loop runs, data collection, PID tuning,
/// identification, sensor faults, the generalisation experiment and the paper's report.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "inertial-platform",
    version,
    about,
    long_about = None,
    after_help = super::error::EXIT_STATUS,
    mut_args = numeric_option,
    mut_subcommands = numeric_options
)]
pub struct Cli {
    /// TOML config file: threads = N at the top; the sections simulate, collect, tune-pid,
    /// identify and generalisation take the options of those commands (same names, e.g.
    /// amplitude = 6; from-metadata only on the command line), fault-experiment those of
    /// faults, the section em-mpc the EM-MPC options of simulate, collect, faults and
    /// generalisation (e.g. mpc-samples = 400), the section plant sets the plant parameters of
    /// every command (e.g. inertia = 1.5e-3; plant.gyro for the gyros), faults tables (kind,
    /// gyro, start-s, end-s, ...) are the scenarios of faults and the sensor faults simulate
    /// injects. Options given on the command line override the file; unknown keys are an
    /// error.
    #[arg(long, global = true, value_name = "FILE")]
    pub config: Option<PathBuf>,

    /// Worker threads for parallel runs, in 1..=512 [default: all cores]; results do not
    /// depend on it.
    #[arg(long, global = true, value_name = "N")]
    pub threads: Option<usize>,

    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Clone, Subcommand)]
pub enum Command {
    /// Run one closed-loop experiment; print its metrics (over t in (5, 14] s), optionally
    /// write the trajectory CSV and SVG/PNG plots.
    #[command(after_help = examples::SIMULATE)]
    Simulate(SimulateArgs),
    /// Collect a dataset: a controller plus a PWM excitation over vibration conditions and
    /// seeds; writes dataset.csv and metadata.json.
    #[command(after_help = examples::COLLECT)]
    Collect(CollectArgs),
    /// Search PID gains minimising the mean |theta| over seeds at one condition, rejecting
    /// gains that saturate the PWM or are unstable.
    #[command(after_help = examples::TUNE_PID)]
    TunePid(TuneArgs),
    /// Fit a platform model on collect datasets and write a model directory.
    #[command(after_help = examples::IDENTIFY)]
    Identify(super::identify::IdentifyArgs),
    /// Every sensor fault (NaN, infinities, stuck, spikes, dropout, bias step, delay,
    /// intermittent; or the config file's faults tables) repeated through a long run against
    /// the PID and, with --model, the EM-MPC, which also meets a model returning NaN and
    /// rollouts slowed past its deadline: a table of valid commands, time to report,
    /// recovery, lost angle and PWM jumps (markdown; --out DIR also writes CSV and JSON).
    #[command(after_help = examples::FAULTS)]
    Faults(super::faults::FaultsArgs),
    /// The model identified at (8, 4.8) alone, controlled at other conditions and through a
    /// friction change without compensation, with the paper's and with ours, beside the
    /// grid-trained model; everything from scratch (collect, identify, fit, control) on the
    /// plant of the config file: a markdown table of mean |theta| per row and seed (--out DIR
    /// also writes rows.json with the per-seed diagnostics, and table.md).
    #[command(after_help = examples::GENERALISATION)]
    Generalisation(super::generalisation::GeneralisationArgs),
    /// Every experiment of the paper from scratch (collect, identify, tune the PID per
    /// condition, control) in one report: report.md, report.html, figures, results.json and
    /// CSVs; --shard I/N runs one part, --merge combines the parts.
    #[cfg(feature = "plots")]
    #[command(after_help = examples::REPRODUCE)]
    Reproduce(super::reproduce::ReproduceArgs),
}

/// The examples each subcommand's help ends with (tested to parse: `tests/.../cli/help.rs`).
mod examples {
    pub const SIMULATE: &str = "Examples:
  inertial-platform simulate --amplitude 8 --frequency 4.8 --seed 1 --out out/pid --json
  inertial-platform simulate --controller hold --pwm 50   # the open-loop baseline
  inertial-platform simulate --controller em-mpc --model models/hybrid --kp 4.362 --ki 0.0021 --kd 0.180 --json";
    pub const COLLECT: &str = "Examples:
  inertial-platform collect --out data/pid   # the PID, 16 conditions x 4 seeds x 14 s
  inertial-platform collect --from-metadata data/pid/metadata.json --out data/again   # the same CSV
  inertial-platform collect --conditions 8:4.8 --seeds 1,2,3 --duration 20 --out data/one";
    pub const TUNE_PID: &str = "Examples:
  inertial-platform tune-pid --amplitude 8 --frequency 4.8 --json
  inertial-platform tune-pid --amplitude 5 --frequency 3.2 --seeds 1,2,3,4,5";
    pub const IDENTIFY: &str = "Examples:
  inertial-platform identify --data data/pid --out models/hybrid
  inertial-platform identify --data data/pid,data/mpc --out models/reidentified
  inertial-platform identify --data data/pid --formulation narx-trees --out models/narx-trees";
    pub const FAULTS: &str = "Examples:
  inertial-platform faults --out out/faults-pid   # the PID alone
  inertial-platform faults --model models/hybrid --kp 4.362 --ki 0.0021 --kd 0.180 --out out/faults";
    pub const GENERALISATION: &str = "Examples:
  inertial-platform generalisation --quick --out out/gen
  inertial-platform --config configs/other-plant.toml generalisation --at 9:5.6,11:4 --out out/gen-other";
    pub const REPRODUCE: &str = "Examples:
  inertial-platform reproduce --quick --out out/report
  inertial-platform reproduce --shard 2/4 --out out/part-2   # one of 4 parts
  inertial-platform reproduce --merge out/part-1 out/part-2 out/part-3 out/part-4 --out out/merged";
}

/// Every numeric option of `command` through [`numeric_option`].
fn numeric_options(command: clap::Command) -> clap::Command {
    command.mut_args(numeric_option)
}

/// A numeric option (of any command: applied to the clap definition as a whole, so a new
/// option needs nothing) takes a negative value as its value (`--seed -1` is not an unknown
/// option `-1`) and explains a value that is not of its kind: whole-number options (counts,
/// seeds) through [`whole`], real ones through [`real`].
fn numeric_option(arg: clap::Arg) -> clap::Arg {
    use std::any::TypeId;
    let kind = arg.get_value_parser().type_id();
    if kind == TypeId::of::<u64>() {
        arg.value_parser(whole::<u64>).allow_negative_numbers(true)
    } else if kind == TypeId::of::<usize>() {
        arg.value_parser(whole::<usize>)
            .allow_negative_numbers(true)
    } else if kind == TypeId::of::<f64>() {
        arg.value_parser(real).allow_negative_numbers(true)
    } else {
        arg
    }
}

/// A whole number, 0 or more (spaces around it allowed): the message for anything else says
/// so, and gives the largest for one too large.
pub(crate) fn whole<T>(text: &str) -> Result<T, String>
where
    T: FromStr<Err = std::num::ParseIntError> + std::fmt::Display + Bounded,
{
    use std::num::IntErrorKind;
    let trimmed = text.trim();
    trimmed.parse::<T>().map_err(|e| {
        match e.kind() {
            IntErrorKind::Empty => NotWhole::Empty,
            IntErrorKind::PosOverflow => NotWhole::TooLarge(T::MAX.to_string()),
            _ if trimmed.starts_with('-') => NotWhole::Negative,
            _ => NotWhole::Other,
        }
        .to_string()
    })
}

/// Why a value is not a whole number >= 0, in the words of [`whole`] (the command line) and
/// of the config file's whole-number keys (`config::ConfigFile::parse`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum NotWhole {
    /// Nothing given.
    Empty,
    /// Below 0.
    Negative,
    /// Above the largest of its type (written out).
    TooLarge(String),
    /// Anything else (a fraction, a word).
    Other,
}

impl std::fmt::Display for NotWhole {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Empty => write!(f, "empty: give a whole number >= 0 (e.g. 3)"),
            Self::Negative => write!(f, "negative: give a whole number >= 0 (e.g. 3)"),
            Self::TooLarge(max) => write!(f, "too large: a whole number from 0 to {max}"),
            Self::Other => write!(f, "not a whole number >= 0 (e.g. 3)"),
        }
    }
}

/// The largest value of a whole-number option's type, for [`whole`]'s message.
pub(crate) trait Bounded {
    /// The largest value.
    const MAX: Self;
}

impl Bounded for u64 {
    const MAX: Self = u64::MAX;
}

impl Bounded for usize {
    const MAX: Self = usize::MAX;
}

/// A real number (spaces around it allowed); anything else gets a message saying a number is
/// wanted. NaN and the infinities parse: each command's settings check refuses them in one
/// line naming the option and its config key, as for a value the config file gives.
pub(crate) fn real(text: &str) -> Result<f64, String> {
    let trimmed = text.trim();
    if trimmed.is_empty() {
        return Err("empty: give a number (e.g. 4.8)".to_owned());
    }
    trimmed
        .parse::<f64>()
        .map_err(|_| "not a number (e.g. 4.8)".to_owned())
}

/// `on` or `off`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Switch {
    /// Enabled.
    On,
    /// Disabled.
    Off,
}

/// The controller a command runs (the command line's names for
/// [`ControllerKind`]; kept apart so the library type carries no clap derive).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerArg {
    /// The PID baseline (--kp, --ki, --kd).
    Pid,
    /// A constant command (--pwm); 50 is the open-loop baseline.
    Hold,
    /// The EM-MPC on a learned model (--model DIR from identify, --preset paper|tuned).
    EmMpc,
}

impl From<ControllerArg> for ControllerKind {
    fn from(arg: ControllerArg) -> Self {
        match arg {
            ControllerArg::Pid => Self::Pid,
            ControllerArg::Hold => Self::Hold,
            ControllerArg::EmMpc => Self::EmMpc,
        }
    }
}

impl Switch {
    /// Whether it is `on`.
    pub fn is_on(self) -> bool {
        self == Self::On
    }
}

/// A vibration condition written `AMPLITUDE:FREQUENCY` (deg:Hz), e.g. `8:4.8`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(try_from = "String")]
pub struct ConditionArg(pub Condition);

impl FromStr for ConditionArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (a, f) = s
            .split_once(':')
            .ok_or_else(|| format!("`{s}` is not AMPLITUDE:FREQUENCY (e.g. 8:4.8)"))?;
        let parse = |x: &str, what: &str| {
            x.trim()
                .parse::<f64>()
                .map_err(|_| format!("`{x}` in `{s}` is not a number ({what})"))
        };
        Ok(Self(Condition::new(
            parse(a, "amplitude")?,
            parse(f, "frequency")?,
        )))
    }
}

impl TryFrom<String> for ConditionArg {
    type Error = String;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

/// A range of hold lengths written `MIN:MAX` (control steps), e.g. `2:10`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "String")]
pub struct HoldArg {
    /// Fewest steps.
    pub min: usize,
    /// Most steps.
    pub max: usize,
}

impl FromStr for HoldArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (a, b) = s
            .split_once(':')
            .ok_or_else(|| format!("`{s}` is not MIN:MAX (e.g. 2:10)"))?;
        let parse = |x: &str| {
            x.trim()
                .parse::<usize>()
                .map_err(|_| format!("`{x}` in `{s}` is not a whole number of steps"))
        };
        Ok(Self {
            min: parse(a)?,
            max: parse(b)?,
        })
    }
}

impl TryFrom<String> for HoldArg {
    type Error = String;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}
