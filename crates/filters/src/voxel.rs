//! Voxel grid down-sampling: one centroid per occupied voxel, PCL 1.13 compatible.
//!
//! Cell membership follows PCL exactly: the grid is anchored at the world origin and a point's
//! integer coordinate is `floor(p * (1.0f32 / leaf))`, computed in f32. Voxels come out in PCL's
//! order (ascending linear index: x fastest, then y, then z). Where PCL works the result is the
//! same voxels in the same order with centroids within a few ulp (PCL's own summation order is
//! unspecified).
//!
//! Unlike PCL there is no overflow limit: keys are 64-bit (or 128-bit when the grid needs more
//! than 64 bits), so a 150 m scan at 5 cm, where PCL's `VoxelGrid<PointT>` silently returns the
//! input unchanged, is filtered normally. [`VoxelStats::pcl_would_overflow`] says when PCL
//! would have given up.
use crate::error::{invalid, FilterError};
use lidarnav_core::{CloudPoint, PointCloud};
use serde::{Deserialize, Serialize};

/// Voxel grid parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VoxelParams {
    /// Edge lengths of a voxel along x, y, z in metres (in TOML a number means a cube).
    #[serde(deserialize_with = "leaf_de")]
    pub leaf: [f32; 3],
    /// A voxel is output only if it holds at least this many points (0 behaves like 1, as in
    /// PCL).
    #[serde(default)]
    pub min_points: u32,
}

fn leaf_de<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f32; 3], D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Leaf {
        One(f32),
        Three([f32; 3]),
    }
    Ok(match Leaf::deserialize(d)? {
        Leaf::One(v) => [v; 3],
        Leaf::Three(v) => v,
    })
}

impl VoxelParams {
    /// Cubic voxels of edge `leaf` metres.
    pub fn cubic(leaf: f32) -> Self {
        VoxelParams {
            leaf: [leaf; 3],
            min_points: 0,
        }
    }

    fn validate(&self) -> Result<[f32; 3], FilterError> {
        let mut inv = [0f32; 3];
        for (a, &l) in self.leaf.iter().enumerate() {
            let name = ["leaf.x", "leaf.y", "leaf.z"][a];
            if !(l.is_finite() && l > 0.0) {
                return Err(invalid("voxel grid", name, l, "must be finite and > 0"));
            }
            inv[a] = 1.0f32 / l;
            if !inv[a].is_finite() {
                return Err(invalid("voxel grid", name, l, "1/leaf overflows f32"));
            }
        }
        Ok(inv)
    }
}

/// What one voxel-grid run did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct VoxelStats {
    /// Points given.
    pub input: usize,
    /// Points skipped because a coordinate was NaN or infinite, or so far out (|p/leaf| ≥ 2⁴⁰)
    /// that its cell index is not representable.
    pub non_finite: usize,
    /// Occupied voxels (before the `min_points` test).
    pub occupied: usize,
    /// Voxels output.
    pub output: usize,
    /// True when PCL 1.13's guard (`dx·dy·dz > INT32_MAX`, truncated extents) would have fired
    /// and `pcl::VoxelGrid<PointT>` would have returned the input unfiltered.
    pub pcl_would_overflow: bool,
}

/// A reusable voxel grid filter: keeps its scratch buffers between calls, so running it once per
/// LiDAR revolution does not allocate once the buffers have grown.
#[derive(Debug, Clone)]
pub struct VoxelGrid {
    params: VoxelParams,
    inv: [f32; 3],
    keys64: Vec<(u64, u32)>,
    keys128: Vec<(u128, u32)>,
    /// Radix-sort scratch.
    tmp64: Vec<(u64, u32)>,
    /// Member point indices in output order (voxel after voxel).
    members: Vec<u32>,
    /// `members[starts[v]..starts[v + 1]]` are voxel v's points.
    starts: Vec<u32>,
    /// Counting-sort scratch for small grids: per-point dense cell index, per-cell starts and
    /// fill positions.
    dense_idx: Vec<u32>,
    dense_counts: Vec<u32>,
    dense_fill: Vec<u32>,
    /// Per-cell coordinate sums of the direct centroid path.
    dense_sums: Vec<[f32; 3]>,
}

