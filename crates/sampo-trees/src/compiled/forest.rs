//! Compact nodes and the branch-free, level-by-level walk of a batch of rows.
//!
//! Every tree is laid out breadth-first in one node array so that the two children of a node are
//! adjacent: the step is `node = left + (code > thr)`, with no data-dependent branch. Leaves are
//! nodes that point to themselves and never go right, so a walk of a fixed number of levels (the
//! tree's depth) ends on the leaf of every row, whatever the row's path length.
//!
//! Several walks run in lockstep ("lanes"): [`LANES`] rows of a batch through one tree, or, for
//! the last few rows of a batch, one row through [`TREE_LANES`] trees (a last group of at least
//! half the lanes walks as a padded group instead). Lanes are independent, so the CPU overlaps
//! their memory loads, which is what bounds the walk. Leaf values are then added to each row's
//! sum in model order.

use super::bins::{Code, NEVER_RIGHT, RowEncoder};
use super::error::{CompileError, Result};
use crate::model::Tree;

/// Number of walks run in lockstep. A node step waits on two dependent loads, so more lanes hide
/// more latency until their cursors no longer fit the registers. Measured on the development
/// machine (AMD EPYC, x86-64) by editing this constant and running
/// `cargo bench -p sampo-trees --bench inference -- lightgbm_12f/compiled/50` on each build in
/// turn (2026-12-13, two rounds): fastest samples 658-673 / 550-564 / 611-619 / 695-705 /
/// 608-619 ns per row with 8 / 10 / 12 / 14 / 16 lanes.
pub(crate) const LANES: usize = 10;
/// Number of trees one row walks at once (the rows after the last group of [`LANES`] rows).
pub(crate) const TREE_LANES: usize = 8;
/// Most code slots per row: a node stores `slot * LANES` in 16 bits.
pub(crate) const MAX_SLOTS: usize = (u16::MAX as usize + 1) / LANES;
/// Most nodes (internal nodes plus leaves) per tree: node indices are local to their tree and
/// fit 16 bits.
pub(crate) const MAX_TREE_NODES: usize = u16::MAX as usize + 1;

/// A node in 8 bytes: where its code sits in a row group's codes (`slot * LANES`), the code
/// threshold (go right when `code > thr`), and the tree-local index of its left child (the right
/// child is `left + 1`). Aligned to 8 bytes so a node index scales by the addressing mode.
///
/// The threshold and the left child share one 32-bit key, threshold in the high half, and codes
/// are stored in the high half of a 32-bit word ([`Code`]), so one comparison of the stored code
/// with the key gives the direction and the key's low half is the left child: a node step is
/// three loads (code offset, key, code) and five instructions. (Offset and threshold in one word
/// took six: the split costs two register moves.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C, align(8))]
pub(crate) struct CompactNode {
    /// The code threshold in the high 16 bits (go right when the code is greater,
    /// [`NEVER_RIGHT`] for a leaf); the tree-local index of the left child in the low 16 bits (a
    /// leaf's own index). 16 bits, so `left + 1` is below [`ROW_WINDOW`] by its type and the row
    /// walk needs no index mask.
    key: u32,
    /// `slot * LANES`: the offset of the node's code in lane-interleaved group codes.
    pub code: u16,
}

impl CompactNode {
    /// A node reading the code at offset `code`, going right when it is greater than `thr`.
    pub fn new(code: u16, thr: u16, left: u16) -> Self {
        Self {
            key: u32::from(left) | (u32::from(thr) << 16),
            code,
        }
    }

    /// The offset of the node's code in lane-interleaved group codes (`slot * LANES`).
    #[inline(always)]
    pub fn code(self) -> u16 {
        self.code
    }

    /// The code threshold: go right when the code is greater.
    #[inline(always)]
    pub fn thr(self) -> u16 {
        (self.key >> 16) as u16
    }

    /// Tree-local index of the left child (a leaf's own index).
    #[inline(always)]
    pub fn left(self) -> u16 {
        self.key as u16
    }

