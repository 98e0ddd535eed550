//! Per-feature bins over the model's unique thresholds, and the per-row codes the walk compares.
//!
//! For a feature with sorted unique thresholds `t[0] < ... < t[K-1]`, the bin of a value `x` is
//! the number of thresholds below it, `b(x) = #{j : t[j] < x}`. Then `x <= t[j]` exactly when
//! `b(x) <= j`, so every numerical split becomes an integer comparison on the bin. The bin is
//! found by a branch-free binary search ([`count_below`]), or, where it takes fewer steps, by a
//! [`BucketGrid`]: a uniform grid over the thresholds' range that narrows the search to a fixed
//! window of one to 16 thresholds, with the same exact result.
//! As in LightGBM's predictor, values with `|x| <= 1e-35` and NaN (outside missing type NaN)
//! compare as 0, so they are binned as 0.
//!
//! Missing values need per-node treatment (a node's missing type and default direction). A row
//! therefore carries one 16-bit *code* per *slot*, where a slot is a view of one feature:
//!
//! - normal values get `code = b(x) + 1` (in `1..=K+1`) in every view, and a node with threshold
//!   `t[j]` goes right when `code > j + 1`;
//! - a view for missing type Zero or NaN maps missing values to [`MISSING_LEFT`] (0, never
//!   greater than a threshold) or [`MISSING_RIGHT`] (`u16::MAX`, always greater), one view per
//!   default direction that the model uses;
//! - a categorical split gets its own slot holding its decision (0 left, 1 right).
//!
//! A leaf compares against [`NEVER_RIGHT`] and so stays where it is.

use crate::model::{Tree, ZERO_THRESHOLD};

/// Code of a missing value in a view whose nodes send missing values left.
pub(crate) const MISSING_LEFT: u16 = 0;
/// Code of a missing value in a view whose nodes send missing values right.
pub(crate) const MISSING_RIGHT: u16 = u16::MAX;
/// Threshold of a leaf: no code is greater, so a leaf's walk stays on the leaf.
pub(crate) const NEVER_RIGHT: u16 = u16::MAX;
/// A code as the walk stores it: the 16-bit code in the high half of a 32-bit word, so that one
/// comparison with a node's key (threshold in the high half, left child in the low half) says
/// whether the code is greater than the threshold: `code << 16 > thr << 16 | left` exactly when
/// `code > thr`.
pub(crate) type Code = u32;

/// The stored form of `code` (see [`Code`]).
#[inline(always)]
pub(crate) fn wide(code: u16) -> Code {
    Code::from(code) << 16
}

/// Most unique thresholds per feature: normal codes `1..=K+1` must stay below `u16::MAX`.
pub(crate) const MAX_THRESHOLDS: usize = u16::MAX as usize - 2;

/// Value-class flag: the value counts as zero (`|x| <= 1e-35`, NaN included, since LightGBM turns
/// NaN into 0 before that test); missing for missing type Zero.
pub(crate) const ZERO_FLAG: u8 = 1;
/// Value-class flag: the value is NaN.
pub(crate) const NAN_FLAG: u8 = 2;

/// The number of entries of the sorted `thresholds` that are `< x` (`x` not NaN), by a
/// branch-free binary search whose trip count depends only on `thresholds.len()`.
#[inline]
pub(crate) fn count_below(thresholds: &[f64], x: f64) -> usize {
    let mut size = thresholds.len();
    if size == 0 {
        return 0;
    }
    // Invariant: every index < lo is below x, every index >= lo + size is not.
    let mut lo = 0usize;
    while size > 1 {
        let half = size / 2;
        let mid = lo + half;
        lo = if thresholds[mid] < x { mid } else { lo };
        size -= half;
    }
    lo + usize::from(thresholds[lo] < x)
}

/// The value LightGBM compares for a numerical split and the value's class flags.
///
/// As in [`crate::model::numerical_goes_left`], NaN and every value with `|x| <= 1e-35` compare
/// as 0 (NaN only where its split's missing type is not NaN; the NaN view's missing code covers
/// the other case), so all of them fall into the bin of 0.
#[inline]
pub(crate) fn classify(x: f64) -> (f64, u8) {
    let nan = x.is_nan();
    let zero = nan || x.abs() <= ZERO_THRESHOLD;
    let x_num = if zero { 0.0 } else { x };
    (
        x_num,
        (u8::from(zero) * ZERO_FLAG) | (u8::from(nan) * NAN_FLAG),
    )
}

