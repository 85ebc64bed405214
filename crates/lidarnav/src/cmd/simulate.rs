//! `lidarnav simulate`: a rover in a scenario, recorded as a real run would be (MCAP of the
//! sensors' wire bytes at host receive times) plus ground truth on `/truth/*`.
use crate::ui::Ctx;
use anyhow::Context;
use lidarnav_sim::scenario::ReturnMode;
use lidarnav_sim::{
    Driver, McapSink, RawFilesSink, Sim, SimOptions, Sink, Trajectory, WaypointFollower,
};
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A scenario TOML file or a built-in name (`lidarnav scenario list`; `random:N`).
    pub scenario: String,
    /// Drive along timed poses: lines `t x y yaw_deg` (s, m, m, degrees).
    #[arg(long, conflicts_with = "waypoints")]
    pub trajectory: Option<PathBuf>,
    /// Drive through these waypoints instead of the scenario's mission: `x,y` pairs.
    #[arg(long, num_args = 1.., value_name = "X,Y")]
    pub waypoints: Vec<String>,
    /// Simulated seconds (default: until the mission is done, at most --max-duration).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Upper bound when running until the mission is done, s.
    #[arg(long, default_value_t = 600.0)]
    pub max_duration: f64,
    /// Seed of every random process (noise, faults, generated scenarios).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The recording to write (MCAP).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also write the LiDAR stream as a pcap (for Velodyne tools).
    #[arg(long)]
    pub pcap: Option<PathBuf>,
    /// Also write the raw MIP serial bytes.
    #[arg(long)]
    pub mip_out: Option<PathBuf>,
    /// Also write the raw SBP serial bytes.
    #[arg(long)]
    pub sbp_out: Option<PathBuf>,
    /// LiDAR rotation rate, Hz (overrides the scenario).
    #[arg(long)]
    pub lidar_hz: Option<f64>,
    /// LiDAR return mode (overrides the scenario).
    #[arg(long, value_parser = ["strongest", "last", "dual"])]
    pub return_mode: Option<String>,
    /// Also write every LiDAR return as CSV in packet order: sensor time (s past the hour),
    /// sensor-frame x y z, intensity, laser id, object id.
    #[arg(long)]
    pub points_csv: Option<PathBuf>,
    /// Leave out the ground-truth channels.
    #[arg(long)]
    pub no_truth: bool,
}

