//! The deadline is real: the optimizer checks the budget between groups of batches (in the
//! first iteration too), stops with the mean of the last completed iteration (the warm start if
//! none completed), reports and counts an overrun, and, on a virtual clock advanced by the
//! rollouts, cuts at the same place for any thread count. The fault-injection wrappers break the
//! model as scheduled.

use std::sync::Arc;
use std::time::Duration;

use sampo_core::faults::{
    FaultWindow, NanModel, NanScope, NanSettings, SlowSettings, Slowed, Wait,
};
use sampo_core::{
    BoxRate, Clock, ControllerSettings, Dynamics, Forecast, FullGaussian, GaussianSettings,
    InputBounds, McEmSettings, Policy, Problem, QuadraticTracking, RecedingHorizon, SafetyNet,
    SigmoidRankElites, Status, VirtualClock,
};

use super::common::{Integrator, seeded};

type Tracking = QuadraticTracking<fn(&f64, &mut [f64])>;
type Controller<D> = RecedingHorizon<D, Tracking, BoxRate, FullGaussian, SigmoidRankElites>;

const MS: Duration = Duration::from_millis(1);

fn y(x: &f64, out: &mut [f64]) {
    out[0] = *x;
}

/// 200 samples in batches of 50 (4 batches per iteration), 5 iterations.
fn settings(deadline: Option<Duration>, batches_per_check: usize) -> ControllerSettings {
    ControllerSettings {
        optimizer: McEmSettings {
            samples: 200,
            batch_size: 50,
            batches_per_check,
            ..seeded().optimizer
        },
        deadline,
        ..seeded()
    }
}

