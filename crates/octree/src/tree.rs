//! The occupancy octree: node pool, updates, queries, pruning.
//!
//! # Storage
//! Nodes live in a pool of *blocks*; a block holds the 8 children of one inner node
//! (`[Node; 8]`; which of them exist is one mask byte per block, kept apart), so a node is
//! addressed by a `u32` `block·8 + slot`. Block 0 is a pseudo block whose slot 0 is the
//! root. A node is 8 bytes (`f32` log-odds + `u32` index of its child block, or `NONE`);
//! an inner node costs its 64-byte child block plus the mask byte. OctoMap spends 16 bytes
//! per node plus 64 bytes per inner node. With `--threads N` a scan's update runs on
//! disjoint subtrees of this one pool in parallel (`par.rs`).
//!
//! # Semantics
//! Every update reproduces OctoMap 1.9.7 (`OccupancyOcTreeBase::updateNode`) exactly:
//! early exit at the clamping thresholds, expansion of pruned leaves, new nodes at 0.0,
//! `f32` log-odds with clamping, and (unless lazy) pruning and max-of-children on the way
//! back up at every level.
use crate::key::{KeyMap, OcTreeKey, TREE_DEPTH};
use std::collections::HashMap;

/// "No child block" marker.
pub(crate) const NONE: u32 = u32::MAX;
/// Node id of the root.
pub(crate) const ROOT: u32 = 0;

#[derive(Clone, Copy, Debug)]
pub(crate) struct Node {
    pub(crate) value: f32,
    pub(crate) children: u32,
}

/// The 8 children of one inner node: exactly one 64-byte cache line. Which of them exist
/// is kept apart, in `OcTree::masks` (one byte per block), so that a descent touches one
/// line per level and the masks, which are small, stay in cache.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(crate) struct Block {
    pub(crate) nodes: [Node; 8],
}

pub(crate) const EMPTY_NODE: Node = Node {
    value: 0.0,
    children: NONE,
};
pub(crate) const EMPTY_BLOCK: Block = Block {
    nodes: [EMPTY_NODE; 8],
};

/// OctoMap's `logodds(p)`: `(float) log(p / (1 - p))`, computed in `f64`.
pub fn logodds(p: f64) -> f32 {
    (p / (1.0 - p)).ln() as f32
}

/// OctoMap's `probability(l)`: `1 - 1/(1 + exp(l))`, in `f64`.
pub fn probability(l: f64) -> f64 {
    1.0 - (1.0 / (1.0 + l.exp()))
}

/// Sensor model and thresholds, stored as `f32` log-odds like OctoMap.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OccupancyParams {
    /// Log-odds added for a hit.
    pub hit: f32,
    /// Log-odds added for a miss (negative).
    pub miss: f32,
    /// Lower clamping threshold.
    pub clamp_min: f32,
    /// Upper clamping threshold.
    pub clamp_max: f32,
    /// Occupancy threshold: a node is occupied when `log_odds >= occ_thres`.
    pub occ_thres: f32,
}

impl Default for OccupancyParams {
    /// OctoMap's defaults: hit 0.7, miss 0.4, clamping 0.1192 / 0.971, threshold 0.5.
    fn default() -> Self {
        OccupancyParams::from_probabilities(0.7, 0.4, 0.1192, 0.971, 0.5)
    }
}

impl OccupancyParams {
    /// Parameters from probabilities (each converted with [`logodds`]).
    pub fn from_probabilities(
        hit: f64,
        miss: f64,
        clamp_min: f64,
        clamp_max: f64,
        occ_thres: f64,
    ) -> Self {
        OccupancyParams {
            hit: logodds(hit),
            miss: logodds(miss),
            clamp_min: logodds(clamp_min),
            clamp_max: logodds(clamp_max),
            occ_thres: logodds(occ_thres),
        }
    }
}

/// What a query returns about one node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeInfo {
    /// Log-odds occupancy of the node (for inner nodes: the max of its children).
    pub log_odds: f32,
    /// Depth of the node (16 = a leaf voxel at full resolution).
    pub depth: u8,
    /// Minimum-corner key of the cube the node covers (`2^(16-depth)` keys per axis).
    pub min_key: OcTreeKey,
    /// Whether the node has children.
    pub has_children: bool,
}

