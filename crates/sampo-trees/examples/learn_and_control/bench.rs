//! The test bench of the `learn_and_control` example: the black box (a DC motor speed loop),
//! the recorded experiments, the validation scores, the tracking task and the PI baseline. A
//! user with a real system has recorded data instead; the learned model and the controller know
//! nothing of the motor's equations.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sampo_core::learned::{FeatureSpec, NarxDynamics, Recording, Regressor, build_training_set};
use sampo_core::{Dynamics, Forecast};

/// Sample time (s).
pub const DT: f64 = 0.01;
/// Input limits (V) and rate limit (V per step).
pub const U_MAX: f64 = 12.0;
pub const RATE: f64 = 4.0;
/// Length of the tracking run (samples).
pub const RUN: usize = 800;
/// Seed of the motor (its noise) in the tracking runs.
pub const SEED_OF_TRACKING_MOTOR: u64 = 2024 + 7;

/// The true plant: a driver with a dead zone (0.8 V) and saturation (10 V), armature
/// inductance, viscous and Coulomb friction, a load torque and measurement noise.
pub struct Motor {
    speed: f64,
    current: f64,
    noise: ChaCha8Rng,
}

impl Motor {
    const RESISTANCE: f64 = 1.0;
    const INDUCTANCE: f64 = 0.05;
    const TORQUE_CONSTANT: f64 = 0.5;
    const INERTIA: f64 = 0.02;
    const VISCOUS: f64 = 0.01;
    const COULOMB: f64 = 0.15;
    const DEAD_ZONE: f64 = 0.8;
    const DRIVER_LIMIT: f64 = 10.0;
    const SUBSTEPS: usize = 10;

    pub fn new(seed: u64) -> Self {
        Self {
            speed: 0.0,
            current: 0.0,
            noise: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// Applies `command` (V) for one sample time against `load` (N m); returns the measured
    /// speed (rad/s).
    pub fn step(&mut self, command: f64, load: f64) -> f64 {
        let drive = (command.abs() - Self::DEAD_ZONE).clamp(0.0, Self::DRIVER_LIMIT);
        let voltage = drive * command.signum();
        let h = DT / Self::SUBSTEPS as f64;
        for _ in 0..Self::SUBSTEPS {
            let back_emf = Self::TORQUE_CONSTANT * self.speed;
            let di = (voltage - Self::RESISTANCE * self.current - back_emf) / Self::INDUCTANCE;
            let torque = Self::TORQUE_CONSTANT * self.current
                - Self::VISCOUS * self.speed
                - Self::COULOMB * (self.speed / 0.05).tanh()
                - load;
            self.current += h * di;
            self.speed += h * torque / Self::INERTIA;
        }
        self.speed + self.noise.random_range(-0.03..0.03)
    }
}

/// Values uniform in `[lo, hi]`, each held for a random number of samples in `hold`.
fn staircase(
    rng: &mut ChaCha8Rng,
    len: usize,
    hold: std::ops::Range<usize>,
    lo: f64,
    hi: f64,
) -> Vec<f64> {
    let mut out = Vec::with_capacity(len);
    while out.len() < len {
        let value = rng.random_range(lo..=hi);
        let n = rng.random_range(hold.clone()).min(len - out.len());
        out.extend(std::iter::repeat_n(value, n));
    }
    out
}

/// A recorded experiment: speed `y(t)`, voltage `u(t)` applied from `t` to `t+1`, load `e(t)`.
pub struct Experiment {
    pub speed: Vec<f64>,
    pub voltage: Vec<f64>,
    pub load: Vec<f64>,
}

impl Experiment {
    /// `len` samples of random staircase voltage and load (seeded) applied to the motor.
    pub fn record(seed: u64, len: usize) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let voltage = staircase(&mut rng, len, 5..40, -U_MAX, U_MAX);
        let load = staircase(&mut rng, len, 50..300, -0.3, 0.3);
        let mut motor = Motor::new(seed ^ 0xabcd);
        let mut speed = vec![0.0; len];
        for t in 0..len - 1 {
            speed[t + 1] = motor.step(voltage[t], load[t]);
        }
        Self {
            speed,
            voltage,
            load,
        }
    }

    pub fn recording(&self) -> Recording<'_> {
        Recording {
            outputs: &self.speed,
            inputs: &self.voltage,
            exogenous: &self.load,
        }
    }
}

/// The speed reference (rad/s) of the tracking run at sample `t`.
pub fn reference(t: usize) -> f64 {
    match t {
        0..50 => 0.0,
        50..250 => 10.0,
        250..450 => -5.0,
        450..650 => 15.0,
        _ => 3.0,
    }
}

/// The load schedule (N m) of the tracking run, known to the controller (its forecast).
pub fn load_schedule(t: usize) -> f64 {
    match t {
        300..550 => 0.25,
        650..750 => -0.2,
        _ => 0.0,
    }
}

/// Runs the motor (seed `seed`) for [`RUN`] samples under `controller(t, measured speed)`;
/// returns the speeds (`RUN + 1`, from 0) and the commands.
pub fn closed_loop<E>(
    seed: u64,
    mut controller: impl FnMut(usize, f64) -> Result<f64, E>,
) -> Result<(Vec<f64>, Vec<f64>), E> {
    let mut motor = Motor::new(seed);
    let mut speed = vec![0.0; RUN + 1];
    let mut inputs = vec![0.0; RUN];
    for t in 0..RUN {
        inputs[t] = controller(t, speed[t])?;
        speed[t + 1] = motor.step(inputs[t], load_schedule(t));
    }
    Ok((speed, inputs))
}

