//! `lidarnav run`: the onboard process. Start-up checks, the clock-synchronisation window,
//! then the pipeline; without an autopilot a survey (map, cloud and recording while a person
//! drives the rover). `--replay REC.mcap` runs the same pipeline on a recording, which is how
//! a live run's map and cloud are reproduced offline.
mod drive;
mod pipeline;
mod views;

use crate::ui::Ctx;
use anyhow::{bail, Context};
use lidarnav_autonomy::{
    AgentConfig, FollowerConfig, LoopPlannerConfig, MapConfig, MissionPolicy, SafetyConfig,
};
use lidarnav_autopilot::AutopilotConfig;
use lidarnav_core::{HostTime, Mounts, VehicleParams};
use lidarnav_filters::ChainConfig;
use lidarnav_georef::{BaseConfig, GeorefConfig, Settings};
use lidarnav_live::config::{
    GcsSection, LidarSection, LiveConfig, RecordSection, SerialSection, StartupSection,
};
use lidarnav_live::liveness::Monitor;
use lidarnav_live::{startup, udp, Inbox, OnError, Readers, Recorder, Sensor, Stream};
use lidarnav_record::{McapReader, RecordWriter};
use lidarnav_sync::SyncConfig;
use pipeline::Pipeline;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The rover configuration (configs/rover.toml; docs/rover-config.md).
    pub config: PathBuf,
    /// Not taken: with an `[autopilot]` the mission is the one a ground station uploaded to
    /// the autopilot (docs/autopilot.md); without one `run` is a survey.
    #[arg(long, hide = true)]
    pub mission: Option<PathBuf>,
    /// The directory this run writes (recording run.mcap, map.bt, cloud.las, summary.json);
    /// default: `[record] dir`/run-<UTC time>.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Stop after this many seconds of survey (after start-up).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Run the pipeline on a recording instead of the sensors (no start-up check, no new
    /// recording): a live run's own run.mcap gives the same map.bt and cloud.las.
    #[arg(long, value_name = "REC.mcap", conflicts_with_all = ["mission", "gcs", "foxglove"])]
    pub replay: Option<PathBuf>,
    #[command(flatten)]
    pub gcs: crate::gcs::GcsServeArgs,
    #[command(flatten)]
    pub foxglove: crate::foxglove::FoxgloveArgs,
    /// With an autopilot: end once the mission is done and the rover holds.
    #[arg(long)]
    pub until_done: bool,
}

/// `[agent]`: what the onboard loop needs beyond the other sections.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentSection {
    /// Map update cadence, VLP-16 data packets (10 ≈ an eighth of a revolution at 10 Hz).
    pub update_every_packets: usize,
    /// The mapped and planned area in the output frame, m: south-west corner …
    pub area_min_m: [f64; 2],
    /// … and north-east corner.
    pub area_max_m: [f64; 2],
    /// RTK extrapolation of the loop, ms (see `georef.max_rtk_extrapolation_ms`; the file
    /// outputs of `lidarnav cloud` keep `[georef]`'s value).
    pub rtk_extrapolation_ms: f64,
    /// The loop's filter chain (the `[filters]` table's format); default: 0.5–30 m crop,
    /// 10 cm voxels, outliers k = 10 / 1 σ, the local ground model.
    pub filters: Option<ChainConfig>,
}

impl Default for AgentSection {
    fn default() -> Self {
        AgentSection {
            update_every_packets: 10,
            area_min_m: [-50.0, -50.0],
            area_max_m: [50.0, 50.0],
            rtk_extrapolation_ms: 200.0,
            filters: None,
        }
    }
}

