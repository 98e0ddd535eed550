//! NARX dynamics: rollouts against manual rollouts and the true system, batched against
//! per-sample steps bit for bit, forecast handling, state bookkeeping.

use proptest::prelude::*;
use rand::Rng;
use sampo_core::SampleRng;
use sampo_core::learned::{
    FeatureSpec, LinearModel, LinearParams, NarxDynamics, NarxState, NonlinearFeature, Recording,
    Regressor, Residual, Signal, Target, build_training_set,
};
use sampo_core::{Dynamics, Forecast, Scratch};

use super::common::{Bins, rng, staircase};

/// y at 0, -1; u0 at 0, -1; u1 at -2; e0 at -1, 0, +1.
fn spec(target: Target) -> FeatureSpec {
    FeatureSpec {
        output: Signal::lags("y", 2),
        inputs: vec![Signal::new("u0", [0, -1]), Signal::new("u1", [-2])],
        exogenous: vec![Signal::new("e0", [-1, 0, 1])],
        target,
    }
}

const FEATURES: usize = 8;

/// A nonlinear composite with random coefficients: linear + tanh terms, plus a binned residual.
fn random_model(r: &mut SampleRng) -> Residual<LinearModel, Bins> {
    let coefficients = (0..FEATURES).map(|_| r.random_range(-0.5..0.5)).collect();
    let nonlinear = vec![
        NonlinearFeature::Tanh {
            feature: 2,
            scale: 3.0,
        },
        NonlinearFeature::Product { a: 0, b: 7 },
    ];
    let base = LinearModel::new(coefficients, 0.1, nonlinear, vec![-0.3, 0.05]).unwrap();
    let residual = Bins {
        num_features: FEATURES,
        feature: 0,
        lo: -2.0,
        width: 0.25,
        values: (0..16).map(|_| r.random_range(-0.1..0.1)).collect(),
    };
    Residual::new(base, residual).unwrap()
}

/// A random recording of length `len` (inputs two channels, one exogenous signal).
fn random_recording(r: &mut SampleRng, len: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let y = (0..len).map(|_| r.random_range(-1.5..1.5)).collect();
    let u = (0..2 * len).map(|_| r.random_range(-1.0..1.0)).collect();
    let e = (0..len).map(|t| (0.3 * t as f64).sin()).collect();
    (y, u, e)
}

#[test]
fn rollout_equals_a_manual_rollout() {
    let mut r = rng(20);
    let model = random_model(&mut r);
    let (y, u, e) = random_recording(&mut r, 30);
    let rec = Recording {
        outputs: &y,
        inputs: &u,
        exogenous: &e,
    };
    let horizon = 10;
    let t0 = 5;
    let controls: Vec<f64> = (0..2 * horizon)
        .map(|_| r.random_range(-1.0..1.0))
        .collect();
    let forecast = Forecast::from_rows(horizon + 1, 1, e[t0..t0 + horizon + 1].to_vec()).unwrap();

    for target in [Target::Increment, Target::Absolute] {
        let narx = NarxDynamics::new(spec(target), &model).unwrap();
        let mut state = narx.state_from_recording(&rec, t0).unwrap();
        let mut batched = vec![state.clone()];

        // Manual: chronological histories, rows written out by hand.
        let mut ys: Vec<f64> = y[..=t0].to_vec();
        let mut us: Vec<[f64; 2]> = (0..t0).map(|t| [u[2 * t], u[2 * t + 1]]).collect();
        for k in 0..horizon {
            let t = t0 + k;
            let control = [controls[2 * k], controls[2 * k + 1]];
            us.push(control);
            let row = [
                ys[t],
                ys[t - 1],
                us[t][0],
                us[t - 1][0],
                us[t - 2][1],
                e[t - 1],
                e[t],
                e[t + 1],
            ];
            let p = model.predict_row(&row);
            ys.push(match target {
                Target::Increment => ys[t] + p,
                Target::Absolute => p,
            });

            narx.step(&mut state, &control, k, &forecast);
            narx.step_batch(&mut batched, &control, k, &forecast);
            assert_eq!(state.output().to_bits(), ys[t + 1].to_bits(), "step {k}");
            assert_eq!(batched[0], state, "step {k}");
        }
        assert_eq!(state.outputs(), [ys[t0 + horizon], ys[t0 + horizon - 1]]);
    }
}

