//! Shared helpers: seeded data generation and a small residual learner.

use rand::Rng;
use sampo_core::SampleRng;
use sampo_core::learned::{FeatureMatrix, Regressor};

/// The seed of every random draw in these tests.
pub const SEED: u64 = 0x5a3b_0c0d;

/// A seeded generator for stream `stream`.
pub fn rng(stream: u64) -> SampleRng {
    SampleRng::from_seed_u64(SEED ^ stream.wrapping_mul(0x9e37_79b9_7f4a_7c15))
}

/// `len` values uniform in `[-scale, scale]`, held for `hold` samples each (a random staircase,
/// a typical identification excitation).
pub fn staircase(rng: &mut SampleRng, len: usize, hold: usize, scale: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(len);
    while out.len() < len {
        let v = rng.random_range(-scale..=scale);
        for _ in 0..hold.min(len - out.len()) {
            out.push(v);
        }
    }
    out
}

/// Mean squared error.
pub fn mse(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64
}

/// Predictions of `model` on every row of `x`.
pub fn predict_all<R: Regressor>(model: &R, x: &FeatureMatrix) -> Vec<f64> {
    x.rows().map(|row| model.predict_row(row)).collect()
}

/// Piecewise-constant model of one feature: equal-width bins over `[lo, hi]`, a value per bin.
#[derive(Clone, Debug)]
pub struct Bins {
    pub num_features: usize,
    pub feature: usize,
    pub lo: f64,
    pub width: f64,
    pub values: Vec<f64>,
}

impl Regressor for Bins {
    fn num_features(&self) -> usize {
        self.num_features
    }
    fn predict_row(&self, row: &[f64]) -> f64 {
        let b = ((row[self.feature] - self.lo) / self.width).floor();
        let b = (b.max(0.0) as usize).min(self.values.len() - 1);
        self.values[b]
    }
}

/// A toy residual learner: for each feature, the mean target per equal-width bin; keeps the
/// feature with the smallest training error.
pub fn fit_bins(x: &FeatureMatrix, y: &[f64], bins: usize) -> Bins {
    let mut best: Option<(f64, Bins)> = None;
    for feature in 0..x.num_features() {
        let column: Vec<f64> = x.rows().map(|r| r[feature]).collect();
        let lo = column.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = column.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let width = ((hi - lo) / bins as f64).max(1e-12);
        let mut sums = vec![0.0; bins];
        let mut counts = vec![0usize; bins];
        let index = |v: f64| (((v - lo) / width).floor().max(0.0) as usize).min(bins - 1);
        for (&v, &t) in column.iter().zip(y) {
            sums[index(v)] += t;
            counts[index(v)] += 1;
        }
        let values: Vec<f64> = sums
            .iter()
            .zip(&counts)
            .map(|(s, &c)| if c > 0 { s / c as f64 } else { 0.0 })
            .collect();
        let model = Bins {
            num_features: x.num_features(),
            feature,
            lo,
            width,
            values,
        };
        let error = mse(&predict_all(&model, x), y);
        if best.as_ref().is_none_or(|(e, _)| error < *e) {
            best = Some((error, model));
        }
    }
    best.expect("at least one feature").1
}
