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
    /// The recording to write (MCAP); optional with --live.
    #[arg(short, long, required_unless_present = "live")]
    pub output: Option<PathBuf>,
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
    /// Send the sensors on the wire in real time, as the hardware does: VLP-16 data and
    /// position packets as UDP datagrams to --lidar-host at the rover file's `[lidar]` ports,
    /// MIP and SBP bytes through pseudo-terminals (their paths are printed) at the `[imu]` and
    /// `[rtk]` baud rates, so `lidarnav run` can be pointed at them.
    #[arg(long)]
    pub live: bool,
    /// The rover configuration whose ports and baud rates the wire uses (default: the
    /// factory ports 2368/8308 and the scenario's baud rates).
    #[arg(long, requires = "live")]
    pub config: Option<PathBuf>,
    /// Where the VLP-16 packets go.
    #[arg(long, default_value = "127.0.0.1", requires = "live")]
    pub lidar_host: std::net::IpAddr,
    /// Also make a symbolic link to the IMU's pseudo-terminal here (the `[imu] device`).
    #[arg(long, requires = "live")]
    pub imu_link: Option<PathBuf>,
    /// Also make a symbolic link to the RTK receiver's pseudo-terminal here.
    #[arg(long, requires = "live")]
    pub rtk_link: Option<PathBuf>,
    /// Speed factor of the wire (1 = real time; 2 sends twice as fast, for soaks).
    #[arg(long, default_value_t = 1.0, requires = "live")]
    pub speed: f64,
    /// Seconds to wait between creating the pseudo-terminals and sending the first byte.
    #[arg(long, default_value_t = 0.0, requires = "live")]
    pub start_delay: f64,
    /// Be ArduPilot SITL's physics backend (`ardurover --model JSON`): listen for its servo
    /// packets here (ArduPilot's port is 9002) and move the rover only by its steering and
    /// throttle; the sensors go on the wire as with --live alone. Ends at --duration (or
    /// --max-duration) of simulated time, on SIGINT/SIGTERM, or when the autopilot is silent
    /// for --idle-timeout.
    #[arg(long, value_name = "HOST:PORT", requires = "live")]
    pub physics: Option<std::net::SocketAddr>,
    /// With --physics: write the ground truth here (JSON: contacts with the true objects, the
    /// driven trajectory, minimum clearance).
    #[arg(long, requires = "physics")]
    pub truth: Option<PathBuf>,
    /// With --physics: end when no servo packet came for this long, s.
    #[arg(long, default_value_t = 10.0, requires = "physics")]
    pub idle_timeout: f64,
}

/// Hands the simulator's wire bytes to the paced emitter.
struct LiveSink {
    em: lidarnav_live::emit::Emitter,
}

impl Sink for LiveSink {
    fn write(&mut self, o: &lidarnav_sim::SensorOutput) -> lidarnav_sim::Result<()> {
        use lidarnav_record::Stream;
        use lidarnav_sim::{Channel, Payload};
        let stream = match o.channel {
            Channel::LidarData => Stream::VlpData,
            Channel::LidarPosition => Stream::VlpPosition,
            Channel::ImuSerial => Stream::Mip,
            Channel::GnssSerial => Stream::Sbp,
            _ => return Ok(()),
        };
        if let Payload::Raw(b) = &o.payload {
            self.em.emit(o.log_time, &stream, b);
        }
        Ok(())
    }
}

/// A sink that drops everything (no recording asked for).
struct NoSink;
impl Sink for NoSink {
    fn write(&mut self, _: &lidarnav_sim::SensorOutput) -> lidarnav_sim::Result<()> {
        Ok(())
    }
}

/// Sets up the wire: the scenario's clock starts now (after the start delay), its serial lines
/// run at the configured rates; returns the emitter (pseudo-terminals made and announced).
fn live_sink(ctx: &Ctx, args: &Args, sc: &mut lidarnav_sim::Scenario) -> anyhow::Result<LiveSink> {
    use lidarnav_live::emit::{Emitter, PtyLine, Routes};
    let file = match &args.config {
        Some(p) => Some(super::run::RunFile::load(p)?),
        None => None,
    };
    let lidar = file
        .as_ref()
        .and_then(|f| f.lidar.clone())
        .unwrap_or_default();
    if let Some(b) = file.as_ref().and_then(|f| f.imu.as_ref()).map(|s| s.baud) {
        sc.transport.imu_baud = b;
    }
    if let Some(b) = file.as_ref().and_then(|f| f.rtk.as_ref()).map(|s| s.baud) {
        sc.transport.rtk_baud = b;
    }
    anyhow::ensure!(
        args.speed.is_finite() && args.speed > 0.0,
        "--speed must be > 0"
    );
    anyhow::ensure!(
        args.start_delay.is_finite() && args.start_delay >= 0.0,
        "--start-delay must be ≥ 0"
    );
    // like the hardware: GPS and the sensors' clocks run at the wall-clock time
    sc.transport.start_unix_s = lidarnav_core::HostTime::now().as_secs_f64() + args.start_delay;
    let imu = PtyLine::open(args.imu_link.as_deref()).context("the IMU's line")?;
    let rtk = PtyLine::open(args.rtk_link.as_deref()).context("the RTK receiver's line")?;
    let host = args.lidar_host;
    let routes = Routes {
        lidar_data: Some(std::net::SocketAddr::new(host, lidar.data_port)),
        lidar_position: (lidar.position_port != 0)
            .then(|| std::net::SocketAddr::new(host, lidar.position_port)),
        imu: Some(imu),
        rtk: Some(rtk),
    };
    let info = serde_json::json!({
        "lidar_data": routes.lidar_data,
        "lidar_position": routes.lidar_position,
        "imu": routes.imu.as_ref().map(PtyLine::path),
        "imu_pty": routes.imu.as_ref().map(|l| l.slave_path().to_string()),
        "rtk": routes.rtk.as_ref().map(PtyLine::path),
        "rtk_pty": routes.rtk.as_ref().map(|l| l.slave_path().to_string()),
    });
    if !ctx.quiet {
        eprintln!(
            "simulate --live: VLP-16 → udp {}:{} (position {}), IMU (MIP, {} Bd) on {}, RTK (SBP, {} Bd) on {}",
            host,
            lidar.data_port,
            lidar.position_port,
            sc.transport.imu_baud,
            info["imu"].as_str().unwrap_or("?"),
            sc.transport.rtk_baud,
            info["rtk"].as_str().unwrap_or("?"),
        );
    }
    if args.start_delay > 0.0 {
        std::thread::sleep(std::time::Duration::from_secs_f64(args.start_delay));
    }
    Ok(LiveSink {
        em: Emitter::new(routes, args.speed)?,
    })
}

