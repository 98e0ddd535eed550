//! A seeded PWM excitation added to a controller's output while collecting data, so the data
//! cover commands the controller alone would not give.
//!
//! The signal is the sum of random steps (a level uniform in `[-a, a]`, held for a random
//! number of control steps) and band-limited Gaussian noise (white noise through a first-order
//! low-pass, scaled to the requested standard deviation).
//!
//! ```
//! use inertial_platform::experiments::excitation::{ExcitationSettings, ExcitationSignal};
//!
//! let mut signal = ExcitationSignal::new(ExcitationSettings::default(), 7)?;
//! let first: Vec<f64> = (0..300).map(|k| signal.next(k)).collect();
//! signal.reset(7);
//! let again: Vec<f64> = (0..300).map(|k| signal.next(k)).collect();
//! assert_eq!(first, again); // seeded: the same seed gives the same signal
//! assert!(first[..100].iter().all(|&x| x == 0.0)); // silent before `start_s` (2 s)
//! # Ok::<(), inertial_platform::Error>(())
//! ```

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::control::{ControlOutput, Controller, FallbackCounts, Measurement, MeasurementNeeds};
use crate::error::{Result, check};
use crate::plant::{CONTROL_STEP_S, PWM_MAX, PWM_MIN};

/// The random stream of the excitation generator (the simulator uses stream 0 of the same
/// seed, so the two never share draws).
pub const EXCITATION_STREAM: u64 = 1;

/// Settings of the excitation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExcitationSettings {
    /// Half-range of the random step levels, PWM (0 = no steps). Default 2.
    pub step_amplitude_pwm: f64,
    /// Fewest control steps a level is held (>= 1). Default 2.
    pub step_hold_min: usize,
    /// Most control steps a level is held (>= `step_hold_min`). Default 10.
    pub step_hold_max: usize,
    /// Standard deviation of the band-limited noise, PWM (0 = no noise). Default 1.
    pub noise_amplitude_pwm: f64,
    /// Cut-off of the first-order low-pass that shapes the noise, Hz, in (0, 25). Default 5.
    pub noise_cutoff_hz: f64,
    /// The excitation is added to steps with `t_k >= start_s`, s. Default 2 (after the PID's
    /// bias calibration, which ends at 1.9 s).
    pub start_s: f64,
}

impl Default for ExcitationSettings {
    fn default() -> Self {
        Self {
            step_amplitude_pwm: 2.0,
            step_hold_min: 2,
            step_hold_max: 10,
            noise_amplitude_pwm: 1.0,
            noise_cutoff_hz: 5.0,
            start_s: 2.0,
        }
    }
}

impl ExcitationSettings {
    /// No excitation (both amplitudes 0, the rest default).
    pub fn off() -> Self {
        Self {
            step_amplitude_pwm: 0.0,
            noise_amplitude_pwm: 0.0,
            ..Self::default()
        }
    }

    /// Whether the signal is identically zero.
    pub fn is_off(&self) -> bool {
        self.step_amplitude_pwm == 0.0 && self.noise_amplitude_pwm == 0.0
    }

    /// Checks: amplitudes finite and in [0, 10]; `1 <= step_hold_min <= step_hold_max`;
    /// `noise_cutoff_hz` in (0, 25) (the Nyquist frequency of the 50 Hz control rate);
    /// `start_s` finite and >= 0.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming `excitation.<field>`.
    pub fn validate(&self) -> Result<()> {
        check::non_negative("excitation.step_amplitude_pwm", self.step_amplitude_pwm)?;
        check::require(
            self.step_amplitude_pwm <= 10.0,
            "excitation.step_amplitude_pwm",
            self.step_amplitude_pwm,
            "must be <= 10 (half the PWM range)",
        )?;
        check::non_negative("excitation.noise_amplitude_pwm", self.noise_amplitude_pwm)?;
        check::require(
            self.noise_amplitude_pwm <= 10.0,
            "excitation.noise_amplitude_pwm",
            self.noise_amplitude_pwm,
            "must be <= 10 (half the PWM range)",
        )?;
        check::require(
            self.step_hold_min >= 1,
            "excitation.step_hold_min",
            self.step_hold_min as f64,
            "must be >= 1",
        )?;
        check::require(
            self.step_hold_max >= self.step_hold_min,
            "excitation.step_hold_max",
            self.step_hold_max as f64,
            "must be >= excitation.step_hold_min",
        )?;
        check::positive("excitation.noise_cutoff_hz", self.noise_cutoff_hz)?;
        check::below(
            "excitation.noise_cutoff_hz",
            self.noise_cutoff_hz,
            0.5 / CONTROL_STEP_S,
            "must be < 25 Hz (Nyquist of the 50 Hz control rate)",
        )?;
        check::non_negative("excitation.start_s", self.start_s)
    }
}