    /// Whether a row whose stored code is `code` goes right: `code >> 16 > thr`, as one
    /// comparison (the key's low half, the left child, is below `1 << 16`).
    #[inline(always)]
    pub fn goes_right(self, code: Code) -> bool {
        code > self.key
    }
}

/// Up to [`TREE_LANES`] trees walked together for one row (used for the rows left over after the
/// batch is cut into groups of [`LANES`] rows).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TreeGroup {
    /// Model index of each lane's tree (unused lanes repeat lane 0).
    pub trees: [usize; TREE_LANES],
    /// Number of lanes in use.
    pub len: usize,
    /// Levels to walk: the deepest tree of the group.
    pub depth: u32,
}

/// All trees of a model as compact nodes.
///
/// Index bounds are proven rather than checked in the walk: every tree is read through a window
/// of nodes starting at its first node (the node array padded at the end), and a row group's
/// codes through a window of `CW` codes. The row walk's window holds [`ROW_WINDOW`] nodes, so
/// `left + (code > thr)` is in bounds by its type; the single-row walks use a window of `NW`
/// nodes (a power of two at least as large as every tree) and mask node indices by `NW - 1`,
/// which never changes a valid index. Code indices are bounded by their type (see
/// `code_index`).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Forest {
    /// The nodes of all trees, each tree breadth-first, padded at the end so that a window of
    /// [`ROW_WINDOW`] nodes fits from every tree's first node.
    pub nodes: Vec<CompactNode>,
    /// Leaf value per node (0 for internal nodes and padding), padded at the end so that a
    /// window of `node_window` values fits from every tree's first node.
    pub values: Vec<f64>,
    /// Nodes of all trees (without the padding).
    pub total: usize,
    /// Index of each tree's root (first node) in `nodes`, in model order.
    pub bases: Vec<usize>,
    /// Depth (levels from the root to the deepest leaf) per tree, in model order.
    pub depths: Vec<u32>,
    /// Trees grouped for single-row walks, deepest first so lanes of a group have similar depths.
    pub groups: Vec<TreeGroup>,
    /// For small trees (the 512-node window), a copy of the nodes by group: group `g`, lane `l`
    /// at `(g * TREE_LANES + l) * 512`, so one window covers a group and a lane's offset is a
    /// constant. Empty for the large window (the copy would take 4 MiB per group).
    pub grouped: Vec<CompactNode>,
    /// Node window: 512 or 65536.
    pub node_window: usize,
    /// Code window of a row group: [`SMALL_WINDOW`] or [`LARGE_WINDOW`].
    pub code_window: usize,
    /// Internal nodes per code slot, over all trees (bounds the size of a forest specialized to
    /// a batch's shared codes, see `specialize`).
    pub slot_nodes: Vec<usize>,
}

/// The slot and code threshold of each internal node of one tree.
pub(crate) type NodeCodes = Vec<(u16, u16)>;

