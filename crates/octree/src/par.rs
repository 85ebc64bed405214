//! Parallel tree update of one scan (`--threads N`), byte-identical to the sequential walk.
//!
//! The scan's sorted free/occupied Morton codes are cut into *groups*, one per non-empty
//! subtree at a split depth `D` (the shallowest depth with enough groups for the pool's
//! threads, at most [`MAX_SPLIT`]). Then:
//! 1. **Sequentially**, for each group in Morton order, the path from the root to the
//!    group's depth-`D` node is made to exist exactly as the sequential walk's first
//!    update below it would do it: missing nodes are created (the walk then starts
//!    "fresh", building from the new node unconditionally), a pruned leaf above `D` is
//!    expanded down to `D` only if some key of the group is not stopped by the early exit
//!    at its value (otherwise the whole group is a no-op, as in the sequential walk).
//! 2. **In parallel**, each group runs the ordinary [`SortedWalk`] from its depth-`D`
//!    node over its keys through a [`TaskStore`]: a view of the node pool that touches only
//!    the blocks below that node plus the blocks it was handed for allocation (see
//!    `SAFETY` below). The walk finalises (prunes or maxes) every dirty node at depth
//!    `>= D`, as the sequential walk does when it leaves a subtree.
//! 3. **Sequentially**, the node counts, freed/unused blocks and change-tracking records
//!    of the workers are merged, and the dirty nodes above `D` (those with a worker below
//!    that applied an update) are finalised bottom-up, each once.
//!
//! Why this equals the sequential walk: the sequential walk never looks at a node of one
//! depth-`D` subtree while updating another one, except for the path above `D`; what it
//! does there (creation, expansion, early exit at a pruned leaf) depends only on the
//! state of that path and on the keys of the group (step 1 replays it); finalising a node
//! above `D` later instead of when the walk leaves it changes nothing, because nothing
//! below it changes afterwards. Only block indices (and hence the pool's spare capacity)
//! differ, which no query, iterator or file writer can see.
//!
//! Block allocation: before step 2 a *reserve* is set up, the free list followed by fresh
//! blocks appended to the pool (about twice what the previous parallel scan used, at most
//! one per 5 keys: a scan into empty space needs about one per 8); workers claim it in chunks of [`CHUNK`] blocks through an atomic
//! counter, so every block goes to one worker only. Before each update a worker makes sure
//! it holds `16 − D` blocks (an update allocates at most one per level below `D`); when
//! the reserve is used up it stops, and step 3 finishes its walk sequentially on the tree
//! itself (the walk state is plain data). Fresh blocks nobody claimed are cut off the
//! pool again, claimed but unused ones and freed ones go to the free list, so the pool
//! holds at most a chunk per group more than the sequential update leaves.
use crate::dedup::{PAGE_SHIFT, PAGE_WORDS};
use crate::insert::{NodeStore, SortedWalk};
use crate::key::{OcTreeKey, TREE_DEPTH};
use crate::tree::{Block, Node, OcTree, OccupancyParams, EMPTY_BLOCK, EMPTY_NODE, NONE, ROOT};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Deepest split depth considered.
const MAX_SPLIT: usize = 12;
/// Blocks a worker claims from the reserve at a time.
const CHUNK: usize = 128;
/// Fewer keys than this are updated sequentially (the split would not pay).
pub(crate) const MIN_PARALLEL_KEYS: usize = 1 << 14;

/// The keys of one update in Morton order, consumed one at a time: a group's sorted
/// lists ([`ListCursor`]) or its page bitmaps ([`PageCursor`]). Plain data, so a worker
/// that stops can be resumed on another thread.
pub(crate) trait KeyCursor: Send {
    /// Whether a key is left (may skip empty words, consumes nothing).
    fn more(&mut self) -> bool;
    /// The next key (Morton code, occupied); only after [`KeyCursor::more`] said `true`.
    fn pop(&mut self) -> (u64, bool);
}

/// Sorted, disjoint free and occupied Morton codes, merged in order.
pub(crate) struct ListCursor<'a> {
    f: &'a [u64],
    o: &'a [u64],
    i: usize,
    j: usize,
}

impl KeyCursor for ListCursor<'_> {
    #[inline(always)]
    fn more(&mut self) -> bool {
        self.i < self.f.len() || self.j < self.o.len()
    }
    #[inline(always)]
    fn pop(&mut self) -> (u64, bool) {
        let (i, j) = (self.i, self.j);
        if j >= self.o.len() || (i < self.f.len() && self.f[i] < self.o[j]) {
            self.i += 1;
            (self.f[i], false)
        } else {
            self.j += 1;
            (self.o[j], true)
        }
    }
}

