//! Cost of the compensation.
//!
//! - `kmeans/{n}`: optimal 1-D k-means into 20 clusters of `n` distinct values (and of `n`
//!   values quantised to 0.1, as PWM duty cycles are).
//! - `rollout/{plain,mean,sampled,adaptive}`: one rollout of the paper's size (50 samples x
//!   6 horizon steps, batched, with a caller-owned scratch as the optimizer passes it) of a linear NARX model, bare and wrapped with the paper's mean
//!   compensation, the sampled one, and the paper's mean plus the adaptive correction.
//!
//! Run with `cargo bench -p sampo-core --bench compensation`.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use sampo_core::compensation::{
    AdaptiveSettings, ClusterCount, Compensated, ConditionData, InputAffine, KMeans1d, PaperMode,
    PaperSettings,
};
use sampo_core::learned::{
    FeatureSpec, LinearModel, NarxDynamics, NarxState, NonlinearFeature, Signal, Target,
};
use sampo_core::{Dynamics, Forecast, SampleRng, Scratch};

fn uniform(rng: &mut SampleRng, n: usize, quantum: Option<f64>) -> Vec<f64> {
    use rand::Rng;
    (0..n)
        .map(|_| {
            let v = rng.random_range(40.0..60.0);
            quantum.map_or(v, |q| (v / q).round() * q)
        })
        .collect()
}

fn kmeans(c: &mut Criterion) {
    let mut group = c.benchmark_group("kmeans");
    let mut rng = SampleRng::from_seed_u64(1);
    for n in [1_000, 10_000] {
        let values = uniform(&mut rng, n, None);
        group.bench_with_input(BenchmarkId::new("distinct", n), &values, |b, v| {
            b.iter(|| KMeans1d::fit(black_box(v), 20).unwrap())
        });
    }
    let values = uniform(&mut rng, 100_000, Some(0.1));
    group.bench_with_input(BenchmarkId::new("quantised", 100_000), &values, |b, v| {
        b.iter(|| KMeans1d::fit(black_box(v), 20).unwrap())
    });
    group.finish();
}

fn model() -> NarxDynamics<LinearModel> {
    let spec = FeatureSpec {
        output: Signal::lags("y", 2),
        inputs: vec![Signal::lags("u", 2)],
        exogenous: vec![],
        target: Target::Absolute,
    };
    let linear = LinearModel::new(
        vec![1.2, -0.4, 0.1, 0.05],
        0.01,
        NonlinearFeature::tanh_scales(2, &[0.2]),
        vec![0.3],
    )
    .unwrap();
    NarxDynamics::new(spec, linear).unwrap()
}

/// Runs one batched rollout of 50 samples over 6 steps.
fn rollout<D: Dynamics<State = NarxState>>(
    dynamics: &D,
    start: &NarxState,
    states: &mut [NarxState],
    controls: &[f64],
    scratch: &mut Scratch,
) -> f64 {
    for s in states.iter_mut() {
        s.clone_from(start);
    }
    let forecast = Forecast::none();
    for k in 0..6 {
        dynamics.step_batch_with_scratch(
            states,
            &controls[k * 50..(k + 1) * 50],
            k,
            &forecast,
            scratch,
        );
    }
    states.iter().map(NarxState::output).sum()
}

fn rollouts(c: &mut Criterion) {
    let narx = model();
    let mut rng = SampleRng::from_seed_u64(2);
    // A compensation fitted on three conditions of residuals that depend on the input.
    let inputs = uniform(&mut rng, 3000, None);
    let residuals: Vec<Vec<f64>> = (0..3)
        .map(|c| {
            inputs
                .iter()
                .map(|u| 0.01 * f64::from(c) * (u - 50.0) + 0.002 * rng.standard_normal())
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
        clusters: ClusterCount::Fixed(20),
        ..PaperSettings::default()
    }
    .fit(&conditions)
    .unwrap();
    let wrap = |mode| {
        Compensated::new(&narx, 0)
            .unwrap()
            .with_paper(paper.clone(), mode, &[2.5])
            .unwrap()
    };
    let mean = wrap(PaperMode::Mean);
    let sampled = wrap(PaperMode::Sampled { seed: 3 });
    let mut adaptive = wrap(PaperMode::Mean)
        .with_adaptive(
            AdaptiveSettings::default(),
            InputAffine {
                channel: 0,
                center: 50.0,
                scale: 10.0,
            },
        )
        .unwrap();
    let start = narx.constant_state(0.0, &[50.0], &[]).unwrap();
    for t in 0..100 {
        let u = 45.0 + f64::from(t % 10);
        adaptive
            .observe(&start, &[u], &Forecast::none(), 0.02 * (u - 50.0))
            .unwrap();
    }
    let controls = uniform(&mut rng, 300, None);
    let mut states = vec![start.clone(); 50];
    let mut scratch = Scratch::new();

    let mut group = c.benchmark_group("rollout");
    group.bench_function("plain", |b| {
        b.iter(|| {
            rollout(
                &narx,
                &start,
                &mut states,
                black_box(&controls),
                &mut scratch,
            )
        })
    });
    group.bench_function("mean", |b| {
        b.iter(|| {
            rollout(
                &mean,
                &start,
                &mut states,
                black_box(&controls),
                &mut scratch,
            )
        })
    });
    group.bench_function("sampled", |b| {
        b.iter(|| {
            rollout(
                &sampled,
                &start,
                &mut states,
                black_box(&controls),
                &mut scratch,
            )
        })
    });
    group.bench_function("adaptive", |b| {
        b.iter(|| {
            rollout(
                &adaptive,
                &start,
                &mut states,
                black_box(&controls),
                &mut scratch,
            )
        })
    });
    group.finish();
}

// The macro generates an undocumented function.
#[allow(missing_docs)]
mod group {
    use super::*;
    criterion_group!(benches, kmeans, rollouts);
}
use group::benches;
criterion_main!(benches);
