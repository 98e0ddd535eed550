//! The fitted tree ensemble and its reference (straightforward) evaluator.
//!
//! The layout mirrors LightGBM's: every tree is a set of parallel arrays over its internal nodes
//! (`split_feature`, `threshold`, `decision_type`, `left_child`, `right_child`) and over its
//! leaves (`leaf_value`). A child index `c >= 0` is an internal node, `c < 0` is the leaf `!c`
//! (`= -c - 1`). Node 0 is the root; a tree with one leaf is the constant `leaf_value[0]`.
//!
//! [`TreeEnsemble::predict_row`] is the reference every faster evaluator is tested against: it
//! follows LightGBM's decision rules exactly and sums the trees in model order.
//! [`TreeEnsemble::validate`] checks the invariants it relies on for models from outside.

mod validate;

/// Bit 0 of a decision type: the split is categorical.
pub const CATEGORICAL_MASK: u8 = 1;
/// Bit 1 of a decision type: missing values go to the left child.
pub const DEFAULT_LEFT_MASK: u8 = 2;
/// Bits 2-3 of a decision type: the missing type (see [`MissingType`]).
pub const MISSING_TYPE_MASK: u8 = 12;
/// Up to this magnitude a value counts as zero for [`MissingType::Zero`] (LightGBM's
/// `kZeroThreshold`, declared `const double kZeroThreshold = 1e-35f;`: the float `1e-35` widened
/// to double, `1.0000000180025095e-35`, not the double `1e-35`).
pub const ZERO_THRESHOLD: f64 = 1e-35_f32 as f64;

/// How a split treats missing values (bits 2-3 of LightGBM's `decision_type`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MissingType {
    /// No missing values were seen in training: NaN is treated as 0.
    None,
    /// Zero (|x| <= 1e-35) and NaN are missing and go to the default side.
    Zero,
    /// NaN is missing and goes to the default side.
    NaN,
}

impl MissingType {
    /// The missing type encoded in a decision type byte; `None` when the bits hold 3 (invalid).
    pub fn from_decision_type(decision_type: u8) -> Option<Self> {
        match (decision_type >> 2) & 3 {
            0 => Some(Self::None),
            1 => Some(Self::Zero),
            2 => Some(Self::NaN),
            _ => None,
        }
    }

    /// The two bits this missing type occupies in a decision type byte.
    pub fn to_bits(self) -> u8 {
        match self {
            Self::None => 0,
            Self::Zero => 1 << 2,
            Self::NaN => 2 << 2,
        }
    }
}

/// The transform applied to the raw sum of tree outputs (LightGBM's objective output).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OutputTransform {
    /// The raw score (regression objectives).
    Identity,
    /// `sign(x) * x^2` (`regression sqrt`).
    SignedSquare,
    /// `1 / (1 + exp(-sigma * x))` (`binary sigmoid:sigma`, `cross_entropy`).
    Sigmoid {
        /// The sigmoid's slope.
        sigma: f64,
    },
    /// `exp(x)` (`poisson`, `gamma`, `tweedie`).
    Exp,
}

impl OutputTransform {
    /// Apply the transform to a raw score.
    #[inline]
    pub fn apply(self, raw: f64) -> f64 {
        match self {
            Self::Identity => raw,
            // LightGBM: `Common::Sign(x) * x * x` with an integer sign that is 0 for 0 and NaN.
            Self::SignedSquare => {
                let sign = if raw > 0.0 {
                    1.0
                } else if raw < 0.0 {
                    -1.0
                } else {
                    0.0
                };
                sign * raw * raw
            }
            Self::Sigmoid { sigma } => 1.0 / (1.0 + (-sigma * raw).exp()),
            Self::Exp => raw.exp(),
        }
    }
}

