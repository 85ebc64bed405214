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
use crate::follow::{DriveCommand, FollowerConfig, PurePursuit};
use crate::metrics::Latency;
use crate::mission::Mission;
use crate::terrain::{GroundMap, GroundSource};
use lidarnav_collision::octomap::voxel_index;
use lidarnav_collision::{
    CollisionChecker, OccupancyGrid, UnknownSpace, Vehicle as VehicleBox, VoxelIndex,
};
use lidarnav_core::{CloudPoint, DVec3, HostTime, Mounts, Pose2, Pose3, VehicleParams};
use lidarnav_filters::{ChainConfig, FilterChain};
use lidarnav_georef::{Settings, WireGeoreferencer};
use lidarnav_octree::{OcTree, OcTreeKey, OccupancyParams, ScanKeys, TREE_MAX_VAL};
use lidarnav_planning::{plan_rrt, Bounds, Goal, Plan, PlanError, RrtConfig, Validity};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::time::Instant;

/// Errors that keep an agent from starting.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    #[error("georeferencing setup")]
    Georef(#[from] lidarnav_georef::GeorefError),
    #[error("filter chain setup")]
    Filters(#[from] lidarnav_filters::FilterError),
    #[error("map setup")]
    Map(#[from] lidarnav_octree::OctreeError),
    #[error("collision grid setup")]
    Grid(#[from] lidarnav_collision::GridError),
    #[error("vehicle box")]
    Vehicle(#[from] lidarnav_collision::VehicleError),
    #[error("invalid agent setting: {0}")]
    Config(String),
}

/// The occupancy map's parameters (OctoMap's, with the field test's values as defaults).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapConfig {
    pub resolution_m: f64,
    pub prob_hit: f64,
    pub prob_miss: f64,
    pub clamp_min: f64,
    pub clamp_max: f64,
    pub max_range_m: f64,
}

impl Default for MapConfig {
    fn default() -> Self {
        MapConfig {
            resolution_m: 0.2,
            prob_hit: 0.63,
            prob_miss: 0.4,
            clamp_min: 0.12,
            clamp_max: 0.97,
            max_range_m: 60.0,
        }
    }
}

/// Planner settings of the loop.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopPlannerConfig {
    /// Wall-clock budget of one (re)plan, s. The loop must react within one revolution, so
    /// this is shorter than the 0.5 s of an offline `lidarnav plan`.
    pub time_limit_s: f64,
    /// Wall-clock budget of a replan while the rover drives, s: a new obstacle in the way
    /// must be answered within a revolution (100 ms at 10 Hz), so the replan is shorter than
    /// the plan made while the rover stands (at start, at each waypoint).
    pub replan_time_limit_s: f64,
    /// A replan while driving that has found no path by `replan_time_limit_s` keeps
    /// searching up to this, s, and stops at its first path (a failed replan stops the rover
    /// and costs a full plan later, so a little more search is the faster answer).
    #[serde(default = "default_replan_search_limit_s")]
    pub replan_search_limit_s: f64,
    /// Iteration budget of one (re)plan (whichever of the two ends first).
    pub max_iterations: usize,
    /// Radius of the goal disk around a waypoint, m.
    pub goal_radius_m: f64,
    /// While stopped without a path, the agent replans at most this often, s; the interval
    /// doubles with every failed retry up to `retry_max_s` (a failing RRT* spends its whole
    /// budget, and a rover that stands waiting for a path must not burn the CPU the loop
    /// needs) and falls back to `retry_s` when a plan is found.
    pub retry_s: f64,
    /// The longest interval between retries while stopped, s.
    #[serde(default = "default_retry_max_s")]
    pub retry_max_s: f64,
    pub seed: u64,
}

impl Default for LoopPlannerConfig {
    fn default() -> Self {
        LoopPlannerConfig {
            time_limit_s: 0.25,
            replan_time_limit_s: 0.03,
            replan_search_limit_s: default_replan_search_limit_s(),
            max_iterations: 6000,
            goal_radius_m: 0.35,
            retry_s: 0.3,
            retry_max_s: default_retry_max_s(),
            seed: 1,
        }
    }
}

fn default_replan_search_limit_s() -> f64 {
    0.06
}

fn default_retry_max_s() -> f64 {
    2.0
}

/// Safety settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Added to every side of the vehicle box for every check, m.
    pub margin_m: f64,
    /// Further clearance the planner keeps from known obstacles, m: a voxel found later a
    /// little closer than the plan assumed then does not put the rover inside an obstacle.
    /// Where the rover already is closer (start inside the inflated box), the plan is made
    /// with `margin_m` alone.
    pub plan_margin_m: f64,
    /// Unknown space counts as occupied (the safe choice) — else as free (FCL's choice).
    pub unknown_is_occupied: bool,
    /// The LiDAR cannot see the ground right around the rover; the map cells within this
    /// radius of the start that are still unknown after the first revolution are taken as
    /// free (the operator places the rover in a clear spot), m.
    pub clear_start_radius_m: f64,
    /// Height of the bottom of the checked box above the ground, m (below it: ground noise).
    pub ground_clearance_m: f64,
    /// An obstacle point of the filter chain lower than this above the local ground of the
    /// ground map (its column's mean ground height, or its neighbours' within 0.4 m) is
    /// ground, m; 0 disables. On rough terrain the chain's per-bin ground planes cannot
    /// follow every crest, and its crest points would otherwise become occupied voxels in
    /// the ground layer that box the rover in. The band stays below the 7 cm of the square's
    /// low brick, so that brick's top is still an obstacle.
    pub ground_band_m: f64,
    /// … and lower than this above the lowest ground observation in its column and the
    /// eight around it (±0.3 m), m. The column mean alone is not enough: where the filter
    /// chain takes the top of a low box as ground, the mean rises onto the box and its top
    /// would be demoted too; the lowest ground beside the box stays at the box's foot, so
    /// anything at least this tall above it remains an obstacle (batch obstacles are
    /// ≥ 10 cm).
    pub ground_band_low_m: f64,
    /// A pose estimate older than this stops the rover, s.
    pub max_pose_age_s: f64,
    /// Seconds of the initialisation phase: every sensor must deliver before the rover moves.
    pub init_s: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            margin_m: 0.05,
            plan_margin_m: 0.12,
            unknown_is_occupied: true,
            clear_start_radius_m: 2.2,
            ground_clearance_m: 0.06,
            ground_band_m: 0.05,
            ground_band_low_m: 0.08,
            max_pose_age_s: 0.3,
            init_s: 1.5,
        }
    }
}

