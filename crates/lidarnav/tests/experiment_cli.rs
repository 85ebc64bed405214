//! `lidarnav experiment prepared` end to end through the binary: the survey recorded in parts,
//! the map built from those recordings before the drive, the mission driven through it, and
//! every output file — run.mcap with the Foxglove channels that make it replay in Foxglove.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_record::McapReader;
use std::collections::BTreeMap;
use std::process::Command;

const SCENE: &str = r#"
name = "one box"
description = "a 1 m box between the start and the goal"
[area]
min = [-1.0, -3.0]
max = [11.0, 3.0]
[[objects]]
name = "box"
reflectivity = 60
[objects.shape]
kind = "box"
center = [5.0, 0.0]
size = [1.0, 1.0, 1.0]
yaw_deg = 20.0
bottom = 0.0
[mission]
start = [0.5, 0.0, 0.0]
waypoints = [[10.0, 0.0]]
speed_mps = 1.0
"#;

#[test]
fn prepared_experiment_maps_first_then_drives_around() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let out = dir.path().join("out");
    let st = Command::new(env!("CARGO_BIN_EXE_lidarnav"))
        .args(["--json", "experiment", "prepared"])
        .arg(&scene)
        .args([
            "--parts",
            "2",
            "--survey-time",
            "4.5",
            "--max-time",
            "60",
            "--seed",
            "2",
        ])
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let m: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(m["success"], true, "{m:#}");
    assert_eq!(m["collisions"], 0);
    for f in [
        "metrics.json",
        "map.bt",
        "prepared-map.bt",
        "cloud.las",
        "run.mcap",
        "figure.png",
        "survey/part-1.mcap",
        "survey/part-2.mcap",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // the map built before the drive already holds the box: an occupied voxel inside it
    let bt = std::fs::read(out.join("prepared-map.bt")).unwrap();
    let tree = lidarnav_octree::OcTree::read_bt(bt.as_slice()).unwrap();
    let mut on_box = 0;
    for i in 0..15 {
        for j in 0..15 {
            for k in 0..5 {
                let p = [
                    4.3 + 0.1 * i as f32,
                    -0.7 + 0.1 * j as f32,
                    0.1 + 0.2 * k as f32,
                ];
                if tree.is_occupied_at(p) == Some(true) {
                    on_box += 1;
                }
            }
        }
    }
    assert!(
        on_box > 10,
        "the survey's map shows {on_box} occupied voxels on the box"
    );
    // run.mcap: the sensor bytes plus the Foxglove channels
    let mut r = McapReader::open(out.join("run.mcap")).unwrap();
    let mut n: BTreeMap<String, u64> = BTreeMap::new();
    let mut first_plan: Option<Vec<[f64; 2]>> = None;
    while let Some(msg) = r.next_message() {
        let msg = msg.unwrap();
        *n.entry(msg.channel.topic.clone()).or_default() += 1;
        if msg.channel.topic == "/lidarnav/plan" && first_plan.is_none() {
            let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
            first_plan = Some(
                v["poses"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|p| {
                        [
                            p["position"]["x"].as_f64().unwrap(),
                            p["position"]["y"].as_f64().unwrap(),
                        ]
                    })
                    .collect(),
            );
        }
    }
    // the first plan, made in the survey's map before the rover moved, already goes around
    // the box (an on-the-fly run's first plan is the straight line through it): every point
    // of it stays farther from the box centre than the box's half diagonal (0.71 m) plus the
    // vehicle's half width
    let plan = first_plan.expect("no plan recorded");
    let mut closest = f64::INFINITY;
    for w in plan.windows(2) {
        for k in 0..=50 {
            let f = k as f64 / 50.0;
            let (x, y) = (
                w[0][0] + f * (w[1][0] - w[0][0]),
                w[0][1] + f * (w[1][1] - w[0][1]),
            );
            closest = closest.min((x - 5.0).hypot(y));
        }
    }
    assert!(
        closest > 0.86,
        "the first plan passes {closest:.2} m from the box centre"
    );
    let schemas: BTreeMap<String, String> = r
        .channels()
        .map(|c| {
            let name = c.schema.as_ref().map(|s| s.0.clone()).unwrap_or_default();
            (c.topic.clone(), name)
        })
        .collect();
    for (topic, schema) in [
        ("/lidarnav/pose", "foxglove.PoseInFrame"),
        ("/lidarnav/true_pose", "foxglove.PoseInFrame"),
        ("/tf", "foxglove.FrameTransform"),
        ("/lidarnav/plan", "foxglove.PosesInFrame"),
        ("/lidarnav/points", "foxglove.PointCloud"),
        ("/lidarnav/map", "foxglove.PointCloud"),
    ] {
        assert_eq!(
            schemas.get(topic).map(String::as_str),
            Some(schema),
            "{topic}"
        );
        assert!(n.get(topic).copied().unwrap_or(0) > 0, "{topic} empty");
    }
    for raw in ["/vlp16/data", "/imu/mip", "/gnss/sbp"] {
        assert!(n.get(raw).copied().unwrap_or(0) > 100, "{raw}: {n:?}");
    }
}
