//! The Monte-Carlo expectation-maximisation optimizer ([`McEm`], Algorithm 1 of the paper) and
//! its caller-owned [`McEmWorkspace`].
//!
//! One iteration: draw `M_s` input sequences from the policy, roll each through the dynamics and
//! the cost, add the dual penalty, sort, weight (expectation), refit the policy from the weighted
//! samples (maximisation) and take one dual ascent step. A sample whose cost (or constraint
//! value) is not finite gets weight 0; a rollout that diverges shows up there, as a non-finite
//! cost of the states it reached. Iterations stop after `M_I`, when the
//! best cost reaches the threshold, or before one that would overrun the deadline.
//!
//! # Determinism and parallelism
//! Sample `m` of iteration `i` at control step `t` draws from its own stream
//! [`StreamKey`]`{ seed, t, i, m }`; rollouts of different samples are independent; every
//! reduction (sorting, weights, fit, dual step) runs sequentially in sample order. Results are
//! therefore bit-identical with or without the `parallel` feature and for any thread count.
//! Samples are processed in batches of [`McEmSettings::batch_size`]: one
//! [`Dynamics::step_batch`] and one [`Cost::add_stage_batch`] call per horizon step and batch,
//! and one rayon task per batch (with a single batch no rayon task is spawned at all).
//!
//! # Allocation
//! The workspace grows to the problem's size on the first call and is reused afterwards: later
//! iterations allocate nothing (checked by the `allocation` test with a counting allocator, on
//! the single-batch path), provided the state's `clone_from` reuses its buffers.

use std::time::{Duration, Instant};

use crate::constraint::Constraint;
use crate::cost::Cost;
use crate::dual::Dual;
use crate::dynamics::{Dynamics, Forecast};
use crate::error::{Error, Result};
use crate::policy::Policy;
use crate::rng::{SampleRng, StreamKey};
use crate::weighting::Weighting;

/// Settings of the optimizer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct McEmSettings {
    /// Samples per iteration `M_s >= 2`; default 50 (paper).
    pub samples: usize,
    /// Maximum iterations per control step `M_I >= 1`; default 5 (paper).
    pub iterations: usize,
    /// Stop early once the best (dual) cost is `<=` this; default `-inf` (never).
    pub cost_threshold: f64,
    /// Seed of all random streams; default 0.
    pub seed: u64,
    /// Samples per [`Dynamics::step_batch`] call and per parallel task (`>= 1`); default 64.
    /// Results do not depend on it.
    pub batch_size: usize,
    /// Project every sample with [`Constraint::project`] before its rollout; default `false`
    /// (the paper leaves the samples as drawn and lets the dual penalise violations).
    pub project_samples: bool,
}

impl Default for McEmSettings {
    /// `samples = 50`, `iterations = 5`, `cost_threshold = -inf`, `seed = 0`, `batch_size = 64`,
    /// `project_samples = false`.
    fn default() -> Self {
        Self {
            samples: 50,
            iterations: 5,
            cost_threshold: f64::NEG_INFINITY,
            seed: 0,
            batch_size: 64,
            project_samples: false,
        }
    }
}

impl McEmSettings {
    /// Checks every field; one error per violated field.
    pub fn validate(&self) -> Result<()> {
        if self.samples < 2 {
            return Err(Error::TooFewSamples {
                samples: self.samples,
            });
        }
        if self.samples > u32::MAX as usize {
            return Err(Error::TooManySamples {
                samples: self.samples,
            });
        }
        if self.iterations == 0 {
            return Err(Error::ZeroIterations);
        }
        if self.cost_threshold.is_nan() {
            return Err(Error::NanCostThreshold);
        }
        if self.batch_size == 0 {
            return Err(Error::ZeroBatchSize);
        }
        Ok(())
    }
}

/// How an optimization (one control step) ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Status {
    /// The best cost reached the threshold.
    Converged,
    /// All `M_I` iterations ran.
    MaxIterations,
    /// Stopped before an iteration that would have overrun the deadline.
    DeadlineReached,
    /// Every sample of an iteration had a non-finite rollout or cost, or the policy produced a
    /// non-finite input; the controller fell back to a safe input.
    NumericalError,
    /// The step's inputs do not fit the controller (a forecast too short or of the wrong width,
    /// or pieces changed through `problem_mut`/`policy_mut` so that their dimensions no longer
    /// agree): nothing was optimized, the controller applied its safe fallback input, and the
    /// step report names the error.
    InvalidInput,
}

