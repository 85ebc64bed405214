//! The planning loop: revalidation of the plan against the changed voxels, (re)planning with
//! the two views and the two budgets, the reaction metric, and the stopped state.
use super::{Agent, AgentState, CarMotion, EventKind, StopReason, MAX_ESCAPES};
use lidarnav_collision::VoxelIndex;
use lidarnav_core::HostTime;
use lidarnav_core::Pose2;
use lidarnav_planning::complete::{goal_blockers, goal_has_free_pose};
use lidarnav_planning::rrt::curve_arcs;
use lidarnav_planning::{
    plan_rrt, search_complete, xy_length, Bounds, CompleteConfig, Connection, Goal, Plan,
    PlanError, Reach, RrtConfig, Validity,
};
use std::time::Instant;

/// The reaction target, s: a plan that avoids a newly mapped obstacle within one revolution
/// of the LiDAR at 10 Hz. Longer reactions are logged as `slow_reaction` events.
pub const REACTION_TARGET_S: f64 = 0.1;

impl Agent {
    /// Revalidates the plan against the changed grid voxels; `oldest` is the host time (s) of
    /// the oldest return in the map update that changed them (the reaction's start).
    pub(super) fn revalidate(&mut self, now: HostTime, changed: &[VoxelIndex], oldest: f64) {
        let Some(plan) = &self.plan else { return };
        let t0 = Instant::now();
        let view = if self.plan_tight {
            &self.tight
        } else {
            &self.planner
        };
        let v = plan.revalidate(view, changed);
        self.metrics.revalidation.push(t0.elapsed().as_secs_f64());
        if let Validity::Invalid { first_bad_segment } = v {
            if first_bad_segment + 1 >= self.seg {
                self.event(
                    now,
                    EventKind::PlanInvalid,
                    format!("segment {first_bad_segment} now collides"),
                );
                if self.reaction_from.is_none() && oldest.is_finite() {
                    let t = now.as_secs_f64();
                    self.reaction_from = Some((oldest.min(t), t));
                }
                self.replan(now, true, true);
            }
        }
    }

    /// The planning area, grown to hold the rover with a metre around it (a rover pushed out
    /// of the area must still be able to plan its way back).
    fn planning_bounds(&self) -> Bounds {
        let mut b = self.cfg.area;
        if let Some(p) = self.pose2() {
            b.xmin = b.xmin.min(p.x - 1.0);
            b.xmax = b.xmax.max(p.x + 1.0);
            b.ymin = b.ymin.min(p.y - 1.0);
            b.ymax = b.ymax.max(p.y + 1.0);
        }
        b
    }

    fn rrt_config(&self, quick: bool) -> RrtConfig {
        let p = &self.cfg.planner;
        RrtConfig {
            time_limit: Some(if quick {
                p.replan_time_limit_s.min(p.time_limit_s)
            } else {
                p.time_limit_s
            }),
            time_limit_unsolved: quick.then(|| {
                p.replan_search_limit_s
                    .max(p.replan_time_limit_s.min(p.time_limit_s))
            }),
            max_iterations: Some(self.cfg.planner.max_iterations),
            seed: self
                .cfg
                .planner
                .seed
                .wrapping_add(self.metrics.replans as u64),
            bounds: Some(self.planning_bounds()),
            connection: self.connection(),
            ..RrtConfig::default()
        }
    }

    /// The planner's connection for the configured [`CarMotion`].
    pub(super) fn connection(&self) -> Connection {
        match self.cfg.planner.car {
            CarMotion::Straight => Connection::Straight,
            CarMotion::ReedsShepp => {
                // metres in reverse cost the time they take: the rover reverses slower
                let f = &self.cfg.follower;
                let forward = f.cruise_speed_mps.min(self.cfg.vehicle.max_speed_mps);
                let reverse = f.reverse_speed_mps.min(forward).max(1e-3);
                Connection::ReedsShepp {
                    radius: self.cfg.vehicle.min_turn_radius(),
                    reverse_weight: (forward / reverse).max(1.0),
                }
            }
        }
    }

