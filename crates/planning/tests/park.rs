//! Planning on the park scene against the OMPL reference pairs (test-data/planning).
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_collision::{scenes, CollisionChecker, OccupancyGrid, UnknownSpace, Vehicle};
use lidarnav_core::Pose2;
use lidarnav_planning::reference::DiskGrid;
use lidarnav_planning::rrt::{dubins_free, Neighbours};
use lidarnav_planning::simple::{plan_simple, voxel_obstacles, Obstacle, SimpleConfig};
use lidarnav_planning::{
    plan_rrt, Bounds, Connection, Goal, Plan, PlanError, RrtConfig, Sampling, Validity,
};

const FCL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/fcl/");
const PLAN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/planning/");
const B: Bounds = Bounds {
    xmin: -20.0,
    xmax: 20.0,
    ymin: -20.0,
    ymax: 20.0,
};

fn park() -> CollisionChecker {
    let text = std::fs::read_to_string(format!("{FCL}park.voxels.txt")).unwrap();
    let vox = scenes::parse_voxel_list(&text).unwrap();
    let grid = OccupancyGrid::from_occupied(0.2, vox, 8).unwrap();
    CollisionChecker::new(grid, Vehicle::ROVER, UnknownSpace::Free).unwrap()
}

struct Pair {
    start: Pose2,
    goal: Goal,
    lcirc_region: f64,
    lcirc: f64,
}

fn pairs() -> Vec<Pair> {
    std::fs::read_to_string(format!("{PLAN}park_pairs.txt"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let f: Vec<f64> = l
                .split_whitespace()
                .skip(2)
                .map(|v| v.parse().unwrap())
                .collect();
            Pair {
                start: Pose2::new(f[0], f[1], f[2]),
                goal: Goal {
                    x: f[3],
                    y: f[4],
                    radius: 0.25,
                },
                lcirc: f[7],
                lcirc_region: f[9],
            }
        })
        .collect()
}

fn cfg(iters: usize, seed: u64) -> RrtConfig {
    RrtConfig {
        time_limit: None,
        max_iterations: Some(iters),
        seed,
        bounds: Some(B),
        ..RrtConfig::default()
    }
}

fn assert_valid(c: &CollisionChecker, path: &[Pose2], start: Pose2, goal: &Goal) {
    assert_eq!(path[0], start);
    assert!(
        goal.contains(path.last().unwrap()),
        "path ends outside the goal disk"
    );
    for w in path.windows(2) {
        assert!(!c.motion_collides(w[0], w[1]), "segment {:?} collides", w);
    }
}

#[test]
fn rrtstar_solves_park_pairs_near_reference() {
    let c = park();
    let ps = pairs();
    let mut ratios = Vec::new();
    for (k, p) in ps.iter().enumerate().step_by(4) {
        let out = plan_rrt(&c, p.start, p.goal, &cfg(3000, k as u64)).unwrap();
        assert_valid(&c, &out.path, p.start, &p.goal);
        // no path beats the straight line to the disk
        let straight = (p.goal.x - p.start.x).hypot(p.goal.y - p.start.y) - p.goal.radius;
        assert!(out.length_xy >= straight - 1e-9);
        ratios.push(out.length_xy / p.lcirc_region);
    }
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    assert!(median <= 1.05, "median ratio {median} ({ratios:?})");
}

#[test]
fn deterministic_for_a_seed() {
    let c = park();
    let p = &pairs()[3];
    let a = plan_rrt(&c, p.start, p.goal, &cfg(1500, 7)).unwrap();
    let b = plan_rrt(&c, p.start, p.goal, &cfg(1500, 7)).unwrap();
    assert_eq!(a.path, b.path);
    assert_eq!(a.stats.iterations, b.stats.iterations);
    assert_eq!(a.stats.motion_checks, b.stats.motion_checks);
    let k = RrtConfig {
        neighbours: Neighbours::KNearest,
        sampling: Sampling::Uniform,
        ..cfg(1500, 7)
    };
    let o = plan_rrt(&c, p.start, p.goal, &k).unwrap();
    assert_valid(&c, &o.path, p.start, &p.goal);
}

#[test]
fn time_limit_is_respected() {
    let c = park();
    let p = &pairs()[0];
    let t = std::time::Instant::now();
    let cfg = RrtConfig {
        time_limit: Some(0.2),
        bounds: Some(B),
        ..RrtConfig::default()
    };
    let out = plan_rrt(&c, p.start, p.goal, &cfg).unwrap();
    assert!(t.elapsed().as_secs_f64() < 0.5, "{:?}", t.elapsed());
    assert_valid(&c, &out.path, p.start, &p.goal);
}

