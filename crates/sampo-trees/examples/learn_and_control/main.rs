//! Learn a black-box system from recorded data, then control it with sampo's MPC on the learned
//! model.
//!
//! The black box is a DC motor speed loop (`bench.rs`, the test bench: dead zone, saturation,
//! friction, a scheduled load torque, measurement noise); the model and the controller only see
//! recorded data and the load forecast.
//!
//! 1. Record 300 s of random staircase excitation (seeded), and 50 s more for validation.
//! 2. Fit NARX models of the speed increment from lags of speed, voltage and load: least squares
//!    (plain, then with fixed tanh features), compiled boosted trees on the residuals of the
//!    latter (`sampo_trees::regressor::CompiledGbdt`), and plain trees with the paper's settings;
//!    report one-step and 10-step open-loop errors on the validation data.
//! 3. Track a speed profile on the true motor with `sampo_core::RecedingHorizon` over the
//!    linear + tree-residual model, next to a PI controller.
//!
//! Run with `cargo run --release -p sampo-trees --example learn_and_control`.

mod bench;

use std::time::{Duration, Instant};

use bench::{DT, Experiment, RATE, RUN, U_MAX, load_schedule, reference};
use sampo_core::learned::{
    FeatureSpec, Learner, LinearParams, NarxDynamics, NarxState, NonlinearFeature, Regressor,
    Residual, Signal, Target, build_training_set,
};
use sampo_core::{
    BoxRate, ControllerSettings, Forecast, FullGaussian, GaussianSettings, InputBounds,
    McEmSettings, Problem, QuadraticTracking, RecedingHorizon, SafetyNet, SigmoidRankElites,
    Status,
};
use sampo_trees::regressor::CompiledGbdt;
use sampo_trees::train::GbdtParams;

type AnyError = Box<dyn std::error::Error>;
const SEED: u64 = 2024;
/// Control horizon (steps), also the open-loop validation horizon.
const HORIZON: usize = 10;

