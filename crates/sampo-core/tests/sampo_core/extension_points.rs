//! sampo-core's extension points from outside: a user's own implementation of every plugin
//! trait, on small plants unlike the inertial platform, asserting the contract each trait's
//! docs state and that the optimizer and the controller honour it.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use sampo_core::compensation::{
    AdaptiveSettings, Compensated, CorrectableOutput, ObserveStatus, ResidualFeatures,
};
use sampo_core::dual::total_violation;
use sampo_core::{
    BoxRate, Clock, Constraint, ControllerSettings, Cost, DiagonalGaussian, Dynamics, FitReport,
    Forecast, FullGaussian, GaussianSettings, InputBounds, McEmSettings, OutputMap, Policy,
    Problem, QuadraticTracking, RecedingHorizon, SafetyNet, SampleHandling, SampleRng, Scratch,
    SigmoidRankElites, Status, Weighting,
};

use super::common::{SEED, on_threads};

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
            assert!(
                (-1.0..=0.5).contains(&u),
                "{handling:?} step {step}: u = {u}"
            );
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

// ---------------------------------------------------------------------------------------------
// A two-input tank with a batched model, a named output map and the provided tracking cost.
// ---------------------------------------------------------------------------------------------

/// A tank's level and temperature: inflow `u_0` in [0, 2], heating `u_1` in [-1, 1]; cold
/// inflow cools it. `batched`: the model overrides the batched step (column by column, with
/// its buffers in the optimizer's [`Scratch`]), otherwise it steps sample by sample.
#[derive(Debug, Default)]
struct Tank {
    batched: bool,
    batch_calls: AtomicUsize,
    largest_batch: AtomicUsize,
}

/// One step of one sample: the formulas both versions evaluate.
fn tank_level(level: f64, inflow: f64) -> f64 {
    0.95 * level + 0.05 * inflow
}

fn tank_temperature(temperature: f64, inflow: f64, heating: f64) -> f64 {
    0.9 * temperature + 0.1 * heating - 0.02 * inflow * temperature
}

/// The batched step's column buffers.
#[derive(Default)]
struct TankColumns {
    inflow: Vec<f64>,
    heating: Vec<f64>,
}

impl Dynamics for Tank {
    type State = [f64; 2];
    fn control_dim(&self) -> usize {
        2
    }
    fn step(&self, x: &mut [f64; 2], u: &[f64], _k: usize, _forecast: &Forecast) {
        *x = [tank_level(x[0], u[0]), tank_temperature(x[1], u[0], u[1])];
    }
    fn state_is_finite(&self, x: &[f64; 2]) -> bool {
        x.iter().all(|v| v.is_finite())
    }
    fn step_batch_with_scratch(
        &self,
        states: &mut [[f64; 2]],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        scratch: &mut Scratch,
    ) {
        // The documented shapes: one row of `control_dim()` inputs per state.
        assert!(!states.is_empty());
        assert_eq!(controls.len(), states.len() * 2);
        if !self.batched {
            return self.step_batch(states, controls, k, forecast);
        }
        self.batch_calls.fetch_add(1, Ordering::Relaxed);
        self.largest_batch
            .fetch_max(states.len(), Ordering::Relaxed);
        let columns = scratch.get::<TankColumns>();
        columns.inflow.clear();
        columns.heating.clear();
        for u in controls.chunks_exact(2) {
            columns.inflow.push(u[0]);
            columns.heating.push(u[1]);
        }
        // Column by column: every temperature, then every level.
        for ((x, &inflow), &heating) in states.iter_mut().zip(&columns.inflow).zip(&columns.heating)
        {
            x[1] = tank_temperature(x[1], inflow, heating);
        }
        for (x, &inflow) in states.iter_mut().zip(&columns.inflow) {
            x[0] = tank_level(x[0], inflow);
        }
    }
}

/// The tank's outputs as a named type (level and temperature).
#[derive(Clone, Copy, Debug)]
struct TankOutputs;

impl OutputMap<[f64; 2]> for TankOutputs {
    fn output(&self, x: &[f64; 2], y: &mut [f64]) {
        y.copy_from_slice(x);
    }
}

