//! Plans that survive map updates: revalidation from the changed voxels, and repair.
//!
//! A [`Plan`] indexes each segment by the map columns its swept box may touch
//! ([`CollisionChecker::segment_columns`], a superset). After a map update only the segments
//! under changed columns in the vehicle's height layers are re-checked, with the exact motion
//! test, so revalidation costs microseconds for typical updates.
use crate::rrt::{plan_rrt, RrtConfig};
use crate::{Goal, PlanError};
use lidarnav_collision::{Arc, CollisionChecker, VoxelIndex};
use lidarnav_core::Pose2;
use std::collections::HashMap;

/// Result of [`Plan::revalidate`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Validity {
    Valid,
    /// Segment `first_bad_segment` (from waypoint `k` to `k + 1`) now collides.
    Invalid {
        first_bad_segment: usize,
    },
}

/// A path of straight motions, or of car-like arcs, with its column index.
#[derive(Clone, Debug)]
pub struct Plan {
    poses: Vec<Pose2>,
    /// Segment `k` is this arc from `poses[k]` to `poses[k + 1]` (a car-like plan), or
    /// straight with interpolated yaw when empty.
    arcs: Vec<Arc>,
    index: HashMap<(i32, i32), Vec<u32>>,
}

impl Plan {
    /// Indexes `poses` (consecutive waypoints joined by straight motions) for `checker`'s
    /// vehicle and resolution.
    pub fn new(checker: &CollisionChecker, poses: Vec<Pose2>) -> Self {
        let mut index: HashMap<(i32, i32), Vec<u32>> = HashMap::new();
        for (s, w) in poses.windows(2).enumerate() {
            for c in checker.segment_columns(w[0], w[1]) {
                index.entry(c).or_default().push(s as u32);
            }
        }
        Plan {
            poses,
            arcs: Vec::new(),
            index,
        }
    }

    /// A car-like plan: consecutive arcs (each starting where the one before ends, as
    /// [`crate::rrt::curve_arcs`] gives them), indexed and checked as arcs.
    pub fn from_arcs(checker: &CollisionChecker, arcs: Vec<Arc>) -> Self {
        let mut index: HashMap<(i32, i32), Vec<u32>> = HashMap::new();
        let mut poses = Vec::with_capacity(arcs.len() + 1);
        for (s, a) in arcs.iter().enumerate() {
            poses.push(a.from);
            for c in checker.arc_columns(a) {
                index.entry(c).or_default().push(s as u32);
            }
        }
        if let Some(a) = arcs.last() {
            poses.push(a.end());
        }
        Plan { poses, arcs, index }
    }

    /// The arcs of a car-like plan (empty for straight segments).
    pub fn arcs(&self) -> &[Arc] {
        &self.arcs
    }

    /// Whether segment `s` is driven in reverse (only arcs can be).
    pub fn reverse(&self, s: usize) -> bool {
        self.arcs.get(s).is_some_and(|a| a.length < 0.0)
    }

    /// The stretch of segments driven in one direction that holds segment `s`: its first
    /// segment, the pose index where it ends (a cusp or the plan's end), and whether it is
    /// driven in reverse. A straight plan is one forward stretch.
    pub fn stretch(&self, s: usize) -> (usize, usize, bool) {
        let n = self.segments();
        if self.arcs.is_empty() || n == 0 {
            return (0, n, false);
        }
        let s = s.min(n - 1);
        let rev = self.reverse(s);
        let mut lo = s;
        while lo > 0 && self.reverse(lo - 1) == rev {
            lo -= 1;
        }
        let mut hi = s + 1;
        while hi < n && self.reverse(hi) == rev {
            hi += 1;
        }
        (lo, hi, rev)
    }

    /// Whether segment `s` collides in `checker` (its arc, or the straight motion).
    pub fn segment_collides(&self, checker: &CollisionChecker, s: usize) -> bool {
        match self.arcs.get(s) {
            Some(a) => checker.arc_collides(a),
            None => checker.motion_collides(self.poses[s], self.poses[s + 1]),
        }
    }

    pub fn poses(&self) -> &[Pose2] {
        &self.poses
    }

    /// Number of segments.
    pub fn segments(&self) -> usize {
        self.poses.len().saturating_sub(1)
    }

    /// Whether the plan is still free after the voxels `changed` were updated in `checker`
    /// (apply the changes to the checker first). Checks only the segments indexed under the
    /// changed columns, in path order.
    pub fn revalidate(&self, checker: &CollisionChecker, changed: &[VoxelIndex]) -> Validity {
        let (k0, k1) = checker.layers();
        let mut segs: Vec<u32> = Vec::new();
        for v in changed {
            if v[2] < k0 || v[2] > k1 {
                continue;
            }
            if let Some(list) = self.index.get(&(v[0], v[1])) {
                segs.extend_from_slice(list);
            }
        }
        segs.sort_unstable();
        segs.dedup();
        for s in segs {
            let s = s as usize;
            if self.segment_collides(checker, s) {
                return Validity::Invalid {
                    first_bad_segment: s,
                };
            }
        }
        Validity::Valid
    }

    /// Every segment checked from scratch (for tests and after large map changes).
    pub fn validate_all(&self, checker: &CollisionChecker) -> Validity {
        for s in 0..self.segments() {
            if self.segment_collides(checker, s) {
                return Validity::Invalid {
                    first_bad_segment: s,
                };
            }
        }
        Validity::Valid
    }

    /// A new plan from `current` to the goal that reuses the valid tail of this one: RRT*
    /// toward the first waypoint after the last broken segment whose remaining path is still
    /// free, then that tail; a full replan when no tail survives.
    pub fn repair(
        &self,
        checker: &CollisionChecker,
        current: Pose2,
        goal: Goal,
        cfg: &RrtConfig,
    ) -> Result<Plan, PlanError> {
        // the longest suffix that is still free
        let mut tail_from = self.poses.len().saturating_sub(1);
        while tail_from > 0
            && !checker.motion_collides(self.poses[tail_from - 1], self.poses[tail_from])
        {
            tail_from -= 1;
        }
        if tail_from == 0 {
            // the whole plan is free: keep it from the waypoint nearest to `current`
            tail_from = 1.min(self.poses.len().saturating_sub(1));
        }
        let join = self.poses[tail_from.min(self.poses.len() - 1)];
        let bridge_goal = Goal {
            x: join.x,
            y: join.y,
            radius: 0.05,
        };
        if let Ok(b) = plan_rrt(checker, current, bridge_goal, cfg) {
            let mut poses = b.path;
            let last = poses[poses.len() - 1];
            if !checker.motion_collides(last, join) {
                poses.push(join);
                poses.extend_from_slice(&self.poses[tail_from + 1..]);
                poses.dedup_by(|a, b| a == b);
                return Ok(Plan::new(checker, poses));
            }
        }
        let full = plan_rrt(checker, current, goal, cfg)?;
        Ok(Plan::new(checker, full.path))
    }
}
