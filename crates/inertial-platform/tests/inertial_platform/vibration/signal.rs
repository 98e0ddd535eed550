//! Test-signal generator: the base gyro of plant.md, written from the spec for these tests only.
//! An independent second source of base-gyro signals beside the simulator's (`y_p + y_b`), so
//! the accuracy tests do not rest on the simulator alone.

use std::f64::consts::{PI, SQRT_2, TAU};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Control step, s.
pub const STEP_S: f64 = 0.02;
/// Gyro samples per control step (1 kHz).
const SAMPLES_PER_STEP: usize = 20;
const GYRO_DT_S: f64 = STEP_S / SAMPLES_PER_STEP as f64;
/// Quiet period before the vibration starts, s.
pub const QUIET_S: f64 = 2.0;
/// Ramp-in duration, s.
pub const RAMP_S: f64 = 1.0;
const QUANTUM_DPS: f64 = 1.0 / 65.5;

/// One piece of the vibration: from `start_s` on, amplitude `amplitude_deg` at `frequency_hz`
/// (the phase runs on continuously across pieces).
#[derive(Debug, Clone, Copy)]
pub struct Piece {
    pub start_s: f64,
    pub amplitude_deg: f64,
    pub frequency_hz: f64,
}

/// What to generate.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Pieces in time order; the first starts at `QUIET_S`.
    pub pieces: Vec<Piece>,
    pub duration_s: f64,
    pub seed: u64,
    pub noise: bool,
    pub sensor_errors: bool,
    /// Phase of the base angle at `QUIET_S`; drawn uniformly in `[0, 2 pi)` when `None`.
    pub phase_rad: Option<f64>,
}

impl Scenario {
    /// Steady vibration `(A, f)` after the quiet period and ramp, noise and sensor errors on.
    pub fn steady(amplitude_deg: f64, frequency_hz: f64, seed: u64) -> Self {
        Self {
            pieces: vec![Piece {
                start_s: QUIET_S,
                amplitude_deg,
                frequency_hz,
            }],
            duration_s: 14.0,
            seed,
            noise: true,
            sensor_errors: true,
            phase_rad: None,
        }
    }

    /// `(A1, f1)` switching to `(A2, f2)` at `change_s`.
    pub fn step_change(first: (f64, f64), second: (f64, f64), change_s: f64, seed: u64) -> Self {
        let mut scenario = Self::steady(first.0, first.1, seed);
        scenario.pieces.push(Piece {
            start_s: change_s,
            amplitude_deg: second.0,
            frequency_hz: second.1,
        });
        scenario
    }
}

/// The generated signal, one entry per control step k, at `t = STEP_S * (k + 1)` (the reading
/// the controller gets after step k).
#[derive(Debug, Clone)]
pub struct Trace {
    pub scenario: Scenario,
    /// Random phase of the base angle at t = QUIET_S.
    pub phase_rad: f64,
    pub scale_factor_error: f64,
    pub bias_dps: f64,
    /// Base-gyro reading `y_p + y_b`, deg/s.
    pub readings_dps: Vec<f64>,
}

fn ramp(tau: f64) -> (f64, f64) {
    if tau <= 0.0 {
        (0.0, 0.0)
    } else if tau < RAMP_S {
        let r = tau / RAMP_S;
        (
            3.0 * r * r - 2.0 * r * r * r,
            (6.0 * r - 6.0 * r * r) / RAMP_S,
        )
    } else {
        (1.0, 0.0)
    }
}

impl Trace {
    pub fn generate(scenario: &Scenario) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(scenario.seed);
        let unit = Normal::new(0.0, 1.0).expect("unit normal");
        // Draw order of plant.md restricted to the base channel: phase, bias0, sf, then per
        // step the white-noise samples and the Gauss-Markov update.
        let drawn_phase = rng.random_range(0.0..TAU);
        let phase_rad = scenario.phase_rad.unwrap_or(drawn_phase);
        let bias_dps = 0.1 * unit.sample(&mut rng);
        let scale_factor_error = 0.01 * unit.sample(&mut rng);
        let (bias_dps, scale_factor_error) = if scenario.sensor_errors {
            (bias_dps, scale_factor_error)
        } else {
            (0.0, 0.0)
        };
        let mut trace = Self {
            scenario: scenario.clone(),
            phase_rad,
            scale_factor_error,
            bias_dps,
            readings_dps: Vec::new(),
        };

        let k = (PI * 42.0 / 1000.0).tan();
        let norm = 1.0 / (1.0 + SQRT_2 * k + k * k);
        let (c0, c1, c2) = (k * k * norm, 2.0 * k * k * norm, k * k * norm);
        let a1 = 2.0 * (k * k - 1.0) * norm;
        let a2 = (1.0 - SQRT_2 * k + k * k) * norm;
        let (mut r1, mut r2, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0);

        let gm_a = (-STEP_S / 100.0f64).exp();
        let mut drift = 0.0;
        let white_sd = 0.005 * 1000.0f64.sqrt();
        let steps = (scenario.duration_s / STEP_S).round() as usize;
        for step in 0..steps {
            let w = unit.sample(&mut rng);
            if scenario.sensor_errors {
                drift = gm_a * drift + 0.005 * (1.0 - gm_a * gm_a).sqrt() * w;
            }
            let mut y = 0.0;
            for sample in 0..SAMPLES_PER_STEP {
                let t = (step * SAMPLES_PER_STEP + sample + 1) as f64 * GYRO_DT_S;
                let n = white_sd * unit.sample(&mut rng);
                let noise = if scenario.noise { n } else { 0.0 };
                let r = (1.0 + scale_factor_error) * trace.rate(t) + bias_dps + drift + noise;
                y = c0 * r + c1 * r1 + c2 * r2 - a1 * y1 - a2 * y2;
                (r2, r1, y2, y1) = (r1, r, y1, y);
            }
            let quantised = QUANTUM_DPS * (y / QUANTUM_DPS).round();
            trace.readings_dps.push(quantised.clamp(-500.0, 500.0));
        }
        trace
    }

    /// Index of the piece active at `t` and the base-angle phase argument `Phi(t)`.
    fn piece_at(&self, t: f64) -> (Piece, f64) {
        let pieces = &self.scenario.pieces;
        let mut phase = self.phase_rad;
        let mut current = pieces[0];
        for next in &pieces[1..] {
            if t < next.start_s {
                break;
            }
            phase += TAU * current.frequency_hz * (next.start_s - current.start_s);
            current = *next;
        }
        let elapsed = (t - current.start_s).max(0.0);
        (current, phase + TAU * current.frequency_hz * elapsed)
    }

    /// True base angle, deg.
    pub fn angle(&self, t: f64) -> f64 {
        let (piece, phase) = self.piece_at(t);
        ramp(t - QUIET_S).0 * piece.amplitude_deg * phase.sin()
    }

    /// True base rate, deg/s: the analytic derivative within a piece.
    pub fn rate(&self, t: f64) -> f64 {
        let (piece, phase) = self.piece_at(t);
        let (e, de) = ramp(t - QUIET_S);
        piece.amplitude_deg * (de * phase.sin() + e * TAU * piece.frequency_hz * phase.cos())
    }

    /// Time of reading `k`.
    pub fn time(k: usize) -> f64 {
        (k + 1) as f64 * STEP_S
    }

    /// The `len` readings whose last one is taken at `t_s`.
    pub fn window_ending_at(&self, t_s: f64, len: usize) -> &[f64] {
        let last = (t_s / STEP_S).round() as usize - 1;
        &self.readings_dps[last + 1 - len..=last]
    }
}
