//! The live stream for Foxglove: a Foxglove WebSocket protocol server (ws-protocol v1, see
//! [`crate::foxglove_wire`]) on its own thread, serving fixed channels that the control loop
//! publishes on.
//!
//! Back-pressure: **the newest message per channel, never a queue.** Each client holds at most
//! one unsent message per subscribed channel; a newer one replaces it (counted as dropped), so
//! a slow client gets fewer frames, never older ones, and memory is bounded by the number of
//! channels. `publish` only takes a short lock and returns: the control loop never waits for
//! a client.
use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Request, State};
use axum::http::StatusCode;
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use futures_util::{SinkExt, StreamExt};
use serde::Serialize;
use tokio::sync::{oneshot, Notify};

use crate::config::{generate_token, token_is_well_formed, Access, GcsError};
use crate::foxglove_wire::{
    message_data, parse_client, ChannelAd, ClientMessage, ServerMessage, StatusLevel, Subscription,
    SUBPROTOCOLS,
};
use crate::server::{check_access, error};

/// A client that cannot take one frame within this long is disconnected.
const SEND_TIMEOUT: Duration = Duration::from_secs(20);
/// Largest text frame a client may send, bytes.
const MAX_CLIENT_MESSAGE: usize = 64 * 1024;
/// Status messages waiting for a client at most (more are dropped: a client that floods us
/// with bad requests gets the first answers only).
const MAX_PENDING_STATUS: usize = 16;

/// A channel the server offers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FoxgloveChannel {
    pub topic: String,
    /// Message encoding (`json`).
    pub encoding: String,
    /// E.g. `foxglove.PoseInFrame`.
    pub schema_name: String,
    pub schema: String,
    /// E.g. `jsonschema`.
    pub schema_encoding: Option<String>,
}

/// How the Foxglove stream serves.
#[derive(Clone, Debug)]
pub struct FoxgloveConfig {
    /// Where to listen (port 0 picks a free one).
    pub addr: SocketAddr,
    /// Needed to listen on anything but loopback.
    pub allow_remote: bool,
    /// The token a client must give (`?token=…` in the URL, or `Authorization: Bearer …`);
    /// generated when `None`.
    pub token: Option<String>,
    /// The server's name in `serverInfo`.
    pub name: String,
    /// The channels, advertised to every client on connection (ids 1, 2, … in this order).
    pub channels: Vec<FoxgloveChannel>,
}

/// A channel's handle for [`FoxgloveHandle::publish`] (its advertised id).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ChannelId(pub u32);

/// Counters of the stream.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct FoxgloveStats {
    /// Clients connected now.
    pub clients: u64,
    /// Their subscriptions now.
    pub subscriptions: u64,
    /// Messages the loop published.
    pub published: u64,
    /// Message Data frames sent.
    pub frames_sent: u64,
    /// Bytes of Message Data frames sent (header and payload).
    pub bytes_sent: u64,
    /// Messages replaced by a newer one on the same channel before a client could take them.
    pub dropped: u64,
}

struct Pending {
    log_time: u64,
    data: Arc<[u8]>,
}

#[derive(Default)]
struct Client {
    /// subscription id → channel id
    subs: HashMap<u32, u32>,
    /// channel id → subscription id
    by_channel: HashMap<u32, u32>,
    /// channel id → the newest unsent message
    pending: HashMap<u32, Pending>,
    status: Vec<String>,
    notify: Arc<Notify>,
}

