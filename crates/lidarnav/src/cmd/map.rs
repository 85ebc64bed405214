//! `lidarnav map`: build an OctoMap-compatible occupancy map from a ScanGraph or a cloud.
//!
//! With the same inputs and options the `.bt` and `.ot` bytes are those of OctoMap 1.9.7's
//! `graph2tree` (the `.ot` holds the full log-odds tree before the maximum-likelihood
//! conversion that writing the `.bt` performs). Defaults are OctoMap's: resolution 0.1,
//! hit 0.7, miss 0.4, clamping 0.1192–0.971, unlimited range.
use crate::ui::Ctx;
use anyhow::{bail, Context};
use lidarnav_octree::{InsertOptions, OcTree, OccupancyParams, ScanGraph};
use std::io::BufWriter;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Input OctoMap ScanGraph (.graph): scans with poses, inserted in file order.
    #[arg(long, conflicts_with = "cloud", required_unless_present = "cloud")]
    pub graph: Option<PathBuf>,
    /// Input point cloud (.pcd, .las/.laz, .ply) in world coordinates, inserted as one scan.
    #[arg(long)]
    pub cloud: Option<PathBuf>,
    /// Sensor origin of the --cloud scan (world coordinates, metres).
    #[arg(long, num_args = 3, value_names = ["X", "Y", "Z"], allow_negative_numbers = true, requires = "cloud")]
    pub origin: Option<Vec<f32>>,
    /// Output maximum-likelihood binary tree (.bt).
    #[arg(short = 'o', long = "output", required_unless_present = "ot")]
    pub output: Option<PathBuf>,
    /// Output full log-odds tree (.ot).
    #[arg(long)]
    pub ot: Option<PathBuf>,
    /// Leaf edge length in metres.
    #[arg(long, default_value_t = 0.1)]
    pub res: f64,
    /// Maximum sensor range in metres (negative = unlimited).
    #[arg(long, default_value_t = -1.0, allow_negative_numbers = true)]
    pub max_range: f64,
    /// Hit probability of the sensor model.
    #[arg(long, default_value_t = 0.7)]
    pub prob_hit: f64,
    /// Miss probability of the sensor model.
    #[arg(long, default_value_t = 0.4)]
    pub prob_miss: f64,
    /// Clamping probabilities MIN MAX.
    #[arg(long, num_args = 2, value_names = ["MIN", "MAX"], default_values_t = [0.1192, 0.971])]
    pub clamp: Vec<f64>,
    /// Ray-cast to voxel centres, one ray per distinct endpoint voxel (OctoMap -discretize).
    #[arg(long)]
    pub discretize: bool,
    /// Lazy evaluation: no pruning while inserting; inner nodes and pruning once at the end.
    #[arg(long)]
    pub lazy: bool,
    /// The graph's scans are already in world coordinates (graph2tree -g).
    #[arg(long)]
    pub global: bool,
    /// Worker threads for ray casting and the tree update (1 = single-threaded; every count gives the same tree).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

/// One scan in world coordinates and its sensor origin.
type Scan = (Vec<[f32; 3]>, [f32; 3]);

#[derive(serde::Serialize)]
struct Summary {
    input: String,
    scans: usize,
    points: usize,
    free_updates: usize,
    occupied_updates: usize,
    rays_out_of_bounds: usize,
    seconds_insert: f64,
    /// CPU time of all threads during insertion (process CPU clock; None where unavailable).
    cpu_seconds_insert: Option<f64>,
    points_per_second: f64,
    res: f64,
    tree_size: usize,
    leaf_nodes: usize,
    occupied_leaves: usize,
    memory_bytes: usize,
    octomap_memory_bytes: usize,
    bt: Option<String>,
    bt_tree_size: Option<usize>,
    ot: Option<String>,
}

/// CPU time used so far by all threads of this process (`clock_gettime` with
/// `CLOCK_PROCESS_CPUTIME_ID`, the clock C's `std::clock()` reads, so the figure compares with
/// the liboctomap harness; per-thread schedstat moves in scheduler ticks here, 4 ms, too
/// coarse for a 12 ms insertion). `None` where the clock is not available.
#[cfg(unix)]
fn process_cpu_seconds() -> Option<f64> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the call, and
    // clock_gettime writes nothing else.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    (rc == 0).then_some(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9)
}

#[cfg(not(unix))]
fn process_cpu_seconds() -> Option<f64> {
    None
}

