//! Scan insertion: OctoMap's `insertPointCloud` / `computeUpdate`, made fast.
//!
//! The free and occupied voxel sets of a scan are collected as packed Morton codes
//! (`u64`), sorted and deduplicated instead of hashed, and then applied to the tree in
//! Morton order: consecutive keys share most of their root-to-leaf path, so the descent
//! restarts from the deepest common ancestor, and each inner node is pruned or given the
//! max of its children once, when the walk leaves its subtree. The result is the same tree
//! OctoMap builds by updating key after key (see `ARCHITECTURE.md` for the argument), which
//! the golden tests check byte for byte.
use crate::dedup::{self, PageSet, Window};
use crate::key::{KeyMap, OcTreeKey, TREE_DEPTH};
use crate::par::{self, KeyCursor};
use crate::ray::{norm, normalized, sub, walk_rays, KeySink, RayLane};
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
    /// Worker threads for ray casting and the tree update (1 = none; any other value, e.g.
    /// 0, uses the current rayon pool). The tree is the same for every value.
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
    /// Points whose ray could not be computed (origin or end outside the cube, or the ends
    /// in different voxels less than ≈ 1e-19 m apart, see [`crate::compute_ray_keys`]).
    pub rays_out_of_bounds: usize,
}

/// Free and occupied keys of one scan, as sorted, deduplicated Morton codes.
#[derive(Clone, Debug, Default)]
pub struct ScanKeys {
    /// Free voxels (occupied ones removed), sorted.
    pub free: Vec<u64>,
    /// Occupied voxels, sorted.
    pub occupied: Vec<u64>,
    /// Rays that failed because an end was outside the cube (or their float length was
    /// zero, see [`crate::compute_ray_keys`]).
    pub rays_out_of_bounds: usize,
}

/// A set of voxel keys stored as 8×8×8 bricks of bits (one 64-byte bitmap per brick, bits
/// in Morton order), found through an open-addressing table keyed by the brick's Morton
/// code. Consecutive DDA steps stay in one brick, so most insertions are a single bit-or;
/// duplicates vanish for free and the keys come out sorted by Morton code.
pub(crate) struct BrickSet {
    table_keys: Vec<u64>,
    table_vals: Vec<u32>,
    mask: usize,
    bricks: Vec<(u64, [u64; 8])>,
    last_brick: [u16; 3],
    last_idx: usize,
}

const EMPTY_SLOT: u64 = u64::MAX;
/// Morton spread of a 3-bit coordinate (bits at positions 0, 3, 6).
const LUT3: [u16; 8] = [0, 1, 8, 9, 64, 65, 72, 73];

impl KeySink for BrickSet {
    #[inline(always)]
    fn insert(&mut self, k: OcTreeKey) {
        BrickSet::insert(self, k);
    }
}

impl KeySink for PageSet {
    #[inline(always)]
    fn insert(&mut self, k: OcTreeKey) {
        PageSet::insert(self, k);
    }

    #[inline(always)]
    fn insert_morton(&mut self, lane: usize, m: u64) {
        PageSet::insert_morton(self, lane, m);
    }

    #[inline(always)]
    fn lane_page(&self, lane: usize) -> (u64, u64) {
        PageSet::lane_page(self, lane)
    }

    #[inline(always)]
    fn or_word(&mut self, word: usize, bit: u64) {
        PageSet::or_word(self, word, bit);
    }
}

impl BrickSet {
    pub(crate) fn new() -> Self {
        let cap = 1 << 12;
        BrickSet {
            table_keys: vec![EMPTY_SLOT; cap],
            table_vals: vec![0; cap],
            mask: cap - 1,
            bricks: Vec::new(),
            last_brick: [u16::MAX; 3],
            last_idx: usize::MAX,
        }
    }

    fn grow(&mut self) {
        let cap = self.table_keys.len() * 2;
        self.table_keys = vec![EMPTY_SLOT; cap];
        self.table_vals = vec![0; cap];
        self.mask = cap - 1;
        for (i, (m, _)) in self.bricks.iter().enumerate() {
            let mut h = hash(*m) & self.mask;
            while self.table_keys[h] != EMPTY_SLOT {
                h = (h + 1) & self.mask;
            }
            self.table_keys[h] = *m;
            self.table_vals[h] = i as u32;
        }
    }

    #[inline]
    fn brick_index(&mut self, b: [u16; 3]) -> usize {
        if b == self.last_brick {
            return self.last_idx;
        }
        let m = OcTreeKey(b).morton();
        let mut h = hash(m) & self.mask;
        loop {
            let k = self.table_keys[h];
            if k == m {
                let i = self.table_vals[h] as usize;
                self.last_brick = b;
                self.last_idx = i;
                return i;
            }
            if k == EMPTY_SLOT {
                break;
            }
            h = (h + 1) & self.mask;
        }
        let i = self.bricks.len();
        self.bricks.push((m, [0; 8]));
        self.table_keys[h] = m;
        self.table_vals[h] = i as u32;
        if self.bricks.len() * 2 > self.table_keys.len() {
            self.grow();
        }
        self.last_brick = b;
        self.last_idx = i;
        i
    }

