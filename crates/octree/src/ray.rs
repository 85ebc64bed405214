//! Ray traversal: OctoMap's `computeRayKeys` (3D-DDA, Amanatides & Woo) and `castRay`.
//!
//! The arithmetic is OctoMap's, operation for operation: direction and length in `f32`
//! (`norm()` is a float sum of squares widened to double before the square root), voxel
//! borders with a float-rounded half voxel, `tMax`/`tDelta` in `f64`, ties resolved towards
//! the higher axis, endpoint voxel excluded.
use crate::key::{KeyMap, OcTreeKey};
use crate::tree::OcTree;

/// `Vector3::norm()`: float sum of squares, widened, double square root.
#[inline]
pub(crate) fn norm(v: [f32; 3]) -> f64 {
    f64::from(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// `Vector3::normalized()`: each component divided by `(float) norm()`.
#[inline]
pub(crate) fn normalized(v: [f32; 3]) -> [f32; 3] {
    let n = norm(v) as f32;
    [v[0] / n, v[1] / n, v[2] / n]
}

#[inline]
pub(crate) fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `computeRayKeys(origin, end, ray)`: calls `emit` for every voxel key the segment
/// traverses, origin voxel first, end voxel excluded. Returns `false` (emitting nothing)
/// when origin or end is outside the addressable cube, or when the ends lie in different
/// voxels but so close (≈ 1e-19 m) that the float length underflows to zero: OctoMap's walk
/// never ends for such a ray.
#[inline]
pub fn compute_ray_keys<F: FnMut(OcTreeKey)>(
    km: &KeyMap,
    origin: [f32; 3],
    end: [f32; 3],
    emit: F,
) -> bool {
    ray_walk(km, origin, end, &mut FnSink(emit))
}

/// Receiver of the voxels of a ray walk.
pub(crate) trait KeySink {
    /// Called for every voxel, in ray order.
    fn insert(&mut self, k: OcTreeKey);

    /// [`KeySink::insert`] of the voxel with Morton code `m` ([`OcTreeKey::morton`]) from
    /// lane `lane` (< [`LANES`]) of a multi-ray walk, so that a sink can keep per-ray locality
    /// state (the page cache of `PageSet`).
    #[inline(always)]
    fn insert_morton(&mut self, _lane: usize, m: u64) {
        self.insert(OcTreeKey::from_morton(m));
    }

    /// The page lane `lane` is in: `(p, b)` such that the voxel with Morton code `m`,
    /// `m >> PAGE_SHIFT == p`, is inserted by [`KeySink::or_word`]`(b + (m >> 6 &
    /// (PAGE_WORDS - 1)), 1 << (m & 63))` (a paged bitmap, see `PageSet`). A sink without pages returns `p = u64::MAX`,
    /// which no 48-bit Morton code's page equals, so that every voxel goes through
    /// [`KeySink::insert_morton`]. A pair once returned stays valid for the whole walk.
    #[inline(always)]
    fn lane_page(&self, _lane: usize) -> (u64, u64) {
        (u64::MAX, 0)
    }

    /// ORs `bit` into word `word` of the bitmap of [`KeySink::lane_page`] (never called
    /// for a sink without pages).
    #[inline(always)]
    fn or_word(&mut self, _word: usize, _bit: u64) {}
}

struct FnSink<F>(F);

impl<F: FnMut(OcTreeKey)> KeySink for FnSink<F> {
    #[inline(always)]
    fn insert(&mut self, k: OcTreeKey) {
        (self.0)(k)
    }
}

/// [`compute_ray_keys`] into a sink; always inlined so that the sink's marking code sits in
/// the DDA loop.
#[inline(always)]
pub(crate) fn ray_walk<S: KeySink>(
    km: &KeyMap,
    origin: [f32; 3],
    end: [f32; 3],
    emit: &mut S,
) -> bool {
    let Some(key_origin) = km.point_to_key(origin) else {
        return false;
    };
    match RayLane::start(km, origin, key_origin, end, emit) {
        Err(()) => false,
        Ok(None) => true,
        Ok(Some(mut lane)) => {
            while lane.step(emit) {}
            true
        }
    }
}

/// The state of one ray's DDA walk after its first (origin) voxel, so that several rays
/// can be stepped in an interleaved loop (their dependency chains then overlap).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct RayLane {
    pub(crate) t: [f64; 3],
    pub(crate) d: [f64; 3],
    pub(crate) k: [i32; 3],
    pub(crate) s: [i32; 3],
    pub(crate) e: [i32; 3],
    pub(crate) len: f64,
    /// Morton codes ([`OcTreeKey::morton`]) of the start key `k` and of the end key `e`
    /// as started (for the multi-ray walkers; not advanced by [`RayLane::step`]).
    pub(crate) mk: u64,
    pub(crate) me: u64,
}

impl RayLane {
    /// Starts `computeRayKeys(origin, end)` (`key_origin` = the origin's checked key):
    /// `Err` if `end` is outside the cube (nothing emitted), `Ok(None)` for an empty ray,
    /// else emits the origin voxel and returns the lane for the remaining voxels.
    #[inline(always)]
    pub(crate) fn start<S: KeySink>(
        km: &KeyMap,
        origin: [f32; 3],
        key_origin: OcTreeKey,
        end: [f32; 3],
        emit: &mut S,
    ) -> Result<Option<RayLane>, ()> {
        let Some(key_end) = km.point_to_key(end) else {
            return Err(());
        };
        Self::start_known(
            km,
            origin,
            key_origin,
            end,
            key_end,
            norm(sub(end, origin)),
            emit,
        )
    }

    /// [`RayLane::start`] with the end's checked key and `norm(end - origin)` already
    /// computed (the caller needed them anyway).
    ///
    /// Also `Err` (nothing emitted) when the ends lie in different voxels but the float
    /// length is zero: ends closer than ≈ 1e-19 m across a voxel border, whose squared
    /// difference underflows. The direction is then infinite, `tDelta` zero, and
    /// OctoMap's loop never ends (it overruns its key buffer); such a ray is rejected like
    /// one leaving the cube instead.
    #[inline(always)]
    pub(crate) fn start_known<S: KeySink>(
        km: &KeyMap,
        origin: [f32; 3],
        key_origin: OcTreeKey,
        end: [f32; 3],
        key_end: OcTreeKey,
        norm_end: f64,
        emit: &mut S,
    ) -> Result<Option<RayLane>, ()> {
        if key_origin == key_end {
            return Ok(None);
        }
        let length = norm_end as f32;
        if length.is_nan() || length <= 0.0 {
            return Err(());
        }
        emit.insert(key_origin);
        let mut direction = sub(end, origin);
        direction = [
            direction[0] / length,
            direction[1] / length,
            direction[2] / length,
        ];
        let res = km.resolution;
        let mut step = [0i32; 3];
        let mut t_max = [f64::MAX; 3];
        let mut t_delta = [f64::MAX; 3];
        let cur = key_origin.0;
        for i in 0..3 {
            let d = direction[i];
            step[i] = if d > 0.0 {
                1
            } else if d < 0.0 {
                -1
            } else {
                0
            };
            if step[i] != 0 {
                let mut border = km.key_to_coord(cur[i]);
                border += (f64::from(step[i]) * res * 0.5) as f32 as f64;
                t_max[i] = (border - f64::from(origin[i])) / f64::from(d);
                t_delta[i] = res / f64::from(d.abs());
            }
        }
        Ok(Some(RayLane {
            t: t_max,
            d: t_delta,
            k: [i32::from(cur[0]), i32::from(cur[1]), i32::from(cur[2])],
            s: step,
            e: [
                i32::from(key_end.0[0]),
                i32::from(key_end.0[1]),
                i32::from(key_end.0[2]),
            ],
            len: f64::from(length),
            mk: key_origin.morton(),
            me: key_end.morton(),
        }))
    }

    /// One DDA step: emits the next voxel and returns `true`, or returns `false` when the
    /// walk has ended (end voxel reached, or the next border lies beyond the end).
    #[inline(always)]
    pub(crate) fn step<S: KeySink>(&mut self, emit: &mut S) -> bool {
        // The axis choice and the per-axis updates are written as selects rather than an
        // indexed store so the loop compiles without data-dependent branches; adding 0.0
        // where OctoMap adds nothing changes no comparison (only -0.0 could become +0.0).
        let [t0, t1, t2] = self.t;
        let c01 = t0 < t1;
        let is0 = c01 & (t0 < t2);
        let is1 = !c01 & (t1 < t2);
        let is2 = !is0 & !is1;
        // all-ones masks select the increments without branches
        let m0 = 0u64.wrapping_sub(u64::from(is0));
        let m1 = 0u64.wrapping_sub(u64::from(is1));
        let m2 = 0u64.wrapping_sub(u64::from(is2));
        let t0 = t0 + f64::from_bits(self.d[0].to_bits() & m0);
        let t1 = t1 + f64::from_bits(self.d[1].to_bits() & m1);
        let t2 = t2 + f64::from_bits(self.d[2].to_bits() & m2);
        self.t = [t0, t1, t2];
        let k0 = (self.k[0] + (self.s[0] & m0 as i32)) & 0xffff;
        let k1 = (self.k[1] + (self.s[1] & m1 as i32)) & 0xffff;
        let k2 = (self.k[2] + (self.s[2] & m2 as i32)) & 0xffff;
        self.k = [k0, k1, k2];
        let at_end = (k0 == self.e[0]) & (k1 == self.e[1]) & (k2 == self.e[2]);
        // min(tMax) > length, i.e. every tMax beyond the length (no NaN can occur)
        let beyond = (t0 > self.len) & (t1 > self.len) & (t2 > self.len);
        if at_end | beyond {
            return false;
        }
        emit.insert(OcTreeKey([k0 as u16, k1 as u16, k2 as u16]));
        true
    }
}

/// Most rays walked side by side ([`quad`]).
pub(crate) const LANES: usize = 4;

/// Walks every ray that `next` hands out (each [`RayLane::start`]ed, origin voxel already
/// emitted) into `sink`, two at a time. Each ray's arithmetic is exactly
/// [`RayLane::step`]'s, so the voxels are those of [`compute_ray_keys`]; only the order in
/// which different rays' voxels reach the sink differs, which no set-valued sink can tell.
#[inline(always)]
pub(crate) fn walk_rays<S: KeySink>(sink: &mut S, next: impl FnMut(&mut S) -> Option<RayLane>) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
        {
            // SAFETY: `quad::walk_avx512` needs AVX2, AVX-512F and AVX-512VL, and this CPU
            // has them (checked just above).
            unsafe { quad::walk_avx512(sink, next) };
            return;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: `quad::walk` needs AVX2 and nothing else, and this CPU has it
            // (checked just above).
            unsafe { quad::walk(sink, next) };
            return;
        }
    }
    pair::walk(sink, next)
}

