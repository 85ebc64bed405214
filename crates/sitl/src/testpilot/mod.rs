//! The test autopilot: ArduPilot Rover's documented behaviour on MAVLink links, with the JSON
//! SITL physics protocol toward a physics backend, as the real `ardurover --model JSON` does.
//! CI has no ArduPilot; this stands in for it (it is not derived from ArduPilot's code).
//!
//! Each step (at `rate_hz`): take the frames that arrived, send the servo packet, wait up to
//! 100 ms for the physics state (re-sending the same frame after 1 s of silence, as SITL
//! does), then the telemetry: position and attitude at 10 Hz, heartbeat, EKF status and
//! MISSION_CURRENT at 1 Hz. Frames addressed to another system or component, and broadcast
//! ones, are routed to the other links, as ArduPilot's MAVLink routing does, so one
//! telemetry link serves the ground station and the companion computer.
pub mod mission_server;
pub mod pilot;

use crate::json::PhysicsState;
use crate::servo::ServoPacket;
use lidarnav_autopilot::frame::{encode, Frame, FrameReader};
use lidarnav_autopilot::link::{Link, LinkAddress, LinkError, ReadOutcome};
use lidarnav_autopilot::mavlink::dialects::ardupilotmega::MavMessage;
use lidarnav_autopilot::mavlink::{MavHeader, MavlinkVersion, Message};
use pilot::{Dest, Pilot, PilotConfig};
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug, thiserror::Error)]
pub enum TestPilotError {
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error("physics socket: {0}")]
    Physics(std::io::Error),
}

/// A running test autopilot.
pub struct TestPilot {
    pub pilot: Pilot,
    links: Vec<Arc<Link>>,
    frames: Receiver<(usize, Frame)>,
    physics: UdpSocket,
    physics_addr: SocketAddr,
    rate_hz: u16,
    seq: u8,
    stop: Arc<AtomicBool>,
    boot: Instant,
    /// Hears mode and arming changes (right after the frame that changed them) and every
    /// moving target ignored outside GUIDED.
    pub on_change: Option<PilotHook>,
}

/// What [`TestPilot::on_change`] hears.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PilotEvent {
    Mode {
        mode: lidarnav_autopilot::RoverMode,
        armed: bool,
    },
    /// A moving GUIDED target arrived outside GUIDED (and was ignored).
    IgnoredTarget,
}

/// See [`TestPilot::on_change`].
pub type PilotHook = Box<dyn FnMut(PilotEvent) + Send>;

impl TestPilot {
    /// Opens the links (e.g. `udpin:127.0.0.1:14550`, `tcpin:127.0.0.1:5760`) and the physics
    /// socket toward `physics_addr` (the backend's port 9002).
    pub fn open(
        cfg: PilotConfig,
        links: &[LinkAddress],
        physics_addr: SocketAddr,
        rate_hz: u16,
    ) -> Result<TestPilot, TestPilotError> {
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = channel();
        let mut opened = Vec::new();
        for (i, a) in links.iter().enumerate() {
            let link = Arc::new(Link::open(a)?);
            let (l, tx, stop) = (link.clone(), tx.clone(), stop.clone());
            std::thread::spawn(move || {
                let mut r = FrameReader::new();
                let mut buf = vec![0u8; 4096];
                while !stop.load(Ordering::Relaxed) {
                    match l.read(&mut buf) {
                        Ok(ReadOutcome::Data(n)) => {
                            r.push(&buf[..n]);
                            while let Some(f) = r.next() {
                                if tx.send((i, f)).is_err() {
                                    return;
                                }
                            }
                        }
                        Ok(_) => {}
                        Err(e) => {
                            tracing::warn!(error = %e, "test autopilot link read");
                            std::thread::sleep(Duration::from_millis(100));
                        }
                    }
                }
            });
            opened.push(link);
        }
        let physics = UdpSocket::bind("127.0.0.1:0").map_err(TestPilotError::Physics)?;
        physics
            .set_read_timeout(Some(Duration::from_millis(100)))
            .map_err(TestPilotError::Physics)?;
        Ok(TestPilot {
            pilot: Pilot::new(cfg),
            links: opened,
            frames: rx,
            physics,
            physics_addr,
            rate_hz: rate_hz.max(1),
            seq: 0,
            stop,
            boot: Instant::now(),
            on_change: None,
        })
    }