/// A run of words of one page's free and occupied bitmaps (the same word range of both;
/// `None`: that set has no bitmap for the page). Bits are in Morton order: bit `b` of word
/// `w` is the key `base | w << 6 | b`.
pub(crate) struct Seg<'a> {
    pub(crate) base: u64,
    pub(crate) free: Option<&'a mut [u64]>,
    pub(crate) occ: Option<&'a mut [u64]>,
}

impl Seg<'_> {
    fn len(&self) -> usize {
        match (&self.free, &self.occ) {
            (Some(f), _) => f.len(),
            (None, Some(o)) => o.len(),
            (None, None) => 0,
        }
    }
}

/// The union of free and occupied bits of some segments, in Morton order, a key occupied
/// when its bit is in the occupied bitmap (occupied wins, as in `computeUpdate`). Words
/// are zeroed as they are read, so the page sets are left ready for reuse.
pub(crate) struct PageCursor<'a> {
    segs: Vec<Seg<'a>>,
    s: usize,
    w: usize,
    /// Bits of the current word not yet handed out, its occupied bits, its first key.
    x: u64,
    ow: u64,
    wb: u64,
}

impl<'a> PageCursor<'a> {
    pub(crate) fn new(segs: Vec<Seg<'a>>) -> Self {
        PageCursor {
            segs,
            s: 0,
            w: 0,
            x: 0,
            ow: 0,
            wb: 0,
        }
    }
}

impl KeyCursor for PageCursor<'_> {
    #[inline(always)]
    fn more(&mut self) -> bool {
        while self.x == 0 {
            let Some(seg) = self.segs.get_mut(self.s) else {
                return false;
            };
            let w = self.w;
            if w >= seg.len() {
                self.s += 1;
                self.w = 0;
                continue;
            }
            self.w += 1;
            let fw = seg
                .free
                .as_deref_mut()
                .map_or(0, |b| std::mem::take(&mut b[w]));
            let ow = seg
                .occ
                .as_deref_mut()
                .map_or(0, |b| std::mem::take(&mut b[w]));
            self.x = fw | ow;
            self.ow = ow;
            self.wb = seg.base | (w as u64) << 6;
        }
        true
    }
    #[inline(always)]
    fn pop(&mut self) -> (u64, bool) {
        let b = self.x.trailing_zeros();
        self.x &= self.x.wrapping_sub(1);
        (self.wb | u64::from(b), self.ow >> b & 1 == 1)
    }
}

/// One group: the keys of one depth-`D` subtree.
pub(crate) struct Group<C> {
    /// Morton prefix of the subtree (`m >> 3·(16 − D)`).
    pub(crate) prefix: u64,
    /// Whether it holds free (miss) keys, occupied (hit) keys.
    pub(crate) has_free: bool,
    pub(crate) has_occ: bool,
    /// Number of keys (for the order of the work items).
    pub(crate) weight: usize,
    pub(crate) keys: C,
}

/// Cuts `f` and `o` (sorted) into the non-empty subtrees at the shallowest depth that
/// gives at least `target` groups (or [`MAX_SPLIT`]).
fn split_groups<'a>(
    f: &'a [u64],
    o: &'a [u64],
    target: usize,
) -> (usize, Vec<Group<ListCursor<'a>>>) {
    let mut groups = vec![(0u64, 0..f.len(), 0..o.len())];
    let mut depth = 0;
    while depth < MAX_SPLIT && groups.len() < target {
        depth += 1;
        let shift = 3 * (TREE_DEPTH as usize - depth);
        let mut next = Vec::with_capacity(groups.len() * 8);
        for (prefix, gf, go) in &groups {
            let (mut fl, mut ol) = (gf.start, go.start);
            for c in 0..8u64 {
                let p = prefix * 8 + c;
                let fh = fl + f[fl..gf.end].partition_point(|&m| m >> shift <= p);
                let oh = ol + o[ol..go.end].partition_point(|&m| m >> shift <= p);
                if fh > fl || oh > ol {
                    next.push((p, fl..fh, ol..oh));
                }
                fl = fh;
                ol = oh;
            }
        }
        groups = next;
    }
    let groups = groups
        .into_iter()
        .map(|(prefix, gf, go)| Group {
            prefix,
            has_free: !gf.is_empty(),
            has_occ: !go.is_empty(),
            weight: gf.len() + go.len(),
            keys: ListCursor {
                f: &f[gf],
                o: &o[go],
                i: 0,
                j: 0,
            },
        })
        .collect();
    (depth, groups)
}

