//! The experiments of the original work, in simulation: the whole loop on wire bytes.
//!
//! simulator → bytes → decode → synchronise → georeference → filter → octree →
//! collision/plan → follow → simulator. The agent sees only the bytes; the runner keeps the
//! ground truth (true poses, true obstacles, per-return labels) to judge the run: collisions
//! are decided by the world, never by the map.
use crate::map_quality::{self, MapQuality, QualityParams};
use crate::operator::{Control, Operator, OperatorHold, OperatorState};
use crate::truth::TrueBox;
use lidarnav_autonomy::{
    loop_settings, Agent, AgentConfig, AgentError, AgentState, DriveCommand, Event, Latency,
    LatencySummary, Mission, MissionError, StopReason, Vehicle, VehicleError, REACTION_TARGET_S,
};
use lidarnav_core::{CloudPoint, Pose2};
use lidarnav_sim::{Channel, Payload, Scenario, SensorOutput, Sim, SimOptions};
use lidarnav_topview::{Canvas, Color, TopviewError};
use serde::Serialize;
use std::collections::HashMap;
use std::time::Instant;

/// Errors of an experiment run.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error("simulator")]
    Sim(#[from] lidarnav_sim::SimError),
    #[error("agent")]
    Agent(#[from] AgentError),
    #[error("mission")]
    Mission(#[from] MissionError),
    #[error("figure")]
    Figure(#[from] TopviewError),
    #[error("output: {0}")]
    Output(String),
}

/// What the runner does besides driving.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub seed: u64,
    /// Give up after this much simulated time, s.
    pub max_time_s: f64,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            seed: 1,
            max_time_s: 240.0,
        }
    }
}

/// The summary written to `metrics.json`.
#[derive(Clone, Debug, Serialize)]
pub struct RunMetrics {
    pub scenario: String,
    pub seed: u64,
    /// Every waypoint reached without a collision.
    pub success: bool,
    pub final_state: AgentState,
    pub waypoints_total: usize,
    pub waypoints_reached: usize,
    /// Ground-truth contacts of the vehicle box with an obstacle (rising edges).
    pub collisions: usize,
    /// Of the collisions, those in which the rover moved (true speed above 2 cm/s) …
    pub collisions_rover_moving: usize,
    /// … and those in which a person (a mover) walked into the rover standing still.
    pub collisions_walked_into: usize,
    /// Smallest ground-truth distance from the vehicle box to any obstacle, m.
    pub min_clearance_m: f64,
    /// Smallest ground-truth distance from the vehicle box to a person (a mover), m (−1
    /// without movers).
    pub min_distance_to_people_m: f64,
    /// Simulated time the rover stood still (after it first moved) with a person within
    /// [`WAITING_NEAR_M`] of its box: waiting for people, s.
    pub waiting_for_people_s: f64,
    /// Simulated time from the first command to the last waypoint (or the end), s.
    pub mission_time_s: f64,
    /// Driven distance (true trajectory), m.
    pub path_length_m: f64,
    pub replans: usize,
    pub plans_failed: usize,
    pub stops: usize,
    /// Control ticks held still because the way just ahead was not seen yet.
    pub holds: u64,
    pub map_update_ms: LatencySummary,
    pub planning_ms: LatencySummary,
    pub revalidation_ms: LatencySummary,
    /// Reaction: from the oldest LiDAR return of the map update whose changes made the current
    /// plan collide to the adoption of a new plan (see `AgentMetrics::reaction`): simulated
    /// time plus the wall time the agent spent. The start is the map change, not the first
    /// return of the obstacle: a return beyond the 30 m crop, or a lone return the outlier
    /// filter removes, puts nothing into the map, so nothing could react to it yet.
    pub reaction_ms: LatencySummary,
    /// The part of each reaction after the map update (see `AgentMetrics::reaction_after_map`).
    pub reaction_after_map_ms: LatencySummary,
    /// Reaction samples over [`REACTION_TARGET_S`] (each also logged as a `slow_reaction`
    /// event with what happened in between).
    pub reactions_over_target: usize,
    /// 1 when the run ended while an invalidated plan still waited for a new one.
    pub reactions_pending: usize,
    /// Waypoints the mission policy skipped (unreachable in the known map), each with its
    /// reason and the true object that occupies it (ground truth; the agent names voxels).
    pub skipped_waypoints: Vec<UnreachableWaypoint>,
    /// Waypoints the mission policy moved to the nearest free pose.
    pub moved_waypoints: Vec<UnreachableWaypoint>,
    /// Every waypoint the agent found unreachable (occupied, or no path exists), once each,
    /// whatever the policy then did.
    pub unreachable_waypoints: Vec<UnreachableWaypoint>,
    /// Waits for an unreachable waypoint (not reactions: see `AgentMetrics::waits`).
    pub waits: usize,
    pub waiting_s: f64,
    /// Paths the complete search found after the sampler found none.
    pub complete_paths: usize,
    pub map_updates: u64,
    pub points_in: u64,
    pub points_obstacle: u64,
    pub points_ground: u64,
    /// Obstacle points of the filter chain mapped as ground (within the ground band).
    pub points_demoted: u64,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    /// The collision monitor (see `lidarnav_autonomy::monitor`): its stops (rising edges),
    /// …
    pub monitor_stops: u64,
    /// … the commands it capped at its slow speed, …
    pub monitor_slows: u64,
    /// … the time it held the rover still (waiting for whatever stood in its stop zone), s, …
    pub monitor_wait_s: f64,
    /// … its stops that outlasted its patience and asked the planner for a way around, …
    pub monitor_replans: u64,
    /// … and its cost: wall time per simulated second, ms/s.
    pub monitor_ms_per_s: f64,
    /// The final map judged against the true objects and terrain (see [`crate::map_quality`]).
    pub map_quality: MapQuality,
    /// The same for the prepared experiment's survey map (`prepared-map.bt`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prepared_map_quality: Option<MapQuality>,
    pub events: Vec<Event>,
}

