//! `lidarnav filter`: crop, voxel grid, outlier removal and ground segmentation of a cloud file.
//!
//! Which stages run: when any stage option enables a stage (`--crop`, `--voxel`, `--sor`,
//! `--ground`), exactly the named stages, in the chain's order (crop → voxel → outliers →
//! ground, or the `order` of the `[filters]` table) — like PCL's tools, each of which does the
//! one thing it is named for; with none, the `[filters]` table of the rover configuration
//! (`--config`) or the rover defaults (crop 0.5–40 m, 5 cm voxels, k = 50 / 0.55 outlier
//! removal, local ground model). Options that switch a stage off (`--voxel 0`, `--sor 0 …`,
//! `--crop … 0`, `--ground none`) remove it from whatever runs. The summary lists the stages
//! that ran and what each removed.
use crate::ui::Ctx;
use anyhow::Context;
use lidarnav_filters::{
    ChainConfig, ChainOutput, CropParams, FilterChain, GroundMethod, GroundParams, SorParams,
    Stage, VoxelParams,
};
use std::path::PathBuf;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum GroundArg {
    /// One RANSAC plane (PCL SACSegmentation, the original system).
    Ransac,
    /// Local per-bin ground planes (keeps low obstacles).
    Local,
    /// The local model's `keep_low_obstacles` profile (more low obstacles kept, more rough
    /// ground labelled as obstacle).
    LocalLow,
    /// No ground segmentation.
    None,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Input cloud (.pcd, .las, .laz, .ply).
    pub input: PathBuf,
    /// Output cloud of the kept (non-ground) points (.pcd, .las, .laz, .ply).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Rover configuration (TOML) whose `[filters]` table sets the chain (when no stage option
    /// names stages) and the parameters of named stages.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Voxel grid with this edge in metres. Any stage option (--crop, --voxel, --sor,
    /// --ground) makes exactly the named stages run; 0 leaves the voxel grid out.
    #[arg(long)]
    pub voxel: Option<f32>,
    /// Statistical outlier removal: K neighbours and the std multiplier (a stage option;
    /// K = 0 leaves it out).
    #[arg(long, num_args = 2, value_names = ["K", "STD_MUL"])]
    pub sor: Option<Vec<f64>>,
    /// Ground segmentation method (a stage option; `none` leaves it out).
    #[arg(long, value_enum)]
    pub ground: Option<GroundArg>,
    /// Ground distance in metres (RANSAC inlier threshold; local: ground band above the plane).
    #[arg(long)]
    pub ground_dist: Option<f64>,
    /// Largest ground tilt from horizontal in radians.
    #[arg(long)]
    pub ground_max_tilt: Option<f64>,
    /// Also write the ground points here.
    #[arg(long)]
    pub ground_out: Option<PathBuf>,
    /// Range crop: smallest and largest range from the sensor origin, metres (a stage option;
    /// MAX = 0 leaves it out).
    #[arg(long, num_args = 2, value_names = ["MIN", "MAX"])]
    pub crop: Option<Vec<f32>>,
    /// Sensor origin in the cloud's frame (for the crop ranges and the local ground bins).
    #[arg(long, num_args = 3, value_names = ["X", "Y", "Z"], allow_negative_numbers = true)]
    pub origin: Option<Vec<f32>>,
    /// Sensor height above the ground below it, metres (local ground model).
    #[arg(long)]
    pub sensor_height: Option<f32>,
}

/// Where the chain came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
enum ChainSource {
    /// Exactly the stages named by the stage options.
    CommandLine,
    /// The `[filters]` table of `--config`.
    Config,
    /// The rover defaults.
    Default,
}

/// One stage that ran.
#[derive(serde::Serialize)]
struct StageRun {
    stage: &'static str,
    input: usize,
    output: usize,
    /// Points the stage took out (ground points for the ground stage).
    removed: usize,
    ms: f64,
}

#[derive(serde::Serialize)]
struct Summary<'a> {
    input: String,
    output: String,
    ground_output: Option<String>,
    chain: ChainSource,
    /// The stages that ran, in order, with what each removed.
    stages_run: Vec<StageRun>,
    config: &'a ChainConfig,
    stats: lidarnav_filters::ChainStats,
    total_ms: f64,
}

