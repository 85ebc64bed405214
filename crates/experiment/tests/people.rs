//! People in the way (issue #21), judged by the simulator's geometry: the collision monitor
//! stops the rover for a person who steps into its path in front of it, and for one who
//! crosses behind it while it reverses, without contact; each scene also runs without the
//! monitor and must then end in contact (else it proves nothing).
//!
//! The rover is driven by a fixed script (straight ahead, or straight back) through
//! [`Agent::guard_command`], so only the monitor stands between the script and the person:
//! the map and the planner are not asked.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_autonomy::{Agent, DriveCommand, EventKind, Mission, StopReason};
use lidarnav_core::Pose2;
use lidarnav_experiment::agent_config_for;
use lidarnav_experiment::truth::TrueBox;
use lidarnav_sim::{Channel, Payload, Scenario, Sim, SimOptions};

/// What a scripted drive did, by the ground truth.
struct Drive {
    /// Rising edges of contact between the vehicle box and a mover.
    contacts: usize,
    /// True speed at the first contact, m/s.
    contact_speed: Option<f64>,
    /// Smallest distance from the vehicle box to a mover, m.
    min_dist: f64,
    /// The rover's x at the end, m.
    end_x: f64,
    /// (sim time, x of the box's leading face in the driving direction).
    track: Vec<(f64, f64)>,
    agent: Agent,
}

/// Drives the scene's rover with `script(t)` through the agent's monitor (or straight, with
/// the monitor off) until `t_end`.
fn drive(sc: &Scenario, monitor: bool, t_end: f64, script: impl Fn(f64) -> DriveCommand) -> Drive {
    let mut cfg = agent_config_for(sc);
    cfg.safety.monitor.enabled = monitor;
    let size = cfg.vehicle.box_size_m;
    let center = cfg.vehicle.box_center_m;
    let mission = Mission::new(sc.mission.waypoints.clone(), 0.35).unwrap();
    let mut agent = Agent::new(cfg, mission).unwrap();
    let mut sim = Sim::new(
        sc,
        SimOptions {
            seed: 5,
            ..SimOptions::default()
        },
    )
    .unwrap();
    let world = sim.world().clone();
    let mut cmd = DriveCommand::STOP;
    let (mut contacts, mut contact_speed, mut min_dist) = (0, None, f64::INFINITY);
    let (mut end_x, mut track) = (0.0, Vec::new());
    let mut touching = false;
    while sim.time() < t_end {
        let outs = sim
            .step(lidarnav_sim::DriveCommand {
                steer_rad: cmd.steer_rad,
                speed_mps: cmd.speed_mps,
            })
            .unwrap();
        let t = sim.time();
        for o in &outs {
            match (&o.channel, &o.payload) {
                (Channel::LidarData, Payload::Raw(b)) => agent.on_lidar_packet(o.log_time, b),
                (Channel::ImuSerial, Payload::Raw(b)) => agent.on_imu_bytes(o.log_time, b),
                (Channel::GnssSerial, Payload::Raw(b)) => agent.on_gnss_bytes(o.log_time, b),
                _ => {}
            }
        }
        let now = sim.host_time(t);
        agent.ingest(now);
        cmd = agent.guard_command(now, script(t));
        let tp = sim.true_pose();
        let (_, _, yaw) = tp.rpy();
        let p2 = Pose2::new(tp.translation.x, tp.translation.y, yaw);
        let tb = TrueBox::at(p2, tp.translation.z, size, center);
        let mut now_touching = false;
        for (_, prim, _) in world.movers_at(t) {
            let dist = tb.distance(&prim);
            min_dist = min_dist.min(dist);
            now_touching |= dist == 0.0;
        }
        if now_touching && !touching {
            contacts += 1;
            contact_speed.get_or_insert(sim.state().speed_mps.abs());
        }
        touching = now_touching;
        let reverse = script(t).speed_mps < 0.0;
        let lead = if reverse {
            p2.x + center[0] - size[0] / 2.0
        } else {
            p2.x + center[0] + size[0] / 2.0
        };
        track.push((t, lead));
        end_x = p2.x;
    }
    Drive {
        contacts,
        contact_speed,
        min_dist,
        end_x,
        track,
        agent,
    }
}

/// Flat ground and one person who stands `side` m beside the rover's line at `x`, walks
/// into it (to its middle) from `start_s` at `speed`, stands there `stand_s` and walks on
/// to the other side.
fn scene(x: f64, side: f64, speed: f64, start_s: f64, stand_s: f64) -> Scenario {
    let toml = format!(
        r#"
name = "person"
description = "a person stepping into the rover's line"
[area]
min = [-8.0, -4.0]
max = [16.0, 4.0]
[[movers]]
name = "person"
path = [[{x}, {y0}], [{x}, 0.0], [{x}, 2.5]]
speed_mps = {speed}
start_s = {start_s}
repeat = false
waits_s = [0.0, {stand_s}, 0.0]
[mission]
start = [0.0, 0.0, 0.0]
waypoints = [[14.0, 0.0]]
speed_mps = 1.0
"#,
        y0 = -side
    );
    Scenario::from_toml(&toml, "people.rs").unwrap()
}

