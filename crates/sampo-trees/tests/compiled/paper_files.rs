//! The committed paper-sized LightGBM models (`benches/data/paper_{2,12}f.txt`, made by
//! `scripts/make_inference_models.py`), read with the crate's reader, and their input rows with
//! LightGBM's own predictions.
#![allow(dead_code)] // each user (test binary, bench) uses part of it

use sampo_trees::TreeEnsemble;
use sampo_trees::lightgbm::{read_feature_csv, read_model_file};

fn data_path(file: &str) -> String {
    format!("{}/benches/data/{file}", env!("CARGO_MANIFEST_DIR"))
}

/// The committed paper-sized model with `features` (2 or 12) inputs.
pub fn paper_model(features: usize) -> TreeEnsemble {
    let path = data_path(&format!("paper_{features}f.txt"));
    read_model_file(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The committed input rows for the paper-sized model (row-major) and LightGBM's predictions
/// (the `lightgbm_prediction` column).
pub fn paper_rows(features: usize) -> (Vec<f64>, Vec<f64>) {
    let model = paper_model(features);
    let path = data_path(&format!("paper_rows_{features}f.csv"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let rows = read_feature_csv(&text, &model.feature_names, true)
        .unwrap_or_else(|e| panic!("{path}: {e}"));
    let predictions = read_feature_csv(&text, &["lightgbm_prediction".to_string()], true)
        .unwrap_or_else(|e| panic!("{path}: {e}"));
    assert_eq!(rows.len(), predictions.len() * features, "{path}");
    (rows, predictions)
}
