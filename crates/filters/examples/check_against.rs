//! Used by scripts/check-filters.sh: compares lidarnav-filters with PCL's outputs (written by
//! `pcl_filters_bench dump CLOUD DIR`) on CLOUD. Exit status 1 on any mismatch.
//!
//! `cargo run -p lidarnav-filters --example check_against -- CLOUD.pcd DIR`
use lidarnav_filters::{
    fit_plane, statistical_outlier_removal, PlaneRansacParams, SorParams, VoxelParams,
};

fn idx(path: &str) -> Result<Vec<u32>, Box<dyn std::error::Error>> {
    let s = std::fs::read_to_string(path)?;
    Ok(s.split_whitespace()
        .map(str::parse)
        .collect::<Result<_, _>>()?)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let (cloud, dir) = match (a.get(1), a.get(2)) {
        (Some(c), Some(d)) => (c, d),
        _ => return Err("usage: check_against CLOUD.pcd DIR".into()),
    };
    let pts = lidarnav_cloudio::read_cloud(cloud)?.positions();
    let mut bad = 0;
    for leaf in [0.05f32, 0.2] {
        let mut vg = lidarnav_filters::VoxelGrid::new(VoxelParams::cubic(leaf))?;
        let mut ours = Vec::new();
        let st = vg.filter_positions(&pts, &mut ours);
        let pcl = lidarnav_cloudio::read_cloud(format!("{dir}/voxel_{leaf:.2}.pcd"))?.positions();
        if st.pcl_would_overflow {
            // PCL's int32 guard fired: VoxelGrid<PointT> returns the input unchanged (its
            // documented behaviour); we filter normally. Check that PCL did exactly that.
            let ok = pcl == pts;
            println!(
                "voxel {leaf}: PCL's overflow guard fired, PCL returned the input ({} points), ours {} voxels: {}",
                pcl.len(),
                ours.len(),
                if ok { "OK (expected PCL behaviour)" } else { "MISMATCH" }
            );
            bad += usize::from(!ok);
            continue;
        }
        let worst = ours
            .iter()
            .zip(&pcl)
            .flat_map(|(x, y)| (0..3).map(move |k| (x[k] - y[k]).abs()))
            .fold(0f32, f32::max);
        let ok = ours.len() == pcl.len() && worst <= 1e-5;
        println!(
            "voxel {leaf}: ours {} PCL {} worst centroid diff {worst:e} m: {}",
            ours.len(),
            pcl.len(),
            if ok { "OK" } else { "MISMATCH" }
        );
        bad += usize::from(!ok);
    }
    let kept = statistical_outlier_removal(&pts, SorParams::new(50, 0.55))?;
    let pcl = idx(&format!("{dir}/sor_k50_s0.55.idx.txt"))?;
    let ok = kept == pcl;
    println!(
        "sor k50 0.55: ours {} PCL {}: {}",
        kept.len(),
        pcl.len(),
        if ok { "OK" } else { "MISMATCH" }
    );
    bad += usize::from(!ok);
    for (name, eps) in [("sacperp_d0.3_e0.1", 0.1), ("sacplane_d0.3", 0.0)] {
        let fit = fit_plane(&pts, &PlaneRansacParams::horizontal(0.3, eps, 1000))?;
        let ours = fit.map(|f| f.inliers).unwrap_or_default();
        let pcl = idx(&format!("{dir}/{name}.idx.txt"))?;
        let ok = ours == pcl;
        println!(
            "{name}: ours {} PCL {}: {}",
            ours.len(),
            pcl.len(),
            if ok { "OK" } else { "MISMATCH" }
        );
        bad += usize::from(!ok);
    }
    if bad > 0 {
        std::process::exit(1);
    }
    Ok(())
}
