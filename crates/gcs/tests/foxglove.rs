//! The Foxglove stream with a real WebSocket client speaking ws-protocol v1: serverInfo and
//! advertise on connection, subscribe / unsubscribe, Message Data frames, the access rules,
//! and a slow client that gets the newest message per channel, never a backlog.
#![allow(clippy::unwrap_used)]
mod common;

use std::time::{Duration, Instant};

use common::{json, next, Ws};
use futures_util::SinkExt;
use lidarnav_gcs::foxglove_wire::parse_message_data;
use lidarnav_gcs::{FoxgloveChannel, FoxgloveConfig, FoxgloveHandle, FoxgloveServer, GcsError};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

const TOKEN: &str = "fox-token-0123456789abcdef";

fn channel(topic: &str, schema_name: &str) -> FoxgloveChannel {
    FoxgloveChannel {
        topic: topic.into(),
        encoding: "json".into(),
        schema_name: schema_name.into(),
        schema: format!(r#"{{"title":"{schema_name}","type":"object"}}"#),
        schema_encoding: Some("jsonschema".into()),
    }
}

fn config() -> FoxgloveConfig {
    FoxgloveConfig {
        addr: "127.0.0.1:0".parse().unwrap(),
        allow_remote: false,
        token: Some(TOKEN.into()),
        name: "test".into(),
        channels: vec![
            channel("/lidarnav/pose", "foxglove.PoseInFrame"),
            channel("/lidarnav/map", "foxglove.PointCloud"),
        ],
    }
}

/// Connects offering `protocols`; the negotiated one, or the HTTP status of the refusal.
async fn connect(
    h: &FoxgloveHandle,
    query: &str,
    protocols: &str,
    host: Option<&str>,
) -> Result<(Ws, String), u16> {
    let mut req = format!("ws://{}/{query}", h.addr())
        .into_client_request()
        .unwrap();
    if !protocols.is_empty() {
        req.headers_mut()
            .insert("sec-websocket-protocol", protocols.parse().unwrap());
    }
    if let Some(host) = host {
        req.headers_mut().insert("host", host.parse().unwrap());
    }
    match tokio_tungstenite::connect_async(req).await {
        Ok((s, resp)) => {
            let p = resp
                .headers()
                .get("sec-websocket-protocol")
                .map(|v| v.to_str().unwrap().to_string())
                .unwrap_or_default();
            Ok((s, p))
        }
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => Err(r.status().as_u16()),
        Err(e) => panic!("websocket: {e}"),
    }
}

async fn connected(h: &FoxgloveHandle) -> Ws {
    connect(h, &format!("?token={TOKEN}"), "foxglove.websocket.v1", None)
        .await
        .unwrap()
        .0
}

async fn send(ws: &mut Ws, v: serde_json::Value) {
    ws.send(Message::Text(v.to_string().into())).await.unwrap();
}

async fn until(what: &str, f: impl Fn() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < Duration::from_secs(10), "{what}: never");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

fn data(m: &Message) -> (u32, u64, Vec<u8>) {
    let Message::Binary(b) = m else {
        panic!("expected a binary frame, got {m:?}")
    };
    let (id, t, p) = parse_message_data(b).expect("a Message Data frame");
    (id, t, p.to_vec())
}

#[tokio::test]
async fn advertises_streams_what_is_subscribed_and_stops_on_unsubscribe() {
    let h = FoxgloveServer::start(config()).unwrap();
    let (pose, map) = (
        h.channel("/lidarnav/pose").unwrap(),
        h.channel("/lidarnav/map").unwrap(),
    );
    let (mut ws, proto) = connect(
        &h,
        &format!("?token={TOKEN}"),
        "foxglove.websocket.v1",
        None,
    )
    .await
    .unwrap();
    assert_eq!(proto, "foxglove.websocket.v1");
    let info = json(&next(&mut ws).await);
    assert_eq!(info["op"], "serverInfo");
    assert_eq!(info["name"], "test");
    assert_eq!(info["capabilities"], serde_json::json!([]));
    let ad = json(&next(&mut ws).await);
    assert_eq!(ad["op"], "advertise");
    let chans = ad["channels"].as_array().unwrap();
    assert_eq!(chans.len(), 2);
    assert_eq!(chans[0]["id"], 1);
    assert_eq!(chans[0]["topic"], "/lidarnav/pose");
    assert_eq!(chans[0]["encoding"], "json");
    assert_eq!(chans[0]["schemaName"], "foxglove.PoseInFrame");
    assert_eq!(chans[0]["schemaEncoding"], "jsonschema");
    assert_eq!(
        chans[1]["schema"],
        r#"{"title":"foxglove.PointCloud","type":"object"}"#
    );

    // nothing is sent before a subscription, and nobody wants anything
    assert!(!h.wanted(pose) && !h.wanted(map));
    send(
        &mut ws,
        serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": 1}]}),
    )
    .await;
    until("subscribed", || h.wanted(pose)).await;
    assert!(!h.wanted(map));
    h.publish(map, 5, b"{\"map\":1}".to_vec());
    h.publish(pose, 1_700_000_000_123_456_789, b"{\"x\":1}".to_vec());
    let (id, t, payload) = data(&next(&mut ws).await);
    assert_eq!(
        (id, t, payload.as_slice()),
        (7, 1_700_000_000_123_456_789, b"{\"x\":1}".as_slice())
    );

    // both channels: each frame carries its own subscription id (log-time order holds only
    // within one wake-up of the writer: the first publish may be sent before the second)
    send(
        &mut ws,
        serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 8, "channelId": 2}]}),
    )
    .await;
    until("subscribed to the map", || h.wanted(map)).await;
    h.publish(map, 20, b"m".to_vec());
    h.publish(pose, 10, b"p".to_vec());
    let a = data(&next(&mut ws).await);
    let b = data(&next(&mut ws).await);
    let mut got = [(a.0, a.1), (b.0, b.1)];
    got.sort();
    assert_eq!(got, [(7, 10), (8, 20)]);

    // unsubscribed: no longer sent
    send(
        &mut ws,
        serde_json::json!({"op": "unsubscribe", "subscriptionIds": [7]}),
    )
    .await;
    until("unsubscribed", || !h.wanted(pose)).await;
    h.publish(pose, 30, b"p".to_vec());
    h.publish(map, 40, b"m".to_vec());
    let c = data(&next(&mut ws).await);
    assert_eq!((c.0, c.1), (8, 40), "only the map is still subscribed");
    // the server counts a frame once its write has completed, which may be just after the
    // client has read it: wait for the count, then it must be exactly the four frames read
    until("four frames counted", || h.stats().frames_sent >= 4).await;
    let s = h.stats();
    assert_eq!((s.clients, s.subscriptions), (1, 1));
    assert_eq!(s.frames_sent, 4);
}

