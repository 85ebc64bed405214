//! Why the rover stops or holds, what the agent is doing, and what it reports: types, not
//! strings. Each reason's `Display` gives the words of the logs and the JSON outputs, and
//! its `kind()` a stable snake_case name to count it by.
use lidarnav_georef::PoseGap;
use lidarnav_planning::{GoalBlock, NoPathProof, PlanError};
use serde::{Serialize, Serializer};
use std::fmt;

/// Why the rover stops: the agent's stopped state, a safety check that stops it for the tick
/// (and replans), or a stop the process orders the [`Vehicle`](crate::Vehicle).
#[derive(Clone, Debug, PartialEq)]
pub enum StopReason {
    /// The planner found no collision-free path to waypoint `waypoint` (counted from 1).
    NoPath { waypoint: usize, error: PlanError },
    /// Every pose of waypoint `waypoint`'s goal disk collides, even with the plain margin:
    /// `block` names the occupied voxels that a box at the goal would touch. `unseen`: an
    /// occupied voxel lies within the disk and the disk's other poses are unseen space (the
    /// inside of an object, which the LiDAR never sees) — occupied as far as seen.
    GoalOccupied {
        waypoint: usize,
        goal: [f64; 2],
        block: GoalBlock,
        unseen: bool,
    },
    /// The complete search proved that no path reaches waypoint `waypoint` in the known map
    /// (even with the plain margin; unknown space counted as free).
    NoPathExists {
        waypoint: usize,
        goal: [f64; 2],
        proof: NoPathProof,
    },
    /// The sampler ran out of budget and the complete search could not decide within its
    /// own: a path may exist; the retries search harder (larger budgets).
    SearchBudget {
        waypoint: usize,
        /// The sampler's last words (`PlanError::NoPath`'s iterations and time).
        sampler: PlanError,
        /// Lattice states the complete search expanded.
        expansions: usize,
    },
    /// The pose estimate is older than `SafetyConfig::max_pose_age_s`: the IMU's attitude or
    /// the fixed RTK positions stopped (the georeferencing needs both). `gap` names the
    /// sensor whose data is missing (`None`: no pose was ever estimated).
    NoFreshPose { gap: Option<PoseGap> },
    /// Safety replans kept producing plans the conservative view refuses just ahead
    /// (`MAX_SAFETY_REPLANS` in a row without driving on).
    EveryPlanBlocked,
    /// The plan's next stretch collides with something occupied (the rover replans).
    BlockedAhead,
    /// The motion predicted half a second ahead collides with something occupied (the rover
    /// replans).
    PredictedCollision,
    /// The rover itself is within the plain safety margin of an obstacle (it replans, and
    /// backs out when it cannot).
    MarginStop,
    /// The collision monitor found a return above the ground in the stop zone ahead of the
    /// rover in its driving direction (`reverse`: behind it), `distance_m` along the arc
    /// before the box would reach it; the rover waits until the zone is clear.
    InStopZone { distance_m: f64, reverse: bool },
    /// The collision monitor has had no LiDAR return for its source timeout.
    MonitorBlind,
    /// Every waypoint reached.
    MissionDone,
    /// The vehicle refused a command or lost its link (the vehicle's error).
    Vehicle(String),
}

impl StopReason {
    /// The stable name of the reason (snake_case), for counting and for machines.
    pub fn kind(&self) -> &'static str {
        match self {
            StopReason::NoPath { .. } => "no_path",
            StopReason::GoalOccupied { .. } => "goal_occupied",
            StopReason::NoPathExists { .. } => "no_path_exists",
            StopReason::SearchBudget { .. } => "search_budget",
            StopReason::NoFreshPose { .. } => "no_fresh_pose",
            StopReason::EveryPlanBlocked => "every_plan_blocked",
            StopReason::BlockedAhead => "blocked_ahead",
            StopReason::PredictedCollision => "predicted_collision",
            StopReason::MarginStop => "margin_stop",
            StopReason::InStopZone { .. } => "in_stop_zone",
            StopReason::MonitorBlind => "monitor_blind",
            StopReason::MissionDone => "mission_done",
            StopReason::Vehicle(_) => "vehicle",
        }
    }

    /// The planner's part of a [`StopReason::NoPath`] (snake_case): why it found no path.
    pub fn cause(&self) -> Option<&'static str> {
        match self {
            StopReason::NoPath { error, .. } => Some(plan_error_kind(error)),
            StopReason::NoFreshPose { gap } => gap.map(|g| g.kind()),
            StopReason::NoPathExists { proof, .. } => Some(match proof {
                NoPathProof::Footprint => "footprint",
                NoPathProof::Lattice => "lattice",
            }),
            _ => None,
        }
    }

    /// The same cause with other numbers (poses, iterations, waypoint): a retry that fails
    /// like this gives no new stop event.
    pub fn same_cause(&self, other: &StopReason) -> bool {
        self.kind() == other.kind() && self.cause() == other.cause()
    }

    /// The waypoint cannot be reached in the known map (occupied, or no path exists): the
    /// mission policy decides what happens (`MissionPolicy`), and the wait is no reaction.
    pub fn is_unreachable(&self) -> bool {
        matches!(
            self,
            StopReason::GoalOccupied { .. } | StopReason::NoPathExists { .. }
        )
    }

    /// The waypoint (counted from 1) a planning stop is about.
    pub fn waypoint(&self) -> Option<usize> {
        match self {
            StopReason::NoPath { waypoint, .. }
            | StopReason::GoalOccupied { waypoint, .. }
            | StopReason::NoPathExists { waypoint, .. }
            | StopReason::SearchBudget { waypoint, .. } => Some(*waypoint),
            _ => None,
        }
    }

    /// Even the plain-margin planner finds the rover's own pose inside an obstacle's margin:
    /// the stop a back-out may end.
    pub fn is_start_in_collision(&self) -> bool {
        matches!(
            self,
            StopReason::NoPath {
                error: PlanError::StartInCollision(_),
                ..
            }
        )
    }
}