/// One page of a scan's merged page sets (see `dedup::merge_pages`), with what the split
/// needs to know about it.
pub(crate) struct PageInfo<'a> {
    /// Page Morton code (`m >> PAGE_SHIFT` of its keys: the page is one depth-10 subtree).
    pub(crate) page: u64,
    pub(crate) free: Option<&'a mut [u64]>,
    pub(crate) occ: Option<&'a mut [u64]>,
    /// Bit `b`: words `64b ..< 64b + 64` (one depth-12 subtree) hold a free key that is
    /// not occupied / an occupied key.
    pub(crate) free_mask: u64,
    pub(crate) occ_mask: u64,
    /// Keys (free or occupied) in the page, and occupied ones.
    pub(crate) keys: usize,
    pub(crate) occ_keys: usize,
}

/// Depth of a page (the depth of the subtree its 64³ voxels form).
const PAGE_DEPTH: usize = TREE_DEPTH as usize - PAGE_SHIFT as usize / 3;

/// Cuts a scan's pages (sorted by page code) into the non-empty subtrees at the shallowest
/// depth (at most [`MAX_SPLIT`]) that gives at least `target` groups: whole pages for a
/// depth up to that of a page, else runs of 512 (depth 11) or 64 (depth 12) words of a page.
pub(crate) fn page_groups<'a>(
    pages: Vec<PageInfo<'a>>,
    target: usize,
) -> (usize, Vec<Group<PageCursor<'a>>>) {
    // bits of a page's masks per subtree at depth `d >= PAGE_DEPTH`, and subtrees per page
    let sub = |d: usize| {
        (
            64u32 >> (3 * (d - PAGE_DEPTH)),
            1usize << (3 * (d - PAGE_DEPTH)),
        )
    };
    let part = |mask: u64, bits: u32, k: usize| -> u64 {
        if bits == 64 {
            mask
        } else {
            mask >> (k as u32 * bits) & ((1u64 << bits) - 1)
        }
    };
    let count = |d: usize| -> usize {
        if d < PAGE_DEPTH {
            let shift = 3 * (PAGE_DEPTH - d);
            let mut n = 0;
            let mut last = None;
            for p in &pages {
                if last != Some(p.page >> shift) {
                    n += 1;
                    last = Some(p.page >> shift);
                }
            }
            n
        } else {
            let (bits, per) = sub(d);
            pages
                .iter()
                .map(|p| {
                    let u = p.free_mask | p.occ_mask;
                    (0..per).filter(|&k| part(u, bits, k) != 0).count()
                })
                .sum()
        }
    };
    let mut depth = 0;
    while depth < MAX_SPLIT && count(depth) < target {
        depth += 1;
    }
    let mut groups: Vec<Group<PageCursor<'a>>> = Vec::new();
    if depth <= PAGE_DEPTH {
        let shift = 3 * (PAGE_DEPTH - depth);
        type Open<'a> = (u64, bool, bool, usize, Vec<Seg<'a>>);
        let close = |(prefix, has_free, has_occ, weight, segs): Open<'a>| Group {
            prefix,
            has_free,
            has_occ,
            weight,
            keys: PageCursor::new(segs),
        };
        let mut cur: Option<Open<'a>> = None;
        for p in pages {
            let prefix = p.page >> shift;
            if cur.as_ref().is_some_and(|c| c.0 != prefix) {
                if let Some(c) = cur.take() {
                    groups.push(close(c));
                }
            }
            let c = cur.get_or_insert_with(|| (prefix, false, false, 0, Vec::new()));
            c.1 |= p.free_mask != 0;
            c.2 |= p.occ_mask != 0;
            c.3 += p.keys;
            c.4.push(Seg {
                base: p.page << PAGE_SHIFT,
                free: p.free,
                occ: p.occ,
            });
        }
        if let Some(c) = cur {
            groups.push(close(c));
        }
    } else {
        let (bits, per) = sub(depth);
        let words = PAGE_WORDS / per;
        for p in pages {
            let mut fs = p.free.map(|s| s.chunks_mut(words));
            let mut os = p.occ.map(|s| s.chunks_mut(words));
            let u = p.free_mask | p.occ_mask;
            for k in 0..per {
                let f = fs.as_mut().and_then(Iterator::next);
                let o = os.as_mut().and_then(Iterator::next);
                let um = part(u, bits, k);
                if um == 0 {
                    // no key in these words: they are zero already
                    continue;
                }
                groups.push(Group {
                    prefix: (p.page << (3 * (depth - PAGE_DEPTH))) | k as u64,
                    has_free: part(p.free_mask, bits, k) != 0,
                    has_occ: part(p.occ_mask, bits, k) != 0,
                    // a share of the page's keys by non-empty 64-word runs
                    weight: p.keys * um.count_ones() as usize / u.count_ones().max(1) as usize,
                    keys: PageCursor::new(vec![Seg {
                        base: (p.page << PAGE_SHIFT) | ((k * words) as u64) << 6,
                        free: f,
                        occ: o,
                    }]),
                });
            }
        }
    }
    (depth, groups)
}

