//! NARX rollouts allocate nothing after warm-up: a counting global allocator watches a whole
//! sequence of control steps (state resets and batched steps).
//!
//! A binary of its own without the libtest harness (`harness = false`): the check runs on the
//! main thread of a process with no other thread, so nothing else can allocate while the counter
//! watches (under libtest, the harness thread occasionally allocated inside the window).

use std::alloc::System;

use sampo_core::learned::{
    LinearModel, NarxDynamics, NarxState, NonlinearFeature, Regressor, Residual, Signal, Target,
};
use sampo_core::{Dynamics, Forecast, Scratch, learned::FeatureSpec};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// A stand-in residual model (piecewise constant in the first feature).
struct Steps(Vec<f64>);

impl Regressor for Steps {
    fn num_features(&self) -> usize {
        5
    }
    fn predict_row(&self, row: &[f64]) -> f64 {
        self.0[(row[0].abs() * 4.0).min(7.0) as usize]
    }
}

fn rollouts_do_not_allocate_after_warm_up() {
    let spec = FeatureSpec {
        output: Signal::lags("y", 2),
        inputs: vec![Signal::lags("u", 2)],
        exogenous: vec![Signal::new("e0", [1])],
        target: Target::Increment,
    };
    let base = LinearModel::new(
        vec![-0.1, 0.05, 0.3, -0.1, 0.2],
        0.0,
        vec![NonlinearFeature::Tanh {
            feature: 2,
            scale: 2.0,
        }],
        vec![0.1],
    )
    .unwrap();
    let model = Residual::new(base, Steps((0..8).map(|i| 0.01 * i as f64).collect())).unwrap();
    let narx = NarxDynamics::new(spec, model).unwrap();

    let horizon = 6;
    let samples = 50;
    let initial = narx.constant_state(0.5, &[0.0], &[0.0]).unwrap();
    let mut states = vec![initial.clone(); samples];
    let controls: Vec<f64> = (0..samples * horizon)
        .map(|i| ((i * 7919) % 200) as f64 / 100.0 - 1.0)
        .collect();
    let forecast = Forecast::from_rows(
        horizon + 1,
        1,
        (0..=horizon).map(|k| k as f64 * 0.1).collect(),
    )
    .unwrap();
    let mut scratch = Scratch::new();
    let mut rollout = |states: &mut [NarxState]| {
        for state in states.iter_mut() {
            state.clone_from(&initial);
        }
        for k in 0..horizon {
            let u = &controls[k * samples..(k + 1) * samples];
            narx.step_batch_with_scratch(states, u, k, &forecast, &mut scratch);
        }
        for state in states.iter_mut() {
            narx.step(state, &[0.3], 0, &forecast);
        }
    };
    // Warm-up: the scratch buffers grow once (which also shows the counter is live).
    let warm_up = Region::new(GLOBAL);
    rollout(&mut states);
    assert!(warm_up.change().allocations > 0);

    let region = Region::new(GLOBAL);
    for _ in 0..20 {
        rollout(&mut states);
    }
    let change = region.change();
    assert_eq!(
        (change.allocations, change.reallocations),
        (0, 0),
        "{change:?}"
    );
    assert!(states.iter().all(|s| s.output().is_finite()));
}

fn main() {
    rollouts_do_not_allocate_after_warm_up();
    println!("learned_alloc: 1 passed, 0 failed");
}