/// Four rays stepped side by side in 256-bit AVX2 registers (chosen at run time when the
/// CPU has AVX2): the same lane state and operations as [`pair`], twice as many lanes per
/// instruction and without SSE2's register copies (three-operand forms).
#[cfg(target_arch = "x86_64")]
pub(crate) mod quad {
    use super::pair::Lane;
    use super::{KeySink, RayLane};
    use crate::dedup::{PAGE_SHIFT, PAGE_WORDS};
    use std::arch::x86_64::*;

    #[inline]
    #[target_feature(enable = "avx2")]
    fn u4(v: __m256i) -> [u64; 4] {
        [
            _mm256_extract_epi64::<0>(v) as u64,
            _mm256_extract_epi64::<1>(v) as u64,
            _mm256_extract_epi64::<2>(v) as u64,
            _mm256_extract_epi64::<3>(v) as u64,
        ]
    }

    #[inline]
    #[target_feature(enable = "avx2")]
    fn d4(v: __m256d) -> [f64; 4] {
        u4(_mm256_castpd_si256(v)).map(f64::from_bits)
    }

    #[inline]
    #[target_feature(enable = "avx2")]
    fn i4(v: [u64; 4]) -> __m256i {
        _mm256_set_epi64x(v[3] as i64, v[2] as i64, v[1] as i64, v[0] as i64)
    }