/// The figure's colours of people's paths and of the ghosts they left in the map.
const MOVER_PATH: Color = Color(0, 160, 160, 200);
const GHOST: Color = Color(255, 140, 0, 255);

/// A rover standing still with a person this close to its box (ground truth) is waiting for
/// them (`RunMetrics::waiting_for_people_s`), m.
pub const WAITING_NEAR_M: f64 = 1.5;

/// The rover counts as standing still below this true speed, m/s.
const STILL_MPS: f64 = 0.02;

/// A waypoint the agent found unreachable, with the ground truth's object at it.
#[derive(Clone, Debug, Serialize)]
pub struct UnreachableWaypoint {
    /// Counted from 1.
    pub waypoint: usize,
    pub at: [f64; 2],
    #[serde(skip_serializing_if = "Option::is_none")]
    pub moved_to: Option<[f64; 2]>,
    /// The reason's kind (`goal_occupied`, `no_path_exists`).
    pub kind: &'static str,
    /// The agent's words.
    pub reason: String,
    /// The true object nearest to the occupied voxels (or to the waypoint).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub object: Option<TrueObject>,
}

/// An object of the simulated world.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrueObject {
    /// The simulator's id (1… in the scenario's order).
    pub id: u16,
    /// The scenario's name for it (may be empty).
    pub name: String,
    /// Its distance from the point it was looked up at, m.
    pub distance_m: f64,
}

/// The true object nearest to the vertical stretch 0.05–0.65 m above the terrain at `(x, y)`
/// (the vehicle's band; within 1 m), if any: 0 m when it is inside the object.
pub fn true_object_at(
    sc: &Scenario,
    world: &lidarnav_sim::World,
    xy: [f64; 2],
) -> Option<TrueObject> {
    let gz = world.terrain.height(xy[0], xy[1]);
    let mut best: Option<TrueObject> = None;
    for id in 1..=world.object_count() as u16 {
        let probe = TrueBox::at(
            Pose2::new(xy[0], xy[1], 0.0),
            gz,
            [1e-3, 1e-3, 0.6],
            [0.0, 0.0, 0.35],
        );
        let d = world
            .object_prims(id)
            .iter()
            .map(|p| probe.distance(p))
            .fold(f64::INFINITY, f64::min);
        if d <= 1.0 && best.as_ref().is_none_or(|b| d < b.distance_m) {
            let name = sc
                .objects
                .get(usize::from(id) - 1)
                .map(|o| o.name.clone())
                .unwrap_or_default();
            best = Some(TrueObject {
                id,
                name,
                distance_m: d.max(0.0),
            });
        }
    }
    best
}

/// The point to look a reason's object up at: the nearest occupied voxel of an occupied goal,
/// else the waypoint itself.
fn reason_point(r: &StopReason, at: [f64; 2]) -> [f64; 2] {
    match r {
        StopReason::GoalOccupied { block, .. } if block.voxels > 0 => block.nearest,
        _ => at,
    }
}

fn unreachable_of(
    sc: &Scenario,
    world: &lidarnav_sim::World,
    a: &lidarnav_autonomy::PolicyAction,
) -> UnreachableWaypoint {
    UnreachableWaypoint {
        waypoint: a.waypoint,
        at: a.at,
        moved_to: a.moved_to,
        kind: a.kind,
        reason: a.reason.to_string(),
        object: true_object_at(sc, world, reason_point(&a.reason, a.at)),
    }
}

