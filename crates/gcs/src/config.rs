//! Server configuration, the access rules (token, `Origin`, `Host`) and the mission checks.
use std::net::SocketAddr;

use crate::model::MissionRequest;

/// Errors of starting the server.
#[derive(Debug, thiserror::Error)]
pub enum GcsError {
    #[error(
        "refusing to serve the ground station on {0}: it is not a loopback address \
         (allow it explicitly, e.g. --gcs-allow-remote)"
    )]
    RemoteNotAllowed(SocketAddr),
    #[error(
        "refusing to serve the Foxglove stream on {0}: it is not a loopback address \
         (allow it explicitly, e.g. --foxglove-allow-remote)"
    )]
    FoxgloveRemoteNotAllowed(SocketAddr),
    #[error("the token must be 16 to 128 characters of [A-Za-z0-9_-]")]
    BadToken,
    #[error("invalid ground station configuration: {0}")]
    BadConfig(String),
    #[error("cannot listen on {addr}")]
    Bind {
        addr: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot start the ground station thread")]
    Thread(#[source] std::io::Error),
}

/// How the ground station serves.
#[derive(Clone, Debug)]
pub struct GcsConfig {
    /// Where to listen (default `127.0.0.1:8080`; port 0 picks a free one).
    pub addr: SocketAddr,
    /// Needed to listen on anything but loopback.
    pub allow_remote: bool,
    /// The token every API call and the WebSocket need; generated when `None`.
    pub token: Option<String>,
    /// Further origins allowed to send commands (e.g. `https://gcs.example`), besides the
    /// page's own.
    pub extra_origins: Vec<String>,
    /// Waypoints must lie in this rectangle of the map frame: `[[min_x, min_y], [max_x, max_y]]`.
    pub area: [[f64; 2]; 2],
    /// At most this many waypoints per mission.
    pub max_waypoints: usize,
    /// Largest accepted request body, bytes.
    pub max_body_bytes: usize,
    /// Size of the map's voxels (for the voxel keys of [`crate::Update`]), m.
    pub voxel_size_m: f64,
    /// Heights mapped to the colour scale (blue → red), m.
    pub height_range_m: [f64; 2],
    /// Points of a revolution kept for the page.
    pub max_points: usize,
    /// How often the server sends to each client, Hz.
    pub stream_hz: f64,
    /// Whether the loop takes commands; when not (a survey that drives nothing), every
    /// command is refused with 409 and says why.
    pub accept_commands: bool,
}

impl Default for GcsConfig {
    fn default() -> Self {
        GcsConfig {
            addr: SocketAddr::from(([127, 0, 0, 1], 8080)),
            allow_remote: false,
            token: None,
            extra_origins: Vec::new(),
            area: [[-500.0, -500.0], [500.0, 500.0]],
            max_waypoints: 200,
            max_body_bytes: 64 * 1024,
            voxel_size_m: 0.1,
            height_range_m: [-0.5, 2.0],
            max_points: 2000,
            stream_hz: 10.0,
            accept_commands: true,
        }
    }
}

impl GcsConfig {
    pub(crate) fn validate(&self) -> Result<(), GcsError> {
        if !self.addr.ip().is_loopback() && !self.allow_remote {
            return Err(GcsError::RemoteNotAllowed(self.addr));
        }
        if let Some(t) = &self.token {
            if !token_is_well_formed(t) {
                return Err(GcsError::BadToken);
            }
        }
        let [lo, hi] = self.area;
        let finite = lo.iter().chain(&hi).all(|v| v.is_finite());
        if !finite || lo[0] >= hi[0] || lo[1] >= hi[1] {
            return Err(GcsError::BadConfig(format!(
                "empty or infinite area {:?}",
                self.area
            )));
        }
        if !(self.voxel_size_m.is_finite() && self.voxel_size_m > 0.0) {
            return Err(GcsError::BadConfig(format!(
                "voxel size {}",
                self.voxel_size_m
            )));
        }
        if !(self.stream_hz.is_finite() && (0.5..=60.0).contains(&self.stream_hz)) {
            return Err(GcsError::BadConfig(format!(
                "stream rate {} Hz (0.5 to 60)",
                self.stream_hz
            )));
        }
        if self.max_waypoints == 0 || self.max_body_bytes < 64 {
            return Err(GcsError::BadConfig("no waypoint or no body allowed".into()));
        }
        Ok(())
    }
}

pub(crate) fn token_is_well_formed(t: &str) -> bool {
    (16..=128).contains(&t.len())
        && t.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

/// A fresh random token: 32 hex digits (128 bits).
pub fn generate_token() -> String {
    use rand::RngCore;
    let mut b = [0u8; 16];
    rand::rngs::OsRng.fill_bytes(&mut b);
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// Constant-time comparison (the token must not leak through timing).
pub(crate) fn token_matches(given: &str, token: &str) -> bool {
    let (a, b) = (given.as_bytes(), token.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Why a request was refused before it reached a handler.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum Refusal {
    /// No token or a wrong one (401).
    Token,
    /// A foreign `Origin` (403).
    Origin(String),
    /// A `Host` that is not this loopback server (403: DNS rebinding).
    Host(String),
}

impl Refusal {
    pub fn message(&self) -> String {
        match self {
            Refusal::Token => {
                "missing or wrong token: send `Authorization: Bearer TOKEN` or `?token=TOKEN` \
                 (printed when the ground station started)"
                    .into()
            }
            Refusal::Origin(o) => format!("requests from origin {o:?} are not allowed"),
            Refusal::Host(h) => format!("host {h:?} is not this ground station"),
        }
    }
}

/// The access rules, applied to every `/api` request and every WebSocket upgrade.
#[derive(Clone, Debug)]
pub(crate) struct Access {
    pub token: String,
    pub loopback_port: Option<u16>,
    pub extra_origins: Vec<String>,
}

impl Access {
    /// Checks a request's `Host`, `Origin`, `Authorization` and `token` query parameter.
    pub fn check(
        &self,
        host: Option<&str>,
        origin: Option<&str>,
        authorization: Option<&str>,
        query_token: Option<&str>,
    ) -> Result<(), Refusal> {
        if let Some(port) = self.loopback_port {
            // on loopback the Host must be us: a page of another site whose name resolves to
            // 127.0.0.1 (DNS rebinding) must not reach the API
            let h = host.unwrap_or("");
            if !is_loopback_host(h, port) {
                return Err(Refusal::Host(h.to_string()));
            }
        }
        if let Some(o) = origin {
            let same = host.is_some_and(|h| o == format!("http://{h}"));
            let loopback_alias = self
                .loopback_port
                .is_some_and(|p| origin_host(o).is_some_and(|oh| is_loopback_host(oh, p)));
            if !(same || loopback_alias || self.extra_origins.iter().any(|e| e == o)) {
                return Err(Refusal::Origin(o.to_string()));
            }
        }
        let bearer = authorization
            .and_then(|a| a.strip_prefix("Bearer "))
            .map(str::trim);
        match bearer.or(query_token) {
            Some(t) if token_matches(t, &self.token) => Ok(()),
            _ => Err(Refusal::Token),
        }
    }
}

fn origin_host(origin: &str) -> Option<&str> {
    origin.strip_prefix("http://")
}

fn is_loopback_host(h: &str, port: u16) -> bool {
    let Some((name, p)) = h.rsplit_once(':') else {
        return false;
    };
    p.parse::<u16>().ok() == Some(port) && matches!(name, "127.0.0.1" | "localhost" | "[::1]")
}

/// Checks a mission against the configured limits; the error says what is wrong.
pub(crate) fn validate_mission(m: &MissionRequest, cfg: &GcsConfig) -> Result<(), String> {
    if m.waypoints.is_empty() {
        return Err("the mission has no waypoints".into());
    }
    if m.waypoints.len() > cfg.max_waypoints {
        return Err(format!(
            "the mission has {} waypoints, at most {} are allowed",
            m.waypoints.len(),
            cfg.max_waypoints
        ));
    }
    let [lo, hi] = cfg.area;
    for (i, w) in m.waypoints.iter().enumerate() {
        if !w.iter().all(|v| v.is_finite()) {
            return Err(format!("waypoint {i} is not finite: {w:?}"));
        }
        if w[0] < lo[0] || w[0] > hi[0] || w[1] < lo[1] || w[1] > hi[1] {
            return Err(format!(
                "waypoint {i} ({}, {}) is outside the area x {}..{}, y {}..{}",
                w[0], w[1], lo[0], hi[0], lo[1], hi[1]
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn access() -> Access {
        Access {
            token: "0123456789abcdef0123456789abcdef".into(),
            loopback_port: Some(8080),
            extra_origins: vec!["https://ok.example".into()],
        }
    }
    const T: Option<&str> = Some("0123456789abcdef0123456789abcdef");
    const H: Option<&str> = Some("127.0.0.1:8080");

    #[test]
    fn token_is_required_in_header_or_query() {
        let a = access();
        assert_eq!(a.check(H, None, None, None), Err(Refusal::Token));
        assert_eq!(a.check(H, None, None, Some("nope")), Err(Refusal::Token));
        assert_eq!(
            a.check(H, None, Some("Bearer nope"), None),
            Err(Refusal::Token)
        );
        assert_eq!(a.check(H, None, None, T), Ok(()));
        let bearer = format!("Bearer {}", T.unwrap());
        assert_eq!(a.check(H, None, Some(&bearer), None), Ok(()));
        // Basic auth is not a token
        assert_eq!(
            a.check(H, None, Some("Basic abc"), None),
            Err(Refusal::Token)
        );
    }

    #[test]
    fn foreign_origins_are_refused() {
        let a = access();
        assert_eq!(a.check(H, Some("http://127.0.0.1:8080"), None, T), Ok(()));
        assert_eq!(a.check(H, Some("http://localhost:8080"), None, T), Ok(()));
        assert_eq!(a.check(H, Some("https://ok.example"), None, T), Ok(()));
        for o in [
            "http://evil.example",
            "null",
            "http://127.0.0.1:9999",
            "https://127.0.0.1:8080",
        ] {
            assert_eq!(
                a.check(H, Some(o), None, T),
                Err(Refusal::Origin(o.into())),
                "{o}"
            );
        }
    }

    #[test]
    fn rebound_hosts_are_refused_on_loopback() {
        let a = access();
        let h = Some("evil.example:8080");
        assert!(matches!(
            a.check(h, Some("http://evil.example:8080"), None, T),
            Err(Refusal::Host(_))
        ));
        assert!(matches!(
            a.check(None, None, None, T),
            Err(Refusal::Host(_))
        ));
        // served remotely, the Host is whatever name the operator uses
        let r = Access {
            loopback_port: None,
            ..access()
        };
        assert_eq!(
            r.check(
                Some("rover.local:8080"),
                Some("http://rover.local:8080"),
                None,
                T
            ),
            Ok(())
        );
        assert!(matches!(
            r.check(
                Some("rover.local:8080"),
                Some("http://evil.example"),
                None,
                T
            ),
            Err(Refusal::Origin(_))
        ));
    }

    #[test]
    fn missions_are_validated() {
        let cfg = GcsConfig {
            area: [[0.0, 0.0], [10.0, 10.0]],
            max_waypoints: 3,
            ..GcsConfig::default()
        };
        let m = |w: Vec<[f64; 2]>| MissionRequest { waypoints: w };
        assert!(validate_mission(&m(vec![[1.0, 1.0], [9.0, 9.0]]), &cfg).is_ok());
        assert!(validate_mission(&m(vec![]), &cfg)
            .unwrap_err()
            .contains("no waypoints"));
        assert!(validate_mission(&m(vec![[1.0, 1.0]; 4]), &cfg)
            .unwrap_err()
            .contains("at most 3"));
        assert!(validate_mission(&m(vec![[1.0, f64::NAN]]), &cfg)
            .unwrap_err()
            .contains("not finite"));
        assert!(validate_mission(&m(vec![[1.0, 1.0], [11.0, 1.0]]), &cfg)
            .unwrap_err()
            .contains("waypoint 1 (11, 1) is outside"));
    }

    #[test]
    fn config_rules() {
        let remote = GcsConfig {
            addr: "0.0.0.0:8080".parse().unwrap(),
            ..GcsConfig::default()
        };
        assert!(matches!(
            remote.validate(),
            Err(GcsError::RemoteNotAllowed(_))
        ));
        assert!(GcsConfig {
            allow_remote: true,
            ..remote
        }
        .validate()
        .is_ok());
        let bad = GcsConfig {
            token: Some("short".into()),
            ..GcsConfig::default()
        };
        assert!(matches!(bad.validate(), Err(GcsError::BadToken)));
        let t = generate_token();
        assert_eq!(t.len(), 32);
        assert!(token_is_well_formed(&t));
        assert_ne!(t, generate_token());
    }
}
