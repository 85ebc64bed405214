//! `lidarnav experiment sitl` on loopback: the simulator as the autopilot's physics and the
//! sensors on the wire, the test autopilot, `lidarnav run` driving over MAVLink — separate
//! processes. A ground station written with pymavlink uploads the mission, arms, picks GUIDED
//! and takes the rover back for a while; faults in the world's sensors make lidarnav hold;
//! a missing autopilot fails start-up naming the link.
#![cfg(unix)]
#![allow(clippy::unwrap_used)]
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_lidarnav")
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{p:?}: {e}")))
        .unwrap()
}

/// The runs are real time: one at a time, so that they do not load each other.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn pymavlink() -> bool {
    Command::new("python3")
        .args(["-c", "from pymavlink import mavutil, mavwp"])
        .status()
        .is_ok_and(|s| s.success())
}

fn logs(dir: &Path) -> String {
    let mut s = String::new();
    for f in ["run.log", "simulator.log", "autopilot.log", "autopilot.err"] {
        let text = std::fs::read_to_string(dir.join(f)).unwrap_or_default();
        let tail: Vec<&str> = text.lines().rev().take(40).collect();
        s.push_str(&format!("--- {f} (last lines)\n"));
        for l in tail.iter().rev() {
            s.push_str(l);
            s.push('\n');
        }
    }
    s
}

/// The first hold of `kind` in metrics.json.
fn hold<'a>(m: &'a serde_json::Value, kind: &str, ctx: &str) -> &'a serde_json::Value {
    m["holds"]
        .as_array()
        .unwrap()
        .iter()
        .find(|h| h["kind"] == kind)
        .unwrap_or_else(|| panic!("no {kind} hold\n{ctx}"))
}

/// The true position (x, y) at unix time `t` (the first trajectory sample at or after it).
fn true_xy_at(truth: &serde_json::Value, t: f64) -> (f64, f64) {
    let t0 = truth["start_unix_s"].as_f64().unwrap();
    truth["trajectory"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| t0 + p[0].as_f64().unwrap() >= t)
        .map(|p| (p[1].as_f64().unwrap(), p[2].as_f64().unwrap()))
        .unwrap()
}

