//! The ground under the map: a height per map column, so that the collision grids measure
//! obstacles from the local ground and not from a fixed height.
//!
//! Outdoors the ground is not at one height: a 4 % slope rises 0.8 m over 20 m, a bump 20 cm
//! over a metre. A vehicle box at a fixed height would sit under the ground uphill (the ground
//! itself an obstacle) and float over low obstacles downhill. So the agent keeps this
//! [`GroundMap`] — the mean height of the ground points (and of the rover's own footprint, where
//! the LiDAR cannot see) per column of the map's resolution, with an 8× coarser level beside
//! it — and builds the collision grids in layers *relative to the column's ground layer*: the
//! layer that holds the ground surface is layer 0 everywhere.
//!
//! A column with no ground seen takes the mean of its neighbours within two columns, then the
//! coarse cell and its neighbours (≈ 4 m), then the rover's own ground height: a wall's face
//! has ground in front of it, so its hits land in the right layers.

/// Coarse cells are this many fine columns wide.
const COARSE: i32 = 8;

/// Mean ground height per map column.
#[derive(Clone, Debug)]
pub struct GroundMap {
    res: f64,
    i0: i32,
    j0: i32,
    nx: usize,
    ny: usize,
    sum: Vec<f32>,
    n: Vec<u32>,
    /// Lowest ground observation per column (+∞ where none).
    min: Vec<f32>,
    /// A return at ground level was seen in the column (a ground point, or an obstacle point
    /// of the chain within the agent's ground band).
    floor: Vec<bool>,
    cnx: usize,
    cny: usize,
    csum: Vec<f32>,
    cn: Vec<u32>,
}

/// Where a column's ground height came from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GroundSource {
    /// Ground points (or the rover's footprint) in the column itself.
    Column,
    /// The columns around it (within two).
    Neighbours,
    /// The coarse cell and its neighbours.
    Coarse,
    /// Nothing seen nearby: the caller's fallback.
    Fallback,
}

impl GroundMap {
    /// A map over the columns `i0..=i1 × j0..=j1` at resolution `res`.
    pub fn new(res: f64, [i0, j0]: [i32; 2], [i1, j1]: [i32; 2]) -> GroundMap {
        let nx = (i1 - i0 + 1).max(1) as usize;
        let ny = (j1 - j0 + 1).max(1) as usize;
        let cnx = nx.div_ceil(COARSE as usize);
        let cny = ny.div_ceil(COARSE as usize);
        GroundMap {
            res,
            i0,
            j0,
            nx,
            ny,
            sum: vec![0.0; nx * ny],
            n: vec![0; nx * ny],
            min: vec![f32::INFINITY; nx * ny],
            floor: vec![false; nx * ny],
            cnx,
            cny,
            csum: vec![0.0; cnx * cny],
            cn: vec![0; cnx * cny],
        }
    }

    pub fn resolution(&self) -> f64 {
        self.res
    }

    /// The column of a point.
    pub fn column(&self, x: f64, y: f64) -> (i32, i32) {
        ((x / self.res).floor() as i32, (y / self.res).floor() as i32)
    }

    fn index(&self, i: i32, j: i32) -> Option<usize> {
        let (di, dj) = (i - self.i0, j - self.j0);
        (di >= 0 && dj >= 0 && (di as usize) < self.nx && (dj as usize) < self.ny)
            .then(|| dj as usize * self.nx + di as usize)
    }

    fn coarse_index(&self, ci: i32, cj: i32) -> Option<usize> {
        (ci >= 0 && cj >= 0 && (ci as usize) < self.cnx && (cj as usize) < self.cny)
            .then(|| cj as usize * self.cnx + ci as usize)
    }

    /// Adds one ground observation at `(x, y, z)`; returns its column when it lies in the map
    /// (non-finite values and points outside are ignored).
    pub fn add(&mut self, x: f64, y: f64, z: f64) -> Option<(i32, i32)> {
        if !(x.is_finite() && y.is_finite() && z.is_finite()) {
            return None;
        }
        let (i, j) = self.column(x, y);
        let k = self.index(i, j)?;
        self.sum[k] += z as f32;
        self.n[k] += 1;
        self.min[k] = self.min[k].min(z as f32);
        self.floor[k] = true;
        let (ci, cj) = ((i - self.i0) / COARSE, (j - self.j0) / COARSE);
        if let Some(c) = self.coarse_index(ci, cj) {
            self.csum[c] += z as f32;
            self.cn[c] += 1;
        }
        Some((i, j))
    }

    /// The mean ground height of column `(i, j)` and where it came from (see the module docs);
    /// `None` when nothing was seen within the coarse neighbourhood.
    pub fn height(&self, i: i32, j: i32) -> Option<(f64, GroundSource)> {
        let k = self.index(i, j)?;
        if self.n[k] > 0 {
            return Some((
                f64::from(self.sum[k]) / f64::from(self.n[k]),
                GroundSource::Column,
            ));
        }
        let (mut s, mut n) = (0.0f64, 0u64);
        for dj in -2..=2 {
            for di in -2..=2 {
                if let Some(k) = self.index(i + di, j + dj) {
                    s += f64::from(self.sum[k]);
                    n += u64::from(self.n[k]);
                }
            }
        }
        if n > 0 {
            return Some((s / n as f64, GroundSource::Neighbours));
        }
        let (ci, cj) = ((i - self.i0) / COARSE, (j - self.j0) / COARSE);
        if let Some(c) = self.coarse_index(ci, cj) {
            if self.cn[c] > 0 {
                return Some((
                    f64::from(self.csum[c]) / f64::from(self.cn[c]),
                    GroundSource::Coarse,
                ));
            }
        }
        let (mut s, mut n) = (0.0f64, 0u64);
        for dj in -1..=1 {
            for di in -1..=1 {
                if let Some(c) = self.coarse_index(ci + di, cj + dj) {
                    s += f64::from(self.csum[c]);
                    n += u64::from(self.cn[c]);
                }
            }
        }
        if n > 0 {
            return Some((s / n as f64, GroundSource::Coarse));
        }
        None
    }

