//! Training speed: a paper-sized fit (64 trees, 256 leaves, max_depth 24) on 10k rows with 2 and
//! 12 features, and LightGBM's default settings on the 12-feature set.
//!
//! Run: `cargo bench -p sampo-trees --bench train`.
#![allow(missing_docs)] // criterion's macros generate undocumented functions

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sampo_trees::train::{Dataset, GbdtParams};

const SEED: u64 = 7;
const ROWS: usize = 10_000;

/// `num_features` uniform features, a smooth nonlinear target of the first two plus noise.
fn dataset(num_features: usize) -> Dataset {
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

fn bench_fit(c: &mut Criterion) {
    let mut group = c.benchmark_group("fit_10k_rows");
    group.sample_size(10);
    for num_features in [2, 12] {
        let data = dataset(num_features);
        let paper = GbdtParams::paper();
        group.bench_function(format!("paper_{num_features}_features"), |b| {
            b.iter(|| black_box(paper.fit(black_box(&data)).expect("fit")))
        });
    }
    let data = dataset(12);
    let defaults = GbdtParams::default();
    group.bench_function("default_12_features", |b| {
        b.iter(|| black_box(defaults.fit(black_box(&data)).expect("fit")))
    });
    group.finish();
}

criterion_group!(benches, bench_fit);
criterion_main!(benches);
