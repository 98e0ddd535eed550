//! NARX rollouts on tree ensembles: one horizon (N = 6) of batched steps for M_s = 50 samples,
//! the optimizer's inner loop at the paper's settings, with the reference evaluator
//! (`TreeEnsemble`, row by row) and with the compiled evaluator (`CompiledRegressor`, one batched
//! call per step), on a paper-sized model (64 trees, up to 256 leaves) over 8 NARX features; and
//! the linear + 16-tree residual structure.
//!
//! Run with `cargo bench -p sampo-trees --bench narx_step`.

// `criterion_group!` generates an undocumented `pub fn`.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sampo_core::learned::{
    FeatureMatrix, FeatureSpec, Learner, LinearParams, NarxDynamics, NarxState, Regressor,
    Residual, Signal, Target,
};
use sampo_core::{Dynamics, Forecast, Scratch};
use sampo_trees::compiled::CompileSettings;
use sampo_trees::regressor::CompiledRegressor;
use sampo_trees::train::GbdtParams;

const SEED: u64 = 99;
const SAMPLES: usize = 50;
const HORIZON: usize = 6;

fn spec() -> FeatureSpec {
    FeatureSpec {
        output: Signal::lags("w", 3),
        inputs: vec![Signal::lags("v", 3)],
        exogenous: vec![Signal::new("load", [0, -1])],
        target: Target::Increment,
    }
}

/// 20,000 rows of 8 features in [-2, 2] with a nonlinear target.
fn data() -> (FeatureMatrix, Vec<f64>) {
    let mut r = ChaCha8Rng::seed_from_u64(SEED);
    let values: Vec<f64> = (0..20_000 * 8).map(|_| r.random_range(-2.0..2.0)).collect();
    let y = values
        .chunks_exact(8)
        .map(|x| 0.3 * x[0] + (2.0 * x[3]).tanh() - 0.2 * x[6] + 0.1 * x[1] * x[4])
        .collect();
    (FeatureMatrix::new(values, 8).unwrap(), y)
}

fn rollout<R: Regressor>(
    narx: &NarxDynamics<R>,
    initial: &[NarxState],
    states: &mut [NarxState],
    controls: &[f64],
    forecast: &Forecast,
    scratch: &mut Scratch,
) -> f64 {
    for (s, i) in states.iter_mut().zip(initial) {
        s.clone_from(i);
    }
    for k in 0..HORIZON {
        // As the optimizer calls it: with the caller-owned scratch of the batch.
        narx.step_batch_with_scratch(
            states,
            &controls[k * SAMPLES..(k + 1) * SAMPLES],
            k,
            forecast,
            scratch,
        );
    }
    states[0].output()
}

fn bench(c: &mut Criterion) {
    let (x, y) = data();
    let paper = GbdtParams {
        seed: SEED,
        ..GbdtParams::paper()
    }
    .learn(&x, &y)
    .unwrap();
    let compiled = CompiledRegressor::new(paper.clone(), &CompileSettings::default()).unwrap();
    let linear = LinearParams::default().fit(&x, &y).unwrap();
    let residual_trees = GbdtParams {
        n_estimators: 16,
        seed: SEED,
        ..GbdtParams::paper()
    };
    let hybrid = Residual::fit_on_residuals(linear, &x, &y, &|x: &FeatureMatrix, r: &[f64]| {
        let trees = residual_trees.learn(x, r)?;
        CompiledRegressor::new(trees, &CompileSettings::default())
            .map_err(|e| -> Box<dyn std::error::Error> { Box::new(e) })
    })
    .unwrap();

    let reference = NarxDynamics::new(spec(), &paper).unwrap();
    let fast = NarxDynamics::new(spec(), &compiled).unwrap();
    let composite = NarxDynamics::new(spec(), &hybrid).unwrap();
    let mut r = ChaCha8Rng::seed_from_u64(SEED + 1);
    let initial: Vec<NarxState> = (0..SAMPLES)
        .map(|_| {
            let mut s = reference.constant_state(0.0, &[0.0], &[0.0]).unwrap();
            for _ in 0..3 {
                let (u, e, w) = (
                    r.random_range(-2.0..2.0),
                    r.random_range(-2.0..2.0),
                    r.random_range(-2.0..2.0),
                );
                reference.observe(&mut s, &[u], &[e], w).unwrap();
            }
            s
        })
        .collect();
    let controls: Vec<f64> = (0..SAMPLES * HORIZON)
        .map(|_| r.random_range(-2.0..2.0))
        .collect();
    let forecast = Forecast::from_rows(
        HORIZON,
        1,
        (0..HORIZON).map(|_| r.random_range(-2.0..2.0)).collect(),
    )
    .unwrap();
    let mut states = initial.clone();
    let mut scratch = Scratch::new();

    let mut group = c.benchmark_group("narx_rollout_50x6");
    group.bench_function("reference trees 64x256", |b| {
        b.iter(|| {
            rollout(
                &reference,
                &initial,
                &mut states,
                &controls,
                &forecast,
                &mut scratch,
            )
        })
    });
    group.bench_function("compiled trees 64x256", |b| {
        b.iter(|| {
            rollout(
                &fast,
                &initial,
                &mut states,
                &controls,
                &forecast,
                &mut scratch,
            )
        })
    });
    group.bench_function("linear + compiled 16-tree residual", |b| {
        b.iter(|| {
            rollout(
                &composite,
                &initial,
                &mut states,
                &controls,
                &forecast,
                &mut scratch,
            )
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(30)
        .warm_up_time(std::time::Duration::from_millis(500))
        .measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
