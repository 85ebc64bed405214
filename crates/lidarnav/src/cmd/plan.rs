//! `lidarnav plan`: a path for the vehicle through a map (one start/goal, or a file of pairs).
use crate::cmd::collide::{load_map, vehicle, Unknown};
use crate::ui::Ctx;
use anyhow::{bail, Context};
use lidarnav_collision::{CollisionChecker, UnknownSpace};
use lidarnav_core::{Pose2, VehicleParams};
use lidarnav_planning::reference::DiskGrid;
use lidarnav_planning::rrt::RrtOutcome;
use lidarnav_planning::simple::{plan_simple, voxel_obstacles, SimpleConfig};
use lidarnav_planning::{
    plan_rrt, xy_length, Bounds, Connection, Goal, PlanError, RrtConfig, Sampling,
};
use std::io::Write;
use std::path::PathBuf;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Planner {
    /// RRT* with uniform sampling throughout.
    Rrtstar,
    /// RRT* with informed sampling once a solution exists.
    Informed,
    /// The original bypass planner (sparse obstacles only; says when it gives up).
    Simple,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Curve {
    /// Straight motions, yaw interpolated (the box may turn on the spot).
    Straight,
    /// Forward Dubins curves at the turning radius.
    Dubins,
    /// Reeds–Shepp curves at the turning radius, forward and reverse.
    ReedsShepp,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Map: an OctoMap .bt/.ot, a voxel list (.txt), or `scene:clutter:SEED` / `scene:maze:SEED`.
    pub map: String,
    /// Start pose: x y yaw (metres, radians).
    #[arg(long, num_args = 3, value_names = ["X", "Y", "YAW"], allow_hyphen_values = true)]
    pub start: Option<Vec<f64>>,
    /// Goal position: x y.
    #[arg(long, num_args = 2, value_names = ["X", "Y"], allow_hyphen_values = true)]
    pub goal: Option<Vec<f64>>,
    /// Goal disk radius, metres (any yaw).
    #[arg(long, default_value_t = 0.25)]
    pub goal_radius: f64,
    /// Time limit, seconds.
    #[arg(long, default_value_t = 0.5)]
    pub time: f64,
    /// Iteration limit instead of the time limit (deterministic for a seed).
    #[arg(long)]
    pub iterations: Option<usize>,
    #[arg(long, value_enum, default_value_t = Planner::Informed)]
    pub planner: Planner,
    /// Box full sides: length, width, height, metres.
    #[arg(long = "box", num_args = 3, value_names = ["L", "W", "H"], default_values_t = [0.4, 0.3, 0.6])]
    pub box_size: Vec<f64>,
    /// Safety margin on each side of length and width, metres.
    #[arg(long, default_value_t = 0.0)]
    pub margin: f64,
    /// Height of the box centre, metres.
    #[arg(long, default_value_t = 0.3)]
    pub z: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, value_enum, default_value_t = Unknown::Free)]
    pub unknown: Unknown,
    /// How the vehicle moves between states: straight (the box turns on the spot), a forward
    /// car (dubins) or a car that also reverses (reeds-shepp).
    #[arg(long = "car", visible_alias = "curve", value_name = "MOTION", value_enum, default_value_t = Curve::Straight)]
    pub curve: Curve,
    /// Turning radius for --car dubins|reeds-shepp, metres (default: wheelbase / tan(steering limit) of
    /// the rover, 0.32 m / tan 30° ≈ 0.55 m).
    #[arg(long)]
    pub turn_radius: Option<f64>,
    /// Sampling bounds: xmin xmax ymin ymax (default: the map and the poses, grown by 2 m).
    #[arg(long, num_args = 4, value_names = ["XMIN", "XMAX", "YMIN", "YMAX"], allow_hyphen_values = true)]
    pub bounds: Option<Vec<f64>>,
    /// Resolution of a voxel-list map, metres.
    #[arg(long, default_value_t = 0.2)]
    pub res: f64,
    /// Longest RRT* edge, metres (default 0.2 × the bounds' diagonal, OMPL's rule).
    #[arg(long)]
    pub range: Option<f64>,
    /// Plan every pair of this file (lines `sx sy syaw gx gy [reference_length]`) and print one
    /// JSON line per pair.
    #[arg(long)]
    pub pairs: Option<PathBuf>,
    /// Generate N random start/goal pairs (free, ≥ 15 m apart, reachable) with Theta*
    /// reference lengths and print them as a pairs file.
    #[arg(long)]
    pub make_pairs: Option<usize>,
    /// Write the map's occupied voxels as a voxel list (for peers' harnesses).
    #[arg(long)]
    pub dump_voxels: Option<PathBuf>,
    /// Path output: .csv (x,y,yaw) or .geojson (LineString in map coordinates).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Top-down picture of the map and the path.
    #[arg(long)]
    pub png: Option<PathBuf>,
}