    /// The local addresses of the links (after binding port 0).
    pub fn link_addrs(&self) -> Vec<Option<SocketAddr>> {
        self.links.iter().map(|l| l.local_addr()).collect()
    }

    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }

    fn send(&mut self, dest: Dest, msg: &MavMessage) {
        let header = MavHeader {
            system_id: u32::from(self.pilot.cfg.sysid),
            component_id: self.pilot.cfg.compid,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let bytes = encode(MavlinkVersion::V2, header, msg);
        for (i, l) in self.links.iter().enumerate() {
            if dest == Dest::All || dest == Dest::Link(i) {
                let _ = l.write(&bytes);
            }
        }
    }

    /// Routes a frame from `link` to the others, keeping its sender's header.
    fn route(&self, link: usize, f: &Frame) {
        let bytes = encode(f.version, f.header, &f.msg);
        for (i, l) in self.links.iter().enumerate() {
            if i != link {
                let _ = l.write(&bytes);
            }
        }
    }

    fn for_us(&self, f: &Frame) -> (bool, bool) {
        let me = (self.pilot.cfg.sysid, self.pilot.cfg.compid);
        let ts = f.msg.target_system_id();
        let tc = f.msg.target_component_id();
        match ts {
            None => (true, true),
            Some(0) => (true, true),
            Some(s) if s == me.0 => {
                let ours = tc.is_none_or(|c| c == 0 || c == me.1);
                (ours, !ours || tc == Some(0))
            }
            Some(_) => (false, true),
        }
    }

    /// Runs until the stop flag is set or `max_runtime` has passed.
    pub fn run(&mut self, max_runtime: Option<Duration>) {
        let period = Duration::from_secs_f64(1.0 / f64::from(self.rate_hz));
        let mut next = Instant::now();
        let mut frame_count: u32 = 0;
        let mut last_fast = f64::NEG_INFINITY;
        let mut last_slow = f64::NEG_INFINITY;
        let mut buf = [0u8; 2048];
        let mut last_state = None;
        while !self.stop.load(Ordering::Relaxed) {
            let now = self.boot.elapsed().as_secs_f64();
            if max_runtime.is_some_and(|m| self.boot.elapsed() > m) {
                break;
            }
            let frames: Vec<_> = self.frames.try_iter().collect();
            for (link, f) in frames {
                let (handle, forward) = self.for_us(&f);
                if forward {
                    self.route(link, &f);
                }
                let own = f.header.system_id == u32::from(self.pilot.cfg.sysid)
                    && f.header.component_id == self.pilot.cfg.compid;
                if handle && !own {
                    let ignored = self.pilot.ignored_targets;
                    for (d, m) in self.pilot.on_frame(link, &f, now) {
                        self.send(d, &m);
                    }
                    if self.pilot.ignored_targets != ignored {
                        if let Some(h) = self.on_change.as_mut() {
                            h(PilotEvent::IgnoredTarget);
                        }
                    }
                }
            }
            let state = (self.pilot.mode, self.pilot.armed);
            if last_state != Some(state) {
                last_state = Some(state);
                if let Some(h) = self.on_change.as_mut() {
                    h(PilotEvent::Mode {
                        mode: state.0,
                        armed: state.1,
                    });
                }
            }
            for (l, m) in self.pilot.mission.poll(now) {
                self.send(Dest::Link(l), &m);
            }
            let mut out = Vec::new();
            let pwm = self.pilot.pwm(now, &mut out);
            for (d, m) in out {
                self.send(d, &m);
            }
            // one physics step: servo packet out, state back
            let pkt = ServoPacket {
                frame_rate: self.rate_hz,
                frame_count,
                pwm: pwm.to_vec(),
            };
            let _ = self.physics.send_to(&pkt.encode(), self.physics_addr);
            // no answer: the same frame goes again next step (same frame_count), as SITL
            // re-sends when its physics is silent
            if let Ok((n, _)) = self.physics.recv_from(&mut buf) {
                match PhysicsState::parse_datagram(&buf[..n]) {
                    Ok(s) => {
                        self.pilot.on_physics(&s);
                        frame_count = frame_count.wrapping_add(1);
                    }
                    Err(e) => tracing::warn!(error = %e, "bad physics state"),
                }
            }
            if now - last_fast >= 0.1 {
                last_fast = now;
                for m in self.pilot.fast_telemetry(now) {
                    self.send(Dest::All, &m);
                }
            }
            if now - last_slow >= 1.0 {
                last_slow = now;
                for m in self.pilot.slow_telemetry() {
                    self.send(Dest::All, &m);
                }
            }
            for m in self.pilot.take_texts() {
                self.send(Dest::All, &m);
            }
            next += period;
            let now_i = Instant::now();
            if next > now_i {
                std::thread::sleep(next - now_i);
            } else {
                next = now_i;
            }
        }
        self.stop.store(true, Ordering::Relaxed);
    }
}
