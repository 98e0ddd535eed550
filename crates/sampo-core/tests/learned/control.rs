//! A learned model in the loop: identify a plant from data, then track a reference with the
//! receding-horizon controller on the learned NARX dynamics.

use sampo_core::learned::{
    FeatureSpec, LinearParams, NarxDynamics, NarxState, Recording, Signal, Target,
    build_training_set,
};
use sampo_core::{
    BoxRate, ControllerSettings, Forecast, FullGaussian, GaussianSettings, InputBounds,
    McEmSettings, Problem, QuadraticTracking, RecedingHorizon, SafetyNet, SigmoidRankElites,
    Status,
};

use super::common::{SEED, rng, staircase};

/// The plant: `y(t+1) = 0.9 y(t) + 0.2 u(t) + 0.1 e(t)`, with a known disturbance `e`.
fn plant(y: f64, u: f64, e: f64) -> f64 {
    0.9 * y + 0.2 * u + 0.1 * e
}

#[test]
fn controller_tracks_a_reference_on_a_learned_model() {
    let mut r = rng(30);
    let len = 300;
    let u = staircase(&mut r, len, 4, 1.0);
    let e = staircase(&mut r, len, 25, 0.5);
    let mut y = vec![0.0; len];
    for t in 0..len - 1 {
        y[t + 1] = plant(y[t], u[t], e[t]);
    }
    let spec = FeatureSpec {
        output: Signal::lags("y", 1),
        inputs: vec![Signal::lags("u", 1)],
        exogenous: vec![Signal::lags("e0", 1)],
        target: Target::Increment,
    };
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

    let horizon = 6;
    let mut cost = QuadraticTracking::new(
        |x: &NarxState, out: &mut [f64]| out[0] = x.output(),
        vec![1.0],
        vec![0.01],
        vec![0.0],
        horizon,
    )
    .unwrap();
    cost.reference_mut().fill(1.0);
    let bounds = InputBounds::uniform(1, -2.0, 2.0).unwrap();
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: &narx,
            cost,
            constraint: BoxRate::new(bounds.clone()),
        },
        FullGaussian::new(GaussianSettings {
            horizon,
            initial_mean: vec![0.0],
            initial_variance: vec![0.25],
            min_variance: 1e-6,
        })
        .unwrap(),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.0]).unwrap(),
        ControllerSettings {
            optimizer: McEmSettings {
                seed: SEED,
                ..McEmSettings::default()
            },
            ..ControllerSettings::default()
        },
    )
    .unwrap();

    // Ignoring the forecast would leave an offset of about 0.15 after t = 30.
    let disturbance = |t: usize| if t >= 30 { -1.5 } else { 0.0 };
    let mut state = narx.constant_state(0.0, &[0.0], &[0.0]).unwrap();
    let mut forecast = Forecast::zeros(horizon, 1);
    let mut output = 0.0;
    let mut errors = Vec::new();
    for t in 0..60 {
        for k in 0..horizon {
            forecast.row_mut(k)[0] = disturbance(t + k);
        }
        let applied = controller.step(&state, &forecast).input[0];
        assert!(applied.is_finite() && applied.abs() <= 2.0, "u = {applied}");
        output = plant(output, applied, disturbance(t));
        narx.observe(&mut state, &[applied], &[disturbance(t)], output)
            .unwrap();
        errors.push((output - 1.0).abs());
    }
    // Settled before and after the (forecast) disturbance step at t = 30.
    let worst = |range: std::ops::Range<usize>| errors[range].iter().copied().fold(0.0, f64::max);
    assert!(
        worst(20..30) < 0.05,
        "before the disturbance: {:?}",
        &errors[20..30]
    );
    assert!(
        worst(50..60) < 0.05,
        "after the disturbance: {:?}",
        &errors[50..60]
    );
}

#[test]
fn a_state_of_another_model_gives_nan_not_a_panic() {
    let small = NarxDynamics::new(
        FeatureSpec {
            output: Signal::lags("y", 1),
            inputs: vec![Signal::lags("u", 1)],
            exogenous: vec![],
            target: Target::Increment,
        },
        sampo_core::learned::LinearModel::new(vec![0.5, 0.5], 0.0, vec![], vec![]).unwrap(),
    )
    .unwrap();
    let large = NarxDynamics::new(
        FeatureSpec {
            output: Signal::lags("y", 3),
            inputs: vec![Signal::lags("u", 3)],
            exogenous: vec![],
            target: Target::Increment,
        },
        sampo_core::learned::LinearModel::new(vec![0.1; 6], 0.0, vec![], vec![]).unwrap(),
    )
    .unwrap();
    let mut foreign = small.constant_state(1.0, &[0.0], &[]).unwrap();
    sampo_core::Dynamics::step(&large, &mut foreign, &[0.5], 0, &Forecast::none());
    assert!(foreign.output().is_nan());
    let mut foreign = small.constant_state(1.0, &[0.0], &[]).unwrap();
    assert_eq!(
        large.observe(&mut foreign, &[0.0], &[], 1.0).unwrap_err(),
        sampo_core::learned::LearnedError::DimensionMismatch {
            field: "state outputs",
            expected: 3,
            found: 1
        }
    );
}

#[test]
fn a_forecast_without_the_row_a_model_reads_ahead_is_a_typed_error() {
    // `e0` at offsets 0 and 1: step k reads forecast rows k and k + 1, so a horizon of 4 steps
    // reads 5 rows. A forecast of 4 rows used to be accepted (the controller checked the
    // horizon) and the last step read row 3 again in place of row 4.
    let spec = FeatureSpec {
        output: Signal::lags("y", 1),
        inputs: vec![Signal::lags("u", 1)],
        exogenous: vec![Signal::new("e0", [0, 1])],
        target: Target::Increment,
    };
    let model =
        sampo_core::learned::LinearModel::new(vec![0.1, 0.2, 0.3, 0.4], 0.0, vec![], vec![])
            .unwrap();
    let narx = NarxDynamics::new(spec, model).unwrap();
    let horizon = 4;
    assert_eq!(
        sampo_core::Dynamics::forecast_rows_needed(&narx, horizon),
        5
    );
    let bounds = InputBounds::uniform(1, -2.0, 2.0).unwrap();
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: &narx,
            cost: QuadraticTracking::new(
                |x: &NarxState, out: &mut [f64]| out[0] = x.output(),
                vec![1.0],
                vec![0.01],
                vec![0.0],
                horizon,
            )
            .unwrap(),
            constraint: BoxRate::new(bounds.clone()),
        },
        FullGaussian::new(GaussianSettings {
            horizon,
            ..GaussianSettings::default()
        })
        .unwrap(),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.0]).unwrap(),
        ControllerSettings::default(),
    )
    .unwrap();
    let state = narx.constant_state(0.0, &[0.0], &[0.0]).unwrap();
    let report = controller.step(&state, &Forecast::zeros(horizon, 1));
    assert_eq!(report.outcome.status, Status::InvalidInput);
    assert_eq!(
        report.error,
        Some(&sampo_core::Error::ForecastTooShort {
            rows: horizon,
            needed: horizon + 1
        })
    );
    let report = controller.step(&state, &Forecast::zeros(horizon + 1, 1));
    assert_eq!(report.error, None);
    assert_ne!(report.outcome.status, Status::InvalidInput);
}
