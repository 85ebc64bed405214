//! Path planning for the rover over planar poses `(x, y, yaw)`.
//!
//! - [`rrt`]: RRT* (kd-tree neighbours, the asymptotically optimal rewiring radius or k-nearest
//!   rule, goal bias, a goal disk, a time or iteration limit, informed sampling once a solution
//!   exists, path shortcutting), deterministic for a seed in iteration-limit mode; connections
//!   are straight motions, Dubins curves ([`dubins`]) or Reeds–Shepp curves ([`reeds_shepp`],
//!   forward and reverse) under the rover's turning radius.
//! - [`simple`]: the original system's bypass planner (push the midpoint of each intersection
//!   out of cylinders, spheres and blocks), for sparse obstacle sets; it says when it gives up.
//! - [`incremental`]: a [`Plan`] indexed by the map columns its swept boxes cover, revalidated
//!   against changed voxels in well under a millisecond, and repaired by replanning only the
//!   broken stretch.
//! - [`complete`]: a complete search at the map's resolution (a footprint relaxation that
//!   proves when no path exists, a lattice A* that finds the path), and what occupies a goal.
//! - [`reference`]: an any-angle grid search (Theta*) for near-optimal reference lengths on
//!   generated maps.
//!
//! Every motion is checked with the exact swept-volume test of `lidarnav-collision`, so a
//! returned path never collides. The crate does no I/O.
pub mod complete;
pub mod curves;
pub mod dubins;
pub mod incremental;
pub mod kdtree;
pub mod reeds_shepp;
pub mod reference;
pub mod rrt;
pub mod simple;

pub use complete::{search_complete, CompleteConfig, GoalBlock, NoPathProof, Reach};
pub use incremental::{Plan, Validity};
pub use rrt::{plan_rrt, Connection, RrtConfig, RrtOutcome, Sampling};

use lidarnav_core::Pose2;
use serde::{Deserialize, Serialize};

/// The goal: a disk of `radius` around `(x, y)`, any yaw.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
}

impl Goal {
    pub fn contains(&self, p: &Pose2) -> bool {
        (p.x - self.x).hypot(p.y - self.y) <= self.radius
    }
}

/// The planar area that samples are drawn from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    pub xmin: f64,
    pub xmax: f64,
    pub ymin: f64,
    pub ymax: f64,
}

impl Bounds {
    pub fn contains(&self, p: &Pose2) -> bool {
        p.x >= self.xmin && p.x <= self.xmax && p.y >= self.ymin && p.y <= self.ymax
    }
    pub fn area(&self) -> f64 {
        (self.xmax - self.xmin) * (self.ymax - self.ymin)
    }
}

/// Why no path was returned.
#[derive(Clone, Debug, thiserror::Error, PartialEq)]
pub enum PlanError {
    #[error("the start pose ({x:.3}, {y:.3}, yaw {yaw:.3}) is inside an obstacle", x = .0.x, y = .0.y, yaw = .0.yaw)]
    StartInCollision(Pose2),
    #[error("no pose within {radius} m of the goal ({x:.3}, {y:.3}) is free", x = .0.x, y = .0.y, radius = .0.radius)]
    GoalInCollision(Goal),
    #[error("the {what} ({x:.3}, {y:.3}) is outside the planning bounds {bounds:?}")]
    OutOfBounds {
        what: &'static str,
        x: f64,
        y: f64,
        bounds: Bounds,
    },
    #[error("invalid planner setting: {0}")]
    BadConfig(String),
    #[error("no path found after {iterations} iterations in {seconds:.3} s ({nodes} tree nodes)")]
    NoPath {
        iterations: usize,
        seconds: f64,
        nodes: usize,
    },
    #[error("the simple planner gave up: {0}")]
    GaveUp(String),
}

/// Length of a polyline in x–y.
pub fn xy_length(poses: &[Pose2]) -> f64 {
    poses.windows(2).map(|w| w[0].distance(&w[1])).sum()
}
