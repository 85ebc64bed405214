//! Voxel keys and the key ↔ coordinate maths of OctoMap (`OcTreeBaseImpl`).
//!
//! All conversions are evaluated in the same types and order as OctoMap 1.9.7: the
//! resolution factor and the key maths are `f64`, points are `f32` widened to `f64`.

/// Depth of the tree (number of levels below the root).
pub const TREE_DEPTH: u8 = 16;
/// Key of the centre of the addressable space (`tree_max_val`).
pub const TREE_MAX_VAL: i32 = 32768;

/// A voxel address: three 16-bit keys, one per axis (OctoMap's `OcTreeKey`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct OcTreeKey(pub [u16; 3]);

impl OcTreeKey {
    /// A key from its three components.
    pub const fn new(x: u16, y: u16, z: u16) -> Self {
        OcTreeKey([x, y, z])
    }

    /// Packs the key into a `u64` Morton code (bit-interleaved, x lowest), so that sorting
    /// packed keys orders them along the octree's depth-first traversal.
    #[inline]
    pub fn morton(self) -> u64 {
        spread(self.0[0]) | (spread(self.0[1]) << 1) | (spread(self.0[2]) << 2)
    }

    /// Inverse of [`OcTreeKey::morton`].
    #[inline]
    pub fn from_morton(m: u64) -> Self {
        OcTreeKey([compact(m), compact(m >> 1), compact(m >> 2)])
    }

    /// Index (0‥7) of the child containing this key below a node at tree level `level`
    /// (0 = root): `bit(kx) + 2·bit(ky) + 4·bit(kz)` of key bit `15 - level`.
    #[inline]
    pub fn child_index(self, level: u8) -> usize {
        let b = 15 - u32::from(level);
        (((self.0[0] >> b) & 1) | (((self.0[1] >> b) & 1) << 1) | (((self.0[2] >> b) & 1) << 2))
            as usize
    }

    /// The key with the low `16 - depth` bits replaced the way OctoMap's
    /// `adjustKeyAtDepth` does: the key of the centre of the depth-`depth` node containing it.
    pub fn at_depth(self, depth: u8) -> Self {
        let diff = u32::from(TREE_DEPTH.saturating_sub(depth));
        if diff == 0 {
            return self;
        }
        let adj = |k: u16| -> u16 {
            ((((i64::from(k) - i64::from(TREE_MAX_VAL)) >> diff) << diff)
                + (1i64 << (diff - 1))
                + i64::from(TREE_MAX_VAL)) as u16
        };
        OcTreeKey([adj(self.0[0]), adj(self.0[1]), adj(self.0[2])])
    }

    /// The minimum-corner key of the depth-`depth` cube containing this key.
    pub fn min_corner(self, depth: u8) -> Self {
        let diff = u32::from(TREE_DEPTH.saturating_sub(depth));
        if diff >= 16 {
            return OcTreeKey([0, 0, 0]);
        }
        let m = !((1u16 << diff) - 1);
        OcTreeKey([self.0[0] & m, self.0[1] & m, self.0[2] & m])
    }
}

#[inline]
fn spread(v: u16) -> u64 {
    let mut x = u64::from(v);
    x = (x | (x << 16)) & 0x0000_ffff_0000_ffff;
    x = (x | (x << 16)) & 0x00ff_0000_ff00_00ff;
    x = (x | (x << 8)) & 0xf00f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x30c3_0c30_c30c_30c3;
    x = (x | (x << 2)) & 0x9249_2492_4924_9249;
    x
}

#[inline]
fn compact(m: u64) -> u16 {
    let mut x = m & 0x9249_2492_4924_9249;
    x = (x | (x >> 2)) & 0x30c3_0c30_c30c_30c3;
    x = (x | (x >> 4)) & 0xf00f_00f0_0f00_f00f;
    x = (x | (x >> 8)) & 0x00ff_0000_ff00_00ff;
    x = (x | (x >> 16)) & 0x0000_ffff_0000_ffff;
    x = (x | (x >> 16)) & 0xffff;
    x as u16
}

/// `f64::floor` without the libm call (the x86_64 baseline has no rounding instruction):
/// truncation, minus one for negative non-integers. Exact for |x| < 2⁵², and larger
/// magnitudes, infinities and NaN are already integral (or NaN) and returned as they are,
/// so `floor(x) as i32` equals `x.floor() as i32` for every `x`.
#[inline(always)]
fn floor(x: f64) -> f64 {
    if x.abs() < 4_503_599_627_370_496.0 {
        let t = x as i64 as f64;
        if t > x {
            t - 1.0
        } else {
            t
        }
    } else {
        x
    }
}

/// Key ↔ coordinate conversion at one resolution (the resolution-dependent half of
/// `OcTreeBaseImpl`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeyMap {
    /// Leaf edge length in metres.
    pub resolution: f64,
    /// `1.0 / resolution`, as OctoMap computes it.
    pub resolution_factor: f64,
}

impl KeyMap {
    /// Conversion at `resolution` metres.
    pub fn new(resolution: f64) -> Self {
        KeyMap {
            resolution,
            resolution_factor: 1.0 / resolution,
        }
    }

    /// `coordToKey` for one axis: `(int)floor(factor·c) + 32768`, truncated to 16 bits with
    /// no range check (as OctoMap does).
    #[inline]
    pub fn coord_to_key_unchecked(&self, c: f64) -> u16 {
        (floor(self.resolution_factor * c) as i32).wrapping_add(TREE_MAX_VAL) as u16
    }

