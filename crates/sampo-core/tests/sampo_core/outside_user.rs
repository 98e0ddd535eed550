//! An outside user's controllers: plants unlike the inertial platform (a three-input plant with
//! inputs on scales from 1e-6 to 1e4, a double integrator under a state constraint handled by
//! the dual, a pendulum whose model fails in part of its state space, horizon 1 with two
//! samples), written from the public API and its docs alone, asserting what the docs promise.

use std::sync::Mutex;

use sampo_core::{
    BoxRate, Constraint, ControllerSettings, Cost, DiagonalGaussian, DualSettings, Dynamics,
    Exponential, Forecast, FullGaussian, GaussianSettings, InputBounds, Intersection, McEmSettings,
    Policy, Problem, RecedingHorizon, SafetyNet, SampleHandling, SigmoidRankElites, Status,
    StepSchedule, UniformElites, Weighting,
};

use super::common::{SEED, on_threads};

// ---------------------------------------------------------------------------------------------
// A three-input plant, inputs on very different scales.
// ---------------------------------------------------------------------------------------------

/// Three decoupled first-order lags `x_i <- 0.8 x_i + gain_i u_i` whose inputs live on their
/// own scales: `u_0` in [0, 2e4] (a heater in W), `u_1` in [-1, 1], `u_2` in [-1e-6, 1e-6] (a
/// piezo stroke in m). The gains bring every state to order 1.
#[derive(Clone, Copy, Debug)]
struct ThreeScales;

const GAINS: [f64; 3] = [1e-4, 0.2, 2e5];
const LOWER: [f64; 3] = [0.0, -1.0, -1e-6];
const UPPER: [f64; 3] = [2e4, 1.0, 1e-6];
const TARGET: [f64; 3] = [1.5, -0.5, 0.3];

impl Dynamics for ThreeScales {
    type State = [f64; 3];
    fn control_dim(&self) -> usize {
        3
    }
    fn step(&self, x: &mut [f64; 3], u: &[f64], _k: usize, _forecast: &Forecast) {
        for i in 0..3 {
            x[i] = 0.8 * x[i] + GAINS[i] * u[i];
        }
    }
}

/// `sum_i (x_i - target_i)^2` plus a small effort term in each input's own units.
struct ReachTargets;

impl Cost<[f64; 3]> for ReachTargets {
    fn stage(&self, x: &[f64; 3], u: &[f64], _k: usize, _forecast: &Forecast) -> f64 {
        let mut c = 0.0;
        for i in 0..3 {
            c += (x[i] - TARGET[i]).powi(2) + 1e-4 * (GAINS[i] * u[i]).powi(2);
        }
        c
    }
}

fn three_scales_policy<P: Policy>(make: impl FnOnce(GaussianSettings) -> P) -> P {
    // Each input's spread moves its state by about as much as the others'; the variance floor is below the
    // smallest scale's square, as the docs of `min_variance` ask.
    make(GaussianSettings {
        horizon: 4,
        initial_mean: vec![1e4, 0.0, 0.0],
        initial_variance: vec![1e3 * 1e3, 0.25, 0.25e-12],
        min_variance: 1e-20,
    })
}