    /// Plans from the current pose to the current waypoint; on failure stops with the reason.
    /// `quick`: the short budget of a replan while driving (a failure stops the rover, and
    /// the retries while stopped take the full budget).
    pub(super) fn replan(&mut self, now: HostTime, is_replan: bool, quick: bool) {
        let Some(start) = self.pose2() else { return };
        let Some(&[gx, gy]) = self.mission.waypoints.get(self.wp) else {
            return;
        };
        let goal = Goal {
            x: gx,
            y: gy,
            radius: self.cfg.planner.goal_radius_m,
        };
        let cfg = self.rrt_config(quick);
        let t0 = Instant::now();
        let mut tight = false;
        let mut res = plan_rrt(&self.planner, start, goal, &cfg);
        if matches!(
            res,
            Err(PlanError::StartInCollision(_) | PlanError::GoalInCollision(_))
        ) {
            // the rover, or every pose at the waypoint, is too close to an obstacle for the
            // plan margin: plan with the plain margin (both checks cost next to nothing)
            tight = true;
            res = plan_rrt(&self.tight, start, goal, &cfg);
        }
        let mut complete = false;
        let res = match res {
            Ok(out) => Ok((out.path, Some(out.vertices))),
            Err(e) => {
                let r = self.search_harder(start, goal, &mut tight, e, quick);
                complete = r.is_ok();
                r.map(|p| (p, None))
            }
        };
        self.metrics.planning.push(t0.elapsed().as_secs_f64());
        if is_replan {
            self.metrics.replans += 1;
        }
        match res {
            Ok((path, vertices)) => {
                let view = if tight { &self.tight } else { &self.planner };
                // a car-like plan is the arcs the rover drives (10 cm pieces, each indexed
                // and revalidated as an arc); a plan that is the start alone, or the complete
                // search's lattice path, stays poses
                let arcs = vertices
                    .map(|v| curve_arcs(&v, cfg.connection, 0.1))
                    .unwrap_or_default();
                let plan = if arcs.is_empty() {
                    Plan::new(view, path)
                } else {
                    Plan::from_arcs(view, arcs)
                };
                self.plan_tight = tight;
                if complete {
                    self.metrics.complete_paths += 1;
                }
                self.event(
                    now,
                    if is_replan {
                        EventKind::Replanned
                    } else {
                        EventKind::Planned
                    },
                    format!(
                        "to waypoint {} ({gx:.2}, {gy:.2}): {:.2} m in {} poses{}",
                        self.wp + 1,
                        xy_length(plan.poses()),
                        plan.poses().len(),
                        if complete {
                            " (complete search; the sampler found none)"
                        } else {
                            ""
                        }
                    ),
                );
                // a car-like plan that starts in the other direction than the rover moves:
                // stand still first, as at a cusp
                self.cusp_wait = self.cfg.planner.car == CarMotion::ReedsShepp
                    && plan.reverse(0) != (self.last_cmd.speed_mps < 0.0);
                self.plan = Some(plan);
                self.plan_seq += 1;
                self.escape = None;
                self.escape_view = None;
                self.backed_out = false;
                self.escapes_left = MAX_ESCAPES;
                self.end_wait();
                let mut slow = None;
                if let Some((t_ret, t_map)) = self.reaction_from.take() {
                    let wall = self.tick_wall.map_or(0.0, |w| w.elapsed().as_secs_f64());
                    let t = now.as_secs_f64();
                    self.metrics.reaction.push(t - t_ret + wall);
                    if t - t_ret + wall > REACTION_TARGET_S {
                        // say what made it slow: the events since the map update
                        let steps: Vec<String> = self
                            .events
                            .iter()
                            .filter(|e| e.t >= t_map - 1e-6)
                            .map(|e| match &e.reason {
                                Some(r) => match r.cause() {
                                    Some(c) => format!("{} ({}: {c})", e.kind, r.kind()),
                                    None => format!("{} ({})", e.kind, r.kind()),
                                },
                                None => e.kind.to_string(),
                            })
                            .collect();
                        slow = Some(format!(
                            "{:.0} ms from the first return, {:.0} ms after the map update: {}",
                            (t - t_ret + wall) * 1e3,
                            (t - t_map + wall) * 1e3,
                            steps.join(" → ")
                        ));
                    }
                    self.metrics.reaction_after_map.push(t - t_map + wall);
                }
                if let Some(detail) = slow {
                    self.event(now, EventKind::SlowReaction, detail);
                }
                self.seg = 0;
                if self.state != AgentState::Driving {
                    self.state = AgentState::Driving;
                }
            }
            Err(reason) => {
                self.metrics.plans_failed += 1;
                self.plan = None;
                if quick {
                    // a replan while driving failed on its short budget: the first retry
                    // with the full budget comes right after the next map update
                    self.last_retry = None;
                    self.failed_retries = 0;
                }
                self.stop(now, reason);
            }
        }
    }

