//! Exact k-nearest-neighbour mean distances for outlier removal, where every query is one of
//! the points: a hierarchy of uniform grids processed cell by cell (one 3×3×3 block gather per
//! cell serves all its points; a result is accepted only when the k-th distance provably lies
//! inside the block), with kiddo's exact k-d tree for the few isolated points left over. No
//! allocation per query.
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use rayon::prelude::*;
use std::num::NonZeroUsize;

type Tree = ImmutableKdTree<f32, u32, 3, 32>;

/// PCL's squared distance: f32 `(dx² + dy²) + dz²`.
#[inline]
pub(crate) fn sqdist(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    (dx * dx + dy * dy) + dz * dz
}

/// Mean of the square roots of the `k` smallest values of `d` after the smallest, in
/// ascending order, f64 (PCL's `d_i`).
#[inline]
fn mean_of_sorted_tail(d: &mut [f32], k: usize) -> f32 {
    let kk = k + 1;
    if d.len() > kk {
        d.select_nth_unstable_by(kk - 1, f32::total_cmp);
    }
    let head = &mut d[..kk];
    head.sort_unstable_by(f32::total_cmp);
    let s: f64 = head.iter().skip(1).map(|&v| (v as f64).sqrt()).sum();
    (s / k as f64) as f32
}

/// PCL's `d_i` from a slice whose first `k + 1` entries are already its `k + 1` smallest
/// values (in any order): sort them, skip the smallest, mean of square roots in f64.
#[inline]
fn mean_of_head(d: &mut [f32], k: usize) -> f32 {
    let head = &mut d[..k + 1];
    // Squared distances are ≥ 0 (or +0/−0, NaN-free), whose bit patterns order like the values:
    // an integer sort gives the same ascending order as `total_cmp`.
    head.sort_unstable_by_key(|v| v.to_bits());
    let s: f64 = head.iter().skip(1).map(|&v| (v as f64).sqrt()).sum();
    (s / k as f64) as f32
}

/// Scratch buffers of the cell-by-cell pass (one per thread, reused across cells).
#[derive(Default)]
struct Scratch {
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
    d: Vec<f32>,
    c: Vec<f32>,
}

struct Grid {
    lo: [f32; 3],
    cell: f32,
    bits: u32,
    /// Sorted (key, point) pairs.
    keys: Vec<(u64, u32)>,
    /// Distinct keys and the start of their run in `keys`.
    cells: Vec<u64>,
    starts: Vec<u32>,
}

impl Grid {
    fn key_of(&self, c: [i64; 3]) -> Option<u64> {
        let lim = 1i64 << self.bits;
        if c.iter().any(|&v| v < 0 || v >= lim) {
            return None;
        }
        Some((c[0] as u64) | (c[1] as u64) << self.bits | (c[2] as u64) << (2 * self.bits))
    }

    fn coord(&self, p: &[f32; 3]) -> [i64; 3] {
        [0, 1, 2].map(|a| ((p[a] - self.lo[a]) / self.cell).floor() as i64)
    }

    fn build(pts: &[[f32; 3]], cell: f32, lo: [f32; 3], bits: u32) -> Grid {
        let mut g = Grid {
            lo,
            cell,
            bits,
            keys: Vec::with_capacity(pts.len()),
            cells: Vec::new(),
            starts: Vec::new(),
        };
        for (i, p) in pts.iter().enumerate() {
            let c = g.coord(p);
            let k = g.key_of(c).unwrap_or(u64::MAX);
            g.keys.push((k, i as u32));
        }
        // Indices are pushed ascending and the radix sort is stable: the same order as sorting
        // the (key, index) pairs.
        crate::voxel::sort_keys(&mut g.keys, &mut Vec::new());
        let mut prev = None;
        for (j, &(k, _)) in g.keys.iter().enumerate() {
            if prev != Some(k) {
                g.cells.push(k);
                g.starts.push(j as u32);
                prev = Some(k);
            }
        }
        g.starts.push(g.keys.len() as u32);
        g
    }

    fn decode(&self, key: u64) -> [i64; 3] {
        let m = (1u64 << self.bits) - 1;
        [
            (key & m) as i64,
            (key >> self.bits & m) as i64,
            (key >> (2 * self.bits)) as i64,
        ]
    }

    #[inline]
    fn cell_points(&self, c: [i64; 3]) -> &[(u64, u32)] {
        let Some(k) = self.key_of(c) else { return &[] };
        match self.cells.binary_search(&k) {
            Ok(j) => &self.keys[self.starts[j] as usize..self.starts[j + 1] as usize],
            Err(_) => &[],
        }
    }
}