    #[inline]
    fn insert(&mut self, k: OcTreeKey) {
        let i = self.brick_index([k.0[0] >> 3, k.0[1] >> 3, k.0[2] >> 3]);
        let bit = (LUT3[(k.0[0] & 7) as usize]
            | (LUT3[(k.0[1] & 7) as usize] << 1)
            | (LUT3[(k.0[2] & 7) as usize] << 2)) as usize;
        self.bricks[i].1[bit >> 6] |= 1u64 << (bit & 63);
    }

    /// The bricks sorted by Morton code.
    pub(crate) fn into_sorted(mut self) -> Vec<(u64, [u64; 8])> {
        self.bricks.sort_unstable_by_key(|b| b.0);
        self.bricks
    }
}

#[inline]
fn hash(m: u64) -> usize {
    (m.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40) as usize
}

/// Merges sorted brick lists (OR of equal bricks).
fn merge_bricks(mut parts: Vec<Vec<(u64, [u64; 8])>>) -> Vec<(u64, [u64; 8])> {
    if parts.len() == 1 {
        return parts.pop().unwrap_or_default();
    }
    let mut all: Vec<(u64, [u64; 8])> = parts.into_iter().flatten().collect();
    all.sort_unstable_by_key(|b| b.0);
    let mut out: Vec<(u64, [u64; 8])> = Vec::with_capacity(all.len());
    for (m, bits) in all {
        match out.last_mut() {
            Some(last) if last.0 == m => {
                for (a, b) in last.1.iter_mut().zip(bits) {
                    *a |= b;
                }
            }
            _ => out.push((m, bits)),
        }
    }
    out
}

/// Expands sorted bricks into sorted Morton codes of their set bits, minus the bits of
/// `minus` (also sorted bricks).
fn bricks_to_keys(bricks: &[(u64, [u64; 8])], minus: &[(u64, [u64; 8])]) -> Vec<u64> {
    let n: usize = bricks
        .iter()
        .map(|b| b.1.iter().map(|w| w.count_ones() as usize).sum::<usize>())
        .sum();
    let mut out = Vec::with_capacity(n);
    let mut j = 0;
    for (m, bits) in bricks {
        while j < minus.len() && minus[j].0 < *m {
            j += 1;
        }
        let sub = if j < minus.len() && minus[j].0 == *m {
            Some(&minus[j].1)
        } else {
            None
        };
        let base = m << 9;
        for (w, &word) in bits.iter().enumerate() {
            let mut word = word;
            if let Some(s) = sub {
                word &= !s[w];
            }
            while word != 0 {
                let b = u64::from(word.trailing_zeros());
                out.push(base | ((w as u64) << 6) | b);
                word &= word - 1;
            }
        }
    }
    out
}

/// Largest page table taken from the max-range box without looking at the points (1 Mi
/// cells = 4 MiB, cleared per scan: 60 m at 0.05 m is 75³ ≈ 422 k cells).
const RANGE_WINDOW_CELLS: usize = 1 << 20;

/// The page window holding every key a scan's rays can touch: the key box of the origin
/// and the ray ends (range-truncated where needed; the DDA never leaves the box of its two
/// end voxels, and the padding covers rounding). `None` when the origin is outside the cube
/// or the window is too big.
fn scan_window(
    km: &KeyMap,
    points: &[[f32; 3]],
    origin: [f32; 3],
    max_range: f64,
) -> Option<Window> {
    let ko = km.point_to_key(origin)?;
    if max_range >= 0.0 {
        // every key lies within max_range of the origin (plus float rounding of the
        // truncated ends, covered by the padding): take that box and skip a pass over the
        // points when its table is small enough; keys outside a window are exact anyway
        // (overflow list), so this only decides speed
        let r = (max_range * km.resolution_factor).ceil();
        if r < 16384.0 {
            let r = r as u16;
            let lo = ko.0.map(|k| k.saturating_sub(r));
            let hi = ko.0.map(|k| k.saturating_add(r));
            if let Some(w) = Window::covering(lo, hi, 2) {
                if w.cells() <= RANGE_WINDOW_CELLS {
                    return Some(w);
                }
            }
        }
    }
    let (mut lo, mut hi) = (ko.0, ko.0);
    let mut grow = |k: OcTreeKey| {
        for i in 0..3 {
            lo[i] = lo[i].min(k.0[i]);
            hi[i] = hi[i].max(k.0[i]);
        }
    };
    for &p in points {
        let end = if max_range < 0.0 || norm(sub(p, origin)) <= max_range {
            p
        } else {
            truncated_end(p, origin, max_range)
        };
        if let Some(k) = km.point_to_key(end) {
            grow(k);
        }
    }
    Window::covering(lo, hi, 2)
}

