//! The HTTP server: the page, the JSON API and the WebSocket stream, on a thread of its own.
use std::collections::{HashMap, VecDeque};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use axum::body::Body;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Request, State};
use axum::http::{header, StatusCode, Uri};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use futures_util::{SinkExt, StreamExt};
use serde::Serialize;
use tokio::sync::{oneshot, Notify};

use crate::config::{generate_token, validate_mission, Access, GcsConfig, GcsError};
use crate::model::{ApiError, Command, MissionRequest, StateView, Update};
use crate::state::{decimate, ClientPending, Slot, World};
use crate::wire::{points_frame, voxel_frame, PageConfig, StateFrame, VOXELS_DELTA, VOXELS_RESET};

/// Commands waiting for the control loop at most (a `stop` always gets in: it replaces them).
const COMMANDS_MAX: usize = 32;
/// A client that cannot take one frame within this long is disconnected (it reconnects and
/// gets a snapshot).
const SEND_TIMEOUT: Duration = Duration::from_secs(20);

const INDEX_HTML: &str = include_str!("../assets/index.html");
const APP_JS: &str = include_str!("../assets/app.js");
const STYLE_CSS: &str = include_str!("../assets/style.css");

/// Counters of the stream, for the status and the benchmarks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct StreamStats {
    /// WebSocket clients connected now.
    pub clients: u64,
    /// Bytes sent in WebSocket frames so far (payloads).
    pub bytes_sent: u64,
    /// Frames sent so far.
    pub frames_sent: u64,
    /// Server steps whose changes were merged into a client's unsent ones (slow client).
    pub coalesced: u64,
    /// Snapshots sent (connections, and clients that fell too far behind).
    pub snapshots: u64,
    /// Updates published by the control loop.
    pub updates: u64,
}

struct Client {
    pending: ClientPending,
    notify: Arc<Notify>,
}

#[derive(Default)]
struct Hub {
    world: World,
    clients: HashMap<u64, Client>,
    next_id: u64,
}

struct Shared {
    cfg: GcsConfig,
    access: Access,
    slot: Mutex<Slot>,
    hub: Mutex<Hub>,
    commands: Mutex<VecDeque<Command>>,
    bytes_sent: AtomicU64,
    frames_sent: AtomicU64,
    snapshots: AtomicU64,
}

/// A poisoned lock only means another thread panicked while holding it; the data are plain
/// values that stay usable, and the control loop must not panic because of the server.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Starts ground stations.
pub struct GcsServer;

impl GcsServer {
    /// Binds the address and starts the server on its own thread (a single-threaded tokio
    /// runtime), so nothing it does can stall the caller.
    pub fn start(cfg: GcsConfig) -> Result<GcsHandle, GcsError> {
        cfg.validate()?;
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
        let access = Access {
            token: token.clone(),
            loopback_port: addr.ip().is_loopback().then_some(addr.port()),
            extra_origins: cfg.extra_origins.clone(),
        };
        let shared = Arc::new(Shared {
            cfg,
            access,
            slot: Mutex::new(Slot::default()),
            hub: Mutex::new(Hub::default()),
            commands: Mutex::new(VecDeque::new()),
            bytes_sent: AtomicU64::new(0),
            frames_sent: AtomicU64::new(0),
            snapshots: AtomicU64::new(0),
        });
        let (stop_tx, stop_rx) = oneshot::channel::<()>();
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(GcsError::Thread)?;
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("gcs".into())
            .spawn(move || {
                rt.block_on(async move {
                    let listener = match tokio::net::TcpListener::from_std(listener) {
                        Ok(l) => l,
                        Err(e) => {
                            tracing::error!("ground station: cannot listen: {e}");
                            return;
                        }
                    };
                    tokio::spawn(hub_task(s.clone()));
                    let app = router(s);
                    tokio::select! {
                        r = axum::serve(listener, app) => {
                            if let Err(e) = r {
                                tracing::error!("ground station server ended: {e}");
                            }
                        }
                        _ = stop_rx => {}
                    }
                });
                // dropping the runtime here cancels every connection
            })
            .map_err(GcsError::Thread)?;
        Ok(GcsHandle {
            shared,
            addr,
            token,
            stop: Some(stop_tx),
            thread: Some(thread),
        })
    }
}

