//! The best split of a leaf on one feature, scanning its histogram as LightGBM does.

use super::binning::BinMapper;
use super::histogram::BinStats;
use crate::model::MissingType;

/// LightGBM's `kEpsilon` (`1e-15f`, a float literal), seeded into hessian sums.
pub(crate) const K_EPSILON: f64 = 1e-15_f32 as f64;

/// The limits a split must respect and its regularisation.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SplitRules {
    pub(crate) min_data_in_leaf: usize,
    pub(crate) min_sum_hessian_in_leaf: f64,
    pub(crate) lambda_l2: f64,
    pub(crate) min_gain_to_split: f64,
}

impl SplitRules {
    /// The objective improvement of a leaf with these sums (`G^2 / (H + lambda)`).
    #[inline]
    pub(crate) fn leaf_gain(&self, grad: f64, hess: f64) -> f64 {
        grad * grad / (hess + self.lambda_l2)
    }

    /// The optimal leaf value (`-G / (H + lambda)`), before shrinkage.
    #[inline]
    pub(crate) fn leaf_output(&self, grad: f64, hess: f64) -> f64 {
        -grad / (hess + self.lambda_l2)
    }
}

/// Sums of one side of a split.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct SideSums {
    pub(crate) grad: f64,
    pub(crate) hess: f64,
    pub(crate) count: usize,
}

/// A candidate split of a leaf.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SplitInfo {
    /// Feature index, `usize::MAX` when there is no valid split.
    pub(crate) feature: usize,
    /// Rows with bin `<= threshold_bin` go left (apart from missing values).
    pub(crate) threshold_bin: u32,
    /// Gain over not splitting, net of `min_gain_to_split`; `-inf` when there is no split.
    pub(crate) gain: f64,
    /// Where missing values go.
    pub(crate) default_left: bool,
    pub(crate) left: SideSums,
    pub(crate) right: SideSums,
}

impl SplitInfo {
    /// No valid split.
    pub(crate) const NONE: Self = Self {
        feature: usize::MAX,
        threshold_bin: 0,
        gain: f64::NEG_INFINITY,
        default_left: false,
        left: SideSums {
            grad: 0.0,
            hess: 0.0,
            count: 0,
        },
        right: SideSums {
            grad: 0.0,
            hess: 0.0,
            count: 0,
        },
    };

    /// LightGBM's `SplitInfo::operator>`: larger gain, ties to the smaller feature index.
    #[inline]
    pub(crate) fn better_than(&self, other: &Self) -> bool {
        if self.gain != other.gain {
            self.gain > other.gain
        } else {
            self.feature < other.feature
        }
    }

    /// Whether this is a real split.
    #[inline]
    pub(crate) fn is_valid(&self) -> bool {
        self.feature != usize::MAX
    }
}

/// Sums of the leaf being split.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LeafSums {
    pub(crate) grad: f64,
    pub(crate) hess: f64,
    pub(crate) count: usize,
}

/// The best split of a leaf on `feature` from its histogram ([`SplitInfo::NONE`] if none), and
/// whether any threshold has positive gain (LightGBM's `is_splittable`: when false, the leaf's
/// descendants do not look at this feature again).
pub(crate) fn best_threshold(
    feature: usize,
    hist: &[BinStats],
    mapper: &BinMapper,
    leaf: LeafSums,
    rules: &SplitRules,
    scratch: &mut ScanScratch,
) -> (SplitInfo, bool) {
    // LightGBM's `FeatureHistogram::FindBestThreshold` scans with the leaf's hessian sum plus
    // 2 * kEpsilon (one kEpsilon for each side, which it takes off again when it records the
    // children's sums). The term is lost in rounding for large leaves, not for leaves of a few
    // rows: without it a leaf of 2 rows gets other sums, gains and ties than LightGBM's.
    let leaf = LeafSums {
        hess: leaf.hess + 2.0 * K_EPSILON,
        ..leaf
    };
    let min_gain_shift = rules.leaf_gain(leaf.grad, leaf.hess) + rules.min_gain_to_split;
    let mut best = SplitInfo::NONE;
    let mut splittable = false;
    let nan = mapper.missing_type() == MissingType::NaN;
    // With more than two bins, missing values go first on the left (reverse scan), then on the
    // right (forward scan).
    let both_ways = nan && hist.len() > 2;
    splittable |= scan_reverse(
        feature,
        hist,
        leaf,
        rules,
        min_gain_shift,
        both_ways,
        &mut best,
        scratch,
    );
    if both_ways {
        splittable |= scan_forward(
            feature,
            hist,
            mapper.most_freq_bin(),
            leaf,
            rules,
            min_gain_shift,
            &mut best,
        );
    } else if nan {
        // With two bins the NaN bin is the right side.
        best.default_left = false;
    }
    (best, splittable)
}

