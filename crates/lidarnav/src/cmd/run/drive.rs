//! `lidarnav run` with an `[autopilot]`: the agent drives the mission the autopilot holds,
//! through the autopilot in GUIDED, and holds on every fault (crates/autopilot `supervise`).
//!
//! Each control tick (every 20 ms): the autopilot's events (a new mission is read back and
//! taken over; link and mode changes are logged), the agent's tick, the first fault in force
//! in priority order — autopilot link, ground-station link, a sensor silent, RTK not fixed,
//! the recording (with `on_error = "hold"`), no mission, the agent's stop — and the
//! supervisor's action: drive, hold (zero target, HOLD, STATUSTEXT), GUIDED again after
//! lidarnav's own hold, or nothing (the operator has the rover).
use lidarnav_autonomy::{AgentState, DriveCommand, Mission, StopReason};
use lidarnav_autopilot::{
    Action, ApView, Autopilot, AutopilotEvent, Fault, LinkStatus, OperatorOrder, RoverMode,
    SensorName, Severity, Supervisor,
};
use lidarnav_core::{EnuFrame, FixMode, HostTime, Llh};
use lidarnav_experiment::Control;
use lidarnav_live::liveness::Monitor;
use lidarnav_live::Sensor;
use serde::Serialize;
use std::time::{Duration, Instant};

use super::pipeline::Pipeline;

/// How close the rover must come to a waypoint, m (as the experiments).
pub const REACH_RADIUS_M: f64 = 0.35;
/// The control period.
pub const TICK: Duration = Duration::from_millis(20);

/// One hold of the rover for a fault, as measured here.
#[derive(Clone, Debug, Serialize)]
pub struct HoldRecord {
    /// `Fault::kind`.
    pub kind: &'static str,
    pub reason: String,
    /// Host time the fault began, s: a sensor's last valid data, RTK's first non-fixed
    /// solution, otherwise when it was detected.
    pub fault_s: f64,
    /// Host time the hold was sent (zero target, HOLD, STATUSTEXT), s.
    pub hold_s: f64,
    /// `hold_s − fault_s`.
    pub latency_s: f64,
    /// The mode the autopilot was in (GUIDED: lidarnav had the rover).
    pub mode: String,
}

/// An entry of the drive's log.
#[derive(Clone, Debug, Serialize)]
pub struct LogEntry {
    pub t: f64,
    pub what: String,
}

/// The drive's state between ticks.
pub struct Drive {
    pub ap: Autopilot,
    sup: Supervisor,
    /// The autopilot's mission seqs of the agent's waypoints.
    seqs: Vec<u16>,
    /// Waypoints reached before the current mission was taken over (the agent counts on).
    reached_base: usize,
    reported_reached: usize,
    reported_current: Option<usize>,
    last_tick: Instant,
    /// The fault being held for and whether it was reported.
    holding: Option<String>,
    rtk_degraded_at: Option<f64>,
    pub holds: Vec<HoldRecord>,
    pub log: Vec<LogEntry>,
    pub targets: u64,
    pub resumes: u64,
    gcs: LinkStatus,
    done_since: Option<Instant>,
    mode: Option<RoverMode>,
    /// The map frame's geodetic origin from the configuration (`[base] llh`).
    base_llh: Option<Llh>,
    /// A mission read back but not yet taken over (no geodetic origin yet).
    waiting: Option<lidarnav_autopilot::Mission>,
    pub missions: u64,
    /// The operator's pause or stop at lidarnav's ground station (`--gcs`).
    operator: Option<OperatorOrder>,
    /// A mission from lidarnav's ground station being uploaded to the autopilot.
    uploading: Option<lidarnav_autopilot::Mission>,
    /// The waypoints of the last mission lidarnav uploaded and took: its read-back (the
    /// autopilot's mission changed) is the same mission, not a new one.
    uploaded: Option<Vec<(u16, f64, f64)>>,
    /// The last command sent while lidarnav had the rover (for the page).
    last_speed_mps: f64,
    /// The mission driven now, in the map frame.
    local: Vec<[f64; 2]>,
}

