//! After the first control step, the controller's iterations allocate nothing.
//!
//! A binary of its own because it installs a counting global allocator, and without the libtest
//! harness (`harness = false`): the check runs on the main thread of a process with no other
//! thread, so nothing else can allocate while the counter watches (under libtest, the harness
//! thread can allocate inside the window).

use sampo_core::{
    BoxRate, ControllerSettings, DiagonalGaussian, Dynamics, Exponential, Forecast, FullGaussian,
    GaussianSettings, InputBounds, McEmSettings, Policy, Problem, QuadraticTracking,
    RecedingHorizon, SafetyNet, SigmoidRankElites, Weighting,
};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};
use std::alloc::System;

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// A damped oscillator driven by the input and by forecast column 0.
struct Oscillator;

impl Dynamics for Oscillator {
    type State = [f64; 2];
    fn control_dim(&self) -> usize {
        1
    }
    fn step(&self, x: &mut [f64; 2], u: &[f64], k: usize, w: &Forecast) {
        let dt = 0.05;
        let a = -4.0 * x[0] - 0.4 * x[1] + u[0] + w.row(k)[0];
        *x = [x[0] + dt * x[1], x[1] + dt * a];
    }
}

fn allocations_after_warm_up<P: Policy, W: Weighting>(
    policy: P,
    weighting: W,
    samples: usize,
) -> usize {
    let horizon = 6;
    let bounds = InputBounds::uniform(1, -2.0, 2.0).unwrap();
    let cost = QuadraticTracking::new(
        |x: &[f64; 2], y: &mut [f64]| y[0] = x[0],
        vec![1.0],
        vec![0.01],
        vec![0.0],
        horizon,
    )
    .unwrap()
    .with_terminal(vec![2.0])
    .unwrap();
    let constraint = BoxRate::with_rate(bounds.clone(), vec![0.5]).unwrap();
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    };
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: Oscillator,
            cost,
            constraint,
        },
        policy,
        weighting,
        SafetyNet::new(bounds, vec![0.0]).unwrap(),
        settings,
    )
    .unwrap();
    let mut forecast = Forecast::zeros(horizon, 1);
    let mut x = [1.0, 0.0];
    let run = |steps: usize,
               x: &mut [f64; 2],
               forecast: &mut Forecast,
               controller: &mut RecedingHorizon<_, _, _, _, _>| {
        for t in 0..steps {
            for (k, w) in forecast.as_mut_slice().iter_mut().enumerate() {
                *w = 0.1 * ((t + k) as f64 * 0.3).sin();
            }
            let u = controller.step(x, forecast).input[0];
            Oscillator.step(x, &[u], 0, forecast);
        }
    };
    // The first step sizes the workspace (which also shows the counter is live).
    let warm_up = Region::new(GLOBAL);
    run(1, &mut x, &mut forecast, &mut controller);
    assert!(warm_up.change().allocations > 0);
    let region = Region::new(GLOBAL);
    run(10, &mut x, &mut forecast, &mut controller);
    let change = region.change();
    change.allocations + change.reallocations
}

fn gaussian(horizon: usize) -> GaussianSettings {
    GaussianSettings {
        horizon,
        ..GaussianSettings::default()
    }
}

fn controller_steps_do_not_allocate_after_the_first() {
    // The single-batch path (M_s <= batch_size): no rayon task is spawned either.
    let full = allocations_after_warm_up(
        FullGaussian::new(gaussian(6)).unwrap(),
        SigmoidRankElites::default(),
        50,
    );
    let diagonal = allocations_after_warm_up(
        DiagonalGaussian::new(gaussian(6)).unwrap(),
        Exponential { lambda: 0.5 },
        50,
    );
    assert_eq!((full, diagonal), (0, 0));
}

fn main() {
    controller_steps_do_not_allocate_after_the_first();
    println!("allocation: 1 passed, 0 failed");
}