/// Everything a run produced, for the output files.
pub struct RunResult {
    pub metrics: RunMetrics,
    pub agent: Agent,
    /// (sim time, true pose, estimated pose).
    pub trajectory: Vec<(f64, Pose2, Option<Pose2>)>,
    /// Every plan adopted: (sim time, poses).
    pub plans: Vec<(f64, Vec<Pose2>)>,
    /// Occupied map columns in the vehicle's height range, with the sim time they appeared.
    pub discovered: Vec<([f64; 2], f64)>,
    pub scenario: Scenario,
    /// Every reaction sample (s), for batch statistics.
    pub reaction: Latency,
}

/// The agent's configuration for a scenario, a thin mapping onto [`AgentConfig::new`]: the
/// scenario's rover (mounts, vehicle), the base station where the scenario puts it (whose
/// position in the scenario's frame becomes the frame offset), the rover's calibrated IMU
/// heading misalignment, the scenario's area (plus a metre) for planning, the mission's speed
/// as the cruise speed, and the loop's defaults for everything else.
pub fn agent_config_for(sc: &Scenario) -> AgentConfig {
    let frame = lidarnav_core::EnuFrame::new(sc.origin);
    let base = lidarnav_georef::BaseConfig {
        origin: lidarnav_georef::OriginMode::Base,
        llh: Some(frame.to_llh(sc.base_station_enu)),
    };
    let settings = loop_settings(
        sc.rover.mounts,
        base,
        sc.sensors.imu_heading_misalignment_deg,
    );
    let area = lidarnav_planning::Bounds {
        xmin: sc.area.min[0] - 1.0,
        xmax: sc.area.max[0] + 1.0,
        ymin: sc.area.min[1] - 1.0,
        ymax: sc.area.max[1] + 1.0,
    };
    let mut cfg = AgentConfig::new(settings, sc.rover.vehicle, area);
    cfg.follower.cruise_speed_mps = sc.mission.speed_mps;
    // an experiment or a batch has no operator to wait for: an unreachable waypoint is
    // skipped after the patience (a rover's default is to hold)
    cfg.mission.on_unreachable = lidarnav_autonomy::OnUnreachable::Skip;
    cfg.frame_offset = sc.base_station_enu;
    cfg
}

/// The simulated rover behind the [`Vehicle`] interface (the MAVLink autopilot will be the
/// other implementation): a command holds until the next one and is applied at the next
/// simulator step; commands that are not finite are refused (and the rover stops).
#[derive(Clone, Copy, Debug, Default)]
pub struct SimVehicle {
    held: DriveCommand,
}

impl SimVehicle {
    /// The command in force.
    pub fn held(&self) -> DriveCommand {
        self.held
    }
}

impl Vehicle for SimVehicle {
    fn command(&mut self, cmd: DriveCommand) -> Result<(), VehicleError> {
        if !(cmd.speed_mps.is_finite() && cmd.steer_rad.is_finite()) {
            self.held = DriveCommand::STOP;
            return Err(VehicleError::Refused(format!(
                "not a finite command: speed {} m/s, steering {} rad",
                cmd.speed_mps, cmd.steer_rad
            )));
        }
        self.held = cmd;
        Ok(())
    }
}

/// What the runner shows an observer after every control tick (for recordings and clouds).
pub struct TickView<'a> {
    /// Simulation time, s.
    pub t: f64,
    /// The host clock at `t`.
    pub host: lidarnav_core::HostTime,
    pub agent: &'a Agent,
    /// The georeferenced points of the map updates in this tick (map frame).
    pub new_points: &'a [CloudPoint],
    /// A new plan was adopted in this tick.
    pub plan_changed: bool,
    /// The rover's true body pose.
    pub true_pose: lidarnav_core::Pose3,
    /// The command sent to the vehicle in this tick.
    pub command: DriveCommand,
    /// The operator's hold in force (see [`crate::Operator`]).
    pub hold: Option<OperatorHold>,
    /// The operator's orders applied in this tick.
    pub applied: &'a [Control],
}

/// Runs the on-the-fly experiment on a scenario: mapping runs while the rover drives.
///
/// `sink` gets every simulator output (the recording); `observe` sees the agent after every
/// control tick, with the georeferenced points of its map updates (the cloud).
pub fn run_on_the_fly(
    sc: &Scenario,
    cfg: AgentConfig,
    opts: &RunOptions,
    sink: &mut dyn FnMut(&SensorOutput) -> Result<(), ExperimentError>,
    observe: &mut dyn FnMut(&TickView) -> Result<(), ExperimentError>,
    progress: &mut dyn FnMut(f64, &AgentState),
) -> Result<RunResult, ExperimentError> {
    let mission = Mission::new(sc.mission.waypoints.clone(), 0.35)?;
    let agent = Agent::new(cfg, mission)?;
    run_agent(sc, agent, opts, sink, observe, progress)
}

