//! The acceleration structure: a dense occupancy bitmap at the map's leaf resolution.
//!
//! Every `(i, j)` column of the map's bounding box holds one bit per height layer `k`, in
//! `u64` words, for "occupied" and for "known" (occupied or observed free). A voxel index
//! `[i, j, k]` is the cell `[i·res, (i+1)·res) × [j·res, (j+1)·res) × [k·res, (k+1)·res)`, exactly
//! OctoMap's key − 32768 at the finest depth, so a pruned leaf of size `2ⁿ·res` sets `8ⁿ` bits.
//!
//! Checks do not read this 3-D grid directly: a [`crate::CollisionChecker`] projects the layers
//! its vehicle spans into a 2-D row bitmap once, and each query then tests a handful of bit
//! ranges.
use serde::{Deserialize, Serialize};

/// Integer index of a voxel at the grid resolution (OctoMap key − 32768 at depth 16).
pub type VoxelIndex = [i32; 3];

/// How space that the map never observed is treated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UnknownSpace {
    /// Unknown space is free: FCL's and OctoMap-based planners' behaviour.
    #[default]
    Free,
    /// Unknown space is an obstacle: the safe choice for driving.
    Occupied,
}

/// One leaf of an occupancy map: an axis-aligned cube.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Leaf {
    /// Centre of the cube, metres.
    pub center: [f64; 3],
    /// Side length, metres (`res · 2ⁿ` for a pruned OctoMap leaf).
    pub size: f64,
    /// Occupied (log-odds at or above the tree's threshold) or known free.
    pub occupied: bool,
}

/// Errors building or updating an [`OccupancyGrid`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GridError {
    #[error("resolution must be a positive finite number of metres, got {0}")]
    BadResolution(f64),
    #[error("leaf {index} (centre {center:?}, size {size} m) is not aligned to the {res} m grid")]
    LeafNotAligned {
        index: usize,
        center: [f64; 3],
        size: f64,
        res: f64,
    },
    #[error("grid of {cells} cells exceeds the limit of {limit} cells")]
    TooLarge { cells: u128, limit: u128 },
    #[error("voxel {index:?} lies outside the grid bounds {min:?}..={max:?}")]
    OutOfBounds {
        index: VoxelIndex,
        min: VoxelIndex,
        max: VoxelIndex,
    },
    #[error("bounds are empty or inverted: min {min:?}, max {max:?}")]
    BadBounds { min: VoxelIndex, max: VoxelIndex },
}

/// Upper limit on grid cells (two bits each): 2³⁴ cells = 4 GiB of bitmap.
pub const MAX_CELLS: u128 = 1 << 34;

/// Dense occupancy bitmap of a box of voxels.
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyGrid {
    res: f64,
    min: VoxelIndex,
    dims: [usize; 3],
    words: usize,
    occ: Vec<u64>,
    known: Vec<u64>,
    occupied_count: usize,
}

impl OccupancyGrid {
    /// An all-unknown grid covering voxel indices `min..=max` (inclusive).
    pub fn with_bounds(res: f64, min: VoxelIndex, max: VoxelIndex) -> Result<Self, GridError> {
        if !(res.is_finite() && res > 0.0) {
            return Err(GridError::BadResolution(res));
        }
        if (0..3).any(|a| max[a] < min[a]) {
            return Err(GridError::BadBounds { min, max });
        }
        let dims = [0, 1, 2].map(|a| (i64::from(max[a]) - i64::from(min[a]) + 1) as usize);
        let cells = dims.iter().map(|&d| d as u128).product::<u128>();
        if cells > MAX_CELLS {
            return Err(GridError::TooLarge {
                cells,
                limit: MAX_CELLS,
            });
        }
        let words = dims[2].div_ceil(64);
        let n = dims[0] * dims[1] * words;
        Ok(OccupancyGrid {
            res,
            min,
            dims,
            words,
            occ: vec![0; n],
            known: vec![0; n],
            occupied_count: 0,
        })
    }

