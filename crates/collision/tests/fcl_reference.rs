//! Verdicts against FCL 0.7.0 on the park scene (test-data/fcl, see PROVENANCE.md).
#![allow(clippy::unwrap_used, clippy::expect_used)]
use flate2::read::GzDecoder;
use lidarnav_collision::{scenes, CollisionChecker, OccupancyGrid, UnknownSpace, Vehicle};
use lidarnav_core::Pose2;
use std::io::Read;

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/fcl/");

fn gz(name: &str) -> String {
    let f = std::fs::File::open(format!("{DIR}{name}")).unwrap();
    let mut s = String::new();
    GzDecoder::new(f).read_to_string(&mut s).unwrap();
    s
}

fn park() -> CollisionChecker {
    let text = std::fs::read_to_string(format!("{DIR}park.voxels.txt")).unwrap();
    let vox = scenes::parse_voxel_list(&text).unwrap();
    assert_eq!(vox.len(), 4755, "voxel count of the object list header");
    let grid = OccupancyGrid::from_occupied(0.2, vox, 8).unwrap();
    CollisionChecker::new(grid, Vehicle::ROVER, UnknownSpace::Free).unwrap()
}

fn rows(text: &str) -> impl Iterator<Item = Vec<f64>> + '_ {
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            l.split_whitespace()
                .map(|v| v.parse::<f64>().unwrap())
                .collect()
        })
}

#[test]
fn discrete_matches_fcl_on_all_100000() {
    let c = park();
    let text = gz("park_small_discrete.txt.gz");
    let (mut n, mut hits, mut bad) = (0, 0, Vec::new());
    for r in rows(&text) {
        let (x, y, z, yaw, fcl) = (r[1], r[2], r[3], r[4], r[5] as u8);
        let pose = Pose2::new(x, y, yaw);
        let ours = if (z - 0.3).abs() < 1e-12 {
            c.collides(pose)
        } else {
            c.collides_at_z(pose, z)
        };
        // the generic path must agree with the projected one
        assert_eq!(ours, c.collides_at_z(pose, z), "row {}", r[0]);
        if u8::from(ours) != fcl {
            bad.push(r[0] as usize);
        }
        hits += usize::from(ours);
        n += 1;
    }
    assert_eq!(n, 100_000);
    assert!(hits > 1000, "the reference set has collisions: {hits}");
    assert!(
        bad.is_empty(),
        "{} verdicts differ, first rows {:?}",
        bad.len(),
        &bad[..bad.len().min(10)]
    );
}

#[test]
fn continuous_never_free_where_5mm_sampling_collides() {
    let c = park();
    let text = gz("park_small_continuous.txt.gz");
    let (mut n, mut ref_hits, mut extra, mut missed) = (0, 0, 0, Vec::new());
    let mut fcl10_missed = 0;
    for r in rows(&text) {
        let a = Pose2::new(r[1], r[2], r[3]);
        let b = Pose2::new(r[4], r[5], r[6]);
        let (start, end) = (r[7] as u8, r[8] as u8);
        let (v10, v005) = (r[10] as u8, r[16] as u8);
        assert_eq!(c.collides(a), start == 1, "start of row {}", r[0]);
        assert_eq!(c.collides(b), end == 1, "end of row {}", r[0]);
        let ours = c.motion_collides(a, b);
        if v005 == 1 {
            ref_hits += 1;
            if !ours {
                missed.push(r[0] as usize);
            }
            if v10 == 0 {
                fcl10_missed += 1;
            }
        } else if ours {
            extra += 1;
        }
        n += 1;
    }
    assert_eq!(n, 20_000);
    assert!(ref_hits > 1000);
    assert!(
        missed.is_empty(),
        "{} motions missed, rows {:?}",
        missed.len(),
        &missed[..missed.len().min(10)]
    );
    // collisions between 5 mm samples exist but are rare; a flood of extras would be a bug
    assert!(
        extra * 100 < ref_hits,
        "{extra} extra collisions vs {ref_hits}"
    );
    eprintln!("continuous: {ref_hits} collide at 5 mm, FCL's 10 samples miss {fcl10_missed}, we find {extra} more between samples");
}

/// park.bt read by lidarnav-octree gives exactly the voxels of OctoMap's own expansion, and
/// the FCL verdicts hold on a sample through that path too.
#[test]
fn park_bt_grid_equals_voxel_list() {
    let f = std::fs::File::open(format!("{DIR}park.bt")).unwrap();
    let tree = lidarnav_octree::OcTree::read_bt(f).unwrap();
    let g = lidarnav_collision::octomap::grid_from_octree(&tree, false, 8).unwrap();
    let text = std::fs::read_to_string(format!("{DIR}park.voxels.txt")).unwrap();
    let mut want = scenes::parse_voxel_list(&text).unwrap();
    want.sort_unstable();
    let mut got: Vec<_> = g.occupied().collect();
    got.sort_unstable();
    assert_eq!(got, want);
    let c = CollisionChecker::new(g, Vehicle::ROVER, UnknownSpace::Free).unwrap();
    let disc = gz("park_small_discrete.txt.gz");
    for r in rows(&disc).step_by(10) {
        assert_eq!(
            u8::from(c.collides(Pose2::new(r[1], r[2], r[4]))),
            r[5] as u8,
            "row {}",
            r[0]
        );
    }
}
