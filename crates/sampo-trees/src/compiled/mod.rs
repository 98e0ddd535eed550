//! Compiled inference for the MPC hot path: the same predictions as
//! [`TreeEnsemble::predict_row`], bit for bit, several times faster.
//!
//! [`CompiledEnsemble::compile`] turns a model into:
//!
//! - a **row encoder**: every input value is mapped once per row to its bin among the model's
//!   sorted unique thresholds of that feature (a branch-free binary search, narrowed by a uniform
//!   bucket grid over the thresholds where that saves steps), giving one 16-bit code per feature
//!   view (stored in the high half of a 32-bit word, see the nodes below). Missing values get dedicated codes per view: for every (missing type,
//!   default direction) that the model's splits use on a feature, a view in which missing values
//!   (NaN, or zero and NaN for missing type Zero) take a code below or above every threshold, so
//!   the split's default direction falls out of the comparison. NaN (outside missing type NaN)
//!   and values with `|x| <= 1e-35` are binned as 0, as LightGBM's predictor does.
//! - a **compact forest**: 8-byte nodes (code threshold `u16` and left child `u16` in one
//!   32-bit key, code offset `u16`, padding; the right child is `left + 1`), trees laid out
//!   breadth-first. With the code in the high half of its word, one comparison of code and key
//!   gives the direction, and the key's low half is the left child. A batch walks each tree level by level with
//!   `node = left + (code > threshold)`, no data-dependent branch; leaves point to themselves, so
//!   every walk runs exactly the tree's depth. A node step is a chain of two dependent loads (the
//!   node, then the row's code it names), so the walk is bound by load latency, not by
//!   arithmetic: ten rows walk one tree in lockstep so that their loads overlap, ten being the
//!   most whose state stays in x86-64's registers; the last rows of a batch walk eight trees at
//!   once each, or, from five rows on, as a padded group of ten. Fixed-size windows over the
//!   nodes and codes let the compiler drop bounds checks (five instructions and three loads per
//!   node step in the row walk, whose node window of 65,537 nodes costs 512 KiB of padding per
//!   model). Tree outputs are added in model order, starting from 0.0, then averaged and
//!   transformed exactly as the reference does. The walk's cost grows with each tree's depth
//!   (its longest path), not with the path a row takes: on very unbalanced trees whose rows
//!   mostly end high up, the reference evaluator can be as fast.
//! - a **batch specialization**: when the rows of a batch share codes (an MPC batch shares the
//!   measured history and the forecast, and early in the horizon most lags), the walk runs on
//!   the forest with the nodes on shared codes resolved (see `specialize.rs`): shallower trees,
//!   the same leaves and sums. The workspace keeps the last few specializations, so the
//!   optimizer's iterations of one control step build each once.
//! - for models with exactly **two features**, an exact **lookup table** over the grid of value
//!   classes of the two features (bins, with extra rows/columns for zero and NaN where splits
//!   treat them as missing), filled by the reference evaluator at a representative point of each
//!   cell, when it fits [`CompileSettings::max_table_bytes`].
//!
//! **Categorical splits** are supported: each gets its own code slot holding the split's
//! decision, evaluated once per row by the reference rule ([`crate::Tree::goes_left`]), so their
//! cost grows with the number of categorical splits, not with the path length. Models with
//! categorical splits do not get a lookup table (a category is not a threshold interval) and use
//! the walk; [`CompiledEnsemble::table_status`] says why a table was not built.
//!
//! ```
//! use sampo_trees::compiled::{CompileSettings, CompiledEnsemble, Workspace};
//! use sampo_trees::{OutputTransform, Tree, TreeEnsemble};
//!
//! // One split: x0 <= 0.5 -> 1.0, else 2.0 (missing type None, so NaN counts as 0).
//! let mut tree = Tree::constant(0.0);
//! tree.split_feature = vec![0];
//! tree.threshold = vec![0.5];
//! tree.decision_type = vec![0];
//! tree.left_child = vec![-1];
//! tree.right_child = vec![-2];
//! tree.leaf_value = vec![1.0, 2.0];
//! let model = TreeEnsemble {
//!     trees: vec![tree],
//!     feature_names: vec!["x0".into(), "x1".into()],
//!     feature_infos: vec!["none".into(); 2],
//!     objective: "regression".into(),
//!     transform: OutputTransform::Identity,
//!     average_output: false,
//! };
//! let compiled = CompiledEnsemble::compile(&model, &CompileSettings::default())?;
//! let rows = [0.0, 7.0, 3.0, -1.0, f64::NAN, 0.0]; // three rows of two features
//! let mut out = [0.0; 3];
//! let mut ws = Workspace::new();
//! compiled.predict_batch(&rows, &mut out, &mut ws)?;
//! assert_eq!(out, [1.0, 2.0, 1.0]);
//! for (row, &y) in rows.chunks(2).zip(&out) {
//!     assert_eq!(y.to_bits(), model.predict_row(row).to_bits());
//! }
//! # Ok::<(), sampo_trees::compiled::CompileError>(())
//! ```

