//! [`McEmWorkspace`]: the optimizer's buffers, owned by the caller and reused across calls.

use crate::scratch::Scratch;
#[cfg(doc)]
use crate::{constraint::Constraint, dynamics::Dynamics};

/// Buffers of the optimizer, owned by the caller and reused across calls.
///
/// After a call, the accessors show the last iteration: its samples, the inputs its rollouts
/// saw, their constraint values, dual costs and weights, row `m` for sample `m`. One
/// exception: when the deadline cut an iteration after some of its batches
/// ([`Outcome::interrupted_batches`](crate::Outcome::interrupted_batches) `> 0`), the rows of
/// those batches (the first `interrupted_batches * batch_size`) hold the interrupted
/// iteration's draws, with their rollout costs before the dual's penalty, while the other
/// rows and all the weights are still the last completed iteration's.
#[derive(Clone, Debug, Default)]
pub struct McEmWorkspace<S> {
    pub(super) samples: Vec<f64>,
    /// The projected samples the rollouts saw ([`SampleHandling::Project`](crate::SampleHandling)).
    pub(super) projected: Vec<f64>,
    /// The projected policy mean.
    pub(super) mean: Vec<f64>,
    /// Whether the last iteration rolled out `projected` (else `samples`).
    pub(super) projected_last: bool,
    pub(super) costs: Vec<f64>,
    pub(super) constraint_values: Vec<f64>,
    pub(super) states: Vec<S>,
    pub(super) controls: Vec<f64>,
    /// Ranking keys: the cost's `sort_key` in the high 64 bits, the sample index in the low.
    pub(super) order: Vec<u128>,
    pub(super) sorted_costs: Vec<f64>,
    pub(super) sorted_weights: Vec<f64>,
    pub(super) weights: Vec<f64>,
    pub(super) valid: Vec<bool>,
    /// One model scratch per batch ([`Dynamics::step_batch_with_scratch`]).
    pub(super) scratch: Vec<Scratch>,
}

impl<S: Clone> McEmWorkspace<S> {
    /// An empty workspace (sized on the first call).
    pub fn new() -> Self {
        Self {
            samples: Vec::new(),
            projected: Vec::new(),
            mean: Vec::new(),
            projected_last: false,
            costs: Vec::new(),
            constraint_values: Vec::new(),
            states: Vec::new(),
            controls: Vec::new(),
            order: Vec::new(),
            sorted_costs: Vec::new(),
            sorted_weights: Vec::new(),
            weights: Vec::new(),
            valid: Vec::new(),
            scratch: Vec::new(),
        }
    }

    /// The samples of the last iteration as drawn (the policy is fitted to these), row-major
    /// `M_s x dim`.
    pub fn samples(&self) -> &[f64] {
        &self.samples
    }

    /// The input sequences the last iteration's rollouts saw, row-major `M_s x dim`: the
    /// projected samples with [`SampleHandling::Project`](crate::SampleHandling), otherwise the
    /// samples as drawn.
    pub fn rollout_inputs(&self) -> &[f64] {
        if self.projected_last {
            &self.projected
        } else {
            &self.samples
        }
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

    pub(super) fn prepare(
        &mut self,
        m: usize,
        d: usize,
        n_u: usize,
        n_c: usize,
        batches: usize,
        x0: &S,
    ) {
        resize(&mut self.samples, m * d);
        resize(&mut self.projected, m * d);
        resize(&mut self.mean, d);
        resize(&mut self.costs, m);
        resize(&mut self.constraint_values, m * n_c.max(1));
        resize(&mut self.controls, m * n_u);
        resize(&mut self.sorted_costs, m);
        resize(&mut self.sorted_weights, m);
        resize(&mut self.weights, m);
        if self.valid.len() != m {
            self.valid.resize(m, false);
        }
        if self.order.len() != m {
            self.order.resize(m, 0);
        }
        if self.scratch.len() != batches {
            self.scratch.resize_with(batches, Scratch::new);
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