/// What the ground station's page shows of the drive.
#[derive(Clone, Debug, Default)]
pub struct DrivePage {
    pub operator: Option<OperatorOrder>,
    /// The autopilot's mode (`None`: no heartbeat yet).
    pub mode: Option<RoverMode>,
    /// Why lidarnav holds the rover now.
    pub holding: Option<String>,
    pub command_speed_mps: f64,
}

fn sensor_of(s: SensorName) -> Sensor {
    match s {
        SensorName::Lidar => Sensor::Lidar,
        SensorName::Imu => Sensor::Imu,
        SensorName::Rtk => Sensor::Rtk,
    }
}

impl Drive {
    pub fn new(ap: Autopilot, base_llh: Option<Llh>) -> Drive {
        let resume = ap.config().resume;
        Drive {
            ap,
            sup: Supervisor::new(resume),
            seqs: Vec::new(),
            reached_base: 0,
            reported_reached: 0,
            reported_current: None,
            last_tick: Instant::now() - TICK,
            holding: None,
            rtk_degraded_at: None,
            holds: Vec::new(),
            log: Vec::new(),
            targets: 0,
            resumes: 0,
            gcs: LinkStatus::Waiting,
            done_since: None,
            mode: None,
            base_llh,
            waiting: None,
            missions: 0,
            operator: None,
            uploading: None,
            uploaded: None,
            last_speed_mps: 0.0,
            local: Vec::new(),
        }
    }

    /// What the ground station's page shows.
    pub fn page(&self) -> DrivePage {
        DrivePage {
            operator: self.operator,
            mode: self.mode,
            holding: self.holding.clone(),
            command_speed_mps: self.last_speed_mps,
        }
    }

    /// An order of the operator at lidarnav's own ground station. Pause and stop hold the
    /// rover (HOLD, like a fault) until resume; resume hands GUIDED back once the other
    /// faults are gone; a new mission is uploaded to the autopilot (the mission lives
    /// there) and taken over when the autopilot acknowledged it — it moves nothing by
    /// itself after a pause or a stop.
    pub fn apply(&mut self, p: &Pipeline, c: &Control, say: &dyn Fn(&str)) {
        match c {
            Control::Stop => {
                self.operator = Some(OperatorOrder::Stop);
                self.note(say, "ground station: stop".into());
            }
            Control::Pause => {
                if self.operator != Some(OperatorOrder::Stop) {
                    self.operator = Some(OperatorOrder::Pause);
                }
                self.note(say, "ground station: pause".into());
            }
            Control::Resume => {
                self.operator = None;
                self.sup.operator_resume();
                self.note(say, "ground station: resume".into());
            }
            Control::SetMission(m) => {
                let origin = p.agent.georef().core().origin().or(self.base_llh);
                let Some(origin) = origin else {
                    self.note(
                        say,
                        "ground station: mission refused: the map frame has no geodetic origin \
                         yet (no RTK position and no [base] llh)"
                            .into(),
                    );
                    return;
                };
                let frame = EnuFrame::new(origin);
                let o = p.agent.config().frame_offset;
                let global: Vec<(f64, f64)> = m
                    .waypoints
                    .iter()
                    .map(|w| {
                        let g = frame.to_llh([w[0] - o[0], w[1] - o[1], 0.0]);
                        (g.lat_deg, g.lon_deg)
                    })
                    .collect();
                let mission = lidarnav_autopilot::Mission::from_waypoints(
                    (origin.lat_deg, origin.lon_deg),
                    &global,
                );
                match self.ap.start_upload(mission.clone()) {
                    Ok(()) => {
                        self.uploading = Some(mission);
                        self.note(
                            say,
                            format!(
                                "ground station: mission of {} waypoints: uploading it to the \
                                 autopilot",
                                global.len()
                            ),
                        );
                    }
                    Err(e) => self.note(say, format!("ground station: mission refused: {e}")),
                }
            }
        }
    }