/// The control loop's side of a running ground station. Dropping it stops the server.
pub struct GcsHandle {
    shared: Arc<Shared>,
    addr: SocketAddr,
    token: String,
    stop: Option<oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl GcsHandle {
    /// Hands one control cycle's news to the server: merged into a single slot under a
    /// short lock (never a growing queue, never waiting for a client).
    pub fn publish(&self, mut update: Update) {
        if let Some(p) = update.points.take() {
            update.points = Some(decimate(p, self.shared.cfg.max_points));
        }
        lock(&self.shared.slot).merge(update);
    }

    /// The operator's commands since the last call, oldest first.
    pub fn try_commands(&self) -> Vec<Command> {
        lock(&self.shared.commands).drain(..).collect()
    }

    /// The address the server listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The token every API call and the WebSocket need.
    pub fn token(&self) -> &str {
        &self.token
    }

    /// The page's address with the token, to print for the operator.
    pub fn url(&self) -> String {
        format!("http://{}/?token={}", self.addr, self.token)
    }

    pub fn stats(&self) -> StreamStats {
        stats(&self.shared)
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

impl Drop for GcsHandle {
    fn drop(&mut self) {
        self.stop_now();
    }
}

fn stats(s: &Shared) -> StreamStats {
    let hub = lock(&s.hub);
    StreamStats {
        clients: hub.clients.len() as u64,
        bytes_sent: s.bytes_sent.load(Ordering::Relaxed),
        frames_sent: s.frames_sent.load(Ordering::Relaxed),
        coalesced: hub.clients.values().map(|c| c.pending.coalesced).sum(),
        snapshots: s.snapshots.load(Ordering::Relaxed),
        updates: hub.world.updates,
    }
}

/// Moves what the loop published into the world at the stream rate and tells every client.
async fn hub_task(s: Arc<Shared>) {
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / s.cfg.stream_hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tick.tick().await;
        let slot = std::mem::take(&mut *lock(&s.slot));
        let mut hub = lock(&s.hub);
        let change = hub.world.apply(slot);
        if change.is_empty() {
            continue;
        }
        for c in hub.clients.values_mut() {
            c.pending.merge(&change);
            c.notify.notify_one();
        }
    }
}

fn router(s: Arc<Shared>) -> Router {
    let api = Router::new()
        .route("/api/state", get(get_state))
        .route("/api/stats", get(get_stats))
        .route("/api/mission", post(post_mission))
        .route("/api/stop", post(post_stop))
        .route("/api/pause", post(post_pause))
        .route("/api/resume", post(post_resume))
        .route("/ws", get(get_ws))
        .fallback(api_not_found)
        .route_layer(middleware::from_fn_with_state(s.clone(), guard));
    Router::new()
        .route(
            "/",
            get(|| async { asset("text/html; charset=utf-8", INDEX_HTML) }),
        )
        .route(
            "/index.html",
            get(|| async { asset("text/html; charset=utf-8", INDEX_HTML) }),
        )
        .route(
            "/app.js",
            get(|| async { asset("text/javascript; charset=utf-8", APP_JS) }),
        )
        .route(
            "/style.css",
            get(|| async { asset("text/css; charset=utf-8", STYLE_CSS) }),
        )
        .merge(api)
        .with_state(s)
}

fn asset(content_type: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "no-cache"),
            (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
        ],
        body,
    )
        .into_response()
}

pub(crate) fn error(status: StatusCode, msg: impl Into<String>) -> Response {
    (status, Json(ApiError { error: msg.into() })).into_response()
}

async fn api_not_found(uri: Uri) -> Response {
    error(
        StatusCode::NOT_FOUND,
        format!("no such endpoint: {}", uri.path()),
    )
}

fn query_param<'a>(uri: &'a Uri, name: &str) -> Option<&'a str> {
    uri.query()?
        .split('&')
        .filter_map(|kv| kv.split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v)
}

/// The access rules of every API call and the WebSocket (see [`Access::check`]).
async fn guard(State(s): State<Arc<Shared>>, req: Request, next: Next) -> Response {
    match check_access("ground station", &s.access, &req, true) {
        Ok(()) => next.run(req).await,
        Err(resp) => resp,
    }
}