/// How a group's worker starts.
#[derive(Clone, Copy)]
enum Start {
    /// Every key of the group stops at a pruned leaf above the split depth: nothing to do.
    Skip,
    /// The depth-`D` node, and whether it was just created.
    At(u32, bool),
}

/// The raw node pool shared by the workers.
struct Pool {
    blocks: *mut Block,
    masks: *mut u8,
    len: usize,
}

// SAFETY: a `Pool` lives only during step 2 of `apply_groups`, which holds the `OcTree`
// mutably and does not touch its `blocks`/`masks` vectors meanwhile, so the buffers
// neither move nor get resized. `len` covers the reserve's fresh blocks, which lie in the
// blocks vector's spare capacity, uninitialised: a worker writes such a block whole
// (`alloc_block`) before anything reads it. Each worker reads and writes only (a) the one
// `Node` element of its depth-`D` node (a distinct element of a block shared with its
// siblings: accessed through element pointers, never through a reference to the whole
// block), (b) the blocks reachable from that node (each block has exactly one parent
// node, so these sets are disjoint between workers) and their mask bytes, and (c) the
// blocks it claimed from the reserve (each claimed by one worker through the atomic
// counter, and unreachable before it links them). No two threads access the same memory
// location, so there is no data race.
unsafe impl Send for Pool {}
// SAFETY: see `Send` above.
unsafe impl Sync for Pool {}

/// A change-tracking record to apply after the parallel step: insert (`Some`) or remove.
type ChangeOp = (OcTreeKey, Option<bool>);

/// One worker's view of the pool (see [`Pool`]).
struct TaskStore<'a> {
    pool: &'a Pool,
    reserve: &'a Reserve<'a>,
    /// Blocks this worker may allocate (claimed chunks and blocks it freed).
    avail: Vec<u32>,
    size_delta: isize,
    params: OccupancyParams,
    changed: Option<&'a HashMap<OcTreeKey, bool>>,
    ops: Vec<ChangeOp>,
}

