//! RRT* and informed RRT* over `(x, y, yaw)`, with shortcutting.
//!
//! Cost of a straight edge: x–y length + `yaw_weight`·|Δyaw| (shorter arc); of a Dubins edge:
//! its length. Neighbours come from a kd-tree over x–y (a superset of the cost ball). The
//! rewiring radius is Karaman & Frazzoli's `γ (ln n / n)^{1/d}` with `d = 2` over the sampled
//! area (OMPL's formula), or the `k = k_rrg ln n` rule. With [`RrtConfig::max_iterations`] and
//! no time limit a run is a pure function of its inputs and seed.
pub use crate::curves::{curve_arcs, dubins_arcs, dubins_free, rs_arcs, rs_first_contact, rs_free};
use crate::dubins;
use crate::kdtree::KdTree2;
use crate::reeds_shepp;
use crate::{xy_length, Bounds, Goal, PlanError};
use lidarnav_collision::CollisionChecker;
use lidarnav_core::geom::wrap_angle;
use lidarnav_core::Pose2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::{E, PI};
use std::time::Instant;

/// How far before a Reeds–Shepp curve's first contact a blocked extension is cut, m.
pub const CURVE_BACKOFF_M: f64 = 0.5;

fn one() -> f64 {
    1.0
}

/// How states are connected.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Connection {
    /// Straight motion, yaw along the shorter arc (the box may turn in place).
    Straight,
    /// Forward Dubins curves at this turning radius (metres) of the checked reference point.
    Dubins { radius: f64 },
    /// Reeds–Shepp curves (forward and reverse) at this turning radius (metres) of the checked
    /// reference point; the cost is the length driven, each metre in reverse counted
    /// `reverse_weight` (≥ 1) times ([`reeds_shepp::shortest_weighted`]; 1: the shortest path).
    ReedsShepp {
        radius: f64,
        #[serde(default = "one")]
        reverse_weight: f64,
    },
}

impl Connection {
    /// The turning radius of a curve connection, `None` for straight motion.
    pub fn radius(&self) -> Option<f64> {
        match *self {
            Connection::Straight => None,
            Connection::Dubins { radius } | Connection::ReedsShepp { radius, .. } => Some(radius),
        }
    }
}

/// Where samples come from once a solution exists.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sampling {
    /// Uniform over the bounds all along (plain RRT*).
    Uniform,
    /// Uniform over the ellipse of states that can still improve the solution (informed RRT*).
    Informed,
}

/// Neighbour rule for choosing parents and rewiring.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Neighbours {
    Radius,
    KNearest,
}

/// RRT* settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RrtConfig {
    /// Wall-clock limit, seconds (includes shortcutting). `None`: iteration limit only.
    pub time_limit: Option<f64>,
    /// Wall-clock limit while no solution exists yet, seconds (≥ `time_limit`): a run that has
    /// found nothing by `time_limit` goes on searching up to this limit and stops at its first
    /// solution (after shortcutting it within the rest of this limit). `None`: `time_limit`
    /// for both (OMPL's "exact solution or timeout" condition is the same idea). For a replan
    /// that must answer fast: a short `time_limit` for refinement, a longer one for finding.
    #[serde(default)]
    pub time_limit_unsolved: Option<f64>,
    /// Iteration limit. With no time limit the run is deterministic for a seed.
    pub max_iterations: Option<usize>,
    pub seed: u64,
    /// Probability of sampling the goal disk.
    pub goal_bias: f64,
    /// Longest edge (metres of x–y); `None`: 0.2 × the bounds' diagonal (OMPL's default).
    pub range: Option<f64>,
    /// Multiplier on the asymptotic rewiring radius (or k), > 1 for optimality.
    pub rewire_factor: f64,
    pub neighbours: Neighbours,
    pub sampling: Sampling,
    /// Shorten the returned path (vertex reduction, random shortcuts, goal-disk trimming).
    pub shortcut: bool,
    /// Weight of |Δyaw| (radians) in the cost of straight edges.
    pub yaw_weight: f64,
    pub connection: Connection,
    /// Where samples are drawn; `None`: the start–goal box grown by 10 m.
    pub bounds: Option<Bounds>,
}

