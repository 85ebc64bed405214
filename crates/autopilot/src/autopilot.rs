//! The autopilot link as lidarnav uses it: one background thread reads and applies every
//! frame, sends our heartbeat at 1 Hz, watches the autopilot's heartbeat and reads the mission
//! back when it changes; the caller drives through [`Autopilot::drive`] / the `Vehicle` trait.
//!
//! Rules (ARCHITECTURE.md, `crates/autopilot`):
//! - a moving target goes out only while the last heartbeat says GUIDED, armed, and the link
//!   is up; otherwise nothing is sent and the call says why ([`Refusal`]);
//! - a stop in GUIDED sends a zero target and commands HOLD; outside GUIDED the operator has
//!   the rover and lidarnav changes nothing;
//! - arming is the operator's unless [`ArmPolicy::WhenGuided`] is configured.
use crate::frame::{encode, Frame, FrameReader};
use crate::gcs::{GcsEvent, GcsLink};
use crate::guided::drive_target;
use crate::link::{lock, Link, LinkAddress, LinkError, ReadOutcome};
use crate::mission::{Mission, MissionDownload, MissionError, MissionUpload, Step};
use crate::mode::RoverMode;
use crate::state::{AutopilotState, FirmwareVersion, Heartbeat, Severity, StateEvent};
use lidarnav_autonomy::follow::DriveCommand;
use lidarnav_autonomy::vehicle::{Vehicle, VehicleError};
use lidarnav_core::SkipStats;
use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType, COMMAND_LONG_DATA,
    HEARTBEAT_DATA, MISSION_ITEM_REACHED_DATA, STATUSTEXT_DATA,
};
use mavlink::{MavHeader, MavlinkVersion, Message};
use serde::Deserialize;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Who lidarnav is on the link.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The rover's onboard computer (MAV_TYPE_ONBOARD_CONTROLLER).
    Companion,
    /// A ground station (MAV_TYPE_GCS), for tests and tools.
    GroundStation,
}

/// Whether lidarnav may arm the rover.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArmPolicy {
    /// Never: the operator arms (the default).
    Operator,
    /// Arm when the operator switches to GUIDED while disarmed.
    WhenGuided,
}

/// The `[autopilot]` settings.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutopilotConfig {
    /// `serial:PATH:BAUD`, `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcp:HOST:PORT`…
    pub link: String,
    /// Our system id: the vehicle's own (a companion computer shares it).
    pub system_id: u8,
    /// Our component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER).
    pub component_id: u8,
    /// The autopilot's system and component ids.
    pub target_system: u8,
    pub target_component: u8,
    pub role: Role,
    pub arm: ArmPolicy,
    /// The link counts as lost when no heartbeat came for this long, s.
    pub heartbeat_timeout_s: f64,
    /// Our heartbeat period, s (MAVLink's 1 Hz).
    pub heartbeat_period_s: f64,
    /// Ask the autopilot for position, attitude, EKF and mission status at these rates.
    pub stream_rate_hz: f64,
    /// Read the mission back at connection and whenever MISSION_CURRENT shows a change.
    pub read_mission: bool,
    /// Distance between the axles, m (turns a steering angle into a turn rate).
    pub wheelbase_m: f64,
    /// The ground station's link when it comes through lidarnav (then lidarnav routes
    /// between it and the autopilot); `None` when the ground station talks to the autopilot
    /// on a link of its own.
    pub gcs_link: Option<String>,
    /// The ground-station link counts as lost when no GCS heartbeat came for this long, s.
    /// A ground station is watched on the autopilot's link too (ArduPilot routes its
    /// heartbeat to every link); its loss counts only once one was seen.
    pub gcs_heartbeat_timeout_s: f64,
    /// `lidarnav run`: the autopilot link counts as silent (a fault: hold) when no message
    /// at all came for this long, s (the autopilot streams position and attitude at
    /// `stream_rate_hz`); 0 judges by the heartbeat time-out alone.
    pub link_silence_s: f64,
    /// `lidarnav run`: after lidarnav held the rover for a fault that is gone, ask for GUIDED
    /// again when the mode is still lidarnav's HOLD (the operator's choice is still GUIDED).
    pub resume: bool,
}

