//! (a) Property tests: for random box and rate constraints, random dynamics (linear, stable or
//! unstable, and a piecewise-constant one) and random quadratic costs, the applied input is always
//! finite and within bounds (and within the rate limit), and the multipliers stay finite and >= 0.

use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use sampo_core::{
    BoxRate, ControllerSettings, DiagonalGaussian, DualSettings, Dynamics, Exponential, Forecast,
    FullGaussian, GaussianSettings, InputBounds, McEmSettings, Policy, Problem, QuadraticTracking,
    RecedingHorizon, SafetyNet, SigmoidRankElites, StepSchedule, UniformElites, Weighting,
};

use super::common::{Linear, Quantized, SEED};

#[derive(Clone, Debug)]
struct Case {
    n_u: usize,
    horizon: usize,
    lower: Vec<f64>,
    width: Vec<f64>,
    rate: Option<Vec<f64>>,
    q: f64,
    p: Vec<f64>,
    u_ref: Vec<f64>,
    reference: f64,
    initial_mean: Vec<f64>,
    initial_variance: Vec<f64>,
    weighting: usize,
    full_covariance: bool,
    beta: f64,
    seed: u64,
}

fn case() -> impl Strategy<Value = Case> {
    (1usize..=2, 1usize..=4).prop_flat_map(|(n_u, horizon)| {
        (
            prop::collection::vec(-5.0..5.0f64, n_u),
            prop::collection::vec(0.0..10.0f64, n_u),
            prop::option::of(prop::collection::vec(0.01..5.0f64, n_u)),
            0.0..10.0f64,
            prop::collection::vec(0.0..1.0f64, n_u),
            prop::collection::vec(-5.0..5.0f64, n_u),
            -10.0..10.0f64,
            prop::collection::vec(-20.0..20.0f64, n_u),
            prop::collection::vec(0.01..100.0f64, n_u),
            (0usize..3, any::<bool>(), 0.0..10.0f64, any::<u64>()),
        )
            .prop_map(
                move |(
                    lower,
                    width,
                    rate,
                    q,
                    p,
                    u_ref,
                    reference,
                    initial_mean,
                    initial_variance,
                    rest,
                )| Case {
                    n_u,
                    horizon,
                    lower,
                    width,
                    rate,
                    q,
                    p,
                    u_ref,
                    reference,
                    initial_mean,
                    initial_variance,
                    weighting: rest.0,
                    full_covariance: rest.1,
                    beta: rest.2,
                    seed: rest.3,
                },
            )
    })
}

#[derive(Clone, Debug)]
enum Model {
    Linear(Linear),
    Quantized(Quantized),
}

fn model(n_u: usize) -> impl Strategy<Value = Model> {
    let linear = (1usize..=3).prop_flat_map(move |n| {
        (
            prop::collection::vec(-1.5..1.5f64, n * n),
            prop::collection::vec(-2.0..2.0f64, n * n_u),
        )
            .prop_map(move |(a, b)| Model::Linear(Linear { n, m: n_u, a, b }))
    });
    let quantized = (-3.0..3.0f64, 0.05..2.0f64)
        .prop_map(move |(gain, quantum)| Model::Quantized(Quantized { n_u, gain, quantum }));
    prop_oneof![linear, quantized]
}

