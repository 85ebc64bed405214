//! Car-like RRT*: Reeds–Shepp and Dubins connections on the park scene and in a dead end.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_collision::{scenes, CollisionChecker, OccupancyGrid, UnknownSpace, Vehicle};
use lidarnav_core::geom::wrap_angle;
use lidarnav_core::Pose2;
use lidarnav_planning::rrt::{curve_arcs, rs_free};
use lidarnav_planning::{plan_rrt, reeds_shepp, Bounds, Connection, Goal, PlanError, RrtConfig};

const FCL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/fcl/");
const R: f64 = 0.554_256_258_422_040_7; // 0.32 m / tan 30°

fn cfg(iters: usize, seed: u64, connection: Connection, bounds: Bounds) -> RrtConfig {
    RrtConfig {
        time_limit: None,
        max_iterations: Some(iters),
        seed,
        bounds: Some(bounds),
        connection,
        ..RrtConfig::default()
    }
}

/// Every arc of a curve run is free, the arcs join up end to start, and the curvature is
/// within 1/r.
fn assert_drivable(c: &CollisionChecker, vertices: &[Pose2], conn: Connection) {
    let arcs = curve_arcs(vertices, conn, 0.05);
    assert!(!arcs.is_empty());
    assert!(arcs[0].from.distance(&vertices[0]) < 1e-9);
    for w in arcs.windows(2) {
        let e = w[0].end();
        assert!(e.distance(&w[1].from) < 1e-6, "a gap between arcs");
        assert!(wrap_angle(e.yaw - w[1].from.yaw).abs() < 1e-6);
    }
    for a in &arcs {
        assert!(a.curvature.abs() <= 1.0 / R + 1e-9);
        assert!(a.length.abs() <= 0.05 + 1e-9);
        assert!(!c.arc_collides(a), "arc {a:?} collides");
    }
    let last = arcs.last().unwrap().end();
    assert!(last.distance(vertices.last().unwrap()) < 1e-6);
}

#[test]
fn reeds_shepp_on_park_is_free_and_drivable() {
    let text = std::fs::read_to_string(format!("{FCL}park.voxels.txt")).unwrap();
    let vox = scenes::parse_voxel_list(&text).unwrap();
    let grid = OccupancyGrid::from_occupied(0.2, vox, 8).unwrap();
    let c = CollisionChecker::new(grid, Vehicle::ROVER, UnknownSpace::Free).unwrap();
    let b = Bounds {
        xmin: -20.0,
        xmax: 20.0,
        ymin: -20.0,
        ymax: 20.0,
    };
    let start = Pose2::new(-8.0, -8.0, 0.0);
    let goal = Goal {
        x: 8.0,
        y: 6.0,
        radius: 0.25,
    };
    assert!(!c.collides(start));
    let conn = Connection::ReedsShepp {
        radius: R,
        reverse_weight: 1.0,
    };
    let out = plan_rrt(&c, start, goal, &cfg(800, 3, conn, b)).unwrap();
    assert_eq!(out.vertices[0], start);
    assert!(goal.contains(out.vertices.last().unwrap()));
    for w in out.vertices.windows(2) {
        assert!(rs_free(&c, &reeds_shepp::shortest(w[0], w[1], R).unwrap()));
    }
    assert_drivable(&c, &out.vertices, conn);
    // the sampled path follows the curves: never shorter than the straight line
    assert!(out.length_xy >= start.distance(&Pose2::new(goal.x, goal.y, 0.0)) - goal.radius);
}

/// A corridor 1.0 m wide and 4.2 m deep, closed at its end, the rover deep inside facing the
/// end wall, the goal outside behind it: no forward curve turns round in it, Reeds–Shepp
/// backs out.
fn dead_end() -> CollisionChecker {
    let mut vox = Vec::new();
    for k in 0..4 {
        for i in 0..=21 {
            vox.push([i, -3, k]);
            vox.push([i, 3, k]);
        }
        for j in -3..=3 {
            vox.push([21, j, k]);
        }
    }
    let grid = OccupancyGrid::from_occupied(0.2, vox, 8).unwrap();
    CollisionChecker::new(grid, Vehicle::ROVER, UnknownSpace::Free).unwrap()
}

