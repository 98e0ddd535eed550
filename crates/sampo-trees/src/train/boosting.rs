//! The boosting loop: gradients, bagging, feature subsets, tree growth, scores, early stopping.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::binning::{BinnedData, ZERO_THRESHOLD};
use super::callback::{FitOutcome, Progress, StopReason, TrainCallback};
use super::error::{Result, TrainError};
use super::grower::{GrowInput, Grower, GrownTree, TreeLimits};
use super::histogram::HistogramLayout;
use super::split::{K_EPSILON, SplitRules};
use super::{Dataset, GbdtParams};
use crate::model::{DEFAULT_LEFT_MASK, OutputTransform, Tree, TreeEnsemble, TreeStats};

/// ChaCha stream of the bin-construction row sample.
pub(crate) const STREAM_BIN_SAMPLE: u64 = 1;
/// ChaCha stream of the bagging draws.
const STREAM_BAGGING: u64 = 2;
/// ChaCha stream of the per-tree feature subsets.
const STREAM_FEATURES: u64 = 3;
/// Most trees whose room is reserved before the loop; beyond, the vectors grow as trees come.
const MAX_RESERVED_TREES: usize = 1 << 12;

/// Fit `params` to `train`, reporting to `callback` and early-stopping on `valid`.
pub(crate) fn fit(
    params: &GbdtParams,
    train: &Dataset,
    valid: Option<&Dataset>,
    callback: &mut dyn TrainCallback,
) -> Result<FitOutcome> {
    params.validate()?;
    if let Some(v) = valid
        && v.num_features() != train.num_features()
    {
        return Err(TrainError::ValidationFeatureCount {
            expected: train.num_features(),
            found: v.num_features(),
        });
    }
    if params.early_stopping_rounds.is_some() && valid.is_none() {
        return Err(TrainError::EarlyStoppingWithoutValidation);
    }

    let data = BinnedData::new(train, params);
    let layout = HistogramLayout::new(&data);
    let usable: Vec<usize> = (0..data.mappers.len())
        .filter(|&f| !data.mappers[f].is_trivial())
        .collect();
    let n = data.num_rows();
    let targets = train.targets();
    // LightGBM stores labels in single precision (`label_t`); gradients use the rounded labels.
    let labels: Vec<f64> = targets.iter().map(|&y| f64::from(y as f32)).collect();

    let mut init_score = 0.0;
    if params.boost_from_average {
        let mean = mean(&labels);
        if mean.abs() > K_EPSILON {
            init_score = mean;
        }
    }
    let mut scores = vec![init_score; n];
    let mut valid_scores = vec![init_score; valid.map_or(0, Dataset::num_rows)];
    let mut grad = vec![0.0; n];
    // L2 loss: the hessian of every row is 1.
    let hess = vec![1.0; n];

    let mut bag_rng = ChaCha8Rng::seed_from_u64(params.seed);
    bag_rng.set_stream(STREAM_BAGGING);
    let mut feature_rng = ChaCha8Rng::seed_from_u64(params.seed);
    feature_rng.set_stream(STREAM_FEATURES);
    let all_rows: Vec<u32> = (0..n as u32).collect();
    let mut bag: Vec<u32> = Vec::new();
    let mut in_bag = vec![true; n];
    let mut features = usable.clone();

    let rules = SplitRules {
        min_data_in_leaf: params.min_data_in_leaf,
        min_sum_hessian_in_leaf: params.min_sum_hessian_in_leaf,
        lambda_l2: params.lambda_l2,
        min_gain_to_split: params.min_gain_to_split,
    };
    let limits = TreeLimits {
        num_leaves: params.num_leaves,
        max_depth: params.max_depth,
    };
    let mut grower = Grower::default();
    // Reserved up to a bound: `n_estimators` may be far more than will run (early stopping, a
    // callback that stops), and reserving it all would abort on a huge value.
    let reserve = params.n_estimators.min(MAX_RESERVED_TREES);
    let mut trees: Vec<Tree> = Vec::with_capacity(reserve);
    let mut history = Vec::with_capacity(reserve);
    let mut best: Option<(usize, f64)> = None;
    let mut stop_reason = StopReason::Completed;

    for iteration in 0..params.n_estimators {
        for ((g, &s), &y) in grad.iter_mut().zip(&scores).zip(&labels) {
            // LightGBM keeps gradients in single precision (`score_t`); rounding them the same
            // way keeps split choices, and so the fitted trees, the same as LightGBM's.
            *g = f64::from((s - y) as f32);
        }
        if params.bagging_enabled() && iteration % params.bagging_freq == 0 {
            draw_bag(&mut bag_rng, params.bagging_fraction, &mut bag, &mut in_bag);
        }
        if params.feature_fraction < 1.0 {
            draw_features(
                &mut feature_rng,
                params.feature_fraction,
                &usable,
                &mut features,
            );
        }
        let rows = if params.bagging_enabled() {
            &bag[..]
        } else {
            &all_rows[..]
        };
        let grown = grower.grow(&GrowInput {
            data: &data,
            layout: &layout,
            features: &features,
            rows,
            grad: &grad,
            hess: &hess,
            rules,
            limits,
        });

        if grown.num_leaves() <= 1 {
            if trees.is_empty() {
                // LightGBM's `GBDT::TrainOneIter`: a first tree without splits is the starting
                // score, which without boost_from_average is still the mean label (its
                // `ObtainAutomaticInitialScore`, no `kEpsilon` cut), so the model is not 0.
                let constant = if params.boost_from_average {
                    init_score
                } else {
                    mean(&labels)
                };
                trees.push(Tree::constant(constant));
            }
            stop_reason = StopReason::NoSplits;
            break;
        }
        let mut tree = model_tree(&grown, &data, params.learning_rate);
        // Training scores follow the partition; rows outside the bag are routed through the tree.
        for (leaf, &value) in tree.leaf_value.iter().enumerate() {
            for &row in grower.leaf_rows(leaf) {
                scores[row as usize] += value;
            }
        }
        if params.bagging_enabled() {
            for (row, _) in in_bag.iter().enumerate().filter(|(_, b)| !**b) {
                scores[row] += tree.leaf_value[grown.leaf_of_binned_row(&data, row)];
            }
        }
        if let Some(v) = valid {
            for (i, s) in valid_scores.iter_mut().enumerate() {
                *s += tree.predict_row(v.row(i));
            }
        }
        if iteration == 0 && init_score != 0.0 {
            add_bias(&mut tree, init_score);
        }
        trees.push(tree);

        let progress = Progress {
            iteration: iteration + 1,
            train_loss: mean_squared_error(&scores, targets),
            valid_loss: valid.map(|v| mean_squared_error(&valid_scores, v.targets())),
            num_leaves: grown.num_leaves(),
        };
        history.push(progress);
        let callback_stop = callback.on_iteration(&progress).is_break();
        if let (Some(rounds), Some(loss)) = (params.early_stopping_rounds, progress.valid_loss) {
            match best {
                Some((_, best_loss)) if loss >= best_loss => {
                    if iteration - best.map_or(0, |b| b.0) >= rounds {
                        stop_reason = StopReason::EarlyStopped;
                        break;
                    }
                }
                _ => best = Some((iteration, loss)),
            }
        }
        if callback_stop {
            stop_reason = StopReason::Callback;
            break;
        }
    }

    let best_iteration = match (params.early_stopping_rounds, best) {
        (Some(_), Some((iteration, _))) => {
            trees.truncate(iteration + 1);
            Some(iteration + 1)
        }
        _ => None,
    };
    let model = TreeEnsemble {
        trees,
        feature_names: train.feature_names().to_vec(),
        feature_infos: data.mappers.iter().map(|m| m.info()).collect(),
        objective: "regression".to_owned(),
        transform: OutputTransform::Identity,
        average_output: false,
    };
    Ok(FitOutcome {
        model,
        stop_reason,
        best_iteration,
        history,
    })
}

