//! The agent: wire bytes in, drive commands out.
//!
//! Per LiDAR packet the bytes go through georeferencing; every `update_every_packets` packets
//! (an eighth of a revolution at 10 Hz by default, so a new obstacle reaches the map within ~13 ms
//! of its packet plus the georeferencing latency) the new points go through the filter chain
//! into the octree: obstacle points as hits with their rays as misses, ground points as misses
//! all the way (the ground is where the rover drives). The octree's changed keys update the
//! collision grid; the current plan is revalidated against exactly those voxels and replanned
//! only when it became invalid. Every control tick the pure-pursuit follower drives the plan.
//!
//! Safety rules:
//! - a plan is only driven while every one of its motions is collision-free in the current map
//!   (exact swept-box checks), with unknown space counted as occupied by default;
//! - when no collision-free plan exists the agent stops the rover, says why, and tries again on
//!   every map update; it resumes when a plan appears;
//! - without a fresh pose estimate (IMU or RTK gone) it stops.
//!
//! The parts: [`config`] (the settings), [`reason`] (stop and hold reasons, states, events),
//! `map_update` (georeferenced points → filters → octree → ground map → collision grids),
//! `planning` (revalidation, replanning, the reaction metric, the stopped state), `control`
//! (the follower's command each tick) and `safety` (margin stop, horizon check, holds and
//! creeping, predicted motion, back-out).
use crate::follow::{DriveCommand, PurePursuit};
use crate::metrics::Latency;
use crate::mission::Mission;
use crate::monitor::CollisionMonitor;
use crate::terrain::GroundMap;
use lidarnav_collision::{CollisionChecker, OccupancyGrid, UnknownSpace, Vehicle as VehicleBox};
use lidarnav_core::{CloudPoint, DVec3, HostTime, Pose2, Pose3};
use lidarnav_filters::FilterChain;
use lidarnav_georef::WireGeoreferencer;
use lidarnav_octree::{OcTree, OccupancyParams};
use lidarnav_planning::Plan;
use std::collections::HashSet;
use std::time::Instant;

mod clearing;
pub mod config;
mod control;
mod map_update;
mod monitoring;
mod planning;
mod policy;
pub mod reason;
mod safety;
#[cfg(test)]
mod tests;

pub use config::{
    loop_filters, loop_settings, AgentConfig, AgentError, CarMotion, LoopPlannerConfig, MapConfig,
    MissionPolicy, OnUnreachable, SafetyConfig,
};
pub use planning::REACTION_TARGET_S;
pub use reason::{plan_error_kind, AgentState, Event, EventKind, HoldReason, StopReason};
pub use safety::{
    arc, predict, ESCAPE_M, ESCAPE_SPEED_MPS, HOLD_CREEP_AFTER_S, MAX_ESCAPES, MAX_SAFETY_REPLANS,
    MAX_TURN_ESCAPES,
};

/// A waypoint the mission policy skipped or moved, and why.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PolicyAction {
    /// The waypoint, counted from 1.
    pub waypoint: usize,
    /// Where it was, m.
    pub at: [f64; 2],
    /// Where it was moved to (a moved waypoint), m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub moved_to: Option<[f64; 2]>,
    /// The reason's kind (`goal_occupied`, `no_path_exists`).
    pub kind: &'static str,
    /// The reason (serialised as its words).
    pub reason: StopReason,
    /// Host time, s since the epoch.
    pub t: f64,
}