impl VoxelGrid {
    /// A filter with checked parameters.
    pub fn new(params: VoxelParams) -> Result<Self, FilterError> {
        let inv = params.validate()?;
        Ok(VoxelGrid {
            params,
            inv,
            keys64: Vec::new(),
            keys128: Vec::new(),
            tmp64: Vec::new(),
            members: Vec::new(),
            starts: Vec::new(),
            dense_idx: Vec::new(),
            dense_counts: Vec::new(),
            dense_fill: Vec::new(),
            dense_sums: Vec::new(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &VoxelParams {
        &self.params
    }

    /// Centroids of the occupied voxels of `points`, written to `out` (cleared first) in PCL's
    /// order.
    pub fn filter_positions(&mut self, points: &[[f32; 3]], out: &mut Vec<[f32; 3]>) -> VoxelStats {
        out.clear();
        let (stats, done) = self.assign(points.len(), |i| points[i], Some(&mut *out));
        if done {
            return stats;
        }
        out.reserve(self.starts.len().saturating_sub(1));
        for w in self.starts.windows(2) {
            let m = &self.members[w[0] as usize..w[1] as usize];
            out.push(centroid(m.iter().map(|&i| points[i as usize])));
        }
        stats
    }

    /// Down-samples a cloud. Positions are the f32 centroids (as PCL); the other attributes are
    /// averaged over the voxel's points: intensity and ring as the rounded mean, time as the f64
    /// mean; the return type is the first member's.
    pub fn filter_cloud(&mut self, cloud: &PointCloud, out: &mut PointCloud) -> VoxelStats {
        out.has_intensity = cloud.has_intensity;
        out.has_ring = cloud.has_ring;
        out.has_time = cloud.has_time;
        out.has_return_type = cloud.has_return_type;
        self.filter_points(&cloud.points, &mut out.points)
    }

    /// [`VoxelGrid::filter_cloud`] on a slice of points.
    pub fn filter_points(&mut self, pts: &[CloudPoint], out: &mut Vec<CloudPoint>) -> VoxelStats {
        let (stats, _) = self.assign(pts.len(), |i| pts[i].pos(), None);
        out.clear();
        out.reserve(self.starts.len().saturating_sub(1));
        for w in self.starts.windows(2) {
            let m = &self.members[w[0] as usize..w[1] as usize];
            out.push(average_point(m.iter().map(|&i| &pts[i as usize])));
        }
        stats
    }

    /// The member indices of every output voxel, in output order: `(members, starts)` with voxel
    /// v's points at `members[starts[v]..starts[v+1]]`. Valid after `filter_points` or
    /// `filter_cloud` (`filter_positions` may compute the centroids without them).
    pub fn voxel_members(&self) -> (&[u32], &[u32]) {
        (&self.members, &self.starts)
    }

    /// Computes members/starts for the current input; or, given `direct` and a small grid, the
    /// centroids straight into it (then returns true and leaves members/starts empty).
    fn assign(
        &mut self,
        n: usize,
        pos: impl Fn(usize) -> [f32; 3],
        direct: Option<&mut Vec<[f32; 3]>>,
    ) -> (VoxelStats, bool) {
        let mut stats = VoxelStats {
            input: n,
            ..Default::default()
        };
        self.members.clear();
        self.starts.clear();
        let inv = self.inv;
        const LIM: f32 = (1u64 << 40) as f32;
        let usable = |p: [f32; 3]| (0..3).all(|a| p[a].is_finite() && (p[a] * inv[a]).abs() < LIM);
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for i in 0..n {
            let p = pos(i);
            if !usable(p) {
                stats.non_finite += 1;
                continue;
            }
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        if stats.non_finite == n {
            self.starts.push(0);
            return (stats, false);
        }
        // PCL's guard, with truncated extents.
        let mut cells: i128 = 1;
        for a in 0..3 {
            let d = ((hi[a] - lo[a]) * inv[a]) as i64 as i128 + 1;
            cells = cells.saturating_mul(d);
        }
        stats.pcl_would_overflow = cells > i32::MAX as i128;
        // Grid coordinates relative to min_b (exact integer arithmetic in i64).
        let mut min_b = [0i64; 3];
        let mut bits = [0u32; 3];
        for a in 0..3 {
            min_b[a] = floor_i64(lo[a] * inv[a]);
            let max_b = floor_i64(hi[a] * inv[a]);
            let extent = (max_b - min_b[a]) as u64 + 1;
            bits[a] = 64 - extent.leading_zeros();
        }
        let total_bits = bits[0] + bits[1] + bits[2];
        let coord = |p: [f32; 3], a: usize| (floor_i64(p[a] * inv[a]) - min_b[a]) as u64;
        let dense: [u64; 3] =
            std::array::from_fn(|a| (floor_i64(hi[a] * inv[a]) - min_b[a]) as u64 + 1);
        let dense_cells = dense[0].saturating_mul(dense[1]).saturating_mul(dense[2]);
        let small = dense_cells <= (2 * n as u64).max(1 << 16) && dense_cells < u32::MAX as u64;
        if let (true, Some(out)) = (small, direct) {
            // Sums per cell in input order: the same f32 additions in the same order as the
            // centroid over the (stably sorted) members, so the same centroids, without
            // sorting or gathering.
            let sums = &mut self.dense_sums;
            sums.clear();
            sums.resize(dense_cells as usize, [0.0; 3]);
            let counts = &mut self.dense_counts;
            counts.clear();
            counts.resize(dense_cells as usize, 0);
            for i in 0..n {
                let p = pos(i);
                if usable(p) {
                    let d =
                        (coord(p, 0) + dense[0] * (coord(p, 1) + dense[1] * coord(p, 2))) as usize;
                    let s = &mut sums[d];
                    s[0] += p[0];
                    s[1] += p[1];
                    s[2] += p[2];
                    counts[d] += 1;
                }
            }
            let min_pts = self.params.min_points.max(1);
            for (s, &c) in sums.iter().zip(counts.iter()) {
                if c > 0 {
                    stats.occupied += 1;
                    if c >= min_pts {
                        let nf = c as f32;
                        out.push([s[0] / nf, s[1] / nf, s[2] / nf]);
                    }
                }
            }
            stats.output = out.len();
            return (stats, true);
        }
        if small {
            // Few cells: a counting sort on the dense linear index x + dx·(y + dy·z), which
            // orders like PCL's index and like the packed keys; stable, so members stay in
            // input order.
            let idx = &mut self.dense_idx;
            idx.clear();
            idx.reserve(n);
            let counts = &mut self.dense_counts;
            counts.clear();
            counts.resize(dense_cells as usize + 1, 0);
            for i in 0..n {
                let p = pos(i);
                let d = if usable(p) {
                    (coord(p, 0) + dense[0] * (coord(p, 1) + dense[1] * coord(p, 2))) as u32
                } else {
                    u32::MAX
                };
                idx.push(d);
                if d != u32::MAX {
                    counts[d as usize + 1] += 1;
                }
            }
            let min_pts = self.params.min_points.max(1);
            // counts[c + 1] = points in cell c → start of cell c in `members` after the scan.
            let mut total = 0u32;
            for c in counts.iter_mut().skip(1) {
                let x = *c;
                if x > 0 {
                    stats.occupied += 1;
                }
                // cells with too few points get no slot: mark them by a count of 0 below
                *c = total;
                if x >= min_pts {
                    total += x;
                } else if x > 0 {
                    *c = u32::MAX;
                }
            }
            self.members.clear();
            self.members.resize(total as usize, 0);
            let mut fill = std::mem::take(&mut self.dense_fill);
            fill.clear();
            fill.extend_from_slice(&counts[1..]);
            for (i, &d) in idx.iter().enumerate() {
                if d == u32::MAX {
                    continue;
                }
                let f = &mut fill[d as usize];
                if *f != u32::MAX {
                    self.members[*f as usize] = i as u32;
                    *f += 1;
                }
            }
            // Runs: a cell's start is its initial fill value; output cells are those whose fill
            // moved.
            for (c, &f) in fill.iter().enumerate() {
                let s0 = counts[c + 1];
                if f != u32::MAX && f > s0 {
                    self.starts.push(s0);
                }
            }
            self.starts.push(total);
            stats.output = self.starts.len() - 1;
            self.dense_fill = fill;
            return (stats, false);
        }
        if total_bits <= 64 {
            let keys = &mut self.keys64;
            keys.clear();
            keys.reserve(n);
            for i in 0..n {
                let p = pos(i);
                if usable(p) {
                    let k =
                        coord(p, 0) | coord(p, 1) << bits[0] | coord(p, 2) << (bits[0] + bits[1]);
                    keys.push((k, i as u32));
                }
            }
            sort_keys(keys, &mut self.tmp64);
            let keys = std::mem::take(&mut self.keys64);
            self.runs(&keys, &mut stats);
            self.keys64 = keys;
        } else {
            let keys = &mut self.keys128;
            keys.clear();
            keys.reserve(n);
            for i in 0..n {
                let p = pos(i);
                if usable(p) {
                    let k = coord(p, 0) as u128
                        | (coord(p, 1) as u128) << bits[0]
                        | (coord(p, 2) as u128) << (bits[0] + bits[1]);
                    keys.push((k, i as u32));
                }
            }
            keys.sort_unstable();
            let keys = std::mem::take(&mut self.keys128);
            self.runs(&keys, &mut stats);
            self.keys128 = keys;
        }
        (stats, false)
    }

    fn runs<K: Copy + PartialEq>(&mut self, keys: &[(K, u32)], stats: &mut VoxelStats) {
        let min_pts = self.params.min_points.max(1) as usize;
        let mut s = 0;
        while s < keys.len() {
            let k = keys[s].0;
            let mut e = s + 1;
            while e < keys.len() && keys[e].0 == k {
                e += 1;
            }
            stats.occupied += 1;
            if e - s >= min_pts {
                self.starts.push(self.members.len() as u32);
                self.members.extend(keys[s..e].iter().map(|&(_, i)| i));
            }
            s = e;
        }
        self.starts.push(self.members.len() as u32);
        stats.output = self.starts.len() - 1;
    }
}

/// Sorts (key, index) pairs by key then index: an LSD radix sort with 11-bit digits over the
/// key bits that vary (all digit histograms in one pass, `tmp` reused between calls), falling
/// back to the standard sort for small inputs.
pub(crate) fn sort_keys(keys: &mut Vec<(u64, u32)>, tmp: &mut Vec<(u64, u32)>) {
    if keys.len() < 4096 {
        keys.sort_unstable();
        return;
    }
    let (mut or, mut and) = (0u64, u64::MAX);
    for &(k, _) in keys.iter() {
        or |= k;
        and &= k;
    }
    let varying = or ^ and;
    if varying == 0 {
        return;
    }
    const D: u32 = 11;
    const R: usize = 1 << D;
    let low = varying.trailing_zeros();
    let span = 64 - varying.leading_zeros() - low;
    let passes = span.div_ceil(D) as usize;
    let mut counts = vec![[0u32; R]; passes];
    for &(k, _) in keys.iter() {
        let k = k >> low;
        for (p, c) in counts.iter_mut().enumerate() {
            c[((k >> (p as u32 * D)) as usize) & (R - 1)] += 1;
        }
    }
    tmp.clear();
    tmp.resize(keys.len(), (0, 0));
    // Input indices are ascending, and LSD radix sort is stable, so equal keys stay in index order.
    for (p, c) in counts.iter_mut().enumerate() {
        let shift = low + p as u32 * D;
        let mut sum = 0u32;
        for v in c.iter_mut() {
            let x = *v;
            *v = sum;
            sum += x;
        }
        for &e in keys.iter() {
            let b = ((e.0 >> shift) as usize) & (R - 1);
            tmp[c[b] as usize] = e;
            c[b] += 1;
        }
        std::mem::swap(keys, tmp);
    }
}

/// `floor(v)` as an integer for finite |v| < 2⁶³, without a libm call: truncation, minus one
/// for negative non-integers (exact: `v` and `t` convert without rounding where it matters, and
/// every f32 of magnitude ≥ 2²³ is an integer).
#[inline]
pub(crate) fn floor_i64(v: f32) -> i64 {
    let t = v as i64;
    t - ((t as f32) > v) as i64
}

/// f32 sum divided by the f32 count, as PCL.
fn centroid(it: impl Iterator<Item = [f32; 3]>) -> [f32; 3] {
    let mut s = [0f32; 3];
    let mut n = 0u32;
    for p in it {
        s[0] += p[0];
        s[1] += p[1];
        s[2] += p[2];
        n += 1;
    }
    let nf = n as f32;
    [s[0] / nf, s[1] / nf, s[2] / nf]
}

fn average_point<'a>(it: impl Iterator<Item = &'a CloudPoint> + Clone) -> CloudPoint {
    let c = centroid(it.clone().map(|p| p.pos()));
    let mut n = 0u64;
    let (mut inten, mut ring, mut time) = (0u64, 0u64, 0f64);
    let mut first = None;
    for p in it {
        first.get_or_insert(p.return_type);
        inten += p.intensity as u64;
        ring += p.ring as u64;
        time += p.time;
        n += 1;
    }
    let n = n.max(1);
    CloudPoint {
        x: c[0],
        y: c[1],
        z: c[2],
        intensity: ((inten + n / 2) / n).min(255) as u8,
        ring: ((ring + n / 2) / n).min(255) as u8,
        return_type: first.unwrap_or_default(),
        time: time / n as f64,
    }
}

/// One-shot convenience: centroids of `points` with cubic voxels of `leaf` metres.
pub fn voxel_grid(points: &[[f32; 3]], params: VoxelParams) -> Result<Vec<[f32; 3]>, FilterError> {
    let mut vg = VoxelGrid::new(params)?;
    let mut out = Vec::new();
    vg.filter_positions(points, &mut out);
    Ok(out)
}