#[derive(serde::Serialize)]
struct PairResult {
    id: usize,
    success: bool,
    error: Option<String>,
    length_xy: Option<f64>,
    reference: Option<f64>,
    ratio: Option<f64>,
    time_first_solution: Option<f64>,
    time_total: f64,
    iterations: usize,
    state_checks: u64,
    motion_checks: u64,
    waypoints: usize,
}

struct Job<'a> {
    checker: &'a CollisionChecker,
    args: &'a Args,
    bounds: Bounds,
}

impl Job<'_> {
    fn run(&self, start: Pose2, goal: Goal, seed: u64) -> Result<RrtOutcome, PlanError> {
        let a = self.args;
        if a.planner == Planner::Simple {
            let t = std::time::Instant::now();
            let obs = voxel_obstacles(self.checker.grid(), self.checker.vehicle());
            let path = plan_simple(
                &obs,
                self.checker.vehicle(),
                start,
                (goal.x, goal.y),
                &SimpleConfig::default(),
                Some(self.checker),
            )?;
            let secs = t.elapsed().as_secs_f64();
            return Ok(RrtOutcome {
                length_xy: xy_length(&path),
                cost: xy_length(&path),
                vertices: path.clone(),
                path,
                stats: lidarnav_planning::rrt::RrtStats {
                    time_first_solution: Some(secs),
                    time_total: secs,
                    ..Default::default()
                },
            });
        }
        let radius = a
            .turn_radius
            .unwrap_or_else(|| VehicleParams::default().min_turn_radius());
        let cfg = RrtConfig {
            time_limit: if a.iterations.is_some() {
                None
            } else {
                Some(a.time)
            },
            max_iterations: a.iterations,
            seed,
            sampling: if a.planner == Planner::Rrtstar {
                Sampling::Uniform
            } else {
                Sampling::Informed
            },
            connection: match a.curve {
                Curve::Straight => Connection::Straight,
                Curve::Dubins => Connection::Dubins { radius },
                Curve::ReedsShepp => Connection::ReedsShepp {
                    radius,
                    reverse_weight: 1.0,
                },
            },
            bounds: Some(self.bounds),
            range: a.range,
            ..RrtConfig::default()
        };
        plan_rrt(self.checker, start, goal, &cfg)
    }
}

fn default_bounds(
    checker: &CollisionChecker,
    pts: &[(f64, f64)],
    scene_half: Option<f64>,
) -> Bounds {
    if let Some(h) = scene_half {
        return Bounds {
            xmin: -h,
            xmax: h,
            ymin: -h,
            ymax: h,
        };
    }
    let res = checker.grid().resolution();
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for v in checker.grid().occupied() {
        xmin = xmin.min(f64::from(v[0]) * res);
        xmax = xmax.max(f64::from(v[0] + 1) * res);
        ymin = ymin.min(f64::from(v[1]) * res);
        ymax = ymax.max(f64::from(v[1] + 1) * res);
    }
    for &(x, y) in pts {
        xmin = xmin.min(x);
        xmax = xmax.max(x);
        ymin = ymin.min(y);
        ymax = ymax.max(y);
    }
    if !xmin.is_finite() {
        return Bounds {
            xmin: -10.0,
            xmax: 10.0,
            ymin: -10.0,
            ymax: 10.0,
        };
    }
    Bounds {
        xmin: xmin - 2.0,
        xmax: xmax + 2.0,
        ymin: ymin - 2.0,
        ymax: ymax + 2.0,
    }
}

/// One line of a pairs file: start, goal position, optional reference length.
type PairLine = (Pose2, (f64, f64), Option<f64>);

fn parse_pairs(text: &str, name: &str) -> anyhow::Result<Vec<PairLine>> {
    let mut out = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|t| t.parse::<f64>())
            .collect::<Result<_, _>>()
            .with_context(|| format!("{name} line {}: not numbers: {line:?}", n + 1))?;
        if !(v.len() == 5 || v.len() == 6) || !v.iter().all(|x| x.is_finite()) {
            bail!(
                "{name} line {}: expected `sx sy syaw gx gy [reference]`, got {line:?}",
                n + 1
            );
        }
        out.push((
            Pose2::new(v[0], v[1], v[2]),
            (v[3], v[4]),
            v.get(5).copied(),
        ));
    }
    Ok(out)
}

