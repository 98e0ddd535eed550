//! The forest specialized to the codes every row of a batch shares.
//!
//! The rows of an MPC batch are the samples of one control step: they share the measured
//! history, the forecast and, early in the horizon, most lags, so many of their codes are equal
//! in every row. A node on such a code sends every row the same way; dropping it (and the branch
//! no row takes) leaves a smaller, shallower tree with the same leaf for every row. The walk's
//! cost grows with the depth walked, so a batch whose rows share most codes (the first horizon
//! steps, or a model whose exogenous features are common to all samples) walks far fewer levels.
//!
//! The specialized trees use the compact layout of [`Forest`] (breadth-first, children adjacent,
//! self-pointing leaves) and are walked by the same [`sum_groups`], so every row ends on the leaf
//! of the full tree and sums the same values in the same order: predictions are bit-identical.
//! Building costs about one step per kept node and per dropped node on a row's path; a size bound
//! known before building (the nodes on the codes that vary) and a budget while building fall
//! back to the plain walk when the batch shares too little for the rebuild to pay.

use super::bins::{Code, NEVER_RIGHT};
use super::forest::{
    CompactNode, Forest, LANES, LARGE_WINDOW, MAX_TREE_NODES, MIN_PADDED_GROUP, ROW_WINDOW,
    SMALL_TREE, SMALL_WINDOW, sum_groups,
};

/// Marks a slot whose code differs between rows (no stored code: their low half is 0).
const VARYING: u32 = u32::MAX;

/// Levels walked per specialized node built: building a node (a queue entry, a copy, two child
/// entries) costs about as much as a few walk steps of a group's lanes, so a rebuild pays when the
/// kept nodes stay below `rows x levels / NODE_COST_LEVELS`, levels being those of the full walk.
/// In a real loop a specialization serves only the iterations of one control step, so the bar is
/// set for that, not for a state that never moves. Instructions per step
/// (`python3 scripts/callgrind_control_step.py`, 12-feature model, fixed state / closed loop),
/// by value: 1: 5.54 M / 7.99 M, 2: 5.50 / 7.99, 3: 5.52 / 7.76, 4: 5.51 / 6.79, 5: 6.05 /
/// 6.44, 8: 6.90 / 6.70, 1000 (almost never): 7.51 / 7.44; the platform's `paper` preset per
/// batch (`scripts/callgrind_em_mpc.py`) is the same for 2 and 4.
const NODE_COST_LEVELS: usize = 4;

/// Specializations kept: the batches of one control step share the same codes at the same
/// horizon step in every optimizer iteration, so a few entries let each be built once per
/// control step instead of once per iteration.
const MAX_ENTRIES: usize = 16;

/// The kept specializations' nodes, in model sizes (a specialized forest is at most the model's
/// size): when a new one might not fit, all are dropped. The buffers are allocated once, on the
/// first specialization, at this size plus a row window. The optimizer cycles through one
/// specialization per horizon step, so the span must hold a horizon's worth or every batch
/// rebuilds (measured on the platform's 64-tree model with a span of 2: a third of the walk's
/// instructions went into rebuilding).
const SPAN_MODELS: usize = 8;

/// One kept specialization: the model and shared codes it was built for, and its trees (bases
/// into [`Specialized::nodes`] and depths), or none when it does not pay.
#[derive(Debug, Clone, Default)]
struct Entry {
    model: u64,
    shared: Vec<u32>,
    pays: bool,
    bases: Vec<usize>,
    depths: Vec<u32>,
}

/// Buffers of the specialized forests, kept in the caller's [`Workspace`](super::Workspace).
#[derive(Debug, Clone, Default)]
pub(crate) struct Specialized {
    /// Per slot: the code all rows of the current batch share, or [`VARYING`].
    shared: Vec<u32>,
    /// The kept specializations' trees, one after another, then at least a row window (never
    /// read: it only has to exist for the walk's fixed-size windows).
    nodes: Vec<CompactNode>,
    /// Leaf values at the nodes' indices.
    values: Vec<f64>,
    /// Nodes in use by the live entries.
    used: usize,
    /// Kept specializations; the first `live` are valid (the rest keep their buffers).
    entries: Vec<Entry>,
    live: usize,
    /// Breadth-first queue: (node in the full tree, position in the specialized tree, level).
    queue: Vec<(u16, u16, u32)>,
}

