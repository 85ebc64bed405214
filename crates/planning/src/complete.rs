//! A complete search over the collision grid at the map's resolution: decides whether a goal
//! can be reached in the known map, names what occupies a goal that cannot be, and finds a
//! path when one exists (nav2's Smac planners search a 2-D grid and a state lattice over
//! `(x, y, heading)` the same way).
//!
//! Three answers, each sound in its own direction ([`Reach`]):
//! - **the goal is occupied** ([`Reach::GoalOccupied`]): no pose of the reference point in the
//!   goal disk is free at any of 16 headings on a grid of half the map's resolution; the
//!   blocking voxels within reach of the disk are named ([`GoalBlock`]).
//! - **no path exists** ([`Reach::NoPath`]), by one of two proofs. The *footprint relaxation*
//!   ([`NoPathProof::Footprint`]): a breadth-first search over the box centre's positions on a
//!   grid of a quarter of the map's resolution, where a cell is blocked only when every point
//!   of it has a blocking column within the radius of the box's inscribed circle. Every free
//!   pose of the box has its inscribed circle free, so when this search cannot reach the goal
//!   disk no motion of the box reaches it, at any yaw. The *lattice*
//!   ([`NoPathProof::Lattice`]): A* over `(x, y, heading)` at the map's resolution with 16
//!   headings (the directions of the lattice vectors (1,0), (2,1), (1,1), (1,2), …), moving
//!   straight ahead to the next lattice point along the heading or turning in place by one
//!   heading, then, when it exhausts every state it can reach, the same at half the map's
//!   resolution (a passage whose free band for the box falls between two rows of the first);
//!   when that is exhausted too, no path exists at that resolution — a statement about the
//!   lattice, weaker than the relaxation's (a passage with less than half a map cell of room
//!   for the box may remain), and said so.
//! - **a path** ([`Reach::Path`]): the lattice's, shortened by exact shortcuts; every motion of
//!   it (consecutive poses, straight with yaw along the shorter arc) is free under the exact
//!   swept check.
//!
//! What neither decides within [`CompleteConfig::max_expansions`] is [`Reach::Undecided`]:
//! then a path may exist, and a larger budget may find it. No I/O, no clock: a pure function
//! of its inputs.
use crate::{xy_length, Bounds, Goal, PlanError};
use lidarnav_collision::CollisionChecker;
use lidarnav_core::geom::wrap_angle;
use lidarnav_core::Pose2;
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap, VecDeque};

/// The 16 lattice directions, counter-clockwise from +x (their headings are not evenly
/// spaced: atan(1/2) = 26.6°, 45°, 63.4°, …).
const DIRS: [(i32, i32); 16] = [
    (1, 0),
    (2, 1),
    (1, 1),
    (1, 2),
    (0, 1),
    (-1, 2),
    (-1, 1),
    (-2, 1),
    (-1, 0),
    (-2, -1),
    (-1, -1),
    (-1, -2),
    (0, -1),
    (1, -2),
    (1, -1),
    (2, -1),
];
const HEADINGS: usize = DIRS.len();

/// Settings of the complete search.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompleteConfig {
    /// Where the reference point may go (as RRT*'s sampling bounds).
    pub bounds: Bounds,
    /// Lattice states expanded before the search gives up undecided.
    pub max_expansions: usize,
    /// Cost of a radian of turning in place, m (RRT*'s straight-edge yaw weight).
    pub yaw_weight: f64,
    /// Extra cost of each turn in place, m (keeps the path from zig-zagging between headings).
    pub turn_penalty: f64,
}

impl CompleteConfig {
    /// Defaults within `bounds`: 200 000 expansions, yaw weight 0.1, turn penalty 0.05 m.
    pub fn new(bounds: Bounds) -> Self {
        CompleteConfig {
            bounds,
            max_expansions: 200_000,
            yaw_weight: 0.1,
            turn_penalty: 0.05,
        }
    }
}

/// What occupies a goal: the blocking voxel columns (in the vehicle's height layers of the
/// checked view) that a box with its reference point in the goal disk could touch.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GoalBlock {
    /// Blocking columns within `within_m` of the goal's centre.
    pub voxels: usize,
    /// Their mean centre (x, y), m.
    pub centre: [f64; 2],
    /// The centre of the one nearest to the goal's centre, m.
    pub nearest: [f64; 2],
    /// The radius searched: the goal radius plus the vehicle's reach, m.
    pub within_m: f64,
}

