//! Per-scan voxel sets for ray casting: a paged bitmap over a bounded key window.
//!
//! A scan's rays stay inside the key box spanned by the sensor origin and the (range-
//! truncated) endpoints, so the set of voxels they cross can be a bitmap over that box
//! instead of a hash set. The box is cut into *pages* of 64³ voxels (32 KiB of bits, one bit
//! per voxel in Morton order, so a page is one contiguous range of Morton codes); a dense
//! table over the box maps a page to its bitmap, allocated on first touch. Marking a voxel
//! is then a table load and a bit-or, with no hashing and no data-dependent branch, and the
//! set comes out sorted by Morton code by sorting only the touched pages. Keys outside the
//! window (not expected, the window is padded) go to an overflow list, so the set is exact
//! whatever the input. Bitmaps are zeroed while being read out, so a set can be reused for
//! the next scan without clearing; [`take`]/[`give_back`] keep a small pool of them.
use crate::key::OcTreeKey;
use crate::ray::LANES;
use std::sync::Mutex;

/// Page edge in voxels (log2).
const PAGE_BITS: u32 = 6;
/// Bits of a voxel's Morton code inside its page: the page of Morton code `m` is
/// `m >> PAGE_SHIFT`.
pub(crate) const PAGE_SHIFT: u32 = 3 * PAGE_BITS;
/// Words (u64) of one page bitmap: 64³ bits.
pub(crate) const PAGE_WORDS: usize = 1 << (PAGE_SHIFT - 6);
const NO_PAGE: u32 = u32::MAX;
/// Largest window table (pages) worth allocating; larger windows use the hashed brick set.
pub(crate) const MAX_TABLE: u64 = 1 << 22;
/// Page bitmaps kept by a pooled set between scans (beyond this they are freed).
const KEEP_WORDS: usize = 64 << 20 >> 3;
/// Most page bitmaps allocated at once for a window (see `PageSet::grow_bits`).
const EAGER_WORDS: usize = KEEP_WORDS;

/// Morton spread of a `PAGE_BITS`-bit coordinate (bits at 0, 3, 6, …).
const LUT_PAGE: [u32; 1 << PAGE_BITS] = {
    let mut t = [0u32; 1 << PAGE_BITS];
    let mut v = 0;
    while v < 1 << PAGE_BITS {
        let mut r = 0u32;
        let mut b = 0;
        while b < PAGE_BITS {
            r |= (((v >> b) & 1) as u32) << (3 * b);
            b += 1;
        }
        t[v] = r;
        v += 1;
    }
    t
};

/// The page window of a scan: page coordinates `base ..< base + dims` per axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Window {
    base: [u32; 3],
    dims: [u32; 3],
}

impl Window {
    /// The window covering voxel keys `lo ..= hi` (inclusive) padded by `pad` voxels,
    /// or `None` if its page table would exceed [`MAX_TABLE`].
    pub(crate) fn covering(lo: [u16; 3], hi: [u16; 3], pad: u16) -> Option<Window> {
        let mut base = [0u32; 3];
        let mut dims = [0u32; 3];
        for i in 0..3 {
            let a = u32::from(lo[i].saturating_sub(pad)) >> PAGE_BITS;
            let b = u32::from(hi[i].saturating_add(pad)) >> PAGE_BITS;
            base[i] = a;
            dims[i] = b - a + 1;
        }
        let n = u64::from(dims[0]) * u64::from(dims[1]) * u64::from(dims[2]);
        (n <= MAX_TABLE).then_some(Window { base, dims })
    }

    pub(crate) fn cells(&self) -> usize {
        (self.dims[0] * self.dims[1] * self.dims[2]) as usize
    }
}

