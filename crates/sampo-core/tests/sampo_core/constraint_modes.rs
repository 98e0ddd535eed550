//! The constraint-handling modes measured on problems with a known answer:
//! - a box-constrained double integrator (N = 5) whose exact optimum is solved here as a box QP:
//!   the first input of the default mode converges to it as `M_s` grows, for every weighting;
//! - a unicycle reaching (3, 1) under box and rate limits: the defaults arrive.
//!
//! `cargo test -p sampo-core --release --test sampo_core constraint_modes -- --nocapture`
//! prints the figures quoted in the README.

use nalgebra::{DMatrix, DVector};
use sampo_core::{
    BoxRate, ControllerSettings, Dual, DualSettings, Dynamics, Exponential, Forecast, FullGaussian,
    GaussianSettings, InputBounds, McEm, McEmSettings, Policy, Problem, QuadraticTracking,
    RecedingHorizon, SafetyNet, SampleHandling, SigmoidRankElites, UniformElites, Weighting,
};

use super::common::{Linear, SEED, condensed_lq, double_integrator, optimize_once};

const HORIZON: usize = 5;
const P_WEIGHT: f64 = 0.1;
const U_MAX: f64 = 1.0;
/// The initial position: far enough that the box is active on the first two inputs.
const X0: [f64; 2] = [3.0, 0.0];
const SEEDS: u64 = 12;

/// How the optimizer treats the constraint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// `McEmSettings::default()` and `DualSettings::default()`: projected samples, mean dual.
    Default,
    /// Samples as drawn, the default (mean) dual.
    MeanDual,
    /// The paper: samples as drawn, `nu += beta * sum max(C, 0)`.
    Paper,
}

fn settings(mode: Mode) -> (McEmSettings, DualSettings) {
    match mode {
        Mode::Default => (McEmSettings::default(), DualSettings::default()),
        Mode::MeanDual => (
            McEmSettings {
                sample_handling: SampleHandling::AsDrawn,
                ..McEmSettings::default()
            },
            DualSettings::default(),
        ),
        Mode::Paper => (McEmSettings::paper(), DualSettings::paper()),
    }
}

/// The exact minimiser of `sum_k ||x_{k+1}||^2 + P u_k^2` over `|u_k| <= U_MAX`: the QP
/// `min 1/2 U' H U + g' U` on a box, solved by enumerating the 3^N active sets and keeping the
/// one that satisfies the KKT conditions (the problem is strictly convex: it is unique).
fn exact_box_optimum(sys: &Linear, x0: &[f64]) -> DVector<f64> {
    let (h, g) = condensed_lq(sys, HORIZON, P_WEIGHT, x0);
    let tol = 1e-12;
    for code in 0..3usize.pow(HORIZON as u32) {
        // Digit j: 0 free, 1 at the lower bound, 2 at the upper bound.
        let state: Vec<usize> = (0..HORIZON)
            .map(|j| code / 3usize.pow(j as u32) % 3)
            .collect();
        let free: Vec<usize> = (0..HORIZON).filter(|&j| state[j] == 0).collect();
        let mut u = DVector::zeros(HORIZON);
        for j in 0..HORIZON {
            u[j] = match state[j] {
                1 => -U_MAX,
                2 => U_MAX,
                _ => 0.0,
            };
        }
        if !free.is_empty() {
            let n = free.len();
            let h_ff = DMatrix::from_fn(n, n, |r, c| h[(free[r], free[c])]);
            let rhs = DVector::from_fn(n, |r, _| {
                -(g[free[r]] + (0..HORIZON).map(|j| h[(free[r], j)] * u[j]).sum::<f64>())
            });
            let solved = h_ff.cholesky().expect("H is positive definite").solve(&rhs);
            for (r, &j) in free.iter().enumerate() {
                u[j] = solved[r];
            }
        }
        let grad = &h * &u + &g;
        let kkt = (0..HORIZON).all(|j| match state[j] {
            0 => u[j].abs() <= U_MAX + tol,
            1 => grad[j] >= -tol,
            _ => grad[j] <= tol,
        });
        if kkt {
            return u;
        }
    }
    panic!("no active set satisfies the KKT conditions");
}

