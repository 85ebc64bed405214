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
        "cloud.laz",
        "run.mcap",
        "figure.png",
        "survey/part-1.mcap",
        "survey/part-2.mcap",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // the cloud is LAZ by default, and reads back with its attributes
    let cloud = lidarnav_cloudio::read_cloud(out.join("cloud.laz")).unwrap();
    assert!(cloud.points.len() > 10_000, "{} points", cloud.points.len());
    assert!(cloud.has_intensity && cloud.has_ring && cloud.has_time);
    assert!(!out.join("cloud.las").exists());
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

#[test]
fn the_cloud_can_be_las_and_thinned_by_voxels() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let st = Command::new(env!("CARGO_BIN_EXE_lidarnav"))
            .args(["--json", "experiment", "on-the-fly"])
            .arg(&scene)
            .args(["--max-time", "3", "--no-recording"])
            .args(extra)
            .arg("-o")
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        out
    };
    let full = run("full", &["--cloud", "las"]);
    let thin = run("thin", &["--cloud", "las", "--cloud-voxel", "0.2"]);
    let none = run("none", &["--cloud", "none"]);
    let a = lidarnav_cloudio::read_cloud(full.join("cloud.las")).unwrap();
    let b = lidarnav_cloudio::read_cloud(thin.join("cloud.las")).unwrap();
    assert!(!full.join("cloud.laz").exists() && !none.join("cloud.laz").exists());
    assert!(!none.join("cloud.las").exists());
    assert!(
        b.points.len() * 3 < a.points.len(),
        "{} of {}",
        b.points.len(),
        a.points.len()
    );
    // at most one point per 0.2 m voxel (judged on the points more than the file's 1 mm
    // rounding away from a voxel face, which may move a point into its neighbour)
    let mut keys = std::collections::HashSet::new();
    for p in &b.points {
        let f = [p.x, p.y, p.z].map(|v| f64::from(v) / 0.2);
        if f.iter()
            .any(|v| (v - v.floor()) < 0.006 || (v - v.floor()) > 0.994)
        {
            continue;
        }
        let k = f.map(|v| v.floor() as i64);
        assert!(keys.insert(k), "two points in voxel {k:?}");
    }
    assert!(
        keys.len() * 2 > b.points.len(),
        "{} of {} judged",
        keys.len(),
        b.points.len()
    );
}