/// An exactly identified model predicts the true system many steps ahead.
#[test]
fn identified_linear_model_tracks_the_true_system() {
    let mut r = rng(21);
    let len = 500;
    let u0 = staircase(&mut r, len, 3, 1.0);
    let u1 = staircase(&mut r, len, 5, 1.0);
    let u: Vec<f64> = u0.iter().zip(&u1).flat_map(|(a, b)| [*a, *b]).collect();
    let e: Vec<f64> = (0..len).map(|t| (0.2 * t as f64).sin()).collect();
    let truth = |y0: f64, y1: f64, a0: f64, a1: f64, b2: f64, e1: f64, e0: f64, e2: f64| {
        0.5 * y0 + 0.2 * y1 + 0.4 * a0 - 0.1 * a1 + 0.3 * b2 + 0.05 * e1 - 0.2 * e0 + 0.1 * e2
    };
    let mut y = vec![0.0; len];
    for t in 2..len - 1 {
        y[t + 1] = truth(
            y[t],
            y[t - 1],
            u0[t],
            u0[t - 1],
            u1[t - 2],
            e[t - 1],
            e[t],
            e[t + 1],
        );
    }
    let spec = spec(Target::Absolute);
    let rec = Recording {
        outputs: &y,
        inputs: &u,
        exogenous: &e,
    };
    let data = build_training_set(&spec, &[rec]).unwrap();
    let model = LinearParams::default()
        .fit(&data.features, &data.targets)
        .unwrap();
    let narx = NarxDynamics::new(spec, model).unwrap();
    let t0 = 100;
    let horizon = 50;
    let forecast = Forecast::from_rows(horizon + 1, 1, e[t0..=t0 + horizon].to_vec()).unwrap();
    let mut state = narx.state_from_recording(&rec, t0).unwrap();
    for k in 0..horizon {
        let t = t0 + k;
        narx.step(&mut state, &u[2 * t..2 * t + 2], k, &forecast);
        assert!(
            (state.output() - y[t + 1]).abs() < 1e-9,
            "step {k}: {} vs {}",
            state.output(),
            y[t + 1]
        );
    }
}

