//! Invariant checks for trees and ensembles that come from outside (files, user code), and the
//! checked prediction entry point.

use super::{
    CATEGORICAL_MASK, DEFAULT_LEFT_MASK, MISSING_TYPE_MASK, OutputTransform, Tree, TreeEnsemble,
};
use crate::error::{Defect, Error, Result};

/// The decision-type bits LightGBM defines (categorical, default-left, missing type).
const KNOWN_DECISION_BITS: u8 = CATEGORICAL_MASK | DEFAULT_LEFT_MASK | MISSING_TYPE_MASK;

impl Tree {
    /// Check every invariant the evaluators rely on, so that [`Tree::predict_row`] can neither
    /// index out of bounds nor loop: array lengths agree with `num_leaves`, split features are
    /// below `num_features`, decision types use only LightGBM's bits, numerical thresholds are not
    /// NaN, categorical thresholds index `cat_boundaries`, which runs from 0 up to
    /// `cat_threshold.len()`, every child index is in range, every node except the root is the
    /// child of exactly one split and reachable from the root, and leaf values are finite.
    ///
    /// `tree` is only used to name the tree in the error. Runs in time and memory linear in the
    /// tree's size.
    pub fn validate(&self, tree: usize, num_features: usize) -> Result<()> {
        let fail = |field: &str, index: Option<usize>, defect: Defect| Error::InvalidTree {
            tree,
            field: match index {
                Some(i) => format!("{field}[{i}]"),
                None => field.to_string(),
            },
            defect,
        };
        let leaves = self.leaf_value.len();
        if leaves == 0 {
            return Err(fail(
                "leaf_value",
                None,
                Defect::OutOfRange {
                    value: "0 leaves".into(),
                    allowed: "at least 1".into(),
                },
            ));
        }
        let internal = leaves - 1;
        let count = |field: &str, found: usize, expected: usize| {
            if found == expected {
                Ok(())
            } else {
                Err(fail(
                    field,
                    None,
                    Defect::Count {
                        expected: expected as u64,
                        found: found as u64,
                    },
                ))
            }
        };
        count("split_feature", self.split_feature.len(), internal)?;
        count("threshold", self.threshold.len(), internal)?;
        count("decision_type", self.decision_type.len(), internal)?;
        count("left_child", self.left_child.len(), internal)?;
        count("right_child", self.right_child.len(), internal)?;
        // Statistics are optional: absent (empty) or one entry per node.
        let optional = |field: &str, found: usize, expected: usize| {
            if found == 0 {
                Ok(())
            } else {
                count(field, found, expected)
            }
        };
        let stats = &self.stats;
        optional("split_gain", stats.split_gain.len(), internal)?;
        optional("internal_value", stats.internal_value.len(), internal)?;
        optional("internal_weight", stats.internal_weight.len(), internal)?;
        optional("internal_count", stats.internal_count.len(), internal)?;
        optional("leaf_weight", stats.leaf_weight.len(), leaves)?;
        optional("leaf_count", stats.leaf_count.len(), leaves)?;

        self.validate_cat_boundaries(&fail)?;
        let num_cat = self.cat_boundaries.len().saturating_sub(1);
        for i in 0..internal {
            let feature = self.split_feature[i];
            if feature as usize >= num_features {
                return Err(fail(
                    "split_feature",
                    Some(i),
                    Defect::OutOfRange {
                        value: feature.to_string(),
                        allowed: format!("0..{num_features}"),
                    },
                ));
            }
            let dt = self.decision_type[i];
            if dt & !KNOWN_DECISION_BITS != 0 || (dt & MISSING_TYPE_MASK) == MISSING_TYPE_MASK {
                return Err(fail("decision_type", Some(i), Defect::DecisionType(dt)));
            }
            let t = self.threshold[i];
            if dt & CATEGORICAL_MASK != 0 {
                if !(t >= 0.0 && t.fract() == 0.0 && t < num_cat as f64) {
                    return Err(fail(
                        "threshold",
                        Some(i),
                        Defect::OutOfRange {
                            value: t.to_string(),
                            allowed: format!("an integer category-set index in 0..{num_cat}"),
                        },
                    ));
                }
            } else if t.is_nan() {
                return Err(fail("threshold", Some(i), Defect::NonFinite(t)));
            }
        }
        for (j, &v) in self.leaf_value.iter().enumerate() {
            if !v.is_finite() {
                return Err(fail("leaf_value", Some(j), Defect::NonFinite(v)));
            }
        }
        self.validate_structure(&fail)
    }

    fn validate_cat_boundaries(
        &self,
        fail: &impl Fn(&str, Option<usize>, Defect) -> Error,
    ) -> Result<()> {
        let bounds = &self.cat_boundaries;
        let words = self.cat_threshold.len();
        if bounds.is_empty() {
            if words != 0 {
                return Err(fail(
                    "cat_boundaries",
                    None,
                    Defect::CatBoundaries(format!("missing while cat_threshold has {words} words")),
                ));
            }
            return Ok(());
        }
        if bounds[0] != 0 {
            return Err(fail(
                "cat_boundaries",
                Some(0),
                Defect::CatBoundaries(format!("must start at 0, found {}", bounds[0])),
            ));
        }
        for k in 1..bounds.len() {
            if bounds[k] < bounds[k - 1] {
                return Err(fail(
                    "cat_boundaries",
                    Some(k),
                    Defect::CatBoundaries(format!(
                        "decreases from {} to {}",
                        bounds[k - 1],
                        bounds[k]
                    )),
                ));
            }
        }
        let last = bounds[bounds.len() - 1] as usize;
        if last != words {
            return Err(fail(
                "cat_boundaries",
                Some(bounds.len() - 1),
                Defect::CatBoundaries(format!(
                    "ends at {last} but cat_threshold has {words} words"
                )),
            ));
        }
        Ok(())
    }

