//! A user's problem no other test names: a cart-pole held upright with two inputs (the cart's
//! force and a reaction-wheel torque on the pole), the user's own cost and a constraint of the
//! user's own (a limit on a weighted sum of the inputs) beside the box, composed with
//! `Intersection`. Every output is finite, in the box and in the sum limit; the pole is
//! caught; the run is bit-identical on 1 and 2 threads and across seeds behaves alike.

use sampo_core::{
    BoxRate, Constraint, ControllerSettings, Cost, Dynamics, Forecast, FullGaussian,
    GaussianSettings, InputBounds, Intersection, McEmSettings, Problem, RecedingHorizon, SafetyNet,
    SigmoidRankElites, Status,
};

const DT: f64 = 0.02;

/// State `[x, x', theta, theta']`, `theta = 0` upright (unstable).
struct CartPole;

impl Dynamics for CartPole {
    type State = [f64; 4];
    fn control_dim(&self) -> usize {
        2
    }
    fn step(&self, s: &mut [f64; 4], u: &[f64], _k: usize, _forecast: &Forecast) {
        let (cart, pole, half_length, g) = (1.0, 0.2, 0.5, 9.81);
        let (sin, cos) = s[2].sin_cos();
        let total = cart + pole;
        let push = (u[0] + pole * half_length * s[3] * s[3] * sin) / total;
        let theta_acc = (g * sin - cos * push + u[1] / (pole * half_length))
            / (half_length * (4.0 / 3.0 - pole * cos * cos / total));
        let x_acc = push - pole * half_length * theta_acc * cos / total;
        s[1] += DT * x_acc;
        s[0] += DT * s[1];
        s[3] += DT * theta_acc;
        s[2] += DT * s[3];
    }
}

/// Upright pole, cart at 0, little effort; a terminal weight on the pole.
struct Balance;

impl Cost<[f64; 4]> for Balance {
    fn stage(&self, s: &[f64; 4], u: &[f64], _k: usize, _forecast: &Forecast) -> f64 {
        10.0 * s[2] * s[2]
            + 0.5 * s[3] * s[3]
            + s[0] * s[0]
            + 0.1 * s[1] * s[1]
            + 1e-3 * u[0] * u[0]
            + 1e-2 * u[1] * u[1]
    }
    fn terminal(&self, s: &[f64; 4], _forecast: &Forecast) -> f64 {
        50.0 * s[2] * s[2] + 5.0 * s[3] * s[3]
    }
}

/// `|u_0 + w u_1| <= limit` at every step (a shared supply), two components per step; the
/// projection is the Euclidean one onto the slab.
struct SumLimit {
    weight: f64,
    limit: f64,
}

impl Constraint for SumLimit {
    fn components(&self, horizon: usize) -> usize {
        2 * horizon
    }
    fn evaluate(&self, u: &[f64], _previous: Option<&[f64]>, out: &mut [f64]) {
        for (c, step) in out.chunks_exact_mut(2).zip(u.chunks_exact(2)) {
            let sum = step[0] + self.weight * step[1];
            c[0] = sum - self.limit;
            c[1] = -sum - self.limit;
        }
    }
    fn project(&self, u: &mut [f64], _previous: Option<&[f64]>) {
        let norm2 = 1.0 + self.weight * self.weight;
        for step in u.chunks_exact_mut(2) {
            let sum = step[0] + self.weight * step[1];
            let excess = sum - sum.clamp(-self.limit, self.limit);
            step[0] -= excess / norm2;
            step[1] -= excess * self.weight / norm2;
        }
    }
    fn control_dim(&self) -> Option<usize> {
        Some(2)
    }
}

/// The box, the sum limit tight enough to bind while the pole is caught.
fn bounds() -> InputBounds {
    InputBounds::new(vec![-10.0, -2.0], vec![10.0, 2.0]).unwrap()
}

const SUM: SumLimit = SumLimit {
    weight: 5.0,
    limit: 6.0,
};

struct Run {
    bits: Vec<u64>,
    theta: Vec<f64>,
    largest_sum: f64,
}

fn closed_loop(seed: u64) -> Run {
    let horizon = 10;
    let constraint =
        Intersection::new(BoxRate::with_rate(bounds(), vec![3.0, 1.0]).unwrap(), SUM).unwrap();
    let safety = SafetyNet::from_constraint(&constraint, vec![0.0, 0.0]).unwrap();
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: CartPole,
            cost: Balance,
            constraint,
        },
        FullGaussian::new(GaussianSettings {
            horizon,
            initial_mean: vec![0.0, 0.0],
            initial_variance: vec![16.0, 0.5],
            ..GaussianSettings::default()
        })
        .unwrap(),
        SigmoidRankElites::default(),
        safety,
        ControllerSettings {
            optimizer: McEmSettings {
                samples: 100,
                iterations: 4,
                seed,
                ..McEmSettings::default()
            },
            ..ControllerSettings::default()
        },
    )
    .unwrap();
    controller.set_previous_input(&[0.0, 0.0]).unwrap();
    let mut s = [0.3, 0.0, 0.25, 0.0];
    let mut run = Run {
        bits: Vec::new(),
        theta: Vec::new(),
        largest_sum: 0.0,
    };
    let mut values = [0.0; 2];
    for step in 0..150 {
        let report = controller.step(&s, &Forecast::none());
        assert_ne!(report.outcome.status, Status::NumericalError, "step {step}");
        assert_ne!(report.outcome.status, Status::InvalidInput, "step {step}");
        let u = [report.input[0], report.input[1]];
        assert!(u.iter().all(|v| v.is_finite()), "step {step}: {u:?}");
        assert!(bounds().contains(&u), "step {step}: {u:?} outside the box");
        assert_eq!(report.output_violation, 0.0, "step {step}");
        SUM.evaluate(&u, None, &mut values);
        assert!(
            values.iter().all(|&c| c <= 0.0),
            "step {step}: {u:?} breaks the sum limit"
        );
        run.largest_sum = run.largest_sum.max((u[0] + SUM.weight * u[1]).abs());
        run.bits.extend(u.iter().map(|v| v.to_bits()));
        run.bits.push(report.outcome.best_cost.to_bits());
        CartPole.step(&mut s, &u, 0, &Forecast::none());
        run.theta.push(s[2]);
    }
    run
}

#[test]
fn a_two_input_cart_pole_is_caught_within_the_box_and_the_sum_limit() {
    for seed in [1, 2, 3] {
        let run = closed_loop(seed);
        let initial = 0.25;
        let last = &run.theta[run.theta.len() - 50..];
        let settled = last.iter().map(|t| t.abs()).fold(0.0, f64::max);
        assert!(
            settled < 0.1 * initial,
            "seed {seed}: |theta| up to {settled} over the last 50 steps"
        );
        // The limit binds: the optimum wants more than the supply gives.
        assert!(
            run.largest_sum > 0.99 * SUM.limit,
            "seed {seed}: largest |F + w tau| {}",
            run.largest_sum
        );
    }
}

#[cfg(feature = "parallel")]
#[test]
fn a_two_input_cart_pole_is_bit_identical_on_one_and_two_threads() {
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| closed_loop(7).bits)
    };
    assert_eq!(on(1), on(2));
}
