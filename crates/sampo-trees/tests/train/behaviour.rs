//! Training behaviour: determinism, limits, early stopping, callbacks, missing values.

use std::ops::ControlFlow;

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sampo_trees::train::{Dataset, GbdtParams, Progress, StopReason};
use sampo_trees::{Tree, TreeEnsemble};

use crate::fixtures::{self, load_csv};

const SEED: u64 = 0x5a3d_0001;

/// A smooth 3-feature target with noise; NaN in feature 2 for a share `nan_share` of the rows.
fn synthetic(rows: usize, nan_share: f64, seed: u64) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut features = Vec::with_capacity(rows * 3);
    let mut targets = Vec::with_capacity(rows);
    for _ in 0..rows {
        let a: f64 = rng.random_range(-2.0..2.0);
        let b: f64 = rng.random_range(0.0..1.0);
        let c: f64 = rng.random_range(-1.0..1.0);
        let missing = rng.random::<f64>() < nan_share;
        features.extend([a, b, if missing { f64::NAN } else { c }]);
        let noise: f64 = rng.random_range(-0.1..0.1);
        targets.push(a.sin() + 2.0 * b * b + if missing { 3.0 } else { c } + noise);
    }
    Dataset::from_row_major(features, 3, targets).expect("valid")
}

fn predictions(model: &TreeEnsemble, data: &Dataset) -> Vec<f64> {
    (0..data.num_rows())
        .map(|i| model.predict_row(data.row(i)))
        .collect()
}

/// Depth of every leaf of `tree` (the root has depth 0).
fn leaf_depths(tree: &Tree) -> Vec<usize> {
    let mut depths = vec![0; tree.num_leaves()];
    let mut stack = vec![(0i32, 0usize)];
    if tree.num_internal() == 0 {
        return depths;
    }
    while let Some((node, depth)) = stack.pop() {
        for child in [
            tree.left_child[node as usize],
            tree.right_child[node as usize],
        ] {
            if child >= 0 {
                stack.push((child, depth + 1));
            } else {
                depths[!child as usize] = depth + 1;
            }
        }
    }
    depths
}

/// Runs `f` on a pool of `threads` threads (with the `parallel` feature; without it training
/// is sequential and `threads` has no effect).
fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    #[cfg(feature = "parallel")]
    {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
            .install(f)
    }
    #[cfg(not(feature = "parallel"))]
    {
        let _ = threads;
        f()
    }
}

#[test]
fn bit_identical_for_one_and_two_threads() {
    // friedman12 has 5000 x 12 cells: histograms are built in parallel at the top of each tree.
    let train = load_csv("friedman12", "train.csv");
    let params = GbdtParams {
        bagging_fraction: 0.8,
        bagging_freq: 2,
        feature_fraction: 0.75,
        seed: SEED,
        n_estimators: 30,
        ..GbdtParams::default()
    };
    let one = in_pool(1, || params.fit(&train).expect("fit"));
    let two = in_pool(2, || params.fit(&train).expect("fit"));
    let many = in_pool(4, || params.fit(&train).expect("fit"));
    assert_eq!(one, two);
    assert_eq!(one, many);
    let again = in_pool(2, || params.fit(&train).expect("fit"));
    assert_eq!(one, again);
    let other_seed = GbdtParams {
        seed: SEED + 1,
        ..params.clone()
    };
    assert_ne!(one, in_pool(2, || other_seed.fit(&train).expect("fit")));
}

#[test]
fn training_loss_equals_the_fitted_models_loss() {
    // The reported loss comes from the binned training path, the model's from thresholds on raw
    // values: they agree only if every threshold sends rows where the binning sent them.
    let train = load_csv("missing12", "train.csv");
    let params = GbdtParams {
        n_estimators: 20,
        num_leaves: 63,
        min_data_in_leaf: 5,
        ..GbdtParams::default()
    };
    let outcome = params.fit_with(&train, None, &mut ()).expect("fit");
    let model_loss = fixtures::mse(&predictions(&outcome.model, &train), &train);
    let reported = outcome.history.last().expect("history").train_loss;
    assert!(
        (model_loss - reported).abs() <= 1e-12 * reported,
        "{model_loss} vs {reported}"
    );
}

