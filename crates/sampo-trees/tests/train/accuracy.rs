//! Held-out accuracy against LightGBM 4.x on the same data and parameters.

use sampo_trees::TreeEnsemble;
use sampo_trees::train::{Dataset, GbdtParams};

use crate::fixtures::{self, load_csv, load_params};

/// Allowed relative excess of our held-out MSE over LightGBM's.
const MSE_TOLERANCE: f64 = 1.02;

fn predict(model: &TreeEnsemble, data: &Dataset) -> Vec<f64> {
    (0..data.num_rows())
        .map(|i| model.predict_row(data.row(i)))
        .collect()
}

struct Comparison {
    ours: f64,
    lightgbm: f64,
    max_prediction_gap: f64,
}

fn compare(dataset: &str, case: &str, params: &GbdtParams) -> (TreeEnsemble, Comparison) {
    let train = load_csv(dataset, "train.csv");
    let test = load_csv(dataset, "test.csv");
    let model = params.fit(&train).expect("fit");
    let ours = predict(&model, &test);
    let theirs = fixtures::lightgbm_predictions(dataset, case);
    assert_eq!(ours.len(), theirs.len());
    let comparison = Comparison {
        ours: fixtures::mse(&ours, &test),
        lightgbm: fixtures::lightgbm_mse(dataset, case),
        max_prediction_gap: ours
            .iter()
            .zip(&theirs)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max),
    };
    // The fixture's own MSE is consistent with its predictions.
    let recomputed = fixtures::mse(&theirs, &test);
    assert!((recomputed - comparison.lightgbm).abs() <= 1e-9 * comparison.lightgbm);
    eprintln!(
        "{dataset}/{case}: mse ours {:.6} lightgbm {:.6} ratio {:.4} max |pred gap| {:.3e}",
        comparison.ours,
        comparison.lightgbm,
        comparison.ours / comparison.lightgbm,
        comparison.max_prediction_gap
    );
    (model, comparison)
}

/// The same algorithm with the same rounding (single-precision labels and gradients) gives the
/// same trees, so on these fixtures every held-out prediction is bit-identical to LightGBM's.
fn assert_identical_predictions(c: &Comparison) {
    assert_eq!(
        c.max_prediction_gap, 0.0,
        "predictions differ from LightGBM's"
    );
}

fn assert_close(c: &Comparison) {
    assert!(
        c.ours <= MSE_TOLERANCE * c.lightgbm,
        "held-out MSE {} exceeds {MSE_TOLERANCE} x LightGBM's {}",
        c.ours,
        c.lightgbm
    );
}

/// Tree 0 splits on the same features at the same thresholds as LightGBM's (same bins, same
/// gains, same leaf-wise order) in its first `splits` nodes.
fn assert_first_tree_matches(model: &TreeEnsemble, dataset: &str, splits: usize) {
    let (features, thresholds) = fixtures::lightgbm_tree_splits(dataset, "default", 0);
    let tree = &model.trees[0];
    assert!(tree.split_feature.len() >= splits);
    assert_eq!(tree.split_feature[..splits], features[..splits]);
    for (ours, theirs) in tree.threshold[..splits].iter().zip(&thresholds[..splits]) {
        // LightGBM writes thresholds with 17 significant digits: bit-exact after parsing.
        assert_eq!(
            ours.to_bits(),
            theirs.to_bits(),
            "threshold {ours} vs {theirs}"
        );
    }
}

#[test]
fn dyn2_default_matches_lightgbm() {
    let params = load_params("dyn2", "default");
    assert_eq!(params, GbdtParams::default());
    let (model, c) = compare("dyn2", "default", &params);
    assert_close(&c);
    assert_identical_predictions(&c);
    assert_eq!(model.trees.len(), 100);
    assert_first_tree_matches(&model, "dyn2", 30);
}

#[test]
fn dyn2_paper_preset_matches_lightgbm() {
    let params = load_params("dyn2", "paper");
    assert_eq!(params, GbdtParams::paper());
    let (model, c) = compare("dyn2", "paper", &params);
    assert_close(&c);
    assert_identical_predictions(&c);
    assert_eq!(model.trees.len(), 64);
    assert!(model.trees.iter().all(|t| t.num_leaves() <= 256));
}

#[test]
fn friedman12_default_matches_lightgbm() {
    let params = load_params("friedman12", "default");
    let (model, c) = compare("friedman12", "default", &params);
    assert_close(&c);
    assert_identical_predictions(&c);
    assert_first_tree_matches(&model, "friedman12", 30);
}

#[test]
fn missing12_with_nan_features_matches_lightgbm() {
    let params = load_params("missing12", "default");
    assert_eq!(params.lambda_l2, 1.0);
    let (model, c) = compare("missing12", "default", &params);
    assert_close(&c);
    // Same trees as LightGBM's; a few leaf values differ in the last bit.
    assert!(
        c.max_prediction_gap <= 1e-12,
        "gap {}",
        c.max_prediction_gap
    );
    assert_first_tree_matches(&model, "missing12", 62);
}

#[test]
fn friedman12_bagging_matches_lightgbm_over_seeds() {
    // Our random streams differ from LightGBM's, so compare the held-out MSE averaged over the
    // same seeds on both sides.
    let params = load_params("friedman12", "bagging");
    assert!(params.bagging_fraction < 1.0 && params.feature_fraction < 1.0);
    let seeds = fixtures::result_list("friedman12", "bagging", "seeds");
    let lightgbm = fixtures::result_value("friedman12", "bagging", "test_mse_seed_mean");
    let train = load_csv("friedman12", "train.csv");
    let test = load_csv("friedman12", "test.csv");
    let mut ours = Vec::new();
    for &seed in &seeds {
        let model = GbdtParams {
            seed: seed as u64,
            ..params.clone()
        }
        .fit(&train)
        .expect("fit");
        ours.push(fixtures::mse(&predict(&model, &test), &test));
    }
    let mean = ours.iter().sum::<f64>() / ours.len() as f64;
    eprintln!(
        "friedman12/bagging: mse per seed {ours:?}, mean {mean:.6}, lightgbm mean {lightgbm:.6}"
    );
    assert!(
        mean <= MSE_TOLERANCE * lightgbm,
        "seed-averaged MSE {mean} exceeds {MSE_TOLERANCE} x LightGBM's {lightgbm}"
    );
}