fn tank_cost<F>(output: F, horizon: usize) -> QuadraticTracking<F> {
    let mut cost = QuadraticTracking::new(
        output,
        vec![1.0, 0.0, 0.0, 2.0],
        vec![0.01, 0.0, 0.0, 0.01],
        vec![0.0, 0.0],
        horizon,
    )
    .unwrap();
    for row in cost.reference_mut().chunks_exact_mut(2) {
        row.copy_from_slice(&[1.2, 0.5]);
    }
    cost
}

/// The bits of every input and best cost of a closed loop of the tank.
fn tank_run<F: OutputMap<[f64; 2]>>(
    tank: &Tank,
    output: F,
    batch_size: usize,
    threads: usize,
) -> Vec<u64> {
    let horizon = 5;
    let bounds = InputBounds::new(vec![0.0, -1.0], vec![2.0, 1.0]).unwrap();
    let constraint = BoxRate::with_rate(bounds.clone(), vec![0.5, 0.5]).unwrap();
    let safety = SafetyNet::from_constraint(&constraint, vec![0.0, 0.0]).unwrap();
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples: 90,
            iterations: 4,
            seed: SEED,
            batch_size,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    };
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: tank,
            cost: tank_cost(output, horizon),
            constraint,
        },
        FullGaussian::new(GaussianSettings {
            horizon,
            initial_mean: vec![0.0, 0.0],
            initial_variance: vec![0.5, 0.25],
            ..GaussianSettings::default()
        })
        .unwrap(),
        SigmoidRankElites::default(),
        safety,
        settings,
    )
    .unwrap();
    on_threads(threads, || {
        let mut x = [0.0, 0.0];
        let mut bits = Vec::new();
        for _ in 0..25 {
            let report = controller.step(&x, &Forecast::none());
            assert!(report.error.is_none());
            assert_ne!(report.outcome.status, Status::NumericalError);
            assert_eq!(report.output_violation, 0.0);
            bits.extend(report.input.iter().map(|v| v.to_bits()));
            bits.push(report.outcome.best_cost.to_bits());
            let u = [report.input[0], report.input[1]];
            tank.step(&mut x, &u, 0, &Forecast::none());
        }
        assert!(
            (x[0] - 1.2).abs() < 0.3 && (x[1] - 0.5).abs() < 0.2,
            "tank at {x:?}"
        );
        bits
    })
}

/// `Dynamics::step_batch` (here the scratch version): an override gets `states.len() x
/// control_dim()` inputs, at most `batch_size` states, and must give each sample what `step`
/// gives; the optimizer's results then depend neither on the batch size, nor on the thread
/// count, nor on whether the model is batched. A named [`OutputMap`] and a closure give the
/// same cost.
#[test]
fn a_batched_model_gives_the_same_inputs_for_any_batches_and_threads() {
    let stepwise = Tank::default();
    let reference = tank_run(&stepwise, TankOutputs, 64, 1);
    assert_eq!(stepwise.batch_calls.load(Ordering::Relaxed), 0);
    let closure = |x: &[f64; 2], y: &mut [f64]| y.copy_from_slice(x);
    assert_eq!(tank_run(&stepwise, closure, 64, 1), reference, "closure");
    for (batch_size, threads) in [(1, 1), (7, 3), (64, 2), (90, 1)] {
        let batched = Tank {
            batched: true,
            ..Tank::default()
        };
        let bits = tank_run(&batched, TankOutputs, batch_size, threads);
        assert_eq!(
            bits, reference,
            "batch_size {batch_size}, {threads} threads"
        );
        assert!(batched.batch_calls.load(Ordering::Relaxed) > 0);
        assert!(batched.largest_batch.load(Ordering::Relaxed) <= batch_size);
    }
}

// ---------------------------------------------------------------------------------------------
// A model that overflows for some inputs, and a cost that hides it.
// ---------------------------------------------------------------------------------------------

/// `x <- x + u`, but a lookup table that ends at `|u| = 0.8`: beyond it the model returns
/// `+inf` (it extrapolates an exponential). `checks` overrides `state_is_finite`.
struct Overflowing {
    checks: bool,
}

impl Dynamics for Overflowing {
    type State = f64;
    fn control_dim(&self) -> usize {
        1
    }
    fn step(&self, x: &mut f64, u: &[f64], _k: usize, _forecast: &Forecast) {
        *x = if u[0].abs() > 0.8 {
            f64::INFINITY
        } else {
            *x + u[0]
        };
    }
    fn state_is_finite(&self, x: &f64) -> bool {
        !self.checks || x.is_finite()
    }
}