/// Everything the agent needs.
#[derive(Clone, Debug)]
pub struct AgentConfig {
    pub settings: Settings,
    pub vehicle: VehicleParams,
    pub map: MapConfig,
    pub filters: ChainConfig,
    pub follower: FollowerConfig,
    pub planner: LoopPlannerConfig,
    pub safety: SafetyConfig,
    /// Map update cadence, LiDAR data packets.
    pub update_every_packets: usize,
    /// The planning area (x-y, map frame).
    pub area: Bounds,
    /// Translation from the georeferencing frame to the map frame (e.g. the base station's
    /// position in a scenario's frame), m.
    pub frame_offset: [f64; 3],
}

impl AgentConfig {
    pub fn mounts(&self) -> &Mounts {
        &self.settings.mounts
    }
}

/// What the agent is doing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "state", content = "reason", rename_all = "snake_case")]
pub enum AgentState {
    /// Waiting for every sensor and a first map.
    Initialising,
    /// Following a collision-free plan.
    Driving,
    /// Stopped, with the reason.
    Stopped(String),
    /// Every waypoint reached.
    Done,
}

/// Something worth a line in the log and the metrics.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Event {
    /// Host time, s since the epoch.
    pub t: f64,
    pub kind: &'static str,
    pub detail: String,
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
    /// Escapes left before the next plan is found ([`MAX_ESCAPES`] after each plan).
    escapes_left: u32,
    /// The oldest return (host time, s) of the map update that made the current plan
    /// collide, while no new plan has been adopted.
    reaction_from: Option<(f64, f64)>,
    /// Wall clock at the start of the current tick.
    tick_wall: Option<Instant>,
    /// Host time of the first LiDAR packet since the last map update.
    update_first_packet: Option<HostTime>,
}

