//! How one optimization ended: its [`Status`] and the [`Outcome`] with its figures.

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

impl Outcome {
    /// The outcome of an optimization that has not run an iteration yet: `status`, no
    /// iterations, `NaN` costs and violation, no effective or invalid samples.
    pub fn not_run(status: Status) -> Self {
        Self {
            status,
            iterations: 0,
            best_cost: f64::NAN,
            mean_cost: f64::NAN,
            effective_samples: 0.0,
            invalid_samples: 0,
            sample_violation: f64::NAN,
            cholesky_failures: 0,
        }
    }
}