fn random_states(
    narx: &NarxDynamics<impl Regressor>,
    r: &mut SampleRng,
    count: usize,
) -> Vec<NarxState> {
    (0..count)
        .map(|_| {
            let mut state = narx.constant_state(0.0, &[0.0, 0.0], &[0.0]).unwrap();
            for _ in 0..4 {
                let u = [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)];
                let e = [r.random_range(-1.0..1.0)];
                narx.observe(&mut state, &u, &e, r.random_range(-2.0..2.0))
                    .unwrap();
            }
            state
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// One batched step over any number of samples gives every sample exactly what `step` gives,
    /// whatever the batch split, through every batched entry point.
    #[test]
    fn batched_step_equals_per_sample_step(
        seed in any::<u64>(),
        samples in 1usize..70,
        split in 0usize..70,
        k in 0usize..8,
    ) {
        let mut r = rng(seed);
        let model = random_model(&mut r);
        let narx = NarxDynamics::new(spec(Target::Increment), &model).unwrap();
        let boxed: Box<dyn Regressor> = Box::new(model.clone());
        let narx_dyn = NarxDynamics::new(spec(Target::Increment), boxed).unwrap();
        let states = random_states(&narx, &mut r, samples);
        let controls: Vec<f64> = (0..2 * samples).map(|_| r.random_range(-1.0..1.0)).collect();
        let rows: Vec<f64> = (0..6).map(|_| r.random_range(-1.0..1.0)).collect();
        let forecast = Forecast::from_rows(6, 1, rows).unwrap();

        let mut single = states.clone();
        for (state, control) in single.iter_mut().zip(controls.chunks_exact(2)) {
            narx.step(state, control, k, &forecast);
        }
        let mut batched = states.clone();
        narx.step_batch(&mut batched, &controls, k, &forecast);
        prop_assert_eq!(&batched, &single);

        let split = split.min(samples);
        let mut halves = states.clone();
        let mut scratch = Scratch::new();
        let (a, b) = halves.split_at_mut(split);
        narx.step_batch_with_scratch(a, &controls[..2 * split], k, &forecast, &mut scratch);
        narx.step_batch_with_scratch(b, &controls[2 * split..], k, &forecast, &mut scratch);
        prop_assert_eq!(&halves, &single);

        let mut through_trait = states.clone();
        Dynamics::step_batch(&&narx_dyn, &mut through_trait, &controls, k, &forecast);
        prop_assert_eq!(&through_trait, &single);
    }
}

#[test]
fn forecast_rows_past_the_end_repeat_the_last_row() {
    let model = LinearModel::new(
        vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        0.0,
        vec![],
        vec![],
    )
    .unwrap();
    let narx = NarxDynamics::new(spec(Target::Absolute), model).unwrap();
    let forecast = Forecast::from_rows(3, 1, vec![1.0, 2.0, 3.0]).unwrap();
    let mut state = narx.constant_state(0.0, &[0.0, 0.0], &[0.0]).unwrap();
    // The model outputs e0(k+1): rows 1, 2, then the last row (2) repeated.
    let mut seen = Vec::new();
    for k in 0..5 {
        narx.step(&mut state, &[0.0, 0.0], k, &forecast);
        seen.push(state.output());
    }
    assert_eq!(seen, [2.0, 3.0, 3.0, 3.0, 3.0]);
    // e0(k-1) is what the forecast said at k-1.
    assert_eq!(state.past_exogenous()[0], 3.0);

    // A forecast without the column yields NaN, which the optimizer treats as an invalid sample.
    narx.step(&mut state, &[0.0, 0.0], 0, &Forecast::none());
    assert!(state.output().is_nan());
}

#[test]
fn observe_keeps_the_state_in_sync_with_a_recording() {
    let mut r = rng(22);
    let (y, u, e) = random_recording(&mut r, 20);
    let rec = Recording {
        outputs: &y,
        inputs: &u,
        exogenous: &e,
    };
    let narx = NarxDynamics::new(spec(Target::Increment), random_model(&mut r)).unwrap();
    let mut state = narx.state_from_recording(&rec, 4).unwrap();
    for t in 4..19 {
        narx.observe(&mut state, &u[2 * t..2 * t + 2], &e[t..=t], y[t + 1])
            .unwrap();
        assert_eq!(state, narx.state_from_recording(&rec, t + 1).unwrap());
    }
    // Layout: y(k), y(k-1); per channel u(k-1), u(k-2); e(k-1).
    let t = 19;
    assert_eq!(state.outputs(), [y[t], y[t - 1]]);
    assert_eq!(
        state.past_inputs(),
        [
            u[2 * (t - 1)],
            u[2 * (t - 2)],
            u[2 * (t - 1) + 1],
            u[2 * (t - 2) + 1]
        ]
    );
    assert_eq!(state.past_exogenous(), [e[t - 1]]);
    assert_eq!(narx.control_dim(), 2);
    assert_eq!(narx.num_features(), FEATURES);
    assert_eq!(narx.feature_names()[4], "u1(k-2)");
}

#[test]
fn clone_from_reuses_the_buffers() {
    let mut r = rng(23);
    let narx = NarxDynamics::new(spec(Target::Increment), random_model(&mut r)).unwrap();
    let states = random_states(&narx, &mut r, 2);
    let mut target = states[0].clone();
    let pointers = (
        target.outputs().as_ptr(),
        target.past_inputs().as_ptr(),
        target.past_exogenous().as_ptr(),
    );
    target.clone_from(&states[1]);
    assert_eq!(target, states[1]);
    assert_eq!(
        pointers,
        (
            target.outputs().as_ptr(),
            target.past_inputs().as_ptr(),
            target.past_exogenous().as_ptr(),
        )
    );
}