/// One leaf returned by the leaf iterators.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leaf {
    /// Minimum-corner key of the leaf cube (`2^(16-depth)` keys per axis).
    pub min_key: OcTreeKey,
    /// Depth of the leaf (16 = full resolution).
    pub depth: u8,
    /// Log-odds occupancy.
    pub log_odds: f32,
}

impl Leaf {
    /// OctoMap's iterator key: the key of the node's centre at its depth.
    pub fn key(&self) -> OcTreeKey {
        self.min_key.at_depth(self.depth)
    }
    /// Number of full-resolution voxels per axis the leaf spans.
    pub fn span(&self) -> u32 {
        1u32 << (TREE_DEPTH - self.depth)
    }
}

/// Counts of a tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct TreeStats {
    /// All nodes, root included (OctoMap's `size()`).
    pub nodes: usize,
    /// Nodes without children.
    pub leaves: usize,
    /// Nodes with children.
    pub inner: usize,
    /// Leaves with `log_odds >= occ_thres`.
    pub occupied_leaves: usize,
    /// Leaves below the threshold.
    pub free_leaves: usize,
}

/// A probabilistic occupancy octree, bit-compatible with OctoMap's `OcTree`.
#[derive(Clone, Debug)]
pub struct OcTree {
    pub(crate) km: KeyMap,
    pub(crate) blocks: Vec<Block>,
    /// Child-existence bits of each block (bit i = child i exists); 0 for free blocks.
    pub(crate) masks: Vec<u8>,
    pub(crate) free_blocks: Vec<u32>,
    has_root: bool,
    pub(crate) size: usize,
    pub(crate) params: OccupancyParams,
    pub(crate) change_detection: bool,
    pub(crate) changed: HashMap<OcTreeKey, bool>,
    /// Blocks the last parallel update claimed (sizes the next one's reserve; 0 = none yet).
    pub(crate) par_block_hint: usize,
}

impl OcTree {
    /// An empty tree with leaves of `resolution` metres and OctoMap's default sensor model.
    ///
    /// # Errors
    /// [`crate::OctreeError::Param`] if `resolution` is not a positive finite number.
    pub fn new(resolution: f64) -> crate::Result<Self> {
        Self::with_params(resolution, OccupancyParams::default())
    }