impl Forest {
    /// Lay out `trees` given the slot and code threshold of every internal node; `num_slots` is
    /// the number of codes per row.
    pub fn build(trees: &[Tree], node_codes: &[NodeCodes], num_slots: usize) -> Result<Self> {
        let largest = trees
            .iter()
            .map(|t| 2 * t.num_internal() + 1)
            .max()
            .unwrap_or(1);
        if largest > MAX_TREE_NODES {
            return Err(CompileError::TooManyNodes {
                count: largest,
                max: MAX_TREE_NODES,
            });
        }
        let node_window = if largest <= SMALL_TREE {
            SMALL_TREE
        } else {
            MAX_TREE_NODES
        };
        let code_window = if num_slots * LANES <= SMALL_CODES {
            SMALL_CODES + LANES
        } else {
            LARGE_WINDOW
        };
        let total: usize = trees.iter().map(|t| 2 * t.num_internal() + 1).sum();
        let last = trees.last().map_or(0, |t| 2 * t.num_internal() + 1);
        // The row walk reads every tree through a window of ROW_WINDOW nodes.
        let padded = total - last + node_window.max(ROW_WINDOW);
        // Positions are below MAX_TREE_NODES (checked above), so they fit 16 bits.
        let leaf = |pos: u32| CompactNode::new(0, NEVER_RIGHT, pos as u16);
        let mut nodes = vec![CompactNode::default(); padded];
        let mut values = vec![0.0; total - last + node_window];
        let mut bases = Vec::with_capacity(trees.len());
        let mut depths = Vec::with_capacity(trees.len());
        let mut queue = std::collections::VecDeque::new();
        let mut base = 0usize;
        for (tree, codes) in trees.iter().zip(node_codes) {
            let tree_nodes = &mut nodes[base..base + 2 * tree.num_internal() + 1];
            let tree_values = &mut values[base..base + 2 * tree.num_internal() + 1];
            let mut next_free = 1u32;
            let mut depth = 0u32;
            // (child reference as in the tree arrays, local position, level)
            let first = if tree.num_internal() == 0 { -1 } else { 0 };
            queue.push_back((first, 0u32, 0u32));
            while let Some((child, pos, level)) = queue.pop_front() {
                if child >= 0 {
                    let n = child as usize;
                    let left = next_free;
                    next_free += 2;
                    let (slot, thr) = codes[n];
                    // slot < MAX_SLOTS, checked by the caller, so the offset fits 16 bits.
                    let code = (slot as usize * LANES) as u16;
                    tree_nodes[pos as usize] = CompactNode::new(code, thr, left as u16);
                    queue.push_back((tree.left_child[n], left, level + 1));
                    queue.push_back((tree.right_child[n], left + 1, level + 1));
                } else {
                    tree_nodes[pos as usize] = leaf(pos);
                    tree_values[pos as usize] = tree.leaf_value[!child as usize];
                    depth = depth.max(level);
                }
            }
            bases.push(base);
            depths.push(depth);
            base += next_free as usize;
        }
        let mut by_depth: Vec<usize> = (0..trees.len()).collect();
        by_depth.sort_by_key(|&t| std::cmp::Reverse(depths[t]));
        let groups = by_depth
            .chunks(TREE_LANES)
            .map(|chunk| {
                let mut g = TreeGroup {
                    trees: [chunk[0]; TREE_LANES],
                    len: chunk.len(),
                    depth: depths[chunk[0]],
                };
                g.trees[..chunk.len()].copy_from_slice(chunk);
                g
            })
            .collect::<Vec<TreeGroup>>();
        let mut grouped = Vec::new();
        if node_window == SMALL_TREE {
            grouped.reserve(groups.len() * GROUP_WINDOW);
            for g in &groups {
                for &t in &g.trees {
                    grouped.extend_from_slice(&nodes[bases[t]..bases[t] + SMALL_TREE]);
                }
            }
        }
        let mut slot_nodes = vec![0; num_slots];
        for &(slot, _) in node_codes.iter().flatten() {
            slot_nodes[usize::from(slot)] += 1;
        }
        Ok(Self {
            nodes,
            values,
            total,
            bases,
            depths,
            groups,
            grouped,
            node_window,
            code_window,
            slot_nodes,
        })
    }

    /// Number of trees.
    pub fn num_trees(&self) -> usize {
        self.bases.len()
    }

    /// Leaf values [`sum_block`](Self::sum_block) needs room for: one per tree for each row
    /// after the last whole group, of which there are fewer than [`MIN_PADDED_GROUP`] (a larger
    /// remainder walks as a padded group).
    pub fn leaf_buffer_len(&self) -> usize {
        (MIN_PADDED_GROUP - 1) * self.num_trees()
    }

    /// Codes a workspace must hold for `rows` rows of `stride` codes: whole groups of [`LANES`]
    /// rows, and room for the last group's code window.
    pub fn codes_len(&self, rows: usize, stride: usize) -> usize {
        let group = stride * LANES;
        let groups = rows.div_ceil(LANES);
        // The single-row walk reads the window from the row's lane on, up to LANES - 1 further.
        (groups * group).max(groups.saturating_sub(1) * group + LANES - 1 + self.code_window)
    }