/// One numerical view of a feature: which value classes are missing in it, and their code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct NumericView {
    /// Class flags that make a value missing in this view (0 for missing type None).
    pub miss_mask: u8,
    /// Code of a missing value: [`MISSING_LEFT`] or [`MISSING_RIGHT`].
    pub miss_code: u16,
}

impl NumericView {
    /// The code of a value with bin `bin` and class flags `flags` in this view.
    #[inline]
    pub fn code(self, bin: usize, flags: u8) -> u16 {
        // bin <= MAX_THRESHOLDS, so bin + 1 fits and stays below u16::MAX.
        let normal = (bin + 1) as u16;
        if flags & self.miss_mask != 0 {
            self.miss_code
        } else {
            normal
        }
    }
}

/// The thresholds of one feature and the numerical views (slots) the model uses for it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FeatureBins {
    /// The feature index in a row.
    pub feature: usize,
    /// Sorted unique numerical thresholds of the feature.
    pub thresholds: Vec<f64>,
    /// The first slot of this feature's views; its views occupy consecutive slots.
    pub first_slot: usize,
    /// The views, in slot order.
    pub views: Vec<NumericView>,
    /// The fast exact bin lookup over `thresholds`.
    pub lookup: BinLookup,
}

/// A categorical split evaluated once per row into its own slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct CategoricalSlot {
    /// The feature index in a row.
    pub feature: usize,
    /// The tree holding the split (in the kept reference model).
    pub tree: usize,
    /// The split's internal node index in that tree.
    pub node: usize,
}

impl CategoricalSlot {
    /// The slot's code: 0 when the split sends `x` left, 1 when right.
    #[inline]
    pub fn code(self, trees: &[Tree], x: f64) -> u16 {
        u16::from(!trees[self.tree].goes_left(self.node, x))
    }
}

/// Everything needed to turn a row of feature values into its per-slot codes.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RowEncoder {
    /// Features with numerical splits, with their slots.
    pub features: Vec<FeatureBins>,
    /// Categorical splits, each with its own slot, after all numerical slots.
    pub categorical: Vec<CategoricalSlot>,
    /// The slot index of the first categorical slot.
    pub first_categorical_slot: usize,
    /// Total number of slots (codes per row).
    pub num_slots: usize,
}

impl RowEncoder {
    /// Write the codes of up to `L` rows (`rows`, row-major with `num_features` values each)
    /// into a group's lane-interleaved codes: slot `s` of row `l` goes to `codes[s * L + l]`.
    /// The rows' binary searches run in lockstep, so they overlap in the CPU.
    ///
    /// Features flagged in `skip` (one flag per entry of [`features`](Self::features), or empty
    /// for none) are left alone in the lockstep path: [`fill_shared`](Self::fill_shared) writes
    /// them for the whole block.
    #[inline]
    pub fn encode_group<const L: usize>(
        &self,
        trees: &[Tree],
        rows: &[f64],
        num_features: usize,
        codes: &mut [Code],
        skip: &[bool],
    ) {
        let n = rows.len() / num_features;
        if 2 * n < L {
            // Few rows (the batch's remainder): lockstep lanes would mostly search padding, so
            // each row is encoded on its own.
            for (lane, row) in rows.chunks_exact(num_features).enumerate() {
                self.encode_row::<L>(trees, row, lane, codes);
            }
            return;
        }
        for (f, bins) in self.features.iter().enumerate() {
            if skip.get(f) == Some(&true) {
                continue;
            }
            let mut x = [0.0; L];
            let mut flags = [0u8; L];
            for (lane, row) in rows.chunks_exact(num_features).enumerate() {
                (x[lane], flags[lane]) = classify(row[bins.feature]);
            }
            let bin = bins.lookup.count_below_lanes(&bins.thresholds, x);
            for (i, view) in bins.views.iter().enumerate() {
                let slot = &mut codes[(bins.first_slot + i) * L..][..n];
                for (lane, code) in slot.iter_mut().enumerate() {
                    *code = wide(view.code(bin[lane], flags[lane]));
                }
            }
        }
        for (i, cat) in self.categorical.iter().enumerate() {
            let slot = &mut codes[(self.first_categorical_slot + i) * L..][..n];
            for (code, row) in slot.iter_mut().zip(rows.chunks_exact(num_features)) {
                *code = wide(cat.code(trees, row[cat.feature]));
            }
        }
    }

