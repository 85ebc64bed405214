//! Control: the follower drives the plan; the safety rules (see `safety`) may slow, hold or
//! stop it.
use super::{Agent, AgentState, EventKind, StopReason, MAX_TURN_ESCAPES};
use crate::follow::DriveCommand;
use lidarnav_core::HostTime;

impl Agent {
    pub(super) fn control(&mut self, now: HostTime) -> DriveCommand {
        self.last_hold = None;
        let Some((pose_t, _)) = self.pose else {
            return DriveCommand::STOP;
        };
        if now.secs_since(pose_t) > self.cfg.safety.max_pose_age_s {
            let gap = self.pose_gap(now);
            self.stop(now, StopReason::NoFreshPose { gap });
            return DriveCommand::STOP;
        }
        let Some(pose) = self.pose2() else {
            return DriveCommand::STOP;
        };
        match self.state.clone() {
            AgentState::Done => return DriveCommand::STOP,
            AgentState::Initialising => {
                let started = self.first_host.map(|t| now.secs_since(t)).unwrap_or(0.0);
                if started < self.cfg.safety.init_s || self.metrics.map_updates < 4 {
                    return DriveCommand::STOP;
                }
                self.event(
                    now,
                    EventKind::Ready,
                    "every sensor delivers; first map built".into(),
                );
                self.replan(now, false, false);
                if self.state != AgentState::Driving {
                    return DriveCommand::STOP;
                }
            }
            AgentState::Stopped(_) => {
                // try again after a map update, at most every `retry_s` (a failing RRT*
                // spends its whole budget, and the map changes little in a quarter turn)
                let p = &self.cfg.planner;
                let interval = (p.retry_s * f64::from(1u32 << self.failed_retries.min(8)))
                    .min(p.retry_max_s.max(p.retry_s));
                let due = self
                    .last_retry
                    .is_none_or(|t| now.secs_since(t) >= interval);
                if self.metrics.map_updates > 0 && self.packets_since_update == 0 && due {
                    self.last_retry = Some(now);
                    self.replan(now, true, false);
                    if self.state != AgentState::Driving {
                        self.failed_retries = self.failed_retries.saturating_add(1);
                        // still stuck after an escape: another one may be possible now
                        if self.escape.is_none() && self.escapes_left > 0 {
                            self.backed_out = false;
                        }
                    }
                }
                // a waypoint that cannot be reached: the mission policy (hold, skip, move)
                self.unreachable_policy(now);
                if matches!(self.state, AgentState::Done) {
                    return DriveCommand::STOP;
                }
                if self.state != AgentState::Driving {
                    return self.back_out(now, pose);
                }
            }
            AgentState::Driving => {}
        }
        let Some(plan) = &self.plan else {
            return DriveCommand::STOP;
        };
        // safety: the stretch ahead must still be free
        let poses = plan.poses();
        let path: Vec<[f64; 2]> = poses.iter().map(|p| [p.x, p.y]).collect();
        // speed follows the distance to known obstacles; unknown space is handled by the
        // horizon rule below (the next 1.2 m must be free in the conservative view, more than
        // the braking distance at the top speed)
        let clearance = self.tight.clearance(pose, 3.0);
        // a car-like plan is driven stretch by stretch between its cusps, forward or in
        // reverse; a straight plan is one forward stretch
        let (lo, hi, reverse) = plan.stretch(self.seg);
        let last = hi + 1 >= path.len();
        if self.cusp_wait {
            // at a cusp: stand still before changing direction
            if self.speed > 0.05 {
                return DriveCommand::STOP;
            }
            self.cusp_wait = false;
        }
        let f = &self.cfg.follower;
        let tol = if last {
            f.goal_tolerance_m
        } else {
            f.cusp_tolerance_m
        };
        let mut out = self.follower.step_gear(
            pose,
            &path[lo..=hi],
            self.seg.saturating_sub(lo),
            self.speed,
            clearance,
            reverse,
            tol,
        );
        out.segment += lo;
        self.seg = out.segment;
        if out.reached && !last {
            // the cusp: stop, then the next stretch from its first segment
            self.seg = hi;
            self.cusp_wait = true;
            return DriveCommand::STOP;
        }
        if out.reached {
            self.metrics.waypoints_reached += 1;
            self.event(
                now,
                EventKind::Waypoint,
                format!("reached waypoint {}", self.wp + 1),
            );
            self.wp += 1;
            self.plan = None;
            self.turns_left = MAX_TURN_ESCAPES;
            if self.wp >= self.mission.waypoints.len() {
                self.state = AgentState::Done;
                let detail = match self.metrics.skipped.len() {
                    0 => "every waypoint reached".to_string(),
                    n => format!(
                        "mission over: {} waypoints reached, {n} skipped",
                        self.metrics.waypoints_reached
                    ),
                };
                self.event(now, EventKind::Done, detail);
                return DriveCommand::STOP;
            }
            self.replan(now, false, false);
            return DriveCommand::STOP;
        }
        self.guard(now, pose, out)
    }
}
