//! The safety rules: the margin stop, the horizon check, holds and creeping into space not
//! seen yet, the predicted-motion check, safety replans, and the back-out of a stuck rover.
//!
//! `control` hands every command of the follower to [`Agent::guard`]: the rover within the
//! plain margin of something occupied stops ([`StopReason::MarginStop`]); the plan's next
//! stretch must be free in the conservative view (blocked: [`StopReason::BlockedAhead`],
//! replan; over floor not seen yet: [`HoldReason::UnseenAhead`], hold, and creep on after
//! [`HOLD_CREEP_AFTER_S`]); the motion predicted half a second ahead must be free (into
//! something known: [`StopReason::PredictedCollision`], replan; into space not seen yet:
//! [`HoldReason::PredictedIntoUnseen`]).
use super::{Agent, AgentState, CarMotion, EventKind, HoldReason, StopReason};
use crate::follow::{DriveCommand, FollowOutput};
use lidarnav_collision::{Arc, CollisionChecker};
use lidarnav_core::{HostTime, Pose2};
use lidarnav_planning::Plan;

/// Length of the escape manoeuvre when the rover is too close to an obstacle to plan, m.
pub const ESCAPE_M: f64 = 0.35;
/// Speed of the escape manoeuvre, m/s.
pub const ESCAPE_SPEED_MPS: f64 = 0.3;
/// Escapes in a row without a plan found in between.
pub const MAX_ESCAPES: u32 = 4;
/// Safety-check replans in a row without driving on before the rover stops.
pub const MAX_SAFETY_REPLANS: u32 = 3;
/// Reversing turns per waypoint (each turns the heading by `ESCAPE_M` × the curvature at
/// full lock: 36° for the default rover, so eight make a full turn-around with room to spare).
pub const MAX_TURN_ESCAPES: u32 = 8;
/// How long the rover holds in front of space not seen yet before it creeps on, s.
pub const HOLD_CREEP_AFTER_S: f64 = 2.0;

/// The pose after driving the signed arc length `s` (negative: reversing) at curvature `k`
/// from `p` (exact bicycle-model arc of the rear axle).
pub fn arc(p: Pose2, k: f64, s: f64) -> Pose2 {
    let yaw = p.yaw + k * s;
    if k.abs() < 1e-9 {
        return Pose2::new(p.x + s * p.yaw.cos(), p.y + s * p.yaw.sin(), p.yaw);
    }
    Pose2::new(
        p.x + (yaw.sin() - p.yaw.sin()) / k,
        p.y - (yaw.cos() - p.yaw.cos()) / k,
        yaw,
    )
}

/// Where the bicycle model is after `dt` at a constant command.
pub fn predict(p: Pose2, cmd: DriveCommand, wheelbase: f64, dt: f64) -> Pose2 {
    let w = cmd.speed_mps * cmd.steer_rad.tan() / wheelbase;
    let n = 10;
    let h = dt / n as f64;
    let mut q = p;
    for _ in 0..n {
        q = Pose2::new(
            q.x + cmd.speed_mps * q.yaw.cos() * h,
            q.y + cmd.speed_mps * q.yaw.sin() * h,
            q.yaw + w * h,
        );
    }
    q
}

