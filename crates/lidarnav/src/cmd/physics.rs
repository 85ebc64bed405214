//! `lidarnav simulate SCENARIO --live --physics HOST:PORT`: the simulator as ArduPilot SITL's
//! JSON physics backend. The rover moves only as the autopilot's steering and throttle say
//! (one simulator step per servo packet, `1/frame_rate` s), the reply is the JSON state line
//! to the packet's sender, and the same world sends the VLP-16, MIP and SBP bytes on the wire
//! (`--live`). The ground truth — contacts of the true vehicle box with the true objects, the
//! driven trajectory — is written to `--truth FILE` at the end.
//!
//! Frame rules as `lidarnav_sitl::Backend` (ArduPilot's JSON SITL documentation): a
//! `frame_count` one above the last is a new step, the same count a re-send (the last state
//! again, no step), a lower count a restarted SITL (counted; the world goes on).
use anyhow::Context;
use lidarnav_core::Pose2;
use lidarnav_experiment::truth::TrueBox;
use lidarnav_live::emit::Emitter;
use lidarnav_record::Stream;
use lidarnav_sim::{Channel, Payload, Scenario, Sim, SimOptions};
use lidarnav_sitl::{RoverPhysics, ServoPacket};
use serde::Serialize;
use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::time::{Duration, Instant};

/// A contact of the true vehicle box with a true object.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct Contact {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub object: String,
}

/// The ground truth of a physics run.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Truth {
    pub scenario: String,
    /// Contacts begun (touching counts).
    pub collisions: usize,
    pub contacts: Vec<Contact>,
    /// The least distance between the vehicle box and any object, m.
    pub min_clearance_m: f64,
    pub path_length_m: f64,
    /// (t, x, y, yaw) every 0.1 s of simulated time, scenario frame.
    pub trajectory: Vec<[f64; 4]>,
    pub sim_seconds: f64,
    pub steps: u64,
    pub resends: u64,
    pub restarts: u64,
    pub bad_packets: u64,
    /// Host time of the first step, s (the simulator's clock starts there).
    pub start_unix_s: f64,
    pub max_speed_mps: f64,
    /// The latest a message went out behind its schedule on the wire, s.
    pub wire_max_late_s: f64,
}

/// How far behind the simulator's clock the wire runs, s. The simulator steps only when the
/// autopilot's servo packet arrives, so each step's outputs are made just in time; sending
/// them on a schedule this much later keeps the wire's timing exact (no bursts, which the
/// clock synchronisation would take for clock jumps) as long as a step comes less than this
/// late. On the receiving side it is a constant transport delay.
pub const WIRE_LATENCY: Duration = Duration::from_millis(60);

/// One message for the wire: (log time, stream, bytes).
type WireMessage = (lidarnav_core::HostTime, Stream, Vec<u8>);

/// The paced emitter on its own thread: the physics loop never waits for the wire.
fn spawn_wire(
    mut em: Emitter,
) -> (
    std::sync::mpsc::Sender<WireMessage>,
    std::thread::JoinHandle<Emitter>,
) {
    let (tx, rx) = std::sync::mpsc::channel::<WireMessage>();
    let h = std::thread::spawn(move || {
        let mut first = true;
        for (t, s, b) in rx {
            if first {
                first = false;
                std::thread::sleep(WIRE_LATENCY);
            }
            em.emit(t, &s, &b);
        }
        em
    });
    (tx, h)
}