/// The whole rover file as `run` reads it. Unknown sections and keys are errors.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunFile {
    pub mounts: Mounts,
    pub vehicle: VehicleParams,
    pub base: BaseConfig,
    pub sync: SyncConfig,
    pub georef: GeorefConfig,
    /// `lidarnav filter`'s chain (not the loop's: see `[agent] filters`).
    pub filters: Option<toml::Table>,
    pub map: MapConfig,
    pub planner: LoopPlannerConfig,
    pub safety: SafetyConfig,
    pub follower: FollowerConfig,
    /// `[mission]`: what to do with a waypoint that cannot be reached (docs/rover-config.md).
    pub mission: MissionPolicy,
    pub agent: AgentSection,
    pub lidar: Option<LidarSection>,
    pub imu: Option<SerialSection>,
    pub rtk: Option<SerialSection>,
    /// `[autopilot]`: lidarnav_autopilot::AutopilotConfig (docs/rover-config.md).
    pub autopilot: Option<AutopilotConfig>,
    pub gcs: Option<GcsSection>,
    pub startup: StartupSection,
    pub record: RecordSection,
}

impl RunFile {
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the rover configuration {}", path.display()))?;
        let f: RunFile = toml::from_str(&text)
            .with_context(|| format!("parsing the rover configuration {}", path.display()))?;
        f.settings()
            .validate()
            .with_context(|| format!("checking the rover configuration {}", path.display()))?;
        f.live()
            .validate()
            .with_context(|| format!("checking the rover configuration {}", path.display()))?;
        if let Some(a) = &f.autopilot {
            a.validate()
                .with_context(|| format!("checking the rover configuration {}", path.display()))?;
        }
        f.mission
            .validate()
            .with_context(|| format!("checking the rover configuration {}", path.display()))?;
        let a = &f.agent;
        if a.update_every_packets == 0
            || !(a.area_min_m[0] < a.area_max_m[0] && a.area_min_m[1] < a.area_max_m[1])
        {
            bail!(
                "checking the rover configuration {}: agent: update_every_packets must be ≥ 1 \
                 and area_min_m south-west of area_max_m",
                path.display()
            );
        }
        Ok(f)
    }

    pub fn settings(&self) -> Settings {
        Settings {
            mounts: self.mounts,
            base: self.base,
            sync: self.sync.clone(),
            georef: self.georef.clone(),
        }
    }

    pub fn live(&self) -> LiveConfig {
        LiveConfig {
            lidar: self.lidar.clone(),
            imu: self.imu.clone(),
            rtk: self.rtk.clone(),
            gcs: self.gcs.clone(),
            startup: self.startup.clone(),
            record: self.record.clone(),
        }
    }

    /// The agent's configuration for this rover (the map frame is the output frame of
    /// georeferencing: no offset).
    pub fn agent_config(&self) -> AgentConfig {
        let mut settings = self.settings();
        settings.georef.max_rtk_extrapolation_ms = self
            .agent
            .rtk_extrapolation_ms
            .min(settings.georef.max_rtk_gap_ms);
        let a = &self.agent;
        AgentConfig {
            settings,
            vehicle: self.vehicle,
            map: self.map,
            filters: a.filters.clone().unwrap_or_else(loop_filters),
            follower: self.follower,
            planner: self.planner,
            safety: self.safety,
            mission: self.mission,
            update_every_packets: a.update_every_packets,
            area: lidarnav_planning::Bounds {
                xmin: a.area_min_m[0],
                xmax: a.area_max_m[0],
                ymin: a.area_min_m[1],
                ymax: a.area_max_m[1],
            },
            frame_offset: [0.0; 3],
        }
    }
}

/// The loop's filter chain (the same settings as the experiments' loop).
fn loop_filters() -> ChainConfig {
    let mut c = ChainConfig::default();
    if let Some(crop) = c.crop.as_mut() {
        crop.min_range = 0.5;
        crop.max_range = 30.0;
    }
    c.voxel = Some(lidarnav_filters::VoxelParams::cubic(0.1));
    c.outliers = Some(lidarnav_filters::SorParams::new(10, 1.0));
    c
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    // a second signal ends the process at once
    if STOP.swap(true, Ordering::SeqCst) {
        // SAFETY: _exit is async-signal-safe
        unsafe { libc::_exit(130) };
    }
}

pub(crate) fn install_signals() {
    let h = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
    // SAFETY: the handler only touches an atomic (and calls _exit)
    unsafe {
        libc::signal(libc::SIGINT, h);
        libc::signal(libc::SIGTERM, h);
    }
}