    /// The sum of tree outputs, in model order, for `out.len()` rows whose codes are in `codes`:
    /// groups of [`LANES`] rows, each group `stride * LANES` codes, lane-interleaved (slot `s` of
    /// the group's row `l` at `s * LANES + l`), and at least [`codes_len`](Self::codes_len)
    /// long. `leaf_buf` holds [`leaf_buffer_len`](Self::leaf_buffer_len) values.
    pub fn sum_block(&self, codes: &[Code], stride: usize, out: &mut [f64], leaf_buf: &mut [f64]) {
        match (self.node_window, self.code_window) {
            (SMALL_TREE, SMALL_WINDOW) => {
                self.sum_block_in::<SMALL_TREE, SMALL_WINDOW>(codes, stride, out, leaf_buf)
            }
            (SMALL_TREE, _) => {
                self.sum_block_in::<SMALL_TREE, LARGE_WINDOW>(codes, stride, out, leaf_buf)
            }
            (_, SMALL_WINDOW) => {
                self.sum_block_in::<65536, SMALL_WINDOW>(codes, stride, out, leaf_buf)
            }
            _ => self.sum_block_in::<65536, LARGE_WINDOW>(codes, stride, out, leaf_buf),
        }
    }

    fn node_window<const NW: usize>(&self, tree: usize) -> &[CompactNode; NW] {
        let base = self.bases[tree];
        self.nodes[base..base + NW]
            .try_into()
            .expect("nodes are padded to a window past every tree")
    }

    fn sum_block_in<const NW: usize, const CW: usize>(
        &self,
        codes: &[Code],
        stride: usize,
        out: &mut [f64],
        leaf_buf: &mut [f64],
    ) {
        let rows = out.len();
        out.fill(0.0);
        let group_len = stride * LANES;
        let code_window = |start: usize| -> &[Code; CW] {
            codes[start..start + CW]
                .try_into()
                .expect("codes are padded to a window past every group")
        };
        // A last partial group of at least MIN_PADDED_GROUP rows walks as a whole group (its
        // spare lanes walk whatever codes the workspace holds there, and are dropped): a tail
        // row walking TREE_LANES trees at once costs about twice a lane of the row walk.
        let mut full = rows / LANES * LANES;
        if rows - full >= MIN_PADDED_GROUP {
            full = rows;
        }
        if full > 0 {
            sum_groups::<NW, CW>(
                &self.nodes,
                &self.values,
                &self.bases,
                &self.depths,
                codes,
                group_len,
                &mut out[..full],
            );
        }
        let n_trees = self.num_trees();
        if full < rows && n_trees > 0 {
            // The last rows, fewer than a group, each walk TREE_LANES trees at once. Rows are the
            // inner loop so that a tree group's nodes stay in cache across them; the leaf values
            // are summed per row in model order afterwards.
            let tail = rows - full;
            let leaf_values = &mut leaf_buf[..tail * n_trees];
            let tail_start = full / LANES * group_len;
            if NW == SMALL_TREE && !self.grouped.is_empty() {
                for (g, windows) in self
                    .groups
                    .iter()
                    .zip(self.grouped.chunks_exact(GROUP_WINDOW))
                {
                    let windows: &[CompactNode; GROUP_WINDOW] =
                        windows.try_into().expect("whole group windows");
                    for (lane, row_leaves) in leaf_values.chunks_exact_mut(n_trees).enumerate() {
                        // A window starting at the row's lane: its codes are at the nodes' offsets.
                        let row_codes = code_window(tail_start + lane);
                        let leaves = walk_group(windows, row_codes, g.depth);
                        for (&t, &leaf) in g.trees[..g.len].iter().zip(&leaves) {
                            row_leaves[t] = self.values[self.bases[t] + leaf as usize];
                        }
                    }
                }
            } else {
                for g in &self.groups {
                    let windows = g.trees.map(|t| self.node_window::<NW>(t));
                    for (lane, row_leaves) in leaf_values.chunks_exact_mut(n_trees).enumerate() {
                        let row_codes = code_window(tail_start + lane);
                        let leaves = walk_trees(windows, row_codes, g.depth);
                        for (&t, &leaf) in g.trees[..g.len].iter().zip(&leaves) {
                            row_leaves[t] = self.values[self.bases[t] + leaf as usize];
                        }
                    }
                }
            }
            for (sum, row_leaves) in out[full..]
                .iter_mut()
                .zip(leaf_values.chunks_exact(n_trees))
            {
                for &v in row_leaves {
                    *sum += v;
                }
            }
        }
    }
}

