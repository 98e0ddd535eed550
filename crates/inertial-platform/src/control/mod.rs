//! Controllers: the [`Controller`] trait, the [`Measurement`] every controller receives, the
//! [`Pid`] baseline, a constant [`Hold`], the [`SafetyGuard`] for any controller, and
//! [`run_closed_loop`].
//!
//! Every shipped controller returns a finite PWM in [40, 60]; on a non-finite reading it holds
//! its last safe output and reports a [`Fault`].

pub mod angle_filter;
mod closed_loop;
pub mod compensation;
mod em_mpc;
mod fallback;
mod guard;
mod hold;
pub mod innovation;
mod measurement;
mod pid;

pub use angle_filter::{AngleFilter, AngleFilterSettings, AngleFilterStats};
pub use closed_loop::{
    MAX_DURATION_S, MetricWindow, RunMetrics, RunOutput, RunSettings, StepRecord, run_closed_loop,
};
pub use compensation::{
    AdaptiveCoefficients, AdaptiveCompensationStats, CompensationKind, CompensationSettings,
    PlatformDynamics, TrialBlock, TrialStats,
};
pub use em_mpc::{
    AngleCost, BoundHandling, EmMpc, EmMpcError, EmMpcPreset, EmMpcSettings, EmMpcStats,
    HoldCommand, MAX_HORIZON, MAX_SAMPLES,
};
pub use fallback::{
    Action, Fallback, FallbackCounts, FallbackSettings, ReadingUse, Supervisor, Verdict, reading_ok,
};
pub use guard::SafetyGuard;
pub use hold::Hold;
pub use measurement::{
    BASE_ACCELERATION_MARGIN, InconsistentWith, Measurement, MeasurementNeeds, MeasurementPipeline,
    MeasurementSettings, ReadingFault, ReadingFaultKind, ReadingValidation,
};
pub use pid::{Pid, PidGains, PidSettings};

use crate::plant::{PWM_MAX, PWM_MIN, PWM_NEUTRAL};

/// Why a controller did not use its normal output this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum Fault {
    /// A gyro reading was NaN or infinite; the last safe output was held.
    NonFiniteReading,
    /// The control law produced a NaN or infinite value; the last safe output was held.
    NonFiniteOutput,
    /// A finite reading failed the measurement's validation (stuck, missing, an implausible
    /// jump: [`Measurement::reading_fault`]); the last safe output was held.
    BadReading,
    /// The controller's optimisation overran its time budget; its result was not used and the
    /// last safe output was held.
    LateResult,
}

impl Fault {
    /// The name used in reports (and serde): `non-finite-reading`, `non-finite-output`,
    /// `bad-reading`, `late-result`.
    pub fn name(self) -> &'static str {
        match self {
            Self::NonFiniteReading => "non-finite-reading",
            Self::NonFiniteOutput => "non-finite-output",
            Self::BadReading => "bad-reading",
            Self::LateResult => "late-result",
        }
    }
}

/// Which controller made a step's command ([`ControlOutput::source`], recorded per step in
/// [`StepRecord::command_source`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum CommandSource {
    /// The controller's own law; under a supervisor ([`Fallback`], [`EmMpc`]) its primary
    /// (the EM-MPC's optimisation).
    Primary,
    /// A supervisor's fallback (the PID of an [`EmMpc`], the `fallback` of a [`Fallback`]):
    /// at the start, while the primary may not act, and after a hand-over.
    Fallback,
    /// No controller decided: the last safe command (or, for a held EM-MPC, the command it
    /// planned for this step earlier) was held because of a fault ([`ControlOutput::fault`]).
    Hold,
}

impl CommandSource {
    /// The name used in reports (and serde): `primary`, `fallback`, `hold`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Primary => "primary",
            Self::Fallback => "fallback",
            Self::Hold => "hold",
        }
    }
}

/// One control decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// The PWM command; always finite and within [40, 60] for the shipped controllers.
    pub pwm: f64,
    /// Set when the output is a held value because of a fault.
    pub fault: Option<Fault>,
    /// Which controller made the command: [`CommandSource::Hold`] for a held value
    /// ([`ControlOutput::faulted`]), [`CommandSource::Primary`] for a controller's own
    /// output ([`ControlOutput::ok`]), [`CommandSource::Fallback`] for a supervisor's
    /// fallback ([`ControlOutput::from_fallback`]). A wrapper that changes the command keeps
    /// it (`ControlOutput { pwm, ..inner }`).
    pub source: CommandSource,
}

