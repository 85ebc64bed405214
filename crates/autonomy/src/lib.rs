//! Closed-loop autonomy: a mission of waypoints, a path follower within the rover's limits, a
//! speed governor near obstacles, the vehicle interface, and the run metrics.
//!
//! Safety rules that every part keeps: the rover never drives a plan that is not collision-free
//! in the current map; when no such plan exists it stops and says why.

pub mod follow;
pub mod metrics;
pub mod mission;
pub mod vehicle;

pub use follow::{DriveCommand, FollowOutput, FollowerConfig, PurePursuit};
pub use metrics::{Latency, LatencySummary};
pub use mission::{Mission, MissionError};
pub use vehicle::{Vehicle, VehicleError};
