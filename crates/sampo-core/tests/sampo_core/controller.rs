//! The receding-horizon controller: warm start, observer, deadline, forecast, safety net.

use std::time::Duration;

use sampo_core::{
    BoxRate, ControllerSettings, CovarianceReset, Dynamics, Forecast, FullGaussian,
    GaussianSettings, InputBounds, IterationInfo, McEmSettings, Policy, Problem, QuadraticTracking,
    RecedingHorizon, SafetyNet, SigmoidRankElites, Status, WarmStartTail,
};

use super::common::{Integrator, SEED};

type Tracking = QuadraticTracking<fn(&f64, &mut [f64])>;

fn y(x: &f64, out: &mut [f64]) {
    out[0] = *x;
}

fn integrator_controller(
    settings: ControllerSettings,
) -> RecedingHorizon<Integrator, Tracking, BoxRate, FullGaussian, SigmoidRankElites> {
    let horizon = 4;
    let cost: Tracking = QuadraticTracking::new(
        y as fn(&f64, &mut [f64]),
        vec![1.0],
        vec![0.01],
        vec![0.0],
        horizon,
    )
    .unwrap();
    let bounds = InputBounds::uniform(1, -1.0, 1.0).unwrap();
    RecedingHorizon::new(
        Problem {
            dynamics: Integrator { dt: 0.5 },
            cost,
            constraint: BoxRate::with_rate(bounds.clone(), vec![0.3]).unwrap(),
        },
        FullGaussian::new(GaussianSettings {
            horizon,
            ..GaussianSettings::default()
        })
        .unwrap(),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.0]).unwrap(),
        settings,
    )
    .unwrap()
}

fn seeded() -> ControllerSettings {
    ControllerSettings {
        optimizer: McEmSettings {
            seed: SEED,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    }
}

#[test]
fn closed_loop_reaches_the_reference_within_rate_and_box() {
    let mut c = integrator_controller(seeded());
    let mut x = 3.0;
    let mut previous = 0.0;
    for t in 0..40 {
        let report = c.step(&x, &Forecast::none());
        let u = report.input[0];
        assert!((-1.0..=1.0).contains(&u));
        if t > 0 {
            assert!(
                (u - previous).abs() <= 0.3 + 1e-12,
                "rate limit violated at {t}: {previous} -> {u}"
            );
        }
        assert!(
            report
                .multipliers
                .iter()
                .all(|m| m.is_finite() && *m >= 0.0)
        );
        previous = u;
        Integrator { dt: 0.5 }.step(&mut x, &[u], 0, &Forecast::none());
    }
    assert!(x.abs() < 0.3, "final state {x}");
    assert_eq!(c.control_step(), 40);
}

#[test]
fn forecast_disturbance_is_compensated() {
    // A known drift of +0.2 per step: the controller must push against it (u < 0 on average).
    let mut c = integrator_controller(seeded());
    let drift = Forecast::from_rows(4, 1, vec![0.2; 4]).unwrap();
    let mut x = 0.0;
    let mut sum_u = 0.0;
    for _ in 0..30 {
        let u = c.step(&x, &drift).input[0];
        sum_u += u;
        Integrator { dt: 0.5 }.step(&mut x, &[u], 0, &drift);
    }
    assert!(x.abs() < 0.3, "final state {x}");
    assert!(sum_u / 30.0 < -0.2, "mean input {}", sum_u / 30.0);
}

#[test]
fn the_observer_sees_every_iteration() {
    let mut c = integrator_controller(seeded());
    let mut seen: Vec<(u64, usize, f64)> = Vec::new();
    let mut observer = |info: &IterationInfo<'_>| {
        assert_eq!(info.mean.len(), 4);
        seen.push((info.control_step, info.iteration, info.best_cost));
    };
    c.step_observed(&1.0, &Forecast::none(), &mut observer);
    c.step_observed(&1.0, &Forecast::none(), &mut observer);
    let steps: Vec<(u64, usize)> = seen.iter().map(|s| (s.0, s.1)).collect();
    assert_eq!(
        steps,
        [
            (0, 0),
            (0, 1),
            (0, 2),
            (0, 3),
            (0, 4),
            (1, 0),
            (1, 1),
            (1, 2),
            (1, 3),
            (1, 4)
        ]
    );
    assert!(seen.iter().all(|s| s.2.is_finite()));
}

