//! The ground station: a live web page and JSON API of the rover, its map, its mission and its
//! plan, served by the `lidarnav` process itself.
//!
//! The control loop owns a [`GcsHandle`]: it [`publish`](GcsHandle::publish)es an [`Update`]
//! per control cycle (a short lock on one merging slot, never a queue) and takes the operator's
//! [`Command`]s with [`try_commands`](GcsHandle::try_commands). The server runs on its own
//! thread (axum on a single-threaded tokio runtime): the page (`assets/`, embedded with
//! `include_str!`), `GET /api/state`, `POST /api/mission|stop|pause|resume` and the `/ws`
//! stream of a snapshot followed by deltas, coalesced per client under back-pressure.
//!
//! Security: loopback unless [`GcsConfig::allow_remote`]; a token on every API call and the
//! WebSocket; foreign `Origin`s (and, on loopback, foreign `Host`s) refused; bodies and
//! missions bounded and validated.
//!
//! The live stream for Foxglove ([`FoxgloveServer`]): the Foxglove WebSocket protocol on a
//! second port, the same channels as a run's recording, newest message per channel per
//! client (never a queue).
mod config;
mod foxglove;
pub mod foxglove_wire;
pub mod model;
mod server;
mod state;
pub mod wire;

pub use config::{generate_token, GcsConfig, GcsError};
pub use foxglove::{
    ChannelId, FoxgloveChannel, FoxgloveConfig, FoxgloveHandle, FoxgloveServer, FoxgloveStats,
};
pub use model::{
    AgentStateKind, AgentStatus, Command, Event, EventKind, MissionRequest, RoverPose, SensorKind,
    SensorStatus, StateView, Update, VoxelKey,
};
pub use server::{GcsHandle, GcsServer, StreamStats};