/// The excitation signal of one run.
///
/// Draw order per active step: when a new level starts, its value (uniform in [-1, 1)) then its
/// hold length (uniform integer in `[step_hold_min, step_hold_max]`); then one standard normal
/// for the noise. Inactive steps draw nothing.
#[derive(Debug, Clone)]
pub struct ExcitationSignal {
    settings: ExcitationSettings,
    rng: ChaCha8Rng,
    level: f64,
    remaining: usize,
    noise: Option<f64>,
    decay: f64,
    innovation: f64,
}

impl ExcitationSignal {
    /// The signal for `settings`, seeded with `seed` (stream [`EXCITATION_STREAM`]).
    ///
    /// # Errors
    /// From [`ExcitationSettings::validate`].
    pub fn new(settings: ExcitationSettings, seed: u64) -> Result<Self> {
        settings.validate()?;
        let decay = (-std::f64::consts::TAU * settings.noise_cutoff_hz * CONTROL_STEP_S).exp();
        let mut signal = Self {
            settings,
            rng: ChaCha8Rng::seed_from_u64(seed),
            level: 0.0,
            remaining: 0,
            noise: None,
            decay,
            innovation: (1.0 - decay * decay).sqrt(),
        };
        signal.reset(seed);
        Ok(signal)
    }

    /// Restarts the signal from `seed`.
    pub fn reset(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.rng.set_stream(EXCITATION_STREAM);
        self.level = 0.0;
        self.remaining = 0;
        self.noise = None;
    }

    /// The offset for control step `k`, PWM. Call it once per step, in order.
    pub fn next(&mut self, k: usize) -> f64 {
        if (k as f64) * CONTROL_STEP_S < self.settings.start_s - 1e-9 {
            return 0.0;
        }
        if self.remaining == 0 {
            let unit: f64 = self.rng.random_range(-1.0..1.0);
            self.level = self.settings.step_amplitude_pwm * unit;
            self.remaining = self
                .rng
                .random_range(self.settings.step_hold_min..=self.settings.step_hold_max);
        }
        self.remaining -= 1;
        let w: f64 = self.rng.sample(StandardNormal);
        // Started from its stationary law: standard deviation 1 from the first active step on.
        let noise = match self.noise {
            None => w,
            Some(previous) => self.decay * previous + self.innovation * w,
        };
        self.noise = Some(noise);
        self.level + self.settings.noise_amplitude_pwm * noise
    }
}

/// A controller with the excitation added to its output (clamped to [40, 60]).
///
/// A faulted output of the inner controller is passed on unchanged.
#[derive(Debug, Clone)]
pub struct Excited<C> {
    inner: C,
    signal: ExcitationSignal,
    seed: u64,
    name: String,
}

impl<C: Controller> Excited<C> {
    /// Adds the excitation of `settings` (seeded with `seed`) to `inner`.
    ///
    /// # Errors
    /// From [`ExcitationSettings::validate`].
    pub fn new(inner: C, settings: ExcitationSettings, seed: u64) -> Result<Self> {
        let name = format!("{}+excitation", inner.name());
        Ok(Self {
            inner,
            signal: ExcitationSignal::new(settings, seed)?,
            seed,
            name,
        })
    }

    /// The wrapped controller.
    pub fn inner(&self) -> &C {
        &self.inner
    }

    fn excite(&mut self, output: ControlOutput, k: usize) -> ControlOutput {
        if output.fault.is_some() {
            return output;
        }
        let pwm = output.pwm + self.signal.next(k);
        ControlOutput {
            pwm: pwm.clamp(PWM_MIN, PWM_MAX),
            ..output
        }
    }
}

impl<C: Controller> Controller for Excited<C> {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.signal.reset(self.seed);
    }

    fn first_command(&mut self) -> ControlOutput {
        let output = self.inner.first_command();
        self.excite(output, 0)
    }

    fn control(&mut self, measurement: &Measurement) -> ControlOutput {
        let output = self.inner.control(measurement);
        self.excite(output, measurement.k)
    }

    fn needs(&self) -> MeasurementNeeds {
        self.inner.needs()
    }

    fn take_over(&mut self, previous_pwm: f64) {
        self.inner.take_over(previous_pwm);
    }

    fn fallback_counts(&self) -> Option<FallbackCounts> {
        self.inner.fallback_counts()
    }

    fn fault_count(&self) -> usize {
        self.inner.fault_count()
    }
}