mod bins;
mod error;
mod forest;
mod specialize;
mod table;

pub use error::{CompileError, Result};

use bins::{
    BinLookup, CategoricalSlot, FeatureBins, MAX_THRESHOLDS, MISSING_LEFT, MISSING_RIGHT, NAN_FLAG,
    NumericView, RowEncoder, ZERO_FLAG,
};
use forest::{Forest, LANES, MAX_SLOTS};
use specialize::Specialized;
use table::{Axis, GridTable};

use crate::model::{CATEGORICAL_MASK, DEFAULT_LEFT_MASK, MissingType, TreeEnsemble};

/// Settings of [`CompiledEnsemble::compile`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CompileSettings {
    /// Largest lookup table (in bytes of `f64` cell values) built for a two-feature model; `0`
    /// disables the table. Default: 4 MiB (`4 * 1024 * 1024`).
    pub max_table_bytes: usize,
    /// Rows encoded and walked together; bounds the workspace (about
    /// `block_rows * codes_per_row * 2` bytes, plus a fixed 0.5 KiB, or 128 KiB for models with
    /// more than 25 codes per row, plus 32 bytes per tree; once a batch's rows share codes, also
    /// 128 bytes per node of the model plus about 0.65 MiB, or 1.15 MiB for trees of more than
    /// 512 nodes, for the specialized forests). Must be at least 1. Default: 256.
    pub block_rows: usize,
}

impl Default for CompileSettings {
    fn default() -> Self {
        Self {
            max_table_bytes: 4 * 1024 * 1024,
            block_rows: 256,
        }
    }
}

impl CompileSettings {
    /// Check every field; [`CompiledEnsemble::compile`] calls this.
    pub fn validate(&self) -> Result<()> {
        sampo_core::setting::check::at_least(
            "block_rows",
            self.block_rows,
            1,
            "must be at least 1",
        )?;
        Ok(())
    }
}

/// Whether [`CompiledEnsemble::predict_batch`] uses the two-feature lookup table, and if not, why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum TableStatus {
    /// The table is built and used; it takes `bytes` bytes.
    Built {
        /// Size of the table's values.
        bytes: usize,
    },
    /// The model does not have exactly two features.
    NotTwoFeatures,
    /// The model has categorical splits.
    Categorical,
    /// The table would exceed [`CompileSettings::max_table_bytes`] (`bytes` is `usize::MAX` when
    /// the size overflows).
    TooLarge {
        /// Size the table would take.
        bytes: usize,
        /// The limit it exceeds.
        limit: usize,
    },
}

/// Caller-owned scratch memory for [`CompiledEnsemble::predict_batch`]. It grows on the first
/// calls (up to [`CompileSettings::block_rows`] rows) and then allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    codes: Vec<bins::Code>,
    /// Per numerical feature of the encoder: whether every row of the block has its value.
    shared: Vec<bool>,
    leaf_values: Vec<f64>,
    /// The forests specialized to batches' shared codes (allocated on the first batch that
    /// uses one: eight times the model's nodes and leaf values, plus windows for 16-bit indices
    /// past the nodes and values and the build queue).
    specialized: Specialized,
}

impl Workspace {
    /// An empty workspace; it grows on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// A workspace already large enough for any batch of `model`.
    pub fn for_model(model: &CompiledEnsemble) -> Self {
        let mut ws = Self::new();
        ws.reserve(model, model.block_rows);
        ws
    }

    /// Bytes of scratch memory the workspace holds (it only grows, never shrinks).
    pub fn bytes(&self) -> usize {
        self.codes.capacity() * std::mem::size_of::<bins::Code>()
            + self.shared.capacity()
            + self.leaf_values.capacity() * std::mem::size_of::<f64>()
            + self.specialized.bytes()
    }

    fn reserve(&mut self, model: &CompiledEnsemble, rows: usize) {
        let codes = model.forest.codes_len(rows, model.encoder.num_slots);
        if self.codes.len() < codes {
            self.codes.resize(codes, 0);
        }
        let leaves = model.forest.leaf_buffer_len();
        if self.leaf_values.len() < leaves {
            self.leaf_values.resize(leaves, 0.0);
        }
        self.specialized.reserve(model.encoder.num_slots);
        self.shared.reserve_exact(
            model
                .encoder
                .features
                .len()
                .saturating_sub(self.shared.len()),
        );
    }
}

