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

/// One HTTP/1.1 request to a loopback server; returns (status, body).
fn http(port: u16, method: &str, path: &str, token: &str) -> (u16, String) {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nAuthorization: Bearer {token}\r\n\
         Connection: close\r\nContent-Length: 0\r\n\r\n"
    );
    s.write_all(req.as_bytes()).unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).unwrap();
    let status = out[9..12].parse().unwrap();
    let body = out
        .split_once("\r\n\r\n")
        .map(|x| x.1.to_string())
        .unwrap_or_default();
    (status, body)
}

#[test]
fn a_live_survey_shows_on_the_ground_station_and_in_foxglove() {
    use std::io::BufRead;
    use tungstenite::client::IntoClientRequest;
    const GCS_TOKEN: &str = "live-gcs-token-0123456789";
    const FOX_TOKEN: &str = "live-fox-token-0123456789";
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let cfg = config(dir, free_udp_port(), free_udp_port(), 60.0);
    let mut sim = simulate(dir, &cfg, &["--duration", "14", "--start-delay", "2"]);
    let mut run = Command::new(bin())
        .args(["-q", "run"])
        .arg(&cfg)
        .arg("--record")
        .arg(dir.join("live"))
        .args(["--gcs", "127.0.0.1:0", "--foxglove", "127.0.0.1:0"])
        .env("LIDARNAV_GCS_TOKEN", GCS_TOKEN)
        .env("LIDARNAV_FOXGLOVE_TOKEN", FOX_TOKEN)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(run.stderr.take().unwrap()).lines();
    let (mut gcs, mut fox) = (None, None);
    while gcs.is_none() || fox.is_none() {
        let l = lines.next().expect("no live view lines").unwrap();
        if let Some(u) = l.strip_prefix("ground station: http://127.0.0.1:") {
            gcs = Some(u.split('/').next().unwrap().parse::<u16>().unwrap());
        }
        if let Some(u) = l.strip_prefix("foxglove: ") {
            fox = Some(u.to_string());
        }
    }
    std::thread::spawn(move || for _ in lines {});
    let (gcs, fox) = (gcs.unwrap(), fox.unwrap());
    assert!(fox.ends_with(&format!("/?token={FOX_TOKEN}")), "{fox}");

    // the ground station: a survey with a pose inside the square
    let t0 = Instant::now();
    let state = loop {
        let (st, body) = http(gcs, "GET", "/api/state", GCS_TOKEN);
        assert_eq!(st, 200, "{body}");
        let s: serde_json::Value = serde_json::from_str(&body).unwrap();
        if s["pose"].is_object() && s["map"]["occupied"].as_u64().unwrap_or(0) > 0 {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(45),
            "no pose and map on the ground station: {s:#}"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_eq!(state["state"], "surveying", "{state:#}");
    let (x, y) = (
        state["pose"]["x"].as_f64().unwrap(),
        state["pose"]["y"].as_f64().unwrap(),
    );
    assert!(x.abs() < 10.0 && y.abs() < 10.0, "{state:#}");
    assert!(state["true_pose"].is_null(), "a live run has no truth");
    let (st, body) = http(gcs, "POST", "/api/stop", GCS_TOKEN);
    assert_eq!(st, 409, "{body}");
    assert!(body.contains("drives nothing"), "{body}");
    assert_eq!(
        http(gcs, "GET", "/api/state", "wrong-token-0123456789").0,
        401
    );

    // Foxglove: the survey's channels; a pose arrives and is plausible
    let mut req = fox.as_str().into_client_request().unwrap();
    req.headers_mut().insert(
        "sec-websocket-protocol",
        "foxglove.websocket.v1".parse().unwrap(),
    );
    let (mut ws, _) = tungstenite::connect(req).unwrap();
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    }
    let mut next_text = || loop {
        if let tungstenite::Message::Text(t) = ws.read().unwrap() {
            break serde_json::from_str::<serde_json::Value>(t.as_str()).unwrap();
        }
    };
    assert_eq!(next_text()["op"], "serverInfo");
    let ad = next_text();
    let topics: Vec<&str> = ad["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["topic"].as_str().unwrap())
        .collect();
    assert_eq!(
        topics,
        ["/lidarnav/pose", "/tf", "/lidarnav/points", "/lidarnav/map"]
    );
    let pose_id = &ad["channels"][0]["id"];
    ws.send(tungstenite::Message::Text(
        serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": pose_id}]})
            .to_string()
            .into(),
    ))
    .unwrap();
    let pose = loop {
        if let tungstenite::Message::Binary(b) = ws.read().unwrap() {
            assert_eq!((b[0], &b[1..5]), (1, &1u32.to_le_bytes()[..]));
            break serde_json::from_slice::<serde_json::Value>(&b[13..]).unwrap();
        }
    };
    assert_eq!(pose["frame_id"], "map");
    let p = &pose["pose"]["position"];
    assert!(
        p["x"].as_f64().unwrap().abs() < 10.0 && p["y"].as_f64().unwrap().abs() < 10.0,
        "{pose}"
    );
    drop(ws);

    assert!(sim.wait().unwrap().success());
    unsafe { libc::kill(run.id() as i32, libc::SIGINT) };
    assert!(run.wait().unwrap().success());
    let s = json(&dir.join("live").join("summary.json"));
    let views = &s["live_views"];
    assert!(
        views["foxglove"]["frames_sent"].as_u64().unwrap() >= 1,
        "{views:#}"
    );
    assert!(views["gcs"]["updates"].as_u64().unwrap() > 10, "{views:#}");
}
