//! `lidarnav experiment on-the-fly --foxglove`: a Foxglove WebSocket client (ws-protocol v1,
//! by hand over tungstenite) connects while the simulated experiment runs, sees the advertised
//! channels with their schemas, subscribes, receives poses, transforms, points and map
//! updates, decodes them — and every live message is byte for byte the one the run's
//! run.mcap holds on the same channel at the same log time, with the same schema.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use std::collections::{BTreeMap, HashMap};
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use base64::Engine as _;
use lidarnav_record::McapReader;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

/// Open ground with a crate beside the route: the map gets occupied voxels.
const SCENE: &str = r#"
name = "crate"
description = "a crate beside the route"
[area]
min = [-1.0, -3.0]
max = [9.0, 3.0]
[mission]
start = [0.5, 0.0, 0.0]
waypoints = [[7.0, 0.0]]
speed_mps = 1.0
[[objects]]
name = "crate"
reflectivity = 40
[objects.shape]
kind = "box"
center = [4.0, 1.8]
size = [1.0, 1.0, 0.8]
yaw_deg = 0.0
bottom = 0.0
"#;
const TOKEN: &str = "fox-cli-token-0123456789";

struct Kill(Child);
impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

type Ws = WebSocket<MaybeTlsStream<TcpStream>>;

fn read(ws: &mut Ws) -> Message {
    loop {
        match ws.read().expect("the stream ended") {
            m @ (Message::Text(_) | Message::Binary(_)) => return m,
            _ => continue,
        }
    }
}

fn text(m: &Message) -> serde_json::Value {
    match m {
        Message::Text(t) => serde_json::from_str(t.as_str()).unwrap(),
        other => panic!("expected a text frame, got {other:?}"),
    }
}

/// `foxglove.Time` as ns.
fn stamp_ns(v: &serde_json::Value) -> u64 {
    v["sec"].as_u64().unwrap() * 1_000_000_000 + v["nsec"].as_u64().unwrap()
}

/// The x y z of a `foxglove.PointCloud` of lidarnav's layout (stride 20, FLOAT32 x y z).
fn cloud_xyz(v: &serde_json::Value) -> Vec<[f32; 3]> {
    assert_eq!(v["point_stride"], 20, "{v}");
    assert_eq!(v["fields"][0]["name"], "x");
    let data = base64::engine::general_purpose::STANDARD
        .decode(v["data"].as_str().unwrap())
        .unwrap();
    assert_eq!(data.len() % 20, 0);
    data.chunks(20)
        .map(|p| {
            let f = |o: usize| f32::from_le_bytes(p[o..o + 4].try_into().unwrap());
            [f(0), f(4), f(8)]
        })
        .collect()
}