/// A set of voxel keys inside a [`Window`] (plus an exact overflow list).
#[derive(Debug)]
pub(crate) struct PageSet {
    win: Window,
    table: Vec<u32>,
    bits: Vec<u64>,
    /// Touched pages: (Morton code of the page coordinates, table cell).
    used: Vec<(u64, u32)>,
    overflow: Vec<u64>,
    /// Page coordinates (packed) of the last inserted key and the first word of its bitmap:
    /// consecutive ray voxels mostly share a page, so the table is consulted only when the
    /// page changes. `NO_LAST` when nothing is cached.
    last_page: u64,
    last_base: usize,
    /// The same per ray lane of [`PageSet::insert_morton`], keyed by the page's Morton
    /// code (`m >> PAGE_SHIFT`).
    lane_page: [u64; LANES],
    lane_base: [usize; LANES],
    /// Recently entered pages (page Morton code, slot), direct-mapped by the code's low
    /// bits: a lane entering a page another lane (or an earlier ray) was just in skips the
    /// key decoding and table look-up. Cleared with the lane caches.
    recent: [(u64, u32); RECENT],
}

/// Entries of [`PageSet::recent`].
const RECENT: usize = 64;

const NO_LAST: u64 = u64::MAX;

static POOL: Mutex<Vec<PageSet>> = Mutex::new(Vec::new());

/// A cleared set for `win`, from the pool when one is there.
pub(crate) fn take(win: Window) -> PageSet {
    let s = POOL.lock().ok().and_then(|mut p| p.pop());
    let mut s = s.unwrap_or(PageSet {
        win,
        table: Vec::new(),
        bits: Vec::new(),
        used: Vec::new(),
        overflow: Vec::new(),
        last_page: NO_LAST,
        last_base: 0,
        lane_page: [NO_LAST; LANES],
        lane_base: [0; LANES],
        recent: [(NO_LAST, 0); RECENT],
    });
    s.reset(win);
    s
}

/// Returns a set (already emptied by [`PageSet::drain_sorted`]) to the pool.
pub(crate) fn give_back(mut s: PageSet) {
    if !s.used.is_empty() {
        // not drained: its bitmaps are dirty, do not reuse them
        return;
    }
    if s.bits.len() > KEEP_WORDS {
        s.bits = Vec::new();
    }
    if let Ok(mut p) = POOL.lock() {
        if p.len() < 4 {
            p.push(s);
        }
    }
}

impl PageSet {
    fn reset(&mut self, win: Window) {
        self.win = win;
        self.table.clear();
        self.table.resize(win.cells(), NO_PAGE);
        self.used.clear();
        self.overflow.clear();
        self.last_page = NO_LAST;
        self.lane_page = [NO_LAST; LANES];
        self.recent = [(NO_LAST, 0); RECENT];
    }

    /// The table cell of a key's page, or `None` outside the window.
    #[inline(always)]
    fn cell(&self, k: OcTreeKey) -> Option<usize> {
        let w = &self.win;
        let px = (u32::from(k.0[0]) >> PAGE_BITS).wrapping_sub(w.base[0]);
        let py = (u32::from(k.0[1]) >> PAGE_BITS).wrapping_sub(w.base[1]);
        let pz = (u32::from(k.0[2]) >> PAGE_BITS).wrapping_sub(w.base[2]);
        if px >= w.dims[0] || py >= w.dims[1] || pz >= w.dims[2] {
            return None;
        }
        Some((px + w.dims[0] * (py + w.dims[1] * pz)) as usize)
    }

    #[inline(always)]
    fn local_bit(k: OcTreeKey) -> usize {
        let m = (1u16 << PAGE_BITS) - 1;
        (LUT_PAGE[(k.0[0] & m) as usize]
            | (LUT_PAGE[(k.0[1] & m) as usize] << 1)
            | (LUT_PAGE[(k.0[2] & m) as usize] << 2)) as usize
    }