    /// Flags in `shared` (one per entry of [`features`](Self::features)) the numerical features
    /// whose value has the same bits in every row of `rows` (row-major, `num_features` values
    /// each): an MPC batch shares the measured history and the forecast, and such a feature
    /// needs one bin search per block instead of one per row. Returns whether any is shared.
    pub fn find_shared(&self, rows: &[f64], num_features: usize, shared: &mut Vec<bool>) -> bool {
        shared.clear();
        let mut any = false;
        for bins in &self.features {
            let first = rows[bins.feature].to_bits();
            let same = rows
                .chunks_exact(num_features)
                .all(|row| row[bins.feature].to_bits() == first);
            shared.push(same);
            any |= same;
        }
        any
    }

    /// Writes the codes of the features flagged in `shared` (by [`find_shared`](Self::find_shared))
    /// into every lane of every group of `codes` (`groups` groups of `L` lanes): the value of
    /// `row`, which all rows share.
    pub fn fill_shared<const L: usize>(
        &self,
        row: &[f64],
        shared: &[bool],
        codes: &mut [Code],
        groups: usize,
    ) {
        let group_len = self.num_slots * L;
        for (bins, _) in self.features.iter().zip(shared).filter(|&(_, &s)| s) {
            let (x, flags) = classify(row[bins.feature]);
            let bin = bins.lookup.count_below(&bins.thresholds, x);
            for (i, view) in bins.views.iter().enumerate() {
                let code = wide(view.code(bin, flags));
                let offset = (bins.first_slot + i) * L;
                for group in codes.chunks_exact_mut(group_len).take(groups) {
                    group[offset..offset + L].fill(code);
                }
            }
        }
    }

    /// The codes of one row, in lane `lane` of a group's lane-interleaved codes (as
    /// [`encode_group`](Self::encode_group) writes them).
    #[inline]
    fn encode_row<const L: usize>(
        &self,
        trees: &[Tree],
        row: &[f64],
        lane: usize,
        codes: &mut [Code],
    ) {
        for bins in &self.features {
            let (x, flags) = classify(row[bins.feature]);
            let bin = bins.lookup.count_below(&bins.thresholds, x);
            for (i, view) in bins.views.iter().enumerate() {
                codes[(bins.first_slot + i) * L + lane] = wide(view.code(bin, flags));
            }
        }
        for (i, cat) in self.categorical.iter().enumerate() {
            codes[(self.first_categorical_slot + i) * L + lane] =
                wide(cat.code(trees, row[cat.feature]));
        }
    }
}

/// [`count_below`] for `L` values at once (the same fixed trip count for all).
#[inline]
pub(crate) fn count_below_lanes<const L: usize>(thresholds: &[f64], x: [f64; L]) -> [usize; L] {
    let mut size = thresholds.len();
    let mut lo = [0usize; L];
    if size == 0 {
        return lo;
    }
    while size > 1 {
        let half = size / 2;
        for (lo, &x) in lo.iter_mut().zip(&x) {
            let mid = *lo + half;
            *lo = if thresholds[mid] < x { mid } else { *lo };
        }
        size -= half;
    }
    for (lo, &x) in lo.iter_mut().zip(&x) {
        *lo += usize::from(thresholds[*lo] < x);
    }
    lo
}

/// Largest bucket grid per feature, as a multiple of its threshold count: at 8 the grid's `u16`
/// starts take 16 bytes per threshold (twice the thresholds' own), and on LightGBM's
/// quantile thresholds most buckets then hold at most one threshold (a one-entry window).
/// A grid only grows past one bucket per threshold where that makes the window smaller.
const MAX_BUCKETS_PER_THRESHOLD: usize = 8;
/// Largest bucket grid per feature (64 KiB of starts), whatever its threshold count.
const MAX_BUCKETS: usize = 1 << 15;
/// 2^52: adding it to a value in `[0, 2^51]` rounds the value to an integer in the low bits.
const ROUNDING_OFFSET: f64 = 4_503_599_627_370_496.0;
/// A bucket lookup (subtract, multiply, clamp twice, round, load a start) costs about as many
/// instructions as this many steps of the binary search it replaces.
const GRID_COST_STEPS: u32 = 2;