impl TaskStore<'_> {
    #[inline(always)]
    fn node_ptr(&self, id: u32) -> *mut Node {
        let b = (id >> 3) as usize;
        assert!(b < self.pool.len, "node {id} outside the pool");
        // SAFETY: `b < len`, so the block lies in the vector's buffer (its length or its
        // reserved capacity, see `Pool`); `Block` is
        // `repr(C)` with `nodes: [Node; 8]` as its only field, so its address is that of
        // node 0 and `+ (id & 7)` stays inside the block.
        unsafe {
            self.pool
                .blocks
                .add(b)
                .cast::<Node>()
                .add((id & 7) as usize)
        }
    }
    #[inline(always)]
    fn get(&self, id: u32) -> Node {
        // SAFETY: in bounds (`node_ptr`), aligned, initialised (a fresh block is written
        // whole before it is linked or read); only this worker accesses this node during
        // step 2 (see `Pool`).
        unsafe { self.node_ptr(id).read() }
    }
    #[inline(always)]
    fn set(&mut self, id: u32, n: Node) {
        // SAFETY: as in `get`.
        unsafe { self.node_ptr(id).write(n) }
    }
    #[inline(always)]
    fn mask_ptr(&self, b: u32) -> *mut u8 {
        assert!((b as usize) < self.pool.len, "block {b} outside the pool");
        // SAFETY: `b < len` and the masks vector has the same length as the blocks.
        unsafe { self.pool.masks.add(b as usize) }
    }
    #[inline(always)]
    fn mask(&self, b: u32) -> u8 {
        // SAFETY: in bounds (`mask_ptr`); block `b` belongs to this worker (see `Pool`).
        unsafe { self.mask_ptr(b).read() }
    }
    #[inline(always)]
    fn set_mask(&mut self, b: u32, m: u8) {
        // SAFETY: as in `mask`.
        unsafe { self.mask_ptr(b).write(m) }
    }
    /// Makes sure `need` blocks are at hand, claiming chunks of the reserve; `false` when
    /// the reserve is used up.
    #[inline]
    fn refill(&mut self, need: usize) -> bool {
        while self.avail.len() < need {
            let a = self.reserve.next.fetch_add(CHUNK, Ordering::Relaxed);
            if a >= self.reserve.total {
                return false;
            }
            let b = (a + CHUNK).min(self.reserve.total);
            // pushed backwards, so that blocks are used in ascending order
            self.avail
                .extend((a..b).rev().map(|k| self.reserve.block(k)));
        }
        true
    }

    #[inline(always)]
    fn alloc_block(&mut self, b: Block, mask: u8) -> u32 {
        // `refill` ran before every update, and an update allocates at most one block per
        // level below the split depth: an internal invariant, not an input-driven failure
        let Some(i) = self.avail.pop() else {
            panic!("parallel octree update: a worker ran out of blocks it had claimed")
        };
        let p = self.node_ptr(i * 8).cast::<Block>();
        // SAFETY: `node_ptr` checked that block `i` lies in the buffer, and node 0 of a
        // block is the block's address (`repr(C)`); block `i` belongs to this worker
        // (claimed from the reserve or freed by it, see `Pool`), so it is written whole
        // here before anything reads it
        unsafe { p.write(b) };
        self.set_mask(i, mask);
        i
    }
}

impl NodeStore for TaskStore<'_> {
    #[inline(always)]
    fn child(&self, id: u32, pos: usize) -> Option<u32> {
        let c = self.get(id).children;
        if c != NONE && self.mask(c) >> pos & 1 == 1 {
            Some(c * 8 + pos as u32)
        } else {
            None
        }
    }
    #[inline(always)]
    fn has_children(&self, id: u32) -> bool {
        self.get(id).children != NONE
    }
    #[inline(always)]
    fn value(&self, id: u32) -> f32 {
        self.get(id).value
    }
    #[inline(always)]
    fn create_child(&mut self, id: u32, pos: usize) -> u32 {
        let mut n = self.get(id);
        if n.children == NONE {
            n.children = self.alloc_block(EMPTY_BLOCK, 0);
            self.set(id, n);
        }
        let c = n.children;
        self.set(c * 8 + pos as u32, EMPTY_NODE);
        let m = self.mask(c);
        self.set_mask(c, m | 1 << pos);
        self.size_delta += 1;
        c * 8 + pos as u32
    }
    #[inline(always)]
    fn expand_node(&mut self, id: u32) {
        let mut n = self.get(id);
        let c = self.alloc_block(
            Block {
                nodes: [Node {
                    value: n.value,
                    children: NONE,
                }; 8],
            },
            0xff,
        );
        n.children = c;
        self.set(id, n);
        self.size_delta += 8;
    }
    #[inline(always)]
    fn prune_node(&mut self, id: u32) -> bool {
        let n = self.get(id);
        let c = n.children;
        if c == NONE || self.mask(c) != 0xff {
            return false;
        }
        let v0 = self.get(c * 8).value;
        for s in 0..8 {
            let k = self.get(c * 8 + s);
            if k.children != NONE || k.value != v0 {
                return false;
            }
        }
        self.set_mask(c, 0);
        self.avail.push(c);
        self.set(
            id,
            Node {
                value: v0,
                children: NONE,
            },
        );
        self.size_delta -= 8;
        true
    }
    #[inline(always)]
    fn update_from_children(&mut self, id: u32) {
        let mut n = self.get(id);
        let c = n.children;
        if c == NONE {
            return;
        }
        let mask = self.mask(c);
        let mut m = f32::MIN;
        for s in 0..8u32 {
            if mask >> s & 1 == 1 {
                let v = self.get(c * 8 + s).value;
                if v > m {
                    m = v;
                }
            }
        }
        n.value = m;
        self.set(id, n);
    }
    #[inline(always)]
    fn update_leaf_value(&mut self, id: u32, m: u64, update: f32, just_created: bool) {
        let p = self.params;
        let mut n = self.get(id);
        let before = n.value >= p.occ_thres;
        let mut v = n.value + update;
        if v < p.clamp_min {
            v = p.clamp_min;
        } else if v > p.clamp_max {
            v = p.clamp_max;
        }
        n.value = v;
        self.set(id, n);
        if let Some(map) = self.changed {
            // `OcTree::record_change` against the state before the scan: every key is
            // updated at most once per scan, so no earlier record of this scan exists
            let after = v >= p.occ_thres;
            let key = OcTreeKey::from_morton(m);
            if just_created {
                self.ops.push((key, Some(true)));
            } else if before != after {
                match map.get(&key) {
                    None => self.ops.push((key, Some(false))),
                    Some(false) => self.ops.push((key, None)),
                    Some(true) => {}
                }
            }
        }
    }
    #[inline(always)]
    fn clamps(&self) -> (f32, f32) {
        (self.params.clamp_min, self.params.clamp_max)
    }
    #[inline(always)]
    fn ensure_root_for_walk(&mut self) -> bool {
        // a worker's walk starts at its subtree's node, never at an empty path
        false
    }
}