#[tokio::test]
async fn the_sdk_subprotocol_name_is_accepted_too() {
    let h = FoxgloveServer::start(config()).unwrap();
    let (mut ws, proto) = connect(
        &h,
        &format!("?token={TOKEN}"),
        "foxglove.sdk.v1.1, foxglove.sdk.v1",
        None,
    )
    .await
    .unwrap();
    assert_eq!(proto, "foxglove.sdk.v1");
    assert_eq!(json(&next(&mut ws).await)["op"], "serverInfo");
}

#[tokio::test]
async fn access_rules() {
    let h = FoxgloveServer::start(config()).unwrap();
    let proto = "foxglove.websocket.v1";
    assert_eq!(connect(&h, "", proto, None).await.err(), Some(401));
    assert_eq!(
        connect(&h, "?token=wrong", proto, None).await.err(),
        Some(401)
    );
    // a client that does not speak the protocol
    let q = format!("?token={TOKEN}");
    assert_eq!(connect(&h, &q, "", None).await.err(), Some(400));
    assert_eq!(connect(&h, &q, "chat", None).await.err(), Some(400));
    // DNS rebinding: a foreign Host on a loopback server
    assert_eq!(
        connect(&h, &q, proto, Some("evil.example:80")).await.err(),
        Some(403)
    );
    // other addresses need the explicit permission; tokens are checked
    let remote = FoxgloveConfig {
        addr: "0.0.0.0:0".parse().unwrap(),
        ..config()
    };
    assert!(matches!(
        FoxgloveServer::start(remote),
        Err(GcsError::FoxgloveRemoteNotAllowed(_))
    ));
    let bad = FoxgloveConfig {
        token: Some("short".into()),
        ..config()
    };
    assert!(matches!(
        FoxgloveServer::start(bad),
        Err(GcsError::BadToken)
    ));
    // a generated token is 128 bits of hex, in the URL
    let g = FoxgloveServer::start(FoxgloveConfig {
        token: None,
        ..config()
    })
    .unwrap();
    assert_eq!(g.token().len(), 32);
    assert_eq!(g.url(), format!("ws://{}/?token={}", g.addr(), g.token()));
}