/// When the person's near side first reaches `reach` m of the rover's line (the half width
/// of the monitor's zone plus the person's radius): the time they step into its path.
fn steps_in(sc: &Scenario, reach: f64) -> f64 {
    let m = &sc.movers[0];
    (0..20_000)
        .map(|i| i as f64 * 0.005)
        .find(|&t| lidarnav_sim::world::mover_xy(m, t).1.abs() <= reach)
        .unwrap()
}

fn monitor_stops(a: &Agent) -> Vec<StopReason> {
    a.events()
        .iter()
        .filter(|e| e.kind == EventKind::Safety)
        .filter_map(|e| e.reason.clone())
        .filter(|r| r.kind() == "in_stop_zone" || r.kind() == "monitor_blind")
        .collect()
}

#[test]
fn a_person_stepping_out_in_front_stops_the_rover_without_contact() {
    // straight ahead at 1 m/s from 2 s: the box's front passes x = t − 1.98 once at speed.
    // The person (radius 0.25) stands 1.5 m beside the line at x = 6 and steps in so that
    // their near side is 2 m ahead of the box's front when they enter its path; they stand
    // there 8 s (the rover slows, creeps up and waits) and walk on
    let forward = |t: f64| DriveCommand {
        steer_rad: 0.0,
        speed_mps: if t >= 2.0 { 1.0 } else { 0.0 },
    };
    let x = 6.0;
    let mut sc = scene(x, 1.5, 1.2, 0.0, 8.0);
    let reach = 0.2 + 0.25;
    let lead = steps_in(&sc, reach);
    sc.movers[0].start_s = (x - 0.25 - 2.0 + 1.98) - lead;
    let t_in = steps_in(&sc, reach);

    let without = drive(&sc, false, 9.0, forward);
    let gap = without
        .track
        .iter()
        .find(|(t, _)| *t >= t_in)
        .map(|(_, f)| x - 0.25 - f)
        .unwrap();
    eprintln!(
        "without the monitor: {} contacts at {:?} m/s; the person stepped in {gap:.2} m ahead",
        without.contacts, without.contact_speed
    );
    assert!(
        (gap - 2.0).abs() < 0.15,
        "stepped in {gap:.2} m ahead, not 2 m"
    );
    assert!(
        without.contacts > 0 && without.contact_speed.unwrap() > 0.5,
        "the scene must end in contact without the monitor"
    );

    let with = drive(&sc, true, 18.0, forward);
    let m = with.agent.metrics();
    eprintln!(
        "with it: {} contacts, {:.2} m closest, {} stops, {:.1} s waited, ends at x = {:.2}; {:?}",
        with.contacts,
        with.min_dist,
        m.monitor_stops,
        m.monitor_wait_s,
        with.end_x,
        monitor_stops(&with.agent)
    );
    assert_eq!(with.contacts, 0, "the rover touched the person");
    assert!(
        with.min_dist > 0.15,
        "{:.2} m from the person",
        with.min_dist
    );
    assert!(!monitor_stops(&with.agent).is_empty(), "no monitor stop");
    // it waited while the person stood in its way, then drove on past them
    assert!(m.monitor_wait_s > 2.0, "waited {:.1} s", m.monitor_wait_s);
    assert!(
        with.end_x > x + 1.0,
        "did not drive on: x = {:.2}",
        with.end_x
    );
}

#[test]
fn a_person_crossing_behind_a_reversing_rover_stops_it() {
    // straight back at 0.5 m/s from 2 s: the box's back face passes x = −0.04 − (t − 2.17)/2
    // once at speed. The person steps into the path 1.2 m behind it, stands 3 s, walks on.
    let back = |t: f64| DriveCommand {
        steer_rad: 0.0,
        speed_mps: if t >= 2.0 { -0.5 } else { 0.0 },
    };
    let x = -3.0;
    let mut sc = scene(x, 1.5, 1.0, 0.0, 3.0);
    let reach = 0.2 + 0.25;
    let lead = steps_in(&sc, reach);
    // the back face at x + 0.25 + 1.2 at time t: −0.04 − 0.083 − (t − 2.17)·0.5
    let t_at = 2.17 + (-0.04 - 0.083 - (x + 0.25 + 1.2)) / 0.5;
    sc.movers[0].start_s = t_at - lead;
    let t_in = steps_in(&sc, reach);

    let without = drive(&sc, false, 9.0, back);
    let gap = without
        .track
        .iter()
        .find(|(t, _)| *t >= t_in)
        .map(|(_, b)| b - (x + 0.25))
        .unwrap();
    eprintln!(
        "without the monitor: {} contacts at {:?} m/s; the person stepped in {gap:.2} m behind",
        without.contacts, without.contact_speed
    );
    assert!((gap - 1.2).abs() < 0.15, "stepped in {gap:.2} m behind");
    assert!(
        without.contacts > 0,
        "the scene must end in contact without the monitor"
    );

    let with = drive(&sc, true, 14.0, back);
    let m = with.agent.metrics();
    let stops = monitor_stops(&with.agent);
    eprintln!(
        "with it: {} contacts, {:.2} m closest, {} stops, {:.1} s waited, ends at x = {:.2}; {stops:?}",
        with.contacts, with.min_dist, m.monitor_stops, m.monitor_wait_s, with.end_x
    );
    assert_eq!(with.contacts, 0, "the rover touched the person");
    assert!(
        with.min_dist > 0.15,
        "{:.2} m from the person",
        with.min_dist
    );
    assert!(
        stops
            .iter()
            .any(|r| matches!(r, StopReason::InStopZone { reverse: true, .. })),
        "no stop for something behind: {stops:?}"
    );
    assert!(m.monitor_wait_s > 1.5, "waited {:.1} s", m.monitor_wait_s);
    assert!(
        with.end_x < x - 0.5,
        "did not reverse on: x = {:.2}",
        with.end_x
    );
}

