//! The JSON API with a real HTTP client: the flows, and the security rules.
mod common;

use common::*;
use lidarnav_gcs::{AgentStateKind, AgentStatus, Command, RoverPose, Update};
use reqwest::StatusCode;

fn running_update() -> Update {
    Update {
        t: 12.5,
        pose: Some(RoverPose {
            x: 1.0,
            y: 2.0,
            yaw: 0.5,
        }),
        speed_mps: 0.8,
        command_speed_mps: 0.75,
        true_pose: Some(RoverPose {
            x: 1.01,
            y: 2.0,
            yaw: 0.5,
        }),
        agent: AgentStatus {
            state: AgentStateKind::Driving,
            reason: None,
        },
        waypoints: vec![[5.0, 5.0], [10.0, 0.0]],
        current_waypoint: 1,
        plan: Some(vec![[1.0, 2.0], [5.0, 5.0], [10.0, 0.0]]),
        voxels_added: vec![[1, 2, 3], [4, 5, 6]],
        ..Update::default()
    }
}

#[tokio::test]
async fn state_reflects_what_the_loop_published() {
    let h = start();
    h.publish(running_update());
    let s = wait_state(&h, |s| s.updates == 1).await;
    assert_eq!(s.state, AgentStateKind::Driving);
    assert_eq!(s.pose, running_update().pose);
    assert_eq!(s.speed_mps, 0.8);
    assert_eq!(s.command_speed_mps, 0.75);
    assert_eq!(s.true_pose.map(|p| p.x), Some(1.01));
    assert_eq!(s.waypoints, vec![[5.0, 5.0], [10.0, 0.0]]);
    assert_eq!(s.current_waypoint, 1);
    assert_eq!(s.plan.len(), 3);
    assert_eq!(s.map.occupied, 2);
    // the raw JSON has the documented names
    let raw: serde_json::Value = client()
        .get(url(&h, "/api/state"))
        .bearer_auth(TOKEN)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    for key in [
        "state",
        "pose",
        "speed_mps",
        "waypoints",
        "current_waypoint",
        "plan",
        "sensors",
        "events",
    ] {
        assert!(raw.get(key).is_some(), "no {key} in {raw}");
    }
    assert_eq!(raw["state"], "driving");
    assert_eq!(raw["pose"]["yaw"], 0.5);
}

