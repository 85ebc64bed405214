//! The ground station's own plain-data model: what the control loop publishes ([`Update`]),
//! what the operator sends back ([`Command`]), and the JSON shapes of the API.
//!
//! Everything here is plain data in the map frame (local ENU metres, yaw in radians
//! counter-clockwise from east), independent of the autonomy crate: the binary translates the
//! agent's state into an [`Update`].
use lidarnav_core::FixMode;
use serde::{Deserialize, Serialize};

/// The rover's pose in the map frame and its motion.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RoverPose {
    /// East, m.
    pub x: f64,
    /// North, m.
    pub y: f64,
    /// Yaw, rad, counter-clockwise from east (ENU).
    pub yaw: f64,
}

impl RoverPose {
    /// Compass heading in degrees (0 = north, clockwise), from the ENU yaw.
    pub fn heading_deg(&self) -> f64 {
        (90.0 - self.yaw.to_degrees()).rem_euclid(360.0)
    }
}

/// What the agent is doing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AgentStateKind {
    /// Waiting for sensors, a first map, or a mission.
    #[default]
    Initialising,
    /// Following a plan.
    Driving,
    /// Stopped by the agent for a while (space not seen yet, a predicted contact, no path):
    /// it goes on by itself.
    Holding,
    /// Held by the operator (`pause`); goes on after `resume`.
    Paused,
    /// Standing: stopped by the operator (`stop`: only `resume` or a new mission moves it
    /// again), or by the agent with its reason (no path, no fresh pose…: it retries by
    /// itself).
    Stopped,
    /// Every waypoint reached.
    Done,
    /// Mapping while a person drives the rover (`lidarnav run` without the autopilot link):
    /// lidarnav commands nothing.
    Surveying,
    /// The run ended with an error.
    Failed,
}

/// The agent's state with the reason, as the page shows it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AgentStatus {
    pub state: AgentStateKind,
    /// Why (the display text of the agent's typed reason), when there is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// The kind of a sensor in the status panel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorKind {
    Lidar,
    Imu,
    Gnss,
    Autopilot,
}

/// The health of one sensor stream.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorStatus {
    pub sensor: SensorKind,
    /// Messages (packets, samples, fixes) per second over the last seconds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// How far the sensor clock's offset to the host clock moved since synchronisation locked
    /// it, ms (drift and corrections).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sync_offset_ms: Option<f64>,
    /// GNSS fix mode.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fix: Option<FixMode>,
    /// The last error or counted skip, with its reason.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_error: Option<String>,
    /// Whether the stream is usable now.
    pub ok: bool,
}

/// The kind of an event in the panel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The rover stopped (with the reason).
    Stop,
    /// A new plan was adopted.
    Replan,
    /// The agent held the rover for a while.
    Hold,
    /// A waypoint was reached.
    Waypoint,
    /// A command from the operator was applied.
    Operator,
    /// A sensor problem.
    Sensor,
    /// Anything else the agent logs.
    Other,
}

/// Something worth a line in the event panel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Time, s (the run's clock: simulation time or host seconds).
    pub t: f64,
    pub kind: EventKind,
    /// The agent's short event code (e.g. `plan_invalid`), for filtering.
    pub code: String,
    /// The reason, as text.
    pub detail: String,
}

/// A voxel of the occupancy map, as integer grid indices: its centre is
/// `((i + 0.5)·s, (j + 0.5)·s, (k + 0.5)·s)` for the voxel size `s` of [`crate::GcsConfig`].
pub type VoxelKey = [i32; 3];