/// Adds to `out` (one sum per row, rows in whole or padded groups of [`LANES`]) the leaf values
/// of every tree of a forest given as its parts: trees in model order, tree `t` starting at
/// `bases[t]` in `nodes` (padded so that a window of [`ROW_WINDOW`] nodes fits from every base)
/// and walked `depths[t]` levels, its leaf values at the same indices in `values` (padded so
/// that a window of `NW` values fits from every base; `NW`, a power of two, is at least every
/// tree's node count). `codes` holds the groups' lane-interleaved codes, `group_len` per group,
/// padded as [`Forest::codes_len`] says.
///
/// Groups are the outer loop and trees the inner one, so that a group's sums stay in registers
/// across the trees (the same additions in the same order as tree by tree).
pub(crate) fn sum_groups<const NW: usize, const CW: usize>(
    nodes: &[CompactNode],
    values: &[f64],
    bases: &[usize],
    depths: &[u32],
    codes: &[Code],
    group_len: usize,
    out: &mut [f64],
) {
    let code_window = |start: usize| -> &[Code; CW] {
        codes[start..start + CW]
            .try_into()
            .expect("codes are padded to a window past every group")
    };
    for (g, out_sums) in out.chunks_mut(LANES).enumerate() {
        let group_codes = code_window(g * group_len);
        let mut sums = [0.0; LANES];
        sums[..out_sums.len()].copy_from_slice(out_sums);
        for (&base, &depth) in bases.iter().zip(depths) {
            let tree_nodes: &[CompactNode; ROW_WINDOW] = nodes[base..base + ROW_WINDOW]
                .try_into()
                .expect("nodes are padded to a window past every tree");
            let tree_values: &[f64; NW] = values[base..base + NW]
                .try_into()
                .expect("values are padded to a window past every tree");
            let leaves = walk_rows(tree_nodes, group_codes, depth);
            for (sum, leaf) in sums.iter_mut().zip(leaves) {
                // A leaf's index is below the tree's node count, so the mask changes nothing
                // and spares the bounds check.
                *sum += tree_values[leaf & (NW - 1)];
            }
        }
        out_sums.copy_from_slice(&sums[..out_sums.len()]);
    }
}

/// Node window of the row walk: any 16-bit left child plus one, so `left + (code > thr)` is in
/// bounds by its type.
pub(crate) const ROW_WINDOW: usize = MAX_TREE_NODES + 1;

/// Rows from which a last partial group of rows is walked as a whole group (see
/// [`Forest::sum_block`]).
pub(crate) const MIN_PADDED_GROUP: usize = LANES / 2;

/// Node window of models whose trees have at most 512 nodes (256 leaves).
pub(crate) const SMALL_TREE: usize = 512;
/// A tree group's window in [`Forest::grouped`].
const GROUP_WINDOW: usize = TREE_LANES * SMALL_TREE;

/// Group codes of a model with at most `SMALL_CODES / LANES` slots fit a small window.
const SMALL_CODES: usize = 256;
/// The small code window: node code offsets below [`SMALL_CODES`] plus a lane.
pub(crate) const SMALL_WINDOW: usize = SMALL_CODES + LANES;
/// The large code window: any 16-bit node code offset plus a lane (`u16::MAX + LANES - 1` is
/// its last index), so no offset needs a bounds check.
pub(crate) const LARGE_WINDOW: usize = u16::MAX as usize + LANES;

/// Index of a lane's code in a code window of `CW` entries: `code + lane`. The truncation to 8
/// bits for the small window never changes a valid offset (< 256) and, like the 16-bit type of
/// `code` for the large window, lets the compiler prove the index in bounds; the lane becomes
/// part of the address.
#[inline(always)]
fn code_index<const CW: usize>(code: u16, lane: usize) -> usize {
    if CW == SMALL_WINDOW {
        usize::from(code as u8) + lane
    } else {
        usize::from(code) + lane
    }
}

