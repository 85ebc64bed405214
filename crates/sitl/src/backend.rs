//! The physics backend on the wire: listens for SITL's servo packets (UDP, port 9002 by
//! ArduPilot's convention), steps [`RoverPhysics`] and answers each packet with the state
//! line, to the address the packet came from.
//!
//! Frame rules (ArduPilot's JSON SITL documentation): a `frame_count` one above the last is
//! a new step of `1/frame_rate` s; the same count again is a re-send (SITL waited too long):
//! the last state is sent again without stepping; a count lower than the last means SITL
//! restarted: the rover goes back to its start and physics time to 0.
use crate::physics::RoverPhysics;
use crate::servo::ServoPacket;
use lidarnav_core::SkipStats;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Counters of a backend run.
#[derive(Clone, Debug, Default)]
pub struct BackendStats {
    pub steps: u64,
    pub resends: u64,
    pub restarts: u64,
    pub skips: SkipStats,
}

/// A running backend's shared view (ground truth for tests and the experiment).
#[derive(Debug)]
pub struct BackendShared {
    pub physics: Mutex<RoverPhysics>,
    pub stats: Mutex<BackendStats>,
    pub stop: AtomicBool,
    /// The last pwm received.
    pub last_pwm: Mutex<Vec<u16>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl BackendShared {
    pub fn physics(&self) -> RoverPhysics {
        lock(&self.physics).clone()
    }

    pub fn stats(&self) -> BackendStats {
        lock(&self.stats).clone()
    }

    pub fn last_pwm(&self) -> Vec<u16> {
        lock(&self.last_pwm).clone()
    }
}

/// The physics backend.
pub struct Backend {
    socket: UdpSocket,
    shared: Arc<BackendShared>,
    start: RoverPhysics,
}

impl Backend {
    /// Binds the servo port (e.g. `127.0.0.1:9002`, or port 0 in tests).
    pub fn bind(addr: SocketAddr, physics: RoverPhysics) -> std::io::Result<Backend> {
        let socket = UdpSocket::bind(addr)?;
        socket.set_read_timeout(Some(Duration::from_millis(100)))?;
        Ok(Backend {
            socket,
            shared: Arc::new(BackendShared {
                physics: Mutex::new(physics.clone()),
                stats: Mutex::new(BackendStats::default()),
                stop: AtomicBool::new(false),
                last_pwm: Mutex::new(Vec::new()),
            }),
            start: physics,
        })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    pub fn shared(&self) -> Arc<BackendShared> {
        self.shared.clone()
    }

    /// Serves until `shared().stop` is set.
    pub fn run(&self) -> std::io::Result<()> {
        let mut buf = [0u8; 512];
        let mut last_count: Option<u32> = None;
        let mut last_reply: Vec<u8> = Vec::new();
        let mut position = 0u64;
        while !self.shared.stop.load(Ordering::Relaxed) {
            let (n, from) = match self.socket.recv_from(&mut buf) {
                Ok(x) => x,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    continue
                }
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => continue,
                Err(e) => return Err(e),
            };
            position += 1;
            let pkt = match ServoPacket::decode(&buf[..n]) {
                Ok(p) => p,
                Err(e) => {
                    lock(&self.shared.stats).skips.record(
                        "bad_servo_packet",
                        position,
                        e.to_string(),
                    );
                    continue;
                }
            };
            *lock(&self.shared.last_pwm) = pkt.pwm.clone();
            let reply = match last_count {
                Some(c) if pkt.frame_count == c && !last_reply.is_empty() => {
                    lock(&self.shared.stats).resends += 1;
                    last_reply.clone()
                }
                _ => {
                    let mut ph = lock(&self.shared.physics);
                    if last_count.is_some_and(|c| pkt.frame_count < c) {
                        *ph = self.start.clone();
                        lock(&self.shared.stats).restarts += 1;
                    }
                    let dt = if pkt.frame_rate > 0 {
                        1.0 / f64::from(pkt.frame_rate)
                    } else {
                        0.0
                    };
                    let st = ph.step(&pkt.pwm, dt);
                    drop(ph);
                    lock(&self.shared.stats).steps += 1;
                    match st.to_datagram() {
                        Ok(d) => d,
                        Err(e) => {
                            lock(&self.shared.stats).skips.record(
                                "bad_state",
                                position,
                                e.to_string(),
                            );
                            continue;
                        }
                    }
                }
            };
            last_count = Some(pkt.frame_count);
            if let Err(e) = self.socket.send_to(&reply, from) {
                tracing::warn!(error = %e, %from, "physics reply failed");
            }
            last_reply = reply;
        }
        Ok(())
    }
}
