//! Scan insertion: OctoMap's `insertPointCloud` / `computeUpdate`, made fast.
//!
//! The free and occupied voxel sets of a scan are collected as packed Morton codes
//! (`u64`), sorted and deduplicated instead of hashed, and then applied to the tree in
//! Morton order: consecutive keys share most of their root-to-leaf path, so the descent
//! restarts from the deepest common ancestor, and each inner node is pruned or given the
//! max of its children once, when the walk leaves its subtree. The result is the same tree
//! OctoMap builds by updating key after key (see `ARCHITECTURE.md` for the argument), which
//! the golden tests check byte for byte.
use crate::key::{OcTreeKey, TREE_DEPTH};
use crate::ray::{compute_ray_keys, norm, normalized, sub};
use crate::tree::{OcTree, ROOT};
use rayon::prelude::*;

/// Options of [`OcTree::insert_point_cloud_with`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InsertOptions {
    /// Maximum range in metres; negative = unlimited. Points beyond it free the ray up to
    /// the range and are not marked occupied.
    pub max_range: f64,
    /// Lazy evaluation: no pruning or inner-node update (call
    /// [`OcTree::update_inner_occupancy`] afterwards).
    pub lazy: bool,
    /// Ray-cast to voxel centres, one per distinct endpoint voxel (OctoMap's `discretize`).
    pub discretize: bool,
    /// Worker threads for ray casting and sorting (1 = none; 0 = rayon's default pool).
    pub threads: usize,
}

impl Default for InsertOptions {
    fn default() -> Self {
        InsertOptions {
            max_range: -1.0,
            lazy: false,
            discretize: false,
            threads: 1,
        }
    }
}

/// Counts of one scan's update.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ScanUpdateStats {
    /// Distinct free voxels updated (after removing occupied ones).
    pub free: usize,
    /// Distinct occupied voxels updated.
    pub occupied: usize,
    /// Points whose ray could not be computed (origin or end outside the cube).
    pub rays_out_of_bounds: usize,
}

/// Free and occupied keys of one scan, as sorted, deduplicated Morton codes.
#[derive(Clone, Debug, Default)]
pub struct ScanKeys {
    /// Free voxels (occupied ones removed), sorted.
    pub free: Vec<u64>,
    /// Occupied voxels, sorted.
    pub occupied: Vec<u64>,
    /// Rays that failed because an end was outside the cube.
    pub rays_out_of_bounds: usize,
}

/// Collects free/occupied keys of a chunk of points.
fn collect_chunk(
    tree: &OcTree,
    points: &[[f32; 3]],
    origin: [f32; 3],
    max_range: f64,
    free: &mut Vec<u64>,
    occ: &mut Vec<u64>,
) -> usize {
    let km = tree.key_map();
    let mut oob = 0usize;
    // a small direct-mapped cache of recently emitted keys removes most duplicates near
    // the sensor before they reach the sort
    let mut cache = vec![u64::MAX; 1 << 12];
    let mut push = |k: OcTreeKey| {
        let m = k.morton();
        let h = (m.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 52) as usize;
        if cache[h] != m {
            cache[h] = m;
            free.push(m);
        }
    };
    for &p in points {
        if max_range < 0.0 || norm(sub(p, origin)) <= max_range {
            if !compute_ray_keys(km, origin, p, &mut push) {
                oob += 1;
            }
            if let Some(k) = km.point_to_key(p) {
                occ.push(k.morton());
            }
        } else {
            let d = normalized(sub(p, origin));
            let r = max_range as f32;
            let new_end = [
                origin[0] + d[0] * r,
                origin[1] + d[1] * r,
                origin[2] + d[2] * r,
            ];
            if !compute_ray_keys(km, origin, new_end, &mut push) {
                oob += 1;
            }
        }
    }
    oob
}

fn sort_dedup(v: &mut Vec<u64>, parallel: bool) {
    if parallel {
        v.par_sort_unstable();
    } else {
        v.sort_unstable();
    }
    v.dedup();
}

/// Removes from sorted `free` every element of sorted `occ`.
fn subtract_sorted(free: &mut Vec<u64>, occ: &[u64]) {
    if occ.is_empty() {
        return;
    }
    let mut j = 0;
    free.retain(|&f| {
        while j < occ.len() && occ[j] < f {
            j += 1;
        }
        !(j < occ.len() && occ[j] == f)
    });
}