/// The bits of every applied input over a closed loop of `steps` steps, and the final state.
fn three_scales_run<P: Policy, W: Weighting>(
    policy: P,
    weighting: W,
    seed: u64,
    steps: usize,
) -> (Vec<u64>, [f64; 3]) {
    let bounds = InputBounds::new(LOWER.to_vec(), UPPER.to_vec()).unwrap();
    let constraint =
        BoxRate::with_rate(bounds.clone(), vec![4e3, 0.4, 0.4e-6]).expect("valid rates");
    let safety = SafetyNet::from_constraint(&constraint, vec![1e4, 0.0, 0.0]).unwrap();
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples: 120,
            iterations: 6,
            seed,
            // Several batches, so that the rollouts run on several threads.
            batch_size: 16,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    };
    let problem = Problem {
        dynamics: ThreeScales,
        cost: ReachTargets,
        constraint,
    };
    let mut controller =
        RecedingHorizon::new(problem, policy, weighting, safety, settings).unwrap();
    controller.set_previous_input(&[1e4, 0.0, 0.0]).unwrap();
    let mut x = [0.0; 3];
    let mut bits = Vec::new();
    let mut previous = [1e4, 0.0, 0.0];
    for step in 0..steps {
        let report = controller.step(&x, &Forecast::none());
        assert!(report.error.is_none(), "step {step}: {:?}", report.error);
        assert_ne!(report.outcome.status, Status::NumericalError, "step {step}");
        let u: [f64; 3] = report.input.try_into().unwrap();
        for i in 0..3 {
            assert!(
                u[i].is_finite() && LOWER[i] <= u[i] && u[i] <= UPPER[i],
                "step {step}: input {i} = {} outside its bounds",
                u[i]
            );
        }
        // The rate limits hold from the first step on (the actuator's input was told).
        let rates = [4e3, 0.4, 0.4e-6];
        for i in 0..3 {
            assert!(
                (u[i] - previous[i]).abs() <= rates[i] * (1.0 + 1e-12),
                "step {step}: input {i} moved {} (rate {})",
                u[i] - previous[i],
                rates[i]
            );
        }
        assert_eq!(report.output_violation, 0.0, "step {step}");
        bits.extend(u.iter().map(|v| v.to_bits()));
        bits.push(report.outcome.best_cost.to_bits());
        previous = u;
        ThreeScales.step(&mut x, &u, 0, &Forecast::none());
    }
    (bits, x)
}

#[test]
fn three_inputs_on_scales_from_1e_minus_6_to_1e4_reach_their_targets() {
    let (_, full) = three_scales_run(
        three_scales_policy(|s| FullGaussian::new(s).unwrap()),
        SigmoidRankElites::default(),
        SEED,
        40,
    );
    let (_, diagonal) = three_scales_run(
        three_scales_policy(|s| DiagonalGaussian::new(s).unwrap()),
        UniformElites::default(),
        SEED,
        40,
    );
    for (name, x) in [("full", full), ("diagonal", diagonal)] {
        for i in 0..3 {
            assert!(
                (x[i] - TARGET[i]).abs() < 0.1,
                "{name}: state {i} = {} (target {})",
                x[i],
                TARGET[i]
            );
        }
    }
}

#[test]
fn three_inputs_are_bit_identical_for_1_2_3_threads_and_repeated_runs() {
    let run = || {
        let (full, _) = three_scales_run(
            three_scales_policy(|s| FullGaussian::new(s).unwrap()),
            SigmoidRankElites::default(),
            SEED,
            6,
        );
        let (mppi, _) = three_scales_run(
            three_scales_policy(|s| DiagonalGaussian::new(s).unwrap()),
            Exponential { lambda: 0.05 },
            SEED,
            6,
        );
        (full, mppi)
    };
    let reference = on_threads(1, run);
    assert_eq!(on_threads(1, run), reference, "a repeated run differs");
    for threads in [2, 3] {
        assert_eq!(on_threads(threads, run), reference, "{threads} threads");
    }
    let (other_seed, _) = three_scales_run(
        three_scales_policy(|s| FullGaussian::new(s).unwrap()),
        SigmoidRankElites::default(),
        SEED + 1,
        6,
    );
    assert_ne!(
        other_seed, reference.0,
        "another seed drew the same samples"
    );
}

// ---------------------------------------------------------------------------------------------
// A state constraint through the Lagrange dual.
// ---------------------------------------------------------------------------------------------

/// The double integrator `(position, velocity)`, `dt = 0.1`.
#[derive(Clone, Copy, Debug)]
struct DoubleIntegrator;

impl Dynamics for DoubleIntegrator {
    type State = [f64; 2];
    fn control_dim(&self) -> usize {
        1
    }
    fn step(&self, x: &mut [f64; 2], u: &[f64], _k: usize, _forecast: &Forecast) {
        let dt = 0.1;
        *x = [x[0] + dt * x[1] + 0.5 * dt * dt * u[0], x[1] + dt * u[0]];
    }
}