/// Count of a bin from its hessian, as LightGBM estimates it (`round(hess * num_data / sum_hess)`).
#[inline]
fn bin_count(hess: f64, count_factor: f64) -> usize {
    // LightGBM's `RoundInt`: add one half and truncate (saturating at 0 for negatives). Through
    // u32, whose saturating conversion is branch-free and cheaper than usize's: the value is at
    // most about the leaf's row count, and row indices are u32.
    (hess * count_factor + 0.5) as u32 as usize
}

#[allow(clippy::too_many_arguments)]
fn consider(
    feature: usize,
    threshold_bin: u32,
    leaf: LeafSums,
    left: SideSums,
    right: SideSums,
    rules: &SplitRules,
    min_gain_shift: f64,
    default_left: bool,
    scan_best: &mut Option<(f64, SplitInfo)>,
) {
    let gain = rules.leaf_gain(left.grad, left.hess) + rules.leaf_gain(right.grad, right.hess);
    // Written so that a NaN gain (possible only with both hessian limits at 0) is rejected.
    if gain.is_nan() || gain <= min_gain_shift {
        return;
    }
    if scan_best.is_none_or(|(g, _)| gain > g) {
        record(
            feature,
            threshold_bin,
            leaf,
            left,
            right,
            gain,
            min_gain_shift,
            default_left,
            scan_best,
        );
    }
}

/// Make the candidate with these sides and raw `gain` the scan's best.
#[allow(clippy::too_many_arguments)]
#[inline]
fn record(
    feature: usize,
    threshold_bin: u32,
    leaf: LeafSums,
    left: SideSums,
    right: SideSums,
    gain: f64,
    min_gain_shift: f64,
    default_left: bool,
    scan_best: &mut Option<(f64, SplitInfo)>,
) {
    // LightGBM scores a candidate with the scanned sums but records the right side as the leaf
    // minus the left side; the leaf values and the children's sums come from those.
    let right = SideSums {
        grad: leaf.grad - left.grad,
        hess: leaf.hess - left.hess,
        count: right.count,
    };
    *scan_best = Some((
        gain,
        SplitInfo {
            feature,
            threshold_bin,
            gain: gain - min_gain_shift,
            default_left,
            left,
            right,
        },
    ));
}

/// Replace `best` by the scan's best if its raw gain beats `best`'s, compared as LightGBM does
/// (`raw > best.gain + shift`, not on net gains, which can round differently); returns whether
/// the scan found any candidate.
fn keep_better(
    scan_best: Option<(f64, SplitInfo)>,
    min_gain_shift: f64,
    best: &mut SplitInfo,
) -> bool {
    match scan_best {
        Some((raw_gain, split)) => {
            if raw_gain > best.gain + min_gain_shift {
                *best = split;
            }
            true
        }
        None => false,
    }
}

/// Bins [`scan_reverse`] accumulates before it scores them.
const SCAN_CHUNK: usize = 64;