/// How a feature's bins are found: an exact count of the thresholds below a value, either by the
/// plain binary search or by a [`BucketGrid`] where it saves search steps.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum BinLookup {
    /// [`count_below`] over all thresholds: no gain from a grid (0 to a few thresholds, or
    /// thresholds so clustered that a bucket holds many of them).
    Search,
    /// A grid of buckets narrowing the search to a fixed window of thresholds.
    Grid(BucketGrid),
}

impl BinLookup {
    /// The lookup for the sorted unique `thresholds`: a [`BucketGrid`] of 1, 2, 4 or 8 buckets
    /// per threshold (the fewest that give its smallest window) when its window search plus the
    /// bucket computation take fewer steps than the plain search.
    pub fn new(thresholds: &[f64]) -> Self {
        let plain_steps = search_steps(thresholds.len());
        let mut best: Option<BucketGrid> = None;
        // From one bucket per threshold (at least two buckets), doubling.
        let mut buckets = thresholds.len().max(2);
        while buckets <= MAX_BUCKETS_PER_THRESHOLD * thresholds.len() && buckets <= MAX_BUCKETS {
            if let Some(grid) = BucketGrid::new(thresholds, buckets)
                && best
                    .as_ref()
                    .is_none_or(|b| grid.window.len() < b.window.len())
            {
                best = Some(grid);
            }
            buckets *= 2;
        }
        match best {
            Some(grid) if grid.window.steps() + GRID_COST_STEPS < plain_steps => Self::Grid(grid),
            _ => Self::Search,
        }
    }

    /// The number of `thresholds` (the ones this lookup was built for) below `x` (not NaN).
    #[inline]
    pub fn count_below(&self, thresholds: &[f64], x: f64) -> usize {
        match self {
            Self::Search => count_below(thresholds, x),
            Self::Grid(grid) => match grid.window {
                Window::W1 => grid.count_below::<1>(x),
                Window::W2 => grid.count_below::<2>(x),
                Window::W4 => grid.count_below::<4>(x),
                Window::W8 => grid.count_below::<8>(x),
                Window::W16 => grid.count_below::<16>(x),
            },
        }
    }

    /// Calls `f(i, count_below(x), tag)` with `(x, tag) = item(i)` for `i` in `0..n` (`x` not
    /// NaN), in order: the lookup kind and window are matched once for all items, not once per
    /// value, and the tag (anything the caller needs beside the count) is passed through. Plain
    /// index loops: iterator adapters here were not inlined (measured, callgrind).
    #[inline(always)]
    pub fn count_below_each<T>(
        &self,
        thresholds: &[f64],
        n: usize,
        item: impl Fn(usize) -> (f64, T),
        mut f: impl FnMut(usize, usize, T),
    ) {
        match self {
            Self::Search => {
                for i in 0..n {
                    let (x, tag) = item(i);
                    f(i, count_below(thresholds, x), tag);
                }
            }
            Self::Grid(grid) => match grid.window {
                Window::W1 => grid.count_below_each::<1, T>(n, item, f),
                Window::W2 => grid.count_below_each::<2, T>(n, item, f),
                Window::W4 => grid.count_below_each::<4, T>(n, item, f),
                Window::W8 => grid.count_below_each::<8, T>(n, item, f),
                Window::W16 => grid.count_below_each::<16, T>(n, item, f),
            },
        }
    }

    /// [`count_below`](Self::count_below) for `L` values at once.
    #[inline]
    pub fn count_below_lanes<const L: usize>(&self, thresholds: &[f64], x: [f64; L]) -> [usize; L] {
        match self {
            Self::Search => count_below_lanes(thresholds, x),
            Self::Grid(grid) => match grid.window {
                Window::W1 => grid.count_below_lanes::<L, 1>(x),
                Window::W2 => grid.count_below_lanes::<L, 2>(x),
                Window::W4 => grid.count_below_lanes::<L, 4>(x),
                Window::W8 => grid.count_below_lanes::<L, 8>(x),
                Window::W16 => grid.count_below_lanes::<L, 16>(x),
            },
        }
    }
}