/// A [`TreeEnsemble`] compiled for fast batched prediction; predictions are bit-identical to
/// [`TreeEnsemble::predict_row`]. See the [module docs](self).
#[derive(Debug, Clone)]
pub struct CompiledEnsemble {
    /// The source model: categorical decisions and the table are evaluated by its rules.
    reference: TreeEnsemble,
    encoder: RowEncoder,
    forest: Forest,
    table: Option<GridTable>,
    table_status: TableStatus,
    block_rows: usize,
    /// Distinct per compiled model (clones share it: they are the same model), so that a
    /// workspace's kept specializations are never used with another model.
    id: u64,
}

/// The source of [`CompiledEnsemble`] ids.
static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// The numerical view (slot kind) a split with missing type `missing` and decision type `dt` reads.
fn view_of(missing: MissingType, dt: u8) -> NumericView {
    let miss_code = if dt & DEFAULT_LEFT_MASK != 0 {
        MISSING_LEFT
    } else {
        MISSING_RIGHT
    };
    match missing {
        MissingType::None => NumericView {
            miss_mask: 0,
            miss_code: MISSING_LEFT,
        },
        MissingType::Zero => NumericView {
            miss_mask: ZERO_FLAG,
            miss_code,
        },
        MissingType::NaN => NumericView {
            miss_mask: NAN_FLAG,
            miss_code,
        },
    }
}

impl CompiledEnsemble {
    /// Compile `model`. Fails with a typed error when the settings are invalid, when a tree is
    /// malformed (array lengths, child indices, shared children, cycles, feature indices, NaN
    /// thresholds, categorical bitsets), or when the model exceeds the compact form's index
    /// widths: 65,533 unique thresholds per feature, 6,553 codes per row (feature views plus
    /// categorical splits), 65,536 nodes (32,768 leaves) per tree. Such models are evaluated with
    /// [`TreeEnsemble::predict_row`] instead.
    pub fn compile(model: &TreeEnsemble, settings: &CompileSettings) -> Result<Self> {
        settings.validate()?;
        let num_features = model.num_features();
        for (i, tree) in model.trees.iter().enumerate() {
            forest::validate_tree(i, tree, num_features)?;
        }

        // Per feature: thresholds and the views in use; categorical splits in (tree, node) order.
        let mut thresholds: Vec<Vec<f64>> = vec![Vec::new(); num_features];
        let mut views: Vec<Vec<NumericView>> = vec![Vec::new(); num_features];
        let mut zero_distinct = vec![false; num_features];
        let mut nan_distinct = vec![false; num_features];
        let mut categorical = Vec::new();
        for (t, tree) in model.trees.iter().enumerate() {
            for n in 0..tree.num_internal() {
                let f = tree.split_feature[n] as usize;
                let dt = tree.decision_type[n];
                if dt & CATEGORICAL_MASK != 0 {
                    categorical.push(CategoricalSlot {
                        feature: f,
                        tree: t,
                        node: n,
                    });
                    continue;
                }
                thresholds[f].push(tree.threshold[n]);
                let missing = MissingType::from_decision_type(dt).unwrap_or(MissingType::None);
                zero_distinct[f] |= missing == MissingType::Zero;
                nan_distinct[f] |= missing == MissingType::NaN;
                let view = view_of(missing, dt);
                if !views[f].contains(&view) {
                    views[f].push(view);
                }
            }
        }
        for (f, t) in thresholds.iter_mut().enumerate() {
            t.sort_by(f64::total_cmp);
            t.dedup_by(|a, b| a == b); // -0.0 == 0.0: they split alike
            if t.len() > MAX_THRESHOLDS {
                return Err(CompileError::TooManyThresholds {
                    feature: f,
                    count: t.len(),
                    max: MAX_THRESHOLDS,
                });
            }
        }

        let mut features = Vec::new();
        let mut num_slots = 0usize;
        for f in 0..num_features {
            if views[f].is_empty() {
                continue;
            }
            let first_slot = num_slots;
            num_slots += views[f].len();
            features.push(FeatureBins {
                feature: f,
                thresholds: thresholds[f].clone(),
                lookup: BinLookup::new(&thresholds[f]),
                first_slot,
                views: std::mem::take(&mut views[f]),
            });
        }
        let first_categorical_slot = num_slots;
        num_slots += categorical.len();
        if num_slots > MAX_SLOTS {
            return Err(CompileError::TooManySlots {
                count: num_slots,
                max: MAX_SLOTS,
            });
        }
        let has_categorical = !categorical.is_empty();
        let encoder = RowEncoder {
            features,
            categorical,
            first_categorical_slot,
            num_slots,
        };
        let codes = forest::node_codes(&model.trees, &encoder);
        let forest = Forest::build(&model.trees, &codes, num_slots)?;

        let (table, table_status) = if num_features != 2 {
            (None, TableStatus::NotTwoFeatures)
        } else if has_categorical {
            (None, TableStatus::Categorical)
        } else {
            let axes = [0, 1].map(|f| {
                Axis::new(
                    std::mem::take(&mut thresholds[f]),
                    zero_distinct[f],
                    nan_distinct[f],
                )
            });
            match GridTable::bytes_for(&axes) {
                Some(bytes) if bytes <= settings.max_table_bytes => {
                    let table = GridTable::build(model, axes);
                    let bytes = table.bytes();
                    (Some(table), TableStatus::Built { bytes })
                }
                bytes => (
                    None,
                    TableStatus::TooLarge {
                        bytes: bytes.unwrap_or(usize::MAX),
                        limit: settings.max_table_bytes,
                    },
                ),
            }
        };

        Ok(Self {
            reference: model.clone(),
            encoder,
            forest,
            table,
            table_status,
            block_rows: settings.block_rows,
            id: NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        })
    }