/// Counts and latencies of a run.
#[derive(Clone, Debug, Default)]
pub struct AgentMetrics {
    /// Wall time of each map update (filters + octree + grid), s.
    pub map_update: Latency,
    /// Wall time of each plan or replan, s.
    pub planning: Latency,
    /// Wall time of each revalidation, s.
    pub revalidation: Latency,
    pub replans: usize,
    pub plans_failed: usize,
    pub stops: usize,
    pub waypoints_reached: usize,
    pub points_in: u64,
    pub points_obstacle: u64,
    pub points_ground: u64,
    /// Obstacle points of the filter chain found within the ground band of the local ground
    /// (mapped as ground; see [`SafetyConfig::ground_band_m`]).
    pub points_demoted: u64,
    pub map_updates: u64,
    pub grid_changes_outside: u64,
    /// Control ticks the rover held still because the way just ahead was not seen yet.
    pub holds: u64,
    /// Back-out manoeuvres started (the rover was too close to an obstacle to plan).
    pub back_outs: u64,
    /// Stops because the rover found itself within the plain margin of an obstacle.
    pub margin_stops: u64,
    /// Control ticks slowed to creep speed because the follower's arc at speed would have
    /// reached an obstacle within half a second.
    pub creeps: u64,
    /// Control ticks creeping into space not seen yet after a hold of
    /// [`HOLD_CREEP_AFTER_S`].
    pub creeps_into_unknown: u64,
    /// Reaction samples, s: from the oldest LiDAR return of the map update whose changes made
    /// the current plan collide (a segment still ahead) to the adoption of a new plan — the
    /// host time between the two plus the wall time the agent spent in the adopting tick
    /// (in simulation the agent's work takes no simulated time). A first replan that fails
    /// stops the rover, and the sample then runs until a later retry adopts a plan.
    pub reaction: Latency,
    /// The part of each reaction sample after the map update: from the update that made the
    /// plan collide to the adoption of the new plan, s (the rest is the georeferencing wait
    /// for the pose bracket and the batching of packets into map updates).
    pub reaction_after_map: Latency,
    /// Stops of the collision monitor (something in its stop zone, or blind): rising edges.
    pub monitor_stops: u64,
    /// Commands the collision monitor capped at its slow speed.
    pub monitor_slows: u64,
    /// Time the collision monitor held the rover still, s.
    pub monitor_wait_s: f64,
    /// Stops of the monitor that outlasted its patience and asked for a way around.
    pub monitor_replans: u64,
    /// Wall time spent in the collision monitor (every packet's returns and every command), s.
    pub monitor_wall_s: f64,
    /// Clearing rays of firings without a return put into the map (see
    /// [`MapConfig::no_return_clear_m`]).
    pub no_return_rays: u64,
    /// Waypoints skipped by the mission policy (unreachable for `MissionPolicy::patience_s`).
    pub skipped: Vec<PolicyAction>,
    /// Waypoints moved to the nearest free pose by the mission policy.
    pub moved: Vec<PolicyAction>,
    /// Times the rover started waiting for a waypoint it cannot reach (occupied, no path):
    /// waits, not reactions — a reaction pending when the wait starts is dropped.
    pub waits: usize,
    /// Seconds spent waiting so (host time; a wait still under way counts up to the last
    /// control tick).
    pub waiting_s: f64,
    /// Paths the complete search found after the sampler found none.
    pub complete_paths: usize,
}