fn write_path(path: &std::path::Path, poses: &[Pose2]) -> anyhow::Result<()> {
    let mut w = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    match ext {
        "geojson" | "json" => {
            let coords: Vec<[f64; 2]> = poses.iter().map(|p| [p.x, p.y]).collect();
            let yaws: Vec<f64> = poses.iter().map(|p| p.yaw).collect();
            let doc = serde_json::json!({
                "type": "FeatureCollection",
                "features": [{
                    "type": "Feature",
                    "geometry": {"type": "LineString", "coordinates": coords},
                    "properties": {"frame": "map (local ENU, metres)", "yaw_rad": yaws, "length_xy_m": xy_length(poses)}
                }]
            });
            serde_json::to_writer_pretty(&mut w, &doc)?;
            writeln!(w)?;
        }
        "csv" => {
            writeln!(w, "x,y,yaw")?;
            for p in poses {
                writeln!(w, "{},{},{}", p.x, p.y, p.yaw)?;
            }
        }
        _ => bail!(
            "{}: the path output must end in .csv or .geojson",
            path.display()
        ),
    }
    w.flush()?;
    Ok(())
}

fn draw_png(
    path: &std::path::Path,
    checker: &CollisionChecker,
    bounds: &Bounds,
    poses: &[Pose2],
    goal: &Goal,
) -> anyhow::Result<()> {
    use lidarnav_topview::{Canvas, Color};
    let mut c = Canvas::new([bounds.xmin, bounds.ymin], [bounds.xmax, bounds.ymax], 20.0)?;
    c.grid(5.0);
    let res = checker.grid().resolution();
    let (min, max) = checker.grid().bounds();
    for j in min[1]..=max[1] {
        for i in min[0]..=max[0] {
            if checker.column_blocks(i, j) {
                let (x, y) = (f64::from(i) * res, f64::from(j) * res);
                c.rect([x, y], [x + res, y + res], Color::GREY);
            }
        }
    }
    let pts: Vec<[f64; 2]> = poses.iter().map(|p| [p.x, p.y]).collect();
    c.polyline(&pts, Color::BLUE, 2.0);
    let v = checker.vehicle();
    for p in poses {
        c.oriented_box(
            [p.x, p.y],
            [v.length, v.width],
            p.yaw,
            Color::BLUE.with_alpha(60),
            Some(Color::BLUE),
        );
    }
    c.ring([goal.x, goal.y], goal.radius, Color::GREEN, 2.0);
    if let Some(s) = poses.first() {
        c.arrow([s.x, s.y], s.yaw, 1.0, Color::RED);
    }
    c.title(&format!("path {:.2} m", xy_length(poses)));
    c.legend(&[
        ("obstacles at box height", Color::GREY),
        ("path", Color::BLUE),
        ("goal", Color::GREEN),
    ]);
    std::fs::write(path, c.encode_png()?).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    let unknown: UnknownSpace = args.unknown.into();
    let map = load_map(&args.map, args.res, unknown)?;
    if let Some(p) = &args.dump_voxels {
        let vox: Vec<_> = map.grid.occupied().collect();
        let text = lidarnav_collision::scenes::format_voxel_list(
            &format!(
                "occupied voxels of {} (res {} m): i j k",
                map.name,
                map.grid.resolution()
            ),
            &vox,
        );
        std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?;
    }
    let v = vehicle(&args.box_size, args.margin, Some(args.z))?;
    let checker = CollisionChecker::new(map.grid, v, unknown)?;
    let mut pts = Vec::new();
    if let Some(s) = &args.start {
        pts.push((s[0], s[1]));
    }
    if let Some(g) = &args.goal {
        pts.push((g[0], g[1]));
    }
    let bounds = match &args.bounds {
        Some(b) => Bounds {
            xmin: b[0],
            xmax: b[1],
            ymin: b[2],
            ymax: b[3],
        },
        None => default_bounds(&checker, &pts, map.scene_half),
    };
    let job = Job {
        checker: &checker,
        args: &args,
        bounds,
    };

    if let Some(n) = args.make_pairs {
        return make_pairs(&checker, &bounds, n, args.seed, args.goal_radius, &map.name);
    }
    if let Some(pf) = &args.pairs {
        let text =
            std::fs::read_to_string(pf).with_context(|| format!("reading {}", pf.display()))?;
        let pairs = parse_pairs(&text, &pf.display().to_string())?;
        let stdout = std::io::stdout();
        let mut out = stdout.lock();
        for (id, (s, g, reference)) in pairs.into_iter().enumerate() {
            let goal = Goal {
                x: g.0,
                y: g.1,
                radius: args.goal_radius,
            };
            let r = job.run(s, goal, args.seed.wrapping_add(id as u64));
            let line = match r {
                Ok(o) => PairResult {
                    id,
                    success: true,
                    error: None,
                    length_xy: Some(o.length_xy),
                    reference,
                    ratio: reference.map(|r| o.length_xy / r),
                    time_first_solution: o.stats.time_first_solution,
                    time_total: o.stats.time_total,
                    iterations: o.stats.iterations,
                    state_checks: o.stats.state_checks,
                    motion_checks: o.stats.motion_checks,
                    waypoints: o.path.len(),
                },
                Err(e) => PairResult {
                    id,
                    success: false,
                    error: Some(e.to_string()),
                    length_xy: None,
                    reference,
                    ratio: None,
                    time_first_solution: None,
                    time_total: 0.0,
                    iterations: 0,
                    state_checks: 0,
                    motion_checks: 0,
                    waypoints: 0,
                },
            };
            writeln!(out, "{}", serde_json::to_string(&line)?)?;
        }
        return Ok(());
    }
    let (Some(s), Some(g)) = (&args.start, &args.goal) else {
        bail!("give --start X Y YAW and --goal X Y, or --pairs FILE, or --make-pairs N");
    };
    let start = Pose2::new(s[0], s[1], s[2]);
    let goal = Goal {
        x: g[0],
        y: g[1],
        radius: args.goal_radius,
    };
    let o = job.run(start, goal, args.seed)?;
    if let Some(p) = &args.output {
        write_path(p, &o.path)?;
    }
    if let Some(p) = &args.png {
        draw_png(p, &checker, &bounds, &o.path, &goal)?;
    }
    #[derive(serde::Serialize)]
    struct Summary<'a> {
        length_xy: f64,
        waypoints: usize,
        stats: &'a lidarnav_planning::rrt::RrtStats,
        path: &'a [Pose2],
    }
    let s = Summary {
        length_xy: o.length_xy,
        waypoints: o.path.len(),
        stats: &o.stats,
        path: &o.path,
    };
    ctx.summary(&s, || {
        format!(
            "path {:.3} m, {} waypoints, first solution after {} s, {} iterations, {} motion checks",
            o.length_xy,
            o.path.len(),
            o.stats.time_first_solution.map_or("-".to_string(), |t| format!("{t:.4}")),
            o.stats.iterations,
            o.stats.motion_checks
        )
    });
    Ok(())
}

