//! Leaf-wise (best-first) growth of one regression tree on binned data.
//!
//! Every leaf owns a contiguous range of a row-index array; splitting a leaf partitions its range
//! stably (left rows first). The histogram of the smaller child is summed from its rows and the
//! larger child's is the parent's minus the smaller's. The leaf with the best split is split next,
//! until `num_leaves` is reached or no leaf has a split with positive gain.

use super::binning::BinnedData;
use super::histogram::{self, BinStats, HistogramLayout};
use super::split::{self, K_EPSILON, LeafSums, ScanScratch, SplitInfo, SplitRules};

/// Limits on the shape of a tree.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TreeLimits {
    pub(crate) num_leaves: usize,
    pub(crate) max_depth: Option<usize>,
}

/// A grown tree in LightGBM's layout, thresholds still as bin indices, leaf values unshrunk.
#[derive(Debug, Clone, Default)]
pub(crate) struct GrownTree {
    pub(crate) split_feature: Vec<u32>,
    pub(crate) threshold_bin: Vec<u32>,
    pub(crate) default_left: Vec<bool>,
    pub(crate) left_child: Vec<i32>,
    pub(crate) right_child: Vec<i32>,
    pub(crate) split_gain: Vec<f64>,
    /// Output the node had as a leaf, per internal node.
    pub(crate) internal_output: Vec<f64>,
    pub(crate) internal_hess: Vec<f64>,
    pub(crate) internal_count: Vec<usize>,
    pub(crate) leaf_output: Vec<f64>,
    pub(crate) leaf_hess: Vec<f64>,
    pub(crate) leaf_count: Vec<usize>,
}

impl GrownTree {
    pub(crate) fn num_leaves(&self) -> usize {
        self.leaf_output.len()
    }

    /// The leaf that binned row `row` reaches.
    pub(crate) fn leaf_of_binned_row(&self, data: &BinnedData, row: usize) -> usize {
        let mut node = 0i32;
        if self.split_feature.is_empty() {
            return 0;
        }
        while node >= 0 {
            let n = node as usize;
            let f = self.split_feature[n] as usize;
            let bin = u32::from(data.feature_bins(f)[row]);
            let left = if data.mappers[f].nan_bin() == Some(bin) {
                self.default_left[n]
            } else {
                bin <= self.threshold_bin[n]
            };
            node = if left {
                self.left_child[n]
            } else {
                self.right_child[n]
            };
        }
        !node as usize
    }
}

/// Buffers reused across trees so growing a tree allocates (almost) nothing.
#[derive(Debug, Default)]
pub(crate) struct Grower {
    /// Row indices, partitioned so that each leaf owns `leaf_begin[l]..leaf_begin[l] + leaf_count[l]`.
    indices: Vec<u32>,
    scratch: Vec<u32>,
    leaf_begin: Vec<usize>,
    leaf_count: Vec<usize>,
    leaf_sums: Vec<LeafSums>,
    leaf_depth: Vec<usize>,
    leaf_parent: Vec<i32>,
    best: Vec<SplitInfo>,
    /// `splittable[leaf * num_features + f]`: whether feature `f` had a split with positive gain
    /// in `leaf` (or, before the leaf's own search, in its parent).
    splittable: Vec<bool>,
    num_features: usize,
    hists: Vec<Vec<BinStats>>,
    ordered_grad: Vec<f64>,
    ordered_hess: Vec<f64>,
    scan: ScanScratch,
}

/// Everything a tree is grown from.
pub(crate) struct GrowInput<'a> {
    pub(crate) data: &'a BinnedData,
    pub(crate) layout: &'a HistogramLayout,
    /// Features the tree may split on, ascending.
    pub(crate) features: &'a [usize],
    /// Rows the tree is fitted to (the bag), ascending.
    pub(crate) rows: &'a [u32],
    pub(crate) grad: &'a [f64],
    pub(crate) hess: &'a [f64],
    pub(crate) rules: SplitRules,
    pub(crate) limits: TreeLimits,
}

