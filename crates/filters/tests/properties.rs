//! Property tests of the filters against brute-force definitions.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_filters::{
    fit_plane, statistical_outlier_removal, voxel_grid, PlaneRansacParams, RansacMode, SorParams,
    VoxelParams,
};
use proptest::prelude::*;
use std::collections::BTreeMap;

fn cloud(n: std::ops::Range<usize>) -> impl Strategy<Value = Vec<[f32; 3]>> {
    prop::collection::vec(
        (-20f32..20.0, -20f32..20.0, -3f32..3.0).prop_map(|(x, y, z)| [x, y, z]),
        n,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Voxel grid = brute force: group by floor(p·(1/leaf)) (f32), order by (z, y, x), f64 mean.
    #[test]
    fn voxel_grid_equals_brute_force(pts in cloud(1..400), leaf in 0.05f32..3.0, min_pts in 0u32..3) {
        let inv = 1.0f32 / leaf;
        let mut groups: BTreeMap<(i64, i64, i64), Vec<[f32; 3]>> = BTreeMap::new();
        for p in &pts {
            let k = |a: usize| (p[a] * inv).floor() as i64;
            groups.entry((k(2), k(1), k(0))).or_default().push(*p);
        }
        let ours = voxel_grid(&pts, VoxelParams { leaf: [leaf; 3], min_points: min_pts }).unwrap();
        let expected: Vec<[f64; 3]> = groups
            .values()
            .filter(|g| g.len() >= min_pts.max(1) as usize)
            .map(|g| {
                let n = g.len() as f64;
                let s = g.iter().fold([0f64; 3], |a, p| [a[0] + p[0] as f64, a[1] + p[1] as f64, a[2] + p[2] as f64]);
                [s[0] / n, s[1] / n, s[2] / n]
            })
            .collect();
        prop_assert_eq!(ours.len(), expected.len());
        for (a, b) in ours.iter().zip(&expected) {
            for k in 0..3 {
                prop_assert!((a[k] as f64 - b[k]).abs() < 1e-4, "{:?} vs {:?}", a, b);
            }
        }
    }

    /// `filter_positions` (direct per-cell sums on small grids) and `filter_points` (members,
    /// then centroids) give bit-identical centroids in the same order, on small grids and, with
    /// one far point added, on the sorted path.
    #[test]
    fn voxel_positions_equal_member_centroids(pts in cloud(1..400), leaf in 0.05f32..3.0, min_pts in 0u32..3, far in any::<bool>()) {
        let mut pts = pts;
        if far {
            pts.push([1.0e5, -3.0e4, 2.0e3]);
        }
        let params = VoxelParams { leaf: [leaf; 3], min_points: min_pts };
        let mut vg = lidarnav_filters::VoxelGrid::new(params).unwrap();
        let mut a = Vec::new();
        let sa = vg.filter_positions(&pts, &mut a);
        let cloud = lidarnav_core::PointCloud::from_xyz(pts.iter().copied());
        let mut b = Vec::new();
        let sb = vg.filter_points(&cloud.points, &mut b);
        prop_assert_eq!(sa, sb);
        prop_assert_eq!(a.len(), b.len());
        for (p, q) in a.iter().zip(&b) {
            prop_assert_eq!(p.map(f32::to_bits), q.pos().map(f32::to_bits));
        }
    }

    /// SOR = brute force O(n²) kNN with PCL's rules.
    #[test]
    fn sor_equals_brute_force(pts in cloud(12..150), k in 1usize..10, s in -0.5f64..2.0) {
        let kept = statistical_outlier_removal(&pts, SorParams::new(k, s)).unwrap();
        let d: Vec<f32> = pts.iter().map(|q| {
            let mut ds: Vec<f32> = pts.iter().map(|p| {
                let (dx, dy, dz) = (q[0] - p[0], q[1] - p[1], q[2] - p[2]);
                (dx * dx + dy * dy) + dz * dz
            }).collect();
            ds.sort_by(f32::total_cmp);
            (ds[1..=k].iter().map(|&v| (v as f64).sqrt()).sum::<f64>() / k as f64) as f32
        }).collect();
        let n = d.len() as f64;
        let sum: f64 = d.iter().map(|&v| v as f64).sum();
        let sq: f64 = d.iter().map(|&v| (v * v) as f64).sum();
        let thr = sum / n + s * ((sq - sum * sum / n) / (n - 1.0)).sqrt();
        let expected: Vec<u32> = (0..pts.len() as u32).filter(|&i| (d[i as usize] as f64) <= thr).collect();
        prop_assert_eq!(kept, expected);
    }

    /// The fast RANSAC gives exactly the reference (PCL-transcription) result.
    #[test]
    fn fast_ransac_equals_pcl_mode(pts in cloud(3..600), dist in 0.05f64..1.0, eps in 0f64..0.5, it in 1usize..200) {
        let mut p = PlaneRansacParams::horizontal(dist, eps, it);
        p.mode = RansacMode::Pcl;
        let a = fit_plane(&pts, &p).unwrap();
        p.mode = RansacMode::Fast;
        let b = fit_plane(&pts, &p).unwrap();
        prop_assert_eq!(a, b);
    }

    /// Every inlier is within the threshold of the final plane, every other point is not.
    #[test]
    fn ransac_inliers_are_exactly_the_points_within_threshold(pts in cloud(3..300), dist in 0.05f64..1.0) {
        let p = PlaneRansacParams::horizontal(dist, 0.0, 100);
        if let Some(f) = fit_plane(&pts, &p).unwrap() {
            let c = f.coefficients;
            let mut j = 0;
            for (i, q) in pts.iter().enumerate() {
                let v = ((c[0] * q[0] + c[1] * q[1] + c[2] * q[2] + c[3]).abs()) as f64;
                let inl = j < f.inliers.len() && f.inliers[j] as usize == i;
                if inl { j += 1; prop_assert!(v < dist + 1e-4); } else { prop_assert!(v >= dist - 1e-4); }
            }
        }
    }
}

#[test]
fn voxel_grid_has_no_int32_limit_where_pcl_returns_the_input() {
    // A 150 m × 150 m × 20 m scan at 5 cm: 3000·3000·400 cells > INT32_MAX, so PCL's
    // VoxelGrid<PointT> would return the input unchanged.
    let mut pts = Vec::new();
    for i in 0..2000 {
        let t = i as f32 / 2000.0;
        pts.push([
            -75.0 + 150.0 * t,
            -75.0 + 150.0 * (1.0 - t),
            -10.0 + 20.0 * t,
        ]);
        pts.push([
            -75.0 + 150.0 * t + 0.001,
            -75.0 + 150.0 * (1.0 - t),
            -10.0 + 20.0 * t,
        ]);
    }
    let mut vg = lidarnav_filters::VoxelGrid::new(VoxelParams::cubic(0.05)).unwrap();
    let mut out = Vec::new();
    let st = vg.filter_positions(&pts, &mut out);
    assert!(st.pcl_would_overflow);
    assert!(out.len() < pts.len(), "pairs 1 mm apart share a voxel");
    assert!(out.len() >= 2000);
}

#[test]
fn bad_parameters_and_inputs_are_errors_not_panics() {
    assert!(voxel_grid(&[[0.0; 3]], VoxelParams::cubic(0.0)).is_err());
    assert!(voxel_grid(&[[0.0; 3]], VoxelParams::cubic(f32::NAN)).is_err());
    assert!(voxel_grid(&[[0.0; 3]], VoxelParams::cubic(1e-39)).is_err());
    assert!(statistical_outlier_removal(&[[0.0; 3]; 5], SorParams::new(5, 1.0)).is_err());
    assert!(statistical_outlier_removal(&[[0.0; 3]; 5], SorParams::new(0, 1.0)).is_err());
    assert!(fit_plane(&[[0.0; 3]; 2], &PlaneRansacParams::horizontal(0.1, 0.1, 10)).is_err());
    assert!(fit_plane(
        &[[0.0; 3]; 9],
        &PlaneRansacParams::horizontal(-1.0, 0.1, 10)
    )
    .is_err());
    // All-NaN and duplicate-only inputs.
    let nan = [[f32::NAN; 3]; 10];
    assert!(voxel_grid(&nan, VoxelParams::cubic(0.1))
        .unwrap()
        .is_empty());
    assert!(statistical_outlier_removal(&nan, SorParams::new(3, 1.0)).is_err());
    let same = [[1.0f32; 3]; 10];
    assert_eq!(
        statistical_outlier_removal(&same, SorParams::new(3, 1.0))
            .unwrap()
            .len(),
        10
    );
    assert!(
        fit_plane(&same, &PlaneRansacParams::horizontal(0.1, 0.1, 10))
            .unwrap()
            .is_none()
    );
}

#[test]
fn sor_keeps_non_finite_points_like_pcl() {
    let mut pts: Vec<[f32; 3]> = (0..30).map(|i| [i as f32 * 0.1, 0.0, 0.0]).collect();
    pts.push([100.0, 0.0, 0.0]);
    pts.insert(3, [f32::NAN, 0.0, 0.0]);
    let kept = statistical_outlier_removal(&pts, SorParams::new(4, 0.5)).unwrap();
    assert!(kept.contains(&3), "non-finite point kept");
    assert!(!kept.contains(&31), "far point removed");
}