fn controller<D: Dynamics<State = f64>>(
    dynamics: D,
    settings: ControllerSettings,
) -> Controller<D> {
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
            dynamics,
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

/// The integrator advancing `clock` by 1 ms per batch rollout, with the controller on it.
fn on_virtual_clock(
    settings: ControllerSettings,
) -> (Controller<Slowed<Integrator>>, Arc<VirtualClock>) {
    let clock = Arc::new(VirtualClock::new());
    let slow = SlowSettings {
        delay_per_batch: MS,
        ..SlowSettings::default()
    };
    let dynamics = Slowed::with_virtual_clock(Integrator { dt: 0.5 }, slow, clock.clone()).unwrap();
    let mut c = controller(dynamics, settings);
    c.set_clock(clock.clone());
    (c, clock)
}

#[test]
fn the_deadline_cuts_inside_an_iteration_and_keeps_the_last_completed_mean() {
    // 1 ms per batch, 6.5 ms: batches 1-4 complete iteration 0, 5 and 6 start iteration 1, the
    // 7th would end at 7 ms and does not start.
    let (mut c, clock) = on_virtual_clock(settings(Some(Duration::from_micros(6500)), 1));
    let mut full = controller(Integrator { dt: 0.5 }, {
        let mut s = settings(None, 1);
        s.optimizer.iterations = 1;
        s
    });
    let report = c.step(&1.0, &Forecast::none());
    let o = report.outcome;
    assert_eq!(o.status, Status::DeadlineReached);
    assert_eq!(
        (o.iterations, o.evaluated_batches, o.interrupted_batches),
        (1, 6, 2)
    );
    assert!(!report.overran);
    assert_eq!(report.elapsed, 6 * MS);
    assert_eq!(clock.elapsed(), 6 * MS);
    // The input is the one a single full iteration gives: the partial one is dropped.
    let cut = report.input[0];
    assert_eq!(
        cut.to_bits(),
        full.step(&1.0, &Forecast::none()).input[0].to_bits()
    );
    assert_eq!(c.deadline_counts().stopped, 1);
    assert_eq!(c.deadline_counts().overruns, 0);
}

/// What the workspace shows after a cut mid-iteration (its docs): the rows of the interrupted
/// batches hold the interrupted iteration's draws, the others and every weight the last
/// completed iteration's.
#[test]
fn after_a_cut_the_interrupted_batches_rows_hold_its_draws() {
    // As above: iteration 0 completes, batches 0 and 1 of iteration 1 run.
    let (mut c, _clock) = on_virtual_clock(settings(Some(Duration::from_micros(6500)), 1));
    let mut full = controller(Integrator { dt: 0.5 }, {
        let mut s = settings(None, 1);
        s.optimizer.iterations = 1;
        s
    });
    assert_eq!(
        c.step(&1.0, &Forecast::none()).outcome.interrupted_batches,
        2
    );
    full.step(&1.0, &Forecast::none());
    let (cut, done) = (c.workspace(), full.workspace());
    let d = c.policy().dim();
    let split = 2 * 50;
    assert_eq!(cut.weights(), done.weights());
    assert_eq!(cut.samples()[split * d..], done.samples()[split * d..]);
    assert_eq!(cut.costs()[split..], done.costs()[split..]);
    for m in 0..split {
        assert_ne!(
            cut.samples()[m * d..(m + 1) * d],
            done.samples()[m * d..(m + 1) * d],
            "row {m} is not the interrupted iteration's draw"
        );
    }
}

#[test]
fn a_budget_shorter_than_one_batch_keeps_the_warm_start_and_counts_the_overrun() {
    let (mut c, _clock) = on_virtual_clock(settings(Some(Duration::from_micros(500)), 1));
    let warm = c.policy().mean()[0];
    let report = c.step(&1.0, &Forecast::none());
    let o = report.outcome;
    assert_eq!(o.status, Status::DeadlineReached);
    // The first batch starts (the budget has not passed), ends 0.5 ms late; nothing more runs.
    assert_eq!(
        (o.iterations, o.evaluated_batches, o.interrupted_batches),
        (0, 1, 1)
    );
    assert!(report.overran);
    assert_eq!(report.elapsed, MS);
    // No iteration completed: the warm start (the initial mean 0) is the input.
    assert_eq!(report.input[0], warm);
    assert!(report.input[0].is_finite());
    let counts = c.deadline_counts();
    assert_eq!((counts.stopped, counts.overruns), (1, 1));
    // Counts are statistics: a reset keeps them.
    c.reset();
    assert_eq!(c.deadline_counts(), counts);
}

#[test]
fn an_unreached_deadline_changes_nothing() {
    let (mut with_deadline, _clock) =
        on_virtual_clock(settings(Some(Duration::from_secs(3600)), 3));
    let mut without = controller(Integrator { dt: 0.5 }, settings(None, 1));
    let mut x = 2.0;
    for _ in 0..10 {
        let a = with_deadline.step(&x, &Forecast::none());
        assert_eq!(a.outcome.status, Status::MaxIterations);
        assert_eq!(a.outcome.evaluated_batches, 20);
        let u = a.input[0];
        let b = without.step(&x, &Forecast::none());
        assert_eq!(u.to_bits(), b.input[0].to_bits());
        Integrator { dt: 0.5 }.step(&mut x, &[u], 0, &Forecast::none());
    }
}

/// Ten closed-loop steps under a deadline that cuts every step somewhere else, in a rayon pool
/// of `threads` threads: the inputs' bits and the outcomes.
#[cfg(feature = "parallel")]
fn cut_run(threads: usize) -> Vec<(u64, usize, usize)> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        // Groups of 2 batches run in parallel and advance the clock by 2 ms together.
        let (mut c, _clock) = on_virtual_clock(settings(Some(Duration::from_micros(11500)), 2));
        let mut x = 2.0;
        (0..10)
            .map(|_| {
                let report = c.step(&x, &Forecast::none());
                let u = report.input[0];
                let o = report.outcome;
                Integrator { dt: 0.5 }.step(&mut x, &[u], 0, &Forecast::none());
                (u.to_bits(), o.iterations, o.interrupted_batches)
            })
            .collect()
    })
}

#[cfg(feature = "parallel")]
#[test]
fn the_cut_is_the_same_for_one_and_four_threads() {
    let one = cut_run(1);
    assert_eq!(one, cut_run(4));
    // 10 batches fit: 2 iterations and half of the third.
    assert!(
        one.iter().all(|&(_, it, cut)| (it, cut) == (2, 2)),
        "{one:?}"
    );
}

#[test]
fn slowed_rollouts_on_the_real_clock_stop_in_time() {
    // 2 ms per batch on the real clock, 5 ms budget: the step ends within a few batches of its
    // budget (a sleep may take longer; only the cut is asserted, not the speed).
    let slow = SlowSettings {
        delay_per_batch: 2 * MS,
        wait: Wait::Spin,
        ..SlowSettings::default()
    };
    let dynamics = Slowed::new(Integrator { dt: 0.5 }, slow).unwrap();
    let mut c = controller(dynamics, settings(Some(5 * MS), 1));
    let report = c.step(&1.0, &Forecast::none());
    assert_eq!(report.outcome.status, Status::DeadlineReached);
    assert!(report.outcome.evaluated_batches < 20);
    assert!(report.input[0].is_finite());
}

