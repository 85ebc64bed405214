//! `lidarnav experiment`: the experiments of the original work, in simulation.
use crate::topics::{Cadence, Topic, TopicView};
use crate::ui::Ctx;
use anyhow::Context;
use lidarnav_autonomy::{Agent, Mission};
use lidarnav_cloudio::{create_writer, CloudWriter, Fields, WriteOptions};
use lidarnav_experiment::{
    agent_config_for, figure, record_survey_part, run_agent_with, survey_stations, ExperimentError,
    RunOptions, RunResult, TickView,
};
use lidarnav_record::McapReader;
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
    /// The map is built in advance from a survey recorded in parts (the rover stands at
    /// several stations while its sensors record), then the rover plans through the known
    /// map and drives its mission; the map keeps updating from the live sensors.
    Prepared(PreparedArgs),
    /// Randomised worlds and missions (`random:SEED` plus obstacles across the route), with
    /// optional faults; the ground truth judges collisions and feasibility.
    Batch(crate::cmd::batch::BatchArgs),
    /// The rover on loopback in separate processes: the simulator as the autopilot's physics
    /// (ArduPilot SITL's JSON interface) and sensors on the wire, the test autopilot or your
    /// own `ardurover` (--ardupilot), `lidarnav run` driving it over MAVLink in GUIDED; the
    /// mission uploaded by a ground station.
    Sitl(crate::cmd::sitl::SitlArgs),
}

/// How the loop's plans move the rover (`--car`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum LoopCar {
    /// Straight segments along which the box turns (the default).
    #[default]
    Straight,
    /// Reeds–Shepp curves at the turning radius, forward and reverse, followed as planned.
    ReedsShepp,
}

impl From<LoopCar> for lidarnav_autonomy::CarMotion {
    fn from(c: LoopCar) -> Self {
        match c {
            LoopCar::Straight => lidarnav_autonomy::CarMotion::Straight,
            LoopCar::ReedsShepp => lidarnav_autonomy::CarMotion::ReedsShepp,
        }
    }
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
    /// How the loop's plans move the rover: straight segments, or Reeds–Shepp curves that
    /// reverse where the rover cannot turn.
    #[arg(long, value_enum, default_value_t = LoopCar::Straight)]
    pub car: LoopCar,
    /// What to do with a waypoint that cannot be reached (occupied, or no path in the known
    /// map): skip it after --patience (the experiments' default), hold for an operator, or
    /// move it to the nearest free pose within 1 m.
    #[arg(long, value_enum, default_value_t = Unreachable::Skip)]
    pub on_unreachable: Unreachable,
    /// How long an unreachable verdict must stand before the waypoint is skipped, s.
    #[arg(long, default_value_t = 5.0)]
    pub patience: f64,
    /// The georeferenced cloud: cloud.laz (compressed LAS 1.4, the default), cloud.las
    /// (uncompressed, as `lidarnav cloud` writes it), or none. run.mcap keeps every byte
    /// either way.
    #[arg(long, value_enum, default_value_t = CloudOut::Laz)]
    pub cloud: CloudOut,
    /// Keep only the first point of each cube of this size in the cloud, m (0: every point):
    /// the cloud then grows with the area, not with the time.
    #[arg(long, default_value_t = 0.0)]
    pub cloud_voxel: f64,
    #[command(flatten)]
    pub gcs: crate::gcs::GcsArgs,
}

/// `--cloud`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum CloudOut {
    Laz,
    Las,
    None,
}

impl CloudOut {
    /// The file name, if any.
    pub fn file_name(self) -> Option<&'static str> {
        match self {
            CloudOut::Laz => Some("cloud.laz"),
            CloudOut::Las => Some("cloud.las"),
            CloudOut::None => None,
        }
    }
}

/// `--on-unreachable` (lidarnav_autonomy::OnUnreachable).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unreachable {
    Hold,
    Skip,
    Move,
}

impl OnTheFlyArgs {
    /// The mission policy these options ask for.
    pub fn mission_policy(&self) -> lidarnav_autonomy::MissionPolicy {
        use lidarnav_autonomy::OnUnreachable;
        lidarnav_autonomy::MissionPolicy {
            on_unreachable: match self.on_unreachable {
                Unreachable::Hold => OnUnreachable::Hold,
                Unreachable::Skip => OnUnreachable::Skip,
                Unreachable::Move => OnUnreachable::Move,
            },
            patience_s: self.patience,
            ..Default::default()
        }
    }
}