pub(crate) fn stopping() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// `YYYYmmddTHHMMSSZ` of a Unix time.
fn utc_stamp(unix_s: i64) -> String {
    let days = unix_s.div_euclid(86_400);
    let secs = unix_s.rem_euclid(86_400);
    // civil from days (H. Hinnant)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z",
        secs / 3600,
        secs / 60 % 60,
        secs % 60
    )
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    let file = RunFile::load(&args.config)?;
    if let Some(d) = args.duration {
        anyhow::ensure!(d.is_finite() && d > 0.0, "--duration must be > 0 s");
    }
    let out = match &args.record {
        Some(d) => d.clone(),
        None => file.record.dir.join(format!(
            "run-{}",
            utc_stamp(HostTime::now().0 / 1_000_000_000)
        )),
    };
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    install_signals();
    if let Some(rec) = &args.replay {
        return replay(ctx, &file, rec, &out);
    }
    if let Some(m) = &args.mission {
        bail!(
            "--mission {}: the mission lives on the autopilot: upload it from the ground \
             station (MAVProxy `wp load`, QGroundControl) and lidarnav reads it back; without \
             an [autopilot] `run` is a survey",
            m.display()
        );
    }
    anyhow::ensure!(
        !args.until_done || file.autopilot.is_some(),
        "--until-done needs an [autopilot]: a survey has no mission"
    );
    let (gcs, fox) = live_view_args(&args, file.gcs.as_ref());
    let a = &file.agent;
    let area = [a.area_min_m, a.area_max_m];
    let views = views::Views::start(
        &gcs,
        &fox,
        area,
        file.map.resolution_m,
        file.autopilot.is_some(),
    )?;
    live(ctx, &file, &out, args.duration, views, args.until_done)
}

/// The live views' options: the command line's, else the `[gcs]` section's.
fn live_view_args(
    args: &Args,
    section: Option<&GcsSection>,
) -> (crate::gcs::GcsServeArgs, crate::foxglove::FoxgloveArgs) {
    let mut gcs = args.gcs.clone();
    let mut fox = args.foxglove.clone();
    if let Some(sec) = section {
        if gcs.gcs.is_none() {
            gcs.gcs = sec.address;
            gcs.gcs_allow_remote |= sec.allow_remote;
        }
        if fox.foxglove.is_none() {
            fox.foxglove = sec.foxglove;
            fox.foxglove_allow_remote |= sec.foxglove_allow_remote;
        }
    }
    (gcs, fox)
}

fn replay(ctx: &Ctx, file: &RunFile, rec: &Path, out: &Path) -> anyhow::Result<()> {
    let started = Instant::now();
    let mut p = Pipeline::new(file.agent_config(), out, None, file.record.cloud)?;
    let mut r = McapReader::open(rec).with_context(|| format!("opening {}", rec.display()))?;
    while let Some(m) = r.next_message() {
        let m = m.with_context(|| format!("reading {}", rec.display()))?;
        let raw = lidarnav_live::RawMessage {
            stream: m.stream(),
            log_time: m.log_time,
            data: m.data,
        };
        p.process(&raw)?;
        if stopping() {
            break;
        }
    }
    let loss = r.report().loss.clone();
    if let Some(l) = &loss {
        tracing::warn!(recording = %rec.display(), ?l, "the recording ends early; replayed its complete part");
    }
    let (points, leaves) = p.finish(out)?;
    let summary = serde_json::json!({
        "mode": "replay",
        "recording": rec,
        "output": out,
        "processed": p.counts,
        "cloud_points": points,
        "map_leaves": leaves,
        "recording_loss": loss.map(|l| format!("{l:?}")),
        "agent": agent_timing(&p),
        "cpu_s": super::experiment::cpu_time_s(),
        "peak_rss_mb": peak_rss_mb(),
        "wall_seconds": started.elapsed().as_secs_f64(),
    });
    write_summary(out, &summary)?;
    ctx.summary(&summary, || {
        format!(
            "replayed {}: {} LiDAR packets, {} IMU and {} RTK reads → {} cloud points, {} map \
             leaves\n  outputs in {}: map.bt, cloud.las, summary.json",
            rec.display(),
            p.counts.lidar_packets,
            p.counts.imu_reads,
            p.counts.gnss_reads,
            points,
            leaves,
            out.display()
        )
    });
    Ok(())
}

