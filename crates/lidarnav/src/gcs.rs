//! `--gcs ADDR`: the ground station of an experiment or of `run`. Translates what the loop
//! shows after every step ([`LoopView`]: an experiment's [`TickView`], or `run`'s processed
//! message) into the ground station's plain model and hands the operator's commands to the
//! loop; [`Pacer`] paces a watched simulation to the wall clock (unless `--fast`).
use std::collections::{BTreeMap, HashSet};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use lidarnav_autonomy::{AgentState, EventKind as AgentEventKind, Mission};
use lidarnav_core::Pose3;
use lidarnav_experiment::{Control, Operator, OperatorHold, TickView};
use lidarnav_gcs::{
    AgentStateKind, AgentStatus, Command, Event, EventKind, GcsConfig, GcsHandle, GcsServer,
    RoverPose, SensorKind, SensorStatus, Update, VoxelKey,
};

/// The ground station's server options (on `demo`, `experiment on-the-fly|prepared` and
/// `run`).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct GcsServeArgs {
    /// Serve the ground station (live page, JSON API, WebSocket) on this address, e.g.
    /// 127.0.0.1:8080; an experiment then runs at real-time speed (see --fast) and goes on
    /// after its mission until --max-time, waiting for new missions.
    #[arg(long, value_name = "ADDR")]
    pub gcs: Option<SocketAddr>,
    /// Allow --gcs on an address other than loopback (the token is then all that guards it).
    #[arg(long, requires = "gcs")]
    pub gcs_allow_remote: bool,
    /// The ground station's token (16–128 of A–Z a–z 0–9 - _); generated and printed if not
    /// given.
    #[arg(
        long,
        value_name = "TOKEN",
        requires = "gcs",
        env = "LIDARNAV_GCS_TOKEN"
    )]
    pub gcs_token: Option<String>,
}

/// The live views of a simulated run: the ground station, the Foxglove stream, and the pace.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct GcsArgs {
    #[command(flatten)]
    pub serve: GcsServeArgs,
    #[command(flatten)]
    pub foxglove: crate::foxglove::FoxgloveArgs,
    /// With --gcs or --foxglove: simulate as fast as possible instead of in real time.
    #[arg(long)]
    pub fast: bool,
}

impl GcsArgs {
    /// The wall-clock pacing of the simulation: real time when someone watches live (unless
    /// `--fast`).
    pub fn pacer(&self) -> Option<Pacer> {
        let live = self.serve.gcs.is_some() || self.foxglove.foxglove.is_some();
        (live && !self.fast).then(Pacer::default)
    }
}

/// Sleeps until the wall clock reaches the simulated time (relative to the first call).
#[derive(Default)]
pub struct Pacer {
    clock0: Option<(Instant, f64)>,
}

impl Pacer {
    pub fn wait_for(&mut self, t: f64) {
        let (w0, t0) = *self.clock0.get_or_insert((Instant::now(), t));
        let due = w0 + Duration::from_secs_f64((t - t0).max(0.0));
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
}

/// What the ground station needs of a step of the loop (an experiment's control tick, or a
/// message `run` processed).
pub struct LoopView<'a> {
    /// The run's clock, s.
    pub t: f64,
    pub host: lidarnav_core::HostTime,
    pub agent: &'a lidarnav_autonomy::Agent,
    pub new_points: &'a [lidarnav_core::CloudPoint],
    /// The simulator's true pose (simulated runs).
    pub true_pose: Option<Pose3>,
    pub command_speed_mps: f64,
    pub hold: Option<OperatorHold>,
    pub applied: &'a [Control],
    /// A survey: lidarnav drives nothing (the state is `surveying`).
    pub survey: bool,
    /// The state as the caller knows it better than the agent does (`run` through the
    /// autopilot: lidarnav's hold for a fault, the operator's mode), unless paused or
    /// stopped.
    pub status: Option<AgentStatus>,
}