    /// Children in range, each node referenced once, the root never, all reachable from the root.
    fn validate_structure(
        &self,
        fail: &impl Fn(&str, Option<usize>, Defect) -> Error,
    ) -> Result<()> {
        let leaves = self.leaf_value.len();
        let internal = leaves - 1;
        if internal == 0 {
            return Ok(());
        }
        let mut referenced_node = vec![false; internal];
        let mut referenced_leaf = vec![false; leaves];
        for i in 0..internal {
            for (field, child) in [
                ("left_child", self.left_child[i]),
                ("right_child", self.right_child[i]),
            ] {
                let out_of_range = || {
                    fail(
                        field,
                        Some(i),
                        Defect::OutOfRange {
                            value: child.to_string(),
                            allowed: format!("-{leaves}..={}", internal - 1),
                        },
                    )
                };
                let seen = if child >= 0 {
                    referenced_node
                        .get_mut(child as usize)
                        .ok_or_else(out_of_range)?
                } else {
                    referenced_leaf
                        .get_mut(!child as usize)
                        .ok_or_else(out_of_range)?
                };
                if *seen || child == 0 {
                    return Err(fail(field, Some(i), Defect::SharedChild(child.into())));
                }
                *seen = true;
            }
        }
        // Every non-root node now has exactly one parent and the root none, so a walk from the
        // root visits each reachable node once; nodes it misses form cycles among themselves.
        let mut reached = vec![false; internal];
        let mut stack = vec![0usize];
        reached[0] = true;
        while let Some(node) = stack.pop() {
            for child in [self.left_child[node], self.right_child[node]] {
                if child > 0 && !reached[child as usize] {
                    reached[child as usize] = true;
                    stack.push(child as usize);
                }
            }
        }
        if let Some(node) = reached.iter().position(|&r| !r) {
            return Err(fail(
                "left_child",
                Some(node),
                Defect::Unreachable(node as i64),
            ));
        }
        Ok(())
    }
}

impl TreeEnsemble {
    /// Check the ensemble: `feature_infos` is empty or has one entry per feature, every tree passes
    /// [`Tree::validate`], a sigmoid's slope is finite and positive, and no prediction can
    /// overflow (the largest leaf magnitudes summed over the trees are finite, and so is the
    /// transform of that sum, for `exp` of the sum of the largest leaves), so
    /// every prediction of a valid ensemble is finite. Every constructor from user data (e.g.
    /// the LightGBM reader) calls it.
    pub fn validate(&self) -> Result<()> {
        if !self.feature_infos.is_empty() && self.feature_infos.len() != self.feature_names.len() {
            return Err(Error::InvalidModel {
                field: "feature_infos".into(),
                defect: Defect::Count {
                    expected: self.feature_names.len() as u64,
                    found: self.feature_infos.len() as u64,
                },
            });
        }
        for (t, tree) in self.trees.iter().enumerate() {
            tree.validate(t, self.num_features())?;
        }
        self.validate_output_bound()
    }

    /// Every prediction is finite: the sum of the trees' largest leaf magnitudes (a bound on
    /// any raw score's magnitude, since rounding is monotone; averaged with `average_output`)
    /// must be finite, and so must its transform; for `exp`, which only overflows upwards, the
    /// transform of the sum of the trees' largest leaves.
    fn validate_output_bound(&self) -> Result<()> {
        if let OutputTransform::Sigmoid { sigma } = self.transform
            && !(sigma.is_finite() && sigma > 0.0)
        {
            return Err(Error::InvalidModel {
                field: "transform".into(),
                defect: Defect::OutOfRange {
                    value: sigma.to_string(),
                    allowed: "a finite sigmoid > 0".into(),
                },
            });
        }
        // Rounding is monotone, so summing each tree's largest (or largest magnitude) leaf in
        // model order from 0.0, as every evaluator sums, bounds every raw score the evaluators
        // can compute; dividing by the number of trees (average_output) keeps it a bound.
        let average = |sum: f64| {
            if self.average_output && !self.trees.is_empty() {
                sum / self.trees.len() as f64
            } else {
                sum
            }
        };
        let magnitude = average(self.trees.iter().fold(0.0_f64, |sum, tree| {
            sum + tree.leaf_value.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
        }));
        // Only the largest raw score can overflow `exp` (a very negative one gives 0).
        let largest = || {
            average(self.trees.iter().fold(0.0_f64, |sum, tree| {
                sum + tree
                    .leaf_value
                    .iter()
                    .fold(f64::NEG_INFINITY, |m, &v| m.max(v))
            }))
        };
        let (bound, transformed) = match self.transform {
            OutputTransform::Exp if magnitude.is_finite() => (largest(), largest().exp()),
            OutputTransform::SignedSquare => (magnitude, magnitude * magnitude),
            _ => (magnitude, magnitude),
        };
        if !transformed.is_finite() {
            return Err(Error::InvalidModel {
                field: "leaf_value".into(),
                defect: Defect::OutOfRange {
                    value: format!("a raw score bound of {bound:e}"),
                    allowed: "leaf values whose sum and transform stay finite".into(),
                },
            });
        }
        Ok(())
    }

    /// The prediction for one row, after checking that it holds exactly `num_features()`
    /// values (NaN = missing). The ensemble must be valid (see [`TreeEnsemble::validate`]).
    pub fn predict(&self, row: &[f64]) -> Result<f64> {
        if row.len() != self.num_features() {
            return Err(Error::RowLength {
                expected: self.num_features(),
                found: row.len(),
            });
        }
        Ok(self.predict_row(row))
    }
}