/// Runs `agent` (fresh, or with a map built in advance) through a scenario's mission in the
/// simulator; see [`run_on_the_fly`].
pub fn run_agent(
    sc: &Scenario,
    agent: Agent,
    opts: &RunOptions,
    sink: &mut dyn FnMut(&SensorOutput) -> Result<(), ExperimentError>,
    observe: &mut dyn FnMut(&TickView) -> Result<(), ExperimentError>,
    progress: &mut dyn FnMut(f64, &AgentState),
) -> Result<RunResult, ExperimentError> {
    run_agent_with(sc, agent, opts, sink, observe, progress, None)
}

/// [`run_agent`] with an operator in the loop (a ground station): asked every control cycle
/// before the agent's tick, so a stop applies to that very cycle's command.
pub fn run_agent_with(
    sc: &Scenario,
    mut agent: Agent,
    opts: &RunOptions,
    sink: &mut dyn FnMut(&SensorOutput) -> Result<(), ExperimentError>,
    observe: &mut dyn FnMut(&TickView) -> Result<(), ExperimentError>,
    progress: &mut dyn FnMut(f64, &AgentState),
    mut operator: Option<&mut dyn Operator>,
) -> Result<RunResult, ExperimentError> {
    let mut ops = OperatorState::default();
    let wall0 = Instant::now();
    let waypoints_total = agent.mission().waypoints.len();
    let size = agent.config().vehicle.box_size_m;
    let center = agent.config().vehicle.box_center_m;
    let mut sim = Sim::new(
        sc,
        SimOptions {
            seed: opts.seed,
            ..SimOptions::default()
        },
    )?;
    let world = sim.world().clone();
    let statics: Vec<_> = (1..=world.object_count() as u16)
        .flat_map(|id| world.object_prims(id).iter().map(move |p| (id, *p)))
        .collect();
    let mut cmd = DriveCommand::STOP;
    let mut vehicle = SimVehicle::default();
    let mut trajectory = Vec::new();
    let mut plans: Vec<(f64, Vec<Pose2>)> = Vec::new();
    let mut last_seq = 0;
    let mut collisions = 0;
    let (mut collisions_moving, mut collisions_walked_into) = (0, 0);
    let mut in_contact = false;
    let mut min_clear = f64::INFINITY;
    let mut min_people = f64::INFINITY;
    let mut waiting_people = 0.0;
    let mut last_t = 0.0;
    let mut path_len = 0.0;
    let mut last_true: Option<Pose2> = None;
    let mut first_move: Option<f64> = None;
    let mut end_time = 0.0;
    let mut discovered: HashMap<(i32, i32), f64> = HashMap::new();
    let mut events_seen = 0usize;
    let mut unreachable: Vec<UnreachableWaypoint> = Vec::new();
    while sim.time() < opts.max_time_s {
        let outs = sim.step(lidarnav_sim::DriveCommand {
            steer_rad: cmd.steer_rad,
            speed_mps: cmd.speed_mps,
        })?;
        let t = sim.time();
        for o in &outs {
            sink(o)?;
            match (&o.channel, &o.payload) {
                (Channel::LidarData, Payload::Raw(b)) => agent.on_lidar_packet(o.log_time, b),
                (Channel::ImuSerial, Payload::Raw(b)) => agent.on_imu_bytes(o.log_time, b),
                (Channel::GnssSerial, Payload::Raw(b)) => agent.on_gnss_bytes(o.log_time, b),
                _ => {}
            }
        }
        let now = sim.host_time(t);
        let c = ops.cycle(operator.as_deref_mut(), t, now, &mut agent);
        if let Err(e) = vehicle.command(c) {
            tracing::error!(error = %e, "the vehicle refused a command; stopping");
            let _ = vehicle.stop(&StopReason::Vehicle(e.to_string()));
        }
        cmd = vehicle.held();
        // an unreachable waypoint: the ground truth names the object at it, once
        for e in &agent.events()[events_seen..] {
            let Some(r) = e.reason.as_ref().filter(|r| r.is_unreachable()) else {
                continue;
            };
            let Some(n) = r.waypoint() else { continue };
            if unreachable
                .iter()
                .any(|u| u.waypoint == n && u.kind == r.kind())
            {
                continue;
            }
            let at = agent
                .mission()
                .waypoints
                .get(n - 1)
                .copied()
                .unwrap_or_default();
            let object = true_object_at(sc, &world, reason_point(r, at));
            match &object {
                Some(o) => tracing::warn!(
                    waypoint = n,
                    object = o.id,
                    name = %o.name,
                    distance_m = o.distance_m,
                    "ground truth: {r} — the true object there is #{} {:?}",
                    o.id,
                    o.name
                ),
                None => tracing::warn!(
                    waypoint = n,
                    "ground truth: {r} — no true object within 1 m"
                ),
            }
            unreachable.push(UnreachableWaypoint {
                waypoint: n,
                at,
                moved_to: None,
                kind: r.kind(),
                reason: r.to_string(),
                object,
            });
        }
        events_seen = agent.events().len();
        let new_pts = agent.take_points();
        let plan_changed = agent.plan_seq() != last_seq;
        observe(&TickView {
            t,
            host: now,
            agent: &agent,
            new_points: &new_pts,
            plan_changed,
            true_pose: sim.true_pose(),
            command: cmd,
            hold: ops.hold,
            applied: &ops.applied,
        })?;
        if !new_pts.is_empty() {
            // newly occupied columns in the vehicle's height range, for the figure
            let (k0, k1) = agent.checker().layers();
            let grid = agent.checker().grid();
            let res = grid.resolution();
            for v in grid.occupied() {
                if v[2] >= k0 && v[2] <= k1 {
                    discovered.entry((v[0], v[1])).or_insert(t);
                }
            }
            let _ = res;
        }
        if agent.plan_seq() != last_seq {
            last_seq = agent.plan_seq();
            if let Some(plan) = agent.plan() {
                plans.push((t, plan.poses().to_vec()));
            }
        }
        // ground truth
        let tp = sim.true_pose();
        let (_, _, yaw) = tp.rpy();
        let p2 = Pose2::new(tp.translation.x, tp.translation.y, yaw);
        let tb = TrueBox::at(p2, tp.translation.z, size, center);
        let movers = world.movers_at(t);
        let mut touching = false;
        let mut touching_mover = false;
        let mut nearest_person = f64::INFINITY;
        for (i, prim) in statics
            .iter()
            .map(|(_, p)| p)
            .chain(movers.iter().map(|(_, p, _)| p))
            .enumerate()
        {
            let d = tb.distance(prim);
            min_clear = min_clear.min(d);
            let mover = i >= statics.len();
            if mover {
                nearest_person = nearest_person.min(d);
            }
            if d == 0.0 {
                touching = true;
                touching_mover |= mover;
            }
        }
        min_people = min_people.min(nearest_person);
        let still = sim.state().speed_mps.abs() <= STILL_MPS;
        if touching && !in_contact {
            collisions += 1;
            if !still {
                collisions_moving += 1;
            } else if touching_mover {
                collisions_walked_into += 1;
            }
            tracing::error!(
                t,
                x = p2.x,
                y = p2.y,
                rover_moving = !still,
                mover = touching_mover,
                "ground truth: the vehicle touches an obstacle"
            );
        }
        in_contact = touching;
        if first_move.is_some() && still && nearest_person <= WAITING_NEAR_M {
            waiting_people += t - last_t;
        }
        last_t = t;
        if let Some(l) = last_true {
            path_len += l.distance(&p2);
        }
        last_true = Some(p2);
        if first_move.is_none() && cmd.speed_mps > 0.0 {
            first_move = Some(t);
        }
        let est = agent.pose().map(|(_, p)| {
            let (_, _, y) = p.rpy();
            Pose2::new(p.translation.x, p.translation.y, y)
        });
        if trajectory.is_empty()
            || t - trajectory
                .last()
                .map_or(0.0, |x: &(f64, Pose2, Option<Pose2>)| x.0)
                >= 0.05
        {
            trajectory.push((t, p2, est));
        }
        progress(t, agent.state());
        end_time = t;
        if *agent.state() == AgentState::Done && !operator.as_ref().is_some_and(|o| o.keep_alive())
        {
            break;
        }
    }
    let rest = agent.take_points();
    if !rest.is_empty() {
        observe(&TickView {
            t: end_time,
            host: sim.host_time(end_time),
            agent: &agent,
            new_points: &rest,
            plan_changed: false,
            true_pose: sim.true_pose(),
            command: cmd,
            hold: ops.hold,
            applied: &[],
        })?;
    }
    let m = agent.metrics();
    let reaction = m.reaction.clone();
    let waypoints_reached = m.waypoints_reached;
    // the operator's missions count too (a replaced mission's unreached waypoints stay counted)
    let waypoints_total = waypoints_total + ops.waypoints_added;
    let metrics = RunMetrics {
        scenario: sc.name.clone(),
        seed: opts.seed,
        success: waypoints_reached == waypoints_total && collisions == 0,
        final_state: agent.state().clone(),
        waypoints_total,
        waypoints_reached,
        collisions,
        collisions_rover_moving: collisions_moving,
        collisions_walked_into,
        min_clearance_m: if min_clear.is_finite() {
            min_clear
        } else {
            -1.0
        },
        min_distance_to_people_m: if min_people.is_finite() {
            min_people
        } else {
            -1.0
        },
        waiting_for_people_s: waiting_people,
        mission_time_s: end_time - first_move.unwrap_or(end_time),
        path_length_m: path_len,
        replans: m.replans,
        plans_failed: m.plans_failed,
        stops: m.stops,
        holds: m.holds,
        map_update_ms: m.map_update.summary(),
        planning_ms: m.planning.summary(),
        revalidation_ms: m.revalidation.summary(),
        reaction_ms: m.reaction.summary(),
        reaction_after_map_ms: m.reaction_after_map.summary(),
        reactions_over_target: m.reaction.count_over(REACTION_TARGET_S),
        reactions_pending: usize::from(agent.reaction_pending()),
        skipped_waypoints: m
            .skipped
            .iter()
            .map(|a| unreachable_of(sc, &world, a))
            .collect(),
        moved_waypoints: m
            .moved
            .iter()
            .map(|a| unreachable_of(sc, &world, a))
            .collect(),
        unreachable_waypoints: unreachable,
        waits: m.waits,
        waiting_s: m.waiting_s,
        complete_paths: m.complete_paths,
        map_updates: m.map_updates,
        points_in: m.points_in,
        points_obstacle: m.points_obstacle,
        points_ground: m.points_ground,
        points_demoted: m.points_demoted,
        sim_time_s: end_time,
        wall_time_s: wall0.elapsed().as_secs_f64(),
        monitor_stops: m.monitor_stops,
        monitor_slows: m.monitor_slows,
        monitor_wait_s: m.monitor_wait_s,
        monitor_replans: m.monitor_replans,
        monitor_ms_per_s: 1e3 * m.monitor_wall_s / end_time.max(1e-9),
        map_quality: judge_map(agent.tree(), sc, &trajectory),
        prepared_map_quality: None,
        events: agent.events().to_vec(),
    };
    let res = agent.checker().grid().resolution();
    let discovered = discovered
        .into_iter()
        .map(|((i, j), t)| ([(i as f64 + 0.5) * res, (j as f64 + 0.5) * res], t))
        .collect();
    Ok(RunResult {
        metrics,
        agent,
        trajectory,
        plans,
        discovered,
        scenario: sc.clone(),
        reaction,
    })
}

