//! The autopilot path on loopback, in separate processes as on the rover: the physics backend
//! (lidarnav's rover), the test autopilot (`lidarnav-testpilot`, ArduPilot Rover's documented
//! behaviour, JSON physics protocol), lidarnav's autopilot link, and a ground station (the
//! crate itself, on the autopilot's second link). A sniffing relay between lidarnav and the
//! autopilot records every frame lidarnav sends.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_autonomy::follow::{FollowerConfig, PurePursuit};
use lidarnav_autonomy::vehicle::{Vehicle, VehicleError};
use lidarnav_autopilot::autopilot::{AutopilotEvent, LinkStatus, Role};
use lidarnav_autopilot::frame::FrameReader;
use lidarnav_autopilot::guided::is_moving_target;
use lidarnav_autopilot::mavlink::dialects::ardupilotmega::MavMessage;
use lidarnav_autopilot::{Autopilot, AutopilotConfig, Mission, RoverMode, Severity};
use lidarnav_core::{Pose2, VehicleParams};
use lidarnav_sitl::testpilot::pilot::EARTH_RADIUS_M;
use lidarnav_sitl::{Backend, RoverPhysics};
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

struct Kill(Child);
impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

type Sent = Arc<Mutex<Vec<(Instant, MavMessage)>>>;

/// A UDP relay: lidarnav talks to `front`, the relay to `back`; frames from lidarnav are
/// decoded and kept with their time.
fn relay(back: SocketAddr, stop: Arc<AtomicBool>) -> (SocketAddr, Sent) {
    let front = UdpSocket::bind("127.0.0.1:0").unwrap();
    let to_back = UdpSocket::bind("127.0.0.1:0").unwrap();
    front
        .set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    to_back
        .set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let addr = front.local_addr().unwrap();
    let sent: Sent = Arc::default();
    let client: Arc<Mutex<Option<SocketAddr>>> = Arc::default();
    let (s, c, st) = (sent.clone(), client.clone(), stop.clone());
    let (f1, b1) = (front.try_clone().unwrap(), to_back.try_clone().unwrap());
    // lidarnav → autopilot, every frame decoded and kept with its arrival time
    std::thread::spawn(move || {
        let mut reader = FrameReader::new();
        let mut buf = [0u8; 2048];
        while !st.load(Ordering::Relaxed) {
            if let Ok((n, from)) = f1.recv_from(&mut buf) {
                *c.lock().unwrap() = Some(from);
                reader.push(&buf[..n]);
                let now = Instant::now();
                while let Some(f) = reader.next() {
                    s.lock().unwrap().push((now, f.msg));
                }
                let _ = b1.send_to(&buf[..n], back);
            }
        }
    });
    // autopilot → lidarnav
    std::thread::spawn(move || {
        let mut buf = [0u8; 2048];
        while !stop.load(Ordering::Relaxed) {
            if let Ok((n, _)) = to_back.recv_from(&mut buf) {
                let to = *client.lock().unwrap();
                if let Some(to) = to {
                    let _ = front.send_to(&buf[..n], to);
                }
            }
        }
    });
    (addr, sent)
}