impl Agent {
    /// The safety rules on the follower's output `out` at `pose` (see the module's doc): the
    /// command to send this tick.
    pub(super) fn guard(
        &mut self,
        now: HostTime,
        pose: Pose2,
        mut out: FollowOutput,
    ) -> DriveCommand {
        // the rover itself within the plain margin of something occupied (the follower cut a
        // corner, or the obstacle was seen late): stop here — the checks below look at motions
        // from a free pose only — and let the stopped state's escape and replanning take over
        if self.tight.collides(pose) {
            self.metrics.margin_stops += 1;
            self.reason_event(now, EventKind::Safety, StopReason::MarginStop);
            self.plan = None;
            self.replan(now, true, false);
            return DriveCommand::STOP;
        }
        // the follower's command at creep speed, for the creep rules below
        let creep = DriveCommand {
            steer_rad: out.command.steer_rad,
            speed_mps: out.command.speed_mps.signum()
                * out
                    .command
                    .speed_mps
                    .abs()
                    .min(self.cfg.follower.creep_speed_mps),
        };
        let mut held = false;
        // the stretch just ahead must be free in the conservative view (seen floor, nothing
        // occupied): beyond it the plan may run through space not seen yet
        let horizon = self.plan.as_ref().and_then(|plan| {
            if plan.arcs().is_empty() {
                self.horizon_blocked(pose, plan.poses())
            } else {
                self.horizon_blocked_arcs(pose, plan)
            }
        });
        match horizon {
            None => {}
            Some(true) => {
                self.reason_event(now, EventKind::Safety, StopReason::BlockedAhead);
                self.safety_replan(now, false);
                return DriveCommand::STOP;
            }
            Some(false) => {
                // the plan runs over space not seen yet (free in the plain-margin view):
                // hold, and after HOLD_CREEP_AFTER_S creep on (space in an obstacle's
                // shadow may never be seen from here); the checks below still apply
                self.metrics.holds += 1;
                self.last_hold = Some(HoldReason::UnseenAhead);
                held = true;
                let since = *self.hold_since.get_or_insert(now);
                if now.secs_since(since) < HOLD_CREEP_AFTER_S {
                    return DriveCommand::STOP;
                }
                out.command = creep;
                self.metrics.creeps_into_unknown += 1;
            }
        }
        // predicted pose half a second ahead must not collide; the follower's arc can swing
        // the box's front wider than the plan (whose segments turn the box along them), so
        // at cruise speed that half second may reach an obstacle the plan passes: try the
        // same arc at creep speed (a quarter of the reach) before refusing the plan
        let mut cmd = out.command;
        let mut blocked =
            self.command_collides(&self.checker, pose, cmd) && !self.checker.collides(pose);
        if blocked
            && creep.speed_mps.abs() < out.command.speed_mps.abs()
            && !self.command_collides(&self.checker, pose, creep)
        {
            self.metrics.creeps += 1;
            out.command = creep;
            cmd = creep;
            blocked = false;
        }
        if blocked {
            // into something known: replan; into space not seen yet: hold until it is seen
            // (replanning would find the same plan, which is free in the planner's view)
            if self.command_collides(&self.tight, pose, cmd) {
                self.reason_event(now, EventKind::Safety, StopReason::PredictedCollision);
                self.safety_replan(now, true);
            } else {
                self.metrics.holds += 1;
                self.last_hold = Some(HoldReason::PredictedIntoUnseen);
                // space beside an obstacle that the LiDAR never sees (its shadow) would hold
                // the rover for ever: after HOLD_CREEP_AFTER_S it creeps on where the
                // plain-margin view (occupied only) is free, stopping at the first voxel
                // seen occupied within the margin (the check above)
                let since = *self.hold_since.get_or_insert(now);
                if now.secs_since(since) >= HOLD_CREEP_AFTER_S
                    && !self.command_collides(&self.tight, pose, creep)
                {
                    self.metrics.creeps_into_unknown += 1;
                    return creep;
                }
            }
            return DriveCommand::STOP;
        }
        if !held {
            // a tick without a hold: the next hold waits again
            self.hold_since = None;
        }
        // driving on: the retries of the last stop are over
        self.safety_replans = 0;
        self.failed_retries = 0;
        self.turn_around = false;
        out.command
    }

    /// Whether the motion of `cmd` for the 0.5 s prediction from `pose` collides in `view`.
    /// Car-like plans check the arc the command drives (forward or in reverse, exact); the
    /// straight planner's loop checks the straight motion to the predicted pose.
    fn command_collides(&self, view: &CollisionChecker, pose: Pose2, cmd: DriveCommand) -> bool {
        let wb = self.cfg.vehicle.wheelbase_m;
        match self.cfg.planner.car {
            CarMotion::Straight => view.motion_collides(pose, predict(pose, cmd, wb, 0.5)),
            CarMotion::ReedsShepp => view.arc_collides(&Arc::new(
                pose,
                cmd.steer_rad.tan() / wb,
                0.5 * cmd.speed_mps,
            )),
        }
    }

