//! ArduPilot SITL's JSON physics interface (`--model JSON`), both sides: the servo packet and
//! the state line ([`servo`], [`json`]), lidarnav's simulated rover as the physics
//! ([`physics`], [`backend`]), and a test autopilot that behaves as ArduPilot Rover's
//! documentation says ([`testpilot`]), so CI runs the autopilot path without ArduPilot.
//! Nothing here is, or is derived from, ArduPilot code (GPLv3): a user brings their own
//! `ardurover` SITL build.
pub mod backend;
pub mod json;
pub mod physics;
pub mod servo;
pub mod testpilot;

pub use backend::{Backend, BackendShared};
pub use json::{AttitudeField, JsonError, PhysicsState};
pub use physics::RoverPhysics;
pub use servo::{ServoError, ServoPacket};
