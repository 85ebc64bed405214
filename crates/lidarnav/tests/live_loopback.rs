//! The onboard process on loopback: `lidarnav simulate --live` sends a built-in world over UDP
//! and pseudo-terminals, `lidarnav run` maps it, and a replay of the run's own recording gives
//! the same map and cloud, byte for byte. Also: start-up fails naming the sensor.
#![cfg(unix)]
#![allow(clippy::unwrap_used)]
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_lidarnav")
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A rover file for the simulated rover (the scenario's mounts are the reference rover's; the
/// IMU heading misalignment is the scenario's 12°) with the given ports and devices.
fn config(dir: &Path, data: u16, pos: u16, timeout_s: f64) -> PathBuf {
    let text = format!(
        "[georef.misalignment]\nheading_deg = 12.0\n\
         [lidar]\nbind = \"127.0.0.1\"\ndata_port = {data}\nposition_port = {pos}\n\
         [imu]\ndevice = \"{imu}\"\nbaud = 921600\n\
         [rtk]\ndevice = \"{rtk}\"\nbaud = 115200\n\
         [startup]\ntimeout_s = {timeout_s}\n\
         [agent]\narea_min_m = [-12.0, -12.0]\narea_max_m = [12.0, 12.0]\n",
        imu = dir.join("imu").display(),
        rtk = dir.join("rtk").display(),
    );
    let p = dir.join("rover.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// `lidarnav simulate SCENARIO --live` with links `imu` and `rtk` in `dir`.
fn simulate(dir: &Path, cfg: &Path, extra: &[&str]) -> Child {
    let child = Command::new(bin())
        .arg("-q")
        .arg("simulate")
        .arg(repo().join("test-data/live/square-live.toml"))
        .args(["--live", "--no-truth", "--config"])
        .arg(cfg)
        .arg("--imu-link")
        .arg(dir.join("imu"))
        .arg("--rtk-link")
        .arg(dir.join("rtk"))
        .args(extra)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !(dir.join("imu").exists() && dir.join("rtk").exists()) {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no pseudo-terminals"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    child
}

/// The tests stream in real time: one at a time, so that they do not load each other.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn a_live_survey_over_udp_and_ptys_equals_its_replay() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let cfg = config(dir, free_udp_port(), free_udp_port(), 60.0);
    let mut sim = simulate(dir, &cfg, &["--duration", "13", "--start-delay", "2"]);
    let live = dir.join("live");
    let run = Command::new(bin())
        .args(["-q", "run"])
        .arg(&cfg)
        .arg("--record")
        .arg(&live)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    assert!(sim.wait().unwrap().success());
    std::thread::sleep(Duration::from_millis(800));
    // Ctrl-C: the run flushes and closes the recording and writes its outputs
    unsafe { libc::kill(run.id() as i32, libc::SIGINT) };
    let out = run.wait_with_output().unwrap();
    assert!(out.status.success(), "{out:?}");
    let s = json(&live.join("summary.json"));
    let p = &s["processed"];
    // 13 s at 754 packets/s, 100 Hz IMU, 10 Hz RTK
    assert!(p["lidar_packets"].as_u64().unwrap() > 8000, "{s:#}");
    assert!(s["cloud_points"].as_u64().unwrap() > 100_000, "{s:#}");
    assert!(s["map_leaves"].as_u64().unwrap() > 500, "{s:#}");
    // nothing read was lost: every message processed was recorded
    let total: u64 = [
        "lidar_packets",
        "position_packets",
        "imu_reads",
        "gnss_reads",
        "other",
    ]
    .iter()
    .map(|k| p[k].as_u64().unwrap())
    .sum();
    let rec = &s["recording"];
    assert_eq!(rec["written"].as_u64(), Some(total), "{s:#}");
    assert_eq!(rec["dropped"].as_u64(), Some(0));
    assert_eq!(rec["lost"].as_u64(), Some(0));
    assert_eq!(rec["finished"].as_bool(), Some(true));
    for src in s["sources"].as_array().unwrap() {
        assert_eq!(src["dropped_messages"].as_u64(), Some(0), "{src}");
    }
    // the IMU went silent at 7 s for 1 s: reported within 0.5 s, and back; RTK float 9–10 s
    let ev = s["health_events"].as_array().unwrap();
    let find = |sensor: &str, kind: &str| {
        ev.iter()
            .find(|e| e["sensor"] == sensor && e["kind"]["kind"] == kind)
            .unwrap_or_else(|| panic!("no {sensor} {kind} in {ev:#?}"))
    };
    // the dropout: an IMU "back" after ≈ 1 s of silence, the "silent" before it within 0.5 s
    // (a loaded machine may add short silences of its own: they are allowed, and counted)
    let imu: Vec<&serde_json::Value> = ev.iter().filter(|e| e["sensor"] == "imu").collect();
    let k = imu
        .iter()
        .position(|e| {
            e["kind"]["kind"] == "back"
                && (0.9..1.4).contains(&e["kind"]["silent_s"].as_f64().unwrap())
        })
        .unwrap_or_else(|| panic!("no return of the IMU after its 1 s dropout: {ev:#?}"));
    let back = imu[k];
    assert!(k > 0 && imu[k - 1]["kind"]["kind"] == "silent", "{ev:#?}");
    let silent_s = imu[k - 1]["kind"]["silent_s"].as_f64().unwrap();
    assert!(silent_s <= 0.5, "IMU silence reported after {silent_s} s");
    find("rtk", "rtk_degraded");
    find("rtk", "rtk_fixed");
    assert!(
        s["liveness"]["imu"]["silences"].as_u64().unwrap() >= 1,
        "{s:#}"
    );
    // mapping resumed after the IMU came back
    let back_t = back["t"].as_f64().unwrap();
    assert!(p["last_cloud_s"].as_f64().unwrap() > back_t + 2.0, "{s:#}");

    // the same bytes offline: the recording replayed through the same pipeline
    let replay = dir.join("replay");
    let st = Command::new(bin())
        .args(["-q", "run"])
        .arg(&cfg)
        .arg("--replay")
        .arg(live.join("run.mcap"))
        .arg("--record")
        .arg(&replay)
        .status()
        .unwrap();
    assert!(st.success());
    let r = json(&replay.join("summary.json"));
    assert_eq!(r["processed"]["lidar_packets"], p["lidar_packets"]);
    assert_eq!(r["cloud_points"], s["cloud_points"]);
    let same = |f: &str| {
        let a = std::fs::read(live.join(f)).unwrap();
        let b = std::fs::read(replay.join(f)).unwrap();
        assert!(a.len() > 1000, "{f}: {} bytes", a.len());
        assert!(a == b, "{f}: the live run and its replay differ");
    };
    same("map.bt");
    same("cloud.las");
}

#[test]
fn start_up_fails_naming_the_lidar_in_the_wrong_return_mode() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let cfg = config(dir, free_udp_port(), free_udp_port(), 6.0);
    // the configuration says strongest; the sensor sends dual
    let mut sim = simulate(
        dir,
        &cfg,
        &[
            "--duration",
            "12",
            "--start-delay",
            "1",
            "--return-mode",
            "dual",
        ],
    );
    let out = Command::new(bin())
        .args(["-q", "run"])
        .arg(&cfg)
        .arg("--record")
        .arg(dir.join("run"))
        .output()
        .unwrap();
    let _ = sim.kill();
    let _ = sim.wait();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("start-up check failed"), "{err}");
    assert!(
        err.contains("LiDAR (VLP-16) on udp 127.0.0.1:")
            && err.contains("wrong return mode: packets are Dual, configured Strongest"),
        "{err}"
    );
    // the IMU and the RTK receiver were fine, so only the LiDAR is named
    assert!(
        !err.contains("IMU (MIP) on") && !err.contains("RTK (SBP) on"),
        "{err}"
    );
    // the bytes of the failed start-up were recorded and say so
    assert!(err.contains("run.mcap"), "{err}");
}

#[test]
fn start_up_fails_naming_every_silent_sensor() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let cfg = config(dir, free_udp_port(), free_udp_port(), 1.0);
    // the lines exist, nothing is sent on them
    let mut sim = simulate(dir, &cfg, &["--duration", "1", "--start-delay", "30"]);
    let out = Command::new(bin())
        .args(["-q", "run"])
        .arg(&cfg)
        .arg("--record")
        .arg(dir.join("run"))
        .output()
        .unwrap();
    let _ = sim.kill();
    let _ = sim.wait();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    for s in [
        "LiDAR (VLP-16) on udp 127.0.0.1:",
        "IMU (MIP) on ",
        "RTK (SBP) on ",
    ] {
        assert!(err.contains(s), "{s} missing in: {err}");
    }
    assert!(
        err.contains(&format!(
            "{}/imu at 921600 Bd: nothing received",
            dir.display()
        )),
        "{err}"
    );
}
