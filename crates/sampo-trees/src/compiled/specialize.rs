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
/// control step instead of once per iteration. When they are full, the least recently used one
/// is dropped (in a closed loop: one of a past control step's, never used again).
const MAX_ENTRIES: usize = 16;

/// The kept specializations' nodes, in model sizes (a specialized forest is at most the model's
/// size), used as a ring: each new specialization is built after the last one, or from the
/// start when it might not fit before the end, and the kept ones it overwrites are dropped. So
/// the oldest nodes go first and none is ever moved. (Dropping all entries when the buffer or the
/// entries were full, as before, also dropped the current control step's, which its next
/// iteration then built again: in a closed loop, where the history moves on every step, that
/// happened every two or three steps; moving the kept ones to the front instead cost as much
/// in copies as it saved in builds.) The buffers are allocated once, on the first specialization, at this
/// size plus a row window. The optimizer cycles through one specialization per horizon step, so
/// the span must hold a horizon's worth or every batch rebuilds (measured on the platform's
/// 64-tree model with a span of 2: a third of the walk's instructions went into rebuilding).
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
    /// The entry's nodes: `start..end` of [`Specialized::nodes`] (empty when it does not pay).
    start: usize,
    end: usize,
    /// The [`Specialized::clock`] of its last use.
    last_use: u64,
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
    /// Where the next specialization's nodes go (the ring's head).
    used: usize,
    /// The end of the nodes the last build wrote (more than it kept when it did not pay).
    written: usize,
    /// Kept specializations; the first `live` are valid (the rest keep their buffers).
    entries: Vec<Entry>,
    live: usize,
    /// Counts the lookups, to order the entries by their last use.
    clock: u64,
    /// Specializations built (or found not to pay) so far: each costs a rebuild.
    builds: u64,
    /// Breadth-first queue of one tree's build: the nodes of the full tree that entry `q`
    /// stands for (entry `q` becomes node `q` of the specialized tree).
    queue: Vec<u16>,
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
            + self.queue.capacity() * std::mem::size_of::<u16>()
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
        self.clock += 1;
        self.entries[index].last_use = self.clock;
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

    /// Builds the specialization for the current `shared` codes into a new entry (dropping the
    /// least recently used one first when they are full, and those whose nodes it overwrites)
    /// and returns its index.
    fn insert(&mut self, model: u64, forest: &Forest, rows: usize) -> usize {
        let total = forest.total;
        if self.live == MAX_ENTRIES
            && let Some(lru) = (0..self.live).min_by_key(|&i| self.entries[i].last_use)
        {
            self.drop_entry(lru);
        }
        // A specialization has at most the model's nodes: start from the beginning when it
        // might not fit before the end.
        if self.used + total > SPAN_MODELS * total {
            self.used = 0;
        }
        if self.live == self.entries.len() {
            self.entries.push(Entry::default());
        }
        let index = self.live;
        self.live += 1;
        self.builds += 1;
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
        entry.start = self.used;
        self.written = self.used;
        entry.pays = bound <= budget && self.build(forest, budget, &mut entry);
        entry.end = self.used;
        let (start, end) = (entry.start, self.written);
        self.entries[index] = entry;
        // Drop the kept specializations whose nodes the build overwrote.
        let mut i = 0;
        let mut index = index;
        while i < self.live {
            let e = &self.entries[i];
            if i != index && e.start < end && start < e.end {
                if self.live - 1 == index {
                    index = i;
                }
                self.drop_entry(i);
            } else {
                i += 1;
            }
        }
        index
    }

    /// Drops live entry `i` (the last live entry takes its place; its buffers are kept).
    fn drop_entry(&mut self, i: usize) {
        self.live -= 1;
        self.entries.swap(i, self.live);
    }

    /// Builds the specialized trees at the ring's head into `entry`; `false` (leaving the head
    /// where it was) when they would exceed `budget` nodes. Either way the nodes up to
    /// [`written`](Self::written) are overwritten.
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
        // Locals, so that the loop keeps lengths in registers (no reload after every store).
        if self.queue.len() < ROW_WINDOW {
            self.queue.resize(ROW_WINDOW, 0);
        }
        let queue = &mut self.queue[..];
        let shared = &self.shared[..];
        let nodes = &mut self.nodes[..];
        let values = &mut self.values[..];
        let mut base = start;
        let mut fits = true;
        for &source_base in &forest.bases {
            // Windows of the row walk's size: 16-bit node indices need no bounds checks.
            let source: &[CompactNode; ROW_WINDOW] = forest.nodes
                [source_base..source_base + ROW_WINDOW]
                .try_into()
                .expect("nodes are padded to a window past every tree");
            let source_values = &forest.values[source_base..];
            let out: &mut [CompactNode; ROW_WINDOW] = (&mut nodes[base..base + ROW_WINDOW])
                .try_into()
                .expect("the span is padded to a window past its end");
            let out_values = &mut values[base..];
            // Breadth-first, so queue entry `q` (a node of the full tree) becomes node `q` of
            // the specialized tree, and the tree is built level by level. The queue is a window
            // of the row walk's size, so 16-bit positions index it without bounds checks.
            let queue: &mut [u16; ROW_WINDOW] = (&mut queue[..ROW_WINDOW])
                .try_into()
                .expect("the queue holds a window");
            queue[0] = 0;
            let mut len = 1u16;
            let mut head = 0u16;
            let mut depth = 0u32;
            loop {
                let level_end = len;
                while head < level_end {
                    let q = head;
                    let mut p = queue[usize::from(q)];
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
                    if node.thr() == NEVER_RIGHT {
                        out[usize::from(q)] = CompactNode::new(0, NEVER_RIGHT, q);
                        out_values[usize::from(q)] = source_values[usize::from(p)];
                    } else {
                        // Positions stay below the full tree's node count, so they fit 16 bits.
                        out[usize::from(q)] = CompactNode::new(node.code(), node.thr(), len);
                        queue[usize::from(len)] = node.left();
                        queue[usize::from(len) + 1] = node.left() + 1;
                        len += 2;
                    }
                }
                if len == level_end {
                    break;
                }
                depth += 1;
            }
            entry.bases.push(base);
            entry.depths.push(depth);
            base += usize::from(len);
            if base - start > budget {
                fits = false;
                break;
            }
        }
        self.written = base;
        if !fits {
            return false;
        }
        self.used = base;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::super::{CompileSettings, CompiledEnsemble, Workspace};
    use crate::lightgbm::{read_feature_csv, read_model_file};

    /// A value of feature `f` in a random bin of its thresholds (xorshift on `state`): the
    /// middle of an inner bin, or one past either end.
    fn value_in_random_bin(compiled: &CompiledEnsemble, f: usize, state: &mut u64) -> f64 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        let t = &compiled
            .encoder
            .features
            .iter()
            .find(|b| b.feature == f)
            .unwrap()
            .thresholds;
        let i = (*state % (t.len() as u64 + 1)) as usize;
        match (i.checked_sub(1).map(|j| t[j]), t.get(i)) {
            (Some(a), Some(&b)) => a + (b - a) / 2.0,
            (Some(a), None) => a + 1.0,
            (None, Some(&b)) => b - 1.0,
            (None, None) => 0.0,
        }
    }

    /// A closed loop on the committed 12-feature paper model (features `v_lag0..5`,
    /// `u_lag0..5`): every control step has a new measured history, and each of its optimizer
    /// iterations evaluates one batch per horizon step k, whose rows share the lags k and older
    /// (the input lags from k + 1). Once the kept specializations are full, evicting them must
    /// keep the current step's, so each step builds one per horizon step, whatever came before;
    /// and the predictions stay bit-identical through the evictions.
    #[test]
    fn a_closed_loop_builds_each_specialization_once_per_step() {
        let dir = format!("{}/benches/data", env!("CARGO_MANIFEST_DIR"));
        let model = read_model_file(format!("{dir}/paper_12f.txt")).unwrap();
        let text = std::fs::read_to_string(format!("{dir}/paper_rows_12f.csv")).unwrap();
        let data = read_feature_csv(&text, &model.feature_names, true).unwrap();
        let compiled = CompiledEnsemble::compile(&model, &CompileSettings::default()).unwrap();
        let (nf, n) = (12, data.len() / 12);
        let (horizon, iterations, batch) = (6, 5, 50);
        // The sampled lags: a value in a random bin of the feature (the committed rows repeat
        // values, so that a whole batch might share a sampled lag's code by chance).
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut sample = |f: usize| value_in_random_bin(&compiled, f, &mut state);
        let mut ws = Workspace::new();
        let mut out = vec![0.0; batch];
        let mut rows = vec![0.0; batch * nf];
        for step in 0..30 {
            let history = &data[(step % n) * nf..][..nf];
            let before = ws.specialized.builds;
            for _ in 0..iterations {
                for k in 0..horizon {
                    for row in rows.chunks_exact_mut(nf) {
                        for (f, x) in row.iter_mut().enumerate() {
                            *x = sample(f);
                        }
                        row[k..6].copy_from_slice(&history[k..6]);
                        row[6 + k + 1..].copy_from_slice(&history[6 + k + 1..]);
                    }
                    compiled
                        .predict_batch_walk(&rows, &mut out, &mut ws)
                        .unwrap();
                    for (row, y) in rows.chunks_exact(nf).zip(&out) {
                        assert_eq!(y.to_bits(), model.predict_row(row).to_bits(), "step {step}");
                    }
                }
            }
            assert_eq!(
                ws.specialized.builds - before,
                horizon as u64,
                "step {step}"
            );
        }
    }

    /// Large batches make specializations of nearly the model's size pay, so that cycling
    /// through more patterns than the ring holds overwrites kept ones (dropped, then rebuilt when
    /// they come back), also by builds that stop over their budget; predictions stay
    /// bit-identical.
    #[test]
    fn specializations_overwritten_in_the_ring_are_rebuilt() {
        let dir = format!("{}/benches/data", env!("CARGO_MANIFEST_DIR"));
        let model = read_model_file(format!("{dir}/paper_12f.txt")).unwrap();
        let compiled = CompiledEnsemble::compile(&model, &CompileSettings::default()).unwrap();
        let nf = 12;
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut sample = |f: usize| value_in_random_bin(&compiled, f, &mut state);
        // (rows, histories, depths): nine specializations of 250 rows, each nearly the model's
        // size, overfill the ring (eight model sizes); builds for 80 rows stop over their budget
        // after writing most of a model's size; the small ones pay or not.
        let patterns: [(usize, usize, &[usize]); 4] = [
            (250, 3, &[1, 2, 4]),
            (80, 1, &[1, 2]),
            (20, 1, &[4, 10]),
            (10, 1, &[4, 10]),
        ];
        let bases: Vec<Vec<Vec<f64>>> = patterns
            .iter()
            .map(|&(_, n, _)| (0..n).map(|_| (0..nf).map(&mut sample).collect()).collect())
            .collect();
        let mut ws = Workspace::new();
        for round in 0..3 {
            for (&(batch, _, depths), bases) in patterns.iter().zip(&bases) {
                let mut out = vec![0.0; batch];
                let mut rows = vec![0.0; batch * nf];
                for (b, base) in bases.iter().enumerate() {
                    for &shared in depths {
                        for row in rows.chunks_exact_mut(nf) {
                            for (f, x) in row.iter_mut().enumerate() {
                                *x = sample(f);
                            }
                            row[nf - shared..].copy_from_slice(&base[nf - shared..]);
                        }
                        compiled
                            .predict_batch_walk(&rows, &mut out, &mut ws)
                            .unwrap();
                        for (row, y) in rows.chunks_exact(nf).zip(&out) {
                            assert_eq!(
                                y.to_bits(),
                                model.predict_row(row).to_bits(),
                                "batch {batch}, round {round}, base {b}, {shared} shared"
                            );
                        }
                    }
                }
            }
        }
    }
}
