//! `lidarnav experiment`: the experiments of the original work, in simulation.
use crate::ui::Ctx;
use anyhow::Context;
use lidarnav_autonomy::{
    agent_config_for, figure, run_on_the_fly, ExperimentError, RunOptions, RunResult,
};
use lidarnav_cloudio::{create_writer, CloudWriter, Fields, WriteOptions};
use lidarnav_record::{RecordWriter, Stream};
use lidarnav_sim::{Channel, Payload, SensorOutput};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    which: Which,
}

#[derive(clap::Subcommand, Debug)]
enum Which {
    /// Mapping runs alongside planning: the rover discovers the area while it drives.
    OnTheFly(OnTheFlyArgs),
}

#[derive(clap::Args, Debug, Clone)]
pub struct OnTheFlyArgs {
    /// A built-in scenario name (`benches`, `square`, …) or a scenario TOML file.
    pub scenario: String,
    /// Output folder (created).
    #[arg(short, long, default_value = "out/experiment")]
    pub out: PathBuf,
    /// Seed of the simulation (noise, faults) and of the planner.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Give up after this much simulated time, s.
    #[arg(long, default_value_t = 240.0)]
    pub max_time: f64,
    /// Do not write run.mcap (the recording of every sensor byte).
    #[arg(long)]
    pub no_recording: bool,
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    match args.which {
        Which::OnTheFly(a) => {
            let r = on_the_fly(ctx, &a)?;
            print_summary(ctx, &r, &a.out);
            Ok(())
        }
    }
}

/// Runs the on-the-fly experiment and writes its outputs into `a.out`.
pub fn on_the_fly(ctx: &Ctx, a: &OnTheFlyArgs) -> anyhow::Result<RunResult> {
    let sc = lidarnav_sim::load_scenario(&a.scenario, a.seed)
        .with_context(|| format!("loading scenario {}", a.scenario))?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut cfg = agent_config_for(&sc);
    cfg.planner.seed = a.seed;
    let mut rec = if a.no_recording {
        None
    } else {
        let p = a.out.join("run.mcap");
        Some(RecordWriter::create(&p).with_context(|| format!("creating {}", p.display()))?)
    };
    let cloud_path = a.out.join("cloud.las");
    let wopts = WriteOptions {
        fields: Fields::ALL,
        ..Default::default()
    };
    let mut cloud: Box<dyn CloudWriter> = create_writer(&cloud_path, &wopts)
        .with_context(|| format!("creating {}", cloud_path.display()))?;
    let pb = ctx.progress((a.max_time * 10.0) as u64, "simulated s");
    let mut sink = |o: &SensorOutput| -> Result<(), ExperimentError> {
        if let Some(w) = rec.as_mut() {
            write_output(w, o).map_err(|e| ExperimentError::Output(e.to_string()))?;
        }
        Ok(())
    };
    let mut points = |p: &[lidarnav_core::CloudPoint]| -> Result<(), ExperimentError> {
        cloud
            .write_points(p)
            .map_err(|e| ExperimentError::Output(e.to_string()))
    };
    let mut progress = |t: f64, state: &lidarnav_autonomy::AgentState| {
        pb.set_position((t * 10.0) as u64);
        if let lidarnav_autonomy::AgentState::Stopped(r) = state {
            pb.set_message(format!("stopped: {r}"));
        }
    };
    let opts = RunOptions {
        seed: a.seed,
        max_time_s: a.max_time,
    };
    let result = run_on_the_fly(&sc, cfg, &opts, &mut sink, &mut points, &mut progress)
        .context("running the experiment")?;
    pb.finish_and_clear();
    cloud.finish().context("finishing cloud.las")?;
    if let Some(mut w) = rec {
        w.finish().context("finishing run.mcap")?;
    }
    write_outputs(&a.out, &result)?;
    Ok(result)
}

fn write_output(w: &mut RecordWriter, o: &SensorOutput) -> anyhow::Result<()> {
    match (&o.channel, &o.payload) {
        (Channel::LidarData, Payload::Raw(b)) => w.write_raw(&Stream::VlpData, o.log_time, b)?,
        (Channel::LidarPosition, Payload::Raw(b)) => {
            w.write_raw(&Stream::VlpPosition, o.log_time, b)?
        }
        (Channel::ImuSerial, Payload::Raw(b)) => w.write_raw(&Stream::Mip, o.log_time, b)?,
        (Channel::GnssSerial, Payload::Raw(b)) => w.write_raw(&Stream::Sbp, o.log_time, b)?,
        (ch, Payload::Json(v)) => w.write_json(ch.topic(), "lidarnav.Truth", o.log_time, v)?,
        (ch, Payload::Raw(b)) => {
            w.write_raw(&Stream::Other(ch.topic().to_string()), o.log_time, b)?
        }
    }
    Ok(())
}

fn write_outputs(dir: &Path, r: &RunResult) -> anyhow::Result<()> {
    let mut metrics = serde_json::to_value(&r.metrics)?;
    if let Some(cpu) = cpu_time_s() {
        metrics["cpu_time_s"] = serde_json::json!(cpu);
        metrics["cpu_s_per_sim_s"] = serde_json::json!(cpu / r.metrics.sim_time_s.max(1e-9));
    }
    let p = dir.join("metrics.json");
    std::fs::write(&p, serde_json::to_string_pretty(&metrics)?)
        .with_context(|| format!("writing {}", p.display()))?;
    let p = dir.join("map.bt");
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&p).with_context(|| format!("creating {}", p.display()))?,
    );
    let mut tree = r.agent.tree().clone();
    tree.write_bt(&mut f)
        .with_context(|| format!("writing {}", p.display()))?;
    let p = dir.join("figure.png");
    std::fs::write(&p, figure(r)?).with_context(|| format!("writing {}", p.display()))?;
    Ok(())
}

/// CPU time of this process so far (user + system), s; Linux only.
fn cpu_time_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

pub fn print_summary(ctx: &Ctx, r: &RunResult, out: &Path) {
    let m = &r.metrics;
    ctx.summary(m, || {
        format!(
            "{}: {} — {} of {} waypoints reached, {} collisions (ground truth), minimum clearance {:.2} m, \
             {:.1} m driven in {:.1} s of mission time, {} replans, {} stops; map updates p50 {:.1} ms / p99 {:.1} ms, \
             planning p50 {:.1} ms / p99 {:.1} ms, reaction p99 {:.1} ms ({} obstacles in the way); \
             {:.1} s simulated in {:.1} s wall time.\n\
             outputs in {}: metrics.json, map.bt (opens in Octovis), cloud.las, run.mcap, figure.png",
            m.scenario,
            if m.success { "success" } else { "FAILED" },
            m.waypoints_reached,
            m.waypoints_total,
            m.collisions,
            m.min_clearance_m,
            m.path_length_m,
            m.mission_time_s,
            m.replans,
            m.stops,
            m.map_update_ms.p50_ms,
            m.map_update_ms.p99_ms,
            m.planning_ms.p50_ms,
            m.planning_ms.p99_ms,
            m.reaction_ms.p99_ms,
            m.reaction_ms.count,
            m.sim_time_s,
            m.wall_time_s,
            out.display()
        )
    });
}
