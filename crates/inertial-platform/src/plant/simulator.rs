//! The reference simulator of the platform on its vibrating base.
//!
//! # Random draws
//! One [`ChaCha8Rng`] seeded with [`ChaCha8Rng::seed_from_u64`] per run; normals come from
//! [`StandardNormal`], the phase from a uniform `f64` in [0, 1) times 2 pi. The order is the
//! reference model's: at (re)start the phase, `bias0_p`, `bias0_b`, `sf_p`, `sf_b` (always all
//! five, so switching something off or fixing the phase does not shift the later draws); then
//! per control step 20 white-noise pairs (sample 1 platform, sample 1 base, sample 2 platform,
//! ...) followed by the two Gauss-Markov updates (platform, then base). Per-step draws of a
//! source that is switched off are skipped. The numpy reference uses another generator, so noisy
//! runs agree with it statistically, not bit for bit; noise-free runs agree to rounding.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::base::{BaseCursor, BaseMotion, VibrationCondition};
use super::dynamics::{BaseSample, Model, State};
use super::gyro::{ButterworthCoefficients, GYRO_RATE_HZ, GyroChannel, quantise};
use super::params::PlantParams;
use super::{
    CONTROL_STEP_S, GyroReadings, PWM_MAX, PWM_MIN, PWM_NEUTRAL, Plant, PlantTruth, ReadingLimits,
    SUBSTEP_S, SUBSTEPS, SUBSTEPS_PER_GYRO_SAMPLE,
};
use crate::error::{Error, Result};

/// Gyro samples per control step.
const SAMPLES_PER_STEP: usize = SUBSTEPS / SUBSTEPS_PER_GYRO_SAMPLE;

/// Which random error sources are on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseSettings {
    /// White noise on every gyro sample. Default `true`.
    pub white_noise: bool,
    /// Turn-on bias, scale-factor error and Gauss-Markov drift. Default `true`.
    pub sensor_errors: bool,
}

impl Default for NoiseSettings {
    fn default() -> Self {
        Self {
            white_noise: true,
            sensor_errors: true,
        }
    }
}

impl NoiseSettings {
    /// Everything off: the deterministic setting of the golden files.
    pub const OFF: Self = Self {
        white_noise: false,
        sensor_errors: false,
    };
    /// Everything on (the default).
    pub const ON: Self = Self {
        white_noise: true,
        sensor_errors: true,
    };
}

/// The simulated platform; implements [`Plant`].
///
/// ```
/// use inertial_platform::plant::{NoiseSettings, Plant, PlantParams, Simulator, VibrationCondition};
///
/// let condition = VibrationCondition::new(8.0, 4.8).with_phase(0.0);
/// let mut sim = Simulator::new(PlantParams::default(), condition, NoiseSettings::OFF, 1)?;
/// let readings = sim.step(50.0)?;
/// assert!(readings.y_p.abs() < 1.0);
/// assert_eq!(sim.truth().unwrap().substep_angles_deg.len(), 200);
/// # Ok::<(), inertial_platform::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct Simulator {
    params: PlantParams,
    condition: VibrationCondition,
    noise: NoiseSettings,
    model: Model,
    filter: ButterworthCoefficients,
    latency_substeps: usize,
    white_sd: f64,
    drift_decay: f64,
    drift_innovation_sd: f64,
    rng: ChaCha8Rng,
    base: BaseMotion,
    state: State,
    previous_command: f64,
    steps: usize,
    gyro_platform: GyroChannel,
    gyro_base: GyroChannel,
    white: [f64; 2 * SAMPLES_PER_STEP],
    substep_angles_deg: [f64; SUBSTEPS],
    end_base_angle: f64,
    end_base_rate: f64,
}

