//! Phase CPU and wall-clock times of one scan insertion (ray casting + dedup, tree
//! update), best of N (the CPU clock may tick coarsely; the wall minimum is finer).
//! `cargo run --release -p lidarnav-octree --example profile_insert -- GRAPH RES [N]`
use lidarnav_octree::{OcTree, OccupancyParams, ScanGraph};

/// CPU time of this thread in seconds (Linux `/proc/thread-self/schedstat`), so that the
/// figures mean something on a loaded machine.
fn cpu() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .next()
                .and_then(|t| t.parse::<f64>().ok())
        })
        .map_or(0.0, |ns| ns * 1e-9)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(path), Some(res)) = (args.get(1), args.get(2).and_then(|s| s.parse::<f64>().ok()))
    else {
        eprintln!("usage: profile_insert GRAPH RES [N]");
        std::process::exit(2);
    };
    let n: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(5);
    let scans: Vec<(Vec<[f32; 3]>, [f32; 3])> = if path == "vlp16" {
        (0..10)
            .map(|i| {
                let r = lidarnav_octree::vlp16::revolution(i);
                (r.points, r.origin)
            })
            .collect()
    } else {
        read_graph(path)
    };
    run(&scans, res, n);
}

fn read_graph(path: &str) -> Vec<(Vec<[f32; 3]>, [f32; 3])> {
    let raw = match std::fs::read(path) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("{path}: {e}");
            std::process::exit(2);
        }
    };
    let g = match ScanGraph::parse(&raw) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("{path}: {e}");
            std::process::exit(2);
        }
    };
    g.nodes.iter().map(|s| s.to_world()).collect()
}

fn run(scans: &[(Vec<[f32; 3]>, [f32; 3])], res: f64, n: usize) {
    let params = OccupancyParams::from_probabilities(0.63, 0.4, 0.12, 0.97, 0.5);
    let (mut best_keys, mut best_apply) = (f64::MAX, f64::MAX);
    let (mut wall_keys, mut wall_apply) = (f64::MAX, f64::MAX);
    let mut nkeys = 0;
    for _ in 0..n {
        let Ok(mut t) = OcTree::with_params(res, params) else {
            return;
        };
        let (mut tk, mut ta) = (0.0, 0.0);
        let (mut wk, mut wa) = (0.0, 0.0);
        for (pts, o) in scans {
            let t0 = cpu();
            let w0 = std::time::Instant::now();
            let k = t.compute_update(pts, *o, 60.0, false, 1);
            let t1 = cpu();
            let w1 = std::time::Instant::now();
            t.apply_scan_keys(&k, false);
            let t2 = cpu();
            tk += t1 - t0;
            ta += t2 - t1;
            wk += (w1 - w0).as_secs_f64();
            wa += w1.elapsed().as_secs_f64();
            nkeys = k.free.len() + k.occupied.len();
        }
        best_keys = best_keys.min(tk);
        best_apply = best_apply.min(ta);
        wall_keys = wall_keys.min(wk);
        wall_apply = wall_apply.min(wa);
    }
    let km = lidarnav_octree::KeyMap::new(res);
    let t0 = cpu();
    let mut steps = 0usize;
    for (pts, o) in scans {
        for p in pts.iter() {
            lidarnav_octree::compute_ray_keys(&km, *o, *p, |_| steps += 1);
        }
    }
    let dda = cpu() - t0;
    println!("res {res}: bare DDA {dda:.4} s for {steps} steps");
    println!("res {res}: keys {best_keys:.4} s, apply {best_apply:.4} s, distinct keys {nkeys}");
    println!("res {res}: wall (best of {n}): keys {wall_keys:.4} s, apply {wall_apply:.4} s");
}
