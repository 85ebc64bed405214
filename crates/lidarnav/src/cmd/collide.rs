//! `lidarnav collide`: the vehicle box against a map, for a file of poses or motions.
use crate::ui::Ctx;
use anyhow::{bail, Context};
use lidarnav_collision::{scenes, CollisionChecker, OccupancyGrid, UnknownSpace, Vehicle};
use lidarnav_core::Pose2;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Map: an OctoMap .bt/.ot, a voxel list (.txt, `i j k` per line, see --res), or a
    /// generated scene `scene:clutter:SEED` / `scene:maze:SEED`.
    pub map: String,
    /// Box full sides: length (x), width (y), height (z), metres.
    #[arg(long = "box", num_args = 3, value_names = ["L", "W", "H"], default_values_t = [0.4, 0.3, 0.6])]
    pub box_size: Vec<f64>,
    /// Safety margin added to each side of length and width, metres.
    #[arg(long, default_value_t = 0.0)]
    pub margin: f64,
    /// Unknown space: free (FCL's behaviour) or occupied (safe for driving).
    #[arg(long, value_enum, default_value_t = Unknown::Free)]
    pub unknown: Unknown,
    /// Resolution of a voxel-list map, metres.
    #[arg(long, default_value_t = 0.2)]
    pub res: f64,
    /// Queries, one a line: `x y z yaw` (discrete) or `x0 y0 yaw0 x1 y1 yaw1 z` (--continuous);
    /// `#` starts a comment.
    #[arg(long)]
    pub queries: PathBuf,
    /// Check straight motions (exact swept volume) instead of poses.
    #[arg(long)]
    pub continuous: bool,
    /// Output: each query repeated with a 0/1 verdict appended.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

/// Unknown-space policy on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unknown {
    Free,
    Occupied,
}

impl From<Unknown> for UnknownSpace {
    fn from(u: Unknown) -> Self {
        match u {
            Unknown::Free => UnknownSpace::Free,
            Unknown::Occupied => UnknownSpace::Occupied,
        }
    }
}

/// A loaded map: the grid and, for generated scenes, the sampling half-width.
pub struct LoadedMap {
    pub grid: OccupancyGrid,
    pub name: String,
    pub scene_half: Option<f64>,
}

/// Loads a map argument (see [`Args::map`]); free leaves are kept when `unknown` is occupied.
pub fn load_map(map: &str, res: f64, unknown: UnknownSpace) -> anyhow::Result<LoadedMap> {
    // margin: enough unknown voxels around the map for a box at its edge
    let margin = 16;
    if let Some(rest) = map.strip_prefix("scene:") {
        let mut it = rest.split(':');
        let kind = it.next().unwrap_or("");
        let seed: u64 = it
            .next()
            .unwrap_or("1")
            .parse()
            .with_context(|| format!("scene seed in {map:?}"))?;
        let sc = match kind {
            "clutter" => scenes::clutter(seed, 350),
            "maze" => scenes::maze(seed, 10, 12),
            _ => bail!("unknown scene {kind:?}: use scene:clutter:SEED or scene:maze:SEED"),
        };
        let grid = OccupancyGrid::from_occupied(sc.res, sc.voxels.iter().copied(), margin)?;
        return Ok(LoadedMap {
            grid,
            name: sc.name,
            scene_half: Some(sc.half),
        });
    }
    let path = Path::new(map);
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let is_octomap = bytes.starts_with(b"# Octomap OcTree")
        || path.extension().is_some_and(|e| e == "bt" || e == "ot");
    let grid = if is_octomap {
        let (tree, _) = crate::cmd::map_info::read_tree(path)?;
        lidarnav_collision::octomap::grid_from_octree(
            &tree,
            unknown == UnknownSpace::Occupied,
            margin,
        )
        .with_context(|| format!("building the collision grid of {}", path.display()))?
    } else {
        let text =
            String::from_utf8(bytes).with_context(|| format!("{} is not text", path.display()))?;
        let vox =
            scenes::parse_voxel_list(&text).with_context(|| format!("in {}", path.display()))?;
        OccupancyGrid::from_occupied(res, vox, margin)?
    };
    Ok(LoadedMap {
        grid,
        name: path.display().to_string(),
        scene_half: None,
    })
}

