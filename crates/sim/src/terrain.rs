//! The ground: a plane plus bounded relief (value noise, bumps, kerbs) inside the area, with a
//! ray marcher that only walks the part of the ray where the relief can be.
use crate::scenario::{Area, TerrainSpec};
use lidarnav_core::DVec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The terrain height field of a scenario.
#[derive(Clone, Debug)]
pub struct Terrain {
    base: f64,
    slope: [f64; 2],
    area: Area,
    /// Value-noise lattice (amplitude applied), row-major, `nx × ny`.
    lattice: Vec<f64>,
    nx: usize,
    ny: usize,
    cell: f64,
    spec: TerrainSpec,
    /// Bounds of `height − plane` over the whole plane.
    rel_min: f64,
    rel_max: f64,
    /// An upper bound of the relief's horizontal gradient (a Lipschitz constant), or `None`
    /// where the relief has steps (kerbs): the marcher then walks in fixed steps only.
    lipschitz: Option<f64>,
    /// Per lattice cell (`(nx − 1) × (ny − 1)`, row-major) an upper bound of the relief inside
    /// it, ≥ 0, so that the marcher skips cells the ray passes above. Empty without a
    /// lattice or with kerbs.
    cell_max: Vec<f64>,
}

/// Width of the band inside the area's border over which the relief fades to the plane, m.
const EDGE_FADE_M: f64 = 1.0;

/// Marching step, m: smaller than the shortest relief feature the scenarios use. The marcher
/// never steps shorter than this; it steps longer where the ray is further above the relief
/// than the relief's gradient bound lets it rise within the step.
const MARCH_STEP: f64 = 0.04;

/// The longest step of the marcher, m.
const MARCH_STEP_MAX: f64 = 0.5;

impl Terrain {
    pub fn new(spec: &TerrainSpec, area: Area) -> Terrain {
        let cell = spec.roughness_wavelength;
        let (mut lattice, mut nx, mut ny) = (Vec::new(), 0, 0);
        if spec.roughness > 0.0 {
            nx = ((area.max[0] - area.min[0]) / cell).ceil() as usize + 2;
            ny = ((area.max[1] - area.min[1]) / cell).ceil() as usize + 2;
            let mut rng = ChaCha8Rng::seed_from_u64(spec.seed ^ 0x7e44_a1e5);
            lattice = (0..nx * ny)
                .map(|_| rng.gen_range(-1.0..=1.0) * spec.roughness)
                .collect();
        }
        let mut rel_min = 0.0f64;
        let mut rel_max = 0.0f64;
        // features add up where they overlap: bound by the sums
        rel_min -= spec.roughness;
        rel_max += spec.roughness;
        for b in &spec.bumps {
            if b.height > 0.0 {
                rel_max += b.height;
            } else {
                rel_min += b.height;
            }
        }
        for k in &spec.kerbs {
            if k.height > 0.0 {
                rel_max += k.height;
            } else {
                rel_min += k.height;
            }
        }
        // |∇relief| bound: the lattice's smoothstep interpolation (derivative ≤ 1.5 × the
        // largest neighbour difference 2·roughness per cell, on both axes) faded by the edge
        // band (value ≤ roughness, fade derivative ≤ 1.5 / EDGE_FADE_M), plus every bump's
        // raised cosine (≤ π·|h| / 2R)
        let lipschitz = spec.kerbs.is_empty().then(|| {
            let r = spec.roughness.abs();
            let lattice_part = if lattice.is_empty() {
                0.0
            } else {
                std::f64::consts::SQRT_2 * 1.5 * 2.0 * r / cell + 1.5 * r / EDGE_FADE_M
            };
            let bumps: f64 = spec
                .bumps
                .iter()
                .map(|b| std::f64::consts::PI * b.height.abs() / (2.0 * b.radius))
                .sum();
            lattice_part + bumps
        });
        // the smoothstep-bilinear relief inside a cell is a convex combination of its corners,
        // times the edge fade in [0, 1]; a bump adds at most its height where its disk meets
        // the cell
        let mut cell_max = Vec::new();
        if !lattice.is_empty() && spec.kerbs.is_empty() {
            cell_max.reserve((nx - 1) * (ny - 1));
            for j in 0..ny - 1 {
                for i in 0..nx - 1 {
                    let l = |ii: usize, jj: usize| lattice[jj * nx + ii];
                    let corners = l(i, j)
                        .max(l(i + 1, j))
                        .max(l(i, j + 1))
                        .max(l(i + 1, j + 1));
                    let (x0, y0) = (area.min[0] + i as f64 * cell, area.min[1] + j as f64 * cell);
                    let bumps: f64 = spec
                        .bumps
                        .iter()
                        .filter(|b| b.height > 0.0)
                        .filter(|b| {
                            let dx = (x0 - b.center[0]).max(b.center[0] - (x0 + cell)).max(0.0);
                            let dy = (y0 - b.center[1]).max(b.center[1] - (y0 + cell)).max(0.0);
                            dx.hypot(dy) < b.radius
                        })
                        .map(|b| b.height)
                        .sum();
                    cell_max.push(corners.max(0.0) + bumps);
                }
            }
        }
        Terrain {
            base: spec.height,
            slope: spec.slope,
            area,
            lattice,
            nx,
            ny,
            cell,
            spec: spec.clone(),
            rel_min,
            rel_max,
            lipschitz,
            cell_max,
        }
    }