/// Reach position 2 (beyond the wall at 1).
struct ReachTwo;

impl Cost<[f64; 2]> for ReachTwo {
    fn stage(&self, x: &[f64; 2], u: &[f64], _k: usize, _forecast: &Forecast) -> f64 {
        (x[0] - 2.0).powi(2) + 0.01 * u[0] * u[0]
    }
}

/// The state constraint `position_{k+1} <= wall` for every step of the horizon, as a constraint
/// on the input sequence: it rolls the model out from the current state, which the user sets
/// before each control step (the constraint only sees inputs). No projection: the dual handles
/// it.
struct Wall {
    wall: f64,
    state: Mutex<[f64; 2]>,
}

impl Constraint for Wall {
    fn components(&self, horizon: usize) -> usize {
        horizon
    }
    fn evaluate(&self, inputs: &[f64], _previous: Option<&[f64]>, out: &mut [f64]) {
        let mut x = *self.state.lock().unwrap();
        for (c, u) in out.iter_mut().zip(inputs) {
            DoubleIntegrator.step(&mut x, &[*u], 0, &Forecast::none());
            *c = x[0] - self.wall;
        }
    }
    fn control_dim(&self) -> Option<usize> {
        Some(1)
    }
}

#[test]
fn a_state_constraint_through_the_dual_holds_or_its_violation_is_reported() {
    let bounds = InputBounds::uniform(1, -2.0, 2.0).unwrap();
    let wall = Wall {
        wall: 1.0,
        state: Mutex::new([0.0, 0.0]),
    };
    let constraint = Intersection::new(wall, BoxRate::new(bounds.clone())).unwrap();
    let safety = SafetyNet::from_constraint(&constraint, vec![0.0]).unwrap();
    let horizon = 8;
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples: 200,
            iterations: 6,
            seed: SEED,
            ..McEmSettings::default()
        },
        // The wall's violations are positions (order 0.1-1) against a cost of order 1: a
        // step that moves the multipliers by a few per iteration.
        dual: DualSettings {
            schedule: StepSchedule::Constant { beta: 5.0 },
            ..DualSettings::default()
        },
        ..ControllerSettings::default()
    };
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: DoubleIntegrator,
            cost: ReachTwo,
            constraint,
        },
        FullGaussian::new(GaussianSettings {
            horizon,
            ..GaussianSettings::default()
        })
        .unwrap(),
        SigmoidRankElites::default(),
        safety,
        settings,
    )
    .unwrap();
    assert!(controller.plan().is_none(), "a plan before the first step");
    let mut x = [0.0, 0.0];
    let mut feasible = 0;
    let mut max_position = f64::NEG_INFINITY;
    let mut values = vec![0.0; controller.problem().constraint.components(horizon)];
    for step in 0..80 {
        *controller
            .problem()
            .constraint
            .first()
            .state
            .lock()
            .unwrap() = x;
        let report = controller.step(&x, &Forecast::none());
        assert!(report.error.is_none());
        let (u, violation) = (report.input[0], report.output_violation);
        assert!(
            u.is_finite() && (-2.0..=2.0).contains(&u),
            "step {step}: {u}"
        );
        assert!(
            report
                .multipliers
                .iter()
                .all(|m| m.is_finite() && *m >= 0.0)
        );
        assert!(violation.is_finite() && violation >= 0.0, "step {step}");
        // The violation reported is the plan's, and the input is the plan's first.
        let plan = controller.plan().expect("a step ran").to_vec();
        assert_eq!(plan.len(), horizon);
        assert_eq!(plan[0].to_bits(), u.to_bits());
        assert!(plan.iter().all(|v| (-2.0..=2.0).contains(v)));
        controller
            .problem()
            .constraint
            .evaluate(&plan, None, &mut values);
        let plan_violation: f64 = values.iter().map(|c| c.max(0.0)).sum();
        assert_eq!(plan_violation, violation, "step {step}");
        DoubleIntegrator.step(&mut x, &[u], 0, &Forecast::none());
        if violation == 0.0 {
            // The applied plan is feasible from this state, and the plant is the model: the
            // next position stays behind the wall.
            assert!(x[0] <= 1.0, "step {step}: position {} past the wall", x[0]);
            feasible += 1;
        }
        max_position = max_position.max(x[0]);
    }
    assert!(feasible > 0, "no plan was feasible");
    // The wall, not the target, is where the cart ends; an infeasible plan (reported) lets
    // it lean on the wall by little.
    assert!(
        (0.95..1.01).contains(&x[0]) && max_position < 1.05,
        "final position {}, max {max_position}",
        x[0]
    );
}

