//! Gradient/hessian histograms per leaf and feature, with the sibling-subtraction trick.

use super::binning::BinnedData;

/// With the `parallel` feature, leaves smaller than this many (row x feature) cells are summed on
/// one thread: below it the
/// fork-join overhead outweighs the work. Any value gives identical results, because each
/// feature's histogram is always summed sequentially in row order.
#[cfg(feature = "parallel")]
const PARALLEL_MIN_CELLS: usize = 1 << 15;

/// Sum of gradients and hessians of the rows that fall into one bin.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct BinStats {
    /// Sum of gradients.
    pub(crate) grad: f64,
    /// Sum of hessians.
    pub(crate) hess: f64,
}

/// Where each feature's bins start in a leaf histogram (one flat buffer per leaf).
#[derive(Debug, Clone)]
pub(crate) struct HistogramLayout {
    offsets: Vec<usize>,
}

impl HistogramLayout {
    pub(crate) fn new(data: &BinnedData) -> Self {
        let mut offsets = Vec::with_capacity(data.mappers.len() + 1);
        let mut total = 0;
        offsets.push(0);
        for m in &data.mappers {
            total += m.num_bins();
            offsets.push(total);
        }
        Self { offsets }
    }

    /// Total bins over all features: the length of one leaf histogram.
    pub(crate) fn total_bins(&self) -> usize {
        self.offsets[self.offsets.len() - 1]
    }

    /// The bins of feature `f` within a leaf histogram.
    #[inline]
    pub(crate) fn feature<'h>(&self, hist: &'h [BinStats], f: usize) -> &'h [BinStats] {
        &hist[self.offsets[f]..self.offsets[f + 1]]
    }
}

/// Fill the histograms of the `features` for the rows `rows`, whose gradients and hessians are
/// `grad[k]`, `hess[k]` for `rows[k]` (gathered in row order, as LightGBM's ordered gradients).
/// Bins of other features are left untouched.
pub(crate) fn build(
    data: &BinnedData,
    layout: &HistogramLayout,
    features: &[usize],
    rows: &[u32],
    grad: &[f64],
    hess: &[f64],
    hist: &mut [BinStats],
) {
    debug_assert_eq!(rows.len(), grad.len());
    debug_assert_eq!(rows.len(), hess.len());
    let fill = |f: usize, out: &mut [BinStats]| {
        out.fill(BinStats::default());
        let bins = data.feature_bins(f);
        for ((&row, &g), &h) in rows.iter().zip(grad).zip(hess) {
            let cell = &mut out[bins[row as usize] as usize];
            cell.grad += g;
            cell.hess += h;
        }
    };
    // Split the flat histogram into one disjoint slice per used feature.
    let mut parts: Vec<(usize, &mut [BinStats])> = Vec::with_capacity(features.len());
    let mut rest = hist;
    let mut start = 0;
    for &f in features {
        let (from, to) = (layout.offsets[f], layout.offsets[f + 1]);
        let (_, tail) = rest.split_at_mut(from - start);
        let (part, tail) = tail.split_at_mut(to - from);
        parts.push((f, part));
        rest = tail;
        start = to;
    }
    #[cfg(feature = "parallel")]
    if features.len() > 1 && rows.len() * features.len() >= PARALLEL_MIN_CELLS {
        use rayon::prelude::*;
        parts.into_par_iter().for_each(|(f, out)| fill(f, out));
        return;
    }
    for (f, out) in parts {
        fill(f, out);
    }
}

/// Recompute the most frequent bin of feature `f` as the leaf's sums minus every other bin, as
/// LightGBM's `FixHistogram` does (its histograms leave that bin out), so that rounding agrees.
pub(crate) fn fix_most_freq_bin(
    layout: &HistogramLayout,
    f: usize,
    most_freq: usize,
    grad_sum: f64,
    hess_sum: f64,
    hist: &mut [BinStats],
) {
    let bins = &mut hist[layout.offsets[f]..layout.offsets[f + 1]];
    let mut fixed = BinStats {
        grad: grad_sum,
        hess: hess_sum,
    };
    for (i, b) in bins.iter().enumerate() {
        if i != most_freq {
            fixed.grad -= b.grad;
            fixed.hess -= b.hess;
        }
    }
    bins[most_freq] = fixed;
}

/// `larger = parent - smaller`, bin by bin, for the `features` (the parent is overwritten).
pub(crate) fn subtract(
    layout: &HistogramLayout,
    features: &[usize],
    parent_to_larger: &mut [BinStats],
    smaller: &[BinStats],
) {
    for &f in features {
        let range = layout.offsets[f]..layout.offsets[f + 1];
        for (p, s) in parent_to_larger[range.clone()]
            .iter_mut()
            .zip(&smaller[range])
        {
            p.grad -= s.grad;
            p.hess -= s.hess;
        }
    }
}
