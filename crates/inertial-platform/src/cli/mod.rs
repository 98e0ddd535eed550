//! The `inertial-platform` command: [`args`] (clap), [`config`] (the TOML file), [`error`] and
//! the commands, which merge command line > config file > defaults, check every value
//! and the output directory before any work, then run and report.

/// `eprintln!` that cannot fail the run: a line for stderr (a note, a progress line, the
/// files written) is dropped when stderr is closed or full, where `eprintln!` would panic
/// (`inertial-platform ... 2>&1 | head -1` ended with exit 101).
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}
pub(crate) use note;

pub mod args;
mod collect;
pub mod config;
pub mod em_mpc;
pub mod error;
pub mod faults;
pub mod generalisation;
pub mod identify;
#[cfg(feature = "plots")]
pub mod reproduce;
mod simulate;
mod tune_pid;

use std::io::{IsTerminal, Write};
use std::path::Path;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

pub use args::Cli;
use args::{Command, Switch};
pub use collect::collect_settings;
use config::ConfigFile;
pub use error::CliError;
pub use simulate::simulate_settings;
pub use tune_pid::tune_settings;

use crate::control::{MetricWindow, PidGains};
use crate::experiments::{ControllerKind, ControllerSpec};
use crate::plant::NoiseSettings;
use crate::report::OutputDir;
use args::ControllerArg;

/// Name of the trajectory files written by `simulate --out` (`.csv`, `.svg`, `.png`).
pub const TRAJECTORY_STEM: &str = "trajectory";
/// Name of the data file written by `collect`.
pub const DATASET_FILE: &str = "dataset.csv";
/// Name of the metadata file written by `collect`.
pub const METADATA_FILE: &str = "metadata.json";

/// The largest `--threads` (or config `threads`) accepted.
pub const MAX_THREADS: usize = 512;

/// Runs the parsed command line; human-readable output goes to `out` (stdout), progress and
/// notes to stderr.
///
/// # Errors
/// [`CliError`]; see [`CliError::exit_code`].
pub fn run(cli: Cli, out: &mut dyn Write) -> Result<(), CliError> {
    let config = match &cli.config {
        Some(path) => ConfigFile::read(path)?,
        None => ConfigFile::default(),
    };
    if let Some(threads) = cli.threads.or(config.threads) {
        if threads == 0 {
            return Err(CliError::InvalidValue {
                option: "--threads".to_owned(),
                value: "0".to_owned(),
                rule: "must be >= 1".to_owned(),
            });
        }
        // Results do not depend on the thread count, so a count beyond any machine's cores
        // buys nothing and costs the spawning: a 4 s PID run (0.03 s) took 0.7 s with 512
        // threads, 37 s with 4096, and did not end within 120 s with 100000.
        if threads > MAX_THREADS {
            return Err(CliError::InvalidValue {
                option: "--threads".to_owned(),
                value: threads.to_string(),
                rule: format!("must be at most {MAX_THREADS}"),
            });
        }
        // Fails only if a pool already exists (a second call in one process): keep that one.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global();
    }
    let io = |e: std::io::Error| {
        CliError::Report(crate::report::ReportError::Io {
            action: "cannot write to",
            path: "stdout".into(),
            source: e,
        })
    };
    match cli.command {
        Command::Simulate(args) => simulate::run(args, config, out).map_err(|e| e.or_io(io)),
        Command::Collect(args) => collect::run(args, config, out).map_err(|e| e.or_io(io)),
        Command::TunePid(args) => tune_pid::run(args, config, out).map_err(|e| e.or_io(io)),
        Command::Identify(args) => identify::run(args, config, out).map_err(|e| e.or_io(io)),
        Command::Faults(args) => faults::run(args, config, out).map_err(|e| e.or_io(io)),
        Command::Generalisation(args) => {
            generalisation::run(args, config, out).map_err(|e| e.or_io(io))
        }
        #[cfg(feature = "plots")]
        Command::Reproduce(args) => reproduce::run(args, out).map_err(|e| e.or_io(io)),
    }
}

/// The command's text output (stdout) ending quietly when its reader goes away: once a write
/// fails with a broken pipe (`inertial-platform ... | head -1`), the rest of the text is
/// dropped and the command carries on, so its files are still written and the exit status is
/// the run's (`EXIT_STATUS`). Any other write error (a full disk) is returned as before.
#[derive(Debug)]
pub struct TextOutput<W> {
    inner: W,
    closed: bool,
}

impl<W: Write> TextOutput<W> {
    /// Writes to `inner` until its reader goes away.
    pub fn new(inner: W) -> Self {
        Self {
            inner,
            closed: false,
        }
    }

    fn unless_closed(&mut self, result: std::io::Result<()>) -> std::io::Result<()> {
        match result {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
                self.closed = true;
                Ok(())
            }
            other => other,
        }
    }
}

impl<W: Write> Write for TextOutput<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.closed {
            return Ok(buf.len());
        }
        match self.inner.write(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
                self.closed = true;
                Ok(buf.len())
            }
            other => other,
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if self.closed {
            return Ok(());
        }
        let result = self.inner.flush();
        self.unless_closed(result)
    }
}

