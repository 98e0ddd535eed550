//! The training benchmark's data and cases, shared by `benches/train.rs` (criterion, wall
//! clock) and `examples/train_timing.rs` (CPU time); `scripts/lightgbm_train_timing.py` builds
//! the same shape for LightGBM.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sampo_trees::train::{Dataset, GbdtParams};

const SEED: u64 = 7;
const ROWS: usize = 10_000;

/// 10k rows of `num_features` uniform features in [-1, 1], a smooth nonlinear target of the
/// first two plus a linear term in the others and noise.
pub fn dataset(num_features: usize) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let mut features = Vec::with_capacity(ROWS * num_features);
    let mut targets = Vec::with_capacity(ROWS);
    for _ in 0..ROWS {
        let row: Vec<f64> = (0..num_features)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let extra: f64 = row[2..]
            .iter()
            .enumerate()
            .map(|(i, x)| x / (i + 2) as f64)
            .sum();
        targets.push(
            0.9 * row[0]
                + (3.0 * row[1]).tanh()
                + 0.3 * (4.0 * row[0]).sin()
                + extra
                + rng.random_range(-0.05..0.05),
        );
        features.extend(row);
    }
    Dataset::from_row_major(features, num_features, targets).expect("valid")
}

/// The benchmark's cases: (name, parameters, number of features).
pub fn cases() -> [(&'static str, GbdtParams, usize); 3] {
    [
        ("paper_2_features", GbdtParams::paper(), 2),
        ("paper_12_features", GbdtParams::paper(), 12),
        ("default_12_features", GbdtParams::default(), 12),
    ]
}
