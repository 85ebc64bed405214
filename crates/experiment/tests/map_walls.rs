//! Walls the rover has in view are mapped without holes: issue #18's corridor (a 1.0 m
//! corridor between two 60 cm walls the rover drives through), judged by the planner's own
//! rule (unknown space is free) on the written map.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_collision::octomap::grid_from_octree;
use lidarnav_collision::{CollisionChecker, UnknownSpace, Vehicle};
use lidarnav_core::Pose2;
use lidarnav_experiment::{agent_config_for, run_on_the_fly, RunOptions, RunResult};
use lidarnav_octree::OcTree;
use lidarnav_sim::Scenario;

/// Two 7 m walls, 0.2 m thick and 0.6 m tall, 1.0 m apart (inner faces at y = ±0.5), from
/// x = 4 to 11; the rover starts 3.5 m before the entrance and drives through to x = 14.
const CORRIDOR: &str = r#"
name = "corridor"
description = "a 1.0 m corridor between two 60 cm walls"
[area]
min = [-1.0, -4.0]
max = [15.0, 4.0]
[[objects]]
name = "left wall"
reflectivity = 40
[objects.shape]
kind = "box"
center = [7.5, 0.6]
size = [7.0, 0.2, 0.6]
yaw_deg = 0.0
[[objects]]
name = "right wall"
reflectivity = 40
[objects.shape]
kind = "box"
center = [7.5, -0.6]
size = [7.0, 0.2, 0.6]
yaw_deg = 0.0
[mission]
start = [0.5, 0.0, 0.0]
waypoints = [[14.0, 0.0]]
speed_mps = 1.0
"#;

/// The holes in the walls of `tree` a rover 0.3 m wide could be planned through, seen from
/// `from` (x, y) at 1–8 m: positions along each wall's centre line (x from 4 to 11, every
/// 5 cm, y = ±0.6) where the project's rover box (0.4 × 0.3 m, from 6 cm above the flat
/// ground to 0.6 m, no margin) placed across the wall (yaw 90°: 0.3 m along it) touches no
/// occupied voxel, with unknown space free as the planner takes it. `from = None`: the whole
/// walls. Returns (y of the wall, x) of every hole position.
fn holes(tree: &OcTree, from: Option<[f64; 2]>) -> Vec<(f64, f64)> {
    let grid = grid_from_octree(tree, false, 4).unwrap();
    let v = Vehicle::new(0.4, 0.3, 0.54).unwrap().at_z(0.06 + 0.27);
    let c = CollisionChecker::new(grid, v, UnknownSpace::Free).unwrap();
    let mut out = Vec::new();
    for y in [0.6f64, -0.6] {
        for i in 0..=140 {
            let x = 4.0 + f64::from(i) * 0.05;
            if let Some(f) = from {
                let d = (x - f[0]).hypot(y.signum() * 0.5 - f[1]);
                if !(1.0..=8.0).contains(&d) {
                    continue;
                }
            }
            if !c.collides(Pose2::new(x, y, std::f64::consts::FRAC_PI_2)) {
                out.push((y, x));
            }
        }
    }
    out
}

/// What a run left: the hole positions of the final map, and those seen during the drive
/// (every second, the walls at 1–8 m from the rover), as (time, y, x).
struct Holes {
    at_end: Vec<(f64, f64)>,
    during: Vec<(f64, f64, f64)>,
    result: RunResult,
}

fn run(sc: &Scenario, seed: u64) -> Holes {
    let cfg = agent_config_for(sc);
    let mut during = Vec::new();
    // from the first map on (the agent is ready after its 1.5 s initialisation)
    let mut next = 3.0;
    let result = run_on_the_fly(
        sc,
        cfg,
        &RunOptions {
            seed,
            max_time_s: 45.0,
        },
        &mut |_| Ok(()),
        &mut |v| {
            if v.t >= next {
                next += 1.0;
                let p = v.true_pose.translation;
                for (y, x) in holes(v.agent.tree(), Some([p.x, p.y])) {
                    during.push((v.t, y, x));
                }
            }
            Ok(())
        },
        &mut |_, _| {},
    )
    .unwrap();
    Holes {
        at_end: holes(result.agent.tree(), None),
        during,
        result,
    }
}

/// The hole positions seen during a drive, per second: (time, count).
fn per_second(h: &Holes) -> Vec<(f64, usize)> {
    let mut out: Vec<(f64, usize)> = Vec::new();
    for &(t, _, _) in &h.during {
        match out.last_mut() {
            Some(l) if l.0 == t => l.1 += 1,
            _ => out.push((t, 1)),
        }
    }
    out
}

/// Issue #18's corridor, the written map: after the drive both walls are mapped without a hole
/// a 0.3 m rover could be planned through over their whole length, and nothing was touched.
#[test]
fn corridor_walls_are_mapped_without_holes() {
    let sc = Scenario::from_toml(CORRIDOR, "map_walls.rs").unwrap();
    let h = run(&sc, 6);
    let m = &h.result.metrics;
    eprintln!("{}", serde_json::to_string(&m.map_quality).unwrap());
    eprintln!(
        "final state {:?}; holes during the drive (s, positions) {:?}",
        m.final_state,
        per_second(&h)
    );
    assert_eq!(m.collisions, 0, "the ground truth saw a collision");
    assert!(
        h.at_end.is_empty(),
        "holes in the written map (wall y, x): {:?}",
        h.at_end
    );
    assert_eq!(m.map_quality.missed_objects, 0);
}

/// The same corridor while the rover drives towards it: every second, the walls at 1–8 m from
/// the rover must have no hole either. **Open (#18)**: at 3–6 s, 52–84 of the 282 positions
/// are holes (the walls' floor voxels seen free by ground returns at their foot, the layers
/// above still unknown), because the loop's outlier removal (k = 10, 1.0 σ, global
/// statistics) drops the sparse returns of a wall seen at a grazing angle 4–8 m away. Without
/// the outlier removal 5 positions remain, but the far rings' stray returns make 49 false
/// voxels instead of 12 (σ multiplier 3.0: 34 holes, 48 false; 2.0: 142 holes, 25 false).
/// Outlier removal after the ground segmentation (obstacle points only) gives 0 holes and 12
/// false voxels, but loses the 7 cm brick of `low_obstacles_stay_in_the_map` (BENCHMARKS.md).
#[test]
#[ignore = "open part of issue #18: walls 4–8 m away have holes while the rover approaches"]
fn corridor_walls_have_no_holes_while_the_rover_approaches() {
    let sc = Scenario::from_toml(CORRIDOR, "map_walls.rs").unwrap();
    let h = run(&sc, 6);
    let during = per_second(&h);
    assert!(during.is_empty(), "holes (s, positions): {during:?}");
}