/// What a worker hands back.
struct TaskResult<C> {
    touched: bool,
    avail: Vec<u32>,
    size_delta: isize,
    ops: Vec<ChangeOp>,
    /// Where it stopped when the reserve ran out (finished sequentially).
    rest: Option<Resume<C>>,
}

/// Blocks for the workers: `free` (taken from the free list), then fresh blocks from
/// `first_fresh` on; `total` in all, claimed in chunks through `next`.
struct Reserve<'a> {
    free: &'a [u32],
    first_fresh: usize,
    total: usize,
    next: AtomicUsize,
}

impl Reserve<'_> {
    /// The `k`-th block of the reserve.
    #[inline]
    fn block(&self, k: usize) -> u32 {
        match self.free.get(k) {
            Some(&b) => b,
            None => (self.first_fresh + k - self.free.len()) as u32,
        }
    }
}

/// A group's walk and how far it got.
struct Resume<C> {
    walk: SortedWalk,
    /// The group's keys not applied yet.
    keys: C,
    /// The group's depth-`D` node was just created and no key has been applied yet.
    fresh: bool,
}

impl<C: KeyCursor> Resume<C> {
    /// Applies the group's keys from where it stopped, in Morton order, while `ready`
    /// says the store can take another update; finishes the walk and returns `true` when
    /// all keys are done, else returns `false` (state kept for another call).
    fn run<T: NodeStore>(
        &mut self,
        st: &mut T,
        (miss, hit): (f32, f32),
        lazy: bool,
        mut ready: impl FnMut(&mut T) -> bool,
    ) -> bool {
        while self.keys.more() {
            if !ready(st) {
                return false;
            }
            let (m, occ) = self.keys.pop();
            let upd = if occ { hit } else { miss };
            if self.fresh {
                self.fresh = false;
                self.walk.update_fresh(st, m, upd);
            } else {
                self.walk.update(st, m, upd, lazy);
            }
        }
        self.walk.finish(st, lazy);
        true
    }
}

impl OcTree {
    /// Applies a scan's sorted, disjoint free (miss) and occupied (hit) keys with the
    /// subtrees below the split depth updated in parallel on the current rayon pool; the
    /// resulting tree is the one [`OcTree::apply_scan_keys`] builds.
    pub(crate) fn apply_parallel(&mut self, f: &[u64], o: &[u64], lazy: bool) {
        let target = 16 * rayon::current_num_threads().max(1);
        self.apply_parallel_target(f, o, lazy, target, None);
    }

    /// [`OcTree::apply_parallel`] with at least `target` groups where the keys allow, and
    /// (`Some`) a fixed number of blocks for the workers instead of the guess.
    pub(crate) fn apply_parallel_target(
        &mut self,
        f: &[u64],
        o: &[u64],
        lazy: bool,
        target: usize,
        reserve_blocks: Option<usize>,
    ) {
        if f.is_empty() && o.is_empty() {
            // nothing to update (the split below would still create the root)
            return;
        }
        let (depth, groups) = split_groups(f, o, target);
        self.apply_groups(depth, groups, f.len() + o.len(), lazy, reserve_blocks);
    }

