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

criterion_group!(benches, bench);
criterion_main!(benches);
