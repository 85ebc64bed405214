//! Shared helpers of the integration tests: a server on a free loopback port and clients.
#![allow(dead_code, clippy::unwrap_used)]
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use lidarnav_gcs::{GcsConfig, GcsHandle, GcsServer, StateView};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

pub const TOKEN: &str = "test-token-0123456789abcdef";

pub fn config() -> GcsConfig {
    GcsConfig {
        addr: "127.0.0.1:0".parse().unwrap(),
        token: Some(TOKEN.into()),
        area: [[-50.0, -50.0], [50.0, 50.0]],
        max_waypoints: 10,
        max_body_bytes: 4096,
        stream_hz: 50.0,
        ..GcsConfig::default()
    }
}

pub fn start() -> GcsHandle {
    GcsServer::start(config()).unwrap()
}

pub fn url(h: &GcsHandle, path: &str) -> String {
    format!("http://{}{}", h.addr(), path)
}

pub fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .timeout(Duration::from_secs(10))
        .build()
        .unwrap()
}

pub async fn state(h: &GcsHandle) -> StateView {
    client()
        .get(url(h, "/api/state"))
        .bearer_auth(TOKEN)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap()
}

/// Polls the state until `f` holds (the server applies updates at its stream rate).
pub async fn wait_state(h: &GcsHandle, f: impl Fn(&StateView) -> bool) -> StateView {
    let t0 = Instant::now();
    loop {
        let s = state(h).await;
        if f(&s) {
            return s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "state never matched: {s:?}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

pub type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Opens the WebSocket with the token in the query and an optional `Origin`.
pub async fn ws(h: &GcsHandle, token: Option<&str>, origin: Option<&str>) -> Result<Ws, u16> {
    let q = token.map(|t| format!("?token={t}")).unwrap_or_default();
    let mut req = format!("ws://{}/ws{q}", h.addr())
        .into_client_request()
        .unwrap();
    if let Some(o) = origin {
        req.headers_mut().insert("origin", o.parse().unwrap());
    }
    match tokio_tungstenite::connect_async(req).await {
        Ok((s, _)) => Ok(s),
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => Err(r.status().as_u16()),
        Err(e) => panic!("websocket: {e}"),
    }
}

/// The next data frame, within 10 s.
pub async fn next(ws: &mut Ws) -> Message {
    loop {
        let m = tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .expect("no frame within 10 s")
            .expect("stream ended")
            .expect("websocket error");
        if matches!(m, Message::Text(_) | Message::Binary(_)) {
            return m;
        }
    }
}

pub fn json(m: &Message) -> serde_json::Value {
    match m {
        Message::Text(t) => serde_json::from_str(t).unwrap(),
        other => panic!("expected a JSON frame, got {other:?}"),
    }
}