impl Simulator {
    /// Validates the settings and builds the simulator at `t = 0`, drawing its random
    /// quantities from `seed`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] naming the first invalid field of `params` or `condition`.
    pub fn new(
        params: PlantParams,
        condition: VibrationCondition,
        noise: NoiseSettings,
        seed: u64,
    ) -> Result<Self> {
        params.validate()?;
        condition.validate()?;
        let drift_decay = (-CONTROL_STEP_S / params.gyro.drift_tau_s).exp();
        let mut sim = Self {
            params,
            condition,
            noise,
            model: Model::new(&params),
            filter: ButterworthCoefficients::low_pass(params.gyro.cutoff_hz, GYRO_RATE_HZ),
            latency_substeps: (params.command_latency_s / SUBSTEP_S).round() as usize,
            white_sd: params.gyro.noise_density * GYRO_RATE_HZ.sqrt(),
            drift_decay,
            drift_innovation_sd: params.gyro.drift_sd * (1.0 - drift_decay * drift_decay).sqrt(),
            rng: ChaCha8Rng::seed_from_u64(seed),
            base: BaseMotion::new(&condition, 0.0),
            state: State::default(),
            previous_command: PWM_NEUTRAL,
            steps: 0,
            gyro_platform: GyroChannel::default(),
            gyro_base: GyroChannel::default(),
            white: [0.0; 2 * SAMPLES_PER_STEP],
            substep_angles_deg: [0.0; SUBSTEPS],
            end_base_angle: 0.0,
            end_base_rate: 0.0,
        };
        sim.reset(seed);
        Ok(sim)
    }

    /// The parameters in use.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// Changes the mechanical and motor parameters from the next step on, keeping the state,
    /// the random stream and the gyros (a scripted change during a run, see
    /// [`PlantSchedule`](super::PlantSchedule)). The gyro parameters and the command latency
    /// are fixed for a run.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] naming the first invalid field, or `gyro` /
    /// `command_latency_s` if they differ from the parameters in use (nothing is changed).
    pub fn set_mechanics(&mut self, params: PlantParams) -> Result<()> {
        params.validate()?;
        crate::error::check::require(
            params.gyro == self.params.gyro,
            "gyro",
            f64::NAN,
            "cannot change during a run",
        )?;
        crate::error::check::require(
            params.command_latency_s == self.params.command_latency_s,
            "command_latency_s",
            params.command_latency_s,
            "cannot change during a run",
        )?;
        self.model = Model::new(&params);
        self.params = params;
        Ok(())
    }

    /// The vibration condition in use (its phase as given, `None` if drawn).
    pub fn condition(&self) -> &VibrationCondition {
        &self.condition
    }

    /// The noise settings in use.
    pub fn noise(&self) -> NoiseSettings {
        self.noise
    }

    /// The base motion of the current run, with its resolved phase.
    pub fn base_motion(&self) -> &BaseMotion {
        &self.base
    }

    /// The drawn sensor errors `(bias0, scale factor, drift)` of the platform and base gyros.
    pub fn gyro_errors(&self) -> [(f64, f64, f64); 2] {
        [&self.gyro_platform, &self.gyro_base].map(|g| (g.bias0, g.scale_factor, g.drift))
    }

    fn normal(&mut self) -> f64 {
        self.rng.sample(StandardNormal)
    }

    fn draw_step_noise(&mut self) {
        if self.noise.white_noise {
            for i in 0..self.white.len() {
                self.white[i] = self.white_sd * self.normal();
            }
        }
        if self.noise.sensor_errors {
            let (wp, wb) = (self.normal(), self.normal());
            let (a, s) = (self.drift_decay, self.drift_innovation_sd);
            self.gyro_platform.drift = a * self.gyro_platform.drift + s * wp;
            self.gyro_base.drift = a * self.gyro_base.drift + s * wb;
        }
    }
}