impl Default for AutopilotConfig {
    fn default() -> Self {
        AutopilotConfig {
            link: String::new(),
            system_id: 1,
            component_id: 191,
            target_system: 1,
            target_component: 1,
            role: Role::Companion,
            arm: ArmPolicy::Operator,
            heartbeat_timeout_s: 2.0,
            heartbeat_period_s: 1.0,
            stream_rate_hz: 10.0,
            read_mission: true,
            wheelbase_m: 0.5,
            gcs_link: None,
            gcs_heartbeat_timeout_s: 3.0,
            link_silence_s: 0.4,
            resume: true,
        }
    }
}

impl AutopilotConfig {
    /// Checks the values: the link addresses parse, times are positive.
    pub fn validate(&self) -> Result<(), AutopilotError> {
        let bad = |key: &str, msg: String| AutopilotError::Config {
            key: format!("autopilot.{key}"),
            msg,
        };
        self.link
            .parse::<LinkAddress>()
            .map_err(|e| bad("link", e.to_string()))?;
        if let Some(g) = &self.gcs_link {
            g.parse::<LinkAddress>()
                .map_err(|e| bad("gcs_link", e.to_string()))?;
        }
        for (key, v, min) in [
            ("heartbeat_timeout_s", self.heartbeat_timeout_s, 0.1),
            ("heartbeat_period_s", self.heartbeat_period_s, 0.05),
            ("gcs_heartbeat_timeout_s", self.gcs_heartbeat_timeout_s, 0.1),
            ("wheelbase_m", self.wheelbase_m, 0.01),
        ] {
            if !(v.is_finite() && v >= min) {
                return Err(bad(key, format!("{v} must be a number ≥ {min}")));
            }
        }
        for (key, v) in [
            ("stream_rate_hz", self.stream_rate_hz),
            ("link_silence_s", self.link_silence_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(key, format!("{v} must be ≥ 0")));
            }
        }
        if self.link_silence_s > 0.0 && self.stream_rate_hz > 0.0 {
            let period = 1.0 / self.stream_rate_hz;
            if self.link_silence_s < 2.0 * period {
                return Err(bad(
                    "link_silence_s",
                    format!(
                        "{} s is less than two periods of stream_rate_hz ({period:.2} s)",
                        self.link_silence_s
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum AutopilotError {
    #[error("{key}: {msg}")]
    Config { key: String, msg: String },
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error("no heartbeat from an ArduPilot rover on {link} within {waited_s:.1} s ({seen})")]
    NoHeartbeat {
        link: String,
        waited_s: f64,
        seen: String,
    },
    #[error("the autopilot on {link} did not acknowledge {what} within {waited_s:.1} s")]
    NoAck {
        link: String,
        what: String,
        waited_s: f64,
    },
    #[error("the autopilot on {link} answered {what} with {result:?}")]
    Rejected {
        link: String,
        what: String,
        result: MavResult,
    },
    #[error("mission transfer on {link}: {source}")]
    Mission { link: String, source: MissionError },
}

/// The state of the link.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkStatus {
    /// Open, no heartbeat yet.
    Waiting,
    Up,
    /// No heartbeat for the configured time.
    Lost,
}

/// Why a drive command was not sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refusal {
    LinkLost,
    NoHeartbeat,
    NotGuided(RoverMode),
    Disarmed,
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::LinkLost => f.write_str("autopilot link lost"),
            Refusal::NoHeartbeat => f.write_str("no heartbeat from the autopilot yet"),
            Refusal::NotGuided(m) => write!(f, "autopilot in {m}, not GUIDED: the operator drives"),
            Refusal::Disarmed => f.write_str("autopilot disarmed"),
        }
    }
}

/// What happened on the link, for the caller to log and act on.
#[derive(Clone, Debug, PartialEq)]
pub enum AutopilotEvent {
    State(StateEvent),
    LinkLost,
    LinkRestored,
    /// The ground-station link routed through lidarnav (`gcs_link`).
    Gcs(GcsEvent),
    MissionLoaded(Mission),
    MissionFailed(MissionError),
    CommandAck {
        command: u16,
        result: MavResult,
    },
}

/// Counters of the link.
#[derive(Debug, Default)]
pub struct LinkCounters {
    pub bytes_in: AtomicU64,
    pub frames_out: AtomicU64,
    pub targets_sent: AtomicU64,
    pub write_errors: AtomicU64,
}

/// How often a lasting stop repeats its STATUSTEXT and its HOLD command.
pub const REPEAT_AFTER: Duration = Duration::from_secs(2);

/// The last stop report and HOLD command (to repeat them at a bounded rate).
#[derive(Debug, Default)]
struct LastStop {
    text: Option<(String, Instant)>,
    hold: Option<Instant>,
}

/// An upload in progress and, once it ended, its result.
type UploadSlot = (MissionUpload, Option<Result<Mission, MissionError>>);

struct Shared {
    cfg: AutopilotConfig,
    link: Link,
    seq: AtomicU8,
    stop: AtomicBool,
    boot: Instant,
    state: Mutex<AutopilotState>,
    status: Mutex<LinkStatus>,
    mission: Mutex<Option<Mission>>,
    download: Mutex<Option<MissionDownload>>,
    upload: Mutex<Option<UploadSlot>>,
    acks: Mutex<Vec<(u16, MavResult)>>,
    skips: Mutex<SkipStats>,
    counters: LinkCounters,
    events: Mutex<Sender<AutopilotEvent>>,
    text_id: AtomicU8,
    gcs: Option<GcsLink>,
    last_stop: Mutex<LastStop>,
    /// The last heartbeat of a ground station seen on the autopilot's link.
    gcs_seen: Mutex<Option<Instant>>,
    /// The last heartbeat of the vehicle's companion computer seen (a ground station's view).
    companion_seen: Mutex<Option<Instant>>,
    /// Gets every byte read from the autopilot (for the recording).
    tap: Mutex<Option<RawTap>>,
}

/// A receiver of the autopilot link's raw bytes.
pub type RawTap = Box<dyn FnMut(&[u8]) + Send>;

impl Shared {
    fn send(&self, msg: &MavMessage) -> bool {
        let header = MavHeader {
            system_id: u32::from(self.cfg.system_id),
            component_id: self.cfg.component_id,
            sequence: self.seq.fetch_add(1, Ordering::Relaxed),
        };
        let bytes = encode(MavlinkVersion::V2, header, msg);
        if let Some(g) = &self.gcs {
            // our broadcast frames reach the ground station through us
            if msg.target_system_id().is_none() {
                g.write(&bytes);
            }
        }
        match self.link.write(&bytes) {
            Ok(sent) => {
                if sent {
                    self.counters.frames_out.fetch_add(1, Ordering::Relaxed);
                }
                sent
            }
            Err(e) => {
                self.counters.write_errors.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(link = %self.link.address(), error = %e, "autopilot link write failed");
                false
            }
        }
    }