#[test]
fn reeds_shepp_backs_out_of_a_dead_end_where_dubins_cannot_turn() {
    let c = dead_end();
    let b = Bounds {
        xmin: -4.0,
        xmax: 6.0,
        ymin: -4.0,
        ymax: 4.0,
    };
    let start = Pose2::new(3.5, 0.1, 0.0);
    let goal = Goal {
        x: -2.0,
        y: 0.1,
        radius: 0.25,
    };
    assert!(!c.collides(start));
    let rs = Connection::ReedsShepp {
        radius: R,
        reverse_weight: 1.0,
    };
    let out = plan_rrt(&c, start, goal, &cfg(1500, 1, rs, b)).unwrap();
    assert_drivable(&c, &out.vertices, rs);
    let arcs = curve_arcs(&out.vertices, rs, 0.05);
    let reverse: f64 = arcs
        .iter()
        .filter(|a| a.length < 0.0)
        .map(|a| -a.length)
        .sum();
    assert!(reverse > 3.0, "backs out: {reverse} m in reverse");
    // it drives about the straight way out, not a detour
    assert!(out.length_xy < 1.3 * 5.5, "{} m", out.length_xy);
    // reverse costing twice as much: the only way out is still backwards
    let rs2 = Connection::ReedsShepp {
        radius: R,
        reverse_weight: 2.0,
    };
    let out2 = plan_rrt(&c, start, goal, &cfg(1500, 1, rs2, b)).unwrap();
    assert_drivable(&c, &out2.vertices, rs2);
    let bad = Connection::ReedsShepp {
        radius: R,
        reverse_weight: 0.5,
    };
    assert!(matches!(
        plan_rrt(&c, start, goal, &cfg(10, 1, bad, b)),
        Err(PlanError::BadConfig(_))
    ));
    let du = Connection::Dubins { radius: R };
    match plan_rrt(&c, start, goal, &cfg(1500, 1, du, b)) {
        Err(PlanError::NoPath { .. }) => {}
        other => panic!("a forward car cannot turn round in 1 m: {other:?}"),
    }
}

#[test]
fn arc_plans_are_revalidated_as_arcs_and_split_at_cusps() {
    let mut c = dead_end();
    let start = Pose2::new(3.5, 0.1, 0.0);
    // out in reverse, then forward away: one cusp
    let via = Pose2::new(-1.0, 0.1, 0.0);
    let end = Pose2::new(-1.0, 2.0, std::f64::consts::FRAC_PI_2);
    let rs = Connection::ReedsShepp {
        radius: R,
        reverse_weight: 1.0,
    };
    let arcs = curve_arcs(&[start, via, end], rs, 0.1);
    let plan = lidarnav_planning::Plan::from_arcs(&c, arcs.clone());
    assert_eq!(plan.segments(), arcs.len());
    assert_eq!(plan.validate_all(&c), lidarnav_planning::Validity::Valid);
    let (lo, hi, rev) = plan.stretch(0);
    assert!(lo == 0 && rev && plan.reverse(hi - 1) && !plan.reverse(hi));
    let (lo2, hi2, rev2) = plan.stretch(hi);
    assert!(lo2 == hi && hi2 == plan.segments() && !rev2);
    // a voxel on the reverse stretch, 2 m behind the start: that arc is the first bad one
    let v = [(2.5f64 / 0.2).floor() as i32, 0, 1];
    c.apply_changes(&[(v, Some(true))]).unwrap();
    match plan.revalidate(&c, &[v]) {
        lidarnav_planning::Validity::Invalid { first_bad_segment } => {
            let a = arcs[first_bad_segment];
            assert!(a.length < 0.0 && a.from.x > 2.3 && a.from.x < 3.2, "{a:?}");
        }
        other => panic!("{other:?}"),
    }
}