    /// Whether the terrain is a plane (rays are then cut analytically).
    pub fn is_planar(&self) -> bool {
        self.rel_min == 0.0 && self.rel_max == 0.0
    }

    #[inline]
    fn plane(&self, x: f64, y: f64) -> f64 {
        self.base + self.slope[0] * x + self.slope[1] * y
    }

    /// Height of the relief above the plane.
    fn relief(&self, x: f64, y: f64) -> f64 {
        let a = &self.area;
        if x < a.min[0] || x > a.max[0] || y < a.min[1] || y > a.max[1] {
            return 0.0;
        }
        let mut h = 0.0;
        if !self.lattice.is_empty() {
            let u = (x - a.min[0]) / self.cell;
            let v = (y - a.min[1]) / self.cell;
            let (i, j) = (u as usize, v as usize);
            let (i, j) = (i.min(self.nx - 2), j.min(self.ny - 2));
            let (fu, fv) = (u - i as f64, v - j as f64);
            let s = |t: f64| t * t * (3.0 - 2.0 * t);
            let (su, sv) = (s(fu.clamp(0.0, 1.0)), s(fv.clamp(0.0, 1.0)));
            let l = |ii: usize, jj: usize| self.lattice[jj * self.nx + ii];
            let a0 = l(i, j) + (l(i + 1, j) - l(i, j)) * su;
            let a1 = l(i, j + 1) + (l(i + 1, j + 1) - l(i, j + 1)) * su;
            // fade out over the last metre inside the area: no step at its border
            let edge = (x - a.min[0])
                .min(a.max[0] - x)
                .min(y - a.min[1])
                .min(a.max[1] - y);
            h += (a0 + (a1 - a0) * sv) * s((edge / EDGE_FADE_M).min(1.0));
        }
        for b in &self.spec.bumps {
            let d2 = (x - b.center[0]).powi(2) + (y - b.center[1]).powi(2);
            if d2 < b.radius * b.radius {
                let d = d2.sqrt();
                h += b.height * 0.5 * (1.0 + (std::f64::consts::PI * d / b.radius).cos());
            }
        }
        for k in &self.spec.kerbs {
            if seg_dist(x, y, k.from, k.to) <= 0.5 * k.width {
                h += k.height;
            }
        }
        h
    }

    /// Terrain height at (x, y).
    pub fn height(&self, x: f64, y: f64) -> f64 {
        self.plane(x, y) + self.relief(x, y)
    }

    /// Upward unit normal at (x, y) (central differences).
    pub fn normal(&self, x: f64, y: f64) -> DVec3 {
        let e = 0.01;
        let dx = (self.height(x + e, y) - self.height(x - e, y)) / (2.0 * e);
        let dy = (self.height(x, y + e) - self.height(x, y - e)) / (2.0 * e);
        DVec3::new(-dx, -dy, 1.0).normalize()
    }