    fn emit(&self, e: AutopilotEvent) {
        let _ = lock(&self.events).send(e);
    }

    fn target(&self) -> (u8, u8) {
        (self.cfg.target_system, self.cfg.target_component)
    }

    fn command_long(&self, command: MavCmd, params: [f32; 7]) -> bool {
        self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            param5: params[4],
            param6: params[5],
            param7: params[6],
            command,
            target_system: self.cfg.target_system,
            target_component: self.cfg.target_component,
            confirmation: 0,
        }))
    }

    fn heartbeat(&self) {
        let mavtype = match self.cfg.role {
            Role::Companion => MavType::MAV_TYPE_ONBOARD_CONTROLLER,
            Role::GroundStation => MavType::MAV_TYPE_GCS,
        };
        self.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }));
    }

    fn on_connect(&self) {
        // AUTOPILOT_VERSION (the firmware version), then the streams we read
        self.command_long(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        if self.cfg.stream_rate_hz > 0.0 {
            let us = (1e6 / self.cfg.stream_rate_hz) as f32;
            // GLOBAL_POSITION_INT 33, LOCAL_POSITION_NED 32, ATTITUDE 30, EKF_STATUS_REPORT
            // 193, MISSION_CURRENT 42
            for (id, interval) in [(33, us), (32, us), (30, us), (193, 1e6), (42, 1e6)] {
                self.command_long(
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    [id as f32, interval, 0.0, 0.0, 0.0, 0.0, 0.0],
                );
            }
        }
        if self.cfg.read_mission {
            self.start_download();
        }
    }

    fn start_download(&self) {
        let (d, req) = MissionDownload::start(self.target(), Instant::now());
        *lock(&self.download) = Some(d);
        self.send(&req);
    }

    fn run_step(&self, step: Step) -> Option<Result<Mission, MissionError>> {
        for m in &step.send {
            self.send(m);
        }
        step.finished
    }

    fn finish_download(&self, r: Result<Mission, MissionError>) {
        match r {
            Ok(m) => {
                tracing::info!(
                    items = m.items.len(),
                    "mission read back from the autopilot"
                );
                *lock(&self.mission) = Some(m.clone());
                self.emit(AutopilotEvent::MissionLoaded(m));
            }
            Err(e) => {
                tracing::warn!(error = %e, "mission read-back failed");
                self.emit(AutopilotEvent::MissionFailed(e));
            }
        }
    }

    fn handle(&self, f: &Frame, now: Instant) {
        if let MavMessage::HEARTBEAT(h) = &f.msg {
            if h.mavtype == MavType::MAV_TYPE_GCS {
                *lock(&self.gcs_seen) = Some(now);
            }
            if h.mavtype == MavType::MAV_TYPE_ONBOARD_CONTROLLER
                && f.header.system_id == u32::from(self.cfg.target_system)
            {
                *lock(&self.companion_seen) = Some(now);
            }
        }
        let events =
            lock(&self.state).apply(f, self.cfg.target_system, self.cfg.target_component, now);
        for ev in events {
            match &ev {
                StateEvent::Connected(hb) => {
                    tracing::info!(mode = %hb.mode, armed = hb.armed, "autopilot heartbeat");
                    *lock(&self.status) = LinkStatus::Up;
                    self.on_connect();
                }
                StateEvent::ModeChanged { from, to } => {
                    tracing::info!(%from, %to, "autopilot mode changed");
                    if *to != RoverMode::Guided {
                        // a HOLD command took effect (or the operator chose): the next stop
                        // in GUIDED commands HOLD at once
                        lock(&self.last_stop).hold = None;
                    }
                    if *to == RoverMode::Guided && self.cfg.arm == ArmPolicy::WhenGuided {
                        let armed = lock(&self.state).armed();
                        if !armed {
                            self.command_long(
                                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                            );
                        }
                    }
                }
                StateEvent::MissionChanged(_) if self.cfg.read_mission => {
                    let busy = lock(&self.download).as_ref().is_some_and(|d| !d.is_done());
                    if !busy && lock(&self.state).heartbeat.is_some() {
                        self.start_download();
                    }
                }
                _ => {}
            }
            self.emit(AutopilotEvent::State(ev));
        }
        if f.header.system_id != u32::from(self.cfg.target_system)
            || f.header.component_id != self.cfg.target_component
        {
            return;
        }
        if let MavMessage::COMMAND_ACK(a) = &f.msg {
            let cmd = a.command as u16;
            lock(&self.acks).push((cmd, a.result));
            self.emit(AutopilotEvent::CommandAck {
                command: cmd,
                result: a.result,
            });
        }
        let step = lock(&self.download)
            .as_mut()
            .map(|d| d.on_message(&f.msg, now));
        if let Some(r) = step.and_then(|s| self.run_step(s)) {
            self.finish_download(r);
        }
        let mut up = lock(&self.upload);
        if let Some((u, result)) = up.as_mut() {
            let step = u.on_message(&f.msg, now);
            if let Some(r) = self.run_step(step) {
                *result = Some(r);
            }
        }
    }

    fn tick(&self, now: Instant) {
        let step = lock(&self.download).as_mut().map(|d| d.poll(now));
        if let Some(r) = step.and_then(|s| self.run_step(s)) {
            self.finish_download(r);
        }
        {
            let mut up = lock(&self.upload);
            if let Some((u, result)) = up.as_mut() {
                if let Some(r) = self.run_step(u.poll(now)) {
                    *result = Some(r);
                }
            }
        }
        let last = lock(&self.state).last_heartbeat;
        let timeout = Duration::from_secs_f64(self.cfg.heartbeat_timeout_s.max(0.1));
        let mut status = lock(&self.status);
        match (*status, last) {
            (LinkStatus::Up, Some(t)) if now.duration_since(t) > timeout => {
                *status = LinkStatus::Lost;
                drop(status);
                tracing::warn!(link = %self.link.address(), "autopilot link lost: no heartbeat");
                self.emit(AutopilotEvent::LinkLost);
            }
            (LinkStatus::Lost, Some(t)) if now.duration_since(t) <= timeout => {
                *status = LinkStatus::Up;
                drop(status);
                tracing::info!(link = %self.link.address(), "autopilot link back");
                self.emit(AutopilotEvent::LinkRestored);
            }
            _ => {}
        }
    }
}

