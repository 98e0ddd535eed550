//! The platform as the controller sees it (the [`Plant`] trait) and the reference simulator.
//!
//! Submodules map the physics: [`params`] (validated parameters), [`base`] (vibration of the
//! base), `dynamics` (rigid body, cable, unbalance, cogging, LuGre, motor and driver, the RK4
//! substep), [`gyro`] (sensor model and filter) and [`simulator`] (the [`Simulator`], which
//! ties them together with the command latency and the random draws), and [`schedule`]
//! (scripted parameter changes during a run, [`ScheduledSimulator`]), and [`faults`] (sensor
//! faults on a schedule, for any plant: [`FaultyGyros`]). `trig` keeps the
//! substep loop fast: sines are evaluated exactly once per control step and otherwise shifted
//! by their small increments with the angle-addition formulas (exact to rounding; a literal
//! transcription of the model in the tests agrees to about 1e-12 deg).

pub mod base;
mod dynamics;
pub mod faults;
pub mod gyro;
pub mod params;
pub mod schedule;
pub mod simulator;
mod trig;

pub use base::{BaseKinematics, BaseMotion, VibrationCondition};
pub use dynamics::GRAVITY;
pub use faults::{FaultKind, FaultSchedule, FaultyGyros, Intermittent, InvalidFault, SensorFault};
pub use params::{GyroParams, PlantParams};
pub use schedule::{ParameterChange, PlantSchedule, ScheduledSimulator};
pub use simulator::{NoiseSettings, Simulator};

use crate::error::Result;

/// Length of one control step, s.
pub const CONTROL_STEP_S: f64 = 0.02;
/// Integration substeps per control step.
pub const SUBSTEPS: usize = 200;
/// Length of one substep, s.
pub const SUBSTEP_S: f64 = CONTROL_STEP_S / SUBSTEPS as f64;
/// Substeps between two gyro samples (1 kHz).
pub const SUBSTEPS_PER_GYRO_SAMPLE: usize = 10;
/// The valid PWM range; commands are clamped to it.
pub const PWM_MIN: f64 = 40.0;
/// Upper end of the valid PWM range.
pub const PWM_MAX: f64 = 60.0;
/// The PWM value for zero drive.
pub const PWM_NEUTRAL: f64 = 50.0;

/// What a controller reads after each control step, deg/s.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct GyroReadings {
    /// Platform gyro `y_p` (inertial rate of the platform), deg/s.
    pub y_p: f64,
    /// Relative channel `y_b` = base gyro minus platform gyro, deg/s, so `y_p + y_b` is the
    /// base gyro reading.
    pub y_b: f64,
}

impl GyroReadings {
    /// The base gyro reading `y_p + y_b`, deg/s.
    pub fn base_rate(&self) -> f64 {
        self.y_p + self.y_b
    }

    /// Whether both readings are finite.
    pub fn is_finite(&self) -> bool {
        self.y_p.is_finite() && self.y_b.is_finite()
    }
}

/// One of the two gyros.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Gyro {
    /// The platform gyro (`y_p`).
    Platform,
    /// The base gyro (`y_p + y_b`).
    Base,
}

impl Gyro {
    /// Both gyros, platform first.
    pub const BOTH: [Gyro; 2] = [Gyro::Platform, Gyro::Base];

    /// The name used in configs and reports: `platform` or `base`.
    pub fn name(self) -> &'static str {
        match self {
            Gyro::Platform => "platform",
            Gyro::Base => "base",
        }
    }
}

/// Which gyros delivered a new sample in the last step. A real driver knows (a sequence
/// number that did not advance, a data-ready flag that stayed low); on a missing sample the
/// reading repeats the gyro's last value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleFreshness {
    /// The platform gyro sampled anew.
    pub platform: bool,
    /// The base gyro sampled anew.
    pub base: bool,
}

impl SampleFreshness {
    /// Both gyros sampled anew (every step of a healthy plant).
    pub const BOTH: Self = Self {
        platform: true,
        base: true,
    };

    /// Whether `gyro` sampled anew.
    pub fn of(self, gyro: Gyro) -> bool {
        match gyro {
            Gyro::Platform => self.platform,
            Gyro::Base => self.base,
        }
    }
}

impl Default for SampleFreshness {
    fn default() -> Self {
        Self::BOTH
    }
}

/// The true state after the last control step, known only to a simulator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantTruth<'a> {
    /// True platform angle at the end of each substep of the last step, deg (oldest first).
    pub substep_angles_deg: &'a [f64],
    /// Platform angle at the end of the step, deg.
    pub theta_deg: f64,
    /// Platform rate at the end of the step, deg/s.
    pub omega_dps: f64,
    /// Base angle at the end of the step, deg.
    pub theta_base_deg: f64,
    /// Base rate at the end of the step, deg/s.
    pub omega_base_dps: f64,
}

/// What a plant's specification says its gyros can read, for the checks of the measurement
/// pipeline ([`ReadingValidation::covering`](crate::control::ReadingValidation::covering)):
/// a reading beyond these is a fault, one within them must not look like one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReadingLimits {
    /// The gyros' output range: every reading lies within +-this, deg/s.
    pub gyro_range_dps: f64,
    /// The base's largest angular acceleration, deg/s^2 (for a sinusoidal vibration of
    /// amplitude `A` and angular frequency `w`, `A w^2`).
    pub base_acceleration_dps2: f64,
}

/// A platform driven one control step at a time: the simulator, or later a real rig.
///
/// Step `k` covers `[t_k, t_k + 0.02)` s with `t_k = 0.02 k`; [`Plant::step`] applies the PWM
/// command `u_k` and returns the gyro readings at the step's end.
pub trait Plant {
    /// Applies `pwm` (clamped to [40, 60]) for one control step and returns the readings at
    /// its end.
    ///
    /// # Errors
    /// [`Error::NonFiniteCommand`](crate::Error::NonFiniteCommand) for a NaN or infinite
    /// command (the plant state is left unchanged); a real rig may also report I/O errors.
    fn step(&mut self, pwm: f64) -> Result<GyroReadings>;

    /// Number of control steps taken since the last reset (the index of the next step).
    fn steps_taken(&self) -> usize;

    /// Current time `t_k` of the next step, s.
    fn time_s(&self) -> f64 {
        self.steps_taken() as f64 * CONTROL_STEP_S
    }

    /// Returns to the initial state; a simulator redraws its random quantities from `seed`.
    fn reset(&mut self, seed: u64);

    /// The true state after the last step, if the plant knows it (a simulator does).
    fn truth(&self) -> Option<PlantTruth<'_>> {
        None
    }

    /// Which gyros sampled anew in the last step (a missing sample repeats the last
    /// reading). Default: both, always.
    fn sample_freshness(&self) -> SampleFreshness {
        SampleFreshness::BOTH
    }

    /// What its gyros can read (a simulator knows its parameters and vibration; a rig its
    /// data sheet and site). Default: `None`, the validation's own bounds apply.
    fn reading_limits(&self) -> Option<ReadingLimits> {
        None
    }
}