/// How a [`Reach::NoPath`] was decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoPathProof {
    /// Not even the box's inscribed circle can reach the goal disk (at any yaw).
    Footprint,
    /// The lattice searches exhausted every state they can reach (16 headings, at the map's
    /// resolution and at half of it).
    Lattice,
}

/// The answer of the complete search.
#[derive(Clone, Debug, PartialEq)]
pub enum Reach {
    /// A free path: poses joined by straight motions with yaw along the shorter arc.
    Path {
        poses: Vec<Pose2>,
        length_xy: f64,
        expansions: usize,
    },
    /// Every pose of the goal disk collides.
    GoalOccupied(GoalBlock),
    /// No path reaches the goal disk in this map; `explored`: cells or states searched.
    NoPath { proof: NoPathProof, explored: usize },
    /// The budget ran out before the search could decide.
    Undecided { expansions: usize },
}

/// The blocking columns a box with its reference point in the goal disk could touch (within
/// the goal radius plus the vehicle's reach of its centre).
pub fn goal_blockers(checker: &CollisionChecker, goal: &Goal) -> GoalBlock {
    let res = checker.grid().resolution();
    let within = goal.radius + checker.vehicle().reach();
    let lo = |v: f64| ((v - within) / res).floor() as i32;
    let hi = |v: f64| ((v + within) / res).floor() as i32;
    let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
    let mut nearest = ([goal.x, goal.y], f64::INFINITY);
    for j in lo(goal.y)..=hi(goal.y) {
        for i in lo(goal.x)..=hi(goal.x) {
            let (x0, y0) = (f64::from(i) * res, f64::from(j) * res);
            // distance from the goal's centre to the column's square
            let dx = (x0 - goal.x).max(goal.x - (x0 + res)).max(0.0);
            let dy = (y0 - goal.y).max(goal.y - (y0 + res)).max(0.0);
            let d = dx.hypot(dy);
            if d > within || !checker.column_blocks(i, j) {
                continue;
            }
            let c = [x0 + res / 2.0, y0 + res / 2.0];
            n += 1;
            sx += c[0];
            sy += c[1];
            if d < nearest.1 {
                nearest = (c, d);
            }
        }
    }
    let centre = if n > 0 {
        [sx / n as f64, sy / n as f64]
    } else {
        [goal.x, goal.y]
    };
    GoalBlock {
        voxels: n,
        centre,
        nearest: nearest.0,
        within_m: within,
    }
}

/// Whether some pose with its reference point in the goal disk is free: positions on a grid of
/// half the map's resolution (and the centre), each at 16 headings.
pub fn goal_has_free_pose(checker: &CollisionChecker, goal: &Goal) -> bool {
    nearest_free_position(checker, [goal.x, goal.y], goal.radius).is_some()
}

/// The free pose nearest to `at` within `radius` (positions on a grid of half the map's
/// resolution, nearest first, each at 16 headings): where a goal on an obstacle can move.
pub fn nearest_free_position(
    checker: &CollisionChecker,
    at: [f64; 2],
    radius: f64,
) -> Option<Pose2> {
    let step = checker.grid().resolution() / 2.0;
    let n = (radius / step).floor() as i32;
    let mut cands: Vec<(f64, f64, f64)> = Vec::new();
    for j in -n..=n {
        for i in -n..=n {
            let (dx, dy) = (f64::from(i) * step, f64::from(j) * step);
            let d = dx.hypot(dy);
            if d <= radius {
                cands.push((d, at[0] + dx, at[1] + dy));
            }
        }
    }
    cands.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (_, x, y) in cands {
        for k in 0..HEADINGS {
            let p = Pose2::new(x, y, heading(k));
            if !checker.collides(p) {
                return Some(p);
            }
        }
    }
    None
}

fn heading(k: usize) -> f64 {
    let (dx, dy) = DIRS[k % HEADINGS];
    f64::from(dy).atan2(f64::from(dx))
}