impl<'a> From<&'a TickView<'a>> for LoopView<'a> {
    fn from(v: &'a TickView<'a>) -> Self {
        LoopView {
            t: v.t,
            host: v.host,
            agent: v.agent,
            new_points: v.new_points,
            true_pose: Some(v.true_pose),
            command_speed_mps: v.command.speed_mps,
            hold: v.hold,
            applied: v.applied,
            survey: false,
            status: None,
        }
    }
}

/// Reach radius of missions sent from the ground station, m (as the scenarios').
const REACH_M: f64 = 0.35;
/// How often the map's voxels are compared with what the page has, s (simulated).
const MAP_EVERY_S: f64 = 0.5;
/// How often a revolution of points goes out, s.
const POINTS_EVERY_S: f64 = 0.5;
/// How often the sensors' health is refreshed, s.
const SENSORS_EVERY_S: f64 = 1.0;

/// Starts the ground station for a run in `area` (`[[min_x, min_y], [max_x, max_y]]`);
/// `commands`: whether the run takes the operator's commands (a survey does not).
pub fn start(
    args: &GcsServeArgs,
    area: [[f64; 2]; 2],
    voxel_size_m: f64,
    commands: bool,
) -> anyhow::Result<Option<Gcs>> {
    let Some(addr) = args.gcs else {
        return Ok(None);
    };
    let handle = GcsServer::start(GcsConfig {
        addr,
        allow_remote: args.gcs_allow_remote,
        token: args.gcs_token.clone(),
        area,
        voxel_size_m,
        accept_commands: commands,
        ..GcsConfig::default()
    })
    .context("starting the ground station")?;
    // printed whatever the verbosity: the operator needs it to open the page
    eprintln!("ground station: {}", handle.url());
    let handle = Arc::new(handle);
    Ok(Some(Gcs {
        operator: GcsOperator {
            handle: handle.clone(),
        },
        bridge: Bridge::new(handle),
    }))
}

/// The two halves the experiment loop needs.
pub struct Gcs {
    pub operator: GcsOperator,
    pub bridge: Bridge,
}

impl Gcs {
    pub fn stats(&self) -> lidarnav_gcs::StreamStats {
        self.operator.handle.stats()
    }
}

/// The operator's commands, for the loop.
pub struct GcsOperator {
    handle: Arc<GcsHandle>,
}

impl Operator for GcsOperator {
    fn poll(&mut self, _t: f64) -> Vec<Control> {
        self.handle
            .try_commands()
            .into_iter()
            .filter_map(|c| match c {
                Command::SetMission { waypoints } => match Mission::new(waypoints, REACH_M) {
                    Ok(m) => Some(Control::SetMission(m)),
                    Err(e) => {
                        // the server validated it already (non-empty); say so if not
                        tracing::warn!("ground station mission refused: {e}");
                        None
                    }
                },
                Command::Stop => Some(Control::Stop),
                Command::Pause => Some(Control::Pause),
                Command::Resume => Some(Control::Resume),
            })
            .collect()
    }
    fn keep_alive(&self) -> bool {
        true
    }
}

/// Publishes the loop's state.
pub struct Bridge {
    handle: Arc<GcsHandle>,
    known: HashSet<VoxelKey>,
    last_map_t: f64,
    last_points_t: f64,
    last_sensors_t: f64,
    rev: Vec<[f32; 3]>,
    events_seen: usize,
    plan_seq: Option<u64>,
    had_plan: bool,
    last_hold: bool,
    track: Vec<(f64, f64, f64)>,
    counts: Option<Counts>,
    sensors: Vec<SensorStatus>,
    extra_events: Vec<Event>,
}

impl Bridge {
    fn new(handle: Arc<GcsHandle>) -> Bridge {
        Bridge {
            handle,
            known: HashSet::new(),
            last_map_t: f64::NEG_INFINITY,
            last_points_t: f64::NEG_INFINITY,
            last_sensors_t: f64::NEG_INFINITY,
            rev: Vec::new(),
            events_seen: 0,
            plan_seq: None,
            had_plan: false,
            last_hold: false,
            track: Vec::new(),
            counts: None,
            sensors: Vec::new(),
            extra_events: Vec::new(),
        }
    }

