//! lidarnav side of scripts/bench-filters.sh: the same cases as scripts/pcl_filters_bench.cpp
//! on the same PCD file, one JSON line per case.
//!
//! `cargo run --release -p lidarnav-filters --example bench_cases -- CLOUD.pcd REPS [ONLY]`
//! (ONLY: run just the cases whose name starts with it). The parallel SOR case is named after
//! the rayon thread count (`RAYON_NUM_THREADS`), e.g. `sor_k50_s0.55_2threads`.
use lidarnav_filters::{
    fit_plane, OutlierRemoval, PlaneRansacParams, SorParams, VoxelGrid, VoxelParams,
};

fn timeit(name: &str, reps: usize, mut f: impl FnMut() -> usize) {
    if let Some(only) = std::env::args().nth(3) {
        if !name.starts_with(&only) {
            return;
        }
    }
    let mut ms = Vec::new();
    let mut out = 0;
    for _ in 0..reps.max(1) {
        let t0 = std::time::Instant::now();
        out = f();
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    ms.sort_by(f64::total_cmp);
    println!(
        "{{\"lib\":\"lidarnav\",\"case\":\"{name}\",\"ms_median\":{:.3},\"ms_min\":{:.3},\"out\":{out}}}",
        ms[ms.len() / 2],
        ms[0]
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).ok_or("usage: bench_cases CLOUD.pcd REPS")?;
    let reps: usize = args.get(2).map_or(Ok(5), |s| s.parse())?;
    let pts = lidarnav_cloudio::read_cloud(path)?.positions();
    for leaf in [0.05f32, 0.2] {
        let mut vg = VoxelGrid::new(VoxelParams::cubic(leaf))?;
        let mut out = Vec::new();
        timeit(&format!("voxel_{leaf:.2}"), reps, || {
            vg.filter_positions(&pts, &mut out);
            out.len()
        });
    }
    let threads = format!("_{}threads", rayon::current_num_threads());
    for (tag, parallel) in [(threads.as_str(), true), ("_1thread", false)] {
        let mut sor = OutlierRemoval::new(SorParams {
            parallel,
            ..SorParams::new(50, 0.55)
        })?;
        let mut kept = Vec::new();
        timeit(&format!("sor_k50_s0.55{tag}"), reps, || {
            sor.filter_indices(&pts, &mut kept)
                .map_or(0, |_| kept.len())
        });
    }
    for (name, eps) in [("sacperp_d0.3_e0.1", 0.1), ("sacplane_d0.3", 0.0)] {
        let p = PlaneRansacParams::horizontal(0.3, eps, 1000);
        timeit(name, reps, || {
            fit_plane(&pts, &p)
                .ok()
                .flatten()
                .map_or(0, |f| f.inliers.len())
        });
    }
    Ok(())
}