/// Decides whether the goal disk can be reached from `start` (see the module's doc).
///
/// Errors: the start collides, a setting or pose is not finite.
pub fn search_complete(
    checker: &CollisionChecker,
    start: Pose2,
    goal: Goal,
    cfg: &CompleteConfig,
) -> Result<Reach, PlanError> {
    let b = cfg.bounds;
    if ![start.x, start.y, start.yaw, goal.x, goal.y, goal.radius]
        .iter()
        .all(|v| v.is_finite())
        || goal.radius < 0.0
    {
        return Err(PlanError::BadConfig("start and goal must be finite".into()));
    }
    if !(b.xmin < b.xmax && b.ymin < b.ymax && b.area().is_finite()) {
        return Err(PlanError::BadConfig(format!("bounds {b:?}")));
    }
    let non_negative = |v: f64| v.is_finite() && v >= 0.0;
    if !(non_negative(cfg.yaw_weight) && non_negative(cfg.turn_penalty)) {
        return Err(PlanError::BadConfig(
            "yaw weight and turn penalty ≥ 0".into(),
        ));
    }
    if checker.collides(start) {
        return Err(PlanError::StartInCollision(start));
    }
    if goal.contains(&start) {
        return Ok(Reach::Path {
            poses: vec![start, start],
            length_xy: 0.0,
            expansions: 0,
        });
    }
    if !goal_has_free_pose(checker, &goal) {
        return Ok(Reach::GoalOccupied(goal_blockers(checker, &goal)));
    }
    if let Some(explored) = footprint_unreachable(checker, start, &goal, &b) {
        return Ok(Reach::NoPath {
            proof: NoPathProof::Footprint,
            explored,
        });
    }
    // the map's resolution first; a passage whose free band for the box centre falls
    // between two lattice rows needs the finer lattice, with what is left of the budget
    let res = checker.grid().resolution();
    let first = lattice(checker, start, &goal, cfg, res, cfg.max_expansions);
    let Reach::NoPath { explored, .. } = first else {
        return Ok(first);
    };
    let left = cfg.max_expansions.saturating_sub(explored);
    Ok(match lattice(checker, start, &goal, cfg, res / 2.0, left) {
        Reach::NoPath { explored: e2, .. } => Reach::NoPath {
            proof: NoPathProof::Lattice,
            explored: explored + e2,
        },
        Reach::Path {
            poses,
            length_xy,
            expansions,
        } => Reach::Path {
            poses,
            length_xy,
            expansions: explored + expansions,
        },
        Reach::Undecided { expansions } => Reach::Undecided {
            expansions: explored + expansions,
        },
        other => other,
    })
}

/// The footprint relaxation: `Some(cells searched)` when not even the box's inscribed circle
/// can reach the goal disk (a proof that no path exists), `None` when it can.
fn footprint_unreachable(
    checker: &CollisionChecker,
    start: Pose2,
    goal: &Goal,
    b: &Bounds,
) -> Option<usize> {
    let v = checker.vehicle();
    let res = checker.grid().resolution();
    let h = res / 4.0;
    let off = v.offset[0].hypot(v.offset[1]);
    let (hx, hy) = v.half_xy();
    let r_in = hx.min(hy);
    // a cell is surely blocked when its centre lies within this of a blocking column: every
    // point of the cell then lies within r_in of it
    let thr = r_in - h * std::f64::consts::FRAC_1_SQRT_2 - 1e-9;
    // the box centres of reference points within the bounds
    let (x0, y0) = (b.xmin - off - h, b.ymin - off - h);
    let nx = (((b.xmax + off + h) - x0) / h).ceil() as usize + 1;
    let ny = (((b.ymax + off + h) - y0) / h).ceil() as usize + 1;
    let mut blocked = vec![false; nx * ny];
    if thr > 0.0 {
        let col = |v: f64| (v / res).floor() as i32;
        let reach = thr + res;
        for cj in col(y0 - reach)..=col(y0 + ny as f64 * h + reach) {
            for ci in col(x0 - reach)..=col(x0 + nx as f64 * h + reach) {
                if !checker.column_blocks(ci, cj) {
                    continue;
                }
                let (sx0, sy0) = (f64::from(ci) * res, f64::from(cj) * res);
                let fi = |x: f64| ((x - x0) / h).floor().clamp(0.0, nx as f64 - 1.0) as usize;
                let fj = |y: f64| ((y - y0) / h).floor().clamp(0.0, ny as f64 - 1.0) as usize;
                for fy in fj(sy0 - thr)..=fj(sy0 + res + thr) {
                    let cy = y0 + (fy as f64 + 0.5) * h;
                    let dy = (sy0 - cy).max(cy - (sy0 + res)).max(0.0);
                    for fx in fi(sx0 - thr)..=fi(sx0 + res + thr) {
                        let cx = x0 + (fx as f64 + 0.5) * h;
                        let dx = (sx0 - cx).max(cx - (sx0 + res)).max(0.0);
                        if dx.hypot(dy) <= thr {
                            blocked[fy * nx + fx] = true;
                        }
                    }
                }
            }
        }
    }
    // goal cells: their square meets the disk of box centres of the goal's reference points
    let big = goal.radius + off;
    let is_goal = |fx: usize, fy: usize| {
        let (cx0, cy0) = (x0 + fx as f64 * h, y0 + fy as f64 * h);
        let dx = (cx0 - goal.x).max(goal.x - (cx0 + h)).max(0.0);
        let dy = (cy0 - goal.y).max(goal.y - (cy0 + h)).max(0.0);
        dx.hypot(dy) <= big
    };
    let s = v.box_pose(start);
    let sx = ((s.x - x0) / h).floor();
    let sy = ((s.y - y0) / h).floor();
    if !(sx >= 0.0 && sy >= 0.0 && (sx as usize) < nx && (sy as usize) < ny) {
        return None;
    }
    let (sx, sy) = (sx as usize, sy as usize);
    // the start's box is free, so its cell holds a free centre: never blocked
    blocked[sy * nx + sx] = false;
    let mut seen = vec![false; nx * ny];
    seen[sy * nx + sx] = true;
    let mut queue = VecDeque::from([(sx, sy)]);
    let mut count = 0usize;
    while let Some((fx, fy)) = queue.pop_front() {
        count += 1;
        if is_goal(fx, fy) {
            return None;
        }
        for (dx, dy) in [
            (1i64, 0i64),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ] {
            let (x, y) = (fx as i64 + dx, fy as i64 + dy);
            if x < 0 || y < 0 || x as usize >= nx || y as usize >= ny {
                continue;
            }
            let k = y as usize * nx + x as usize;
            if !seen[k] && !blocked[k] {
                seen[k] = true;
                queue.push_back((x as usize, y as usize));
            }
        }
    }
    Some(count)
}