    /// After every step: publishes (a short lock; never waits for a client).
    pub fn observe(&mut self, v: &LoopView) {
        let u = self.update(v);
        self.handle.publish(u);
    }

    /// Events from outside the agent (the live run's sensor health), with the next update.
    pub fn push_events(&mut self, events: impl IntoIterator<Item = Event>) {
        self.extra_events.extend(events);
        // bounded: a loop that stops publishing must not grow this
        let n = self.extra_events.len();
        if n > 100 {
            self.extra_events.drain(..n - 100);
        }
    }

    fn update(&mut self, v: &LoopView) -> Update {
        let agent = v.agent;
        let pose = agent.pose().map(|(_, p)| rover_pose(&p));
        let speed_mps = self.speed(v.t, pose);
        let mut events = std::mem::take(&mut self.extra_events);
        // the agent's events, on the run's clock
        let offset = v.host.as_secs_f64() - v.t;
        let all = agent.events();
        if all.len() < self.events_seen {
            self.events_seen = 0; // the agent started over
        }
        for e in &all[self.events_seen..] {
            events.push(Event {
                t: e.t - offset,
                kind: event_kind(e.kind),
                code: e.kind.as_str().to_string(),
                detail: e.detail.clone(),
            });
        }
        self.events_seen = all.len();
        let hold = agent.last_hold();
        if hold.is_some() && !self.last_hold {
            if let Some(h) = hold {
                events.push(Event {
                    t: v.t,
                    kind: EventKind::Hold,
                    code: h.kind().to_string(),
                    detail: h.to_string(),
                });
            }
        }
        self.last_hold = hold.is_some();
        for c in v.applied {
            let (code, what) = match c {
                Control::SetMission(m) => (
                    "mission",
                    format!("new mission of {} waypoints", m.waypoints.len()),
                ),
                Control::Pause => ("pause", "pause".to_string()),
                Control::Stop => ("stop", "stop".to_string()),
                Control::Resume => ("resume", "resume".to_string()),
            };
            events.push(Event {
                t: v.t,
                kind: EventKind::Operator,
                code: code.into(),
                detail: format!(
                    "{what}: applied in the control cycle at t = {:.2} s (command {:.2} m/s)",
                    v.t, v.command_speed_mps
                ),
            });
        }
        let agent_status = match (v.hold, agent.state()) {
            _ if v.survey => AgentStatus {
                state: AgentStateKind::Surveying,
                reason: Some(
                    "mapping while the rover is driven by hand (no autopilot link): lidarnav \
                     commands nothing"
                        .into(),
                ),
            },
            (Some(OperatorHold::Paused), _) => AgentStatus {
                state: AgentStateKind::Paused,
                reason: Some("paused by the operator".into()),
            },
            (Some(OperatorHold::Stopped), _) => AgentStatus {
                state: AgentStateKind::Stopped,
                reason: Some("stopped by the operator".into()),
            },
            _ if v.status.is_some() => v.status.clone().unwrap_or_default(),
            (None, AgentState::Initialising) => AgentStatus {
                state: AgentStateKind::Initialising,
                reason: Some("waiting for every sensor and a first map".into()),
            },
            (None, AgentState::Driving) => match hold {
                Some(h) => AgentStatus {
                    state: AgentStateKind::Holding,
                    reason: Some(h.to_string()),
                },
                None => AgentStatus {
                    state: AgentStateKind::Driving,
                    reason: None,
                },
            },
            (None, AgentState::Stopped(r)) => AgentStatus {
                state: AgentStateKind::Stopped,
                reason: Some(r.to_string()),
            },
            (None, AgentState::Done) => AgentStatus {
                state: AgentStateKind::Done,
                reason: Some("every waypoint reached".into()),
            },
        };
        let seq = agent.plan_seq();
        let plan = match agent.plan() {
            Some(p) if self.plan_seq != Some(seq) || !self.had_plan => {
                self.had_plan = true;
                Some(p.poses().iter().map(|q| [q.x, q.y]).collect())
            }
            None if self.had_plan || self.plan_seq.is_none() => {
                self.had_plan = false;
                Some(Vec::new())
            }
            _ => None,
        };
        self.plan_seq = Some(seq);
        let (voxels_added, voxels_removed) = if v.t - self.last_map_t >= MAP_EVERY_S {
            self.last_map_t = v.t;
            self.map_changes(agent)
        } else {
            (Vec::new(), Vec::new())
        };
        self.rev
            .extend(v.new_points.iter().map(|p| [p.x, p.y, p.z]));
        let points = if v.t - self.last_points_t >= POINTS_EVERY_S && !self.rev.is_empty() {
            self.last_points_t = v.t;
            Some(std::mem::take(&mut self.rev))
        } else {
            None
        };
        if v.t - self.last_sensors_t >= SENSORS_EVERY_S {
            self.last_sensors_t = v.t;
            self.sensors = self.sensors(v);
        }
        Update {
            t: v.t,
            pose,
            speed_mps,
            command_speed_mps: v.command_speed_mps,
            true_pose: v.true_pose.as_ref().map(rover_pose),
            agent: agent_status,
            waypoints: agent.mission().waypoints.clone(),
            current_waypoint: agent.current_waypoint(),
            plan,
            voxels_added,
            voxels_removed,
            points,
            sensors: self.sensors.clone(),
            events,
        }
    }

