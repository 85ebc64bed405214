//! The ground-station link when it reaches the rover through lidarnav (one telemetry radio on
//! the onboard computer): lidarnav routes between it and the autopilot as a MAVLink router
//! does, and watches the ground station's heartbeat.
//!
//! Routing: every frame from the autopilot goes to the ground station unless it is addressed
//! to lidarnav itself (our system and component); every frame from the ground station goes
//! to the autopilot as received (bytes unchanged); lidarnav's own broadcast frames (heartbeat,
//! STATUSTEXT, MISSION_ITEM_REACHED) go to both. Frames of messages outside the dialect are
//! not routed from the autopilot (they are re-encoded from the decoded message).
use crate::autopilot::LinkStatus;
use crate::frame::{encode, Frame, FrameReader};
use crate::link::{lock, Link, ReadOutcome};
use mavlink::dialects::ardupilotmega::{MavMessage, MavType};
use mavlink::Message;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// What the ground-station link reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GcsEvent {
    /// The first heartbeat of a ground station (its system id).
    Connected(u8),
    Lost,
    Restored,
}

/// The ground-station side of the router.
pub struct GcsLink {
    pub link: Link,
    timeout: Duration,
    status: Mutex<LinkStatus>,
    last_heartbeat: Mutex<Option<Instant>>,
    pub frames_to_gcs: AtomicU64,
    pub bytes_from_gcs: AtomicU64,
}

impl GcsLink {
    pub fn new(link: Link, timeout: Duration) -> GcsLink {
        GcsLink {
            link,
            timeout,
            status: Mutex::new(LinkStatus::Waiting),
            last_heartbeat: Mutex::new(None),
            frames_to_gcs: AtomicU64::new(0),
            bytes_from_gcs: AtomicU64::new(0),
        }
    }

    pub fn status(&self) -> LinkStatus {
        *lock(&self.status)
    }

    /// Routes a frame of the autopilot to the ground station (unless it is for `own`).
    pub fn forward(&self, f: &Frame, own: (u8, u8)) {
        let ts = f.msg.target_system_id();
        let tc = f.msg.target_component_id();
        if ts == Some(own.0) && tc == Some(own.1) {
            return;
        }
        self.write(&encode(f.version, f.header, &f.msg));
    }

    /// Writes bytes to the ground station (lidarnav's own broadcast frames).
    pub fn write(&self, bytes: &[u8]) {
        match self.link.write(bytes) {
            Ok(true) => {
                self.frames_to_gcs.fetch_add(1, Ordering::Relaxed);
            }
            Ok(false) => {}
            Err(e) => {
                tracing::warn!(link = %self.link.address(), error = %e, "ground-station link write failed")
            }
        }
    }

    /// Reads the ground station until `stop`: its bytes go to `autopilot` unchanged, its
    /// heartbeats keep the link up; `on_event` hears connection, loss and return.
    pub fn run(&self, autopilot: &Link, stop: &AtomicBool, on_event: impl Fn(GcsEvent)) {
        let mut reader = FrameReader::new();
        let mut buf = vec![0u8; 4096];
        while !stop.load(Ordering::Relaxed) {
            match self.link.read(&mut buf) {
                Ok(ReadOutcome::Data(n)) => {
                    self.bytes_from_gcs.fetch_add(n as u64, Ordering::Relaxed);
                    if let Err(e) = autopilot.write(&buf[..n]) {
                        tracing::warn!(error = %e, "routing to the autopilot failed");
                    }
                    reader.push(&buf[..n]);
                    while let Some(f) = reader.next() {
                        if let MavMessage::HEARTBEAT(h) = &f.msg {
                            if h.mavtype == MavType::MAV_TYPE_GCS {
                                let first =
                                    lock(&self.last_heartbeat).replace(Instant::now()).is_none();
                                if first {
                                    *lock(&self.status) = LinkStatus::Up;
                                    on_event(GcsEvent::Connected(f.header.system_id as u8));
                                }
                            }
                        }
                    }
                    reader.skips = lidarnav_core::SkipStats::new();
                }
                Ok(_) => {}
                Err(e) => {
                    tracing::warn!(link = %self.link.address(), error = %e, "ground-station link read failed");
                    std::thread::sleep(Duration::from_millis(100));
                }
            }
            let last = *lock(&self.last_heartbeat);
            let mut st = lock(&self.status);
            match (*st, last) {
                (LinkStatus::Up, Some(t)) if t.elapsed() > self.timeout => {
                    *st = LinkStatus::Lost;
                    drop(st);
                    tracing::warn!(link = %self.link.address(), "ground-station link lost: no heartbeat");
                    on_event(GcsEvent::Lost);
                }
                (LinkStatus::Lost, Some(t)) if t.elapsed() <= self.timeout => {
                    *st = LinkStatus::Up;
                    drop(st);
                    on_event(GcsEvent::Restored);
                }
                _ => {}
            }
        }
    }
}
