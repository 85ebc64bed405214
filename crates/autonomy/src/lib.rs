//! The onboard runtime: a mission of waypoints, the agent that turns wire bytes into drive
//! commands (georeference → filter → octree → collision grid → plan → follow), the vehicle
//! interface, and the agent's metrics — what runs on the rover.
//!
//! Safety rules that every part keeps: the rover never drives a plan that is not
//! collision-free in the current map; when no such plan exists it stops and says why
//! ([`StopReason`]).
//!
//! The runtime never links the simulator: the experiments of the original work (closed-loop
//! runs in simulation, batches, ground truth, figures) live in `lidarnav-experiment`, above
//! this crate (`scripts/check-runtime-deps.sh` checks it).

pub mod agent;
pub mod follow;
pub mod metrics;
pub mod mission;
pub mod monitor;
pub mod terrain;
pub mod vehicle;

pub use agent::{
    loop_filters, loop_settings, Agent, AgentConfig, AgentError, AgentMetrics, AgentState,
    CarMotion, Event, EventKind, HoldReason, LoopPlannerConfig, MapConfig, MissionPolicy,
    OnUnreachable, PolicyAction, SafetyConfig, StopReason, REACTION_TARGET_S,
};
pub use follow::{DriveCommand, FollowOutput, FollowerConfig, PurePursuit};
pub use metrics::{Latency, LatencySummary};
pub use mission::{Mission, MissionError};
pub use monitor::{
    CollisionMonitor, MonitorConfig, Verdict as MonitorVerdict, Zone as MonitorZone,
};
pub use vehicle::{Vehicle, VehicleError};