struct Shared {
    access: Access,
    name: String,
    session_id: String,
    channels: Vec<ChannelAd>,
    clients: Mutex<HashMap<u64, Client>>,
    next_client: AtomicU64,
    published: AtomicU64,
    frames_sent: AtomicU64,
    bytes_sent: AtomicU64,
    dropped: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Starts Foxglove streams.
pub struct FoxgloveServer;

impl FoxgloveServer {
    /// Binds the address and serves on a thread of its own (a single-threaded tokio runtime).
    pub fn start(cfg: FoxgloveConfig) -> Result<FoxgloveHandle, GcsError> {
        if !cfg.addr.ip().is_loopback() && !cfg.allow_remote {
            return Err(GcsError::FoxgloveRemoteNotAllowed(cfg.addr));
        }
        if cfg
            .token
            .as_deref()
            .is_some_and(|t| !token_is_well_formed(t))
        {
            return Err(GcsError::BadToken);
        }
        if cfg.channels.is_empty() {
            return Err(GcsError::BadConfig(
                "a Foxglove stream without channels".into(),
            ));
        }
        let listener = std::net::TcpListener::bind(cfg.addr).map_err(|source| GcsError::Bind {
            addr: cfg.addr,
            source,
        })?;
        let addr = listener.local_addr().map_err(|source| GcsError::Bind {
            addr: cfg.addr,
            source,
        })?;
        listener
            .set_nonblocking(true)
            .map_err(|source| GcsError::Bind { addr, source })?;
        let token = cfg.token.clone().unwrap_or_else(generate_token);
        let channels = cfg
            .channels
            .iter()
            .zip(1u32..)
            .map(|(c, id)| ChannelAd {
                id,
                topic: c.topic.clone(),
                encoding: c.encoding.clone(),
                schema_name: c.schema_name.clone(),
                schema: c.schema.clone(),
                schema_encoding: c.schema_encoding.clone(),
            })
            .collect();
        let session = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_millis());
        let shared = Arc::new(Shared {
            access: Access {
                token: token.clone(),
                loopback_port: addr.ip().is_loopback().then_some(addr.port()),
                extra_origins: Vec::new(),
            },
            name: cfg.name,
            session_id: session.to_string(),
            channels,
            clients: Mutex::new(HashMap::new()),
            next_client: AtomicU64::new(0),
            published: AtomicU64::new(0),
            frames_sent: AtomicU64::new(0),
            bytes_sent: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
        });
        let (stop_tx, stop_rx) = oneshot::channel::<()>();
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(GcsError::Thread)?;
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("foxglove".into())
            .spawn(move || {
                rt.block_on(async move {
                    let listener = match tokio::net::TcpListener::from_std(listener) {
                        Ok(l) => l,
                        Err(e) => {
                            tracing::error!("Foxglove stream: cannot listen: {e}");
                            return;
                        }
                    };
                    let app = Router::new()
                        .route("/", get(get_ws))
                        .route_layer(middleware::from_fn_with_state(s.clone(), guard))
                        .with_state(s);
                    tokio::select! {
                        r = axum::serve(listener, app) => {
                            if let Err(e) = r {
                                tracing::error!("Foxglove stream ended: {e}");
                            }
                        }
                        _ = stop_rx => {}
                    }
                });
            })
            .map_err(GcsError::Thread)?;
        Ok(FoxgloveHandle {
            shared,
            addr,
            token,
            stop: Some(stop_tx),
            thread: Some(thread),
        })
    }
}