/// Judges a map against the scenario's truth, with the ranges of false voxels measured from
/// the driven track (at most 500 of its poses).
pub fn judge_map(
    tree: &lidarnav_octree::OcTree,
    sc: &Scenario,
    track: &[(f64, Pose2, Option<Pose2>)],
) -> MapQuality {
    let step = (track.len() / 500).max(1);
    let from: Vec<[f64; 2]> = track
        .iter()
        .step_by(step)
        .map(|(_, p, _)| [p.x, p.y])
        .collect();
    let t = track.last().map(|(t, _, _)| *t);
    map_quality::judge_at(tree, sc, QualityParams::default(), &from, t)
}

/// The stations of a survey in `parts` parts, for the prepared experiment: the mission's start
/// and waypoints (places the rover can stand), evenly subsampled to `parts`, as (x, y, yaw°).
pub fn survey_stations(sc: &Scenario, parts: usize) -> Vec<[f64; 3]> {
    let m = &sc.mission;
    let mut all = vec![m.start];
    all.extend(m.waypoints.iter().map(|w| [w[0], w[1], m.start[2]]));
    let parts = parts.clamp(1, all.len());
    (0..parts)
        .map(|k| {
            let i = if parts == 1 {
                0
            } else {
                k * (all.len() - 1) / (parts - 1)
            };
            all[i]
        })
        .collect()
}