    /// A quick replan because a safety check refused the plan ahead. The planner's view
    /// (unknown is free, 12 cm more margin) can keep producing plans that the conservative
    /// view refuses just ahead; after [`MAX_SAFETY_REPLANS`] such replans without driving on,
    /// the rover stops and the stopped state's backed-off retries take over (each refused
    /// replan used to cost a planning budget per control tick). `arc_refused`: the follower's
    /// arc onto the plan was what collided — a plan the rover cannot turn onto forward where
    /// it stands (a goal behind it, an obstacle beside it); the stop then turns by reversing
    /// (see [`Agent::back_out`]).
    fn safety_replan(&mut self, now: HostTime, arc_refused: bool) {
        self.safety_replans += 1;
        if self.safety_replans > MAX_SAFETY_REPLANS {
            self.safety_replans = 0;
            self.turn_around = arc_refused;
            self.plan = None;
            self.failed_retries = self.failed_retries.saturating_add(1);
            self.last_retry = Some(now);
            self.stop(now, StopReason::EveryPlanBlocked);
            return;
        }
        self.replan(now, true, true);
    }
}

impl Agent {
    /// The escape manoeuvre of a stuck rover. While stopped because even the plain-margin
    /// planner finds the rover's own pose inside an obstacle's margin (it drove too close,
    /// or was pushed), the rover moves [`ESCAPE_M`] along one arc at [`ESCAPE_SPEED_MPS`]:
    /// straight back, back at full lock either way, or forward at full lock either way —
    /// the first whose swept box is free in the conservative view *without* the margin
    /// (unknown space counts as occupied; the LiDAR sees all round) and whose end pose is
    /// free in both views *with* it, so that planning can start from there. One escape per
    /// stop; it is checked again on every tick and abandoned when it no longer holds.
    /// Otherwise the rover stands still.
    ///
    /// The same manoeuvre turns the rover where it cannot turn forward: stopped because every
    /// new plan's follower arc collided ([`StopReason::EveryPlanBlocked`] after refused
    /// predicted motions — a goal behind the rover with an obstacle in the way of a forward
    /// U-turn), it reverses [`ESCAPE_M`] at full lock steering away from the goal's side,
    /// which turns its heading towards the goal (a multi-point turn, at most
    /// [`MAX_TURN_ESCAPES`] per waypoint), under the same checks.
    pub(super) fn back_out(&mut self, now: HostTime, pose: Pose2) -> DriveCommand {
        let inside = matches!(&self.state, AgentState::Stopped(r) if r.is_start_in_collision());
        let turning = self.turn_around
            && self.turns_left > 0
            && self.state == AgentState::Stopped(StopReason::EveryPlanBlocked);
        let left = if turning {
            self.turns_left
        } else {
            self.escapes_left
        };
        if !(inside || turning) || self.backed_out || (self.escape.is_none() && left == 0) {
            return DriveCommand::STOP;
        }
        let (cmd, from) = match self.escape {
            Some(e) => e,
            None => {
                let chosen = if turning {
                    self.choose_turn(pose)
                } else {
                    self.choose_escape(pose)
                };
                let Some(cmd) = chosen else {
                    // nothing free around: wait for the map (or an operator); the retries go on
                    self.backed_out = true;
                    self.escape_view = None;
                    return DriveCommand::STOP;
                };
                let why = if turning {
                    "cannot turn onto the plan forward here: reversing"
                } else {
                    "too close to an obstacle to plan: moving"
                };
                self.event(
                    now,
                    EventKind::BackOut,
                    format!(
                        "{why} {ESCAPE_M} m at speed {:.1} m/s, steering {:.0}°",
                        cmd.speed_mps,
                        cmd.steer_rad.to_degrees()
                    ),
                );
                self.metrics.back_outs += 1;
                if turning {
                    self.turns_left -= 1;
                } else {
                    self.escapes_left -= 1;
                }
                self.escape = Some((cmd, pose));
                (cmd, pose)
            }
        };
        let done = from.distance(&pose);
        let chord = self.escape_chord(cmd);
        if done >= 0.95 * chord || !self.escape_holds(pose, cmd, (chord - done).max(0.0)) {
            // out (or no longer safe): stop and plan again right away
            self.escape = None;
            self.escape_view = None;
            self.backed_out = true;
            self.last_retry = None;
            self.failed_retries = 0;
            return DriveCommand::STOP;
        }
        cmd
    }

