//! Closed-loop autonomy: a mission of waypoints, the agent that turns wire bytes into drive
//! commands (georeference → filter → octree → collision grid → plan → follow), the vehicle
//! interface, the experiments of the original work in simulation, and their metrics.
//!
//! Safety rules that every part keeps: the rover never drives a plan that is not
//! collision-free in the current map; when no such plan exists it stops and says why.

pub mod agent;
pub mod batch;
pub mod experiment;
pub mod follow;
pub mod metrics;
pub mod mission;
pub mod terrain;
pub mod truth;
pub mod vehicle;

pub use agent::{
    Agent, AgentConfig, AgentError, AgentState, LoopPlannerConfig, MapConfig, SafetyConfig,
};
pub use experiment::{
    agent_config_for, figure, record_survey_part, run_agent, run_on_the_fly, survey_stations,
    ExperimentError, RunMetrics, RunOptions, RunResult, TickView,
};
pub use follow::{DriveCommand, FollowOutput, FollowerConfig, PurePursuit};
pub use metrics::{Latency, LatencySummary};
pub use mission::{Mission, MissionError};
pub use vehicle::{Vehicle, VehicleError};