    /// `v` with lane `mask` (all ones there, zero elsewhere) replaced by `x`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn put_f(v: __m256d, mask: __m256d, x: f64) -> __m256d {
        _mm256_blendv_pd(v, _mm256_set1_pd(x), mask)
    }

    #[inline]
    #[target_feature(enable = "avx2")]
    fn put_i(v: __m256i, mask: __m256d, x: u64) -> __m256i {
        _mm256_castpd_si256(_mm256_blendv_pd(
            _mm256_castsi256_pd(v),
            _mm256_castsi256_pd(_mm256_set1_epi64x(x as i64)),
            mask,
        ))
    }

    /// Defines a four-lane walker compiled for the given target features (see
    /// [`super::walk_rays`]): the same code as [`walk`] (AVX2) and [`walk_avx512`] (AVX2 with
    /// the AVX-512VL encodings, whose 32 vector registers keep every lane vector in a
    /// register; the vectors stay 256 bits wide).
    macro_rules! quad_walk {
        ($(#[$doc:meta])* $name:ident, $features:literal) => {
            $(#[$doc])*
            #[target_feature(enable = $features)]
            pub(crate) fn $name<S: KeySink>(
                sink: &mut S,
                mut next: impl FnMut(&mut S) -> Option<RayLane>,
            ) {
                let mut rays = [RayLane::default(); 4];
                for l in 0..4 {
                    match next(sink) {
                        Some(r) => rays[l] = r,
                        None => {
                            for r in &mut rays[..l] {
                                while r.step(sink) {}
                            }
                            return;
                        }
                    }
                }
                let lanes = rays.map(|r| Lane::new(&r));
                let f = |g: fn(&Lane) -> f64| {
                    _mm256_set_pd(g(&lanes[3]), g(&lanes[2]), g(&lanes[1]), g(&lanes[0]))
                };
                let (mut t0, mut t1, mut t2) = (f(|x| x.t[0]), f(|x| x.t[1]), f(|x| x.t[2]));
                let (mut d0, mut d1, mut d2) = (f(|x| x.d[0]), f(|x| x.d[1]), f(|x| x.d[2]));
                let mut len = f(|x| x.len);
                let i = |g: fn(&Lane) -> u64| {
                    _mm256_set_epi64x(
                        g(&lanes[3]) as i64,
                        g(&lanes[2]) as i64,
                        g(&lanes[1]) as i64,
                        g(&lanes[0]) as i64,
                    )
                };
                let (mut kf, mut kef, mut flip) = (i(|x| x.kf), i(|x| x.kef), i(|x| x.flip));
                let (mut ax, mut ay, mut az) = (i(|x| x.axis[0]), i(|x| x.axis[1]), i(|x| x.axis[2]));
                let ones = _mm256_set1_epi64x(-1);
                let one = _mm256_set1_epi64x(1);
                let lane_mask = [
                    _mm256_castsi256_pd(_mm256_set_epi64x(0, 0, 0, -1)),
                    _mm256_castsi256_pd(_mm256_set_epi64x(0, 0, -1, 0)),
                    _mm256_castsi256_pd(_mm256_set_epi64x(0, -1, 0, 0)),
                    _mm256_castsi256_pd(_mm256_set_epi64x(-1, 0, 0, 0)),
                ];
                // each lane's page and the bitmap word base of that page (KeySink::lane_page),
                // so that the word and bit of the four voxels are computed in the lanes and the
                // sink only ORs them in while no lane changes page
                let pages = [0, 1, 2, 3].map(|l| sink.lane_page(l));
                let mut lp = i4(pages.map(|p| p.0));
                let mut lb = i4(pages.map(|p| p.1));
                let word_mask = _mm256_set1_epi64x(PAGE_WORDS as i64 - 1);
                let bit_mask = _mm256_set1_epi64x(63);
                loop {
                    // RayLane::step: dim = t0 < t1 ? (t0 < t2 ? 0 : 2) : (t1 < t2 ? 1 : 2)
                    // (ordered compares: false on NaN, like Rust's `<`)
                    let c01 = _mm256_cmp_pd::<_CMP_LT_OQ>(t0, t1);
                    let is0 = _mm256_and_pd(c01, _mm256_cmp_pd::<_CMP_LT_OQ>(t0, t2));
                    let is1 = _mm256_andnot_pd(c01, _mm256_cmp_pd::<_CMP_LT_OQ>(t1, t2));
                    let not2 = _mm256_or_pd(is0, is1);
                    t0 = _mm256_add_pd(t0, _mm256_and_pd(is0, d0));
                    t1 = _mm256_add_pd(t1, _mm256_and_pd(is1, d1));
                    t2 = _mm256_add_pd(t2, _mm256_andnot_pd(not2, d2));
                    let m = _mm256_or_si256(
                        _mm256_or_si256(
                            _mm256_and_si256(_mm256_castpd_si256(is0), ax),
                            _mm256_and_si256(_mm256_castpd_si256(is1), ay),
                        ),
                        _mm256_andnot_si256(_mm256_castpd_si256(not2), az),
                    );
                    let inc = _mm256_add_epi64(_mm256_or_si256(kf, _mm256_xor_si256(m, ones)), one);
                    kf = _mm256_or_si256(_mm256_and_si256(inc, m), _mm256_andnot_si256(m, kf));
                    let at_end = _mm256_castsi256_pd(_mm256_cmpeq_epi64(kf, kef));
                    let beyond = _mm256_and_pd(
                        _mm256_and_pd(
                            _mm256_cmp_pd::<_CMP_GT_OQ>(t0, len),
                            _mm256_cmp_pd::<_CMP_GT_OQ>(t1, len),
                        ),
                        _mm256_cmp_pd::<_CMP_GT_OQ>(t2, len),
                    );
                    let stopped = _mm256_or_pd(beyond, at_end);
                    let kv = _mm256_xor_si256(kf, flip);
                    let same = _mm256_cmpeq_epi64(_mm256_srli_epi64::<{ PAGE_SHIFT as i32 }>(kv), lp);
                    let word = u4(_mm256_add_epi64(
                        lb,
                        _mm256_and_si256(_mm256_srli_epi64::<6>(kv), word_mask),
                    ));
                    let bit = u4(_mm256_sllv_epi64(one, _mm256_and_si256(kv, bit_mask)));
                    let other = _mm256_or_pd(stopped, _mm256_castsi256_pd(_mm256_xor_si256(same, ones)));
                    if _mm256_movemask_pd(other) == 0 {
                        // no lane ended or changed page
                        for l in 0..4 {
                            sink.or_word(word[l] as usize, bit[l]);
                        }
                        continue;
                    }
                    let stop = _mm256_movemask_pd(stopped) as u32;
                    let k = u4(kv);
                    // some rays ended or entered another page: emit the voxels of the lanes still
                    // in their page without branching on which (a zero bit for the others: an OR
                    // of 0 into a word of the lane's old page changes nothing), then the lanes
                    // that entered a page through the sink's look-up, and refill the ended lanes
                    let kept = u4(_mm256_andnot_si256(_mm256_castpd_si256(other), ones));
                    for l in 0..4 {
                        sink.or_word(word[l] as usize, bit[l] & kept[l]);
                    }
                    let mut todo = _mm256_movemask_pd(other) as u32;
                    while todo != 0 {
                        let l = todo.trailing_zeros() as usize;
                        todo &= todo - 1;
                        if stop >> l & 1 == 0 {
                            sink.insert_morton(l, k[l]);
                            let (p, b) = sink.lane_page(l);
                            lp = put_i(lp, lane_mask[l], p);
                            lb = put_i(lb, lane_mask[l], b);
                            continue;
                        }
                        let Some(r) = next(sink) else {
                            // no rays left: finish the lanes still walking one by one
                            let (t, d, len) = ([d4(t0), d4(t1), d4(t2)], [d4(d0), d4(d1), d4(d2)], d4(len));
                            let (kf, kef, flip) = (u4(kf), u4(kef), u4(flip));
                            let axis = [u4(ax), u4(ay), u4(az)];
                            for j in 0..4 {
                                // lanes before `l` walk (not ended, or refilled); after it, those
                                // that did not end (their current voxel is not emitted yet)
                                let walking = j < l || (j > l && stop >> j & 1 == 0);
                                if !walking {
                                    continue;
                                }
                                if j > l {
                                    sink.insert_morton(j, k[j]);
                                }
                                let lane = Lane {
                                    t: [t[0][j], t[1][j], t[2][j]],
                                    d: [d[0][j], d[1][j], d[2][j]],
                                    len: len[j],
                                    kf: kf[j],
                                    kef: kef[j],
                                    flip: flip[j],
                                    axis: [axis[0][j], axis[1][j], axis[2][j]],
                                };
                                let mut r = lane.to_ray_alone();
                                while r.step(sink) {}
                            }
                            return;
                        };
                        let n = Lane::new(&r);
                        let lm = lane_mask[l];
                        t0 = put_f(t0, lm, n.t[0]);
                        t1 = put_f(t1, lm, n.t[1]);
                        t2 = put_f(t2, lm, n.t[2]);
                        d0 = put_f(d0, lm, n.d[0]);
                        d1 = put_f(d1, lm, n.d[1]);
                        d2 = put_f(d2, lm, n.d[2]);
                        len = put_f(len, lm, n.len);
                        kf = put_i(kf, lm, n.kf);
                        kef = put_i(kef, lm, n.kef);
                        flip = put_i(flip, lm, n.flip);
                        ax = put_i(ax, lm, n.axis[0]);
                        ay = put_i(ay, lm, n.axis[1]);
                        az = put_i(az, lm, n.axis[2]);
                    }
                }
            }
        };
    }

    quad_walk!(
        /// See [`super::walk_rays`]. The four lanes live in registers for the whole walk; a
        /// lane whose ray ends is refilled in place (blend), the others keep going.
        walk,
        "avx2"
    );
    quad_walk!(
        /// [`walk`] with AVX-512F/VL available (more registers, no spills in the step loop).
        walk_avx512,
        "avx2,avx512f,avx512vl"
    );
}

/// Two rays stepped side by side, one per half of 128-bit SIMD registers (`wide`: SSE2 on
/// x86_64, NEON on aarch64, plain arrays elsewhere).
///
/// One ray's DDA step is a serial chain (compare the three `tMax`, select, add): ≈ 13
/// cycles per voxel however wide the core is. Two independent rays in one register pair
/// share the instructions and overlap their chains. The key travels as a Morton code in
/// which axes that step backwards are stored complemented, so that every step is a
/// +1 on one axis of a dilated integer (`((m | !axis) + 1) & axis`), wrapping modulo 2¹⁶
/// per axis exactly like OctoMap's `uint16` keys, and the sink gets the Morton code it
/// files voxels by. The float operations are those of [`RayLane::step`], lane by lane:
/// the same compares and the same `tMax + tDelta` (or `+ 0.0`) additions.
mod pair {
    use super::{KeySink, RayLane};
    use crate::key::OcTreeKey;
    use wide::bytemuck::cast;
    use wide::{f64x2, u32x4, u64x2};

    /// Morton bits of the x axis (48-bit codes); y and z are this shifted by 1 and 2.
    const AXIS_X: u64 = 0x9249_2492_4924_9249 & ((1 << 48) - 1);

    /// One lane's state.
    #[derive(Clone, Copy, Default)]
    pub(super) struct Lane {
        pub(super) t: [f64; 3],
        pub(super) d: [f64; 3],
        pub(super) len: f64,
        /// Morton code of the current key, complemented on backward axes.
        pub(super) kf: u64,
        /// The same of the end key.
        pub(super) kef: u64,
        /// Morton bits of the backward axes.
        pub(super) flip: u64,
        /// Morton bits of each axis, or 0 for an axis with step 0 (which never moves).
        pub(super) axis: [u64; 3],
    }

    impl Lane {
        #[inline(always)]
        pub(super) fn new(r: &RayLane) -> Lane {
            let mut flip = 0;
            let mut axis = [0; 3];
            for (i, a) in axis.iter_mut().enumerate() {
                let bits = AXIS_X << i;
                if r.s[i] != 0 {
                    *a = bits;
                }
                if r.s[i] < 0 {
                    flip |= bits;
                }
            }
            Lane {
                t: r.t,
                d: r.d,
                len: r.len,
                kf: r.mk ^ flip,
                kef: r.me ^ flip,
                flip,
                axis,
            }
        }

        /// The ray at this lane's position, from the lane alone: steps from the axis and
        /// flip masks, keys from the (complemented) Morton codes.
        #[cfg(target_arch = "x86_64")]
        pub(super) fn to_ray_alone(self) -> RayLane {
            let key = |m: u64| OcTreeKey::from_morton(m ^ self.flip).0.map(i32::from);
            let s = [0, 1, 2].map(|i| {
                if self.axis[i] == 0 {
                    0
                } else if self.flip & (AXIS_X << i) != 0 {
                    -1
                } else {
                    1
                }
            });
            RayLane {
                t: self.t,
                d: self.d,
                k: key(self.kf),
                s,
                e: key(self.kef),
                len: self.len,
                mk: self.kf ^ self.flip,
                me: self.kef ^ self.flip,
            }
        }

        /// `r` (the ray this lane was started from) advanced to this lane's position.
        pub(super) fn to_ray(self, r: &RayLane) -> RayLane {
            let k = OcTreeKey::from_morton(self.kf ^ self.flip).0;
            RayLane {
                t: self.t,
                k: [i32::from(k[0]), i32::from(k[1]), i32::from(k[2])],
                ..*r
            }
        }
    }

    /// Two lanes, axis-major, in SIMD registers.
    struct Pair {
        t: [f64x2; 3],
        d: [f64x2; 3],
        len: f64x2,
        kf: u64x2,
        kef: u64x2,
        flip: u64x2,
        axis: [u64x2; 3],
    }

    #[inline(always)]
    fn bits(m: f64x2) -> u64x2 {
        cast(m)
    }

    impl Pair {
        #[inline(always)]
        fn new(a: &Lane, b: &Lane) -> Pair {
            Pair {
                t: [0, 1, 2].map(|i| f64x2::new([a.t[i], b.t[i]])),
                d: [0, 1, 2].map(|i| f64x2::new([a.d[i], b.d[i]])),
                len: f64x2::new([a.len, b.len]),
                kf: u64x2::new([a.kf, b.kf]),
                kef: u64x2::new([a.kef, b.kef]),
                flip: u64x2::new([a.flip, b.flip]),
                axis: [0, 1, 2].map(|i| u64x2::new([a.axis[i], b.axis[i]])),
            }
        }

        #[inline(always)]
        fn lane(&self, l: usize) -> Lane {
            Lane {
                t: self.t.map(|v| v.to_array()[l]),
                d: self.d.map(|v| v.to_array()[l]),
                len: self.len.to_array()[l],
                kf: self.kf.to_array()[l],
                kef: self.kef.to_array()[l],
                flip: self.flip.to_array()[l],
                axis: self.axis.map(|v| v.to_array()[l]),
            }
        }

        /// Steps both lanes, emitting their voxels, until a step ends one of them; returns
        /// which lanes ended (bit `l` for lane `l`). The other lane's last voxel is not
        /// emitted yet (see [`Pair::key`]).
        #[inline(always)]
        fn run<S: KeySink>(&mut self, sink: &mut S) -> u32 {
            let [mut t0, mut t1, mut t2] = self.t;
            let [d0, d1, d2] = self.d;
            let [ax, ay, az] = self.axis;
            let (len, kef, flip) = (self.len, self.kef, self.flip);
            let mut kf = self.kf;
            let one = u64x2::splat(1);
            loop {
                // RayLane::step: dim = t0 < t1 ? (t0 < t2 ? 0 : 2) : (t1 < t2 ? 1 : 2)
                let c01 = t0.simd_lt(t1);
                let is0 = c01 & t0.simd_lt(t2);
                let is1 = !c01 & t1.simd_lt(t2);
                let not2 = is0 | is1;
                // tMax[dim] += tDelta[dim]; the other axes add +0.0 (changes no comparison)
                t0 += is0 & d0;
                t1 += is1 & d1;
                t2 += !not2 & d2;
                // key[dim] += step[dim], as +1 on the (possibly complemented) axis
                let m = (bits(is0) & ax) | (bits(is1) & ay) | (!bits(not2) & az);
                let inc = (kf | !m) + one;
                kf = (inc & m) | (kf & !m);
                // key == end: both 32-bit halves equal (SSE2 has no 64-bit compare), which
                // leaves the lane's top 32 bits set
                let eq: u64x2 = cast(cast::<u64x2, u32x4>(kf).simd_eq(cast::<u64x2, u32x4>(kef)));
                let at_end = eq & (eq << 32);
                // every tMax beyond the length
                let beyond = t0.simd_gt(len) & t1.simd_gt(len) & t2.simd_gt(len);
                let stop = cast::<u64x2, f64x2>(at_end | bits(beyond)).to_bitmask();
                if stop != 0 {
                    self.t = [t0, t1, t2];
                    self.kf = kf;
                    return stop;
                }
                let k = (kf ^ flip).to_array();
                sink.insert_morton(0, k[0]);
                sink.insert_morton(1, k[1]);
            }
        }

        /// Morton code of lane `l`'s current key.
        #[inline(always)]
        fn key(&self, l: usize) -> u64 {
            (self.kf ^ self.flip).to_array()[l]
        }
    }

    /// See [`super::walk_rays`].
    #[inline(always)]
    pub(crate) fn walk<S: KeySink>(sink: &mut S, mut next: impl FnMut(&mut S) -> Option<RayLane>) {
        let Some(a) = next(sink) else {
            return;
        };
        let Some(b) = next(sink) else {
            let mut a = a;
            while a.step(sink) {}
            return;
        };
        let mut rays = [a, b];
        let mut pair = Pair::new(&Lane::new(&a), &Lane::new(&b));
        loop {
            let ended = pair.run(sink);
            let mut lanes = [pair.lane(0), pair.lane(1)];
            for l in 0..2 {
                if ended >> l & 1 == 0 {
                    sink.insert_morton(l, pair.key(l));
                }
            }
            for l in 0..2 {
                if ended >> l & 1 == 0 {
                    continue;
                }
                match next(sink) {
                    Some(r) => {
                        rays[l] = r;
                        lanes[l] = Lane::new(&r);
                    }
                    None => {
                        // no rays left: finish the other lane (if it is still walking) alone
                        let o = 1 - l;
                        if ended >> o & 1 == 0 || o < l {
                            let mut r = lanes[o].to_ray(&rays[o]);
                            while r.step(sink) {}
                        }
                        return;
                    }
                }
            }
            pair = Pair::new(&lanes[0], &lanes[1]);
        }
    }
}

/// `computeRayKeys` into a vector (cleared first); `false` if out of bounds.
pub fn ray_keys(km: &KeyMap, origin: [f32; 3], end: [f32; 3], out: &mut Vec<OcTreeKey>) -> bool {
    out.clear();
    compute_ray_keys(km, origin, end, |k| out.push(k))
}

/// Outcome of [`OcTree::cast_ray`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CastResult {
    /// An occupied voxel was hit; its centre.
    Hit([f32; 3]),
    /// The ray reached unknown space (only when unknown cells are not ignored), went beyond
    /// `max_range`, or left the addressable cube; the centre of the last voxel visited.
    Miss([f32; 3]),
}

