//! The command line (clap derive). Each subcommand's options struct is also its section of the
//! TOML config file (same names, kebab-case), so the file can set every option; every field is
//! optional so "not given" can fall back to the file, then to the default named in the help.

use std::path::PathBuf;
use std::str::FromStr;

use clap::{Args, Parser, Subcommand, ValueEnum};
use serde::Deserialize;

use crate::experiments::{Condition, ControllerKind};

/// Simulated inertially stabilised platform: closed-loop runs, data collection and PID tuning.
#[derive(Debug, Clone, Parser)]
#[command(name = "inertial-platform", version, about, long_about = None)]
pub struct Cli {
    /// TOML config file: `threads = N` at the top; sections `[simulate]`, `[collect]`,
    /// `[tune-pid]` take the options of those commands (same names, e.g. `amplitude = 6`;
    /// `from-metadata` only on the command line), `[plant]` sets plant parameters (field names
    /// of `PlantParams`, e.g. `inertia = 1.5e-3`; `[plant.gyro]` for the gyros). Options given
    /// on the command line override the file; unknown keys are an error.
    #[arg(long, global = true, value_name = "FILE")]
    pub config: Option<PathBuf>,

    /// Worker threads for parallel runs [default: all cores]; results do not depend on it.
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
    Simulate(SimulateArgs),
    /// Collect a dataset: a controller plus a PWM excitation over vibration conditions and
    /// seeds; writes dataset.csv and metadata.json.
    Collect(CollectArgs),
    /// Search PID gains minimising the mean |theta| over seeds at one condition, rejecting
    /// gains that saturate the PWM or are unstable.
    TunePid(TuneArgs),
    /// Fit a platform model on collect datasets and write a model directory.
    Identify(super::identify::IdentifyArgs),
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

/// Options of `simulate` (and the `[simulate]` config section).
#[derive(Debug, Clone, Default, Args, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct SimulateArgs {
    /// Controller [default: pid].
    #[arg(long, value_enum)]
    pub controller: Option<ControllerKind>,
    /// Vibration amplitude, deg, in [0, 90] [default: 8].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub amplitude: Option<f64>,
    /// Vibration frequency, Hz, in [0, 50] [default: 4.8].
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    pub frequency: Option<f64>,
    /// Vibration phase, rad [default: drawn from the seed].
    #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
    pub phase: Option<f64>,
    /// Seed of the run's random draws [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Duration, s, at most 3600 [default: 14]; metrics over (5, 14] s clipped to the run
    /// (the second half for runs of 5 s or less) unless --metric-start/--metric-end say
    /// otherwise.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Gyro noise and sensor errors [default: on].
    #[arg(long, value_enum)]
    pub noise: Option<Switch>,
    /// White gyro noise alone, overrides --noise [default: as --noise].
    #[arg(long, value_enum)]
    pub white_noise: Option<Switch>,
    /// Gyro sensor errors alone (turn-on bias, scale factor, drift), overrides --noise
    /// [default: as --noise].
    #[arg(long, value_enum)]
    pub sensor_errors: Option<Switch>,
    /// PID proportional gain, PWM/deg [default: 0.5].
    #[arg(long, allow_negative_numbers = true)]
    pub kp: Option<f64>,
    /// PID integral gain, PWM/(deg s) [default: 1.0].
    #[arg(long, allow_negative_numbers = true)]
    pub ki: Option<f64>,
    /// PID derivative gain, PWM/(deg/s) [default: 0.18].
    #[arg(long, allow_negative_numbers = true)]
    pub kd: Option<f64>,
    /// Command of the `hold` controller, PWM in [40, 60] [default: 50].
    #[arg(long, allow_negative_numbers = true)]
    pub pwm: Option<f64>,
    /// Start of the metric window (exclusive), s [default: 5, or half the run for runs of
    /// 5 s or less].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub metric_start: Option<f64>,
    /// End of the metric window (inclusive), s [default: min(14, duration)].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub metric_end: Option<f64>,
    /// Platform-gyro readings averaged into the bias of the gyro-integrated angle
    /// (`mean_abs_angle_gyro_deg`) [default: 94, the readings of steps 0..93].
    #[arg(long, value_name = "N")]
    pub gyro_calibration_steps: Option<usize>,
    /// Write trajectory.csv, trajectory.svg, trajectory.png and summary.json into DIR
    /// (created if needed; checked for writing before the run).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print the metrics as one JSON object on the last line of stdout.
    #[arg(long)]
    #[serde(default)]
    pub json: bool,
    /// The EM-MPC's options (config section `[em-mpc]`).
    #[command(flatten)]
    #[serde(skip)]
    pub em_mpc: super::em_mpc::EmMpcArgs,
}