/// The borrowed pieces of one optimization problem.
#[derive(Clone, Copy, Debug)]
pub struct Problem<D, C, K> {
    /// The model.
    pub dynamics: D,
    /// The cost.
    pub cost: C,
    /// The constraint.
    pub constraint: K,
}

impl<D, C, K> Problem<D, C, K>
where
    D: Dynamics,
    C: Cost<D::State>,
    K: Constraint,
{
    /// Checks that the pieces agree with the model's `n_u = control_dim()` and with `horizon`:
    /// the model has at least one input, and the cost's and the constraint's declared
    /// [`control_dim`](Cost::control_dim) and the cost's declared [`horizon`](Cost::horizon)
    /// match. Each mismatch is an [`Error::DimensionMismatch`] naming the field.
    pub fn validate(&self, horizon: usize) -> Result<()> {
        if horizon == 0 {
            return Err(Error::ZeroHorizon);
        }
        let n_u = self.dynamics.control_dim();
        if n_u == 0 {
            return Err(Error::ZeroControlDim);
        }
        let declared = [
            ("cost control_dim", self.cost.control_dim(), n_u),
            ("cost horizon", self.cost.horizon(), horizon),
            ("constraint control_dim", self.constraint.control_dim(), n_u),
        ];
        for (field, found, expected) in declared {
            if let Some(found) = found
                && found != expected
            {
                return Err(Error::DimensionMismatch {
                    field,
                    expected,
                    found,
                });
            }
        }
        Ok(())
    }

    /// Checks a forecast for a horizon of `horizon` steps: its width must be the model's
    /// declared [`exogenous_dim`](Dynamics::exogenous_dim), and a forecast with exogenous inputs
    /// must have at least `horizon` rows ([`Forecast::row`] is empty past its end). A forecast
    /// without exogenous inputs ([`Forecast::none`]) is accepted unless the model declares some.
    pub fn check_forecast(&self, forecast: &Forecast, horizon: usize) -> Result<()> {
        if let Some(n_exo) = self.dynamics.exogenous_dim()
            && forecast.n_exo() != n_exo
        {
            return Err(Error::DimensionMismatch {
                field: "forecast n_exo",
                expected: n_exo,
                found: forecast.n_exo(),
            });
        }
        if forecast.n_exo() > 0 && forecast.horizon() < horizon {
            return Err(Error::DimensionMismatch {
                field: "forecast horizon",
                expected: horizon,
                found: forecast.horizon(),
            });
        }
        Ok(())
    }
}

/// Per-control-step inputs of [`McEm::optimize`].
#[derive(Clone, Copy, Debug)]
pub struct StepInput<'a, S> {
    /// The current state `x(k)`.
    pub state: &'a S,
    /// Exogenous inputs over the horizon.
    pub forecast: &'a Forecast,
    /// The input applied at the previous control step (for rate limits).
    pub previous_input: Option<&'a [f64]>,
    /// The control step (selects the random streams).
    pub control_step: u64,
    /// Absolute deadline: no iteration starts that would end after it (estimated from the
    /// longest iteration so far). The first iteration always runs.
    pub deadline: Option<Instant>,
}

/// What one iteration reports to an [`Observer`].
#[derive(Clone, Copy, Debug)]
pub struct IterationInfo<'a> {
    /// Control step.
    pub control_step: u64,
    /// Iteration within the control step (0-based).
    pub iteration: usize,
    /// Lowest dual cost among the samples.
    pub best_cost: f64,
    /// Mean dual cost of the valid samples.
    pub mean_cost: f64,
    /// Effective sample size of the weights.
    pub effective_samples: f64,
    /// Samples with a finite cost.
    pub valid_samples: usize,
    /// Mean over valid samples of `sum_j max(C_j(u_m), 0)`.
    pub sample_violation: f64,
    /// The policy mean after the update.
    pub mean: &'a [f64],
    /// The multipliers after the update.
    pub multipliers: &'a [f64],
}

