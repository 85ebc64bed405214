//! park.bt (FCL's prepared 0.2 m map) read against FCL's own voxel list.
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;
use lidarnav_octree::{OcTree, OcTreeKey};
use std::collections::BTreeSet;

fn reference_voxels() -> BTreeSet<(i32, i32, i32)> {
    let txt = String::from_utf8(common::read("park.voxels.txt")).unwrap();
    txt.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let v: Vec<i32> = l.split_whitespace().map(|t| t.parse().unwrap()).collect();
            (v[0], v[1], v[2])
        })
        .collect()
}

#[test]
fn park_occupied_voxels_match_reference() {
    let tree = OcTree::read_bt(&common::read("park.bt")[..]).unwrap();
    assert!((tree.resolution() - 0.2).abs() < 1e-12);
    let mut ours = BTreeSet::new();
    for leaf in tree.occupied_leaves() {
        let s = leaf.span() as i32;
        let k = leaf.min_key.0.map(|c| i32::from(c) - 32768);
        for dx in 0..s {
            for dy in 0..s {
                for dz in 0..s {
                    ours.insert((k[0] + dx, k[1] + dy, k[2] + dz));
                }
            }
        }
    }
    let reference = reference_voxels();
    assert_eq!(ours.len(), reference.len());
    assert!(ours == reference, "occupied voxel sets differ");
}

#[test]
fn park_point_queries_agree_with_voxel_list() {
    let tree = OcTree::read_bt(&common::read("park.bt")[..]).unwrap();
    let reference = reference_voxels();
    for &(i, j, k) in reference.iter().step_by(7) {
        // voxel centre
        let p = [
            (i as f32 + 0.5) * 0.2,
            (j as f32 + 0.5) * 0.2,
            (k as f32 + 0.5) * 0.2,
        ];
        assert_eq!(tree.is_occupied_at(p), Some(true), "voxel {i} {j} {k}");
        let key = OcTreeKey::new((i + 32768) as u16, (j + 32768) as u16, (k + 32768) as u16);
        let n = tree.search(key).unwrap();
        assert!(tree.is_occupied(&n));
        assert!(n.log_odds >= tree.params().occ_thres);
    }
    // a voxel well above the park canopy is unknown
    assert_eq!(tree.is_occupied_at([0.1, 0.1, 500.0]), None);
}

#[test]
fn park_rewrites_byte_identical() {
    let raw = common::read("park.bt");
    let mut tree = OcTree::read_bt(&raw[..]).unwrap();
    let mut out = Vec::new();
    tree.write_bt(&mut out).unwrap();
    common::assert_bytes_eq(&out, &raw, "park.bt rewritten");
}