/// Options of `collect` (and the `[collect]` config section).
#[derive(Debug, Clone, Default, Args, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct CollectArgs {
    /// Output directory for dataset.csv and metadata.json (required here or in the config).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Regenerate the dataset described by a metadata.json (its settings replace every other
    /// setting, which may then not be given).
    #[arg(long, value_name = "FILE", conflicts_with_all = [
        "conditions", "seeds", "duration", "controller", "kp", "ki", "kd", "pwm", "gain_jitter",
        "excitation", "excitation_steps", "excitation_noise", "excitation_hold",
        "excitation_cutoff", "excitation_start", "noise", "white_noise", "sensor_errors",
        "decorrelate",
    ])]
    #[serde(skip)]
    pub from_metadata: Option<PathBuf>,
    /// Vibration conditions AMPLITUDE:FREQUENCY (deg in [0, 90], Hz in [0, 50]),
    /// comma-separated [default: 8:4.8 then the grid
    /// {4,6,8,10} x {2.4,3.2,4.8,6.4}, 16 conditions].
    #[arg(long, value_name = "A:F,...", value_delimiter = ',')]
    pub conditions: Option<Vec<ConditionArg>>,
    /// Seeds, comma-separated; one run per condition and seed [default: 1,2,3,4].
    #[arg(long, value_name = "S,...", value_delimiter = ',')]
    pub seeds: Option<Vec<u64>>,
    /// Duration of each run, s, at most 3600; conditions x seeds x steps at most 5,000,000
    /// rows [default: 14].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Controller [default: pid].
    #[arg(long, value_enum)]
    pub controller: Option<ControllerKind>,
    /// PID proportional gain before jitter, PWM/deg [default: 0.5].
    #[arg(long, allow_negative_numbers = true)]
    pub kp: Option<f64>,
    /// PID integral gain before jitter, PWM/(deg s) [default: 1.0].
    #[arg(long, allow_negative_numbers = true)]
    pub ki: Option<f64>,
    /// PID derivative gain before jitter, PWM/(deg/s) [default: 0.18].
    #[arg(long, allow_negative_numbers = true)]
    pub kd: Option<f64>,
    /// Command of the `hold` controller, PWM in [40, 60] [default: 50].
    #[arg(long, allow_negative_numbers = true)]
    pub pwm: Option<f64>,
    /// Relative PID gain jitter per run, in [0, 1): gains times 1 + jitter * U[-1, 1) drawn
    /// from the seed [default: 0.2].
    #[arg(long, allow_negative_numbers = true)]
    pub gain_jitter: Option<f64>,
    /// PWM excitation added to the controller's output [default: on]; `off` ignores
    /// --excitation-steps and --excitation-noise.
    #[arg(long, value_enum)]
    pub excitation: Option<Switch>,
    /// Half-range of the excitation's random step levels, PWM [default: 2].
    #[arg(long, value_name = "PWM", allow_negative_numbers = true)]
    pub excitation_steps: Option<f64>,
    /// Standard deviation of the excitation's band-limited noise, PWM [default: 1].
    #[arg(long, value_name = "PWM", allow_negative_numbers = true)]
    pub excitation_noise: Option<f64>,
    /// Hold length of a step level, MIN:MAX control steps [default: 2:10].
    #[arg(long, value_name = "MIN:MAX")]
    pub excitation_hold: Option<HoldArg>,
    /// Cut-off of the noise's low-pass, Hz in (0, 25) [default: 5].
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    pub excitation_cutoff: Option<f64>,
    /// Excitation starts at this time, s [default: 2, after the PID's bias calibration].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub excitation_start: Option<f64>,
    /// Gyro noise and sensor errors [default: on].
    #[arg(long, value_enum)]
    pub noise: Option<Switch>,
    /// White gyro noise alone, overrides --noise [default: as --noise].
    #[arg(long, value_enum)]
    pub white_noise: Option<Switch>,
    /// Gyro sensor errors alone (turn-on bias, scale factor, drift), overrides --noise
    /// [default: as --noise].
    #[arg(long, value_enum)]
    pub sensor_errors: Option<Switch>,
    /// Own random draws per condition: each run's draws come from a hash of its seed and
    /// condition; `off` uses the seed itself, so runs with one seed share noise, phase,
    /// jitter and excitation across conditions [default: on].
    #[arg(long, value_enum)]
    pub decorrelate: Option<Switch>,
    /// The EM-MPC's options (config section `[em-mpc]`).
    #[command(flatten)]
    #[serde(skip)]
    pub em_mpc: super::em_mpc::EmMpcArgs,
}