/// First-input error of one optimization (the default `M_I = 5` iterations, from a wide initial
/// distribution).
fn box_first_input_error<W: Weighting>(mode: Mode, weighting: W, samples: usize, seed: u64) -> f64 {
    let sys = double_integrator();
    let x0 = X0.to_vec();
    let exact = exact_box_optimum(&sys, &x0);
    let cost = QuadraticTracking::new(
        |x: &Vec<f64>, y: &mut [f64]| y.copy_from_slice(x),
        vec![1.0, 0.0, 0.0, 1.0],
        vec![P_WEIGHT],
        vec![0.0],
        HORIZON,
    )
    .unwrap();
    let constraint = BoxRate::new(InputBounds::uniform(1, -U_MAX, U_MAX).unwrap());
    let n_c = sampo_core::Constraint::components(&constraint, HORIZON);
    let problem = Problem {
        dynamics: sys,
        cost,
        constraint,
    };
    let mut policy = FullGaussian::new(GaussianSettings {
        horizon: HORIZON,
        initial_mean: vec![0.0],
        initial_variance: vec![4.0],
        min_variance: 1e-12,
    })
    .unwrap();
    let (optimizer, dual) = settings(mode);
    let optimizer = McEm::new(
        McEmSettings {
            samples,
            seed,
            batch_size: 1024,
            ..optimizer
        },
        weighting,
    )
    .unwrap();
    let mut dual = Dual::new(dual, n_c).unwrap();
    optimize_once(&optimizer, &problem, &mut policy, &mut dual, &x0);
    (policy.mean()[0] - exact[0]).abs()
}

/// Mean first-input error over 12 seeds.
fn mean_box_error<W: Weighting + Copy>(mode: Mode, weighting: W, samples: usize) -> f64 {
    (0..SEEDS)
        .map(|s| box_first_input_error(mode, weighting, samples, SEED + s))
        .sum::<f64>()
        / SEEDS as f64
}

#[test]
fn exact_box_optimum_has_active_bounds() {
    let u = exact_box_optimum(&double_integrator(), &X0);
    // The unconstrained optimum starts near -9: the box is active at the first two inputs.
    assert_eq!((u[0], u[1]), (-U_MAX, -U_MAX));
    assert!(u[2] > -U_MAX);
    assert!(u.iter().all(|v| v.abs() <= U_MAX));
}

#[test]
fn default_mode_converges_to_the_box_optimum_with_the_papers_weighting() {
    let w = SigmoidRankElites::default();
    let at = |samples| mean_box_error(Mode::Default, w, samples);
    let errors = [at(50), at(1_000), at(20_000)];
    let paper = [50, 1_000].map(|m| mean_box_error(Mode::Paper, w, m));
    let mean_dual = [50, 1_000].map(|m| mean_box_error(Mode::MeanDual, w, m));
    eprintln!(
        "box DI, sigmoid-rank elites, mean first-input error at M_s = 50 / 1000 (/ 20000): \
         default {errors:?}, paper {paper:?}, mean dual as drawn {mean_dual:?}"
    );
    assert!(errors[1] <= 0.02, "{errors:?}");
    assert!(errors[2] <= 1e-3, "{errors:?}");
    assert!(
        errors[2] <= errors[1] && errors[1] <= errors[0],
        "{errors:?}"
    );
}

#[test]
fn default_mode_improves_with_samples_for_every_weighting() {
    let uniform =
        [50, 1_000, 5_000].map(|m| mean_box_error(Mode::Default, UniformElites::default(), m));
    let exponential =
        [50, 1_000, 5_000].map(|m| mean_box_error(Mode::Default, Exponential::default(), m));
    let paper_uniform =
        [50, 1_000].map(|m| mean_box_error(Mode::Paper, UniformElites::default(), m));
    let paper_exponential =
        [50, 1_000].map(|m| mean_box_error(Mode::Paper, Exponential::default(), m));
    eprintln!(
        "box DI, mean first-input error at M_s = 50 / 1000 / 5000: uniform elites {uniform:?} \
         (paper mode {paper_uniform:?}), exponential {exponential:?} (paper mode \
         {paper_exponential:?})"
    );
    for errors in [uniform, exponential] {
        assert!(
            errors[2] <= errors[1] && errors[1] <= errors[0],
            "{errors:?}"
        );
        assert!(errors[1] <= 0.02 && errors[2] <= 1e-3, "{errors:?}");
    }
}

/// A unicycle `(x, y, heading)` with a speed dead zone: `dt = 0.1`, inputs (speed, turn rate).
#[derive(Clone, Copy, Debug)]
pub struct Unicycle;