#[derive(clap::Args, Debug, Clone)]
pub struct PreparedArgs {
    #[command(flatten)]
    pub run: OnTheFlyArgs,
    /// Parts of the survey (stations along the mission: its start and waypoints).
    #[arg(long, default_value_t = 4)]
    pub parts: usize,
    /// Seconds recorded at each station (the receiver reaches a fixed RTK solution about 2 s
    /// after power-on; only fixed solutions georeference).
    #[arg(long, default_value_t = 6.0)]
    pub survey_time: f64,
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    match args.which {
        Which::OnTheFly(a) => {
            let r = on_the_fly(ctx, &a)?;
            print_summary(ctx, &r, &a.out);
            Ok(())
        }
        Which::Prepared(p) => {
            let r = prepared(ctx, &p)?;
            print_summary(ctx, &r, &p.run.out);
            Ok(())
        }
        Which::Batch(b) => crate::cmd::batch::run(ctx, &b).map(|_| ()),
        Which::Sitl(a) => {
            let m = crate::cmd::sitl::run(ctx, &a)?;
            crate::cmd::sitl::print_summary(ctx, &m, &a.out);
            Ok(())
        }
    }
}

/// What a run writes while it runs: run.mcap (every sensor byte, plus the agent's pose,
/// plan, point clouds and map on Foxglove channels), cloud.laz (or cloud.las, thinned or not),
/// and the same Foxglove topics live (`--foxglove`).
struct Outputs {
    rec: Option<RecordWriter>,
    cloud: Option<Box<dyn CloudWriter>>,
    cloud_path: PathBuf,
    cadence: Cadence,
    fox: Option<crate::foxglove::FoxgloveLive>,
}

impl Outputs {
    fn create(
        out: &Path,
        record: bool,
        cloud: CloudOut,
        cloud_voxel: f64,
        fox: Option<crate::foxglove::FoxgloveLive>,
    ) -> anyhow::Result<Outputs> {
        anyhow::ensure!(
            cloud_voxel.is_finite() && cloud_voxel >= 0.0,
            "--cloud-voxel must be a size ≥ 0 m, not {cloud_voxel}"
        );
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let rec = if record {
            let p = out.join("run.mcap");
            Some(RecordWriter::create(&p).with_context(|| format!("creating {}", p.display()))?)
        } else {
            None
        };
        let cloud_path = out.join(cloud.file_name().unwrap_or("cloud.laz"));
        let wopts = WriteOptions {
            fields: Fields::ALL,
            ..Default::default()
        };
        let cloud = match cloud.file_name() {
            Some(_) => {
                let w = create_writer(&cloud_path, &wopts)
                    .with_context(|| format!("creating {}", cloud_path.display()))?;
                Some(if cloud_voxel > 0.0 {
                    Box::new(lidarnav_cloudio::VoxelThin::new(w, cloud_voxel))
                        as Box<dyn CloudWriter>
                } else {
                    w
                })
            }
            None => None,
        };
        Ok(Outputs {
            rec,
            cloud,
            cloud_path,
            cadence: Cadence::default(),
            fox,
        })
    }

    fn sink(&mut self, o: &SensorOutput) -> Result<(), ExperimentError> {
        if let Some(w) = self.rec.as_mut() {
            write_output(w, o).map_err(|e| ExperimentError::Output(format!("run.mcap: {e:#}")))?;
        }
        Ok(())
    }

    fn observe(&mut self, v: &TickView) -> Result<(), ExperimentError> {
        if let Some(c) = self.cloud.as_mut() {
            c.write_points(v.new_points).map_err(|e| {
                ExperimentError::Output(format!(
                    "{}: {}",
                    self.cloud_path.display(),
                    lidarnav_core::error_chain(&e)
                ))
            })?;
        }
        self.record(v)
            .map_err(|e| ExperimentError::Output(format!("run.mcap: {e:#}")))
    }

    /// The Foxglove topics, into run.mcap and to the live stream's subscribers (built once,
    /// only when one of them takes it).
    fn record(&mut self, v: &TickView) -> anyhow::Result<()> {
        let Outputs {
            rec, fox, cadence, ..
        } = self;
        if rec.is_none() && fox.is_none() {
            return Ok(());
        }
        let view = TopicView {
            t: v.t,
            host: v.host,
            agent: v.agent,
            new_points: v.new_points,
            plan_changed: v.plan_changed,
            true_pose: Some(v.true_pose),
        };
        let recording = rec.is_some();
        let live = fox.as_ref();
        let wanted = |t: Topic| recording || live.is_some_and(|f| f.wanted(t));
        let mut msgs = Vec::new();
        cadence.step(&view, &wanted, &mut |t, m| {
            msgs.push((t, m));
            Ok(())
        })?;
        for (t, m) in &msgs {
            if let Some(w) = rec.as_mut() {
                w.write_foxglove(t.name(), v.host, m)?;
            }
            if let Some(f) = fox.as_mut() {
                f.publish(*t, v.host, m);
            }
        }
        Ok(())
    }