#[tokio::test]
async fn bad_requests_get_a_status_and_the_connection_stays() {
    let h = FoxgloveServer::start(config()).unwrap();
    let mut ws = connected(&h).await;
    next(&mut ws).await; // serverInfo
    next(&mut ws).await; // advertise
    for (req, level, needle) in [
        (
            serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 99}]}),
            1,
            "no channel 99",
        ),
        (serde_json::json!({"op": "launch"}), 2, "unknown op"),
        (
            serde_json::json!({"op": "setParameters", "parameters": []}),
            1,
            "not supported",
        ),
        (
            serde_json::json!({"op": "unsubscribe", "subscriptionIds": [5]}),
            1,
            "no such subscription",
        ),
    ] {
        send(&mut ws, req.clone()).await;
        let s = json(&next(&mut ws).await);
        assert_eq!(s["op"], "status", "{req}");
        assert_eq!(s["level"], level, "{req}: {s}");
        assert!(
            s["message"].as_str().unwrap().contains(needle),
            "{req}: {s}"
        );
    }
    send(
        &mut ws,
        serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 1}, {"id": 1, "channelId": 2}]}),
    )
    .await;
    let s = json(&next(&mut ws).await);
    assert!(s["message"].as_str().unwrap().contains("in use"), "{s}");
    // the first subscription holds, and data flows
    let pose = h.channel("/lidarnav/pose").unwrap();
    until("subscribed", || h.wanted(pose)).await;
    h.publish(pose, 3, b"{}".to_vec());
    assert_eq!(data(&next(&mut ws).await).0, 1);
}

#[tokio::test]
async fn a_slow_client_gets_the_newest_message_never_a_backlog() {
    let h = FoxgloveServer::start(config()).unwrap();
    let pose = h.channel("/lidarnav/pose").unwrap();
    let mut ws = connected(&h).await;
    next(&mut ws).await;
    next(&mut ws).await;
    send(
        &mut ws,
        serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 3, "channelId": 1}]}),
    )
    .await;
    until("subscribed", || h.wanted(pose)).await;
    // the client reads nothing while 2000 messages of 64 kB are published (128 MB: far more
    // than the socket buffers hold); publishing never waits for it
    const N: u64 = 2000;
    let payload = vec![b'x'; 64 * 1024];
    for t in 1..=N {
        h.publish(pose, t, payload.clone());
    }
    let s = h.stats();
    assert_eq!(s.published, N);
    assert!(s.dropped > 0, "{s:?}");
    // then it reads: the log times only increase, and the last one is the newest message
    let mut last = 0;
    let mut got = 0;
    while last < N {
        let (id, t, p) = data(&next(&mut ws).await);
        assert_eq!((id, p.len()), (3, payload.len()));
        assert!(t > last, "{t} after {last}");
        last = t;
        got += 1;
    }
    // counted once the write has completed (see above)
    until("every frame read counted", || h.stats().frames_sent >= got).await;
    let s = h.stats();
    assert_eq!(s.frames_sent, got);
    assert_eq!(s.dropped + got, N, "{s:?}");
    assert!(got < N, "every message was queued: {s:?}");
}