    /// The end of an upload from the ground station: the mission is the autopilot's now.
    fn upload_done(&mut self, p: &mut Pipeline, now: HostTime, say: &dyn Fn(&str)) {
        let Some(r) = self.ap.upload_result() else {
            return;
        };
        let Some(m) = self.uploading.take() else {
            return;
        };
        match r {
            Ok(()) => {
                self.uploaded = Some(m.waypoints());
                self.take_mission(p, now, m, say);
            }
            Err(e) => self.note(say, format!("uploading the mission failed: {e}")),
        }
    }

    fn note(&mut self, say: &dyn Fn(&str), what: String) {
        say(&what);
        tracing::info!("{what}");
        self.log.push(LogEntry {
            t: HostTime::now().as_secs_f64(),
            what,
        });
    }

    /// The mission is done and the autopilot shows HOLD (or 3 s have passed since).
    pub fn finished(&self) -> bool {
        self.done_since.is_some_and(|t| {
            let e = t.elapsed();
            (e >= Duration::from_millis(200) && self.mode != Some(RoverMode::Guided))
                || e >= Duration::from_secs(3)
        })
    }

    /// Whether a tick is due.
    pub fn due(&self) -> bool {
        self.last_tick.elapsed() >= TICK
    }

    /// Takes a mission read back from the autopilot: its NAV_WAYPOINTs (global frame) into
    /// the map frame through the georeferencing's geodetic origin.
    fn take_mission(
        &mut self,
        p: &mut Pipeline,
        now: HostTime,
        m: lidarnav_autopilot::Mission,
        say: &dyn Fn(&str),
    ) {
        let origin = p.agent.georef().core().origin().or(self.base_llh);
        let Some(origin) = origin else {
            self.waiting = Some(m);
            return;
        };
        self.waiting = None;
        let wps = m.waypoints();
        if wps.is_empty() {
            self.seqs.clear();
            self.note(
                say,
                "mission read back: no NAV_WAYPOINT after home; nothing to drive".into(),
            );
            return;
        }
        let frame = EnuFrame::new(origin);
        let o = p.agent.config().frame_offset;
        let local: Vec<[f64; 2]> = wps
            .iter()
            .map(|&(_, lat, lon)| {
                let e = frame.to_enu(&Llh::new(lat, lon, origin.height_m));
                [e[0] + o[0], e[1] + o[1]]
            })
            .collect();
        let mission = match Mission::new(local.clone(), REACH_RADIUS_M) {
            Ok(m) => m,
            Err(e) => {
                self.note(say, format!("mission read back but not usable: {e}"));
                return;
            }
        };
        self.seqs = wps.iter().map(|w| w.0).collect();
        self.local = local.clone();
        self.reached_base = p.agent.metrics().waypoints_reached;
        self.reported_reached = 0;
        self.reported_current = None;
        self.done_since = None;
        self.missions += 1;
        p.agent.set_mission(now, mission);
        let list: Vec<String> = local
            .iter()
            .map(|w| format!("({:.2}, {:.2})", w[0], w[1]))
            .collect();
        self.note(
            say,
            format!(
                "mission from the autopilot: {} waypoints (map frame) {}",
                local.len(),
                list.join(" ")
            ),
        );
        self.ap.status_text(
            Severity::Info,
            &format!("lidarnav: mission of {} waypoints taken", local.len()),
        );
    }