#[derive(Clone, Copy, PartialEq)]
struct Open {
    f: f64,
    g: f64,
    state: u32,
}
impl Eq for Open {}
impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        // a min-heap on f, ties to the larger g (deeper first)
        o.f.total_cmp(&self.f).then(self.g.total_cmp(&o.g))
    }
}
impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

const NONE: u32 = u32::MAX;
/// The parent of the lattice's first states: the real start pose.
const FROM_START: u32 = u32::MAX - 1;

/// A* over the lattice anchored at the start's position.
fn lattice(
    checker: &CollisionChecker,
    start: Pose2,
    goal: &Goal,
    cfg: &CompleteConfig,
    s: f64,
    max_expansions: usize,
) -> Reach {
    let b = cfg.bounds;
    let imin = ((b.xmin - start.x) / s).ceil() as i64;
    let imax = ((b.xmax - start.x) / s).floor() as i64;
    let jmin = ((b.ymin - start.y) / s).ceil() as i64;
    let jmax = ((b.ymax - start.y) / s).floor() as i64;
    let nx = (imax - imin + 1).max(1) as usize;
    let ny = (jmax - jmin + 1).max(1) as usize;
    let states = nx * ny * HEADINGS;
    if states >= FROM_START as usize {
        return Reach::Undecided { expansions: 0 };
    }
    let pose_of = |st: u32| {
        let st = st as usize;
        let k = st % HEADINGS;
        let c = st / HEADINGS;
        let (i, j) = ((c % nx) as i64 + imin, (c / nx) as i64 + jmin);
        Pose2::new(start.x + i as f64 * s, start.y + j as f64 * s, heading(k))
    };
    let index = |i: i64, j: i64, k: usize| -> Option<u32> {
        if i < imin || i > imax || j < jmin || j > jmax {
            return None;
        }
        Some(((((j - jmin) as usize * nx) + (i - imin) as usize) * HEADINGS + k) as u32)
    };
    let hfn = |p: &Pose2| ((p.x - goal.x).hypot(p.y - goal.y) - goal.radius).max(0.0);
    // per reached state: (cost so far, parent, closed) — a map, so memory follows the
    // states reached (a 60 m field holds 1.5 M lattice states, 6 M at half resolution)
    let mut node: HashMap<u32, (f64, u32, bool)> = HashMap::new();
    let mut open = BinaryHeap::new();
    for k in 0..HEADINGS {
        let Some(st) = index(0, 0, k) else { continue };
        let p = pose_of(st);
        if checker.motion_collides(start, p) {
            continue;
        }
        let c = cfg.yaw_weight * wrap_angle(p.yaw - start.yaw).abs();
        node.insert(st, (c, FROM_START, false));
        open.push(Open {
            f: c + hfn(&p),
            g: c,
            state: st,
        });
    }
    let mut expansions = 0usize;
    while let Some(Open { g: gc, state, .. }) = open.pop() {
        let su = state as usize;
        match node.get_mut(&state) {
            Some(n) if !n.2 && gc <= n.0 => n.2 = true,
            _ => continue,
        }
        let p = pose_of(state);
        if goal.contains(&p) {
            let mut chain = vec![p];
            let mut cur = node.get(&state).map_or(NONE, |n| n.1);
            while cur != FROM_START && cur != NONE {
                chain.push(pose_of(cur));
                cur = node.get(&cur).map_or(NONE, |n| n.1);
            }
            chain.push(start);
            chain.reverse();
            let poses = shorten(checker, chain);
            return Reach::Path {
                length_xy: xy_length(&poses),
                poses,
                expansions,
            };
        }
        if expansions >= max_expansions {
            return Reach::Undecided { expansions };
        }
        expansions += 1;
        let k = su % HEADINGS;
        let c = su / HEADINGS;
        let (i, j) = ((c % nx) as i64 + imin, (c / nx) as i64 + jmin);
        let (dx, dy) = DIRS[k];
        let fwd = (
            index(i + i64::from(dx), j + i64::from(dy), k),
            s * f64::from(dx).hypot(f64::from(dy)),
        );
        let turn = |kk: usize| {
            let dyaw = wrap_angle(heading(kk) - heading(k)).abs();
            (index(i, j, kk), cfg.yaw_weight * dyaw + cfg.turn_penalty)
        };
        for (next, cost) in [
            fwd,
            turn((k + 1) % HEADINGS),
            turn((k + HEADINGS - 1) % HEADINGS),
        ] {
            let Some(n) = next else { continue };
            let ng = gc + cost;
            if node.get(&n).is_some_and(|m| m.2 || ng >= m.0) {
                continue;
            }
            let q = pose_of(n);
            if checker.motion_collides(p, q) {
                continue;
            }
            node.insert(n, (ng, state, false));
            open.push(Open {
                f: ng + hfn(&q),
                g: ng,
                state: n,
            });
        }
    }
    Reach::NoPath {
        proof: NoPathProof::Lattice,
        explored: expansions,
    }
}

