//! Optimizer overhead per control step.
//!
//! - `control_step/paper`: the paper's settings (N = 6, M_I = 5, M_s = 50, n_u = 1) on a trivial
//!   scalar dynamics, so the time is the optimizer's own overhead (sampling, sorting, weights,
//!   fit, dual, safety net).
//! - `scaling/{threads}/{M_s}`: M_s from 50 to 5000 on 1 and 2 rayon threads.
//!
//! Run with `cargo bench -p sampo-core --bench optimizer`.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use sampo_core::{
    BoxRate, ControllerSettings, Cost, Dynamics, Forecast, FullGaussian, GaussianSettings,
    InputBounds, McEmSettings, Problem, QuadraticTracking, RecedingHorizon, SafetyNet,
    SigmoidRankElites,
};

/// `x_{k+1} = 0.9 x_k + 0.1 u_k`: as cheap as a model gets.
struct Trivial;

impl Dynamics for Trivial {
    type State = f64;
    fn control_dim(&self) -> usize {
        1
    }
    fn step(&self, x: &mut f64, u: &[f64], _k: usize, _w: &Forecast) {
        *x = 0.9 * *x + 0.1 * u[0];
    }
}

fn controller(
    samples: usize,
) -> RecedingHorizon<Trivial, impl Cost<f64>, BoxRate, FullGaussian, SigmoidRankElites> {
    let horizon = 6;
    let cost = QuadraticTracking::new(
        |x: &f64, y: &mut [f64]| y[0] = *x,
        vec![1.0],
        vec![0.01],
        vec![50.0],
        horizon,
    )
    .unwrap();
    let bounds = InputBounds::uniform(1, 40.0, 60.0).unwrap();
    RecedingHorizon::new(
        Problem {
            dynamics: Trivial,
            cost,
            constraint: BoxRate::new(bounds.clone()),
        },
        FullGaussian::new(GaussianSettings {
            horizon,
            initial_mean: vec![50.0],
            initial_variance: vec![4.0],
            ..GaussianSettings::default()
        })
        .unwrap(),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![50.0]).unwrap(),
        ControllerSettings {
            optimizer: McEmSettings {
                samples,
                ..McEmSettings::default()
            },
            ..ControllerSettings::default()
        },
    )
    .unwrap()
}

fn paper_settings(c: &mut Criterion) {
    let mut ctl = controller(50);
    let forecast = Forecast::none();
    let mut x = 1.0;
    c.bench_function("control_step/paper", |b| {
        b.iter(|| {
            let u = ctl.step(black_box(&x), &forecast).input[0];
            x = 0.9 * x + 0.1 * (u - 50.0);
            black_box(u)
        })
    });
}

fn scaling(c: &mut Criterion) {
    let mut group = c.benchmark_group("scaling");
    group.sample_size(20);
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        for samples in [50usize, 500, 5000] {
            let mut ctl = controller(samples);
            let forecast = Forecast::none();
            group.bench_with_input(
                BenchmarkId::new(format!("{threads}_threads"), samples),
                &samples,
                |b, _| {
                    pool.install(|| {
                        b.iter(|| black_box(ctl.step(black_box(&1.0), &forecast).input[0]))
                    })
                },
            );
        }
    }
    group.finish();
}

// The macro generates an undocumented function.
#[allow(missing_docs)]
mod group {
    use super::*;
    criterion_group!(benches, paper_settings, scaling);
}
use group::benches;
criterion_main!(benches);