/// Comparisons [`count_below`] makes on `n` thresholds: `ceil(log2 n)` halvings and a last test.
fn search_steps(n: usize) -> u32 {
    if n == 0 {
        0
    } else {
        n.next_power_of_two().trailing_zeros() + 1
    }
}

/// The window sizes a [`BucketGrid`] searches: powers of two, so the search's halvings are exact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Window {
    W1,
    W2,
    W4,
    W8,
    W16,
}

impl Window {
    /// The smallest window holding `occupancy` thresholds, if one does.
    fn holding(occupancy: usize) -> Option<Self> {
        match occupancy {
            0 | 1 => Some(Self::W1),
            2 => Some(Self::W2),
            3..=4 => Some(Self::W4),
            5..=8 => Some(Self::W8),
            9..=16 => Some(Self::W16),
            _ => None,
        }
    }

    /// Number of thresholds in the window.
    fn len(self) -> usize {
        match self {
            Self::W1 => 1,
            Self::W2 => 2,
            Self::W4 => 4,
            Self::W8 => 8,
            Self::W16 => 16,
        }
    }

    /// Comparisons [`count_below`] makes on the window.
    fn steps(self) -> u32 {
        search_steps(self.len())
    }
}

/// An exact bucket index over a feature's sorted unique thresholds `t[0] < ... < t[K-1]`.
///
/// A uniform grid of `B` buckets covers `[t[0], t[K-1]]`; the bucket of `x` is
/// `round(clamp((x - t[0]) * scale, 0, B - 1))` with `scale = (B - 1) / (t[K-1] - t[0])`.
/// Each step (a rounded subtraction, a rounded multiplication by `scale > 0`, a clamp, a
/// rounding to an integer) is monotone non-decreasing in `x`, so a threshold in a lower bucket
/// than `x`'s is `< x` and one in a higher bucket is `> x`. With `start[b]` the
/// number of thresholds whose bucket (by the same formula) is below `b`, the count below `x` is
/// `start[b]` plus the count below `x` among the thresholds of bucket `b`. Those lie in the
/// fixed window `t[start[b]..start[b] + W]` (`W` at least the fullest bucket's count), and the
/// window's other entries, from higher buckets or the `+inf` padding, are not below `x`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct BucketGrid {
    /// The first threshold.
    lo: f64,
    /// Buckets per unit of `x`: finite and positive.
    scale: f64,
    /// The last bucket index, `B - 1`, as a float.
    last_bucket_f64: f64,
    /// Per bucket, the number of thresholds in lower buckets (at most `K`, which fits 16 bits).
    start: Vec<u16>,
    /// The thresholds followed by `W` times `+inf`, so every window is in bounds.
    padded: Vec<f64>,
    /// The window size `W`.
    window: Window,
}

impl BucketGrid {
    /// The grid of `buckets` buckets over `thresholds` (sorted, unique, at most
    /// [`MAX_THRESHOLDS`]), or `None` when it cannot work: fewer than two buckets or more than
    /// [`MAX_BUCKETS`], fewer than two thresholds, a range or
    /// scale that is not finite (huge or subnormal ranges), or a bucket holding more thresholds
    /// than the largest window.
    pub fn new(thresholds: &[f64], buckets: usize) -> Option<Self> {
        if !(2..=MAX_BUCKETS).contains(&buckets) {
            return None;
        }
        let (&lo, &hi) = (thresholds.first()?, thresholds.last()?);
        // Rounding to the nearest bucket maps [lo, hi] onto 0..=buckets - 1.
        let scale = (buckets - 1) as f64 / (hi - lo);
        if thresholds.len() < 2
            || thresholds.len() > MAX_THRESHOLDS
            || !lo.is_finite()
            || !scale.is_finite()
            || scale <= 0.0
        {
            return None;
        }
        let mut grid = Self {
            lo,
            scale,
            last_bucket_f64: (buckets - 1) as f64,
            start: vec![0; buckets],
            padded: Vec::new(),
            window: Window::W1,
        };
        // Count per bucket, by the very formula lookups use, then turn counts into starts.
        let mut count = vec![0usize; buckets];
        for &t in thresholds {
            count[grid.bucket(t)] += 1;
        }
        grid.window = Window::holding(count.iter().copied().max().unwrap_or(0))?;
        let mut below = 0usize;
        for (start, &n) in grid.start.iter_mut().zip(&count) {
            // below <= thresholds.len() <= MAX_THRESHOLDS < u16::MAX
            *start = below as u16;
            below += n;
        }
        grid.padded = thresholds.to_vec();
        grid.padded
            .extend(std::iter::repeat_n(f64::INFINITY, grid.window.len()));
        Some(grid)
    }

