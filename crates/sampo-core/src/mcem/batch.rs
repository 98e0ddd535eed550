//! The rollouts of one iteration: samples drawn, rolled through the dynamics and the cost, and
//! their constraints evaluated, batch by batch (one rayon task per batch with `parallel`).

use std::ops::Range;

use crate::constraint::{Constraint, SampleHandling};
use crate::cost::Cost;
use crate::dynamics::Dynamics;
use crate::policy::Policy;
use crate::problem::{Problem, StepInput};
use crate::rng::{SampleRng, StreamKey};
use crate::scratch::Scratch;

use super::workspace::McEmWorkspace;

/// Everything a batch of samples needs, shared read-only by all batches.
pub(super) struct BatchContext<'a, D: Dynamics, C, K, P> {
    pub(super) problem: &'a Problem<D, C, K>,
    pub(super) policy: &'a P,
    pub(super) input: &'a StepInput<'a, D::State>,
    pub(super) seed: u64,
    pub(super) iteration: u32,
    pub(super) sample_handling: SampleHandling,
}

/// The disjoint slices of the workspace one batch writes.
struct BatchSlices<'a, S> {
    first_sample: usize,
    samples: &'a mut [f64],
    projected: &'a mut [f64],
    states: &'a mut [S],
    costs: &'a mut [f64],
    constraint_values: &'a mut [f64],
    controls: &'a mut [f64],
    scratch: &'a mut Scratch,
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
        for ((j, sample), cost) in b.samples.chunks_exact_mut(d).enumerate().zip(&mut *b.costs) {
            let mut rng =
                SampleRng::from_seed_u64(StreamKey::sample_seed(base, (b.first_sample + j) as u32));
            self.policy.sample(&mut rng, sample);
            // The cost starts at 0, or at NaN for a draw with a non-finite value: that sample
            // is invalid whatever the projection makes of it (the clamp moves `inf` onto the
            // bound, and the fit may see the draw). `u * 0` is 0 for a finite `u`, NaN
            // otherwise (and `0 + -0 = 0`: a finite draw's cost starts at +0 as before).
            *cost = sample.iter().fold(0.0, |acc, &u| acc + u * 0.0);
        }
        let rolled: &[f64] = match self.sample_handling {
            // The rollouts and the constraint see projected copies; the fit sees the samples as
            // drawn (fitting the projected ones collapses the variance along an active bound
            // and holds the mean off it: measured, CEM then stalls short of a box optimum).
            SampleHandling::Project => {
                b.projected.copy_from_slice(b.samples);
                self.problem
                    .constraint
                    .project_batch(b.projected, d, previous);
                &*b.projected
            }
            SampleHandling::ProjectAndFitProjected => {
                self.problem
                    .constraint
                    .project_batch(b.samples, d, previous);
                &*b.samples
            }
            SampleHandling::AsDrawn => &*b.samples,
        };
        for state in b.states.iter_mut() {
            state.clone_from(self.input.state);
        }
        let (samples, controls) = (rolled, &mut *b.controls);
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
                .step_batch_with_scratch(b.states, controls, k, forecast, b.scratch);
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
                .zip(rolled.chunks_exact(d))
            {
                self.problem.constraint.evaluate(sample, previous, values);
            }
        }
    }
}

/// Evaluates the samples of batches `batches` (all of them, or one group of a step with a
/// deadline), batch by batch (in parallel when the range holds several batches and the
/// `parallel` feature is on). A batch sees the same samples and streams whichever range it is
/// evaluated in.
pub(super) fn evaluate_batches<D, C, K, P>(
    context: &BatchContext<'_, D, C, K, P>,
    ws: &mut McEmWorkspace<D::State>,
    shape: BatchShape,
    batches: Range<usize>,
) where
    D: Dynamics,
    C: Cost<D::State>,
    K: Constraint,
    P: Policy,
{
    let BatchShape {
        batch_size,
        m,
        d,
        n_u,
        n_c,
    } = shape;
    // The constraint buffer has at least one slot per sample so that every buffer splits into
    // the same number of batches (see `McEmWorkspace::prepare`).
    let c_stride = n_c.max(1);
    let first = (batches.start * batch_size).min(m);
    let last = (batches.end * batch_size).min(m);
    let samples = &mut ws.samples[first * d..last * d];
    let projected = &mut ws.projected[first * d..last * d];
    let states = &mut ws.states[first..last];
    let costs = &mut ws.costs[first..last];
    let constraint_values = &mut ws.constraint_values[first * c_stride..last * c_stride];
    let controls = &mut ws.controls[first * n_u..last * n_u];
    let scratch = &mut ws.scratch[batches.clone()];
    #[cfg(feature = "parallel")]
    if batches.len() > 1 {
        use rayon::prelude::*;
        samples
            .par_chunks_mut(batch_size * d)
            .zip(projected.par_chunks_mut(batch_size * d))
            .zip(states.par_chunks_mut(batch_size))
            .zip(costs.par_chunks_mut(batch_size))
            .zip(constraint_values.par_chunks_mut(batch_size * c_stride))
            .zip(controls.par_chunks_mut(batch_size * n_u))
            .zip(scratch.par_iter_mut())
            .enumerate()
            .for_each(
                |(
                    b,
                    (
                        (((((samples, projected), states), costs), constraint_values), controls),
                        scratch,
                    ),
                )| {
                    context.run(BatchSlices {
                        first_sample: first + b * batch_size,
                        samples,
                        projected,
                        states,
                        costs,
                        constraint_values,
                        controls,
                        scratch,
                        n_c,
                    });
                },
            );
        return;
    }
    let chunks = samples
        .chunks_mut(batch_size * d)
        .zip(projected.chunks_mut(batch_size * d))
        .zip(states.chunks_mut(batch_size))
        .zip(costs.chunks_mut(batch_size))
        .zip(constraint_values.chunks_mut(batch_size * c_stride))
        .zip(controls.chunks_mut(batch_size * n_u))
        .zip(scratch.iter_mut());
    for (b, ((((((samples, projected), states), costs), constraint_values), controls), scratch)) in
        chunks.enumerate()
    {
        context.run(BatchSlices {
            first_sample: first + b * batch_size,
            samples,
            projected,
            states,
            costs,
            constraint_values,
            controls,
            scratch,
            n_c,
        });
    }
}

/// The sizes that split the workspace into batches.
#[derive(Clone, Copy, Debug)]
pub(super) struct BatchShape {
    pub(super) batch_size: usize,
    /// Samples per iteration.
    pub(super) m: usize,
    pub(super) d: usize,
    pub(super) n_u: usize,
    pub(super) n_c: usize,
}