/// The vehicle from `--box` and `--margin` at centre height `z`.
pub fn vehicle(box_size: &[f64], margin: f64, z: Option<f64>) -> anyhow::Result<Vehicle> {
    let [l, w, h] = box_size else {
        bail!("--box takes three numbers");
    };
    let v = Vehicle::new(*l, *w, *h)?.with_margin(margin);
    let v = match z {
        Some(z) => v.at_z(z),
        None => v,
    };
    v.validate()?;
    Ok(v)
}

#[derive(serde::Serialize)]
struct Summary {
    map: String,
    queries: usize,
    collisions: usize,
    continuous: bool,
    check_seconds: f64,
    queries_per_s: f64,
}

fn parse_line(line: &str, want: usize) -> Option<Vec<f64>> {
    let v: Vec<f64> = line
        .split_whitespace()
        .map(|t| t.parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()?;
    (v.len() == want && v.iter().all(|x| x.is_finite())).then_some(v)
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    let unknown: UnknownSpace = args.unknown.into();
    let map = load_map(&args.map, args.res, unknown)?;
    let text = std::fs::read_to_string(&args.queries)
        .with_context(|| format!("reading {}", args.queries.display()))?;
    let want = if args.continuous { 7 } else { 4 };
    let mut queries: Vec<(String, Vec<f64>)> = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let Some(v) = parse_line(line, want) else {
            bail!(
                "{} line {}: expected {want} numbers ({}), got {line:?}",
                args.queries.display(),
                n + 1,
                if args.continuous {
                    "x0 y0 yaw0 x1 y1 yaw1 z"
                } else {
                    "x y z yaw"
                }
            );
        };
        queries.push((line.to_string(), v));
    }
    // one checker per distinct z (the projection is built once per height)
    let z_of = |v: &Vec<f64>| if args.continuous { v[6] } else { v[2] };
    let mut zs: Vec<f64> = queries.iter().map(|(_, v)| z_of(v)).collect();
    zs.sort_by(f64::total_cmp);
    zs.dedup();
    let mut checkers = Vec::with_capacity(zs.len().min(8));
    let many_z = zs.len() > 8;
    let base = vehicle(
        &args.box_size,
        args.margin,
        Some(zs.first().copied().unwrap_or(0.3)),
    )?;
    if !many_z {
        for &z in &zs {
            checkers.push((
                z,
                CollisionChecker::new(map.grid.clone(), base.at_z(z), unknown)?,
            ));
        }
    }
    let generic = CollisionChecker::new(map.grid, base, unknown)?;
    let pb = ctx.progress(queries.len() as u64, "checking");
    let t = Instant::now();
    let mut verdicts = Vec::with_capacity(queries.len());
    for (_, v) in &queries {
        let z = z_of(v);
        let c = checkers.iter().find(|(cz, _)| *cz == z).map(|(_, c)| c);
        let hit = if args.continuous {
            let a = Pose2::new(v[0], v[1], v[2]);
            let b = Pose2::new(v[3], v[4], v[5]);
            match c {
                Some(c) => c.motion_collides(a, b),
                None => {
                    let c = CollisionChecker::new(generic.grid().clone(), base.at_z(z), unknown)?;
                    c.motion_collides(a, b)
                }
            }
        } else {
            let p = Pose2::new(v[0], v[1], v[3]);
            match c {
                Some(c) => c.collides(p),
                None => generic.collides_at_z(p, z),
            }
        };
        verdicts.push(hit);
    }
    let secs = t.elapsed().as_secs_f64();
    pb.finish_and_clear();
    if let Some(out) = &args.output {
        let f =
            std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
        let mut w = std::io::BufWriter::new(f);
        writeln!(
            w,
            "# lidarnav collide {} box {:?} margin {} unknown {:?}; columns: {} collides(0/1)",
            map.name,
            args.box_size,
            args.margin,
            args.unknown,
            if args.continuous {
                "x0 y0 yaw0 x1 y1 yaw1 z"
            } else {
                "x y z yaw"
            }
        )?;
        for ((line, _), hit) in queries.iter().zip(&verdicts) {
            writeln!(w, "{line} {}", u8::from(*hit))?;
        }
        w.flush()?;
    }
    let collisions = verdicts.iter().filter(|h| **h).count();
    let s = Summary {
        map: map.name,
        queries: queries.len(),
        collisions,
        continuous: args.continuous,
        check_seconds: secs,
        queries_per_s: if secs > 0.0 {
            queries.len() as f64 / secs
        } else {
            0.0
        },
    };
    ctx.summary(&s, || {
        format!(
            "{} queries, {} collide; {:.0} queries/s",
            s.queries, s.collisions, s.queries_per_s
        )
    });
    Ok(())
}