/// The true trajectory's side-step where it passes the crate (x ≈ 0), m.
fn side_step_at_crate(truth: &serde_json::Value) -> f64 {
    truth["trajectory"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p[1].as_f64().unwrap().abs() < 0.5)
        .map(|p| p[2].as_f64().unwrap().abs())
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn a_ground_station_uploads_the_mission_and_lidarnav_drives_it_through_the_autopilot() {
    if !pymavlink() {
        eprintln!("SKIP: pymavlink is not installed (pip install pymavlink==2.4.50)");
        return;
    }
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("out");
    let gcs_port = free_udp_port();
    let mut exp = Command::new(bin())
        .args(["-q", "experiment", "sitl", "crossing", "--max-time", "110"])
        .args([
            "--gcs",
            &format!("udp:127.0.0.1:{gcs_port}"),
            "--mission-from-gcs",
        ])
        .arg("-o")
        .arg(&dir)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let report = tmp.path().join("gcs.json");
    let gcs = Command::new("python3")
        .arg(repo().join("scripts/sitl_gcs.py"))
        .arg(format!("udpin:127.0.0.1:{gcs_port}"))
        .arg(dir.join("mission.txt"))
        .arg(&report)
        .args([
            "--takeover-after",
            "3",
            "--takeover-for",
            "3",
            "--silence-after",
            "0.5",
            "--silence-for",
            "4.5",
            "--timeout",
            "105",
        ])
        .output()
        .unwrap();
    let st = exp.wait().unwrap();
    let out = String::from_utf8_lossy(&gcs.stdout);
    assert!(
        gcs.status.success() && st.success(),
        "ground station: {out}\n{}\nexperiment: {st:?}\n{}",
        String::from_utf8_lossy(&gcs.stderr),
        logs(&dir)
    );
    let m = json(&dir.join("metrics.json"));
    let truth = json(&dir.join("truth.json"));
    let ctx = format!("{m:#}\n{}", logs(&dir));
    // the mission, driven by lidarnav's own planning around the crate on the straight route
    assert_eq!(m["success"], true, "{ctx}");
    assert_eq!(m["waypoints_reached"], 1, "{ctx}");
    assert_eq!(m["collisions"], 0, "{ctx}");
    assert!(m["final_distance_m"].as_f64().unwrap() < 0.6, "{ctx}");
    // the crate spans y ∈ [−0.5, 0.5]; the vehicle box is 0.3 m wide
    let side = side_step_at_crate(&truth);
    assert!(
        side > 0.6,
        "passed the crate {side:.2} m off the straight route\n{ctx}"
    );
    // the rover moved only in GUIDED (one second of braking after an exit allowed)
    assert_eq!(m["moved_outside_guided_s"].as_f64(), Some(0.0), "{ctx}");
    // the operator's MANUAL in the middle: the autopilot ignored lidarnav's targets from
    // the switch on, and lidarnav stopped sending them within one heartbeat period
    let modes = m["modes"].as_array().unwrap();
    assert!(
        modes
            .iter()
            .any(|x| x["mode"] == "MANUAL" && x["armed"] == true),
        "{ctx}"
    );
    if let Some(after) = m["ignored_after_exit_max_s"].as_f64() {
        assert!(
            after < 1.2,
            "targets reached the autopilot {after:.2} s after MANUAL\n{ctx}"
        );
    }
    // ... and the rover stopped: no true motion later than 1 s after the MANUAL switch while
    // MANUAL lasted (the physics' ground truth)
    let gcs_report = json(&report);
    let manual_at = gcs_report["mode_commands"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["mode"] == "MANUAL")
        .map(|c| c["t"].as_f64().unwrap())
        .expect("the ground station took the rover");
    let guided_again = gcs_report["mode_commands"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["mode"] == "GUIDED")
        .map(|c| c["t"].as_f64().unwrap())
        .find(|t| *t > manual_at)
        .unwrap();
    let at = |t: f64| true_xy_at(&truth, t);
    let (a, b) = (at(manual_at + 1.0), at(guided_again - 0.1));
    let drift = (a.0 - b.0).hypot(a.1 - b.1);
    assert!(
        drift < 0.05,
        "the rover moved {drift:.2} m while MANUAL\n{ctx}"
    );
    // the ground-station link dropped (no heartbeat) after the takeover: lidarnav held the
    // rover in GUIDED once the link counted as lost (`gcs_heartbeat_timeout_s`, 3 s after
    // the last heartbeat), the autopilot was in HOLD within 0.5 s of that, and lidarnav
    // resumed when the heartbeats came back
    let silence = &gcs_report["silence"];
    let last_hb = silence["last_heartbeat"]
        .as_f64()
        .expect("the link never dropped");
    let h = hold(&m, "gcs_link", &ctx);
    assert_eq!(h["mode"], "GUIDED", "{ctx}");
    let sent = h["hold_sent_s"].as_f64().unwrap() - last_hb;
    assert!(
        (2.9..=3.5).contains(&sent),
        "HOLD sent {sent:.2} s after the last heartbeat (time-out 3 s)\n{ctx}"
    );
    let lat = h["latency_s"]
        .as_f64()
        .unwrap_or_else(|| panic!("the autopilot did not go to HOLD for the lost link\n{ctx}"));
    assert!(
        (0.0..=0.5).contains(&lat),
        "HOLD {lat:.3} s after the loss\n{ctx}"
    );
    eprintln!("ground-station link: last heartbeat → HOLD sent {sent:.2} s, autopilot HOLD {lat:.3} s later");
    // lidarnav resumed after the operator's GUIDED, ended in HOLD, and said so
    assert_eq!(m["final_mode"], "HOLD", "{ctx}");
    let texts: Vec<&str> = gcs_report["lidarnav_texts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["text"].as_str().unwrap())
        .collect();
    assert!(
        texts.iter().any(|t| t.contains("every waypoint reached")),
        "{texts:?}"
    );
    assert!(
        texts.iter().any(|t| t.contains("reached waypoint 1")),
        "{texts:?}"
    );
    // the outputs of an experiment
    for f in [
        "run.mcap",
        "map.bt",
        "figure.png",
        "truth.json",
        "rover.toml",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    eprintln!(
        "sitl: {:.1} m in {:.1} s, side-step {side:.2} m, min clearance {:.2} m, modes {}",
        m["path_length_m"].as_f64().unwrap(),
        m["mission_time_s"].as_f64().unwrap(),
        m["min_clearance_m"].as_f64().unwrap(),
        modes.len()
    );
}

#[test]
fn each_sensor_fault_puts_the_autopilot_in_hold_within_half_a_second_and_the_drive_resumes() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("out");
    let st = Command::new(bin())
        .args(["-q", "experiment", "sitl"])
        .arg(repo().join("test-data/sitl/crossing-faults.toml"))
        .args(["--max-time", "110", "-o"])
        .arg(&dir)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success(), "{}", logs(&dir));
    let m = json(&dir.join("metrics.json"));
    let ctx = format!("{m:#}\n{}", logs(&dir));
    let holds = m["holds"].as_array().unwrap();
    for kind in ["lidar_silent", "imu_silent", "rtk_not_fixed"] {
        let h = holds
            .iter()
            .find(|h| h["kind"] == kind && h["mode"] == "GUIDED")
            .unwrap_or_else(|| panic!("no {kind} hold in GUIDED\n{ctx}"));
        let lat = h["latency_s"]
            .as_f64()
            .unwrap_or_else(|| panic!("the autopilot did not go to HOLD for {kind}\n{ctx}"));
        eprintln!("{kind}: fault → autopilot HOLD in {lat:.3} s");
        assert!(
            (0.0..=0.5).contains(&lat),
            "{kind}: HOLD {lat:.3} s after the fault\n{ctx}"
        );
    }
    // each fault ended, lidarnav handed GUIDED back and the mission completed
    assert!(m["resumes"].as_u64().unwrap() >= 3, "{ctx}");
    assert_eq!(m["success"], true, "{ctx}");
    assert_eq!(m["collisions"], 0, "{ctx}");
    assert_eq!(m["moved_outside_guided_s"].as_f64(), Some(0.0), "{ctx}");
    assert_eq!(m["final_mode"], "HOLD", "{ctx}");
}

#[test]
fn no_heartbeat_at_start_up_is_an_error_naming_the_link() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let (data, pos, silent) = (free_udp_port(), free_udp_port(), free_udp_port());
    let cfg = dir.join("rover.toml");
    std::fs::write(
        &cfg,
        format!(
            "[georef.misalignment]\nheading_deg = 12.0\n\
             [lidar]\nbind = \"127.0.0.1\"\ndata_port = {data}\nposition_port = {pos}\n\
             [imu]\ndevice = \"{imu}\"\nbaud = 921600\n\
             [rtk]\ndevice = \"{rtk}\"\nbaud = 115200\n\
             [startup]\ntimeout_s = 6.0\n\
             [agent]\narea_min_m = [-12.0, -12.0]\narea_max_m = [12.0, 12.0]\n\
             [autopilot]\nlink = \"udpout:127.0.0.1:{silent}\"\n",
            imu = dir.join("imu").display(),
            rtk = dir.join("rtk").display(),
        ),
    )
    .unwrap();
    let mut sim = Command::new(bin())
        .args(["-q", "simulate"])
        .arg(repo().join("test-data/live/square-live.toml"))
        .args(["--live", "--no-truth", "--duration", "12", "--config"])
        .arg(&cfg)
        .arg("--imu-link")
        .arg(dir.join("imu"))
        .arg("--rtk-link")
        .arg(dir.join("rtk"))
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !(dir.join("imu").exists() && dir.join("rtk").exists()) {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "no pseudo-terminals"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = Command::new(bin())
        .arg("run")
        .arg(&cfg)
        .arg("--record")
        .arg(dir.join("run"))
        .output()
        .unwrap();
    let _ = sim.kill();
    let _ = sim.wait();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    let link = format!("udpout:127.0.0.1:{silent}");
    assert!(
        err.contains("start-up: the autopilot")
            && err.contains("no heartbeat from an ArduPilot rover")
            && err.contains(&link)
            && err.contains("nothing received"),
        "{err}"
    );
}

/// One HTTP/1.1 request with the token to a loopback server; (status, body). `None` while
/// nothing listens yet.
fn http(port: u16, method: &str, path: &str, token: &str, body: &str) -> Option<(u16, String)> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nAuthorization: Bearer {token}\r\n\
         Content-Type: application/json\r\nConnection: close\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    );
    s.write_all(req.as_bytes()).ok()?;
    let mut out = String::new();
    s.read_to_string(&mut out).ok()?;
    let status = out.get(9..12)?.parse().ok()?;
    let body = out.split_once("\r\n\r\n").map(|x| x.1.to_string())?;
    Some((status, body))
}

