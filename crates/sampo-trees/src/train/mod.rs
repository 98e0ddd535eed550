//! Native training of gradient-boosted regression trees (L2 loss), the way LightGBM trains them.
//!
//! - [`GbdtParams`]: parameters with LightGBM's names and defaults, [`GbdtParams::paper`] for the
//!   paper's identification settings; [`GbdtParams::fit`] returns a [`TreeEnsemble`] in
//!   LightGBM's layout, so it predicts, compiles and saves like a model read from a file.
//! - [`Dataset`]: features (row- or column-major) and targets, validated at construction.
//! - [`GbdtParams::fit_with`]: a validation set for early stopping and a [`TrainCallback`] that
//!   sees every iteration's losses and may stop training.
//!
//! # The algorithm
//! Every feature is cut into at most `max_bin` quantile bins built like LightGBM's (distinct-value
//! aware, zero in a bin of its own, bounds just above the midpoint between adjacent distinct
//! values), and each row is replaced by its bin indices. Each iteration fits one tree to the
//! gradients of the squared error, growing it leaf-wise: the leaf whose best split has the largest
//! gain `G_L^2/(H_L+lambda) + G_R^2/(H_R+lambda) - G^2/(H+lambda)` is split next, within
//! `num_leaves`, `max_depth`, `min_data_in_leaf`, `min_sum_hessian_in_leaf` and
//! `min_gain_to_split`. Histograms of gradient and hessian sums are built for the smaller child of
//! a split only; the larger child's is the parent's minus the smaller's. Leaf values are
//! `-G/(H+lambda)` times `learning_rate`; the mean target (boost from average) is added to the first
//! tree's leaves, as LightGBM does. A first tree without any split is the mean target, with or
//! without boost from average (as LightGBM's), and ends training. A split's threshold is the upper
//! bound of its last left bin, so `x <= threshold` goes left for exactly the rows the binning sent
//! left.
//!
//! # Missing values
//! A feature with NaN among the rows sampled for binning gets a NaN bin, and every split on it
//! learns which side NaN goes to (missing type NaN with a default direction, as LightGBM's
//! `use_missing`). A feature without NaN in training gets missing type None: at prediction NaN is
//! then treated as 0. `use_missing = false` treats NaN as 0 everywhere. LightGBM's
//! `zero_as_missing` and categorical features are not supported by the trainer.
//!
//! # Determinism
//! Every random draw comes from ChaCha8 seeded with `seed` (one stream per purpose). Histograms
//! may be summed on several threads (rayon), one feature per task, each in row order, so the
//! fitted model is bit-identical for any thread count. Training uses rayon's current pool; run
//! it inside `rayon::ThreadPool::install` to bound the threads.
//!
//! # Agreement with LightGBM
//! Labels and gradients are rounded to single precision as LightGBM stores them, sums are formed
//! in LightGBM's order (its `kEpsilon` seeds, its most-frequent-bin reconstruction), ties are
//! broken as LightGBM breaks them, and a feature on which a leaf had no split with positive gain
//! is not tried again in that leaf's descendants (LightGBM's `is_splittable`). On the committed
//! fixtures (`tests/data/train/`) the fitted trees equal LightGBM 4.7's: held-out predictions are
//! bit-identical without missing values and within 1e-14 with them.
//!
//! # Example
//! ```
//! use sampo_trees::train::{Dataset, GbdtParams};
//!
//! // y = x0 * x1 on a grid
//! let mut rows = Vec::new();
//! let mut targets = Vec::new();
//! for i in 0..40 {
//!     for j in 0..40 {
//!         let (a, b) = (i as f64 / 40.0, j as f64 / 40.0);
//!         rows.push(vec![a, b]);
//!         targets.push(a * b);
//!     }
//! }
//! let data = Dataset::from_rows(&rows, targets)?;
//! let params = GbdtParams { n_estimators: 50, ..GbdtParams::default() };
//! let model = params.fit(&data)?;
//! assert_eq!(model.trees.len(), 50);
//! assert!((model.predict_row(&[0.5, 0.5]) - 0.25).abs() < 0.05);
//! # Ok::<(), sampo_trees::train::TrainError>(())
//! ```
//!
//! Early stopping on a validation set, with a callback that logs every iteration:
//! ```
//! use std::ops::ControlFlow;
//! use sampo_trees::train::{Dataset, GbdtParams, Progress};
//!
//! let rows: Vec<[f64; 1]> = (0..400).map(|i| [i as f64 / 40.0]).collect();
//! let train = Dataset::from_rows(&rows, rows.iter().map(|r| r[0].sin()).collect())?;
//! let valid_rows: Vec<[f64; 1]> = (0..100).map(|i| [i as f64 / 10.0 + 0.05]).collect();
//! let valid = Dataset::from_rows(&valid_rows, valid_rows.iter().map(|r| r[0].sin()).collect())?;
//! let params = GbdtParams {
//!     n_estimators: 300,
//!     early_stopping_rounds: Some(10),
//!     ..GbdtParams::default()
//! };
//! let mut valid_losses = Vec::new();
//! let mut log = |p: &Progress| {
//!     valid_losses.push(p.valid_loss.expect("a validation set was given"));
//!     ControlFlow::Continue(())
//! };
//! let outcome = params.fit_with(&train, Some(&valid), &mut log)?;
//! // The model keeps the trees up to the lowest validation loss.
//! let best = outcome.best_iteration.expect("early stopping is on");
//! assert_eq!(outcome.model.trees.len(), best);
//! assert!(valid_losses.iter().all(|&l| l >= valid_losses[best - 1]));
//! # Ok::<(), sampo_trees::train::TrainError>(())
//! ```

mod binning;
mod boosting;
mod callback;
mod dataset;
mod error;
mod grower;
mod histogram;
mod params;
mod split;

pub use callback::{FitOutcome, Progress, StopReason, TrainCallback};
pub use dataset::{Dataset, MAX_FEATURE, MAX_TARGET};
pub use error::{Result, TrainError};
pub use params::{GbdtParams, MAX_LEAVES};

use crate::model::TreeEnsemble;

impl GbdtParams {
    /// Validate the parameters and fit a model to `train`.
    ///
    /// Errors: an invalid parameter, or `early_stopping_rounds` set (it needs a validation set:
    /// use [`fit_with`](Self::fit_with)).
    pub fn fit(&self, train: &Dataset) -> Result<TreeEnsemble> {
        Ok(self.fit_with(train, None, &mut ())?.model)
    }

    /// Validate the parameters and fit a model to `train`, evaluating `valid` (if given) after
    /// every iteration for the progress report and early stopping, and calling `callback`.
    pub fn fit_with(
        &self,
        train: &Dataset,
        valid: Option<&Dataset>,
        callback: &mut dyn TrainCallback,
    ) -> Result<FitOutcome> {
        boosting::fit(self, train, valid, callback)
    }
}