    fn finish(mut self) -> anyhow::Result<()> {
        if let Some(c) = self.cloud.as_mut() {
            c.finish()
                .with_context(|| format!("finishing {}", self.cloud_path.display()))?;
        }
        if let Some(mut w) = self.rec.take() {
            w.finish().context("finishing run.mcap")?;
        }
        Ok(())
    }
}

/// Runs the on-the-fly experiment and writes its outputs into `a.out`.
pub fn on_the_fly(ctx: &Ctx, a: &OnTheFlyArgs) -> anyhow::Result<RunResult> {
    let sc = lidarnav_sim::load_scenario(&a.scenario, a.seed)
        .with_context(|| format!("loading scenario {}", a.scenario))?;
    let mut cfg = agent_config_for(&sc);
    cfg.planner.seed = a.seed;
    cfg.planner.car = a.car.into();
    cfg.mission = a.mission_policy();
    let mission = Mission::new(sc.mission.waypoints.clone(), 0.35)?;
    let agent = Agent::new(cfg, mission).context("setting up the agent")?;
    drive(ctx, &sc, agent, a, None)
}

/// Drives `agent` through the scenario's mission, writing every output into `a.out`.
fn drive(
    ctx: &Ctx,
    sc: &lidarnav_sim::Scenario,
    agent: Agent,
    a: &OnTheFlyArgs,
    prepared_map: Option<lidarnav_experiment::map_quality::MapQuality>,
) -> anyhow::Result<RunResult> {
    let fox = crate::foxglove::start(&a.gcs.foxglove, &Topic::SIMULATED)?;
    let outs = std::cell::RefCell::new(Outputs::create(
        &a.out,
        !a.no_recording,
        a.cloud,
        a.cloud_voxel,
        fox,
    )?);
    let pb = ctx.progress((a.max_time * 10.0) as u64, "simulated s");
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
    let area = [sc.area.min, sc.area.max];
    let mut gcs = crate::gcs::start(&a.gcs.serve, area, agent.tree().resolution(), true)?;
    let mut pacer = a.gcs.pacer();
    let (operator, mut bridge) = match gcs.as_mut() {
        Some(g) => (
            Some(&mut g.operator as &mut dyn lidarnav_experiment::Operator),
            Some(&mut g.bridge),
        ),
        None => (None, None),
    };
    let result = run_agent_with(
        sc,
        agent,
        &opts,
        &mut |o| outs.borrow_mut().sink(o),
        &mut |v| {
            if let Some(p) = pacer.as_mut() {
                p.wait_for(v.t);
            }
            outs.borrow_mut().observe(v)?;
            if let Some(b) = bridge.as_mut() {
                b.observe(&crate::gcs::LoopView::from(v));
            }
            Ok(())
        },
        &mut progress,
        operator,
    )
    .context("running the experiment")?;
    let mut result = result;
    result.metrics.prepared_map_quality = prepared_map;
    pb.finish_and_clear();
    outs.into_inner().finish()?;
    write_outputs(&a.out, &result)?;
    Ok(result)
}

