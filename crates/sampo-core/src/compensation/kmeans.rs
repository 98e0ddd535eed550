//! Optimal (exact) k-means of one-dimensional data: [`KMeans1d`].
//!
//! # Algorithm
//! In one dimension the optimal clusters are contiguous runs of the sorted values, so the
//! optimum is a dynamic programme over the sorted data (Wang and Song, *Ckmeans.1d.dp*, The R
//! Journal 3(2), 2011): `D[q][i]`, the least within-cluster sum of squares of the first `i + 1`
//! values in `q + 1` clusters, is `min_j D[q-1][j-1] + SS(j..=i)`. The sum of squares of a run
//! comes from prefix sums in O(1), and the best split `j` is non-decreasing in `i` (the cost
//! satisfies the quadrangle inequality), so each layer is solved by divide and conquer in
//! O(n log n): O(k n log n) in all, with `k x n` split indices kept for the backtrack. Equal
//! values are merged first (with their counts as weights), which makes quantised data such as
//! PWM duty cycles cheap. Ties between splits go to the smallest split index, so the result is
//! deterministic.
//!
//! # Why not the `ckmeans` crate
//! `ckmeans` 2.2.0 (Wang and Song's algorithm; MSRV 1.89, licence BlueOak-1.0.0) was evaluated
//! with `scripts/ckmeans-eval/run.sh` (a standalone crate, so sampo-core does not depend on it):
//! - **exactness**: on 1828 seeded random inputs (n <= 8, k <= 4, half on a coarse grid with
//!   repeated values) both `ckmeans` and [`KMeans1d`] reach the exhaustive optimum; on the
//!   wide-range input its docs name, `[-94906266, 0, 0, 1]` with k = 3, `ckmeans` returns a
//!   sum of squares of 0.5 where the optimum (which [`KMeans1d`] finds, equal values being
//!   merged) is 0;
//! - **speed** (k = 20, best of 5, two runs on the loaded 2-core machine): `ckmeans`
//!   21.8-25.8 ms against 25.5-32.9 ms here on 10^4 distinct values, 356-375 ms against
//!   342-343 ms on 10^5, and 233-273 ms against 1.8-1.9 ms on 10^5 values with 201 distinct
//!   ones (PWM-like quantised data, merged here);
//! - **dependencies**: `wasm-bindgen`, `js-sys`, `libc` and `fearless_simd` in every native
//!   build (not optional), a `cdylib` with a C interface, a `u8` cluster count.
//!
//! We keep our own DP: no new dependencies or licence in sampo-core's tree, exact on repeated
//! values, much faster on quantised inputs, and checked against the exhaustive optimum by the
//! unit tests below.
//!
//! Values are assigned to clusters online by the nearest centre (midpoint boundaries), which is
//! the partition an optimal clustering induces on its own data.

use crate::compensation::error::{CompensationError, CompensationResult, check_finite};

/// An optimal 1-D k-means clustering: the centres in increasing order, their counts and the
/// boundaries (midpoints between neighbouring centres) used to assign new values.
#[derive(Clone, Debug, PartialEq)]
pub struct KMeans1d {
    centers: Vec<f64>,
    counts: Vec<usize>,
    boundaries: Vec<f64>,
    within_ss: f64,
}

impl KMeans1d {
    /// The optimal clustering of `values` into `k` clusters (least within-cluster sum of
    /// squares).
    ///
    /// # Errors
    /// [`CompensationError::InvalidSetting`] if `k == 0`, [`CompensationError::NonFinite`] for a
    /// non-finite value, [`CompensationError::TooFewPoints`] if `values` has fewer than `k`
    /// distinct values.
    pub fn fit(values: &[f64], k: usize) -> CompensationResult<Self> {
        if k == 0 {
            return Err(crate::setting::InvalidSetting::new(
                "clusters",
                0usize,
                "must be at least 1",
            )
            .into());
        }
        check_finite("values", None, values)?;
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let (distinct, weights) = merge_equal(&sorted);
        let m = distinct.len();
        if m < k {
            return Err(CompensationError::TooFewPoints {
                what: "distinct values for k-means",
                needed: k,
                found: m,
            });
        }
        let sums = PrefixSums::new(&distinct, &weights);
        let runs = optimal_runs(&sums, m, k);
        let mut centers = Vec::with_capacity(k);
        let mut counts = Vec::with_capacity(k);
        let mut within_ss = 0.0;
        for &(start, end) in &runs {
            centers.push(sums.mean(start, end));
            counts.push(weights[start..=end].iter().sum());
            within_ss += sums.cost(start, end);
        }
        Ok(Self::with_counts(centers, counts, within_ss))
    }

