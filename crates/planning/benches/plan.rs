//! Criterion benchmark: RRT* on the park scene at a fixed iteration count.
use criterion::{criterion_group, criterion_main, Criterion};
use lidarnav_collision::{scenes, CollisionChecker, OccupancyGrid, UnknownSpace, Vehicle};
use lidarnav_core::Pose2;
use lidarnav_planning::{plan_rrt, Bounds, Goal, RrtConfig};

fn bench(c: &mut Criterion) {
    let text = include_str!("../../../test-data/fcl/park.voxels.txt");
    let vox = scenes::parse_voxel_list(text).unwrap_or_default();
    let Ok(grid) = OccupancyGrid::from_occupied(0.2, vox, 8) else {
        return;
    };
    let Ok(checker) = CollisionChecker::new(grid, Vehicle::ROVER, UnknownSpace::Free) else {
        return;
    };
    let cfg = RrtConfig {
        time_limit: None,
        max_iterations: Some(2000),
        bounds: Some(Bounds {
            xmin: -20.0,
            xmax: 20.0,
            ymin: -20.0,
            ymax: 20.0,
        }),
        ..RrtConfig::default()
    };
    let start = Pose2::new(-9.70, 15.70, -1.52);
    let goal = Goal {
        x: 11.83,
        y: -14.67,
        radius: 0.25,
    };
    c.bench_function("rrtstar_park_2000it", |b| {
        b.iter(|| plan_rrt(&checker, start, goal, &cfg).map(|o| o.length_xy))
    });
}

criterion_group!(benches, bench, bench_revalidate);
criterion_main!(benches);

/// Revalidation of a park plan after a one-voxel map change on its middle segment.
fn bench_revalidate(c: &mut Criterion) {
    let text = include_str!("../../../test-data/fcl/park.voxels.txt");
    let vox = scenes::parse_voxel_list(text).unwrap_or_default();
    let Ok(grid) = OccupancyGrid::from_occupied(0.2, vox, 8) else {
        return;
    };
    let Ok(mut checker) = CollisionChecker::new(grid, Vehicle::ROVER, UnknownSpace::Free) else {
        return;
    };
    let cfg = RrtConfig {
        time_limit: None,
        max_iterations: Some(2000),
        bounds: Some(Bounds {
            xmin: -20.0,
            xmax: 20.0,
            ymin: -20.0,
            ymax: 20.0,
        }),
        ..RrtConfig::default()
    };
    let start = Pose2::new(-9.70, 15.70, -1.52);
    let goal = Goal {
        x: 11.83,
        y: -14.67,
        radius: 0.25,
    };
    let Ok(out) = plan_rrt(&checker, start, goal, &cfg) else {
        return;
    };
    let plan = lidarnav_planning::Plan::new(&checker, out.path);
    let s = plan.segments() / 2;
    let (a, b) = (plan.poses()[s], plan.poses()[s + 1]);
    let v = [
        (((a.x + b.x) / 2.0) / 0.2).floor() as i32,
        (((a.y + b.y) / 2.0) / 0.2).floor() as i32,
        1,
    ];
    let _ = checker.apply_changes(&[(v, Some(true))]);
    c.bench_function("revalidate_one_changed_voxel", |bch| {
        bch.iter(|| plan.revalidate(&checker, &[v]))
    });
    // a scan's worth of changes: 500 voxels along the path's middle
    let changed: Vec<_> = (0..500)
        .map(|k| [v[0] + (k % 25) - 12, v[1] + (k / 25) - 10, 1])
        .collect();
    c.bench_function("revalidate_500_changed_voxels", |bch| {
        bch.iter(|| plan.revalidate(&checker, &changed))
    });
}