// ---------------------------------------------------------------------------------------------
// A nonlinear pendulum whose model fails (NaN) in part of its state space.
// ---------------------------------------------------------------------------------------------

/// A torque-limited pendulum (`theta = 0` hanging, `pi` upright) whose model returns NaN
/// whenever the speed exceeds 4.5 rad/s (outside its validity).
#[derive(Clone, Copy, Debug)]
struct FragilePendulum;

impl Dynamics for FragilePendulum {
    type State = [f64; 2];
    fn control_dim(&self) -> usize {
        1
    }
    fn step(&self, x: &mut [f64; 2], u: &[f64], _k: usize, _forecast: &Forecast) {
        let dt = 0.05;
        let omega = x[1] + dt * (-9.81 * x[0].sin() - 0.1 * x[1] + u[0]);
        if omega.abs() > 4.5 {
            *x = [f64::NAN, f64::NAN];
            return;
        }
        *x = [x[0] + dt * omega, omega];
    }
}

/// Upright: `1 - cos(theta)` far from 2 costs.
struct Upright;

impl Cost<[f64; 2]> for Upright {
    fn stage(&self, x: &[f64; 2], u: &[f64], _k: usize, _forecast: &Forecast) -> f64 {
        (1.0 + x[0].cos()) + 0.02 * x[1] * x[1] + 1e-3 * u[0] * u[0]
    }
}

#[test]
fn a_model_that_fails_in_part_of_its_state_space_never_reaches_the_actuator() {
    let bounds = InputBounds::uniform(1, -5.0, 5.0).unwrap();
    let constraint = BoxRate::new(bounds);
    let safety = SafetyNet::from_constraint(&constraint, vec![0.0]).unwrap();
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: FragilePendulum,
            cost: Upright,
            constraint,
        },
        FullGaussian::new(GaussianSettings {
            horizon: 15,
            initial_variance: vec![16.0],
            ..GaussianSettings::default()
        })
        .unwrap(),
        UniformElites { alpha: 0.2 },
        safety,
        ControllerSettings {
            optimizer: McEmSettings {
                samples: 150,
                seed: SEED,
                ..McEmSettings::default()
            },
            ..ControllerSettings::default()
        },
    )
    .unwrap();
    let mut x = [0.0, 0.0];
    let mut invalid = 0;
    for step in 0..200 {
        let report = controller.step(&x, &Forecast::none());
        let u = report.input[0];
        assert!(
            u.is_finite() && (-5.0..=5.0).contains(&u),
            "step {step}: {u}"
        );
        assert!(
            matches!(
                report.outcome.status,
                Status::MaxIterations | Status::NumericalError
            ),
            "step {step}: {:?}",
            report.outcome.status
        );
        invalid += report.outcome.invalid_samples;
        FragilePendulum.step(&mut x, &[u], 0, &Forecast::none());
        assert!(
            x[0].is_finite(),
            "step {step}: the plant left the model's range"
        );
    }
    assert!(invalid > 0, "the model's failures were never counted");
    assert!((1.0 + x[0].cos()) < 0.05, "not upright: theta = {}", x[0]);
}