impl OcTree {
    /// OctoMap's `computeUpdate` (and `computeDiscreteUpdate` with `discretize`): the
    /// distinct free and occupied voxels of a scan taken from `origin`.
    pub fn compute_update(
        &self,
        points: &[[f32; 3]],
        origin: [f32; 3],
        max_range: f64,
        discretize: bool,
        threads: usize,
    ) -> ScanKeys {
        let owned;
        let points: &[[f32; 3]] = if discretize {
            owned = self.discretize_points(points);
            &owned
        } else {
            points
        };
        let parallel = threads != 1 && points.len() > 4096;
        let (mut free, mut occ, oob) = if parallel {
            let chunk = points.len().div_ceil(64).max(2048);
            let parts: Vec<(Vec<u64>, Vec<u64>, usize)> = points
                .par_chunks(chunk)
                .map(|c| {
                    let mut f = Vec::with_capacity(c.len() * 16);
                    let mut o = Vec::with_capacity(c.len());
                    let oob = collect_chunk(self, c, origin, max_range, &mut f, &mut o);
                    (f, o, oob)
                })
                .collect();
            let nf = parts.iter().map(|p| p.0.len()).sum();
            let no = parts.iter().map(|p| p.1.len()).sum();
            let mut free = Vec::with_capacity(nf);
            let mut occ = Vec::with_capacity(no);
            let mut oob = 0;
            for (f, o, b) in parts {
                free.extend_from_slice(&f);
                occ.extend_from_slice(&o);
                oob += b;
            }
            (free, occ, oob)
        } else {
            let mut free = Vec::with_capacity(points.len() * 16);
            let mut occ = Vec::with_capacity(points.len());
            let oob = collect_chunk(self, points, origin, max_range, &mut free, &mut occ);
            (free, occ, oob)
        };
        sort_dedup(&mut free, parallel);
        sort_dedup(&mut occ, parallel);
        subtract_sorted(&mut free, &occ);
        ScanKeys {
            free,
            occupied: occ,
            rays_out_of_bounds: oob,
        }
    }

    /// The voxel centres of the distinct (unchecked) keys of `points`, first-seen order.
    fn discretize_points(&self, points: &[[f32; 3]]) -> Vec<[f32; 3]> {
        let km = self.key_map();
        let mut seen = std::collections::HashSet::with_capacity(points.len());
        let mut out = Vec::with_capacity(points.len());
        for &p in points {
            let k = km.point_to_key_unchecked(p);
            if seen.insert(k) {
                out.push(km.key_to_point(k));
            }
        }
        out
    }

    /// `insertPointCloud(scan, origin, maxrange, lazy, discretize)` with OctoMap's
    /// semantics: all free voxels get a miss, then all occupied ones a hit, each at most once.
    pub fn insert_point_cloud(
        &mut self,
        points: &[[f32; 3]],
        origin: [f32; 3],
        max_range: f64,
        lazy: bool,
        discretize: bool,
    ) -> ScanUpdateStats {
        self.insert_point_cloud_with(
            points,
            origin,
            InsertOptions {
                max_range,
                lazy,
                discretize,
                threads: 1,
            },
        )
    }

    /// [`OcTree::insert_point_cloud`] with all options, including worker threads.
    pub fn insert_point_cloud_with(
        &mut self,
        points: &[[f32; 3]],
        origin: [f32; 3],
        opts: InsertOptions,
    ) -> ScanUpdateStats {
        let keys = self.compute_update(
            points,
            origin,
            opts.max_range,
            opts.discretize,
            opts.threads,
        );
        self.apply_scan_keys(&keys, opts.lazy);
        ScanUpdateStats {
            free: keys.free.len(),
            occupied: keys.occupied.len(),
            rays_out_of_bounds: keys.rays_out_of_bounds,
        }
    }

    /// Applies a scan's free (miss) and occupied (hit) keys, both sorted Morton codes and
    /// disjoint, in one Morton-ordered pass.
    pub fn apply_scan_keys(&mut self, keys: &ScanKeys, lazy: bool) {
        let (miss, hit) = (self.params.miss, self.params.hit);
        let (f, o) = (&keys.free, &keys.occupied);
        let (mut i, mut j) = (0, 0);
        let mut walk = SortedWalk::new();
        while i < f.len() || j < o.len() {
            let (m, u) = if j >= o.len() || (i < f.len() && f[i] < o[j]) {
                i += 1;
                (f[i - 1], miss)
            } else {
                j += 1;
                (o[j - 1], hit)
            };
            walk.update(self, m, u, lazy);
        }
        walk.finish(self, lazy);
    }