    #[cold]
    fn alloc(&mut self, cell: usize, k: OcTreeKey) -> u32 {
        let slot = self.used.len() as u32;
        self.grow_bits(slot as usize + 1);
        let page = OcTreeKey([
            k.0[0] >> PAGE_BITS,
            k.0[1] >> PAGE_BITS,
            k.0[2] >> PAGE_BITS,
        ]);
        self.used.push((page.morton(), cell as u32));
        self.table[cell] = slot;
        slot
    }

    /// Makes room for `pages` page bitmaps. The bitmaps are a fresh zeroed allocation
    /// (for a large one the allocator maps zero pages that the OS fills on first touch),
    /// sized for the whole window up to [`EAGER_WORDS`] at once, and only the pages in use
    /// are copied over: growing by `resize` would write zeros over the whole new length,
    /// faulting in memory no ray may ever touch.
    #[cold]
    fn grow_bits(&mut self, pages: usize) {
        let need = pages * PAGE_WORDS;
        if self.bits.len() >= need {
            return;
        }
        let eager = (self.win.cells() * PAGE_WORDS).min(EAGER_WORDS);
        let len = need.max(self.bits.len() * 2).max(eager);
        let mut bits = vec![0u64; len];
        let used = self.used.len() * PAGE_WORDS;
        bits[..used].copy_from_slice(&self.bits[..used]);
        self.bits = bits;
    }

    #[cold]
    fn insert_overflow(&mut self, k: OcTreeKey) {
        self.overflow.push(k.morton());
    }

    /// Adds a key.
    #[inline(always)]
    pub(crate) fn insert(&mut self, k: OcTreeKey) {
        let page = u64::from(k.0[0] >> PAGE_BITS)
            | u64::from(k.0[1] >> PAGE_BITS) << 16
            | u64::from(k.0[2] >> PAGE_BITS) << 32;
        if page != self.last_page && !self.enter_page(page, k) {
            return;
        }
        let b = Self::local_bit(k);
        self.bits[self.last_base + (b >> 6)] |= 1u64 << (b & 63);
    }

    /// Looks up (allocating if needed) the page of `k` and caches it; `false` (key stored
    /// in the overflow list, nothing cached) outside the window.
    #[inline(never)]
    fn enter_page(&mut self, page: u64, k: OcTreeKey) -> bool {
        let Some(cell) = self.cell(k) else {
            self.insert_overflow(k);
            self.last_page = NO_LAST;
            self.lane_page = [NO_LAST; LANES];
            self.recent = [(NO_LAST, 0); RECENT];
            return false;
        };
        let mut slot = self.table[cell];
        if slot == NO_PAGE {
            slot = self.alloc(cell, k);
        }
        self.last_page = page;
        self.last_base = slot as usize * PAGE_WORDS;
        true
    }

    /// Adds the key with Morton code `m` (48 bits), using the page cache of ray lane `lane`.
    #[inline(always)]
    pub(crate) fn insert_morton(&mut self, lane: usize, m: u64) {
        let page = m >> (3 * PAGE_BITS);
        if page != self.lane_page[lane] && !self.enter_page_morton(lane, page, m) {
            return;
        }
        let b = (m & ((1 << (3 * PAGE_BITS)) - 1)) as usize;
        self.bits[self.lane_base[lane] + (b >> 6)] |= 1u64 << (b & 63);
    }

    /// Lane `lane`'s cached page (`m >> PAGE_SHIFT` of its Morton codes, or `NO_LAST`) and the
    /// index of the first word of its bitmap (see `KeySink::lane_page`). Pages never move
    /// within the bitmap while the set is filled, so the pair stays valid.
    #[inline(always)]
    pub(crate) fn lane_page(&self, lane: usize) -> (u64, u64) {
        (self.lane_page[lane], self.lane_base[lane] as u64)
    }