/// Drops poses the exact swept check lets the path skip: from each kept pose, the farthest of
/// the next 48 reachable by one free straight motion.
fn shorten(checker: &CollisionChecker, chain: Vec<Pose2>) -> Vec<Pose2> {
    if chain.len() <= 2 {
        return chain;
    }
    let mut out = vec![chain[0]];
    let mut i = 0;
    while i + 1 < chain.len() {
        let last = (i + 48).min(chain.len() - 1);
        let from = out[out.len() - 1];
        let mut next = i + 1;
        for j in (i + 2..=last).rev() {
            if !checker.motion_collides(from, chain[j]) {
                next = j;
                break;
            }
        }
        out.push(chain[next]);
        i = next;
    }
    out
}

/// The angle of heading `k` of the lattice, radians (for tests and callers that draw it).
pub fn lattice_heading(k: usize) -> f64 {
    heading(k)
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarnav_collision::{OccupancyGrid, UnknownSpace, Vehicle};
    use proptest::prelude::*;
    use std::f64::consts::PI;

    /// A checker over a 10 × 8 m grid (0.2 m) whose occupied columns are where `wall(x, y)`
    /// holds for the column's centre, for the rover's 0.4 × 0.3 m box with a 5 cm margin and
    /// its centre 0.16 m ahead of the reference point.
    fn scene(wall: impl Fn(f64, f64) -> bool) -> CollisionChecker {
        let res = 0.2;
        let mut occ = Vec::new();
        for i in -25..25 {
            for j in -20..20 {
                let (x, y) = ((f64::from(i) + 0.5) * res, (f64::from(j) + 0.5) * res);
                if wall(x, y) {
                    for k in 0..4 {
                        occ.push([i, j, k]);
                    }
                }
            }
        }
        let mut grid = OccupancyGrid::with_bounds(res, [-26, -21, -1], [26, 21, 5]).unwrap();
        for v in occ {
            grid.set(v, Some(true)).unwrap();
        }
        let v = Vehicle::new(0.4, 0.3, 0.6)
            .unwrap()
            .with_offset([0.16, 0.0])
            .with_margin(0.05)
            .at_z(0.36);
        CollisionChecker::new(grid, v, UnknownSpace::Free).unwrap()
    }

    fn cfg() -> CompleteConfig {
        CompleteConfig::new(Bounds {
            xmin: -4.8,
            xmax: 4.8,
            ymin: -3.8,
            ymax: 3.8,
        })
    }

    fn goal(x: f64, y: f64) -> Goal {
        Goal { x, y, radius: 0.35 }
    }

    /// A wall across x ∈ [0, 0.2] from y = −4 to 4 with a gap of `gap` m centred on y = 1.
    fn wall_with_gap(gap: f64) -> impl Fn(f64, f64) -> bool {
        move |x, y| (0.0..0.2).contains(&x) && (y - 1.0).abs() > gap / 2.0
    }

    fn assert_free(c: &CollisionChecker, poses: &[Pose2]) {
        for w in poses.windows(2) {
            assert!(!c.motion_collides(w[0], w[1]), "{w:?}");
        }
    }

    #[test]
    fn finds_the_one_narrow_passage() {
        // a 0.8 m gap: the 0.5 m wide box (margin included) fits, its 0.64 m diagonal too
        let c = scene(wall_with_gap(0.8));
        let start = Pose2::new(-3.0, -2.0, 0.0);
        let r = search_complete(&c, start, goal(3.0, -2.0), &cfg()).unwrap();
        let Reach::Path {
            poses, length_xy, ..
        } = r
        else {
            panic!("{r:?}")
        };
        assert_eq!(poses[0], start);
        assert!(goal(3.0, -2.0).contains(poses.last().unwrap()));
        assert_free(&c, &poses);
        // it goes through the gap (y ≈ 1 where it crosses the wall)
        let crossing = poses
            .windows(2)
            .find(|w| w[0].x < 0.1 && w[1].x >= 0.1)
            .unwrap();
        let t = (0.1 - crossing[0].x) / (crossing[1].x - crossing[0].x);
        let y = crossing[0].y + t * (crossing[1].y - crossing[0].y);
        assert!((y - 1.0).abs() < 0.4, "crosses at y = {y}");
        assert!(length_xy > 6.0 && length_xy < 12.0, "{length_xy}");
    }

    #[test]
    fn a_gap_between_two_rows_of_the_lattice_is_found_by_the_finer_one() {
        // 0.6 m: the 0.5 m wide box has 5 cm on either side; the start's rows at the map's
        // resolution (y = 0.6, 0.8, 1.0, …) leave its free band (0.95, 1.05) between them
        let c = scene(wall_with_gap(0.6));
        let start = Pose2::new(-3.0, -2.0, 0.0);
        let r = search_complete(&c, start, goal(3.0, -2.0), &cfg()).unwrap();
        let Reach::Path { poses, .. } = r else {
            panic!("{r:?}")
        };
        assert_free(&c, &poses);
        let res = c.grid().resolution();
        let coarse = lattice(&c, start, &goal(3.0, -2.0), &cfg(), res, 200_000);
        assert!(matches!(coarse, Reach::NoPath { .. }), "{coarse:?}");
    }

    #[test]
    fn proves_that_no_path_exists_through_a_closed_wall() {
        let c = scene(wall_with_gap(0.0));
        let r = search_complete(&c, Pose2::new(-3.0, -2.0, 0.0), goal(3.0, -2.0), &cfg()).unwrap();
        assert!(
            matches!(
                r,
                Reach::NoPath {
                    proof: NoPathProof::Footprint,
                    ..
                }
            ),
            "{r:?}"
        );
        // a gap narrower than the box's inscribed circle: the relaxation proves it too
        let c = scene(wall_with_gap(0.2));
        let r = search_complete(&c, Pose2::new(-3.0, -2.0, 0.0), goal(3.0, -2.0), &cfg()).unwrap();
        assert!(matches!(r, Reach::NoPath { .. }), "{r:?}");
        // a gap the circle passes but not the box (0.4 m wide at best): the lattice decides
        let c = scene(wall_with_gap(0.4));
        let r = search_complete(&c, Pose2::new(-3.0, -2.0, 0.0), goal(3.0, -2.0), &cfg()).unwrap();
        assert!(
            matches!(
                r,
                Reach::NoPath {
                    proof: NoPathProof::Lattice,
                    ..
                }
            ),
            "{r:?}"
        );
    }

    #[test]
    fn an_occupied_goal_is_named_by_its_voxels() {
        // a 0.8 m box around (2, 0); the goal 0.25 m inside it
        let c = scene(|x, y| (1.6..2.4).contains(&x) && (-0.4..0.4).contains(&y));
        let g = goal(1.85, 0.0);
        let r = search_complete(&c, Pose2::new(-3.0, 0.0, 0.0), g, &cfg()).unwrap();
        let Reach::GoalOccupied(b) = r else {
            panic!("{r:?}")
        };
        assert!(b.voxels >= 12, "{b:?}");
        assert!(
            (b.centre[0] - 2.0).abs() < 0.25 && b.centre[1].abs() < 0.25,
            "{b:?}"
        );
        assert!((b.nearest[0] - 1.9).abs() < 0.11, "{b:?}");
        // the same box with the goal beside it: reachable
        let g = goal(1.0, 0.0);
        let r = search_complete(&c, Pose2::new(-3.0, 0.0, 0.0), g, &cfg()).unwrap();
        assert!(matches!(r, Reach::Path { .. }), "{r:?}");
        // the nearest free position of the occupied goal lies outside the box's margin
        let p = nearest_free_position(&c, [1.85, 0.0], 1.5).unwrap();
        assert!(!c.collides(p));
        assert!((p.x - 1.85).hypot(p.y) < 1.0, "{p:?}");
    }

    #[test]
    fn a_small_budget_is_undecided_not_a_verdict() {
        let c = scene(wall_with_gap(0.8));
        let mut small = cfg();
        small.max_expansions = 20;
        let r = search_complete(&c, Pose2::new(-3.0, -2.0, 0.0), goal(3.0, -2.0), &small).unwrap();
        assert_eq!(r, Reach::Undecided { expansions: 20 });
        // a start inside an obstacle is an error, not an answer
        let e = search_complete(&c, Pose2::new(0.0, -2.0, 0.0), goal(3.0, -2.0), &cfg());
        assert!(matches!(e, Err(PlanError::StartInCollision(_))), "{e:?}");
    }

    #[test]
    fn headings_follow_the_lattice_vectors() {
        assert_eq!(lattice_heading(0), 0.0);
        assert!((lattice_heading(2) - PI / 4.0).abs() < 1e-12);
        assert!((lattice_heading(8) - PI).abs() < 1e-12);
        for k in 0..HEADINGS {
            let d = wrap_angle(lattice_heading(k + 1) - lattice_heading(k));
            assert!(d > 0.0 && d < 0.5, "{k}: {d}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// On random clutter the two searches never contradict each other: when the
        /// relaxation proves that no path exists the lattice finds none either, and every
        /// path the search returns is free.
        #[test]
        fn the_proof_and_the_lattice_agree(
            blocks in proptest::collection::vec((-4.0f64..4.0, -3.5f64..3.5, 0.2f64..1.6, 0.2f64..1.6), 4..30),
            gy in -3.0f64..3.0,
        ) {
            let c = scene(|x, y| blocks.iter().any(|&(bx, by, w, h)| {
                (x - bx).abs() < w / 2.0 && (y - by).abs() < h / 2.0
            }));
            let start = Pose2::new(-4.2, 0.0, 0.0);
            let g = goal(4.2, gy);
            prop_assume!(!c.collides(start) && goal_has_free_pose(&c, &g));
            let cfg = cfg();
            let proof = footprint_unreachable(&c, start, &g, &cfg.bounds);
            let lat = lattice(&c, start, &g, &cfg, 0.1, cfg.max_expansions);
            if proof.is_some() {
                prop_assert!(!matches!(lat, Reach::Path { .. }), "{:?}", lat);
            }
            if let Reach::Path { poses, .. } = &lat {
                for w in poses.windows(2) {
                    prop_assert!(!c.motion_collides(w[0], w[1]));
                }
                prop_assert!(g.contains(poses.last().unwrap()));
            }
        }
    }
}
