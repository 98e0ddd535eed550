//! The controller's last word on its output: rate limits from the first step when told the
//! actuator's input, a non-finite projection reported, the hard clamp never undoing a
//! projection that reached the constraint set, the safety bounds taken from (or checked
//! against) the constraint, and degenerate selections reported.

use sampo_core::{
    BoxRate, Constraint, ControllerSettings, Error, Forecast, FullGaussian, GaussianSettings,
    InputBounds, Intersection, McEmSettings, Policy, Problem, QuadraticTracking, RecedingHorizon,
    SafetyNet, SigmoidRankElites, Status, Unconstrained,
};

use super::common::{Integrator, NanAbove, SEED, seeded};
use super::constraint_sets::Disk;

fn tracking(horizon: usize, n_u: usize, target: f64) -> impl sampo_core::Cost<f64> {
    let mut cost = QuadraticTracking::new(
        |x: &f64, y: &mut [f64]| y[0] = *x,
        vec![1.0],
        vec![0.0; n_u * n_u],
        vec![0.0; n_u],
        horizon,
    )
    .unwrap();
    cost.reference_mut().fill(target);
    cost
}

fn policy(horizon: usize, n_u: usize) -> FullGaussian {
    FullGaussian::new(GaussianSettings {
        horizon,
        initial_mean: vec![0.0; n_u],
        initial_variance: vec![1.0; n_u],
        ..GaussianSettings::default()
    })
    .unwrap()
}

#[test]
fn rate_limits_hold_from_the_first_step_when_told_the_actuator_input() {
    let bounds = InputBounds::uniform(1, -2.0, 2.0).unwrap();
    let constraint = BoxRate::with_rate(bounds, vec![0.05]).unwrap();
    let safety = SafetyNet::from_constraint(&constraint, vec![0.0]).unwrap();
    let mut c = RecedingHorizon::new(
        Problem {
            dynamics: Integrator { dt: 0.1 },
            cost: tracking(5, 1, -10.0),
            constraint,
        },
        policy(5, 1),
        SigmoidRankElites::default(),
        safety,
        seeded(),
    )
    .unwrap();
    // A PID was applying 1.4: the first output moves at most 0.05 from it, exactly.
    c.set_previous_input(&[1.4]).unwrap();
    let u = c.step(&0.0, &Forecast::none()).input[0];
    assert!((1.4 - u) - 0.05 <= 0.0 && u < 1.4, "{u}");
    // After a reset, `reset_to` does the same and starts the mean there.
    c.reset_to(&[-1.0]).unwrap();
    assert_eq!(c.previous_input(), Some(&[-1.0][..]));
    assert!(c.policy().mean().iter().all(|m| *m == -1.0));
    let u = c.step(&0.0, &Forecast::none()).input[0];
    assert!((-1.0 - u) - 0.05 <= 0.0, "{u}");
    // An actuator outside the box: the output is inside it, as near as the rate allows.
    c.set_previous_input(&[3.0]).unwrap();
    let report = c.step(&0.0, &Forecast::none());
    assert_eq!(report.input[0], 2.0);
    assert!(
        report.output_violation > 0.0,
        "the rate limit cannot hold: reported"
    );
    // Bad values are typed errors and change nothing.
    assert_eq!(
        c.set_previous_input(&[f64::NAN]),
        Err(Error::NonFinite {
            field: "previous_input",
            index: 0
        })
    );
    assert!(matches!(
        c.reset_to(&[0.0, 0.0]),
        Err(Error::DimensionMismatch {
            field: "previous_input",
            ..
        })
    ));
    assert_eq!(c.previous_input(), Some(&[2.0][..]));
}

/// A projection that writes NaN into the first input.
struct NanProjection;

impl Constraint for NanProjection {
    fn components(&self, _horizon: usize) -> usize {
        0
    }
    fn evaluate(&self, _u: &[f64], _previous: Option<&[f64]>, _out: &mut [f64]) {}
    fn project(&self, u: &mut [f64], _previous: Option<&[f64]>) {
        u[0] = f64::NAN;
    }
}

#[test]
fn a_non_finite_projection_is_reported_not_masked() {
    let bounds = InputBounds::uniform(1, -2.0, 2.0).unwrap();
    let mut c = RecedingHorizon::new(
        Problem {
            dynamics: Integrator { dt: 0.1 },
            cost: tracking(4, 1, 1.0),
            constraint: NanProjection,
        },
        policy(4, 1),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.25]).unwrap(),
        ControllerSettings {
            optimizer: McEmSettings {
                sample_handling: sampo_core::SampleHandling::AsDrawn,
                seed: SEED,
                ..McEmSettings::default()
            },
            ..ControllerSettings::default()
        },
    )
    .unwrap();
    let report = c.step(&0.0, &Forecast::none());
    assert_eq!(report.outcome.status, Status::NumericalError);
    assert!(report.projected);
    assert_eq!(report.input, &[0.25]);
}

/// A controller over two inputs driving `x += 0.1 (u_0 + u_1)` towards `target`, with `constraint`.
fn two_input<K: Constraint>(
    constraint: K,
    bounds: InputBounds,
    target: f64,
) -> Result<
    RecedingHorizon<
        super::common::Linear,
        impl sampo_core::Cost<Vec<f64>>,
        K,
        FullGaussian,
        SigmoidRankElites,
    >,
    Error,
