//! Compact nodes and the branch-free, level-by-level walk of a batch of rows.
//!
//! Every tree is laid out breadth-first in one node array so that the two children of a node are
//! adjacent: the step is `node = left + (code > thr)`, with no data-dependent branch. Leaves are
//! nodes that point to themselves and never go right, so a walk of a fixed number of levels (the
//! tree's depth) ends on the leaf of every row, whatever the row's path length.
//!
//! Several walks run in lockstep ("lanes"): the rows of a batch through one tree, or, for the
//! last few rows of a batch, one row through several trees. Lanes are independent, so the CPU
//! overlaps their memory loads. Leaf values are then added to each row's sum in model order.

use super::bins::{NEVER_RIGHT, RowEncoder};
use super::error::{CompileError, Result};
use crate::model::Tree;

/// Number of walks run in lockstep.
pub(crate) const LANES: usize = 8;

/// A node in 8 bytes: the slot whose code it compares, the code threshold (go right when
/// `code > thr`), and the index of its left child (the right child is `left + 1`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct CompactNode {
    /// Index of the code in a row's codes.
    pub slot: u16,
    /// Go right when the code is greater; [`NEVER_RIGHT`] for a leaf.
    pub thr: u16,
    /// Index of the left child in the node array; a leaf's own index.
    pub left: u32,
}

/// Up to [`LANES`] trees walked together for one row (used for the rows left over after the
/// batch is cut into groups of `LANES` rows).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TreeGroup {
    /// Root of each lane's tree (unused lanes repeat lane 0).
    pub roots: [u32; LANES],
    /// Model index of each lane's tree.
    pub trees: [usize; LANES],
    /// Number of lanes in use.
    pub len: usize,
    /// Levels to walk: the deepest tree of the group.
    pub depth: u32,
}

/// All trees of a model as compact nodes.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Forest {
    /// The nodes of all trees, each tree breadth-first.
    pub nodes: Vec<CompactNode>,
    /// Leaf value per node (0 for internal nodes).
    pub values: Vec<f64>,
    /// Root node index per tree, in model order.
    pub roots: Vec<u32>,
    /// Depth (levels from the root to the deepest leaf) per tree, in model order.
    pub depths: Vec<u32>,
    /// Trees grouped for single-row walks, deepest first so lanes of a group have similar depths.
    pub groups: Vec<TreeGroup>,
}

/// The slot and code threshold of each internal node of one tree.
pub(crate) type NodeCodes = Vec<(u16, u16)>;

impl Forest {
    /// Lay out `trees` given the slot and code threshold of every internal node.
    pub fn build(trees: &[Tree], node_codes: &[NodeCodes]) -> Result<Self> {
        let total: usize = trees.iter().map(|t| 2 * t.num_internal() + 1).sum();
        if total > u32::MAX as usize {
            return Err(CompileError::TooManyNodes {
                count: total,
                max: u32::MAX as usize,
            });
        }
        let leaf = |pos: u32| CompactNode {
            slot: 0,
            thr: NEVER_RIGHT,
            left: pos,
        };
        let mut nodes = vec![leaf(0); total];
        let mut values = vec![0.0; total];
        let mut roots = Vec::with_capacity(trees.len());
        let mut depths = Vec::with_capacity(trees.len());
        let mut queue = std::collections::VecDeque::new();
        let mut base = 0usize;
        for (tree, codes) in trees.iter().zip(node_codes) {
            let root = base as u32;
            let mut next_free = base + 1;
            let mut depth = 0u32;
            // (child reference as in the tree arrays, position in `nodes`, level)
            let first = if tree.num_internal() == 0 { -1 } else { 0 };
            queue.push_back((first, root, 0u32));
            while let Some((child, pos, level)) = queue.pop_front() {
                if child >= 0 {
                    let n = child as usize;
                    let left = next_free as u32;
                    next_free += 2;
                    let (slot, thr) = codes[n];
                    nodes[pos as usize] = CompactNode { slot, thr, left };
                    queue.push_back((tree.left_child[n], left, level + 1));
                    queue.push_back((tree.right_child[n], left + 1, level + 1));
                } else {
                    nodes[pos as usize] = leaf(pos);
                    values[pos as usize] = tree.leaf_value[!child as usize];
                    depth = depth.max(level);
                }
            }
            roots.push(root);
            depths.push(depth);
            base = next_free;
        }
        let mut by_depth: Vec<usize> = (0..trees.len()).collect();
        by_depth.sort_by_key(|&t| std::cmp::Reverse(depths[t]));
        let groups = by_depth
            .chunks(LANES)
            .map(|chunk| {
                let mut g = TreeGroup {
                    roots: [roots[chunk[0]]; LANES],
                    trees: [chunk[0]; LANES],
                    len: chunk.len(),
                    depth: depths[chunk[0]],
                };
                for (lane, &t) in chunk.iter().enumerate() {
                    g.roots[lane] = roots[t];
                    g.trees[lane] = t;
                }
                g
            })
            .collect();
        Ok(Self {
            nodes,
            values,
            roots,
            depths,
            groups,
        })
    }

    /// Number of trees.
    pub fn num_trees(&self) -> usize {
        self.roots.len()
    }

    /// The sum of tree outputs, in model order, for `out.len()` rows whose codes are in `codes`
    /// (row-major, `stride` codes per row). `leaf_buf` holds one value per tree.
    pub fn sum_block(&self, codes: &[u16], stride: usize, out: &mut [f64], leaf_buf: &mut [f64]) {
        let rows = out.len();
        out.fill(0.0);
        let full = rows / LANES * LANES;
        if full > 0 {
            for (&root, &depth) in self.roots.iter().zip(&self.depths) {
                for (g, sums) in out[..full].chunks_exact_mut(LANES).enumerate() {
                    let base: [usize; LANES] =
                        std::array::from_fn(|lane| (g * LANES + lane) * stride);
                    let leaves = walk(&self.nodes, codes, [root; LANES], base, depth);
                    for (sum, leaf) in sums.iter_mut().zip(leaves) {
                        *sum += self.values[leaf as usize];
                    }
                }
            }
        }
        for (r, sum) in out.iter_mut().enumerate().skip(full) {
            let base = [r * stride; LANES];
            for g in &self.groups {
                let leaves = walk(&self.nodes, codes, g.roots, base, g.depth);
                for lane in 0..g.len {
                    leaf_buf[g.trees[lane]] = self.values[leaves[lane] as usize];
                }
            }
            for &v in &leaf_buf[..self.num_trees()] {
                *sum += v;
            }
        }
    }
}

/// Walk `LANES` independent (row, tree) pairs `depth` levels down from `cur`; lane `l` reads the
/// codes starting at `base[l]`.
#[inline(always)]
fn walk(
    nodes: &[CompactNode],
    codes: &[u16],
    mut cur: [u32; LANES],
    base: [usize; LANES],
    depth: u32,
) -> [u32; LANES] {
    for _ in 0..depth {
        for lane in 0..LANES {
            let node = nodes[cur[lane] as usize];
            let code = codes[base[lane] + node.slot as usize];
            cur[lane] = node.left + u32::from(code > node.thr);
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