/// The agent.
pub struct Agent {
    cfg: AgentConfig,
    georef: WireGeoreferencer,
    chain: FilterChain,
    tree: OcTree,
    /// The conservative view (unknown floor = obstacle): what the rover may drive now.
    checker: CollisionChecker,
    /// The optimistic view (unknown = free, occupied = obstacle) with the vehicle box grown by
    /// the plan margin: what the planner plans in.
    planner: CollisionChecker,
    /// The optimistic view with the plain margin: plans from poses too close for `planner`,
    /// and the clearance that sets the speed.
    tight: CollisionChecker,
    /// The current plan was made (and is revalidated) in `tight`.
    plan_tight: bool,
    follower: PurePursuit,
    mission: Mission,
    wp: usize,
    plan: Option<Plan>,
    seg: usize,
    state: AgentState,
    pending: Vec<CloudPoint>,
    emitted: Vec<CloudPoint>,
    packets_since_update: usize,
    first_host: Option<HostTime>,
    start_cleared: bool,
    events: Vec<Event>,
    metrics: AgentMetrics,
    pose: Option<(HostTime, Pose3)>,
    speed: f64,
    last_cmd: DriveCommand,
    kept: Vec<CloudPoint>,
    ground: Vec<CloudPoint>,
    /// The last map update's points as inserted (map frame): obstacles (hits) and ground.
    last_obstacles: Vec<[f32; 3]>,
    last_ground: Vec<[f32; 3]>,
    plan_seq: u64,
    /// The ground height per column; the collision grids count layers from it.
    ground_map: GroundMap,
    /// Columns around the start whose unknown cells the conservative view takes as free.
    start_clear: HashSet<(i32, i32)>,
    last_retry: Option<HostTime>,
    /// Failed retries in a row while stopped (the retry interval doubles with each).
    failed_retries: u32,
    /// The escape manoeuvre under way: its command and where it started
    /// (see [`Agent::back_out`]).
    escape: Option<(DriveCommand, Pose2)>,
    /// The zero-margin conservative view the escape was chosen in.
    escape_view: Option<CollisionChecker>,
    /// This stop's escape is over (done, abandoned or impossible).
    backed_out: bool,
    /// Replans in a row that a safety check asked for without the rover driving on.
    safety_replans: u32,
    /// Since when the rover holds in front of space not seen yet.
    hold_since: Option<HostTime>,
    /// Why the rover held (or crept on after holding) in the last control tick.
    last_hold: Option<HoldReason>,
    /// Escapes left before the next plan is found ([`MAX_ESCAPES`] after each plan).
    escapes_left: u32,
    /// The last stop came from plans whose follower arc was refused (the rover cannot turn
    /// onto them forward where it stands): the stop's escape is a reversing turn.
    turn_around: bool,
    /// Reversing turns left for this waypoint ([`MAX_TURN_ESCAPES`] per waypoint).
    turns_left: u32,
    /// The oldest return (host time, s) of the map update that made the current plan
    /// collide, while no new plan has been adopted.
    reaction_from: Option<(f64, f64)>,
    /// Wall clock at the start of the current tick.
    tick_wall: Option<Instant>,
    /// Host time of the first LiDAR packet since the last map update.
    update_first_packet: Option<HostTime>,
    /// The collision monitor on the newest raw returns.
    monitor: CollisionMonitor,
    /// The monitor stopped the last command.
    monitor_stopped: bool,
    /// Host time of the last command the monitor checked.
    monitor_last: Option<HostTime>,
    /// Recent positions (host s, x, y) for the monitor's speed (see `monitoring.rs`).
    monitor_track: std::collections::VecDeque<(f64, [f64; 2])>,
    /// Finds the firings without a return in the raw packets (see `clearing.rs`).
    nr_decoder: lidarnav_velodyne::Decoder,
    no_return_dirs: Vec<lidarnav_velodyne::NoReturn>,
    /// End points (map frame) of the clearing rays since the last map update.
    no_return_ends: Vec<[f32; 3]>,
    /// The map's occupied voxels (Morton codes of depth-16 keys), kept from its changes.
    occupied_keys: std::collections::BTreeSet<u64>,
    /// The rover reached a cusp of its car-like plan and waits to stand still.
    cusp_wait: bool,
    /// Since when the current waypoint is unreachable (the stop's reason), and the last tick
    /// the wait was counted at.
    unreachable_since: Option<(HostTime, HostTime)>,
    /// The waypoint (index) whose policy was announced last.
    announced: Option<usize>,
    /// The waypoint (index) the policy moved already (it moves each at most once).
    moved_wp: Option<usize>,
}