fn run(shared: Arc<Shared>) {
    let mut reader = FrameReader::new();
    let mut buf = vec![0u8; 4096];
    let period = Duration::from_secs_f64(shared.cfg.heartbeat_period_s.max(0.05));
    let mut next_hb = Instant::now();
    while !shared.stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if now >= next_hb {
            shared.heartbeat();
            next_hb = now + period;
        }
        match shared.link.read(&mut buf) {
            Ok(ReadOutcome::Data(n)) => {
                shared
                    .counters
                    .bytes_in
                    .fetch_add(n as u64, Ordering::Relaxed);
                if let Some(tap) = lock(&shared.tap).as_mut() {
                    tap(&buf[..n]);
                }
                reader.push(&buf[..n]);
                let now = Instant::now();
                while let Some(f) = reader.next() {
                    if let Some(g) = &shared.gcs {
                        g.forward(&f, (shared.cfg.system_id, shared.cfg.component_id));
                    }
                    shared.handle(&f, now);
                }
                if !reader.skips.is_empty() {
                    lock(&shared.skips).merge(&reader.skips);
                    reader.skips = SkipStats::new();
                }
            }
            Ok(ReadOutcome::Idle) | Ok(ReadOutcome::Closed) => {}
            Err(e) => {
                tracing::warn!(link = %shared.link.address(), error = %e, "autopilot link read failed");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        shared.tick(Instant::now());
    }
}

/// A connected autopilot.
pub struct Autopilot {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    gcs_thread: Option<JoinHandle<()>>,
    events: Receiver<AutopilotEvent>,
}

impl Autopilot {
    /// Opens the link and starts the link thread (it does not wait for the autopilot).
    pub fn open(cfg: AutopilotConfig) -> Result<Autopilot, AutopilotError> {
        let addr: LinkAddress = cfg.link.parse()?;
        let link = Link::open(&addr)?;
        let gcs = match &cfg.gcs_link {
            Some(g) => {
                let a: LinkAddress = g.parse()?;
                let timeout = Duration::from_secs_f64(cfg.gcs_heartbeat_timeout_s.max(0.1));
                Some(GcsLink::new(Link::open(&a)?, timeout))
            }
            None => None,
        };
        let (tx, rx) = channel();
        let shared = Arc::new(Shared {
            cfg,
            link,
            seq: AtomicU8::new(0),
            stop: AtomicBool::new(false),
            boot: Instant::now(),
            state: Mutex::new(AutopilotState::default()),
            status: Mutex::new(LinkStatus::Waiting),
            mission: Mutex::new(None),
            download: Mutex::new(None),
            upload: Mutex::new(None),
            acks: Mutex::new(Vec::new()),
            skips: Mutex::new(SkipStats::new()),
            counters: LinkCounters::default(),
            events: Mutex::new(tx),
            text_id: AtomicU8::new(0),
            gcs,
            last_stop: Mutex::new(LastStop::default()),
            gcs_seen: Mutex::new(None),
            companion_seen: Mutex::new(None),
            tap: Mutex::new(None),
        });
        let spawn_err = |source| LinkError::Open {
            addr: addr.to_string(),
            source,
        };
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("autopilot-link".into())
            .spawn(move || run(s))
            .map_err(spawn_err)?;
        let gcs_thread = if shared.gcs.is_some() {
            let s = shared.clone();
            let t = std::thread::Builder::new()
                .name("gcs-link".into())
                .spawn(move || {
                    if let Some(g) = &s.gcs {
                        g.run(&s.link, &s.stop, |e| s.emit(AutopilotEvent::Gcs(e)));
                    }
                })
                .map_err(spawn_err)?;
            Some(t)
        } else {
            None
        };
        Ok(Autopilot {
            shared,
            thread: Some(thread),
            gcs_thread,
            events: rx,
        })
    }

    pub fn link_name(&self) -> String {
        self.shared.link.address().to_string()
    }

    /// The local address of a UDP/TCP link.
    pub fn local_addr(&self) -> Option<std::net::SocketAddr> {
        self.shared.link.local_addr()
    }

    /// Waits for the first heartbeat of an ArduPilot rover (start-up check), up to `timeout`
    /// after the link was opened (the link thread collects it meanwhile, so a caller that
    /// checked its sensors first does not wait twice).
    pub fn wait_heartbeat(&self, timeout: Duration) -> Result<Heartbeat, AutopilotError> {
        let t0 = self.shared.boot;
        loop {
            {
                let st = lock(&self.shared.state);
                if let Some(hb) = st.heartbeat.filter(|h| h.is_ardupilot_rover()) {
                    return Ok(hb);
                }
            }
            if t0.elapsed() >= timeout {
                let st = lock(&self.shared.state);
                let bytes = self.shared.counters.bytes_in.load(Ordering::Relaxed);
                let skips = lock(&self.shared.skips);
                let seen = match (bytes, st.heartbeat) {
                    (0, _) => "nothing received".to_string(),
                    (_, Some(h)) => format!(
                        "a heartbeat of MAV_TYPE {} from MAV_AUTOPILOT {}, not an ArduPilot rover",
                        h.mav_type, h.autopilot
                    ),
                    (b, None) => format!(
                        "{b} bytes, {} frames of system {} component {}, {} bytes skipped",
                        st.messages,
                        self.shared.cfg.target_system,
                        self.shared.cfg.target_component,
                        skips.total()
                    ),
                };
                return Err(AutopilotError::NoHeartbeat {
                    link: self.link_name(),
                    waited_s: timeout.as_secs_f64(),
                    seen,
                });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits up to `timeout` for the firmware version (AUTOPILOT_VERSION, asked for at the
    /// first heartbeat); `None` when the autopilot did not answer.
    pub fn wait_firmware(&self, timeout: Duration) -> Option<FirmwareVersion> {
        let t0 = Instant::now();
        loop {
            if let Some(v) = lock(&self.shared.state).firmware {
                return Some(v);
            }
            if t0.elapsed() >= timeout {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// A copy of the autopilot's state.
    pub fn state(&self) -> AutopilotState {
        lock(&self.shared.state).clone()
    }

    /// The routed ground-station link's state (`None` without `gcs_link`).
    pub fn gcs_status(&self) -> Option<LinkStatus> {
        self.shared.gcs.as_ref().map(|g| g.status())
    }

    /// The ground station's state as lidarnav sees it: the routed link's (`gcs_link`), or
    /// else the heartbeats of a ground station that the autopilot routes to our link.
    /// `Waiting` until one was seen.
    pub fn ground_station(&self) -> LinkStatus {
        if let Some(g) = &self.shared.gcs {
            return g.status();
        }
        let timeout = Duration::from_secs_f64(self.shared.cfg.gcs_heartbeat_timeout_s.max(0.1));
        match *lock(&self.shared.gcs_seen) {
            None => LinkStatus::Waiting,
            Some(t) if t.elapsed() <= timeout => LinkStatus::Up,
            Some(_) => LinkStatus::Lost,
        }
    }

    /// Whether the autopilot link is silent: lost, or no message at all for
    /// `link_silence_s` (when set) after the first heartbeat.
    pub fn link_silent(&self) -> bool {
        if self.link_status() == LinkStatus::Lost {
            return true;
        }
        let s = self.shared.cfg.link_silence_s;
        if s <= 0.0 {
            return false;
        }
        let st = lock(&self.shared.state);
        match (st.heartbeat, st.last_message) {
            (Some(_), Some(t)) => t.elapsed().as_secs_f64() > s,
            _ => false,
        }
    }

    /// When the vehicle's companion computer (lidarnav on the rover) was last heard, as a
    /// ground station sees it through the autopilot's routing.
    pub fn companion_seen(&self) -> Option<Instant> {
        *lock(&self.shared.companion_seen)
    }

    /// Hands every byte read from the autopilot to `tap` (the recording), on the link thread.
    pub fn set_tap(&self, tap: RawTap) {
        *lock(&self.shared.tap) = Some(tap);
    }

    pub fn config(&self) -> &AutopilotConfig {
        &self.shared.cfg
    }

    /// The local address of the routed ground-station link.
    pub fn gcs_local_addr(&self) -> Option<std::net::SocketAddr> {
        self.shared.gcs.as_ref().and_then(|g| g.link.local_addr())
    }

    pub fn link_status(&self) -> LinkStatus {
        *lock(&self.shared.status)
    }

    /// The mission as last read back from the autopilot.
    pub fn mission(&self) -> Option<Mission> {
        lock(&self.shared.mission).clone()
    }

    /// Events since the last call.
    pub fn events(&self) -> Vec<AutopilotEvent> {
        self.events.try_iter().collect()
    }

    /// Skipped input so far.
    pub fn skips(&self) -> SkipStats {
        lock(&self.shared.skips).clone()
    }

    pub fn counters(&self) -> &LinkCounters {
        &self.shared.counters
    }

    fn time_boot_ms(&self) -> u32 {
        self.shared.boot.elapsed().as_millis() as u32
    }

    /// Whether a moving target may be sent now.
    pub fn may_drive(&self) -> Result<(), Refusal> {
        if self.link_status() == LinkStatus::Lost {
            return Err(Refusal::LinkLost);
        }
        let st = lock(&self.shared.state);
        let hb = st.heartbeat.ok_or(Refusal::NoHeartbeat)?;
        if hb.mode != RoverMode::Guided {
            return Err(Refusal::NotGuided(hb.mode));
        }
        if !hb.armed {
            return Err(Refusal::Disarmed);
        }
        Ok(())
    }

    /// Sends a drive command as a GUIDED velocity + turn-rate target, if allowed.
    pub fn drive(&self, cmd: DriveCommand) -> Result<(), Refusal> {
        self.may_drive()?;
        let msg = drive_target(
            cmd,
            self.shared.cfg.wheelbase_m,
            self.time_boot_ms(),
            self.shared.cfg.target_system,
            self.shared.cfg.target_component,
        );
        if self.shared.send(&msg) {
            self.shared
                .counters
                .targets_sent
                .fetch_add(1, Ordering::Relaxed);
        }
        Ok(())
    }

    /// Stops the rover for `reason`: tells the ground station (STATUSTEXT) and, if lidarnav
    /// has the rover (GUIDED), sends a zero target and commands HOLD.
    ///
    /// The agent may call this every control tick while a fault lasts: the STATUSTEXT goes
    /// out when the reason changes and then at most every [`REPEAT_AFTER`], and HOLD is
    /// commanded again at most every [`REPEAT_AFTER`] while the heartbeat still says GUIDED.
    pub fn hold(&self, reason: &str) -> Result<(), Refusal> {
        let now = Instant::now();
        let say = {
            let mut last = lock(&self.shared.last_stop);
            let again = match &last.text {
                Some((r, t)) => r != reason || now.duration_since(*t) >= REPEAT_AFTER,
                None => true,
            };
            if again {
                last.text = Some((reason.to_string(), now));
            }
            again
        };
        if say {
            self.status_text(Severity::Warning, &format!("lidarnav stop: {reason}"));
        }
        let mode = lock(&self.shared.state).mode();
        if mode == Some(RoverMode::Guided) {
            let stop = drive_target(
                DriveCommand::STOP,
                self.shared.cfg.wheelbase_m,
                self.time_boot_ms(),
                self.shared.cfg.target_system,
                self.shared.cfg.target_component,
            );
            self.shared.send(&stop);
            let command = {
                let mut last = lock(&self.shared.last_stop);
                let again = last
                    .hold
                    .is_none_or(|t| now.duration_since(t) >= REPEAT_AFTER);
                if again {
                    last.hold = Some(now);
                }
                again
            };
            if command {
                self.request_mode(RoverMode::Hold);
            }
        }
        if self.link_status() == LinkStatus::Lost {
            return Err(Refusal::LinkLost);
        }
        Ok(())
    }

    /// Sends MAV_CMD_DO_SET_MODE for a Rover mode (does not wait).
    pub fn request_mode(&self, mode: RoverMode) {
        let base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
        self.shared.command_long(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [base, mode.custom_mode() as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
    }

    fn wait_ack(&self, cmd: MavCmd, what: &str, timeout: Duration) -> Result<(), AutopilotError> {
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            let found = {
                let mut acks = lock(&self.shared.acks);
                let i = acks.iter().position(|(c, _)| *c == cmd as u16);
                i.map(|i| acks.remove(i).1)
            };
            match found {
                Some(MavResult::MAV_RESULT_ACCEPTED) => return Ok(()),
                Some(result) => {
                    return Err(AutopilotError::Rejected {
                        link: self.link_name(),
                        what: what.into(),
                        result,
                    })
                }
                None => std::thread::sleep(Duration::from_millis(10)),
            }
        }
        Err(AutopilotError::NoAck {
            link: self.link_name(),
            what: what.into(),
            waited_s: timeout.as_secs_f64(),
        })
    }

    /// Sets a mode and waits for the autopilot's COMMAND_ACK.
    pub fn set_mode(&self, mode: RoverMode, timeout: Duration) -> Result<(), AutopilotError> {
        lock(&self.shared.acks).clear();
        self.request_mode(mode);
        self.wait_ack(
            MavCmd::MAV_CMD_DO_SET_MODE,
            &format!("mode {mode}"),
            timeout,
        )
    }

    /// Arms or disarms and waits for the COMMAND_ACK (for a ground station, or when
    /// configured; lidarnav's runtime leaves arming to the operator).
    pub fn arm(&self, arm: bool, timeout: Duration) -> Result<(), AutopilotError> {
        lock(&self.shared.acks).clear();
        self.shared.command_long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [if arm { 1.0 } else { 0.0 }, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        let what = if arm { "arming" } else { "disarming" };
        self.wait_ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, what, timeout)
    }

    /// Uploads a mission (what a ground station does) and waits for the MISSION_ACK.
    pub fn upload_mission(
        &self,
        mission: Mission,
        timeout: Duration,
    ) -> Result<(), AutopilotError> {
        self.start_upload(mission)?;
        let t0 = Instant::now();
        loop {
            match self.upload_result() {
                Some(r) => return r,
                None if t0.elapsed() > timeout => {
                    *lock(&self.shared.upload) = None;
                    return Err(AutopilotError::Mission {
                        link: self.link_name(),
                        source: MissionError::Timeout(0),
                    });
                }
                None => std::thread::sleep(Duration::from_millis(10)),
            }
        }
    }

    /// Starts uploading a mission without waiting (the link thread answers the autopilot's
    /// requests); [`Autopilot::upload_result`] says when it ended. A new upload replaces
    /// one in progress.
    pub fn start_upload(&self, mission: Mission) -> Result<(), AutopilotError> {
        let (u, count) = MissionUpload::start(self.shared.target(), mission, Instant::now())
            .map_err(|source| AutopilotError::Mission {
                link: self.link_name(),
                source,
            })?;
        *lock(&self.shared.upload) = Some((u, None));
        self.shared.send(&count);
        Ok(())
    }

    /// The result of the upload started last, once (`None` while it runs or when none was
    /// started); the link thread times a silent autopilot out.
    pub fn upload_result(&self) -> Option<Result<(), AutopilotError>> {
        let mut slot = lock(&self.shared.upload);
        let r = slot.as_mut().and_then(|(_, r)| r.take())?;
        *slot = None;
        Some(r.map(|_| ()).map_err(|source| AutopilotError::Mission {
            link: self.link_name(),
            source,
        }))
    }

    /// Sends a STATUSTEXT (to the ground station, through the autopilot's routing); texts
    /// over 50 bytes go out in MAVLink 2 chunks.
    pub fn status_text(&self, severity: Severity, text: &str) {
        let bytes = text.as_bytes();
        let chunks: Vec<&[u8]> = if bytes.is_empty() {
            vec![bytes]
        } else {
            bytes.chunks(50).collect()
        };
        let id = if chunks.len() > 1 {
            let id = self
                .shared
                .text_id
                .fetch_add(1, Ordering::Relaxed)
                .wrapping_add(1);
            u16::from(id.max(1))
        } else {
            0
        };
        for (i, c) in chunks.iter().enumerate() {
            let mut t = [0u8; 50];
            t[..c.len()].copy_from_slice(c);
            self.shared.send(&MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity: severity.to_mav(),
                text: t.into(),
                id,
                chunk_seq: i as u8,
            }));
        }
    }

    /// Reports progress: the waypoint lidarnav drives to now (the autopilot's current
    /// mission item, which ground stations show).
    pub fn report_current_waypoint(&self, seq: u16) {
        self.shared.command_long(
            MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
            [f32::from(seq), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
    }

    /// Reports a reached waypoint: MISSION_ITEM_REACHED and a STATUSTEXT.
    pub fn report_reached(&self, seq: u16) {
        self.shared.send(&MavMessage::MISSION_ITEM_REACHED(
            MISSION_ITEM_REACHED_DATA { seq },
        ));
        self.status_text(Severity::Info, &format!("lidarnav reached waypoint {seq}"));
    }
}

impl Drop for Autopilot {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in [self.thread.take(), self.gcs_thread.take()]
            .into_iter()
            .flatten()
        {
            let _ = t.join();
        }
    }
}

impl Vehicle for Autopilot {
    fn command(&mut self, cmd: DriveCommand) -> Result<(), VehicleError> {
        self.drive(cmd).map_err(|r| match r {
            Refusal::LinkLost => VehicleError::LinkLost(self.link_name()),
            r => VehicleError::Refused(r.to_string()),
        })
    }

    fn stop(&mut self, reason: &lidarnav_autonomy::StopReason) -> Result<(), VehicleError> {
        let reason = reason.to_string();
        tracing::warn!(reason, "stopping the rover");
        self.hold(&reason)
            .map_err(|_| VehicleError::LinkLost(self.link_name()))
    }
}