/// Options of `tune-pid` (and the `[tune-pid]` config section).
#[derive(Debug, Clone, Default, Args, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct TuneArgs {
    /// Vibration amplitude, deg, in [0, 90] [default: 8].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub amplitude: Option<f64>,
    /// Vibration frequency, Hz, in [0, 50] [default: 4.8].
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    pub frequency: Option<f64>,
    /// Seeds averaged over, comma-separated, at most 100 [default: 1,2,3].
    #[arg(long, value_name = "S,...", value_delimiter = ',')]
    pub seeds: Option<Vec<u64>>,
    /// Duration of each run, s, in (5, 3600] [default: 14].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Gyro noise and sensor errors [default: on].
    #[arg(long, value_enum)]
    pub noise: Option<Switch>,
    /// White gyro noise alone, overrides --noise [default: as --noise].
    #[arg(long, value_enum)]
    pub white_noise: Option<Switch>,
    /// Gyro sensor errors alone (turn-on bias, scale factor, drift), overrides --noise
    /// [default: as --noise].
    #[arg(long, value_enum)]
    pub sensor_errors: Option<Switch>,
    /// Coarse grid of Kp, comma-separated; the three grids make at most 10000 points
    /// [default: 0.25,0.5,1,2,4].
    #[arg(
        long,
        value_name = "G,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub kp_grid: Option<Vec<f64>>,
    /// Coarse grid of Ki, comma-separated [default: 0.0625,0.25,1,4].
    #[arg(
        long,
        value_name = "G,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub ki_grid: Option<Vec<f64>>,
    /// Coarse grid of Kd, comma-separated [default: 0.045,0.09,0.18,0.36].
    #[arg(
        long,
        value_name = "G,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub kd_grid: Option<Vec<f64>>,
    /// Most gain sets the refinement after the grid may evaluate, at most 10000
    /// [default: 100].
    #[arg(long, value_name = "N")]
    pub budget: Option<usize>,
    /// Largest accepted saturated fraction of the PWM, per seed [default: 0.01].
    #[arg(long, value_name = "FRACTION", allow_negative_numbers = true)]
    pub max_saturation: Option<f64>,
    /// First multiplicative step of the refinement, > 1 [default: 2].
    #[arg(long, value_name = "FACTOR", allow_negative_numbers = true)]
    pub initial_step: Option<f64>,
    /// The refinement stops below this step factor, > 1 [default: 1.02].
    #[arg(long, value_name = "FACTOR", allow_negative_numbers = true)]
    pub min_step: Option<f64>,
    /// An |angle| above this in the metric window marks gains unstable, deg [default: 20].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub divergence_angle: Option<f64>,
    /// Largest accepted ratio of the mean |theta| in the window's last quarter to its first
    /// quarter [default: 2].
    #[arg(long, value_name = "RATIO", allow_negative_numbers = true)]
    pub growth_ratio: Option<f64>,
    /// Start of the metric window (exclusive), s [default: 5].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub metric_start: Option<f64>,
    /// End of the metric window (inclusive), s [default: 14].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub metric_end: Option<f64>,
    /// Print the outcome as one JSON object on the last line of stdout.
    #[arg(long)]
    #[serde(default)]
    pub json: bool,
}