impl Agent {
    pub fn new(cfg: AgentConfig, mission: Mission) -> Result<Agent, AgentError> {
        cfg.mission.validate()?;
        if cfg.update_every_packets == 0 {
            return Err(AgentError::Config(
                "update_every_packets must be at least 1".into(),
            ));
        }
        let georef = WireGeoreferencer::new(&cfg.settings)?;
        let mut filters = cfg.filters.clone();
        // the chain runs in a frame centred on the LiDAR with ENU axes
        if let Some(c) = filters.crop.as_mut() {
            c.origin = [0.0; 3];
        }
        if let Some(g) = filters.ground.as_mut() {
            g.local.origin = [0.0; 3];
            g.local.sensor_height = cfg.settings.mounts.lidar.xyz[2] as f32;
        }
        let chain = FilterChain::new(filters)?;
        let m = &cfg.map;
        let params = OccupancyParams::from_probabilities(
            m.prob_hit,
            m.prob_miss,
            m.clamp_min,
            m.clamp_max,
            0.5,
        );
        let mut tree = OcTree::with_params(m.resolution_m, params)?;
        tree.enable_change_detection(true);
        let res = m.resolution_m;
        let a = &cfg.area;
        let idx = |v: f64| (v / res).floor() as i32;
        let grid = OccupancyGrid::with_bounds(
            res,
            [idx(a.xmin) - 2, idx(a.ymin) - 2, idx(-2.0)],
            [idx(a.xmax) + 2, idx(a.ymax) + 2, idx(3.0)],
        )?;
        let v = &cfg.vehicle;
        // poses are the rear axle's (the bicycle model's reference point): the box centre lies
        // `box_center_m` ahead of it
        let offset = [v.box_center_m[0], v.box_center_m[1]];
        let vb = VehicleBox::new(v.box_size_m[0], v.box_size_m[1], v.box_size_m[2])?
            .with_offset(offset)
            .with_margin(cfg.safety.margin_m)
            .at_z(cfg.safety.ground_clearance_m + cfg.safety.margin_m + v.box_size_m[2] / 2.0);
        let unknown = if cfg.safety.unknown_is_occupied {
            UnknownSpace::Occupied
        } else {
            UnknownSpace::Free
        };
        // the ground map covers everything the chain can pass on from inside the area (the
        // crop's range around it), not only the area: an obstacle point with no ground
        // beneath it cannot be judged against the ground band, and outside the area those
        // were every misplaced far ring (phantom obstacles 15–30 m out)
        let reach = cfg
            .filters
            .crop
            .as_ref()
            .map_or(30.0, |c| f64::from(c.max_range))
            .min(m.max_range_m);
        let ground_map = GroundMap::new(
            res,
            [idx(a.xmin - reach) - 2, idx(a.ymin - reach) - 2],
            [idx(a.xmax + reach) + 2, idx(a.ymax + reach) + 2],
        );
        let vb_plan = VehicleBox::new(v.box_size_m[0], v.box_size_m[1], v.box_size_m[2])?
            .with_offset(offset)
            .with_margin(cfg.safety.margin_m + cfg.safety.plan_margin_m.max(0.0))
            .at_z(cfg.safety.ground_clearance_m + cfg.safety.margin_m + v.box_size_m[2] / 2.0);
        let planner = CollisionChecker::new(grid.clone(), vb_plan, UnknownSpace::Free)?;
        let tight = CollisionChecker::new(grid.clone(), vb, UnknownSpace::Free)?;
        let checker = CollisionChecker::new(grid, vb, unknown)?;
        let follower = PurePursuit::new(cfg.follower, cfg.vehicle);
        let monitor = CollisionMonitor::new(
            cfg.safety.monitor,
            &cfg.vehicle,
            cfg.safety.ground_clearance_m,
        );
        Ok(Agent {
            georef,
            chain,
            tree,
            checker,
            planner,
            tight,
            plan_tight: false,
            follower,
            mission,
            wp: 0,
            plan: None,
            seg: 0,
            state: AgentState::Initialising,
            pending: Vec::new(),
            emitted: Vec::new(),
            packets_since_update: 0,
            first_host: None,
            start_cleared: false,
            events: Vec::new(),
            metrics: AgentMetrics::default(),
            pose: None,
            speed: 0.0,
            cusp_wait: false,
            last_cmd: DriveCommand::STOP,
            kept: Vec::new(),
            ground: Vec::new(),
            last_obstacles: Vec::new(),
            last_ground: Vec::new(),
            plan_seq: 0,
            ground_map,
            start_clear: HashSet::new(),
            last_retry: None,
            failed_retries: 0,
            escape: None,
            escape_view: None,
            backed_out: false,
            escapes_left: MAX_ESCAPES,
            turn_around: false,
            turns_left: MAX_TURN_ESCAPES,
            safety_replans: 0,
            hold_since: None,
            last_hold: None,
            reaction_from: None,
            tick_wall: None,
            update_first_packet: None,
            monitor,
            monitor_stopped: false,
            monitor_last: None,
            monitor_track: std::collections::VecDeque::new(),
            nr_decoder: lidarnav_velodyne::Decoder::new(lidarnav_velodyne::DecoderConfig::default()),
            no_return_dirs: Vec::new(),
            no_return_ends: Vec::new(),
            occupied_keys: std::collections::BTreeSet::new(),
            unreachable_since: None,
            announced: None,
            moved_wp: None,
            cfg,
        })
    }