#[test]
fn unsolved_time_limit_searches_on_and_stops_at_the_first_solution() {
    let c = park();
    let p = &pairs()[0];
    // a refinement limit that ends before the first iteration: alone, it finds nothing
    let short = RrtConfig {
        time_limit: Some(1e-9),
        max_iterations: Some(100_000),
        bounds: Some(B),
        ..RrtConfig::default()
    };
    assert!(matches!(
        plan_rrt(&c, p.start, p.goal, &short),
        Err(PlanError::NoPath { .. })
    ));
    // with a long limit while unsolved it searches on, and stops at its first solution
    let cfg = RrtConfig {
        time_limit_unsolved: Some(60.0),
        ..short.clone()
    };
    let out = plan_rrt(&c, p.start, p.goal, &cfg).unwrap();
    assert_valid(&c, &out.path, p.start, &p.goal);
    let first = out.stats.iterations_first_solution.unwrap();
    assert_eq!(out.stats.iterations, first);
    // an unsolved limit shorter than the time limit is a configuration error
    let bad = RrtConfig {
        time_limit: Some(0.5),
        time_limit_unsolved: Some(0.1),
        ..short
    };
    assert!(matches!(
        plan_rrt(&c, p.start, p.goal, &bad),
        Err(PlanError::BadConfig(_))
    ));
}

#[test]
fn clear_errors_for_blocked_start_goal_and_no_path() {
    let c = park();
    // inside the trash bin at (3.1, 2.1)
    let bin = Pose2::new(3.1, 2.1, 0.0);
    let free = Pose2::new(0.0, 0.0, 0.0);
    let g = Goal {
        x: 5.0,
        y: 5.0,
        radius: 0.25,
    };
    assert!(matches!(
        plan_rrt(&c, bin, g, &cfg(500, 1)),
        Err(PlanError::StartInCollision(_))
    ));
    let gb = Goal {
        x: 3.1,
        y: 2.1,
        radius: 0.05,
    };
    assert!(matches!(
        plan_rrt(&c, free, gb, &cfg(500, 1)),
        Err(PlanError::GoalInCollision(_))
    ));
    // a walled-in goal: a ring of voxels around (10, 10)
    let mut vox = Vec::new();
    for i in 40..=60 {
        for k in 0..5 {
            vox.extend([[i, 40, k], [i, 60, k], [40, i, k], [60, i, k]]);
        }
    }
    let grid = OccupancyGrid::from_occupied(0.2, vox, 8).unwrap();
    let walled = CollisionChecker::new(grid, Vehicle::ROVER, UnknownSpace::Free).unwrap();
    let inside = Goal {
        x: 10.0,
        y: 10.0,
        radius: 0.25,
    };
    let e = plan_rrt(&walled, free, inside, &cfg(800, 1)).unwrap_err();
    assert!(
        matches!(
            e,
            PlanError::NoPath {
                iterations: 800,
                ..
            }
        ),
        "{e}"
    );
    let t = std::time::Instant::now();
    let timed = RrtConfig {
        time_limit: Some(0.1),
        bounds: Some(B),
        ..RrtConfig::default()
    };
    assert!(matches!(
        plan_rrt(&walled, free, inside, &timed),
        Err(PlanError::NoPath { .. })
    ));
    assert!(t.elapsed().as_secs_f64() < 0.5);
    assert!(matches!(
        plan_rrt(
            &c,
            free,
            Goal {
                x: 30.0,
                y: 0.0,
                radius: 0.25
            },
            &cfg(10, 1)
        ),
        Err(PlanError::OutOfBounds { .. })
    ));
    assert!(matches!(
        plan_rrt(
            &c,
            free,
            g,
            &RrtConfig {
                goal_bias: 2.0,
                ..cfg(10, 1)
            }
        ),
        Err(PlanError::BadConfig(_))
    ));
}

#[test]
fn dubins_paths_are_drivable_and_free() {
    let c = park();
    let p = &pairs()[1];
    let r = 0.32 / 30f64.to_radians().tan();
    let cfg = RrtConfig {
        connection: Connection::Dubins { radius: r },
        ..cfg(1500, 3)
    };
    let out = plan_rrt(&c, p.start, p.goal, &cfg).unwrap();
    assert_eq!(out.vertices[0], p.start);
    assert!(p.goal.contains(out.vertices.last().unwrap()));
    for w in out.vertices.windows(2) {
        let d = lidarnav_planning::dubins::shortest(w[0], w[1], r).unwrap();
        assert!(dubins_free(&c, &d));
    }
    // curvature of the sampled path never exceeds 1/r (heading change per arc length)
    for w in out.path.windows(2) {
        let ds = w[0].distance(&w[1]);
        let dh = lidarnav_core::geom::wrap_angle(w[1].yaw - w[0].yaw).abs();
        // a chord ds of a circle of radius r subtends at most 2·asin(ds / 2r)
        assert!(
            dh <= 2.0 * (ds / (2.0 * r)).min(1.0).asin() + 1e-9,
            "turn {dh} over {ds}"
        );
    }
}