    /// Builds the grid from map leaves (occupied ones, and optionally known-free ones), with
    /// `margin` extra unknown voxels around their bounding box on every side (so a vehicle
    /// near the map's edge is still inside the grid). An empty leaf set gives a one-voxel grid
    /// at the origin plus the margin.
    pub fn from_leaves(
        res: f64,
        leaves: impl IntoIterator<Item = Leaf>,
        margin: i32,
    ) -> Result<Self, GridError> {
        if !(res.is_finite() && res > 0.0) {
            return Err(GridError::BadResolution(res));
        }
        let mut boxes = Vec::new();
        for (index, leaf) in leaves.into_iter().enumerate() {
            let (start, n) = leaf_cells(&leaf, res).ok_or(GridError::LeafNotAligned {
                index,
                center: leaf.center,
                size: leaf.size,
                res,
            })?;
            boxes.push((start, n, leaf.occupied));
        }
        Self::from_boxes(res, boxes, margin)
    }

    /// Builds the grid from leaf cubes given as `(first voxel index, voxels per side,
    /// occupied)` — the exact integer form of an OctoMap leaf (min key − 32768, `2^(16−depth)`).
    pub fn from_boxes(
        res: f64,
        boxes: impl IntoIterator<Item = (VoxelIndex, i32, bool)>,
        margin: i32,
    ) -> Result<Self, GridError> {
        if !(res.is_finite() && res > 0.0) {
            return Err(GridError::BadResolution(res));
        }
        let mut boxes: Vec<(VoxelIndex, i32, bool)> =
            boxes.into_iter().filter(|b| b.1 > 0).collect();
        let mut lo = [i32::MAX; 3];
        let mut hi = [i32::MIN; 3];
        for (start, n, _) in &boxes {
            for a in 0..3 {
                lo[a] = lo[a].min(start[a]);
                hi[a] = hi[a].max(start[a].saturating_add(n - 1));
            }
        }
        if boxes.is_empty() {
            lo = [0; 3];
            hi = [0; 3];
        }
        let margin = margin.max(0);
        let min = lo.map(|v| v.saturating_sub(margin));
        let max = hi.map(|v| v.saturating_add(margin));
        let mut grid = OccupancyGrid::with_bounds(res, min, max)?;
        // Free leaves first, occupied ones last: where a map has both for one voxel (it should
        // not), occupied wins, the safe side.
        boxes.sort_by_key(|b| b.2);
        for (start, n, occupied) in boxes {
            for k in start[2]..start[2] + n {
                for j in start[1]..start[1] + n {
                    for i in start[0]..start[0] + n {
                        grid.set_unchecked([i, j, k], Some(occupied));
                    }
                }
            }
        }
        Ok(grid)
    }

    /// Builds a grid from occupied voxel indices only (everything else unknown).
    pub fn from_occupied(
        res: f64,
        voxels: impl IntoIterator<Item = VoxelIndex>,
        margin: i32,
    ) -> Result<Self, GridError> {
        let leaves = voxels.into_iter().map(|v| Leaf {
            center: [0, 1, 2].map(|a| (f64::from(v[a]) + 0.5) * res),
            size: res,
            occupied: true,
        });
        Self::from_leaves(res, leaves, margin)
    }

    /// Resolution (voxel side), metres.
    pub fn resolution(&self) -> f64 {
        self.res
    }

    /// Inclusive voxel index bounds `(min, max)`.
    pub fn bounds(&self) -> (VoxelIndex, VoxelIndex) {
        let max = [0, 1, 2].map(|a| self.min[a] + self.dims[a] as i32 - 1);
        (self.min, max)
    }

    /// Number of occupied voxels.
    pub fn occupied_count(&self) -> usize {
        self.occupied_count
    }

    /// Whether `v` is inside the grid bounds.
    pub fn contains(&self, v: VoxelIndex) -> bool {
        (0..3).all(|a| v[a] >= self.min[a] && ((v[a] - self.min[a]) as usize) < self.dims[a])
    }

    #[inline]
    fn column(&self, i: i32, j: i32) -> Option<usize> {
        let di = i.checked_sub(self.min[0])?;
        let dj = j.checked_sub(self.min[1])?;
        if di < 0 || dj < 0 || di as usize >= self.dims[0] || dj as usize >= self.dims[1] {
            return None;
        }
        Some((dj as usize * self.dims[0] + di as usize) * self.words)
    }