    fn events(&mut self, p: &mut Pipeline, now: HostTime, say: &dyn Fn(&str)) {
        for ev in self.ap.events() {
            match ev {
                AutopilotEvent::MissionLoaded(m)
                    if self.uploaded.as_ref() == Some(&m.waypoints()) =>
                {
                    // the read-back of lidarnav's own upload: already taken
                    self.uploaded = None;
                }
                AutopilotEvent::MissionLoaded(m) => {
                    self.uploaded = None;
                    self.take_mission(p, now, m, say)
                }
                AutopilotEvent::MissionFailed(e) => {
                    self.note(say, format!("reading the mission back failed: {e}"))
                }
                AutopilotEvent::LinkLost => self.note(
                    say,
                    format!("autopilot link {} lost: no heartbeat", self.ap.link_name()),
                ),
                AutopilotEvent::LinkRestored => {
                    self.note(say, format!("autopilot link {} back", self.ap.link_name()))
                }
                AutopilotEvent::State(lidarnav_autopilot::StateEvent::ModeChanged { from, to }) => {
                    self.note(say, format!("autopilot mode {from} → {to}"))
                }
                AutopilotEvent::State(lidarnav_autopilot::StateEvent::ArmedChanged(a)) => self
                    .note(
                        say,
                        format!("autopilot {}", if a { "armed" } else { "disarmed" }),
                    ),
                _ => {}
            }
        }
        if let Some(m) = self.waiting.take() {
            self.take_mission(p, now, m, say);
        }
        self.upload_done(p, now, say);
        let g = self.ap.ground_station();
        if g != self.gcs {
            match g {
                LinkStatus::Up => self.note(say, "ground station connected".into()),
                LinkStatus::Lost => self.note(say, "ground-station link lost: no heartbeat".into()),
                LinkStatus::Waiting => {}
            }
            self.gcs = g;
        }
    }

    /// The first fault in force, by priority.
    fn fault(
        &mut self,
        p: &Pipeline,
        monitor: &Monitor,
        recording_failed: bool,
    ) -> Option<(Fault, Option<f64>)> {
        if let Some(o) = self.operator {
            return Some((Fault::Operator(o), None));
        }
        if self.ap.link_silent() {
            return Some((Fault::AutopilotLink, None));
        }
        if self.gcs == LinkStatus::Lost {
            return Some((Fault::GcsLink, None));
        }
        let counts = monitor.liveness.counts();
        for s in [SensorName::Lidar, SensorName::Imu, SensorName::Rtk] {
            if monitor.liveness.is_silent(sensor_of(s)) {
                let at = counts.get(&sensor_of(s)).and_then(|c| c.last_valid_s);
                return Some((Fault::SensorSilent(s), at));
            }
        }
        match monitor.liveness.rtk().1 {
            Some(FixMode::FixedRtk) => self.rtk_degraded_at = None,
            Some(f) => return Some((Fault::RtkNotFixed(f), self.rtk_degraded_at)),
            None => return Some((Fault::RtkNotFixed(FixMode::Invalid), None)),
        }
        if recording_failed {
            return Some((Fault::Recording, None));
        }
        if self.seqs.is_empty() {
            return Some((Fault::NoMission, None));
        }
        match p.agent.state() {
            AgentState::Stopped(r) => Some((Fault::Agent(r.clone()), None)),
            AgentState::Done => Some((Fault::Agent(StopReason::MissionDone), None)),
            _ => None,
        }
    }

    /// Notes the time of RTK's first non-fixed solution (from the liveness events).
    pub fn on_health(&mut self, e: &lidarnav_live::liveness::HealthEvent) {
        if let lidarnav_live::liveness::HealthKind::RtkDegraded { .. } = e.kind {
            self.rtk_degraded_at = Some(e.t);
        }
    }

