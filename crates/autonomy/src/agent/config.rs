//! The agent's configuration: plain values a rover builds from its configuration file
//! (mounts, vehicle, georeferencing, filters, map, planner, safety), with the loop's defaults.
use crate::follow::FollowerConfig;
use crate::monitor::MonitorConfig;
use lidarnav_core::{Mounts, VehicleParams};
use lidarnav_filters::ChainConfig;
use lidarnav_georef::{BaseConfig, Settings};
use lidarnav_planning::Bounds;
use serde::{Deserialize, Serialize};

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
    /// Misses never lower a *confirmed* obstacle voxel (occupancy at least
    /// `floor_confirmed_p`) whose bottom lies less than this above its column's ground, m
    /// (0 = OctoMap's rule everywhere). At 0.2 m the voxel that holds the ground also holds
    /// the lower part of every low obstacle; while the rover approaches, the rings hit a 7 cm
    /// brick only in windows of range, and in between the rays that graze over it through
    /// the same voxel cleared it again, so the map kept whatever the last window left
    /// (measured: the low brick left `map.bt` on `square-through`). Unconfirmed voxels (a
    /// stray return or two) are still cleared as OctoMap does.
    pub floor_protect_m: f64,
    /// Occupancy from which a floor voxel is confirmed (see `floor_protect_m`): 0.88 is
    /// log-odds 2, four net hits at the loop's hit probability.
    pub floor_confirmed_p: f64,
    /// Laser firings with no return (the VLP-16's distance 0: nothing within its range) lower
    /// the occupied voxels along their ray up to this range, m (0 = off, the default; see
    /// ARCHITECTURE.md, "No ghosts in the map": 15 m takes `park`'s ghosts from 13 to 4–5,
    /// but rays grazing along a wall seen edge-on open holes in it while the rover
    /// approaches, and once one in the written map of `tests/map_walls.rs`). They never
    /// touch unknown space.
    #[serde(default = "default_no_return_clear_m")]
    pub no_return_clear_m: f64,
    /// The miss probability of such a ray on a *confirmed* voxel (occupancy at least
    /// `floor_confirmed_p`; below it the map's `prob_miss`): weaker, so that a thin post a
    /// beam passes beside in the same voxel keeps its hit of every revolution, while a
    /// person who stood still and left fades within a couple of seconds of such rays.
    #[serde(default = "default_no_return_miss_p")]
    pub no_return_miss_p: f64,
}

fn default_no_return_clear_m() -> f64 {
    0.0
}

fn default_no_return_miss_p() -> f64 {
    0.45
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
            floor_protect_m: 0.1,
            floor_confirmed_p: 0.88,
            no_return_clear_m: default_no_return_clear_m(),
            no_return_miss_p: default_no_return_miss_p(),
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
    /// Lattice states the complete search (`lidarnav_planning::complete`) may expand when
    /// the sampler finds no path while the rover stands; the budget doubles with every
    /// failed retry, up to 4 times this (a search blocks the stopped rover's tick).
    pub complete_expansions: usize,
    /// How plans move the rover (see [`CarMotion`]).
    #[serde(default)]
    pub car: CarMotion,
}

/// How the loop's plans move the rover.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CarMotion {
    /// Straight segments along which the box turns (RRT*'s straight connection); the
    /// follower drives arcs near them, and the creep rules cover the difference at corners.
    #[default]
    Straight,
    /// Reeds–Shepp curves at the rover's turning radius (wheelbase / tan of the steering
    /// limit), forward and reverse: the plan is the arcs the rover drives, revalidated and
    /// checked ahead as arcs, and the follower stops at each cusp and changes direction.
    ReedsShepp,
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
            car: CarMotion::Straight,
            complete_expansions: 30_000,
        }
    }
}

fn default_replan_search_limit_s() -> f64 {
    0.06
}

fn default_retry_max_s() -> f64 {
    2.0
}

/// What the rover does with a waypoint it cannot reach in the known map (occupied, or no
/// path to it exists: `StopReason::is_unreachable`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnUnreachable {
    /// Stop and wait for the operator (a new mission, or the map changing); the default on
    /// a rover.
    #[default]
    Hold,
    /// Skip the waypoint once the verdict has stood for `patience_s` and go on with the
    /// rest of the mission (the experiments' and batches' default).
    Skip,
    /// Move the waypoint to the nearest free pose within `move_radius_m` (and plan there);
    /// hold when there is none.
    Move,
}

/// `[mission]`: the mission policy.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissionPolicy {
    pub on_unreachable: OnUnreachable,
    /// How long an unreachable verdict must stand before a waypoint is skipped, s (the map
    /// may still change: a person standing on it walks on, a gap is seen).
    pub patience_s: f64,
    /// How far a waypoint may move to a free pose, m.
    pub move_radius_m: f64,
}