    /// State of a voxel: `Some(true)` occupied, `Some(false)` known free, `None` unknown
    /// (also outside the bounds).
    pub fn get(&self, v: VoxelIndex) -> Option<bool> {
        if !self.contains(v) {
            return None;
        }
        let c = self.column(v[0], v[1])?;
        let k = (v[2] - self.min[2]) as usize;
        let (w, b) = (c + k / 64, 1u64 << (k % 64));
        if self.known[w] & b == 0 {
            None
        } else {
            Some(self.occ[w] & b != 0)
        }
    }

    /// Whether a voxel counts as an obstacle under `unknown`.
    pub fn is_blocked(&self, v: VoxelIndex, unknown: UnknownSpace) -> bool {
        match self.get(v) {
            Some(occ) => occ,
            None => unknown == UnknownSpace::Occupied,
        }
    }

    /// Sets a voxel's state (`None` = unknown). Returns the previous state.
    pub fn set(&mut self, v: VoxelIndex, state: Option<bool>) -> Result<Option<bool>, GridError> {
        if !self.contains(v) {
            let (min, max) = self.bounds();
            return Err(GridError::OutOfBounds { index: v, min, max });
        }
        Ok(self.set_unchecked(v, state))
    }

    fn set_unchecked(&mut self, v: VoxelIndex, state: Option<bool>) -> Option<bool> {
        let c = self.column(v[0], v[1])?;
        let k = (v[2] - self.min[2]) as usize;
        let (w, b) = (c + k / 64, 1u64 << (k % 64));
        let prev = if self.known[w] & b == 0 {
            None
        } else {
            Some(self.occ[w] & b != 0)
        };
        if prev == Some(true) {
            self.occupied_count -= 1;
        }
        match state {
            None => {
                self.known[w] &= !b;
                self.occ[w] &= !b;
            }
            Some(o) => {
                self.known[w] |= b;
                if o {
                    self.occ[w] |= b;
                    self.occupied_count += 1;
                } else {
                    self.occ[w] &= !b;
                }
            }
        }
        prev
    }

    /// Whether any voxel of column `(i, j)` with layer index in `k0..=k1` is blocked.
    /// Columns and layers outside the grid are unknown.
    pub fn column_blocked(&self, i: i32, j: i32, k0: i32, k1: i32, unknown: UnknownSpace) -> bool {
        let unknown_blocks = unknown == UnknownSpace::Occupied;
        let Some(c) = self.column(i, j) else {
            return unknown_blocks && k0 <= k1;
        };
        let zmin = self.min[2];
        let zmax = zmin + self.dims[2] as i32 - 1;
        if k0 > k1 {
            return false;
        }
        if unknown_blocks && (k0 < zmin || k1 > zmax) {
            return true;
        }
        let lo = k0.max(zmin);
        let hi = k1.min(zmax);
        if lo > hi {
            return false;
        }
        let (lo, hi) = ((lo - zmin) as usize, (hi - zmin) as usize);
        for w in lo / 64..=hi / 64 {
            let mut mask = u64::MAX;
            if w == lo / 64 {
                mask &= u64::MAX << (lo % 64);
            }
            if w == hi / 64 {
                mask &= u64::MAX >> (63 - hi % 64);
            }
            let blocked = if unknown_blocks {
                self.occ[c + w] | !self.known[c + w]
            } else {
                self.occ[c + w]
            };
            if blocked & mask != 0 {
                return true;
            }
        }
        false
    }

