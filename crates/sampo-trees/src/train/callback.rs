//! Progress reporting during training and the outcome of a fit.

use std::ops::ControlFlow;

use crate::model::TreeEnsemble;

/// What a [`TrainCallback`] sees after each boosting iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Number of trees trained so far (1 after the first iteration).
    pub iteration: usize,
    /// Mean squared error on the training set.
    pub train_loss: f64,
    /// Mean squared error on the validation set, if one was given.
    pub valid_loss: Option<f64>,
    /// Leaves of the tree just trained.
    pub num_leaves: usize,
}

/// Called after every boosting iteration; returning `ControlFlow::Break(())` stops training and
/// keeps the trees trained so far.
///
/// Closures `FnMut(&Progress) -> ControlFlow<()>` implement it, and so does `()` (never stops).
pub trait TrainCallback {
    /// Observe one iteration; `Break` stops training.
    fn on_iteration(&mut self, progress: &Progress) -> ControlFlow<()>;
}

impl<F: FnMut(&Progress) -> ControlFlow<()>> TrainCallback for F {
    fn on_iteration(&mut self, progress: &Progress) -> ControlFlow<()> {
        self(progress)
    }
}

impl TrainCallback for () {
    fn on_iteration(&mut self, _: &Progress) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

/// Why training ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum StopReason {
    /// All `n_estimators` iterations ran.
    Completed,
    /// The validation loss did not improve for `early_stopping_rounds` iterations.
    EarlyStopped,
    /// A tree found no split with positive gain (LightGBM stops there too).
    NoSplits,
    /// The callback returned `Break`.
    Callback,
}

/// A fitted model with the record of how it was trained.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOutcome {
    /// The model (truncated to the best iteration when early stopping is on).
    pub model: TreeEnsemble,
    /// Why training ended.
    pub stop_reason: StopReason,
    /// With early stopping: the number of trees with the lowest validation loss (the model's
    /// length).
    pub best_iteration: Option<usize>,
    /// One entry per iteration run, including any dropped by early stopping.
    pub history: Vec<Progress>,
}
