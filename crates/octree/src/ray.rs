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
/// when origin or end is outside the addressable cube.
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
#[derive(Clone, Copy, Debug)]
pub(crate) struct RayLane {
    t: [f64; 3],
    d: [f64; 3],
    k: [i32; 3],
    s: [i32; 3],
    e: [i32; 3],
    len: f64,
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
        if key_origin == key_end {
            return Ok(None);
        }
        emit.insert(key_origin);
        let mut direction = sub(end, origin);
        let length = norm(direction) as f32;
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
