//! Exact k-nearest-neighbour mean distances for outlier removal: a uniform grid of cells sized
//! to hold a few neighbours each, searched in growing cubic shells until the k-th distance is
//! provably inside the searched cube; queries whose shell would grow too far (isolated points)
//! go to an exact k-d tree (kiddo) instead. The grid touches ~100–300 candidates per query with
//! no allocation, several times faster than a general k-d tree for k = 50.
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use rayon::prelude::*;
use std::num::NonZeroUsize;
use std::sync::OnceLock;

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

const MAX_SHELL: i64 = 2;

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
        g.keys.sort_unstable();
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

    #[inline]
    fn cell_points(&self, c: [i64; 3]) -> &[(u64, u32)] {
        let Some(k) = self.key_of(c) else { return &[] };
        match self.cells.binary_search(&k) {
            Ok(j) => &self.keys[self.starts[j] as usize..self.starts[j + 1] as usize],
            Err(_) => &[],
        }
    }
}

/// `d_i` for every point (all finite, at least k + 1 of them).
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
    // Cell size: aim at ~k+1 points in the cell of a typical point (point-weighted, so dense
    // parts of a scan decide), a few refinements assuming surface-like clouds.
    let target = ((k + 1) as f64).max(2.0);
    let mut cell = (ext * ext * target / pts.len() as f64)
        .sqrt()
        .max(ext / 1e6);
    let bits = 21u32;
    let mut grid = None;
    for _ in 0..5 {
        let cell_f = cell.max(ext / ((1u64 << bits) as f64 - 2.0)) as f32;
        let g = Grid::build(pts, cell_f, lo, bits);
        // What a query sees: the point-weighted mean occupancy of the cells.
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
    let Some(grid) = grid else { return };
    let maxabs = (0..3)
        .map(|a| (lo[a] as f64).abs().max((hi[a] as f64).abs()))
        .fold(0.0, f64::max);
    let tree: OnceLock<Tree> = OnceLock::new();
    let kk = NonZeroUsize::new(k + 1).unwrap_or(NonZeroUsize::MIN);
    let query = |q: &[f32; 3], buf: &mut Vec<f32>| -> f32 {
        let c = grid.coord(q);
        buf.clear();
        let cs = grid.cell as f64;
        // Distance from q to the faces of its own cell (smallest over axes).
        let mut inner = f64::INFINITY;
        for a in 0..3 {
            let o = (q[a] - grid.lo[a]) as f64 - c[a] as f64 * cs;
            inner = inner.min(o).min(cs - o);
        }
        let inner = inner.max(0.0);
        for l in 0..=MAX_SHELL {
            for dz in -l..=l {
                for dy in -l..=l {
                    for dx in -l..=l {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != l {
                            continue;
                        }
                        for &(_, i) in grid.cell_points([
                            c[0].saturating_add(dx),
                            c[1].saturating_add(dy),
                            c[2].saturating_add(dz),
                        ]) {
                            buf.push(sqdist(q, &pts[i as usize]));
                        }
                    }
                }
            }
            if buf.len() > k {
                // Every point outside the searched cube is at least `reach` away.
                let reach = inner + l as f64 * cs;
                let kth = {
                    buf.select_nth_unstable_by(k, f32::total_cmp);
                    buf[k] as f64
                };
                // Conservative for f32 rounding of the cell assignment.
                let margin = reach - (1e-4 * cs + 4e-7 * maxabs);
                if margin > 0.0 && kth.sqrt() < margin {
                    return mean_of_sorted_tail(buf, k);
                }
            }
        }
        // Isolated point: exact k-d tree.
        let t = tree.get_or_init(|| ImmutableKdTree::new_from_slice(pts));
        buf.clear();
        buf.extend(
            t.nearest_n::<SquaredEuclidean>(q, kk)
                .iter()
                .map(|n| sqdist(q, &pts[n.item as usize])),
        );
        mean_of_sorted_tail(buf, k)
    };
    if parallel {
        out.par_iter_mut()
            .zip(pts.par_iter())
            .with_min_len(512)
            .for_each_init(Vec::new, |buf, (o, q)| *o = query(q, buf));
    } else {
        let mut buf = Vec::new();
        for (o, q) in out.iter_mut().zip(pts) {
            *o = query(q, &mut buf);
        }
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