#[test]
fn a_model_that_fails_everywhere_gives_the_previous_input_with_numerical_error() {
    /// A model that fails for every input once the state passes 1.
    #[derive(Clone, Copy)]
    struct Cliff;
    impl Dynamics for Cliff {
        type State = f64;
        fn control_dim(&self) -> usize {
            2
        }
        fn step(&self, x: &mut f64, u: &[f64], _k: usize, _forecast: &Forecast) {
            *x = if *x > 1.0 { f64::NAN } else { *x + u[0] - u[1] };
        }
    }
    struct Square;
    impl Cost<f64> for Square {
        fn stage(&self, x: &f64, _u: &[f64], _k: usize, _forecast: &Forecast) -> f64 {
            (x - 3.0).powi(2)
        }
    }
    let bounds = InputBounds::new(vec![0.0, -1.0], vec![1.0, 1.0]).unwrap();
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: Cliff,
            cost: Square,
            constraint: BoxRate::new(bounds.clone()),
        },
        DiagonalGaussian::new(GaussianSettings {
            horizon: 3,
            initial_mean: vec![0.5, 0.0],
            initial_variance: vec![0.1, 0.1],
            ..GaussianSettings::default()
        })
        .unwrap(),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.5, 0.0]).unwrap(),
        ControllerSettings::default(),
    )
    .unwrap();
    controller.set_previous_input(&[0.25, 0.75]).unwrap();
    let report = controller.step(&2.0, &Forecast::none());
    assert_eq!(report.outcome.status, Status::NumericalError);
    assert!(report.error.is_none());
    assert_eq!(report.input, [0.25, 0.75], "the previous input, landed");
    assert!(report.projected);
    assert_eq!(report.outcome.valid_samples, 0);
    // The plan is the fallback over the whole horizon.
    assert_eq!(
        controller.plan(),
        Some(&[0.25, 0.75, 0.25, 0.75, 0.25, 0.75][..])
    );
    // The next step starts again from a sound state and works.
    let report = controller.step(&0.0, &Forecast::none());
    assert_ne!(report.outcome.status, Status::NumericalError);
}

// ---------------------------------------------------------------------------------------------
// The smallest problems, reset and warm start.
// ---------------------------------------------------------------------------------------------

#[test]
fn horizon_one_with_two_samples_works_with_every_weighting() {
    fn run<W: Weighting>(weighting: W) {
        let bounds = InputBounds::uniform(1, -1.0, 1.0).unwrap();
        let mut controller = RecedingHorizon::new(
            Problem {
                dynamics: DoubleIntegrator,
                cost: ReachTwo,
                constraint: BoxRate::with_rate(bounds.clone(), vec![0.5]).unwrap(),
            },
            FullGaussian::new(GaussianSettings {
                horizon: 1,
                ..GaussianSettings::default()
            })
            .unwrap(),
            weighting,
            SafetyNet::new(bounds, vec![0.0]).unwrap(),
            ControllerSettings {
                optimizer: McEmSettings {
                    samples: 2,
                    iterations: 1,
                    seed: SEED,
                    ..McEmSettings::default()
                },
                ..ControllerSettings::default()
            },
        )
        .unwrap();
        let mut x = [0.0, 0.0];
        let mut previous = 0.0;
        for step in 0..30 {
            let report = controller.step(&x, &Forecast::none());
            let u = report.input[0];
            assert!(
                u.is_finite() && (-1.0..=1.0).contains(&u),
                "step {step}: {u}"
            );
            assert_eq!(report.outcome.status, Status::MaxIterations);
            assert_eq!(report.outcome.iterations, 1);
            assert_eq!(report.outcome.valid_samples, 2);
            if step > 0 {
                assert!((u - previous).abs() <= 0.5, "step {step}: rate");
            }
            previous = u;
            DoubleIntegrator.step(&mut x, &[u], 0, &Forecast::none());
        }
    }
    run(SigmoidRankElites {
        alpha: 1.0,
        phi: 0.02,
    });
    run(UniformElites { alpha: 1.0 });
    run(Exponential { lambda: 1.0 });
}

/// The bits of the inputs of `steps` steps of `controller` from the double integrator at
/// `(x0, 0)`.
fn run_bits<P: Policy, W: Weighting>(
    controller: &mut RecedingHorizon<DoubleIntegrator, ReachTwo, BoxRate, P, W>,
    steps: usize,
) -> Vec<u64> {
    let mut x = [0.0, 0.0];
    let mut bits = Vec::new();
    for _ in 0..steps {
        let report = controller.step(&x, &Forecast::none());
        bits.push(report.input[0].to_bits());
        bits.push(report.outcome.best_cost.to_bits());
        let u = report.input[0];
        DoubleIntegrator.step(&mut x, &[u], 0, &Forecast::none());
    }
    bits
}