    /// Why the sampler found no path, decided: a goal whose every pose collides even with
    /// the plain margin is occupied (its voxels named); after a sampler that ran out of
    /// budget (not in a quick replan), the complete search in the planner view and then the
    /// plain-margin view either finds the path (`tight` says in which view), proves that
    /// none exists, or stays undecided within its budget, which doubles with every failed
    /// retry (up to 4×).
    fn search_harder(
        &mut self,
        start: Pose2,
        goal: Goal,
        tight: &mut bool,
        e: PlanError,
        quick: bool,
    ) -> Result<Vec<Pose2>, StopReason> {
        let waypoint = self.wp + 1;
        let at = [goal.x, goal.y];
        if matches!(e, PlanError::GoalInCollision(_) | PlanError::NoPath { .. }) {
            // RRT* tried the plain-margin view already; an object whose inside was never
            // seen leaves unknown (free) space there, so a goal inside one is occupied when
            // an occupied voxel lies within its disk and no pose of the disk is free in the
            // conservative view (occupied or unseen all round)
            let block = goal_blockers(&self.tight, &goal);
            let res = self.tight.grid().resolution();
            let on_goal = block.voxels > 0
                && (block.nearest[0] - goal.x).hypot(block.nearest[1] - goal.y)
                    <= goal.radius + res / 2.0;
            let seen_free = || goal_has_free_pose(&self.checker, &goal);
            if !goal_has_free_pose(&self.tight, &goal) {
                return Err(StopReason::GoalOccupied {
                    waypoint,
                    goal: at,
                    block,
                    unseen: false,
                });
            }
            if on_goal && !seen_free() {
                return Err(StopReason::GoalOccupied {
                    waypoint,
                    goal: at,
                    block,
                    unseen: true,
                });
            }
        }
        match &e {
            PlanError::GoalInCollision(_) | PlanError::NoPath { .. } if !quick => {}
            _ => return Err(StopReason::NoPath { waypoint, error: e }),
        }
        let mut cfg = CompleteConfig::new(self.planning_bounds());
        cfg.max_expansions = self
            .cfg
            .planner
            .complete_expansions
            .saturating_mul(1 << self.failed_retries.min(2));
        let mut verdict = None;
        for in_tight in [false, true] {
            if *tight && !in_tight {
                continue;
            }
            let view = if in_tight { &self.tight } else { &self.planner };
            match search_complete(view, start, goal, &cfg) {
                Ok(Reach::Path { poses, .. }) => {
                    *tight = in_tight;
                    return Ok(poses);
                }
                Ok(r) => verdict = Some(r),
                Err(PlanError::StartInCollision(_)) if !in_tight => {}
                Err(e) => return Err(StopReason::NoPath { waypoint, error: e }),
            }
        }
        Err(match verdict {
            Some(Reach::GoalOccupied(block)) => StopReason::GoalOccupied {
                waypoint,
                goal: at,
                block,
                unseen: false,
            },
            Some(Reach::NoPath { proof, .. }) => StopReason::NoPathExists {
                waypoint,
                goal: at,
                proof,
            },
            Some(Reach::Undecided { expansions }) => StopReason::SearchBudget {
                waypoint,
                sampler: e,
                expansions,
            },
            Some(Reach::Path { .. }) | None => StopReason::NoPath { waypoint, error: e },
        })
    }

    pub(super) fn stop(&mut self, now: HostTime, reason: StopReason) {
        // (an unreachable waypoint is said once per waypoint)
        let same_kind = match &self.state {
            AgentState::Stopped(r) => {
                r.same_cause(&reason)
                    && (!reason.is_unreachable() || r.waypoint() == reason.waypoint())
            }
            _ => false,
        };
        if !matches!(self.state, AgentState::Stopped(_)) {
            self.metrics.stops += 1;
        }
        if reason.is_unreachable() {
            // waiting for a path (or the operator) is no reaction: the sample pending ends here
            self.reaction_from = None;
            if self.unreachable_since.is_none() {
                self.unreachable_since = Some((now, now));
                self.metrics.waits += 1;
            }
        } else {
            self.end_wait();
        }
        // one event per cause: a retry that fails for the same reason with other numbers
        // (pose, iterations) only updates the state
        if !same_kind {
            self.reason_event(now, EventKind::Stop, reason.clone());
        }
        self.state = AgentState::Stopped(reason);
    }
}