impl Default for MissionPolicy {
    fn default() -> Self {
        MissionPolicy {
            on_unreachable: OnUnreachable::Hold,
            patience_s: 5.0,
            move_radius_m: 1.0,
        }
    }
}

impl MissionPolicy {
    /// Checks the numbers (finite, ≥ 0).
    pub fn validate(&self) -> Result<(), AgentError> {
        for (name, v) in [
            ("patience_s", self.patience_s),
            ("move_radius_m", self.move_radius_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(AgentError::Config(format!(
                    "mission.{name} must be finite and ≥ 0, not {v}"
                )));
            }
        }
        Ok(())
    }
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
    /// The ground bands grow by this much per metre of horizontal range from the LiDAR, m/m:
    /// a roll/pitch error tilts a whole revolution, so a point at range `r` is `r·tan(ε)` off
    /// in height. 0.013 ≈ tan 0.75°, three times the 3DM-GX4-45's 0.25° roll/pitch σ (and
    /// the simulator's): at 25 m a ring on flat ground lies up to 0.33 m off, and came out
    /// as rings of phantom obstacles (and occupied voxels below the ground) at 15–30 m.
    pub ground_band_per_m: f64,
    /// A pose estimate older than this stops the rover, s.
    pub max_pose_age_s: f64,
    /// Seconds of the initialisation phase: every sensor must deliver before the rover moves.
    pub init_s: f64,
    /// The collision monitor on the newest raw returns (see [`crate::monitor`]).
    pub monitor: MonitorConfig,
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
            ground_band_per_m: 0.013,
            max_pose_age_s: 0.3,
            init_s: 1.5,
            monitor: MonitorConfig::default(),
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
    /// What to do with a waypoint that cannot be reached.
    pub mission: MissionPolicy,
    /// Map update cadence, LiDAR data packets.
    pub update_every_packets: usize,
    /// The planning area (x-y, map frame).
    pub area: Bounds,
    /// Translation from the georeferencing frame to the map frame (e.g. the base station's
    /// position in a scenario's frame), m.
    pub frame_offset: [f64; 3],
}

impl AgentConfig {
    /// The loop's configuration from plain values — the georeferencing settings (see
    /// [`loop_settings`]), the vehicle and the planning area — with lidarnav's loop defaults
    /// for the rest: the default map, follower, planner and safety settings, the loop's filter
    /// chain ([`loop_filters`]), a map update every 10 LiDAR packets, and the georeferencing
    /// frame as the map frame. A rover builds this from its configuration file; the
    /// experiments map a scenario onto it (`lidarnav_experiment::agent_config_for`).
    pub fn new(settings: Settings, vehicle: VehicleParams, area: Bounds) -> AgentConfig {
        AgentConfig {
            settings,
            vehicle,
            map: MapConfig::default(),
            filters: loop_filters(),
            follower: FollowerConfig::default(),
            planner: LoopPlannerConfig::default(),
            safety: SafetyConfig::default(),
            mission: MissionPolicy::default(),
            update_every_packets: 10,
            area,
            frame_offset: [0.0; 3],
        }
    }

    pub fn mounts(&self) -> &Mounts {
        &self.settings.mounts
    }
}

/// The georeferencing settings of the loop: the rover's mounts, the RTK base station, and the
/// IMU-to-RTK heading misalignment calibrated on an earlier straight drive
/// (`lidarnav cloud --estimate-misalignment`; the estimator keeps running as a check — a rover
/// cannot map before it knows its heading). The loop places its newest returns on RTK
/// positions extrapolated up to 200 ms instead of waiting up to one RTK period plus the
/// receiver latency for the next fix (see `GeorefConfig::max_rtk_extrapolation_ms`).
pub fn loop_settings(mounts: Mounts, base: BaseConfig, heading_misalignment_deg: f64) -> Settings {
    let mut settings = Settings {
        mounts,
        base,
        ..Default::default()
    };
    settings.georef.misalignment.heading_deg = Some(heading_misalignment_deg);
    settings.georef.max_rtk_extrapolation_ms = 200.0;
    settings
}

/// The filter chain of the loop: the rover's default order (crop → voxel → outliers → ground)
/// at settings that fit a quarter revolution in a few milliseconds: 0.5–30 m crop, 10 cm voxels
/// (half the map's resolution), outlier removal with k = 10 and 1.0 σ, the local ground model.
/// The thesis values (5 cm, k = 50, 0.55 σ) stay the defaults of `lidarnav filter`.
pub fn loop_filters() -> ChainConfig {
    let mut c = ChainConfig::default();
    if let Some(crop) = c.crop.as_mut() {
        crop.min_range = 0.5;
        crop.max_range = 30.0;
    }
    c.voxel = Some(lidarnav_filters::VoxelParams::cubic(0.1));
    c.outliers = Some(lidarnav_filters::SorParams::new(10, 1.0));
    c
}