/// Serves the physics until `stop()` says so, no servo packet came for `idle` after the
/// first, or `max_s` of simulated time passed.
#[allow(clippy::too_many_arguments)]
pub fn serve(
    sc: &mut Scenario,
    seed: u64,
    addr: SocketAddr,
    em: Emitter,
    truth_path: Option<&Path>,
    max_s: f64,
    idle: Duration,
    stop: &dyn Fn() -> bool,
    quiet: bool,
) -> anyhow::Result<Truth> {
    let socket = UdpSocket::bind(addr).with_context(|| format!("binding the servo port {addr}"))?;
    socket.set_read_timeout(Some(Duration::from_millis(100)))?;
    if !quiet {
        eprintln!(
            "physics (ArduPilot SITL JSON) listening on {}",
            socket.local_addr()?
        );
    }
    let v = sc.rover.vehicle;
    let start = Pose2::new(
        sc.mission.start[0],
        sc.mission.start[1],
        sc.mission.start[2].to_radians(),
    );
    let mut physics = RoverPhysics::new(v, start);
    let world = lidarnav_sim::World::new(sc);
    let statics: Vec<(String, lidarnav_sim::world::Prim)> = (1..=world.object_count() as u16)
        .flat_map(|id| {
            let name = sc
                .objects
                .get(usize::from(id) - 1)
                .map_or(format!("object {id}"), |o| o.name.clone());
            world
                .object_prims(id)
                .iter()
                .map(move |p| (name.clone(), *p))
        })
        .collect();
    let mut truth = Truth {
        scenario: sc.name.clone(),
        min_clearance_m: f64::INFINITY,
        ..Default::default()
    };
    let (wire, wire_thread) = spawn_wire(em);
    let mut sim: Option<Sim> = None;
    let mut buf = [0u8; 512];
    let mut last_count: Option<u32> = None;
    let mut last_reply: Vec<u8> = Vec::new();
    let mut last_packet: Option<Instant> = None;
    let mut in_contact = false;
    let mut last_pose: Option<Pose2> = None;
    let mut last_sample = f64::NEG_INFINITY;
    while !stop() {
        if last_packet.is_some_and(|t| t.elapsed() > idle) {
            tracing::info!(
                "no servo packet for {:.1} s: the autopilot stopped",
                idle.as_secs_f64()
            );
            break;
        }
        if sim.as_ref().is_some_and(|s| s.time() >= max_s) {
            break;
        }
        let (n, from) = match socket.recv_from(&mut buf) {
            Ok(x) => x,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                        | std::io::ErrorKind::ConnectionRefused
                ) =>
            {
                continue
            }
            Err(e) => return Err(e).context("reading the servo port"),
        };
        let pkt = match ServoPacket::decode(&buf[..n]) {
            Ok(p) => p,
            Err(e) => {
                truth.bad_packets += 1;
                if truth.bad_packets == 1 || truth.bad_packets.is_multiple_of(1000) {
                    tracing::warn!(error = %e, count = truth.bad_packets, "not a servo packet");
                }
                continue;
            }
        };
        last_packet = Some(Instant::now());
        let resend = last_count == Some(pkt.frame_count) && !last_reply.is_empty();
        if resend {
            truth.resends += 1;
        } else {
            if last_count.is_some_and(|c| pkt.frame_count < c) {
                truth.restarts += 1;
                tracing::warn!("SITL restarted (frame count went back); the world goes on");
            }
            if sim.is_none() {
                // the simulator's clock (GPS time, the sensors' clocks) starts with the
                // first physics step, at the wall-clock time
                let rate = f64::from(pkt.frame_rate.max(1));
                sc.transport.start_unix_s = lidarnav_core::HostTime::now().as_secs_f64();
                truth.start_unix_s = sc.transport.start_unix_s;
                sim = Some(Sim::new(
                    sc,
                    SimOptions {
                        seed,
                        step_s: (1.0 / rate).clamp(0.001, 0.1),
                        truth: false,
                        ..SimOptions::default()
                    },
                )?);
            }
            let Some(s) = sim.as_mut() else { continue };
            let steer = pkt.pwm.first().copied().unwrap_or(0);
            let throttle = pkt.pwm.get(2).copied().unwrap_or(0);
            let c = physics.command_of(steer, throttle);
            let v0 = s.state().speed_mps;
            let outs = s.step(c)?;
            physics.state = s.state();
            physics.time_s = s.time();
            let step = 1.0 / f64::from(pkt.frame_rate.max(1));
            let a = (s.state().speed_mps - v0) / step;
            last_reply = physics
                .output(a)
                .to_datagram()
                .context("encoding the physics state")?;
            truth.steps += 1;
            // reply first: the autopilot waits for it; then the sensors' bytes
            if let Err(e) = socket.send_to(&last_reply, from) {
                tracing::warn!(error = %e, %from, "physics reply failed");
            }
            last_count = Some(pkt.frame_count);
            for o in outs {
                let stream = match o.channel {
                    Channel::LidarData => Stream::VlpData,
                    Channel::LidarPosition => Stream::VlpPosition,
                    Channel::ImuSerial => Stream::Mip,
                    Channel::GnssSerial => Stream::Sbp,
                    _ => continue,
                };
                if let Payload::Raw(b) = o.payload {
                    let _ = wire.send((o.log_time, stream, b));
                }
            }
            // ground truth
            let t = s.time();
            let tp = s.true_pose();
            let (_, _, yaw) = tp.rpy();
            let p2 = Pose2::new(tp.translation.x, tp.translation.y, yaw);
            let tb = TrueBox::at(p2, tp.translation.z, v.box_size_m, v.box_center_m);
            let mut touching: Option<&str> = None;
            for (name, prim) in &statics {
                let d = tb.distance(prim);
                truth.min_clearance_m = truth.min_clearance_m.min(d);
                if d == 0.0 {
                    touching = Some(name);
                }
            }
            for (_, prim, _) in world.movers_at(t) {
                let d = tb.distance(&prim);
                truth.min_clearance_m = truth.min_clearance_m.min(d);
                if d == 0.0 {
                    touching = touching.or(Some("a mover"));
                }
            }
            if let Some(name) = touching {
                if !in_contact {
                    truth.collisions += 1;
                    tracing::error!(
                        t,
                        x = p2.x,
                        y = p2.y,
                        name,
                        "ground truth: the vehicle touches an obstacle"
                    );
                    truth.contacts.push(Contact {
                        t,
                        x: p2.x,
                        y: p2.y,
                        object: name.to_string(),
                    });
                }
            }
            in_contact = touching.is_some();
            if let Some(l) = last_pose {
                truth.path_length_m += l.distance(&p2);
            }
            last_pose = Some(p2);
            truth.max_speed_mps = truth.max_speed_mps.max(s.state().speed_mps.abs());
            if t - last_sample >= 0.1 {
                last_sample = t;
                truth.trajectory.push([t, p2.x, p2.y, p2.yaw]);
            }
            truth.sim_seconds = t;
            continue;
        }
        last_count = Some(pkt.frame_count);
        if let Err(e) = socket.send_to(&last_reply, from) {
            tracing::warn!(error = %e, %from, "physics reply failed");
        }
    }
    drop(wire);
    if let Ok(em) = wire_thread.join() {
        truth.wire_max_late_s = em.max_late_s();
    }
    if !truth.min_clearance_m.is_finite() {
        truth.min_clearance_m = -1.0;
    }
    if let Some(p) = truth_path {
        std::fs::write(p, serde_json::to_string_pretty(&truth)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(truth)
}
