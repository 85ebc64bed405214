//! The WebSocket stream with a real client: a snapshot, then deltas; a slow client gets
//! coalesced frames, never a backlog, and catches up to the exact map.
mod common;

use std::collections::HashSet;
use std::time::{Duration, Instant};

use common::*;
use lidarnav_gcs::wire::{decode_points_frame, decode_voxel_frame};
use lidarnav_gcs::{RoverPose, Update};
use tokio_tungstenite::tungstenite::Message;

fn pose(x: f64) -> Option<RoverPose> {
    Some(RoverPose {
        x,
        y: 0.0,
        yaw: 0.0,
    })
}

/// Applies a voxel frame to a client's copy of the map.
fn apply(map: &mut HashSet<[i16; 3]>, m: &Message) -> bool {
    let Message::Binary(b) = m else { return false };
    let Some(f) = decode_voxel_frame(b) else {
        return false;
    };
    if f.op == 0 {
        map.clear();
    }
    map.extend(f.added);
    for k in f.removed {
        map.remove(&k);
    }
    true
}

#[tokio::test]
async fn snapshot_then_deltas() {
    let h = start();
    h.publish(Update {
        pose: pose(1.0),
        waypoints: vec![[3.0, 4.0]],
        plan: Some(vec![[1.0, 0.0], [3.0, 4.0]]),
        voxels_added: vec![[1, 1, 1], [2, 2, 2]],
        points: Some(vec![[1.0, 2.0, 0.5], [-3.0, 4.25, 1.0]]),
        ..Update::default()
    });
    wait_state(&h, |s| s.updates == 1).await;
    let mut ws = ws(&h, Some(TOKEN), Some(&format!("http://{}", h.addr())))
        .await
        .unwrap();
    // 1. the snapshot: state with config, plan and trail, the whole map, the points
    let snap = json(&next(&mut ws).await);
    assert_eq!(snap["type"], "snapshot");
    assert_eq!(snap["pose"]["x"], 1.0);
    assert_eq!(snap["waypoints"], serde_json::json!([[3.0, 4.0]]));
    assert_eq!(snap["plan"], serde_json::json!([[1.0, 0.0], [3.0, 4.0]]));
    assert_eq!(snap["config"]["voxel_size_m"], 0.1);
    assert_eq!(snap["trail"].as_array().map(Vec::len), Some(1));
    let mut map = HashSet::new();
    let m = next(&mut ws).await;
    let Message::Binary(b) = &m else {
        panic!("{m:?}")
    };
    assert_eq!(
        decode_voxel_frame(b).map(|f| f.op),
        Some(0),
        "a reset frame"
    );
    assert!(apply(&mut map, &m));
    assert_eq!(map, HashSet::from([[1, 1, 1], [2, 2, 2]]));
    let Message::Binary(b) = next(&mut ws).await else {
        panic!()
    };
    let pts = decode_points_frame(&b).unwrap();
    assert_eq!(pts.len(), 2);
    assert!((pts[1][1] - 4.25).abs() < 0.006);

    // 2. deltas: only what changed, the plan only when it changed
    h.publish(Update {
        pose: pose(2.0),
        waypoints: vec![[3.0, 4.0]],
        voxels_added: vec![[3, 3, 3]],
        voxels_removed: vec![[1, 1, 1]],
        ..Update::default()
    });
    let d = json(&next(&mut ws).await);
    assert_eq!(d["type"], "delta");
    assert_eq!(d["pose"]["x"], 2.0);
    assert!(d.get("plan").is_none(), "unchanged plan resent: {d}");
    assert!(d.get("config").is_none() && d.get("trail").is_none());
    let m = next(&mut ws).await;
    let Message::Binary(b) = &m else {
        panic!("{m:?}")
    };
    let f = decode_voxel_frame(b).unwrap();
    assert_eq!(
        (f.op, f.added, f.removed),
        (1, vec![[3, 3, 3]], vec![[1, 1, 1]])
    );
    apply(&mut map, &m);
    assert_eq!(map, HashSet::from([[2, 2, 2], [3, 3, 3]]));

    // 3. a reconnecting page gets the map as it is now
    drop(ws);
    let mut ws2 = common::ws(&h, Some(TOKEN), None).await.unwrap();
    let snap = json(&next(&mut ws2).await);
    assert_eq!(snap["type"], "snapshot");
    assert_eq!(snap["occupied"], 2);
    let mut map2 = HashSet::new();
    assert!(apply(&mut map2, &next(&mut ws2).await));
    assert_eq!(map2, map);
}