/// Walk the [`LANES`] rows of a group `depth` levels down one tree; lane `l` reads its codes at
/// `node.code + l`. Node indices are `u16 + bool`, below [`ROW_WINDOW`] by their types, so the
/// compiler drops the bounds checks without a mask.
#[inline(always)]
fn walk_rows<const CW: usize>(
    nodes: &[CompactNode; ROW_WINDOW],
    codes: &[Code; CW],
    depth: u32,
) -> [usize; LANES] {
    // usize lanes: the index needs no zero extension between levels.
    let mut cur = [0usize; LANES];
    let mut level = 0;
    while level < depth {
        let steps = (depth - level).min(EXIT_CHECK_LEVELS);
        for _ in 0..steps {
            for (lane, c) in cur.iter_mut().enumerate() {
                let node = nodes[*c];
                let right = node.goes_right(codes[code_index::<CW>(node.code(), lane)]);
                *c = usize::from(node.left()) + usize::from(right);
            }
        }
        level += steps;
        // Leaves stay put, so once every lane is on one the remaining levels change nothing.
        // (A leaf's threshold is NEVER_RIGHT, all ones: the AND of the keys keeps it in its
        // high half exactly when every lane is on a leaf, without a branch per lane.)
        if level < depth
            && cur.iter().fold(u32::MAX, |all, &c| all & nodes[c].key) >> 16
                == u32::from(NEVER_RIGHT)
        {
            break;
        }
    }
    cur
}

/// Levels [`walk_rows`] walks between checks whether all its lanes have reached leaves: rows of
/// one batch often end well above a tree's deepest leaf, and a check costs about a level.
const EXIT_CHECK_LEVELS: u32 = 4;

/// [`walk_trees`] over a group's contiguous copy: lane `l`'s tree at `l * SMALL_TREE`.
#[inline(always)]
fn walk_group<const CW: usize>(
    nodes: &[CompactNode; GROUP_WINDOW],
    codes: &[Code; CW],
    depth: u32,
) -> [u32; TREE_LANES] {
    let mut cur = [0u32; TREE_LANES];
    for _ in 0..depth {
        for (lane, c) in cur.iter_mut().enumerate() {
            let node = nodes[lane * SMALL_TREE + (*c as usize & (SMALL_TREE - 1))];
            let code = codes[code_index::<CW>(node.code(), 0)];
            *c = u32::from(node.left()) + u32::from(node.goes_right(code));
        }
    }
    cur
}

/// Walk one row `depth` levels down [`TREE_LANES`] trees at once; `codes` is a window starting at
/// the row's lane, so the row's code for a node is at `node.code`.
#[inline(always)]
fn walk_trees<const NW: usize, const CW: usize>(
    nodes: [&[CompactNode; NW]; TREE_LANES],
    codes: &[Code; CW],
    depth: u32,
) -> [u32; TREE_LANES] {
    let mut cur = [0u32; TREE_LANES];
    for _ in 0..depth {
        for (tree_nodes, c) in nodes.iter().zip(cur.iter_mut()) {
            let node = tree_nodes[*c as usize & (NW - 1)];
            let code = codes[code_index::<CW>(node.code(), 0)];
            *c = u32::from(node.left()) + u32::from(node.goes_right(code));
        }
    }
    cur
}

