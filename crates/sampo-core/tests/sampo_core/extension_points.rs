//! sampo-core's extension points from outside: a user's own implementation of every plugin
//! trait, on small plants unlike the inertial platform, asserting the contract each trait's
//! docs state and that the optimizer and the controller honour it.

use sampo_core::dual::total_violation;
use sampo_core::{
    Constraint, ControllerSettings, Cost, DiagonalGaussian, Dynamics, Forecast, FullGaussian,
    GaussianSettings, InputBounds, McEmSettings, Policy, Problem, RecedingHorizon, SafetyNet,
    SampleHandling, SigmoidRankElites, Status,
};

use super::common::SEED;

// ---------------------------------------------------------------------------------------------
// A first-order heater: `x <- 0.9 x + 0.1 u`, inputs in [-1, 1].
// ---------------------------------------------------------------------------------------------

#[derive(Clone, Copy, Debug)]
struct Heater;

impl Dynamics for Heater {
    type State = f64;
    fn control_dim(&self) -> usize {
        1
    }
    fn step(&self, x: &mut f64, u: &[f64], _k: usize, _forecast: &Forecast) {
        *x = 0.9 * *x + 0.1 * u[0];
    }
}

/// `(x - target)^2 + 0.01 u^2`.
struct Reach(f64);

impl Cost<f64> for Reach {
    fn stage(&self, x: &f64, u: &[f64], _k: usize, _forecast: &Forecast) -> f64 {
        (x - self.0).powi(2) + 0.01 * u[0] * u[0]
    }
}

/// Two components per horizon step, no projection (the dual and the safety net handle it):
/// `u_k <= ceiling`, and `|u_k - obstacle| >= margin`, an input kept away from an obstacle
/// that may be absent (`obstacle = inf`: the distance is infinite, the component `-inf`,
/// satisfied by any amount).
struct CeilingAndObstacle {
    ceiling: f64,
    obstacle: f64,
    margin: f64,
}

impl Constraint for CeilingAndObstacle {
    fn components(&self, horizon: usize) -> usize {
        2 * horizon
    }
    fn evaluate(&self, inputs: &[f64], _previous: Option<&[f64]>, out: &mut [f64]) {
        for (c, &u) in out.chunks_exact_mut(2).zip(inputs) {
            c[0] = u - self.ceiling;
            c[1] = self.margin - (u - self.obstacle).abs();
        }
    }
    fn control_dim(&self) -> Option<usize> {
        Some(1)
    }
}

/// A component of `-inf` is satisfied by an unbounded amount: it adds nothing to the total
/// violation, unlike NaN (unknown), which makes the total NaN; `+inf` is an infinite violation.
#[test]
fn a_minus_infinite_component_is_satisfied_not_nan() {
    assert_eq!(total_violation(&[f64::NEG_INFINITY, 0.5, -1.0]), 0.5);
    assert_eq!(total_violation(&[f64::NEG_INFINITY]), 0.0);
    assert!(total_violation(&[f64::NEG_INFINITY, f64::NAN]).is_nan());
    assert_eq!(total_violation(&[f64::INFINITY, -1.0]), f64::INFINITY);
    assert!(total_violation(&[f64::INFINITY, f64::NEG_INFINITY, f64::NAN]).is_nan());
    // Bounds near f64::MAX: `lower - u` overflows to -inf at the upper bound.
    let bounds = InputBounds::uniform(1, -f64::MAX, f64::MAX).unwrap();
    let mut out = [0.0; 2];
    bounds.evaluate(&[f64::MAX], None, &mut out);
    assert_eq!(out, [0.0, f64::NEG_INFINITY]);
    assert_eq!(total_violation(&out), 0.0);
}

