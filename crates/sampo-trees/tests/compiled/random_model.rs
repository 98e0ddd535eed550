//! Seeded random tree ensembles and inputs for the compiled-inference tests and benches.
//!
//! Trees grow like LightGBM's: a split keeps the split leaf as the left child and appends a new
//! leaf on the right, so the arrays have LightGBM's numbering. Thresholds and inputs come from
//! small value sets so that ties with thresholds, zeros, infinities and NaN are frequent.
#![allow(dead_code)] // each user (test binary, bench) uses part of it

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sampo_trees::model::{CATEGORICAL_MASK, DEFAULT_LEFT_MASK, ZERO_THRESHOLD};
use sampo_trees::{MissingType, OutputTransform, Tree, TreeEnsemble};

#[path = "../shared/ulp.rs"]
mod ulp;
pub use ulp::{next_down, next_up};

/// What kind of random model to draw.
#[derive(Debug, Clone)]
pub struct ModelSpec {
    /// Number of input features.
    pub num_features: usize,
    /// Number of trees.
    pub num_trees: usize,
    /// Leaves per tree are drawn from `1..=max_leaves`, or exactly `max_leaves` when `full`.
    pub max_leaves: usize,
    /// Every tree has exactly `max_leaves` leaves.
    pub full: bool,
    /// Probability that a split is categorical.
    pub categorical: f64,
    /// Draw missing types Zero and NaN and random default directions (else None, default left).
    pub missing: bool,
    /// Probability of splitting the newest leaf (deep, chain-like trees) instead of a random one.
    pub deepen: f64,
    /// Leaves at this depth are not split further (0: no limit).
    pub max_depth: usize,
    /// Thresholds per feature: from a small tie-prone set (`None`) or a grid of this many
    /// quantile-like values (LightGBM's `max_bin` style).
    pub grid: Option<usize>,
    /// Draw the output transform and `average_output` at random (else identity, no average).
    pub random_output: bool,
}

impl ModelSpec {
    /// The paper's model size: 64 trees of 256 leaves, deep trees, numerical splits.
    pub fn paper(num_features: usize) -> Self {
        Self {
            num_features,
            num_trees: 64,
            max_leaves: 256,
            full: true,
            categorical: 0.0,
            missing: false,
            deepen: 0.3,
            max_depth: 24,
            grid: Some(255),
            random_output: false,
        }
    }
}

/// The small value set thresholds and inputs share, so that ties happen.
pub fn special_values() -> Vec<f64> {
    vec![
        -2.0,
        -1.0,
        -0.5,
        -ZERO_THRESHOLD,
        -1e-36,
        -0.0,
        0.0,
        1e-36,
        ZERO_THRESHOLD,
        1.0000000180025095e-35,
        0.5,
        1.0,
        2.0,
        3.0,
    ]
}

fn grid_value(rng: &mut ChaCha8Rng, feature: usize, grid: usize) -> f64 {
    let i = rng.random_range(0..grid);
    // Uneven spacing, different per feature.
    let u = (i as f64 + 0.5) / grid as f64;
    (feature as f64 + 1.0) * (u - 0.5) * (1.0 + 3.0 * u * u)
}

fn leaf_value(rng: &mut ChaCha8Rng) -> f64 {
    match rng.random_range(0..6) {
        0 => -0.0,
        1 => rng.random_range(-1e16..1e16), // big and small values make the sum order matter
        2 => rng.random_range(-1e-3..1e-3),
        _ => rng.random_range(-2.0..2.0),
    }
}

