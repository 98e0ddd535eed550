//! One interface over the two sources of base-gyro test signals: the simulator of
//! `inertial_platform::plant` and the spec-derived generator of `signal.rs` (which alone can
//! change the vibration mid-run).

use inertial_platform::plant::{BaseMotion, CONTROL_STEP_S, NoiseSettings, Plant};

use super::super::common::simulator;
use super::signal::{Scenario, Trace};

/// A recorded base-gyro signal with the truth behind it. Reading `k` is taken at
/// `t = CONTROL_STEP_S * (k + 1)`.
pub trait BaseGyroRecord {
    /// Where the signal comes from, for messages.
    fn source(&self) -> &'static str;
    /// `y_p + y_b` per control step, deg/s.
    fn readings_dps(&self) -> &[f64];
    /// True base rate at time `t`, deg/s.
    fn rate(&self, t: f64) -> f64;
    /// True base angle at time `t`, deg.
    fn angle(&self, t: f64) -> f64;
    /// The base gyro's scale-factor error.
    fn scale_factor_error(&self) -> f64;
    /// The base gyro's turn-on bias, deg/s.
    fn bias_dps(&self) -> f64;

    /// The `len` readings whose last one is taken at `t_s`.
    fn window_ending_at(&self, t_s: f64, len: usize) -> &[f64] {
        let last = (t_s / CONTROL_STEP_S).round() as usize - 1;
        &self.readings_dps()[last + 1 - len..=last]
    }
}

impl BaseGyroRecord for Trace {
    fn source(&self) -> &'static str {
        "spec generator"
    }
    fn readings_dps(&self) -> &[f64] {
        &self.readings_dps
    }
    fn rate(&self, t: f64) -> f64 {
        Trace::rate(self, t)
    }
    fn angle(&self, t: f64) -> f64 {
        Trace::angle(self, t)
    }
    fn scale_factor_error(&self) -> f64 {
        self.scale_factor_error
    }
    fn bias_dps(&self) -> f64 {
        self.bias_dps
    }
}

/// A run of the reference simulator with the PWM held at 50 (the base gyro does not depend on
/// the controller).
pub struct SimulatedRun {
    readings_dps: Vec<f64>,
    motion: BaseMotion,
    scale_factor_error: f64,
    bias_dps: f64,
}

impl SimulatedRun {
    pub fn new(amplitude_deg: f64, frequency_hz: f64, seed: u64, noise: NoiseSettings) -> Self {
        let mut sim = simulator(amplitude_deg, frequency_hz, noise, seed);
        let readings_dps = (0..700)
            .map(|_| sim.step(50.0).expect("finite command").base_rate())
            .collect();
        let (bias_dps, scale_factor_error, _) = sim.gyro_errors()[1];
        Self {
            readings_dps,
            motion: *sim.base_motion(),
            scale_factor_error,
            bias_dps,
        }
    }
}

impl BaseGyroRecord for SimulatedRun {
    fn source(&self) -> &'static str {
        "simulator"
    }
    fn readings_dps(&self) -> &[f64] {
        &self.readings_dps
    }
    fn rate(&self, t: f64) -> f64 {
        self.motion.at(t).rate.to_degrees()
    }
    fn angle(&self, t: f64) -> f64 {
        self.motion.at(t).angle.to_degrees()
    }
    fn scale_factor_error(&self) -> f64 {
        self.scale_factor_error
    }
    fn bias_dps(&self) -> f64 {
        self.bias_dps
    }
}

/// Both sources for one steady condition with noise and, if `sensor_errors`, sensor errors.
pub fn both_sources(
    amplitude_deg: f64,
    frequency_hz: f64,
    seed: u64,
    sensor_errors: bool,
) -> [Box<dyn BaseGyroRecord>; 2] {
    let mut scenario = Scenario::steady(amplitude_deg, frequency_hz, seed);
    scenario.sensor_errors = sensor_errors;
    let noise = NoiseSettings {
        white_noise: true,
        sensor_errors,
    };
    [
        Box::new(SimulatedRun::new(amplitude_deg, frequency_hz, seed, noise)),
        Box::new(Trace::generate(&scenario)),
    ]
}