/// `origin + (p - origin).normalized() * (float) max_range` in OctoMap's float operations.
#[inline]
fn truncated_end(p: [f32; 3], origin: [f32; 3], max_range: f64) -> [f32; 3] {
    let d = normalized(sub(p, origin));
    let r = max_range as f32;
    [
        origin[0] + d[0] * r,
        origin[1] + d[1] * r,
        origin[2] + d[2] * r,
    ]
}

/// When [`OcTree::insert_point_cloud_with`] with several threads goes parallel.
#[derive(Clone, Copy)]
struct ParTuning {
    /// Fewer points are inserted sequentially.
    min_points: usize,
    /// Smallest chunk of points one worker casts.
    min_chunk: usize,
    /// Fewer keys are updated sequentially (from the merged pages).
    min_keys: usize,
    /// Subtrees to split the update into (`None`: 16 per thread).
    target: Option<usize>,
    /// Blocks for the workers (`None`: the guess of `par.rs`).
    reserve: Option<usize>,
}

impl ParTuning {
    const DEFAULT: ParTuning = ParTuning {
        min_points: 4097,
        min_chunk: 2048,
        min_keys: crate::par::MIN_PARALLEL_KEYS,
        target: None,
        reserve: None,
    };
}

/// Rays started per batch by [`collect_chunk`].
const BATCH: usize = 16;

/// What every ray of a scan shares: the origin, its key and, per axis, `border - origin`
/// for a backward and a forward step (OctoMap computes `keyToCoord(key_origin[i]) +
/// (float)(step·res·0.5)` per ray; it depends only on the origin and the step's sign).
struct OriginConsts {
    origin: [f32; 3],
    key: OcTreeKey,
    /// `[axis][0]` for step −1, `[axis][1]` for step +1.
    num: [[f64; 2]; 3],
    res: f64,
    /// Morton code of `key`.
    morton: u64,
}

impl OriginConsts {
    fn new(km: &KeyMap, origin: [f32; 3], key: OcTreeKey) -> Self {
        let res = km.resolution;
        let num = [0, 1, 2].map(|i| {
            [-1.0f64, 1.0].map(|step| {
                let mut border = km.key_to_coord(key.0[i]);
                border += (step * res * 0.5) as f32 as f64;
                border - f64::from(origin[i])
            })
        });
        OriginConsts {
            origin,
            key,
            num,
            res,
            morton: key.morton(),
        }
    }
}

/// Rays started but not yet walked, in struct-of-arrays form for the vectorised start.
struct StartBatch {
    /// `end - origin` per axis (f32).
    diff: [[f32; BATCH]; 3],
    /// `(float) norm(end - origin)`.
    len: [f32; BATCH],
    key_end: [OcTreeKey; BATCH],
    /// Per axis: `tMax`, `tDelta` and the step of each ray (from [`StartBatch::start`]).
    t: [[f64; BATCH]; 3],
    d: [[f64; BATCH]; 3],
    s: [[i32; BATCH]; 3],
    /// Rays `next ..< filled` are ready.
    filled: usize,
    next: usize,
}

impl StartBatch {
    fn new() -> Self {
        StartBatch {
            diff: [[0.0; BATCH]; 3],
            len: [1.0; BATCH],
            key_end: [OcTreeKey::default(); BATCH],
            t: [[0.0; BATCH]; 3],
            d: [[0.0; BATCH]; 3],
            s: [[0; BATCH]; 3],
            filled: 0,
            next: 0,
        }
    }

    /// `RayLane::start_known`'s direction, `tMax` and `tDelta` of the `n` rays queued in
    /// `diff`/`len`/`key_end`, for all lanes at once (the loops run over whole arrays so
    /// that they compile to SIMD divisions; each lane's operations are the scalar ones:
    /// `direction /= length` in f32, then per axis `tMax = (border − origin) / d` and
    /// `tDelta = res / |d|` in f64, or both `f64::MAX` for `d == 0`).
    #[inline(always)]
    fn start(&mut self, c: &OriginConsts, n: usize) {
        self.start_lanes(c);
        self.filled = n;
        self.next = 0;
    }

    #[inline(always)]
    fn start_lanes(&mut self, c: &OriginConsts) {
        for a in 0..3 {
            let (neg, pos) = (c.num[a][0], c.num[a][1]);
            for j in 0..BATCH {
                let dir = f64::from(self.diff[a][j] / self.len[j]);
                let (fwd, back) = (dir > 0.0, dir < 0.0);
                // step != 0 exactly when the direction is > 0 or < 0
                let moving = fwd | back;
                let num = if fwd { pos } else { neg };
                let tm = num / dir;
                let td = c.res / dir.abs();
                self.t[a][j] = if moving { tm } else { f64::MAX };
                self.d[a][j] = if moving { td } else { f64::MAX };
                self.s[a][j] = i32::from(fwd) - i32::from(back);
            }
        }
    }