/// Applies `access` to a request (its `Origin` only when `check_origin`); the refusal as a
/// JSON error response (401 with `WWW-Authenticate` for the token, 403 otherwise), logged.
pub(crate) fn check_access(
    service: &str,
    access: &Access,
    req: &Request,
    check_origin: bool,
) -> Result<(), Response> {
    let h = req.headers();
    let text = |name: header::HeaderName| h.get(name).and_then(|v| v.to_str().ok());
    let origin = if check_origin {
        text(header::ORIGIN)
    } else {
        None
    };
    let verdict = access.check(
        text(header::HOST),
        origin,
        text(header::AUTHORIZATION),
        query_param(req.uri(), "token"),
    );
    let Err(r) = verdict else {
        return Ok(());
    };
    let status = match r {
        crate::config::Refusal::Token => StatusCode::UNAUTHORIZED,
        _ => StatusCode::FORBIDDEN,
    };
    tracing::warn!(
        "{service} refused {} {}: {}",
        req.method(),
        req.uri().path(),
        r.message()
    );
    let mut resp = error(status, r.message());
    if status == StatusCode::UNAUTHORIZED {
        resp.headers_mut().insert(
            header::WWW_AUTHENTICATE,
            header::HeaderValue::from_static("Bearer"),
        );
    }
    Err(resp)
}

async fn get_state(State(s): State<Arc<Shared>>) -> Json<StateView> {
    let hub = lock(&s.hub);
    Json(
        hub.world
            .view(s.cfg.voxel_size_m, s.cfg.area, s.cfg.max_waypoints),
    )
}

async fn get_stats(State(s): State<Arc<Shared>>) -> Json<StreamStats> {
    Json(stats(&s))
}

#[derive(Serialize)]
struct Accepted {
    accepted: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    waypoints: Option<usize>,
}

fn accepted(what: &'static str, waypoints: Option<usize>) -> Response {
    (
        StatusCode::ACCEPTED,
        Json(Accepted {
            accepted: what,
            waypoints,
        }),
    )
        .into_response()
}

/// Queues a command; a full queue refuses it (the loop is not reading), except `stop`, which
/// replaces everything still waiting (all older than it).
fn enqueue(s: &Shared, c: Command) -> Result<(), Response> {
    if !s.cfg.accept_commands {
        return Err(error(
            StatusCode::CONFLICT,
            "this run takes no commands: it drives nothing (a survey without the autopilot \
             link; the rover is driven by hand)",
        ));
    }
    let mut q = lock(&s.commands);
    if c == Command::Stop {
        q.clear();
    } else if q.len() >= COMMANDS_MAX {
        return Err(error(
            StatusCode::SERVICE_UNAVAILABLE,
            "too many commands waiting: the control loop is not taking them",
        ));
    }
    q.push_back(c);
    Ok(())
}

async fn post_mission(State(s): State<Arc<Shared>>, body: Body) -> Response {
    let bytes = match axum::body::to_bytes(body, s.cfg.max_body_bytes).await {
        Ok(b) => b,
        Err(_) => {
            return error(
                StatusCode::PAYLOAD_TOO_LARGE,
                format!("request body larger than {} bytes", s.cfg.max_body_bytes),
            )
        }
    };
    let m: MissionRequest = match serde_json::from_slice(&bytes) {
        Ok(m) => m,
        Err(e) => {
            return error(
                StatusCode::BAD_REQUEST,
                format!("expected {{\"waypoints\": [[x, y], ...]}} with finite numbers: {e}"),
            )
        }
    };
    if let Err(msg) = validate_mission(&m, &s.cfg) {
        return error(StatusCode::UNPROCESSABLE_ENTITY, msg);
    }
    let n = m.waypoints.len();
    match enqueue(
        &s,
        Command::SetMission {
            waypoints: m.waypoints,
        },
    ) {
        Ok(()) => accepted("set_mission", Some(n)),
        Err(r) => r,
    }
}

async fn post_simple(s: &Shared, c: Command, name: &'static str) -> Response {
    match enqueue(s, c) {
        Ok(()) => accepted(name, None),
        Err(r) => r,
    }
}

