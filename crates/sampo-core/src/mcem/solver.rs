//! [`McEm`]: the iteration loop of Algorithm 1 (expectation, maximisation, dual step) and its
//! termination.

use std::time::Duration;

use crate::constraint::{Constraint, SampleHandling};
use crate::cost::Cost;
use crate::dual::Dual;
use crate::dynamics::Dynamics;
use crate::error::{Error, Result};
use crate::policy::Policy;
use crate::problem::{Problem, StepInput};
use crate::weighting::Weighting;

use super::batch::{BatchContext, BatchShape, evaluate_batches};
use super::observer::{IterationInfo, Observer};
use super::outcome::{Outcome, Status};
use super::settings::McEmSettings;
use super::workspace::McEmWorkspace;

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

    /// Replaces the settings, validated as [`McEm::new`] validates them (the weighting's rules
    /// for `settings.samples` too); on an error nothing changes.
    pub fn set_settings(&mut self, settings: McEmSettings) -> Result<()> {
        settings.validate()?;
        self.weighting.validate(settings.samples)?;
        self.settings = settings;
        Ok(())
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
    /// from the dynamics', its mean or `dim` is not `horizon * n_u` values, `dual` has another
    /// number of components than the constraint, or the previous input has the wrong length);
    /// running out of iterations or time, or numerical trouble, is a [`Status`] in the
    /// [`Outcome`], not an error.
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
        check(
            "policy control_dim (of a Gaussian policy: the length of initial_mean)",
            problem.dynamics.control_dim(),
            n_u,
        )?;
        check("dual multipliers", n_c, dual.multipliers().len())?;
        let sequence = policy.horizon().saturating_mul(n_u);
        check(
            "policy mean length (horizon * n_u)",
            sequence,
            policy.mean().len(),
        )?;
        check("policy dim (horizon * n_u)", sequence, d)?;
        if let Some(previous) = input.previous_input {
            check("previous_input", n_u, previous.len())?;
        }
        let batches = m.div_ceil(self.settings.batch_size);
        workspace.prepare(m, d, n_u, n_c, batches, input.state);

        let mut outcome = Outcome::not_run(Status::MaxIterations);
        let handling = self.settings.sample_handling;
        let context_projects = handling != SampleHandling::AsDrawn;
        // `rollout_inputs` differ from the samples only when projected copies were rolled out.
        workspace.projected_last = handling == SampleHandling::Project;
        let shape = BatchShape {
            batch_size: self.settings.batch_size,
            m,
            d,
            n_u,
            n_c,
        };
        // With a deadline: the slowest group of batches so far in this step (the prediction
        // of the next group's time), and the groups' size.
        let mut slowest_group = Duration::ZERO;
        let group = self.settings.batches_per_check.max(1);
        'iterations: for iteration in 0..self.settings.iterations {
            let context = BatchContext {
                problem,
                policy: &*policy,
                input,
                seed: self.settings.seed,
                iteration: iteration.min(u32::MAX as usize) as u32,
                sample_handling: handling,
            };
            match input.deadline {
                // The hot path: every batch in one call, no clock read.
                None => evaluate_batches(&context, workspace, shape, 0..batches),
                Some(deadline) => {
                    let mut next = 0;
                    while next < batches {
                        let started = input.clock.now();
                        let fits = started
                            .checked_add(slowest_group)
                            .is_some_and(|end| end < deadline);
                        if !fits {
                            // The policy keeps the mean of the last completed iteration (the
                            // warm start if none completed); this iteration's partial samples
                            // are dropped.
                            outcome.status = Status::DeadlineReached;
                            outcome.interrupted_batches = next;
                            break 'iterations;
                        }
                        let end = (next + group).min(batches);
                        evaluate_batches(&context, workspace, shape, next..end);
                        outcome.evaluated_batches += end - next;
                        slowest_group =
                            slowest_group.max(input.clock.now().saturating_duration_since(started));
                        next = end;
                    }
                }
            }
            if input.deadline.is_none() {
                outcome.evaluated_batches += batches;
            }

            // Expectation: dual costs, validity, ranking, weights.
            let ws = &mut *workspace;
            let mut valid_count = 0;
            let mut violation_sum = 0.0;
            // The constraint buffer has a stride of at least 1 (see `McEmWorkspace::prepare`).
            let rows = ws.constraint_values.chunks_exact(n_c.max(1));
            let (costs, valid) = (&mut ws.costs[..m], &mut ws.valid[..m]);
            for (s, ((cost, flag), row)) in costs.iter_mut().zip(valid).zip(rows).enumerate() {
                let (penalty, violation) = dual.penalty_and_violation(&row[..n_c]);
                let total = *cost + penalty;
                let ok = total.is_finite() && violation.is_finite();
                *cost = if ok { total } else { f64::NAN };
                *flag = ok;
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
                outcome.valid_samples = 0;
                outcome.weighted_samples = 0;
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
            // Zeroed, so a weighting need only write its positive weights (and nothing an
            // earlier iteration wrote can leak in).
            ws.sorted_weights[..valid_count].fill(0.0);
            self.weighting.weights(
                &ws.sorted_costs[..valid_count],
                m,
                &mut ws.sorted_weights[..valid_count],
            );
            let weights = &mut ws.weights[..];
            weights.fill(0.0);
            let mut weighted = 0;
            for (&w, &key) in ws.sorted_weights[..valid_count].iter().zip(order.iter()) {
                // Finite and positive (NaN fails both comparisons).
                let ok = w > 0.0 && w < f64::INFINITY;
                weights[key as u32 as usize] = if ok { w } else { 0.0 };
                weighted += usize::from(ok);
            }
            outcome.valid_samples = valid_count;
            outcome.weighted_samples = weighted;
            // A refit from a single sample jumps to it and collapses the covariance.
            outcome.degenerate_iterations += usize::from(weighted < 2);
            outcome.best_cost = ws.sorted_costs[0];
            // The tail is not sorted, so the mean is a plain (deterministic) sum.
            outcome.mean_cost =
                ws.sorted_costs[..valid_count].iter().sum::<f64>() / valid_count as f64;
            outcome.sample_violation = violation_sum / valid_count as f64;

            // Maximisation: refit the policy; then one dual ascent step.
            let fit = policy.fit(&ws.samples, &ws.weights);
            outcome.effective_samples = fit.effective_samples;
            outcome.cholesky_failures += fit.cholesky_failures;
            if context_projects {
                // The fit saw the samples as drawn; its mean goes back into the feasible set (a
                // non-finite projection leaves the mean as fitted).
                ws.mean.copy_from_slice(policy.mean());
                problem
                    .constraint
                    .project(&mut ws.mean, input.previous_input);
                if ws.mean.iter().all(|v| v.is_finite()) {
                    policy.set_mean(&ws.mean);
                }
            }
            dual.update(iteration, &ws.constraint_values, &ws.valid);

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
