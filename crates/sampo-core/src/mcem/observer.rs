//! Per-iteration hooks: [`Observer`] and what it is shown, [`IterationInfo`].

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