    /// ORs `bit` into word `word` of the bitmaps (an index from [`PageSet::lane_page`]; the
    /// multi-ray walker also ORs 0 into a word of a lane's previous page, which may be any
    /// index for a lane without one: out of range does nothing).
    #[inline(always)]
    pub(crate) fn or_word(&mut self, word: usize, bit: u64) {
        if let Some(w) = self.bits.get_mut(word) {
            *w |= bit;
        }
    }

    /// [`PageSet::enter_page`] for [`PageSet::insert_morton`].
    #[inline(never)]
    fn enter_page_morton(&mut self, lane: usize, page: u64, m: u64) -> bool {
        let r = page as usize % RECENT;
        if self.recent[r].0 == page {
            self.lane_page[lane] = page;
            self.lane_base[lane] = self.recent[r].1 as usize * PAGE_WORDS;
            return true;
        }
        let k = OcTreeKey::from_morton(m);
        let Some(cell) = self.cell(k) else {
            self.insert_overflow(k);
            self.lane_page[lane] = NO_LAST;
            return false;
        };
        let mut slot = self.table[cell];
        if slot == NO_PAGE {
            slot = self.alloc(cell, k);
        }
        self.recent[r] = (page, slot);
        self.lane_page[lane] = page;
        self.lane_base[lane] = slot as usize * PAGE_WORDS;
        true
    }

    /// Whether the set holds `k`.
    #[cfg(test)]
    fn contains(&self, k: OcTreeKey) -> bool {
        match self.cell(k) {
            Some(cell) => {
                let slot = self.table[cell];
                if slot == NO_PAGE {
                    return false;
                }
                let b = Self::local_bit(k);
                self.bits[slot as usize * PAGE_WORDS + (b >> 6)] >> (b & 63) & 1 == 1
            }
            None => self.overflow.contains(&k.morton()),
        }
    }

    /// ORs `other` (same window) into `self`; `other` is left drained.
    pub(crate) fn absorb(&mut self, other: &mut PageSet) {
        debug_assert_eq!(self.win, other.win);
        let used = std::mem::take(&mut other.used);
        for &(m, cell) in &used {
            let os = other.table[cell as usize] as usize;
            other.table[cell as usize] = NO_PAGE;
            let mut slot = self.table[cell as usize];
            if slot == NO_PAGE {
                slot = self.used.len() as u32;
                self.grow_bits(slot as usize + 1);
                self.used.push((m, cell));
                self.table[cell as usize] = slot;
            }
            let dst = slot as usize * PAGE_WORDS;
            let src = os * PAGE_WORDS;
            for w in 0..PAGE_WORDS {
                self.bits[dst + w] |= other.bits[src + w];
                other.bits[src + w] = 0;
            }
        }
        self.overflow.append(&mut other.overflow);
        other.used = used;
        other.used.clear();
        other.last_page = NO_LAST;
        other.lane_page = [NO_LAST; LANES];
        other.recent = [(NO_LAST, 0); RECENT];
    }

    /// The keys as sorted Morton codes, without those also in `minus` (same window, left
    /// untouched). Empties `self` (bitmaps zeroed, ready for reuse).
    pub(crate) fn drain_sorted(&mut self, minus: Option<&PageSet>) -> Vec<u64> {
        self.last_page = NO_LAST;
        self.lane_page = [NO_LAST; LANES];
        self.recent = [(NO_LAST, 0); RECENT];
        self.used.sort_unstable_by_key(|u| u.0);
        // exact size (before subtraction), so the output is not grown by doubling
        let n: usize = self
            .used
            .iter()
            .map(|&(_, cell)| {
                let slot = self.table[cell as usize] as usize;
                self.bits[slot * PAGE_WORDS..][..PAGE_WORDS]
                    .iter()
                    .map(|w| w.count_ones() as usize)
                    .sum::<usize>()
            })
            .sum();
        let mut out = Vec::with_capacity(n);
        for &(m, cell) in &self.used {
            let slot = self.table[cell as usize] as usize;
            self.table[cell as usize] = NO_PAGE;
            let sub = minus.and_then(|o| {
                let s = o.table[cell as usize];
                (s != NO_PAGE).then(|| &o.bits[s as usize * PAGE_WORDS..][..PAGE_WORDS])
            });
            let page = &mut self.bits[slot * PAGE_WORDS..][..PAGE_WORDS];
            let base = m << (3 * PAGE_BITS);
            for (w, word) in page.iter_mut().enumerate() {
                let mut x = *word;
                if x == 0 {
                    continue;
                }
                *word = 0;
                if let Some(s) = sub {
                    x &= !s[w];
                }
                let wb = base | ((w as u64) << 6);
                while x != 0 {
                    out.push(wb | u64::from(x.trailing_zeros()));
                    x &= x - 1;
                }
            }
        }
        self.used.clear();
        if !self.overflow.is_empty() {
            let mut ov = std::mem::take(&mut self.overflow);
            ov.sort_unstable();
            ov.dedup();
            if let Some(o) = minus {
                ov.retain(|m| o.overflow.binary_search(m).is_err());
            }
            out = merge_sorted(&out, &ov);
        }
        out
    }

