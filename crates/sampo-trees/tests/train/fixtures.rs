//! Loading the committed LightGBM fixtures (`tests/data/train/`, made by
//! `scripts/lightgbm_train_fixtures.py`).

use std::collections::HashMap;
use std::path::PathBuf;

use sampo_trees::train::{Dataset, GbdtParams};

fn dir(dataset: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/train")
        .join(dataset)
}

fn read(dataset: &str, file: &str) -> String {
    let path = dir(dataset).join(file);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A CSV with a header of feature names then `y`; an empty field is NaN.
pub fn load_csv(dataset: &str, file: &str) -> Dataset {
    let text = read(dataset, file);
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    assert_eq!(header.last(), Some(&"y"));
    let num_features = header.len() - 1;
    let mut features = Vec::new();
    let mut targets = Vec::new();
    for line in lines {
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(fields.len(), num_features + 1, "{file}: {line}");
        for f in &fields[..num_features] {
            features.push(if f.is_empty() {
                f64::NAN
            } else {
                f.parse().expect("number")
            });
        }
        targets.push(fields[num_features].parse().expect("target"));
    }
    Dataset::from_row_major(features, num_features, targets)
        .expect("valid fixture")
        .with_feature_names(header[..num_features].iter().copied())
        .expect("valid names")
}

fn key_values(text: &str) -> HashMap<String, String> {
    text.lines()
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.to_owned(), v.to_owned()))
        .collect()
}

/// The parameters LightGBM used, mapped onto [`GbdtParams`].
pub fn load_params(dataset: &str, case: &str) -> GbdtParams {
    let kv = key_values(&read(dataset, &format!("{case}.params.txt")));
    let get = |k: &str| -> &str { kv.get(k).unwrap_or_else(|| panic!("param {k}")) };
    let float = |k: &str| -> f64 { get(k).parse().expect("float param") };
    let int = |k: &str| -> usize { get(k).parse().expect("int param") };
    assert_eq!(get("objective"), "regression");
    assert_eq!(get("zero_as_missing"), "False");
    assert_eq!(get("feature_pre_filter"), "True");
    let max_depth: i64 = get("max_depth").parse().expect("int");
    GbdtParams {
        max_bin: int("max_bin"),
        min_data_in_bin: int("min_data_in_bin"),
        bin_construct_sample_cnt: int("bin_construct_sample_cnt"),
        num_leaves: int("num_leaves"),
        max_depth: (max_depth > 0).then_some(max_depth as usize),
        learning_rate: float("learning_rate"),
        n_estimators: int("num_iterations"),
        min_data_in_leaf: int("min_data_in_leaf"),
        min_sum_hessian_in_leaf: float("min_sum_hessian_in_leaf"),
        lambda_l2: float("lambda_l2"),
        min_gain_to_split: float("min_gain_to_split"),
        bagging_fraction: float("bagging_fraction"),
        bagging_freq: int("bagging_freq"),
        feature_fraction: float("feature_fraction"),
        seed: int("seed") as u64,
        early_stopping_rounds: None,
        use_missing: get("use_missing") == "True",
        boost_from_average: get("boost_from_average") == "True",
    }
}

/// LightGBM's held-out MSE.
pub fn lightgbm_mse(dataset: &str, case: &str) -> f64 {
    let kv = key_values(&read(dataset, &format!("{case}.result.txt")));
    assert!(kv["lightgbm_version"].starts_with("4."));
    kv["test_mse"].parse().expect("mse")
}

/// A number from `<case>.result.txt`.
pub fn result_value(dataset: &str, case: &str, key: &str) -> f64 {
    let kv = key_values(&read(dataset, &format!("{case}.result.txt")));
    kv[key].parse().expect("number")
}

/// A space-separated list of numbers from `<case>.result.txt`.
pub fn result_list(dataset: &str, case: &str, key: &str) -> Vec<f64> {
    let kv = key_values(&read(dataset, &format!("{case}.result.txt")));
    kv[key]
        .split(' ')
        .map(|v| v.parse().expect("number"))
        .collect()
}

/// LightGBM's held-out predictions.
pub fn lightgbm_predictions(dataset: &str, case: &str) -> Vec<f64> {
    read(dataset, &format!("{case}.pred.txt"))
        .lines()
        .map(|l| l.parse().expect("prediction"))
        .collect()
}

/// `split_feature` and `threshold` of tree `index` in LightGBM's model file.
pub fn lightgbm_tree_splits(dataset: &str, case: &str, index: usize) -> (Vec<u32>, Vec<f64>) {
    let text = read(dataset, &format!("{case}.model.txt"));
    let block = text
        .split(&format!("Tree={index}\n"))
        .nth(1)
        .expect("tree block");
    let block = block.split("\n\n").next().expect("block end");
    let kv = key_values(block);
    let features = kv["split_feature"]
        .split(' ')
        .map(|v| v.parse().expect("feature"))
        .collect();
    let thresholds = kv["threshold"]
        .split(' ')
        .map(|v| v.parse().expect("threshold"))
        .collect();
    (features, thresholds)
}

/// Mean squared error of `predictions` against the targets of `data`.
pub fn mse(predictions: &[f64], data: &Dataset) -> f64 {
    let sum: f64 = predictions
        .iter()
        .zip(data.targets())
        .map(|(p, y)| (p - y) * (p - y))
        .sum();
    sum / predictions.len() as f64
}