/// The agent's own timing of its map updates and revalidations.
fn agent_timing(p: &Pipeline) -> serde_json::Value {
    let m = p.agent.metrics();
    serde_json::json!({
        "map_updates": m.map_updates,
        "map_update_ms": m.map_update.summary(),
        "revalidation_ms": m.revalidation.summary(),
        "points_in": m.points_in,
    })
}

/// Peak resident memory of this process (VmHWM), MB; Linux only.
fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn write_summary(out: &Path, v: &serde_json::Value) -> anyhow::Result<()> {
    let p = out.join("summary.json");
    std::fs::write(&p, serde_json::to_string_pretty(v)?)
        .with_context(|| format!("writing {}", p.display()))
}

/// Prints a line on the console (standard error) unless quiet or JSON.
fn say(ctx: &Ctx, s: impl AsRef<str>) {
    if !ctx.quiet && !ctx.json {
        eprintln!("{}", s.as_ref());
    }
}

fn live(
    ctx: &Ctx,
    file: &RunFile,
    out: &Path,
    duration: Option<f64>,
    mut views: views::Views,
    until_done: bool,
) -> anyhow::Result<()> {
    let (Some(lidar), Some(imu), Some(rtk)) = (&file.lidar, &file.imu, &file.rtk) else {
        let missing: Vec<&str> = [
            ("[lidar]", file.lidar.is_none()),
            ("[imu]", file.imu.is_none()),
            ("[rtk]", file.rtk.is_none()),
        ]
        .into_iter()
        .filter(|(_, m)| *m)
        .map(|(s, _)| s)
        .collect();
        bail!(
            "a survey needs the LiDAR, the IMU and the RTK receiver: the configuration has no {}",
            missing.join(", ")
        );
    };
    // the sources
    let mut inbox = Inbox::new(8192);
    let mut readers = Readers::new();
    let data = udp::spawn_udp(
        &mut readers,
        &mut inbox,
        lidar.bind,
        lidar.data_port,
        Stream::VlpData,
    )?;
    let mut lidar_port = format!("udp {data}");
    if lidar.position_port != 0 {
        let pos = udp::spawn_udp(
            &mut readers,
            &mut inbox,
            lidar.bind,
            lidar.position_port,
            Stream::VlpPosition,
        )?;
        lidar_port.push_str(&format!(" (position {})", pos.port()));
    }
    lidarnav_live::serial::spawn_serial(
        &mut readers,
        &mut inbox,
        &imu.device,
        imu.baud,
        Stream::Mip,
    )?;
    lidarnav_live::serial::spawn_serial(
        &mut readers,
        &mut inbox,
        &rtk.device,
        rtk.baud,
        Stream::Sbp,
    )?;
    // the recording
    let rec_path = out.join("run.mcap");
    let writer = RecordWriter::create(&rec_path)
        .with_context(|| format!("creating {}", rec_path.display()))?;
    let recorder = Recorder::start(writer, file.record.queue);
    let mut p = Pipeline::new(file.agent_config(), out, Some(recorder), file.record.cloud)?;
    // the autopilot: its link thread starts now, so its heartbeat arrives while the sensors
    // are checked; its bytes are recorded with the sensors'
    let ap = match &file.autopilot {
        Some(cfg) => {
            let ap = lidarnav_autopilot::Autopilot::open(cfg.clone())
                .context("opening the autopilot link ([autopilot] link)")?;
            let feed = inbox.feed(Stream::Mavlink, ap.link_name());
            ap.set_tap(Box::new(move |b| {
                feed.push(HostTime::now(), b.to_vec());
            }));
            say(
                ctx,
                format!("autopilot: waiting for the heartbeat on {}", ap.link_name()),
            );
            Some(ap)
        }
        None => None,
    };
    say(
        ctx,
        format!(
            "lidarnav run: recording to {}; waiting up to {:.0} s for the sensors (LiDAR {}, IMU {}, RTK {})",
            rec_path.display(),
            file.startup.timeout_s,
            lidar_port,
            imu.port(),
            rtk.port()
        ),
    );
    let started = Instant::now();
    let mut monitor = Monitor::new(
        Some(lidar.expect()),
        true,
        true,
        file.startup.silence_ms / 1000.0,
    );
    let ports = vec![
        (Sensor::Lidar, lidar_port.clone()),
        (Sensor::Imu, imu.port()),
        (Sensor::Rtk, rtk.port()),
    ];
    let mut err = None;
    let st = startup::wait_for_sensors(
        &mut inbox,
        &mut monitor,
        &ports,
        Duration::from_secs_f64(file.startup.timeout_s),
        stopping,
        |m| {
            if err.is_none() {
                err = p.process(m).err();
                views.step(&p, m, None);
            }
        },
    );
    if let Some(e) = err {
        return Err(e);
    }
    let st = match st {
        Ok(s) => s,
        Err(e) => {
            readers.stop();
            let rep = p.take_recorder().map(Recorder::finish);
            tracing::info!(?rep, "start-up recording closed");
            return Err(e).context(format!(
                "the sensors' bytes of the failed start-up are in {}",
                rec_path.display()
            ));
        }
    };
    say(
        ctx,
        format!(
            "start-up: every sensor sends valid data after {:.1} s (RTK fix: {})",
            st.waited_s,
            st.fix.map_or("none".into(), |f| format!("{f:?}"))
        ),
    );
    let mut drive = match ap {
        Some(ap) => {
            let timeout = Duration::from_secs_f64(file.startup.timeout_s);
            let hb = match ap.wait_heartbeat(timeout) {
                Ok(hb) => hb,
                Err(e) => {
                    readers.stop();
                    let rep = p.take_recorder().map(Recorder::finish);
                    tracing::info!(?rep, "start-up recording closed");
                    return Err(e).context("start-up: the autopilot");
                }
            };
            let fw = ap
                .wait_firmware(Duration::from_secs(2))
                .map_or("firmware version not reported".to_string(), |v| {
                    format!("firmware {v}")
                });
            say(
                ctx,
                format!(
                    "start-up: ArduPilot rover on {} ({fw}), mode {}, {}",
                    ap.link_name(),
                    hb.mode,
                    if hb.armed { "armed" } else { "disarmed" }
                ),
            );
            Some(drive::Drive::new(ap, file.base.llh))
        }
        None => None,
    };
    let window = if file.startup.sync_window_s > 0.0 {
        file.startup.sync_window_s
    } else {
        file.sync.window_s
    };
    say(
        ctx,
        format!("synchronising the sensor clocks ({window:.0} s window); mapping meanwhile"),
    );
    let survey_start = Instant::now();
    let mut synced = false;
    let mut events = Vec::new();
    let mut last_progress = Instant::now();
    let mut last_counts = p.counts.clone();
    let mut held = None;
    loop {
        if stopping() {
            say(ctx, "stopping (signal): writing the outputs");
            break;
        }
        if duration.is_some_and(|d| survey_start.elapsed().as_secs_f64() >= d) {
            break;
        }
        // silence is judged on the receive timeline: while messages are queued, "now" is the
        // receive time of the one just processed (a pipeline that lags behind its queue does
        // not make the sensors look silent); when the queue is empty, the clock
        let now = match inbox.recv_timeout(Duration::from_millis(5)) {
            Some(m) => {
                let health = monitor.push(&m);
                for e in &health {
                    tracing::warn!("{e}");
                    if let Some(d) = drive.as_mut() {
                        d.on_health(e);
                    }
                }
                views.health(&health);
                events.extend(health);
                p.process(&m)?;
                views.step(&p, &m, drive.as_ref().map(drive::Drive::page));
                m.log_time
            }
            None => HostTime::now(),
        };
        let health = monitor.liveness.check(now);
        for e in &health {
            tracing::warn!("{e}");
        }
        views.health(&health);
        events.extend(health);
        if !synced && survey_start.elapsed().as_secs_f64() >= window {
            synced = true;
            say(
                ctx,
                if drive.is_some() {
                    "clocks synchronised: the rover may move (GUIDED from the ground station)"
                } else {
                    "clocks synchronised: the rover may move (survey: drive it by hand)"
                },
            );
        }
        for c in views.commands() {
            match drive.as_mut() {
                Some(d) => d.apply(&p, &c, &|s| say(ctx, s)),
                None => {
                    tracing::warn!("ground station order {c:?} ignored: a survey drives nothing")
                }
            }
        }
        if let Some(d) = drive.as_mut() {
            if d.due() {
                let failed = held.is_some() && file.record.on_error == OnError::Hold;
                d.tick(&mut p, &monitor, now, synced, failed, &|s| say(ctx, s));
            }
            if until_done && d.finished() {
                say(ctx, "mission done, the rover holds: writing the outputs");
                break;
            }
        }
        if let Some(r) = p.recorder() {
            let h = r.health();
            if h.failed && held.is_none() {
                held = h.last_error.clone();
                say(
                    ctx,
                    format!(
                        "recording failed: {}; {}",
                        h.last_error.as_deref().unwrap_or("?"),
                        match file.record.on_error {
                            OnError::Continue => "going on without it",
                            OnError::Hold if drive.is_some() => "holding the rover",
                            OnError::Hold => "holding: the survey ends",
                        }
                    ),
                );
                if file.record.on_error == OnError::Hold && drive.is_none() {
                    break;
                }
            }
        }
        if last_progress.elapsed() >= Duration::from_secs(1) {
            let dt = last_progress.elapsed().as_secs_f64();
            last_progress = Instant::now();
            let c = &p.counts;
            let drops: u64 = inbox.sources().iter().map(|s| s.dropped_messages).sum();
            let rec = p.recorder().map(Recorder::health).unwrap_or_default();
            say(
                ctx,
                format!(
                    "{:6.1} s  LiDAR {:4.0} pkt/s  IMU {:4.0} reads/s  RTK {:3.0} reads/s  fix {}  \
                     points {}  map {} leaves  drops {} (recording {})",
                    survey_start.elapsed().as_secs_f64(),
                    (c.lidar_packets - last_counts.lidar_packets) as f64 / dt,
                    (c.imu_reads - last_counts.imu_reads) as f64 / dt,
                    (c.gnss_reads - last_counts.gnss_reads) as f64 / dt,
                    monitor
                        .liveness
                        .rtk()
                        .1
                        .map_or("none".into(), |f| format!("{f:?}")),
                    c.cloud_points,
                    p.agent.tree().num_leaf_nodes(),
                    drops,
                    rec.dropped + rec.lost
                ),
            );
            last_counts = c.clone();
        }
    }
    if let Some(d) = drive.as_mut() {
        d.end();
    }
    // stop reading; what was read is processed and recorded
    readers.stop();
    while let Some(m) = inbox.recv_timeout(Duration::from_millis(1)) {
        monitor.push(&m);
        p.process(&m)?;
    }
    let rec = p.take_recorder().map(Recorder::finish).unwrap_or_default();
    let (points, leaves) = p.finish(out)?;
    let (raised, max_raise_ns) = inbox.raised();
    let autopilot = drive.as_ref().map(drive::Drive::summary);
    let summary = serde_json::json!({
        "mode": if drive.is_some() { "drive" } else { "survey" },
        "autopilot": autopilot,
        "agent_state": p.agent.state(),
        "waypoints_reached": p.agent.metrics().waypoints_reached,
        "output": out,
        "startup": st,
        "survey_seconds": survey_start.elapsed().as_secs_f64(),
        "wall_seconds": started.elapsed().as_secs_f64(),
        "processed": p.counts,
        "cloud_points": points,
        "map_leaves": leaves,
        "sources": inbox.sources(),
        "receive_times_raised": { "messages": raised, "max_ns": max_raise_ns },
        "recording": rec,
        "liveness": monitor.liveness.counts(),
        "rtk_degradations": monitor.liveness.rtk().0,
        "health_events": events,
        "georef": p.agent.georef().summary(),
        "agent": agent_timing(&p),
        "live_views": views.summary(),
        "cpu_s": super::experiment::cpu_time_s(),
        "peak_rss_mb": peak_rss_mb(),
    });
    write_summary(out, &summary)?;
    let drops: u64 = inbox.sources().iter().map(|s| s.dropped_messages).sum();
    ctx.summary(&summary, || {
        format!(
            "survey: {:.1} s, {} LiDAR packets, {} IMU and {} RTK reads ({} dropped by the \
             queue), {} health events\n  recording {}: {} messages written, {} dropped, {} lost{}\n  \
             {} cloud points, {} map leaves; outputs in {}: run.mcap, map.bt, cloud.las, summary.json",
            survey_start.elapsed().as_secs_f64(),
            p.counts.lidar_packets,
            p.counts.imu_reads,
            p.counts.gnss_reads,
            drops,
            events.len(),
            rec_path.display(),
            rec.written,
            rec.dropped,
            rec.lost,
            rec.last_error
                .as_ref()
                .map_or(String::new(), |e| format!(" (error: {e})")),
            points,
            leaves,
            out.display()
        )
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamps() {
        assert_eq!(utc_stamp(0), "19700101T000000Z");
        assert_eq!(utc_stamp(1_781_517_600), "20260615T100000Z");
        assert_eq!(utc_stamp(951_782_400), "20000229T000000Z");
    }

    #[test]
    fn the_reference_rover_file_parses_and_builds_an_agent() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/rover.toml");
        let f = RunFile::load(&p).unwrap();
        assert!(f.lidar.is_some() && f.imu.is_some() && f.rtk.is_some());
        let cfg = f.agent_config();
        assert_eq!(cfg.settings.georef.max_rtk_extrapolation_ms, 200.0);
        lidarnav_autonomy::Agent::new(
            cfg,
            lidarnav_autonomy::Mission::new(vec![[1.0, 1.0]], 0.3).unwrap(),
        )
        .unwrap();
    }

    #[test]
    fn unknown_keys_in_live_sections_are_errors() {
        let dir = std::env::temp_dir().join(format!("lidarnav-runcfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (text, needle) in [
            ("[lidar]\nport = 2368\n", "port"),
            ("[record]\non_error = \"retry\"\n", "retry"),
            ("[startup]\ntimeout_s = -1\n", "startup.timeout_s"),
            // the one [autopilot] parser: lidarnav-autopilot's AutopilotConfig
            ("[autopilot]\naddress = \"udp:1.2.3.4:5\"\n", "address"),
            ("[autopilot]\nlink = \"serial:/dev/x\"\n", "autopilot.link"),
            (
                "[autopilot]\nlink = \"udpin:127.0.0.1:14550\"\nlink_silence_s = 0.05\n",
                "autopilot.link_silence_s",
            ),
            (
                "[autopilot]\nlink = \"tcp:127.0.0.1:5762\"\nheartbeat_timeout_s = -1\n",
                "autopilot.heartbeat_timeout_s",
            ),
            ("[mission]\npatience = 3\n", "patience"),
            ("[mission]\non_unreachable = \"wait\"\n", "wait"),
            ("[mission]\npatience_s = -1\n", "mission.patience_s"),
        ] {
            let p = dir.join("r.toml");
            std::fs::write(&p, text).unwrap();
            let e = format!("{:#}", RunFile::load(&p).unwrap_err());
            assert!(e.contains(needle), "{text}: {e}");
        }
        let p = dir.join("ok.toml");
        std::fs::write(
            &p,
            "[autopilot]\nlink = \"serial:/dev/ttyAMA0:921600\"\nwheelbase_m = 0.32\nresume = false\n",
        )
        .unwrap();
        let f = RunFile::load(&p).unwrap();
        // a rover holds for its operator unless told otherwise
        assert_eq!(
            f.agent_config().mission.on_unreachable,
            lidarnav_autonomy::OnUnreachable::Hold
        );
        let a = f.autopilot.unwrap();
        assert_eq!(a.link, "serial:/dev/ttyAMA0:921600");
        assert!(!a.resume);
        assert_eq!(a.link_silence_s, 0.4);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