/// The baseline: a PI controller (kp 1.2, ki 12) with the same limits, anti-windup by
/// conditional integration.
pub fn pi_controller() -> impl FnMut(usize, f64) -> Result<f64, std::convert::Infallible> {
    let (kp, ki) = (1.2, 12.0);
    let (mut integral, mut previous) = (0.0, 0.0_f64);
    move |t, speed| {
        let error = reference(t + 1) - speed;
        let raw = kp * error + ki * (integral + error * DT);
        let u = raw
            .clamp(previous - RATE, previous + RATE)
            .clamp(-U_MAX, U_MAX);
        if u == raw {
            integral += error * DT;
        }
        previous = u;
        Ok(u)
    }
}

/// Samples from `t` to the next reference change (or to the end of the run).
fn until_change(t: usize) -> usize {
    (t + 1..=RUN)
        .find(|&s| reference(s) != reference(s - 1))
        .map_or(usize::MAX, |s| s - t)
}

/// Tracking RMSE, settled RMSE (leaving out the 30 samples after each reference change and the
/// `horizon` samples before one, where an MPC that sees the reference already moves), largest
/// |input| and mean |input change| of a closed-loop run.
pub fn tracking(speed: &[f64], inputs: &[f64], horizon: usize) -> [f64; 4] {
    let (mut all, mut settled, mut n_settled) = (0.0, 0.0, 0usize);
    let mut since_change = 0;
    for t in 0..RUN {
        if t > 0 && reference(t) != reference(t - 1) {
            since_change = 0;
        }
        let e2 = (speed[t + 1] - reference(t + 1)).powi(2);
        all += e2;
        if since_change >= 30 && until_change(t) > horizon {
            settled += e2;
            n_settled += 1;
        }
        since_change += 1;
    }
    [
        (all / RUN as f64).sqrt(),
        (settled / n_settled as f64).sqrt(),
        inputs.iter().fold(0.0, |m, u| m.max(u.abs())),
        inputs.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>() / (inputs.len() - 1) as f64,
    ]
}

/// One-step MSE of the increments and `horizon`-step open-loop RMSE of the speed (from every 7th
/// sample) of `narx` on the experiment `valid`.
pub fn validation_scores<R: Regressor>(
    narx: &NarxDynamics<R>,
    valid: &Experiment,
    horizon: usize,
) -> Result<[f64; 2], Box<dyn std::error::Error>> {
    let set = build_training_set(narx.spec(), &[valid.recording()])?;
    let mut predictions = vec![0.0; set.targets.len()];
    narx.regressor()
        .predict_batch(set.features.as_slice(), &mut predictions);
    let sq = |a: f64, b: f64| (a - b).powi(2);
    let one_step = predictions
        .iter()
        .zip(&set.targets)
        .map(|(p, t)| sq(*p, *t))
        .sum::<f64>()
        / predictions.len() as f64;
    let (mut sum, mut count) = (0.0, 0);
    for t0 in (narx.spec().history_len()..valid.speed.len() - horizon - 1).step_by(7) {
        let mut state = narx.state_from_recording(&valid.recording(), t0)?;
        let forecast = Forecast::from_rows(horizon, 1, valid.load[t0..t0 + horizon].to_vec())?;
        for k in 0..horizon {
            narx.step(&mut state, &valid.voltage[t0 + k..=t0 + k], k, &forecast);
        }
        sum += sq(state.output(), valid.speed[t0 + horizon]);
        count += 1;
    }
    Ok([one_step, (sum / count as f64).sqrt()])
}

/// Prints each model's [`validation_scores`] as NARX dynamics over `spec`.
pub fn print_validation<const N: usize>(
    spec: &FeatureSpec,
    valid: &Experiment,
    horizon: usize,
    models: [(&str, &dyn Regressor); N],
) -> Result<(), Box<dyn std::error::Error>> {
    println!(
        "{:<44} {:>14} {:>16}",
        "model",
        "1-step MSE",
        format!("{horizon}-step RMSE")
    );
    for (name, model) in models {
        let narx = NarxDynamics::new(spec.clone(), model)?;
        let [mse, rmse] = validation_scores(&narx, valid, horizon)?;
        println!("{name:<44} {mse:>14.3e} {rmse:>11.4} rad/s");
    }
    Ok(())
}

/// Prints the [`tracking`] figures of a run beside those of the PI baseline on the same motor.
pub fn print_tracking_against_pi(
    speed: &[f64],
    inputs: &[f64],
    horizon: usize,
) -> Result<(), Box<dyn std::error::Error>> {
    let (pi_speed, pi_inputs) = closed_loop(SEED_OF_TRACKING_MOTOR, pi_controller())?;
    let header = [
        "controller",
        "RMSE rad/s",
        "settled RMSE",
        "max |u|",
        "mean |du|",
    ];
    let [a, b, c, d, e] = header;
    println!("{a:<28} {b:>12} {c:>14} {d:>10} {e:>12}");
    for (name, s, u) in [
        ("MPC on learned model", speed, inputs),
        ("PI (kp 1.2, ki 12)", &pi_speed[..], &pi_inputs[..]),
    ] {
        let [rmse, settled, max_u, rate] = tracking(s, u, horizon);
        println!("{name:<28} {rmse:>12.4} {settled:>14.4} {max_u:>10.2} {rate:>12.2}");
    }
    Ok(())
}

/// Prints the reference and the measured speed at a few times of a run.
pub fn print_checkpoints(speed: &[f64]) {
    let checkpoints = [40, 240, 440, 640, 799];
    println!(
        "speed at t = {:?} s: reference {:?}, MPC {:?}",
        checkpoints.map(|t| t as f64 * DT),
        checkpoints.map(|t| reference(t + 1)),
        checkpoints.map(|t| (speed[t + 1] * 100.0).round() / 100.0)
    );
}