impl Grower {
    /// The rows that ended in leaf `leaf` of the last grown tree.
    pub(crate) fn leaf_rows(&self, leaf: usize) -> &[u32] {
        &self.indices[self.leaf_begin[leaf]..self.leaf_begin[leaf] + self.leaf_count[leaf]]
    }

    /// Grow one tree.
    pub(crate) fn grow(&mut self, input: &GrowInput<'_>) -> GrownTree {
        let max_leaves = input.limits.num_leaves;
        self.reset(input, max_leaves);
        let mut tree = GrownTree::default();
        let root = self.leaf_sums[0];
        tree.leaf_output
            .push(input.rules.leaf_output(root.grad, root.hess));
        tree.leaf_hess.push(root.hess);
        tree.leaf_count.push(root.count);

        if self.may_split(input, 0, None) {
            self.build_histogram(input, 0, 0);
            self.best[0] = self.find_best(input, 0);
        }
        while tree.num_leaves() < max_leaves {
            let mut best_leaf = 0;
            for leaf in 1..tree.num_leaves() {
                if self.best[leaf].better_than(&self.best[best_leaf]) {
                    best_leaf = leaf;
                }
            }
            let split = self.best[best_leaf];
            if !(split.is_valid() && split.gain > 0.0) {
                break;
            }
            let right_leaf = self.split(input, &mut tree, best_leaf, &split);
            self.best[best_leaf] = SplitInfo::NONE;
            self.best[right_leaf] = SplitInfo::NONE;
            if tree.num_leaves() == max_leaves {
                // The last split: its children are never split, so they need no histograms and
                // no split search (as in LightGBM, which searches before each split).
                break;
            }
            // Both children start from the parent's splittable features.
            let nf = self.num_features;
            self.splittable
                .copy_within(best_leaf * nf..(best_leaf + 1) * nf, right_leaf * nf);
            if !self.may_split(input, best_leaf, Some(right_leaf)) {
                continue;
            }
            // Sum the smaller child directly (into the right slot), derive the larger.
            let left_smaller = self.leaf_count[best_leaf] < self.leaf_count[right_leaf];
            let smaller = if left_smaller { best_leaf } else { right_leaf };
            self.build_histogram(input, smaller, right_leaf);
            let (parent, child) = two_mut(&mut self.hists, best_leaf, right_leaf);
            histogram::subtract(input.layout, input.features, parent, child);
            if left_smaller {
                self.hists.swap(best_leaf, right_leaf);
            }
            self.best[best_leaf] = self.find_best(input, best_leaf);
            self.best[right_leaf] = self.find_best(input, right_leaf);
        }
        tree
    }

    fn reset(&mut self, input: &GrowInput<'_>, max_leaves: usize) {
        self.indices.clear();
        self.indices.extend_from_slice(input.rows);
        self.leaf_begin.clear();
        self.leaf_begin.resize(max_leaves, 0);
        self.leaf_count.clear();
        self.leaf_count.resize(max_leaves, 0);
        self.leaf_count[0] = input.rows.len();
        self.leaf_depth.clear();
        self.leaf_depth.resize(max_leaves, 0);
        self.leaf_parent.clear();
        self.leaf_parent.resize(max_leaves, -1);
        self.best.clear();
        self.best.resize(max_leaves, SplitInfo::NONE);
        let empty = LeafSums {
            grad: 0.0,
            hess: 0.0,
            count: 0,
        };
        self.leaf_sums.clear();
        self.leaf_sums.resize(max_leaves, empty);
        let (mut grad, mut hess) = (0.0, 0.0);
        for &row in input.rows {
            grad += input.grad[row as usize];
            hess += input.hess[row as usize];
        }
        self.leaf_sums[0] = LeafSums {
            grad,
            hess,
            count: input.rows.len(),
        };
        self.num_features = input.data.mappers.len();
        self.splittable.clear();
        self.splittable.resize(max_leaves * self.num_features, true);
        // Histogram slots are sized when first used: a large `num_leaves` costs memory only for
        // the leaves a tree really grows.
        if self.hists.len() < max_leaves {
            self.hists.resize_with(max_leaves, Vec::new);
        }
    }