#[test]
fn the_nan_model_fails_in_its_window_and_the_controller_falls_back() {
    let nan = NanSettings {
        window: FaultWindow {
            start_step: 2,
            end_step: Some(4),
        },
        ..NanSettings::default()
    };
    let dynamics = NanModel::new(Integrator { dt: 0.5 }, nan).unwrap();
    let mut c = controller(dynamics, settings(None, 1));
    let mut statuses = Vec::new();
    for step in 0..6 {
        c.problem_mut().dynamics.set_control_step(step);
        let report = c.step(&1.0, &Forecast::none());
        assert!(report.input[0].is_finite());
        statuses.push(report.outcome.status);
    }
    use Status::{MaxIterations as Fine, NumericalError as Nan};
    assert_eq!(statuses, [Fine, Fine, Nan, Nan, Fine, Fine]);
}

#[test]
fn nan_draws_are_seeded_and_follow_their_probability() {
    let settings_with = |scope| NanSettings {
        probability: 0.25,
        scope,
        seed: 7,
        ..NanSettings::default()
    };
    // Per evaluation: about a quarter of the samples fail, the same ones on every run.
    let invalid = |scope| {
        let dynamics = NanModel::new(Integrator { dt: 0.5 }, settings_with(scope)).unwrap();
        let mut c = controller(dynamics, settings(None, 1));
        (0..20u64)
            .map(|step| {
                c.problem_mut().dynamics.set_control_step(step);
                let o = c.step(&1.0, &Forecast::none()).outcome;
                (o.invalid_samples, o.status)
            })
            .collect::<Vec<_>>()
    };
    let per_evaluation = invalid(NanScope::Evaluation);
    assert_eq!(per_evaluation, invalid(NanScope::Evaluation));
    // A sample fails if any of its 4 horizon steps does: 1 - 0.75^4 = 68 % for independent
    // draws; a bit less here, as samples projected onto the same bound draw alike.
    let failed: usize = per_evaluation.iter().map(|(n, _)| n).sum();
    let total = 20 * 5 * 200;
    let fraction = failed as f64 / total as f64;
    assert!((0.55..0.72).contains(&fraction), "{fraction}");
    // Per control step: whole steps fail (NumericalError), about a quarter of them.
    let per_step = invalid(NanScope::ControlStep);
    let broken = per_step
        .iter()
        .filter(|(_, s)| *s == Status::NumericalError)
        .count();
    assert!((1..=10).contains(&broken), "{per_step:?}");
    assert!(
        per_step
            .iter()
            .all(|&(n, s)| (s == Status::NumericalError) == (n > 0))
    );
}

#[test]
fn fault_settings_are_validated() {
    let bad_window = NanSettings {
        window: FaultWindow {
            start_step: 5,
            end_step: Some(5),
        },
        ..NanSettings::default()
    };
    let e = NanModel::new(Integrator { dt: 0.5 }, bad_window).unwrap_err();
    assert_eq!(e.to_string(), "window.end_step = 5: must be > start_step");
    let bad_p = NanSettings {
        probability: 1.5,
        ..NanSettings::default()
    };
    let e = NanModel::new(Integrator { dt: 0.5 }, bad_p).unwrap_err();
    assert!(e.to_string().starts_with("probability = 1.5"), "{e}");
    let slow = SlowSettings {
        delay_per_batch: Duration::from_secs(11),
        ..SlowSettings::default()
    };
    let e = Slowed::new(Integrator { dt: 0.5 }, slow).unwrap_err();
    assert!(e.to_string().starts_with("delay_per_batch = 11"), "{e}");
    let mut s = settings(Some(MS), 1);
    s.optimizer.batches_per_check = 0;
    let e = s.validate().unwrap_err();
    assert_eq!(
        e.to_string(),
        "optimizer.batches_per_check = 0: must be at least 1"
    );
    // The clock trait is object safe and the virtual clock starts at 0.
    let clock: Arc<dyn Clock> = Arc::new(VirtualClock::new());
    let _ = clock.now();
}