fn small_scale_controller<P: Policy>(
    policy: P,
) -> RecedingHorizon<DoubleIntegrator, ReachTwo, BoxRate, P, SigmoidRankElites> {
    let bounds = InputBounds::uniform(1, -1.0, 1.0).unwrap();
    RecedingHorizon::new(
        Problem {
            dynamics: DoubleIntegrator,
            cost: ReachTwo,
            constraint: BoxRate::new(bounds.clone()),
        },
        policy,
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
    .unwrap()
}

/// `reset` forgets the history: the run after it is the run of a fresh controller, bit for
/// bit, whichever policy, also when an initial variance lies below the variance floor (which
/// the policy raises to the floor).
#[test]
fn a_reset_controller_repeats_a_fresh_one_bit_for_bit() {
    let settings = |variance: f64| GaussianSettings {
        horizon: 5,
        initial_variance: vec![variance],
        min_variance: 1e-3,
        ..GaussianSettings::default()
    };
    for variance in [0.5, 1e-6] {
        let mut fresh = small_scale_controller(DiagonalGaussian::new(settings(variance)).unwrap());
        let reference = run_bits(&mut fresh, 10);
        fresh.reset();
        assert_eq!(
            run_bits(&mut fresh, 10),
            reference,
            "diagonal, variance {variance}"
        );

        let mut fresh = small_scale_controller(FullGaussian::new(settings(variance)).unwrap());
        let reference = run_bits(&mut fresh, 10);
        fresh.reset();
        assert_eq!(
            run_bits(&mut fresh, 10),
            reference,
            "full, variance {variance}"
        );
    }
}

#[test]
fn reset_to_starts_from_the_actuator_without_a_jump() {
    let bounds = InputBounds::uniform(1, -1.0, 1.0).unwrap();
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: DoubleIntegrator,
            cost: ReachTwo,
            constraint: BoxRate::with_rate(bounds.clone(), vec![0.1]).unwrap(),
        },
        FullGaussian::new(GaussianSettings::default()).unwrap(),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.0]).unwrap(),
        ControllerSettings::default(),
    )
    .unwrap();
    controller.step(&[0.0, 0.0], &Forecast::none());
    // The actuator was moved by hand to -0.8: the next input is within the rate of it.
    assert!(controller.plan().is_some());
    controller.reset_to(&[-0.8]).unwrap();
    assert_eq!(controller.control_step(), 0);
    assert!(controller.plan().is_none(), "a plan from before the reset");
    assert!(controller.policy().mean().iter().all(|m| *m == -0.8));
    let u = controller.step(&[0.0, 0.0], &Forecast::none()).input[0];
    assert!((u + 0.8).abs() <= 0.1, "jumped to {u}");
    // Outside the hard bounds: the actuator is where it is; the output comes back inside.
    controller.reset_to(&[1.5]).unwrap();
    let u = controller.step(&[0.0, 0.0], &Forecast::none()).input[0];
    assert!((-1.0..=1.0).contains(&u), "{u}");
    // A bad value changes nothing and names the field.
    let before = controller.control_step();
    let error = controller.reset_to(&[f64::NAN]).unwrap_err();
    assert!(error.to_string().contains("previous_input"), "{error}");
    assert_eq!(controller.control_step(), before);
    // A step whose inputs are rejected applies the fallback, from no plan.
    assert!(controller.plan().is_some());
    let short = Forecast::from_rows(2, 1, vec![0.0, 0.0]).unwrap();
    let report = controller.step(&[0.0, 0.0], &short);
    assert_eq!(report.outcome.status, Status::InvalidInput);
    assert!(controller.plan().is_none());
}