impl OcTree {
    /// `castRay(origin, direction, end, ignoreUnknown, maxRange)`: walks from `origin` along
    /// `direction` and returns the first occupied voxel. With `ignore_unknown = false` the
    /// walk stops (as a miss) at the first unknown voxel. `max_range <= 0` means unlimited.
    /// Returns `None` for an origin outside the cube or a zero direction.
    pub fn cast_ray(
        &self,
        origin: [f32; 3],
        direction: [f32; 3],
        ignore_unknown: bool,
        max_range: f64,
    ) -> Option<CastResult> {
        let km = &self.km;
        let mut cur = km.point_to_key(origin)?;
        match self.search(cur) {
            Some(n) if self.is_occupied(&n) => return Some(CastResult::Hit(km.key_to_point(cur))),
            Some(_) => {}
            None if !ignore_unknown => return Some(CastResult::Miss(km.key_to_point(cur))),
            None => {}
        }
        let dir = normalized(direction);
        let max_range_set = max_range > 0.0;
        let res = km.resolution;
        let mut step = [0i32; 3];
        let mut t_max = [f64::MAX; 3];
        let mut t_delta = [f64::MAX; 3];
        for i in 0..3 {
            step[i] = if dir[i] > 0.0 {
                1
            } else if dir[i] < 0.0 {
                -1
            } else {
                0
            };
            if step[i] != 0 {
                let mut border = km.key_to_coord(cur.0[i]);
                border += f64::from(step[i]) * res * 0.5;
                t_max[i] = (border - f64::from(origin[i])) / f64::from(dir[i]);
                t_delta[i] = res / f64::from(dir[i].abs());
            }
        }
        if step == [0, 0, 0] {
            return None;
        }
        let max_sq = max_range * max_range;
        loop {
            let dim = if t_max[0] < t_max[1] {
                if t_max[0] < t_max[2] {
                    0
                } else {
                    2
                }
            } else if t_max[1] < t_max[2] {
                1
            } else {
                2
            };
            if (step[dim] < 0 && cur.0[dim] == 0) || (step[dim] > 0 && cur.0[dim] == u16::MAX) {
                return Some(CastResult::Miss(km.key_to_point(cur)));
            }
            cur.0[dim] = (i32::from(cur.0[dim]) + step[dim]) as u16;
            t_max[dim] += t_delta[dim];
            let end = km.key_to_point(cur);
            if max_range_set {
                let mut d2 = 0.0f64;
                for j in 0..3 {
                    let d = end[j] - origin[j];
                    d2 += f64::from(d * d);
                }
                if d2 > max_sq {
                    return Some(CastResult::Miss(end));
                }
            }
            match self.search(cur) {
                Some(n) if self.is_occupied(&n) => return Some(CastResult::Hit(end)),
                Some(_) => {}
                None if !ignore_unknown => return Some(CastResult::Miss(end)),
                None => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Collects every emitted key, in emission order.
    struct Collect(Vec<OcTreeKey>);

    impl KeySink for Collect {
        fn insert(&mut self, k: OcTreeKey) {
            self.0.push(k);
        }
    }

    /// A coordinate that often sits on voxel borders or centres (ties in `tMax`, axis-
    /// aligned rays), sometimes near the low edge of the cube, else anywhere nearby.
    fn coord(res: f64) -> impl Strategy<Value = f32> {
        prop_oneof![
            (-40i32..40).prop_map(move |i| (f64::from(i) * res * 0.5) as f32),
            -20.0f32..20.0,
            (0.0f32..3.0).prop_map(move |x| (-32768.0 * res) as f32 + x),
        ]
    }

    fn point(res: f64) -> impl Strategy<Value = [f32; 3]> {
        [coord(res), coord(res), coord(res)]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]
        /// The two-lane walk emits exactly the keys of `compute_ray_keys`, ray by ray
        /// (compared as multisets, since the lanes interleave), also for rays of several
        /// origins, empty rays and rays leaving the cube.
        #[test]
        fn paired_walk_equals_single_rays(
            res in prop::sample::select(vec![0.05, 0.1, 0.2, 1.0]),
            rays in proptest::collection::vec((0usize..3, 0usize..3), 0..12)
                .prop_flat_map(move |v| (Just(v), proptest::collection::vec((point(1.0), point(1.0)), 1..4))),
        ) {
            let (picks, pts) = rays;
            let pairs: Vec<([f32; 3], [f32; 3])> = picks
                .iter()
                .map(|&(a, b)| (pts[a % pts.len()].0, pts[b % pts.len()].1))
                .collect();
            check_paired(res, &pairs)?;
        }

        /// The same for rays along lattice diagonals from voxel centres and corners, whose
        /// `tMax` tie exactly (the tie rule picks the higher axis).
        #[test]
        fn paired_walk_equals_single_rays_on_ties(
            res in prop::sample::select(vec![0.125, 0.25, 1.0]),
            rays in proptest::collection::vec(
                ([-8i32..8, -8i32..8, -8i32..8], [-1i32..=1, -1i32..=1, -1i32..=1], 1i32..12, any::<bool>()),
                1..10,
            ),
        ) {
            let pairs: Vec<([f32; 3], [f32; 3])> = rays
                .iter()
                .map(|&(o, d, n, centre)| {
                    let off = if centre { 0.5 } else { 0.0 };
                    let o = o.map(|c| ((f64::from(c) + off) * res) as f32);
                    let e = [0, 1, 2].map(|i| o[i] + (f64::from(d[i] * n) * res) as f32);
                    (o, e)
                })
                .collect();
            check_paired(res, &pairs)?;
        }
    }

    /// Ends in different voxels whose float distance underflows to zero: rejected (OctoMap
    /// would loop forever), also by the scan insertion, which counts the ray. Found by the
    /// `scan_keys` fuzz target.
    #[test]
    fn zero_length_ray_across_a_border_is_rejected() {
        let km = KeyMap::new(0.1);
        let (o, e) = ([1e-39f32, 0.0, 0.0], [-1e-35f32, 0.0, 0.0]);
        assert_ne!(km.point_to_key(o), km.point_to_key(e));
        let mut n = 0;
        assert!(!compute_ray_keys(&km, o, e, |_| n += 1));
        assert_eq!(n, 0);
        let Ok(tree) = crate::OcTree::new(0.1) else {
            panic!("tree")
        };
        let keys = tree.compute_update(&[e, [1.0, 0.0, 0.0]], o, -1.0, false, 1);
        assert_eq!(keys.rays_out_of_bounds, 1);
        assert_eq!(keys.occupied.len(), 2);
    }

    fn check_paired(res: f64, pairs: &[([f32; 3], [f32; 3])]) -> Result<(), TestCaseError> {
        let km = KeyMap::new(res);
        let mut want = Vec::new();
        let mut buf = Vec::new();
        for &(o, e) in pairs {
            if ray_keys(&km, o, e, &mut buf) {
                want.extend_from_slice(&buf);
            }
        }
        want.sort_unstable();
        // every walker: the one chosen at run time and the two-lane one it may bypass
        type Walker = fn(&mut Collect, &mut dyn FnMut(&mut Collect) -> Option<RayLane>);
        #[allow(unused_mut)]
        let mut walkers: Vec<(&str, Walker)> = vec![
            ("walk_rays", |s, n| walk_rays(s, n)),
            ("pair", |s, n| pair::walk(s, n)),
        ];
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx2") {
                // SAFETY: AVX2 is there (checked just above).
                walkers.push(("quad avx2", |s, n| unsafe { quad::walk(s, n) }));
            }
            if has!("avx2") && has!("avx512f") && has!("avx512vl") {
                // SAFETY: AVX2, AVX-512F and AVX-512VL are there (checked just above).
                walkers.push(("quad avx512", |s, n| unsafe { quad::walk_avx512(s, n) }));
            }
        }
        for (name, walk) in walkers {
            let mut got = Collect(Vec::new());
            let mut it = pairs.iter();
            walk(&mut got, &mut |s| {
                for &(o, e) in it.by_ref() {
                    let Some(ko) = km.point_to_key(o) else {
                        continue;
                    };
                    if let Ok(Some(l)) = RayLane::start(&km, o, ko, e, s) {
                        return Some(l);
                    }
                }
                None
            });
            let mut got = got.0;
            got.sort_unstable();
            prop_assert_eq!(&got, &want, "{}", name);
        }
        Ok(())
    }
}