#[test]
fn incremental_revalidation_finds_the_broken_segment() {
    let mut c = park();
    let p = &pairs()[2];
    let out = plan_rrt(&c, p.start, p.goal, &cfg(2000, 5)).unwrap();
    let plan = Plan::new(&c, out.path.clone());
    assert_eq!(plan.validate_all(&c), Validity::Valid);
    // a far-away change leaves it valid
    let far = [[-90, -90, 1]];
    let (min, _) = c.grid().bounds();
    let far = if c.grid().contains(far[0]) {
        far
    } else {
        [[min[0], min[1], 1]]
    };
    c.apply_changes(&[(far[0], Some(true))]).unwrap();
    assert_eq!(plan.revalidate(&c, &far), Validity::Valid);
    // drop a voxel on the middle of segment s
    let s = plan.segments() / 2;
    let (a, b) = (plan.poses()[s], plan.poses()[s + 1]);
    let m = ((a.x + b.x) / 2.0, (a.y + b.y) / 2.0);
    let v = [(m.0 / 0.2).floor() as i32, (m.1 / 0.2).floor() as i32, 1];
    c.apply_changes(&[(v, Some(true))]).unwrap();
    let t = std::time::Instant::now();
    let got = plan.revalidate(&c, &[v]);
    let took = t.elapsed();
    // the independent full check agrees on the first bad segment
    assert_eq!(got, plan.validate_all(&c));
    assert!(matches!(got, Validity::Invalid { first_bad_segment } if first_bad_segment <= s));
    assert!(took.as_secs_f64() < 0.01, "{took:?}");
    let repaired = plan.repair(&c, p.start, p.goal, &cfg(2000, 6)).unwrap();
    assert_eq!(repaired.validate_all(&c), Validity::Valid);
    assert!(p.goal.contains(repaired.poses().last().unwrap()));
}

#[test]
fn simple_planner_on_objects_and_on_voxels() {
    let c = park();
    let v = Vehicle::ROVER;
    // the park's analytic objects: lamp posts and bins as cylinders, the rest as blocks
    let objs: Vec<Obstacle> = std::fs::read_to_string(format!("{FCL}park.objects.txt"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let n: Vec<f64> = f[1..].iter().map(|v| v.parse().unwrap()).collect();
            let (cx, cy, sx, sy, z0, z1, yaw) = (n[0], n[1], n[2], n[3], n[4], n[5], n[6]);
            if f[0] == "lamp_post" || f[0] == "trash_bin" || f[0] == "tree_trunk" {
                Obstacle::Cylinder {
                    x: cx,
                    y: cy,
                    radius: sx.hypot(sy) / 2.0,
                    z0,
                    z1,
                }
            } else {
                // rotated blocks by their bounding box
                let (s, co) = yaw.sin_cos();
                let hx = (co * sx).abs() / 2.0 + (s * sy).abs() / 2.0;
                let hy = (s * sx).abs() / 2.0 + (co * sy).abs() / 2.0;
                Obstacle::Block {
                    min: [cx - hx, cy - hy, z0],
                    max: [cx + hx, cy + hy, z1],
                }
            }
        })
        .collect();
    assert_eq!(objs.len(), 23);
    let start = Pose2::new(-1.5, -9.55, 0.0);
    let path = plan_simple(
        &objs,
        &v,
        start,
        (13.5, -9.55),
        &SimpleConfig::default(),
        Some(&c),
    )
    .unwrap();
    assert!(path.len() > 2, "the line crosses the benches");
    for w in path.windows(2) {
        assert!(!c.motion_collides(w[0], w[1]));
    }
    // the same job among the thousands of voxels: a path or a clear "gave up", never a hang
    let vox = voxel_obstacles(c.grid(), &v);
    assert!(vox.len() > 1000);
    match plan_simple(
        &vox,
        &v,
        start,
        (13.5, -9.55),
        &SimpleConfig::default(),
        Some(&c),
    ) {
        Ok(p) => p
            .windows(2)
            .for_each(|w| assert!(!c.motion_collides(w[0], w[1]))),
        Err(PlanError::GaveUp(why)) => assert!(!why.is_empty()),
        Err(e) => panic!("unexpected {e}"),
    }
    assert!(matches!(
        plan_simple(
            &objs,
            &v,
            Pose2::new(3.1, 2.1, 0.0),
            (5.0, 5.0),
            &SimpleConfig::default(),
            None
        ),
        Err(PlanError::StartInCollision(_))
    ));
}

#[test]
fn theta_star_reference_matches_ompl_reference_lengths() {
    let c = park();
    let ps = pairs();
    let g = DiskGrid::new(&c, B, 0.25, 0.05);
    for p in ps.iter().take(2) {
        let l = g
            .shortest((p.start.x, p.start.y), (p.goal.x, p.goal.y))
            .unwrap();
        assert!((l - p.lcirc).abs() / p.lcirc < 0.01, "{l} vs {}", p.lcirc);
    }
}