#[test]
fn the_cost_threshold_stops_early() {
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            cost_threshold: 1e9,
            ..seeded().optimizer
        },
        ..seeded()
    };
    let mut c = integrator_controller(settings);
    let report = c.step(&1.0, &Forecast::none());
    assert_eq!(
        (report.outcome.status, report.outcome.iterations),
        (Status::Converged, 1)
    );
}

/// An integrator that sleeps, so that the deadline bites.
struct Slow;

impl Dynamics for Slow {
    type State = f64;
    fn control_dim(&self) -> usize {
        1
    }
    fn step(&self, x: &mut f64, u: &[f64], _k: usize, _w: &Forecast) {
        *x += u[0];
    }
    fn step_batch(&self, states: &mut [f64], controls: &[f64], _k: usize, _w: &Forecast) {
        std::thread::sleep(Duration::from_millis(2));
        for (x, u) in states.iter_mut().zip(controls) {
            *x += u;
        }
    }
}

#[test]
fn the_deadline_stops_before_an_overrunning_iteration() {
    let horizon = 3;
    let cost: Tracking = QuadraticTracking::new(
        y as fn(&f64, &mut [f64]),
        vec![1.0],
        vec![0.0],
        vec![0.0],
        horizon,
    )
    .unwrap();
    let bounds = InputBounds::uniform(1, -1.0, 1.0).unwrap();
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            iterations: 50,
            ..seeded().optimizer
        },
        // One iteration sleeps at least 6 ms: at most two fit into 15 ms.
        deadline: Some(Duration::from_millis(15)),
        ..seeded()
    };
    let mut c = RecedingHorizon::new(
        Problem {
            dynamics: Slow,
            cost,
            constraint: BoxRate::new(bounds.clone()),
        },
        FullGaussian::new(GaussianSettings {
            horizon,
            ..GaussianSettings::default()
        })
        .unwrap(),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.0]).unwrap(),
        settings,
    )
    .unwrap();
    let report = c.step(&1.0, &Forecast::none());
    assert_eq!(report.outcome.status, Status::DeadlineReached);
    assert!(
        (1..=2).contains(&report.outcome.iterations),
        "{}",
        report.outcome.iterations
    );
    assert!(report.input[0].is_finite());
}

#[test]
fn warm_start_shifts_the_mean_and_reset_forgets() {
    let settings = ControllerSettings {
        tail: WarmStartTail::Neutral,
        covariance_reset: CovarianceReset::Keep,
        ..seeded()
    };
    let mut c = integrator_controller(settings);
    c.step(&2.0, &Forecast::none());
    let before: Vec<f64> = c.policy().mean().to_vec();
    // The shift happens at the start of the next step; replay it on a copy.
    let mut shifted = c.policy().clone();
    shifted.shift(sampo_core::TailFill::Value(&[0.0]));
    assert_eq!(&shifted.mean()[..3], &before[1..]);
    assert_eq!(shifted.mean()[3], 0.0);
    c.reset();
    assert_eq!(c.control_step(), 0);
    assert!(c.previous_input().is_none());
    assert_eq!(c.policy().mean(), &[0.0; 4]);
    assert!(c.dual().multipliers().iter().all(|m| *m == 0.0));
}

#[test]
fn mean_violation_is_reported_before_projection() {
    // Push hard: the reference is far away, so the unconstrained optimum is outside the box.
    let mut c = integrator_controller(seeded());
    c.problem_mut().cost.reference_mut().fill(100.0);
    let mut any_projected = false;
    for _ in 0..3 {
        let report = c.step(&0.0, &Forecast::none());
        assert!(report.input[0] <= 1.0);
        assert!(report.mean_violation.is_finite() && report.outcome.sample_violation.is_finite());
        any_projected |= report.projected && report.mean_violation > 0.0;
    }
    assert!(any_projected);
}
