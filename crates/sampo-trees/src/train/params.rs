//! Training parameters: [`GbdtParams`] with LightGBM's defaults and the paper's preset.

use super::error::{Result, TrainError};
use sampo_core::{InvalidSetting, SettingValue};

/// Most leaves a tree may have ([`GbdtParams::num_leaves`]; LightGBM's bound).
pub const MAX_LEAVES: usize = 131_072;

/// Parameters of gradient-boosted regression trees (L2 loss), named and defaulted like LightGBM's.
///
/// A plain settings struct: change fields freely, then call [`GbdtParams::fit`](super::GbdtParams::fit),
/// which calls [`validate`](Self::validate) first. Every default below is LightGBM 4.x's.
#[derive(Debug, Clone, PartialEq)]
pub struct GbdtParams {
    /// Largest number of bins per feature (a NaN bin counts). Default 255.
    pub max_bin: usize,
    /// Least number of sampled rows per bin when bins are merged. Default 3.
    pub min_data_in_bin: usize,
    /// Rows sampled (with `seed`) to construct the bins; all rows when there are fewer. Default 200000.
    pub bin_construct_sample_cnt: usize,
    /// Largest number of leaves per tree. Default 31.
    pub num_leaves: usize,
    /// Largest depth of a leaf (the root has depth 0); `None` = unlimited. Default `None`
    /// (LightGBM's -1).
    pub max_depth: Option<usize>,
    /// Shrinkage applied to every tree's leaf values. Default 0.1.
    pub learning_rate: f64,
    /// Number of boosting iterations (trees). Default 100.
    pub n_estimators: usize,
    /// Least number of training rows in a leaf. Default 20.
    pub min_data_in_leaf: usize,
    /// Least sum of hessians in a leaf (with L2 loss: rows). Default 1e-3.
    pub min_sum_hessian_in_leaf: f64,
    /// L2 regularisation of the leaf values. Default 0.
    pub lambda_l2: f64,
    /// Least gain of a split. Default 0.
    pub min_gain_to_split: f64,
    /// Fraction of rows drawn (each row independently) for each bag. Default 1 (no bagging).
    pub bagging_fraction: f64,
    /// Redraw the bag every `bagging_freq` iterations; 0 disables bagging. Default 0.
    pub bagging_freq: usize,
    /// Fraction of features drawn for each tree. Default 1 (all).
    pub feature_fraction: f64,
    /// Seed of every random draw (bin-construction sample, bagging, feature subsets). Default 0.
    pub seed: u64,
    /// Stop when the validation loss has not improved for this many iterations and keep the
    /// best iteration's trees; needs a validation set. Default `None`.
    pub early_stopping_rounds: Option<usize>,
    /// Learn a default direction for NaN features (LightGBM's `use_missing`); when false NaN is
    /// treated as 0. Default true.
    pub use_missing: bool,
    /// Start from the mean target, folded into the first tree's leaves. Default true.
    pub boost_from_average: bool,
}

impl Default for GbdtParams {
    fn default() -> Self {
        Self {
            max_bin: 255,
            min_data_in_bin: 3,
            bin_construct_sample_cnt: 200_000,
            num_leaves: 31,
            max_depth: None,
            learning_rate: 0.1,
            n_estimators: 100,
            min_data_in_leaf: 20,
            min_sum_hessian_in_leaf: 1e-3,
            lambda_l2: 0.0,
            min_gain_to_split: 0.0,
            bagging_fraction: 1.0,
            bagging_freq: 0,
            feature_fraction: 1.0,
            seed: 0,
            early_stopping_rounds: None,
            use_missing: true,
            boost_from_average: true,
        }
    }
}

impl GbdtParams {
    /// The paper's identification settings: 64 estimators, `max_depth` 24, `learning_rate` 0.05,
    /// `num_leaves` 256; everything else at LightGBM's defaults.
    pub fn paper() -> Self {
        Self {
            n_estimators: 64,
            max_depth: Some(24),
            learning_rate: 0.05,
            num_leaves: 256,
            ..Self::default()
        }
    }

    /// Check every field; the error names the first field out of range.
    pub fn validate(&self) -> Result<()> {
        fn bad(
            field: &'static str,
            value: impl Into<SettingValue>,
            rule: &'static str,
        ) -> TrainError {
            InvalidSetting::new(field, value, rule).into()
        }
        if !(2..=65_535).contains(&self.max_bin) {
            return Err(bad("max_bin", self.max_bin, "must be in 2..=65535"));
        }
        if self.min_data_in_bin == 0 {
            return Err(bad("min_data_in_bin", 0, "must be at least 1"));
        }
        if self.bin_construct_sample_cnt == 0 {
            return Err(bad("bin_construct_sample_cnt", 0, "must be at least 1"));
        }
        if !(2..=MAX_LEAVES).contains(&self.num_leaves) {
            return Err(bad("num_leaves", self.num_leaves, "must be in 2..=131072"));
        }
        if self.max_depth == Some(0) {
            return Err(bad(
                "max_depth",
                0usize,
                "must be at least 1 (None = unlimited)",
            ));
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(bad(
                "learning_rate",
                self.learning_rate,
                "must be finite and positive",
            ));
        }
        if self.n_estimators == 0 {
            return Err(bad("n_estimators", 0, "must be at least 1"));
        }
        if !(self.min_sum_hessian_in_leaf.is_finite() && self.min_sum_hessian_in_leaf >= 0.0) {
            return Err(bad(
                "min_sum_hessian_in_leaf",
                self.min_sum_hessian_in_leaf,
                "must be finite and non-negative",
            ));
        }
        if !(self.lambda_l2.is_finite() && self.lambda_l2 >= 0.0) {
            return Err(bad(
                "lambda_l2",
                self.lambda_l2,
                "must be finite and non-negative",
            ));
        }
        if !(self.min_gain_to_split.is_finite() && self.min_gain_to_split >= 0.0) {
            return Err(bad(
                "min_gain_to_split",
                self.min_gain_to_split,
                "must be finite and non-negative",
            ));
        }
        if !(self.bagging_fraction > 0.0 && self.bagging_fraction <= 1.0) {
            return Err(bad(
                "bagging_fraction",
                self.bagging_fraction,
                "must be in (0, 1]",
            ));
        }
        if !(self.feature_fraction > 0.0 && self.feature_fraction <= 1.0) {
            return Err(bad(
                "feature_fraction",
                self.feature_fraction,
                "must be in (0, 1]",
            ));
        }
        if self.early_stopping_rounds == Some(0) {
            return Err(bad(
                "early_stopping_rounds",
                0,
                "must be at least 1 (None = off)",
            ));
        }
        Ok(())
    }

    /// Whether rows are subsampled (LightGBM bags only with `bagging_freq > 0` and a fraction < 1).
    pub(crate) fn bagging_enabled(&self) -> bool {
        self.bagging_freq > 0 && self.bagging_fraction < 1.0
    }
}