    /// The next started ray, if any.
    #[inline(always)]
    fn pop(&mut self, c: &OriginConsts) -> Option<RayLane> {
        if self.next == self.filled {
            return None;
        }
        let j = self.next;
        self.next += 1;
        let e = self.key_end[j];
        Some(RayLane {
            t: [self.t[0][j], self.t[1][j], self.t[2][j]],
            d: [self.d[0][j], self.d[1][j], self.d[2][j]],
            k: c.key.0.map(i32::from),
            s: [self.s[0][j], self.s[1][j], self.s[2][j]],
            e: e.0.map(i32::from),
            len: f64::from(self.len[j]),
            mk: c.morton,
            me: e.morton(),
        })
    }
}

/// Collects free/occupied keys of a chunk of points.
fn collect_chunk<S: KeySink>(
    km: &KeyMap,
    points: &[[f32; 3]],
    origin: [f32; 3],
    max_range: f64,
    free: &mut S,
    occ: &mut S,
) -> usize {
    let Some(key_origin) = km.point_to_key(origin) else {
        // no ray can be computed; ends inside the cube are still occupied (OctoMap)
        for &p in points {
            if max_range < 0.0 || norm(sub(p, origin)) <= max_range {
                if let Some(k) = km.point_to_key(p) {
                    occ.insert(k);
                }
            }
        }
        return points.len();
    };
    let c = OriginConsts::new(km, origin, key_origin);
    let mut oob = 0usize;
    let mut rest = points;
    let mut batch = StartBatch::new();
    // hands out the next ray that has voxels after its origin voxel; starts rays BATCH
    // points at a time, marking occupied ends, counting failed rays and emitting the
    // origin voxel on the way
    let next = |free: &mut S| -> Option<RayLane> {
        loop {
            if let Some(r) = batch.pop(&c) {
                return Some(r);
            }
            if rest.is_empty() {
                return None;
            }
            let (chunk, tail) = rest.split_at(rest.len().min(BATCH));
            rest = tail;
            let mut norms = [0f64; BATCH];
            for (n, &p) in norms.iter_mut().zip(chunk) {
                *n = norm(sub(p, c.origin));
            }
            let mut m = 0;
            for (&p, &n) in chunk.iter().zip(&norms) {
                let (end, key_end, n) = if max_range < 0.0 || n <= max_range {
                    let k = km.point_to_key(p);
                    if let Some(k) = k {
                        occ.insert(k);
                    }
                    (p, k, n)
                } else {
                    let e = truncated_end(p, c.origin, max_range);
                    (e, km.point_to_key(e), norm(sub(e, c.origin)))
                };
                let Some(ke) = key_end else {
                    oob += 1;
                    continue;
                };
                if ke == c.key {
                    continue;
                }
                let length = n as f32;
                if length.is_nan() || length <= 0.0 {
                    oob += 1;
                    continue;
                }
                for (axis, v) in batch.diff.iter_mut().zip(sub(end, c.origin)) {
                    axis[m] = v;
                }
                batch.len[m] = length;
                batch.key_end[m] = ke;
                m += 1;
            }
            if m > 0 {
                free.insert(c.key);
                batch.start(&c, m);
            }
        }
    };
    walk_rays(free, next);
    oob
}