    /// Chord length of the escape arc of `cmd`.
    fn escape_chord(&self, cmd: DriveCommand) -> f64 {
        let k = cmd.steer_rad.tan() / self.cfg.vehicle.wheelbase_m;
        if k.abs() < 1e-9 {
            ESCAPE_M
        } else {
            2.0 * (0.5 * k * ESCAPE_M).sin().abs() / k.abs()
        }
    }

    fn choose_escape(&mut self, pose: Pose2) -> Option<DriveCommand> {
        let lock = self.cfg.vehicle.max_steer_deg.to_radians();
        let sp = ESCAPE_SPEED_MPS;
        self.first_free_escape(
            pose,
            &[
                (-sp, 0.0),
                (-sp, lock),
                (-sp, -lock),
                (sp, lock),
                (sp, -lock),
            ],
        )
    }

    /// The reversing turn: full lock away from the current waypoint's side (which turns the
    /// heading towards it), else straight back (room for the next forward arc).
    fn choose_turn(&mut self, pose: Pose2) -> Option<DriveCommand> {
        let goal = self.mission.waypoints.get(self.wp)?;
        let bearing = (goal[1] - pose.y).atan2(goal[0] - pose.x);
        let d = (bearing - pose.yaw).sin().atan2((bearing - pose.yaw).cos());
        let lock = self.cfg.vehicle.max_steer_deg.to_radians();
        let sp = ESCAPE_SPEED_MPS;
        // reversing (s < 0) at curvature k turns the heading by k·s: towards a goal on the
        // left (d > 0) means steering right
        let steer = -d.signum() * lock;
        self.first_free_escape(pose, &[(-sp, steer), (-sp, 0.0)])
    }

    /// The first of `(speed, steer)` whose escape arc holds from `pose` (zero-margin
    /// conservative view, kept for the escape's checks).
    fn first_free_escape(&mut self, pose: Pose2, cands: &[(f64, f64)]) -> Option<DriveCommand> {
        let v = self.checker.vehicle().with_margin(0.0);
        let view =
            CollisionChecker::new(self.checker.grid().clone(), v, self.checker.unknown()).ok()?;
        self.escape_view = Some(view);
        for &(speed_mps, steer_rad) in cands {
            let cmd = DriveCommand {
                steer_rad,
                speed_mps,
            };
            if self.escape_holds(pose, cmd, ESCAPE_M) {
                return Some(cmd);
            }
        }
        None
    }

    /// Whether `len` metres of the escape arc of `cmd` from `pose` are free without the
    /// margin (conservative view as of the escape's start) and end where both views are free
    /// with it (live).
    fn escape_holds(&self, pose: Pose2, cmd: DriveCommand, len: f64) -> bool {
        let Some(view) = &self.escape_view else {
            return false;
        };
        let k = cmd.steer_rad.tan() / self.cfg.vehicle.wheelbase_m;
        let s = len * cmd.speed_mps.signum();
        let at = |t: f64| arc(pose, k, s * t);
        let end = at(1.0);
        !view.sweep_collides(at, len, (k * len).abs())
            && !self.tight.collides(end)
            && !self.checker.collides(end)
    }