#[test]
fn limits_on_leaves_depth_and_rows_hold() {
    let data = synthetic(3000, 0.1, SEED);
    for (num_leaves, max_depth, min_data_in_leaf) in
        [(31, None, 20), (64, Some(4), 7), (8, Some(2), 50)]
    {
        let params = GbdtParams {
            num_leaves,
            max_depth,
            min_data_in_leaf,
            n_estimators: 10,
            ..GbdtParams::default()
        };
        let model = params.fit(&data).expect("fit");
        for tree in &model.trees {
            assert!(tree.num_leaves() <= num_leaves);
            assert!(
                tree.stats
                    .leaf_count
                    .iter()
                    .all(|&c| c as usize >= min_data_in_leaf)
            );
            assert_eq!(tree.stats.leaf_count.iter().sum::<u64>(), 3000);
            if let Some(depth) = max_depth {
                assert!(leaf_depths(tree).iter().all(|&d| d <= depth));
                assert!(tree.num_leaves() <= 1 << depth);
            }
        }
    }
}

#[test]
fn the_largest_leaf_budget_costs_only_what_trees_use() {
    // Histogram memory is allocated per grown leaf, not per allowed leaf.
    let data = synthetic(500, 0.0, SEED);
    let params = GbdtParams {
        num_leaves: 131_072,
        min_data_in_leaf: 1,
        n_estimators: 3,
        ..GbdtParams::default()
    };
    let model = params.fit(&data).expect("fit");
    assert!(model.trees.iter().all(|t| t.num_leaves() <= 500));
}

#[test]
fn nan_rows_learn_their_own_direction() {
    let data = synthetic(4000, 0.2, SEED);
    let params = GbdtParams {
        n_estimators: 60,
        ..GbdtParams::default()
    };
    let model = params.fit(&data).expect("fit");
    // NaN in feature 2 adds 3 to the target; c in [-1, 1] otherwise: a NaN row must not be
    // predicted like c = 0.
    let nan_row = model.predict_row(&[0.0, 0.5, f64::NAN]);
    let zero_row = model.predict_row(&[0.0, 0.5, 0.0]);
    let expected_nan = 0.5 + 3.0;
    assert!((nan_row - expected_nan).abs() < 0.3, "{nan_row}");
    assert!((zero_row - 0.5).abs() < 0.3, "{zero_row}");
    let nan_split = model
        .trees
        .iter()
        .flat_map(|t| t.split_feature.iter().zip(&t.decision_type))
        .any(|(&f, &dt)| f == 2 && (dt >> 2) & 3 == 2);
    assert!(nan_split, "splits on feature 2 have missing type NaN");
}

#[test]
fn constant_target_gives_one_constant_tree() {
    let data = Dataset::from_rows(&[[1.0], [2.0], [3.0], [4.0]], vec![2.5; 4]).expect("data");
    let outcome = GbdtParams::default()
        .fit_with(&data, None, &mut ())
        .expect("fit");
    assert_eq!(outcome.stop_reason, StopReason::NoSplits);
    assert_eq!(outcome.model.trees.len(), 1);
    assert_eq!(outcome.model.trees[0].num_leaves(), 1);
    assert_eq!(outcome.model.predict_row(&[10.0]), 2.5);
}

#[test]
fn early_stopping_keeps_the_best_iteration() {
    let train = synthetic(2000, 0.0, SEED);
    let valid = synthetic(1000, 0.0, SEED + 7);
    let params = GbdtParams {
        n_estimators: 2000,
        learning_rate: 0.3,
        num_leaves: 63,
        min_data_in_leaf: 2,
        early_stopping_rounds: Some(10),
        ..GbdtParams::default()
    };
    let outcome = params.fit_with(&train, Some(&valid), &mut ()).expect("fit");
    assert_eq!(outcome.stop_reason, StopReason::EarlyStopped);
    let best = outcome.best_iteration.expect("best");
    assert_eq!(outcome.model.trees.len(), best);
    assert_eq!(outcome.history.len(), best + 10);
    let losses: Vec<f64> = outcome
        .history
        .iter()
        .map(|p| p.valid_loss.expect("valid"))
        .collect();
    let min = losses.iter().copied().fold(f64::INFINITY, f64::min);
    assert_eq!(losses[best - 1], min);
    // The kept model has the best validation loss.
    let kept = fixtures::mse(&predictions(&outcome.model, &valid), &valid);
    assert!((kept - min).abs() <= 1e-12 * min);
}

/// `n_estimators` is an upper bound, not a reservation: a value far beyond what will run (here
/// `usize::MAX`, stopped by the callback) trains as a small one does. Before, the loop reserved
/// room for every tree and aborted ("capacity overflow").
#[test]
fn a_huge_tree_count_stopped_early_trains_without_reserving_it() {
    let data = synthetic(200, 0.0, SEED);
    let mut stop_after_three = |p: &Progress| {
        if p.iteration == 3 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    };
    let huge = GbdtParams {
        n_estimators: usize::MAX,
        ..GbdtParams::default()
    };
    let outcome = huge
        .fit_with(&data, None, &mut stop_after_three)
        .expect("fit");
    assert_eq!(outcome.stop_reason, StopReason::Callback);
    let three = GbdtParams {
        n_estimators: 3,
        ..GbdtParams::default()
    }
    .fit(&data)
    .expect("fit");
    assert_eq!(outcome.model.trees, three.trees);
}