/// Each row joins the bag with probability `fraction` (LightGBM's bagging); never empty.
fn draw_bag(rng: &mut ChaCha8Rng, fraction: f64, bag: &mut Vec<u32>, in_bag: &mut [bool]) {
    bag.clear();
    for (row, member) in in_bag.iter_mut().enumerate() {
        *member = rng.random::<f64>() < fraction;
        if *member {
            bag.push(row as u32);
        }
    }
    if bag.is_empty() {
        let row = rng.random_range(0..in_bag.len());
        in_bag[row] = true;
        bag.push(row as u32);
    }
}

/// A subset of `max(min(2, n), round(n * fraction))` of the usable features, ascending.
fn draw_features(rng: &mut ChaCha8Rng, fraction: f64, usable: &[usize], out: &mut Vec<usize>) {
    out.clear();
    if usable.is_empty() {
        return;
    }
    let n = usable.len();
    let k = ((n as f64 * fraction).round() as usize)
        .max(n.min(2))
        .min(n);
    let mut picked = rand::seq::index::sample(rng, n, k).into_vec();
    picked.sort_unstable();
    out.extend(picked.into_iter().map(|i| usable[i]));
}

/// LightGBM's `MaybeRoundToZero`.
#[inline]
fn round_to_zero(x: f64) -> f64 {
    if x.abs() <= ZERO_THRESHOLD { 0.0 } else { x }
}