    /// An empty tree with the given parameters.
    ///
    /// # Errors
    /// [`crate::OctreeError::Param`] if `resolution` is not a positive finite number.
    pub fn with_params(resolution: f64, params: OccupancyParams) -> crate::Result<Self> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(crate::OctreeError::Param {
                name: "resolution",
                detail: format!("{resolution} is not a positive finite number"),
            });
        }
        Ok(OcTree {
            km: KeyMap::new(resolution),
            blocks: vec![EMPTY_BLOCK],
            masks: vec![0],
            free_blocks: Vec::new(),
            has_root: false,
            size: 0,
            params,
            change_detection: false,
            changed: HashMap::new(),
            par_block_hint: 0,
        })
    }

    // ---------------------------------------------------------------- parameters

    /// Leaf edge length in metres.
    pub fn resolution(&self) -> f64 {
        self.km.resolution
    }
    /// The key ↔ coordinate conversion of this tree.
    pub fn key_map(&self) -> &KeyMap {
        &self.km
    }
    /// The sensor model and thresholds.
    pub fn params(&self) -> OccupancyParams {
        self.params
    }
    /// Replaces the sensor model and thresholds (does not touch stored values).
    pub fn set_params(&mut self, params: OccupancyParams) {
        self.params = params;
    }
    /// Sets the hit probability (`setProbHit`).
    pub fn set_prob_hit(&mut self, p: f64) {
        self.params.hit = logodds(p);
    }
    /// Sets the miss probability (`setProbMiss`).
    pub fn set_prob_miss(&mut self, p: f64) {
        self.params.miss = logodds(p);
    }
    /// Sets the clamping thresholds as probabilities.
    pub fn set_clamping_thres(&mut self, min: f64, max: f64) {
        self.params.clamp_min = logodds(min);
        self.params.clamp_max = logodds(max);
    }
    /// Sets the occupancy threshold as a probability (`setOccupancyThres`).
    pub fn set_occupancy_thres(&mut self, p: f64) {
        self.params.occ_thres = logodds(p);
    }
    /// The occupancy threshold as a probability.
    pub fn occupancy_thres(&self) -> f64 {
        probability(f64::from(self.params.occ_thres))
    }
    /// Whether a log-odds value counts as occupied (`>= occ_thres`, so 0.0 does at p = 0.5).
    #[inline]
    pub fn is_occupied_log_odds(&self, l: f32) -> bool {
        l >= self.params.occ_thres
    }
    /// Whether a node counts as occupied.
    #[inline]
    pub fn is_occupied(&self, n: &NodeInfo) -> bool {
        self.is_occupied_log_odds(n.log_odds)
    }
    /// Whether a node is at a clamping threshold (`isNodeAtThreshold`).
    pub fn is_at_threshold(&self, n: &NodeInfo) -> bool {
        n.log_odds >= self.params.clamp_max || n.log_odds <= self.params.clamp_min
    }

    // ---------------------------------------------------------------- pool helpers

    #[inline]
    pub(crate) fn node(&self, id: u32) -> &Node {
        &self.blocks[(id >> 3) as usize].nodes[(id & 7) as usize]
    }
    #[inline]
    pub(crate) fn node_mut(&mut self, id: u32) -> &mut Node {
        &mut self.blocks[(id >> 3) as usize].nodes[(id & 7) as usize]
    }
    #[inline]
    pub(crate) fn child(&self, id: u32, pos: usize) -> Option<u32> {
        let c = self.node(id).children;
        if c == NONE {
            return None;
        }
        if self.masks[c as usize] >> pos & 1 == 1 {
            Some(c * 8 + pos as u32)
        } else {
            None
        }
    }
    #[inline]
    pub(crate) fn has_children(&self, id: u32) -> bool {
        self.node(id).children != NONE
    }
    /// The root node id, if the tree is not empty.
    #[inline]
    pub(crate) fn root(&self) -> Option<u32> {
        self.has_root.then_some(ROOT)
    }

    fn alloc_block(&mut self, b: Block, mask: u8) -> u32 {
        if let Some(i) = self.free_blocks.pop() {
            self.blocks[i as usize] = b;
            self.masks[i as usize] = mask;
            i
        } else {
            self.blocks.push(b);
            self.masks.push(mask);
            (self.blocks.len() - 1) as u32
        }
    }

    fn free_block(&mut self, b: u32) {
        self.masks[b as usize] = 0;
        self.free_blocks.push(b);
    }

    /// Creates the root (value 0.0) if missing; returns whether it was created.
    pub(crate) fn ensure_root(&mut self) -> bool {
        if self.has_root {
            return false;
        }
        self.has_root = true;
        self.blocks[0].nodes[0] = EMPTY_NODE;
        self.masks[0] = 1;
        self.size += 1;
        true
    }

    /// `createNodeChild`: a new child with value 0.0.
    #[inline]
    pub(crate) fn create_child(&mut self, id: u32, pos: usize) -> u32 {
        let mut c = self.node(id).children;
        if c == NONE {
            c = self.alloc_block(EMPTY_BLOCK, 0);
            self.node_mut(id).children = c;
        }
        self.blocks[c as usize].nodes[pos] = EMPTY_NODE;
        self.masks[c as usize] |= 1 << pos;
        self.size += 1;
        c * 8 + pos as u32
    }

    /// `expandNode`: gives a childless node 8 children carrying its value.
    pub(crate) fn expand_node(&mut self, id: u32) {
        let v = self.node(id).value;
        let c = self.alloc_block(
            Block {
                nodes: [Node {
                    value: v,
                    children: NONE,
                }; 8],
            },
            0xff,
        );
        self.node_mut(id).children = c;
        self.size += 8;
    }

    /// `isNodeCollapsible`: all 8 children exist, are leaves and have equal values.
    #[inline]
    fn is_collapsible(&self, id: u32) -> Option<f32> {
        let c = self.node(id).children;
        if c == NONE {
            return None;
        }
        if self.masks[c as usize] != 0xff {
            return None;
        }
        let b = &self.blocks[c as usize];
        let v0 = b.nodes[0].value;
        for n in &b.nodes {
            if n.children != NONE || n.value != v0 {
                return None;
            }
        }
        Some(v0)
    }

    /// `pruneNode`: collapses a collapsible node; returns whether it did.
    #[inline]
    pub(crate) fn prune_node(&mut self, id: u32) -> bool {
        match self.is_collapsible(id) {
            Some(v) => {
                let c = self.node(id).children;
                self.free_block(c);
                let n = self.node_mut(id);
                n.value = v;
                n.children = NONE;
                self.size -= 8;
                true
            }
            None => false,
        }
    }

    /// `updateOccupancyChildren`: the node's value becomes the max of its children.
    #[inline]
    pub(crate) fn update_from_children(&mut self, id: u32) {
        let c = self.node(id).children;
        if c == NONE {
            return;
        }
        let b = &self.blocks[c as usize];
        let mask = self.masks[c as usize];
        let mut m = f32::MIN;
        for i in 0..8 {
            if mask >> i & 1 == 1 && b.nodes[i].value > m {
                m = b.nodes[i].value;
            }
        }
        self.node_mut(id).value = m;
    }

    /// Removes all nodes.
    pub fn clear(&mut self) {
        self.blocks.clear();
        self.blocks.push(EMPTY_BLOCK);
        self.masks.clear();
        self.masks.push(0);
        self.free_blocks.clear();
        self.has_root = false;
        self.size = 0;
        self.changed.clear();
    }

    // ---------------------------------------------------------------- updates

    /// `updateNode(key, log_odds_update, lazy)`: adds `update` to the leaf voxel at `key`
    /// (creating or expanding nodes as needed), clamps, and unless `lazy` prunes and updates
    /// the inner nodes on the way up.
    pub fn update_node(&mut self, key: OcTreeKey, update: f32, lazy: bool) {
        // early exit when the leaf is already at the threshold the update pushes towards
        if let Some(id) = self.search_id(key, TREE_DEPTH) {
            let v = self.node(id).value;
            if (update >= 0.0 && v >= self.params.clamp_max)
                || (update <= 0.0 && v <= self.params.clamp_min)
            {
                return;
            }
        }
        let mut just_created = self.ensure_root();
        let mut path = [ROOT; TREE_DEPTH as usize + 1];
        let mut cur = ROOT;
        for level in 0..TREE_DEPTH {
            let pos = key.child_index(level);
            cur = match self.child(cur, pos) {
                Some(c) => {
                    just_created = false;
                    c
                }
                None => {
                    if !self.has_children(cur) && !just_created {
                        self.expand_node(cur);
                        just_created = false;
                        self.child(cur, pos).unwrap_or(cur)
                    } else {
                        just_created = true;
                        self.create_child(cur, pos)
                    }
                }
            };
            path[level as usize + 1] = cur;
        }
        self.update_leaf_value(cur, key, update, just_created);
        if !lazy {
            for level in (0..TREE_DEPTH as usize).rev() {
                let id = path[level];
                if !self.prune_node(id) {
                    self.update_from_children(id);
                }
            }
        }
    }

    #[inline]
    pub(crate) fn update_leaf_value(
        &mut self,
        id: u32,
        key: OcTreeKey,
        update: f32,
        just_created: bool,
    ) {
        self.update_leaf_value_with(id, || key, update, just_created);
    }

    /// [`OcTree::update_leaf_value`] with the key computed only when change detection
    /// needs it.
    #[inline(always)]
    pub(crate) fn update_leaf_value_with(
        &mut self,
        id: u32,
        key: impl FnOnce() -> OcTreeKey,
        update: f32,
        just_created: bool,
    ) {
        let (cmin, cmax, thres) = (
            self.params.clamp_min,
            self.params.clamp_max,
            self.params.occ_thres,
        );
        let n = self.node_mut(id);
        let before = n.value >= thres;
        let mut v = n.value + update;
        if v < cmin {
            v = cmin;
        } else if v > cmax {
            v = cmax;
        }
        n.value = v;
        if self.change_detection {
            self.record_change(key(), before, v >= thres, just_created);
        }
    }

    fn record_change(&mut self, key: OcTreeKey, before: bool, after: bool, created: bool) {
        if created {
            self.changed.insert(key, true);
        } else if before != after {
            match self.changed.get(&key) {
                None => {
                    self.changed.insert(key, false);
                }
                Some(false) => {
                    self.changed.remove(&key);
                }
                Some(true) => {}
            }
        }
    }

    /// `updateNode(key, occupied, lazy)`: a hit or a miss of the sensor model.
    pub fn update_node_hit(&mut self, key: OcTreeKey, occupied: bool, lazy: bool) {
        let u = if occupied {
            self.params.hit
        } else {
            self.params.miss
        };
        self.update_node(key, u, lazy);
    }

    /// Updates the voxel containing `point`; `false` (and nothing done) when the point is
    /// outside the addressable cube.
    pub fn update_point(&mut self, point: [f32; 3], update: f32, lazy: bool) -> bool {
        match self.km.point_to_key(point) {
            Some(k) => {
                self.update_node(k, update, lazy);
                true
            }
            None => false,
        }
    }

    /// `setNodeValue`: sets the leaf voxel at `key` to `log_odds` (clamped), creating or
    /// expanding nodes as needed.
    pub fn set_node_value(&mut self, key: OcTreeKey, log_odds: f32, lazy: bool) {
        let v = log_odds.clamp(self.params.clamp_min, self.params.clamp_max);
        let cur_v = self
            .search_id(key, TREE_DEPTH)
            .map(|id| self.node(id).value);
        let current = cur_v.unwrap_or(0.0);
        // an update of (v - current) from a fresh 0.0 or from the current value; done
        // directly to avoid float drift
        let mut just_created = self.ensure_root();
        let mut path = [ROOT; TREE_DEPTH as usize + 1];
        let mut cur = ROOT;
        for level in 0..TREE_DEPTH {
            let pos = key.child_index(level);
            cur = match self.child(cur, pos) {
                Some(c) => {
                    just_created = false;
                    c
                }
                None => {
                    if !self.has_children(cur) && !just_created {
                        self.expand_node(cur);
                        just_created = false;
                        self.child(cur, pos).unwrap_or(cur)
                    } else {
                        just_created = true;
                        self.create_child(cur, pos)
                    }
                }
            };
            path[level as usize + 1] = cur;
        }
        let thres = self.params.occ_thres;
        let before = current >= thres;
        self.node_mut(cur).value = v;
        if self.change_detection {
            self.record_change(key, before, v >= thres, just_created);
        }
        if !lazy {
            for level in (0..TREE_DEPTH as usize).rev() {
                let id = path[level];
                if !self.prune_node(id) {
                    self.update_from_children(id);
                }
            }
        }
    }

    /// `updateInnerOccupancy`: recomputes every inner node as the max of its children
    /// (needed after lazy updates).
    pub fn update_inner_occupancy(&mut self) {
        if !self.has_root {
            return;
        }
        // post-order over nodes with children
        let mut stack: Vec<(u32, bool)> = vec![(ROOT, false)];
        while let Some((id, done)) = stack.pop() {
            if !self.has_children(id) {
                continue;
            }
            if done {
                self.update_from_children(id);
            } else {
                stack.push((id, true));
                let c = self.node(id).children;
                let mask = self.masks[c as usize];
                for i in 0..8u32 {
                    if mask >> i & 1 == 1 {
                        stack.push((c * 8 + i, false));
                    }
                }
            }
        }
    }

    /// Node ids at exactly `depth` that have children.
    fn inner_ids_at_depth(&self, depth: u8) -> Vec<u32> {
        let mut out = Vec::new();
        let Some(r) = self.root() else { return out };
        let mut stack = vec![(r, 0u8)];
        while let Some((id, d)) = stack.pop() {
            let c = self.node(id).children;
            if c == NONE {
                continue;
            }
            if d == depth {
                out.push(id);
                continue;
            }
            let mask = self.masks[c as usize];
            for i in 0..8u32 {
                if mask >> i & 1 == 1 {
                    stack.push((c * 8 + i, d + 1));
                }
            }
        }
        out
    }

    /// `prune()`: for depth 15 down to 1, collapses every collapsible node at that depth,
    /// stopping at the first depth where nothing was collapsed (as OctoMap does; the root is
    /// never collapsed here).
    pub fn prune(&mut self) {
        if !self.has_root {
            return;
        }
        for depth in (1..TREE_DEPTH).rev() {
            let mut pruned = 0usize;
            for id in self.inner_ids_at_depth(depth) {
                if self.prune_node(id) {
                    pruned += 1;
                }
            }
            if pruned == 0 {
                break;
            }
        }
    }

    /// `expand()`: expands every pruned leaf above full depth into voxels.
    pub fn expand(&mut self) {
        let Some(r) = self.root() else { return };
        let mut stack = vec![(r, 0u8)];
        while let Some((id, d)) = stack.pop() {
            if d >= TREE_DEPTH {
                continue;
            }
            if !self.has_children(id) {
                self.expand_node(id);
            }
            let c = self.node(id).children;
            let mask = self.masks[c as usize];
            for i in 0..8u32 {
                if mask >> i & 1 == 1 {
                    stack.push((c * 8 + i, d + 1));
                }
            }
        }
    }

    /// `toMaxLikelihood()`: every node (inner ones too) becomes `clamp_max` if occupied,
    /// else `clamp_min`.
    pub fn to_max_likelihood(&mut self) {
        let (cmin, cmax, thres) = (
            self.params.clamp_min,
            self.params.clamp_max,
            self.params.occ_thres,
        );
        if !self.has_root {
            return;
        }
        // every live node exactly once; order does not matter since each maps its own value
        let mut stack = vec![ROOT];
        while let Some(id) = stack.pop() {
            let n = self.node_mut(id);
            n.value = if n.value >= thres { cmax } else { cmin };
            let c = n.children;
            if c != NONE {
                let mask = self.masks[c as usize];
                for i in 0..8u32 {
                    if mask >> i & 1 == 1 {
                        stack.push(c * 8 + i);
                    }
                }
            }
        }
    }

    // ---------------------------------------------------------------- queries

    /// The id of the deepest existing node on the path to `key`, descending at most `depth`
    /// levels; `None` if the tree is empty or the path ends at an inner node lacking the
    /// child (OctoMap's `search`).
    pub(crate) fn search_id(&self, key: OcTreeKey, depth: u8) -> Option<u32> {
        let mut cur = self.root()?;
        for level in 0..depth.min(TREE_DEPTH) {
            match self.child(cur, key.child_index(level)) {
                Some(c) => cur = c,
                None => {
                    if self.has_children(cur) {
                        return None;
                    }
                    return Some(cur);
                }
            }
        }
        Some(cur)
    }

    /// Like [`OcTree::search_id`] but also returns the depth reached.
    pub(crate) fn search_id_depth(&self, key: OcTreeKey, depth: u8) -> Option<(u32, u8)> {
        let mut cur = self.root()?;
        let max = depth.min(TREE_DEPTH);
        for level in 0..max {
            match self.child(cur, key.child_index(level)) {
                Some(c) => cur = c,
                None => {
                    if self.has_children(cur) {
                        return None;
                    }
                    return Some((cur, level));
                }
            }
        }
        Some((cur, max))
    }

    /// `search(key)`: the node covering the voxel `key` (a pruned leaf may be larger), or
    /// `None` for unknown space.
    pub fn search(&self, key: OcTreeKey) -> Option<NodeInfo> {
        self.search_depth(key, TREE_DEPTH)
    }

    /// `search(key, depth)`: like [`OcTree::search`], descending at most to `depth`
    /// (0 or 16 = full depth, as in OctoMap).
    pub fn search_depth(&self, key: OcTreeKey, depth: u8) -> Option<NodeInfo> {
        let depth = if depth == 0 || depth > TREE_DEPTH {
            TREE_DEPTH
        } else {
            depth
        };
        let (id, d) = self.search_id_depth(key, depth)?;
        Some(NodeInfo {
            log_odds: self.node(id).value,
            depth: d,
            min_key: key.min_corner(d),
            has_children: self.has_children(id),
        })
    }

    /// `search(point)`: the node at a float point, `None` if unknown or out of bounds.
    pub fn search_point(&self, p: [f32; 3]) -> Option<NodeInfo> {
        self.search(self.km.point_to_key(p)?)
    }

    /// `Some(true)` occupied, `Some(false)` free, `None` unknown, at voxel `key`.
    pub fn is_occupied_key(&self, key: OcTreeKey) -> Option<bool> {
        self.search(key).map(|n| self.is_occupied(&n))
    }

    /// Occupancy at a float point: `Some(true)` occupied, `Some(false)` free, `None` unknown
    /// or outside the addressable cube.
    pub fn is_occupied_at(&self, p: [f32; 3]) -> Option<bool> {
        self.search_point(p).map(|n| self.is_occupied(&n))
    }

    /// The root node, if any.
    pub fn root_info(&self) -> Option<NodeInfo> {
        let r = self.root()?;
        Some(NodeInfo {
            log_odds: self.node(r).value,
            depth: 0,
            min_key: OcTreeKey([0, 0, 0]),
            has_children: self.has_children(r),
        })
    }

    /// Number of nodes, root included (OctoMap's `size()`).
    pub fn size(&self) -> usize {
        self.size
    }

    /// Whether the tree has no nodes.
    pub fn is_empty(&self) -> bool {
        self.size == 0
    }

    /// Node, leaf, inner and occupied/free leaf counts.
    pub fn stats(&self) -> TreeStats {
        let mut s = TreeStats {
            nodes: self.size,
            ..TreeStats::default()
        };
        let Some(r) = self.root() else { return s };
        let mut stack = vec![r];
        while let Some(id) = stack.pop() {
            let n = *self.node(id);
            if n.children == NONE {
                s.leaves += 1;
                if n.value >= self.params.occ_thres {
                    s.occupied_leaves += 1;
                } else {
                    s.free_leaves += 1;
                }
            } else {
                s.inner += 1;
                let mask = self.masks[n.children as usize];
                for i in 0..8u32 {
                    if mask >> i & 1 == 1 {
                        stack.push(n.children * 8 + i);
                    }
                }
            }
        }
        s
    }

    /// Number of leaves (OctoMap's `getNumLeafNodes`).
    pub fn num_leaf_nodes(&self) -> usize {
        self.stats().leaves
    }

    /// Bytes this tree's node pool occupies (blocks in use, free-listed blocks included).
    pub fn memory_usage(&self) -> usize {
        std::mem::size_of::<Self>()
            + self.blocks.capacity() * std::mem::size_of::<Block>()
            + self.masks.capacity()
            + self.free_blocks.capacity() * 4
    }

    /// Bytes of the live nodes only: one 64-byte child block and its 1-byte mask per inner
    /// node plus the root's 8 bytes (free-listed and spare capacity excluded).
    pub fn memory_usage_nodes(&self) -> usize {
        let inner = self.blocks.len() - 1 - self.free_blocks.len();
        inner * (std::mem::size_of::<Block>() + 1) + if self.has_root { 8 } else { 0 }
    }

    /// What OctoMap 1.9.7 reports as `memoryUsage()` for the same tree on 64-bit Linux:
    /// `320 + 16·size + 64·inner`.
    pub fn memory_usage_octomap(&self) -> usize {
        320 + 16 * self.size + 64 * self.stats().inner
    }

    /// Bounding box of known space (`getMetricMin`/`getMetricMax`): the min and max corners
    /// over all leaves, in metres; `None` for an empty tree.
    pub fn metric_bounds(&self) -> Option<([f64; 3], [f64; 3])> {
        let mut lo = [f64::MAX; 3];
        let mut hi = [f64::MIN; 3];
        let mut any = false;
        for l in self.leaves() {
            any = true;
            let half = self.km.node_size(l.depth) / 2.0;
            let c = self.km.key_to_dpoint_depth(l.min_key, l.depth);
            for i in 0..3 {
                lo[i] = lo[i].min(c[i] - half);
                hi[i] = hi[i].max(c[i] + half);
            }
        }
        any.then_some((lo, hi))
    }

    /// Centre of a leaf in metres (`f64`).
    pub fn leaf_center(&self, l: &Leaf) -> [f64; 3] {
        self.km.key_to_dpoint_depth(l.min_key, l.depth)
    }

    /// Edge length of a node at `depth`, in metres.
    pub fn node_size(&self, depth: u8) -> f64 {
        self.km.node_size(depth)
    }

    // ---------------------------------------------------------------- iteration

    /// All leaves, depth first (child 0 first).
    pub fn leaves(&self) -> Leaves<'_> {
        Leaves::new(self, TREE_DEPTH, None)
    }

    /// Occupied leaves (`log_odds >= occ_thres`).
    pub fn occupied_leaves(&self) -> impl Iterator<Item = Leaf> + '_ {
        let t = self.params.occ_thres;
        self.leaves().filter(move |l| l.log_odds >= t)
    }

    /// Leaves whose cube intersects the key box `[min, max]` (inclusive voxel keys).
    pub fn leaves_in_key_box(&self, min: OcTreeKey, max: OcTreeKey) -> Leaves<'_> {
        Leaves::new(self, TREE_DEPTH, Some((min, max)))
    }

    /// Leaves intersecting the metric box `[min, max]` (clipped to the addressable cube).
    pub fn leaves_in_box(&self, min: [f64; 3], max: [f64; 3]) -> Leaves<'_> {
        let lim = |c: f64| -> u16 {
            let k = (self.km.resolution_factor * c).floor() + 32768.0;
            k.clamp(0.0, 65535.0) as u16
        };
        let kmin = OcTreeKey([lim(min[0]), lim(min[1]), lim(min[2])]);
        let kmax = OcTreeKey([lim(max[0]), lim(max[1]), lim(max[2])]);
        Leaves::new(self, TREE_DEPTH, Some((kmin, kmax)))
    }

    /// Leaves of the tree cut at `max_depth`: nodes at `max_depth` are reported as leaves
    /// (with their max-of-children value), like OctoMap's `begin_leafs(maxDepth)`.
    pub fn leaves_at_depth(&self, max_depth: u8) -> Leaves<'_> {
        Leaves::new(self, max_depth.min(TREE_DEPTH), None)
    }

    // ---------------------------------------------------------------- change tracking

    /// Turns change tracking on or off (`enableChangeDetection`).
    pub fn enable_change_detection(&mut self, on: bool) {
        self.change_detection = on;
    }

    /// Whether change tracking is on.
    pub fn change_detection_enabled(&self) -> bool {
        self.change_detection
    }

    /// Voxels whose occupancy state changed (or that were created) since the last
    /// [`OcTree::reset_change_detection`]: `(key, created)`, sorted by key.
    pub fn changed_keys(&self) -> Vec<(OcTreeKey, bool)> {
        let mut v: Vec<_> = self.changed.iter().map(|(k, c)| (*k, *c)).collect();
        v.sort_unstable_by_key(|(k, _)| *k);
        v
    }

    /// Number of changed voxels.
    pub fn num_changes(&self) -> usize {
        self.changed.len()
    }

    /// Forgets the recorded changes.
    pub fn reset_change_detection(&mut self) {
        self.changed.clear();
    }
}