#[test]
fn callback_sees_every_iteration_and_can_stop() {
    let data = synthetic(1000, 0.0, SEED);
    let mut seen: Vec<Progress> = Vec::new();
    let mut stop_after_five = |p: &Progress| {
        seen.push(*p);
        if p.iteration == 5 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    };
    let outcome = GbdtParams::default()
        .fit_with(&data, Some(&data), &mut stop_after_five)
        .expect("fit");
    assert_eq!(outcome.stop_reason, StopReason::Callback);
    assert_eq!(outcome.model.trees.len(), 5);
    assert_eq!(
        seen.iter().map(|p| p.iteration).collect::<Vec<_>>(),
        [1, 2, 3, 4, 5]
    );
    assert!(seen.windows(2).all(|w| w[1].train_loss < w[0].train_loss));
    // Validating on the training set reports the training loss.
    assert!(seen.iter().all(|p| p.valid_loss == Some(p.train_loss)));
    assert_eq!(seen, outcome.history);
}

#[test]
fn bin_construction_sample_is_seeded() {
    let data = synthetic(3000, 0.05, SEED);
    let params = GbdtParams {
        bin_construct_sample_cnt: 500,
        n_estimators: 10,
        ..GbdtParams::default()
    };
    let a = params.fit(&data).expect("fit");
    assert_eq!(a, params.fit(&data).expect("fit"));
    let full = GbdtParams {
        n_estimators: 10,
        ..GbdtParams::default()
    }
    .fit(&data)
    .expect("fit");
    assert_ne!(
        a, full,
        "a 500-row sample gives other bins than all 3000 rows"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Any small dataset trains without error into a well-formed, finite model.
    #[test]
    fn random_datasets_give_well_formed_models(
        rows in proptest::collection::vec(
            (
                prop_oneof![Just(f64::NAN), -1e3f64..1e3, Just(0.0), Just(1e300), Just(-1e300)],
                -5.0f64..5.0,
                prop_oneof![-1e6f64..1e6, Just(1e30), Just(-1e30)],
            ),
            1..120,
        ),
        num_leaves in 2usize..40,
        max_depth in proptest::option::of(1usize..6),
        min_data_in_leaf in 0usize..10,
        lambda_l2 in 0.0f64..5.0,
        max_bin in prop_oneof![2usize..6, 6usize..300],
        min_sum_hessian_in_leaf in prop_oneof![Just(0.0), Just(1e-3), 0.0f64..10.0],
    ) {
        let features: Vec<f64> = rows.iter().flat_map(|r| [r.0, r.1]).collect();
        let targets: Vec<f64> = rows.iter().map(|r| r.2).collect();
        let data = Dataset::from_row_major(features, 2, targets).expect("valid");
        let params = GbdtParams {
            num_leaves,
            max_depth,
            min_data_in_leaf,
            lambda_l2,
            max_bin,
            min_sum_hessian_in_leaf,
            min_data_in_bin: 1 + max_bin % 3,
            n_estimators: 8,
            ..GbdtParams::default()
        };
        let model = params.fit(&data).expect("fit");
        prop_assert!(!model.trees.is_empty());
        for tree in &model.trees {
            prop_assert!(tree.num_leaves() <= num_leaves);
            prop_assert_eq!(tree.split_feature.len(), tree.num_leaves() - 1);
            // Finite, or +inf for a split of the numbers from NaN (as LightGBM's).
            prop_assert!(tree.threshold.iter().all(|&t| t.is_finite() || t == f64::INFINITY));
            prop_assert!(tree.leaf_value.iter().all(|v| v.is_finite()));
            prop_assert!(tree.split_feature.iter().all(|&f| f < 2));
        }
        for i in 0..data.num_rows() {
            prop_assert!(model.predict_row(data.row(i)).is_finite());
        }
    }
}

/// LightGBM 4.7.0 (`GBDT::TrainOneIter`): when the first tree finds no split, it becomes the
/// constant mean target even without boost_from_average, so a model that cannot split still
/// predicts the mean, not 0 (`audit/trained_*.txt`: LightGBM's fits of the same CSV).
#[test]
fn without_boost_from_average_a_first_tree_without_splits_is_the_mean() {
    let lightgbm = |name: &str| {
        sampo_trees::lightgbm::read_model_file(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/data/lightgbm/audit")
                .join(name),
        )
        .unwrap()
    };
    let data = load_csv("friedman12", "train.csv");
    let no_average = GbdtParams {
        boost_from_average: false,
        ..GbdtParams::default()
    };
    let unsplittable = GbdtParams {
        min_data_in_leaf: 100_000,
        n_estimators: 3,
        ..no_average.clone()
    };
    let ours = unsplittable.fit(&data).unwrap();
    let theirs = lightgbm("trained_no_split_no_average.txt");
    assert_eq!(ours.trees.len(), 1);
    assert_eq!(ours.trees[0].num_leaves(), 1);
    assert_eq!(
        ours.trees[0].leaf_value[0].to_bits(),
        theirs.trees[0].leaf_value[0].to_bits(),
        "{} vs LightGBM's {}",
        ours.trees[0].leaf_value[0],
        theirs.trees[0].leaf_value[0]
    );
    // A constant target is predicted exactly.
    let constant = Dataset::from_rows(&[[1.0], [2.0], [3.0]], vec![2.5; 3]).unwrap();
    let model = GbdtParams {
        min_data_in_leaf: 1,
        ..no_average.clone()
    }
    .fit(&constant)
    .unwrap();
    assert_eq!(model.predict_row(&[2.0]), 2.5);
    // Ordinary trees without boost_from_average are LightGBM's, leaf for leaf.
    let ours = GbdtParams {
        n_estimators: 5,
        ..no_average
    }
    .fit(&data)
    .unwrap();
    let theirs = lightgbm("trained_no_average.txt");
    assert_eq!(ours.trees.len(), theirs.trees.len());
    for (a, b) in ours.trees.iter().zip(&theirs.trees) {
        assert_eq!(a.split_feature, b.split_feature);
        assert_eq!(a.leaf_value, b.leaf_value);
    }
}

/// A CSV of the audit fixtures: header, then rows (empty field = NaN).
fn audit_csv(name: &str) -> Vec<Vec<f64>> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/lightgbm/audit")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
    text.lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|f| {
                    if f.is_empty() {
                        f64::NAN
                    } else {
                        f.parse().unwrap()
                    }
                })
                .collect()
        })
        .collect()
}