    /// Whether some key lies outside the window (kept in the exact overflow list, which
    /// [`PageSet::drain_merged`] does not handle).
    pub(crate) fn has_overflow(&self) -> bool {
        !self.overflow.is_empty()
    }

    /// Numbers of keys of `self` not in `occ`, and of `occ` (same window, overflow lists
    /// not counted).
    pub(crate) fn count_minus(&self, occ: &PageSet) -> (usize, usize) {
        fn page(s: &PageSet, cell: u32) -> Option<&[u64]> {
            let slot = s.table[cell as usize];
            (slot != NO_PAGE).then(|| &s.bits[slot as usize * PAGE_WORDS..][..PAGE_WORDS])
        }
        let mut free = 0;
        for &(_, cell) in &self.used {
            let Some(f) = page(self, cell) else {
                continue;
            };
            free += match page(occ, cell) {
                Some(o) => f
                    .iter()
                    .zip(o)
                    .map(|(a, b)| (a & !b).count_ones() as usize)
                    .sum::<usize>(),
                None => f.iter().map(|a| a.count_ones() as usize).sum(),
            };
        }
        let occupied = occ
            .used
            .iter()
            .filter_map(|&(_, cell)| page(occ, cell))
            .map(|o| o.iter().map(|a| a.count_ones() as usize).sum::<usize>())
            .sum();
        (free, occupied)
    }

    /// Drains `self` (free keys) and `occ` (occupied keys, same window) together: calls
    /// `visit(m, occupied)` for every key of the union in ascending Morton order, with
    /// `occupied` true for the keys of `occ` (occupied wins, as in `computeUpdate`). Both
    /// sets are left empty (bitmaps zeroed, ready for reuse), like [`PageSet::drain_sorted`]
    /// but without materialising the key lists. The overflow lists must be empty
    /// ([`PageSet::has_overflow`]); they are left alone.
    pub(crate) fn drain_merged(&mut self, occ: &mut PageSet, mut visit: impl FnMut(u64, bool)) {
        debug_assert_eq!(self.win, occ.win);
        debug_assert!(self.overflow.is_empty() && occ.overflow.is_empty());
        for s in [&mut *self, &mut *occ] {
            s.last_page = NO_LAST;
            s.lane_page = [NO_LAST; LANES];
            s.recent = [(NO_LAST, 0); RECENT];
            s.used.sort_unstable_by_key(|u| u.0);
        }
        let fu = std::mem::take(&mut self.used);
        let ou = std::mem::take(&mut occ.used);
        let (mut i, mut j) = (0, 0);
        while i < fu.len() || j < ou.len() {
            let (m, cell) = if j >= ou.len() || (i < fu.len() && fu[i].0 < ou[j].0) {
                i += 1;
                fu[i - 1]
            } else {
                if i < fu.len() && fu[i].0 == ou[j].0 {
                    i += 1;
                }
                j += 1;
                ou[j - 1]
            };
            let cell = cell as usize;
            let page = |s: &mut PageSet| {
                let slot = s.table[cell];
                s.table[cell] = NO_PAGE;
                (slot != NO_PAGE).then(|| slot as usize * PAGE_WORDS)
            };
            let (fs, os) = (page(self), page(occ));
            let base = m << PAGE_SHIFT;
            for w in 0..PAGE_WORDS {
                let fw = fs.map_or(0, |b| std::mem::take(&mut self.bits[b + w]));
                let ow = os.map_or(0, |b| std::mem::take(&mut occ.bits[b + w]));
                let mut x = fw | ow;
                let wb = base | ((w as u64) << 6);
                while x != 0 {
                    let b = x.trailing_zeros();
                    visit(wb | u64::from(b), ow >> b & 1 == 1);
                    x &= x - 1;
                }
            }
        }
        self.used = fu;
        self.used.clear();
        occ.used = ou;
        occ.used.clear();
    }

