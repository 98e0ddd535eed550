//! A minimal reader of the committed paper-sized LightGBM model files, for the compiled-inference
//! tests and benches only. It reads just what prediction needs from well-formed files (regression
//! objective, numerical and categorical splits). The crate's own, hardened reader
//! (`sampo_trees::lightgbm`) replaces it once merged.
#![allow(dead_code)] // each user (test binary, bench) uses part of it

use sampo_trees::{OutputTransform, Tree, TreeEnsemble};

fn numbers<T: std::str::FromStr>(value: &str) -> Vec<T>
where
    T::Err: std::fmt::Debug,
{
    value
        .split_whitespace()
        .map(|v| v.parse().expect("a number in a committed model file"))
        .collect()
}

/// Parse a LightGBM text model with identity output (`objective=regression`).
pub fn parse(text: &str) -> TreeEnsemble {
    let mut feature_names = Vec::new();
    let mut trees = Vec::new();
    let mut tree: Option<Tree> = None;
    for line in text.lines() {
        if line.starts_with("Tree=") {
            trees.extend(tree.take());
            let mut t = Tree::constant(0.0);
            t.cat_boundaries.clear();
            tree = Some(t);
            continue;
        }
        if line == "end of trees" {
            break;
        }
        let Some((key, value)) = line.split_once('=') else {
            continue;
        };
        match (key, tree.as_mut()) {
            ("feature_names", None) => {
                feature_names = value.split_whitespace().map(String::from).collect();
            }
            ("objective", None) => assert_eq!(value, "regression", "identity output only"),
            ("split_feature", Some(t)) => t.split_feature = numbers(value),
            ("threshold", Some(t)) => t.threshold = numbers(value),
            ("decision_type", Some(t)) => t.decision_type = numbers(value),
            ("left_child", Some(t)) => t.left_child = numbers(value),
            ("right_child", Some(t)) => t.right_child = numbers(value),
            ("leaf_value", Some(t)) => t.leaf_value = numbers(value),
            ("cat_boundaries", Some(t)) => t.cat_boundaries = numbers(value),
            ("cat_threshold", Some(t)) => t.cat_threshold = numbers(value),
            _ => {}
        }
    }
    trees.extend(tree.take());
    let n = feature_names.len();
    TreeEnsemble {
        trees,
        feature_names,
        feature_infos: vec!["none".into(); n],
        objective: "regression".into(),
        transform: OutputTransform::Identity,
        average_output: false,
    }
}

/// The committed paper-sized model with `features` (2 or 12) inputs.
pub fn paper_model(features: usize) -> TreeEnsemble {
    let path = format!(
        "{}/benches/data/paper_{features}f.txt",
        env!("CARGO_MANIFEST_DIR")
    );
    parse(&std::fs::read_to_string(&path).expect("committed model file"))
}

/// The committed input rows for the paper-sized model (row-major) and LightGBM's predictions.
pub fn paper_rows(features: usize) -> (Vec<f64>, Vec<f64>) {
    let path = format!(
        "{}/benches/data/paper_rows_{features}f.csv",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).expect("committed rows file");
    let mut rows = Vec::new();
    let mut predictions = Vec::new();
    for line in text.lines().skip(1) {
        let values: Vec<f64> = line
            .split(',')
            .map(|v| v.parse().expect("a number in the rows file"))
            .collect();
        assert_eq!(values.len(), features + 1);
        rows.extend_from_slice(&values[..features]);
        predictions.push(values[features]);
    }
    (rows, predictions)
}