    /// The parallel update of `groups`, the non-empty depth-`depth` subtrees of a scan
    /// in Morton order with `keys` keys in all (steps 1–3 of the module documentation).
    pub(crate) fn apply_groups<C: KeyCursor>(
        &mut self,
        depth: usize,
        groups: Vec<Group<C>>,
        keys: usize,
        lazy: bool,
        reserve_blocks: Option<usize>,
    ) {
        if groups.is_empty() {
            return;
        }
        let (miss, hit) = (self.params.miss, self.params.hit);
        let (cmin, cmax) = (self.params.clamp_min, self.params.clamp_max);
        let blocked = |upd: f32, v: f32| (upd >= 0.0 && v >= cmax) || (upd <= 0.0 && v <= cmin);

        // step 1: the paths above the split depth, in Morton order
        let mut starts = Vec::with_capacity(groups.len());
        let mut ancestors: Vec<[u32; MAX_SPLIT]> = Vec::with_capacity(groups.len());
        for g in &groups {
            let shift = 3 * (TREE_DEPTH as usize - depth);
            let key = OcTreeKey::from_morton(g.prefix << shift);
            let mut anc = [ROOT; MAX_SPLIT];
            let created = self.ensure_root();
            let mut cur = ROOT;
            let mut d = 0;
            if !created {
                while d < depth {
                    match self.child(cur, key.child_index(d as u8)) {
                        Some(c) => {
                            cur = c;
                            d += 1;
                            if d < depth {
                                anc[d] = c;
                            }
                        }
                        None => break,
                    }
                }
            }
            let start = if d == depth && !created {
                Start::At(cur, false)
            } else if created || self.has_children(cur) {
                // a missing node (or the root just created): the sequential walk creates
                // the path and never checks for an early exit
                for level in d..depth {
                    cur = self.create_child(cur, key.child_index(level as u8));
                    if level + 1 < depth {
                        anc[level + 1] = cur;
                    }
                }
                Start::At(cur, true)
            } else {
                let v = self.node(cur).value;
                let all_blocked =
                    (!g.has_free || blocked(miss, v)) && (!g.has_occ || blocked(hit, v));
                if all_blocked {
                    Start::Skip
                } else {
                    for level in d..depth {
                        self.expand_node(cur);
                        cur = self.child(cur, key.child_index(level as u8)).unwrap_or(cur);
                        if level + 1 < depth {
                            anc[level + 1] = cur;
                        }
                    }
                    Start::At(cur, false)
                }
            };
            starts.push(start);
            ancestors.push(anc);
        }

        // the blocks the workers may allocate: the free list first, then fresh blocks
        // appended to the pool, claimed in chunks in this order; fresh blocks nobody claimed
        // are cut off again afterwards. The amount is a guess (a worker that runs out stops
        // and is finished sequentially below): twice what the last parallel scan claimed,
        // at most one block per 5 keys (a scan into empty space needs about one per 8).
        let guess = match self.par_block_hint {
            0 => keys / 5,
            h => (2 * h).min(keys / 5),
        };
        let want = reserve_blocks.unwrap_or(guess + groups.len() * CHUNK);
        let free_part = std::mem::take(&mut self.free_blocks);
        let fresh = want.saturating_sub(free_part.len());
        let first_fresh = self.blocks.len();
        // the fresh blocks stay in the vector's spare capacity, uninitialised: a worker
        // writes a block whole when it takes it (`TaskStore::alloc_block`), and those
        // claimed but not used are initialised before the length is set (step 3); zero-
        // filling them here (`resize`) wrote and faulted in one block per 5 keys
        // sequentially (10 MB at 0.1 m, 50 MB at 0.05 m), most of it cut off again
        self.blocks.reserve(fresh);
        self.masks.resize(first_fresh + fresh, 0);
        let reserve = Reserve {
            free: &free_part,
            first_fresh,
            total: free_part.len() + fresh,
            next: AtomicUsize::new(0),
        };

        let shift = 3 * (TREE_DEPTH as usize - depth);
        let prefixes: Vec<u64> = groups.iter().map(|g| g.prefix).collect();
        let mut jobs = Vec::with_capacity(groups.len());
        for (gi, (g, s)) in groups.into_iter().zip(&starts).enumerate() {
            match *s {
                Start::At(node, fresh) => jobs.push((gi, g.weight, g.keys, node, fresh)),
                Start::Skip => {
                    // consumed all the same (a page cursor zeroes its bitmaps)
                    let mut k = g.keys;
                    while k.more() {
                        k.pop();
                    }
                }
            }
        }

        // step 2: the subtrees in parallel
        let pool = Pool {
            blocks: self.blocks.as_mut_ptr(),
            masks: self.masks.as_mut_ptr(),
            len: (first_fresh + fresh)
                .min(self.blocks.capacity())
                .min(self.masks.len()),
        };
        let changed = self.change_detection.then_some(&self.changed);
        let params = self.params;
        let need = TREE_DEPTH as usize - depth;
        // largest groups first, one group per work item: the thread that ends first takes
        // the remaining small ones (longest-processing-time-first)
        jobs.sort_by_key(|j| std::cmp::Reverse(j.1));
        let mut results: Vec<(usize, TaskResult<C>)> = jobs
            .into_par_iter()
            .with_max_len(1)
            .map(|(gi, _, keys, node, fresh)| {
                let mut st = TaskStore {
                    pool: &pool,
                    reserve: &reserve,
                    avail: Vec::new(),
                    size_delta: 0,
                    params,
                    changed,
                    ops: Vec::new(),
                };
                let mut rest = Resume {
                    walk: SortedWalk::at_subtree(node, depth, prefixes[gi] << shift),
                    keys,
                    fresh,
                };
                // an update allocates at most one block per level below the split
                let done = rest.run(&mut st, (miss, hit), lazy, |st| st.refill(need));
                let r = TaskResult {
                    touched: rest.walk.touched,
                    avail: st.avail,
                    size_delta: st.size_delta,
                    ops: st.ops,
                    rest: (!done).then_some(rest),
                };
                (gi, r)
            })
            .collect();
        results.sort_unstable_by_key(|r| r.0);

        // step 3: give back unclaimed blocks, merge, finish stopped workers, then finalise
        // the dirty nodes above the split depth
        let claimed = reserve.next.load(Ordering::Relaxed).min(reserve.total);
        let free_len = free_part.len();
        self.free_blocks
            .extend_from_slice(&free_part[claimed.min(free_len)..]);
        let kept = first_fresh + claimed.saturating_sub(free_len);
        // every claimed fresh block (ids `first_fresh ..< kept`) was either written whole
        // when a worker took it or is still in that worker's `avail`: initialise those
        for (_, r) in &results {
            for &b in &r.avail {
                let b = b as usize;
                if b >= first_fresh && b < kept {
                    // SAFETY: `b < kept <= first_fresh + fresh <= capacity`, so the
                    // pointer is inside the vector's buffer, which has not moved since
                    // `reserve` (no push in between); writing a whole `Block` needs no
                    // initialised memory
                    unsafe { self.blocks.as_mut_ptr().add(b).write(EMPTY_BLOCK) };
                }
            }
        }
        // SAFETY: `kept <= capacity`, and every element below it is initialised: those
        // below `first_fresh` were, the claimed fresh ones were just argued above
        unsafe { self.blocks.set_len(kept) };
        self.masks.truncate(kept);
        self.par_block_hint = claimed.max(1);
        let mut touched = vec![false; prefixes.len()];
        let mut stopped = Vec::new();
        for (gi, r) in results {
            touched[gi] = r.touched;
            self.size = self.size.wrapping_add_signed(r.size_delta);
            self.free_blocks.extend(r.avail);
            for (k, op) in r.ops {
                match op {
                    Some(c) => {
                        self.changed.insert(k, c);
                    }
                    None => {
                        self.changed.remove(&k);
                    }
                }
            }
            if let Some(rest) = r.rest {
                stopped.push((gi, rest));
            }
        }
        for (gi, mut rest) in stopped {
            rest.run(self, (miss, hit), lazy, |_| true);
            touched[gi] = rest.walk.touched;
        }
        if lazy {
            return;
        }
        for d in (0..depth).rev() {
            let shift = 3 * (depth - d);
            let mut i = 0;
            while i < prefixes.len() {
                let p = prefixes[i] >> shift;
                let mut node = None;
                while i < prefixes.len() && prefixes[i] >> shift == p {
                    if touched[i] {
                        node = Some(ancestors[i][d]);
                    }
                    i += 1;
                }
                if let Some(id) = node {
                    if !self.prune_node(id) {
                        self.update_from_children(id);
                    }
                }
            }
        }
    }
}