#[tokio::test]
async fn commands_reach_the_loop_in_order_and_stop_overrides() {
    let h = start();
    let c = client();
    let post = |path: &'static str| {
        c.post(url(&h, path))
            .bearer_auth(TOKEN)
            .header("origin", format!("http://{}", h.addr()))
            .send()
    };
    let r = c
        .post(url(&h, "/api/mission"))
        .bearer_auth(TOKEN)
        .json(&serde_json::json!({"waypoints": [[1.5, -2.0], [3.0, 4.0]]}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    let body: serde_json::Value = r.json().await.unwrap();
    assert_eq!(body["waypoints"], 2);
    assert_eq!(
        post("/api/pause").await.unwrap().status(),
        StatusCode::ACCEPTED
    );
    assert_eq!(
        post("/api/resume").await.unwrap().status(),
        StatusCode::ACCEPTED
    );
    assert_eq!(
        h.try_commands(),
        vec![
            Command::SetMission {
                waypoints: vec![[1.5, -2.0], [3.0, 4.0]]
            },
            Command::Pause,
            Command::Resume
        ]
    );
    assert!(h.try_commands().is_empty());
    // a stop drops what was still waiting (all older than it)
    post("/api/resume").await.unwrap();
    assert_eq!(
        post("/api/stop").await.unwrap().status(),
        StatusCode::ACCEPTED
    );
    post("/api/pause").await.unwrap();
    assert_eq!(h.try_commands(), vec![Command::Stop, Command::Pause]);
}

#[tokio::test]
async fn a_full_queue_refuses_commands_but_never_a_stop() {
    let h = start();
    let c = client();
    let mut refused = 0;
    for _ in 0..40 {
        let r = c
            .post(url(&h, "/api/pause"))
            .bearer_auth(TOKEN)
            .send()
            .await
            .unwrap();
        if r.status() == StatusCode::SERVICE_UNAVAILABLE {
            refused += 1;
        }
    }
    assert_eq!(refused, 8);
    let r = c
        .post(url(&h, "/api/stop"))
        .bearer_auth(TOKEN)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    assert_eq!(h.try_commands(), vec![Command::Stop]);
}

#[tokio::test]
async fn no_or_wrong_token_is_401() {
    let h = start();
    let c = client();
    for path in ["/api/state", "/api/stats"] {
        let r = c.get(url(&h, path)).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::UNAUTHORIZED, "{path}");
        let e: serde_json::Value = r.json().await.unwrap();
        assert!(e["error"].as_str().unwrap().contains("token"), "{e}");
    }
    for path in ["/api/mission", "/api/stop", "/api/pause", "/api/resume"] {
        let r = c
            .post(url(&h, path))
            .json(&serde_json::json!({"waypoints": [[1.0, 1.0]]}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::UNAUTHORIZED, "{path}");
        let r = c
            .post(url(&h, path))
            .bearer_auth("test-token-0123456789abcdeX")
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::UNAUTHORIZED, "{path}");
    }
    // the query parameter works as well as the header
    let r = c
        .post(url(&h, &format!("/api/pause?token={TOKEN}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    assert_eq!(h.try_commands(), vec![Command::Pause]);
    // the WebSocket too
    assert_eq!(ws(&h, None, None).await.err(), Some(401));
    assert_eq!(ws(&h, Some("nope"), None).await.err(), Some(401));
    // the page itself needs no token (it carries none of the rover's data)
    let r = c.get(url(&h, "/")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let html = r.text().await.unwrap();
    for id in [
        "data-testid=\"map-canvas\"",
        "data-testid=\"stop\"",
        "data-testid=\"pause\"",
        "data-testid=\"resume\"",
        "data-testid=\"waypoint-list\"",
        "data-testid=\"status-panel\"",
    ] {
        assert!(html.contains(id), "{id}");
    }
    let js = c.get(url(&h, "/app.js")).send().await.unwrap();
    assert!(js.headers()["content-type"]
        .to_str()
        .unwrap()
        .starts_with("text/javascript"));
}

#[tokio::test]
async fn foreign_origin_is_403_on_loopback_too() {
    let h = start();
    let c = client();
    for origin in ["http://evil.example", "null", "http://127.0.0.1:1"] {
        for path in ["/api/stop", "/api/pause", "/api/resume", "/api/mission"] {
            let r = c
                .post(url(&h, path))
                .bearer_auth(TOKEN)
                .header("origin", origin)
                .json(&serde_json::json!({"waypoints": [[1.0, 1.0]]}))
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), StatusCode::FORBIDDEN, "{origin} {path}");
        }
        assert_eq!(
            ws(&h, Some(TOKEN), Some(origin)).await.err(),
            Some(403),
            "{origin}"
        );
    }
    assert!(h.try_commands().is_empty());
    // a rebound name (DNS rebinding) is refused by its Host
    let r = c
        .post(url(&h, "/api/stop"))
        .bearer_auth(TOKEN)
        .header("host", format!("evil.example:{}", h.addr().port()))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    assert!(h.try_commands().is_empty());
    // the page's own origin, by address or by name, is fine
    for origin in [
        format!("http://{}", h.addr()),
        format!("http://localhost:{}", h.addr().port()),
    ] {
        let r = c
            .post(url(&h, "/api/pause"))
            .bearer_auth(TOKEN)
            .header("origin", &origin)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::ACCEPTED, "{origin}");
        assert!(ws(&h, Some(TOKEN), Some(&origin)).await.is_ok());
    }
}

#[tokio::test]
async fn bad_missions_get_a_clear_error_and_change_nothing() {
    let h = start();
    h.publish(running_update());
    let before = wait_state(&h, |s| s.updates == 1).await;
    let c = client();
    let big = format!(
        "{{\"waypoints\": [{}]}}",
        vec!["[1.0, 1.0]"; 1000].join(",")
    );
    let eleven = serde_json::json!({"waypoints": vec![[1.0, 1.0]; 11]}).to_string();
    let cases: Vec<(String, u16, &str)> = vec![
        (big, 413, "larger than 4096 bytes"),
        (
            "{\"waypoints\": [[1, 2]".into(),
            400,
            "expected {\"waypoints\"",
        ),
        ("not json".into(), 400, "expected"),
        ("{\"waypoints\": [[1, 2, 3]]}".into(), 400, "expected"),
        ("{\"waypoints\": [[1, \"a\"]]}".into(), 400, "expected"),
        ("{\"waypoints\": [[1e999, 2]]}".into(), 400, "expected"),
        (
            "{\"waypoints\": [[1, 2]], \"go\": true}".into(),
            400,
            "unknown field",
        ),
        ("{\"waypoints\": []}".into(), 422, "no waypoints"),
        (eleven, 422, "at most 10"),
        (
            "{\"waypoints\": [[1, 2], [60, 0]]}".into(),
            422,
            "waypoint 1 (60, 0) is outside",
        ),
    ];
    for (body, status, msg) in cases {
        let r = c
            .post(url(&h, "/api/mission"))
            .bearer_auth(TOKEN)
            .header("content-type", "application/json")
            .body(body.clone())
            .send()
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), status, "{body:.60}");
        let e: serde_json::Value = r.json().await.unwrap();
        let text = e["error"].as_str().unwrap_or_default();
        assert!(text.contains(msg), "{body:.60}: {text}");
    }
    assert!(
        h.try_commands().is_empty(),
        "a refused mission reached the loop"
    );
    let after = state(&h).await;
    assert_eq!(after.waypoints, before.waypoints);
    assert_eq!(after.current_waypoint, before.current_waypoint);
    // the server is still fine
    let r = c
        .post(url(&h, "/api/mission"))
        .bearer_auth(TOKEN)
        .json(&serde_json::json!({"waypoints": [[1.0, 1.0]]}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
}

#[tokio::test]
async fn remote_addresses_need_the_flag() {
    let cfg = lidarnav_gcs::GcsConfig {
        addr: "0.0.0.0:0".parse().unwrap(),
        ..config()
    };
    let e = lidarnav_gcs::GcsServer::start(cfg).err().unwrap();
    assert!(e.to_string().contains("not a loopback address"), "{e}");
}

#[tokio::test]
async fn a_generated_token_is_printed_in_the_url() {
    let h = lidarnav_gcs::GcsServer::start(lidarnav_gcs::GcsConfig {
        token: None,
        ..config()
    })
    .unwrap();
    assert_eq!(h.token().len(), 32);
    assert!(h.url().ends_with(&format!("/?token={}", h.token())));
    let r = client()
        .get(url(&h, "/api/state"))
        .bearer_auth(h.token())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
}
