//! The experiments of the original work, in simulation, above the onboard runtime
//! (`lidarnav-autonomy`): the closed loop on the simulator's wire bytes with ground-truth
//! judging ([`experiment`]), randomised batches with injected faults ([`batch`]), the true
//! vehicle box and its distances ([`truth`]), figures, and the mapping of a scenario onto the
//! agent's configuration ([`agent_config_for`]).
//!
//! The runtime crate never depends on this one (nor on the simulator): what a rover runs is
//! built from plain values there; a scenario is one way to fill them in.

pub mod batch;
pub mod experiment;
pub mod map_quality;
pub mod operator;
pub mod truth;

pub use experiment::{
    agent_config_for, figure, record_survey_part, run_agent, run_agent_with, run_on_the_fly,
    survey_stations, true_object_at, ExperimentError, RunMetrics, RunOptions, RunResult,
    SimVehicle, TickView, TrueObject, UnreachableWaypoint,
};
pub use operator::{Control, Operator, OperatorHold};
