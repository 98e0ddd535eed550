//! The Monte-Carlo expectation-maximisation optimizer ([`McEm`], Algorithm 1 of the paper) and
//! its caller-owned [`McEmWorkspace`].
//!
//! One iteration: draw `M_s` input sequences from the policy, project each onto the constraint
//! set (with the default [`SampleHandling::Project`](crate::SampleHandling)), roll each through
//! the dynamics and the cost, add the dual penalty, sort, weight (expectation), refit the policy
//! from the weighted samples as drawn and project its mean (maximisation), and take one dual
//! ascent step. A sample whose cost (or constraint
//! value) is not finite gets weight 0; a rollout that diverges shows up there, as a non-finite
//! cost of the states it reached. Iterations stop after `M_I`, when the
//! best cost reaches the threshold, or when the deadline comes.
//!
//! # Deadline
//! With a deadline ([`StepInput::deadline`](crate::StepInput)) the batches of every iteration
//! are evaluated in groups of [`McEmSettings::batches_per_check`], and before each group (the
//! first of the first iteration included) the optimizer stops if the deadline has passed or the
//! slowest group so far would overrun it: [`Status::DeadlineReached`], with the mean of the last
//! completed iteration (the warm start if none completed). A step therefore ends at most one
//! group (plus one refit) after its deadline. The clock is the caller's
//! ([`Clock`](crate::Clock)); a group is checked as a whole after all its batches ran, so with a
//! clock advanced deterministically by the rollouts (a [`VirtualClock`](crate::VirtualClock))
//! the cut, and thus the result, is the same for any thread count. Without a deadline every
//! batch of an iteration runs in one call and the clock is never read.
//!
//! # Determinism and parallelism
//! Sample `m` of iteration `i` at control step `t` draws from its own stream
//! [`StreamKey`]`{ seed, t, i, m }`; rollouts of different samples are independent; every
//! reduction (sorting, weights, fit, dual step) runs sequentially in sample order. Results are
//! therefore bit-identical with or without the `parallel` feature and for any thread count.
//! Samples are processed in batches of [`McEmSettings::batch_size`]: one
//! [`Dynamics::step_batch_with_scratch`] and one [`Cost::add_stage_batch`] call per horizon step
//! and batch, and one rayon task per batch (with a single batch no rayon task is spawned at all).
//! The workspace keeps one [`Scratch`](crate::Scratch) per batch for the model's buffers.
//!
//! # Allocation
//! The workspace grows to the problem's size on the first call and is reused afterwards: later
//! iterations allocate nothing (checked by the `allocation` test with a counting allocator, on
//! the single-batch path), provided the state's `clone_from` reuses its buffers.
//!
//! # Files
//! `settings` ([`McEmSettings`]), `solver` ([`McEm`]: the iteration loop and its termination),
//! `batch` (the rollouts of one batch), `workspace` ([`McEmWorkspace`]), `observer`
//! ([`Observer`], [`IterationInfo`]) and `outcome` ([`Status`], [`Outcome`]); the problem the
//! optimizer solves is in [`crate::problem`].

#[cfg(doc)]
use crate::{cost::Cost, dynamics::Dynamics, rng::StreamKey};

mod batch;
mod observer;
mod outcome;
mod settings;
mod solver;
mod workspace;

pub use observer::{IterationInfo, NoObserver, Observer};
pub use outcome::{Outcome, Status};
pub use settings::McEmSettings;
pub use solver::McEm;
pub use workspace::McEmWorkspace;