/// One regression tree in LightGBM's array layout. See the module docs for the conventions.
///
/// Invariants (checked by every constructor that reads user data, e.g. the LightGBM reader):
/// `num_leaves = leaf_value.len() >= 1`, every internal-node array has `num_leaves - 1` entries,
/// every node except the root is the child of exactly one internal node, there are no cycles, and
/// categorical thresholds index into `cat_boundaries`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tree {
    /// Feature index tested by each internal node.
    pub split_feature: Vec<u32>,
    /// Numerical: go left when `x <= threshold`. Categorical: the index `k` of the bitset
    /// `cat_threshold[cat_boundaries[k]..cat_boundaries[k + 1]]`.
    pub threshold: Vec<f64>,
    /// LightGBM's decision-type byte per internal node (categorical, default-left, missing type).
    pub decision_type: Vec<u8>,
    /// Left child of each internal node (`>= 0` internal, `< 0` leaf `!c`).
    pub left_child: Vec<i32>,
    /// Right child of each internal node (`>= 0` internal, `< 0` leaf `!c`).
    pub right_child: Vec<i32>,
    /// Output of each leaf (learning rate already applied).
    pub leaf_value: Vec<f64>,
    /// Offsets into `cat_threshold`, one more than the number of categorical splits.
    pub cat_boundaries: Vec<u32>,
    /// Bitsets of the categories that go left, 32 categories per word.
    pub cat_threshold: Vec<u32>,
    /// Training statistics, not needed to predict (kept so that files round-trip).
    pub stats: TreeStats,
}

/// Per-tree training statistics carried for model-file exchange; predictions never read them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TreeStats {
    /// Gain of each split.
    pub split_gain: Vec<f64>,
    /// Sum of hessians in each leaf.
    pub leaf_weight: Vec<f64>,
    /// Training rows in each leaf.
    pub leaf_count: Vec<u64>,
    /// Output the node would have as a leaf, per internal node.
    pub internal_value: Vec<f64>,
    /// Sum of hessians per internal node.
    pub internal_weight: Vec<f64>,
    /// Training rows per internal node.
    pub internal_count: Vec<u64>,
    /// The learning rate the tree was trained with (informational).
    pub shrinkage: f64,
}

impl Tree {
    /// A tree with a single leaf that always outputs `value`.
    pub fn constant(value: f64) -> Self {
        Self {
            split_feature: Vec::new(),
            threshold: Vec::new(),
            decision_type: Vec::new(),
            left_child: Vec::new(),
            right_child: Vec::new(),
            leaf_value: vec![value],
            cat_boundaries: Vec::new(),
            cat_threshold: Vec::new(),
            stats: TreeStats {
                leaf_weight: vec![0.0],
                leaf_count: vec![0],
                shrinkage: 1.0,
                ..TreeStats::default()
            },
        }
    }

    /// Number of leaves.
    #[inline]
    pub fn num_leaves(&self) -> usize {
        self.leaf_value.len()
    }

    /// Number of internal (split) nodes, `num_leaves - 1`.
    #[inline]
    pub fn num_internal(&self) -> usize {
        self.split_feature.len()
    }

    /// Index of the leaf that `row` reaches. `row` must hold every feature the tree tests.
    #[inline]
    pub fn leaf_index(&self, row: &[f64]) -> usize {
        if self.num_internal() == 0 {
            return 0;
        }
        let mut node = 0i32;
        while node >= 0 {
            let n = node as usize;
            let x = row[self.split_feature[n] as usize];
            node = if self.goes_left(n, x) {
                self.left_child[n]
            } else {
                self.right_child[n]
            };
        }
        !node as usize
    }

    /// The output of the tree for `row`.
    #[inline]
    pub fn predict_row(&self, row: &[f64]) -> f64 {
        self.leaf_value[self.leaf_index(row)]
    }