/// The control loop's side of a running Foxglove stream. Dropping it stops the server.
pub struct FoxgloveHandle {
    shared: Arc<Shared>,
    addr: SocketAddr,
    token: String,
    stop: Option<oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl FoxgloveHandle {
    /// The id of the channel on `topic`, if it is one of the configured ones.
    pub fn channel(&self, topic: &str) -> Option<ChannelId> {
        self.shared
            .channels
            .iter()
            .find(|c| c.topic == topic)
            .map(|c| ChannelId(c.id))
    }

    /// Whether any client subscribes to the channel now (the loop may skip building a
    /// message nobody takes).
    pub fn wanted(&self, ch: ChannelId) -> bool {
        lock(&self.shared.clients)
            .values()
            .any(|c| c.by_channel.contains_key(&ch.0))
    }

    /// Hands a message (the encoded payload) to every client subscribed to the channel; for
    /// each, it replaces the message still waiting on that channel, if any.
    pub fn publish(&self, ch: ChannelId, log_time_ns: u64, payload: Vec<u8>) {
        self.shared.published.fetch_add(1, Ordering::Relaxed);
        let data: Arc<[u8]> = payload.into();
        let mut clients = lock(&self.shared.clients);
        for c in clients.values_mut() {
            if !c.by_channel.contains_key(&ch.0) {
                continue;
            }
            let p = Pending {
                log_time: log_time_ns,
                data: data.clone(),
            };
            if c.pending.insert(ch.0, p).is_some() {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
            c.notify.notify_one();
        }
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn token(&self) -> &str {
        &self.token
    }

    /// The WebSocket URL with the token, for the Foxglove app's "Foxglove WebSocket" source.
    pub fn url(&self) -> String {
        format!("ws://{}/?token={}", self.addr, self.token)
    }

    pub fn stats(&self) -> FoxgloveStats {
        let s = &self.shared;
        let clients = lock(&s.clients);
        FoxgloveStats {
            clients: clients.len() as u64,
            subscriptions: clients.values().map(|c| c.subs.len() as u64).sum(),
            published: s.published.load(Ordering::Relaxed),
            frames_sent: s.frames_sent.load(Ordering::Relaxed),
            bytes_sent: s.bytes_sent.load(Ordering::Relaxed),
            dropped: s.dropped.load(Ordering::Relaxed),
        }
    }

    /// Stops the server and waits for its thread.
    pub fn shutdown(mut self) {
        self.stop_now();
    }

    fn stop_now(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for FoxgloveHandle {
    fn drop(&mut self) {
        self.stop_now();
    }
}

/// The token (and, on loopback, the `Host`) on every upgrade. `Origin` is not checked: the
/// Foxglove app is itself a web page of another origin, and the stream takes no command.
async fn guard(State(s): State<Arc<Shared>>, req: Request, next: Next) -> Response {
    match check_access("Foxglove stream", &s.access, &req, false) {
        Ok(()) => next.run(req).await,
        Err(resp) => resp,
    }
}

async fn get_ws(State(s): State<Arc<Shared>>, ws: WebSocketUpgrade) -> Response {
    let ws = ws.protocols(SUBPROTOCOLS);
    if ws.selected_protocol().is_none() {
        return error(
            StatusCode::BAD_REQUEST,
            format!(
                "a Foxglove WebSocket client must ask for the subprotocol {}",
                SUBPROTOCOLS.join(" or ")
            ),
        );
    }
    ws.max_message_size(MAX_CLIENT_MESSAGE)
        .on_upgrade(move |socket| client_task(s, socket))
        .into_response()
}

/// Applies a client's request to its subscriptions; returns the status to send, if any.
fn handle_client_text(s: &Shared, c: &mut Client, text: &str) -> Option<String> {
    let msg = match parse_client(text) {
        Ok(m) => m,
        Err(e) => {
            return Some(
                ServerMessage::status(
                    StatusLevel::Error,
                    format!("request not understood: {}", error_text(&e)),
                )
                .to_text(),
            )
        }
    };
    let mut problems = Vec::new();
    match msg {
        ClientMessage::Subscribe(list) => {
            for Subscription { id, channel_id } in list {
                if !s.channels.iter().any(|ch| ch.id == channel_id) {
                    problems.push(format!("subscription {id}: no channel {channel_id}"));
                } else if c.subs.contains_key(&id) {
                    problems.push(format!("subscription {id}: the id is in use"));
                } else if let Some(old) = c.by_channel.get(&channel_id) {
                    problems.push(format!(
                        "subscription {id}: channel {channel_id} is subscribed already (as {old})"
                    ));
                } else {
                    c.subs.insert(id, channel_id);
                    c.by_channel.insert(channel_id, id);
                }
            }
        }
        ClientMessage::Unsubscribe(ids) => {
            for id in ids {
                match c.subs.remove(&id) {
                    Some(ch) => {
                        c.by_channel.remove(&ch);
                        c.pending.remove(&ch);
                    }
                    None => problems.push(format!("unsubscribe {id}: no such subscription")),
                }
            }
        }
        ClientMessage::Unsupported(op) => {
            problems.push(format!(
                "{op} is not supported: this server only streams its channels"
            ));
        }
    }
    (!problems.is_empty())
        .then(|| ServerMessage::status(StatusLevel::Warning, problems.join("; ")).to_text())
}

fn error_text(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        s.push_str(": ");
        s.push_str(&c.to_string());
        src = c.source();
    }
    s
}

/// One client: `serverInfo` and `advertise`, then its subscriptions' newest messages.
async fn client_task(s: Arc<Shared>, socket: WebSocket) {
    let id = s.next_client.fetch_add(1, Ordering::Relaxed);
    let notify = Arc::new(Notify::new());
    lock(&s.clients).insert(
        id,
        Client {
            notify: notify.clone(),
            ..Client::default()
        },
    );
    let (mut tx, mut rx) = socket.split();
    let hello = [
        ServerMessage::ServerInfo {
            name: &s.name,
            capabilities: Vec::new(),
            session_id: &s.session_id,
        }
        .to_text(),
        ServerMessage::Advertise {
            channels: &s.channels,
        }
        .to_text(),
    ];
    let reader = async {
        while let Some(Ok(m)) = rx.next().await {
            match m {
                Message::Text(t) => {
                    let mut clients = lock(&s.clients);
                    let Some(c) = clients.get_mut(&id) else {
                        break;
                    };
                    if let Some(status) = handle_client_text(&s, c, t.as_str()) {
                        if c.status.len() < MAX_PENDING_STATUS {
                            c.status.push(status);
                            c.notify.notify_one();
                        }
                    }
                }
                Message::Binary(_) => {
                    let mut clients = lock(&s.clients);
                    if let Some(c) = clients.get_mut(&id) {
                        if c.status.len() < MAX_PENDING_STATUS {
                            c.status.push(
                                ServerMessage::status(
                                    StatusLevel::Warning,
                                    "binary client messages are not supported (no clientPublish)",
                                )
                                .to_text(),
                            );
                            c.notify.notify_one();
                        }
                    }
                }
                Message::Close(_) => break,
                _ => {}
            }
        }
    };
    let writer = async {
        for t in hello {
            if send(&mut tx, Message::Text(t.into())).await.is_err() {
                return;
            }
        }
        loop {
            notify.notified().await;
            let (status, mut frames) = {
                let mut clients = lock(&s.clients);
                let Some(c) = clients.get_mut(&id) else {
                    return;
                };
                let status = std::mem::take(&mut c.status);
                let frames: Vec<(u32, Pending)> = c
                    .pending
                    .drain()
                    .filter_map(|(ch, p)| c.by_channel.get(&ch).map(|&sub| (sub, p)))
                    .collect();
                (status, frames)
            };
            for t in status {
                if send(&mut tx, Message::Text(t.into())).await.is_err() {
                    return;
                }
            }
            frames.sort_by_key(|(_, p)| p.log_time);
            for (sub, p) in frames {
                let f = message_data(sub, p.log_time, &p.data);
                let n = f.len() as u64;
                if send(&mut tx, Message::Binary(f.into())).await.is_err() {
                    return;
                }
                s.frames_sent.fetch_add(1, Ordering::Relaxed);
                s.bytes_sent.fetch_add(n, Ordering::Relaxed);
            }
        }
    };
    tokio::select! {
        _ = reader => {}
        _ = writer => {}
    }
    lock(&s.clients).remove(&id);
}

async fn send<S>(tx: &mut S, m: Message) -> Result<(), ()>
where
    S: futures_util::Sink<Message> + Unpin,
{
    match tokio::time::timeout(SEND_TIMEOUT, tx.send(m)).await {
        Ok(Ok(())) => Ok(()),
        _ => Err(()),
    }
}