/// Answers the points `members` (all in the same cell `c` of `grid`) from the 3×3×3 block of
/// cells around `c`, gathered once. `out[j]` gets `d_i` of `members[j]` when its k-th distance
/// is provably inside the block, NaN otherwise.
fn cell_pass(
    grid: &Grid,
    pts: &[[f32; 3]],
    k: usize,
    slack: f64,
    members: &[(u64, u32)],
    out: &mut [f32],
    sc: &mut Scratch,
) {
    out.fill(f32::NAN);
    let Some(&(key, _)) = members.first() else {
        return;
    };
    if key == u64::MAX {
        return;
    }
    let Scratch {
        xs,
        ys,
        zs,
        d,
        c: cand,
    } = sc;
    xs.clear();
    ys.clear();
    zs.clear();
    let c = grid.decode(key);
    for dz in -1..=1 {
        for dy in -1..=1 {
            for dx in -1..=1 {
                for &(_, i) in grid.cell_points([c[0] + dx, c[1] + dy, c[2] + dz]) {
                    let p = &pts[i as usize];
                    xs.push(p[0]);
                    ys.push(p[1]);
                    zs.push(p[2]);
                }
            }
        }
    }
    let n = xs.len();
    if n <= k {
        return;
    }
    let cs = grid.cell as f64;
    d.resize(n, 0.0);
    cand.resize(n, 0.0);
    // The previous answered point of this cell and its k-th distance: a bound for
    // pre-selecting candidates (exact either way, see below).
    let mut prev: Option<([f32; 3], f64)> = None;
    for (j, &(_, i)) in members.iter().enumerate() {
        let q = pts[i as usize];
        for (o, ((&x, &y), &z)) in d.iter_mut().zip(xs.iter().zip(ys.iter()).zip(zs.iter())) {
            let dx = q[0] - x;
            let dy = q[1] - y;
            let dz = q[2] - z;
            *o = (dx * dx + dy * dy) + dz * dz;
        }
        let mut inner = f64::INFINITY;
        for ax in 0..3 {
            let o = (q[ax] - grid.lo[ax]) as f64 - c[ax] as f64 * cs;
            inner = inner.min(o).min(cs - o);
        }
        // Every point outside the block is at least this far from q (conservative for the
        // f32 rounding of the cell assignment).
        let margin = inner.max(0.0) + cs - slack;
        // Keep the candidates within (r_prev + |q − prev|)·(1 + 1e-3): by the triangle
        // inequality usually more than k of them. If more than k survive, the k + 1 smallest
        // of all candidates are among them, whatever the rounding.
        let mut m = 0;
        if let Some((pq, pr)) = prev {
            let bound = ((pr + (sqdist(&q, &pq) as f64).sqrt()) * 1.001).powi(2) as f32;
            for &v in d.iter() {
                cand[m] = v;
                m += (v <= bound) as usize;
            }
        }
        let buf: &mut [f32] = if m > k { &mut cand[..m] } else { &mut d[..] };
        // Squared distances are ≥ +0 and never NaN: their bit patterns order like the values.
        buf.select_nth_unstable_by_key(k, |v| v.to_bits());
        let kth = (buf[k] as f64).sqrt();
        if margin > 0.0 && kth < margin {
            out[j] = mean_of_head(buf, k);
            prev = Some((q, kth));
        }
    }
}

/// Coarsest grid level tried before the k-d tree (cell = finest cell · 2^level).
const MAX_LEVEL: u32 = 8;