    /// Speed over the estimated positions of the last second (the estimate jitters by
    /// centimetres from one RTK solution to the next).
    fn speed(&mut self, t: f64, pose: Option<RoverPose>) -> f64 {
        let Some(p) = pose else {
            self.track.clear();
            return 0.0;
        };
        self.track.push((t, p.x, p.y));
        while self.track.len() > 2 && t - self.track[1].0 >= 1.0 {
            self.track.remove(0);
        }
        let (t0, x0, y0) = self.track[0];
        if t - t0 < 0.2 {
            return 0.0;
        }
        (p.x - x0).hypot(p.y - y0) / (t - t0)
    }

    /// The occupied voxels added and removed since the last call (pruned blocks expanded).
    fn map_changes(&mut self, agent: &lidarnav_autonomy::Agent) -> (Vec<VoxelKey>, Vec<VoxelKey>) {
        let tree = agent.tree();
        let mut now = HashSet::with_capacity(self.known.len() + 1024);
        for l in tree
            .leaves()
            .filter(|l| tree.is_occupied_log_odds(l.log_odds))
        {
            let v = lidarnav_collision::octomap::voxel_index(l.min_key);
            let n = l.span() as i32;
            for i in 0..n {
                for j in 0..n {
                    for k in 0..n {
                        now.insert([v[0] + i, v[1] + j, v[2] + k]);
                    }
                }
            }
        }
        let added = now.difference(&self.known).copied().collect();
        let removed = self.known.difference(&now).copied().collect();
        self.known = now;
        (added, removed)
    }

