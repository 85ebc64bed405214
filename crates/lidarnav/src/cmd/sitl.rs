//! `lidarnav experiment sitl SCENARIO [--ardupilot PATH] [--gcs udp:HOST:PORT]
//! [--mission-from-gcs] -o DIR`: the whole rover on loopback, in separate processes, as on the
//! rover — the simulator as the autopilot's physics (`simulate --live --physics`: SITL JSON on
//! UDP, VLP-16 on UDP, MIP and SBP on pseudo-terminals), the autopilot (the test autopilot, or
//! the user's own `ardurover` SITL build with `--model JSON`), and `lidarnav run` driving it
//! over MAVLink. The operator's part (upload the mission, arm, GUIDED) is done here as a
//! ground station, or by the user's own ground station with `--mission-from-gcs`.
//!
//! Outputs in DIR: metrics.json (success, ground-truth collisions, waypoints, the autopilot's
//! modes, each hold with its measured latency), run.mcap (lidarnav's raw recording of every
//! sensor and autopilot byte), map.bt, cloud.las, figure.png, truth.json, the processes' logs
//! and the generated rover.toml.
use crate::ui::Ctx;
use anyhow::{bail, Context};
use lidarnav_autopilot::{
    Autopilot, AutopilotConfig, Mission as ApMission, Role, RoverMode, Severity,
};
use lidarnav_core::EnuFrame;
use lidarnav_sim::Scenario;
use serde::Serialize;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug, Clone)]
pub struct SitlArgs {
    /// A built-in scenario (`crossing`, `square`, …) or a scenario TOML file.
    pub scenario: String,
    /// Output folder (created).
    #[arg(short, long, default_value = "out/sitl")]
    pub out: PathBuf,
    /// An ArduPilot Rover SITL binary (`ardurover`, your own build) instead of the test
    /// autopilot: started with `--model JSON:127.0.0.1`, the scenario's home and
    /// `--defaults` from --ardupilot-defaults; its physics port is then 9002 (instance 0).
    #[arg(long, value_name = "PATH")]
    pub ardupilot: Option<PathBuf>,
    /// Parameter files for --ardupilot (comma-separated, as `--defaults` takes them; e.g.
    /// ArduPilot's own rover defaults plus docs/autopilot.md's parameters).
    #[arg(long, value_name = "FILES", requires = "ardupilot")]
    pub ardupilot_defaults: Option<String>,
    /// A ground station (repeatable). `udp:HOST:PORT`: send the autopilot's MAVLink to a
    /// MAVLink ground station listening there (MAVProxy `--master udpin:HOST:PORT`,
    /// QGroundControl's 14550) and take its replies. A bare `HOST:PORT` (e.g.
    /// 127.0.0.1:8080): lidarnav's own ground station (live page, JSON API) served by the
    /// onboard `lidarnav run`; its URL with the token is printed.
    #[arg(long, value_name = "udp:HOST:PORT | HOST:PORT")]
    pub gcs: Vec<String>,
    /// Allow lidarnav's ground station (a bare --gcs HOST:PORT) on an address other than
    /// loopback (the token is then all that guards it).
    #[arg(long)]
    pub gcs_allow_remote: bool,
    /// lidarnav's ground-station token (16–128 of A–Z a–z 0–9 - _); generated if not given.
    #[arg(long, value_name = "TOKEN", env = "LIDARNAV_GCS_TOKEN")]
    pub gcs_token: Option<String>,
    #[command(flatten)]
    pub foxglove: crate::foxglove::FoxgloveArgs,
    /// Wait for the MAVLink ground station (--gcs udp:…) to upload the mission, arm and
    /// switch to GUIDED, instead of doing it here.
    #[arg(long)]
    pub mission_from_gcs: bool,
    /// Seed of the simulation (noise) and of the planner.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Give up after this many wall-clock seconds (the run is real time).
    #[arg(long, default_value_t = 240.0)]
    pub max_time: f64,
    /// Seconds of clock settling after start-up before the rover may move.
    #[arg(long, default_value_t = 4.0)]
    pub sync_window: f64,
}

/// One mode change the autopilot reported (host clock).
#[derive(Clone, Debug, Serialize)]
pub struct ModeChange {
    pub t: f64,
    pub mode: String,
    pub armed: bool,
}

/// A hold of lidarnav's with the autopilot's side of it.
#[derive(Clone, Debug, Serialize)]
pub struct HoldCheck {
    pub kind: String,
    pub reason: String,
    /// Host time the fault began and lidarnav sent the hold, s.
    pub fault_s: f64,
    pub hold_sent_s: f64,
    /// When the autopilot was in HOLD after it (its own report), s; `None`: it was not in
    /// GUIDED (lidarnav did not have the rover) or did not switch.
    pub autopilot_hold_s: Option<f64>,
    /// `autopilot_hold_s − fault_s`.
    pub latency_s: Option<f64>,
    /// The mode when the hold was sent.
    pub mode: String,
}