impl ControlOutput {
    /// A normal output of the controller's own law.
    pub fn ok(pwm: f64) -> Self {
        Self {
            pwm,
            fault: None,
            source: CommandSource::Primary,
        }
    }

    /// A normal output of a supervisor's fallback controller.
    pub fn from_fallback(pwm: f64) -> Self {
        Self {
            source: CommandSource::Fallback,
            ..Self::ok(pwm)
        }
    }

    /// A held output because of `fault`.
    pub fn faulted(pwm: f64, fault: Fault) -> Self {
        Self {
            pwm,
            fault: Some(fault),
            source: CommandSource::Hold,
        }
    }
}

/// A feedback law from the measurement of the two gyros to a PWM command.
///
/// The loop calls [`Controller::first_command`] for step 0 (no readings yet), then for
/// `k = 1, 2, ...` [`Controller::control`] with the [`Measurement`] made from the readings
/// returned by step `k - 1` (by a [`MeasurementPipeline`] computing what
/// [`Controller::needs`] asks for).
pub trait Controller {
    /// A short name for reports, e.g. `pid`.
    fn name(&self) -> &str;

    /// Returns to the state before the first step (keeps the settings).
    fn reset(&mut self);

    /// The command for step 0. Default: 50 (zero drive).
    fn first_command(&mut self) -> ControlOutput {
        ControlOutput::ok(PWM_NEUTRAL)
    }

    /// The command for step `measurement.k >= 1` from the measurement of step `k - 1`.
    fn control(&mut self, measurement: &Measurement) -> ControlOutput;

    /// What the measurement must hold besides the gyro angles. Default: nothing more.
    fn needs(&self) -> MeasurementNeeds {
        MeasurementNeeds::default()
    }

    /// Called by a supervisor ([`Fallback`]) when this controller takes over from another
    /// whose last command was `previous_pwm`, so it can start bumpless (e.g. an MPC centring
    /// its input distribution there, the [`Pid`] setting its integrator so that its next
    /// output is `previous_pwm`). Default: nothing.
    fn take_over(&mut self, _previous_pwm: f64) {}

    /// What a supervising [`Fallback`] counted (`None` for a controller that supervises
    /// nothing, the default); reported in [`RunMetrics::fallback`].
    fn fallback_counts(&self) -> Option<FallbackCounts> {
        None
    }

    /// How many outputs were held because of a fault since the last reset.
    fn fault_count(&self) -> usize;

    /// The controller's prediction of the bias-corrected platform rate (deg/s) its last
    /// command will leave at the end of the step, from a model of the platform, if it has
    /// one; the loop hands it to the measurement
    /// ([`MeasurementPipeline::update_predicted`]), which integrates it in place of a bad
    /// platform reading (so a gap does not lose the platform's motion). Default `None`.
    fn predicted_platform_rate(&self) -> Option<f64> {
        None
    }
}

/// `Controller` for a pointer to one (`Box<C>`, `&mut C`): every method forwarded, the
/// provided ones too, so a wrapped controller behaves exactly as itself.
macro_rules! forward_controller {
    ($($pointer:ty),+) => {$(
        impl<C: Controller + ?Sized> Controller for $pointer {
            fn name(&self) -> &str {
                (**self).name()
            }
            fn reset(&mut self) {
                (**self).reset();
            }
            fn first_command(&mut self) -> ControlOutput {
                (**self).first_command()
            }
            fn control(&mut self, measurement: &Measurement) -> ControlOutput {
                (**self).control(measurement)
            }
            fn needs(&self) -> MeasurementNeeds {
                (**self).needs()
            }
            fn take_over(&mut self, previous_pwm: f64) {
                (**self).take_over(previous_pwm);
            }
            fn fallback_counts(&self) -> Option<FallbackCounts> {
                (**self).fallback_counts()
            }
            fn fault_count(&self) -> usize {
                (**self).fault_count()
            }
            fn predicted_platform_rate(&self) -> Option<f64> {
                (**self).predicted_platform_rate()
            }
        }
    )+};
}

forward_controller!(Box<C>, &mut C);

/// Whether `pwm` is a command the plant may receive unchanged.
pub fn is_safe_pwm(pwm: f64) -> bool {
    pwm.is_finite() && (PWM_MIN..=PWM_MAX).contains(&pwm)
}