#[test]
fn the_sample_handling_modes_all_keep_the_output_feasible() {
    for handling in [
        SampleHandling::Project,
        SampleHandling::ProjectAndFitProjected,
        SampleHandling::AsDrawn,
    ] {
        let bounds = InputBounds::uniform(1, -0.5, 0.5).unwrap();
        let mut controller = RecedingHorizon::new(
            Problem {
                dynamics: DoubleIntegrator,
                cost: ReachTwo,
                constraint: BoxRate::with_rate(bounds.clone(), vec![0.05]).unwrap(),
            },
            FullGaussian::new(GaussianSettings::default()).unwrap(),
            SigmoidRankElites::default(),
            SafetyNet::new(bounds, vec![0.0]).unwrap(),
            ControllerSettings {
                optimizer: McEmSettings {
                    sample_handling: handling,
                    seed: SEED,
                    ..McEmSettings::default()
                },
                ..ControllerSettings::default()
            },
        )
        .unwrap();
        controller.set_previous_input(&[0.0]).unwrap();
        let mut x = [0.0, 0.0];
        let mut previous = 0.0;
        for step in 0..40 {
            let report = controller.step(&x, &Forecast::none());
            let u = report.input[0];
            assert!((-0.5..=0.5).contains(&u), "{handling:?} step {step}: {u}");
            assert!(
                (u - previous).abs() <= 0.05,
                "{handling:?} step {step}: rate"
            );
            assert_eq!(report.output_violation, 0.0, "{handling:?} step {step}");
            previous = u;
            DoubleIntegrator.step(&mut x, &[u], 0, &Forecast::none());
        }
    }
}

/// The variance floor applies from construction on, as after every reset: a policy samples
/// the same spread at its first step as after [`Policy::reset`].
#[test]
fn an_initial_variance_below_the_floor_is_raised_to_it_from_the_start() {
    let settings = GaussianSettings {
        horizon: 2,
        initial_variance: vec![1e-12],
        min_variance: 1e-9,
        ..GaussianSettings::default()
    };
    let mut diagonal = DiagonalGaussian::new(settings.clone()).unwrap();
    assert_eq!(diagonal.variance(), [1e-9, 1e-9]);
    diagonal.reset();
    assert_eq!(diagonal.variance(), [1e-9, 1e-9]);
    let full = FullGaussian::new(settings).unwrap();
    assert_eq!(full.covariance(), [1e-9, 0.0, 0.0, 1e-9]);
}