    /// Records a return at ground level that is not used as a height (see
    /// [`GroundMap::floor_seen`]); returns its column when it lies in the map.
    pub fn mark_floor(&mut self, x: f64, y: f64) -> Option<(i32, i32)> {
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let (i, j) = self.column(x, y);
        let k = self.index(i, j)?;
        self.floor[k] = true;
        Some((i, j))
    }

    /// Whether a return at ground level was seen in column `(i, j)`.
    pub fn floor_seen(&self, i: i32, j: i32) -> bool {
        self.index(i, j).is_some_and(|k| self.floor[k])
    }

    /// The lowest ground observation in the columns within `r` columns of `(i, j)` (a square
    /// of side `2r + 1`); `None` when none of them has one.
    pub fn lowest_around(&self, i: i32, j: i32, r: i32) -> Option<f64> {
        let mut m = f32::INFINITY;
        for dj in -r..=r {
            for di in -r..=r {
                if let Some(k) = self.index(i + di, j + dj) {
                    m = m.min(self.min[k]);
                }
            }
        }
        m.is_finite().then_some(f64::from(m))
    }

    /// The map layer (index of the `res`-high slab) that holds the ground of column `(i, j)`,
    /// with `fallback_z` where nothing was seen nearby.
    pub fn layer(&self, i: i32, j: i32, fallback_z: f64) -> (i32, GroundSource) {
        let (z, src) = self
            .height(i, j)
            .unwrap_or((fallback_z, GroundSource::Fallback));
        ((z / self.res).floor() as i32, src)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn empty_map_falls_back() {
        let g = GroundMap::new(0.2, [-50, -50], [50, 50]);
        assert_eq!(g.height(0, 0), None);
        assert_eq!(g.layer(3, 4, 0.5), (2, GroundSource::Fallback));
        assert_eq!(g.layer(3, 4, -0.1), (-1, GroundSource::Fallback));
    }

    #[test]
    fn sources_in_order() {
        let mut g = GroundMap::new(0.2, [-50, -50], [50, 50]);
        assert_eq!(g.add(0.1, 0.1, 0.30), Some((0, 0)));
        assert_eq!(g.add(0.15, 0.05, 0.34), Some((0, 0)));
        let (h, s) = g.height(0, 0).unwrap();
        assert!((h - 0.32).abs() < 1e-6 && s == GroundSource::Column);
        let (h, s) = g.height(2, -2).unwrap();
        assert!((h - 0.32).abs() < 1e-6 && s == GroundSource::Neighbours);
        assert_eq!(g.height(3, 0).unwrap().1, GroundSource::Coarse);
        // far away: nothing
        assert_eq!(g.height(40, 40), None);
        // the lowest observation around
        assert!((g.lowest_around(1, 1, 1).unwrap() - 0.30).abs() < 1e-6);
        assert_eq!(g.lowest_around(3, 0, 1), None);
        g.add(0.5, 0.1, 0.1);
        assert!((g.lowest_around(1, 1, 1).unwrap() - 0.10).abs() < 1e-6);
        assert!((g.height(0, 0).unwrap().0 - 0.32).abs() < 1e-6);
        // floor marks: no height
        assert!(g.floor_seen(0, 0) && !g.floor_seen(5, 5));
        assert_eq!(g.mark_floor(1.05, 1.05), Some((5, 5)));
        assert!(g.floor_seen(5, 5));
        assert_ne!(g.height(5, 5).unwrap().1, GroundSource::Column);
        // outside the map
        assert_eq!(g.add(100.0, 0.0, 0.0), None);
        assert_eq!(g.add(f64::NAN, 0.0, 0.0), None);
    }

    proptest! {
        /// On a plane with noise, every column with points reports the plane's height at its
        /// centre within the noise plus the slope across half a column.
        #[test]
        fn plane_heights(sx in -0.1f64..0.1, sy in -0.1f64..0.1, h in -2.0f64..2.0, seed in 0u64..1000) {
            let mut g = GroundMap::new(0.2, [-30, -30], [30, 30]);
            let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            let mut rnd = || { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); (s >> 11) as f64 / (1u64 << 53) as f64 };
            for _ in 0..4000 {
                let (x, y) = (rnd() * 10.0 - 5.0, rnd() * 10.0 - 5.0);
                let z = h + sx * x + sy * y + (rnd() - 0.5) * 0.02;
                g.add(x, y, z);
            }
            for i in -20..20 {
                for j in -20..20 {
                    if let Some((z, GroundSource::Column)) = g.height(i, j) {
                        let (cx, cy) = ((i as f64 + 0.5) * 0.2, (j as f64 + 0.5) * 0.2);
                        let want = h + sx * cx + sy * cy;
                        prop_assert!((z - want).abs() <= 0.01 + 0.1 * (sx.abs() + sy.abs()) + 1e-4,
                            "column ({i}, {j}): {z} vs {want}");
                    }
                }
            }
        }
    }
}