/// A saturated tracking cost, `min((x - 3)^2, 4)`: finite for every state, `inf` included
/// (so only `state_is_finite` can tell the optimizer that a state is unusable).
struct Saturated;

impl Cost<f64> for Saturated {
    fn stage(&self, x: &f64, _u: &[f64], _k: usize, _forecast: &Forecast) -> f64 {
        ((x - 3.0) * (x - 3.0)).min(4.0)
    }
}

/// The samples of one optimization whose rollout reached a non-finite state get no weight
/// when the model says so (`state_is_finite`), even though their cost is finite; without the
/// override the optimizer cannot know (the docs say when to override).
#[test]
fn state_is_finite_keeps_overflowed_rollouts_out_of_the_fit() {
    for checks in [true, false] {
        let horizon = 3;
        let bounds = InputBounds::uniform(1, -2.0, 2.0).unwrap();
        let settings = ControllerSettings {
            optimizer: McEmSettings {
                samples: 80,
                iterations: 1,
                seed: SEED,
                sample_handling: SampleHandling::AsDrawn,
                ..McEmSettings::default()
            },
            ..ControllerSettings::default()
        };
        let mut controller = RecedingHorizon::new(
            Problem {
                dynamics: Overflowing { checks },
                cost: Saturated,
                constraint: BoxRate::new(bounds.clone()),
            },
            DiagonalGaussian::new(GaussianSettings {
                horizon,
                initial_variance: vec![1.0],
                ..GaussianSettings::default()
            })
            .unwrap(),
            SigmoidRankElites::default(),
            SafetyNet::new(bounds, vec![0.0]).unwrap(),
            settings,
        )
        .unwrap();
        let report = controller.step(&0.0, &Forecast::none());
        assert!(report.error.is_none());
        let (input, invalid) = (report.input[0], report.outcome.invalid_samples);
        assert!(input.is_finite() && input.abs() <= 2.0);
        let ws = controller.workspace();
        let mut overflowed = 0;
        for (m, row) in ws.rollout_inputs().chunks_exact(horizon).enumerate() {
            let overflows = row.iter().any(|u| u.abs() > 0.8);
            overflowed += usize::from(overflows);
            if checks {
                assert_eq!(ws.costs()[m].is_nan(), overflows, "sample {m}");
                if overflows {
                    assert_eq!(ws.weights()[m], 0.0, "sample {m}");
                }
            } else {
                assert!(ws.costs()[m].is_finite(), "sample {m}");
            }
        }
        assert!(overflowed > 0, "no sample left the table");
        assert_eq!(invalid, if checks { overflowed } else { 0 });
    }
}

