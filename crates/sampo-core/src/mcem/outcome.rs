//! How one optimization ended: its [`Status`] and the [`Outcome`] with its figures.

/// How an optimization (one control step) ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Status {
    /// The best cost reached the threshold.
    Converged,
    /// All `M_I` iterations ran.
    MaxIterations,
    /// The deadline stopped the optimization between two groups of batches (see
    /// [`StepInput::deadline`](crate::StepInput)): the policy keeps the mean of the last
    /// completed iteration, or the warm start when none completed
    /// ([`Outcome::iterations`] is 0); the interrupted iteration's samples are dropped
    /// ([`Outcome::interrupted_batches`]). A partial iteration's best sample is not used: a
    /// few samples are a noisier guess than the warm start, which the previous step optimized
    /// with a full set.
    DeadlineReached,
    /// Every sample of an iteration had a non-finite rollout or cost, the policy produced a
    /// non-finite input, or the constraint's projection wrote a non-finite value; the
    /// controller fell back to a safe input.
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
    /// Iterations completed (the policy refitted).
    pub iterations: usize,
    /// Batches of rollouts evaluated over all iterations, the dropped ones of an interrupted
    /// iteration included.
    pub evaluated_batches: usize,
    /// Batches the interrupted iteration had evaluated when the deadline stopped it
    /// ([`Status::DeadlineReached`]); 0 otherwise.
    pub interrupted_batches: usize,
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
    /// Samples with a finite cost in the last iteration.
    pub valid_samples: usize,
    /// Samples with a positive weight in the last iteration (the elites, for an elite
    /// weighting: `ceil(alpha * valid_samples)`).
    pub weighted_samples: usize,
    /// Iterations whose selection degenerated: fewer than 2 samples carried weight, so the
    /// refit jumped to one sample and collapsed the covariance (e.g. when nearly every rollout
    /// was invalid). 0 in a healthy step.
    pub degenerate_iterations: usize,
}

impl Outcome {
    /// The outcome of an optimization that has not run an iteration yet: `status`, no
    /// iterations, `NaN` costs and violation, no effective, invalid, valid or weighted samples.
    pub fn not_run(status: Status) -> Self {
        Self {
            status,
            iterations: 0,
            evaluated_batches: 0,
            interrupted_batches: 0,
            best_cost: f64::NAN,
            mean_cost: f64::NAN,
            effective_samples: 0.0,
            invalid_samples: 0,
            sample_violation: f64::NAN,
            cholesky_failures: 0,
            valid_samples: 0,
            weighted_samples: 0,
            degenerate_iterations: 0,
        }
    }
}
