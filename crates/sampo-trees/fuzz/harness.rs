//! The checks the fuzz targets run on one input, shared with the stable regression test
//! (`tests/fuzz_corpus.rs` includes this file), so CI replays the committed corpus through the
//! checks the fuzzer ran. Each check returns whether the input read as a model (the test
//! requires that of the seeds named `valid-*`).

use sampo_trees::compiled::{CompileSettings, CompiledEnsemble, Workspace};
use sampo_trees::lightgbm::{read_model as read, write_model};

/// Any bytes give a model or a typed error, never a panic, a hang or a huge allocation. A model
/// that reads predicts finite values, and writing it is stable (write -> read -> write gives
/// the same text).
pub fn read_model(data: &[u8]) -> bool {
    let Ok(model) = read(data) else {
        return false;
    };
    let n = model.num_features();
    for value in [0.0, -0.5, 1.0, 3.0, 1e300, f64::NAN, -1e-36] {
        let row = vec![value; n];
        let prediction = model.predict(&row).expect("row has num_features values");
        assert!(
            prediction.is_finite(),
            "a valid model predicted {prediction}"
        );
    }
    if let Ok(text) = write_model(&model) {
        let again = read(text.as_bytes()).expect("a written model reads back");
        let text_again = write_model(&again).expect("a model that was written writes again");
        assert_eq!(
            text, text_again,
            "write -> read -> write is not byte-stable"
        );
    }
    true
}

/// A model that reads compiles or gives a typed error, never a panic; a compiled model
/// predicts bit for bit what the reference evaluator predicts, for every batch size (groups of
/// lanes, a padded last group, single-row tails) and for rows made of the model's own
/// thresholds, their neighbours, zeros, tiny values, NaN and infinities.
pub fn compile_predict(data: &[u8]) -> bool {
    let Ok(model) = read(data) else {
        return false;
    };
    let Ok(compiled) = CompiledEnsemble::compile(&model, &CompileSettings::default()) else {
        return true;
    };
    let n = model.num_features();
    if n == 0 {
        return true;
    }
    // Values that sit on, just beside and between the model's thresholds.
    let mut values = vec![
        0.0,
        -0.0,
        1e-36,
        -1e-36,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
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
            compiled
                .predict_batch(chunk, out, &mut ws)
                .expect("shapes match");
            for (j, &y) in out.iter().enumerate() {
                let e = expected[i * batch + j];
                assert!(
                    same(y, e),
                    "batch {batch} row {}: {y} vs {e}",
                    i * batch + j
                );
            }
            compiled
                .predict_batch_walk(chunk, out, &mut ws)
                .expect("shapes match");
            for (j, &y) in out.iter().enumerate() {
                let e = expected[i * batch + j];
                assert!(
                    same(y, e),
                    "walk, batch {batch} row {}: {y} vs {e}",
                    i * batch + j
                );
            }
        }
    }
    true
}