async fn post_stop(State(s): State<Arc<Shared>>) -> Response {
    post_simple(&s, Command::Stop, "stop").await
}

async fn post_pause(State(s): State<Arc<Shared>>) -> Response {
    post_simple(&s, Command::Pause, "pause").await
}

async fn post_resume(State(s): State<Arc<Shared>>) -> Response {
    post_simple(&s, Command::Resume, "resume").await
}

async fn get_ws(State(s): State<Arc<Shared>>, ws: WebSocketUpgrade) -> Response {
    ws.max_message_size(4096)
        .on_upgrade(move |socket| client_task(s, socket))
}

/// One page: a snapshot, then whatever changed each time the client can take it.
async fn client_task(s: Arc<Shared>, socket: WebSocket) {
    let notify = Arc::new(Notify::new());
    let id = {
        let mut hub = lock(&s.hub);
        let id = hub.next_id;
        hub.next_id += 1;
        hub.clients.insert(
            id,
            Client {
                pending: ClientPending::default(),
                notify: notify.clone(),
            },
        );
        id
    };
    notify.notify_one(); // the snapshot
    let (mut tx, mut rx) = socket.split();
    // the page sends nothing that matters; reading keeps pings answered and sees the close
    let reader = async {
        while let Some(Ok(m)) = rx.next().await {
            if matches!(m, Message::Close(_)) {
                break;
            }
        }
    };
    let writer = async {
        loop {
            notify.notified().await;
            let frames = {
                let mut hub = lock(&s.hub);
                let Hub { world, clients, .. } = &mut *hub;
                match clients.get_mut(&id) {
                    Some(c) => frames_for(&s, world, c.pending.take()),
                    None => break,
                }
            };
            for f in frames {
                let n = match &f {
                    Message::Text(t) => t.len(),
                    Message::Binary(b) => b.len(),
                    _ => 0,
                };
                match tokio::time::timeout(SEND_TIMEOUT, tx.send(f)).await {
                    Ok(Ok(())) => {
                        s.bytes_sent.fetch_add(n as u64, Ordering::Relaxed);
                        s.frames_sent.fetch_add(1, Ordering::Relaxed);
                    }
                    _ => return,
                }
            }
        }
    };
    tokio::select! {
        _ = reader => {}
        _ = writer => {}
    }
    lock(&s.hub).clients.remove(&id);
}

/// The frames that bring a client from what it has to the world as it is now.
fn frames_for(s: &Shared, world: &World, p: ClientPending) -> Vec<Message> {
    let mut out = Vec::new();
    let json = |f: &StateFrame| {
        serde_json::to_string(f)
            .ok()
            .map(|t| Message::Text(t.into()))
    };
    if p.snapshot {
        s.snapshots.fetch_add(1, Ordering::Relaxed);
        let mut f = StateFrame::new("snapshot", &world.small, world);
        f.plan = Some(&world.plan);
        f.events = world.events.iter().collect();
        f.trail = Some(&world.trail);
        f.config = Some(PageConfig {
            voxel_size_m: s.cfg.voxel_size_m,
            height_range_m: s.cfg.height_range_m,
            area: s.cfg.area,
            max_waypoints: s.cfg.max_waypoints,
        });
        out.extend(json(&f));
        let all: Vec<_> = world.voxels.iter().copied().collect();
        out.push(Message::Binary(voxel_frame(VOXELS_RESET, &all, &[]).into()));
        if !world.points.is_empty() {
            out.push(Message::Binary(points_frame(&world.points).into()));
        }
        return out;
    }
    if p.small || p.plan || !p.events.is_empty() {
        let mut f = StateFrame::new("delta", &world.small, world);
        if p.plan {
            f.plan = Some(&world.plan);
        }
        f.events = p.events.iter().collect();
        out.extend(json(&f));
    }
    if !p.voxels.is_empty() {
        let (mut add, mut rem) = (Vec::new(), Vec::new());
        for (k, occ) in p.voxels {
            if occ {
                add.push(k);
            } else {
                rem.push(k);
            }
        }
        out.push(Message::Binary(
            voxel_frame(VOXELS_DELTA, &add, &rem).into(),
        ));
    }
    if p.points {
        out.push(Message::Binary(points_frame(&world.points).into()));
    }
    out
}