/// The stable name of a planner error (snake_case).
pub fn plan_error_kind(e: &PlanError) -> &'static str {
    match e {
        PlanError::StartInCollision(_) => "start_in_collision",
        PlanError::GoalInCollision(_) => "goal_in_collision",
        PlanError::OutOfBounds { what: "start", .. } => "start_out_of_bounds",
        PlanError::OutOfBounds { what: "goal", .. } => "goal_out_of_bounds",
        PlanError::OutOfBounds { .. } => "out_of_bounds",
        PlanError::BadConfig(_) => "bad_config",
        PlanError::NoPath { .. } => "no_path_found",
        PlanError::GaveUp(_) => "gave_up",
    }
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StopReason::NoPath { waypoint, error } => {
                write!(f, "no collision-free path to waypoint {waypoint}: {error}")
            }
            StopReason::GoalOccupied {
                waypoint,
                goal,
                block,
                unseen,
            } => write!(
                f,
                "waypoint {waypoint} ({:.2}, {:.2}) is occupied: {} occupied voxels within \
                 {:.2} m, centred at ({:.2}, {:.2}), the nearest at ({:.2}, {:.2}){}",
                goal[0],
                goal[1],
                block.voxels,
                block.within_m,
                block.centre[0],
                block.centre[1],
                block.nearest[0],
                block.nearest[1],
                if *unseen {
                    "; the rest of its disk is unseen (inside the object)"
                } else {
                    ""
                }
            ),
            StopReason::NoPathExists {
                waypoint,
                goal,
                proof,
            } => write!(
                f,
                "no path exists in the known map to waypoint {waypoint} ({:.2}, {:.2}): {}",
                goal[0],
                goal[1],
                match proof {
                    NoPathProof::Footprint =>
                        "not even the vehicle's inscribed circle can reach it",
                    NoPathProof::Lattice =>
                        "a complete search at the map's resolution and at half of it (16 headings) \
                         found none",
                }
            ),
            StopReason::SearchBudget {
                waypoint,
                sampler,
                expansions,
            } => write!(
                f,
                "no path to waypoint {waypoint} found yet, one may exist: the sampler's {sampler}; \
                 the complete search undecided after {expansions} states; searching harder"
            ),
            StopReason::NoFreshPose { gap: None } => {
                f.write_str("no fresh pose estimate (IMU or fixed RTK missing)")
            }
            StopReason::NoFreshPose { gap: Some(g) } => write!(f, "no fresh pose estimate: {g}"),
            StopReason::EveryPlanBlocked => {
                f.write_str("every new plan is blocked just ahead in the conservative view")
            }
            StopReason::BlockedAhead => f.write_str("the path just ahead is blocked; replanning"),
            StopReason::PredictedCollision => f.write_str("predicted motion collides; replanning"),
            StopReason::MarginStop => {
                f.write_str("within the safety margin of an obstacle; stopping")
            }
            StopReason::InStopZone {
                distance_m,
                reverse,
            } => write!(
                f,
                "something {distance_m:.2} m {} in the collision monitor's stop zone; waiting",
                if *reverse { "behind" } else { "ahead" }
            ),
            StopReason::MonitorBlind => {
                f.write_str("the collision monitor has no LiDAR returns; stopping")
            }
            StopReason::MissionDone => f.write_str("every waypoint reached"),
            StopReason::Vehicle(e) => f.write_str(e),
        }
    }
}