impl Plant for Simulator {
    fn step(&mut self, pwm: f64) -> Result<GyroReadings> {
        if !pwm.is_finite() {
            return Err(Error::NonFiniteCommand { value: pwm });
        }
        let command = pwm.clamp(PWM_MIN, PWM_MAX);
        self.draw_step_noise();

        let dt = SUBSTEP_S;
        let drive_previous = self.model.drive(self.previous_command);
        let drive_new = self.model.drive(command);
        let t_k = CONTROL_STEP_S * self.steps as f64;
        let model = self.model;
        let base = self.base;
        // The base at every half substep, walked forward from an exact evaluation at t_k.
        let mut cursor = BaseCursor::new(base, t_k, 0.5 * dt);
        let mut start = model.base_sample(&cursor.kinematics());
        let mut end = start;
        let mut anchor = model.anchor(&self.state, &start);
        for j in 0..SUBSTEPS {
            cursor.advance();
            let mid = model.base_sample_after(&cursor.kinematics(), &start);
            cursor.advance();
            end = model.base_sample_after(&cursor.kinematics(), &mid);
            let du = if j < self.latency_substeps {
                drive_previous
            } else {
                drive_new
            };
            model.substep(&mut self.state, &mut anchor, du, dt, &start, &mid, &end);
            self.substep_angles_deg[j] = self.state.theta.to_degrees();
            if (j + 1) % SUBSTEPS_PER_GYRO_SAMPLE == 0 {
                let n = (j + 1) / SUBSTEPS_PER_GYRO_SAMPLE - 1;
                self.gyro_platform.sample(
                    self.state.omega.to_degrees(),
                    self.white[2 * n],
                    &self.filter,
                );
                self.gyro_base
                    .sample(end.rate.to_degrees(), self.white[2 * n + 1], &self.filter);
            }
            start = end;
        }
        let BaseSample { angle, rate, .. } = end;
        self.end_base_angle = angle;
        self.end_base_rate = rate;
        self.previous_command = command;
        self.steps += 1;

        let gyro = &self.params.gyro;
        let y_p = quantise(self.gyro_platform.filtered(), gyro);
        let y_base = quantise(self.gyro_base.filtered(), gyro);
        // A diverging integration (extreme parameters) must stop the run, not leak NaN.
        let step = self.steps - 1;
        for (quantity, value) in [
            ("theta", self.state.theta),
            ("omega", self.state.omega),
            ("current", self.state.current),
            ("bristle", self.state.bristle),
            ("theta_base", angle),
            ("y_p", y_p),
            ("y_b", y_base),
        ] {
            if !value.is_finite() {
                return Err(Error::NonFiniteState {
                    step,
                    quantity,
                    value,
                });
            }
        }
        Ok(GyroReadings {
            y_p,
            y_b: y_base - y_p,
        })
    }

    fn steps_taken(&self) -> usize {
        self.steps
    }

    fn reset(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        let phase_draw = std::f64::consts::TAU * self.rng.random::<f64>();
        let draws: [f64; 4] = std::array::from_fn(|_| self.normal());
        let phase = self.condition.phase_rad.unwrap_or(phase_draw);
        self.base = BaseMotion::new(&self.condition, phase);
        self.state = State::default();
        self.previous_command = PWM_NEUTRAL;
        self.steps = 0;
        self.gyro_platform = GyroChannel::default();
        self.gyro_base = GyroChannel::default();
        if self.noise.sensor_errors {
            let g = &self.params.gyro;
            self.gyro_platform.bias0 = g.bias_sd * draws[0];
            self.gyro_base.bias0 = g.bias_sd * draws[1];
            self.gyro_platform.scale_factor = g.scale_factor_sd * draws[2];
            self.gyro_base.scale_factor = g.scale_factor_sd * draws[3];
        }
        self.white = [0.0; 2 * SAMPLES_PER_STEP];
        self.substep_angles_deg = [0.0; SUBSTEPS];
        self.end_base_angle = 0.0;
        self.end_base_rate = 0.0;
    }

    fn reading_limits(&self) -> Option<ReadingLimits> {
        Some(ReadingLimits {
            gyro_range_dps: self.params.gyro.range,
            base_acceleration_dps2: self.condition.peak_acceleration_dps2(),
        })
    }

    fn truth(&self) -> Option<PlantTruth<'_>> {
        Some(PlantTruth {
            substep_angles_deg: &self.substep_angles_deg,
            theta_deg: self.state.theta.to_degrees(),
            omega_dps: self.state.omega.to_degrees(),
            theta_base_deg: self.end_base_angle.to_degrees(),
            omega_base_dps: self.end_base_rate.to_degrees(),
        })
    }
}