/// A hook called after every iteration (for logging and plots). The default does nothing.
pub trait Observer {
    /// Called after each iteration.
    fn on_iteration(&mut self, info: &IterationInfo<'_>) {
        let _ = info;
    }
}

/// The observer that does nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoObserver;

impl Observer for NoObserver {}

impl<F: FnMut(&IterationInfo<'_>)> Observer for F {
    fn on_iteration(&mut self, info: &IterationInfo<'_>) {
        self(info);
    }
}

/// The result of one optimization.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    /// How it ended.
    pub status: Status,
    /// Iterations run.
    pub iterations: usize,
    /// Lowest dual cost of the last iteration (`NaN` if no sample was valid).
    pub best_cost: f64,
    /// Mean dual cost of the valid samples of the last iteration.
    pub mean_cost: f64,
    /// Effective sample size of the last iteration's weights.
    pub effective_samples: f64,
    /// Samples with a non-finite cost over all iterations.
    pub invalid_samples: usize,
    /// Mean total violation of the last iteration's valid samples.
    pub sample_violation: f64,
    /// Failed Cholesky attempts during the fits.
    pub cholesky_failures: u32,
}

/// Buffers of the optimizer, owned by the caller and reused across calls.
#[derive(Clone, Debug, Default)]
pub struct McEmWorkspace<S> {
    samples: Vec<f64>,
    costs: Vec<f64>,
    constraint_values: Vec<f64>,
    states: Vec<S>,
    controls: Vec<f64>,
    /// Ranking keys: the cost's [`sort_key`] in the high 64 bits, the sample index in the low.
    order: Vec<u128>,
    sorted_costs: Vec<f64>,
    sorted_weights: Vec<f64>,
    weights: Vec<f64>,
    violating: Vec<bool>,
}

impl<S: Clone> McEmWorkspace<S> {
    /// An empty workspace (sized on the first call).
    pub fn new() -> Self {
        Self {
            samples: Vec::new(),
            costs: Vec::new(),
            constraint_values: Vec::new(),
            states: Vec::new(),
            controls: Vec::new(),
            order: Vec::new(),
            sorted_costs: Vec::new(),
            sorted_weights: Vec::new(),
            weights: Vec::new(),
            violating: Vec::new(),
        }
    }

    /// The samples of the last iteration, row-major `M_s x dim`.
    pub fn samples(&self) -> &[f64] {
        &self.samples
    }

    /// The constraint values `C(u_m)` of the last iteration's samples, row-major `M_s x n_c`
    /// (`n_c` = the constraint's [`components`](Constraint::components)); `None` when the
    /// workspace holds fewer than `M_s x n_c` values (a wrong `n_c`).
    pub fn constraint_values(&self, n_c: usize) -> Option<&[f64]> {
        self.constraint_values
            .get(..self.costs.len().checked_mul(n_c)?)
    }

    /// The dual costs of the last iteration's samples (`NaN`/`inf` = invalid).
    pub fn costs(&self) -> &[f64] {
        &self.costs
    }

    /// The weights of the last iteration's samples.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    fn prepare(&mut self, m: usize, d: usize, n_u: usize, n_c: usize, x0: &S) {
        resize(&mut self.samples, m * d);
        resize(&mut self.costs, m);
        resize(&mut self.constraint_values, m * n_c.max(1));
        resize(&mut self.controls, m * n_u);
        resize(&mut self.sorted_costs, m);
        resize(&mut self.sorted_weights, m);
        resize(&mut self.weights, m);
        if self.violating.len() != m {
            self.violating.resize(m, false);
        }
        if self.order.len() != m {
            self.order.resize(m, 0);
        }
        if self.states.len() != m {
            self.states.resize(m, x0.clone());
        }
    }
}

fn resize(v: &mut Vec<f64>, n: usize) {
    if v.len() != n {
        v.resize(n, 0.0);
    }
}

/// Everything a batch of samples needs, shared read-only by all batches.
struct BatchContext<'a, D: Dynamics, C, K, P> {
    problem: &'a Problem<D, C, K>,
    policy: &'a P,
    input: &'a StepInput<'a, D::State>,
    seed: u64,
    iteration: u32,
    project: bool,
}