    /// LightGBM's decision at internal node `n` for the feature value `x`.
    #[inline]
    pub fn goes_left(&self, n: usize, x: f64) -> bool {
        let dt = self.decision_type[n];
        if dt & CATEGORICAL_MASK != 0 {
            self.categorical_goes_left(n, x)
        } else {
            numerical_goes_left(dt, self.threshold[n], x)
        }
    }

    fn categorical_goes_left(&self, n: usize, x: f64) -> bool {
        // LightGBM's CategoricalDecision: NaN goes right, otherwise the category is
        // `static_cast<int>(x)` (truncation toward zero, so -0.5 is category 0) and a negative
        // int goes right. Values beyond i32 convert to INT_MIN on x86-64, so they go right too.
        if x.is_nan() {
            return false;
        }
        let truncated = x.trunc();
        if !(0.0..=i32::MAX as f64).contains(&truncated) {
            return false;
        }
        let category = truncated as u64;
        let k = self.threshold[n] as usize;
        let (start, end) = (
            self.cat_boundaries[k] as usize,
            self.cat_boundaries[k + 1] as usize,
        );
        let word = (category / 32) as usize;
        if word >= end - start {
            return false;
        }
        (self.cat_threshold[start + word] >> (category % 32)) & 1 == 1
    }
}

/// LightGBM's numerical decision for the decision-type byte `dt`, threshold `t` and value `x`.
///
/// As in LightGBM's predictor, NaN counts as 0 unless the missing type is NaN, and values with
/// `|x| <= ZERO_THRESHOLD` count as 0 (its C API drops them from the row before predicting).
#[inline]
pub fn numerical_goes_left(dt: u8, t: f64, x: f64) -> bool {
    let missing = MissingType::from_decision_type(dt).unwrap_or(MissingType::None);
    let mut x = x;
    // LightGBM's predict API stores inputs with |x| <= kZeroThreshold as 0 (its sparse row
    // format keeps only larger values), so such inputs compare as 0 against the threshold.
    if (x.is_nan() && missing != MissingType::NaN) || x.abs() <= ZERO_THRESHOLD {
        x = 0.0;
    }
    let is_missing = match missing {
        MissingType::Zero => x.abs() <= ZERO_THRESHOLD,
        MissingType::NaN => x.is_nan(),
        MissingType::None => false,
    };
    if is_missing {
        dt & DEFAULT_LEFT_MASK != 0
    } else {
        x <= t
    }
}

/// A fitted ensemble of regression trees: the sum of the trees' outputs in model order, optionally
/// averaged, then transformed.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeEnsemble {
    /// The trees, in the order their outputs are summed.
    pub trees: Vec<Tree>,
    /// Name of each input feature; its length is the number of features a row must hold.
    pub feature_names: Vec<String>,
    /// LightGBM's `feature_infos` entry per feature (`[min:max]`, `none`, or `a:b:c` categories),
    /// or empty when unknown (a model file then gets `none` for every feature).
    pub feature_infos: Vec<String>,
    /// The objective line as LightGBM writes it (e.g. `regression`), kept for file exchange.
    pub objective: String,
    /// The transform from the raw score to the prediction.
    pub transform: OutputTransform,
    /// Divide the sum by the number of trees (LightGBM's random-forest mode).
    pub average_output: bool,
}

impl TreeEnsemble {
    /// Number of input features a row must hold.
    #[inline]
    pub fn num_features(&self) -> usize {
        self.feature_names.len()
    }

    /// The raw score (sum of tree outputs, averaged if `average_output`), before the transform.
    pub fn predict_raw_row(&self, row: &[f64]) -> f64 {
        let mut sum = 0.0;
        for tree in &self.trees {
            sum += tree.predict_row(row);
        }
        if self.average_output && !self.trees.is_empty() {
            sum /= self.trees.len() as f64;
        }
        sum
    }

    /// The prediction for one row of `num_features()` values (NaN = missing).
    pub fn predict_row(&self, row: &[f64]) -> f64 {
        self.transform.apply(self.predict_raw_row(row))
    }
}