impl Dynamics for Unicycle {
    type State = [f64; 3];
    fn control_dim(&self) -> usize {
        2
    }
    fn step(&self, x: &mut [f64; 3], u: &[f64], _k: usize, _w: &Forecast) {
        let v = if u[0].abs() < 0.05 { 0.0 } else { u[0] };
        x[0] += 0.1 * v * x[2].cos();
        x[1] += 0.1 * v * x[2].sin();
        x[2] += 0.1 * u[1];
    }
}

/// The target of the reach task.
pub const TARGET: [f64; 2] = [3.0, 1.0];

/// Drives the unicycle from the origin towards (3, 1) for `steps` control steps with
/// `|v| <= 1`, `|w| <= 1.5`, rates 0.2 and 0.3 per step; returns the final distance and the
/// largest multiplier.
pub fn reach<W: Weighting>(
    optimizer: McEmSettings,
    dual: DualSettings,
    weighting: W,
    steps: usize,
) -> (f64, f64) {
    reach_with(Unicycle, optimizer, dual, weighting, steps)
}

/// [`reach`] with `model` as the controller's model (the plant is always the [`Unicycle`]).
pub fn reach_with<D: Dynamics<State = [f64; 3]>, W: Weighting>(
    model: D,
    optimizer: McEmSettings,
    dual: DualSettings,
    weighting: W,
    steps: usize,
) -> (f64, f64) {
    let horizon = 10;
    let mut cost = QuadraticTracking::new(
        |x: &[f64; 3], y: &mut [f64]| y.copy_from_slice(&x[..2]),
        vec![1.0, 0.0, 0.0, 1.0],
        vec![0.01, 0.0, 0.0, 0.01],
        vec![0.0, 0.0],
        horizon,
    )
    .unwrap();
    for row in cost.reference_mut().chunks_exact_mut(2) {
        row.copy_from_slice(&TARGET);
    }
    let bounds = InputBounds::new(vec![-1.0, -1.5], vec![1.0, 1.5]).unwrap();
    let constraint = BoxRate::with_rate(bounds, vec![0.2, 0.3]).unwrap();
    let safety = SafetyNet::from_constraint(&constraint, vec![0.0, 0.0]).unwrap();
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: model,
            cost,
            constraint,
        },
        FullGaussian::new(GaussianSettings {
            horizon,
            initial_mean: vec![0.0, 0.0],
            initial_variance: vec![0.25, 0.25],
            ..GaussianSettings::default()
        })
        .unwrap(),
        weighting,
        safety,
        ControllerSettings {
            optimizer,
            dual,
            ..ControllerSettings::default()
        },
    )
    .unwrap();
    let mut x = [0.0; 3];
    let mut max_nu = 0.0f64;
    for _ in 0..steps {
        let report = controller.step(&x, &Forecast::none());
        max_nu = report.multipliers.iter().fold(max_nu, |m, v| m.max(*v));
        let u = report.input.to_vec();
        Unicycle.step(&mut x, &u, 0, &Forecast::none());
    }
    ((x[0] - TARGET[0]).hypot(x[1] - TARGET[1]), max_nu)
}

#[test]
fn defaults_reach_the_target_under_box_and_rate_limits() {
    let (default, nu_default) = reach(
        McEmSettings::default(),
        DualSettings::default(),
        SigmoidRankElites::default(),
        150,
    );
    let (mean_dual, nu_mean) = reach(
        settings(Mode::MeanDual).0,
        DualSettings::default(),
        SigmoidRankElites::default(),
        150,
    );
    let (paper, nu_paper) = reach(
        McEmSettings::paper(),
        DualSettings::paper(),
        SigmoidRankElites::default(),
        150,
    );
    eprintln!(
        "unicycle reach after 150 steps: default {default:.4} m (max nu {nu_default:.3}), \
         mean dual as drawn {mean_dual:.4} m (max nu {nu_mean:.3}), paper {paper:.4} m (max nu \
         {nu_paper:.1})"
    );
    assert!(default <= 0.05, "{default}");
    // The paper's dual keeps growing and holds the unicycle far off; the mean dual lets it
    // move but (samples as drawn) ends less precisely than projecting.
    assert!(paper > 1.0 && nu_paper > 100.0, "{paper} {nu_paper}");
    assert!(
        mean_dual < paper && nu_mean < nu_paper,
        "{mean_dual} {paper}"
    );
}