    /// Smallest vertical gap (metres, 0 when overlapping or touching) between the closed
    /// height interval `[zlo, zhi]` and a blocked voxel of column `(i, j)`; `None` when the
    /// column has no blocked voxel.
    pub fn column_min_dz(
        &self,
        i: i32,
        j: i32,
        zlo: f64,
        zhi: f64,
        unknown: UnknownSpace,
    ) -> Option<f64> {
        let res = self.res;
        let zmin = self.min[2];
        let zmax = zmin + self.dims[2] as i32 - 1;
        let gap = |k: i32| -> f64 {
            let a = f64::from(k) * res;
            let b = a + res;
            (a - zhi).max(zlo - b).max(0.0)
        };
        let mut best: Option<f64> = None;
        let mut take = |d: f64| {
            best = Some(best.map_or(d, |b: f64| b.min(d)));
        };
        let unknown_blocks = unknown == UnknownSpace::Occupied;
        let Some(c) = self.column(i, j) else {
            return unknown_blocks.then_some(0.0);
        };
        if unknown_blocks {
            // Space above and below the grid is unknown.
            let below_top = f64::from(zmin) * res;
            let above_bottom = f64::from(zmax + 1) * res;
            take((zlo - below_top).max(0.0));
            take((above_bottom - zhi).max(0.0));
        }
        for w in 0..self.words {
            let mut bits = if unknown_blocks {
                self.occ[c + w] | !self.known[c + w]
            } else {
                self.occ[c + w]
            };
            if w == self.words - 1 && !self.dims[2].is_multiple_of(64) {
                bits &= (1u64 << (self.dims[2] % 64)) - 1;
            }
            while bits != 0 {
                let b = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                take(gap(zmin + (w * 64 + b) as i32));
            }
        }
        best
    }

    /// Iterates over the occupied voxels.
    pub fn occupied(&self) -> impl Iterator<Item = VoxelIndex> + '_ {
        let (nx, ny, nz) = (self.dims[0], self.dims[1], self.dims[2]);
        (0..ny).flat_map(move |dj| {
            (0..nx).flat_map(move |di| {
                let c = (dj * nx + di) * self.words;
                (0..nz).filter_map(move |dk| {
                    let w = self.occ[c + dk / 64];
                    (w & (1u64 << (dk % 64)) != 0).then_some([
                        self.min[0] + di as i32,
                        self.min[1] + dj as i32,
                        self.min[2] + dk as i32,
                    ])
                })
            })
        })
    }
}

/// The first voxel index and the number of voxels per side of an aligned leaf.
fn leaf_cells(leaf: &Leaf, res: f64) -> Option<(VoxelIndex, i32)> {
    if !(leaf.size.is_finite() && leaf.size > 0.0) || leaf.center.iter().any(|c| !c.is_finite()) {
        return None;
    }
    let n = leaf.size / res;
    let nr = n.round();
    if !(1.0..=65536.0).contains(&nr) || (n - nr).abs() > 1e-6 {
        return None;
    }
    let mut start = [0i32; 3];
    for (a, st) in start.iter_mut().enumerate() {
        let lo = (leaf.center[a] - leaf.size / 2.0) / res;
        let lr = lo.round();
        if (lo - lr).abs() > 1e-6 * nr.max(1.0) || lr.abs() > 1.0e9 {
            return None;
        }
        *st = lr as i32;
    }
    Some((start, nr as i32))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_get_and_counts() {
        let mut g = OccupancyGrid::with_bounds(0.2, [-2, -2, 0], [2, 2, 70]).unwrap();
        assert_eq!(g.get([0, 0, 65]), None);
        assert_eq!(g.set([0, 0, 65], Some(true)).unwrap(), None);
        assert_eq!(g.get([0, 0, 65]), Some(true));
        assert_eq!(g.occupied_count(), 1);
        assert_eq!(g.set([0, 0, 65], Some(false)).unwrap(), Some(true));
        assert_eq!(g.occupied_count(), 0);
        assert!(g.set([3, 0, 0], Some(true)).is_err());
        assert!(!g.column_blocked(0, 0, 0, 70, UnknownSpace::Free));
        assert!(g.column_blocked(0, 0, 0, 70, UnknownSpace::Occupied));
    }

    #[test]
    fn pruned_leaf_expands() {
        let leaf = Leaf {
            center: [0.4, 0.4, 0.4],
            size: 0.8,
            occupied: true,
        };
        let g = OccupancyGrid::from_leaves(0.2, [leaf], 1).unwrap();
        assert_eq!(g.occupied_count(), 64);
        assert_eq!(g.get([3, 3, 3]), Some(true));
        assert_eq!(g.get([4, 3, 3]), None);
        let bad = Leaf {
            center: [0.05, 0.0, 0.0],
            size: 0.2,
            occupied: true,
        };
        assert!(matches!(
            OccupancyGrid::from_leaves(0.2, [bad], 0),
            Err(GridError::LeafNotAligned { .. })
        ));
    }
}
