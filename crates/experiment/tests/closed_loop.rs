//! A short on-the-fly experiment, the whole loop on simulated wire bytes: the rover must reach
//! its waypoint around a box it only discovers with its LiDAR, without touching anything (the
//! simulator's ground truth decides), and the metrics must say so.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_autonomy::{AgentState, EventKind};
use lidarnav_experiment::RunResult;
use lidarnav_experiment::{agent_config_for, run_on_the_fly, RunOptions};
use lidarnav_sim::Scenario;

/// Runs the on-the-fly experiment on `sc` without recording anything.
fn run_quiet(sc: &Scenario, seed: u64, max_time_s: f64) -> RunResult {
    let r = run_on_the_fly(
        sc,
        agent_config_for(sc),
        &RunOptions { seed, max_time_s },
        &mut |_| Ok(()),
        &mut |_| Ok(()),
        &mut |_, _| {},
    )
    .unwrap();
    eprintln!("{}", serde_json::to_string_pretty(&r.metrics).unwrap());
    r
}

const SCENE: &str = r#"
name = "one box"
description = "a 1 m box between the start and the goal"
[area]
min = [-1.0, -3.0]
max = [11.0, 3.0]
[[objects]]
name = "box"
reflectivity = 60
[objects.shape]
kind = "box"
center = [5.0, 0.0]
size = [1.0, 1.0, 1.0]
yaw_deg = 20.0
bottom = 0.0
[[objects]]
name = "low brick"
reflectivity = 40
[objects.shape]
kind = "box"
center = [7.5, 1.2]
size = [0.4, 0.2, 0.12]
yaw_deg = 0.0
bottom = 0.0
[mission]
start = [0.5, 0.0, 0.0]
waypoints = [[10.0, 0.0]]
speed_mps = 1.0
"#;