/// Leaves of one or two rows (`min_data_in_leaf` 1, `min_data_in_bin` 1, the first 40 and 200
/// rows of an 8-feature Friedman-1 set, with and without NaN): LightGBM 4.7.0's trees
/// (`audit/tiny_*.txt`), node for node and leaf for leaf, and its predictions, bit for bit. Such
/// leaves keep the 2 * kEpsilon LightGBM adds to a leaf's hessian sum when it scans for a split;
/// without it, ties between features broke differently and leaf values differed in the last bits.
#[test]
fn trees_of_one_row_leaves_are_lightgbms() {
    for (csv, rows) in [("", 40), ("", 200), ("_nan", 40), ("_nan", 200)] {
        let name = format!("tiny_{rows}{csv}");
        let table = audit_csv(&format!("tiny_friedman{csv}.csv"));
        let features: Vec<f64> = table[..rows].iter().flat_map(|r| r[..8].to_vec()).collect();
        let targets = table[..rows].iter().map(|r| r[8]).collect();
        let data = Dataset::from_row_major(features, 8, targets).unwrap();
        let ours = GbdtParams {
            min_data_in_leaf: 1,
            min_data_in_bin: 1,
            n_estimators: 10,
            ..GbdtParams::default()
        }
        .fit(&data)
        .unwrap();
        let theirs = sampo_trees::lightgbm::read_model_file(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/data/lightgbm/audit")
                .join(format!("{name}.txt")),
        )
        .unwrap();
        assert_eq!(ours.trees.len(), theirs.trees.len(), "{name}");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for (i, (a, b)) in ours.trees.iter().zip(&theirs.trees).enumerate() {
            assert_eq!(a.split_feature, b.split_feature, "{name} tree {i}");
            assert_eq!(bits(&a.threshold), bits(&b.threshold), "{name} tree {i}");
            assert_eq!(a.decision_type, b.decision_type, "{name} tree {i}");
            assert_eq!(a.left_child, b.left_child, "{name} tree {i}");
            assert_eq!(a.right_child, b.right_child, "{name} tree {i}");
            assert_eq!(bits(&a.leaf_value), bits(&b.leaf_value), "{name} tree {i}");
        }
        assert!(
            ours.trees[0].stats.leaf_count.contains(&1),
            "{name}: one-row leaves"
        );
        let inputs = audit_csv(&format!("{name}.input.csv"));
        let expected = audit_csv(&format!("{name}.pred.csv"));
        assert_eq!(inputs.len(), expected.len());
        for (row, want) in inputs.iter().zip(&expected) {
            let got = ours.predict_row(row);
            assert_eq!(
                got.to_bits(),
                want[1].to_bits(),
                "{name}: {got} vs {}",
                want[1]
            );
        }
    }
}