/// The chain to run: with any stage option that enables a stage (`--crop`, `--voxel`,
/// `--sor`, `--ground`), exactly those stages, in the chain's order, with the configuration's
/// (or the defaults') parameters where an option leaves one open; with none, the `[filters]`
/// table of `--config` or the defaults. Options that switch a stage off (`--voxel 0`,
/// `--sor 0 …`, `--crop … 0`, `--ground none`) only remove it.
fn chain_config(args: &Args) -> anyhow::Result<(ChainConfig, ChainSource)> {
    let (base, mut source) = match &args.config {
        Some(p) => match super::cloud::RoverFile::load(p)?.filters {
            Some(t) => (
                toml::Value::Table(t)
                    .try_into::<ChainConfig>()
                    .with_context(|| format!("the [filters] table of {}", p.display()))?,
                ChainSource::Config,
            ),
            None => (ChainConfig::default(), ChainSource::Default),
        },
        None => (ChainConfig::default(), ChainSource::Default),
    };
    let defaults = ChainConfig::default();
    if let Some(s) = &args.sor {
        let k = s[0];
        anyhow::ensure!(
            k >= 0.0 && k.fract() == 0.0,
            "--sor: K must be a whole number ≥ 0, got {k}"
        );
        anyhow::ensure!(
            s[1].is_finite(),
            "--sor: STD_MUL must be a finite number, got {}",
            s[1]
        );
    }
    if let Some(v) = args.voxel {
        anyhow::ensure!(
            v.is_finite() && v >= 0.0,
            "--voxel: the edge must be a length in metres ≥ 0 (0 leaves the voxel grid out), got {v}"
        );
    }
    if let Some(c) = &args.crop {
        anyhow::ensure!(
            c.iter().all(|x| x.is_finite() && *x >= 0.0) && (c[1] == 0.0 || c[0] < c[1]),
            "--crop: MIN and MAX must be ranges in metres with 0 ≤ MIN < MAX (MAX 0 leaves the \
             crop out), got {} {}",
            c[0],
            c[1]
        );
    }
    let enables_crop = args.crop.as_ref().is_some_and(|c| c[1] > 0.0);
    let enables_voxel = args.voxel.is_some_and(|v| v > 0.0);
    let enables_sor = args.sor.as_ref().is_some_and(|s| s[0] > 0.0);
    let enables_ground = args.ground.is_some_and(|g| g != GroundArg::None);
    let mut cfg = base.clone();
    if enables_crop || enables_voxel || enables_sor || enables_ground {
        source = ChainSource::CommandLine;
        cfg.crop = None;
        cfg.voxel = None;
        cfg.outliers = None;
        cfg.ground = None;
        if enables_ground {
            cfg.ground = base.ground.clone().or(defaults.ground.clone());
        }
        if enables_crop {
            cfg.crop = base.crop.or(defaults.crop);
        }
        // a stage named here must be in the order (a [filters] table may leave it out)
        for st in [Stage::Crop, Stage::Voxel, Stage::Outliers, Stage::Ground] {
            if !cfg.order.contains(&st) {
                cfg.order.push(st);
            }
        }
    }
    if let Some(o) = &args.origin {
        let o = [o[0], o[1], o[2]];
        if let Some(c) = cfg.crop.as_mut() {
            c.origin = o;
        }
        if let Some(g) = cfg.ground.as_mut() {
            g.local.origin = o;
        }
    }
    if let Some(c) = &args.crop {
        cfg.crop = (c[1] > 0.0).then(|| CropParams {
            min_range: c[0],
            max_range: c[1],
            origin: args
                .origin
                .as_ref()
                .map_or([0.0; 3], |o| [o[0], o[1], o[2]]),
            ..Default::default()
        });
    }
    if let Some(v) = args.voxel {
        cfg.voxel = (v > 0.0).then(|| VoxelParams::cubic(v));
    }
    if let Some(s) = &args.sor {
        let k = s[0];
        cfg.outliers = (k > 0.0).then(|| SorParams::new(k as usize, s[1]));
    }
    match args.ground {
        Some(GroundArg::None) => cfg.ground = None,
        Some(m) => {
            let g = cfg.ground.get_or_insert_with(GroundParams::default);
            g.method = if m == GroundArg::Ransac {
                GroundMethod::Ransac
            } else {
                GroundMethod::Local
            };
            if m == GroundArg::LocalLow {
                g.local = lidarnav_filters::ground::LocalGroundParams {
                    origin: g.local.origin,
                    sensor_height: g.local.sensor_height,
                    zones: std::mem::take(&mut g.local.zones),
                    ..lidarnav_filters::ground::LocalGroundParams::keep_low_obstacles()
                };
            }
        }
        None => {}
    }
    // options of a stage that does not run are mistakes, not silently ignored
    let ground_opts = [
        ("--ground-dist", args.ground_dist.is_some()),
        ("--ground-max-tilt", args.ground_max_tilt.is_some()),
        ("--sensor-height", args.sensor_height.is_some()),
        ("--ground-out", args.ground_out.is_some()),
    ];
    if cfg.ground.is_none() {
        if let Some((flag, _)) = ground_opts.iter().find(|(_, given)| *given) {
            anyhow::bail!(
                "{flag} is given, but the ground stage does not run (name it with --ground \
                 ransac|local|local-low)"
            );
        }
    }
    if args.origin.is_some() && cfg.crop.is_none() && cfg.ground.is_none() {
        anyhow::bail!(
            "--origin is given, but neither the crop nor the ground stage runs (it is their \
             sensor origin)"
        );
    }
    if let Some(g) = cfg.ground.as_mut() {
        if let Some(d) = args.ground_dist {
            g.ransac.distance = d;
            g.local.ground_band = d as f32;
        }
        if let Some(t) = args.ground_max_tilt {
            g.ransac.max_angle = t;
            g.local.max_tilt = t as f32;
        }
        if let Some(h) = args.sensor_height {
            g.local.sensor_height = h;
        }
    }
    Ok((cfg, source))
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    let (cfg, source) = chain_config(&args)?;
    // refuse an output name no writer takes before the work, not after it
    for p in std::iter::once(&args.output).chain(&args.ground_out) {
        if lidarnav_cloudio::Format::from_path(p).is_none() {
            anyhow::bail!(
                "{}: unknown cloud file extension (expected .pcd, .ply, .las or .laz)",
                p.display()
            );
        }
    }
    let t0 = std::time::Instant::now();
    let mut chain = FilterChain::new(cfg.clone()).context("configuring the filter chain")?;
    let cloud = lidarnav_cloudio::read_cloud(&args.input).context("reading the input cloud")?;
    let mut out = ChainOutput::default();
    let stats = chain
        .run(&cloud, &mut out)
        .context("filtering the input cloud")?;
    lidarnav_cloudio::write_cloud(&args.output, &out.points, None)
        .context("writing the output cloud")?;
    if let Some(g) = &args.ground_out {
        lidarnav_cloudio::write_cloud(g, &out.ground, None).context("writing the ground points")?;
    }
    let stages_run = stats
        .stages
        .iter()
        .map(|st| StageRun {
            stage: st.stage.name(),
            input: st.input,
            output: st.output,
            removed: st.input.saturating_sub(st.output),
            ms: st.micros as f64 / 1e3,
        })
        .collect();
    let summary = Summary {
        input: args.input.display().to_string(),
        output: args.output.display().to_string(),
        ground_output: args.ground_out.as_ref().map(|p| p.display().to_string()),
        chain: source,
        stages_run,
        config: &cfg,
        total_ms: t0.elapsed().as_secs_f64() * 1e3,
        stats,
    };
    ctx.summary(&summary, || {
        let from = match summary.chain {
            ChainSource::CommandLine => "the stages named on the command line",
            ChainSource::Config => "the [filters] table of --config",
            ChainSource::Default => "the default chain",
        };
        let mut s = format!(
            "{}: {} points; ran {from}: {}\n",
            summary.input,
            summary.stats.input,
            if summary.stages_run.is_empty() {
                "none".to_string()
            } else {
                summary
                    .stages_run
                    .iter()
                    .map(|r| r.stage)
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        );
        for st in &summary.stages_run {
            s += &format!(
                "  {:<9} {:>9} → {:>9}  removed {:>9}  ({:.1} ms)\n",
                st.stage, st.input, st.output, st.removed, st.ms
            );
        }
        s += &format!("kept {} points → {}", summary.stats.output, summary.output);
        if let Some(g) = &summary.ground_output {
            s += &format!("\nground {} points → {g}", summary.stats.ground);
        }
        s
    });
    Ok(())
}