/// The prepared experiment: survey in parts → map from the recordings → plan and drive.
pub fn prepared(ctx: &Ctx, p: &PreparedArgs) -> anyhow::Result<RunResult> {
    let a = &p.run;
    let sc = lidarnav_sim::load_scenario(&a.scenario, a.seed)
        .with_context(|| format!("loading scenario {}", a.scenario))?;
    anyhow::ensure!(
        p.survey_time > 0.5 && p.survey_time.is_finite(),
        "--survey-time must be more than 0.5 s"
    );
    let dir = a.out.join("survey");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let stations = survey_stations(&sc, p.parts);
    let mut cfg = agent_config_for(&sc);
    cfg.planner.seed = a.seed;
    cfg.planner.car = a.car.into();
    cfg.mission = a.mission_policy();
    let mission = Mission::new(sc.mission.waypoints.clone(), 0.35)?;
    let mut agent = Agent::new(cfg, mission.clone()).context("setting up the agent")?;
    let pb = ctx.progress(stations.len() as u64 * 2, "survey parts recorded / mapped");
    let mut paths = Vec::new();
    for (k, st) in stations.iter().enumerate() {
        let path = dir.join(format!("part-{}.mcap", k + 1));
        let mut w =
            RecordWriter::create(&path).with_context(|| format!("creating {}", path.display()))?;
        record_survey_part(&sc, k, *st, a.seed, p.survey_time, &mut |o| {
            write_output(&mut w, o).map_err(|e| ExperimentError::Output(format!("{e:#}")))
        })
        .with_context(|| format!("recording survey part {}", k + 1))?;
        w.finish()
            .with_context(|| format!("finishing {}", path.display()))?;
        pb.inc(1);
        paths.push(path);
    }
    // the map, from the recordings only
    let t0 = std::time::Instant::now();
    let mut messages = 0u64;
    for path in &paths {
        agent.restart(mission.clone())?;
        let mut r =
            McapReader::open(path).with_context(|| format!("opening {}", path.display()))?;
        while let Some(m) = r.next_message() {
            let m = m.with_context(|| format!("reading {}", path.display()))?;
            let t = m.log_time;
            match m.stream() {
                lidarnav_record::Stream::VlpData => agent.on_lidar_packet(t, &m.data),
                lidarnav_record::Stream::Mip => agent.on_imu_bytes(t, &m.data),
                lidarnav_record::Stream::Sbp => agent.on_gnss_bytes(t, &m.data),
                _ => continue,
            }
            agent.ingest(t);
            messages += 1;
        }
        if let Some(loss) = r.report().loss.as_ref() {
            tracing::warn!(path = %path.display(), ?loss, "survey recording ended early");
        }
        pb.inc(1);
    }
    agent.restart(mission)?;
    pb.finish_and_clear();
    anyhow::ensure!(
        agent.tree().num_leaf_nodes() > 0,
        "the survey produced no georeferenced points (no fixed RTK during the {} s at each \
         station? the simulated receiver needs about 2 s to fix): try a longer --survey-time",
        p.survey_time
    );
    let map_s = t0.elapsed().as_secs_f64();
    let bt = a.out.join("prepared-map.bt");
    {
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(&bt).with_context(|| format!("creating {}", bt.display()))?,
        );
        agent
            .tree()
            .clone()
            .write_bt(&mut f)
            .with_context(|| format!("writing {}", bt.display()))?;
    }
    if !ctx.json && !ctx.quiet {
        eprintln!(
            "prepared map: {} survey parts ({} messages) mapped in {:.1} s: {} leaves; {}",
            paths.len(),
            messages,
            map_s,
            agent.tree().num_leaf_nodes(),
            bt.display()
        );
    }
    let quality = lidarnav_experiment::experiment::judge_map(agent.tree(), &sc, &[]);
    drive(ctx, &sc, agent, a, Some(quality))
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
pub fn cpu_time_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

pub fn print_summary(ctx: &Ctx, r: &RunResult, out: &Path) {
    let m = &r.metrics;
    let reaction = if m.reaction_ms.count == 0 {
        "no plan invalidated by a map update".to_string()
    } else {
        format!(
            "reaction p99 {:.1} ms over {} plan invalidations",
            m.reaction_ms.p99_ms, m.reaction_ms.count
        )
    };
    let skipped: Vec<String> = m
        .skipped_waypoints
        .iter()
        .map(|w| {
            let obj = w.object.as_ref().map_or(String::new(), |o| {
                format!(", the true object #{} {:?}", o.id, o.name)
            });
            format!("{} ({}{obj})", w.waypoint, w.kind)
        })
        .collect();
    let skipped = if skipped.is_empty() {
        String::new()
    } else {
        format!(
            "; skipped waypoints {} after {:.1} s of waiting",
            skipped.join(", "),
            m.waiting_s
        )
    };
    let cloud = ["cloud.laz", "cloud.las"]
        .into_iter()
        .find(|f| out.join(f).is_file())
        .map_or(String::new(), |f| format!("{f}, "));
    ctx.summary(m, || {
        format!(
            "{}: {} — {} of {} waypoints reached{skipped}, {} collisions (ground truth), minimum clearance {:.2} m, \
             {:.1} m driven in {:.1} s of mission time, {} replans, {} stops; map updates p50 {:.1} ms / p99 {:.1} ms, \
             planning p50 {:.1} ms / p99 {:.1} ms, {}; \
             {:.1} s simulated in {:.1} s wall time.\n\
             outputs in {}: metrics.json, map.bt (opens in Octovis), {cloud}run.mcap, figure.png",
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
            reaction,
            m.sim_time_s,
            m.wall_time_s,
            out.display()
        )
    });
}
