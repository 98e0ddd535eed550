//! One control step of [`RecedingHorizon`] at the paper's settings (N = 6, M_I = 5, M_s = 50,
//! alpha = 0.4, phi = 0.02: 1,500 model evaluations in 30 batched calls of 50 rows) on learned
//! dynamics: [`NarxDynamics`] over the paper-sized LightGBM models of
//! `crates/sampo-trees/benches/data/` (64 trees of up to 256 leaves), once with the compiled
//! evaluator ([`CompiledRegressor`]: the lookup table for two features, the compiled walk for
//! twelve) and once with the reference [`TreeEnsemble`].
//!
//! - `paper_2f`: the paper's model shape, `v(k), u(k) -> v(k+1)` (angular velocity and PWM);
//! - `paper_12f`: six lags of each, `v(k..k-5), u(k..k-5) -> v(k+1)`.
//!
//! `compiled` steps from the same state every time; `compiled_closed_loop` moves the model's
//! history on after every step, as a plant's measurements do, which is what a real loop pays.
//!
//! This is the paper's "optimization time 0.01 s" figure in our code;
//! `python3 scripts/lightgbm_control_step.py` times the same step with LightGBM's own
//! `Booster.predict` on the same files, for the ratio.
//!
//! Run with `cargo bench -p sampo --bench control_step`.

// `criterion_group!` generates an undocumented `pub fn`.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use sampo_core::learned::{FeatureSpec, NarxDynamics, NarxOutput, Regressor, Signal, Target};
use sampo_core::{
    BoxRate, ControllerSettings, Dynamics, Forecast, FullGaussian, GaussianSettings, InputBounds,
    Problem, QuadraticTracking, RecedingHorizon, SafetyNet, SigmoidRankElites, Status,
};
use sampo_trees::TreeEnsemble;
use sampo_trees::compiled::CompileSettings;
use sampo_trees::lightgbm::read_model_file;
use sampo_trees::regressor::CompiledRegressor;

/// The paper's horizon N.
const HORIZON: usize = 6;
/// The PWM input's valid range and its neutral value (zero drive).
const PWM_MIN: f64 = 40.0;
const PWM_MAX: f64 = 60.0;
const PWM_NEUTRAL: f64 = 50.0;
/// The tracked angular velocity (the models' training data spans about -14..16).
const V_REFERENCE: f64 = 4.0;

/// Amplitude of the disturbance added to the predicted output in the closed-loop benchmark
/// (a sine of 0.6 rad per step: a 4.8 Hz vibration sampled at 50 Hz).
const DISTURBANCE: f64 = 2.0;

/// The models' features are `v_lag0.., u_lag0..` (`lags` of each, newest first); the NARX spec
/// names them `v(k), v(k-1), .., u(k), ..`, matched by position.
fn spec(lags: usize) -> FeatureSpec {
    FeatureSpec {
        output: Signal::lags("v", lags),
        inputs: vec![Signal::lags("u", lags)],
        exogenous: Vec::new(),
        target: Target::Absolute,
    }
}

type Controller<R> = RecedingHorizon<
    NarxDynamics<R>,
    QuadraticTracking<NarxOutput>,
    BoxRate,
    FullGaussian,
    SigmoidRankElites,
>;

fn controller<R: Regressor>(regressor: R, lags: usize) -> Controller<R> {
    let dynamics = NarxDynamics::new(spec(lags), regressor).expect("the spec fits the model");
    let mut cost = QuadraticTracking::new(
        NarxOutput,
        vec![1.0],
        vec![0.01],
        vec![PWM_NEUTRAL],
        HORIZON,
    )
    .expect("valid weights");
    cost.reference_mut().fill(V_REFERENCE);
    let bounds = InputBounds::uniform(1, PWM_MIN, PWM_MAX).expect("valid bounds");
    RecedingHorizon::new(
        Problem {
            dynamics,
            cost,
            constraint: BoxRate::new(bounds.clone()),
        },
        FullGaussian::new(GaussianSettings {
            horizon: HORIZON,
            initial_mean: vec![PWM_NEUTRAL],
            initial_variance: vec![16.0],
            ..GaussianSettings::default()
        })
        .expect("valid policy"),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![PWM_NEUTRAL]).expect("valid safety net"),
        ControllerSettings::default(),
    )
    .expect("consistent controller")
}

/// Benchmarks one control step with the compiled and the reference evaluator of the committed
/// model `benches/data/paper_{features}f.txt`.
fn bench_model(c: &mut Criterion, features: usize) {
    let lags = features / 2;
    let path = format!(
        "{}/crates/sampo-trees/benches/data/paper_{features}f.txt",
        env!("CARGO_MANIFEST_DIR")
    );
    let reference: TreeEnsemble = read_model_file(&path).expect("the committed paper model");
    let compiled = CompiledRegressor::new(reference.clone(), &CompileSettings::default())
        .expect("the paper model compiles");

    let mut fast = controller(&compiled, lags);
    let mut slow = controller(&reference, lags);
    let state = fast
        .problem()
        .dynamics
        .constant_state(0.0, &[PWM_NEUTRAL], &[])
        .expect("a valid state");
    let forecast = Forecast::none();
    // Both evaluators give the same predictions, so both controllers take the same steps.
    for _ in 0..3 {
        let a = fast.step(&state, &forecast);
        let (status, input) = (a.outcome.status, a.input[0]);
        assert!(
            matches!(status, Status::MaxIterations | Status::Converged),
            "the benchmarked step must be a regular one, got {status:?}"
        );
        assert_eq!(
            input.to_bits(),
            slow.step(&state, &forecast).input[0].to_bits()
        );
    }

    let mut group = c.benchmark_group(format!("control_step_narx_paper_{features}f"));
    group.bench_function("compiled", |b| {
        b.iter(|| fast.step(&state, &forecast).input[0])
    });
    // The same step in a closed loop: the model's history moves on every step (its prediction
    // under the applied input plus a deterministic disturbance), as the measured history of a
    // plant does, so what the evaluator keeps for the rows a batch shares cannot be reused
    // from the step before as in the fixed-state benchmark above.
    let mut moving = state.clone();
    let mut k = 0_u32;
    group.bench_function("compiled_closed_loop", |b| {
        b.iter(|| {
            let input = fast.step(&moving, &forecast).input[0];
            let dynamics = &fast.problem().dynamics;
            let mut next = moving.clone();
            dynamics.step(&mut next, &[input], 0, &forecast);
            let output = next.output() + DISTURBANCE * (0.6 * f64::from(k)).sin();
            dynamics
                .observe(&mut moving, &[input], &[], output)
                .expect("a finite measurement");
            k = k.wrapping_add(1);
            input
        })
    });
    group.bench_function("tree_ensemble", |b| {
        b.iter(|| slow.step(&state, &forecast).input[0])
    });
    group.finish();
}

fn bench(c: &mut Criterion) {
    bench_model(c, 2);
    bench_model(c, 12);
}

criterion_group!(benches, bench);
criterion_main!(benches);