/// Depth-first leaf iterator (see [`OcTree::leaves`]).
pub struct Leaves<'a> {
    tree: &'a OcTree,
    max_depth: u8,
    bbx: Option<(OcTreeKey, OcTreeKey)>,
    stack: Vec<(u32, u8, OcTreeKey)>,
}

impl<'a> Leaves<'a> {
    fn new(tree: &'a OcTree, max_depth: u8, bbx: Option<(OcTreeKey, OcTreeKey)>) -> Self {
        let mut stack = Vec::with_capacity(64);
        if let Some(r) = tree.root() {
            stack.push((r, 0u8, OcTreeKey([0, 0, 0])));
        }
        Leaves {
            tree,
            max_depth,
            bbx,
            stack,
        }
    }
}

impl Iterator for Leaves<'_> {
    type Item = Leaf;
    fn next(&mut self) -> Option<Leaf> {
        while let Some((id, depth, min_key)) = self.stack.pop() {
            if let Some((lo, hi)) = self.bbx {
                let span = (1u32 << (TREE_DEPTH - depth)) - 1;
                let outside = (0..3).any(|i| {
                    let a = u32::from(min_key.0[i]);
                    a + span < u32::from(lo.0[i]) || a > u32::from(hi.0[i])
                });
                if outside {
                    continue;
                }
            }
            let n = *self.tree.node(id);
            if n.children == NONE || depth >= self.max_depth {
                return Some(Leaf {
                    min_key,
                    depth,
                    log_odds: n.value,
                });
            }
            let mask = self.tree.masks[n.children as usize];
            let half = 1u16 << (TREE_DEPTH - depth - 1);
            for i in (0..8u32).rev() {
                if mask >> i & 1 == 1 {
                    let mut k = min_key;
                    for (a, kk) in k.0.iter_mut().enumerate() {
                        if i >> a & 1 == 1 {
                            *kk += half;
                        }
                    }
                    self.stack.push((n.children * 8 + i, depth + 1, k));
                }
            }
        }
        None
    }
}