/// `d_i` for every point (all finite, at least k + 1 of them).
///
/// Points are processed cell by cell on a hierarchy of uniform grids (cell sizes doubling from
/// one sized for about (k + 1)/2 points per occupied cell): a cell's 3×3×3 block is gathered
/// once into f32 arrays and serves all its points whose k-th neighbour is provably inside the
/// block; the others move on to the next coarser level, and the few left after `MAX_LEVEL`
/// go to an exact k-d tree (kiddo). No allocation per query.
pub(crate) fn mean_knn_distances(pts: &[[f32; 3]], k: usize, parallel: bool, out: &mut Vec<f32>) {
    out.clear();
    out.resize(pts.len(), 0.0);
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in pts {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let ext = (0..3)
        .map(|a| (hi[a] - lo[a]) as f64)
        .fold(0.0, f64::max)
        .max(1e-6);
    let maxabs = (0..3)
        .map(|a| (lo[a] as f64).abs().max((hi[a] as f64).abs()))
        .fold(0.0, f64::max);
    let bits = 21u32;
    let min_cell = ext / ((1u64 << bits) as f64 - 2.0);
    // Finest cell: aim at ~(k+1)/2 points in the cell of a typical point (point-weighted), a
    // few refinements assuming surface-like clouds.
    let target = ((k + 1) as f64 / 2.0).max(2.0);
    let mut cell = (ext * ext * target / pts.len() as f64).sqrt().max(min_cell);
    let mut grid = None;
    for _ in 0..4 {
        let g = Grid::build(pts, cell.max(min_cell) as f32, lo, bits);
        let per = g
            .starts
            .windows(2)
            .map(|w| ((w[1] - w[0]) as f64).powi(2))
            .sum::<f64>()
            / pts.len() as f64;
        let ratio = target / per;
        grid = Some(g);
        if (0.6..1.6).contains(&ratio) {
            break;
        }
        cell *= ratio.sqrt();
    }
    let Some(mut grid) = grid else { return };
    // The points still to answer, as sorted (key in `grid`, index) pairs.
    let mut queries = grid.keys.clone();
    let mut level = 0;
    loop {
        let cs = grid.cell as f64;
        let slack = 1e-4 * cs + 4e-7 * maxabs;
        let mut res = vec![f32::NAN; queries.len()];
        {
            let mut work = Vec::new();
            let mut rest: &mut [f32] = &mut res;
            let mut a = 0;
            while a < queries.len() {
                let mut b = a + 1;
                while b < queries.len() && queries[b].0 == queries[a].0 {
                    b += 1;
                }
                let (h, t) = rest.split_at_mut(b - a);
                work.push((&queries[a..b], h));
                rest = t;
                a = b;
            }
            let g = &grid;
            if parallel {
                work.into_par_iter()
                    .with_min_len(16)
                    .for_each_init(Scratch::default, |sc, (m, o)| {
                        cell_pass(g, pts, k, slack, m, o, sc)
                    });
            } else {
                let mut sc = Scratch::default();
                for (m, o) in work {
                    cell_pass(g, pts, k, slack, m, o, &mut sc);
                }
            }
        }
        let mut pending = Vec::new();
        for (&(_, i), &v) in queries.iter().zip(&res) {
            if v.is_nan() {
                pending.push(i);
            } else {
                out[i as usize] = v;
            }
        }
        level += 1;
        if pending.is_empty() {
            return;
        }
        if level > MAX_LEVEL || cs > 2.0 * ext {
            // Isolated points: exact k-d tree.
            let tree: Tree = ImmutableKdTree::new_from_slice(pts);
            let kk = NonZeroUsize::new(k + 1).unwrap_or(NonZeroUsize::MIN);
            let one = |i: u32, buf: &mut Vec<f32>| -> f32 {
                let q = &pts[i as usize];
                buf.clear();
                buf.extend(
                    tree.nearest_n::<SquaredEuclidean>(q, kk)
                        .iter()
                        .map(|n| sqdist(q, &pts[n.item as usize])),
                );
                mean_of_sorted_tail(buf, k)
            };
            let mut buf = Vec::new();
            for i in pending {
                out[i as usize] = one(i, &mut buf);
            }
            return;
        }
        grid = Grid::build(pts, (cs * 2.0) as f32, lo, bits);
        queries.clear();
        queries.extend(pending.iter().map(|&i| {
            let key = grid.key_of(grid.coord(&pts[i as usize]));
            (key.unwrap_or(u64::MAX), i)
        }));
        queries.sort_unstable();
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn grid_knn_equals_brute_force_on_a_plane() {
        let mut pts = Vec::new();
        let mut s = 1u64;
        for _ in 0..50000 {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let x = (s >> 40) as f32 / 16777216.0 * 10.0;
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let y = (s >> 40) as f32 / 16777216.0 * 10.0;
            pts.push([x, y, 0.01 * x]);
        }
        let t = std::time::Instant::now();
        let mut out = Vec::new();
        super::mean_knn_distances(&pts, 50, false, &mut out);
        eprintln!("grid knn 50k: {:?}", t.elapsed());
        // Against brute force on a sample of queries.
        for qi in (0..pts.len()).step_by(997) {
            let q = pts[qi];
            let mut d: Vec<f32> = pts.iter().map(|p| super::sqdist(&q, p)).collect();
            d.sort_by(f32::total_cmp);
            let e = (d[1..=50].iter().map(|&v| (v as f64).sqrt()).sum::<f64>() / 50.0) as f32;
            assert_eq!(out[qi], e, "query {qi}");
        }
    }
}