    /// Sorts and deduplicates the overflow list (so that it can be used as `minus`).
    pub(crate) fn sort_overflow(&mut self) {
        self.overflow.sort_unstable();
        self.overflow.dedup();
    }
}

/// The pages of several workers' free sets `free` and occupied sets `occ` (all over the
/// same window, without overflow keys, see [`PageSet::has_overflow`]), merged in parallel:
/// per page of the union, in ascending page order, the OR of the workers' bitmaps, left
/// in the first set holding the page (the others' are OR-ed in and zeroed), with masks
/// and counts for the split of the parallel update. Every set is left empty (tables and
/// page lists cleared) except for the returned bitmaps, which the caller must zero (the
/// update's cursors do it while reading them) before the sets go back to the pool.
pub(crate) fn merge_pages<'a>(
    free: &'a mut [PageSet],
    occ: &'a mut [PageSet],
) -> Vec<crate::par::PageInfo<'a>> {
    use rayon::prelude::*;
    let mut pages: Vec<(u64, u32)> = free
        .iter()
        .chain(occ.iter())
        .flat_map(|s| s.used.iter().copied())
        .collect();
    pages.sort_unstable_by_key(|p| p.0);
    pages.dedup_by_key(|p| p.0);
    // per set: its table and its page bitmaps by slot
    type Slots<'b> = (&'b mut Vec<u32>, Vec<Option<&'b mut [u64]>>);
    fn slots(s: &mut PageSet) -> Slots<'_> {
        s.last_page = NO_LAST;
        s.lane_page = [NO_LAST; LANES];
        s.recent = [(NO_LAST, 0); RECENT];
        let n = s.used.len();
        s.used.clear();
        let PageSet { table, bits, .. } = s;
        let b = bits[..n * PAGE_WORDS]
            .chunks_mut(PAGE_WORDS)
            .map(Some)
            .collect();
        (table, b)
    }
    fn take_page<'b>(sets: &mut [Slots<'b>], cell: usize) -> Vec<&'b mut [u64]> {
        let mut out = Vec::new();
        for (table, b) in sets.iter_mut() {
            let slot = table[cell];
            if slot != NO_PAGE {
                table[cell] = NO_PAGE;
                if let Some(p) = b.get_mut(slot as usize).and_then(Option::take) {
                    out.push(p);
                }
            }
        }
        out
    }
    let mut fs: Vec<Slots<'a>> = free.iter_mut().map(slots).collect();
    let mut os: Vec<Slots<'a>> = occ.iter_mut().map(slots).collect();
    type Src<'b> = (u64, Vec<&'b mut [u64]>, Vec<&'b mut [u64]>);
    let srcs: Vec<Src<'a>> = pages
        .iter()
        .map(|&(m, cell)| {
            (
                m,
                take_page(&mut fs, cell as usize),
                take_page(&mut os, cell as usize),
            )
        })
        .collect();
    fn or_into(parts: Vec<&mut [u64]>) -> Option<&mut [u64]> {
        let mut it = parts.into_iter();
        let first = it.next()?;
        for p in it {
            for (a, b) in first.iter_mut().zip(p.iter_mut()) {
                *a |= std::mem::take(b);
            }
        }
        Some(first)
    }
    srcs.into_par_iter()
        .with_max_len(4)
        .map(|(page, f, o)| {
            let f = or_into(f);
            let o = or_into(o);
            let (mut free_mask, mut occ_mask, mut keys, mut occ_keys) =
                (0u64, 0u64, 0usize, 0usize);
            // 64 runs of 64 words: one depth-12 subtree each
            const RUN: usize = PAGE_WORDS / 64;
            for run in 0..64 {
                let (mut fr, mut or) = (0u64, 0u64);
                for w in run * RUN..(run + 1) * RUN {
                    let fw = f.as_deref().map_or(0, |b| b[w]);
                    let ow = o.as_deref().map_or(0, |b| b[w]);
                    fr |= fw & !ow;
                    or |= ow;
                    keys += (fw | ow).count_ones() as usize;
                    occ_keys += ow.count_ones() as usize;
                }
                free_mask |= u64::from(fr != 0) << run;
                occ_mask |= u64::from(or != 0) << run;
            }
            crate::par::PageInfo {
                page,
                free: f,
                occ: o,
                free_mask,
                occ_mask,
                keys,
                occ_keys,
            }
        })
        .collect()
}