impl Default for RrtConfig {
    fn default() -> Self {
        RrtConfig {
            time_limit: Some(0.5),
            time_limit_unsolved: None,
            max_iterations: None,
            seed: 0,
            goal_bias: 0.05,
            range: None,
            rewire_factor: 1.1,
            neighbours: Neighbours::Radius,
            sampling: Sampling::Informed,
            shortcut: true,
            yaw_weight: 0.1,
            connection: Connection::Straight,
            bounds: None,
        }
    }
}

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RrtStats {
    pub iterations: usize,
    pub nodes: usize,
    pub state_checks: u64,
    pub motion_checks: u64,
    /// Seconds from the start of the run to the first solution.
    pub time_first_solution: Option<f64>,
    /// Iterations run when the first solution was found.
    #[serde(default)]
    pub iterations_first_solution: Option<usize>,
    pub time_total: f64,
    /// Cost of the first solution and of the tree's best before shortcutting.
    pub first_cost: Option<f64>,
    pub tree_cost: Option<f64>,
}

/// A solved run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RrtOutcome {
    /// Waypoints from the start to a pose in the goal disk; consecutive waypoints are joined by
    /// straight motions (Dubins and Reeds–Shepp paths are sampled every 5 cm and at the ends of
    /// their pieces; each arc was checked exactly — [`curve_arcs`] gives them).
    pub path: Vec<Pose2>,
    pub length_xy: f64,
    pub cost: f64,
    /// The tree vertices the path was built from, joined by the run's connection (for Dubins
    /// runs: re-check these with [`dubins_free`], Reeds–Shepp runs with [`rs_free`]; `path`
    /// samples the curves).
    pub vertices: Vec<Pose2>,
    pub stats: RrtStats,
}

struct Node {
    pose: Pose2,
    parent: usize,
    cost: f64,
    children: Vec<usize>,
}

/// Shared edge machinery for both connection kinds.
struct Edges<'a> {
    checker: &'a CollisionChecker,
    conn: Connection,
    yaw_weight: f64,
    state_checks: u64,
    motion_checks: u64,
}

impl Edges<'_> {
    fn cost(&self, a: &Pose2, b: &Pose2) -> f64 {
        match self.conn {
            Connection::Straight => {
                a.distance(b) + self.yaw_weight * wrap_angle(b.yaw - a.yaw).abs()
            }
            Connection::Dubins { radius } => {
                dubins::shortest(*a, *b, radius).map_or(f64::INFINITY, |p| p.length())
            }
            Connection::ReedsShepp {
                radius,
                reverse_weight,
            } => reeds_shepp::shortest_weighted(*a, *b, radius, reverse_weight)
                .map_or(f64::INFINITY, |p| p.cost(reverse_weight)),
        }
    }

    /// A lower bound on `cost(a, b)` from x–y alone.
    fn lower_bound(&self, a: &Pose2, b: &Pose2) -> f64 {
        a.distance(b)
    }

    fn state_free(&mut self, p: Pose2) -> bool {
        self.state_checks += 1;
        !self.checker.collides(p)
    }

    fn free(&mut self, a: &Pose2, b: &Pose2) -> bool {
        self.motion_checks += 1;
        match self.conn {
            Connection::Straight => !self.checker.motion_collides(*a, *b),
            Connection::Dubins { radius } => match dubins::shortest(*a, *b, radius) {
                Some(p) => dubins_free(self.checker, &p),
                None => false,
            },
            Connection::ReedsShepp {
                radius,
                reverse_weight,
            } => match reeds_shepp::shortest_weighted(*a, *b, radius, reverse_weight) {
                Some(p) => rs_free(self.checker, &p),
                None => false,
            },
        }
    }

    /// The state reached from `from` toward `to` after at most `range` of x–y travel.
    fn steer(&self, from: &Pose2, to: &Pose2, range: f64) -> Pose2 {
        match self.conn {
            Connection::Straight => {
                let d = from.distance(to);
                if d <= range {
                    *to
                } else {
                    let t = range / d;
                    Pose2::new(
                        from.x + (to.x - from.x) * t,
                        from.y + (to.y - from.y) * t,
                        wrap_angle(from.yaw + wrap_angle(to.yaw - from.yaw) * t),
                    )
                }
            }
            Connection::Dubins { radius } => match dubins::shortest(*from, *to, radius) {
                Some(p) if p.length() > range => {
                    let e = p.truncated(range).end();
                    Pose2::new(e.x, e.y, wrap_angle(e.yaw))
                }
                Some(_) => *to,
                None => *from,
            },
            Connection::ReedsShepp {
                radius,
                reverse_weight,
            } => match reeds_shepp::shortest_weighted(*from, *to, radius, reverse_weight) {
                Some(p) if p.length() > range => {
                    let e = p.truncated(range).end();
                    Pose2::new(e.x, e.y, wrap_angle(e.yaw))
                }
                Some(_) => *to,
                None => *from,
            },
        }
    }
}

