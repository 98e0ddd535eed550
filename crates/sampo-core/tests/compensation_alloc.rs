//! The compensated model's online loop allocates nothing after the first control step: setting
//! the condition, observing an error and the batched rollouts, with the paper's sampled
//! compensation and the adaptive one.
//!
//! A binary of its own without the libtest harness (`harness = false`), so that no other thread
//! allocates while the counting allocator watches.

use std::alloc::System;

use sampo_core::compensation::{
    AdaptiveSettings, ClusterCount, Compensated, ConditionData, InputAffine, PaperMode,
    PaperSettings,
};
use sampo_core::learned::{FeatureSpec, LinearModel, NarxDynamics, NarxState, Signal, Target};
use sampo_core::{Dynamics, Forecast, Scratch};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

fn the_online_loop_does_not_allocate_after_the_first_step() {
    let spec = FeatureSpec {
        output: Signal::lags("y", 2),
        inputs: vec![Signal::lags("u", 2)],
        exogenous: vec![],
        target: Target::Absolute,
    };
    let linear = LinearModel::new(vec![1.2, -0.4, 0.1, 0.05], 0.0, vec![], vec![]).unwrap();
    let narx = NarxDynamics::new(spec, linear).unwrap();
    // Residuals that grow with the input and the condition, at three conditions.
    let inputs: Vec<f64> = (0..300).map(|i| f64::from(i % 30) / 10.0 - 1.5).collect();
    let residuals: Vec<Vec<f64>> = (0..3)
        .map(|c| {
            let jitter = |i: usize| if i % 4 < 2 { 0.001 } else { -0.001 };
            (0..300)
                .map(|i| 0.02 * f64::from(c) * inputs[i] + jitter(i))
                .collect()
        })
        .collect();
    let features = [[1.0], [2.0], [3.0]];
    let conditions: Vec<ConditionData> = (0..3)
        .map(|c| ConditionData {
            features: &features[c],
            inputs: &inputs,
            residuals: &residuals[c],
        })
        .collect();
    let paper = PaperSettings {
        clusters: ClusterCount::Fixed(6),
        ..PaperSettings::default()
    }
    .fit(&conditions)
    .unwrap();
    let mut model = Compensated::new(narx, 0)
        .unwrap()
        .with_paper(paper, PaperMode::Sampled { seed: 4 }, &[1.5])
        .unwrap()
        .with_adaptive(AdaptiveSettings::default(), InputAffine::default())
        .unwrap();

    let (horizon, samples) = (6, 50);
    let initial = model.inner().constant_state(0.1, &[0.0], &[]).unwrap();
    let mut states = vec![initial.clone(); samples];
    let controls: Vec<f64> = (0..samples * horizon)
        .map(|i| ((i * 7919) % 300) as f64 / 100.0 - 1.5)
        .collect();
    let forecast = Forecast::none();
    let mut scratch = Scratch::new();
    let mut control_step = |model: &mut Compensated<NarxDynamics<LinearModel>, InputAffine>,
                            states: &mut [NarxState],
                            t: usize| {
        let condition = [1.5 + 0.01 * (t % 3) as f64];
        model.set_condition(&condition).unwrap();
        model
            .observe(&initial, &[0.2], &forecast, 0.3 + 0.001 * t as f64)
            .unwrap();
        for state in states.iter_mut() {
            state.clone_from(&initial);
        }
        for k in 0..horizon {
            model.step_batch_with_scratch(
                states,
                &controls[k * samples..(k + 1) * samples],
                k,
                &forecast,
                &mut scratch,
            );
        }
    };
    // The first step sizes the buffers (which also shows the counter is live).
    let warm_up = Region::new(GLOBAL);
    control_step(&mut model, &mut states, 0);
    assert!(warm_up.change().allocations > 0);

    let region = Region::new(GLOBAL);
    for t in 1..20 {
        control_step(&mut model, &mut states, t);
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
    the_online_loop_does_not_allocate_after_the_first_step();
    println!("compensation_alloc: 1 passed, 0 failed");
}