fn check_prob(name: &str, p: f64) -> anyhow::Result<()> {
    if !(0.0..=1.0).contains(&p) {
        bail!("{name} {p} is not a probability in [0, 1]");
    }
    Ok(())
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    let (cmin, cmax) = match args.clamp.as_slice() {
        [a, b] => (*a, *b),
        _ => bail!("--clamp takes two values"),
    };
    check_prob("--prob-hit", args.prob_hit)?;
    check_prob("--prob-miss", args.prob_miss)?;
    check_prob("--clamp min", cmin)?;
    check_prob("--clamp max", cmax)?;
    if cmin >= cmax {
        bail!("--clamp: min {cmin} must be below max {cmax}");
    }
    if args.prob_miss >= args.prob_hit {
        bail!(
            "--prob-miss {} must be below --prob-hit {}",
            args.prob_miss,
            args.prob_hit
        );
    }
    let params =
        OccupancyParams::from_probabilities(args.prob_hit, args.prob_miss, cmin, cmax, 0.5);
    let mut tree = OcTree::with_params(args.res, params).context("creating the tree")?;
    let opts = InsertOptions {
        max_range: args.max_range,
        lazy: args.lazy,
        discretize: args.discretize,
        threads: args.threads.max(1),
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads)
        .build()
        .context("starting worker threads")?;

    // load the scans (world coordinates + origin)
    let (input, scans): (String, Vec<Scan>) = if let Some(g) = &args.graph {
        let f = std::fs::File::open(g).with_context(|| format!("opening {}", g.display()))?;
        let graph = ScanGraph::read(std::io::BufReader::new(f))
            .with_context(|| format!("reading scan graph {}", g.display()))?;
        let scans = graph
            .nodes
            .iter()
            .map(|n| {
                if args.global {
                    (n.points.clone(), n.pose.trans)
                } else {
                    n.to_world()
                }
            })
            .collect();
        (g.display().to_string(), scans)
    } else if let Some(c) = &args.cloud {
        let cloud = lidarnav_cloudio::read_cloud(c)
            .with_context(|| format!("reading point cloud {}", c.display()))?;
        let origin = match args.origin.as_deref() {
            Some([x, y, z]) => [*x, *y, *z],
            _ => bail!("--cloud needs --origin X Y Z (the sensor position)"),
        };
        (c.display().to_string(), vec![(cloud.positions(), origin)])
    } else {
        bail!("give --graph or --cloud");
    };

    let points: usize = scans.iter().map(|s| s.0.len()).sum();
    let pb = ctx.progress(scans.len() as u64, "scans");
    let (mut free, mut occ, mut oob) = (0, 0, 0);
    let t0 = Instant::now();
    let c0 = process_cpu_seconds();
    pool.install(|| {
        for (pts, origin) in &scans {
            let st = tree.insert_point_cloud_with(pts, *origin, opts);
            free += st.free;
            occ += st.occupied;
            oob += st.rays_out_of_bounds;
            pb.inc(1);
        }
        if args.lazy {
            tree.update_inner_occupancy();
            tree.prune();
        }
    });
    let secs = t0.elapsed().as_secs_f64();
    let cpu = match (c0, process_cpu_seconds()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    pb.finish_and_clear();
    if oob > 0 {
        tracing::warn!("{oob} rays had an end outside the addressable cube and were skipped");
    }
    let stats = tree.stats();
    let memory = tree.memory_usage();
    let octo_mem = tree.memory_usage_octomap();

    if let Some(p) = &args.ot {
        let f = std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?;
        tree.write_ot(BufWriter::new(f))
            .with_context(|| format!("writing {}", p.display()))?;
    }
    let mut bt_size = None;
    if let Some(p) = &args.output {
        let f = std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?;
        tree.write_bt(BufWriter::new(f))
            .with_context(|| format!("writing {}", p.display()))?;
        bt_size = Some(tree.size());
    }
    let s = Summary {
        input,
        scans: scans.len(),
        points,
        free_updates: free,
        occupied_updates: occ,
        rays_out_of_bounds: oob,
        seconds_insert: secs,
        cpu_seconds_insert: cpu,
        points_per_second: points as f64 / secs.max(1e-12),
        res: args.res,
        tree_size: stats.nodes,
        leaf_nodes: stats.leaves,
        occupied_leaves: stats.occupied_leaves,
        memory_bytes: memory,
        octomap_memory_bytes: octo_mem,
        bt: args.output.as_ref().map(|p| p.display().to_string()),
        bt_tree_size: bt_size,
        ot: args.ot.as_ref().map(|p| p.display().to_string()),
    };
    ctx.summary(&s, || {
        format!(
            "{} scans, {} points inserted in {:.3} s ({:.0} points/s)\n\
             tree: {} nodes, {} leaves ({} occupied), {:.1} MB (OctoMap would use {:.1} MB)\n{}{}",
            s.scans,
            s.points,
            s.seconds_insert,
            s.points_per_second,
            s.tree_size,
            s.leaf_nodes,
            s.occupied_leaves,
            s.memory_bytes as f64 / 1e6,
            s.octomap_memory_bytes as f64 / 1e6,
            s.ot.as_ref()
                .map(|p| format!("wrote {p}\n"))
                .unwrap_or_default(),
            s.bt.as_ref()
                .map(|p| format!("wrote {p} ({} nodes)", s.bt_tree_size.unwrap_or(0)))
                .unwrap_or_default(),
        )
    });
    Ok(())
}