impl Specialized {
    /// Makes room for the shared codes of rows of `stride` codes (the specialized forests
    /// themselves are allocated on first use).
    pub fn reserve(&mut self, stride: usize) {
        self.shared
            .reserve_exact(stride.saturating_sub(self.shared.len()));
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        let entries: usize = self
            .entries
            .iter()
            .map(|e| {
                e.shared.capacity() * std::mem::size_of::<u32>()
                    + e.bases.capacity() * std::mem::size_of::<usize>()
                    + e.depths.capacity() * std::mem::size_of::<u32>()
            })
            .sum();
        entries
            + self.shared.capacity() * std::mem::size_of::<u32>()
            + self.nodes.capacity() * std::mem::size_of::<CompactNode>()
            + self.values.capacity() * std::mem::size_of::<f64>()
            + self.queue.capacity() * std::mem::size_of::<(u16, u16, u32)>()
    }

    /// Adds to `out` (pre-filled with 0.0) the sum of tree outputs of each of its rows through
    /// the forest specialized to the codes all rows share, if that pays; returns `false`
    /// (leaving `out` untouched) when the plain walk should run instead. `codes` are the rows'
    /// group codes, `stride` per row, padded as [`Forest::codes_len`] says; `model` identifies
    /// the compiled model `forest` belongs to.
    pub fn sum(
        &mut self,
        model: u64,
        forest: &Forest,
        codes: &[Code],
        stride: usize,
        out: &mut [f64],
    ) -> bool {
        let rows = out.len();
        // A last partial group walks as a padded group; below MIN_PADDED_GROUP rows the plain
        // walk's per-row tail walk is cheaper than walking the padding.
        if rows < LANES
            || !rows.is_multiple_of(LANES) && rows % LANES < MIN_PADDED_GROUP
            || stride == 0
        {
            return false;
        }
        if self.find_shared(codes, stride, rows) == 0 {
            return false;
        }
        let found = self.entries[..self.live]
            .iter()
            .position(|e| e.model == model && e.shared == self.shared);
        let index = match found {
            Some(i) => i,
            None => self.insert(model, forest, rows),
        };
        let entry = &self.entries[index];
        if !entry.pays {
            return false;
        }
        let group_len = stride * LANES;
        let (nodes, values) = (&self.nodes, &self.values);
        let (bases, depths) = (&entry.bases, &entry.depths);
        match (forest.node_window, forest.code_window) {
            (SMALL_TREE, SMALL_WINDOW) => sum_groups::<SMALL_TREE, SMALL_WINDOW>(
                nodes, values, bases, depths, codes, group_len, out,
            ),
            (SMALL_TREE, _) => sum_groups::<SMALL_TREE, LARGE_WINDOW>(
                nodes, values, bases, depths, codes, group_len, out,
            ),
            (_, SMALL_WINDOW) => sum_groups::<MAX_TREE_NODES, SMALL_WINDOW>(
                nodes, values, bases, depths, codes, group_len, out,
            ),
            _ => sum_groups::<MAX_TREE_NODES, LARGE_WINDOW>(
                nodes, values, bases, depths, codes, group_len, out,
            ),
        }
        true
    }

    /// Fills `shared` from the first `rows` rows' codes; returns the number of shared slots.
    fn find_shared(&mut self, codes: &[Code], stride: usize, rows: usize) -> usize {
        let group_len = stride * LANES;
        self.shared.clear();
        self.shared.extend((0..stride).map(|s| codes[s * LANES]));
        for (g, group) in codes[..rows.div_ceil(LANES) * group_len]
            .chunks_exact(group_len)
            .enumerate()
        {
            let lanes = (rows - g * LANES).min(LANES);
            for (shared, slot) in self.shared.iter_mut().zip(group.chunks_exact(LANES)) {
                if *shared != VARYING && slot[..lanes].iter().any(|&c| c != *shared) {
                    *shared = VARYING;
                }
            }
        }
        self.shared.iter().filter(|&&c| c != VARYING).count()
    }

