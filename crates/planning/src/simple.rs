//! The original system's bypass planner.
//!
//! Draw the straight line to the goal; where it crosses an obstacle (inflated by the vehicle's
//! circumradius plus a clearance), take the midpoint of the crossing chord and push it sideways,
//! perpendicular to the line, until it is outside every obstacle; recurse on both halves. It
//! suits a few analytic obstacles (cylinders, spheres, blocks). Among many small voxels the
//! pushed points land in other obstacles and it cycles: it then gives up with
//! [`PlanError::GaveUp`] instead of looping.
use crate::{xy_length, PlanError};
use lidarnav_collision::{CollisionChecker, OccupancyGrid, Vehicle};
use lidarnav_core::Pose2;
use serde::{Deserialize, Serialize};

/// An obstacle of the simple planner's world.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Obstacle {
    /// Vertical cylinder, axis at `(x, y)`, from `z0` to `z1`.
    Cylinder {
        x: f64,
        y: f64,
        radius: f64,
        z0: f64,
        z1: f64,
    },
    Sphere {
        x: f64,
        y: f64,
        z: f64,
        radius: f64,
    },
    /// Axis-aligned block.
    Block {
        min: [f64; 3],
        max: [f64; 3],
    },
}

/// A 2-D footprint of an obstacle at the vehicle's height, already inflated.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Shape {
    Disk {
        x: f64,
        y: f64,
        r: f64,
    },
    Rect {
        x0: f64,
        y0: f64,
        x1: f64,
        y1: f64,
        infl: f64,
    },
}

impl Shape {
    /// Whether the point is strictly inside.
    fn inside(&self, px: f64, py: f64) -> bool {
        match *self {
            Shape::Disk { x, y, r } => (px - x).hypot(py - y) < r,
            Shape::Rect {
                x0,
                y0,
                x1,
                y1,
                infl,
            } => {
                let dx = (x0 - px).max(px - x1).max(0.0);
                let dy = (y0 - py).max(py - y1).max(0.0);
                dx.hypot(dy) < infl
            }
        }
    }
    fn centre(&self) -> (f64, f64) {
        match *self {
            Shape::Disk { x, y, .. } => (x, y),
            Shape::Rect { x0, y0, x1, y1, .. } => ((x0 + x1) / 2.0, (y0 + y1) / 2.0),
        }
    }
    /// The chord `[t_in, t_out]` of segment `a → b` inside the shape (sampled finely for
    /// rectangles with rounded corners, exact for disks).
    fn chord(&self, a: (f64, f64), b: (f64, f64)) -> Option<(f64, f64)> {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        match *self {
            Shape::Disk { x, y, r } => {
                let (fx, fy) = (a.0 - x, a.1 - y);
                let qa = dx * dx + dy * dy;
                if qa == 0.0 {
                    return None;
                }
                let qb = 2.0 * (fx * dx + fy * dy);
                let qc = fx * fx + fy * fy - r * r;
                let disc = qb * qb - 4.0 * qa * qc;
                if disc <= 0.0 {
                    return None;
                }
                let t0 = (-qb - disc.sqrt()) / (2.0 * qa);
                let t1 = (-qb + disc.sqrt()) / (2.0 * qa);
                let (t0, t1) = (t0.max(0.0), t1.min(1.0));
                (t0 < t1).then_some((t0, t1))
            }
            Shape::Rect { .. } => {
                let len = dx.hypot(dy);
                let n = ((len / 0.01).ceil() as usize).clamp(2, 100_000);
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for k in 0..=n {
                    let t = k as f64 / n as f64;
                    if self.inside(a.0 + dx * t, a.1 + dy * t) {
                        lo = lo.min(t);
                        hi = hi.max(t);
                    }
                }
                (lo <= hi).then_some((lo, hi))
            }
        }
    }
}

/// Settings of the simple planner.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimpleConfig {
    /// Extra distance kept from obstacles beyond the vehicle's circumradius, metres.
    pub clearance: f64,
    /// Most waypoints before giving up.
    pub max_waypoints: usize,
    /// Most pushes of one midpoint before giving up.
    pub max_pushes: usize,
}

impl Default for SimpleConfig {
    fn default() -> Self {
        SimpleConfig {
            clearance: 0.05,
            max_waypoints: 64,
            max_pushes: 50,
        }
    }
}

/// The obstacles of a grid at the vehicle's height, one block per blocked voxel (what the
/// original did with an octree's leaves).
pub fn voxel_obstacles(grid: &OccupancyGrid, vehicle: &Vehicle) -> Vec<Obstacle> {
    let res = grid.resolution();
    let zlo = vehicle.z - vehicle.height / 2.0;
    let zhi = vehicle.z + vehicle.height / 2.0;
    grid.occupied()
        .filter(|v| {
            let z0 = f64::from(v[2]) * res;
            z0 <= zhi && z0 + res >= zlo
        })
        .map(|v| Obstacle::Block {
            min: [0, 1, 2].map(|a| f64::from(v[a]) * res),
            max: [0, 1, 2].map(|a| f64::from(v[a]) * res + res),
        })
        .collect()
}