/// Runs 4 closed-loop steps and checks the invariants after each.
fn check<D: Dynamics>(
    c: &Case,
    dynamics: D,
    x0: D::State,
    output: fn(&D::State, &mut [f64]),
) -> Result<(), TestCaseError> {
    let upper: Vec<f64> = c.lower.iter().zip(&c.width).map(|(l, w)| l + w).collect();
    let bounds = InputBounds::new(c.lower.clone(), upper).unwrap();
    let constraint = match &c.rate {
        Some(rate) => BoxRate::with_rate(bounds.clone(), rate.clone()).unwrap(),
        None => BoxRate::new(bounds.clone()),
    };
    let mut p = vec![0.0; c.n_u * c.n_u];
    for i in 0..c.n_u {
        p[i * c.n_u + i] = c.p[i];
    }
    let mut cost =
        QuadraticTracking::new(output, vec![c.q], p, c.u_ref.clone(), c.horizon).unwrap();
    cost.reference_mut().fill(c.reference);
    let gaussian = GaussianSettings {
        horizon: c.horizon,
        initial_mean: c.initial_mean.clone(),
        initial_variance: c.initial_variance.clone(),
        min_variance: 1e-9,
    };
    let policy: Box<dyn Policy> = if c.full_covariance {
        Box::new(FullGaussian::new(gaussian).unwrap())
    } else {
        Box::new(DiagonalGaussian::new(gaussian).unwrap())
    };
    let weighting: Box<dyn WeightingBox> = match c.weighting {
        0 => Box::new(SigmoidRankElites::default()),
        1 => Box::new(UniformElites::default()),
        _ => Box::new(Exponential { lambda: 1.0 }),
    };
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples: 16,
            iterations: 3,
            seed: SEED ^ c.seed,
            batch_size: 5,
            ..McEmSettings::default()
        },
        dual: DualSettings {
            schedule: StepSchedule::Constant { beta: c.beta },
            ..DualSettings::default()
        },
        ..ControllerSettings::default()
    };
    let neutral = bounds.midpoint();
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: &dynamics,
            cost,
            constraint,
        },
        policy,
        weighting,
        SafetyNet::new(bounds.clone(), neutral).unwrap(),
        settings,
    )
    .unwrap();
    let mut x = x0;
    let mut previous: Option<Vec<f64>> = None;
    for _ in 0..4 {
        let report = controller.step(&x, &Forecast::none());
        let u = report.input.to_vec();
        prop_assert!(bounds.contains(&u), "input {u:?} outside {bounds:?}");
        if let (Some(rate), Some(prev)) = (&c.rate, &previous) {
            for i in 0..c.n_u {
                prop_assert!(
                    (u[i] - prev[i]).abs() <= rate[i] * (1.0 + 1e-12) + 1e-12,
                    "rate: {prev:?} -> {u:?}"
                );
            }
        }
        prop_assert!(
            report
                .multipliers
                .iter()
                .all(|m| m.is_finite() && *m >= 0.0)
        );
        dynamics.step(&mut x, &u, 0, &Forecast::none());
        previous = Some(u);
    }
    Ok(())
}

/// An object-safe stand-in so one test body covers all weightings (policies box directly:
/// `Box<dyn Policy>` is a `Policy`).
trait WeightingBox: Weighting {}
impl<W: Weighting> WeightingBox for W {}

impl Weighting for Box<dyn WeightingBox> {
    fn validate(&self, samples: usize) -> sampo_core::Result<()> {
        (**self).validate(samples)
    }
    fn weights(&self, sorted_costs: &[f64], total_samples: usize, weights: &mut [f64]) {
        (**self).weights(sorted_costs, total_samples, weights);
    }
    fn sorted_prefix(&self, valid_samples: usize, total_samples: usize) -> usize {
        (**self).sorted_prefix(valid_samples, total_samples)
    }
}

// The output map must match the state type `Vec<f64>` exactly.
#[allow(clippy::ptr_arg)]
fn y_vec(x: &Vec<f64>, y: &mut [f64]) {
    y[0] = x[0];
}

fn y_scalar(x: &f64, y: &mut [f64]) {
    y[0] = *x;
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "proptest-regressions/sampo_core.txt",
        ))),
        ..ProptestConfig::default()
    })]

    #[test]
    fn applied_input_is_finite_bounded_and_rate_limited(
        (c, m, x0) in case().prop_flat_map(|c| {
            let n_u = c.n_u;
            (Just(c), model(n_u), -10.0..10.0f64)
        })
    ) {
        match m {
            Model::Linear(sys) => {
                let mut x = vec![0.0; sys.n];
                x[0] = x0;
                check(&c, sys, x, y_vec)?;
            }
            Model::Quantized(sys) => check(&c, sys, x0, y_scalar)?,
        }
    }
}
