//! (f) Samples with a non-finite rollout or cost get weight 0; if all are non-finite the status
//! is `NumericalError` and the applied input is the safe fallback.

use sampo_core::{
    ControllerSettings, Cost, Dynamics, Forecast, FullGaussian, GaussianSettings, InputBounds,
    McEmSettings, Problem, QuadraticTracking, RecedingHorizon, SafetyNet, SigmoidRankElites,
    Status, Unconstrained,
};

use super::common::NanAbove;

fn controller<C: Cost<f64>>(
    nan_above: f64,
    cost: C,
    iterations: usize,
) -> RecedingHorizon<NanAbove, C, Unconstrained, FullGaussian, SigmoidRankElites> {
    controller_for(NanAbove { nan_above }, cost, iterations, 0.25)
}

/// 200 samples over a horizon of 3, inputs in [-2, 2], `neutral` as the fallback input.
fn controller_for<D: Dynamics, C: Cost<D::State>>(
    dynamics: D,
    cost: C,
    iterations: usize,
    neutral: f64,
) -> RecedingHorizon<D, C, Unconstrained, FullGaussian, SigmoidRankElites> {
    let policy = FullGaussian::new(GaussianSettings {
        horizon: 3,
        ..GaussianSettings::default()
    })
    .unwrap();
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples: 200,
            iterations,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    };
    RecedingHorizon::new(
        Problem {
            dynamics,
            cost,
            constraint: Unconstrained,
        },
        policy,
        SigmoidRankElites::default(),
        SafetyNet::new(InputBounds::uniform(1, -2.0, 2.0).unwrap(), vec![neutral]).unwrap(),
        settings,
    )
    .unwrap()
}

fn track_minus_one() -> QuadraticTracking<impl Fn(&f64, &mut [f64]) + Send + Sync> {
    let mut cost = QuadraticTracking::new(
        |x: &f64, y: &mut [f64]| y[0] = *x,
        vec![1.0],
        vec![0.0],
        vec![0.0],
        3,
    )
    .unwrap();
    cost.reference_mut().fill(-1.0);
    cost
}

#[test]
fn nan_samples_get_zero_weight() {
    // Inputs above 0.5 make the model return NaN: about a third of the samples at first.
    let mut c = controller(0.5, track_minus_one(), 1);
    let report = c.step(&0.0, &Forecast::none());
    assert_eq!(report.outcome.status, Status::MaxIterations);
    let invalid_reported = report.outcome.invalid_samples;
    assert!((20..=150).contains(&invalid_reported), "{invalid_reported}");
    assert!(report.outcome.best_cost.is_finite() && report.outcome.mean_cost.is_finite());
    let u = report.input[0];
    assert!(u.is_finite() && (-2.0..=2.0).contains(&u));
    let ws = c.workspace();
    let mut invalid = 0;
    for (cost, weight) in ws.costs().iter().zip(ws.weights()) {
        if !cost.is_finite() {
            invalid += 1;
            assert_eq!(*weight, 0.0);
        }
    }
    assert_eq!(invalid, invalid_reported);
}

#[test]
fn all_nan_rollouts_give_a_numerical_error_and_the_neutral_input() {
    let mut c = controller(-1e9, track_minus_one(), 3);
    let report = c.step(&0.0, &Forecast::none());
    assert_eq!(report.outcome.status, Status::NumericalError);
    assert_eq!(report.input, &[0.25]);
    assert_eq!(report.outcome.iterations, 1);
    assert_eq!(report.outcome.invalid_samples, 200);
    assert!(report.outcome.best_cost.is_nan());
    // The next step falls back to the previous applied input (here the same neutral input).
    let report = c.step(&0.0, &Forecast::none());
    assert_eq!(report.outcome.status, Status::NumericalError);
    assert_eq!(report.input, &[0.25]);
}

/// A cost that is NaN everywhere.
struct NanCost;

impl Cost<f64> for NanCost {
    fn stage(&self, _x: &f64, _u: &[f64], _k: usize, _w: &Forecast) -> f64 {
        f64::NAN
    }
}

#[test]
fn all_nan_costs_give_a_numerical_error_and_a_safe_input() {
    let mut c = controller(1e9, NanCost, 3);
    let report = c.step(&0.0, &Forecast::none());
    assert_eq!(report.outcome.status, Status::NumericalError);
    assert_eq!(report.input, &[0.25]);
    assert!(report.multipliers.is_empty());
}

/// `x += u`; a second state component, which the cost does not read, turns NaN once an input
/// exceeds 0.5. `check` says whether the model reports that through `state_is_finite`.
struct HiddenNan {
    check: bool,
}

impl Dynamics for HiddenNan {
    type State = [f64; 2];
    fn control_dim(&self) -> usize {
        1
    }
    fn step(&self, x: &mut [f64; 2], u: &[f64], _k: usize, _w: &Forecast) {
        x[0] += u[0];
        if u[0] > 0.5 {
            x[1] = f64::NAN;
        }
    }
    fn state_is_finite(&self, x: &[f64; 2]) -> bool {
        !self.check || x.iter().all(|v| v.is_finite())
    }
}

#[test]
fn a_state_the_model_reports_non_finite_gets_zero_weight() {
    let run = |check: bool| {
        let mut cost = QuadraticTracking::new(
            |x: &[f64; 2], y: &mut [f64]| y[0] = x[0],
            vec![1.0],
            vec![0.0],
            vec![0.0],
            3,
        )
        .unwrap();
        // Tracking +3 rewards large inputs, exactly those that spoil the hidden component.
        cost.reference_mut().fill(3.0);
        let mut c = controller_for(HiddenNan { check }, cost, 1, 0.0);
        let report = c.step(&[0.0, 0.0], &Forecast::none());
        assert_eq!(report.outcome.status, Status::MaxIterations);
        let (u, invalid) = (report.input[0], report.outcome.invalid_samples);
        let ws = c.workspace();
        let spoiled = ws
            .samples()
            .chunks_exact(3)
            .filter(|s| s.iter().any(|&u| u > 0.5))
            .count();
        for (cost, weight) in ws.costs().iter().zip(ws.weights()) {
            if !cost.is_finite() {
                assert_eq!(*weight, 0.0);
            }
        }
        (invalid, spoiled, u)
    };
    let (invalid, spoiled, u_checked) = run(true);
    assert!(spoiled > 20, "{spoiled}");
    assert_eq!(invalid, spoiled);
    // Without the check the spoiled samples rank best and pull the input up.
    let (invalid, _, u_unchecked) = run(false);
    assert_eq!(invalid, 0);
    assert!(u_checked < u_unchecked, "{u_checked} vs {u_unchecked}");
    assert!(u_checked <= 0.5 + 1e-12, "{u_checked}");
}
