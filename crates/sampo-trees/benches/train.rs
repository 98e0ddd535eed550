//! Training speed: a paper-sized fit (64 trees, 256 leaves, max_depth 24) on 10k rows with 2 and
//! 12 features, and LightGBM's default settings on the 12-feature set.
//!
//! Run: `RAYON_NUM_THREADS=1 cargo bench -p sampo-trees --bench train` (one thread, as
//! `python3 scripts/lightgbm_train_timing.py 1` times LightGBM). On a shared machine the CPU time
//! of `cargo run --release -p sampo-trees --example train_timing` is the steadier figure.
#![allow(missing_docs)] // criterion's macros generate undocumented functions

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};

#[path = "common/train_data.rs"]
mod train_data;

fn bench_fit(c: &mut Criterion) {
    let mut group = c.benchmark_group("fit_10k_rows");
    group.sample_size(10);
    for (name, params, num_features) in train_data::cases() {
        let data = train_data::dataset(num_features);
        group.bench_function(name, |b| {
            b.iter(|| black_box(params.fit(black_box(&data)).expect("fit")))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_fit);
criterion_main!(benches);