fn main() -> Result<(), AnyError> {
    println!("== 1. record the black box (DC motor, dt = {DT} s)");
    let (train, valid_seed) = (Experiment::record(SEED, 30_000), SEED + 1);
    let valid = Experiment::record(valid_seed, 5_000);
    println!("training: 30000 samples, validation: 5000 samples (seeds {SEED}, {valid_seed})");

    println!("\n== 2. identify NARX models of the speed increment");
    // Speed at offsets 0..-2, voltage 0..-2, load 0 and -1; the target is the speed increment.
    let spec = FeatureSpec {
        output: Signal::lags("w", 3),
        inputs: vec![Signal::lags("v", 3)],
        exogenous: vec![Signal::new("load", [0, -1])],
        target: Target::Increment,
    };
    let data = build_training_set(&spec, &[train.recording()])?;
    let (x, y) = (&data.features, &data.targets);
    println!(
        "{} rows, features: {}",
        y.len(),
        spec.feature_names()?.join(" ")
    );
    let variance = y.iter().map(|v| v * v).sum::<f64>() / y.len() as f64;
    println!("mean squared increment (predicting 0): {variance:.5} (rad/s)^2");
    let linear = LinearParams::default().fit(x, y)?;
    // Fixed features: friction-like tanh of w(k) (column 0), saturation-like tanh of v(k), v(k-1).
    let mut nonlinear = NonlinearFeature::tanh_scales(0, &[20.0, 0.1]);
    nonlinear.extend(NonlinearFeature::tanh_scales(3, &[0.15, 0.5, 1.5]));
    nonlinear.extend(NonlinearFeature::tanh_scales(4, &[0.15, 0.5, 1.5]));
    let with_tanh = LinearParams {
        nonlinear,
        ..LinearParams::default()
    }
    .fit(x, y)?;
    // Boosted trees on the residuals of the linear + tanh model, compiled for the rollouts.
    let trees = CompiledGbdt::new(GbdtParams {
        n_estimators: 32,
        seed: SEED,
        ..GbdtParams::default()
    });
    let started = Instant::now();
    let hybrid = Residual::fit_on_residuals(with_tanh.clone(), x, y, &trees)?;
    let hybrid_time = started.elapsed().as_secs_f64();
    let started = Instant::now();
    let paper_trees = GbdtParams {
        seed: SEED,
        ..GbdtParams::paper()
    }
    .learn(x, y)?;
    let paper_time = started.elapsed().as_secs_f64();
    let hybrid_name = format!("linear + tanh + 32-tree residual ({hybrid_time:.1} s)");
    let paper_name = format!("trees only, paper settings: 64 x 256 ({paper_time:.1} s)");
    let models: [(&str, &dyn Regressor); 4] = [
        ("linear least squares", &linear),
        ("linear + 8 tanh features", &with_tanh),
        (&hybrid_name, &hybrid),
        (&paper_name, &paper_trees),
    ];
    bench::print_validation(&spec, &valid, HORIZON, models)?;

    println!("\n== 3. control the true motor on the learned model (linear + tanh + trees)");
    let narx = NarxDynamics::new(spec, hybrid)?;
    let output = |x: &NarxState, y: &mut [f64]| y[0] = x.output();
    let cost = QuadraticTracking::new(output, vec![1.0], vec![0.002], vec![0.0], HORIZON)?;
    let bounds = InputBounds::uniform(1, -U_MAX, U_MAX)?;
    let constraint = BoxRate::with_rate(bounds.clone(), vec![RATE])?;
    let problem = Problem {
        dynamics: &narx,
        cost,
        constraint,
    };
    let policy = FullGaussian::new(GaussianSettings {
        horizon: HORIZON,
        initial_mean: vec![0.0],
        initial_variance: vec![9.0],
        min_variance: 1e-4,
    })?;
    let optimizer = McEmSettings {
        samples: 64,
        iterations: 5,
        seed: SEED,
        ..McEmSettings::default()
    };
    let settings = ControllerSettings {
        optimizer,
        ..ControllerSettings::default()
    };
    let safety = SafetyNet::new(bounds, vec![0.0])?;
    let mut mpc = RecedingHorizon::new(
        problem,
        policy,
        SigmoidRankElites::default(),
        safety,
        settings,
    )?;
    println!(
        "N = {HORIZON}, M_s = 64, M_I = 5, sigmoid-rank elites (alpha 0.4, phi 0.02), \
         |u| <= {U_MAX} V, |du| <= {RATE} V/step, Q = 1, P = 0.002"
    );
    let mut state = narx.constant_state(0.0, &[0.0], &[load_schedule(0)])?;
    let mut forecast = Forecast::zeros(HORIZON, 1);
    let (mut elapsed, mut numerical_errors, mut last_u) = (Duration::ZERO, 0, 0.0);
    let (speed, inputs) = bench::closed_loop(bench::SEED_OF_TRACKING_MOTOR, |t, measured| {
        if t > 0 {
            narx.observe(&mut state, &[last_u], &[load_schedule(t - 1)], measured)?;
        }
        // Stage k sees the speed after input k: reference r(t+k+1), load e(t+k).
        let tracked = mpc.problem_mut().cost.reference_mut();
        for (k, r) in tracked.iter_mut().enumerate() {
            forecast.row_mut(k)[0] = load_schedule(t + k);
            *r = reference(t + k + 1);
        }
        let report = mpc.step(&state, &forecast);
        elapsed += report.elapsed;
        numerical_errors += usize::from(report.outcome.status == Status::NumericalError);
        last_u = report.input[0];
        Ok::<_, AnyError>(last_u)
    })?;
    bench::print_tracking_against_pi(&speed, &inputs, HORIZON)?;
    let per_step = elapsed.as_secs_f64() * 1e3 / RUN as f64;
    println!(
        "MPC: {RUN} steps, mean {per_step:.2} ms per control step, {numerical_errors} numerical errors"
    );
    bench::print_checkpoints(&speed);
    Ok(())
}