/// Plans from `start` to the goal disk with RRT*.
///
/// Errors: the start collides or leaves the bounds; no free pose in the goal disk; no solution
/// within the limits ([`PlanError::NoPath`]); a nonsensical setting.
pub fn plan_rrt(
    checker: &CollisionChecker,
    start: Pose2,
    goal: Goal,
    cfg: &RrtConfig,
) -> Result<RrtOutcome, PlanError> {
    let t0 = Instant::now();
    validate(cfg, &start, &goal)?;
    let bounds = cfg.bounds.unwrap_or_else(|| default_bounds(&start, &goal));
    for (what, x, y) in [("start", start.x, start.y), ("goal", goal.x, goal.y)] {
        if !bounds.contains(&Pose2::new(x, y, 0.0)) {
            return Err(PlanError::OutOfBounds { what, x, y, bounds });
        }
    }
    let mut edges = Edges {
        checker,
        conn: cfg.connection,
        yaw_weight: cfg.yaw_weight,
        state_checks: 0,
        motion_checks: 0,
    };
    if !edges.state_free(start) {
        return Err(PlanError::StartInCollision(start));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let heading = (goal.y - start.y).atan2(goal.x - start.x);
    if !goal_has_free_pose(&mut edges, &goal, heading, &mut rng) {
        return Err(PlanError::GoalInCollision(goal));
    }
    let mut stats = RrtStats::default();
    if goal.contains(&start) {
        stats.time_first_solution = Some(t0.elapsed().as_secs_f64());
        stats.first_cost = Some(0.0);
        stats.tree_cost = Some(0.0);
        stats.nodes = 1;
        stats.state_checks = edges.state_checks;
        stats.time_total = t0.elapsed().as_secs_f64();
        return Ok(RrtOutcome {
            path: vec![start],
            vertices: vec![start],
            length_xy: 0.0,
            cost: 0.0,
            stats,
        });
    }
    let diag = (bounds.xmax - bounds.xmin).hypot(bounds.ymax - bounds.ymin);
    let range = cfg.range.unwrap_or(0.2 * diag);
    // OMPL's r_rrg with d = 2 over the sampled area
    let d = 2.0;
    let gamma = cfg.rewire_factor * 2.0 * ((1.0 + 1.0 / d) * (bounds.area() / PI)).powf(1.0 / d);
    let k_rrg = cfg.rewire_factor * E * (1.0 + 1.0 / d);
    // leave time for shortcutting
    let loop_share = |t: f64| if cfg.shortcut { t * 0.9 } else { t };
    let loop_limit = cfg.time_limit.map(loop_share);
    let loop_limit_unsolved = cfg.time_limit_unsolved.map(loop_share).or(loop_limit);

    let mut nodes = vec![Node {
        pose: start,
        parent: usize::MAX,
        cost: 0.0,
        children: Vec::new(),
    }];
    let mut kd = KdTree2::new();
    kd.insert([start.x, start.y], 0);
    let mut goal_nodes: Vec<usize> = Vec::new();
    let mut best: Option<(usize, f64)> = None;
    let mut near = Vec::new();
    let mut cands: Vec<(f64, usize)> = Vec::new();
    let mut iter = 0usize;
    loop {
        if let Some(m) = cfg.max_iterations {
            if iter >= m {
                break;
            }
        }
        let limit = if best.is_some() {
            loop_limit
        } else {
            loop_limit_unsolved
        };
        if let Some(t) = limit {
            // the clock is read every few iterations only (and at once after the first
            // solution of a run that has used up its refinement time)
            if (iter.is_multiple_of(16)
                || (best.is_some() && stats.iterations_first_solution == Some(iter)))
                && t0.elapsed().as_secs_f64() >= t
            {
                break;
            }
        }
        iter += 1;
        // --- sample
        let sample = if rng.gen_bool(cfg.goal_bias) {
            sample_goal(&goal, heading, &mut rng)
        } else if let (Sampling::Informed, Some((_, c))) = (cfg.sampling, best) {
            match sample_informed(&start, &goal, c, &bounds, &mut rng) {
                Some(s) => s,
                None => continue,
            }
        } else {
            Pose2::new(
                rng.gen_range(bounds.xmin..=bounds.xmax),
                rng.gen_range(bounds.ymin..=bounds.ymax),
                rng.gen_range(-PI..PI),
            )
        };
        let Some((nearest, _)) = kd.nearest([sample.x, sample.y]) else {
            break;
        };
        let from = nodes[nearest].pose;
        let mut new = edges.steer(&from, &sample, range);
        if !bounds.contains(&new) {
            continue;
        }
        if cfg.connection == Connection::Straight {
            // extend up to the first contact (backed off by 5 cm) instead of discarding the
            // whole extension: what makes RRT grow through corridors
            edges.motion_checks += 1;
            if let Some(t) = checker.motion_first_contact(from, new) {
                let len = from.distance(&new);
                let back = if len > 0.0 { 0.05 / len } else { 1.0 };
                let t = t - back;
                if t * len < 0.1 {
                    continue;
                }
                new = lerp_pose(&from, &new, t);
            }
        } else if !edges.state_free(new) {
            // curves: a free new state is kept whole and its curve is checked with the
            // parent's; a blocked one is cut back to `CURVE_BACKOFF_M` before the curve's
            // first contact (Reeds–Shepp), so that the tree grows into corridors. Cutting every
            // curve at 5 cm before its contact, as straight runs do, left nodes facing an
            // obstacle whose curves to most samples hit it at once (clutter: 1 of 20 pairs
            // solved, 19 with the rule here)
            let Connection::ReedsShepp {
                radius,
                reverse_weight,
            } = cfg.connection
            else {
                continue;
            };
            let Some(p) = reeds_shepp::shortest_weighted(from, new, radius, reverse_weight) else {
                continue;
            };
            edges.motion_checks += 1;
            let Some(s) = rs_first_contact(checker, &p) else {
                continue;
            };
            let s = s - CURVE_BACKOFF_M;
            if s < 0.2 {
                continue;
            }
            let e = p.truncated(s).end();
            new = Pose2::new(e.x, e.y, wrap_angle(e.yaw));
        }
        // --- neighbours and parent
        let n = nodes.len() as f64;
        near.clear();
        match cfg.neighbours {
            Neighbours::Radius => {
                let r = (gamma * ((n + 1.0).ln() / (n + 1.0)).powf(1.0 / d)).min(range);
                kd.within([new.x, new.y], r, &mut near);
            }
            Neighbours::KNearest => {
                let k = (k_rrg * (n + 1.0).ln()).ceil() as usize;
                near = kd.k_nearest([new.x, new.y], k.max(1));
            }
        }
        if !near.contains(&nearest) {
            near.push(nearest);
        }
        cands.clear();
        for &id in &near {
            let lb = nodes[id].cost + edges.lower_bound(&nodes[id].pose, &new);
            cands.push((lb, id));
        }
        cands.sort_by(|a, b| a.0.total_cmp(&b.0));
        // exact costs, cheapest first; the first free motion is the parent
        let mut parent: Option<(usize, f64)> = None;
        let mut exact: Vec<(f64, usize)> = cands
            .iter()
            .map(|&(_, id)| (nodes[id].cost + edges.cost(&nodes[id].pose, &new), id))
            .collect();
        exact.sort_by(|a, b| a.0.total_cmp(&b.0));
        for &(c, id) in &exact {
            if !c.is_finite() {
                break;
            }
            let from = nodes[id].pose;
            if edges.free(&from, &new) {
                parent = Some((id, c));
                break;
            }
        }
        let Some((pid, pcost)) = parent else {
            continue;
        };
        let new_id = nodes.len();
        nodes.push(Node {
            pose: new,
            parent: pid,
            cost: pcost,
            children: Vec::new(),
        });
        nodes[pid].children.push(new_id);
        kd.insert([new.x, new.y], new_id);
        // --- rewire
        for &(_, id) in &cands {
            if id == pid || id == 0 {
                continue;
            }
            let lb = pcost + edges.lower_bound(&new, &nodes[id].pose);
            if lb >= nodes[id].cost {
                continue;
            }
            let c = pcost + edges.cost(&new, &nodes[id].pose);
            if c + 1e-12 >= nodes[id].cost {
                continue;
            }
            let to = nodes[id].pose;
            if !edges.free(&new, &to) {
                continue;
            }
            let old = nodes[id].parent;
            nodes[old].children.retain(|&ch| ch != id);
            nodes[id].parent = new_id;
            nodes[new_id].children.push(id);
            let delta = c - nodes[id].cost;
            propagate(&mut nodes, id, delta);
        }
        if goal.contains(&new) {
            goal_nodes.push(new_id);
        }
        if !goal_nodes.is_empty() {
            let (bid, bc) = goal_nodes.iter().map(|&g| (g, nodes[g].cost)).fold(
                (usize::MAX, f64::INFINITY),
                |a, b| if b.1 < a.1 { b } else { a },
            );
            if best.is_none() {
                stats.time_first_solution = Some(t0.elapsed().as_secs_f64());
                stats.iterations_first_solution = Some(iter);
                stats.first_cost = Some(bc);
            }
            best = Some((bid, bc));
        }
    }
    stats.iterations = iter;
    stats.nodes = nodes.len();
    let Some((bid, bc)) = best else {
        return Err(PlanError::NoPath {
            iterations: iter,
            seconds: t0.elapsed().as_secs_f64(),
            nodes: nodes.len(),
        });
    };
    stats.tree_cost = Some(bc);
    let mut chain = Vec::new();
    let mut cur = bid;
    while cur != usize::MAX {
        chain.push(nodes[cur].pose);
        cur = nodes[cur].parent;
    }
    chain.reverse();
    // shortcutting may use what is left of the limit the run ended under
    let limit = match (cfg.time_limit, cfg.time_limit_unsolved) {
        (Some(t), Some(u))
            if stats
                .time_first_solution
                .is_some_and(|f| f >= loop_share(t)) =>
        {
            Some(u)
        }
        (t, _) => t,
    };
    let (mut path, vertices) = match cfg.connection {
        Connection::Straight => {
            let p = if cfg.shortcut {
                shortcut(&mut edges, chain, &goal, &mut rng, t0, limit)
            } else {
                chain
            };
            (p.clone(), p)
        }
        Connection::Dubins { .. } | Connection::ReedsShepp { .. } => {
            let chain = if cfg.shortcut {
                reduce_vertices(&mut edges, chain)
            } else {
                chain
            };
            (densify(&chain, cfg.connection), chain)
        }
    };
    if path.len() == 1 {
        path.push(path[0]);
    }
    let cost = path_cost(&edges, &path);
    stats.state_checks = edges.state_checks;
    stats.motion_checks = edges.motion_checks;
    stats.time_total = t0.elapsed().as_secs_f64();
    Ok(RrtOutcome {
        length_xy: xy_length(&path),
        cost,
        path,
        vertices,
        stats,
    })
}

fn validate(cfg: &RrtConfig, start: &Pose2, goal: &Goal) -> Result<(), PlanError> {
    let bad = |s: String| Err(PlanError::BadConfig(s));
    if cfg.time_limit.is_none() && cfg.max_iterations.is_none() {
        return bad("give a time limit or an iteration limit".into());
    }
    if let Some(t) = cfg.time_limit {
        if !(t.is_finite() && t > 0.0) {
            return bad(format!("time limit {t} s"));
        }
    }
    if let Some(u) = cfg.time_limit_unsolved {
        match cfg.time_limit {
            Some(t) if u.is_finite() && u >= t => {}
            _ => {
                return bad(format!(
                    "time limit while unsolved {u} s needs a time limit no longer than it"
                ))
            }
        }
    }
    if !(0.0..1.0).contains(&cfg.goal_bias) {
        return bad(format!("goal bias {} not in [0, 1)", cfg.goal_bias));
    }
    if let Some(r) = cfg.range {
        if !(r.is_finite() && r > 0.0) {
            return bad(format!("range {r} m"));
        }
    }
    if !(cfg.rewire_factor.is_finite() && cfg.rewire_factor > 0.0) {
        return bad(format!("rewire factor {}", cfg.rewire_factor));
    }
    if !(cfg.yaw_weight.is_finite() && cfg.yaw_weight >= 0.0) {
        return bad(format!("yaw weight {}", cfg.yaw_weight));
    }
    if let Connection::ReedsShepp { reverse_weight, .. } = cfg.connection {
        if !(reverse_weight.is_finite() && reverse_weight >= 1.0) {
            return bad(format!(
                "reverse weight {reverse_weight} (must be at least 1)"
            ));
        }
    }
    if let Some(radius) = cfg.connection.radius() {
        if !(radius.is_finite() && radius > 0.0) {
            return bad(format!("turning radius {radius} m"));
        }
    }
    if let Some(b) = cfg.bounds {
        if !(b.xmin < b.xmax && b.ymin < b.ymax && b.area().is_finite()) {
            return bad(format!("bounds {b:?}"));
        }
    }
    if ![start.x, start.y, start.yaw, goal.x, goal.y]
        .iter()
        .all(|v| v.is_finite())
    {
        return bad("start and goal must be finite".into());
    }
    if !(goal.radius.is_finite() && goal.radius >= 0.0) {
        return bad(format!("goal radius {}", goal.radius));
    }
    Ok(())
}

/// The start–goal box grown by 10 m.
pub fn default_bounds(start: &Pose2, goal: &Goal) -> Bounds {
    Bounds {
        xmin: start.x.min(goal.x) - 10.0,
        xmax: start.x.max(goal.x) + 10.0,
        ymin: start.y.min(goal.y) - 10.0,
        ymax: start.y.max(goal.y) + 10.0,
    }
}

fn propagate(nodes: &mut [Node], root: usize, delta: f64) {
    let mut stack = vec![root];
    while let Some(n) = stack.pop() {
        nodes[n].cost += delta;
        stack.extend_from_slice(&nodes[n].children);
    }
}

fn sample_goal(goal: &Goal, heading: f64, rng: &mut ChaCha8Rng) -> Pose2 {
    let r = goal.radius * rng.gen_range(0.0f64..1.0).sqrt();
    let a = rng.gen_range(-PI..PI);
    Pose2::new(goal.x + r * a.cos(), goal.y + r * a.sin(), heading)
}

/// Whether some pose in the goal disk is free: the centre at 16 yaws, then random samples.
fn goal_has_free_pose(edges: &mut Edges, goal: &Goal, heading: f64, rng: &mut ChaCha8Rng) -> bool {
    for k in 0..16 {
        let yaw = heading + k as f64 * PI / 8.0;
        if edges.state_free(Pose2::new(goal.x, goal.y, yaw)) {
            return true;
        }
    }
    for _ in 0..2000 {
        let mut p = sample_goal(goal, heading, rng);
        p.yaw = rng.gen_range(-PI..PI);
        if edges.state_free(p) {
            return true;
        }
    }
    false
}

/// A uniform sample of the x–y ellipse `|s − x| + |x − g| ≤ c + r_goal` (yaw uniform), inside
/// the bounds; `None` after a few rejections.
fn sample_informed(
    start: &Pose2,
    goal: &Goal,
    c: f64,
    b: &Bounds,
    rng: &mut ChaCha8Rng,
) -> Option<Pose2> {
    let cmin = (goal.x - start.x).hypot(goal.y - start.y);
    let major = c + goal.radius;
    if major <= cmin {
        return None;
    }
    let a = major / 2.0;
    let bb = (major * major - cmin * cmin).max(0.0).sqrt() / 2.0;
    let th = (goal.y - start.y).atan2(goal.x - start.x);
    let (s, co) = th.sin_cos();
    let (mx, my) = ((start.x + goal.x) / 2.0, (start.y + goal.y) / 2.0);
    for _ in 0..32 {
        let r = rng.gen_range(0.0f64..1.0).sqrt();
        let phi = rng.gen_range(-PI..PI);
        let (u, v) = (a * r * phi.cos(), bb * r * phi.sin());
        let p = Pose2::new(
            mx + co * u - s * v,
            my + s * u + co * v,
            rng.gen_range(-PI..PI),
        );
        if b.contains(&p) {
            return Some(p);
        }
    }
    None
}

fn path_cost(edges: &Edges, path: &[Pose2]) -> f64 {
    match edges.conn {
        Connection::Straight => path.windows(2).map(|w| edges.cost(&w[0], &w[1])).sum(),
        Connection::Dubins { .. } => xy_length(path),
        // the densified path samples every piece and its ends: its chords are the length
        // driven either way up to the sagitta of 5 cm chords
        Connection::ReedsShepp { .. } => xy_length(path),
    }
}

/// Greedy vertex reduction: from each kept vertex jump to the farthest one reachable.
fn reduce_vertices(edges: &mut Edges, path: Vec<Pose2>) -> Vec<Pose2> {
    if path.len() <= 2 {
        return path;
    }
    let mut out = vec![path[0]];
    let mut i = 0;
    while i + 1 < path.len() {
        let mut j = path.len() - 1;
        while j > i + 1 {
            let better = edges.cost(&path[i], &path[j])
                <= (i..j)
                    .map(|k| edges.cost(&path[k], &path[k + 1]))
                    .sum::<f64>();
            if better && edges.free(&path[i], &path[j]) {
                break;
            }
            j -= 1;
        }
        out.push(path[j]);
        i = j;
    }
    out
}

fn lerp_pose(a: &Pose2, b: &Pose2, t: f64) -> Pose2 {
    Pose2::new(
        a.x + (b.x - a.x) * t,
        a.y + (b.y - a.y) * t,
        wrap_angle(a.yaw + wrap_angle(b.yaw - a.yaw) * t),
    )
}

/// The pose at x–y arc length `s` along a straight-segment path, with its segment index.
fn at_length(path: &[Pose2], s: f64) -> (usize, Pose2) {
    let mut left = s;
    for (k, w) in path.windows(2).enumerate() {
        let l = w[0].distance(&w[1]);
        if left <= l || k + 2 == path.len() {
            let t = if l > 0.0 {
                (left / l).clamp(0.0, 1.0)
            } else {
                0.0
            };
            return (k, lerp_pose(&w[0], &w[1], t));
        }
        left -= l;
    }
    (0, path[0])
}

/// Vertex reduction, random partial shortcuts (between points anywhere on the path), and
/// trimming at the first entry into the goal disk. Every new edge is checked exactly.
fn shortcut(
    edges: &mut Edges,
    path: Vec<Pose2>,
    goal: &Goal,
    rng: &mut ChaCha8Rng,
    t0: Instant,
    limit: Option<f64>,
) -> Vec<Pose2> {
    let mut path = reduce_vertices(edges, path);
    let rounds = 300 + 50 * path.len();
    let mut fails = 0;
    for round in 0..rounds {
        if let Some(t) = limit {
            if round.is_multiple_of(8) && t0.elapsed().as_secs_f64() >= t {
                break;
            }
        }
        if path.len() < 3 || fails > 150 {
            break;
        }
        let total = xy_length(&path);
        let s1 = rng.gen_range(0.0..total);
        let s2 = rng.gen_range(0.0..total);
        let (s1, s2) = if s1 < s2 { (s1, s2) } else { (s2, s1) };
        let (k1, p1) = at_length(&path, s1);
        let (k2, p2) = at_length(&path, s2);
        if k1 == k2 {
            fails += 1;
            continue;
        }
        let old: f64 = edges.cost(&p1, &path[k1 + 1])
            + (k1 + 1..k2)
                .map(|k| edges.cost(&path[k], &path[k + 1]))
                .sum::<f64>()
            + edges.cost(&path[k2], &p2);
        if edges.cost(&p1, &p2) + 1e-9 >= old || !edges.free(&p1, &p2) {
            fails += 1;
            continue;
        }
        fails = 0;
        let mut np = Vec::with_capacity(path.len());
        np.extend_from_slice(&path[..=k1]);
        np.push(p1);
        np.push(p2);
        np.extend_from_slice(&path[k2 + 1..]);
        np.dedup_by(|a, b| a.distance(b) < 1e-12 && (a.yaw - b.yaw).abs() < 1e-12);
        path = np;
    }
    let path = reduce_vertices(edges, path);
    trim_at_goal(path, goal)
}

/// Cuts the path where it first enters the goal disk (a sub-motion of a checked motion is free).
fn trim_at_goal(path: Vec<Pose2>, goal: &Goal) -> Vec<Pose2> {
    if goal.contains(&path[0]) {
        return vec![path[0]];
    }
    for k in 0..path.len() - 1 {
        let (a, b) = (path[k], path[k + 1]);
        if !goal.contains(&b) {
            continue;
        }
        // smallest t with |a + t(b − a) − g| ≤ r
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let (fx, fy) = (a.x - goal.x, a.y - goal.y);
        let qa = dx * dx + dy * dy;
        let qb = 2.0 * (fx * dx + fy * dy);
        let qc = fx * fx + fy * fy - goal.radius * goal.radius;
        let disc = qb * qb - 4.0 * qa * qc;
        let mut t = if qa > 0.0 && disc >= 0.0 {
            (-qb - disc.sqrt()) / (2.0 * qa)
        } else {
            1.0
        };
        t = t.clamp(0.0, 1.0);
        // step inside by a hair so the end pose is in the disk despite rounding
        let mut p = lerp_pose(&a, &b, t);
        let mut tt = t;
        while !goal.contains(&p) && tt < 1.0 {
            tt = (tt + 1e-9).min(1.0);
            p = lerp_pose(&a, &b, tt);
        }
        let mut out = path[..=k].to_vec();
        out.push(p);
        return out;
    }
    path
}

/// The poses of a curve run every 5 cm and at every piece's ends.
fn densify(chain: &[Pose2], connection: Connection) -> Vec<Pose2> {
    let arcs = curve_arcs(chain, connection, 0.05);
    let mut out = vec![chain[0]];
    for a in &arcs {
        let e = a.end();
        out.push(Pose2::new(e.x, e.y, wrap_angle(e.yaw)));
    }
    out
}