/// The controller's reports and its landing in the constraint set treat `-inf` as satisfied:
/// with the obstacle absent, the plan is moved under the ceiling (the bisection towards a
/// feasible anchor needs the anchor's violation to be 0) and reports no violation.
#[test]
fn a_minus_infinite_component_does_not_poison_the_landing_or_the_reports() {
    for handling in [SampleHandling::Project, SampleHandling::AsDrawn] {
        let horizon = 5;
        let bounds = InputBounds::uniform(1, -1.0, 1.0).unwrap();
        let constraint = CeilingAndObstacle {
            ceiling: 0.5,
            obstacle: f64::INFINITY,
            margin: 0.1,
        };
        let settings = ControllerSettings {
            optimizer: McEmSettings {
                samples: 64,
                iterations: 4,
                seed: SEED,
                sample_handling: handling,
                ..McEmSettings::default()
            },
            ..ControllerSettings::default()
        };
        let mut controller = RecedingHorizon::new(
            Problem {
                dynamics: Heater,
                cost: Reach(1.0),
                constraint,
            },
            FullGaussian::new(GaussianSettings {
                horizon,
                initial_variance: vec![0.25],
                ..GaussianSettings::default()
            })
            .unwrap(),
            SigmoidRankElites::default(),
            SafetyNet::new(bounds, vec![0.0]).unwrap(),
            settings,
        )
        .unwrap();
        let mut x = 0.0;
        let mut above = 0;
        for step in 0..30 {
            let report = controller.step(&x, &Forecast::none());
            assert!(report.error.is_none(), "{handling:?} step {step}");
            assert_ne!(report.outcome.status, Status::NumericalError);
            let u = report.input[0];
            assert_eq!(
                report.output_violation, 0.0,
                "{handling:?} step {step}: u = {u}"
            );
            assert!(u <= 0.5 && u >= -1.0, "{handling:?} step {step}: u = {u}");
            assert!(
                !report.mean_violation.is_nan(),
                "{handling:?} step {step}: the mean's violation is NaN"
            );
            assert!(report.outcome.sample_violation.is_finite());
            assert!(
                report
                    .multipliers
                    .iter()
                    .all(|m| m.is_finite() && *m >= 0.0)
            );
            // The obstacle's multipliers (odd components) never move: always satisfied.
            assert!(
                report
                    .multipliers
                    .iter()
                    .skip(1)
                    .step_by(2)
                    .all(|m| *m == 0.0)
            );
            above += usize::from(report.mean_violation > 0.0);
            Heater.step(&mut x, &[u], 0, &Forecast::none());
        }
        // The target (x = 1 needs u = 1) lies beyond the ceiling: the mean leans on it.
        assert!(
            above > 0,
            "{handling:?}: the mean never crossed the ceiling"
        );
        assert!((x - 0.5).abs() < 0.1, "{handling:?}: x = {x}");
    }
}

// ---------------------------------------------------------------------------------------------
// The Gaussian policies on an overflowed variance.
// ---------------------------------------------------------------------------------------------

/// Samples whose spread in input 0 overflows `f64` (`(1e200)^2 = inf`) and is ordinary in
/// input 1; weights 1.
fn overflowing_samples() -> (Vec<f64>, Vec<f64>) {
    let samples = vec![
        1e200, 0.5, //
        -1e200, -0.5, //
        0.0, 1.0, //
        0.0, -1.0,
    ];
    (samples, vec![1.0; 4])
}

fn two_step_settings() -> GaussianSettings {
    GaussianSettings {
        horizon: 2,
        initial_mean: vec![0.0],
        initial_variance: vec![0.3],
        min_variance: 1e-9,
    }
}

/// An overflowed variance carries no information about the spread: both Gaussians replace it
/// by the input's initial variance (floored), decorrelated from the other inputs, and keep the
/// finite ones as fitted: the two agree.
#[test]
fn both_gaussians_replace_an_overflowed_variance_by_the_initial_one() {
    let (samples, weights) = overflowing_samples();
    let mut full = FullGaussian::new(two_step_settings()).unwrap();
    let mut diagonal = DiagonalGaussian::new(two_step_settings()).unwrap();
    let full_report = full.fit(&samples, &weights);
    let diagonal_report = diagonal.fit(&samples, &weights);
    assert_eq!(full.mean(), diagonal.mean());
    assert_eq!(
        full_report.effective_samples,
        diagonal_report.effective_samples
    );
    let cov = full.covariance();
    assert_eq!(diagonal.variance()[0], 0.3, "diagonal");
    assert_eq!(cov[0], 0.3, "full");
    // The overflowed input is decorrelated; the other keeps its fitted variance, bit for bit
    // the same in both.
    assert_eq!((cov[1], cov[2]), (0.0, 0.0));
    assert_eq!(cov[3].to_bits(), diagonal.variance()[1].to_bits());
    assert!(cov[3] > 0.3 && cov[3].is_finite(), "{}", cov[3]);
    // No factorisation failed: the installed covariance is positive definite as it is.
    assert_eq!(full_report.cholesky_failures, 0);
    // Both sample from a finite distribution afterwards.
    let mut rng = sampo_core::SampleRng::from_seed_u64(SEED);
    let mut out = [0.0; 2];
    full.sample(&mut rng, &mut out);
    assert!(out.iter().all(|v| v.is_finite()));
    diagonal.sample(&mut rng, &mut out);
    assert!(out.iter().all(|v| v.is_finite()));

    // An initial variance below the floor: the replacement is floored, as `reset` floors it.
    let low = GaussianSettings {
        initial_variance: vec![1e-12],
        ..two_step_settings()
    };
    let mut full = FullGaussian::new(low.clone()).unwrap();
    let mut diagonal = DiagonalGaussian::new(low).unwrap();
    full.fit(&samples, &weights);
    diagonal.fit(&samples, &weights);
    assert_eq!(diagonal.variance()[0], 1e-9);
    assert_eq!(full.covariance()[0], 1e-9);
}
