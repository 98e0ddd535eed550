//! Seeded random ensembles in LightGBM's layout (numerical and categorical splits, every missing
//! type, both default directions, one-leaf trees, with and without statistics) and rows that hit
//! their thresholds exactly, one ulp off, and with NaN, zeros and odd categories.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sampo_trees::lightgbm::transform_for_objective;
use sampo_trees::model::ZERO_THRESHOLD;
use sampo_trees::{Tree, TreeEnsemble, TreeStats};

#[path = "../../shared/ulp.rs"]
mod ulp;
pub use ulp::{next_down, next_up};

pub const NUM_FEATURES: usize = 4;
/// Feature 3 holds categories; the others are numerical.
pub const CATEGORICAL_FEATURE: u32 = 3;

/// Thresholds shared between trees so that rows often sit exactly on one, including the bounds of
/// LightGBM's zero bin and 0 itself (tiny inputs count as 0 there).
const THRESHOLD_POOL: [f64; 10] = [
    0.0,
    -1e-36,
    -2.5,
    -1.0,
    -1.0000000180025095e-35,
    1.0000000180025095e-35,
    0.1,
    0.333_333_333_333_333_3,
    1.5,
    2.0,
];

fn random_tree(rng: &mut ChaCha8Rng) -> Tree {
    let num_leaves = if rng.random_bool(0.1) {
        1
    } else {
        rng.random_range(2..=24)
    };
    let internal = num_leaves - 1;
    let mut tree = Tree::constant(rng.random_range(-1.0..1.0));
    tree.leaf_value.clear();
    tree.stats = TreeStats::default();
    // Leaf-wise growth as LightGBM does it: splitting leaf l at step k makes node k, whose left
    // child is leaf l and right child the new leaf k + 1.
    let mut leaf_parent: Vec<Option<(usize, bool)>> = vec![None];
    for k in 0..internal {
        let leaf = rng.random_range(0..=k);
        if let Some((parent, is_left)) = leaf_parent[leaf] {
            let slot = if is_left {
                &mut tree.left_child[parent]
            } else {
                &mut tree.right_child[parent]
            };
            *slot = k as i32;
        }
        tree.left_child.push(!(leaf as i32));
        tree.right_child.push(!(k as i32 + 1));
        leaf_parent[leaf] = Some((k, true));
        leaf_parent.push(Some((k, false)));
        let feature = rng.random_range(0..NUM_FEATURES as u32);
        let missing: u8 = rng.random_range(0..3);
        let default_left = u8::from(rng.random_bool(0.5));
        tree.split_feature.push(feature);
        if feature == CATEGORICAL_FEATURE && rng.random_bool(0.7) {
            if tree.cat_boundaries.is_empty() {
                tree.cat_boundaries.push(0);
            }
            tree.threshold.push((tree.cat_boundaries.len() - 1) as f64);
            for _ in 0..rng.random_range(1..=2) {
                tree.cat_threshold.push(rng.random());
            }
            tree.cat_boundaries.push(tree.cat_threshold.len() as u32);
            tree.decision_type
                .push(1 | default_left << 1 | missing << 2);
        } else {
            let threshold = if rng.random_bool(0.5) {
                THRESHOLD_POOL[rng.random_range(0..THRESHOLD_POOL.len())]
            } else {
                rng.random_range(-3.0..3.0)
            };
            tree.threshold.push(threshold);
            tree.decision_type.push(default_left << 1 | missing << 2);
        }
    }
    tree.leaf_value = (0..num_leaves)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    if rng.random_bool(0.5) {
        let stats = &mut tree.stats;
        stats.split_gain = (0..internal)
            .map(|_| rng.random_range(0.0..100.0))
            .collect();
        stats.internal_value = (0..internal).map(|_| rng.random_range(-1.0..1.0)).collect();
        stats.internal_weight = (0..internal).map(|_| rng.random_range(0.0..50.0)).collect();
        stats.internal_count = (0..internal).map(|_| rng.random_range(0..1000)).collect();
        stats.leaf_weight = (0..num_leaves)
            .map(|_| rng.random_range(0.0..50.0))
            .collect();
        stats.leaf_count = (0..num_leaves).map(|_| rng.random_range(0..1000)).collect();
    }
    tree.stats.shrinkage = [1.0, 0.05, 0.1][rng.random_range(0..3)];
    tree
}

/// A random valid ensemble of `num_trees` trees.
pub fn random_ensemble(
    seed: u64,
    num_trees: usize,
    objective: &str,
    average_output: bool,
) -> TreeEnsemble {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let model = TreeEnsemble {
        trees: (0..num_trees).map(|_| random_tree(&mut rng)).collect(),
        feature_names: (0..NUM_FEATURES).map(|i| format!("feature_{i}")).collect(),
        feature_infos: (0..NUM_FEATURES)
            .map(|i| {
                if i as u32 == CATEGORICAL_FEATURE {
                    (0..64).map(|c| c.to_string()).collect::<Vec<_>>().join(":")
                } else {
                    "[-3:3]".to_string()
                }
            })
            .collect(),
        objective: objective.to_string(),
        transform: transform_for_objective(objective, 0).unwrap(),
        average_output,
    };
    model.validate().unwrap();
    model
}

/// Rows whose values sit on the model's thresholds, next to them, or are special.
pub fn random_rows(seed: u64, model: &TreeEnsemble, count: usize) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let thresholds: Vec<f64> = model
        .trees
        .iter()
        .flat_map(|t| t.threshold.iter().copied())
        .collect();
    let categories = [-1.0, -0.5, -0.0, 2.5, 31.0, 32.0, 63.9, 1e10, 2147483648.0];
    (0..count)
        .map(|_| {
            (0..NUM_FEATURES as u32)
                .map(|feature| match rng.random_range(0..10) {
                    0 => f64::NAN,
                    1 => [0.0, -0.0, 1e-36, -1e-36, ZERO_THRESHOLD, -ZERO_THRESHOLD]
                        [rng.random_range(0..6)],
                    _ if feature == CATEGORICAL_FEATURE => {
                        if rng.random_bool(0.8) {
                            f64::from(rng.random_range(0..70))
                        } else {
                            categories[rng.random_range(0..categories.len())]
                        }
                    }
                    2..=5 if !thresholds.is_empty() => {
                        let t = thresholds[rng.random_range(0..thresholds.len())];
                        [t, next_up(t), next_down(t)][rng.random_range(0..3)]
                    }
                    _ => rng.random_range(-3.5..3.5),
                })
                .collect()
        })
        .collect()
}
