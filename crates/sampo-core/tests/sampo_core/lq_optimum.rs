//! (b) A linear-quadratic problem with inactive bounds: the optimizer's first input converges to
//! the exact unconstrained optimum (solved here as a QP with nalgebra) as `M_s` grows.

use nalgebra::DVector;
use sampo_core::{
    Dual, DualSettings, FullGaussian, GaussianSettings, McEm, McEmSettings, McEmWorkspace,
    NoObserver, Policy, Problem, QuadraticTracking, SigmoidRankElites, StepInput, Unconstrained,
};

use super::common::{Linear, SEED, condensed_lq, double_integrator, optimize_once};

const HORIZON: usize = 6;
const P_WEIGHT: f64 = 0.1;

/// The exact minimiser of `sum_k ||x_{k+1}||^2 + P u_k^2` over `u_0..u_{N-1}`.
fn exact_optimum(sys: &Linear, x0: &[f64]) -> DVector<f64> {
    let (h, g) = condensed_lq(sys, HORIZON, P_WEIGHT, x0);
    -h.cholesky().expect("H is positive definite").solve(&g)
}

/// First-input error of one optimization with `samples` samples and seed `seed`.
fn first_input_error(samples: usize, seed: u64) -> f64 {
    let sys = double_integrator();
    let x0 = vec![1.0, 0.0];
    let exact = exact_optimum(&sys, &x0);
    let cost = QuadraticTracking::new(
        |x: &Vec<f64>, y: &mut [f64]| y.copy_from_slice(x),
        vec![1.0, 0.0, 0.0, 1.0],
        vec![P_WEIGHT],
        vec![0.0],
        HORIZON,
    )
    .unwrap();
    let problem = Problem {
        dynamics: sys,
        cost,
        constraint: Unconstrained,
    };
    let mut policy = FullGaussian::new(GaussianSettings {
        horizon: HORIZON,
        initial_mean: vec![0.0],
        initial_variance: vec![4.0],
        min_variance: 1e-12,
    })
    .unwrap();
    let optimizer = McEm::new(
        McEmSettings {
            samples,
            iterations: 40,
            seed,
            ..McEmSettings::default()
        },
        SigmoidRankElites::default(),
    )
    .unwrap();
    let mut dual = Dual::new(DualSettings::default(), 0).unwrap();
    optimize_once(&optimizer, &problem, &mut policy, &mut dual, &x0);
    (policy.mean()[0] - exact[0]).abs()
}

#[test]
fn first_input_converges_to_the_exact_qp_optimum() {
    let seeds = [SEED, SEED + 1, SEED + 2];
    let mean_error = |samples| {
        seeds
            .iter()
            .map(|&s| first_input_error(samples, s))
            .sum::<f64>()
            / 3.0
    };
    let errors: Vec<f64> = [50, 400, 3200].into_iter().map(mean_error).collect();
    eprintln!("LQ first-input error for M_s = 50, 400, 3200: {errors:?}");
    // The error shrinks as M_s grows, and with 3200 samples it is below 1e-4
    // (the optimum itself is about -3).
    assert!(errors[1] < errors[0] && errors[2] < errors[1], "{errors:?}");
    assert!(errors[2] < 1e-4, "{errors:?}");
}

#[test]
fn optimize_reports_mismatched_dimensions_as_errors() {
    let sys = double_integrator();
    let cost = QuadraticTracking::new(
        |x: &Vec<f64>, y: &mut [f64]| y[0] = x[0],
        vec![1.0],
        vec![P_WEIGHT],
        vec![0.0],
        HORIZON,
    )
    .unwrap();
    let problem = Problem {
        dynamics: sys,
        cost,
        constraint: Unconstrained,
    };
    let mut policy = FullGaussian::new(GaussianSettings {
        horizon: HORIZON,
        ..GaussianSettings::default()
    })
    .unwrap();
    let optimizer = McEm::new(McEmSettings::default(), SigmoidRankElites::default()).unwrap();
    let mut ws = McEmWorkspace::new();
    let forecast = sampo_core::Forecast::none();
    let x0 = vec![1.0, 0.0];
    let input = StepInput {
        state: &x0,
        forecast: &forecast,
        previous_input: Some(&[0.0, 0.0]),
        control_step: 0,
        deadline: None,
        clock: &sampo_core::SystemClock,
    };
    let mut dual = Dual::new(DualSettings::default(), 0).unwrap();
    assert_eq!(
        optimizer.optimize(
            &problem,
            &mut policy,
            &mut dual,
            &mut ws,
            &input,
            &mut NoObserver
        ),
        Err(sampo_core::Error::DimensionMismatch {
            field: "previous_input",
            expected: 1,
            found: 2
        })
    );
    let input = StepInput {
        previous_input: None,
        ..input
    };
    let mut dual = Dual::new(DualSettings::default(), 3).unwrap();
    assert_eq!(
        optimizer.optimize(
            &problem,
            &mut policy,
            &mut dual,
            &mut ws,
            &input,
            &mut NoObserver
        ),
        Err(sampo_core::Error::DimensionMismatch {
            field: "dual multipliers",
            expected: 0,
            found: 3
        })
    );
}