    pub fn state(&self) -> &AgentState {
        &self.state
    }
    pub fn config(&self) -> &AgentConfig {
        &self.cfg
    }
    pub fn mission(&self) -> &Mission {
        &self.mission
    }
    /// The ground height map under the collision grids.
    pub fn ground_map(&self) -> &GroundMap {
        &self.ground_map
    }
    pub fn tree(&self) -> &OcTree {
        &self.tree
    }
    pub fn checker(&self) -> &CollisionChecker {
        &self.checker
    }
    pub fn plan(&self) -> Option<&Plan> {
        self.plan.as_ref()
    }
    /// Increments every time a new plan is adopted.
    pub fn plan_seq(&self) -> u64 {
        self.plan_seq
    }
    pub fn events(&self) -> &[Event] {
        &self.events
    }
    pub fn metrics(&self) -> &AgentMetrics {
        &self.metrics
    }
    /// Whether a plan invalidation still waits for a new plan (see [`AgentMetrics::reaction`]).
    pub fn reaction_pending(&self) -> bool {
        self.reaction_from.is_some()
    }
    pub fn georef(&self) -> &WireGeoreferencer {
        &self.georef
    }
    pub fn current_waypoint(&self) -> usize {
        self.wp
    }
    /// The latest pose estimate (map frame) and its host time.
    pub fn pose(&self) -> Option<(HostTime, Pose3)> {
        self.pose
    }
    /// The last map update's points as they went into the map (map frame): the obstacle
    /// points (inserted as hits) and the ground points (misses, and the ground map).
    pub fn last_update_points(&self) -> (&[[f32; 3]], &[[f32; 3]]) {
        (&self.last_obstacles, &self.last_ground)
    }
    /// The georeferenced points of the map updates since the last call (map frame).
    pub fn take_points(&mut self) -> Vec<CloudPoint> {
        std::mem::take(&mut self.emitted)
    }

    /// Why the rover held still (or crept on after a hold) in the last control tick.
    pub fn last_hold(&self) -> Option<HoldReason> {
        self.last_hold
    }

    pub(super) fn event(&mut self, t: HostTime, kind: EventKind, detail: String) {
        self.push_event(t, kind, detail, None);
    }

    /// A [`EventKind::Stop`] or [`EventKind::Safety`] event with its reason.
    pub(super) fn reason_event(&mut self, t: HostTime, kind: EventKind, reason: StopReason) {
        self.push_event(t, kind, reason.to_string(), Some(reason));
    }

    fn push_event(
        &mut self,
        t: HostTime,
        kind: EventKind,
        detail: String,
        reason: Option<StopReason>,
    ) {
        tracing::info!(kind = kind.as_str(), %detail, t = t.as_secs_f64(), "agent");
        self.events.push(Event {
            t: t.as_secs_f64(),
            kind,
            detail,
            reason,
        });
    }

    /// One VLP-16 data packet.
    pub fn on_lidar_packet(&mut self, host: HostTime, payload: &[u8]) {
        self.first_host.get_or_insert(host);
        self.update_first_packet.get_or_insert(host);
        let n0 = self.pending.len();
        self.georef
            .push_lidar_packet(host, payload, &mut self.pending);
        self.shift_new(host, n0);
        self.collect_no_returns(host, payload);
        self.packets_since_update += 1;
    }

    /// One read of the IMU's serial line.
    pub fn on_imu_bytes(&mut self, host: HostTime, bytes: &[u8]) {
        self.first_host.get_or_insert(host);
        let n0 = self.pending.len();
        self.georef.push_imu_bytes(host, bytes, &mut self.pending);
        self.shift_new(host, n0);
    }

    /// One read of the RTK receiver's serial line.
    pub fn on_gnss_bytes(&mut self, host: HostTime, bytes: &[u8]) {
        self.first_host.get_or_insert(host);
        let n0 = self.pending.len();
        self.georef.push_gnss_bytes(host, bytes, &mut self.pending);
        self.shift_new(host, n0);
    }

    /// Moves the returns the georeferencing just emitted (`pending[from..]`, at host time
    /// `host`) into the map frame and hands them to the collision monitor.
    fn shift_new(&mut self, host: HostTime, from: usize) {
        let [ox, oy, oz] = self.cfg.frame_offset.map(|v| v as f32);
        for p in &mut self.pending[from..] {
            p.x += ox;
            p.y += oy;
            p.z += oz;
        }
        self.feed_monitor(host, from);
    }

    /// The body pose estimate at `host` in the map frame.
    fn estimate_pose(&self, host: HostTime) -> Option<Pose3> {
        let p = self
            .georef
            .core()
            .body_pose_at(host, self.cfg.safety.max_pose_age_s)?;
        let o = DVec3::from_array(self.cfg.frame_offset);
        Some(Pose3::new(p.rotation, p.translation + o))
    }

    /// Why there is no pose estimate at `now` (the sensor whose data is missing), if the
    /// georeferencing can say.
    pub(super) fn pose_gap(&self, now: HostTime) -> Option<lidarnav_georef::PoseGap> {
        self.georef
            .core()
            .body_pose_or_gap(now, self.cfg.safety.max_pose_age_s)
            .err()
    }

