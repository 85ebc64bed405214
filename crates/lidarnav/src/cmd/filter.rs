//! `lidarnav filter`: crop, voxel grid, outlier removal and ground segmentation of a cloud file.
//!
//! The chain comes from the `[filters]` table of the rover configuration (`--config`), or the
//! rover defaults (crop 0.5–40 m, 5 cm voxels, k = 50 / 0.55 outlier removal, local ground
//! model); the flags below override single stages.
use crate::ui::Ctx;
use anyhow::Context;
use lidarnav_filters::{
    ChainConfig, ChainOutput, CropParams, FilterChain, GroundMethod, GroundParams, SorParams,
    VoxelParams,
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
    /// Rover configuration (TOML) whose `[filters]` table sets the chain.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Voxel edge in metres (0 disables the voxel grid).
    #[arg(long)]
    pub voxel: Option<f32>,
    /// Statistical outlier removal: K neighbours and the std multiplier (K = 0 disables).
    #[arg(long, num_args = 2, value_names = ["K", "STD_MUL"])]
    pub sor: Option<Vec<f64>>,
    /// Ground segmentation method.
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
    /// Range crop: smallest and largest range from the sensor origin, metres (max 0 disables).
    #[arg(long, num_args = 2, value_names = ["MIN", "MAX"])]
    pub crop: Option<Vec<f32>>,
    /// Sensor origin in the cloud's frame (for the crop ranges and the local ground bins).
    #[arg(long, num_args = 3, value_names = ["X", "Y", "Z"], allow_negative_numbers = true)]
    pub origin: Option<Vec<f32>>,
    /// Sensor height above the ground below it, metres (local ground model).
    #[arg(long)]
    pub sensor_height: Option<f32>,
}

#[derive(serde::Serialize)]
struct Summary<'a> {
    input: String,
    output: String,
    ground_output: Option<String>,
    config: &'a ChainConfig,
    stats: lidarnav_filters::ChainStats,
    total_ms: f64,
}

fn chain_config(args: &Args) -> anyhow::Result<ChainConfig> {
    let mut cfg = match &args.config {
        Some(p) => match super::cloud::RoverFile::load(p)?.filters {
            Some(t) => toml::Value::Table(t)
                .try_into::<ChainConfig>()
                .with_context(|| format!("the [filters] table of {}", p.display()))?,
            None => ChainConfig::default(),
        },
        None => ChainConfig::default(),
    };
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
        anyhow::ensure!(
            k >= 0.0 && k.fract() == 0.0,
            "--sor: K must be a whole number ≥ 0, got {k}"
        );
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
    Ok(cfg)
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    let cfg = chain_config(&args)?;
    let t0 = std::time::Instant::now();
    let cloud = lidarnav_cloudio::read_cloud(&args.input)
        .with_context(|| format!("reading {}", args.input.display()))?;
    let mut chain = FilterChain::new(cfg.clone()).context("configuring the filter chain")?;
    let mut out = ChainOutput::default();
    let stats = chain
        .run(&cloud, &mut out)
        .with_context(|| format!("filtering {}", args.input.display()))?;
    lidarnav_cloudio::write_cloud(&args.output, &out.points, None)
        .with_context(|| format!("writing {}", args.output.display()))?;
    if let Some(g) = &args.ground_out {
        lidarnav_cloudio::write_cloud(g, &out.ground, None)
            .with_context(|| format!("writing {}", g.display()))?;
    }
    let summary = Summary {
        input: args.input.display().to_string(),
        output: args.output.display().to_string(),
        ground_output: args.ground_out.as_ref().map(|p| p.display().to_string()),
        config: &cfg,
        total_ms: t0.elapsed().as_secs_f64() * 1e3,
        stats,
    };
    ctx.summary(&summary, || {
        let mut s = format!("{}: {} points\n", summary.input, summary.stats.input);
        for st in &summary.stats.stages {
            s += &format!(
                "  {:<9} {:>9} → {:>9}  ({:.1} ms)\n",
                st.stage.name(),
                st.input,
                st.output,
                st.micros as f64 / 1e3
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