/// The disjoint slices of the workspace one batch writes.
struct BatchSlices<'a, S> {
    first_sample: usize,
    samples: &'a mut [f64],
    states: &'a mut [S],
    costs: &'a mut [f64],
    constraint_values: &'a mut [f64],
    controls: &'a mut [f64],
    n_c: usize,
}

impl<D, C, K, P> BatchContext<'_, D, C, K, P>
where
    D: Dynamics,
    C: Cost<D::State>,
    K: Constraint,
    P: Policy,
{
    /// Draws, rolls out and evaluates one batch of samples.
    fn run(&self, b: BatchSlices<'_, D::State>) {
        let d = self.policy.dim();
        let n_u = self.policy.control_dim();
        let n_c = b.n_c;
        let horizon = self.policy.horizon();
        let forecast = self.input.forecast;
        let previous = self.input.previous_input;
        let base = StreamKey {
            seed: self.seed,
            control_step: self.input.control_step,
            iteration: self.iteration,
            sample: 0,
        }
        .iteration_base();
        for (j, sample) in b.samples.chunks_exact_mut(d).enumerate() {
            let mut rng =
                SampleRng::from_seed_u64(StreamKey::sample_seed(base, (b.first_sample + j) as u32));
            self.policy.sample(&mut rng, sample);
            if self.project {
                self.problem.constraint.project(sample, previous);
            }
        }
        for state in b.states.iter_mut() {
            state.clone_from(self.input.state);
        }
        b.costs.fill(0.0);
        let (samples, controls) = (&*b.samples, &mut *b.controls);
        for k in 0..horizon {
            // Gather the inputs of step k (n_u is tiny and this is the hot path).
            if n_u == 1 {
                // One input per step: element k of each sample row (`k < horizon == d`).
                for (c, row) in controls.iter_mut().zip(samples.chunks_exact(d)) {
                    if let Some(&u) = row.get(k) {
                        *c = u;
                    }
                }
            } else {
                for (c, row) in controls.chunks_exact_mut(n_u).zip(samples.chunks_exact(d)) {
                    for (c, &u) in c.iter_mut().zip(&row[k * n_u..(k + 1) * n_u]) {
                        *c = u;
                    }
                }
            }
            self.problem
                .dynamics
                .step_batch(b.states, controls, k, forecast);
            for (cost, state) in b.costs.iter_mut().zip(b.states.iter()) {
                if !self.problem.dynamics.state_is_finite(state) {
                    // NaN stays NaN through the stage costs: the sample gets no weight.
                    *cost = f64::NAN;
                }
            }
            self.problem
                .cost
                .add_stage_batch(b.states, controls, k, forecast, b.costs);
        }
        for (cost, state) in b.costs.iter_mut().zip(b.states.iter()) {
            *cost += self.problem.cost.terminal(state, forecast);
        }
        if n_c > 0 {
            for (values, sample) in b
                .constraint_values
                .chunks_exact_mut(n_c)
                .zip(b.samples.chunks_exact(d))
            {
                self.problem.constraint.evaluate(sample, previous, values);
            }
        }
    }
}

/// The MC-EM optimizer: settings and weighting (validated on construction).
#[derive(Clone, Debug)]
pub struct McEm<W> {
    settings: McEmSettings,
    weighting: W,
}