/// Serialised as its words (`metrics.json`'s `final_state.reason`).
impl Serialize for StopReason {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// Why the rover holds still for a control tick (and, after `HOLD_CREEP_AFTER_S`, creeps on).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HoldReason {
    /// The plan's next stretch runs over floor not seen yet (free in the plain-margin view).
    UnseenAhead,
    /// The motion predicted half a second ahead reaches space not seen yet.
    PredictedIntoUnseen,
}

impl HoldReason {
    /// The stable name of the reason (snake_case).
    pub fn kind(&self) -> &'static str {
        match self {
            HoldReason::UnseenAhead => "unseen_ahead",
            HoldReason::PredictedIntoUnseen => "predicted_into_unseen",
        }
    }
}

impl fmt::Display for HoldReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            HoldReason::UnseenAhead => "the path just ahead runs over floor not seen yet",
            HoldReason::PredictedIntoUnseen => "the predicted motion reaches space not seen yet",
        })
    }
}

impl Serialize for HoldReason {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// What the agent is doing.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "state", content = "reason", rename_all = "snake_case")]
pub enum AgentState {
    /// Waiting for every sensor and a first map.
    Initialising,
    /// Following a collision-free plan.
    Driving,
    /// Stopped, with the reason.
    Stopped(StopReason),
    /// Every waypoint reached.
    Done,
}

impl AgentState {
    /// Why the rover stands: the stopped state's reason, or the mission done.
    pub fn stop_reason(&self) -> Option<StopReason> {
        match self {
            AgentState::Stopped(r) => Some(r.clone()),
            AgentState::Done => Some(StopReason::MissionDone),
            AgentState::Initialising | AgentState::Driving => None,
        }
    }
}

/// The kinds of [`Event`] (serialised snake_case: `"stop"`, `"slow_reaction"`, …).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// Every sensor delivers and the first map is built.
    Ready,
    /// A plan from a standing rover (start, waypoint).
    Planned,
    /// A plan while driving or stopped.
    Replanned,
    /// The map changed under the plan ahead.
    PlanInvalid,
    /// A reaction over `REACTION_TARGET_S`, with what happened in between.
    SlowReaction,
    /// The agent stopped ([`Event::reason`] says why).
    Stop,
    /// A safety check stopped the rover for the tick ([`Event::reason`] says why).
    Safety,
    /// A back-out manoeuvre started.
    BackOut,
    /// A waypoint reached.
    Waypoint,
    /// Every waypoint reached.
    Done,
    /// A waypoint cannot be reached (the stop says why): what the mission policy will do.
    Waiting,
    /// A waypoint skipped by the mission policy.
    Skipped,
    /// A waypoint moved to the nearest free pose by the mission policy.
    GoalMoved,
}

impl EventKind {
    /// The snake_case name (as serialised).
    pub fn as_str(&self) -> &'static str {
        match self {
            EventKind::Ready => "ready",
            EventKind::Planned => "planned",
            EventKind::Replanned => "replanned",
            EventKind::PlanInvalid => "plan_invalid",
            EventKind::SlowReaction => "slow_reaction",
            EventKind::Stop => "stop",
            EventKind::Safety => "safety",
            EventKind::BackOut => "back_out",
            EventKind::Waypoint => "waypoint",
            EventKind::Done => "done",
            EventKind::Waiting => "waiting",
            EventKind::Skipped => "skipped",
            EventKind::GoalMoved => "goal_moved",
        }
    }
}

