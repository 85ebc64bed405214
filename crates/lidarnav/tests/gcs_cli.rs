//! `lidarnav experiment on-the-fly --gcs`: the JSON API against the real loop — the state
//! follows the run, pause holds, a new mission is adopted, stop stops in its control cycle,
//! and the security rules hold on the live server.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const SCENE: &str = r#"
name = "open"
description = "nothing in the way"
[area]
min = [-1.0, -3.0]
max = [9.0, 3.0]
[mission]
start = [0.5, 0.0, 0.0]
waypoints = [[7.0, 0.0]]
speed_mps = 1.0
"#;
const TOKEN: &str = "cli-test-token-0123456789";

struct Kill(Child);
impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// One HTTP/1.1 request; returns (status, body).
fn http(
    port: u16,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &str,
) -> (u16, String) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut req = format!(
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    req.push_str("\r\n");
    req.push_str(body);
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

fn auth() -> String {
    format!("Bearer {TOKEN}")
}

fn state(port: u16) -> serde_json::Value {
    let a = auth();
    let (st, body) = http(port, "GET", "/api/state", &[("Authorization", &a)], "");
    assert_eq!(st, 200, "{body}");
    serde_json::from_str(&body).unwrap()
}

fn wait(port: u16, what: &str, f: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
    let t0 = Instant::now();
    loop {
        let s = state(port);
        if f(&s) {
            return s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "{what}: never; last state {s:#}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn post(port: u16, path: &str, body: &str) -> u16 {
    let a = auth();
    http(port, "POST", path, &[("Authorization", &a)], body).0
}

#[test]
fn the_json_api_drives_the_live_loop() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("open.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_lidarnav"))
        .args(["-q", "experiment", "on-the-fly"])
        .arg(&scene)
        .args([
            "--gcs",
            "127.0.0.1:0",
            "--max-time",
            "60",
            "--no-recording",
            "-o",
        ])
        .arg(dir.path().join("out"))
        .env("LIDARNAV_GCS_TOKEN", TOKEN)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut child = Kill(child);
    let mut lines = BufReader::new(child.0.stderr.take().unwrap()).lines();
    let url = loop {
        let l = lines.next().expect("no ground station line").unwrap();
        if let Some(u) = l.strip_prefix("ground station: ") {
            break u.to_string();
        }
    };
    assert!(url.ends_with(&format!("/?token={TOKEN}")), "{url}");
    let port: u16 = url["http://127.0.0.1:".len()..]
        .split('/')
        .next()
        .unwrap()
        .parse()
        .unwrap();

    // the live state follows the run
    let s = wait(port, "driving", |s| {
        s["state"] == "driving" && s["command_speed_mps"].as_f64().unwrap() > 0.2
    });
    assert_eq!(s["waypoints"], serde_json::json!([[7.0, 0.0]]));
    // (the open scene has nothing to map as occupied: the ground is free)
    assert!(s["pose"]["x"].as_f64().is_some() && s["map"]["occupied"].as_u64().is_some());

    // the security rules on the live server
    assert_eq!(http(port, "POST", "/api/stop", &[], "").0, 401);
    let a = auth();
    let evil = [
        ("Authorization", a.as_str()),
        ("Origin", "http://evil.example"),
    ];
    assert_eq!(http(port, "POST", "/api/stop", &evil, "").0, 403);
    assert_eq!(
        post(port, "/api/mission", r#"{"waypoints": [[50, 0]]}"#),
        422
    );
    assert_eq!(state(port)["waypoints"], serde_json::json!([[7.0, 0.0]]));

    // pause holds
    assert_eq!(post(port, "/api/pause", ""), 202);
    wait(port, "paused", |s| {
        s["state"] == "paused" && s["command_speed_mps"] == 0.0
    });
    // a new mission replaces the paused one and is driven
    assert_eq!(
        post(
            port,
            "/api/mission",
            r#"{"waypoints": [[2.0, 0.5], [4.0, -1.0]]}"#
        ),
        202
    );
    wait(port, "new mission driven", |s| {
        s["waypoints"] == serde_json::json!([[2.0, 0.5], [4.0, -1.0]])
            && s["state"] == "driving"
            && s["command_speed_mps"].as_f64().unwrap() > 0.2
    });
    // stop: the order's own control cycle commands zero
    assert_eq!(post(port, "/api/stop", ""), 202);
    let s = wait(port, "stopped", |s| s["state"] == "stopped");
    assert!(s["reason"].as_str().unwrap().contains("operator"), "{s:#}");
    let ev = s["events"]
        .as_array()
        .unwrap()
        .iter()
        .rev()
        .find(|e| e["kind"] == "operator" && e["code"] == "stop")
        .expect("no operator stop event");
    assert!(
        ev["detail"]
            .as_str()
            .unwrap()
            .contains("(command 0.00 m/s)"),
        "{ev}"
    );
    let t = s["t"].as_f64().unwrap();
    let s = wait(port, "1 s later", |s| s["t"].as_f64().unwrap() > t + 1.0);
    assert_eq!(s["state"], "stopped");
    assert_eq!(s["command_speed_mps"], 0.0);
}