    /// Rates, clock offsets, fix mode and skipped records of the sensors, from the
    /// georeferencing's counts since the last refresh.
    fn sensors(&mut self, v: &LoopView) -> Vec<SensorStatus> {
        let s = v.agent.georef().summary();
        let now = Counts {
            t: v.t,
            lidar: s.lidar_packets,
            imu: s.imu_samples,
            rtk: s.rtk_by_mode.clone(),
            skips: s.records_skipped.counts.clone(),
        };
        let prev = self.counts.replace(now.clone());
        let Some(prev) = prev else {
            return Vec::new();
        };
        let dt = now.t - prev.t;
        let delta = |a: &BTreeMap<String, u64>, b: &BTreeMap<String, u64>, k: &str| {
            a.get(k)
                .copied()
                .unwrap_or(0)
                .saturating_sub(b.get(k).copied().unwrap_or(0))
        };
        let rate = |n: u64| (dt > 0.0).then(|| n as f64 / dt);
        // how far the clock's offset to the host clock moved since it locked (drift and
        // corrections; the offset itself spans epochs: the LiDAR counts from the hour)
        let offset = |name: &str| {
            s.clocks
                .iter()
                .find(|c| c.clock.starts_with(name))
                .and_then(|c| Some((c.offset_s - c.locked_offset_s?) * 1e3))
        };
        // the skips of the last refresh interval whose kind names the sensor
        let skipped = |words: &[&str]| {
            let recent: Vec<String> = now
                .skips
                .keys()
                .filter(|k| words.iter().any(|w| k.contains(w)))
                .filter_map(|k| {
                    let n = delta(&now.skips, &prev.skips, k);
                    (n > 0).then(|| format!("{k} ×{n}"))
                })
                .collect();
            (!recent.is_empty()).then(|| format!("skipped: {}", recent.join(", ")))
        };
        let rtk_new: u64 = now.rtk.keys().map(|k| delta(&now.rtk, &prev.rtk, k)).sum();
        // the mode most of the new solutions had
        let fix = now
            .rtk
            .keys()
            .map(|k| (delta(&now.rtk, &prev.rtk, k), k))
            .filter(|(n, _)| *n > 0)
            .max()
            .and_then(|(_, name)| fix_mode(name));
        let lidar_hz = rate(now.lidar.saturating_sub(prev.lidar));
        let imu_hz = rate(now.imu.saturating_sub(prev.imu));
        let gnss_hz = rate(rtk_new);
        vec![
            SensorStatus {
                sensor: SensorKind::Lidar,
                rate_hz: lidar_hz,
                sync_offset_ms: offset("lidar"),
                fix: None,
                last_error: skipped(&["lidar", "packet"]),
                ok: lidar_hz.is_some_and(|r| r > 0.0),
            },
            SensorStatus {
                sensor: SensorKind::Imu,
                rate_hz: imu_hz,
                sync_offset_ms: offset("gps (imu)"),
                fix: None,
                last_error: skipped(&["imu", "attitude"]),
                ok: imu_hz.is_some_and(|r| r > 0.0),
            },
            SensorStatus {
                sensor: SensorKind::Gnss,
                rate_hz: gnss_hz,
                sync_offset_ms: None,
                fix,
                last_error: skipped(&["rtk"]),
                ok: fix.is_some_and(|f| f.is_fixed_rtk()),
            },
        ]
    }
}

/// The georeferencing's counters at a refresh.
#[derive(Clone, Debug)]
struct Counts {
    t: f64,
    lidar: u64,
    imu: u64,
    rtk: BTreeMap<String, u64>,
    skips: BTreeMap<String, u64>,
}

fn fix_mode(name: &str) -> Option<lidarnav_core::FixMode> {
    use lidarnav_core::FixMode::*;
    if name == "no_fix" {
        return Some(Invalid); // the georeferencing's name for it
    }
    [Invalid, Spp, Dgnss, Sbas, DeadReckoning, FloatRtk, FixedRtk]
        .into_iter()
        .find(|m| m.name() == name)
}

fn rover_pose(p: &Pose3) -> RoverPose {
    let (_, _, yaw) = p.rpy();
    RoverPose {
        x: p.translation.x,
        y: p.translation.y,
        yaw,
    }
}

fn event_kind(k: AgentEventKind) -> EventKind {
    match k {
        AgentEventKind::Planned | AgentEventKind::Replanned | AgentEventKind::PlanInvalid => {
            EventKind::Replan
        }
        AgentEventKind::Stop | AgentEventKind::Safety | AgentEventKind::Waiting => EventKind::Stop,
        AgentEventKind::Waypoint
        | AgentEventKind::Done
        | AgentEventKind::Skipped
        | AgentEventKind::GoalMoved => EventKind::Waypoint,
        AgentEventKind::Ready | AgentEventKind::SlowReaction | AgentEventKind::BackOut => {
            EventKind::Other
        }
    }
}