impl Agent {
    pub fn new(cfg: AgentConfig, mission: Mission) -> Result<Agent, AgentError> {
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
        let ground_map = GroundMap::new(
            res,
            [idx(a.xmin) - 2, idx(a.ymin) - 2],
            [idx(a.xmax) + 2, idx(a.ymax) + 2],
        );
        let vb_plan = VehicleBox::new(v.box_size_m[0], v.box_size_m[1], v.box_size_m[2])?
            .with_offset(offset)
            .with_margin(cfg.safety.margin_m + cfg.safety.plan_margin_m.max(0.0))
            .at_z(cfg.safety.ground_clearance_m + cfg.safety.margin_m + v.box_size_m[2] / 2.0);
        let planner = CollisionChecker::new(grid.clone(), vb_plan, UnknownSpace::Free)?;
        let tight = CollisionChecker::new(grid.clone(), vb, UnknownSpace::Free)?;
        let checker = CollisionChecker::new(grid, vb, unknown)?;
        let follower = PurePursuit::new(cfg.follower, cfg.vehicle);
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
            safety_replans: 0,
            hold_since: None,
            reaction_from: None,
            tick_wall: None,
            update_first_packet: None,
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

    fn event(&mut self, t: HostTime, kind: &'static str, detail: String) {
        tracing::info!(kind, %detail, t = t.as_secs_f64(), "agent");
        self.events.push(Event {
            t: t.as_secs_f64(),
            kind,
            detail,
        });
    }

    /// One VLP-16 data packet.
    pub fn on_lidar_packet(&mut self, host: HostTime, payload: &[u8]) {
        self.first_host.get_or_insert(host);
        self.update_first_packet.get_or_insert(host);
        let n0 = self.pending.len();
        self.georef
            .push_lidar_packet(host, payload, &mut self.pending);
        self.shift_new(n0);
        self.packets_since_update += 1;
    }

    /// One read of the IMU's serial line.
    pub fn on_imu_bytes(&mut self, host: HostTime, bytes: &[u8]) {
        self.first_host.get_or_insert(host);
        let n0 = self.pending.len();
        self.georef.push_imu_bytes(host, bytes, &mut self.pending);
        self.shift_new(n0);
    }

    /// One read of the RTK receiver's serial line.
    pub fn on_gnss_bytes(&mut self, host: HostTime, bytes: &[u8]) {
        self.first_host.get_or_insert(host);
        let n0 = self.pending.len();
        self.georef.push_gnss_bytes(host, bytes, &mut self.pending);
        self.shift_new(n0);
    }

    fn shift_new(&mut self, from: usize) {
        let [ox, oy, oz] = self.cfg.frame_offset.map(|v| v as f32);
        for p in &mut self.pending[from..] {
            p.x += ox;
            p.y += oy;
            p.z += oz;
        }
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

    /// One control tick at host time `now`: map update when due, plan upkeep, and the command.
    pub fn tick(&mut self, now: HostTime) -> DriveCommand {
        self.ingest(now);
        let cmd = self.control(now);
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
        self.safety_replans = 0;
        self.hold_since = None;
        Ok(())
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

    fn pose2(&self) -> Option<Pose2> {
        self.pose.map(|(_, p)| pose2_of(&p))
    }

    fn update_map(&mut self, now: HostTime) {
        if self.pending.is_empty() {
            return;
        }
        let Some((_, pose)) = self.pose else {
            return;
        };
        let t0 = Instant::now();
        let lidar = pose.transform_point(DVec3::from_array(self.cfg.settings.mounts.lidar.xyz));
        let o = [lidar.x as f32, lidar.y as f32, lidar.z as f32];
        let mut pts = std::mem::take(&mut self.pending);
        self.metrics.points_in += pts.len() as u64;
        // the oldest return of this update on the host clock (point times are GPS time)
        let oldest = match self.georef.core().gps_time_at(now) {
            Some(g) => {
                let gps = pts.iter().map(|p| p.time).fold(f64::INFINITY, f64::min);
                gps - (g - now.as_secs_f64())
            }
            None => self
                .update_first_packet
                .map_or(f64::NAN, HostTime::as_secs_f64),
        };
        self.update_first_packet = None;
        for p in &mut pts {
            p.x -= o[0];
            p.y -= o[1];
            p.z -= o[2];
        }
        self.kept.clear();
        self.ground.clear();
        if let Err(e) = self
            .chain
            .run_points(&pts, &mut self.kept, &mut self.ground)
        {
            tracing::warn!(error = %e, "filter chain failed on this update; points dropped");
            return;
        }
        let back = |p: &CloudPoint| [p.x + o[0], p.y + o[1], p.z + o[2]];
        let mut obstacles: Vec<[f32; 3]> = self.kept.iter().map(back).collect();
        let ground: Vec<[f32; 3]> = self.ground.iter().map(back).collect();
        self.metrics.points_obstacle += obstacles.len() as u64;
        self.metrics.points_ground += ground.len() as u64;
        for p in &mut pts {
            p.x += o[0];
            p.y += o[1];
            p.z += o[2];
        }
        self.emitted.extend_from_slice(&pts);

        // the ground under the columns first: the ground points, and the rover's own footprint
        // (which the LiDAR cannot see) while the pose is fresh
        let mut cols: Vec<(i32, i32)> = Vec::new();
        for p in &ground {
            if let Some(c) = self
                .ground_map
                .add(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
            {
                cols.push(c);
            }
        }
        if let Some((t, pose)) = self.pose {
            if now.secs_since(t) <= self.cfg.safety.max_pose_age_s {
                let p2 = pose2_of(&pose);
                let z = pose.translation.z;
                let foot = self.checker.segment_columns(p2, p2);
                let res = self.cfg.map.resolution_m;
                for (i, j) in foot {
                    let (x, y) = ((f64::from(i) + 0.5) * res, (f64::from(j) + 0.5) * res);
                    if let Some(c) = self.ground_map.add(x, y, z) {
                        cols.push(c);
                    }
                }
            }
        }
        // then the obstacle points that lie within the ground band of the local ground are
        // no obstacle after all (see `SafetyConfig::ground_band_m`): their rays clear the
        // space they cross, but they neither mark their end voxel (free or occupied) nor feed
        // the ground map, so the ground map cannot creep up an obstacle
        let n_obs = obstacles.len();
        let band = self.cfg.safety.ground_band_m;
        let band_low = self.cfg.safety.ground_band_low_m;
        let mut demoted: Vec<[f32; 3]> = Vec::new();
        if band > 0.0 {
            let gm = &self.ground_map;
            obstacles.retain(|p| {
                let (i, j) = gm.column(f64::from(p[0]), f64::from(p[1]));
                let z = f64::from(p[2]);
                let is_ground = matches!(
                    gm.height(i, j),
                    Some((h, GroundSource::Column | GroundSource::Neighbours)) if z - h < band
                ) && gm.lowest_around(i, j, 1).is_some_and(|l| z - l < band_low);
                if is_ground {
                    demoted.push(*p);
                }
                !is_ground
            });
        }
        self.metrics.points_demoted += (n_obs - obstacles.len()) as u64;
        for p in &demoted {
            if let Some(c) = self.ground_map.mark_floor(f64::from(p[0]), f64::from(p[1])) {
                cols.push(c);
            }
        }

        self.last_obstacles.clone_from(&obstacles);
        self.last_ground.clone_from(&ground);
        self.last_ground.extend_from_slice(&demoted);
        let max_range = self.cfg.map.max_range_m;
        let ko = self.tree.compute_update(&obstacles, o, max_range, false, 1);
        let kg = self.tree.compute_update(&ground, o, max_range, false, 1);
        let kd = self.tree.compute_update(&demoted, o, max_range, false, 1);
        let mut free = ko.free;
        free.extend_from_slice(&kg.free);
        free.extend_from_slice(&kg.occupied);
        // a demoted point withdraws its hit but does not clear its end voxel: where an
        // obstacle's low points are demoted, its higher points' hits still hold the voxel
        free.extend_from_slice(&kd.free);
        free.sort_unstable();
        free.dedup();
        let occ = ko.occupied;
        let mut j = 0;
        free.retain(|&f| {
            while j < occ.len() && occ[j] < f {
                j += 1;
            }
            !(j < occ.len() && occ[j] == f)
        });
        self.tree.apply_scan_keys(
            &ScanKeys {
                free,
                occupied: occ,
                rays_out_of_bounds: 0,
            },
            false,
        );
        cols.extend(self.tree.changed_keys().into_iter().map(|(k, _)| {
            let v = voxel_index(k);
            (v[0], v[1])
        }));
        self.tree.reset_change_detection();
        // every column that got map changes or ground observations is rebuilt
        if !self.start_cleared {
            self.clear_start_zone(&mut cols);
        }
        let voxels = self.rebuild_columns(&mut cols);
        self.metrics.map_updates += 1;
        self.metrics.map_update.push(t0.elapsed().as_secs_f64());
        self.revalidate(now, &voxels, oldest);
    }

    /// The occupancy of the map voxel `v` (`None` = unknown).
    fn tree_state(&self, v: VoxelIndex) -> Option<bool> {
        let mut k = [0u16; 3];
        for (d, &c) in v.iter().enumerate() {
            let u = c + TREE_MAX_VAL;
            if !(0..=i32::from(u16::MAX)).contains(&u) {
                return None;
            }
            k[d] = u as u16;
        }
        self.tree.is_occupied_key(OcTreeKey(k))
    }

    /// Rebuilds the collision grids' columns `cols` from the map, in layers counted from each
    /// column's ground layer; returns the grid voxels whose state changed.
    ///
    /// Per column: the planner's (optimistic) view takes the map's states as they are; the
    /// conservative view also takes unknown cells as free where the column's ground layer has
    /// been seen free (the LiDAR sees free space above the ground only along rays that hit
    /// something, so without this the open sky over every unseen patch would block the rover;
    /// an obstacle in those layers is seen by the near-horizontal lasers and then wins), and in
    /// the start zone (see [`SafetyConfig::clear_start_radius_m`]). The map itself is not changed.
    fn rebuild_columns(&mut self, cols: &mut Vec<(i32, i32)>) -> Vec<VoxelIndex> {
        cols.sort_unstable();
        cols.dedup();
        let (k0, k1) = self.checker.layers();
        let fallback = self.pose.map_or(0.0, |(_, p)| p.translation.z);
        let mut ch_checker = Vec::new();
        let mut ch_planner = Vec::new();
        let mut changed = Vec::new();
        for &(i, j) in cols.iter() {
            if !self.checker.grid().contains([i, j, k0]) {
                continue;
            }
            let (kg, _) = self.ground_map.layer(i, j, fallback);
            // the floor is known when its voxel was seen free, or when a return at ground
            // level came from it (a demoted point does not clear its voxel)
            let floor_state = self.tree_state([i, j, kg]);
            let floor_free = floor_state == Some(false)
                || (floor_state.is_none() && self.ground_map.floor_seen(i, j));
            let start = self.start_clear.contains(&(i, j));
            for k in k0..=k1 {
                let v = [i, j, k];
                let st = self.tree_state([i, j, k + kg]);
                if self.planner.grid().get(v) != st {
                    ch_planner.push((v, st));
                    changed.push(v);
                }
                let sc = if st.is_none() && (floor_free || start) {
                    Some(false)
                } else {
                    st
                };
                if self.checker.grid().get(v) != sc {
                    ch_checker.push((v, sc));
                    changed.push(v);
                }
            }
        }
        if self.checker.apply_changes(&ch_checker).is_err() {
            self.metrics.grid_changes_outside += 1;
        }
        let _ = self.planner.apply_changes(&ch_planner);
        let _ = self.tight.apply_changes(&ch_planner);
        changed.sort_unstable();
        changed.dedup();
        changed
    }

    /// Marks the columns around the rover's first pose as the start zone and queues them for
    /// a rebuild (see [`SafetyConfig::clear_start_radius_m`]).
    fn clear_start_zone(&mut self, cols: &mut Vec<(i32, i32)>) {
        let Some(p) = self.pose2() else { return };
        let r = self.cfg.safety.clear_start_radius_m;
        let res = self.cfg.map.resolution_m;
        let n = (r / res).ceil() as i32;
        let (ci, cj) = ((p.x / res).floor() as i32, (p.y / res).floor() as i32);
        for di in -n..=n {
            for dj in -n..=n {
                let (x, y) = (
                    f64::from(ci + di) * res + res / 2.0,
                    f64::from(cj + dj) * res + res / 2.0,
                );
                if (x - p.x).hypot(y - p.y) <= r {
                    self.start_clear.insert((ci + di, cj + dj));
                    cols.push((ci + di, cj + dj));
                }
            }
        }
        self.start_cleared = true;
    }

    /// Revalidates the plan against the changed grid voxels; `oldest` is the host time (s) of
    /// the oldest return in the map update that changed them (the reaction's start).
    fn revalidate(&mut self, now: HostTime, changed: &[VoxelIndex], oldest: f64) {
        let Some(plan) = &self.plan else { return };
        let t0 = Instant::now();
        let view = if self.plan_tight {
            &self.tight
        } else {
            &self.planner
        };
        let v = plan.revalidate(view, changed);
        self.metrics.revalidation.push(t0.elapsed().as_secs_f64());
        if let Validity::Invalid { first_bad_segment } = v {
            if first_bad_segment + 1 >= self.seg {
                self.event(
                    now,
                    "plan_invalid",
                    format!("segment {first_bad_segment} now collides"),
                );
                if self.reaction_from.is_none() && oldest.is_finite() {
                    let t = now.as_secs_f64();
                    self.reaction_from = Some((oldest.min(t), t));
                }
                self.replan(now, true, true);
            }
        }
    }

    /// The planning area, grown to hold the rover with a metre around it (a rover pushed out
    /// of the area must still be able to plan its way back).
    fn planning_bounds(&self) -> Bounds {
        let mut b = self.cfg.area;
        if let Some(p) = self.pose2() {
            b.xmin = b.xmin.min(p.x - 1.0);
            b.xmax = b.xmax.max(p.x + 1.0);
            b.ymin = b.ymin.min(p.y - 1.0);
            b.ymax = b.ymax.max(p.y + 1.0);
        }
        b
    }

    fn rrt_config(&self, quick: bool) -> RrtConfig {
        let p = &self.cfg.planner;
        RrtConfig {
            time_limit: Some(if quick {
                p.replan_time_limit_s.min(p.time_limit_s)
            } else {
                p.time_limit_s
            }),
            time_limit_unsolved: quick.then(|| {
                p.replan_search_limit_s
                    .max(p.replan_time_limit_s.min(p.time_limit_s))
            }),
            max_iterations: Some(self.cfg.planner.max_iterations),
            seed: self
                .cfg
                .planner
                .seed
                .wrapping_add(self.metrics.replans as u64),
            bounds: Some(self.planning_bounds()),
            ..RrtConfig::default()
        }
    }

    /// Plans from the current pose to the current waypoint; on failure stops with the reason.
    /// `quick`: the short budget of a replan while driving (a failure stops the rover, and
    /// the retries while stopped take the full budget).
    fn replan(&mut self, now: HostTime, is_replan: bool, quick: bool) {
        let Some(start) = self.pose2() else { return };
        let Some(&[gx, gy]) = self.mission.waypoints.get(self.wp) else {
            return;
        };
        let goal = Goal {
            x: gx,
            y: gy,
            radius: self.cfg.planner.goal_radius_m,
        };
        let cfg = self.rrt_config(quick);
        let t0 = Instant::now();
        let mut tight = false;
        let mut res = plan_rrt(&self.planner, start, goal, &cfg);
        if matches!(
            res,
            Err(PlanError::StartInCollision(_) | PlanError::GoalInCollision(_))
        ) {
            // the rover, or every pose at the waypoint, is too close to an obstacle for the
            // plan margin: plan with the plain margin (both checks cost next to nothing)
            tight = true;
            res = plan_rrt(&self.tight, start, goal, &cfg);
        }
        self.metrics.planning.push(t0.elapsed().as_secs_f64());
        if is_replan {
            self.metrics.replans += 1;
        }
        match res {
            Ok(out) => {
                let plan = Plan::new(if tight { &self.tight } else { &self.planner }, out.path);
                self.plan_tight = tight;
                self.event(
                    now,
                    if is_replan { "replanned" } else { "planned" },
                    format!(
                        "to waypoint {} ({gx:.2}, {gy:.2}): {:.2} m in {} poses",
                        self.wp + 1,
                        out.length_xy,
                        plan.poses().len()
                    ),
                );
                self.plan = Some(plan);
                self.plan_seq += 1;
                self.escape = None;
                self.escape_view = None;
                self.backed_out = false;
                self.escapes_left = MAX_ESCAPES;
                let mut slow = None;
                if let Some((t_ret, t_map)) = self.reaction_from.take() {
                    let wall = self.tick_wall.map_or(0.0, |w| w.elapsed().as_secs_f64());
                    let t = now.as_secs_f64();
                    self.metrics.reaction.push(t - t_ret + wall);
                    if t - t_ret + wall > REACTION_TARGET_S {
                        // say what made it slow: the events since the map update
                        let steps: Vec<String> = self
                            .events
                            .iter()
                            .filter(|e| e.t >= t_map - 1e-6)
                            .map(|e| match e.kind {
                                "stop" | "safety" => {
                                    format!("{} ({})", e.kind, reason_kind(&e.detail))
                                }
                                k => k.to_string(),
                            })
                            .collect();
                        slow = Some(format!(
                            "{:.0} ms from the first return, {:.0} ms after the map update: {}",
                            (t - t_ret + wall) * 1e3,
                            (t - t_map + wall) * 1e3,
                            steps.join(" → ")
                        ));
                    }
                    self.metrics.reaction_after_map.push(t - t_map + wall);
                }
                if let Some(detail) = slow {
                    self.event(now, "slow_reaction", detail);
                }
                self.seg = 0;
                if self.state != AgentState::Driving {
                    self.state = AgentState::Driving;
                }
            }
            Err(e) => {
                self.metrics.plans_failed += 1;
                self.plan = None;
                if quick {
                    // a replan while driving failed on its short budget: the first retry
                    // with the full budget comes right after the next map update
                    self.last_retry = None;
                    self.failed_retries = 0;
                }
                self.stop(
                    now,
                    format!("no collision-free path to waypoint {}: {e}", self.wp + 1),
                );
            }
        }
    }

    fn stop(&mut self, now: HostTime, reason: String) {
        let same_kind = match &self.state {
            AgentState::Stopped(r) => reason_kind(r) == reason_kind(&reason),
            _ => false,
        };
        if !matches!(self.state, AgentState::Stopped(_)) {
            self.metrics.stops += 1;
        }
        // one event per cause: a retry that fails for the same reason with other numbers
        // (pose, iterations) only updates the state
        if !same_kind {
            self.event(now, "stop", reason.clone());
        }
        self.state = AgentState::Stopped(reason);
    }

    fn control(&mut self, now: HostTime) -> DriveCommand {
        let Some((pose_t, _)) = self.pose else {
            return DriveCommand::STOP;
        };
        if now.secs_since(pose_t) > self.cfg.safety.max_pose_age_s {
            self.stop(
                now,
                "no fresh pose estimate (IMU or fixed RTK missing)".into(),
            );
            return DriveCommand::STOP;
        }
        let Some(pose) = self.pose2() else {
            return DriveCommand::STOP;
        };
        match self.state.clone() {
            AgentState::Done => return DriveCommand::STOP,
            AgentState::Initialising => {
                let started = self.first_host.map(|t| now.secs_since(t)).unwrap_or(0.0);
                if started < self.cfg.safety.init_s || self.metrics.map_updates < 4 {
                    return DriveCommand::STOP;
                }
                self.event(
                    now,
                    "ready",
                    "every sensor delivers; first map built".into(),
                );
                self.replan(now, false, false);
                if self.state != AgentState::Driving {
                    return DriveCommand::STOP;
                }
            }
            AgentState::Stopped(_) => {
                // try again after a map update, at most every `retry_s` (a failing RRT*
                // spends its whole budget, and the map changes little in a quarter turn)
                let p = &self.cfg.planner;
                let interval = (p.retry_s * f64::from(1u32 << self.failed_retries.min(8)))
                    .min(p.retry_max_s.max(p.retry_s));
                let due = self
                    .last_retry
                    .is_none_or(|t| now.secs_since(t) >= interval);
                if self.metrics.map_updates > 0 && self.packets_since_update == 0 && due {
                    self.last_retry = Some(now);
                    self.replan(now, true, false);
                    if self.state != AgentState::Driving {
                        self.failed_retries = self.failed_retries.saturating_add(1);
                        // still stuck after an escape: another one may be possible now
                        if self.escape.is_none() && self.escapes_left > 0 {
                            self.backed_out = false;
                        }
                    }
                }
                if self.state != AgentState::Driving {
                    return self.back_out(now, pose);
                }
            }
            AgentState::Driving => {}
        }
        let Some(plan) = &self.plan else {
            return DriveCommand::STOP;
        };
        // safety: the stretch ahead must still be free
        let poses = plan.poses();
        let path: Vec<[f64; 2]> = poses.iter().map(|p| [p.x, p.y]).collect();
        // speed follows the distance to known obstacles; unknown space is handled by the
        // horizon rule below (the next 1.2 m must be free in the conservative view, more than
        // the braking distance at the top speed)
        let clearance = self.tight.clearance(pose, 3.0);
        let out = self
            .follower
            .step(pose, &path, self.seg, self.speed, clearance);
        self.seg = out.segment;
        if out.reached {
            self.metrics.waypoints_reached += 1;
            self.event(now, "waypoint", format!("reached waypoint {}", self.wp + 1));
            self.wp += 1;
            self.plan = None;
            if self.wp >= self.mission.waypoints.len() {
                self.state = AgentState::Done;
                self.event(now, "done", "every waypoint reached".into());
                return DriveCommand::STOP;
            }
            self.replan(now, false, false);
            return DriveCommand::STOP;
        }
        // the rover itself within the plain margin of something occupied (the follower cut a
        // corner, or the obstacle was seen late): stop here — the checks below look at motions
        // from a free pose only — and let the stopped state's escape and replanning take over
        if self.tight.collides(pose) {
            self.metrics.margin_stops += 1;
            self.event(
                now,
                "safety",
                "within the safety margin of an obstacle; stopping".into(),
            );
            self.plan = None;
            self.replan(now, true, false);
            return DriveCommand::STOP;
        }
        // the stretch just ahead must be free in the conservative view (seen floor, nothing
        // occupied): beyond it the plan may run through space not seen yet
        let mut out = out;
        // the follower's command at creep speed, for the creep rules below
        let creep = DriveCommand {
            steer_rad: out.command.steer_rad,
            speed_mps: out.command.speed_mps.min(self.cfg.follower.creep_speed_mps),
        };
        let mut held = false;
        match self.horizon_blocked(pose, poses) {
            None => {}
            Some(true) => {
                self.event(
                    now,
                    "safety",
                    "the path just ahead is blocked; replanning".into(),
                );
                self.safety_replan(now);
                return DriveCommand::STOP;
            }
            Some(false) => {
                // the plan runs over space not seen yet (free in the plain-margin view):
                // hold, and after HOLD_CREEP_AFTER_S creep on (space in an obstacle's
                // shadow may never be seen from here); the checks below still apply
                self.metrics.holds += 1;
                held = true;
                let since = *self.hold_since.get_or_insert(now);
                if now.secs_since(since) < HOLD_CREEP_AFTER_S {
                    return DriveCommand::STOP;
                }
                out.command = creep;
                self.metrics.creeps_into_unknown += 1;
            }
        }
        // predicted pose half a second ahead must not collide; the follower's arc can swing
        // the box's front wider than the plan (whose segments turn the box along them), so
        // at cruise speed that half second may reach an obstacle the plan passes: try the
        // same arc at creep speed (a quarter of the reach) before refusing the plan
        let wb = self.cfg.vehicle.wheelbase_m;
        let mut ahead = predict(pose, out.command, wb, 0.5);
        let mut blocked = self.checker.motion_collides(pose, ahead) && !self.checker.collides(pose);
        let creep_ahead = predict(pose, creep, wb, 0.5);
        if blocked
            && creep.speed_mps < out.command.speed_mps
            && !self.checker.motion_collides(pose, creep_ahead)
        {
            self.metrics.creeps += 1;
            out.command = creep;
            ahead = creep_ahead;
            blocked = false;
        }
        if blocked {
            // into something known: replan; into space not seen yet: hold until it is seen
            // (replanning would find the same plan, which is free in the planner's view)
            if self.tight.motion_collides(pose, ahead) {
                self.event(
                    now,
                    "safety",
                    "predicted motion collides; replanning".into(),
                );
                self.safety_replan(now);
            } else {
                self.metrics.holds += 1;
                // space beside an obstacle that the LiDAR never sees (its shadow) would hold
                // the rover for ever: after HOLD_CREEP_AFTER_S it creeps on where the
                // plain-margin view (occupied only) is free, stopping at the first voxel
                // seen occupied within the margin (the check above)
                let since = *self.hold_since.get_or_insert(now);
                if now.secs_since(since) >= HOLD_CREEP_AFTER_S
                    && !self.tight.motion_collides(pose, creep_ahead)
                {
                    self.metrics.creeps_into_unknown += 1;
                    return creep;
                }
            }
            return DriveCommand::STOP;
        }
        if !held {
            // a tick without a hold: the next hold waits again
            self.hold_since = None;
        }
        // driving on: the retries of the last stop are over
        self.safety_replans = 0;
        self.failed_retries = 0;
        out.command
    }

    /// A quick replan because a safety check refused the plan ahead. The planner's view
    /// (unknown is free, 12 cm more margin) can keep producing plans that the conservative
    /// view refuses just ahead; after [`MAX_SAFETY_REPLANS`] such replans without driving on,
    /// the rover stops and the stopped state's backed-off retries take over (each refused
    /// replan used to cost a planning budget per control tick).
    fn safety_replan(&mut self, now: HostTime) {
        self.safety_replans += 1;
        if self.safety_replans > MAX_SAFETY_REPLANS {
            self.safety_replans = 0;
            self.plan = None;
            self.failed_retries = self.failed_retries.saturating_add(1);
            self.last_retry = Some(now);
            self.stop(
                now,
                "every new plan is blocked just ahead in the conservative view".into(),
            );
            return;
        }
        self.replan(now, true, true);
    }
}

impl Agent {
    /// The escape manoeuvre of a stuck rover. While stopped because even the plain-margin
    /// planner finds the rover's own pose inside an obstacle's margin (it drove too close,
    /// or was pushed), the rover moves [`ESCAPE_M`] along one arc at [`ESCAPE_SPEED_MPS`]:
    /// straight back, back at full lock either way, or forward at full lock either way —
    /// the first whose swept box is free in the conservative view *without* the margin
    /// (unknown space counts as occupied; the LiDAR sees all round) and whose end pose is
    /// free in both views *with* it, so that planning can start from there. One escape per
    /// stop; it is checked again on every tick and abandoned when it no longer holds.
    /// Otherwise the rover stands still.
    fn back_out(&mut self, now: HostTime, pose: Pose2) -> DriveCommand {
        let inside =
            matches!(&self.state, AgentState::Stopped(r) if r.contains("inside an obstacle"));
        if !inside || self.backed_out || (self.escape.is_none() && self.escapes_left == 0) {
            return DriveCommand::STOP;
        }
        let (cmd, from) = match self.escape {
            Some(e) => e,
            None => {
                let Some(cmd) = self.choose_escape(pose) else {
                    // nothing free around: wait for the map (or an operator); the retries go on
                    self.backed_out = true;
                    self.escape_view = None;
                    return DriveCommand::STOP;
                };
                self.event(
                    now,
                    "back_out",
                    format!(
                        "too close to an obstacle to plan: moving {ESCAPE_M} m at speed {:.1} m/s, steering {:.0}°",
                        cmd.speed_mps,
                        cmd.steer_rad.to_degrees()
                    ),
                );
                self.metrics.back_outs += 1;
                self.escapes_left -= 1;
                self.escape = Some((cmd, pose));
                (cmd, pose)
            }
        };
        let done = from.distance(&pose);
        let chord = self.escape_chord(cmd);
        if done >= 0.95 * chord || !self.escape_holds(pose, cmd, (chord - done).max(0.0)) {
            // out (or no longer safe): stop and plan again right away
            self.escape = None;
            self.escape_view = None;
            self.backed_out = true;
            self.last_retry = None;
            self.failed_retries = 0;
            return DriveCommand::STOP;
        }
        cmd
    }

    /// Chord length of the escape arc of `cmd`.
    fn escape_chord(&self, cmd: DriveCommand) -> f64 {
        let k = cmd.steer_rad.tan() / self.cfg.vehicle.wheelbase_m;
        if k.abs() < 1e-9 {
            ESCAPE_M
        } else {
            2.0 * (0.5 * k * ESCAPE_M).sin().abs() / k.abs()
        }
    }

    fn choose_escape(&mut self, pose: Pose2) -> Option<DriveCommand> {
        let v = self.checker.vehicle().with_margin(0.0);
        let view =
            CollisionChecker::new(self.checker.grid().clone(), v, self.checker.unknown()).ok()?;
        self.escape_view = Some(view);
        let lock = self.cfg.vehicle.max_steer_deg.to_radians();
        let sp = ESCAPE_SPEED_MPS;
        for (speed_mps, steer_rad) in [
            (-sp, 0.0),
            (-sp, lock),
            (-sp, -lock),
            (sp, lock),
            (sp, -lock),
        ] {
            let cmd = DriveCommand {
                steer_rad,
                speed_mps,
            };
            if self.escape_holds(pose, cmd, ESCAPE_M) {
                return Some(cmd);
            }
        }
        None
    }

    /// Whether `len` metres of the escape arc of `cmd` from `pose` are free without the
    /// margin (conservative view as of the escape's start) and end where both views are free
    /// with it (live).
    fn escape_holds(&self, pose: Pose2, cmd: DriveCommand, len: f64) -> bool {
        let Some(view) = &self.escape_view else {
            return false;
        };
        let k = cmd.steer_rad.tan() / self.cfg.vehicle.wheelbase_m;
        let s = len * cmd.speed_mps.signum();
        let at = |t: f64| arc(pose, k, s * t);
        let end = at(1.0);
        !view.sweep_collides(at, len, (k * len).abs())
            && !self.tight.collides(end)
            && !self.checker.collides(end)
    }

    /// Checks the plan's next stretch from `pose` (1.2 m, or the braking distance at cruise
    /// speed plus 0.4 m when that is longer) in the conservative view:
    /// `None` when free, `Some(true)` when it is blocked by something occupied (replan),
    /// `Some(false)` when it only runs over floor not seen yet (wait).
    fn horizon_blocked(&self, pose: Pose2, poses: &[Pose2]) -> Option<bool> {
        // at least 1.2 m, and always 0.4 m more than the braking distance at cruise speed
        let v = self
            .cfg
            .follower
            .cruise_speed_mps
            .min(self.cfg.vehicle.max_speed_mps);
        let brake = v * v / (2.0 * self.cfg.vehicle.max_accel_mps2.max(0.1));
        // along the plan itself, from the rover's projection onto its current segment: the
        // chord from the rover to a later plan pose is not where the plan goes (after a turn
        // it cuts the corner the plan keeps clear of, and refusing every new plan for it
        // stalled `batch:12`); the rover's real motion is the predicted-motion check's job
        let mut from = match (poses.get(self.seg), poses.get(self.seg + 1)) {
            (Some(a), Some(b)) => {
                let (dx, dy) = (b.x - a.x, b.y - a.y);
                let l2 = dx * dx + dy * dy;
                let t = if l2 > 0.0 {
                    (((pose.x - a.x) * dx + (pose.y - a.y) * dy) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                lidarnav_collision::Segment::new(*a, *b).at(t)
            }
            _ => pose,
        };
        let mut left = (brake + 0.4).max(1.2);
        for p in poses.iter().skip(self.seg + 1) {
            let d = from.distance(p);
            let to = if d > left && d > 0.0 {
                // the part of the segment within the horizon, yaw interpolated as along the
                // segment (the end's yaw at the cut would turn the box faster than the plan)
                lidarnav_collision::Segment::new(from, *p).at(left / d)
            } else {
                *p
            };
            if self.checker.motion_collides(from, to) {
                let bad = self.tight.motion_collides(from, to);
                if bad {
                    tracing::debug!(
                        seg = self.seg,
                        ?from,
                        ?to,
                        ?pose,
                        planner_collides = self.planner.motion_collides(from, to),
                        plan_tight = self.plan_tight,
                        "horizon blocked in the plain-margin view"
                    );
                }
                return Some(bad);
            }
            left -= d;
            if left <= 0.0 {
                break;
            }
            from = *p;
        }
        None
    }
}

/// The reaction target, s: a plan that avoids a newly mapped obstacle within one revolution
/// of the LiDAR at 10 Hz. Longer reactions are logged as `slow_reaction` events.
pub const REACTION_TARGET_S: f64 = 0.1;
/// Length of the escape manoeuvre when the rover is too close to an obstacle to plan, m.
pub const ESCAPE_M: f64 = 0.35;
/// Speed of the escape manoeuvre, m/s.
pub const ESCAPE_SPEED_MPS: f64 = 0.3;
/// Escapes in a row without a plan found in between.
pub const MAX_ESCAPES: u32 = 4;
/// Safety-check replans in a row without driving on before the rover stops.
pub const MAX_SAFETY_REPLANS: u32 = 3;
/// How long the rover holds in front of space not seen yet before it creeps on, s.
pub const HOLD_CREEP_AFTER_S: f64 = 2.0;

/// The pose after driving the signed arc length `s` (negative: reversing) at curvature `k`
/// from `p` (exact bicycle-model arc of the rear axle).
pub fn arc(p: Pose2, k: f64, s: f64) -> Pose2 {
    let yaw = p.yaw + k * s;
    if k.abs() < 1e-9 {
        return Pose2::new(p.x + s * p.yaw.cos(), p.y + s * p.yaw.sin(), p.yaw);
    }
    Pose2::new(
        p.x + (yaw.sin() - p.yaw.sin()) / k,
        p.y - (yaw.cos() - p.yaw.cos()) / k,
        yaw,
    )
}

/// A reason with its numbers replaced by `#`, so that equal causes compare equal.
pub fn reason_kind(r: &str) -> String {
    let mut out = String::with_capacity(r.len());
    let mut in_num = false;
    let mut chars = r.chars().peekable();
    while let Some(ch) = chars.next() {
        let sign = ch == '-' && chars.peek().is_some_and(|c| c.is_ascii_digit());
        if ch.is_ascii_digit() || sign || (in_num && ch == '.') {
            if !in_num {
                out.push('#');
            }
            in_num = true;
        } else {
            in_num = false;
            out.push(ch);
        }
    }
    out
}

/// The x-y-yaw part of a pose.
fn pose2_of(p: &Pose3) -> Pose2 {
    let (_, _, yaw) = p.rpy();
    Pose2::new(p.translation.x, p.translation.y, yaw)
}

/// Where the bicycle model is after `dt` at a constant command.
pub fn predict(p: Pose2, cmd: DriveCommand, wheelbase: f64, dt: f64) -> Pose2 {
    let w = cmd.speed_mps * cmd.steer_rad.tan() / wheelbase;
    let n = 10;
    let h = dt / n as f64;
    let mut q = p;
    for _ in 0..n {
        q = Pose2::new(
            q.x + cmd.speed_mps * q.yaw.cos() * h,
            q.y + cmd.speed_mps * q.yaw.sin() * h,
            q.yaw + w * h,
        );
    }
    q
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An agent on flat seen ground with a wall across x ∈ [1.0, 1.2] (|y| ≤ 1), free space
    /// everywhere else below 1 m, and the rover's rear axle at (`x`, 0) facing the wall.
    fn agent_before_a_wall(x: f64) -> (Agent, HostTime) {
        agent_in(x, [3.0, 0.0], |px, py| {
            (1.0..1.2).contains(&px) && py.abs() <= 1.0
        })
    }

    /// An agent at `(x, 0)` facing +x, bound for `wp`, in a 8 × 6 m map of seen floor whose
    /// columns where `wall(x, y)` holds are occupied up to 0.5 m.
    fn agent_in(x: f64, wp: [f64; 2], wall: impl Fn(f64, f64) -> bool) -> (Agent, HostTime) {
        let sc = lidarnav_sim::Scenario::from_toml(
            r#"
name = "wall"
description = "t"
[area]
min = [-4.0, -3.0]
max = [4.0, 3.0]
[mission]
start = [0.0, 0.0, 0.0]
waypoints = [[3.0, 0.0]]
speed_mps = 1.0
"#,
            "t",
        )
        .unwrap();
        let cfg = crate::experiment::agent_config_for(&sc);
        let mut a = Agent::new(cfg, Mission::new(vec![wp], 0.3).unwrap()).unwrap();
        let res = a.cfg.map.resolution_m;
        let mut cols = Vec::new();
        let n = |v: f64| (v / res).round() as i32;
        for i in n(-4.0)..n(4.0) {
            for j in n(-3.0)..n(3.0) {
                let (px, py) = ((f64::from(i) + 0.5) * res, (f64::from(j) + 0.5) * res);
                cols.extend(a.ground_map.add(px, py, 0.0));
                for k in 0..5 {
                    let pz = (f64::from(k) + 0.5) * res;
                    let wall = wall(px, py);
                    let key = a.tree.key_map().dpoint_to_key([px, py, pz]).unwrap();
                    for _ in 0..4 {
                        a.tree.update_node_hit(key, wall, false);
                    }
                }
            }
        }
        let now = HostTime::from_secs_f64(100.0);
        a.pose = Some((
            now,
            Pose3::new(lidarnav_core::DQuat::IDENTITY, DVec3::new(x, 0.0, 0.0)),
        ));
        a.tree.reset_change_detection();
        a.start_cleared = true;
        a.rebuild_columns(&mut cols);
        (a, now)
    }

    #[test]
    fn backs_out_when_too_close_to_plan_and_never_into_anything() {
        // the box's front (0.36 m ahead of the axle) plus the 5 cm margin reaches into the wall
        let (mut a, now) = agent_before_a_wall(0.62);
        a.replan(now, false, false);
        assert!(
            matches!(&a.state, AgentState::Stopped(r) if r.contains("inside an obstacle")),
            "{:?}",
            a.state
        );
        let pose = a.pose2().unwrap();
        let cmd = a.back_out(now, pose);
        assert!(cmd.speed_mps < 0.0 && cmd.steer_rad == 0.0, "{cmd:?}");
        assert_eq!(a.metrics.back_outs, 1);
        // ESCAPE_M later it stops and plans again at once
        let back = Pose2::new(pose.x - ESCAPE_M, 0.0, 0.0);
        assert_eq!(a.back_out(now, back), DriveCommand::STOP);
        assert!(a.last_retry.is_none());
        // from there a plan exists
        a.pose = Some((
            now,
            Pose3::new(lidarnav_core::DQuat::IDENTITY, DVec3::new(back.x, 0.0, 0.0)),
        ));
        a.replan(now, true, false);
        assert_eq!(a.state, AgentState::Driving, "{:?}", a.events);

        // with a wall right behind as well, it does not move (no arc either way is free)
        let (mut a, now) = agent_before_a_wall(0.62);
        let mut cols = Vec::new();
        for y in [-0.7, -0.5, -0.3, -0.1, 0.1, 0.3, 0.5, 0.7] {
            let key = a.tree.key_map().dpoint_to_key([0.45, y, 0.3]).unwrap();
            for _ in 0..6 {
                a.tree.update_node_hit(key, true, false);
            }
            let v = voxel_index(key);
            cols.push((v[0], v[1]));
        }
        a.rebuild_columns(&mut cols);
        a.replan(now, false, false);
        let pose = a.pose2().unwrap();
        assert_eq!(a.back_out(now, pose), DriveCommand::STOP);
        assert_eq!(a.metrics.back_outs, 0);
        // and a rover stopped for another reason never backs
        let (mut a, now) = agent_before_a_wall(-1.0);
        a.state = AgentState::Stopped("no fresh pose estimate".into());
        let pose = a.pose2().unwrap();
        assert_eq!(a.back_out(now, pose), DriveCommand::STOP);
    }

    #[test]
    fn plans_in_the_plain_margin_to_a_waypoint_too_narrow_for_the_plan_margin() {
        // a corridor 0.6 m wide (y from -0.2 to 0.4 between walls of 0.2 m voxels): the 0.4 m
        // wide box with its 5 cm safety margin fits, with the 12 cm plan margin on top
        // (0.64 m) it does not — at any yaw
        let near = |v: f64, c: f64| (v - c).abs() < 0.01;
        let (mut a, now) = agent_in(0.0, [2.8, 0.1], |px, py| {
            (1.5..3.9).contains(&px) && (near(py, -0.3) || near(py, 0.5))
        });
        assert!(a.planner.collides(Pose2::new(2.8, 0.1, 0.0)));
        assert!(!a.tight.collides(Pose2::new(2.8, 0.1, 0.0)));
        // a narrow passage takes RRT* a while: search until the first path, whatever the
        // machine's load (a short refinement, a long limit while unsolved)
        a.cfg.planner.replan_time_limit_s = 0.001;
        a.cfg.planner.replan_search_limit_s = 120.0;
        a.cfg.planner.max_iterations = 1_000_000;
        a.replan(now, false, true);
        assert_eq!(a.state, AgentState::Driving, "{:?}", a.events);
        assert!(a.plan_tight);
        let plan = a.plan.as_ref().unwrap();
        for w in plan.poses().windows(2) {
            assert!(!a.tight.motion_collides(w[0], w[1]), "{w:?}");
        }
        // 0.4 m wide (the box with its margin would touch both walls): refused, the rover stops
        let (mut a, now) = agent_in(0.0, [2.8, 0.1], |px, py| {
            (1.5..3.9).contains(&px) && (near(py, -0.1) || near(py, 0.5))
        });
        a.replan(now, false, false);
        assert!(
            matches!(&a.state, AgentState::Stopped(r) if r.contains("of the goal")),
            "{:?}",
            a.state
        );
    }

    #[test]
    fn a_reaction_over_the_target_is_counted_and_explained() {
        let (mut a, now) = agent_before_a_wall(-1.0);
        a.replan(now, false, false);
        assert_eq!(a.state, AgentState::Driving);
        // an invalidation whose map update held returns 0.4 s old, answered at once: slow
        let t = now.as_secs_f64();
        a.event(now, "plan_invalid", "segment 0 now collides".into());
        a.reaction_from = Some((t - 0.4, t));
        a.replan(now, true, true);
        assert_eq!(a.metrics.reaction.count_over(REACTION_TARGET_S), 1);
        let slow: Vec<_> = a
            .events
            .iter()
            .filter(|e| e.kind == "slow_reaction")
            .collect();
        assert_eq!(slow.len(), 1, "{:?}", a.events);
        assert!(
            slow[0].detail.starts_with("400 ms from the first return")
                && slow[0].detail.contains("plan_invalid → replanned"),
            "{}",
            slow[0].detail
        );
        // one within the target is counted as a sample only
        a.reaction_from = Some((t - 0.03, t));
        a.replan(now, true, true);
        assert_eq!(a.metrics.reaction.len(), 2);
        assert_eq!(
            a.events
                .iter()
                .filter(|e| e.kind == "slow_reaction")
                .count(),
            1
        );
    }

    #[test]
    fn reasons_group_by_kind() {
        assert_eq!(
            reason_kind("no path found after 6000 iterations in 0.104 s (58 tree nodes)"),
            "no path found after # iterations in # s (# tree nodes)"
        );
        assert_eq!(
            reason_kind("the start (4.410, 11.171) is outside"),
            reason_kind("the start (4.413, -11.175) is outside")
        );
        assert_ne!(reason_kind("waypoint 1"), reason_kind("pose 1"));
    }
}