/// A person walking to and fro beside the route leaves (almost) no ghost in the final map
/// once the firings without a return clear it (`MapConfig::no_return_clear_m`), while the
/// true objects beside the route — a box, a 7 cm brick — stay in it. Without that clearing
/// the same run keeps dozens of voxels of the person in the band, most above the LiDAR's
/// height, where no return's ray passes in the open. Where the person is at the end (and in
/// the second before) is the person, not a ghost (`map_quality::judge_at`).
#[test]
fn a_walker_leaves_no_ghost_in_the_map() {
    let scene = r#"
name = "walker"
description = "a person walking to and fro beside the route, a box and a low brick"
[area]
min = [-2.0, -5.0]
max = [14.0, 6.0]
[[objects]]
name = "box"
reflectivity = 60
[objects.shape]
kind = "box"
center = [8.0, -1.8]
size = [0.6, 0.6, 0.5]
yaw_deg = 10.0
[[objects]]
name = "low brick"
reflectivity = 45
[objects.shape]
kind = "box"
center = [4.0, 1.4]
size = [0.25, 0.12, 0.07]
yaw_deg = 35.0
[[movers]]
name = "walker"
path = [[6.0, 2.0], [6.0, 5.0], [9.0, 5.0]]
speed_mps = 1.0
[mission]
start = [0.5, 0.0, 0.0]
waypoints = [[12.0, 0.0]]
speed_mps = 1.0
"#;
    let sc = Scenario::from_toml(scene, "people.rs").unwrap();
    let run = |clear_m: f64| {
        let mut cfg = agent_config_for(&sc);
        cfg.map.no_return_clear_m = clear_m;
        let r = lidarnav_experiment::run_on_the_fly(
            &sc,
            cfg,
            &lidarnav_experiment::RunOptions {
                seed: 2,
                max_time_s: 30.0,
            },
            &mut |_| Ok(()),
            &mut |_| Ok(()),
            &mut |_, _| {},
        )
        .unwrap();
        let m = &r.metrics;
        assert_eq!(m.collisions, 0);
        assert!(m.success, "{:?}", m.events);
        // the walker never came into the rover's way
        assert!(
            m.min_distance_to_people_m > 1.0,
            "{}",
            m.min_distance_to_people_m
        );
        assert_eq!(m.waiting_for_people_s, 0.0);
        eprintln!(
            "clear {clear_m} m: map update p50 {:.2} ms, p99 {:.2} ms; {} clearing rays",
            m.map_update_ms.p50_ms,
            m.map_update_ms.p99_ms,
            r.agent.metrics().no_return_rays
        );
        m.map_quality.clone()
    };
    let off = run(0.0);
    eprintln!(
        "no clearing: {} ghosts, {} false",
        off.ghosts, off.false_in_band
    );
    assert!(
        off.ghosts > 20,
        "the scene no longer leaves ghosts ({})",
        off.ghosts
    );
    // off by default (ARCHITECTURE.md: it erodes walls seen edge-on); the range to try is 15 m
    let on = run(15.0);
    eprintln!(
        "clearing: {} ghosts {:?}, {} false",
        on.ghosts, on.ghost_voxels, on.false_in_band
    );
    // issue #21's bound (its goal is 0): measured 1, a floor voxel the person's feet
    // confirmed, which the floor rule keeps as it keeps a low brick
    assert!(
        on.ghosts <= 3,
        "{} ghosts: {:?}",
        on.ghosts,
        on.ghost_voxels
    );
    let missed: Vec<_> = on
        .objects
        .iter()
        .filter(|o| o.required && !o.found)
        .collect();
    assert!(missed.is_empty(), "true objects cleared: {missed:?}");
}
