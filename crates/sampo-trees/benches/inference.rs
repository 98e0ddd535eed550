//! Per-row inference time on paper-sized models (64 trees, 256 leaves): the reference evaluator,
//! the compiled walk and (2 features) the lookup table, at batch 1, 48, 50, 64 and 256 (the
//! paper's batch is 50; the others show that the walk's groups of ten rows do not favour it).
//!
//! Run: `cargo bench -p sampo-trees --bench inference`. Criterion reports time per batch and
//! throughput in rows/s (per-row time = batch time / batch size). The models are the committed
//! LightGBM files (`benches/data/paper_{2,12}f.txt`, made by `scripts/make_inference_models.py`)
//! and seeded random models of the same size; `scripts/time_lightgbm_predict.py` times LightGBM's
//! own predict on the same files and rows.
//!
//! On a shared machine, other processes inflate wall-clock samples; criterion's mean then
//! overstates the time. `python3 scripts/criterion_best.py` prints, per benchmark, the fastest
//! sample's time per row from criterion's saved samples (`target/criterion/*/new/sample.json`),
//! which such interruptions disturb least.
//! `python3 scripts/callgrind_inference.py [BENCH]` counts the instructions per row of one benchmark
//! (default `lightgbm_12f/compiled/50`) under callgrind, which the machine's load does not change.
#![allow(missing_docs)] // criterion_group! generates an undocumented public function

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use sampo_trees::TreeEnsemble;
use sampo_trees::compiled::{CompileSettings, CompiledEnsemble, TableStatus, Workspace};

#[path = "../tests/compiled/paper_files.rs"]
mod paper_files;
#[path = "../tests/compiled/random_model.rs"]
mod random_model;

const SEED: u64 = 0x5a3b_0c0d;
const BATCHES: [usize; 5] = [1, 48, 50, 64, 256];

/// Benchmark the reference, the compiled walk and (when built) the table on `model`, at every
/// batch size, cycling through `rows`.
fn bench_model(c: &mut Criterion, name: &str, model: &TreeEnsemble, rows: &[f64]) {
    let nf = model.num_features();
    let n_rows = rows.len() / nf;
    let compiled = CompiledEnsemble::compile(model, &CompileSettings::default()).unwrap();
    let mut group = c.benchmark_group(name);
    for batch in BATCHES {
        group.throughput(Throughput::Elements(batch as u64));
        let batches: Vec<&[f64]> = rows[..n_rows / batch * batch * nf]
            .chunks_exact(batch * nf)
            .collect();
        assert!(
            !batches.is_empty(),
            "{name}: {n_rows} rows, fewer than a batch of {batch}"
        );
        let mut out = vec![0.0; batch];
        let mut next = 0usize;
        group.bench_function(BenchmarkId::new("reference", batch), |b| {
            b.iter(|| {
                let input = batches[next % batches.len()];
                next += 1;
                for (row, y) in input.chunks_exact(nf).zip(out.iter_mut()) {
                    *y = model.predict_row(black_box(row));
                }
                black_box(&out);
            })
        });
        let mut ws = Workspace::for_model(&compiled);
        group.bench_function(BenchmarkId::new("compiled", batch), |b| {
            b.iter(|| {
                let input = batches[next % batches.len()];
                next += 1;
                compiled
                    .predict_batch_walk(black_box(input), &mut out, &mut ws)
                    .unwrap();
                black_box(&out);
            })
        });
        if let TableStatus::Built { .. } = compiled.table_status() {
            group.bench_function(BenchmarkId::new("table", batch), |b| {
                b.iter(|| {
                    let input = batches[next % batches.len()];
                    next += 1;
                    compiled
                        .predict_batch(black_box(input), &mut out, &mut ws)
                        .unwrap();
                    black_box(&out);
                })
            });
        }
    }
    group.finish();
}

/// The committed LightGBM models and seeded random models of the same size.
fn inference(c: &mut Criterion) {
    for nf in [2, 12] {
        let model = paper_files::paper_model(nf);
        let (rows, _) = paper_files::paper_rows(nf);
        bench_model(c, &format!("lightgbm_{nf}f"), &model, &rows);
    }
    for nf in [2, 12] {
        let model = random_model::random_model(SEED, &random_model::ModelSpec::paper(nf));
        let rows = random_model::random_rows(SEED, &model, 500);
        bench_model(c, &format!("random_{nf}f"), &model, &rows);
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1))
        .sample_size(100);
    targets = inference
}
criterion_main!(benches);