    /// One control tick at host time `now`: map update when due, plan upkeep, and the command.
    pub fn tick(&mut self, now: HostTime) -> DriveCommand {
        self.ingest(now);
        let cmd = self.control(now);
        let cmd = self.monitored(now, cmd);
        self.last_cmd = cmd;
        cmd
    }

    /// Mapping only, for building a map in advance from a recording: the pose estimate and
    /// the map update when due, no plan and no command. Call after each message.
    pub fn ingest(&mut self, now: HostTime) {
        self.tick_wall = Some(Instant::now());
        self.update_pose(now);
        if self.packets_since_update >= self.cfg.update_every_packets {
            self.packets_since_update = 0;
            self.update_map(now);
        }
    }

    /// Starts over on a new recording or a new drive — fresh georeferencing (clocks, pose)
    /// and a fresh mission state — keeping the map, the ground map and the collision grids.
    /// Points not yet in the map are put in first.
    pub fn restart(&mut self, mission: Mission) -> Result<(), AgentError> {
        if let Some((t, _)) = self.pose {
            self.update_map(t);
        }
        self.georef = WireGeoreferencer::new(&self.cfg.settings)?;
        self.mission = mission;
        self.wp = 0;
        self.plan = None;
        self.seg = 0;
        self.state = AgentState::Initialising;
        self.pending.clear();
        self.packets_since_update = 0;
        self.first_host = None;
        self.start_cleared = false;
        self.pose = None;
        self.speed = 0.0;
        self.last_cmd = DriveCommand::STOP;
        self.follower = PurePursuit::new(self.cfg.follower, self.cfg.vehicle);
        self.metrics = AgentMetrics::default();
        self.reaction_from = None;
        self.failed_retries = 0;
        self.escape = None;
        self.escape_view = None;
        self.backed_out = false;
        self.escapes_left = MAX_ESCAPES;
        self.turn_around = false;
        self.turns_left = MAX_TURN_ESCAPES;
        self.safety_replans = 0;
        self.hold_since = None;
        self.last_hold = None;
        self.monitor.reset();
        self.monitor_stopped = false;
        self.monitor_last = None;
        self.monitor_track.clear();
        self.no_return_ends.clear();
        self.unreachable_since = None;
        self.announced = None;
        self.moved_wp = None;
        Ok(())
    }

    /// Replaces the mission while the agent runs (an operator's new waypoints), keeping
    /// everything else: georeferencing, map, metrics. The rover plans to the new first
    /// waypoint at once (once ready, when it is still initialising); when that fails it is
    /// stopped with the reason and retries as after any failed plan.
    pub fn set_mission(&mut self, now: HostTime, mission: Mission) {
        self.mission = mission;
        self.wp = 0;
        self.plan = None;
        self.seg = 0;
        self.follower = PurePursuit::new(self.cfg.follower, self.cfg.vehicle);
        self.failed_retries = 0;
        self.last_retry = None;
        self.safety_replans = 0;
        self.hold_since = None;
        self.turn_around = false;
        self.turns_left = MAX_TURN_ESCAPES;
        self.end_wait();
        self.announced = None;
        self.moved_wp = None;
        if self.state == AgentState::Initialising {
            return;
        }
        self.replan(now, false, false);
        if self.plan.is_none() && !matches!(self.state, AgentState::Stopped(_)) {
            // no pose to plan from: stopped until there is one (the retries plan then)
            let gap = self.pose_gap(now);
            self.stop(now, StopReason::NoFreshPose { gap });
        }
    }

    fn update_pose(&mut self, now: HostTime) {
        if let Some(p) = self.estimate_pose(now) {
            if let Some((t0, p0)) = self.pose {
                let dt = now.secs_since(t0);
                if dt > 1e-3 {
                    let v = (p.translation - p0.translation).truncate().length() / dt;
                    self.speed = 0.7 * self.speed + 0.3 * v;
                }
            }
            self.pose = Some((now, p));
        }
    }

    pub(super) fn pose2(&self) -> Option<Pose2> {
        self.pose.map(|(_, p)| pose2_of(&p))
    }
}

/// The x-y-yaw part of a pose.
fn pose2_of(p: &Pose3) -> Pose2 {
    let (_, _, yaw) = p.rpy();
    Pose2::new(p.translation.x, p.translation.y, yaw)
}