/// `--physics`: the simulator as ArduPilot SITL's physics backend.
fn physics(
    ctx: &Ctx,
    args: &Args,
    sc: &mut lidarnav_sim::Scenario,
    addr: std::net::SocketAddr,
    em: lidarnav_live::emit::Emitter,
) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.trajectory.is_none() && args.waypoints.is_empty(),
        "--physics: the autopilot drives the rover (no --trajectory or --waypoints)"
    );
    anyhow::ensure!(
        args.idle_timeout.is_finite() && args.idle_timeout > 0.0,
        "--idle-timeout must be > 0 s"
    );
    super::run::install_signals();
    let t = super::physics::serve(
        sc,
        args.seed,
        addr,
        em,
        args.truth.as_deref(),
        args.duration.unwrap_or(args.max_duration),
        std::time::Duration::from_secs_f64(args.idle_timeout),
        &super::run::stopping,
        ctx.quiet,
    )?;
    ctx.summary(&t, || {
        format!(
            "{}: {:.1} s simulated under the autopilot ({} steps, {} re-sends), {:.1} m driven, \
             {} collisions (ground truth), minimum clearance {:.2} m{}",
            t.scenario,
            t.sim_seconds,
            t.steps,
            t.resends,
            t.path_length_m,
            t.collisions,
            t.min_clearance_m,
            args.truth
                .as_ref()
                .map_or(String::new(), |p| format!("; truth in {}", p.display()))
        )
    });
    Ok(())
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
    let mut live = if args.live {
        Some(live_sink(ctx, &args, &mut sc)?)
    } else {
        None
    };
    sc.validate()?;
    if let Some(addr) = args.physics {
        if let Some(l) = live.take() {
            return physics(ctx, &args, &mut sc, addr, l.em);
        }
    }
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
    let mut mcap = match &args.output {
        Some(o) => Some(McapSink {
            writer: lidarnav_record::RecordWriter::create(o)
                .with_context(|| format!("creating {}", o.display()))?,
        }),
        None => None,
    };
    let mut no_sink = NoSink;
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
        let mut sinks: Vec<&mut dyn Sink> = vec![&mut raw];
        match mcap.as_mut() {
            Some(m) => sinks.push(m),
            None => sinks.push(&mut no_sink),
        }
        if let Some(l) = live.as_mut() {
            sinks.push(l);
        }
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
    let messages = match mcap.as_mut() {
        Some(m) => m.writer.finish()?,
        None => 0,
    };
    /// What went out on the wire with `--live`.
    #[derive(serde::Serialize)]
    struct Wire<C> {
        counts: C,
        max_late_s: f64,
    }
    let wire = live.as_ref().map(|l| Wire {
        counts: l.em.counts(),
        max_late_s: l.em.max_late_s(),
    });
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
        ("wire", serde_json::to_value(&wire)),
    ] {
        summary.insert(k.to_string(), v.context("building the summary")?);
    }
    ctx.summary(&summary, || {
        format!(
            "{}: {:.1} s simulated in {:.1} s ({:.1}× real time), {:.1} m driven\n  \
             {} LiDAR data + {} position packets ({} returns, {} lost, {} duplicated), \
             {} MIP packets, {} SBP frames in {} serial reads\n  wrote {} ({} messages){}",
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
            args.output
                .as_ref()
                .map_or("no recording".into(), |o| o.display().to_string()),
            messages,
            live.as_ref().map_or(String::new(), |l| format!(
                "\n  on the wire (at most {:.3} s late): {}",
                l.em.max_late_s(),
                l.em.counts()
                    .iter()
                    .map(|(t, c)| format!(
                        "{t} {} messages ({} dropped)",
                        c.messages, c.dropped_messages
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        )
    });
    Ok(())
}