    /// The horizon length: at least 1.2 m, and always 0.4 m more than the braking distance at
    /// cruise speed.
    fn horizon_m(&self) -> f64 {
        let v = self
            .cfg
            .follower
            .cruise_speed_mps
            .min(self.cfg.vehicle.max_speed_mps);
        let brake = v * v / (2.0 * self.cfg.vehicle.max_accel_mps2.max(0.1));
        (brake + 0.4).max(1.2)
    }

    /// [`Agent::horizon_blocked`] for a car-like plan: the arcs the rover will drive, from its
    /// projection onto the current arc up to the horizon or the next cusp (where it stops;
    /// the stretch after it is checked when it begins), forward or in reverse alike.
    fn horizon_blocked_arcs(&self, pose: Pose2, plan: &Plan) -> Option<bool> {
        let arcs = plan.arcs();
        let (_, hi, _) = plan.stretch(self.seg);
        let mut left = self.horizon_m();
        for (k, a) in arcs.iter().enumerate().take(hi).skip(self.seg) {
            let mut a = *a;
            if k == self.seg {
                // from the projection of the rover onto the arc's chord (arcs are 10 cm)
                let e = a.end();
                let (dx, dy) = (e.x - a.from.x, e.y - a.from.y);
                let l2 = dx * dx + dy * dy;
                let t = if l2 > 0.0 {
                    (((pose.x - a.from.x) * dx + (pose.y - a.from.y) * dy) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                a = Arc::new(a.at(t), a.curvature, a.length * (1.0 - t));
            }
            if a.length.abs() > left {
                a.length = left * a.length.signum();
            }
            if self.checker.arc_collides(&a) {
                return Some(self.tight.arc_collides(&a));
            }
            left -= a.length.abs();
            if left <= 0.0 {
                break;
            }
        }
        None
    }

    /// Checks the plan's next stretch from `pose` (1.2 m, or the braking distance at cruise
    /// speed plus 0.4 m when that is longer) in the conservative view:
    /// `None` when free, `Some(true)` when it is blocked by something occupied (replan),
    /// `Some(false)` when it only runs over floor not seen yet (wait).
    fn horizon_blocked(&self, pose: Pose2, poses: &[Pose2]) -> Option<bool> {
        // along the plan itself, from the rover's projection onto its current segment: the
        // chord from the rover to a later plan pose is not where the plan goes (after a turn
        // it cuts the corner the plan keeps clear of, and refusing every new plan for it
        // stalled `batch:12`); the rover's real motion is the predicted-motion check's job
        let mut from = match (poses.get(self.seg), poses.get(self.seg + 1)) {
            (Some(a), Some(b)) => {
                let (dx, dy) = (b.x - a.x, b.y - a.y);
                let l2 = dx * dx + dy * dy;
                let t = if l2 > 0.0 {
                    (((pose.x - a.x) * dx + (pose.y - a.y) * dy) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                lidarnav_collision::Segment::new(*a, *b).at(t)
            }
            _ => pose,
        };
        let mut left = self.horizon_m();
        for p in poses.iter().skip(self.seg + 1) {
            let d = from.distance(p);
            let to = if d > left && d > 0.0 {
                // the part of the segment within the horizon, yaw interpolated as along the
                // segment (the end's yaw at the cut would turn the box faster than the plan)
                lidarnav_collision::Segment::new(from, *p).at(left / d)
            } else {
                *p
            };
            if self.checker.motion_collides(from, to) {
                let bad = self.tight.motion_collides(from, to);
                if bad {
                    tracing::debug!(
                        seg = self.seg,
                        ?from,
                        ?to,
                        ?pose,
                        planner_collides = self.planner.motion_collides(from, to),
                        plan_tight = self.plan_tight,
                        "horizon blocked in the plain-margin view"
                    );
                }
                return Some(bad);
            }
            left -= d;
            if left <= 0.0 {
                break;
            }
            from = *p;
        }
        None
    }
}
