//! lidarnav-filters against PCL 1.13's own outputs on a real indoor scan (room_scan.pcd,
//! 112 586 points): see test-data/pcl/PROVENANCE.md.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use flate2::read::GzDecoder;
use lidarnav_filters::{
    fit_plane, statistical_outlier_removal, voxel_grid, PlaneRansacParams, RansacMode, SorParams,
    VoxelParams,
};
use std::io::{BufReader, Read};

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/pcl/");

fn read_pcd(name: &str) -> Vec<[f32; 3]> {
    let path = format!("{DIR}{name}");
    let f = std::fs::File::open(&path).unwrap();
    let cloud = if name.ends_with(".gz") {
        let r = BufReader::new(GzDecoder::new(f));
        lidarnav_cloudio::pcd::read_pcd(r, &Default::default())
            .unwrap()
            .cloud
    } else {
        lidarnav_cloudio::pcd::read_pcd(BufReader::new(f), &Default::default())
            .unwrap()
            .cloud
    };
    cloud.positions()
}

fn read_idx(name: &str) -> Vec<u32> {
    let f = std::fs::File::open(format!("{DIR}{name}")).unwrap();
    let mut s = String::new();
    GzDecoder::new(f).read_to_string(&mut s).unwrap();
    s.split_whitespace().map(|t| t.parse().unwrap()).collect()
}

fn room() -> Vec<[f32; 3]> {
    read_pcd("room_scan.pcd")
}

fn check_voxel(points: &[[f32; 3]], leaf: f32, golden: &str) -> Vec<[f32; 3]> {
    let ours = voxel_grid(points, VoxelParams::cubic(leaf)).unwrap();
    let pcl = read_pcd(golden);
    assert_eq!(ours.len(), pcl.len(), "voxel count at leaf {leaf}");
    let mut worst = 0f32;
    for (i, (a, b)) in ours.iter().zip(&pcl).enumerate() {
        for k in 0..3 {
            let d = (a[k] - b[k]).abs();
            worst = worst.max(d);
            assert!(d <= 1e-5, "voxel {i} axis {k}: ours {a:?} PCL {b:?}");
        }
    }
    eprintln!(
        "leaf {leaf}: {} voxels, worst centroid difference {worst:e} m",
        ours.len()
    );
    ours
}

#[test]
fn voxel_grid_matches_pcl_count_order_and_centroids_at_5cm() {
    check_voxel(&room(), 0.05, "room_scan__voxel_0.05.pcd.gz");
}

#[test]
fn voxel_grid_matches_pcl_at_20cm() {
    check_voxel(&room(), 0.2, "room_scan__voxel_0.2.pcd.gz");
}

#[test]
fn voxel_grid_ignores_input_order_like_pcl() {
    let mut pts = room();
    pts.reverse();
    check_voxel(&pts, 0.2, "room_scan__voxel_0.2.pcd.gz");
}

#[test]
fn sor_keeps_exactly_pcls_indices_on_the_raw_scan() {
    let kept = statistical_outlier_removal(&room(), SorParams::new(50, 0.55)).unwrap();
    let pcl = read_idx("room_scan__sor_k50_s0.55.idx.txt.gz");
    assert_eq!(kept.len(), pcl.len());
    assert_eq!(kept, pcl);
}

#[test]
fn sor_after_voxel_keeps_exactly_pcls_indices() {
    // PCL ran SOR on its own voxel output; run ours on PCL's voxel cloud so that only SOR is
    // compared, and also on our voxel output (same voxels, same order).
    for (leaf, vox, idx) in [
        (
            0.05,
            "room_scan__voxel_0.05.pcd.gz",
            "room_scan__voxel_0.05__sor_k50_s0.55.idx.txt.gz",
        ),
        (
            0.2,
            "room_scan__voxel_0.2.pcd.gz",
            "room_scan__voxel_0.2__sor_k50_s0.55.idx.txt.gz",
        ),
    ] {
        let pcl_vox = read_pcd(vox);
        let pcl_kept = read_idx(idx);
        let kept = statistical_outlier_removal(&pcl_vox, SorParams::new(50, 0.55)).unwrap();
        assert_eq!(kept, pcl_kept, "leaf {leaf}, on PCL's voxels");
        let ours = voxel_grid(&room(), VoxelParams::cubic(leaf)).unwrap();
        let kept = statistical_outlier_removal(&ours, SorParams::new(50, 0.55)).unwrap();
        assert_eq!(kept, pcl_kept, "leaf {leaf}, on our voxels");
    }
}

fn check_ransac(eps: f64, golden: &str, mode: RansacMode) {
    let pts = room();
    let mut p = PlaneRansacParams::horizontal(0.3, eps, 1000);
    p.mode = mode;
    let fit = fit_plane(&pts, &p).unwrap().expect("a plane");
    let pcl = read_idx(golden);
    assert_eq!(fit.inliers.len(), pcl.len(), "eps {eps} {mode:?}");
    assert_eq!(fit.inliers, pcl, "eps {eps} {mode:?}");
}

#[test]
fn perpendicular_plane_ransac_inliers_identical_to_pcl_pcl_mode() {
    check_ransac(
        0.05,
        "room_scan__sacperp_d0.3_e0.05.idx.txt.gz",
        RansacMode::Pcl,
    );
}

#[test]
fn perpendicular_plane_ransac_inliers_identical_to_pcl_fast_mode() {
    for (eps, g) in [
        (0.05, "room_scan__sacperp_d0.3_e0.05.idx.txt.gz"),
        (0.1, "room_scan__sacperp_d0.3_e0.1.idx.txt.gz"),
        (0.3, "room_scan__sacperp_d0.3_e0.3.idx.txt.gz"),
    ] {
        check_ransac(eps, g, RansacMode::Fast);
    }
}

#[test]
fn plain_plane_ransac_inliers_identical_to_pcl() {
    // eps 0 disables the angle test: SACMODEL_PLANE (PCL picks a wall here).
    check_ransac(0.0, "room_scan__sacplane_d0.3.idx.txt.gz", RansacMode::Fast);
    check_ransac(0.0, "room_scan__sacplane_d0.3.idx.txt.gz", RansacMode::Pcl);
}