    /// The bucket of `x` (not NaN).
    #[inline]
    fn bucket(&self, x: f64) -> usize {
        // `x - lo` and the product may round or overflow to +-inf: both stay monotone. The
        // clamps are plain selects (one `maxsd`/`minsd` each; NaN cannot occur), and adding
        // 2^52 to a value in [0, 2^51] rounds it to the nearest integer, which then sits in the
        // low mantissa bits: cheaper than a saturating float-to-int conversion, and as monotone.
        let v = (x - self.lo) * self.scale;
        let v = if v > 0.0 { v } else { 0.0 };
        let v = if v < self.last_bucket_f64 {
            v
        } else {
            self.last_bucket_f64
        };
        ((v + ROUNDING_OFFSET).to_bits() - ROUNDING_OFFSET.to_bits()) as usize
    }

    /// [`count_below`](Self::count_below) for `L` values at once.
    #[inline]
    fn count_below_lanes<const L: usize, const W: usize>(&self, x: [f64; L]) -> [usize; L] {
        let mut bin = [0; L];
        for (bin, &x) in bin.iter_mut().zip(&x) {
            *bin = self.count_below::<W>(x);
        }
        bin
    }

    /// [`BinLookup::count_below_each`] with window `W`.
    #[inline(always)]
    fn count_below_each<const W: usize, T>(
        &self,
        n: usize,
        item: impl Fn(usize) -> (f64, T),
        mut f: impl FnMut(usize, usize, T),
    ) {
        for i in 0..n {
            let (x, tag) = item(i);
            f(i, self.count_below::<W>(x), tag);
        }
    }

    /// The number of thresholds below `x` (not NaN), searching the window of size `W`.
    #[inline]
    fn count_below<const W: usize>(&self, x: f64) -> usize {
        let start = usize::from(self.start[self.bucket(x)]);
        start + count_below(&self.padded[start..][..W], x)
    }
}

/// The smallest `f64` greater than the finite or `-inf` value `x` (`f64::next_up` needs a newer
/// Rust than the workspace's minimum).
pub(crate) fn next_up(x: f64) -> f64 {
    if x.is_nan() || x == f64::INFINITY {
        return x;
    }
    if x == 0.0 {
        return f64::from_bits(1);
    }
    let bits = x.to_bits();
    if x > 0.0 {
        f64::from_bits(bits + 1)
    } else {
        f64::from_bits(bits - 1)
    }
}

