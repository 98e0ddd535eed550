//! Shared helpers: fixture paths and the CSV files the fixture script writes.

use std::path::PathBuf;

/// The LightGBM fixture models (each with `.txt`, `.input.csv`, `.pred.csv`).
pub const FIXTURES: [&str; 9] = [
    "regression_nan",
    "categorical",
    "zero_missing",
    "binary",
    "regression_sqrt",
    "poisson",
    "rf_average",
    "large_2f",
    "large_12f",
];

pub fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/lightgbm")
}

pub fn data_file(name: &str) -> PathBuf {
    data_dir().join(name)
}

/// Header and rows of a feature CSV (empty field = NaN).
pub fn read_features(name: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(data_file(name)).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|line| {
            line.split(',')
                .map(|f| {
                    if f.is_empty() {
                        f64::NAN
                    } else {
                        f.parse().unwrap()
                    }
                })
                .collect()
        })
        .collect();
    (header, rows)
}

/// LightGBM's `raw,pred` columns.
pub fn read_predictions(name: &str) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(data_file(name)).unwrap();
    text.lines()
        .skip(1)
        .map(|line| {
            let (raw, pred) = line.split_once(',').unwrap();
            (raw.parse().unwrap(), pred.parse().unwrap())
        })
        .collect()
}