#[test]
fn lidarnavs_own_ground_station_pauses_resumes_and_replaces_the_mission_through_the_autopilot() {
    const TOKEN: &str = "sitl-gcs-token-0123456789";
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("out");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut exp = Command::new(bin())
        .args(["-q", "experiment", "sitl", "crossing", "--max-time", "100"])
        .args(["--gcs", &format!("127.0.0.1:{port}")])
        .env("LIDARNAV_GCS_TOKEN", TOKEN)
        .arg("-o")
        .arg(&dir)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let state = || -> Option<serde_json::Value> {
        let (st, body) = http(port, "GET", "/api/state", TOKEN, "")?;
        (st == 200).then(|| serde_json::from_str(&body).unwrap())
    };
    // an accepted command is 202: the control loop applies it in its next cycle
    let post = |path: &str, body: &str| http(port, "POST", path, TOKEN, body).map(|r| r.0);
    let wait = |what: &str, f: &dyn Fn(&serde_json::Value) -> bool| -> f64 {
        let t0 = Instant::now();
        loop {
            if let Some(s) = state() {
                if f(&s) {
                    return unix_now();
                }
            }
            assert!(
                t0.elapsed() < Duration::from_secs(70),
                "{what}: never; last state {:?}\n{}",
                state(),
                logs(&dir)
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    // lidarnav drives the scenario's mission through the autopilot (GUIDED)
    wait("driving", &|s| {
        s["state"] == "driving" && s["command_speed_mps"].as_f64().unwrap_or(0.0) > 0.2
    });
    // pause: lidarnav holds the autopilot, the page says so
    assert_eq!(post("/api/pause", ""), Some(202));
    let paused_at = wait("paused", &|s| s["state"] == "paused");
    // a new mission while paused goes to the autopilot and moves nothing by itself
    // (the page's map frame has the base station at its origin: the scenario's waypoint
    // (6, 0), then 2 m back and 3 m to the right of it)
    let w = state().unwrap()["waypoints"][0].clone();
    let (wx, wy) = (w[0].as_f64().unwrap(), w[1].as_f64().unwrap());
    let body = format!(
        r#"{{"waypoints": [[{wx}, {wy}], [{}, {}]]}}"#,
        wx - 2.0,
        wy - 3.0
    );
    assert_eq!(post("/api/mission", &body), Some(202));
    wait("the new mission taken", &|s| {
        s["waypoints"].as_array().is_some_and(|w| w.len() == 2) && s["state"] == "paused"
    });
    std::thread::sleep(Duration::from_secs(1));
    let resumed_at = unix_now();
    assert_eq!(post("/api/resume", ""), Some(202));
    wait("driving again", &|s| s["state"] == "driving");
    let st = exp.wait().unwrap();
    assert!(st.success(), "{}", logs(&dir));
    let m = json(&dir.join("metrics.json"));
    let truth = json(&dir.join("truth.json"));
    let summary = json(&dir.join("run/summary.json"));
    let ctx = format!("{m:#}\n{}", logs(&dir));
    // the pause was a HOLD of the autopilot, commanded in GUIDED, within 0.5 s
    let h = hold(&m, "operator_pause", &ctx);
    assert_eq!(h["mode"], "GUIDED", "{ctx}");
    let lat = h["latency_s"].as_f64().unwrap();
    assert!(
        (0.0..=0.5).contains(&lat),
        "HOLD {lat:.3} s after the pause\n{ctx}"
    );
    // the ground truth: the rover stood from 1 s after the pause until the resume
    let at = |t: f64| true_xy_at(&truth, t);
    let (a, b) = (at(paused_at + 1.0), at(resumed_at - 0.1));
    let drift = (a.0 - b.0).hypot(a.1 - b.1);
    assert!(
        drift < 0.05,
        "the rover moved {drift:.2} m while paused\n{ctx}"
    );
    // the page's mission, driven to its end with 0 collisions
    assert!(
        summary["autopilot"]["missions"].as_u64().unwrap() >= 2,
        "{ctx}"
    );
    assert_eq!(m["waypoints_total"], 2, "{ctx}");
    assert_eq!(m["waypoints_reached"], 2, "{ctx}");
    assert_eq!(m["collisions"], 0, "{ctx}");
    assert_eq!(m["success"], true, "{ctx}");
    assert!(m["final_distance_m"].as_f64().unwrap() < 0.6, "{ctx}");
    assert_eq!(m["moved_outside_guided_s"].as_f64(), Some(0.0), "{ctx}");
}

fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}
