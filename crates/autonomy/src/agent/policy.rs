//! The mission policy for a waypoint that cannot be reached in the known map
//! ([`StopReason::is_unreachable`]): hold for the operator, skip it after a patience, or move
//! it to the nearest free pose ([`MissionPolicy`](super::MissionPolicy)). What the rover
//! will do is said once per waypoint (an [`EventKind::Waiting`] event); the time it waits is
//! counted as waiting (`AgentMetrics::waits`, `waiting_s`), never as a reaction.
use super::{Agent, AgentState, EventKind, OnUnreachable, PolicyAction, StopReason};
use crate::follow::PurePursuit;
use lidarnav_core::HostTime;
use lidarnav_planning::complete::nearest_free_position;

impl Agent {
    /// Ends a wait under way (a plan was found, the waypoint skipped or replaced), counting
    /// its time.
    pub(super) fn end_wait(&mut self) {
        self.unreachable_since = None;
    }

    /// Applies the mission policy while the rover is stopped for an unreachable waypoint;
    /// called every control tick of the stopped state.
    pub(super) fn unreachable_policy(&mut self, now: HostTime) {
        let reason = match &self.state {
            AgentState::Stopped(r) if r.is_unreachable() => r.clone(),
            _ => return,
        };
        let Some((since, counted)) = self.unreachable_since else {
            return;
        };
        self.metrics.waiting_s += now.secs_since(counted).max(0.0);
        self.unreachable_since = Some((since, now));
        let Some(&at) = self.mission.waypoints.get(self.wp) else {
            return;
        };
        let p = self.cfg.mission;
        let n = self.wp + 1;
        let movable = p.on_unreachable == OnUnreachable::Move && self.moved_wp != Some(self.wp);
        if self.announced != Some(self.wp) {
            self.announced = Some(self.wp);
            let what = match p.on_unreachable {
                OnUnreachable::Hold => "holding for the operator".to_string(),
                OnUnreachable::Skip => format!(
                    "skipping it after {:.1} s unless a path appears",
                    p.patience_s
                ),
                OnUnreachable::Move if movable => format!(
                    "moving it to the nearest free pose within {:.2} m",
                    p.move_radius_m
                ),
                OnUnreachable::Move => "moved once already; holding for the operator".into(),
            };
            self.event(
                now,
                EventKind::Waiting,
                format!(
                    "waypoint {n} cannot be reached ({}); {what} (mission.on_unreachable = {})",
                    reason.kind(),
                    match p.on_unreachable {
                        OnUnreachable::Hold => "hold",
                        OnUnreachable::Skip => "skip",
                        OnUnreachable::Move => "move",
                    }
                ),
            );
        }
        match p.on_unreachable {
            OnUnreachable::Hold => {}
            OnUnreachable::Skip => {
                if now.secs_since(since) >= p.patience_s {
                    self.skip_waypoint(now, at, reason);
                }
            }
            OnUnreachable::Move if movable => {
                self.moved_wp = Some(self.wp);
                match nearest_free_position(&self.tight, at, p.move_radius_m) {
                    Some(q) => {
                        let to = [q.x, q.y];
                        self.metrics.moved.push(PolicyAction {
                            waypoint: n,
                            at,
                            moved_to: Some(to),
                            kind: reason.kind(),
                            reason: reason.clone(),
                            t: now.as_secs_f64(),
                        });
                        self.event(
                            now,
                            EventKind::GoalMoved,
                            format!(
                                "waypoint {n} moved from ({:.2}, {:.2}) to ({:.2}, {:.2}): {reason}",
                                at[0], at[1], to[0], to[1]
                            ),
                        );
                        self.mission.waypoints[self.wp] = to;
                        self.end_wait();
                        self.announced = None;
                        self.last_retry = Some(now);
                        self.failed_retries = 0;
                        self.replan(now, false, false);
                    }
                    None => self.event(
                        now,
                        EventKind::Waiting,
                        format!(
                            "waypoint {n}: no free pose within {:.2} m; holding for the operator",
                            p.move_radius_m
                        ),
                    ),
                }
            }
            OnUnreachable::Move => {}
        }
    }

    /// Skips the current waypoint (listed with its reason) and plans to the next one.
    fn skip_waypoint(&mut self, now: HostTime, at: [f64; 2], reason: StopReason) {
        let n = self.wp + 1;
        self.event(
            now,
            EventKind::Skipped,
            format!(
                "skipped waypoint {n} ({:.2}, {:.2}): {reason}",
                at[0], at[1]
            ),
        );
        self.metrics.skipped.push(PolicyAction {
            waypoint: n,
            at,
            moved_to: None,
            kind: reason.kind(),
            reason,
            t: now.as_secs_f64(),
        });
        self.end_wait();
        self.wp += 1;
        self.plan = None;
        self.seg = 0;
        self.follower = PurePursuit::new(self.cfg.follower, self.cfg.vehicle);
        self.turns_left = super::MAX_TURN_ESCAPES;
        self.failed_retries = 0;
        self.last_retry = Some(now);
        if self.wp >= self.mission.waypoints.len() {
            self.state = AgentState::Done;
            self.event(
                now,
                EventKind::Done,
                format!(
                    "mission over: {} waypoints reached, {} skipped",
                    self.metrics.waypoints_reached,
                    self.metrics.skipped.len()
                ),
            );
            return;
        }
        self.replan(now, false, false);
    }
}