/// metrics.json of `experiment sitl`.
#[derive(Clone, Debug, Serialize)]
pub struct SitlMetrics {
    pub scenario: String,
    pub seed: u64,
    pub autopilot: String,
    pub success: bool,
    pub waypoints_total: usize,
    pub waypoints_reached: usize,
    /// Contacts of the true vehicle box with the true objects (the simulator's geometry).
    pub collisions: usize,
    pub contacts: Vec<super::physics::Contact>,
    pub min_clearance_m: f64,
    pub path_length_m: f64,
    /// Distance of the true final pose from the last waypoint, m.
    pub final_distance_m: f64,
    pub final_state: serde_json::Value,
    /// The autopilot's mode at the end.
    pub final_mode: Option<String>,
    pub modes: Vec<ModeChange>,
    /// Seconds the true rover moved (> 0.05 m/s) while the autopilot was not in GUIDED, not
    /// counting the first second after each exit from GUIDED (braking).
    pub moved_outside_guided_s: f64,
    /// Moving targets the autopilot got outside GUIDED (it ignores them) and the latest of
    /// them after an exit from GUIDED, s.
    pub ignored_targets: usize,
    pub ignored_after_exit_max_s: Option<f64>,
    pub holds: Vec<HoldCheck>,
    pub resumes: u64,
    pub mission_time_s: f64,
    pub wall_time_s: f64,
}

/// A child process that is asked to stop (SIGINT) and then killed when dropped.
struct Proc {
    name: &'static str,
    child: Child,
}

impl Proc {
    fn interrupt(&mut self) {
        // SAFETY: kill(2) on our own child's pid
        unsafe { libc::kill(self.child.id() as i32, libc::SIGINT) };
    }