/// Union of two sorted, deduplicated lists.
fn merge_sorted(a: &[u64], b: &[u64]) -> Vec<u64> {
    let mut out = Vec::with_capacity(a.len() + b.len());
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if a[i] < b[j] {
            out.push(a[i]);
            i += 1;
        } else if b[j] < a[i] {
            out.push(b[j]);
            j += 1;
        } else {
            out.push(a[i]);
            i += 1;
            j += 1;
        }
    }
    out.extend_from_slice(&a[i..]);
    out.extend_from_slice(&b[j..]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The paged set equals a BTreeSet of Morton codes, including keys outside the window
        /// (overflow), subtraction, absorption and reuse from the pool.
        #[test]
        fn page_set_equals_btreeset(
            keys in proptest::collection::vec((32700u16..32900, 32700u16..32900, 32700u16..32900), 0..400),
            minus in proptest::collection::vec((32700u16..32900, 32700u16..32900, 32700u16..32900), 0..100),
            split in 0usize..400,
        ) {
            let win = Window::covering([32750; 3], [32850; 3], 1).unwrap();
            for _round in 0..2 {
                let mut a = take(win);
                let mut b = take(win);
                let mut m = take(win);
                let mut want = std::collections::BTreeSet::new();
                for (i, &(x, y, z)) in keys.iter().enumerate() {
                    let k = OcTreeKey([x, y, z]);
                    // both insertion paths: plain keys and per-lane Morton codes
                    let set = if i < split { &mut a } else { &mut b };
                    if i % 3 == 0 { set.insert(k) } else { set.insert_morton(i % LANES, k.morton()) }
                    want.insert(k.morton());
                }
                for &(x, y, z) in &minus {
                    let k = OcTreeKey([x, y, z]);
                    m.insert(k);
                    want.remove(&k.morton());
                }
                a.absorb(&mut b);
                for &(x, y, z) in &keys {
                    prop_assert!(a.contains(OcTreeKey([x, y, z])));
                }
                m.sort_overflow();
                let got = a.drain_sorted(Some(&m));
                let want: Vec<u64> = want.into_iter().collect();
                prop_assert_eq!(got, want);
                let _ = m.drain_sorted(None);
                give_back(a);
                give_back(b);
                give_back(m);
            }
        }
    }
}
