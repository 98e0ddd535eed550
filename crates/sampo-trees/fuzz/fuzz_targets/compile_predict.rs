//! Fuzz the compiled evaluator: a model that reads must compile or give a typed error, never
//! panic; a compiled model must predict bit for bit what the reference evaluator predicts, for
//! every batch size (groups of lanes, a padded last group, single-row tails) and for rows made of
//! the model's own thresholds, their neighbours, zeros, tiny values, NaN and infinities.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sampo_trees::compiled::{CompileSettings, CompiledEnsemble, Workspace};
use sampo_trees::lightgbm::read_model;

fuzz_target!(|data: &[u8]| {
    let Ok(model) = read_model(data) else {
        return;
    };
    let Ok(compiled) = CompiledEnsemble::compile(&model, &CompileSettings::default()) else {
        return;
    };
    let n = model.num_features();
    if n == 0 {
        return;
    }
    // Values that sit on, just beside and between the model's thresholds.
    let mut values = vec![0.0, -0.0, 1e-36, -1e-36, f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    for tree in &model.trees {
        for &t in tree.threshold.iter().take(16) {
            if t.is_finite() {
                let ulp = f64::EPSILON * t.abs().max(f64::MIN_POSITIVE);
                values.extend([t, t + ulp, t - ulp, t.trunc(), -t]);
            }
        }
    }
    let rows_count = 37;
    let rows: Vec<f64> = (0..rows_count * n)
        .map(|i| values[(i * 7 + i / n) % values.len()])
        .collect();
    let expected: Vec<f64> = rows
        .chunks_exact(n)
        .map(|row| model.predict_row(row))
        .collect();
    let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
    let mut ws = Workspace::new();
    for batch in [1, 4, 5, 10, 13, 37] {
        let mut out = vec![0.0; batch];
        for (i, chunk) in rows.chunks(batch * n).enumerate() {
            let out = &mut out[..chunk.len() / n];
            compiled.predict_batch(chunk, out, &mut ws).expect("shapes match");
            for (j, &y) in out.iter().enumerate() {
                let e = expected[i * batch + j];
                assert!(same(y, e), "batch {batch} row {}: {y} vs {e}", i * batch + j);
            }
            compiled.predict_batch_walk(chunk, out, &mut ws).expect("shapes match");
            for (j, &y) in out.iter().enumerate() {
                let e = expected[i * batch + j];
                assert!(same(y, e), "walk, batch {batch} row {}: {y} vs {e}", i * batch + j);
            }
        }
    }
});