fn parse_waypoints(v: &[String]) -> anyhow::Result<Vec<[f64; 2]>> {
    v.iter()
        .map(|s| {
            let (x, y) = s
                .split_once(',')
                .with_context(|| format!("waypoint {s:?}: expected x,y"))?;
            let p = [x.trim().parse::<f64>(), y.trim().parse::<f64>()];
            match p {
                [Ok(x), Ok(y)] if x.is_finite() && y.is_finite() => Ok([x, y]),
                _ => anyhow::bail!("waypoint {s:?}: expected two numbers x,y"),
            }
        })
        .collect()
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    let mut sc = lidarnav_sim::load_scenario(&args.scenario, args.seed)?;
    if let Some(hz) = args.lidar_hz {
        sc.sensors.lidar_rotation_hz = hz;
    }
    if let Some(m) = &args.return_mode {
        sc.sensors.lidar_return_mode = match m.as_str() {
            "last" => ReturnMode::Last,
            "dual" => ReturnMode::Dual,
            _ => ReturnMode::Strongest,
        };
    }
    sc.validate()?;
    let opts = SimOptions {
        seed: args.seed,
        truth: !args.no_truth,
        collect_points: args.points_csv.is_some(),
        ..Default::default()
    };
    let mut sim = Sim::new(&sc, opts)?;
    if let Some(p) = &args.trajectory {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let tr = Trajectory::parse(&text).with_context(|| format!("in {}", p.display()))?;
        sim.set_driver(Driver::Trajectory(tr));
    } else if !args.waypoints.is_empty() {
        let w = parse_waypoints(&args.waypoints)?;
        sim.set_driver(Driver::Waypoints(WaypointFollower::new(
            w,
            sc.mission.speed_mps,
        )));
    }
    if let Some(d) = args.duration {
        anyhow::ensure!(d.is_finite() && d > 0.0, "--duration must be > 0");
    }
    let writer = lidarnav_record::RecordWriter::create(&args.output)
        .with_context(|| format!("creating {}", args.output.display()))?;
    let mut mcap = McapSink { writer };
    let create = |p: &Option<PathBuf>| -> anyhow::Result<Option<BufWriter<File>>> {
        p.as_ref()
            .map(|p| {
                File::create(p)
                    .map(BufWriter::new)
                    .with_context(|| format!("creating {}", p.display()))
            })
            .transpose()
    };
    let pcap = create(&args.pcap)?
        .map(lidarnav_sim::wire::PcapWriter::new)
        .transpose()?;
    let mut raw = RawFilesSink {
        pcap,
        mip: create(&args.mip_out)?,
        sbp: create(&args.sbp_out)?,
    };
    let mut points = create(&args.points_csv)?;
    if let Some(w) = points.as_mut() {
        use std::io::Write;
        writeln!(w, "time_s,x,y,z,intensity,laser,id")?;
    }
    let end = args.duration.unwrap_or(args.max_duration);
    let pb = ctx.progress((end * 100.0) as u64, "simulating");
    let started = std::time::Instant::now();
    let stats = {
        let mut sinks: Vec<&mut dyn Sink> = vec![&mut mcap, &mut raw];
        lidarnav_sim::run(
            &mut sim,
            args.duration,
            args.max_duration,
            &mut sinks,
            &mut |s| {
                pb.set_position((s.time() * 100.0) as u64);
                if let Some(w) = points.as_mut() {
                    use std::io::Write;
                    for p in s.take_points() {
                        let us = s.lidar_clock_us(p.time) as f64 * 1e-6;
                        writeln!(
                            w,
                            "{us:.6},{:.5},{:.5},{:.5},{},{},{}",
                            p.sensor.x, p.sensor.y, p.sensor.z, p.intensity, p.ring, p.id
                        )?;
                    }
                }
                Ok(())
            },
        )?
    };
    pb.finish_and_clear();
    let messages = mcap.writer.finish()?;
    if let Some(p) = raw.pcap.take() {
        use std::io::Write;
        p.into_inner().flush()?;
    }
    for w in [raw.mip.as_mut(), raw.sbp.as_mut(), points.as_mut()]
        .into_iter()
        .flatten()
    {
        use std::io::Write;
        w.flush()?;
    }
    let wall = started.elapsed().as_secs_f64();
    // not `json!`, which unwraps: serialising fails only as an error, never as a panic
    let mut summary = serde_json::Map::new();
    let llh = lidarnav_core::EnuFrame::new(sc.origin).to_llh(sc.base_station_enu);
    let rtf = if wall > 0.0 {
        stats.sim_seconds / wall
    } else {
        0.0
    };
    for (k, v) in [
        ("scenario", serde_json::to_value(&sc.name)),
        ("output", serde_json::to_value(&args.output)),
        ("seed", serde_json::to_value(args.seed)),
        ("mcap_messages", serde_json::to_value(messages)),
        ("mission_done", serde_json::to_value(sim.driver_done())),
        ("base_llh", serde_json::to_value(llh)),
        ("wall_seconds", serde_json::to_value(wall)),
        ("real_time_factor", serde_json::to_value(rtf)),
        ("stats", serde_json::to_value(&stats)),
    ] {
        summary.insert(k.to_string(), v.context("building the summary")?);
    }
    ctx.summary(&summary, || {
        format!(
            "{}: {:.1} s simulated in {:.1} s ({:.1}× real time), {:.1} m driven\n  \
             {} LiDAR data + {} position packets ({} returns, {} lost, {} duplicated), \
             {} MIP packets, {} SBP frames in {} serial reads\n  wrote {} ({} messages)",
            sc.name,
            stats.sim_seconds,
            wall,
            if wall > 0.0 {
                stats.sim_seconds / wall
            } else {
                0.0
            },
            stats.distance_m,
            stats.lidar_data_packets,
            stats.lidar_position_packets,
            stats.lidar_returns,
            stats.lidar_lost,
            stats.lidar_duplicated,
            stats.imu_packets,
            stats.sbp_frames,
            stats.serial_reads,
            args.output.display(),
            messages
        )
    });
    Ok(())
}