/// A cost that goes `-inf` (a user's `ln(0)`) marks its sample invalid like NaN: the best
/// cost reported is finite and the sample gets no weight.
#[test]
fn a_minus_infinite_cost_is_invalid_not_the_best() {
    struct LogBarrier;
    impl Cost<f64> for LogBarrier {
        fn stage(&self, x: &f64, u: &[f64], _k: usize, _forecast: &Forecast) -> f64 {
            // ln(1 - u) for u < 1 goes to -inf as u -> 1; a sloppy barrier returns ln(0) at
            // u >= 0.9.
            let barrier = if u[0] >= 0.9 { 0.0f64.ln() } else { 0.0 };
            (x - 1.0).powi(2) + barrier
        }
    }
    let bounds = InputBounds::uniform(1, -1.0, 1.0).unwrap();
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples: 60,
            iterations: 3,
            seed: SEED,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    };
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: Heater,
            cost: LogBarrier,
            constraint: BoxRate::new(bounds.clone()),
        },
        FullGaussian::new(GaussianSettings {
            horizon: 4,
            ..GaussianSettings::default()
        })
        .unwrap(),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.0]).unwrap(),
        settings,
    )
    .unwrap();
    let report = controller.step(&0.0, &Forecast::none());
    assert!(report.outcome.best_cost.is_finite());
    assert!(report.outcome.invalid_samples > 0);
    let ws = controller.workspace();
    for (m, row) in ws.rollout_inputs().chunks_exact(4).enumerate() {
        if row.iter().any(|u| *u >= 0.9) {
            assert!(
                ws.costs()[m].is_nan() && ws.weights()[m] == 0.0,
                "sample {m}"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// A user's own sampling distribution and weightings.
// ---------------------------------------------------------------------------------------------

/// A uniform distribution on `mean +- half_width` per element, refitted to the weighted mean
/// and `sqrt(3)` times the weighted standard deviation (the half-width of a uniform with that
/// spread), never below `min_width`. It checks the shapes the optimizer hands it.
struct UniformBox {
    mean: Vec<f64>,
    half_width: Vec<f64>,
    initial_width: f64,
    min_width: f64,
    /// With probability `1/4` a draw is `+inf` in its first element (a heavy tail gone
    /// wrong): those samples must get no weight.
    broken_tail: bool,
    fits: usize,
}

impl Policy for UniformBox {
    fn control_dim(&self) -> usize {
        1
    }
    fn mean(&self) -> &[f64] {
        &self.mean
    }
    fn mean_mut(&mut self) -> &mut [f64] {
        &mut self.mean
    }
    fn sample(&self, rng: &mut SampleRng, out: &mut [f64]) {
        assert_eq!(out.len(), self.dim());
        for ((o, m), h) in out.iter_mut().zip(&self.mean).zip(&self.half_width) {
            *o = m + h * (2.0 * rng.uniform() - 1.0);
        }
        if self.broken_tail && rng.next_u64().is_multiple_of(4) {
            out[0] = f64::INFINITY;
        }
    }
    fn fit(&mut self, samples: &[f64], weights: &[f64]) -> FitReport {
        let d = self.dim();
        assert_eq!(samples.len(), weights.len() * d);
        assert!(weights.iter().all(|w| w.is_finite() && *w >= 0.0));
        self.fits += 1;
        let total: f64 = weights.iter().sum();
        for (m, w) in samples.chunks_exact(d).zip(weights) {
            if *w > 0.0 {
                assert!(m.iter().all(|u| u.is_finite()), "a weighted sample {m:?}");
            }
        }
        if total > 0.0 {
            for i in 0..d {
                // Rows of weight 0 are skipped, not multiplied by 0: they may hold `inf`.
                let mean: f64 = samples
                    .chunks_exact(d)
                    .zip(weights)
                    .filter(|(_, w)| **w > 0.0)
                    .map(|(s, w)| w * s[i])
                    .sum::<f64>()
                    / total;
                let var: f64 = samples
                    .chunks_exact(d)
                    .zip(weights)
                    .filter(|(_, w)| **w > 0.0)
                    .map(|(s, w)| w * (s[i] - mean).powi(2))
                    .sum::<f64>()
                    / total;
                self.mean[i] = mean;
                self.half_width[i] = (3.0 * var).sqrt().max(self.min_width);
            }
        }
        FitReport {
            effective_samples: sampo_core::policy::effective_samples(weights),
            ..FitReport::default()
        }
    }
    fn reset_covariance(&mut self) {
        self.half_width.fill(self.initial_width);
    }
    fn reset(&mut self) {
        self.mean.fill(0.0);
        self.reset_covariance();
    }
}

fn uniform_box(horizon: usize, broken_tail: bool) -> UniformBox {
    UniformBox {
        mean: vec![0.0; horizon],
        half_width: vec![0.8; horizon],
        initial_width: 0.8,
        min_width: 1e-3,
        broken_tail,
        fits: 0,
    }
}

/// Linear rank weights on the best `elites`: `elites - rank` (rank 0 first), 0 beyond. It
/// checks what the optimizer hands it: costs finite, the first `sorted_prefix` ascending and
/// no lower than the rest.
struct LinearRank {
    elites: usize,
}

impl Weighting for LinearRank {
    fn validate(&self, samples: usize) -> sampo_core::Result<()> {
        if self.elites < 2 || self.elites > samples {
            return Err(sampo_core::InvalidSetting::new(
                "elites",
                self.elites,
                "must lie in 2..=samples",
            )
            .involving("samples")
            .into());
        }
        Ok(())
    }
    fn weights(&self, sorted_costs: &[f64], total_samples: usize, weights: &mut [f64]) {
        assert_eq!(sorted_costs.len(), weights.len());
        assert!(sorted_costs.len() <= total_samples);
        assert!(sorted_costs.iter().all(|c| c.is_finite()));
        let prefix = self.sorted_prefix(sorted_costs.len(), total_samples);
        assert!(sorted_costs[..prefix].windows(2).all(|w| w[0] <= w[1]));
        let last = sorted_costs[prefix - 1];
        assert!(sorted_costs[prefix..].iter().all(|c| *c >= last));
        for (rank, w) in weights.iter_mut().enumerate() {
            *w = self.elites.saturating_sub(rank) as f64;
        }
    }
    fn sorted_prefix(&self, valid_samples: usize, _total_samples: usize) -> usize {
        self.elites.min(valid_samples)
    }
}

fn heater_controller<P: Policy, W: Weighting>(
    policy: P,
    weighting: W,
    samples: usize,
) -> RecedingHorizon<Heater, Reach, BoxRate, P, W> {
    let bounds = InputBounds::uniform(1, -1.0, 1.0).unwrap();
    let constraint = BoxRate::with_rate(bounds.clone(), vec![0.3]).unwrap();
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples,
            iterations: 4,
            seed: SEED,
            batch_size: 8,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    };
    RecedingHorizon::new(
        Problem {
            dynamics: Heater,
            cost: Reach(0.6),
            constraint,
        },
        policy,
        weighting,
        SafetyNet::new(bounds, vec![0.0]).unwrap(),
        settings,
    )
    .unwrap()
}

/// A loop of the heater under any policy and weighting: the bits of its inputs.
fn heater_loop<P: Policy, W: Weighting>(
    controller: &mut RecedingHorizon<Heater, Reach, BoxRate, P, W>,
    steps: usize,
) -> (Vec<u64>, f64) {
    let mut x = 0.0;
    let mut bits = Vec::new();
    for step in 0..steps {
        let report = controller.step(&x, &Forecast::none());
        assert!(report.error.is_none(), "step {step}");
        assert_ne!(report.outcome.status, Status::NumericalError, "step {step}");
        assert_eq!(report.output_violation, 0.0);
        let u = report.input[0];
        assert!(u.is_finite() && u.abs() <= 1.0);
        bits.push(u.to_bits());
        Heater.step(&mut x, &[u], 0, &Forecast::none());
    }
    (bits, x)
}

/// A user's distribution and a user's rank weighting run the heater to its target, get the
/// shapes and values their docs promise (asserted inside them), and the run is the same for
/// 1 and 3 threads.
#[test]
fn a_users_distribution_and_rank_weighting_reach_the_target_on_any_thread_count() {
    let run = |threads| {
        on_threads(threads, || {
            let mut controller =
                heater_controller(uniform_box(4, false), LinearRank { elites: 8 }, 40);
            let out = heater_loop(&mut controller, 40);
            assert_eq!(controller.policy().fits, 40 * 4);
            out
        })
    };
    let (bits, x) = run(1);
    assert!((x - 0.6).abs() < 0.05, "x = {x}");
    assert_eq!(run(3).0, bits);
    // The weighting's own rule, its field named, the optimizer's sample count involved.
    let bounds = InputBounds::uniform(1, -1.0, 1.0).unwrap();
    let error = RecedingHorizon::new(
        Problem {
            dynamics: Heater,
            cost: Reach(0.6),
            constraint: BoxRate::new(bounds.clone()),
        },
        uniform_box(4, false),
        LinearRank { elites: 60 },
        SafetyNet::new(bounds, vec![0.0]).unwrap(),
        ControllerSettings::default(),
    )
    .err()
    .expect("60 elites of 50 samples");
    let sampo_core::Error::InvalidSetting(e) = &error else {
        panic!("{error:?}");
    };
    assert_eq!(e.field(), "elites");
    assert!(
        e.involved_fields().iter().any(|f| f.ends_with("samples")),
        "{:?}",
        e.involved_fields()
    );
}

/// A sample a policy draws non-finite is invalid, whatever the projection makes of it: the
/// fit never sees it with a weight (asserted in [`UniformBox::fit`]), and the controller goes
/// on without a numerical error.
#[test]
fn a_non_finite_draw_gets_no_weight_even_when_projected_finite() {
    for handling in [
        SampleHandling::Project,
        SampleHandling::ProjectAndFitProjected,
        SampleHandling::AsDrawn,
    ] {
        let mut controller = heater_controller(uniform_box(4, true), LinearRank { elites: 8 }, 40);
        let mut settings = *controller.settings();
        settings.optimizer.sample_handling = handling;
        controller.set_settings(settings).unwrap();
        let (_, x) = heater_loop(&mut controller, 30);
        assert!(controller.policy().fits > 0);
        assert!((x - 0.6).abs() < 0.1, "{handling:?}: x = {x}");
        let ws = controller.workspace();
        let mut broken = 0;
        for (m, row) in ws.samples().chunks_exact(4).enumerate() {
            if !row[0].is_finite() {
                broken += 1;
                assert_eq!(ws.weights()[m], 0.0, "{handling:?} sample {m}");
                assert!(ws.costs()[m].is_nan(), "{handling:?} sample {m}");
            }
        }
        // The last iteration's samples as drawn hold some (about 1 in 4); projected in place,
        // none is left.
        if handling == SampleHandling::ProjectAndFitProjected {
            assert_eq!(broken, 0);
        } else {
            assert!(broken > 0, "{handling:?}");
        }
    }
}

/// A weighting that writes only the weights it wants positive: the optimizer hands it zeroed
/// weights, so what an earlier iteration wrote never leaks in. Even calls weigh the best 12,
/// odd calls only the best 2 (and leave the rest alone); non-finite and negative weights count
/// 0.
struct Sparse {
    calls: AtomicUsize,
}

impl Weighting for Sparse {
    fn validate(&self, _samples: usize) -> sampo_core::Result<()> {
        Ok(())
    }
    fn weights(&self, sorted_costs: &[f64], _total_samples: usize, weights: &mut [f64]) {
        assert!(weights.iter().all(|w| *w == 0.0), "weights arrive zeroed");
        let call = self.calls.fetch_add(1, Ordering::Relaxed);
        let n = if call.is_multiple_of(2) { 12 } else { 2 };
        let n = n.min(sorted_costs.len());
        weights[..n].fill(1.0);
        if !call.is_multiple_of(2) && weights.len() >= 6 {
            // Not finite and positive: no weight.
            weights[2] = f64::NAN;
            weights[3] = -1.0;
            weights[4] = f64::INFINITY;
            weights[5] = f64::MIN_POSITIVE;
        }
    }
}

#[test]
fn a_weighting_writes_only_its_positive_weights_and_bad_ones_count_zero() {
    for iterations in [1, 2, 3, 4] {
        let mut controller = heater_controller(
            FullGaussian::new(GaussianSettings {
                horizon: 4,
                ..GaussianSettings::default()
            })
            .unwrap(),
            Sparse {
                calls: AtomicUsize::new(0),
            },
            40,
        );
        let mut settings = *controller.settings();
        settings.optimizer.iterations = iterations;
        controller.set_settings(settings).unwrap();
        let weighted = controller
            .step(&0.0, &Forecast::none())
            .outcome
            .weighted_samples;
        let positive = controller
            .workspace()
            .weights()
            .iter()
            .filter(|w| **w > 0.0)
            .count();
        let expected = if iterations % 2 == 1 { 12 } else { 3 };
        assert_eq!(positive, expected, "{iterations} iterations");
        assert_eq!(weighted, expected);
        assert!(
            controller
                .workspace()
                .weights()
                .iter()
                .all(|w| w.is_finite() && *w >= 0.0)
        );
    }
}

// ---------------------------------------------------------------------------------------------
// A fake clock for deadline tests.
// ---------------------------------------------------------------------------------------------

/// A clock that moves forward 1 ms each time it is read: deterministic, and every read of it
/// costs time (as on a slow machine).
#[derive(Debug)]
struct Ticking {
    origin: Instant,
    reads: AtomicU64,
}

impl Clock for Ticking {
    fn now(&self) -> Instant {
        let t = self.reads.fetch_add(1, Ordering::Relaxed);
        self.origin + Duration::from_millis(t)
    }
}

/// The deadline on a user's clock: read at the step's start, before and after every group of
/// batches, and at the end. 8 batches per iteration, a budget of 25 ticks: the first iteration
/// (ticks 1-16) completes, the second is cut before its fifth batch (tick 25: the slowest group
/// took 1 tick, 25 + 1 is not before the deadline), the step ends at tick 26, after its budget
/// (reported and counted). The same for 1 and 3 threads and every step.
#[test]
fn a_users_clock_drives_the_deadline_deterministically() {
    let run = |threads: usize| {
        on_threads(threads, || {
            let mut controller = heater_controller(
                FullGaussian::new(GaussianSettings {
                    horizon: 4,
                    ..GaussianSettings::default()
                })
                .unwrap(),
                SigmoidRankElites::default(),
                64,
            );
            let mut settings = *controller.settings();
            settings.optimizer.iterations = 5;
            settings.deadline = Some(Duration::from_millis(25));
            controller.set_settings(settings).unwrap();
            let clock = Arc::new(Ticking {
                origin: Instant::now(),
                reads: AtomicU64::new(0),
            });
            controller.set_clock(clock.clone());
            let mut x = 0.0;
            let mut bits = Vec::new();
            for step in 0..5u64 {
                let report = controller.step(&x, &Forecast::none());
                let o = &report.outcome;
                assert_eq!(o.status, Status::DeadlineReached, "step {step}");
                assert_eq!(
                    (o.iterations, o.evaluated_batches, o.interrupted_batches),
                    (1, 12, 4),
                    "step {step}"
                );
                assert_eq!(report.elapsed, Duration::from_millis(26));
                assert!(report.overran);
                assert_eq!(clock.reads.load(Ordering::Relaxed), 27 * (step + 1));
                bits.push(report.input[0].to_bits());
                Heater.step(&mut x, &[report.input[0]], 0, &Forecast::none());
            }
            let counts = controller.deadline_counts();
            assert_eq!((counts.stopped, counts.overruns), (5, 5));
            bits
        })
    };
    assert_eq!(run(1), run(3));
}

// ---------------------------------------------------------------------------------------------
// The compensation traits on a belt drive.
// ---------------------------------------------------------------------------------------------

/// A belt drive: speed `v <- 0.8 v + 0.2 u` and the distance it travelled, `d <- d + dt v`
/// (derived from the speed, so a correction of the speed must correct it too).
struct Belt;

const BELT_DT: f64 = 0.1;

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct BeltState {
    speed: f64,
    distance: f64,
}

impl Dynamics for Belt {
    type State = BeltState;
    fn control_dim(&self) -> usize {
        1
    }
    fn step(&self, x: &mut BeltState, u: &[f64], _k: usize, _forecast: &Forecast) {
        x.speed = 0.8 * x.speed + 0.2 * u[0];
        x.distance += BELT_DT * x.speed;
    }
}

impl CorrectableOutput for Belt {
    fn output(&self, x: &BeltState) -> f64 {
        x.speed
    }
    fn correct_output(&self, x: &mut BeltState, delta: f64) {
        x.speed += delta;
        x.distance += BELT_DT * delta;
    }
}

/// The real belt: the model's prediction `p` plus a residual affine in it (an unmodelled
/// drive offset and a gain error), `0.05 + 0.1 p`.
fn real_belt(x: &BeltState, u: f64) -> f64 {
    let p = 0.8 * x.speed + 0.2 * u;
    p + 0.05 + 0.1 * p
}

/// Residual features read from the predicted state: `[1, v]`.
struct SpeedFeatures;

impl ResidualFeatures<BeltState> for SpeedFeatures {
    fn dim(&self) -> usize {
        2
    }
    fn write(&self, predicted: &BeltState, _control: &[f64], out: &mut [f64]) {
        out[0] = 1.0;
        out[1] = predicted.speed;
    }
}

/// Features that are NaN (a user's bug): observations are skipped, nothing is corrected.
struct NanFeatures;

impl ResidualFeatures<BeltState> for NanFeatures {
    fn dim(&self) -> usize {
        1
    }
    fn write(&self, _predicted: &BeltState, _control: &[f64], out: &mut [f64]) {
        out[0] = f64::NAN;
    }
}

/// The adaptive compensation over a user's features learns the belt's residual from observed
/// one-step errors (prediction error down to a fraction), keeps the derived distance
/// consistent through `correct_output`, and skips what it cannot use.
#[test]
fn the_adaptive_compensation_learns_a_users_residual_through_the_users_traits() {
    let mut model = Compensated::new(Belt, 0)
        .unwrap()
        .with_adaptive(AdaptiveSettings::default(), SpeedFeatures)
        .unwrap();
    let mut x = BeltState::default();
    let (mut raw_error, mut corrected_error) = (0.0, 0.0);
    for t in 0..400 {
        let u = (0.3 * f64::from(t)).sin() + 0.5 * (0.11 * f64::from(t)).cos();
        let measured = real_belt(&x, u);
        let mut raw = x;
        Belt.step(&mut raw, &[u], 0, &Forecast::none());
        let mut corrected = x;
        model.step(&mut corrected, &[u], 0, &Forecast::none());
        // The distance moved with the corrected speed.
        let moved = corrected.distance - x.distance;
        assert!((moved - BELT_DT * corrected.speed).abs() < 1e-12, "t = {t}");
        if t >= 350 {
            raw_error += (measured - raw.speed).abs();
            corrected_error += (measured - corrected.speed).abs();
        }
        let status = model
            .observe(&x, &[u], &Forecast::none(), measured)
            .unwrap();
        assert_eq!(status, ObserveStatus::Updated);
        x = BeltState {
            speed: measured,
            distance: x.distance + BELT_DT * measured,
        };
    }
    assert!(
        corrected_error < 0.1 * raw_error,
        "corrected {corrected_error}, raw {raw_error}"
    );

    // NaN features: every observation is skipped and the model is left as it is.
    let mut broken = Compensated::new(Belt, 0)
        .unwrap()
        .with_adaptive(AdaptiveSettings::default(), NanFeatures)
        .unwrap();
    let x = BeltState {
        speed: 0.3,
        distance: 1.0,
    };
    for _ in 0..5 {
        let status = broken.observe(&x, &[0.5], &Forecast::none(), 1.0).unwrap();
        assert_eq!(status, ObserveStatus::NonFinite);
    }
    let (mut a, mut b) = (x, x);
    broken.step(&mut a, &[0.5], 0, &Forecast::none());
    Belt.step(&mut b, &[0.5], 0, &Forecast::none());
    assert_eq!(a, b);
    // A control of the wrong length is an error, not a panic.
    assert!(
        broken
            .observe(&x, &[0.5, 0.1], &Forecast::none(), 1.0)
            .is_err()
    );
}

/// A user policy whose mean does not have `horizon * n_u` values (here: its horizon is
/// declared by an override that disagrees with the mean) is a typed error naming the mean, at
/// construction and at every step after `policy_mut` changed it, never an index panic.
#[test]
fn a_policy_whose_mean_disagrees_with_its_horizon_is_a_typed_error() {
    struct Misshapen {
        mean: Vec<f64>,
    }
    impl Policy for Misshapen {
        fn control_dim(&self) -> usize {
            1
        }
        fn horizon(&self) -> usize {
            4
        }
        fn mean(&self) -> &[f64] {
            &self.mean
        }
        fn mean_mut(&mut self) -> &mut [f64] {
            &mut self.mean
        }
        fn sample(&self, rng: &mut SampleRng, out: &mut [f64]) {
            for (o, m) in out.iter_mut().zip(&self.mean) {
                *o = m + 0.3 * rng.standard_normal();
            }
        }
        fn fit(&mut self, _samples: &[f64], _weights: &[f64]) -> FitReport {
            FitReport::default()
        }
        fn reset(&mut self) {
            self.mean.fill(0.0);
        }
    }
    let build = |len: usize| {
        let bounds = InputBounds::uniform(1, -1.0, 1.0).unwrap();
        RecedingHorizon::new(
            Problem {
                dynamics: Heater,
                cost: Reach(0.6),
                constraint: BoxRate::new(bounds.clone()),
            },
            Misshapen {
                mean: vec![0.0; len],
            },
            SigmoidRankElites::default(),
            SafetyNet::new(bounds, vec![0.0]).unwrap(),
            ControllerSettings::default(),
        )
    };
    let misfit = |error: &sampo_core::Error| {
        matches!(
            error,
            sampo_core::Error::DimensionMismatch {
                field,
                expected: 4,
                found: 5,
            } if field.contains("policy mean")
        )
    };
    let error = build(5).err().expect("a mean of 5 values for 4 steps");
    assert!(misfit(&error), "{error:?}");
    let mut controller = build(4).unwrap();
    let u = controller.step(&0.0, &Forecast::none()).input[0];
    controller.policy_mut().mean.push(0.0);
    let report = controller.step(&0.0, &Forecast::none());
    assert_eq!(report.outcome.status, Status::InvalidInput);
    assert!(misfit(report.error.expect("the typed error")));
    assert_eq!(report.input[0].to_bits(), u.to_bits(), "the previous input");
}