    /// LightGBM's early outs: depth reached, or neither new leaf can hold two children.
    fn may_split(&self, input: &GrowInput<'_>, left: usize, right: Option<usize>) -> bool {
        if input
            .limits
            .max_depth
            .is_some_and(|d| self.leaf_depth[left] >= d)
        {
            return false;
        }
        let min_rows = 2 * input.rules.min_data_in_leaf;
        let right_count = right.map_or(0, |r| self.leaf_count[r]);
        self.leaf_count[left] >= min_rows || right_count >= min_rows
    }

    /// Sum the histogram of leaf `leaf` into slot `slot`.
    fn build_histogram(&mut self, input: &GrowInput<'_>, leaf: usize, slot: usize) {
        let bins = input.layout.total_bins();
        if self.hists[slot].len() != bins {
            self.hists[slot].resize(bins, BinStats::default());
        }
        let begin = self.leaf_begin[leaf];
        let rows = &self.indices[begin..begin + self.leaf_count[leaf]];
        self.ordered_grad.clear();
        self.ordered_grad
            .extend(rows.iter().map(|&r| input.grad[r as usize]));
        self.ordered_hess.clear();
        self.ordered_hess
            .extend(rows.iter().map(|&r| input.hess[r as usize]));
        histogram::build(
            input.data,
            input.layout,
            input.features,
            rows,
            &self.ordered_grad,
            &self.ordered_hess,
            &mut self.hists[slot],
        );
        let sums = self.leaf_sums[leaf];
        for &f in input.features {
            let most_freq = input.data.mappers[f].most_freq_bin();
            if most_freq > 0 {
                histogram::fix_most_freq_bin(
                    input.layout,
                    f,
                    most_freq as usize,
                    sums.grad,
                    sums.hess,
                    &mut self.hists[slot],
                );
            }
        }
    }

    /// The best split of `leaf` over the features its parent could still split on.
    fn find_best(&mut self, input: &GrowInput<'_>, leaf: usize) -> SplitInfo {
        let hist = &self.hists[leaf];
        let sums = self.leaf_sums[leaf];
        if sums.count < 2 * input.rules.min_data_in_leaf.max(1) {
            // No threshold can leave enough rows on both sides; the leaf will never be split,
            // so its splittable flags are never read.
            return SplitInfo::NONE;
        }
        let flags = &mut self.splittable[leaf * self.num_features..(leaf + 1) * self.num_features];
        let mut best = SplitInfo::NONE;
        for &f in input.features {
            if !flags[f] {
                continue;
            }
            let (candidate, splittable) = split::best_threshold(
                f,
                input.layout.feature(hist, f),
                &input.data.mappers[f],
                sums,
                &input.rules,
                &mut self.scan,
            );
            flags[f] = splittable;
            if candidate.better_than(&best) {
                best = candidate;
            }
        }
        best
    }