    /// Builds the specialization for the current `shared` codes into a new entry (dropping all
    /// entries first when they are full) and returns its index.
    fn insert(&mut self, model: u64, forest: &Forest, rows: usize) -> usize {
        let total = forest.total;
        if self.live == MAX_ENTRIES || self.used + total > SPAN_MODELS * total {
            self.live = 0;
            self.used = 0;
        }
        if self.live == self.entries.len() {
            self.entries.push(Entry::default());
        }
        let index = self.live;
        self.live += 1;
        let levels: usize = forest.depths.iter().map(|&d| d as usize).sum();
        let budget = rows * levels / NODE_COST_LEVELS;
        // The nodes on varying codes bound the specialized forest's size.
        let bound: usize = forest
            .slot_nodes
            .iter()
            .zip(&self.shared)
            .filter(|&(_, &c)| c == VARYING)
            .map(|(&n, _)| n)
            .sum();
        let mut entry = std::mem::take(&mut self.entries[index]);
        entry.model = model;
        entry.shared.clone_from(&self.shared);
        entry.pays = bound <= budget && self.build(forest, budget, &mut entry);
        self.entries[index] = entry;
        index
    }

    /// Builds the specialized trees after the used nodes into `entry`; `false` (using no
    /// nodes) when they would exceed `budget` nodes.
    fn build(&mut self, forest: &Forest, budget: usize, entry: &mut Entry) -> bool {
        let total = forest.total;
        let start = self.used;
        // `insert` keeps `start + total` within the span.
        if self.nodes.len() < SPAN_MODELS * total + ROW_WINDOW {
            self.nodes
                .resize(SPAN_MODELS * total + ROW_WINDOW, CompactNode::default());
        }
        // Values, like nodes, are read through a window from each tree's base.
        if self.values.len() < SPAN_MODELS * total + forest.node_window {
            self.values
                .resize(SPAN_MODELS * total + forest.node_window, 0.0);
        }
        entry.bases.clear();
        entry.depths.clear();
        let shared = &self.shared;
        let mut base = start;
        for &source_base in &forest.bases {
            let source = &forest.nodes[source_base..];
            let source_values = &forest.values[source_base..];
            self.queue.clear();
            self.queue.push((0, 0, 0));
            let mut next_free = 1usize;
            let mut depth = 0u32;
            let mut head = 0;
            while let Some(&(mut p, q, level)) = self.queue.get(head) {
                head += 1;
                // Follow the shared codes down to a node on a varying code, or a leaf.
                let mut node = source[usize::from(p)];
                while node.thr() != NEVER_RIGHT {
                    match shared[usize::from(node.code()) / LANES] {
                        VARYING => break,
                        code => {
                            p = node.left() + u16::from(node.goes_right(code));
                            node = source[usize::from(p)];
                        }
                    }
                }
                let at = base + usize::from(q);
                if node.thr() == NEVER_RIGHT {
                    self.nodes[at] = CompactNode::new(0, NEVER_RIGHT, q);
                    self.values[at] = source_values[usize::from(p)];
                    depth = depth.max(level);
                } else {
                    // Positions stay below the full tree's node count, so they fit 16 bits.
                    let left = next_free as u16;
                    next_free += 2;
                    self.nodes[at] = CompactNode::new(node.code(), node.thr(), left);
                    self.queue.push((node.left(), left, level + 1));
                    self.queue.push((node.left() + 1, left + 1, level + 1));
                }
            }
            entry.bases.push(base);
            entry.depths.push(depth);
            base += next_free;
            if base - start > budget {
                return false;
            }
        }
        self.used = base;
        true
    }
}
