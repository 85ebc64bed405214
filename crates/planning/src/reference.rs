//! Near-optimal reference lengths: Lazy Theta* on a fine grid for a disk robot.
//!
//! The same construction as the OMPL reference data (`park_pairs.txt`, `Lcirc`): a disk of the
//! vehicle's circumradius, inflated by `h·√2/2` so that any cell centre the path passes
//! through keeps the disk free, searched any-angle with Lazy Theta* (Nash, Koenig & Tovey
//! 2010) at cell size `h`. A disk path is feasible for the box at any yaw, so the length is an
//! upper bound on the shortest box path, and close to it where clearance is not tight.
use lidarnav_collision::CollisionChecker;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// A fine grid of cells that a disk of radius `r` centred in them would collide in.
pub struct DiskGrid {
    h: f64,
    x0: f64,
    y0: f64,
    nx: usize,
    ny: usize,
    blocked: Vec<bool>,
}

impl DiskGrid {
    /// Builds the grid over `[xmin, xmax] × [ymin, ymax]` from the checker's blocked columns
    /// (at its vehicle's height layers), for a disk of radius `r` and cell size `h`.
    pub fn new(checker: &CollisionChecker, bounds: crate::Bounds, r: f64, h: f64) -> Self {
        let nx = ((bounds.xmax - bounds.xmin) / h).ceil().max(1.0) as usize;
        let ny = ((bounds.ymax - bounds.ymin) / h).ceil().max(1.0) as usize;
        let mut blocked = vec![false; nx * ny];
        let res = checker.grid().resolution();
        let infl = r + h * std::f64::consts::SQRT_2 / 2.0;
        let (i0, i1) = (
            ((bounds.xmin - infl) / res).floor() as i32 - 1,
            ((bounds.xmax + infl) / res).ceil() as i32 + 1,
        );
        let (j0, j1) = (
            ((bounds.ymin - infl) / res).floor() as i32 - 1,
            ((bounds.ymax + infl) / res).ceil() as i32 + 1,
        );
        for j in j0..=j1 {
            for i in i0..=i1 {
                if !checker.column_blocks(i, j) {
                    continue;
                }
                let (sx0, sy0) = (f64::from(i) * res, f64::from(j) * res);
                let (sx1, sy1) = (sx0 + res, sy0 + res);
                let ca = (((sx0 - infl - bounds.xmin) / h).floor().max(0.0)) as usize;
                let cb = (((sx1 + infl - bounds.xmin) / h).ceil().max(0.0) as usize).min(nx);
                let ra = (((sy0 - infl - bounds.ymin) / h).floor().max(0.0)) as usize;
                let rb = (((sy1 + infl - bounds.ymin) / h).ceil().max(0.0) as usize).min(ny);
                for cy in ra..rb {
                    let py = bounds.ymin + (cy as f64 + 0.5) * h;
                    for cx in ca..cb {
                        let px = bounds.xmin + (cx as f64 + 0.5) * h;
                        let dx = (sx0 - px).max(px - sx1).max(0.0);
                        let dy = (sy0 - py).max(py - sy1).max(0.0);
                        if dx.hypot(dy) <= infl {
                            blocked[cy * nx + cx] = true;
                        }
                    }
                }
            }
        }
        DiskGrid {
            h,
            x0: bounds.xmin,
            y0: bounds.ymin,
            nx,
            ny,
            blocked,
        }
    }

    fn cell_of(&self, x: f64, y: f64) -> Option<usize> {
        let cx = ((x - self.x0) / self.h).floor();
        let cy = ((y - self.y0) / self.h).floor();
        if cx < 0.0 || cy < 0.0 || cx as usize >= self.nx || cy as usize >= self.ny {
            return None;
        }
        Some(cy as usize * self.nx + cx as usize)
    }

    fn centre(&self, c: usize) -> (f64, f64) {
        (
            self.x0 + ((c % self.nx) as f64 + 0.5) * self.h,
            self.y0 + ((c / self.nx) as f64 + 0.5) * self.h,
        )
    }

    /// Whether the segment between two points crosses only free cells (sampled at h/4, cells
    /// touched at a sample's corner neighbourhood included).
    fn line_of_sight(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let n = ((len / (self.h * 0.25)).ceil() as usize).max(1);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            match self.cell_of(a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t) {
                Some(c) if !self.blocked[c] => {}
                _ => return false,
            }
        }
        true
    }

    /// Length of the any-angle shortest path from `s` to `g`, `None` when blocked or
    /// unreachable.
    pub fn shortest(&self, s: (f64, f64), g: (f64, f64)) -> Option<f64> {
        let sc = self.cell_of(s.0, s.1)?;
        let gc = self.cell_of(g.0, g.1)?;
        if self.blocked[sc] || self.blocked[gc] {
            return None;
        }
        let pos = |c: usize| -> (f64, f64) {
            if c == sc {
                s
            } else if c == gc {
                g
            } else {
                self.centre(c)
            }
        };
        let dist = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).hypot(a.1 - b.1);
        let n = self.nx * self.ny;
        let mut gval = vec![f64::INFINITY; n];
        let mut parent = vec![u32::MAX; n];
        let mut closed = vec![false; n];
        let mut open = BinaryHeap::new();
        gval[sc] = 0.0;
        parent[sc] = sc as u32;
        open.push(Item(dist(s, g), sc));
        while let Some(Item(f, c)) = open.pop() {
            if closed[c] {
                continue;
            }
            if f > gval[c] + dist(pos(c), g) + 1e-9 {
                continue;
            }
            // Lazy Theta*: verify the assumed line of sight now
            let p = parent[c] as usize;
            if p != c && !self.line_of_sight(pos(p), pos(c)) {
                let (mut bg, mut bp) = (f64::INFINITY, u32::MAX);
                for nb in self.neighbours(c) {
                    if closed[nb] {
                        let v = gval[nb] + dist(pos(nb), pos(c));
                        if v < bg {
                            bg = v;
                            bp = nb as u32;
                        }
                    }
                }
                if bp == u32::MAX {
                    continue;
                }
                gval[c] = bg;
                parent[c] = bp;
            }
            if c == gc {
                return Some(gval[c]);
            }
            closed[c] = true;
            let pc = parent[c] as usize;
            for nb in self.neighbours(c) {
                if closed[nb] || self.blocked[nb] {
                    continue;
                }
                let v = gval[pc] + dist(pos(pc), pos(nb));
                if v < gval[nb] {
                    gval[nb] = v;
                    parent[nb] = pc as u32;
                    open.push(Item(v + dist(pos(nb), g), nb));
                }
            }
        }
        None
    }

    fn neighbours(&self, c: usize) -> impl Iterator<Item = usize> + '_ {
        let (cx, cy) = ((c % self.nx) as i64, (c / self.nx) as i64);
        let (nx, ny) = (self.nx as i64, self.ny as i64);
        (-1i64..=1)
            .flat_map(move |dy| (-1i64..=1).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| dx != 0 || dy != 0)
            .filter_map(move |(dx, dy)| {
                let (x, y) = (cx + dx, cy + dy);
                (x >= 0 && y >= 0 && x < nx && y < ny).then(|| (y * nx + x) as usize)
            })
    }
}

#[derive(PartialEq)]
struct Item(f64, usize);
impl Eq for Item {}
impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}