    /// `coordToKeyChecked` for one axis: `None` outside `[0, 65536)` after scaling.
    #[inline]
    pub fn coord_to_key_checked(&self, c: f64) -> Option<u16> {
        let scaled = floor(self.resolution_factor * c) as i32;
        let k = scaled.checked_add(TREE_MAX_VAL)?;
        if (0..2 * TREE_MAX_VAL).contains(&k) {
            Some(k as u16)
        } else {
            None
        }
    }

    /// Key of a float point (each axis widened to `f64`), unchecked.
    #[inline]
    pub fn point_to_key_unchecked(&self, p: [f32; 3]) -> OcTreeKey {
        OcTreeKey([
            self.coord_to_key_unchecked(f64::from(p[0])),
            self.coord_to_key_unchecked(f64::from(p[1])),
            self.coord_to_key_unchecked(f64::from(p[2])),
        ])
    }

    /// Key of a float point, or `None` when it is outside the addressable cube.
    #[inline]
    pub fn point_to_key(&self, p: [f32; 3]) -> Option<OcTreeKey> {
        Some(OcTreeKey([
            self.coord_to_key_checked(f64::from(p[0]))?,
            self.coord_to_key_checked(f64::from(p[1]))?,
            self.coord_to_key_checked(f64::from(p[2]))?,
        ]))
    }

    /// Key of a double point, or `None` outside the addressable cube.
    pub fn dpoint_to_key(&self, p: [f64; 3]) -> Option<OcTreeKey> {
        Some(OcTreeKey([
            self.coord_to_key_checked(p[0])?,
            self.coord_to_key_checked(p[1])?,
            self.coord_to_key_checked(p[2])?,
        ]))
    }

    /// `keyToCoord` at full depth: `(double(k - 32768) + 0.5)·res`.
    #[inline]
    pub fn key_to_coord(&self, k: u16) -> f64 {
        (f64::from(i32::from(k) - TREE_MAX_VAL) + 0.5) * self.resolution
    }

    /// `keyToCoord(key, depth)`: the centre coordinate of the depth-`depth` node containing
    /// key `k` (depth 0 gives 0.0).
    pub fn key_to_coord_depth(&self, k: u16, depth: u8) -> f64 {
        if depth == 0 {
            return 0.0;
        }
        if depth >= TREE_DEPTH {
            return self.key_to_coord(k);
        }
        let diff = u32::from(TREE_DEPTH - depth);
        let size = self.node_size(depth);
        ((f64::from(i32::from(k) - TREE_MAX_VAL) / f64::from(1u32 << diff)).floor() + 0.5) * size
    }

    /// Centre of a key as an OctoMap `point3d` (each axis cast to `f32`).
    #[inline]
    pub fn key_to_point(&self, key: OcTreeKey) -> [f32; 3] {
        [
            self.key_to_coord(key.0[0]) as f32,
            self.key_to_coord(key.0[1]) as f32,
            self.key_to_coord(key.0[2]) as f32,
        ]
    }

    /// Centre of the depth-`depth` node containing `key`, in `f64`.
    pub fn key_to_dpoint_depth(&self, key: OcTreeKey, depth: u8) -> [f64; 3] {
        [
            self.key_to_coord_depth(key.0[0], depth),
            self.key_to_coord_depth(key.0[1], depth),
            self.key_to_coord_depth(key.0[2], depth),
        ]
    }

    /// Edge length of a node at `depth` (`sizeLookupTable`): `res·2^(16-depth)`.
    #[inline]
    pub fn node_size(&self, depth: u8) -> f64 {
        self.resolution * f64::from(1u32 << u32::from(TREE_DEPTH.saturating_sub(depth)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_equals_std_floor() {
        let special = [
            0.0,
            -0.0,
            0.5,
            -0.5,
            -1.0,
            1.0,
            -3.000_000_1,
            2.999_999_9,
            4_503_599_627_370_495.5,
            -4_503_599_627_370_495.5,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
        ];
        for x in special {
            assert_eq!(floor(x) as i32, x.floor() as i32, "{x}");
            if x.is_finite() {
                assert_eq!(floor(x), x.floor(), "{x}");
            }
        }
        let mut s = 0x1234_5678_9abc_def0u64;
        for _ in 0..100_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let x = f64::from_bits(s);
            if x.is_nan() {
                continue;
            }
            assert_eq!(floor(x) as i32, x.floor() as i32, "{x}");
            assert_eq!(floor(x), x.floor(), "{x}");
            let y = (s >> 11) as f64 / (1u64 << 53) as f64 * 2e5 - 1e5;
            assert_eq!(floor(y), y.floor(), "{y}");
        }
    }

    #[test]
    fn morton_round_trip() {
        for k in [
            OcTreeKey::new(0, 0, 0),
            OcTreeKey::new(65535, 1, 32768),
            OcTreeKey::new(12345, 54321, 7),
        ] {
            assert_eq!(OcTreeKey::from_morton(k.morton()), k);
        }
    }

    #[test]
    fn at_depth_matches_octomap_formula() {
        let k = OcTreeKey::new(32767, 32768, 40000);
        assert_eq!(k.at_depth(16), k);
        // depth 15: (k - 32768) >> 1 << 1 + 1 + 32768
        assert_eq!(k.at_depth(15), OcTreeKey::new(32767, 32769, 40001));
    }
}