    /// SIGINT, then up to `wait` for it to end, then SIGKILL.
    fn stop(&mut self, wait: Duration) -> Option<std::process::ExitStatus> {
        if let Ok(Some(s)) = self.child.try_wait() {
            return Some(s);
        }
        self.interrupt();
        let t0 = Instant::now();
        while t0.elapsed() < wait {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        tracing::warn!(process = self.name, "did not end after SIGINT; killing it");
        let _ = self.child.kill();
        self.child.wait().ok()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn free_udp_port() -> anyhow::Result<u16> {
    Ok(std::net::UdpSocket::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

fn log_file(dir: &Path, name: &str) -> anyhow::Result<std::fs::File> {
    let p = dir.join(name);
    std::fs::File::create(&p).with_context(|| format!("creating {}", p.display()))
}

/// The rover file `lidarnav run` gets: the scenario's rover, the wire's ports and lines, the
/// autopilot link; the map frame is ENU at the scenario's base station.
fn rover_toml(
    sc: &Scenario,
    dir: &Path,
    ports: (u16, u16),
    autopilot_link: &str,
    sync_window: f64,
) -> anyhow::Result<String> {
    let frame = EnuFrame::new(sc.origin);
    let base = frame.to_llh(sc.base_station_enu);
    let b = sc.base_station_enu;
    let mut t = toml::Table::new();
    t.insert("mounts".into(), toml::Value::try_from(sc.rover.mounts)?);
    t.insert("vehicle".into(), toml::Value::try_from(sc.rover.vehicle)?);
    let mut text = toml::to_string(&t)?;
    text.push_str(&format!(
        "\n[base]\norigin = \"base\"\n[base.llh]\nlat_deg = {}\nlon_deg = {}\nheight_m = {}\n\
         [georef.misalignment]\nheading_deg = {}\n\
         [follower]\ncruise_speed_mps = {}\n\
         [lidar]\nbind = \"127.0.0.1\"\ndata_port = {}\nposition_port = {}\n\
         [imu]\ndevice = \"{}\"\nbaud = {}\n\
         [rtk]\ndevice = \"{}\"\nbaud = {}\n\
         [startup]\ntimeout_s = 30.0\nsync_window_s = {sync_window}\n\
         [agent]\narea_min_m = [{}, {}]\narea_max_m = [{}, {}]\n\
         [autopilot]\nlink = \"{autopilot_link}\"\nwheelbase_m = {}\n",
        base.lat_deg,
        base.lon_deg,
        base.height_m,
        sc.sensors.imu_heading_misalignment_deg,
        sc.mission.speed_mps,
        ports.0,
        ports.1,
        dir.join("imu").display(),
        sc.transport.imu_baud,
        dir.join("rtk").display(),
        sc.transport.rtk_baud,
        sc.area.min[0] - b[0] - 1.0,
        sc.area.min[1] - b[1] - 1.0,
        sc.area.max[0] - b[0] + 1.0,
        sc.area.max[1] - b[1] + 1.0,
        sc.rover.vehicle.wheelbase_m,
    ));
    Ok(text)
}

/// Reads a child's standard output into a log file and a shared list of lines.
fn tee(child: &mut Child, file: std::fs::File) -> Arc<Mutex<Vec<String>>> {
    let lines = Arc::new(Mutex::new(Vec::new()));
    if let Some(out) = child.stdout.take() {
        let l = lines.clone();
        std::thread::spawn(move || {
            let mut f = file;
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                let _ = writeln!(f, "{line}");
                l.lock().unwrap_or_else(|e| e.into_inner()).push(line);
            }
        });
    }
    lines
}

fn wait_until(what: &str, timeout: Duration, mut ok: impl FnMut() -> bool) -> anyhow::Result<()> {
    let t0 = Instant::now();
    while !ok() {
        if t0.elapsed() > timeout {
            bail!("{what}: not within {:.0} s", timeout.as_secs_f64());
        }
        if super::run::stopping() {
            bail!("{what}: interrupted");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

pub fn run(ctx: &Ctx, a: &SitlArgs) -> anyhow::Result<SitlMetrics> {
    let started = Instant::now();
    let sc = lidarnav_sim::load_scenario(&a.scenario, a.seed)
        .with_context(|| format!("loading scenario {}", a.scenario))?;
    anyhow::ensure!(
        a.max_time.is_finite() && a.max_time > 10.0,
        "--max-time must be more than 10 s"
    );
    let mut gcs_addr = None;
    let mut web_gcs = None;
    for g in &a.gcs {
        match g.strip_prefix("udp:") {
            Some(rest) => {
                anyhow::ensure!(
                    gcs_addr.is_none(),
                    "--gcs {g}: one MAVLink ground station (udp:HOST:PORT) at most"
                );
                let addr: std::net::SocketAddr = rest.parse().with_context(|| {
                    format!("--gcs {g}: {rest} is not HOST:PORT (numeric host)")
                })?;
                gcs_addr = Some(addr);
            }
            None => {
                let addr: std::net::SocketAddr = g.parse().with_context(|| {
                    format!(
                        "--gcs {g}: expected udp:HOST:PORT (a MAVLink ground station) or \
                         HOST:PORT (lidarnav's own, e.g. 127.0.0.1:8080)"
                    )
                })?;
                anyhow::ensure!(
                    web_gcs.is_none(),
                    "--gcs {g}: one of lidarnav's own ground stations (HOST:PORT) at most"
                );
                web_gcs = Some(addr);
            }
        }
    }
    anyhow::ensure!(
        !a.mission_from_gcs || gcs_addr.is_some(),
        "--mission-from-gcs needs a MAVLink ground station: --gcs udp:HOST:PORT"
    );
    anyhow::ensure!(
        !a.gcs_allow_remote || web_gcs.is_some(),
        "--gcs-allow-remote needs lidarnav's own ground station: --gcs HOST:PORT"
    );
    let web_token = web_gcs.map(|_| {
        a.gcs_token
            .clone()
            .unwrap_or_else(lidarnav_gcs::generate_token)
    });
    let fox_token = a.foxglove.foxglove.map(|_| {
        a.foxglove
            .foxglove_token
            .clone()
            .unwrap_or_else(lidarnav_gcs::generate_token)
    });
    let dir = &a.out;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for stale in ["imu", "rtk"] {
        let _ = std::fs::remove_file(dir.join(stale));
    }
    super::run::install_signals();
    let exe = std::env::current_exe().context("finding the lidarnav binary")?;
    let say = |s: &str| {
        if !ctx.quiet && !ctx.json {
            eprintln!("{s}");
        }
    };
    // the wire: physics, VLP-16 data and position, the autopilot's two links
    let physics_port = if a.ardupilot.is_some() {
        9002
    } else {
        free_udp_port()?
    };
    let (data, position) = (free_udp_port()?, free_udp_port()?);
    let frame = EnuFrame::new(sc.origin);
    let s = sc.mission.start;
    let home = frame.to_llh([s[0], s[1], 0.0]);
    // ArduPilot's heading: degrees clockwise from north; the scenario's yaw: from east, ccw
    let heading = (90.0 - s[2]).rem_euclid(360.0);
    let (lidarnav_link, operator_link, autopilot_kind) = if a.ardupilot.is_some() {
        // ArduPilot SITL: SERIAL0 on TCP 5760 (the ground station), SERIAL1 on 5762
        (
            "tcp:127.0.0.1:5762".to_string(),
            "tcp:127.0.0.1:5760".to_string(),
            "ardupilot",
        )
    } else {
        let (p1, p2) = (free_udp_port()?, free_udp_port()?);
        (
            format!("udpout:127.0.0.1:{p1}"),
            format!("udpout:127.0.0.1:{p2}"),
            "test",
        )
    };
    let cfg_text = rover_toml(&sc, dir, (data, position), &lidarnav_link, a.sync_window)?;
    let cfg_path = dir.join("rover.toml");
    std::fs::write(&cfg_path, &cfg_text)
        .with_context(|| format!("writing {}", cfg_path.display()))?;
    // the scenario's mission as a ground station loads it (MAVProxy `wp load`, QGroundControl)
    let waypoints: Vec<(f64, f64)> = sc
        .mission
        .waypoints
        .iter()
        .map(|w| {
            let l = frame.to_llh([w[0], w[1], 0.0]);
            (l.lat_deg, l.lon_deg)
        })
        .collect();
    let p = dir.join("mission.txt");
    std::fs::write(
        &p,
        qgc_wpl((home.lat_deg, home.lon_deg, home.height_m), &waypoints),
    )
    .with_context(|| format!("writing {}", p.display()))?;
    let scenario_arg = if Path::new(&a.scenario).is_file() {
        a.scenario.clone()
    } else {
        // the exact scenario (built-ins take the seed)
        let p = dir.join("scenario.toml");
        std::fs::write(&p, toml::to_string(&sc)?)
            .with_context(|| format!("writing {}", p.display()))?;
        p.display().to_string()
    };

    // 1. the simulator as the physics backend and the sensors on the wire
    let truth_path = dir.join("truth.json");
    let _ = std::fs::remove_file(&truth_path);
    let mut sim = Proc {
        name: "simulator",
        child: Command::new(&exe)
            .arg("simulate")
            .arg(&scenario_arg)
            .args(["--seed", &a.seed.to_string(), "--live", "--config"])
            .arg(&cfg_path)
            .arg("--imu-link")
            .arg(dir.join("imu"))
            .arg("--rtk-link")
            .arg(dir.join("rtk"))
            .args(["--physics", &format!("127.0.0.1:{physics_port}")])
            .arg("--truth")
            .arg(&truth_path)
            .args(["--max-duration", &format!("{}", a.max_time + 60.0)])
            .stdout(log_file(dir, "simulator.out")?)
            .stderr(log_file(dir, "simulator.log")?)
            .spawn()
            .context("starting the simulator")?,
    };
    wait_until(
        "the simulator's pseudo-terminals",
        Duration::from_secs(30),
        || dir.join("imu").exists() && dir.join("rtk").exists(),
    )?;
    say(&format!(
        "experiment sitl: simulator up (physics on udp 127.0.0.1:{physics_port}, VLP-16 on udp {data}/{position}, IMU and RTK on {}/imu, rtk)",
        dir.display()
    ));

    // 2. the autopilot
    let mut pilot = match &a.ardupilot {
        None => {
            let mut c = Command::new(&exe);
            c.arg("testpilot")
                .args(["--link", &lidarnav_link.replace("udpout:", "udpin:")])
                .args(["--link", &operator_link.replace("udpout:", "udpin:")]);
            if let Some(g) = gcs_addr {
                c.args(["--link", &format!("udpout:{g}")]);
            }
            c.args(["--physics", &format!("127.0.0.1:{physics_port}")])
                .args([
                    "--home",
                    &format!("{},{},{}", home.lat_deg, home.lon_deg, home.height_m),
                ])
                .args([
                    "--wp-speed",
                    &format!("{}", sc.mission.speed_mps.max(0.5) * 1.5),
                ]);
            Proc {
                name: "autopilot",
                child: c
                    .stdout(Stdio::piped())
                    .stderr(log_file(dir, "autopilot.err")?)
                    .spawn()
                    .context("starting the test autopilot")?,
            }
        }
        Some(path) => {
            let mut c = Command::new(path);
            c.current_dir(dir)
                .args(["--model", "JSON:127.0.0.1", "-I0", "--speedup", "1"])
                .args([
                    "--home",
                    &format!(
                        "{},{},{},{}",
                        home.lat_deg, home.lon_deg, home.height_m, heading
                    ),
                ]);
            if let Some(d) = &a.ardupilot_defaults {
                c.args(["--defaults", d]);
            }
            if let Some(g) = gcs_addr {
                c.args(["--serial2", &format!("udpclient:{g}")]);
            }
            Proc {
                name: "ardurover",
                child: c
                    .stdout(Stdio::piped())
                    .stderr(log_file(dir, "autopilot.err")?)
                    .spawn()
                    .with_context(|| format!("starting {}", path.display()))?,
            }
        }
    };
    let pilot_lines = tee(&mut pilot.child, log_file(dir, "autopilot.log")?);

    // 3. the operator's ground station (or, with --mission-from-gcs, a silent observer)
    let op_cfg = AutopilotConfig {
        link: operator_link.clone(),
        system_id: if a.mission_from_gcs { 1 } else { 255 },
        component_id: if a.mission_from_gcs { 195 } else { 190 },
        role: if a.mission_from_gcs {
            Role::Companion
        } else {
            Role::GroundStation
        },
        read_mission: false,
        ..AutopilotConfig::default()
    };
    let op = Autopilot::open(op_cfg).context("opening the operator's link to the autopilot")?;
    op.wait_heartbeat(Duration::from_secs(30))
        .context("the autopilot did not come up")?;

    // 4. lidarnav run
    let run_dir = dir.join("run");
    let mut run_cmd = Command::new(&exe);
    run_cmd
        .arg("run")
        .arg(&cfg_path)
        .arg("--record")
        .arg(&run_dir)
        .arg("--until-done")
        .stdout(log_file(dir, "run.out")?)
        .stderr(log_file(dir, "run.log")?);
    // the live views are the onboard process's, as on the rover; the tokens go through the
    // environment (not the command line, which other users of the machine can read)
    if let (Some(addr), Some(t)) = (web_gcs, &web_token) {
        run_cmd
            .arg("--gcs")
            .arg(addr.to_string())
            .env("LIDARNAV_GCS_TOKEN", t);
        if a.gcs_allow_remote {
            run_cmd.arg("--gcs-allow-remote");
        }
    }
    if let (Some(addr), Some(t)) = (a.foxglove.foxglove, &fox_token) {
        run_cmd
            .arg("--foxglove")
            .arg(addr.to_string())
            .env("LIDARNAV_FOXGLOVE_TOKEN", t);
        if a.foxglove.foxglove_allow_remote {
            run_cmd.arg("--foxglove-allow-remote");
        }
    }
    let mut run = Proc {
        name: "lidarnav run",
        child: run_cmd.spawn().context("starting lidarnav run")?,
    };
    // printed whatever the verbosity: the operator needs them to open the views
    if let (Some(addr), Some(t)) = (web_gcs, &web_token) {
        eprintln!("ground station: http://{addr}/?token={t}");
    }
    if let (Some(addr), Some(t)) = (a.foxglove.foxglove, &fox_token) {
        eprintln!("foxglove: ws://{addr}/?token={t}");
    }
    say(&format!(
        "experiment sitl: {} autopilot up; lidarnav run started (log {}/run.log)",
        autopilot_kind,
        dir.display()
    ));

    // 5. the operator's flow: upload, arm, GUIDED
    if a.mission_from_gcs {
        say(&format!(
            "experiment sitl: waiting for the ground station on {} to upload the mission, arm and switch to GUIDED",
            gcs_addr.map_or("?".into(), |g| format!("udp:{g}"))
        ));
    } else {
        wait_until(
            "lidarnav's heartbeat through the autopilot",
            Duration::from_secs(60),
            || op.companion_seen().is_some() || run.child.try_wait().ok().flatten().is_some(),
        )?;
        let mission = ApMission::from_waypoints((home.lat_deg, home.lon_deg), &waypoints);
        op.upload_mission(mission, Duration::from_secs(10))
            .context("uploading the mission")?;
        let t0 = Instant::now();
        loop {
            match op.arm(true, Duration::from_secs(2)) {
                Ok(()) => break,
                Err(e) if t0.elapsed() < Duration::from_secs(20) => {
                    tracing::info!(error = %e, "arming refused; again");
                    std::thread::sleep(Duration::from_millis(500));
                }
                Err(e) => return Err(e).context("arming the autopilot"),
            }
        }
        op.set_mode(RoverMode::Guided, Duration::from_secs(5))
            .context("switching to GUIDED")?;
        op.status_text(Severity::Info, "operator: mission uploaded, armed, GUIDED");
        say(&format!(
            "experiment sitl: mission of {} waypoints uploaded, armed, GUIDED",
            waypoints.len()
        ));
    }

    // 6. until lidarnav is done (it ends by itself once the mission is done and the rover
    // holds), or the time is up
    let deadline = started + Duration::from_secs_f64(a.max_time);
    let mut last_say = Instant::now();
    let run_status = loop {
        if let Ok(Some(s)) = run.child.try_wait() {
            break Some(s);
        }
        if Instant::now() > deadline || super::run::stopping() {
            say("experiment sitl: time is up; stopping lidarnav run");
            break run.stop(Duration::from_secs(20));
        }
        if last_say.elapsed() > Duration::from_secs(5) {
            last_say = Instant::now();
            let st = op.state();
            say(&format!(
                "  {:5.0} s  autopilot {} {}",
                started.elapsed().as_secs_f64(),
                st.mode().map_or("?".into(), |m| m.to_string()),
                if st.armed() { "armed" } else { "disarmed" }
            ));
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    // the autopilot's mode once lidarnav has ended (its last hold)
    std::thread::sleep(Duration::from_millis(1200));
    let final_mode = op.state().mode().map(|m| m.to_string());
    drop(op);
    let _ = pilot.stop(Duration::from_secs(5));
    let _ = sim.stop(Duration::from_secs(10));
    let lines = pilot_lines.lock().map(|l| l.clone()).unwrap_or_default();

    // 7. outputs
    let truth: serde_json::Value = read_json(&truth_path)?;
    let summary: serde_json::Value = read_json(&run_dir.join("summary.json"))
        .context("lidarnav run wrote no summary (see run.log)")?;
    if !run_status.is_some_and(|s| s.success()) {
        tracing::warn!(
            ?run_status,
            "lidarnav run did not end cleanly (see run.log)"
        );
    }
    for f in ["run.mcap", "map.bt", "cloud.las"] {
        let from = run_dir.join(f);
        if from.exists() {
            std::fs::rename(&from, dir.join(f))
                .with_context(|| format!("moving {} into {}", from.display(), dir.display()))?;
        }
    }
    let m = metrics(&sc, a, &truth, &summary, &lines, final_mode, started)?;
    let p = dir.join("metrics.json");
    std::fs::write(&p, serde_json::to_string_pretty(&m)?)
        .with_context(|| format!("writing {}", p.display()))?;
    let p = dir.join("figure.png");
    std::fs::write(&p, figure(&sc, &truth, &dir.join("map.bt"), &m)?)
        .with_context(|| format!("writing {}", p.display()))?;
    Ok(m)
}

/// A mission in the QGC WPL 110 text format (MAVProxy's `wp load`/`wp save`, QGroundControl's
/// plain waypoint files): item 0 home (absolute altitude), then NAV_WAYPOINTs (command 16) in
/// frame 3 (global, altitude relative to home).
pub fn qgc_wpl(home: (f64, f64, f64), waypoints: &[(f64, f64)]) -> String {
    let mut s = String::from("QGC WPL 110\n");
    s.push_str(&format!(
        "0\t1\t0\t16\t0\t0\t0\t0\t{:.8}\t{:.8}\t{:.3}\t1\n",
        home.0, home.1, home.2
    ));
    for (i, (lat, lon)) in waypoints.iter().enumerate() {
        s.push_str(&format!(
            "{}\t0\t3\t16\t0\t0\t0\t0\t{lat:.8}\t{lon:.8}\t0.000\t1\n",
            i + 1
        ));
    }
    s
}

fn read_json(p: &Path) -> anyhow::Result<serde_json::Value> {
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))
}

/// `mode MODE armed A at T` lines of the test autopilot.
fn mode_changes(lines: &[String]) -> (Vec<ModeChange>, Vec<f64>) {
    let mut modes = Vec::new();
    let mut ignored = Vec::new();
    for l in lines {
        let w: Vec<&str> = l.split_whitespace().collect();
        match w.as_slice() {
            ["mode", mode, "armed", a, "at", t] => {
                if let Ok(t) = t.parse::<f64>() {
                    modes.push(ModeChange {
                        t,
                        mode: (*mode).to_string(),
                        armed: *a == "1",
                    });
                }
            }
            ["ignored", "target", "at", t] => {
                if let Ok(t) = t.parse::<f64>() {
                    ignored.push(t);
                }
            }
            _ => {}
        }
    }
    (modes, ignored)
}

fn mode_at(modes: &[ModeChange], t: f64) -> Option<&ModeChange> {
    modes.iter().rev().find(|m| m.t <= t)
}

fn f64_of(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn metrics(
    sc: &Scenario,
    a: &SitlArgs,
    truth: &serde_json::Value,
    summary: &serde_json::Value,
    lines: &[String],
    final_mode: Option<String>,
    started: Instant,
) -> anyhow::Result<SitlMetrics> {
    let (modes, ignored) = mode_changes(lines);
    let start_unix = f64_of(&truth["start_unix_s"]);
    let traj: Vec<[f64; 4]> = serde_json::from_value(truth["trajectory"].clone())?;
    // the true rover moving while the autopilot was not in GUIDED (a second of braking after
    // each exit from GUIDED is allowed)
    let mut moved_outside = 0.0;
    let mut first_move = None;
    let mut last_move = None;
    for w in traj.windows(2) {
        let dt = w[1][0] - w[0][0];
        if dt <= 0.0 {
            continue;
        }
        let v = (w[1][1] - w[0][1]).hypot(w[1][2] - w[0][2]) / dt;
        if v < 0.05 {
            continue;
        }
        let t = start_unix + w[1][0];
        first_move.get_or_insert(w[1][0]);
        last_move = Some(w[1][0]);
        if !modes.is_empty() {
            let m = mode_at(&modes, t);
            let guided = m.is_some_and(|m| m.mode == "GUIDED");
            let braking = m.is_some_and(|m| t - m.t < 1.0)
                && modes
                    .iter()
                    .rev()
                    .find(|x| x.t < m.map_or(0.0, |m| m.t))
                    .is_some_and(|x| x.mode == "GUIDED");
            if !guided && !braking {
                moved_outside += dt;
            }
        }
    }
    // targets the autopilot ignored, after each exit from GUIDED
    let mut ignored_after: Option<f64> = None;
    for t in &ignored {
        if let Some(m) = mode_at(&modes, *t) {
            if m.mode != "GUIDED" {
                let d = t - m.t;
                ignored_after = Some(ignored_after.map_or(d, |x: f64| x.max(d)));
            }
        }
    }
    // each hold of lidarnav's against the autopilot's report
    let mut holds = Vec::new();
    if let Some(hs) = summary["autopilot"]["holds"].as_array() {
        for h in hs {
            let fault_s = f64_of(&h["fault_s"]);
            let sent = f64_of(&h["hold_s"]);
            let mode = h["mode"].as_str().unwrap_or("?").to_string();
            let ap_hold = if mode == "GUIDED" {
                modes
                    .iter()
                    .find(|m| m.t >= sent - 0.05 && m.mode == "HOLD")
                    .map(|m| m.t)
            } else {
                None
            };
            holds.push(HoldCheck {
                kind: h["kind"].as_str().unwrap_or("?").to_string(),
                reason: h["reason"].as_str().unwrap_or("?").to_string(),
                fault_s,
                hold_sent_s: sent,
                autopilot_hold_s: ap_hold,
                latency_s: ap_hold.map(|t| t - fault_s),
                mode,
            });
        }
    }
    // the mission driven last: the scenario's, or one the operator gave at lidarnav's
    // ground station (then its waypoints are the ones to reach); `run`'s map frame has the
    // base station at its origin
    let b = sc.base_station_enu;
    let driven: Vec<[f64; 2]> =
        serde_json::from_value::<Vec<[f64; 2]>>(summary["autopilot"]["mission"].clone())
            .unwrap_or_default()
            .into_iter()
            .map(|w| [w[0] + b[0], w[1] + b[1]])
            .collect();
    let same = driven.len() == sc.mission.waypoints.len()
        && driven
            .iter()
            .zip(&sc.mission.waypoints)
            .all(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]) < 0.05);
    let (total, reached, last) = if driven.is_empty() || same {
        (
            sc.mission.waypoints.len(),
            summary["waypoints_reached"].as_u64().unwrap_or(0) as usize,
            sc.mission.waypoints.last().copied().unwrap_or([0.0, 0.0]),
        )
    } else {
        (
            driven.len(),
            summary["autopilot"]["waypoints_reached"]
                .as_u64()
                .unwrap_or(0) as usize,
            driven.last().copied().unwrap_or([0.0, 0.0]),
        )
    };
    let collisions = truth["collisions"].as_u64().unwrap_or(0) as usize;
    let final_distance_m = traj
        .last()
        .map_or(f64::NAN, |p| (p[1] - last[0]).hypot(p[2] - last[1]));
    Ok(SitlMetrics {
        scenario: sc.name.clone(),
        seed: a.seed,
        autopilot: a
            .ardupilot
            .as_ref()
            .map_or("test autopilot (lidarnav testpilot)".into(), |p| {
                p.display().to_string()
            }),
        success: reached == total && collisions == 0,
        waypoints_total: total,
        waypoints_reached: reached,
        collisions,
        contacts: serde_json::from_value(truth["contacts"].clone()).unwrap_or_default(),
        min_clearance_m: f64_of(&truth["min_clearance_m"]),
        path_length_m: f64_of(&truth["path_length_m"]),
        final_distance_m,
        final_state: summary["agent_state"].clone(),
        final_mode,
        modes,
        moved_outside_guided_s: moved_outside,
        ignored_targets: ignored.len(),
        ignored_after_exit_max_s: ignored_after,
        holds,
        resumes: summary["autopilot"]["resumes"].as_u64().unwrap_or(0),
        mission_time_s: match (first_move, last_move) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        },
        wall_time_s: started.elapsed().as_secs_f64(),
    })
}

/// The top view: true objects, the map's occupied voxels, the true trajectory, waypoints.
fn figure(
    sc: &Scenario,
    truth: &serde_json::Value,
    map: &Path,
    m: &SitlMetrics,
) -> anyhow::Result<Vec<u8>> {
    use lidarnav_topview::{Canvas, Color};
    let ar = sc.area;
    let mut c = Canvas::new(
        [ar.min[0] - 1.0, ar.min[1] - 1.0],
        [ar.max[0] + 1.0, ar.max[1] + 1.0],
        40.0,
    )?;
    c.grid(2.0);
    // the map (ENU at the base station) in the scenario's frame
    let b = sc.base_station_enu;
    if let Ok(f) = std::fs::File::open(map) {
        if let Ok(tree) = lidarnav_octree::OcTree::read_bt(std::io::BufReader::new(f)) {
            let res = tree.resolution();
            for l in tree.leaves() {
                if !tree.is_occupied_log_odds(l.log_odds) {
                    continue;
                }
                let v = lidarnav_collision::octomap::voxel_index(l.min_key);
                let s = f64::from(l.span()) * res;
                // the vehicle's height band above the scenario's ground
                let z = f64::from(v[2]) * res + b[2];
                if !(0.05..1.2).contains(&z) {
                    continue;
                }
                let x = f64::from(v[0]) * res + b[0];
                let y = f64::from(v[1]) * res + b[1];
                c.rect([x, y], [x + s, y + s], Color::ramp(0.2).with_alpha(170));
            }
        }
    }
    let world = lidarnav_sim::World::new(sc);
    for id in 1..=world.object_count() as u16 {
        for p in world.object_prims(id) {
            match *p {
                lidarnav_sim::world::Prim::Box {
                    c: ctr,
                    half,
                    cos,
                    sin,
                } => c.oriented_box(
                    [ctr.x, ctr.y],
                    [2.0 * half.x, 2.0 * half.y],
                    sin.atan2(cos),
                    Color::BLACK.with_alpha(0),
                    Some(Color::BLACK),
                ),
                lidarnav_sim::world::Prim::Cylinder { x, y, r, .. } => {
                    c.ring([x, y], r, Color::BLACK, 1.5)
                }
                lidarnav_sim::world::Prim::Sphere { c: ctr, r } => {
                    c.ring([ctr.x, ctr.y], r, Color::BLACK, 1.5)
                }
            }
        }
    }
    let traj: Vec<[f64; 4]> =
        serde_json::from_value(truth["trajectory"].clone()).unwrap_or_default();
    let pts: Vec<[f64; 2]> = traj.iter().map(|p| [p[1], p[2]]).collect();
    c.polyline(&pts, Color::BLUE, 2.5);
    for (i, w) in sc.mission.waypoints.iter().enumerate() {
        c.waypoint(*w, &format!("{}", i + 1), Color::RED);
    }
    let s = sc.mission.start;
    c.arrow([s[0], s[1]], s[2].to_radians(), 0.6, Color::GREEN);
    if let Some(p) = traj.last() {
        c.arrow([p[1], p[2]], p[3], 0.5, Color::BLUE);
    }
    c.title(&format!(
        "{} through the autopilot: {} of {} waypoints, {} collisions, {:.1} m, {} holds",
        m.scenario,
        m.waypoints_reached,
        m.waypoints_total,
        m.collisions,
        m.path_length_m,
        m.holds.len()
    ));
    c.legend(&[
        ("map: occupied (vehicle band)", Color::ramp(0.2)),
        ("true obstacle outline", Color::BLACK),
        ("true trajectory (the physics)", Color::BLUE),
        ("waypoints", Color::RED),
        ("start", Color::GREEN),
    ]);
    Ok(c.encode_png()?)
}

pub fn print_summary(ctx: &Ctx, m: &SitlMetrics, out: &Path) {
    ctx.summary(m, || {
        let worst = m
            .holds
            .iter()
            .filter_map(|h| h.latency_s)
            .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))));
        format!(
            "{} through {}: {} — {} of {} waypoints reached, {} collisions (ground truth), \
             minimum clearance {:.2} m, {:.1} m driven in {:.1} s; {} holds (worst fault → \
             autopilot HOLD {}), {} resumes; final mode {}\n\
             outputs in {}: metrics.json, run.mcap, map.bt, cloud.las, figure.png, truth.json, logs",
            m.scenario,
            m.autopilot,
            if m.success { "success" } else { "FAILED" },
            m.waypoints_reached,
            m.waypoints_total,
            m.collisions,
            m.min_clearance_m,
            m.path_length_m,
            m.mission_time_s,
            m.holds.len(),
            worst.map_or("—".into(), |w| format!("{w:.2} s")),
            m.resumes,
            m.final_mode.as_deref().unwrap_or("?"),
            out.display()
        )
    });
}