> {
    let mut cost = QuadraticTracking::new(
        |x: &Vec<f64>, y: &mut [f64]| y[0] = x[0],
        vec![1.0],
        vec![0.0; 4],
        vec![0.0; 2],
        4,
    )?;
    cost.reference_mut().fill(target);
    RecedingHorizon::new(
        Problem {
            dynamics: super::common::Linear {
                n: 1,
                m: 2,
                a: vec![1.0],
                b: vec![0.1, 0.1],
            },
            cost,
            constraint,
        },
        policy(4, 2),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.5, 0.5])?,
        seeded(),
    )
}

#[test]
fn outputs_stay_in_a_disk_beside_a_box() {
    // Box [-1, 1]^2 and an off-centre disk that only overlaps its corner: projecting onto the
    // disk and then clamping to the box leaves the disk; alternating approaches the
    // intersection from outside it.
    let bounds = InputBounds::uniform(2, -1.0, 1.0).unwrap();
    let disk = Disk {
        center: [1.3, 1.3],
        radius: 0.6,
    };
    for target in [-5.0, 5.0] {
        // The disk alone with the safety box, and the intersection: both land every output in
        // both sets.
        let mut alone = two_input(disk.clone(), bounds.clone(), target).unwrap();
        let both = Intersection::new(disk.clone(), BoxRate::new(bounds.clone())).unwrap();
        let mut composed = two_input(both, bounds.clone(), target).unwrap();
        let mut x = vec![0.0];
        for _ in 0..30 {
            for report in [
                alone.step(&x, &Forecast::none()),
                composed.step(&x, &Forecast::none()),
            ] {
                let u = report.input.to_vec();
                let mut c = [0.0];
                disk.evaluate(&u, None, &mut c);
                assert!(bounds.contains(&u) && c[0] <= 0.0, "{u:?} {c:?}");
                assert_eq!(report.output_violation, 0.0);
            }
            x[0] += 0.01;
        }
    }
}

#[test]
fn safety_bounds_come_from_the_constraint_or_must_agree() {
    let bounds = InputBounds::uniform(2, -1.0, 1.0).unwrap();
    let other = InputBounds::new(vec![-1.0, -1.0], vec![1.0, 0.5]).unwrap();
    // Given twice and different: rejected, naming the first input that differs.
    assert_eq!(
        two_input(BoxRate::new(bounds.clone()), other.clone(), 1.0).err(),
        Some(Error::BoundsDisagree { index: 1 })
    );
    assert!(two_input(BoxRate::new(bounds.clone()), bounds.clone(), 1.0).is_ok());
    let net = SafetyNet::from_constraint(&BoxRate::new(other.clone()), vec![0.0, 0.0]).unwrap();
    assert_eq!(net.bounds(), &other);
    assert_eq!(
        SafetyNet::from_constraint(&Unconstrained, vec![0.0]).err(),
        Some(Error::ConstraintWithoutBounds)
    );
    // Changed later through `problem_mut`: the step is rejected with the same error.
    let mut c = two_input(BoxRate::new(bounds.clone()), bounds, 1.0).unwrap();
    c.problem_mut().constraint = BoxRate::new(other);
    let report = c.step(&vec![0.0], &Forecast::none());
    assert_eq!(report.outcome.status, Status::InvalidInput);
    assert_eq!(report.error, Some(&Error::BoundsDisagree { index: 1 }));
}

#[test]
fn a_degenerate_selection_is_reported() {
    // Every input above -1.8 gives NaN: nearly every sample is invalid. For every seed the
    // elite set is ceil(0.4 * valid) and a selection of one sample counts as degenerate; some
    // seed leaves one or two valid samples, and that step says so.
    let bounds = InputBounds::uniform(1, -2.0, 2.0).unwrap();
    let mut seen = false;
    for seed in 0..20 {
        let mut c = RecedingHorizon::new(
            Problem {
                dynamics: NanAbove { nan_above: -1.8 },
                cost: tracking(1, 1, -1.0),
                constraint: Unconstrained,
            },
            policy(1, 1),
            SigmoidRankElites::default(),
            SafetyNet::new(bounds.clone(), vec![0.0]).unwrap(),
            ControllerSettings {
                optimizer: McEmSettings {
                    iterations: 1,
                    seed: SEED + seed,
                    ..McEmSettings::default()
                },
                ..ControllerSettings::default()
            },
        )
        .unwrap();
        let o = c.step(&0.0, &Forecast::none()).outcome;
        assert_eq!(
            o.weighted_samples,
            (2 * o.valid_samples).div_ceil(5),
            "{o:?}"
        );
        let degenerate = o.valid_samples > 0 && o.weighted_samples < 2;
        assert_eq!(o.degenerate_iterations, usize::from(degenerate), "{o:?}");
        seen |= degenerate;
    }
    assert!(seen);
}

#[test]
fn a_non_finite_state_falls_back_with_a_numerical_error_and_no_typed_error() {
    // As `RecedingHorizon::step` documents: the state is the model's to read, not checked.
    let bounds = InputBounds::uniform(1, -2.0, 2.0).unwrap();
    let mut c = RecedingHorizon::new(
        Problem {
            dynamics: Integrator { dt: 0.1 },
            cost: tracking(4, 1, 1.0),
            constraint: Unconstrained,
        },
        policy(4, 1),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.25]).unwrap(),
        seeded(),
    )
    .unwrap();
    for state in [f64::NAN, f64::INFINITY] {
        let report = c.step(&state, &Forecast::none());
        assert_eq!(report.outcome.status, Status::NumericalError, "{state}");
        assert!(report.error.is_none(), "{state}");
        assert!(report.input.iter().all(|u| u.is_finite() && u.abs() <= 2.0));
    }
    // A finite state afterwards is controlled again.
    let report = c.step(&0.0, &Forecast::none());
    assert_ne!(report.outcome.status, Status::NumericalError);
}