    /// One control tick at host time `now` (the pipeline's receive timeline).
    pub fn tick(
        &mut self,
        p: &mut Pipeline,
        monitor: &Monitor,
        now: HostTime,
        may_move: bool,
        recording_failed: bool,
        say: &dyn Fn(&str),
    ) {
        self.last_tick = Instant::now();
        self.events(p, now, say);
        let cmd = if self.seqs.is_empty() {
            DriveCommand::STOP
        } else {
            p.agent.tick(now)
        };
        self.progress(p);
        let fault = self.fault(p, monitor, recording_failed);
        let st = self.ap.state();
        let view = ApView {
            mode: st.mode(),
            armed: st.armed(),
            heartbeat_at: st.last_heartbeat,
        };
        if view.mode != self.mode {
            self.mode = view.mode;
        }
        // while the clocks settle the rover may not move
        let cmd = if may_move { cmd } else { DriveCommand::STOP };
        let f_now = fault.as_ref().map(|(f, _)| f.clone());
        let action = self.sup.decide(Instant::now(), view, f_now, cmd);
        match action {
            Action::Drive(c) => {
                self.holding = None;
                self.last_speed_mps = c.speed_mps;
                if self.ap.drive(c).is_ok() {
                    self.targets += 1;
                }
            }
            Action::Hold(f) => {
                self.last_speed_mps = 0.0;
                let reason = f.to_string();
                let sent = HostTime::now().as_secs_f64();
                let _ = self.ap.hold(&reason);
                if self.holding.as_deref() != Some(reason.as_str()) {
                    // without an onset of its own, the fault begins when it is seen
                    let fault_s = fault.as_ref().and_then(|(_, at)| *at).unwrap_or(sent);
                    let mode = view.mode.map_or("?".into(), |m| m.to_string());
                    let rec = HoldRecord {
                        kind: f.kind(),
                        reason: reason.clone(),
                        fault_s,
                        hold_s: sent,
                        latency_s: sent - fault_s,
                        mode,
                    };
                    tracing::warn!(
                        kind = rec.kind,
                        latency_s = rec.latency_s,
                        "holding: {reason}"
                    );
                    self.note(say, format!("HOLD: {reason}"));
                    self.holds.push(rec);
                    self.holding = Some(reason);
                }
                if matches!(f, Fault::Agent(StopReason::MissionDone)) {
                    self.done_since.get_or_insert_with(Instant::now);
                }
            }
            Action::Resume => {
                self.resumes += 1;
                self.holding = None;
                self.ap.request_mode(RoverMode::Guided);
                self.ap
                    .status_text(Severity::Info, "lidarnav: fault gone, GUIDED again");
                self.note(say, "fault gone: asking for GUIDED again".into());
            }
            Action::Nothing => {
                self.last_speed_mps = 0.0;
                if fault.is_none() {
                    self.holding = None;
                }
                if matches!(p.agent.state(), AgentState::Done) {
                    self.done_since.get_or_insert_with(Instant::now);
                }
            }
        }
    }

    /// Reports progress to the ground station: the current waypoint and the reached ones.
    fn progress(&mut self, p: &Pipeline) {
        if self.seqs.is_empty() {
            return;
        }
        let reached = p
            .agent
            .metrics()
            .waypoints_reached
            .saturating_sub(self.reached_base);
        while self.reported_reached < reached.min(self.seqs.len()) {
            let seq = self.seqs[self.reported_reached];
            self.ap.report_reached(seq);
            self.reported_reached += 1;
        }
        let cur = p.agent.current_waypoint();
        if cur < self.seqs.len() && self.reported_current != Some(cur) {
            self.reported_current = Some(cur);
            self.ap.report_current_waypoint(self.seqs[cur]);
        }
    }

    /// The run ends: the rover holds if lidarnav has it.
    pub fn end(&mut self) {
        if self.ap.state().mode() == Some(RoverMode::Guided) {
            let _ = self.ap.hold("lidarnav run ends");
        }
    }

    /// What the drive did, for summary.json.
    pub fn summary(&self) -> serde_json::Value {
        let c = self.ap.counters();
        use std::sync::atomic::Ordering::Relaxed;
        serde_json::json!({
            "link": self.ap.link_name(),
            "missions": self.missions,
            "waypoints": self.seqs.len(),
            "mission": self.local,
            "waypoints_reached": self.reported_reached,
            "targets_sent": c.targets_sent.load(Relaxed),
            "frames_out": c.frames_out.load(Relaxed),
            "bytes_in": c.bytes_in.load(Relaxed),
            "holds": self.holds,
            "resumes": self.resumes,
            "log": self.log,
            "final_mode": self.mode.map(|m| m.to_string()),
            "skipped": self.ap.skips().total(),
        })
    }
}