/// Scratch buffers of a threshold scan, owned by the caller and reused across scans (so that a
/// scan neither allocates nor clears them).
#[derive(Debug, Clone)]
pub(crate) struct ScanScratch {
    /// Right-side sums of the kept candidates of one chunk.
    kept: [SideSums; SCAN_CHUNK],
    /// Their threshold bins.
    kept_bin: [u32; SCAN_CHUNK],
    /// Their raw gains.
    gains: [f64; SCAN_CHUNK],
}

impl Default for ScanScratch {
    fn default() -> Self {
        Self {
            kept: [SideSums::default(); SCAN_CHUNK],
            kept_bin: [0; SCAN_CHUNK],
            gains: [0.0; SCAN_CHUNK],
        }
    }
}

/// Returns whether any threshold had positive gain.
///
/// Move bins from the top down to the right side; the threshold is the bin below. With
/// `nan_left` the NaN bin (the last) stays on the left.
///
/// Two passes per chunk of bins, with the very arithmetic of a one-pass scan: the first
/// accumulates the right side's sums in bin order and keeps the candidates (non-empty bins whose
/// sides are both large enough; it stops where the left side becomes too small, which only
/// shrinks from there on), the second scores the kept candidates. The scores are independent of
/// each other, so the second pass's divisions overlap instead of waiting on the sums' chain.
#[allow(clippy::too_many_arguments)]
fn scan_reverse(
    feature: usize,
    hist: &[BinStats],
    leaf: LeafSums,
    rules: &SplitRules,
    min_gain_shift: f64,
    nan_left: bool,
    best: &mut SplitInfo,
    scratch: &mut ScanScratch,
) -> bool {
    let count_factor = leaf.count as f64 / leaf.hess;
    let mut right = SideSums {
        grad: 0.0,
        hess: K_EPSILON,
        count: 0,
    };
    let top = hist.len() - 1 - usize::from(nan_left);
    let mut scan_best = None;
    // The left side is too small once the right one holds more rows than this (it only grows).
    let Some(max_right_count) = leaf.count.checked_sub(rules.min_data_in_leaf) else {
        return false;
    };
    let ScanScratch {
        kept,
        kept_bin,
        gains,
    } = scratch;
    let mut chunk_end = top + 1;
    for chunk in hist[1..=top].rchunks(SCAN_CHUNK) {
        let chunk_start = chunk_end - chunk.len();
        chunk_end = chunk_start;
        let mut n = 0;
        let mut stopped = false;
        for (k, b) in chunk.iter().enumerate().rev() {
            // Branch-free where the data decides. An empty bin adds zeros, which change no sum
            // (the grad sum starts at +0.0, so it is never -0.0, and the hessian sum is
            // positive), and it is no candidate: its candidate would equal the previous one,
            // which was either skipped for the same reason or cannot be beaten by an equal gain.
            right.grad += b.grad;
            right.hess += b.hess;
            right.count += bin_count(b.hess, count_factor);
            let non_empty = !(b.hess == 0.0 && b.grad == 0.0);
            let sides_big_enough = right.count >= rules.min_data_in_leaf
                && right.hess >= rules.min_sum_hessian_in_leaf;
            let left_too_small = right.count > max_right_count
                || leaf.hess - right.hess < rules.min_sum_hessian_in_leaf;
            if non_empty && sides_big_enough && left_too_small {
                stopped = true;
                break;
            }
            // Written unconditionally, kept only by advancing `n` (n <= k < SCAN_CHUNK).
            kept[n] = right;
            // The threshold is the bin below the first one on the right.
            kept_bin[n] = (chunk_start + k - 1) as u32;
            n += usize::from(non_empty & sides_big_enough);
        }
        for (gain, r) in gains[..n].iter_mut().zip(&kept[..n]) {
            let (left_grad, left_hess) = (leaf.grad - r.grad, leaf.hess - r.hess);
            *gain = rules.leaf_gain(left_grad, left_hess) + rules.leaf_gain(r.grad, r.hess);
        }
        // The chunk's best: the first candidate of the largest gain above the shift (a NaN
        // gain, possible only with both hessian limits at 0, never is), by selects.
        let (mut best_i, mut best_gain) = (usize::MAX, min_gain_shift);
        for (i, &gain) in gains[..n].iter().enumerate() {
            let better = gain > best_gain;
            best_gain = if better { gain } else { best_gain };
            best_i = if better { i } else { best_i };
        }
        let chunk_best = (best_i != usize::MAX).then_some((best_i, best_gain));
        if let Some((i, gain)) = chunk_best
            && scan_best.is_none_or(|(g, _): (f64, SplitInfo)| gain > g)
        {
            let r = kept[i];
            let left = SideSums {
                grad: leaf.grad - r.grad,
                hess: leaf.hess - r.hess,
                count: leaf.count - r.count,
            };
            record(
                feature,
                kept_bin[i],
                leaf,
                left,
                r,
                gain,
                min_gain_shift,
                true,
                &mut scan_best,
            );
        }
        if stopped {
            break;
        }
    }
    keep_better(scan_best, min_gain_shift, best)
}

