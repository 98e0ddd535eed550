//! Learn a black-box system from recorded data, then control it with sampo's MPC on the learned
//! model.
//!
//! The "black box" is a DC motor speed loop (not the inertial platform): a driver with a dead zone
//! (0.8 V) and saturation (10 V), armature inductance, viscous and Coulomb friction, a load torque
//! that follows a known schedule (the exogenous input, forecast over the horizon) and measurement
//! noise. The controller never sees these equations, only recorded data:
//!
//! 1. Record 300 s of random staircase excitation (seeded), and 50 s more for validation.
//! 2. Fit NARX models of the speed increment from lags of speed, voltage and load: least squares
//!    (plain, then with fixed tanh features), boosted trees on the linear model's residuals
//!    (`sampo_trees::train::GbdtParams`), and plain boosted trees with the paper's settings.
//!    Report one-step and 10-step open-loop errors on the validation data.
//! 3. Track a speed profile on the true motor with `sampo_core::RecedingHorizon` over the learned
//!    linear + tree-residual model (compiled trees), next to a PI controller.
//!
//! Run with `cargo run --release -p sampo-trees --example learn_and_control`.

use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sampo_core::learned::{
    FeatureSpec, LinearParams, NarxDynamics, NonlinearFeature, Recording, Regressor, Residual,
    Signal, Target, build_training_set,
};
use sampo_core::{
    BoxRate, ControllerSettings, Dynamics, Forecast, FullGaussian, GaussianSettings, InputBounds,
    McEmSettings, Problem, QuadraticTracking, RecedingHorizon, SafetyNet, SigmoidRankElites,
    Status,
};
use sampo_trees::compiled::CompileSettings;
use sampo_trees::regressor::CompiledRegressor;
use sampo_trees::train::{Dataset, GbdtParams};

type AnyError = Box<dyn std::error::Error>;

const SEED: u64 = 2024;
/// Sample time (s).
const DT: f64 = 0.01;
/// Control horizon (steps).
const HORIZON: usize = 10;
/// Input limits (V) and rate limit (V per step).
const U_MAX: f64 = 12.0;
const RATE: f64 = 4.0;

/// The true plant, hidden behind `step`.
struct Motor {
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