#[test]
fn rover_drives_around_an_obstacle_it_discovers() {
    let sc = Scenario::from_toml(SCENE, "closed_loop.rs").unwrap();
    let cfg = agent_config_for(&sc);
    let mut n_out = 0u64;
    let mut n_pts = 0u64;
    let r = run_on_the_fly(
        &sc,
        cfg,
        &RunOptions {
            seed: 3,
            max_time_s: 60.0,
        },
        &mut |_| {
            n_out += 1;
            Ok(())
        },
        &mut |v| {
            n_pts += v.new_points.len() as u64;
            Ok(())
        },
        &mut |_, _| {},
    )
    .unwrap();
    let m = &r.metrics;
    eprintln!("{}", serde_json::to_string_pretty(m).unwrap());
    assert_eq!(m.final_state, AgentState::Done, "events: {:?}", m.events);
    assert_eq!(m.waypoints_reached, 1);
    assert_eq!(m.collisions, 0, "the ground truth saw a collision");
    assert!(m.min_clearance_m > 0.0);
    assert!(m.success);
    // it had to go around: beside the box (x 4.3–5.7) the rover was off the straight line by
    // more than the box's half extent plus its own half width
    let off = r
        .trajectory
        .iter()
        .filter(|(_, p, _)| (p.x - 5.0).abs() < 0.3)
        .map(|(_, p, _)| p.y.abs())
        .fold(0.0f64, f64::max);
    assert!(
        off > 0.75,
        "passed the box only {off:.2} m off the straight line"
    );
    assert!(m.path_length_m < 16.0, "{}", m.path_length_m);
    // the map saw the box: occupied columns near it were discovered
    assert!(r
        .discovered
        .iter()
        .any(|(p, _)| (p[0] - 5.0).abs() < 0.8 && p[1].abs() < 0.8));
    assert!(m.map_updates > 100);
    assert!(n_out > 1000 && n_pts > 100_000);
    // and the figure renders
    let png = lidarnav_experiment::figure(&r).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

/// The same mission across a 6 % slope with a 12 cm brick in the way: the ground rises 0.6 m
/// over the run, so a vehicle box at a fixed height would meet the ground itself uphill. The
/// collision grids count layers from the local ground, so the rover drives up the slope and
/// still treats the brick as an obstacle.
#[test]
fn rover_climbs_a_slope_and_avoids_a_low_brick() {
    let scene = r#"
name = "slope and brick"
description = "a 6 % slope with a 12 cm brick across the straight line"
[area]
min = [-1.0, -3.0]
max = [11.0, 3.0]
[terrain]
slope = [0.06, 0.0]
roughness = 0.02
[[objects]]
name = "brick"
reflectivity = 40
[objects.shape]
kind = "box"
center = [5.0, 0.0]
size = [0.3, 0.9, 0.12]
yaw_deg = 0.0
bottom = 0.0
[mission]
start = [0.5, 0.0, 0.0]
waypoints = [[10.0, 0.0]]
speed_mps = 1.0
"#;
    let sc = Scenario::from_toml(scene, "closed_loop.rs").unwrap();
    let r = run_quiet(&sc, 5, 60.0);
    let m = &r.metrics;
    assert_eq!(m.final_state, AgentState::Done, "events: {:?}", m.events);
    assert_eq!(m.collisions, 0, "the ground truth saw a collision");
    assert!(m.success);
    // around the brick (x 4.85–5.15, |y| ≤ 0.45), not over it
    let off = r
        .trajectory
        .iter()
        .filter(|(_, p, _)| (p.x - 5.0).abs() < 0.3)
        .map(|(_, p, _)| p.y.abs())
        .fold(0.0f64, f64::max);
    assert!(
        off > 0.6,
        "passed the brick only {off:.2} m off the straight line"
    );
    // the brick is in the map as an obstacle
    assert!(r
        .discovered
        .iter()
        .any(|(p, _)| (p[0] - 5.0).abs() < 0.4 && p[1].abs() < 0.5));
}

/// The one-box mission with every fault of the batch injected while the rover drives: a 1 s
/// IMU dropout, 5 s of float RTK, 5 % LiDAR packet loss and a LiDAR clock reset. The ground
/// truth must see no collision; the rover must stop while it has no trustworthy pose, say
/// why, and still finish.
#[test]
fn rover_stays_safe_under_faults() {
    use lidarnav_sim::scenario::{Dropout, RtkMode, RtkSegment, SensorKind};
    let mut sc = Scenario::from_toml(SCENE, "closed_loop.rs").unwrap();
    sc.transport.dropouts.push(Dropout {
        sensor: SensorKind::Imu,
        start_s: 4.0,
        end_s: 5.0,
    });
    sc.sensors.rtk_schedule.push(RtkSegment {
        start_s: 6.5,
        mode: RtkMode::Float,
    });
    sc.sensors.rtk_schedule.push(RtkSegment {
        start_s: 11.5,
        mode: RtkMode::Fixed,
    });
    sc.transport.udp_loss = 0.05;
    sc.transport.lidar_clock_reset_s = Some(13.0);
    sc.validate().unwrap();
    let r = run_quiet(&sc, 11, 90.0);
    let m = &r.metrics;
    assert_eq!(m.collisions, 0, "the ground truth saw a collision");
    assert_eq!(m.final_state, AgentState::Done, "events: {:?}", m.events);
    let pose_stops = m
        .events
        .iter()
        .filter(|e| e.kind == EventKind::Stop && e.detail.contains("pose"))
        .count();
    assert!(
        pose_stops >= 2,
        "expected stops for the IMU dropout and the float RTK, events: {:?}",
        m.events
    );
    // while RTK was float the rover did not move (no fixed pose, no driving): once it had
    // braked (by 7.5 s) the true trajectory stays put until the fix returns at 11.5 s
    let during: Vec<_> = r
        .trajectory
        .iter()
        .filter(|(t, _, _)| (7.5..11.4).contains(t))
        .map(|(_, p, _)| *p)
        .collect();
    assert!(
        during.len() > 50,
        "the mission did not run through the float-RTK period ({} samples)",
        during.len()
    );
    let moved = during
        .iter()
        .map(|p| p.distance(&during[0]))
        .fold(0.0f64, f64::max);
    assert!(moved < 0.1, "moved {moved:.2} m during float RTK");
}

/// Occupied voxels of the conservative grid (layers of the vehicle box) in a run's map,
/// split by the ground truth into (on or next to a true object, false).
/// Occupied collision-grid voxels near a true object (real), far from all (false), and the
/// true objects at least 10 cm tall that have a voxel near them.
fn occupied_by_truth(r: &RunResult) -> (usize, usize, std::collections::BTreeSet<u16>) {
    use lidarnav_core::DVec3;
    use lidarnav_experiment::truth::TrueBox;
    let world = lidarnav_sim::World::new(&r.scenario);
    let prims: Vec<(u16, _)> = (1..=world.object_count() as u16)
        .flat_map(|id| world.object_prims(id).iter().map(move |p| (id, *p)))
        .collect();
    let mut seen = std::collections::BTreeSet::new();
    let a = &r.agent;
    let g = a.checker().grid();
    let res = g.resolution();
    let fallback = a.pose().map_or(0.0, |(_, p)| p.translation.z);
    let (mut real, mut false_) = (0, 0);
    for v in g.occupied() {
        let (kg, _) = a.ground_map().layer(v[0], v[1], fallback);
        let z = (f64::from(v[2] + kg) + 0.5) * res;
        let b = TrueBox {
            center: DVec3::new(
                (f64::from(v[0]) + 0.5) * res,
                (f64::from(v[1]) + 0.5) * res,
                z,
            ),
            half: DVec3::splat(res / 2.0),
            yaw: 0.0,
        };
        let near: Vec<u16> = prims
            .iter()
            .filter(|(_, p)| b.distance(p) < 0.1)
            .map(|(id, _)| *id)
            .collect();
        if near.is_empty() {
            false_ += 1;
        } else {
            real += 1;
            seen.extend(near);
        }
    }
    let tall: std::collections::BTreeSet<u16> = r
        .metrics
        .map_quality
        .objects
        .iter()
        .enumerate()
        .filter(|(_, o)| o.height_m >= 0.1)
        .map(|(i, _)| i as u16 + 1)
        .collect();
    (real, false_, seen.intersection(&tall).copied().collect())
}

/// On the rough terrain of batch world 2 (±7 cm at 0.8 m, a 2.3 % slope) the filter chain
/// labels crests as obstacles; the agent's ground band must keep many of them out of the
/// collision grid (they boxed the rover in) while the true objects stay mapped. The ground
/// truth (the simulator's shapes) tells the voxels apart.
#[test]
fn rough_ground_crests_are_not_obstacles() {
    let (sc, _) = lidarnav_experiment::batch::batch_world(2, 2).unwrap();
    let run = |band: f64| {
        let mut cfg = agent_config_for(&sc);
        cfg.safety.ground_band_m = band;
        // creep: both runs see the world from (nearly) the same place, whatever the planner
        // (whose budget is wall time) chose
        cfg.follower.cruise_speed_mps = 0.05;
        let r = run_on_the_fly(
            &sc,
            cfg,
            &RunOptions {
                seed: 2,
                max_time_s: 5.0,
            },
            &mut |_| Ok(()),
            &mut |_| Ok(()),
            &mut |_, _| {},
        )
        .unwrap();
        occupied_by_truth(&r)
    };
    let (real_band, false_band, obj_band) =
        run(lidarnav_autonomy::SafetyConfig::default().ground_band_m);
    let (real_off, false_off, obj_off) = run(0.0);
    eprintln!("with the band: {real_band} real, {false_band} false; without: {real_off} real, {false_off} false");
    assert!(
        false_off > 100,
        "the scene no longer shows false obstacles ({false_off})"
    );
    // measured at 5 s (the ground map is still sparse): 222 false with the band, 493
    // without; 272 / 289 voxels on or next to true objects (the band drops some of the
    // lowest voxels at their feet, not the objects: those are ≥ 10 cm tall)
    assert!(
        10 * false_band < 6 * false_off,
        "false obstacles: {false_band} with the band, {false_off} without"
    );
    // the objects are kept, not every voxel at their feet: since the band grows with range
    // (`SafetyConfig::ground_band_per_m`) the lowest voxels of objects more than a few metres
    // away wait until the rover is closer (at 5 s: 178 voxels on or next to objects with the
    // band, 222 without; 4 false with it, 177 without). So the check is per object, within
    // 15 m of the start: every object ≥ 10 cm there that the run without the band maps, the
    // run with it maps too. (Farther out the rings are 0.5 m apart in height: a 79 cm box 27 m
    // away is hit only at its foot by the −1° ring, a return that a 0.25° tilt cannot tell
    // from the ground; it is mapped once the rover comes closer.)
    let near_start = |id: &u16| {
        use lidarnav_sim::scenario::Shape;
        let c = match &sc.objects[usize::from(*id) - 1].shape {
            Shape::Box { center, .. }
            | Shape::Cylinder { center, .. }
            | Shape::Sphere { center, .. }
            | Shape::Table { center, .. }
            | Shape::Tree { center, .. } => *center,
        };
        (c[0] - sc.mission.start[0]).hypot(c[1] - sc.mission.start[1]) <= 15.0
    };
    eprintln!("objects ≥ 10 cm mapped: {obj_band:?} with the band, {obj_off:?} without");
    let lost: Vec<_> = obj_off
        .difference(&obj_band)
        .filter(|id| near_start(id))
        .collect();
    assert!(
        obj_off.iter().filter(|id| near_start(id)).count() >= 3,
        "too few objects near the start to judge"
    );
    assert!(
        lost.is_empty(),
        "true obstacles lost to the band: {lost:?} ({real_band} voxels with it, {real_off} without)"
    );
}

/// Low obstacles beside the route stay in the written map: a 7 cm brick and a 25 cm long
/// brick the rover drives past, at the loop's 0.2 m. While the rover approaches, the rings
/// hit a low brick only in windows of range; in between, the rays that graze over it through
/// the voxel it shares with the ground cleared it (OctoMap's rule), so the map kept whatever
/// the last window left. `MapConfig::floor_protect_m = 0` is that rule, and the run with it
/// shows the scene still reproduces the loss (else this test proves nothing).
#[test]
fn low_obstacles_stay_in_the_map() {
    let scene = r#"
name = "low obstacles"
description = "a 7 cm brick and a 25 cm long brick beside a straight route"
[area]
min = [-1.0, -4.0]
max = [15.0, 4.0]
[[objects]]
name = "low brick"
reflectivity = 45
[objects.shape]
kind = "box"
center = [6.0, 1.3]
size = [0.25, 0.12, 0.07]
yaw_deg = 35.0
[[objects]]
name = "long brick"
reflectivity = 45
[objects.shape]
kind = "box"
center = [9.5, -1.6]
size = [1.8, 0.25, 0.25]
yaw_deg = 20.0
[mission]
start = [0.5, 0.0, 0.0]
waypoints = [[14.0, 0.0]]
speed_mps = 1.0
"#;
    let sc = Scenario::from_toml(scene, "closed_loop.rs").unwrap();
    let run = |res: f64, protect: f64| {
        let mut cfg = agent_config_for(&sc);
        cfg.map.resolution_m = res;
        cfg.map.floor_protect_m = protect;
        let r = run_on_the_fly(
            &sc,
            cfg,
            &RunOptions {
                seed: 4,
                max_time_s: 40.0,
            },
            &mut |_| Ok(()),
            &mut |_| Ok(()),
            &mut |_, _| {},
        )
        .unwrap();
        assert_eq!(r.metrics.collisions, 0);
        r.metrics.map_quality
    };
    let protect = lidarnav_autonomy::MapConfig::default().floor_protect_m;
    let old = run(0.2, 0.0);
    eprintln!("OctoMap's rule: {}", serde_json::to_string(&old).unwrap());
    assert!(
        old.missed_objects > 0,
        "the scene no longer shows the loss of low obstacles"
    );
    // at 0.1 m the 7 cm brick is still lost and far rings leave ~25 false voxels (measured,
    // issue #18's note): the rule is tuned for the loop's 0.2 m so far
    let res = 0.2;
    let q = run(res, protect);
    eprintln!("{res} m: {}", serde_json::to_string(&q).unwrap());
    eprintln!(
        "false voxels {:?} at ranges {:?}",
        q.false_voxels, q.false_ranges
    );
    let missed: Vec<_> = q
        .objects
        .iter()
        .filter(|o| o.required && !o.found)
        .collect();
    assert!(missed.is_empty(), "{res} m: missing {missed:?}");
    assert!(
        q.false_in_band <= 2,
        "{res} m: {} false voxels",
        q.false_in_band
    );
    assert!(
        q.below_terrain <= 2,
        "{res} m: {} voxels below the terrain",
        q.below_terrain
    );
}