fn make_pairs(
    checker: &CollisionChecker,
    bounds: &Bounds,
    n: usize,
    seed: u64,
    goal_radius: f64,
    name: &str,
) -> anyhow::Result<()> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let r = checker.vehicle().circumradius();
    let grid = DiskGrid::new(checker, *bounds, r, 0.05);
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    writeln!(out, "# pairs on {name}: sx sy syaw gx gy Lcirc_region (Lazy Theta* h=0.05 for a disk r={r:.4} inflated by h*sqrt2/2, minus the goal radius {goal_radius})")?;
    let mut made = 0;
    let mut tries = 0;
    while made < n {
        tries += 1;
        if tries > 200 * n.max(1) {
            bail!("could only make {made} of {n} pairs");
        }
        let m = 1.0;
        let mut draw = || {
            Pose2::new(
                rng.gen_range(bounds.xmin + m..bounds.xmax - m),
                rng.gen_range(bounds.ymin + m..bounds.ymax - m),
                rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
            )
        };
        let (s, g) = (draw(), draw());
        if s.distance(&g) < 15.0 || checker.collides(s) || checker.collides(g) {
            continue;
        }
        let Some(l) = grid.shortest((s.x, s.y), (g.x, g.y)) else {
            continue;
        };
        writeln!(
            out,
            "{} {} {} {} {} {:.6}",
            s.x,
            s.y,
            s.yaw,
            g.x,
            g.y,
            l - goal_radius
        )?;
        made += 1;
    }
    Ok(())
}
