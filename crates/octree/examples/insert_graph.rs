//! The Rust twin of `scripts/octree_harness.cpp`, for `scripts/bench-octree.sh`: inserts
//! the scans of a ScanGraph exactly as `lidarnav map --graph` does (graph2tree's transform,
//! one `insert_point_cloud_with` per scan) `-repeat N` times into a fresh tree in ONE
//! process, timed like the harness (process CPU time from `clock_gettime`, so not tick-
//! granular, and wall time, without file I/O), and writes the last tree as `.bt`.
//!
//! With `-repeat 1` every run is cold (fresh process: first-touch page faults, untrained
//! predictors); with `-repeat N` the best of N is warm (allocator and caches warm), which
//! is what the harness's in-process best of N measures on liboctomap's side. The loop
//! mirrors the harness: the previous tree is dropped only after the next one is built.
//!
//! ```text
//! cargo run --release -p lidarnav-octree --example insert_graph -- -i IN.graph -res 0.2 \
//!     -m 60 -sensor 0.4 0.63 -clamping 0.12 0.97 [-lazy] [-discretize] [-threads N] \
//!     [-repeat N] [-bt OUT.bt]
//! ```
//! prints one JSON line: `{"cpu_seconds_min":..,"cpu_seconds_first":..,"seconds_min":..,
//! "seconds_median":..,"points":..,"tree_size":..,"page_faults_first":..,"page_faults_last":..}`
//! (minor page faults during the first and the last insertion).
use lidarnav_octree::{InsertOptions, OcTree, OccupancyParams, ScanGraph};

/// CPU time of all threads of this process (`CLOCK_PROCESS_CPUTIME_ID`, what the harness's
/// `std::clock()` reads), in seconds.
fn process_cpu() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the call only writes it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Minor page faults of this process so far (`getrusage`), or 0 if unavailable.
fn minor_faults() -> i64 {
    // SAFETY: an all-zero `rusage` is a valid value of this plain C struct.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `ru` is a valid, writable rusage; the call only writes it.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return 0;
    }
    ru.ru_minflt
}

fn fail(msg: &str) -> ! {
    eprintln!("insert_graph: {msg}");
    std::process::exit(2);
}

fn num(args: &mut impl Iterator<Item = String>, what: &str) -> f64 {
    args.next()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| fail(&format!("{what} needs a number")))
}

fn main() {
    let (mut input, mut bt) = (None, None);
    let (mut res, mut max_range) = (0.1, -1.0);
    let (mut miss, mut hit, mut cmin, mut cmax) = (0.4, 0.7, 0.1192, 0.971);
    let (mut lazy, mut discretize, mut repeat, mut threads) = (false, false, 1usize, 1usize);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "-i" => input = args.next(),
            "-bt" => bt = args.next(),
            "-res" => res = num(&mut args, "-res"),
            "-m" => max_range = num(&mut args, "-m"),
            "-sensor" => {
                miss = num(&mut args, "-sensor");
                hit = num(&mut args, "-sensor");
            }
            "-clamping" => {
                cmin = num(&mut args, "-clamping");
                cmax = num(&mut args, "-clamping");
            }
            "-lazy" => lazy = true,
            "-discretize" => discretize = true,
            "-repeat" => repeat = num(&mut args, "-repeat").max(1.0) as usize,
            "-threads" => threads = num(&mut args, "-threads").max(1.0) as usize,
            _ => fail(&format!("unknown option {a}")),
        }
    }
    let Some(input) = input else {
        fail("-i IN.graph required")
    };
    let raw = std::fs::read(&input).unwrap_or_else(|e| fail(&format!("{input}: {e}")));
    let graph = ScanGraph::parse(&raw).unwrap_or_else(|e| fail(&format!("{input}: {e}")));
    let scans: Vec<(Vec<[f32; 3]>, [f32; 3])> = graph.nodes.iter().map(|n| n.to_world()).collect();
    let points: usize = scans.iter().map(|s| s.0.len()).sum();
    let params = OccupancyParams::from_probabilities(hit, miss, cmin, cmax, 0.5);
    let opts = InsertOptions {
        max_range,
        lazy,
        discretize,
        threads,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap_or_else(|e| fail(&format!("starting {threads} threads: {e}")));
    let (mut cpu, mut wall, mut faults) = (Vec::new(), Vec::new(), Vec::new());
    let mut keep: Option<OcTree> = None;
    pool.install(|| {
        for _ in 0..repeat {
            let mut tree = OcTree::with_params(res, params)
                .unwrap_or_else(|e| fail(&format!("creating the tree: {e}")));
            let f0 = minor_faults();
            let w0 = std::time::Instant::now();
            let c0 = process_cpu();
            for (pts, origin) in &scans {
                tree.insert_point_cloud_with(pts, *origin, opts);
            }
            if lazy {
                tree.update_inner_occupancy();
                tree.prune();
            }
            cpu.push(process_cpu() - c0);
            wall.push(w0.elapsed().as_secs_f64());
            faults.push(minor_faults() - f0);
            keep = Some(tree);
        }
    });
    let Some(mut tree) = keep else {
        fail("nothing inserted")
    };
    let size = tree.size();
    if let Some(p) = &bt {
        let f = std::fs::File::create(p).unwrap_or_else(|e| fail(&format!("{p}: {e}")));
        tree.write_bt(std::io::BufWriter::new(f))
            .unwrap_or_else(|e| fail(&format!("{p}: {e}")));
    }
    let (first, faults_first, faults_last) = (cpu[0], faults[0], faults[faults.len() - 1]);
    cpu.sort_by(f64::total_cmp);
    wall.sort_by(f64::total_cmp);
    println!(
        "{{\"cpu_seconds_min\":{},\"cpu_seconds_first\":{},\"seconds_min\":{},\"seconds_median\":{},\"points\":{},\"tree_size\":{},\"page_faults_first\":{},\"page_faults_last\":{}}}",
        cpu[0],
        first,
        wall[0],
        wall[wall.len() / 2],
        points,
        size,
        faults_first,
        faults_last
    );
}
