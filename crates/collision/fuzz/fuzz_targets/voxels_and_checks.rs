//! Any text: the voxel-list parser never panics; whatever parses builds a grid (or a typed
//! error), and checks at poses taken from the input never panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use lidarnav_collision::{scenes, CollisionChecker, OccupancyGrid, UnknownSpace, Vehicle};
use lidarnav_core::Pose2;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(vox) = scenes::parse_voxel_list(text) else { return };
    let vox: Vec<_> = vox.into_iter().take(2000).map(|v| v.map(|c| c.clamp(-200, 200))).collect();
    let Ok(grid) = OccupancyGrid::from_occupied(0.2, vox, 2) else { return };
    for unknown in [UnknownSpace::Free, UnknownSpace::Occupied] {
        let Ok(c) = CollisionChecker::new(grid.clone(), Vehicle::ROVER, unknown) else { return };
        let f = |i: usize| data.get(i).map_or(0.0, |b| f64::from(*b) / 8.0 - 16.0);
        let a = Pose2::new(f(0), f(1), f(2));
        let b = Pose2::new(f(3), f(4), f(5));
        let _ = c.collides(a);
        let _ = c.motion_collides(a, b);
        let _ = c.clearance(a, 3.0);
        let _ = c.collides(Pose2::new(f64::NAN, 0.0, 0.0));
    }
});
