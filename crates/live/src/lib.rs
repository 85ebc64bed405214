//! The I/O edge of the onboard process (`lidarnav run`): everything between the sensors' wires
//! and the pipeline, and nothing of the simulator.
//!
//! - [`inbox`]: one bounded queue to the pipeline ([`Inbox`]) fed by one reader thread per
//!   socket and serial line; a reader never blocks on a slow pipeline — a message that does
//!   not fit is dropped and counted in its source's [`SourceStats`].
//! - [`udp`] and [`serial`]: the readers (VLP-16 data and position ports; MIP and SBP serial
//!   lines through the `serialport` crate, pseudo-terminals included). The host receive time
//!   ([`lidarnav_core::HostTime`]) is taken right after each read returns.
//! - [`recorder`]: the raw recording (every byte of every source, in the project's recording
//!   format) through a bounded writer thread; write errors are counted and logged, never
//!   stall the readers or the pipeline, and leave the prefix readable.
//! - [`probe`], [`startup`] and [`liveness`]: what each sensor sends (valid data, garbage, a
//!   wrong model or return mode, a filter not running, no position), the start-up check that
//!   waits until every configured sensor sends valid data, and the liveness monitor that
//!   reports a sensor going silent (or RTK dropping from fixed) and coming back.
//! - [`emit`]: paced emitters for the simulator on the wire: (time, stream, bytes) out as UDP
//!   datagrams and through pseudo-terminals, at real time or faster.
//! - [`config`]: the rover-file sections of the live process (`[lidar]`, `[imu]`, `[rtk]`,
//!   `[gcs]`, `[startup]`, `[record]`; `[autopilot]` is `lidarnav-autopilot`'s).
//!
//! Ordering rule (see ARCHITECTURE.md): the readers run on their own threads, so the order in
//! which messages leave the [`Inbox`] is the *processing order*. The pipeline records what it
//! processes, in processing order, with log times made non-decreasing
//! ([`inbox::Inbox::recv_timeout`] never returns a time earlier than the one before), so a
//! replay of the recording feeds the same bytes at the same times in the same order.
pub mod config;
pub mod emit;
pub mod inbox;
pub mod liveness;
pub mod probe;
pub mod recorder;
pub mod serial;
pub mod startup;
pub mod udp;

pub use inbox::{Feed, Inbox, Readers, Sensor, SourceStats, SourceStatsSnapshot};
pub use lidarnav_record::{RawMessage, Stream};
pub use liveness::{HealthEvent, HealthKind, Liveness};
pub use recorder::{OnError, Recorder, RecorderReport};
pub use startup::{SensorFailure, StartupError, StartupReport};