    fn new(seed: u64) -> Self {
        Self {
            speed: 0.0,
            current: 0.0,
            noise: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// Applies `command` (V) for one sample time against `load` (N m); returns the measured
    /// speed (rad/s).
    fn step(&mut self, command: f64, load: f64) -> f64 {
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
struct Experiment {
    speed: Vec<f64>,
    voltage: Vec<f64>,
    load: Vec<f64>,
}

impl Experiment {
    fn record(seed: u64, len: usize) -> Self {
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

    fn recording(&self) -> Recording<'_> {
        Recording {
            outputs: &self.speed,
            inputs: &self.voltage,
            exogenous: &self.load,
        }
    }
}

/// Speed at offsets 0..-2, voltage 0..-2, load 0 and -1; the target is the speed increment.
fn feature_spec() -> FeatureSpec {
    FeatureSpec {
        output: Signal::lags("w", 3),
        inputs: vec![Signal::lags("v", 3)],
        exogenous: vec![Signal::new("load", [0, -1])],
        target: Target::Increment,
    }
}

/// Fixed nonlinear features: friction-like tanh of the speed, saturation-like tanh of the two
/// latest voltages (columns: w(k)=0, v(k)=3, v(k-1)=4).
fn nonlinear_features() -> Vec<NonlinearFeature> {
    let mut features = NonlinearFeature::tanh_scales(0, &[20.0, 0.1]);
    features.extend(NonlinearFeature::tanh_scales(3, &[0.15, 0.5, 1.5]));
    features.extend(NonlinearFeature::tanh_scales(4, &[0.15, 0.5, 1.5]));
    features
}

fn mse(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64
}

/// One-step MSE of increments and open-loop `HORIZON`-step RMSE of the speed on `valid`.
fn evaluate<R: Regressor>(
    narx: &NarxDynamics<R>,
    valid: &Experiment,
) -> Result<(f64, f64), AnyError> {
    let set = build_training_set(narx.spec(), &[valid.recording()])?;
    let mut predictions = vec![0.0; set.targets.len()];
    narx.regressor()
        .predict_batch(set.features.as_slice(), &mut predictions);
    let one_step = mse(&predictions, &set.targets);

    let rec = valid.recording();
    let (mut sum, mut count) = (0.0, 0usize);
    let start = narx.spec().history_len();
    for t0 in (start..valid.speed.len() - HORIZON - 1).step_by(7) {
        let mut state = narx.state_from_recording(&rec, t0)?;
        let forecast = Forecast::from_rows(HORIZON, 1, valid.load[t0..t0 + HORIZON].to_vec())?;
        for k in 0..HORIZON {
            narx.step(&mut state, &valid.voltage[t0 + k..=t0 + k], k, &forecast);
        }
        sum += (state.output() - valid.speed[t0 + HORIZON]).powi(2);
        count += 1;
    }
    Ok((one_step, (sum / count as f64).sqrt()))
}

/// The speed reference (rad/s) and the load schedule (N m) of the tracking run, at sample `t`.
fn reference(t: usize) -> f64 {
    match t {
        0..50 => 0.0,
        50..250 => 10.0,
        250..450 => -5.0,
        450..650 => 15.0,
        _ => 3.0,
    }
}

fn load_schedule(t: usize) -> f64 {
    match t {
        300..550 => 0.25,
        650..750 => -0.2,
        _ => 0.0,
    }
}

const RUN: usize = 800;

struct Tracking {
    rmse: f64,
    rmse_settled: f64,
    max_abs_input: f64,
    mean_abs_rate: f64,
}

/// Samples from `t` to the next reference change (or to the end of the run).
fn until_change(t: usize) -> usize {
    (t + 1..=RUN)
        .find(|&s| reference(s) != reference(s - 1))
        .map_or(usize::MAX, |s| s - t)
}

/// Tracking errors of a closed-loop speed trace. "Settled" leaves out the 30 samples after each
/// reference change and the `HORIZON` samples before one (where the MPC, which sees the
/// reference over its horizon, already moves towards the next value).
fn tracking(speed: &[f64], inputs: &[f64]) -> Tracking {
    let (mut all, mut settled, mut n_settled) = (0.0, 0.0, 0usize);
    let mut since_change = 0;
    for t in 0..RUN {
        if t > 0 && reference(t) != reference(t - 1) {
            since_change = 0;
        }
        let e2 = (speed[t + 1] - reference(t + 1)).powi(2);
        all += e2;
        if since_change >= 30 && until_change(t) > HORIZON {
            settled += e2;
            n_settled += 1;
        }
        since_change += 1;
    }
    Tracking {
        rmse: (all / RUN as f64).sqrt(),
        rmse_settled: (settled / n_settled as f64).sqrt(),
        max_abs_input: inputs.iter().fold(0.0, |m, u| m.max(u.abs())),
        mean_abs_rate: inputs.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>()
            / (inputs.len() - 1) as f64,
    }
}

fn main() -> Result<(), AnyError> {
    println!("== 1. record the black box (DC motor, dt = {DT} s)");
    let train = Experiment::record(SEED, 30_000);
    let valid = Experiment::record(SEED + 1, 5_000);
    println!(
        "training: {} samples, validation: {} samples (seeds {SEED}, {})",
        train.speed.len(),
        valid.speed.len(),
        SEED + 1
    );

    println!("\n== 2. identify NARX models of the speed increment");
    let spec = feature_spec();
    let data = build_training_set(&spec, &[train.recording()])?;
    println!(
        "{} rows, features: {}",
        data.targets.len(),
        spec.feature_names()?.join(" ")
    );
    let variance = mse(&data.targets, &vec![0.0; data.targets.len()]);
    println!("mean squared increment (predicting 0): {variance:.5} (rad/s)^2");

    let linear = LinearParams::default().fit(&data.features, &data.targets)?;
    let with_tanh = LinearParams {
        nonlinear: nonlinear_features(),
        ..LinearParams::default()
    }
    .fit(&data.features, &data.targets)?;
    let residual_params = GbdtParams {
        n_estimators: 32,
        num_leaves: 31,
        learning_rate: 0.1,
        seed: SEED,
        ..GbdtParams::default()
    };
    let started = Instant::now();
    let hybrid = Residual::fit_on_residuals(with_tanh.clone(), &data.features, &data.targets, &{
        let params = residual_params.clone();
        move |x: &sampo_core::learned::FeatureMatrix, r: &[f64]| {
            let trees = sampo_core::learned::Learner::learn(&params, x, r)?;
            CompiledRegressor::new(trees, &CompileSettings::default())
                .map_err(|e| -> AnyError { Box::new(e) })
        }
    })
    .map_err(|e| e.to_string())?;
    let hybrid_time = started.elapsed();
    let started = Instant::now();
    let paper_trees = GbdtParams {
        seed: SEED,
        ..GbdtParams::paper()
    }
    .fit(
        &Dataset::from_row_major(
            data.features.as_slice().to_vec(),
            data.features.num_features(),
            data.targets.clone(),
        )?
        .with_feature_names(spec.feature_names()?)?,
    )?;
    let paper_time = started.elapsed();

    println!(
        "{:<44} {:>14} {:>16}",
        "model", "1-step MSE", "10-step RMSE"
    );
    let report = |name: &str, scores: (f64, f64)| {
        println!("{name:<44} {:>14.3e} {:>11.4} rad/s", scores.0, scores.1);
    };
    report(
        "linear least squares",
        evaluate(&NarxDynamics::new(spec.clone(), &linear)?, &valid)?,
    );
    report(
        "linear + 8 tanh features",
        evaluate(&NarxDynamics::new(spec.clone(), &with_tanh)?, &valid)?,
    );
    report(
        &format!(
            "linear + tanh + 32-tree residual ({:.1} s)",
            hybrid_time.as_secs_f64()
        ),
        evaluate(&NarxDynamics::new(spec.clone(), &hybrid)?, &valid)?,
    );
    report(
        &format!(
            "trees only, paper settings: 64 x 256 ({:.1} s)",
            paper_time.as_secs_f64()
        ),
        evaluate(&NarxDynamics::new(spec.clone(), &paper_trees)?, &valid)?,
    );

    println!("\n== 3. control the true motor on the learned model (linear + tanh + trees)");
    let narx = NarxDynamics::new(spec, hybrid)?;
    let cost = QuadraticTracking::new(
        |x: &sampo_core::learned::NarxState, y: &mut [f64]| y[0] = x.output(),
        vec![1.0],
        vec![0.002],
        vec![0.0],
        HORIZON,
    )?;
    let bounds = InputBounds::uniform(1, -U_MAX, U_MAX)?;
    let problem = Problem {
        dynamics: &narx,
        cost,
        constraint: BoxRate::with_rate(bounds.clone(), vec![RATE])?,
    };
    let policy = FullGaussian::new(GaussianSettings {
        horizon: HORIZON,
        initial_mean: vec![0.0],
        initial_variance: vec![9.0],
        min_variance: 1e-4,
    })?;
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples: 64,
            iterations: 5,
            seed: SEED,
            project_samples: true,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    };
    let mut controller = RecedingHorizon::new(
        problem,
        policy,
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.0])?,
        settings,
    )?;
    println!(
        "N = {HORIZON}, M_s = 64, M_I = 5, sigmoid-rank elites (alpha 0.4, phi 0.02), \
         |u| <= {U_MAX} V, |du| <= {RATE} V/step, Q = 1, P = 0.002"
    );

    let mut motor = Motor::new(SEED + 7);
    let mut state = narx.constant_state(0.0, &[0.0], &[load_schedule(0)])?;
    let mut forecast = Forecast::zeros(HORIZON, 1);
    let mut speed = vec![0.0; RUN + 1];
    let mut inputs = vec![0.0; RUN];
    let (mut elapsed, mut numerical_errors) = (Duration::ZERO, 0usize);
    for t in 0..RUN {
        // Stage k sees the speed after input k: reference r(t+k+1), load e(t+k).
        let tracked = controller.problem_mut().cost.reference_mut();
        for (k, r) in tracked.iter_mut().enumerate() {
            forecast.row_mut(k)[0] = load_schedule(t + k);
            *r = reference(t + k + 1);
        }
        let report = controller.step(&state, &forecast);
        let u = report.input[0];
        elapsed += report.elapsed;
        numerical_errors += usize::from(report.outcome.status == Status::NumericalError);
        inputs[t] = u;
        speed[t + 1] = motor.step(u, load_schedule(t));
        narx.observe(&mut state, &[u], &[load_schedule(t)], speed[t + 1])?;
    }
    let mpc = tracking(&speed, &inputs);

    // Baseline: a PI controller with the same limits, anti-windup by conditional integration.
    let mut motor = Motor::new(SEED + 7);
    let (kp, ki) = (1.2, 12.0);
    let (mut integral, mut previous) = (0.0, 0.0_f64);
    let mut pi_speed = vec![0.0; RUN + 1];
    let mut pi_inputs = vec![0.0; RUN];
    for t in 0..RUN {
        let error = reference(t + 1) - pi_speed[t];
        let raw = kp * error + ki * (integral + error * DT);
        let u = raw
            .clamp(previous - RATE, previous + RATE)
            .clamp(-U_MAX, U_MAX);
        if u == raw {
            integral += error * DT;
        }
        previous = u;
        pi_inputs[t] = u;
        pi_speed[t + 1] = motor.step(u, load_schedule(t));
    }
    let pi = tracking(&pi_speed, &pi_inputs);

    println!(
        "{:<28} {:>12} {:>14} {:>10} {:>12}",
        "controller", "RMSE rad/s", "settled RMSE", "max |u|", "mean |du|"
    );
    for (name, r) in [("MPC on learned model", &mpc), ("PI (kp 1.2, ki 12)", &pi)] {
        println!(
            "{name:<28} {:>12.4} {:>14.4} {:>10.2} {:>12.2}",
            r.rmse, r.rmse_settled, r.max_abs_input, r.mean_abs_rate
        );
    }
    println!(
        "MPC: {RUN} steps, mean {:.2} ms per control step, {numerical_errors} numerical errors",
        elapsed.as_secs_f64() * 1e3 / RUN as f64
    );
    let checkpoints = [40, 240, 440, 640, 799];
    println!(
        "speed at t = {:?} s: reference {:?}, MPC {:?}",
        checkpoints.map(|t| t as f64 * DT),
        checkpoints.map(|t| reference(t + 1)),
        checkpoints.map(|t| (speed[t + 1] * 100.0).round() / 100.0)
    );
    Ok(())
}
