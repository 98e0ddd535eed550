//! The least within-cluster sum of squares by exhaustive search: the reference the k-means DP
//! is tested against (unit tests and `scripts/ckmeans-eval`). Exponential in the input size.

/// The least within sum of squares over every assignment of `values` to `k` labels (each
/// used at least once): the exhaustive optimum, with no contiguity assumption.
pub fn brute_force(values: &[f64], k: usize) -> f64 {
    let n = values.len();
    let mut labels = vec![0usize; n];
    let mut best = f64::INFINITY;
    loop {
        let mut sum = vec![0.0; k];
        let mut count = vec![0usize; k];
        for (&v, &l) in values.iter().zip(&labels) {
            sum[l] += v;
            count[l] += 1;
        }
        if count.iter().all(|&c| c > 0) {
            let ss: f64 = values
                .iter()
                .zip(&labels)
                .map(|(&v, &l)| (v - sum[l] / count[l] as f64).powi(2))
                .sum();
            best = best.min(ss);
        }
        // Next assignment, as a base-k counter.
        let mut i = 0;
        loop {
            if i == n {
                return best;
            }
            labels[i] += 1;
            if labels[i] < k {
                break;
            }
            labels[i] = 0;
            i += 1;
        }
    }
}