fn shapes(obstacles: &[Obstacle], vehicle: &Vehicle, clearance: f64) -> Vec<Shape> {
    let zlo = vehicle.z - vehicle.height / 2.0;
    let zhi = vehicle.z + vehicle.height / 2.0;
    let infl = vehicle.reach() + clearance;
    obstacles
        .iter()
        .filter_map(|o| match *o {
            Obstacle::Cylinder {
                x,
                y,
                radius,
                z0,
                z1,
            } => (z0 <= zhi && z1 >= zlo).then_some(Shape::Disk {
                x,
                y,
                r: radius + infl,
            }),
            Obstacle::Sphere { x, y, z, radius } => {
                let dz = (z - zhi).max(zlo - z).max(0.0);
                (dz <= radius).then(|| Shape::Disk {
                    x,
                    y,
                    r: (radius * radius - dz * dz).sqrt() + infl,
                })
            }
            Obstacle::Block { min, max } => {
                (min[2] <= zhi && max[2] >= zlo).then_some(Shape::Rect {
                    x0: min[0],
                    y0: min[1],
                    x1: max[0],
                    y1: max[1],
                    infl,
                })
            }
        })
        .collect()
}

/// Plans with the bypass rule. Waypoint yaws face the next waypoint. With a `checker`, every
/// motion of the result is re-checked exactly (turning on the spot at the waypoints included).
pub fn plan_simple(
    obstacles: &[Obstacle],
    vehicle: &Vehicle,
    start: Pose2,
    goal: (f64, f64),
    cfg: &SimpleConfig,
    checker: Option<&CollisionChecker>,
) -> Result<Vec<Pose2>, PlanError> {
    let sh = shapes(obstacles, vehicle, cfg.clearance);
    let blocked = |x: f64, y: f64| sh.iter().any(|s| s.inside(x, y));
    if blocked(start.x, start.y) {
        return Err(PlanError::StartInCollision(start));
    }
    if blocked(goal.0, goal.1) {
        return Err(PlanError::GoalInCollision(crate::Goal {
            x: goal.0,
            y: goal.1,
            radius: 0.0,
        }));
    }
    let mut pts: Vec<(f64, f64)> = vec![(start.x, start.y), goal];
    let mut k = 0;
    let mut pushes_total = 0usize;
    while k + 1 < pts.len() {
        if pts.len() > cfg.max_waypoints {
            return Err(PlanError::GaveUp(format!(
                "{} waypoints after {pushes_total} pushes among {} obstacles: it cycles",
                pts.len(),
                sh.len()
            )));
        }
        let (a, b) = (pts[k], pts[k + 1]);
        // first obstacle crossed
        let mut first: Option<(f64, f64, usize)> = None;
        for (i, s) in sh.iter().enumerate() {
            if let Some((t0, t1)) = s.chord(a, b) {
                if first.is_none_or(|f| t0 < f.0) {
                    first = Some((t0, t1, i));
                }
            }
        }
        let Some((t0, t1, i)) = first else {
            k += 1;
            continue;
        };
        let tm = 0.5 * (t0 + t1);
        let (mx, my) = (a.0 + (b.0 - a.0) * tm, a.1 + (b.1 - a.1) * tm);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len = dx.hypot(dy).max(1e-12);
        let (mut nx, mut ny) = (-dy / len, dx / len);
        let (cx, cy) = sh[i].centre();
        if (mx - cx) * nx + (my - cy) * ny < 0.0 {
            nx = -nx;
            ny = -ny;
        }
        // push out along the normal until free of every obstacle
        let mut step = 0.1;
        let mut dist = step;
        let mut pushes = 0;
        let w = loop {
            let (wx, wy) = (mx + nx * dist, my + ny * dist);
            if !blocked(wx, wy) {
                break (wx, wy);
            }
            pushes += 1;
            pushes_total += 1;
            if pushes > cfg.max_pushes {
                return Err(PlanError::GaveUp(format!(
                    "midpoint ({mx:.2}, {my:.2}) still inside obstacles after {pushes} pushes"
                )));
            }
            dist += step;
            step *= 1.2;
        };
        if pts.iter().any(|p| (p.0 - w.0).hypot(p.1 - w.1) < 1e-6) {
            return Err(PlanError::GaveUp(format!(
                "waypoint ({:.2}, {:.2}) repeats: it cycles",
                w.0, w.1
            )));
        }
        pts.insert(k + 1, w);
    }
    let mut out: Vec<Pose2> = Vec::with_capacity(pts.len() * 2);
    for (n, p) in pts.iter().enumerate() {
        let yaw_in = if n > 0 {
            (p.1 - pts[n - 1].1).atan2(p.0 - pts[n - 1].0)
        } else {
            start.yaw
        };
        out.push(Pose2::new(p.0, p.1, yaw_in));
        if n + 1 < pts.len() {
            let yaw_out = (pts[n + 1].1 - p.1).atan2(pts[n + 1].0 - p.0);
            if (yaw_out - yaw_in).abs() > 1e-12 {
                out.push(Pose2::new(p.0, p.1, yaw_out));
            }
        }
    }
    if let Some(c) = checker {
        for (s, w) in out.windows(2).enumerate() {
            if c.motion_collides(w[0], w[1]) {
                return Err(PlanError::GaveUp(format!(
                    "segment {s} of the bypass path collides under the exact check"
                )));
            }
        }
    }
    let _ = xy_length(&out);
    Ok(out)
}