/// One random tree.
pub fn random_tree(rng: &mut ChaCha8Rng, spec: &ModelSpec) -> Tree {
    let leaves = if spec.full {
        spec.max_leaves
    } else {
        rng.random_range(1..=spec.max_leaves)
    };
    let mut tree = Tree::constant(leaf_value(rng));
    tree.cat_boundaries.clear();
    // parent[leaf] = (internal node, is_left) or None for the root leaf.
    let mut parent: Vec<Option<(usize, bool)>> = vec![None];
    let mut depth = vec![0usize];
    let values = special_values();
    while tree.num_leaves() < leaves {
        let newest = tree.num_leaves() - 1;
        let mut leaf = if rng.random_bool(spec.deepen) {
            newest
        } else {
            rng.random_range(0..tree.num_leaves())
        };
        if spec.max_depth > 0 {
            let open: Vec<usize> = (0..depth.len())
                .filter(|&l| depth[l] < spec.max_depth)
                .collect();
            if open.is_empty() {
                break;
            }
            if depth[leaf] >= spec.max_depth {
                leaf = open[rng.random_range(0..open.len())];
            }
        }
        depth[leaf] += 1;
        depth.push(depth[leaf]);
        let node = tree.num_internal();
        let new_leaf = tree.num_leaves();
        let feature = rng.random_range(0..spec.num_features);
        let categorical = rng.random_bool(spec.categorical);
        let mut dt = 0u8;
        let threshold;
        if categorical {
            dt |= CATEGORICAL_MASK;
            if tree.cat_boundaries.is_empty() {
                tree.cat_boundaries.push(0);
            }
            threshold = (tree.cat_boundaries.len() - 1) as f64;
            for _ in 0..rng.random_range(1..=3) {
                tree.cat_threshold.push(rng.random());
            }
            tree.cat_boundaries.push(tree.cat_threshold.len() as u32);
        } else {
            threshold = match spec.grid {
                Some(grid) => grid_value(rng, feature, grid),
                None => match rng.random_range(0..8) {
                    0 => rng.random_range(-3.0..3.0),
                    1 => [f64::INFINITY, f64::NEG_INFINITY][rng.random_range(0..2)],
                    _ => values[rng.random_range(0..values.len())],
                },
            };
        }
        if spec.missing {
            let missing =
                [MissingType::None, MissingType::Zero, MissingType::NaN][rng.random_range(0..3)];
            dt |= missing.to_bits();
            if rng.random_bool(0.5) {
                dt |= DEFAULT_LEFT_MASK;
            }
        } else {
            dt |= DEFAULT_LEFT_MASK;
        }
        tree.split_feature.push(feature as u32);
        tree.threshold.push(threshold);
        tree.decision_type.push(dt);
        tree.left_child.push(!(leaf as i32));
        tree.right_child.push(!(new_leaf as i32));
        if let Some((p, is_left)) = parent[leaf] {
            if is_left {
                tree.left_child[p] = node as i32;
            } else {
                tree.right_child[p] = node as i32;
            }
        }
        parent[leaf] = Some((node, true));
        parent.push(Some((node, false)));
        tree.leaf_value.push(leaf_value(rng));
    }
    if tree.cat_boundaries.is_empty() {
        tree.cat_threshold.clear();
    }
    tree
}

/// A random model drawn from `spec` with the generator seeded by `seed`.
pub fn random_model(seed: u64, spec: &ModelSpec) -> TreeEnsemble {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let trees = (0..spec.num_trees)
        .map(|_| random_tree(&mut rng, spec))
        .collect();
    let (transform, average_output) = if spec.random_output {
        let transform = match rng.random_range(0..4) {
            0 => OutputTransform::Identity,
            1 => OutputTransform::SignedSquare,
            2 => OutputTransform::Sigmoid { sigma: 0.7 },
            _ => OutputTransform::Exp,
        };
        (transform, rng.random_bool(0.3))
    } else {
        (OutputTransform::Identity, false)
    };
    TreeEnsemble {
        trees,
        feature_names: (0..spec.num_features).map(|f| format!("x{f}")).collect(),
        feature_infos: vec!["none".into(); spec.num_features],
        objective: "regression".into(),
        transform,
        average_output,
    }
}

/// `n` random rows for `model`: its thresholds and their neighbours, special values, NaN,
/// infinities, small integers (categories) and uniform values.
pub fn random_rows(seed: u64, model: &TreeEnsemble, n: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nf = model.num_features();
    let mut per_feature: Vec<Vec<f64>> = vec![special_values(); nf];
    for tree in &model.trees {
        for (i, &f) in tree.split_feature.iter().enumerate() {
            if tree.decision_type[i] & CATEGORICAL_MASK == 0 {
                let t = tree.threshold[i];
                per_feature[f as usize].extend([t, next_up(t), next_down(t)]);
            }
        }
    }
    (0..n * nf)
        .map(|i| {
            let f = i % nf;
            match rng.random_range(0..10) {
                0 => f64::NAN,
                1 => [f64::INFINITY, f64::NEG_INFINITY][rng.random_range(0..2)],
                2 => rng.random_range(0..100) as f64, // categories, some beyond the bitsets
                3 => rng.random_range(-1.0..70.0),
                4 => rng.random_range(-4.0..4.0),
                _ => per_feature[f][rng.random_range(0..per_feature[f].len())],
            }
        })
        .collect()
}