/// Check everything about `tree` that the compiled form and the reference evaluator rely on, so
/// that neither can index out of bounds or loop.
pub(crate) fn validate_tree(index: usize, tree: &Tree, num_features: usize) -> Result<()> {
    let shape = |message: String| CompileError::TreeShape {
        tree: index,
        message,
    };
    let n_int = tree.num_internal();
    let n_leaves = tree.num_leaves();
    if n_leaves != n_int + 1 {
        return Err(shape(format!(
            "{n_leaves} leaf values for {n_int} internal nodes (expected {})",
            n_int + 1
        )));
    }
    for (name, len) in [
        ("threshold", tree.threshold.len()),
        ("decision_type", tree.decision_type.len()),
        ("left_child", tree.left_child.len()),
        ("right_child", tree.right_child.len()),
    ] {
        if len != n_int {
            return Err(shape(format!(
                "{name} has {len} entries, split_feature has {n_int}"
            )));
        }
    }
    let mut seen_internal = vec![false; n_int];
    let mut seen_leaf = vec![false; n_leaves];
    if n_int > 0 {
        seen_internal[0] = true;
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            for child in [tree.left_child[n], tree.right_child[n]] {
                let seen = if child >= 0 {
                    seen_internal.get_mut(child as usize)
                } else {
                    seen_leaf.get_mut(!child as usize)
                };
                match seen {
                    None => {
                        return Err(shape(format!("node {n}: child {child} out of range")));
                    }
                    Some(true) => {
                        return Err(shape(format!(
                            "node {n}: child {child} is reached twice (shared child or cycle)"
                        )));
                    }
                    Some(flag) => *flag = true,
                }
                if child >= 0 {
                    stack.push(child as usize);
                }
            }
        }
    }
    for n in 0..n_int {
        let feature = tree.split_feature[n];
        if feature as usize >= num_features {
            return Err(CompileError::FeatureOutOfRange {
                tree: index,
                node: n,
                feature,
                num_features,
            });
        }
        let threshold = tree.threshold[n];
        if tree.decision_type[n] & crate::model::CATEGORICAL_MASK != 0 {
            let cat = |message: String| CompileError::CategoricalSplit {
                tree: index,
                node: n,
                message,
            };
            if !(threshold.is_finite() && threshold >= 0.0) {
                return Err(cat(format!("threshold {threshold} is not a bitset index")));
            }
            let k = threshold as usize;
            if k + 1 >= tree.cat_boundaries.len() {
                return Err(cat(format!(
                    "bitset index {k} needs cat_boundaries[{}], which has {} entries",
                    k + 1,
                    tree.cat_boundaries.len()
                )));
            }
            let (start, end) = (tree.cat_boundaries[k], tree.cat_boundaries[k + 1]);
            if start > end || end as usize > tree.cat_threshold.len() {
                return Err(cat(format!(
                    "bitset {start}..{end} outside cat_threshold ({} words)",
                    tree.cat_threshold.len()
                )));
            }
        } else if threshold.is_nan() {
            return Err(CompileError::NanThreshold {
                tree: index,
                node: n,
            });
        }
    }
    Ok(())
}

/// Build the encoder's node codes: the slot and code threshold of every internal node.
pub(crate) fn node_codes(trees: &[Tree], encoder: &RowEncoder) -> Vec<NodeCodes> {
    use super::bins::count_below;
    use crate::model::{CATEGORICAL_MASK, MissingType};
    let mut feature_index = std::collections::HashMap::new();
    for (i, bins) in encoder.features.iter().enumerate() {
        feature_index.insert(bins.feature, i);
    }
    let mut categorical = encoder.categorical.iter().enumerate();
    trees
        .iter()
        .map(|tree| {
            (0..tree.num_internal())
                .map(|n| {
                    let dt = tree.decision_type[n];
                    if dt & CATEGORICAL_MASK != 0 {
                        // Categorical slots were created in (tree, node) order.
                        let (i, _) = categorical.next().expect("one slot per categorical split");
                        ((encoder.first_categorical_slot + i) as u16, 0)
                    } else {
                        let bins =
                            &encoder.features[feature_index[&(tree.split_feature[n] as usize)]];
                        let view = super::view_of(
                            MissingType::from_decision_type(dt).unwrap_or(MissingType::None),
                            dt,
                        );
                        let v = bins
                            .views
                            .iter()
                            .position(|&w| w == view)
                            .expect("every view in use has a slot");
                        let thr = count_below(&bins.thresholds, tree.threshold[n]) + 1;
                        ((bins.first_slot + v) as u16, thr as u16)
                    }
                })
                .collect()
        })
        .collect()
}
