//! Arbitrary points (any f32 bit patterns: NaN, inf, huge) and parameters through every filter:
//! no panic, and the basic output invariants hold.
#![no_main]
use libfuzzer_sys::fuzz_target;
use lidarnav_filters::ground::{GroundMethod, GroundParams, GroundSegmenter};
use lidarnav_filters::{
    fit_plane, OutlierRemoval, PlaneRansacParams, SorParams, VoxelGrid, VoxelParams,
};

fuzz_target!(|data: &[u8]| {
    if data.len() < 8 {
        return;
    }
    let leaf = f32::from_le_bytes([data[0], data[1], data[2], data[3]]);
    let k = (data[4] % 16) as usize + 1;
    let pts: Vec<[f32; 3]> = data[8..]
        .chunks_exact(12)
        .map(|c| {
            let f = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
            [f(0), f(4), f(8)]
        })
        .collect();
    if let Ok(mut vg) = VoxelGrid::new(VoxelParams::cubic(leaf)) {
        let mut out = Vec::new();
        let st = vg.filter_positions(&pts, &mut out);
        assert!(out.len() <= pts.len() - st.non_finite);
    }
    if let Ok(mut sor) = OutlierRemoval::new(SorParams::new(k, 0.5)) {
        let mut kept = Vec::new();
        if sor.filter_indices(&pts, &mut kept).is_ok() {
            assert!(kept.windows(2).all(|w| w[0] < w[1]));
        }
    }
    let p = PlaneRansacParams::horizontal(0.1, (data[5] as f64) / 255.0, 20);
    if let Ok(Some(f)) = fit_plane(&pts, &p) {
        assert!(f.inliers.iter().all(|&i| (i as usize) < pts.len()));
    }
    for method in [GroundMethod::Local, GroundMethod::Ransac] {
        let gp = GroundParams {
            method,
            ..Default::default()
        };
        if let Ok(mut g) = GroundSegmenter::new(gp) {
            let mut lab = Vec::new();
            let _ = g.segment(&pts, &mut lab);
        }
    }
});