/// [`OcTree::compute_update`] with paged bitmaps over the scan's window.
fn collect_paged(
    km: &KeyMap,
    points: &[[f32; 3]],
    origin: [f32; 3],
    max_range: f64,
    parallel: bool,
    win: Window,
) -> ScanKeys {
    let (mut f, mut o, oob) = if parallel {
        let chunk = points
            .len()
            .div_ceil(rayon::current_num_threads().max(1) * 4)
            .max(2048);
        let parts: Vec<(PageSet, PageSet, usize)> = points
            .par_chunks(chunk)
            .fold(
                || (dedup::take(win), dedup::take(win), 0usize),
                |(mut f, mut o, n), c| {
                    let m = collect_chunk(km, c, origin, max_range, &mut f, &mut o);
                    (f, o, n + m)
                },
            )
            .collect();
        let mut it = parts.into_iter();
        let (mut f, mut o, mut oob) = it
            .next()
            .unwrap_or_else(|| (dedup::take(win), dedup::take(win), 0));
        for (mut f2, mut o2, n) in it {
            f.absorb(&mut f2);
            o.absorb(&mut o2);
            oob += n;
            dedup::give_back(f2);
            dedup::give_back(o2);
        }
        (f, o, oob)
    } else {
        let mut f = dedup::take(win);
        let mut o = dedup::take(win);
        let oob = collect_chunk(km, points, origin, max_range, &mut f, &mut o);
        (f, o, oob)
    };
    o.sort_overflow();
    let free = f.drain_sorted(Some(&o));
    let occupied = o.drain_sorted(None);
    dedup::give_back(f);
    dedup::give_back(o);
    ScanKeys {
        free,
        occupied,
        rays_out_of_bounds: oob,
    }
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
        let km = self.key_map();
        if let Some(win) = scan_window(km, points, origin, max_range) {
            return collect_paged(km, points, origin, max_range, parallel, win);
        }
        let (free_b, occ_b, oob) = if parallel {
            let chunk = points
                .len()
                .div_ceil(rayon::current_num_threads().max(1) * 4)
                .max(2048);
            let parts: Vec<_> = points
                .par_chunks(chunk)
                .map(|c| {
                    let mut f = BrickSet::new();
                    let mut o = BrickSet::new();
                    let oob = collect_chunk(km, c, origin, max_range, &mut f, &mut o);
                    (f.into_sorted(), o.into_sorted(), oob)
                })
                .collect();
            let oob = parts.iter().map(|p| p.2).sum();
            let (fs, os): (Vec<_>, Vec<_>) = parts.into_iter().map(|p| (p.0, p.1)).unzip();
            (merge_bricks(fs), merge_bricks(os), oob)
        } else {
            let mut f = BrickSet::new();
            let mut o = BrickSet::new();
            let oob = collect_chunk(km, points, origin, max_range, &mut f, &mut o);
            (f.into_sorted(), o.into_sorted(), oob)
        };
        let occ = bricks_to_keys(&occ_b, &[]);
        let free = bricks_to_keys(&free_b, &occ_b);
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
        if opts.threads == 1 {
            if let Some(st) = self.insert_fused(points, origin, opts) {
                return st;
            }
        } else if let Some(st) = self.insert_parallel(points, origin, opts, ParTuning::DEFAULT) {
            return st;
        }
        let keys = self.compute_update(
            points,
            origin,
            opts.max_range,
            opts.discretize,
            opts.threads,
        );
        self.apply_scan_keys_with(&keys, opts.lazy, opts.threads);
        ScanUpdateStats {
            free: keys.free.len(),
            occupied: keys.occupied.len(),
            rays_out_of_bounds: keys.rays_out_of_bounds,
        }
    }

    /// The sequential insertion of [`OcTree::insert_point_cloud_with`] with a page-set
    /// window, without materialising the sorted key lists of [`OcTree::compute_update`]:
    /// the update walk reads the keys straight out of the two page sets (the same keys in
    /// the same order as `apply_scan_keys` over `compute_update`'s lists). `None` (nothing
    /// done) when the scan needs the hashed fallback.
    fn insert_fused(
        &mut self,
        points: &[[f32; 3]],
        origin: [f32; 3],
        opts: InsertOptions,
    ) -> Option<ScanUpdateStats> {
        let (points, win) = self.scan_input(points, origin, opts)?;
        Some(self.fused_sequential(&points, origin, opts, win))
    }

    /// The points a scan inserts (discretized when asked) and their page window; `None` when
    /// the scan needs the hashed fallback.
    fn scan_input<'p>(
        &self,
        points: &'p [[f32; 3]],
        origin: [f32; 3],
        opts: InsertOptions,
    ) -> Option<(std::borrow::Cow<'p, [[f32; 3]]>, Window)> {
        let points = if opts.discretize {
            std::borrow::Cow::Owned(self.discretize_points(points))
        } else {
            std::borrow::Cow::Borrowed(points)
        };
        let win = scan_window(self.key_map(), &points, origin, opts.max_range)?;
        Some((points, win))
    }

    /// [`OcTree::insert_fused`] of (discretized) `points` in the page window `win`.
    fn fused_sequential(
        &mut self,
        points: &[[f32; 3]],
        origin: [f32; 3],
        opts: InsertOptions,
        win: Window,
    ) -> ScanUpdateStats {
        let km = *self.key_map();
        let mut f = dedup::take(win);
        let mut o = dedup::take(win);
        let oob = collect_chunk(&km, points, origin, opts.max_range, &mut f, &mut o);
        let lazy = opts.lazy;
        let (free, occupied) = if f.has_overflow() || o.has_overflow() {
            // keys outside the window (not expected): the exact list path
            o.sort_overflow();
            let keys = ScanKeys {
                free: f.drain_sorted(Some(&o)),
                occupied: o.drain_sorted(None),
                rays_out_of_bounds: oob,
            };
            self.apply_scan_keys_with(&keys, lazy, 1);
            (keys.free.len(), keys.occupied.len())
        } else {
            let (free, occupied) = f.count_minus(&o);
            // the block reserve of `apply_scan_keys_with`
            let extra = (free + occupied) / 8;
            self.blocks.reserve(extra);
            self.masks.reserve(extra);
            let (miss, hit) = (self.params.miss, self.params.hit);
            let mut walk = SortedWalk::new();
            f.drain_merged(&mut o, |m, occ| {
                walk.update(self, m, if occ { hit } else { miss }, lazy);
            });
            walk.finish(self, lazy);
            (free, occupied)
        };
        dedup::give_back(f);
        dedup::give_back(o);
        ScanUpdateStats {
            free,
            occupied,
            rays_out_of_bounds: oob,
        }
    }

    /// The insertion of [`OcTree::insert_point_cloud_with`] with several threads and a
    /// page-set window: the rays are cast in parallel into per-worker page sets, whose
    /// pages are OR-ed together in parallel (`dedup::merge_pages`), and the tree is
    /// updated straight from the merged pages, split into subtrees updated in parallel
    /// (`par.rs`; whole pages or runs of a page's words), without sorted key lists. The
    /// keys and their order are those of `apply_scan_keys_with` over `compute_update`'s
    /// lists. `None` (nothing done) when the scan needs the hashed fallback.
    fn insert_parallel(
        &mut self,
        points: &[[f32; 3]],
        origin: [f32; 3],
        opts: InsertOptions,
        tune: ParTuning,
    ) -> Option<ScanUpdateStats> {
        let (points, win) = self.scan_input(points, origin, opts)?;
        let points: &[[f32; 3]] = &points;
        let km = *self.key_map();
        if points.len() < tune.min_points {
            return Some(self.fused_sequential(points, origin, opts, win));
        }
        // one pair of page sets per thread (fewer sets to merge and to fault in than one
        // per rayon job), chunks of the cloud handed out through a counter so that a thread
        // that starts late or runs slowly simply takes fewer
        let chunk = points
            .len()
            .div_ceil(rayon::current_num_threads().max(1) * 8)
            .max(tune.min_chunk);
        let next = std::sync::atomic::AtomicUsize::new(0);
        let parts: Vec<(PageSet, PageSet, usize)> = rayon::broadcast(|_| {
            let (mut f, mut o, mut n) = (dedup::take(win), dedup::take(win), 0usize);
            loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(c) = points.chunks(chunk).nth(i) else {
                    break;
                };
                n += collect_chunk(&km, c, origin, opts.max_range, &mut f, &mut o);
            }
            (f, o, n)
        });
        let oob = parts.iter().map(|p| p.2).sum();
        let (mut fs, mut os): (Vec<PageSet>, Vec<PageSet>) =
            parts.into_iter().map(|p| (p.0, p.1)).unzip();
        let lazy = opts.lazy;
        let (free, occupied) = if fs.iter().chain(&os).any(PageSet::has_overflow) {
            // keys outside the window (not expected): the exact list path
            let ((f, f_rest), (o, o_rest)) = (fs.split_first_mut()?, os.split_first_mut()?);
            for (f2, o2) in f_rest.iter_mut().zip(o_rest) {
                f.absorb(f2);
                o.absorb(o2);
            }
            o.sort_overflow();
            let keys = ScanKeys {
                free: f.drain_sorted(Some(o)),
                occupied: o.drain_sorted(None),
                rays_out_of_bounds: oob,
            };
            self.apply_scan_keys_with(&keys, lazy, opts.threads);
            (keys.free.len(), keys.occupied.len())
        } else {
            let pages = dedup::merge_pages(&mut fs, &mut os);
            let keys: usize = pages.iter().map(|p| p.keys).sum();
            let occupied: usize = pages.iter().map(|p| p.occ_keys).sum();
            // (`min_keys == 0`: forced, for tests, even on one thread)
            if (rayon::current_num_threads() > 1 || tune.min_keys == 0) && keys >= tune.min_keys {
                let target = tune
                    .target
                    .unwrap_or(16 * rayon::current_num_threads().max(1));
                let (depth, groups) = par::page_groups(pages, target);
                self.apply_groups(depth, groups, keys, lazy, tune.reserve);
            } else {
                // the block reserve of `apply_scan_keys_with`
                self.blocks.reserve(keys / 8);
                self.masks.reserve(keys / 8);
                let segs = pages
                    .into_iter()
                    .map(|p| par::Seg {
                        base: p.page << dedup::PAGE_SHIFT,
                        free: p.free,
                        occ: p.occ,
                    })
                    .collect();
                let mut cur = par::PageCursor::new(segs);
                let (miss, hit) = (self.params.miss, self.params.hit);
                let mut walk = SortedWalk::new();
                while cur.more() {
                    let (m, occ) = cur.pop();
                    walk.update(self, m, if occ { hit } else { miss }, lazy);
                }
                walk.finish(self, lazy);
            }
            (keys - occupied, occupied)
        };
        for s in fs.into_iter().chain(os) {
            dedup::give_back(s);
        }
        Some(ScanUpdateStats {
            free,
            occupied,
            rays_out_of_bounds: oob,
        })
    }

    /// [`OcTree::insert_point_cloud_with`] through the parallel insertion from page sets
    /// whatever the size of the cloud or of the scan: rays cast in chunks of at least
    /// `min_chunk` points, the update split into at least `target_groups` subtrees where
    /// the keys allow (`None`: 16 per thread), `reserve_blocks` blocks for the workers
    /// (`None`: the usual guess), after which they stop and are finished sequentially; for
    /// tests of every split and of the fallback.
    #[doc(hidden)]
    pub fn insert_point_cloud_parallel(
        &mut self,
        points: &[[f32; 3]],
        origin: [f32; 3],
        opts: InsertOptions,
        min_chunk: usize,
        target_groups: Option<usize>,
        reserve_blocks: Option<usize>,
    ) -> ScanUpdateStats {
        let tune = ParTuning {
            min_points: 0,
            min_chunk: min_chunk.max(1),
            min_keys: 0,
            target: target_groups,
            reserve: reserve_blocks,
        };
        match self.insert_parallel(points, origin, opts, tune) {
            Some(st) => st,
            None => self.insert_point_cloud_with(points, origin, opts),
        }
    }

    /// Applies a scan's free (miss) and occupied (hit) keys, both sorted Morton codes and
    /// disjoint, in one Morton-ordered pass.
    pub fn apply_scan_keys(&mut self, keys: &ScanKeys, lazy: bool) {
        self.apply_scan_keys_with(keys, lazy, 1);
    }

    /// [`OcTree::apply_scan_keys`] with `threads` workers (1 = sequential; otherwise the
    /// current rayon pool updates disjoint subtrees in parallel, see `par.rs`). The tree
    /// is the same for every thread count; only the node pool's block layout differs.
    pub fn apply_scan_keys_with(&mut self, keys: &ScanKeys, lazy: bool, threads: usize) {
        let (miss, hit) = (self.params.miss, self.params.hit);
        let (f, o) = (&keys.free, &keys.occupied);
        if threads != 1
            && rayon::current_num_threads() > 1
            && f.len() + o.len() >= crate::par::MIN_PARALLEL_KEYS
        {
            self.apply_parallel(f, o, lazy);
            return;
        }
        // room for the blocks a scan typically adds (≈ one per 8–10 new leaves in a fresh
        // region), so the pool does not grow by repeated doubling and copying
        let extra = (f.len() + o.len()) / 8;
        self.blocks.reserve(extra);
        self.masks.reserve(extra);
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

    /// The parallel update of [`OcTree::apply_scan_keys_with`] forced on (whatever the
    /// number of keys or threads), splitting into at least `target_groups` subtrees where
    /// the keys allow, with `reserve_blocks` blocks for the workers (`None`: the usual
    /// guess) after which they stop and are finished sequentially: for tests of every
    /// split depth and of the fallback.
    #[doc(hidden)]
    pub fn apply_scan_keys_parallel(
        &mut self,
        keys: &ScanKeys,
        lazy: bool,
        target_groups: usize,
        reserve_blocks: Option<usize>,
    ) {
        self.apply_parallel_target(
            &keys.free,
            &keys.occupied,
            lazy,
            target_groups,
            reserve_blocks,
        );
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

/// The node operations the sorted walk needs: the tree itself (sequential update) or one
/// worker's view of a subtree (parallel update, `par.rs`). Each mirrors the `OcTree`
/// method of the same name.
pub(crate) trait NodeStore {
    fn child(&self, id: u32, pos: usize) -> Option<u32>;
    fn has_children(&self, id: u32) -> bool;
    fn value(&self, id: u32) -> f32;
    fn create_child(&mut self, id: u32, pos: usize) -> u32;
    fn expand_node(&mut self, id: u32);
    fn prune_node(&mut self, id: u32) -> bool;
    fn update_from_children(&mut self, id: u32);
    /// Updates leaf `id`, whose key has Morton code `m`.
    fn update_leaf_value(&mut self, id: u32, m: u64, update: f32, just_created: bool);
    fn clamps(&self) -> (f32, f32);
    /// Creates the root if missing; whether it did (only the whole-tree walk asks).
    fn ensure_root_for_walk(&mut self) -> bool;
}

impl NodeStore for OcTree {
    #[inline(always)]
    fn child(&self, id: u32, pos: usize) -> Option<u32> {
        OcTree::child(self, id, pos)
    }
    #[inline(always)]
    fn has_children(&self, id: u32) -> bool {
        OcTree::has_children(self, id)
    }
    #[inline(always)]
    fn value(&self, id: u32) -> f32 {
        self.node(id).value
    }
    #[inline(always)]
    fn create_child(&mut self, id: u32, pos: usize) -> u32 {
        OcTree::create_child(self, id, pos)
    }
    #[inline(always)]
    fn expand_node(&mut self, id: u32) {
        OcTree::expand_node(self, id);
    }
    #[inline(always)]
    fn prune_node(&mut self, id: u32) -> bool {
        OcTree::prune_node(self, id)
    }
    #[inline(always)]
    fn update_from_children(&mut self, id: u32) {
        OcTree::update_from_children(self, id);
    }
    #[inline(always)]
    fn update_leaf_value(&mut self, id: u32, m: u64, update: f32, just_created: bool) {
        OcTree::update_leaf_value_with(
            self,
            id,
            || OcTreeKey::from_morton(m),
            update,
            just_created,
        );
    }
    #[inline(always)]
    fn clamps(&self) -> (f32, f32) {
        (self.params.clamp_min, self.params.clamp_max)
    }
    #[inline(always)]
    fn ensure_root_for_walk(&mut self) -> bool {
        self.ensure_root()
    }
}

/// [`OcTreeKey::child_index`] of the key with Morton code `m` below a node at tree level
/// `level` (0 = root): key bit `15 - level` of x, y and z, which are Morton bits
/// `3·(15 - level)` to `3·(15 - level) + 2`.
#[inline(always)]
fn child_index(m: u64, level: usize) -> usize {
    (m >> (3 * (15 - level)) & 7) as usize
}

/// A root-to-leaf path cache for updates in Morton order.
pub(crate) struct SortedWalk {
    /// Node ids at depths 0..=16 on the current path; `len` of them are valid.
    path: [u32; TREE_DEPTH as usize + 1],
    /// Whether an update went through the node at that depth (needs finalising).
    dirty: [bool; TREE_DEPTH as usize + 1],
    len: usize,
    prev: u64,
    /// Depth of the first path entry (0 for the whole tree, the split depth for a worker).
    base: usize,
    /// Whether any update was applied (some path was built and marked dirty).
    pub(crate) touched: bool,
}

impl SortedWalk {
    pub(crate) fn new() -> Self {
        SortedWalk {
            path: [ROOT; TREE_DEPTH as usize + 1],
            dirty: [false; TREE_DEPTH as usize + 1],
            len: 0,
            prev: 0,
            base: 0,
            touched: false,
        }
    }

    /// A walk over one subtree whose root `node` (at depth `base`, on the path of the
    /// Morton code `first`) exists.
    pub(crate) fn at_subtree(node: u32, base: usize, first: u64) -> Self {
        let mut w = SortedWalk::new();
        w.path[base] = node;
        w.len = base + 1;
        w.prev = first;
        w.base = base;
        w
    }

    /// The first update of a walk from [`SortedWalk::at_subtree`] whose root was just
    /// created: an update always happens below a new node, so the path is built from it
    /// without looking (what [`SortedWalk::update`] does for a missing root).
    pub(crate) fn update_fresh<T: NodeStore>(&mut self, tree: &mut T, m: u64, upd: f32) {
        self.prev = m;
        self.build_path(tree, m, self.len - 1, true, upd);
    }

    /// Finalises (prune or max-of-children) the path nodes at depths `>= keep`.
    #[inline(always)]
    fn unwind<T: NodeStore>(&mut self, tree: &mut T, keep: usize, lazy: bool) {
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

    #[inline(always)]
    pub(crate) fn update<T: NodeStore>(&mut self, tree: &mut T, m: u64, upd: f32, lazy: bool) {
        let key = m;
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
        let (cmin, cmax) = tree.clamps();
        if self.len == 0 {
            // start at the root; the early-exit check needs the root to exist first
            if tree.ensure_root_for_walk() {
                // an update always happens for a missing node: build the whole path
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
            match tree.child(cur, child_index(key, d)) {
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
        let v = tree.value(cur);
        if (upd >= 0.0 && v >= cmax) || (upd <= 0.0 && v <= cmin) {
            return;
        }
        self.build_path(tree, key, d, false, upd);
    }

    /// From path depth `d` (whose node exists), creates/expands down to depth 16 and
    /// updates the leaf; marks the path dirty.
    #[inline(always)]
    fn build_path<T: NodeStore>(
        &mut self,
        tree: &mut T,
        key: u64,
        d: usize,
        created: bool,
        upd: f32,
    ) {
        let mut just_created = created;
        let mut cur = self.path[d];
        for level in d..TREE_DEPTH as usize {
            let pos = child_index(key, level);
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
        // the whole path is dirty (one array store; an inclusive-range loop compiled to a
        // byte loop here)
        self.dirty = [true; TREE_DEPTH as usize + 1];
        self.touched = true;
    }

    pub(crate) fn finish<T: NodeStore>(&mut self, tree: &mut T, lazy: bool) {
        self.unwind(tree, self.base, lazy);
    }
}