    /// First crossing of the ray `o + t·d` (unit `d`) with the ground within `(tmin, tmax]`.
    pub fn raycast(&self, o: DVec3, d: DVec3, tmax: f64) -> Option<f64> {
        // s(t) = ray z − plane(ray xy) is linear in t.
        let s0 = o.z - self.plane(o.x, o.y);
        let s1 = d.z - self.slope[0] * d.x - self.slope[1] * d.y;
        if self.is_planar() {
            if s1 >= 0.0 || s0 <= 0.0 {
                return if s0 <= 0.0 && s0 > -1e-9 {
                    Some(0.0)
                } else {
                    None
                };
            }
            let t = -s0 / s1;
            return (t <= tmax).then_some(t);
        }
        // The ray can meet the ground only where rel_min ≤ s(t) ≤ rel_max.
        let (ta, tb) = if s1.abs() < 1e-12 {
            if s0 < self.rel_min || s0 > self.rel_max {
                return None;
            }
            (0.0, tmax)
        } else {
            let t1 = (self.rel_max - s0) / s1;
            let t2 = (self.rel_min - s0) / s1;
            (t1.min(t2).max(0.0), t1.max(t2).min(tmax))
        };
        if ta > tb {
            return None;
        }
        let f = |t: f64| {
            let p = o + d * t;
            (s0 + s1 * t) - self.relief(p.x, p.y)
        };
        let mut t0 = ta;
        let mut f0 = f(t0);
        if f0 <= 0.0 {
            return Some(t0);
        }
        // f falls at most at this rate along the ray
        let rate = self.lipschitz.map(|l| s1.abs() + l);
        while t0 < tb {
            // a lattice cell the ray stays above throughout is skipped whole
            if let Some((t_exit, bound)) = self.cell_span(o, d, t0) {
                let te = t_exit.min(tb);
                if te > t0 && (s0 + s1 * t0).min(s0 + s1 * te) > bound {
                    t0 = te;
                    f0 = f(t0);
                    if f0 <= 0.0 {
                        return Some(t0);
                    }
                    continue;
                }
            }
            let step = match rate {
                Some(r) if r > 0.0 => (f0 / r).clamp(MARCH_STEP, MARCH_STEP_MAX),
                _ => MARCH_STEP,
            };
            let t1 = (t0 + step).min(tb);
            let f1 = f(t1);
            if f1 <= 0.0 {
                // Illinois regula falsi to the precision the fixed step's bisection had
                // (≈ 0.04 mm): a handful of relief evaluations instead of 10–14
                let (mut lo, mut hi) = (t0, t1);
                let (mut flo, mut fhi) = (f0, f1);
                let mut side = 0i8;
                for _ in 0..40 {
                    if hi - lo <= MARCH_STEP / 1024.0 {
                        break;
                    }
                    let m = if flo - fhi > 0.0 {
                        (lo + (hi - lo) * flo / (flo - fhi)).clamp(lo, hi)
                    } else {
                        0.5 * (lo + hi)
                    };
                    let fm = f(m);
                    if fm > 0.0 {
                        lo = m;
                        flo = fm;
                        if side == 1 {
                            fhi *= 0.5;
                        }
                        side = 1;
                    } else {
                        hi = m;
                        fhi = fm;
                        if side == -1 {
                            flo *= 0.5;
                        }
                        side = -1;
                    }
                    // a root pinned to one end: close the bracket from that end
                    if hi - lo > MARCH_STEP / 1024.0 && (fm.abs() < 1e-9) {
                        return Some(m);
                    }
                }
                return Some(0.5 * (lo + hi));
            }
            t0 = t1;
            f0 = f1;
        }
        None
    }
}

impl Terrain {
    /// The lattice cell under the ray's point at `t`: the ray parameter where the ray's x–y
    /// track leaves it, and the cell's relief bound. `None` outside the lattice.
    fn cell_span(&self, o: DVec3, d: DVec3, t: f64) -> Option<(f64, f64)> {
        if self.cell_max.is_empty() {
            return None;
        }
        let a = &self.area;
        let (x, y) = (o.x + d.x * t, o.y + d.y * t);
        let u = (x - a.min[0]) / self.cell;
        let v = (y - a.min[1]) / self.cell;
        if !(u >= 0.0 && v >= 0.0) {
            return None;
        }
        let (i, j) = (u as usize, v as usize);
        if i >= self.nx - 1 || j >= self.ny - 1 {
            return None;
        }
        let exit = |o: f64, d: f64, lo: f64| {
            if d > 0.0 {
                (lo + self.cell - o) / d
            } else if d < 0.0 {
                (lo - o) / d
            } else {
                f64::INFINITY
            }
        };
        let tx = exit(o.x, d.x, a.min[0] + i as f64 * self.cell);
        let ty = exit(o.y, d.y, a.min[1] + j as f64 * self.cell);
        Some((tx.min(ty), self.cell_max[j * (self.nx - 1) + i]))
    }
}