    /// Applies one update to each of `mortons` (sorted ascending, distinct) in one pass.
    pub fn update_sorted(&mut self, mortons: &[u64], update: f32, lazy: bool) {
        let mut walk = SortedWalk::new();
        for &m in mortons {
            walk.update(self, m, update, lazy);
        }
        walk.finish(self, lazy);
    }
}

/// A root-to-leaf path cache for updates in Morton order.
struct SortedWalk {
    /// Node ids at depths 0..=16 on the current path; `len` of them are valid.
    path: [u32; TREE_DEPTH as usize + 1],
    /// Whether an update went through the node at that depth (needs finalising).
    dirty: [bool; TREE_DEPTH as usize + 1],
    len: usize,
    prev: u64,
}

impl SortedWalk {
    fn new() -> Self {
        SortedWalk {
            path: [ROOT; TREE_DEPTH as usize + 1],
            dirty: [false; TREE_DEPTH as usize + 1],
            len: 0,
            prev: 0,
        }
    }

    /// Finalises (prune or max-of-children) the path nodes at depths `>= keep`.
    #[inline]
    fn unwind(&mut self, tree: &mut OcTree, keep: usize, lazy: bool) {
        while self.len > keep {
            self.len -= 1;
            let d = self.len;
            if self.dirty[d] {
                self.dirty[d] = false;
                if !lazy && d < TREE_DEPTH as usize {
                    let id = self.path[d];
                    if !tree.prune_node(id) {
                        tree.update_from_children(id);
                    }
                }
            }
        }
    }

    #[inline]
    fn update(&mut self, tree: &mut OcTree, m: u64, upd: f32, lazy: bool) {
        let key = OcTreeKey::from_morton(m);
        // depth of the deepest common ancestor with the previous key
        let common = if self.len == 0 {
            0
        } else {
            let x = m ^ self.prev;
            if x == 0 {
                TREE_DEPTH as usize
            } else {
                let bit = 63 - x.leading_zeros() as usize; // 0..47
                15 - bit / 3
            }
        };
        // keep path[0..=common]
        self.unwind(tree, (common + 1).min(self.len), lazy);
        self.prev = m;
        let cmin = tree.params.clamp_min;
        let cmax = tree.params.clamp_max;
        if self.len == 0 {
            // start at the root; the early-exit check needs the root to exist first
            if tree.root().is_none() {
                // an update always happens for a missing node: build the whole path
                tree.ensure_root();
                self.path[0] = ROOT;
                self.len = 1;
                self.build_path(tree, key, 0, true, upd);
                return;
            }
            self.path[0] = ROOT;
            self.len = 1;
        }
        // descend along existing nodes from the cached depth
        let mut d = self.len - 1;
        let mut cur = self.path[d];
        while d < TREE_DEPTH as usize {
            match tree.child(cur, key.child_index(d as u8)) {
                Some(c) => {
                    cur = c;
                    d += 1;
                    self.path[d] = c;
                    self.len = d + 1;
                }
                None => break,
            }
        }
        if d < TREE_DEPTH as usize && tree.has_children(cur) {
            // path ends at an inner node lacking the child: created from here on
            self.build_path(tree, key, d, false, upd);
            return;
        }
        // reached a leaf (at depth 16, or a pruned leaf above): early exit at the threshold
        let v = tree.node(cur).value;
        if (upd >= 0.0 && v >= cmax) || (upd <= 0.0 && v <= cmin) {
            return;
        }
        self.build_path(tree, key, d, false, upd);
    }

    /// From path depth `d` (whose node exists), creates/expands down to depth 16 and
    /// updates the leaf; marks the path dirty.
    #[inline]
    fn build_path(&mut self, tree: &mut OcTree, key: OcTreeKey, d: usize, created: bool, upd: f32) {
        let mut just_created = created;
        let mut cur = self.path[d];
        for level in d..TREE_DEPTH as usize {
            let pos = key.child_index(level as u8);
            cur = match tree.child(cur, pos) {
                Some(c) => {
                    just_created = false;
                    c
                }
                None => {
                    if !tree.has_children(cur) && !just_created {
                        tree.expand_node(cur);
                        just_created = false;
                        tree.child(cur, pos).unwrap_or(cur)
                    } else {
                        just_created = true;
                        tree.create_child(cur, pos)
                    }
                }
            };
            self.path[level + 1] = cur;
        }
        self.len = TREE_DEPTH as usize + 1;
        tree.update_leaf_value(cur, key, upd, just_created);
        for dd in 0..=TREE_DEPTH as usize {
            self.dirty[dd] = true;
        }
    }

    fn finish(&mut self, tree: &mut OcTree, lazy: bool) {
        self.unwind(tree, 0, lazy);
    }
}
