//! Exact k-nearest-neighbour mean distances for outlier removal, where every query is one of
//! the points: a hierarchy of uniform grids processed cell by cell (one 3×3×3 block gather per
//! cell, from coordinates stored in cell order, serves all its points; a result is accepted
//! only when the k-th distance provably lies inside the block), with kiddo's exact k-d tree for
//! the few isolated points left over. No allocation per query.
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
/// values (in any order), the smallest being 0 (the query's own distance: every query here is
/// one of the points): skip the smallest, mean of square roots in f64, as f32.
///
/// The smallest is +0 and contributes `sqrt(0) = 0`, so summing all `k + 1` terms equals summing
/// the `k` after it. PCL sums in ascending order. The sum is taken here in four interleaved
/// partial sums (vectorisable) and is exact whenever that cannot matter: both sums lie within
/// `γ·s` of the exact one (`γ ≈ (k+1)·2⁻⁵³` for any order, all terms ≥ 0), and
/// `x ↦ (x / k) as f32` is monotone, so if both ends of a wider interval around our sum give
/// the same f32, so does PCL's. Otherwise (rare: the f64 value lies within ~1e-14 relative of an
/// f32 rounding boundary) the head is sorted and summed in PCL's order.
#[inline]
fn mean_of_head(d: &mut [f32], k: usize) -> f32 {
    let head = &mut d[..k + 1];
    debug_assert!(head.contains(&0.0));
    let mut acc = [0f64; 4];
    let mut chunks = head.chunks_exact(4);
    for c in &mut chunks {
        for l in 0..4 {
            acc[l] += (c[l] as f64).sqrt();
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for &v in chunks.remainder() {
        s += (v as f64).sqrt();
    }
    let kf = k as f64;
    let e = s * (4.0 * (k + 2) as f64 * f64::EPSILON);
    let (lo, hi) = (((s - e) / kf) as f32, ((s + e) / kf) as f32);
    if lo == hi {
        return lo;
    }
    // Squared distances are ≥ +0, never NaN: an integer sort gives the ascending order.
    head.sort_unstable_by_key(|v| v.to_bits());
    let s: f64 = head.iter().skip(1).map(|&v| (v as f64).sqrt()).sum();
    (s / kf) as f32
}

/// Scratch buffers of the cell-by-cell pass (one per thread, reused across cells).
#[derive(Default)]
struct Scratch {
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
    d: Vec<f32>,
    c: Vec<f32>,
    /// Per block row (dy, dz): where its search in `Grid::cells` starts (row keys only grow
    /// while the cells of one task are visited in ascending key order).
    cur: Vec<usize>,
}

/// One level of the grid hierarchy: every point's cell key (the three integer cell coordinates
/// packed, x in the lowest bits), the points sorted by key with their coordinates copied in
/// that order (structure of arrays), and the distinct keys with the start of their run.
struct Grid {
    lo: [f32; 3],
    cell: f32,
    bits: u32,
    /// Sorted (key, point) pairs.
    keys: Vec<(u64, u32)>,
    /// Coordinates of `keys[j].1` at `j`.
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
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

    #[inline]
    fn coord(&self, p: &[f32; 3]) -> [i64; 3] {
        let f = crate::voxel::floor_i64;
        [
            f((p[0] - self.lo[0]) / self.cell),
            f((p[1] - self.lo[1]) / self.cell),
            f((p[2] - self.lo[2]) / self.cell),
        ]
    }

    /// The packed key of the point's cell (u64::MAX when outside the grid).
    #[inline]
    fn key_of_point(&self, p: &[f32; 3]) -> u64 {
        let c = self.coord(p);
        let lim = 1i64 << self.bits;
        if (c[0] | c[1] | c[2]) < 0 || c[0] >= lim || c[1] >= lim || c[2] >= lim {
            return u64::MAX;
        }
        (c[0] as u64) | (c[1] as u64) << self.bits | (c[2] as u64) << (2 * self.bits)
    }

    /// The grid of `pts` at cell size `cell`; the coordinate copies only `with_coords`
    /// (the sizing trials need just the cell counts).
    fn build(
        pts: &[[f32; 3]],
        cell: f32,
        lo: [f32; 3],
        bits: u32,
        tmp: &mut Vec<(u64, u32)>,
        with_coords: bool,
    ) -> Grid {
        let mut g = Grid {
            lo,
            cell,
            bits,
            keys: Vec::with_capacity(pts.len()),
            xs: Vec::with_capacity(pts.len()),
            ys: Vec::with_capacity(pts.len()),
            zs: Vec::with_capacity(pts.len()),
            cells: Vec::new(),
            starts: Vec::new(),
        };
        let mut keys = std::mem::take(&mut g.keys);
        keys.extend(
            pts.iter()
                .enumerate()
                .map(|(i, p)| (g.key_of_point(p), i as u32)),
        );
        g.keys = keys;
        // Indices are pushed ascending and the radix sort is stable: the same order as sorting
        // the (key, index) pairs.
        crate::voxel::sort_keys(&mut g.keys, tmp);
        if with_coords {
            g.fill_coords(pts);
        }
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

    /// Copies the coordinates in key order.
    fn fill_coords(&mut self, pts: &[[f32; 3]]) {
        self.xs.clear();
        self.ys.clear();
        self.zs.clear();
        for &(_, i) in &self.keys {
            let p = &pts[i as usize];
            self.xs.push(p[0]);
            self.ys.push(p[1]);
            self.zs.push(p[2]);
        }
    }

    fn decode(&self, key: u64) -> [i64; 3] {
        let m = (1u64 << self.bits) - 1;
        [
            (key & m) as i64,
            (key >> self.bits & m) as i64,
            (key >> (2 * self.bits)) as i64,
        ]
    }

    /// Appends the coordinates of every point in the block of (2h+1)³ cells around `c`:
    /// (2h+1)² rows of x-adjacent cells, each a contiguous run of the sorted arrays. The row
    /// searches resume from `sc.cur` (cells must be visited in ascending key order between
    /// resets of `sc.cur`).
    fn gather(&self, c: [i64; 3], h: i64, sc: &mut Scratch) {
        sc.xs.clear();
        sc.ys.clear();
        sc.zs.clear();
        let lim = (1i64 << self.bits) - 1;
        let (x0, x1) = ((c[0] - h).max(0), (c[0] + h).min(lim));
        let w = (2 * h + 1) as usize;
        if sc.cur.len() != w * w {
            sc.cur.clear();
            sc.cur.resize(w * w, 0);
        }
        for (r, cur) in sc.cur.iter_mut().enumerate() {
            let (y, z) = (c[1] + (r % w) as i64 - h, c[2] + (r / w) as i64 - h);
            let (Some(klo), Some(khi)) = (self.key_of([x0, y, z]), self.key_of([x1, y, z])) else {
                continue;
            };
            let a = advance(&self.cells, *cur, klo);
            let mut b = a;
            while b < self.cells.len() && self.cells[b] <= khi {
                b += 1;
            }
            *cur = a;
            if a == b {
                continue;
            }
            let (s, e) = (self.starts[a] as usize, self.starts[b] as usize);
            sc.xs.extend_from_slice(&self.xs[s..e]);
            sc.ys.extend_from_slice(&self.ys[s..e]);
            sc.zs.extend_from_slice(&self.zs[s..e]);
        }
    }
}

/// The first index ≥ `from` whose key is ≥ `key` (`cells` sorted): galloping from `from`.
#[inline]
fn advance(cells: &[u64], from: usize, key: u64) -> usize {
    let n = cells.len();
    if from >= n || cells[from] >= key {
        return from.min(n);
    }
    // cells[from] < key: gallop until cells[hi] >= key or the end.
    let mut lo = from;
    let mut step = 1;
    let mut hi = from + 1;
    while hi < n && cells[hi] < key {
        lo = hi;
        step *= 2;
        hi = from + step;
    }
    let hi = hi.min(n);
    lo + 1 + cells[lo + 1..hi].partition_point(|&k| k < key)
}

/// Answers the points `members` (all in the same cell of `grid`) from the 3×3×3 block of
/// cells around it, gathered once. `out[j]` gets `d_i` of `members[j]` when its k-th distance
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
    let c = grid.decode(key);
    grid.gather(c, BLOCK_H, sc);
    let Scratch {
        xs,
        ys,
        zs,
        d,
        c: cand,
        ..
    } = sc;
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
        let mut inner = f64::INFINITY;
        for ax in 0..3 {
            let o = (q[ax] - grid.lo[ax]) as f64 - c[ax] as f64 * cs;
            inner = inner.min(o).min(cs - o);
        }
        // Every point outside the block is at least this far from q (conservative for the
        // f32 rounding of the cell assignment and of the squared distances).
        let margin = inner.max(0.0) + BLOCK_H as f64 * cs - slack;
        if margin <= 0.0 {
            continue;
        }
        let margin2 = (margin * margin) as f32;
        for (o, ((&x, &y), &z)) in d[..n]
            .iter_mut()
            .zip(xs.iter().zip(ys.iter()).zip(zs.iter()))
        {
            let dx = q[0] - x;
            let dy = q[1] - y;
            let dz = q[2] - z;
            *o = (dx * dx + dy * dy) + dz * dz;
        }
        // Candidates below a threshold t ≤ margin²: if more than k of them, the k + 1 smallest
        // of the block are among them whatever t is, and nothing outside the block is nearer.
        // Thresholds tried, cheapest selection first: the previous point's k-th distance
        // (a little wider), (r_prev + |q − prev|)·(1 + 1e-3) which by the triangle inequality
        // usually holds more than k points, the block margin.
        let mut tries = [margin2; 3];
        if let Some((pq, pr)) = prev {
            let b = ((pr + (sqdist(&q, &pq) as f64).sqrt()) * 1.001).powi(2) as f32;
            tries[0] = margin2.min((pr * 1.01).powi(2) as f32);
            tries[1] = margin2.min(b);
        }
        let mut t = margin2;
        let mut cnt = 0;
        for (r, &tr) in tries.iter().enumerate() {
            if r > 0 && tr <= tries[r - 1] && cnt <= k {
                continue;
            }
            t = tr;
            cnt = count_below(&d[..n], t);
            if cnt > k {
                break;
            }
        }
        if cnt <= k {
            // Fewer than k + 1 points provably nearer than anything outside the block.
            continue;
        }
        let mut m = compact_below(&d[..n], t, cand);
        m = narrow(&mut cand[..m], t, k + 1);
        let buf = &mut cand[..m];
        keep_smallest(buf, k + 1);
        out[j] = mean_of_head(buf, k);
        prev = Some((q, (buf[k] as f64).sqrt()));
    }
}

/// Shrinks `buf` (all values below `t`, more than `need` of them, one of them 0) to a prefix that
/// still holds its `need` smallest values and at most a few more, by counting below
/// interpolated thresholds (counts over the short candidate list are cheap; a surface-like
/// neighbourhood has a count that grows about linearly with the squared radius). Returns the
/// prefix length.
#[inline]
fn narrow(buf: &mut [f32], t: f32, need: usize) -> usize {
    let (mut lo_t, mut lo_c) = (0f32, 1usize);
    let (mut hi_t, mut hi_c) = (t, buf.len());
    for _ in 0..4 {
        if hi_c <= need + 3 {
            break;
        }
        let f = (need as f32 + 1.5 - lo_c as f32) / (hi_c - lo_c) as f32;
        let tt = lo_t + (hi_t - lo_t) * f.clamp(0.05, 0.95);
        if !(tt > lo_t && tt < hi_t) {
            break;
        }
        let c = count_below(buf, tt);
        if c >= need {
            (hi_t, hi_c) = (tt, c);
        } else {
            (lo_t, lo_c) = (tt, c.max(1));
        }
    }
    if hi_c == buf.len() {
        return hi_c;
    }
    compact_in_place(buf, hi_t)
}

/// Moves the values of `buf` below `t` to its front (order not kept), returns how many.
#[inline]
fn compact_in_place(buf: &mut [f32], t: f32) -> usize {
    let mut m = 0;
    for j in 0..buf.len() {
        let v = buf[j];
        buf.swap(j, m);
        m += (v < t) as usize;
    }
    m
}

/// Moves the `n` smallest values of `buf` (squared distances: ≥ +0, never NaN) to its front
/// and the largest of them to `buf[n - 1]`, like `select_nth_unstable(n - 1)`. A few surplus
/// values are dropped by repeated maximum searches (vectorised), more by a selection.
#[inline]
fn keep_smallest(buf: &mut [f32], n: usize) {
    let mut m = buf.len();
    if m - n > 3 {
        // Their bit patterns order like the values.
        buf.select_nth_unstable_by_key(n - 1, |v| v.to_bits());
        return;
    }
    while m > n {
        let j = argmax_bits(&buf[..m]);
        buf.swap(j, m - 1);
        m -= 1;
    }
    let j = argmax_bits(&buf[..n]);
    buf.swap(j, n - 1);
}

/// The index of the largest value (by bit pattern; values ≥ +0).
#[inline]
fn argmax_bits(v: &[f32]) -> usize {
    let mx = v.iter().map(|x| x.to_bits()).max().unwrap_or(0);
    v.iter().position(|x| x.to_bits() == mx).unwrap_or(0)
}

/// How many values of `d` are below `t`.
#[inline]
fn count_below(d: &[f32], t: f32) -> usize {
    d.iter().map(|&v| (v < t) as u32).sum::<u32>() as usize
}

/// Copies the values of `d` below `t` to the front of `cand` (at least as long), returns how
/// many. Blocks of 8 values with none below `t` (one vectorised test) are skipped: the gathered
/// block is ordered cell by cell, so the far cells' points come in long runs above `t`.
#[inline]
fn compact_below(d: &[f32], t: f32, cand: &mut [f32]) -> usize {
    let cand = &mut cand[..d.len()];
    let mut m = 0;
    let mut chunks = d.chunks_exact(8);
    for c in &mut chunks {
        if !c.iter().fold(false, |a, &v| a | (v < t)) {
            continue;
        }
        for &v in c {
            // m ≤ the index of v < d.len()
            cand[m] = v;
            m += (v < t) as usize;
        }
    }
    for &v in chunks.remainder() {
        cand[m] = v;
        m += (v < t) as usize;
    }
    m
}

/// One cell's queries (sorted (key, index) pairs) and their output slots.
type CellWork<'a> = (&'a [(u64, u32)], &'a mut [f32]);

/// Coarsest grid level tried before the k-d tree (cell = finest cell · 2^level).
const MAX_LEVEL: u32 = 8;
/// Half-width of a block in cells (1: 3×3×3 blocks).
const BLOCK_H: i64 = 1;
/// Cells per parallel task.
const CELLS_PER_TASK: usize = 64;

/// `d_i` for every point (all finite, at least k + 1 of them).
///
/// Points are processed cell by cell on a hierarchy of uniform grids (cell sizes doubling from
/// one sized for about (k + 1)/2 points per occupied cell, point-weighted). Each level keeps
/// its points sorted by cell key with the coordinates copied in that order, so a cell's 3×3×3
/// block is nine contiguous runs (found by searches that resume from the previous cell's) and
/// is gathered once for all its points. Per point: squared distances over the block in one
/// auto-vectorised loop, a vectorised count of those below the threshold (the block margin or
/// the tighter triangle-inequality bound from the previous point), and only if more than k
/// qualify a compaction and `select_nth_unstable`; points whose k-th neighbour may lie outside
/// the block move on to the next level. The few left after `MAX_LEVEL` go to an exact k-d
/// tree (kiddo). No allocation per query.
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
    let mut tmp = Vec::new();
    // Finest cell: aim at ~(k+1)/2 points in the cell of a typical point (point-weighted), a
    // few refinements assuming surface-like clouds.
    let target = ((k + 1) as f64 / 2.0).max(2.0);
    let mut cell = (ext * ext * target / pts.len() as f64).sqrt().max(min_cell);
    // The sizing trials count cells on a subsample of every `step`-th point (cheaper than
    // sorting all points 2–4 times): with Poisson-like thinning the point-weighted mean count
    // of a cell is about `per / step + 1 − 1 / step`.
    let step = (pts.len() / 8192).clamp(1, 8);
    let sub: Vec<[f32; 3]> = pts.iter().step_by(step).copied().collect();
    let sf = step as f64;
    let mut reuse = None;
    for _ in 0..4 {
        let g = Grid::build(&sub, cell.max(min_cell) as f32, lo, bits, &mut tmp, false);
        let per_sub = g
            .starts
            .windows(2)
            .map(|w| ((w[1] - w[0]) as f64).powi(2))
            .sum::<f64>()
            / sub.len() as f64;
        let per = (sf * (per_sub - 1.0 + 1.0 / sf)).max(1.0);
        let ratio = target / per;
        if (0.6..1.6).contains(&ratio) {
            // Without subsampling the trial grid is the grid.
            reuse = (step == 1).then_some(g);
            break;
        }
        cell *= ratio.sqrt();
    }
    let mut grid = match reuse {
        Some(g) => g,
        None => Grid::build(pts, cell.max(min_cell) as f32, lo, bits, &mut tmp, false),
    };
    grid.fill_coords(pts);
    // The points still to answer, as sorted (key in `grid`, index) pairs.
    let mut queries = grid.keys.clone();
    let mut level = 0;
    let mut res = Vec::new();
    let mut pending = Vec::new();
    loop {
        let cs = grid.cell as f64;
        let slack = 1e-4 * cs + 4e-7 * maxabs;
        let last = level >= MAX_LEVEL || cs > 2.0 * ext;
        res.clear();
        res.resize(queries.len(), f32::NAN);
        {
            let mut work = Vec::new();
            let mut rest: &mut [f32] = &mut res;
            let mut a = 0;
            while a < queries.len() {
                let key = queries[a].0;
                let mut b = a + 1;
                while b < queries.len() && queries[b].0 == key {
                    b += 1;
                }
                let (hd, t) = rest.split_at_mut(b - a);
                rest = t;
                work.push((&queries[a..b], hd));
                a = b;
            }
            let g = &grid;
            // Runs of consecutive cells per task: the block-row searches resume between cells.
            let task = |sc: &mut Scratch, chunk: &mut [CellWork]| {
                sc.cur.clear();
                for (m, o) in chunk.iter_mut() {
                    cell_pass(g, pts, k, slack, m, o, sc);
                }
            };
            if parallel {
                work.par_chunks_mut(CELLS_PER_TASK)
                    .for_each_init(Scratch::default, task);
            } else {
                let mut sc = Scratch::default();
                for chunk in work.chunks_mut(CELLS_PER_TASK) {
                    task(&mut sc, chunk);
                }
            }
        }
        let mut w = 0;
        for j in 0..queries.len() {
            let (key, i) = queries[j];
            if res[j].is_nan() {
                queries[w] = (key, i);
                w += 1;
            } else {
                out[i as usize] = res[j];
            }
        }
        queries.truncate(w);

        pending.clear();
        pending.extend(queries.iter().map(|&(_, i)| i));
        level += 1;
        if pending.is_empty() {
            return;
        }
        if last {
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
            for &i in &pending {
                out[i as usize] = one(i, &mut buf);
            }
            return;
        }
        grid = Grid::build(pts, (cs * 2.0) as f32, lo, bits, &mut tmp, true);
        queries.clear();
        queries.extend(
            pending
                .iter()
                .map(|&i| (grid.key_of_point(&pts[i as usize]), i)),
        );
        crate::voxel::sort_keys(&mut queries, &mut tmp);
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    proptest! {
        /// The unordered sum with its rounding check equals PCL's ascending-order sum bit for
        /// bit, also on values crafted to be near-equal (where the order matters most).
        #[test]
        fn mean_of_head_equals_sorted_sum(
            v in prop::collection::vec(0f32..4.0, 2..80),
            near in any::<bool>(),
            k_frac in 0.1f64..1.0,
            zero_at in 0usize..80,
        ) {
            let mut d: Vec<f32> = if near {
                v.iter().map(|x| 1.0 + x * 1e-6).collect()
            } else {
                v.clone()
            };
            // The query's own squared distance, which every head holds.
            let z = zero_at % d.len();
            d[z] = 0.0;
            let k = ((d.len() - 1) as f64 * k_frac).max(1.0) as usize;
            let mut sorted = d.clone();
            sorted.sort_by(f32::total_cmp);
            let want =
                (sorted[1..=k].iter().map(|&x| (x as f64).sqrt()).sum::<f64>() / k as f64) as f32;
            d.select_nth_unstable_by(k, f32::total_cmp);
            prop_assert_eq!(super::mean_of_head(&mut d, k).to_bits(), want.to_bits());
        }
    }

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
