//! One control step of [`RecedingHorizon`] at the paper's settings (N = 6, M_I = 5, M_s = 50,
//! alpha = 0.4, phi = 0.02) on learned dynamics: [`NarxDynamics`] over the paper-sized
//! two-feature LightGBM model (`y(k), u(k) -> y(k+1)`, 64 trees of up to 256 leaves), once with
//! the compiled evaluator ([`CompiledRegressor`]) and once with the reference [`TreeEnsemble`].
//! This is the paper's "optimization time 0.01 s" figure in our code.
//!
//! Run with `cargo bench -p sampo --bench control_step`.

// `criterion_group!` generates an undocumented `pub fn`.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use sampo_core::learned::{FeatureSpec, NarxDynamics, NarxState, Regressor, Signal, Target};
use sampo_core::{
    BoxRate, ControllerSettings, Forecast, FullGaussian, GaussianSettings, InputBounds, Problem,
    QuadraticTracking, RecedingHorizon, SafetyNet, SigmoidRankElites, Status,
};
use sampo_trees::TreeEnsemble;
use sampo_trees::compiled::CompileSettings;
use sampo_trees::lightgbm::read_model_file;
use sampo_trees::regressor::CompiledRegressor;

/// The paper's horizon N.
const HORIZON: usize = 6;

/// The model's features are `y_lag1, u_lag1` (the current output and input); the NARX spec
/// names them `y(k), u(k)`, matched by position.
fn spec() -> FeatureSpec {
    FeatureSpec {
        output: Signal::lags("y", 1),
        inputs: vec![Signal::lags("u", 1)],
        exogenous: Vec::new(),
        target: Target::Absolute,
    }
}

fn output(state: &NarxState, y: &mut [f64]) {
    y[0] = state.output();
}

type Controller<R> = RecedingHorizon<
    NarxDynamics<R>,
    QuadraticTracking<fn(&NarxState, &mut [f64])>,
    BoxRate,
    FullGaussian,
    SigmoidRankElites,
>;

fn controller<R: Regressor>(regressor: R) -> Controller<R> {
    let dynamics = NarxDynamics::new(spec(), regressor).expect("the spec fits the model");
    // Track y = 0 with a small input penalty; the model's inputs span about [-1, 1].
    let cost = QuadraticTracking::new(
        output as fn(&NarxState, &mut [f64]),
        vec![1.0],
        vec![0.01],
        vec![0.0],
        HORIZON,
    )
    .expect("valid weights");
    let bounds = InputBounds::uniform(1, -1.0, 1.0).expect("valid bounds");
    RecedingHorizon::new(
        Problem {
            dynamics,
            cost,
            constraint: BoxRate::new(bounds.clone()),
        },
        FullGaussian::new(GaussianSettings {
            horizon: HORIZON,
            initial_variance: vec![0.25],
            ..GaussianSettings::default()
        })
        .expect("valid policy"),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.0]).expect("valid safety net"),
        ControllerSettings::default(),
    )
    .expect("consistent controller")
}

/// One step's status, whichever evaluator the controller uses.
trait Step {
    fn status(&mut self, state: &NarxState, forecast: &Forecast) -> Status;
}

impl<R: Regressor> Step for Controller<R> {
    fn status(&mut self, state: &NarxState, forecast: &Forecast) -> Status {
        self.step(state, forecast).outcome.status
    }
}

fn bench(c: &mut Criterion) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/crates/sampo-trees/tests/data/lightgbm/large_2f.txt"
    );
    let reference: TreeEnsemble = read_model_file(path).expect("the committed paper model");
    let compiled = CompiledRegressor::new(reference.clone(), &CompileSettings::default())
        .expect("the paper model compiles");

    let mut fast = controller(&compiled);
    let mut slow = controller(&reference);
    let state = fast
        .problem()
        .dynamics
        .constant_state(10.0, &[0.0], &[])
        .expect("a valid state");
    let forecast = Forecast::none();
    for controller in [&mut fast as &mut dyn Step, &mut slow] {
        let status = controller.status(&state, &forecast);
        assert!(
            matches!(status, Status::MaxIterations | Status::Converged),
            "the benchmarked step must be a regular one, got {status:?}"
        );
    }

    let mut group = c.benchmark_group("control_step_narx_paper_2f");
    group.bench_function("compiled", |b| {
        b.iter(|| fast.step(&state, &forecast).input[0])
    });
    group.bench_function("tree_ensemble", |b| {
        b.iter(|| slow.step(&state, &forecast).input[0])
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