/// An error of a command or of writing its text output.
pub(crate) enum Failure {
    Cli(CliError),
    Stdout(std::io::Error),
}

impl Failure {
    fn or_io(self, io: impl Fn(std::io::Error) -> CliError) -> CliError {
        match self {
            Self::Cli(e) => e,
            Self::Stdout(e) => io(e),
        }
    }
}

impl From<CliError> for Failure {
    fn from(e: CliError) -> Self {
        Self::Cli(e)
    }
}

impl From<std::io::Error> for Failure {
    fn from(e: std::io::Error) -> Self {
        Self::Stdout(e)
    }
}

impl From<crate::report::ReportError> for Failure {
    fn from(e: crate::report::ReportError) -> Self {
        Self::Cli(e.into())
    }
}

/// The noise settings from `--noise` (both sources), then `--white-noise` and
/// `--sensor-errors` (one each).
pub(crate) fn noise_of(
    both: Option<Switch>,
    white_noise: Option<Switch>,
    sensor_errors: Option<Switch>,
) -> NoiseSettings {
    let mut noise = match both {
        Some(Switch::Off) => NoiseSettings::OFF,
        _ => NoiseSettings::ON,
    };
    if let Some(white) = white_noise {
        noise.white_noise = white.is_on();
    }
    if let Some(errors) = sensor_errors {
        noise.sensor_errors = errors.is_on();
    }
    noise
}

pub(crate) fn gains_of(
    kp: Option<f64>,
    ki: Option<f64>,
    kd: Option<f64>,
    base: PidGains,
) -> PidGains {
    PidGains {
        kp: kp.unwrap_or(base.kp),
        ki: ki.unwrap_or(base.ki),
        kd: kd.unwrap_or(base.kd),
    }
}

/// The metric window from `--metric-start` / `--metric-end` (command line over config file),
/// `base` where neither gives one.
pub(crate) fn metric_window_of(
    start_s: Option<f64>,
    end_s: Option<f64>,
    base: MetricWindow,
) -> MetricWindow {
    MetricWindow {
        start_s: start_s.unwrap_or(base.start_s),
        end_s: end_s.unwrap_or(base.end_s),
    }
}

/// The controller a command runs, from its options (command line over config file): PID with
/// the default gains and the default hold command wherever nothing is given.
pub(crate) fn controller_of(
    kind: Option<ControllerArg>,
    kp: Option<f64>,
    ki: Option<f64>,
    kd: Option<f64>,
    hold_pwm: Option<f64>,
) -> ControllerSpec {
    ControllerSpec {
        kind: kind.map_or(ControllerKind::Pid, ControllerKind::from),
        gains: gains_of(kp, ki, kd, PidGains::default()),
        hold_pwm: hold_pwm.unwrap_or(ControllerSpec::default().hold_pwm),
    }
}

/// Checks the output directory before any work (a failure is bad input,
/// [`CliError::Unusable`]).
pub(crate) fn prepare_out(path: Option<&Path>) -> Result<Option<OutputDir>, CliError> {
    path.map(OutputDir::prepare)
        .transpose()
        .map_err(CliError::Unusable)
}

/// Refuses the command-line options of a controller other than the one `kind` runs, which
/// the run would ignore (`simulate --model DIR` ran the PID): the EM-MPC's options need
/// `--controller em-mpc`, `--pwm` needs `--controller hold`, the PID gains a controller with
/// a PID (`pid`, or `em-mpc` for its PID before the lock). The config file's `[em-mpc]`
/// section is shared with `faults` and `generalisation`, so only the command line counts.
pub(crate) fn check_controller_options(
    kind: ControllerKind,
    em_mpc: &em_mpc::EmMpcArgs,
    pwm: Option<f64>,
    gains: [(&str, Option<f64>); 3],
) -> Result<(), CliError> {
    let conflict = |option: String, needs: &str| {
        Err(CliError::Conflict {
            option,
            needs: needs.to_owned(),
        })
    };
    if kind != ControllerKind::EmMpc
        && let Some(option) = em_mpc.first_given()
    {
        return conflict(format!("--{option}"), "--controller em-mpc");
    }
    if kind != ControllerKind::Hold && pwm.is_some() {
        return conflict("--pwm".to_owned(), "--controller hold");
    }
    if kind == ControllerKind::Hold
        && let Some((name, _)) = gains.iter().find(|(_, value)| value.is_some())
    {
        return conflict(format!("--{name}"), "--controller pid or em-mpc");
    }
    Ok(())
}

/// A progress bar on stderr, hidden when stderr is not a terminal.
pub(crate) fn progress_bar(total: usize, unit: &str) -> ProgressBar {
    let target = if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(total as u64), target);
    let template = format!("{{bar:40}} {{pos}}/{{len}} {unit}, {{elapsed}} (eta {{eta}})");
    if let Ok(style) = ProgressStyle::with_template(&template) {
        bar.set_style(style);
    }
    bar
}