/// The largest `f64` smaller than `x`.
pub(crate) fn next_down(x: f64) -> f64 {
    -next_up(-x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn linear_count(t: &[f64], x: f64) -> usize {
        t.iter().filter(|&&v| v < x).count()
    }

    /// Sorted unique thresholds, as `CompiledEnsemble::compile` makes them.
    fn sorted_unique(mut t: Vec<f64>) -> Vec<f64> {
        t.sort_by(f64::total_cmp);
        t.dedup_by(|a, b| a == b);
        t
    }

    /// Every threshold and its neighbours, midpoints, doubled and halved thresholds, zeros of
    /// both signs, infinities and the extreme finite values (NaN never reaches a lookup).
    fn probes(t: &[f64]) -> Vec<f64> {
        let mut x = vec![
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::MIN,
            f64::MAX,
            -0.0,
            0.0,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            f64::from_bits(1),
            -f64::from_bits(1),
            1e300,
            -1e300,
        ];
        for w in t.windows(2) {
            x.push(w[0] / 2.0 + w[1] / 2.0);
        }
        for &v in t {
            x.extend([v, next_up(v), next_down(v), v * 2.0, v * 0.5, -v]);
        }
        x.retain(|v| !v.is_nan());
        x
    }

    /// `lookup` counts like a linear scan on every value, one at a time and in lanes.
    fn assert_exact(lookup: &BinLookup, t: &[f64], xs: &[f64]) {
        for &x in xs {
            let expected = linear_count(t, x);
            assert_eq!(lookup.count_below(t, x), expected, "x={x:e} t={t:?}");
        }
        for chunk in xs.chunks(8) {
            let mut lanes = [0.0; 8];
            lanes[..chunk.len()].copy_from_slice(chunk);
            let got = lookup.count_below_lanes(t, lanes);
            for (&x, &got) in lanes.iter().zip(&got) {
                assert_eq!(got, linear_count(t, x), "lanes, x={x:e} t={t:?}");
            }
        }
    }

    /// Every grid of 2 to `8 K + 3` buckets that can be built, and the chosen lookup, are exact.
    fn assert_all_grids_exact(t: &[f64], extra: &[f64]) -> usize {
        let mut xs = probes(t);
        xs.extend(extra.iter().filter(|x| !x.is_nan()));
        let mut built = 0;
        for buckets in 2..=MAX_BUCKETS_PER_THRESHOLD * t.len() + 3 {
            if let Some(grid) = BucketGrid::new(t, buckets) {
                // The window holds every bucket's thresholds and stays in bounds.
                assert!(grid.start.windows(2).all(|w| w[0] <= w[1]));
                assert_eq!(grid.padded.len(), t.len() + grid.window.len());
                assert_exact(&BinLookup::Grid(grid), t, &xs);
                built += 1;
            }
        }
        assert_exact(&BinLookup::new(t), t, &xs);
        built
    }

    #[test]
    fn bucket_grids_match_a_linear_count() {
        let uneven = |k: usize| -> Vec<f64> {
            (0..k)
                .map(|i| {
                    let u = (i as f64 + 0.5) / k as f64;
                    3.0 * (u - 0.5) * (1.0 + 3.0 * u * u)
                })
                .collect()
        };
        let sets: Vec<Vec<f64>> = vec![
            vec![1.0, 2.0],
            vec![-0.0, 1.0, 2.0, 3.0],               // lo is -0.0
            vec![0.0, 0.25, 0.5, 3.0],               // lo is +0.0; x = -0.0 is a tie
            vec![-1.0, -0.0, 1e-300, 0.5, 1.0],      // zero and a tiny value
            vec![0.0, 0.5, 1.5, 2.5, 3.5, 7.5, 8.0], // halves: ties of the rounding
            vec![-1e300, -1.0, 0.0, 1.0, 1e300],     // x - lo overflows for huge x
            vec![0.0, 1e-300, 2e-300],               // scale near the largest floats
            (0..255).map(|i| i as f64 * 0.37 - 20.0).collect(),
            uneven(255),
            uneven(37),
        ];
        for t in sets {
            let t = sorted_unique(t);
            assert!(assert_all_grids_exact(&t, &[]) > 0, "no grid for {t:?}");
        }
    }

    #[test]
    fn bucket_grids_refuse_what_they_cannot_index() {
        assert_eq!(BucketGrid::new(&[], 4), None);
        assert_eq!(BucketGrid::new(&[1.0], 4), None);
        assert_eq!(BucketGrid::new(&[1.0, 2.0], 1), None);
        assert_eq!(BucketGrid::new(&[1.0, 2.0], MAX_BUCKETS + 1), None);
        // The range overflows to inf (scale 0), or is so small that the scale is inf.
        assert_eq!(BucketGrid::new(&[-f64::MAX, f64::MAX], 4), None);
        assert_eq!(BucketGrid::new(&[0.0, f64::from_bits(1)], 4), None);
        // Infinite thresholds.
        assert_eq!(BucketGrid::new(&[f64::NEG_INFINITY, 0.0, 1.0], 4), None);
        assert_eq!(BucketGrid::new(&[0.0, 1.0, f64::INFINITY], 4), None);
        // More than 16 thresholds in one bucket.
        let mut clustered: Vec<f64> = (0..40).map(|i| i as f64 * 1e-9).collect();
        clustered.push(1000.0);
        assert_eq!(BucketGrid::new(&clustered, 4 * clustered.len()), None);
        // Still exact through the plain search.
        for t in [
            clustered,
            vec![-f64::MAX, f64::MAX],
            vec![f64::NEG_INFINITY, 0.0, 1.0, f64::INFINITY],
        ] {
            assert_eq!(BinLookup::new(&t), BinLookup::Search);
            assert_exact(&BinLookup::new(&t), &t, &probes(&t));
        }
    }

    #[test]
    fn bin_lookup_uses_a_grid_where_it_saves_steps() {
        for t in [vec![], vec![1.0], vec![1.0, 2.0], vec![1.0, 2.0, 3.0, 4.0]] {
            assert_eq!(BinLookup::new(&t), BinLookup::Search, "{t:?}");
        }
        let uniform: Vec<f64> = (0..255).map(|i| i as f64 * 0.37 - 20.0).collect();
        match BinLookup::new(&uniform) {
            BinLookup::Grid(grid) => {
                assert!(grid.window.len() <= 2, "{:?}", grid.window);
                assert!(grid.start.len() <= MAX_BUCKETS_PER_THRESHOLD * uniform.len());
            }
            BinLookup::Search => panic!("no grid for uniform thresholds"),
        }
    }

    /// A threshold value: ordinary, spread over many magnitudes, a zero, huge, tiny or infinite.
    fn threshold_value() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => -1e3..1e3f64,
            2 => (-300i32..300, any::<bool>())
                .prop_map(|(e, neg)| if neg { -(10f64.powi(e)) } else { 10f64.powi(e) }),
            1 => prop_oneof![Just(0.0), Just(-0.0), Just(f64::MAX), Just(-f64::MAX)],
            1 => prop::num::f64::SUBNORMAL,
            1 => prop::num::f64::INFINITE,
            1 => (0u32..64).prop_map(|i| 1.0 + f64::from(i) * f64::EPSILON),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Random threshold sets (spread, clustered, with zeros, extremes and infinities) and
        /// random grid sizes: every grid that can be built counts exactly like a linear scan.
        #[test]
        fn bucket_grid_counts_exactly(
            t in prop::collection::vec(threshold_value(), 0..80),
            xs in prop::collection::vec(prop::num::f64::ANY, 0..64),
            buckets in 2usize..600,
        ) {
            let t = sorted_unique(t);
            let mut all = probes(&t);
            all.extend(xs.iter().filter(|x| !x.is_nan()));
            if let Some(grid) = BucketGrid::new(&t, buckets) {
                assert_exact(&BinLookup::Grid(grid), &t, &all);
            }
            assert_exact(&BinLookup::new(&t), &t, &all);
        }
    }

    #[test]
    fn count_below_matches_a_linear_count() {
        let t = [-3.0, -1.0, 0.0, 0.5, 2.0, 7.0, 7.5];
        for n in 0..=t.len() {
            let t = &t[..n];
            for x in [
                -10.0, -3.0, -2.0, -1.0, -0.0, 0.0, 0.25, 0.5, 1.0, 2.0, 7.0, 7.25, 7.5, 9.0,
            ] {
                let expected = t.iter().filter(|&&v| v < x).count();
                assert_eq!(count_below(t, x), expected, "n={n} x={x}");
            }
            assert_eq!(count_below(t, f64::INFINITY), n);
            assert_eq!(count_below(t, f64::NEG_INFINITY), 0);
        }
    }

    #[test]
    fn count_below_lanes_matches_count_below() {
        let t: Vec<f64> = (0..37).map(|i| (i as f64 - 18.0) * 0.25).collect();
        for n in 0..t.len() {
            let x = [-9.0, -4.5, -0.0, 0.1, 0.25, 4.5, 4.6, f64::INFINITY];
            let lanes = count_below_lanes(&t[..n], x);
            for (l, &v) in x.iter().enumerate() {
                assert_eq!(lanes[l], count_below(&t[..n], v), "n={n} x={v}");
            }
        }
    }

    #[test]
    fn next_up_and_down_step_one_ulp() {
        assert_eq!(next_up(1.0), 1.0 + f64::EPSILON);
        assert_eq!(next_down(1.0), 1.0 - f64::EPSILON / 2.0);
        assert_eq!(next_up(-0.0), f64::from_bits(1));
        assert!(next_down(0.0) < 0.0);
        assert_eq!(next_up(f64::NEG_INFINITY), f64::MIN);
        assert_eq!(next_up(f64::MAX), f64::INFINITY);
    }
}