    /// A clustering from given centres (e.g. loaded from a file): strictly increasing, finite.
    /// Counts are zero and the within-cluster sum of squares is NaN (unknown).
    ///
    /// # Errors
    /// [`CompensationError::TooFewPoints`] for no centre, [`CompensationError::NonFinite`] for a
    /// non-finite one, [`CompensationError::InvalidSetting`] if they are not increasing.
    pub fn from_centers(centers: Vec<f64>) -> CompensationResult<Self> {
        if centers.is_empty() {
            return Err(CompensationError::TooFewPoints {
                what: "cluster centres",
                needed: 1,
                found: 0,
            });
        }
        check_finite("centers", None, &centers)?;
        if let Some(w) = centers.windows(2).find(|w| w[1] <= w[0]) {
            return Err(crate::setting::InvalidSetting::new(
                "centers",
                w[1],
                "centres must be strictly increasing",
            )
            .into());
        }
        let counts = vec![0; centers.len()];
        Ok(Self::with_counts(centers, counts, f64::NAN))
    }

    fn with_counts(centers: Vec<f64>, counts: Vec<usize>, within_ss: f64) -> Self {
        let boundaries = centers.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
        Self {
            centers,
            counts,
            boundaries,
            within_ss,
        }
    }

    /// Number of clusters.
    pub fn len(&self) -> usize {
        self.centers.len()
    }

    /// Always `false`: a clustering has at least one cluster.
    pub fn is_empty(&self) -> bool {
        self.centers.is_empty()
    }

    /// The centres, increasing.
    pub fn centers(&self) -> &[f64] {
        &self.centers
    }

    /// Training values per cluster (zero for [`KMeans1d::from_centers`]).
    pub fn counts(&self) -> &[usize] {
        &self.counts
    }

    /// The least within-cluster sum of squares of the training values.
    pub fn within_ss(&self) -> f64 {
        self.within_ss
    }

    /// The cluster of `x`: the nearest centre (a value exactly between two centres goes to the
    /// upper one; NaN goes to cluster 0).
    #[inline]
    pub fn assign(&self, x: f64) -> usize {
        self.boundaries.partition_point(|&b| b <= x)
    }
}

/// Sorted values with runs of equal values merged: the distinct values and their counts.
fn merge_equal(sorted: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let mut distinct: Vec<f64> = Vec::new();
    let mut weights: Vec<usize> = Vec::new();
    for &v in sorted {
        match distinct.last() {
            Some(&last) if last == v => *weights.last_mut().expect("pushed together") += 1,
            _ => {
                distinct.push(v);
                weights.push(1);
            }
        }
    }
    (distinct, weights)
}

/// Weighted prefix sums of the centred values, for O(1) run costs.
struct PrefixSums {
    offset: f64,
    w: Vec<f64>,
    s1: Vec<f64>,
    s2: Vec<f64>,
}

impl PrefixSums {
    fn new(values: &[f64], weights: &[usize]) -> Self {
        // Centring keeps the sums of squares from cancelling catastrophically.
        let total: f64 = weights.iter().map(|&w| w as f64).sum();
        let offset = values
            .iter()
            .zip(weights)
            .map(|(&v, &w)| v * w as f64)
            .sum::<f64>()
            / total;
        let n = values.len();
        let (mut w, mut s1, mut s2) = (
            Vec::with_capacity(n + 1),
            Vec::with_capacity(n + 1),
            Vec::with_capacity(n + 1),
        );
        let (mut cw, mut c1, mut c2) = (0.0, 0.0, 0.0);
        w.push(0.0);
        s1.push(0.0);
        s2.push(0.0);
        for (&v, &wt) in values.iter().zip(weights) {
            let (x, wt) = (v - offset, wt as f64);
            cw += wt;
            c1 += wt * x;
            c2 += wt * x * x;
            w.push(cw);
            s1.push(c1);
            s2.push(c2);
        }
        Self { offset, w, s1, s2 }
    }

    /// Within sum of squares of the run `start..=end`.
    #[inline]
    fn cost(&self, start: usize, end: usize) -> f64 {
        let w = self.w[end + 1] - self.w[start];
        let s = self.s1[end + 1] - self.s1[start];
        let q = self.s2[end + 1] - self.s2[start];
        (q - s * s / w).max(0.0)
    }

    /// Weighted mean of the run `start..=end`.
    fn mean(&self, start: usize, end: usize) -> f64 {
        let w = self.w[end + 1] - self.w[start];
        self.offset + (self.s1[end + 1] - self.s1[start]) / w
    }
}

/// The optimal runs `(start, end)` (inclusive, increasing) of `m` distinct values in `k`
/// clusters.
fn optimal_runs(sums: &PrefixSums, m: usize, k: usize) -> Vec<(usize, usize)> {
    let mut prev: Vec<f64> = (0..m).map(|i| sums.cost(0, i)).collect();
    let mut cur = vec![f64::INFINITY; m];
    // split[q][i]: first index of the last run when the first i + 1 values form q + 1 runs.
    let mut split = vec![vec![0usize; m]; k];
    for q in 1..k {
        cur.fill(f64::INFINITY);
        let mut layer = Layer {
            sums,
            prev: &prev,
            cur: &mut cur,
            split: &mut split[q],
        };
        layer.solve(q, m - 1, q, m - 1);
        std::mem::swap(&mut prev, &mut cur);
    }
    let mut runs = Vec::with_capacity(k);
    let mut end = m - 1;
    for q in (0..k).rev() {
        let start = if q == 0 { 0 } else { split[q][end] };
        runs.push((start, end));
        if q > 0 {
            end = start - 1;
        }
    }
    runs.reverse();
    runs
}