/// Returns whether any threshold had positive gain.
///
/// Move bins from the bottom up to the left side; the NaN bin (the last) stays on the right.
fn scan_forward(
    feature: usize,
    hist: &[BinStats],
    most_freq_bin: u32,
    leaf: LeafSums,
    rules: &SplitRules,
    min_gain_shift: f64,
    best: &mut SplitInfo,
) -> bool {
    let count_factor = leaf.count as f64 / leaf.hess;
    let mut left = SideSums {
        grad: 0.0,
        hess: K_EPSILON,
        count: 0,
    };
    let mut scan_best = None;
    let mut first = 0;
    let mut stopped = false;
    if most_freq_bin == 0 {
        // LightGBM has no histogram entry for bin 0 then: the left side starts as the leaf minus
        // every other bin (rounding included), and bin 0's threshold is tried before any bin is
        // added.
        left.grad = leaf.grad;
        left.hess = leaf.hess - K_EPSILON;
        left.count = leaf.count;
        for b in &hist[1..] {
            left.grad -= b.grad;
            left.hess -= b.hess;
            left.count = left.count.saturating_sub(bin_count(b.hess, count_factor));
        }
        first = 1;
        stopped = try_left(
            feature,
            0,
            left,
            leaf,
            rules,
            min_gain_shift,
            &mut scan_best,
        );
    }
    if !stopped {
        for (bin, b) in hist[..hist.len() - 1].iter().enumerate().skip(first) {
            if b.hess == 0.0 && b.grad == 0.0 {
                continue; // as in `scan_reverse`
            }
            left.grad += b.grad;
            left.hess += b.hess;
            left.count += bin_count(b.hess, count_factor);
            if try_left(
                feature,
                bin as u32,
                left,
                leaf,
                rules,
                min_gain_shift,
                &mut scan_best,
            ) {
                break;
            }
        }
    }
    keep_better(scan_best, min_gain_shift, best)
}

/// Evaluate the forward-scan candidate with `left` on the left; true when the scan must stop
/// (the right side has become too small).
fn try_left(
    feature: usize,
    threshold_bin: u32,
    left: SideSums,
    leaf: LeafSums,
    rules: &SplitRules,
    min_gain_shift: f64,
    scan_best: &mut Option<(f64, SplitInfo)>,
) -> bool {
    if left.count < rules.min_data_in_leaf || left.hess < rules.min_sum_hessian_in_leaf {
        return false;
    }
    let Some(right_count) = leaf.count.checked_sub(left.count) else {
        return true;
    };
    if right_count < rules.min_data_in_leaf {
        return true;
    }
    let right_hess = leaf.hess - left.hess;
    if right_hess < rules.min_sum_hessian_in_leaf {
        return true;
    }
    let right = SideSums {
        grad: leaf.grad - left.grad,
        hess: right_hess,
        count: right_count,
    };
    consider(
        feature,
        threshold_bin,
        leaf,
        left,
        right,
        rules,
        min_gain_shift,
        false,
        scan_best,
    );
    false
}