/// The unicycle, but the rollout of about 73 % of the input sequences (chosen by a hash of the
/// first input) ends in NaN.
#[derive(Clone, Copy, Debug)]
pub struct Hostile;

impl Dynamics for Hostile {
    type State = [f64; 3];
    fn control_dim(&self) -> usize {
        2
    }
    fn step(&self, x: &mut [f64; 3], u: &[f64], k: usize, w: &Forecast) {
        let h =
            (u[0].to_bits() ^ u[1].to_bits().rotate_left(17)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        if k == 0 && (h >> 40) % 100 < 73 {
            *x = [f64::NAN; 3];
        } else {
            Unicycle.step(x, u, k, w);
        }
    }
}

#[test]
fn elites_follow_the_valid_samples_with_a_hostile_model() {
    let (clean, _) = reach(
        McEmSettings::default(),
        DualSettings::default(),
        UniformElites::default(),
        150,
    );
    let (hostile, _) = reach_with(
        Hostile,
        McEmSettings::default(),
        DualSettings::default(),
        UniformElites::default(),
        150,
    );
    eprintln!(
        "unicycle reach after 150 steps, uniform elites: clean model {clean:.4} m, 73 % invalid \
         rollouts {hostile:.4} m"
    );
    assert!(clean <= 0.05 && hostile <= 0.05, "{clean} {hostile}");
}

/// Which inputs the rollouts and the fit see in each projecting mode: `Project` rolls out
/// projected copies and keeps the drawn samples for the fit; `ProjectAndFitProjected` projects
/// the samples themselves; both roll out only feasible inputs.
#[test]
fn projecting_modes_differ_in_what_the_fit_sees() {
    use sampo_core::{Constraint, Dual, McEmWorkspace, NoObserver, StepInput};

    use super::common::Integrator;

    let bounds = InputBounds::uniform(1, -0.2, 0.2).unwrap();
    let constraint = BoxRate::with_rate(bounds, vec![0.05]).unwrap();
    let cost = QuadraticTracking::new(
        |x: &f64, y: &mut [f64]| y[0] = *x,
        vec![1.0],
        vec![0.0],
        vec![0.0],
        HORIZON,
    )
    .unwrap();
    let problem = Problem {
        dynamics: Integrator { dt: 0.1 },
        cost,
        constraint,
    };
    let n_c = problem.constraint.components(HORIZON);
    let feasible = |inputs: &[f64]| {
        let mut values = vec![0.0; n_c];
        inputs.chunks_exact(HORIZON).all(|u| {
            problem.constraint.evaluate(u, Some(&[0.1]), &mut values);
            values.iter().all(|&c| c <= 0.0)
        })
    };
    let forecast = Forecast::none();
    let input = StepInput {
        state: &5.0,
        forecast: &forecast,
        previous_input: Some(&[0.1]),
        control_step: 0,
        deadline: None,
        clock: &sampo_core::SystemClock,
    };
    let mut seen = Vec::new();
    for handling in [
        SampleHandling::Project,
        SampleHandling::ProjectAndFitProjected,
    ] {
        let optimizer = McEm::new(
            McEmSettings {
                seed: SEED,
                samples: 64,
                iterations: 1,
                sample_handling: handling,
                ..McEmSettings::default()
            },
            SigmoidRankElites::default(),
        )
        .unwrap();
        let mut policy = FullGaussian::new(GaussianSettings {
            horizon: HORIZON,
            ..GaussianSettings::default()
        })
        .unwrap();
        let mut dual = Dual::new(DualSettings::default(), n_c).unwrap();
        let mut workspace = McEmWorkspace::new();
        optimizer
            .optimize(
                &problem,
                &mut policy,
                &mut dual,
                &mut workspace,
                &input,
                &mut NoObserver,
            )
            .unwrap();
        assert!(feasible(workspace.rollout_inputs()), "{handling:?}");
        seen.push((
            feasible(workspace.samples()),
            workspace.rollout_inputs().to_vec(),
        ));
    }
    // Unit variance against a 0.05 rate limit: some drawn samples are infeasible.
    assert!(!seen[0].0, "Project keeps the drawn samples for the fit");
    assert!(
        seen[1].0,
        "ProjectAndFitProjected fits the projected samples"
    );
    // The same draws, projected the same way: identical rollouts.
    assert_eq!(seen[0].1, seen[1].1);
}