impl<W: Weighting> McEm<W> {
    /// Validates the settings and the weighting for `settings.samples`.
    pub fn new(settings: McEmSettings, weighting: W) -> Result<Self> {
        settings.validate()?;
        weighting.validate(settings.samples)?;
        Ok(Self {
            settings,
            weighting,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &McEmSettings {
        &self.settings
    }

    /// The weighting.
    pub fn weighting(&self) -> &W {
        &self.weighting
    }

    /// Runs up to `M_I` iterations from the policy's current distribution, updating `policy` and
    /// `dual` in place.
    ///
    /// Fails with [`Error::DimensionMismatch`] when the pieces disagree (see
    /// [`Problem::validate`] and [`Problem::check_forecast`]; the policy's `control_dim` differs
    /// from the dynamics', `dual` has another number of components than the constraint, or the
    /// previous input has the wrong length); running out of iterations or
    /// time, or numerical trouble, is a [`Status`] in the [`Outcome`], not an error.
    pub fn optimize<D, C, K, P>(
        &self,
        problem: &Problem<D, C, K>,
        policy: &mut P,
        dual: &mut Dual,
        workspace: &mut McEmWorkspace<D::State>,
        input: &StepInput<'_, D::State>,
        observer: &mut dyn Observer,
    ) -> Result<Outcome>
    where
        D: Dynamics,
        C: Cost<D::State>,
        K: Constraint,
        P: Policy,
    {
        let m = self.settings.samples;
        let d = policy.dim();
        let n_u = policy.control_dim();
        let n_c = problem.constraint.components(policy.horizon());
        let check = Error::check_dimension;
        problem.validate(policy.horizon())?;
        problem.check_forecast(input.forecast, policy.horizon())?;
        check("policy control_dim", problem.dynamics.control_dim(), n_u)?;
        check("dual multipliers", n_c, dual.multipliers().len())?;
        if let Some(previous) = input.previous_input {
            check("previous_input", n_u, previous.len())?;
        }
        workspace.prepare(m, d, n_u, n_c, input.state);

        let mut outcome = Outcome {
            status: Status::MaxIterations,
            iterations: 0,
            best_cost: f64::NAN,
            mean_cost: f64::NAN,
            effective_samples: 0.0,
            invalid_samples: 0,
            sample_violation: f64::NAN,
            cholesky_failures: 0,
        };
        let mut longest = Duration::ZERO;
        for iteration in 0..self.settings.iterations {
            let started = Instant::now();
            if let Some(deadline) = input.deadline
                && iteration > 0
                && started + longest > deadline
            {
                outcome.status = Status::DeadlineReached;
                break;
            }
            let context = BatchContext {
                problem,
                policy: &*policy,
                input,
                seed: self.settings.seed,
                iteration: iteration.min(u32::MAX as usize) as u32,
                project: self.settings.project_samples,
            };
            evaluate_all(&context, workspace, self.settings.batch_size, d, n_u, n_c);

            // Expectation: dual costs, validity, ranking, weights.
            let ws = &mut *workspace;
            let mut valid_count = 0;
            let mut violation_sum = 0.0;
            // The constraint buffer has a stride of at least 1 (see `McEmWorkspace::prepare`).
            let rows = ws.constraint_values.chunks_exact(n_c.max(1));
            let (costs, violating) = (&mut ws.costs[..m], &mut ws.violating[..m]);
            for (s, ((cost, flag), row)) in costs.iter_mut().zip(violating).zip(rows).enumerate() {
                let (penalty, violation) = dual.penalty_and_violation(&row[..n_c]);
                let total = *cost + penalty;
                let ok = total.is_finite() && violation.is_finite();
                *cost = if ok { total } else { f64::NAN };
                // Only violating valid samples move the multipliers: skip the others' rows.
                *flag = ok && violation > 0.0;
                if ok {
                    ws.order[valid_count] = (u128::from(sort_key(total)) << 64) | s as u128;
                    valid_count += 1;
                    violation_sum += violation;
                }
            }
            outcome.iterations = iteration + 1;
            outcome.invalid_samples += m - valid_count;
            if valid_count == 0 {
                outcome.status = Status::NumericalError;
                outcome.best_cost = f64::NAN;
                outcome.mean_cost = f64::NAN;
                outcome.effective_samples = 0.0;
                outcome.sample_violation = f64::NAN;
                break;
            }
            let costs = &ws.costs;
            // Ties are broken by the sample index: the ranking is a total order.
            let order = &mut ws.order[..valid_count];
            let ranked = self
                .weighting
                .sorted_prefix(valid_count, m)
                .clamp(1, valid_count);
            if ranked < valid_count {
                // Partial sort: the best `ranked` in order, the rest after them.
                order.select_nth_unstable(ranked - 1);
                order[..ranked - 1].sort_unstable();
            } else {
                order.sort_unstable();
            }
            for (sorted, &key) in ws.sorted_costs.iter_mut().zip(order.iter()) {
                *sorted = costs[key as u32 as usize];
            }
            self.weighting.weights(
                &ws.sorted_costs[..valid_count],
                m,
                &mut ws.sorted_weights[..valid_count],
            );
            let weights = &mut ws.weights[..];
            weights.fill(0.0);
            for (&w, &key) in ws.sorted_weights[..valid_count].iter().zip(order.iter()) {
                // Finite and positive (NaN fails both comparisons).
                weights[key as u32 as usize] = if w > 0.0 && w < f64::INFINITY { w } else { 0.0 };
            }
            outcome.best_cost = ws.sorted_costs[0];
            // The tail is not sorted, so the mean is a plain (deterministic) sum.
            outcome.mean_cost =
                ws.sorted_costs[..valid_count].iter().sum::<f64>() / valid_count as f64;
            outcome.sample_violation = violation_sum / valid_count as f64;

            // Maximisation: refit the policy; then one dual ascent step.
            let fit = policy.fit(&ws.samples, &ws.weights);
            outcome.effective_samples = fit.effective_samples;
            outcome.cholesky_failures += fit.cholesky_failures;
            dual.update(iteration, &ws.constraint_values, &ws.violating);

            observer.on_iteration(&IterationInfo {
                control_step: input.control_step,
                iteration,
                best_cost: outcome.best_cost,
                mean_cost: outcome.mean_cost,
                effective_samples: outcome.effective_samples,
                valid_samples: valid_count,
                sample_violation: outcome.sample_violation,
                mean: policy.mean(),
                multipliers: dual.multipliers(),
            });
            longest = longest.max(started.elapsed());
            if outcome.best_cost <= self.settings.cost_threshold {
                outcome.status = Status::Converged;
                break;
            }
        }
        Ok(outcome)
    }
}

/// An unsigned key with the order of `f64::total_cmp`, so that sorting `key << 64 | index`
/// ranks costs without an indirect comparison.
fn sort_key(cost: f64) -> u64 {
    let bits = cost.to_bits();
    if bits >> 63 == 1 {
        !bits
    } else {
        bits | (1 << 63)
    }
}

/// Evaluates all samples, batch by batch (in parallel when there are several batches and the
/// `parallel` feature is on).
fn evaluate_all<D, C, K, P>(
    context: &BatchContext<'_, D, C, K, P>,
    ws: &mut McEmWorkspace<D::State>,
    batch_size: usize,
    d: usize,
    n_u: usize,
    n_c: usize,
) where
    D: Dynamics,
    C: Cost<D::State>,
    K: Constraint,
    P: Policy,
{
    // The constraint buffer has at least one slot per sample so that every buffer splits into
    // the same number of batches (see `McEmWorkspace::prepare`).
    let c_stride = n_c.max(1);
    #[cfg(feature = "parallel")]
    if ws.costs.len() > batch_size {
        use rayon::prelude::*;
        ws.samples
            .par_chunks_mut(batch_size * d)
            .zip(ws.states.par_chunks_mut(batch_size))
            .zip(ws.costs.par_chunks_mut(batch_size))
            .zip(ws.constraint_values.par_chunks_mut(batch_size * c_stride))
            .zip(ws.controls.par_chunks_mut(batch_size * n_u))
            .enumerate()
            .for_each(
                |(b, ((((samples, states), costs), constraint_values), controls))| {
                    context.run(BatchSlices {
                        first_sample: b * batch_size,
                        samples,
                        states,
                        costs,
                        constraint_values,
                        controls,
                        n_c,
                    });
                },
            );
        return;
    }
    let chunks = ws
        .samples
        .chunks_mut(batch_size * d)
        .zip(ws.states.chunks_mut(batch_size))
        .zip(ws.costs.chunks_mut(batch_size))
        .zip(ws.constraint_values.chunks_mut(batch_size * c_stride))
        .zip(ws.controls.chunks_mut(batch_size * n_u));
    for (b, ((((samples, states), costs), constraint_values), controls)) in chunks.enumerate() {
        context.run(BatchSlices {
            first_sample: b * batch_size,
            samples,
            states,
            costs,
            constraint_values,
            controls,
            n_c,
        });
    }
}