/// One control cycle's news from the loop. The small parts (pose, state, mission, sensors)
/// are the current values; the map, the points and the events are incremental.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Update {
    /// Time, s (the run's clock).
    pub t: f64,
    /// The rover's pose, when known.
    pub pose: Option<RoverPose>,
    /// Speed over ground, m/s.
    pub speed_mps: f64,
    /// The speed the loop commanded the vehicle in this cycle, m/s (0 while stopped or held).
    pub command_speed_mps: f64,
    /// The simulator's true pose (simulated runs only), to compare with the estimate.
    pub true_pose: Option<RoverPose>,
    pub agent: AgentStatus,
    /// The mission's waypoints (map frame).
    pub waypoints: Vec<[f64; 2]>,
    /// Index of the waypoint the rover is driving to (= `waypoints.len()` when done).
    pub current_waypoint: usize,
    /// The new plan, when one was adopted in this cycle (`Some(vec![])`: the plan was dropped).
    pub plan: Option<Vec<[f64; 2]>>,
    /// Voxels that became occupied in this cycle.
    pub voxels_added: Vec<VoxelKey>,
    /// Voxels that stopped being occupied in this cycle.
    pub voxels_removed: Vec<VoxelKey>,
    /// A new revolution of georeferenced points (map frame), when one completed; the server
    /// keeps a decimated copy.
    pub points: Option<Vec<[f32; 3]>>,
    /// The sensors' health (replaces the previous list when not empty).
    pub sensors: Vec<SensorStatus>,
    /// Events since the last update.
    pub events: Vec<Event>,
}

/// A command from the operator, for the control loop.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "command", rename_all = "snake_case")]
pub enum Command {
    /// Replace the mission by these waypoints (validated: finite, inside the area, bounded).
    SetMission { waypoints: Vec<[f64; 2]> },
    /// Stop now (within one control cycle).
    Stop,
    /// Hold the rover where it is until `resume`.
    Pause,
    /// Drive on (after `pause` or `stop`).
    Resume,
}

/// The body of `POST /api/mission`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionRequest {
    pub waypoints: Vec<[f64; 2]>,
}

/// Summary of the map in `GET /api/state` (the voxels themselves come over the WebSocket).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapSummary {
    pub voxel_size_m: f64,
    pub occupied: usize,
    /// Published voxels outside the streamable index range (±32767), not shown.
    pub dropped_voxels: u64,
}

/// `GET /api/state`: everything small, as the page's status shows it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StateView {
    /// Time of the last update, s (the run's clock).
    pub t: f64,
    /// The agent's state (`driving`, `holding`, `paused`, `stopped`, `done`, …).
    pub state: AgentStateKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    pub pose: Option<RoverPose>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heading_deg: Option<f64>,
    pub speed_mps: f64,
    /// The speed commanded to the vehicle in the last control cycle, m/s.
    pub command_speed_mps: f64,
    /// The simulator's true pose (simulated runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub true_pose: Option<RoverPose>,
    pub waypoints: Vec<[f64; 2]>,
    pub current_waypoint: usize,
    pub plan: Vec<[f64; 2]>,
    pub sensors: Vec<SensorStatus>,
    pub events: Vec<Event>,
    pub map: MapSummary,
    /// The area waypoints must lie in: `[[min_x, min_y], [max_x, max_y]]`.
    pub area: [[f64; 2]; 2],
    pub max_waypoints: usize,
    /// Updates published by the loop so far.
    pub updates: u64,
}

/// The error body of every refused request.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ApiError {
    pub error: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_is_compass_degrees() {
        let p = |yaw: f64| RoverPose {
            x: 0.0,
            y: 0.0,
            yaw,
        };
        assert!((p(0.0).heading_deg() - 90.0).abs() < 1e-9); // east
        assert!((p(std::f64::consts::FRAC_PI_2).heading_deg() - 0.0).abs() < 1e-9); // north
        assert!((p(std::f64::consts::PI).heading_deg() - 270.0).abs() < 1e-9); // west
        assert!((p(-std::f64::consts::FRAC_PI_2).heading_deg() - 180.0).abs() < 1e-9);
    }

    #[test]
    fn commands_serialise_with_a_tag() {
        let c = Command::SetMission {
            waypoints: vec![[1.0, 2.0]],
        };
        let s = serde_json::to_string(&c).unwrap();
        assert_eq!(s, r#"{"command":"set_mission","waypoints":[[1.0,2.0]]}"#);
        assert_eq!(
            serde_json::to_string(&Command::Stop).unwrap(),
            r#"{"command":"stop"}"#
        );
    }
}
