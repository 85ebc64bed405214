//! Phase CPU and wall-clock times of one scan insertion (ray casting + dedup, tree
//! update), best of N (the CPU clock may tick coarsely; the wall minimum is finer).
//! `cargo run --release -p lidarnav-octree --example profile_insert -- GRAPH RES [N] [THREADS]`
//! (with THREADS > 1 both phases run on a rayon pool of that size and the CPU figures are
//! the sum over all threads of the process). The phases are those of the key-list path
//! (`compute_update`, then `apply_scan_keys_with`); `insert_point_cloud_with`, which
//! `lidarnav map` calls, updates the tree straight from the page sets instead, with one
//! thread or several: time it with the `insert_graph` example.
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

/// CPU time of each thread of this process in seconds (per-thread schedstat), by thread id.
fn cpu_threads() -> Vec<(String, f64)> {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return Vec::new();
    };
    let mut v: Vec<(String, f64)> = dir
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let s = std::fs::read_to_string(e.path().join("schedstat")).ok()?;
            let ns = s.split_whitespace().next()?.parse::<f64>().ok()?;
            Some((e.file_name().to_string_lossy().into_owned(), ns * 1e-9))
        })
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// CPU time of all threads of this process in seconds.
fn cpu_all() -> f64 {
    cpu_threads().iter().map(|t| t.1).sum()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(path), Some(res)) = (args.get(1), args.get(2).and_then(|s| s.parse::<f64>().ok()))
    else {
        eprintln!("usage: profile_insert GRAPH RES [N]");
        std::process::exit(2);
    };
    let n: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(5);
    // "1p": the parallel update's algorithm on one thread (its overhead without contention)
    let split_on_one = args.get(4).is_some_and(|s| s == "1p");
    let threads: usize = if split_on_one {
        1
    } else {
        args.get(4).and_then(|s| s.parse().ok()).unwrap_or(1)
    };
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
    let Ok(pool) = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
    else {
        eprintln!("cannot start {threads} threads");
        std::process::exit(2);
    };
    pool.install(|| run(&scans, res, n, threads, split_on_one));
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

fn run(
    scans: &[(Vec<[f32; 3]>, [f32; 3])],
    res: f64,
    n: usize,
    threads: usize,
    split_on_one: bool,
) {
    let cpu = if threads > 1 { cpu_all } else { cpu };
    let params = OccupancyParams::from_probabilities(0.63, 0.4, 0.12, 0.97, 0.5);
    let (mut best_keys, mut best_apply) = (f64::MAX, f64::MAX);
    let (mut wall_keys, mut wall_apply) = (f64::MAX, f64::MAX);
    let mut nkeys = 0;
    let mut apply_shares = String::new();
    for _ in 0..n {
        let Ok(mut t) = OcTree::with_params(res, params) else {
            return;
        };
        let (mut tk, mut ta) = (0.0, 0.0);
        let (mut wk, mut wa) = (0.0, 0.0);
        let mut per_thread: Vec<(String, f64)> = Vec::new();
        for (pts, o) in scans {
            let t0 = cpu();
            let w0 = std::time::Instant::now();
            let k = t.compute_update(pts, *o, 60.0, false, threads);
            let t1 = cpu();
            let w1 = std::time::Instant::now();
            let before = cpu_threads();
            if split_on_one {
                t.apply_scan_keys_parallel(&k, false, 32, None);
            } else {
                t.apply_scan_keys_with(&k, false, threads);
            }
            let t2 = cpu();
            for (id, c) in cpu_threads() {
                let c0 = before.iter().find(|b| b.0 == id).map_or(0.0, |b| b.1);
                match per_thread.iter_mut().find(|p| p.0 == id) {
                    Some(p) => p.1 += c - c0,
                    None => per_thread.push((id, c - c0)),
                }
            }
            tk += t1 - t0;
            ta += t2 - t1;
            wk += (w1 - w0).as_secs_f64();
            wa += w1.elapsed().as_secs_f64();
            nkeys = k.free.len() + k.occupied.len();
        }
        if threads > 1 && ta < best_apply {
            let shares: Vec<String> = per_thread
                .iter()
                .filter(|p| p.1 > 0.0005)
                .map(|p| format!("{:.4}", p.1))
                .collect();
            apply_shares = shares.join(" + ");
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
    println!("res {res} threads {threads}: keys {best_keys:.4} s, apply {best_apply:.4} s, distinct keys {nkeys}");
    if threads > 1 {
        println!("res {res} threads {threads}: apply CPU by thread (best run): {apply_shares} s");
    }
    println!("res {res} threads {threads}: wall (best of {n}): keys {wall_keys:.4} s, apply {wall_apply:.4} s");
}