fn seg_dist(x: f64, y: f64, a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((x - a[0]) * dx + (y - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((x - a[0] - t * dx).powi(2) + (y - a[1] - t * dy).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Bump;
    use proptest::prelude::*;

    fn area() -> Area {
        Area {
            min: [-10.0, -10.0],
            max: [10.0, 10.0],
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(1024))]
        /// The marcher's long steps and skipped cells never miss a crossing the fixed 4 cm
        /// march would have found: against a brute march in 5 mm steps (rough ground with
        /// bumps, shallow LiDAR-like rays) its hit is never before the first crossing, and if
        /// it is after it, the ray was below the ground there for less than two fixed steps
        /// (a graze the fixed march may miss as well).
        #[test]
        fn long_steps_find_the_first_crossing(ox in -9.0f64..9.0, oy in -9.0f64..9.0,
                                              az in 0.0f64..std::f64::consts::TAU,
                                              el in -0.08f64..-0.001, seed in 0u64..200,
                                              rough in 0.0f64..0.1, wl in 0.4f64..1.5) {
            let spec = TerrainSpec {
                roughness: rough,
                roughness_wavelength: wl,
                seed,
                slope: [0.03, -0.02],
                bumps: vec![Bump { center: [1.0, 1.0], radius: 2.0, height: 0.3 },
                            Bump { center: [-3.0, 2.0], radius: 1.0, height: -0.15 }],
                ..Default::default()
            };
            let t = Terrain::new(&spec, area());
            let o = DVec3::new(ox, oy, 0.25 + t.height(ox, oy));
            let d = DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let got = t.raycast(o, d, 40.0);
            let f = |s: f64| { let p = o + d * s; p.z - t.height(p.x, p.y) };
            // the brute march's crossings as (entry, exit) intervals below the ground
            let mut dips: Vec<(f64, f64)> = Vec::new();
            let mut s = 0.0;
            let mut inside: Option<f64> = None;
            while s <= 40.0 {
                match (f(s) <= 0.0, inside) {
                    (true, None) => inside = Some(s),
                    (false, Some(a)) => { dips.push((a, s)); inside = None; }
                    _ => {}
                }
                s += 0.005;
            }
            if let Some(a) = inside { dips.push((a, f64::INFINITY)); }
            match got {
                None => {
                    for (a, b) in &dips {
                        prop_assert!(b - a < 2.0 * MARCH_STEP, "missed a dip {a}..{b}");
                    }
                }
                Some(g) => {
                    let k = dips.iter().position(|(a, b)| g >= a - 0.01 && g <= b + 0.01);
                    prop_assert!(k.is_some(), "hit {g} in no dip of {dips:?}");
                    for (a, b) in &dips[..k.unwrap_or(0)] {
                        prop_assert!(b - a < 2.0 * MARCH_STEP, "skipped the dip {a}..{b} for {g}");
                    }
                }
            }
        }

        #[test]
        fn march_lands_on_the_surface(ox in -5.0f64..5.0, oy in -5.0f64..5.0, az in 0.0f64..std::f64::consts::TAU,
                                      el in -1.2f64..-0.05, seed in 0u64..50) {
            let spec = TerrainSpec { roughness: 0.1, seed, bumps: vec![Bump { center: [1.0, 1.0], radius: 2.0, height: 0.3 }], ..Default::default() };
            let t = Terrain::new(&spec, area());
            let o = DVec3::new(ox, oy, 1.0);
            let d = DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            if let Some(tt) = t.raycast(o, d, 100.0) {
                let p = o + d * tt;
                prop_assert!((p.z - t.height(p.x, p.y)).abs() < 2e-3, "{} vs {}", p.z, t.height(p.x, p.y));
            }
        }
    }

    #[test]
    fn plane_hit_is_exact() {
        let spec = TerrainSpec {
            slope: [0.1, 0.0],
            ..Default::default()
        };
        let t = Terrain::new(&spec, area());
        let o = DVec3::new(0.0, 0.0, 2.0);
        let hit = t.raycast(o, DVec3::new(0.0, 0.0, -1.0), 10.0);
        assert_eq!(hit, Some(2.0));
        assert!((t.height(5.0, 3.0) - 0.5).abs() < 1e-12);
        assert!(t.raycast(o, DVec3::new(0.0, 0.0, 1.0), 10.0).is_none());
    }
}