#[tokio::test]
async fn a_slow_client_is_coalesced_and_catches_up_exactly() {
    let h = start();
    let origin = format!("http://{}", h.addr());
    let mut slow = ws(&h, Some(TOKEN), Some(&origin)).await.unwrap();
    let mut fast = ws(&h, Some(TOKEN), Some(&origin)).await.unwrap();
    // the fast client reads all the time, on its own task
    let fast_task = tokio::spawn(async move {
        let mut map = HashSet::new();
        let mut frames = 0usize;
        let mut last_x = 0.0;
        while let Ok(Some(Ok(m))) = tokio::time::timeout(
            Duration::from_secs(3),
            futures_util::StreamExt::next(&mut fast),
        )
        .await
        {
            frames += 1;
            if let Message::Text(t) = &m {
                let v: serde_json::Value = serde_json::from_str(t).unwrap();
                last_x = v["pose"]["x"].as_f64().unwrap_or(last_x);
            }
            apply(&mut map, &m);
        }
        (map, frames, last_x)
    });
    // the loop publishes a lot while the slow client reads nothing: 9 MB of voxel changes
    // (more than the socket buffers hold), with some voxels removed again
    let mut truth = HashSet::new();
    let rounds = 60;
    for r in 0..rounds {
        let added: Vec<[i32; 3]> = (0..25_000).map(|n| [r, n / 200, n % 200]).collect();
        let removed: Vec<[i32; 3]> = if r > 0 {
            (0..500).map(|n| [r - 1, n / 200, n % 200]).collect()
        } else {
            vec![]
        };
        for k in &added {
            truth.insert([k[0] as i16, k[1] as i16, k[2] as i16]);
        }
        for k in &removed {
            truth.remove(&[k[0] as i16, k[1] as i16, k[2] as i16]);
        }
        h.publish(Update {
            pose: pose(f64::from(r)),
            voxels_added: added,
            voxels_removed: removed,
            points: Some((0..3000).map(|n| [n as f32 * 0.01, 0.0, 0.0]).collect()),
            ..Update::default()
        });
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    let final_state = wait_state(&h, |s| s.updates == rounds as u64).await;
    assert_eq!(final_state.map.occupied, truth.len());
    // now the slow client reads: it must reach the exact map and the last pose
    let t0 = Instant::now();
    let mut map = HashSet::new();
    let mut frames = 0usize;
    let mut last_x = -1.0;
    while map != truth || last_x != f64::from(rounds - 1) {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "slow client never caught up"
        );
        let m = next(&mut slow).await;
        frames += 1;
        if let Message::Text(t) = &m {
            let v: serde_json::Value = serde_json::from_str(t).unwrap();
            last_x = v["pose"]["x"].as_f64().unwrap_or(last_x);
        }
        apply(&mut map, &m);
    }
    let stats = h.stats();
    assert!(stats.coalesced > 0, "{stats:?}");
    // at most three frames per step would be sent to a client that keeps up; the slow one got
    // fewer because its pending changes were merged
    assert!(
        frames < 3 * rounds as usize,
        "{frames} frames: nothing was coalesced"
    );
    let (fast_map, fast_frames, fast_x) = fast_task.await.unwrap();
    assert_eq!(fast_map, truth);
    assert_eq!(fast_x, f64::from(rounds - 1));
    assert!(fast_frames > 0);
}

#[tokio::test]
async fn the_page_never_stalls_publish() {
    // a client that connects and never reads, and the server keeps serving others
    let h = start();
    let _stuck = ws(&h, Some(TOKEN), None).await.unwrap();
    for r in 0..200 {
        h.publish(Update {
            pose: pose(f64::from(r)),
            voxels_added: (0..2000).map(|n| [r, n, 0]).collect(),
            ..Update::default()
        });
    }
    let s = wait_state(&h, |s| s.updates == 200).await;
    assert_eq!(s.pose, pose(199.0));
    let mut other = ws(&h, Some(TOKEN), None).await.unwrap();
    assert_eq!(json(&next(&mut other).await)["type"], "snapshot");
}