/// The grown tree in the model's layout, leaf values shrunk by the learning rate.
fn model_tree(grown: &GrownTree, data: &BinnedData, learning_rate: f64) -> Tree {
    let thresholds = grown
        .split_feature
        .iter()
        .zip(&grown.threshold_bin)
        .map(|(&f, &bin)| data.mappers[f as usize].threshold(bin))
        .collect();
    let decision_type = grown
        .split_feature
        .iter()
        .zip(&grown.default_left)
        .map(|(&f, &left)| {
            let missing = data.mappers[f as usize].missing_type().to_bits();
            if left {
                missing | DEFAULT_LEFT_MASK
            } else {
                missing
            }
        })
        .collect();
    Tree {
        split_feature: grown.split_feature.clone(),
        threshold: thresholds,
        decision_type,
        left_child: grown.left_child.clone(),
        right_child: grown.right_child.clone(),
        leaf_value: grown
            .leaf_output
            .iter()
            .map(|&v| round_to_zero(v * learning_rate))
            .collect(),
        cat_boundaries: Vec::new(),
        cat_threshold: Vec::new(),
        stats: TreeStats {
            split_gain: grown.split_gain.clone(),
            leaf_weight: grown.leaf_hess.clone(),
            leaf_count: grown.leaf_count.iter().map(|&c| c as u64).collect(),
            internal_value: grown
                .internal_output
                .iter()
                .map(|&v| round_to_zero(v * learning_rate))
                .collect(),
            internal_weight: grown.internal_hess.clone(),
            internal_count: grown.internal_count.iter().map(|&c| c as u64).collect(),
            shrinkage: learning_rate,
        },
    }
}

/// Fold the starting score into a tree (LightGBM's `Tree::AddBias`).
fn add_bias(tree: &mut Tree, bias: f64) {
    for v in tree
        .leaf_value
        .iter_mut()
        .chain(tree.stats.internal_value.iter_mut())
    {
        *v = round_to_zero(*v + bias);
    }
    tree.stats.shrinkage = 1.0;
}

/// The mean label, summed in row order (LightGBM's `RegressionL2loss::BoostFromScore` on one
/// thread).
fn mean(labels: &[f64]) -> f64 {
    labels.iter().sum::<f64>() / labels.len() as f64
}

fn mean_squared_error(scores: &[f64], targets: &[f64]) -> f64 {
    let sum: f64 = scores
        .iter()
        .zip(targets)
        .map(|(s, y)| (s - y) * (s - y))
        .sum();
    sum / scores.len() as f64
}
