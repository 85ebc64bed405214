//! Real-time factor of inserting a synthetic VLP-16 stream (16 × 1800 beams per revolution
//! at 10 Hz, 60 m max range, no downsampling) into a 0.1 m map on one core.
//!
//! `cargo run --release -p lidarnav-octree --example vlp16_rtf -- [REVOLUTIONS] [THREADS] [RES]`
use lidarnav_octree::{vlp16, InsertOptions, OcTree, OccupancyParams};
use std::time::Instant;

/// CPU time of this process's threads in seconds (Linux schedstat), 0 elsewhere.
fn cpu() -> f64 {
    let mut total = 0.0;
    if let Ok(rd) = std::fs::read_dir("/proc/self/task") {
        for e in rd.flatten() {
            if let Ok(s) = std::fs::read_to_string(e.path().join("schedstat")) {
                total += s
                    .split_whitespace()
                    .next()
                    .and_then(|t| t.parse::<f64>().ok())
                    .unwrap_or(0.0);
            }
        }
    }
    total * 1e-9
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let revs: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(50);
    let threads: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let res: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0.1);
    let scans: Vec<_> = (0..revs).map(vlp16::revolution).collect();
    let points: usize = scans.iter().map(|s| s.points.len()).sum();
    let params = OccupancyParams::from_probabilities(0.63, 0.4, 0.12, 0.97, 0.5);
    let Ok(mut tree) = OcTree::with_params(res, params) else {
        eprintln!("bad resolution {res}");
        std::process::exit(2);
    };
    let opts = InsertOptions {
        max_range: 60.0,
        lazy: false,
        discretize: false,
        threads,
    };
    let pool = match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("thread pool: {e}");
            std::process::exit(2);
        }
    };
    let t0 = Instant::now();
    let c0 = cpu();
    pool.install(|| {
        for s in &scans {
            tree.insert_point_cloud_with(&s.points, s.origin, opts);
        }
    });
    let secs = t0.elapsed().as_secs_f64();
    let cpu_secs = cpu() - c0;
    let data_secs = revs as f64 * 0.1;
    println!(
        "{{\"revolutions\":{revs},\"points\":{points},\"threads\":{threads},\"res\":{res},\"seconds\":{secs:.4},\"cpu_seconds\":{cpu_secs:.4},\"data_seconds\":{data_secs:.1},\"points_per_second\":{:.0},\"real_time_factor_wall\":{:.3},\"real_time_factor_cpu\":{:.3},\"tree_size\":{}}}",
        points as f64 / secs,
        data_secs / secs,
        data_secs / cpu_secs,
        tree.size()
    );
}