    /// Number of input features a row holds.
    pub fn num_features(&self) -> usize {
        self.reference.num_features()
    }

    /// Number of 16-bit codes a row is encoded into (feature views plus categorical splits).
    pub fn codes_per_row(&self) -> usize {
        self.encoder.num_slots
    }

    /// Whether the two-feature lookup table is used, and if not, why.
    pub fn table_status(&self) -> TableStatus {
        self.table_status
    }

    /// Predict `out.len()` rows given row-major in `rows` (`out.len() * num_features()` values,
    /// NaN = missing), using the lookup table when there is one and the compiled walk otherwise.
    /// Bit-identical to [`TreeEnsemble::predict_row`] on each row. After the first calls (up to
    /// [`CompileSettings::block_rows`] rows) it allocates nothing.
    pub fn predict_batch(&self, rows: &[f64], out: &mut [f64], ws: &mut Workspace) -> Result<()> {
        self.check_shape(rows, out)?;
        match &self.table {
            Some(table) => table.lookup_batch(rows, out),
            None => self.walk_batch(rows, out, ws),
        }
        Ok(())
    }

    /// Like [`predict_batch`](Self::predict_batch) but always with the compiled walk, even when a
    /// lookup table exists (for comparisons and benchmarks).
    pub fn predict_batch_walk(
        &self,
        rows: &[f64],
        out: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<()> {
        self.check_shape(rows, out)?;
        self.walk_batch(rows, out, ws);
        Ok(())
    }

    fn check_shape(&self, rows: &[f64], out: &[f64]) -> Result<()> {
        let num_features = self.num_features();
        if out.len().checked_mul(num_features) != Some(rows.len()) {
            return Err(CompileError::BatchShape {
                rows_len: rows.len(),
                out_len: out.len(),
                num_features,
            });
        }
        Ok(())
    }

    fn walk_batch(&self, rows: &[f64], out: &mut [f64], ws: &mut Workspace) {
        let num_features = self.num_features();
        let stride = self.encoder.num_slots;
        let block = self.block_rows.min(out.len());
        ws.reserve(self, block);
        let trees = &self.reference.trees;
        let n_trees = trees.len();
        for (b, block_out) in out.chunks_mut(self.block_rows).enumerate() {
            let i = b * self.block_rows;
            let block_rows = &rows[i * num_features..(i + block_out.len()) * num_features];
            if num_features > 0 && stride > 0 {
                // Features equal in every row are binned once for the block.
                let any_shared = block_out.len() > 1
                    && self
                        .encoder
                        .find_shared(block_rows, num_features, &mut ws.shared);
                let skip: &[bool] = if any_shared { &ws.shared } else { &[] };
                for (group_rows, group_codes) in block_rows
                    .chunks(LANES * num_features)
                    .zip(ws.codes.chunks_exact_mut(LANES * stride))
                {
                    self.encoder.encode_group::<LANES>(
                        trees,
                        group_rows,
                        num_features,
                        group_codes,
                        skip,
                    );
                }
                if any_shared {
                    self.encoder.fill_shared::<LANES>(
                        &block_rows[..num_features],
                        &ws.shared,
                        &mut ws.codes,
                        block_out.len().div_ceil(LANES),
                    );
                }
            }
            block_out.fill(0.0);
            if !ws
                .specialized
                .sum(self.id, &self.forest, &ws.codes, stride, block_out)
            {
                self.forest
                    .sum_block(&ws.codes, stride, block_out, &mut ws.leaf_values);
            }
            let average = self.reference.average_output && n_trees > 0;
            for y in block_out.iter_mut() {
                let mut raw = *y;
                if average {
                    raw /= n_trees as f64;
                }
                *y = self.reference.transform.apply(raw);
            }
        }
    }
}