fn wait_for(what: &str, timeout: Duration, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn mission_from_the_ground_station_guided_drive_hold_and_link_loss() {
    let stop = Arc::new(AtomicBool::new(false));
    // physics: the rover at the origin facing north
    let vehicle = VehicleParams::default();
    let backend = Backend::bind(
        "127.0.0.1:0".parse().unwrap(),
        RoverPhysics::new(vehicle, Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2)),
    )
    .unwrap();
    let physics_addr = backend.local_addr().unwrap();
    let truth = backend.shared();
    let bstop = truth.clone();
    let physics_thread = std::thread::spawn(move || backend.run().unwrap());

    // the autopilot, its links on ephemeral ports (0: companion, 1: ground station)
    let mut child = Command::new(env!("CARGO_BIN_EXE_lidarnav-testpilot"))
        .args(["--link", "udpin:127.0.0.1:0", "--link", "udpin:127.0.0.1:0"])
        .args([
            "--physics",
            &physics_addr.to_string(),
            "--max-runtime",
            "60",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let out = BufReader::new(child.stdout.take().unwrap());
    let mut pilot = Kill(child);
    let links: Vec<SocketAddr> = out
        .lines()
        .take(2)
        .map(|l| l.unwrap().rsplit(' ').next().unwrap().parse().unwrap())
        .collect();
    let (front, sent) = relay(links[0], stop.clone());

    let mut ap = Autopilot::open(AutopilotConfig {
        link: format!("udpout:{front}"),
        heartbeat_timeout_s: 1.5,
        wheelbase_m: vehicle.wheelbase_m,
        ..Default::default()
    })
    .unwrap();
    let gcs = Autopilot::open(AutopilotConfig {
        link: format!("udpout:{}", links[1]),
        system_id: 255,
        component_id: 190,
        role: Role::GroundStation,
        read_mission: false,
        ..Default::default()
    })
    .unwrap();

    // start-up: an ArduPilot rover with its firmware version
    let hb = ap.wait_heartbeat(Duration::from_secs(5)).unwrap();
    assert!(hb.is_ardupilot_rover());
    let fw = ap
        .wait_firmware(Duration::from_secs(3))
        .expect("AUTOPILOT_VERSION");
    assert_eq!(fw.to_string(), "4.6.0");
    gcs.wait_heartbeat(Duration::from_secs(5)).unwrap();
    wait_for("a position", Duration::from_secs(5), || {
        gcs.state().global.is_some() && ap.state().local.is_some()
    });
    let home = gcs.state().global.unwrap();
    // outside GUIDED nothing moves: the first command is refused and sends nothing
    assert!(matches!(
        ap.command(lidarnav_autonomy::follow::DriveCommand {
            steer_rad: 0.0,
            speed_mps: 1.0
        }),
        Err(VehicleError::Refused(_))
    ));

    // the ground station uploads a 2-waypoint mission: 3 m north, then 2 m east of that
    let ll = |north: f64, east: f64| {
        (
            home.lat_deg + (north / EARTH_RADIUS_M).to_degrees(),
            home.lon_deg + (east / (EARTH_RADIUS_M * home.lat_deg.to_radians().cos())).to_degrees(),
        )
    };
    let mission =
        Mission::from_waypoints((home.lat_deg, home.lon_deg), &[ll(3.0, 0.0), ll(3.0, 2.0)]);
    gcs.upload_mission(mission.clone(), Duration::from_secs(5))
        .unwrap();
    // lidarnav sees the change (MISSION_CURRENT) and reads the mission back
    wait_for("the mission read back", Duration::from_secs(5), || {
        ap.mission().is_some_and(|m| m.items.len() == 3)
    });
    let got = ap.mission().unwrap();
    assert_eq!(
        got.waypoints()
            .iter()
            .map(|w| (w.1, w.2))
            .collect::<Vec<_>>()
            .len(),
        2
    );
    for (a, b) in got.items[1..].iter().zip(&mission.items[1..]) {
        assert_eq!((a.x, a.y), (b.x, b.y));
    }
    assert!(ap
        .events()
        .iter()
        .any(|e| matches!(e, AutopilotEvent::MissionLoaded(_))));

    // the operator arms and switches to GUIDED
    gcs.arm(true, Duration::from_secs(2)).unwrap();
    gcs.set_mode(RoverMode::Guided, Duration::from_secs(2))
        .unwrap();
    wait_for("GUIDED seen by lidarnav", Duration::from_secs(3), || {
        ap.may_drive().is_ok()
    });

    // lidarnav drives the mission: waypoints in its local frame (x east, y north, from home)
    let to_local = |lat: f64, lon: f64| {
        [
            (lon - home.lon_deg).to_radians() * EARTH_RADIUS_M * home.lat_deg.to_radians().cos(),
            (lat - home.lat_deg).to_radians() * EARTH_RADIUS_M,
        ]
    };
    let mut path = vec![[0.0, 0.0]];
    path.extend(got.waypoints().iter().map(|w| to_local(w.1, w.2)));
    let goal = *path.last().unwrap();
    let follower = PurePursuit::new(FollowerConfig::default(), vehicle);
    let start_dist = {
        let p = truth.physics().state.pose;
        (p.x - goal[0]).hypot(p.y - goal[1])
    };
    let t0 = Instant::now();
    let mut seg = 0;
    let mut reached = false;
    while t0.elapsed() < Duration::from_secs(15) {
        let st = ap.state();
        let (l, a) = (st.local.unwrap(), st.attitude.unwrap());
        let pose = Pose2::new(l.ned_m[1], l.ned_m[0], std::f64::consts::FRAC_PI_2 - a.yaw);
        let speed = l.vel_ned_mps[0].hypot(l.vel_ned_mps[1]);
        let out = follower.step(pose, &path, seg, speed, f64::INFINITY);
        seg = out.segment;
        if out.reached {
            reached = true;
            ap.report_reached(2);
            ap.stop(&lidarnav_autonomy::StopReason::MissionDone)
                .unwrap();
            break;
        }
        ap.command(out.command).unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    let drive_time = t0.elapsed();
    assert!(
        reached,
        "the follower did not reach the last waypoint in 15 s"
    );
    let p = truth.physics().state.pose;
    let end_dist = (p.x - goal[0]).hypot(p.y - goal[1]);
    assert!(
        start_dist > 3.0 && end_dist < 0.6,
        "ground truth: {start_dist:.2} m → {end_dist:.2} m from the goal"
    );
    // lidarnav's stop in GUIDED commanded HOLD
    wait_for("HOLD after lidarnav's stop", Duration::from_secs(3), || {
        ap.state().mode() == Some(RoverMode::Hold)
    });

    // the operator hands control back to lidarnav, then takes it away from the ground station
    gcs.set_mode(RoverMode::Guided, Duration::from_secs(2))
        .unwrap();
    wait_for("GUIDED again", Duration::from_secs(3), || {
        ap.may_drive().is_ok()
    });
    let drive = lidarnav_autonomy::follow::DriveCommand {
        steer_rad: 0.1,
        speed_mps: 0.8,
    };
    ap.command(drive).unwrap();
    gcs.set_mode(RoverMode::Hold, Duration::from_secs(2))
        .unwrap();
    wait_for("HOLD seen by lidarnav", Duration::from_secs(3), || {
        ap.state().mode() == Some(RoverMode::Hold)
    });
    // a marker in lidarnav's own stream: everything after it was sent once HOLD was known
    ap.status_text(Severity::Info, "test: HOLD seen");
    for _ in 0..10 {
        assert!(matches!(ap.command(drive), Err(VehicleError::Refused(_))));
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(200));
    let frames = sent.lock().unwrap().clone();
    let marker = frames
        .iter()
        .position(|(_, m)| matches!(m, MavMessage::STATUSTEXT(t) if t.text.to_str() == Ok("test: HOLD seen")))
        .expect("the marker passed the relay");
    let after: Vec<_> = frames[marker..]
        .iter()
        .filter(|(_, m)| is_moving_target(m))
        .map(|(_, m)| m.clone())
        .collect();
    assert!(
        after.is_empty(),
        "lidarnav sent moving targets after HOLD: {after:?}"
    );
    let moving_before = sent
        .lock()
        .unwrap()
        .iter()
        .filter(|(_, m)| is_moving_target(m))
        .count();
    assert!(
        moving_before > 10,
        "only {moving_before} targets went out while driving"
    );
    wait_for(
        "the rover to stop in the physics",
        Duration::from_secs(3),
        || truth.physics().state.speed_mps.abs() < 0.01,
    );

    // the autopilot dies: lidarnav reports the loss within the configured time
    let killed = Instant::now();
    let _ = pilot.0.kill();
    let _ = pilot.0.wait();
    wait_for("link loss", Duration::from_secs(4), || {
        ap.link_status() == LinkStatus::Lost
    });
    let dt = killed.elapsed().as_secs_f64();
    eprintln!(
        "drove {start_dist:.2} m → {end_dist:.2} m from the goal in {:.1} s; {moving_before} targets; link loss after {dt:.2} s",
        drive_time.as_secs_f64()
    );
    assert!(
        (0.3..=3.0).contains(&dt),
        "link loss reported after {dt:.2} s"
    );
    assert!(matches!(ap.command(drive), Err(VehicleError::LinkLost(_))));
    assert!(ap.events().contains(&AutopilotEvent::LinkLost));

    stop.store(true, Ordering::Relaxed);
    bstop.stop.store(true, Ordering::Relaxed);
    physics_thread.join().unwrap();
}
