//! Criterion benchmark: discrete and continuous checks on the park scene.
use criterion::{criterion_group, criterion_main, Criterion};
use lidarnav_collision::{scenes, CollisionChecker, OccupancyGrid, UnknownSpace, Vehicle};
use lidarnav_core::Pose2;
use rand::{Rng, SeedableRng};

fn park() -> CollisionChecker {
    let text = include_str!("../../../test-data/fcl/park.voxels.txt");
    let vox = scenes::parse_voxel_list(text).unwrap_or_default();
    let grid = OccupancyGrid::from_occupied(0.2, vox, 8).unwrap_or_else(|e| panic!("{e}"));
    CollisionChecker::new(grid, Vehicle::ROVER, UnknownSpace::Free)
        .unwrap_or_else(|e| panic!("{e}"))
}

fn bench(c: &mut Criterion) {
    let checker = park();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let poses: Vec<Pose2> = (0..4096)
        .map(|_| {
            Pose2::new(
                rng.gen_range(-20.0..20.0),
                rng.gen_range(-20.0..20.0),
                rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
            )
        })
        .collect();
    c.bench_function("discrete_4096", |b| {
        b.iter(|| poses.iter().filter(|p| checker.collides(**p)).count())
    });
    c.bench_function("motion_1m_1024", |b| {
        b.iter(|| {
            poses[..1024]
                .iter()
                .filter(|p| {
                    let q = Pose2::new(p.x + 0.8, p.y + 0.6, p.yaw + 0.5);
                    checker.motion_collides(**p, q)
                })
                .count()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