impl fmt::Display for EventKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Something worth a line in the log and the metrics (serialised as `{t, kind, detail}`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Event {
    /// Host time, s since the epoch.
    pub t: f64,
    pub kind: EventKind,
    pub detail: String,
    /// The reason of a [`EventKind::Stop`] or [`EventKind::Safety`] event (its words are
    /// `detail`).
    #[serde(skip)]
    pub reason: Option<StopReason>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarnav_core::Pose2;

    #[test]
    fn reasons_keep_their_words_and_group_by_cause() {
        let no_path = |n, iterations, seconds| StopReason::NoPath {
            waypoint: n,
            error: PlanError::NoPath {
                iterations,
                seconds,
                nodes: 58,
            },
        };
        let a = no_path(1, 6000, 0.104);
        assert_eq!(
            a.to_string(),
            "no collision-free path to waypoint 1: no path found after 6000 iterations in \
             0.104 s (58 tree nodes)"
        );
        assert_eq!(a.kind(), "no_path");
        assert_eq!(a.cause(), Some("no_path_found"));
        assert!(a.same_cause(&no_path(3, 1200, 0.25)));
        let inside = StopReason::NoPath {
            waypoint: 1,
            error: PlanError::StartInCollision(Pose2::new(1.0, 2.0, 0.5)),
        };
        assert!(inside.is_start_in_collision() && !a.is_start_in_collision());
        assert!(!a.same_cause(&inside));
        assert!(inside.to_string().contains("inside an obstacle"));
        let stale = StopReason::NoFreshPose { gap: None };
        assert!(!stale.same_cause(&StopReason::EveryPlanBlocked));
        assert_eq!(
            serde_json::to_string(&AgentState::Stopped(stale)).unwrap(),
            r#"{"state":"stopped","reason":"no fresh pose estimate (IMU or fixed RTK missing)"}"#
        );
        let float = StopReason::NoFreshPose {
            gap: Some(PoseGap::RtkFix(lidarnav_core::FixMode::FloatRtk)),
        };
        assert_eq!(float.kind(), "no_fresh_pose");
        assert_eq!(float.cause(), Some("rtk_fix"));
        assert!(float.to_string().contains("RTK fix is"), "{float}");
        let imu = StopReason::NoFreshPose {
            gap: Some(PoseGap::ImuSilent),
        };
        assert_eq!(
            imu.to_string(),
            "no fresh pose estimate: IMU attitude stopped"
        );
        assert!(!imu.same_cause(&float));
        assert_eq!(
            serde_json::to_string(&AgentState::Driving).unwrap(),
            r#"{"state":"driving"}"#
        );
        assert_eq!(
            AgentState::Done.stop_reason().map(|r| r.kind()),
            Some("mission_done")
        );
        let zone = StopReason::InStopZone {
            distance_m: 0.4321,
            reverse: true,
        };
        assert_eq!(zone.kind(), "in_stop_zone");
        assert_eq!(
            zone.to_string(),
            "something 0.43 m behind in the collision monitor's stop zone; waiting"
        );
        assert!(zone.same_cause(&StopReason::InStopZone {
            distance_m: 1.0,
            reverse: false
        }));
        assert_eq!(StopReason::MonitorBlind.kind(), "monitor_blind");
    }

    #[test]
    fn why_a_plan_fails_is_a_kind_and_words() {
        let block = GoalBlock {
            voxels: 14,
            centre: [14.97, 24.79],
            nearest: [14.9, 24.9],
            within_m: 0.83,
        };
        let occupied = StopReason::GoalOccupied {
            waypoint: 9,
            goal: [15.0, 25.0],
            block,
            unseen: false,
        };
        assert_eq!(occupied.kind(), "goal_occupied");
        assert_eq!(
            occupied.to_string(),
            "waypoint 9 (15.00, 25.00) is occupied: 14 occupied voxels within 0.83 m, centred \
             at (14.97, 24.79), the nearest at (14.90, 24.90)"
        );
        let none = StopReason::NoPathExists {
            waypoint: 2,
            goal: [1.0, 2.0],
            proof: NoPathProof::Footprint,
        };
        assert_eq!(
            (none.kind(), none.cause()),
            ("no_path_exists", Some("footprint"))
        );
        assert!(none
            .to_string()
            .starts_with("no path exists in the known map to waypoint 2"));
        let budget = StopReason::SearchBudget {
            waypoint: 2,
            sampler: PlanError::NoPath {
                iterations: 6000,
                seconds: 0.25,
                nodes: 10,
            },
            expansions: 30_000,
        };
        assert_eq!(budget.kind(), "search_budget");
        assert!(budget.to_string().contains("one may exist"), "{budget}");
        assert!(occupied.is_unreachable() && none.is_unreachable() && !budget.is_unreachable());
        assert_eq!(
            [occupied.waypoint(), none.waypoint(), budget.waypoint()],
            [Some(9), Some(2), Some(2)]
        );
        assert_eq!(StopReason::EveryPlanBlocked.waypoint(), None);
    }

    #[test]
    fn events_serialise_as_before() {
        let e = Event {
            t: 1.5,
            kind: EventKind::SlowReaction,
            detail: "x".into(),
            reason: None,
        };
        assert_eq!(
            serde_json::to_string(&e).unwrap(),
            r#"{"t":1.5,"kind":"slow_reaction","detail":"x"}"#
        );
        for k in [
            EventKind::Ready,
            EventKind::Planned,
            EventKind::Replanned,
            EventKind::PlanInvalid,
            EventKind::SlowReaction,
            EventKind::Stop,
            EventKind::Safety,
            EventKind::BackOut,
            EventKind::Waypoint,
            EventKind::Done,
            EventKind::Waiting,
            EventKind::Skipped,
            EventKind::GoalMoved,
        ] {
            assert_eq!(
                serde_json::to_string(&k).unwrap(),
                format!("\"{}\"", k.as_str())
            );
        }
    }
}