#[test]
fn a_foxglove_client_sees_the_live_run_as_run_mcap_records_it() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("crate.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let out = dir.path().join("out");
    let child = Command::new(env!("CARGO_BIN_EXE_lidarnav"))
        .args(["-q", "experiment", "on-the-fly"])
        .arg(&scene)
        .args(["--foxglove", "127.0.0.1:0", "--max-time", "40", "-o"])
        .arg(&out)
        .env("LIDARNAV_FOXGLOVE_TOKEN", TOKEN)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut child = Kill(child);
    let mut lines = BufReader::new(child.0.stderr.take().unwrap()).lines();
    let url = loop {
        let l = lines.next().expect("no foxglove line").unwrap();
        if let Some(u) = l.strip_prefix("foxglove: ") {
            break u.to_string();
        }
    };
    assert!(url.starts_with("ws://127.0.0.1:"), "{url}");
    assert!(url.ends_with(&format!("/?token={TOKEN}")), "{url}");
    // keep reading stderr so the child never blocks on it
    std::thread::spawn(move || for _ in lines {});

    // without the token: refused before the upgrade
    let bare = url.split('?').next().unwrap().to_string();
    let mut req = bare.as_str().into_client_request().unwrap();
    req.headers_mut().insert(
        "sec-websocket-protocol",
        "foxglove.websocket.v1".parse().unwrap(),
    );
    match tungstenite::connect(req) {
        Err(tungstenite::Error::Http(r)) => assert_eq!(r.status().as_u16(), 401),
        other => panic!("connected without the token: {:?}", other.map(|x| x.1)),
    }

    let mut req = url.as_str().into_client_request().unwrap();
    req.headers_mut().insert(
        "sec-websocket-protocol",
        "foxglove.websocket.v1".parse().unwrap(),
    );
    let (mut ws, resp) = tungstenite::connect(req).unwrap();
    assert_eq!(
        resp.headers()["sec-websocket-protocol"],
        "foxglove.websocket.v1"
    );
    if let MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    }
    let info = text(&read(&mut ws));
    assert_eq!(info["op"], "serverInfo", "{info}");
    let ad = text(&read(&mut ws));
    assert_eq!(ad["op"], "advertise", "{ad}");
    // the channels: every topic of run.mcap, JSON with JSON schemas titled by their names
    let mut channels: BTreeMap<String, serde_json::Value> = BTreeMap::new();
    for c in ad["channels"].as_array().unwrap() {
        assert_eq!(c["encoding"], "json", "{c}");
        assert_eq!(c["schemaEncoding"], "jsonschema", "{c}");
        let schema: serde_json::Value =
            serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
        assert_eq!(schema["title"], c["schemaName"], "{c}");
        channels.insert(c["topic"].as_str().unwrap().to_string(), c.clone());
    }
    for (topic, schema) in [
        ("/lidarnav/pose", "foxglove.PoseInFrame"),
        ("/lidarnav/true_pose", "foxglove.PoseInFrame"),
        ("/tf", "foxglove.FrameTransform"),
        ("/lidarnav/plan", "foxglove.PosesInFrame"),
        ("/lidarnav/points", "foxglove.PointCloud"),
        ("/lidarnav/map", "foxglove.PointCloud"),
    ] {
        assert_eq!(channels[topic]["schemaName"], schema, "{topic}");
    }
    assert_eq!(channels.len(), 6, "{channels:?}");

    // subscribe to all: subscription id = 100 + channel id
    let subs: Vec<serde_json::Value> = channels
        .values()
        .map(|c| serde_json::json!({"id": 100 + c["id"].as_u64().unwrap(), "channelId": c["id"]}))
        .collect();
    let by_sub: HashMap<u32, String> = channels
        .iter()
        .map(|(t, c)| (100 + c["id"].as_u64().unwrap() as u32, t.clone()))
        .collect();
    ws.send(Message::Text(
        serde_json::json!({"op": "subscribe", "subscriptions": subs})
            .to_string()
            .into(),
    ))
    .unwrap();

    // receive until there are poses, transforms, points and a map with the crate in it
    let mut live: Vec<(String, u64, Vec<u8>)> = Vec::new();
    let mut count: BTreeMap<String, usize> = BTreeMap::new();
    let mut crate_seen = false;
    let t0 = Instant::now();
    while !(crate_seen
        && [
            "/lidarnav/pose",
            "/tf",
            "/lidarnav/points",
            "/lidarnav/true_pose",
        ]
        .iter()
        .all(|t| count.get(*t).copied().unwrap_or(0) >= 3))
    {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "not everything within 60 s: {count:?}, crate in the map: {crate_seen}"
        );
        let m = read(&mut ws);
        let Message::Binary(b) = &m else {
            panic!("an unexpected text frame: {m:?}")
        };
        assert_eq!(b[0], 0x01, "not a Message Data frame");
        let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
        let log_ns = u64::from_le_bytes(b[5..13].try_into().unwrap());
        let topic = by_sub
            .get(&sub)
            .expect("an unknown subscription id")
            .clone();
        let v: serde_json::Value = serde_json::from_slice(&b[13..]).unwrap();
        // every message is stamped with its log time
        assert_eq!(stamp_ns(&v["timestamp"]), log_ns, "{topic}: {v}");
        match topic.as_str() {
            "/lidarnav/pose" | "/lidarnav/true_pose" => {
                // a plausible pose: in frame map, inside the scene, level, unit quaternion
                assert_eq!(v["frame_id"], "map");
                let p = &v["pose"]["position"];
                let (x, y, z) = (
                    p["x"].as_f64().unwrap(),
                    p["y"].as_f64().unwrap(),
                    p["z"].as_f64().unwrap(),
                );
                assert!(
                    (-1.5..9.5).contains(&x) && (-3.5..3.5).contains(&y) && z.abs() < 2.0,
                    "{topic}: {v}"
                );
                let q = &v["pose"]["orientation"];
                let n: f64 = ["x", "y", "z", "w"]
                    .iter()
                    .map(|k| q[*k].as_f64().unwrap().powi(2))
                    .sum();
                assert!((n - 1.0).abs() < 1e-6, "{topic}: |q|² = {n}");
                assert!(
                    q["x"].as_f64().unwrap().abs() < 0.1 && q["y"].as_f64().unwrap().abs() < 0.1
                );
            }
            "/tf" => {
                assert_eq!(v["parent_frame_id"], "map");
                assert_eq!(v["child_frame_id"], "base_link");
            }
            "/lidarnav/map" => {
                // occupied voxel centres: the crate (4, 1.8) ± 0.5 m, 0–0.8 m high, shows up
                crate_seen |= cloud_xyz(&v).iter().any(|p| {
                    (p[0] - 4.0).abs() < 0.7
                        && (p[1] - 1.8).abs() < 0.7
                        && (0.0..1.0).contains(&p[2])
                });
            }
            "/lidarnav/points" => assert!(!cloud_xyz(&v).is_empty()),
            "/lidarnav/plan" => assert!(v["poses"].as_array().is_some()),
            other => panic!("{other}"),
        }
        *count.entry(topic.clone()).or_default() += 1;
        live.push((topic, log_ns, b[13..].to_vec()));
    }
    let _ = ws.close(None);
    drop(ws);

    // the run ends by itself (mission done): its run.mcap holds every live message
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(90),
            "the run did not end"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(status.success());
    let mut r = McapReader::open(out.join("run.mcap")).unwrap();
    for c in r.channels() {
        let Some(ad) = channels.get(&c.topic) else {
            continue;
        };
        let (name, enc, data) = c.schema.clone().unwrap();
        assert_eq!(ad["encoding"], c.message_encoding.as_str(), "{}", c.topic);
        assert_eq!(ad["schemaName"], name.as_str(), "{}", c.topic);
        assert_eq!(ad["schemaEncoding"], enc.as_str(), "{}", c.topic);
        assert_eq!(
            ad["schema"],
            String::from_utf8(data).unwrap().as_str(),
            "{}",
            c.topic
        );
    }
    let mut recorded: HashMap<(String, u64), Vec<u8>> = HashMap::new();
    while let Some(m) = r.next_message() {
        let m = m.unwrap();
        if channels.contains_key(&m.channel.topic) {
            let t = m.log_time.as_nanos() as u64;
            recorded.insert((m.channel.topic.clone(), t), m.data);
        }
    }
    for (topic, t, payload) in &live {
        let rec = recorded
            .get(&(topic.clone(), *t))
            .unwrap_or_else(|| panic!("{topic} at {t}: not in run.mcap"));
        assert!(rec == payload, "{topic} at {t}: live and recorded differ");
    }
}