    /// Split `leaf` (LightGBM's `Tree::Split` numbering): the left child keeps the leaf index,
    /// the right child becomes the next leaf. Returns the right child's index.
    fn split(
        &mut self,
        input: &GrowInput<'_>,
        tree: &mut GrownTree,
        leaf: usize,
        split: &SplitInfo,
    ) -> usize {
        let node = tree.num_leaves() - 1;
        let right_leaf = tree.num_leaves();
        let parent = self.leaf_parent[leaf];
        if parent >= 0 {
            let p = parent as usize;
            if tree.left_child[p] == !(leaf as i32) {
                tree.left_child[p] = node as i32;
            } else {
                tree.right_child[p] = node as i32;
            }
        }
        let sums = self.leaf_sums[leaf];
        tree.split_feature.push(split.feature as u32);
        tree.threshold_bin.push(split.threshold_bin);
        tree.default_left.push(split.default_left);
        tree.left_child.push(!(leaf as i32));
        tree.right_child.push(!(right_leaf as i32));
        tree.split_gain.push(split.gain);
        tree.internal_output.push(tree.leaf_output[leaf]);
        tree.internal_hess.push(sums.hess);
        tree.internal_count.push(sums.count);

        let rules = &input.rules;
        tree.leaf_output[leaf] = rules.leaf_output(split.left.grad, split.left.hess);
        tree.leaf_hess[leaf] = split.left.hess;
        tree.leaf_count[leaf] = split.left.count;
        tree.leaf_output
            .push(rules.leaf_output(split.right.grad, split.right.hess));
        tree.leaf_hess.push(split.right.hess);
        tree.leaf_count.push(split.right.count);

        self.leaf_parent[leaf] = node as i32;
        self.leaf_parent[right_leaf] = node as i32;
        self.leaf_depth[leaf] += 1;
        self.leaf_depth[right_leaf] = self.leaf_depth[leaf];
        // LightGBM takes `kEpsilon` off both children's hessian sums.
        self.leaf_sums[leaf] = LeafSums {
            grad: split.left.grad,
            hess: split.left.hess - K_EPSILON,
            count: split.left.count,
        };
        self.leaf_sums[right_leaf] = LeafSums {
            grad: split.right.grad,
            hess: split.right.hess - K_EPSILON,
            count: split.right.count,
        };
        tree.leaf_hess[leaf] = self.leaf_sums[leaf].hess;
        tree.leaf_hess[right_leaf] = self.leaf_sums[right_leaf].hess;

        // Stable partition of the leaf's rows: left rows in place, right rows via scratch. Each
        // row is written to both places and only the matching cursor advances, so the direction
        // (a coin flip for the CPU's branch predictor) costs no branch.
        let begin = self.leaf_begin[leaf];
        let count = self.leaf_count[leaf];
        let bins = input.data.feature_bins(split.feature);
        // A bin no row has when the feature has no NaN bin.
        let nan_bin = input.data.mappers[split.feature]
            .nan_bin()
            .unwrap_or(u32::MAX);
        let (threshold, default_left) = (split.threshold_bin, split.default_left);
        self.scratch.clear();
        self.scratch.resize(count, 0);
        let rows = &mut self.indices[begin..begin + count];
        let mut left_n = 0;
        let mut right_n = 0;
        for k in 0..count {
            let row = rows[k];
            let bin = u32::from(bins[row as usize]);
            let goes_left = if bin == nan_bin {
                default_left
            } else {
                bin <= threshold
            };
            // left_n <= k and right_n <= k: both writes are in bounds and never overtake a row
            // still to be read.
            rows[left_n] = row;
            self.scratch[right_n] = row;
            left_n += usize::from(goes_left);
            right_n += usize::from(!goes_left);
        }
        rows[left_n..].copy_from_slice(&self.scratch[..right_n]);
        let left_end = begin + left_n;
        self.scratch.truncate(right_n);
        self.leaf_count[leaf] = left_end - begin;
        self.leaf_begin[right_leaf] = left_end;
        self.leaf_count[right_leaf] = self.scratch.len();
        // The histogram counts are exact for unit hessians; keep the partition authoritative.
        self.leaf_sums[leaf].count = self.leaf_count[leaf];
        self.leaf_sums[right_leaf].count = self.leaf_count[right_leaf];
        tree.leaf_count[leaf] = self.leaf_count[leaf];
        tree.leaf_count[right_leaf] = self.leaf_count[right_leaf];
        right_leaf
    }
}

/// Mutable access to two distinct elements.
fn two_mut<T>(v: &mut [T], a: usize, b: usize) -> (&mut T, &T) {
    debug_assert_ne!(a, b);
    if a < b {
        let (lo, hi) = v.split_at_mut(b);
        (&mut lo[a], &hi[0])
    } else {
        let (lo, hi) = v.split_at_mut(a);
        (&mut hi[0], &lo[b])
    }
}