/// Records part `part` of a survey: the rover stands at `station` for `duration_s` while its
/// sensors run (the parts are recorded ten minutes apart); every output goes to `sink`.
pub fn record_survey_part(
    sc: &Scenario,
    part: usize,
    station: [f64; 3],
    seed: u64,
    duration_s: f64,
    sink: &mut dyn FnMut(&SensorOutput) -> Result<(), ExperimentError>,
) -> Result<(), ExperimentError> {
    let mut s = sc.clone();
    s.mission.start = station;
    s.transport.start_unix_s += 600.0 * part as f64;
    let mut sim = Sim::new(
        &s,
        SimOptions {
            seed: seed.wrapping_add(7919 * (part as u64 + 1)),
            ..SimOptions::default()
        },
    )?;
    while sim.time() < duration_s {
        for o in sim.step(lidarnav_sim::DriveCommand {
            steer_rad: 0.0,
            speed_mps: 0.0,
        })? {
            sink(&o)?;
        }
    }
    Ok(())
}

/// The top-down figure of a run: occupied map columns coloured by when they were discovered,
/// the true obstacles' outlines, waypoints, every plan (faint) and the last one, the driven
/// trajectory.
pub fn figure(r: &RunResult) -> Result<Vec<u8>, ExperimentError> {
    let a = r.scenario.area;
    let mut c = Canvas::new(
        [a.min[0] - 1.0, a.min[1] - 1.0],
        [a.max[0] + 1.0, a.max[1] + 1.0],
        40.0,
    )?;
    c.grid(2.0);
    let res = r.agent.checker().grid().resolution();
    let t_end = r.metrics.sim_time_s.max(1e-3);
    for (p, t) in &r.discovered {
        c.rect(
            [p[0] - res / 2.0, p[1] - res / 2.0],
            [p[0] + res / 2.0, p[1] + res / 2.0],
            Color::ramp(t / t_end).with_alpha(200),
        );
    }
    // false occupied voxels of the final map (in the vehicle's band, away from every object)
    for v in &r.metrics.map_quality.false_voxels {
        c.rect(
            [v[0] - res / 2.0, v[1] - res / 2.0],
            [v[0] + res / 2.0, v[1] + res / 2.0],
            Color(230, 30, 200, 255),
        );
    }
    // ghosts: false voxels along a person's path, in a colour of their own, and the paths
    for v in &r.metrics.map_quality.ghost_voxels {
        c.rect(
            [v[0] - res / 2.0, v[1] - res / 2.0],
            [v[0] + res / 2.0, v[1] + res / 2.0],
            GHOST,
        );
    }
    for m in &r.scenario.movers {
        c.polyline(&m.path, MOVER_PATH, 2.0);
    }
    // true obstacles: outlines (red and bold where the final map misses one)
    let world = lidarnav_sim::World::new(&r.scenario);
    for id in 1..=world.object_count() as u16 {
        let missed = r
            .metrics
            .map_quality
            .objects
            .get(usize::from(id) - 1)
            .is_some_and(|o| o.required && !o.found);
        let (edge, width) = if missed {
            (Color::RED, 3.5)
        } else {
            (Color::BLACK, 1.5)
        };
        for p in world.object_prims(id) {
            match *p {
                lidarnav_sim::world::Prim::Box {
                    c: ctr,
                    half,
                    cos,
                    sin,
                } => {
                    let yaw = sin.atan2(cos);
                    c.oriented_box(
                        [ctr.x, ctr.y],
                        [2.0 * half.x, 2.0 * half.y],
                        yaw,
                        Color::BLACK.with_alpha(0),
                        Some(edge),
                    );
                }
                lidarnav_sim::world::Prim::Cylinder { x, y, r, .. } => {
                    c.ring([x, y], r, edge, width)
                }
                lidarnav_sim::world::Prim::Sphere { c: ctr, r } => {
                    c.ring([ctr.x, ctr.y], r, edge, width)
                }
            }
        }
    }
    for (_, plan) in &r.plans {
        let pts: Vec<[f64; 2]> = plan.iter().map(|p| [p.x, p.y]).collect();
        c.polyline(&pts, Color::PURPLE.with_alpha(70), 1.5);
    }
    if let Some((_, plan)) = r.plans.last() {
        let pts: Vec<[f64; 2]> = plan.iter().map(|p| [p.x, p.y]).collect();
        c.polyline(&pts, Color::PURPLE, 2.5);
    }
    let traj: Vec<[f64; 2]> = r.trajectory.iter().map(|(_, p, _)| [p.x, p.y]).collect();
    c.polyline(&traj, Color::BLUE, 2.5);
    for (i, w) in r.scenario.mission.waypoints.iter().enumerate() {
        c.waypoint(*w, &format!("{}", i + 1), Color::RED);
    }
    let s = r.scenario.mission.start;
    c.arrow([s[0], s[1]], s[2].to_radians(), 0.6, Color::GREEN);
    if let Some((_, p, _)) = r.trajectory.last() {
        c.arrow([p.x, p.y], p.yaw, 0.5, Color::BLUE);
    }
    c.title(&format!(
        "{}: {} of {} waypoints, {} collisions, {:.1} m driven in {:.1} s, {} replans",
        r.metrics.scenario,
        r.metrics.waypoints_reached,
        r.metrics.waypoints_total,
        r.metrics.collisions,
        r.metrics.path_length_m,
        r.metrics.mission_time_s,
        r.metrics.replans
    ));
    // the people's entries only where there are people (a legend lists what is drawn)
    let mut legend = vec![
        ("map: obstacle (early)", Color::ramp(0.0)),
        ("map: obstacle (late)", Color::ramp(1.0)),
        ("true obstacle outline", Color::BLACK),
        ("true obstacle missing from the map", Color::RED),
        (
            "false occupied voxel (no object there)",
            Color(230, 30, 200, 255),
        ),
    ];
    if !r.scenario.movers.is_empty() {
        legend.push(("person's path", MOVER_PATH));
        legend.push(("ghost: false voxel on a person's path", GHOST));
    }
    legend.extend([
        ("plans (last bold)", Color::PURPLE),
        ("driven trajectory", Color::BLUE),
        ("waypoints", Color::RED),
        ("start", Color::GREEN),
    ]);
    c.legend(&legend);
    Ok(c.encode_png()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_vehicle_holds_and_refuses() {
        let mut v = SimVehicle::default();
        assert_eq!(v.held(), DriveCommand::STOP);
        let c = DriveCommand {
            steer_rad: 0.1,
            speed_mps: 0.8,
        };
        assert!(v.command(c).is_ok());
        assert_eq!(v.held(), c);
        let bad = DriveCommand {
            steer_rad: f64::NAN,
            speed_mps: 0.8,
        };
        assert!(matches!(v.command(bad), Err(VehicleError::Refused(_))));
        assert_eq!(v.held(), DriveCommand::STOP);
    }

    #[test]
    fn a_scenario_maps_onto_the_plain_config() {
        let mut sc = lidarnav_sim::builtin::benches();
        sc.sensors.imu_heading_misalignment_deg = 1.25;
        sc.mission.speed_mps = 0.7;
        let cfg = agent_config_for(&sc);
        assert_eq!(cfg.frame_offset, sc.base_station_enu);
        assert_eq!(cfg.vehicle, sc.rover.vehicle);
        assert_eq!(cfg.settings.mounts, sc.rover.mounts);
        assert_eq!(cfg.settings.georef.misalignment.heading_deg, Some(1.25));
        assert_eq!(cfg.settings.georef.max_rtk_extrapolation_ms, 200.0);
        assert_eq!(cfg.settings.base.origin, lidarnav_georef::OriginMode::Base);
        let llh = cfg.settings.base.llh.unwrap();
        let back = lidarnav_core::EnuFrame::new(sc.origin).to_enu(&llh);
        for (a, b) in back.iter().zip(sc.base_station_enu) {
            assert!((a - b).abs() < 1e-6, "{back:?}");
        }
        assert_eq!(cfg.follower.cruise_speed_mps, 0.7);
        assert_eq!(cfg.area.xmin, sc.area.min[0] - 1.0);
        assert_eq!(cfg.area.ymax, sc.area.max[1] + 1.0);
        assert_eq!(cfg.update_every_packets, 10);
        assert_eq!(cfg.filters, lidarnav_autonomy::loop_filters());
    }

    #[test]
    fn the_truth_names_the_object_at_an_occupied_waypoint() {
        let sc = lidarnav_sim::builtin::benches();
        let world = lidarnav_sim::World::new(&sc);
        let (i, c) = sc
            .objects
            .iter()
            .enumerate()
            .find_map(|(i, o)| match o.shape {
                lidarnav_sim::scenario::Shape::Box { center, size, .. } if size[2] > 0.3 => {
                    Some((i, center))
                }
                _ => None,
            })
            .unwrap();
        let o = true_object_at(&sc, &world, c).unwrap();
        assert_eq!(usize::from(o.id), i + 1);
        assert_eq!(o.name, sc.objects[i].name);
        assert_eq!(o.distance_m, 0.0);
        // far from everything: none
        assert!(true_object_at(&sc, &world, [1e4, 1e4]).is_none());
        assert_eq!(
            agent_config_for(&sc).mission.on_unreachable,
            lidarnav_autonomy::OnUnreachable::Skip
        );
    }

    #[test]
    fn survey_stations_spread_over_the_mission() {
        let sc = lidarnav_sim::builtin::benches();
        let st = survey_stations(&sc, 3);
        assert_eq!(st.len(), 3);
        assert_eq!(st[0], sc.mission.start);
        let last = sc.mission.waypoints.last().copied().unwrap_or_default();
        assert_eq!([st[2][0], st[2][1]], last);
        assert_eq!(
            survey_stations(&sc, 100).len(),
            sc.mission.waypoints.len() + 1
        );
    }
}