/// One DP layer solved by divide and conquer over the monotone split index.
struct Layer<'a> {
    sums: &'a PrefixSums,
    prev: &'a [f64],
    cur: &'a mut [f64],
    split: &'a mut [usize],
}

impl Layer<'_> {
    /// Fills `cur[i]` and `split[i]` for `i` in `lo..=hi`, knowing the best split of each lies in
    /// `jlo..=jhi`.
    fn solve(&mut self, lo: usize, hi: usize, jlo: usize, jhi: usize) {
        if lo > hi {
            return;
        }
        let mid = lo + (hi - lo) / 2;
        let (mut best, mut best_j) = (f64::INFINITY, jlo);
        for j in jlo..=jhi.min(mid) {
            let c = self.prev[j - 1] + self.sums.cost(j, mid);
            if c < best {
                best = c;
                best_j = j;
            }
        }
        self.cur[mid] = best;
        self.split[mid] = best_j;
        if mid > lo {
            self.solve(lo, mid - 1, jlo, best_j);
        }
        self.solve(mid + 1, hi, best_j, jhi);
    }
}

/// The exhaustive optimum, shared with `scripts/ckmeans-eval`.
#[cfg(test)]
#[path = "kmeans_exhaustive.rs"]
mod exhaustive;

#[cfg(test)]
mod tests {
    use super::exhaustive::brute_force;
    use super::*;
    use crate::rng::SampleRng;
    use rand::Rng;

    #[test]
    fn matches_the_exhaustive_optimum_on_small_inputs() {
        let mut rng = SampleRng::from_seed_u64(0x6b6d_6561_6e73);
        for trial in 0..300 {
            let n = rng.random_range(1..=8usize);
            let k = rng.random_range(1..=n.min(4));
            // Half the trials on a coarse grid, so that equal values are merged.
            let values: Vec<f64> = (0..n)
                .map(|_| {
                    if trial % 2 == 0 {
                        rng.random_range(-5.0..5.0)
                    } else {
                        f64::from(rng.random_range(0..4i32))
                    }
                })
                .collect();
            let distinct = {
                let mut s = values.clone();
                s.sort_by(f64::total_cmp);
                s.dedup();
                s.len()
            };
            if distinct < k {
                assert!(KMeans1d::fit(&values, k).is_err());
                continue;
            }
            let fit = KMeans1d::fit(&values, k).unwrap();
            let exact = brute_force(&values, k);
            assert!(
                (fit.within_ss() - exact).abs() <= 1e-9 * (1.0 + exact),
                "trial {trial}: {values:?} k {k}: dp {} brute {exact}",
                fit.within_ss()
            );
            assert_eq!(fit.counts().iter().sum::<usize>(), n);
            // Every training value is nearest to its own cluster's centre.
            let ss: f64 = values
                .iter()
                .map(|&v| (v - fit.centers()[fit.assign(v)]).powi(2))
                .sum();
            assert!((ss - exact).abs() <= 1e-9 * (1.0 + exact));
        }
    }

    #[test]
    fn separated_groups_are_found_and_assigned() {
        let values = [1.0, 1.1, 0.9, 10.0, 10.2, 9.8, 20.0, 20.0, 5.0];
        let fit = KMeans1d::fit(&values, 4).unwrap();
        assert_eq!(fit.counts(), &[3, 1, 3, 2]);
        assert!((fit.centers()[0] - 1.0).abs() < 1e-12);
        assert!((fit.centers()[2] - 10.0).abs() < 1e-12);
        assert_eq!(fit.assign(-100.0), 0);
        assert_eq!(fit.assign(6.0), 1);
        assert_eq!(fit.assign(16.0), 3);
        assert_eq!(fit.assign(1e300), 3);
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        assert!(matches!(
            KMeans1d::fit(&[1.0, f64::NAN], 1),
            Err(CompensationError::NonFinite { index: 1, .. })
        ));
        assert!(matches!(
            KMeans1d::fit(&[1.0, 1.0, 2.0], 3),
            Err(CompensationError::TooFewPoints {
                needed: 3,
                found: 2,
                ..
            })
        ));
        assert!(KMeans1d::fit(&[1.0], 0).is_err());
        assert!(KMeans1d::from_centers(vec![1.0, 1.0]).is_err());
        assert!(KMeans1d::from_centers(vec![]).is_err());
        assert_eq!(
            KMeans1d::from_centers(vec![0.0, 2.0]).unwrap().assign(1.5),
            1
        );
    }
}
