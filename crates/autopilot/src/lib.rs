//! ArduPilot Rover over MAVLink (ardupilotmega dialect): the link (serial, UDP, TCP), the
//! autopilot's state from its messages, GUIDED driving from the path follower's commands,
//! HOLD on any fault, the mission read back from the autopilot, and progress as STATUSTEXT.
//! See ARCHITECTURE.md (`crates/autopilot`) and docs/autopilot.md.
pub mod autopilot;
pub mod frame;
pub mod gcs;
pub mod guided;
pub mod link;
pub mod mission;
pub mod mode;
pub mod state;
pub mod supervise;

pub use autopilot::{
    ArmPolicy, Autopilot, AutopilotConfig, AutopilotError, AutopilotEvent, LinkStatus, Refusal,
    Role,
};
pub use frame::{Frame, FrameReader};
pub use link::{Link, LinkAddress, LinkError};
/// The MAVLink crate this one speaks through (its ardupilotmega dialect).
pub use mavlink;
pub use mission::{Mission, MissionItem};
pub use mode::RoverMode;
pub use state::{AutopilotState, FirmwareVersion, Heartbeat, Severity, StateEvent};
pub use supervise::{Action, ApView, Fault, OperatorOrder, SensorName, Supervisor};