/// Settings change between steps: checked as on construction (nothing changes on an error),
/// the same settings change nothing, and new ones apply from the next step on.
#[test]
fn settings_change_between_steps() {
    let build = || {
        let bounds = InputBounds::uniform(1, -1.0, 1.0).unwrap();
        RecedingHorizon::new(
            Problem {
                dynamics: DoubleIntegrator,
                cost: ReachTwo,
                constraint: BoxRate::new(bounds.clone()),
            },
            FullGaussian::new(GaussianSettings::default()).unwrap(),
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
        .unwrap()
    };
    // `run_bits` starts the plant from rest; the controller goes on from its warm start.
    let mut controller = build();
    let mut bits = run_bits(&mut controller, 3);
    let settings = *controller.settings();
    controller.set_settings(settings).unwrap();
    bits.extend(run_bits(&mut controller, 3));
    let mut direct = build();
    let mut expected = run_bits(&mut direct, 3);
    expected.extend(run_bits(&mut direct, 3));
    assert_eq!(bits, expected, "the same settings changed the run");

    // Invalid settings are typed errors naming the field, and change nothing.
    let before = *controller.settings();
    let mut bad = before;
    bad.optimizer.samples = 1;
    let error = controller.set_settings(bad).unwrap_err();
    assert!(error.to_string().contains("optimizer.samples"), "{error}");
    let mut bad = before;
    bad.optimizer.samples = 4; // ceil(0.4 * 4) = 2 elites: fine
    controller.set_settings(bad).unwrap();
    bad.optimizer.samples = 2; // ceil(0.4 * 2) = 1 elite: the weighting's rule
    let Err(sampo_core::Error::InvalidSetting(error)) = controller.set_settings(bad) else {
        panic!("the elite rule was not checked");
    };
    assert_eq!(error.field(), "alpha");
    assert_eq!(error.involved_fields(), ["optimizer.samples"]);
    let mut bad = before;
    bad.dual.max_multiplier = f64::NAN;
    let error = controller.set_settings(bad).unwrap_err();
    assert!(error.to_string().contains("dual.max_multiplier"), "{error}");
    let mut bad = before;
    bad.deadline = Some(std::time::Duration::ZERO);
    let error = controller.set_settings(bad).unwrap_err();
    assert!(error.to_string().contains("deadline"), "{error}");
    let mut bad = before;
    bad.tail = sampo_core::WarmStartTail::Reference; // ReachTwo declares no input reference
    assert!(controller.set_settings(bad).is_err());
    assert_eq!(
        controller.settings().optimizer.samples,
        4,
        "a failed change applied"
    );
    controller.set_settings(before).unwrap();

    // A new deadline applies from the next step on.
    let mut quick = before;
    quick.deadline = Some(std::time::Duration::from_nanos(1));
    controller.set_settings(quick).unwrap();
    let report = controller.step(&[0.0, 0.0], &Forecast::none());
    assert_eq!(report.outcome.status, Status::DeadlineReached);
    assert!((-1.0..=1.0).contains(&report.input[0]));
    assert_eq!(controller.deadline_counts().stopped, 1);
}

/// A smaller multiplier cap lowers the multipliers at once.
#[test]
fn a_smaller_multiplier_cap_lowers_the_multipliers() {
    let mut dual = sampo_core::Dual::new(DualSettings::default(), 2).unwrap();
    dual.update(0, &[50.0, -1.0], &[true]);
    assert_eq!(dual.multipliers(), [5.0, 0.0]);
    let error = dual
        .set_settings(DualSettings {
            max_multiplier: 0.0,
            ..DualSettings::default()
        })
        .unwrap_err();
    assert!(error.to_string().contains("max_multiplier"), "{error}");
    assert_eq!(dual.multipliers(), [5.0, 0.0], "a failed change applied");
    dual.set_settings(DualSettings {
        max_multiplier: 2.0,
        ..DualSettings::default()
    })
    .unwrap();
    assert_eq!(dual.multipliers(), [2.0, 0.0]);
    assert_eq!(dual.penalty(&[1.0, 1.0]), 2.0);
}

/// The box's own methods on sequences of any length: a trailing partial step is checked,
/// clamped and projected like the inputs it holds (input `i` at position `i` of its step),
/// and a missing fallback value is never an index panic.
#[test]
fn the_box_checks_clamps_and_projects_every_element() {
    let bounds = InputBounds::new(vec![0.0, -1.0], vec![1.0, 1.0]).unwrap();
    // One step and a half: the trailing 5.0 is input 0, outside [0, 1].
    assert!(!bounds.contains(&[5.0]));
    assert!(!bounds.contains(&[0.5, 0.0, 5.0]));
    assert!(bounds.contains(&[0.5, 0.0, 1.0]));
    assert!(!bounds.contains(&[0.5, 0.0, f64::NAN]));

    let mut u = [0.5, 0.0, 5.0];
    bounds.clamp(&mut u, &[0.25, 0.0]);
    assert_eq!(u, [0.5, 0.0, 1.0]);
    let mut u = [f64::NAN, f64::INFINITY, -3.0];
    bounds.clamp(&mut u, &[0.25, 0.5]);
    assert_eq!(u, [0.25, 0.5, 0.0]);
    // Without a fallback value for an input, a non-finite one goes to the box's midpoint.
    let mut u = [f64::NAN, f64::NAN];
    bounds.clamp(&mut u, &[]);
    assert_eq!(u, [0.5, 0.0]);
    assert!(bounds.contains(&u));

    let mut u = [2.0, -2.0, -1.0];
    Constraint::project(&bounds, &mut u, None);
    assert_eq!(u, [1.0, -1.0, 0.0]);
    let mut values = [0.0; 6];
    bounds.evaluate(&u, None, &mut values);
    assert!(values.iter().all(|c| *c <= 0.0), "{values:?}");
}
