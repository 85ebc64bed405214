//! The link on its own: start-up without an autopilot fails naming the link; a serial line
//! (a pseudo-terminal) carries MAVLink both ways; what lidarnav sends is a valid heartbeat of
//! an onboard computer.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_autopilot::frame::{encode, FrameReader};
use lidarnav_autopilot::mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use lidarnav_autopilot::mavlink::{MavHeader, MavlinkVersion};
use lidarnav_autopilot::{Autopilot, AutopilotConfig, AutopilotError, RoverMode};
use std::io::{Read, Write};
use std::time::{Duration, Instant};

fn rover_heartbeat(mode: RoverMode, seq: u8) -> Vec<u8> {
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: mode.custom_mode(),
        mavtype: MavType::MAV_TYPE_GROUND_ROVER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: seq,
    };
    encode(MavlinkVersion::V2, h, &hb)
}

#[test]
fn no_heartbeat_at_start_up_is_an_error_naming_the_link() {
    // a port nobody answers on
    let quiet = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let link = format!("udpout:{}", quiet.local_addr().unwrap());
    let ap = Autopilot::open(AutopilotConfig {
        link: link.clone(),
        ..Default::default()
    })
    .unwrap();
    let err = ap.wait_heartbeat(Duration::from_millis(400)).unwrap_err();
    assert!(matches!(err, AutopilotError::NoHeartbeat { .. }));
    let msg = err.to_string();
    assert!(msg.contains(&link), "{msg}");
    assert!(msg.contains("nothing received"), "{msg}");
    // lidarnav's own heartbeat went out: an onboard computer, component 191
    let mut buf = [0u8; 512];
    quiet
        .set_read_timeout(Some(Duration::from_secs(2)))
        .unwrap();
    let n = quiet.recv(&mut buf).unwrap();
    let mut r = FrameReader::new();
    r.push(&buf[..n]);
    let f = r.next().unwrap();
    assert_eq!((f.header.system_id, f.header.component_id), (1, 191));
    let MavMessage::HEARTBEAT(h) = f.msg else {
        panic!("{:?}", f.msg)
    };
    assert_eq!(h.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
    assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
}

#[test]
fn garbage_instead_of_mavlink_is_reported_as_such() {
    let noisy = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let ap = Autopilot::open(AutopilotConfig {
        link: format!("udpout:{}", noisy.local_addr().unwrap()),
        ..Default::default()
    })
    .unwrap();
    let mut buf = [0u8; 512];
    let (_, from) = noisy.recv_from(&mut buf).unwrap();
    noisy
        .send_to(b"$GPRMC,not mavlink at all*00\r\n", from)
        .unwrap();
    let err = ap
        .wait_heartbeat(Duration::from_millis(400))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bytes skipped") && !err.contains("nothing received"),
        "{err}"
    );
}

#[test]
fn a_pseudo_terminal_works_as_the_serial_link() {
    let (mut master, slave) = serialport::TTYPort::pair().unwrap();
    let path = serialport::SerialPort::name(&slave).unwrap();
    drop(slave);
    let ap = Autopilot::open(AutopilotConfig {
        link: format!("serial:{path}:57600"),
        heartbeat_timeout_s: 0.5,
        stream_rate_hz: 0.0,
        read_mission: false,
        ..Default::default()
    })
    .unwrap();
    let t_hb = Instant::now();
    master
        .write_all(&rover_heartbeat(RoverMode::Guided, 0))
        .unwrap();
    let hb = ap.wait_heartbeat(Duration::from_secs(2)).unwrap();
    assert_eq!(hb.mode, RoverMode::Guided);
    assert!(hb.armed);
    // and back: lidarnav's heartbeat and its AUTOPILOT_VERSION request arrive on the master
    let mut r = FrameReader::new();
    let mut got = Vec::new();
    let t0 = Instant::now();
    let mut buf = [0u8; 512];
    serialport::SerialPort::set_timeout(&mut master, Duration::from_millis(100)).unwrap();
    while t0.elapsed() < Duration::from_secs(2) && got.len() < 2 {
        if let Ok(n) = master.read(&mut buf) {
            r.push(&buf[..n]);
            while let Some(f) = r.next() {
                got.push(f.msg);
            }
        }
    }
    assert!(
        got.iter().any(|m| matches!(m, MavMessage::HEARTBEAT(_))),
        "{got:?}"
    );
    assert!(
        got.iter().any(|m| matches!(m, MavMessage::COMMAND_LONG(_))),
        "{got:?}"
    );
    // no more heartbeats: the link is lost after the configured time
    let t_last = Instant::now();
    while ap.link_status() != lidarnav_autopilot::LinkStatus::Lost {
        assert!(
            t_last.elapsed() < Duration::from_secs(3),
            "link loss not reported"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // not before the time-out (0.5 s after the one heartbeat)
    assert!(
        t_hb.elapsed() >= Duration::from_millis(450),
        "{:?}",
        t_hb.elapsed()
    );
}

/// Arming is the operator's: lidarnav sends no arm command on GUIDED unless configured to.
#[test]
fn arming_stays_the_operators_unless_configured() {
    for policy in [
        lidarnav_autopilot::ArmPolicy::Operator,
        lidarnav_autopilot::ArmPolicy::WhenGuided,
    ] {
        let fake = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let ap = Autopilot::open(AutopilotConfig {
            link: format!("udpout:{}", fake.local_addr().unwrap()),
            arm: policy,
            stream_rate_hz: 0.0,
            read_mission: false,
            ..Default::default()
        })
        .unwrap();
        let mut buf = [0u8; 512];
        let (_, lidarnav) = fake.recv_from(&mut buf).unwrap();
        let hb = |mode: RoverMode, seq| {
            let mut b = rover_heartbeat(mode, seq);
            // disarmed: rebuild without the armed flag
            let mut r = FrameReader::new();
            r.push(&b);
            if let Some(mut f) = r.next() {
                if let MavMessage::HEARTBEAT(h) = &mut f.msg {
                    h.base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
                }
                b = encode(MavlinkVersion::V2, f.header, &f.msg);
            }
            b
        };
        fake.send_to(&hb(RoverMode::Manual, 0), lidarnav).unwrap();
        ap.wait_heartbeat(Duration::from_secs(2)).unwrap();
        fake.send_to(&hb(RoverMode::Guided, 1), lidarnav).unwrap();
        fake.set_read_timeout(Some(Duration::from_millis(100)))
            .unwrap();
        let mut r = FrameReader::new();
        let mut arm_sent = false;
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(600) {
            if let Ok(n) = fake.recv(&mut buf) {
                r.push(&buf[..n]);
                while let Some(f) = r.next() {
                    if let MavMessage::COMMAND_LONG(c) = &f.msg {
                        if c.command == lidarnav_autopilot::mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && c.param1 == 1.0 {
                            arm_sent = true;
                        }
                    }
                }
            }
        }
        assert_eq!(
            arm_sent,
            policy == lidarnav_autopilot::ArmPolicy::WhenGuided,
            "{policy:?}"
        );
        assert_eq!(ap.may_drive(), Err(lidarnav_autopilot::Refusal::Disarmed));
    }
}

/// A lasting fault makes the agent call `hold` every tick: the ground station gets one
/// STATUSTEXT per reason, the autopilot one HOLD command per GUIDED spell, and a zero target
/// every time.
#[test]
fn a_lasting_stop_is_reported_once_and_commands_hold_once_per_guided_spell() {
    use lidarnav_autopilot::mavlink::dialects::ardupilotmega::MavCmd;
    let fake = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let ap = Autopilot::open(AutopilotConfig {
        link: format!("udpout:{}", fake.local_addr().unwrap()),
        stream_rate_hz: 0.0,
        read_mission: false,
        ..Default::default()
    })
    .unwrap();
    let mut buf = [0u8; 512];
    let (_, lidarnav) = fake.recv_from(&mut buf).unwrap();
    fake.send_to(&rover_heartbeat(RoverMode::Guided, 0), lidarnav)
        .unwrap();
    ap.wait_heartbeat(Duration::from_secs(2)).unwrap();
    fake.set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let mut r = FrameReader::new();
    let mut drain = |r: &mut FrameReader| {
        let (mut texts, mut holds, mut targets) = (0, 0, 0);
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(300) {
            if let Ok(n) = fake.recv(&mut buf) {
                r.push(&buf[..n]);
                while let Some(f) = r.next() {
                    match &f.msg {
                        MavMessage::STATUSTEXT(_) => texts += 1,
                        MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE => {
                            holds += 1
                        }
                        MavMessage::SET_POSITION_TARGET_LOCAL_NED(_) => targets += 1,
                        _ => {}
                    }
                }
            }
        }
        (texts, holds, targets)
    };
    for _ in 0..10 {
        ap.hold("no path").unwrap();
    }
    assert_eq!(drain(&mut r), (1, 1, 10));
    ap.hold("lidar stopped").unwrap();
    assert_eq!(
        drain(&mut r),
        (1, 0, 1),
        "a new reason is reported, HOLD is not repeated yet"
    );
    // HOLD took effect, the operator picks GUIDED again, the fault is still there
    fake.send_to(&rover_heartbeat(RoverMode::Hold, 1), lidarnav)
        .unwrap();
    std::thread::sleep(Duration::from_millis(100));
    fake.send_to(&rover_heartbeat(RoverMode::Guided, 2), lidarnav)
        .unwrap();
    std::thread::sleep(Duration::from_millis(100));
    ap.hold("lidar stopped").unwrap();
    assert_eq!(
        drain(&mut r),
        (0, 1, 1),
        "HOLD again at once in the new GUIDED spell"
    );
}

#[test]
fn a_ground_station_routed_by_the_autopilot_is_watched_and_a_silent_link_is_seen() {
    let fake = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let ap = Autopilot::open(AutopilotConfig {
        link: format!("udpout:{}", fake.local_addr().unwrap()),
        gcs_heartbeat_timeout_s: 0.5,
        link_silence_s: 0.3,
        ..Default::default()
    })
    .unwrap();
    assert_eq!(ap.ground_station(), lidarnav_autopilot::LinkStatus::Waiting);
    let mut buf = [0u8; 512];
    let (_, from) = fake.recv_from(&mut buf).unwrap();
    // the autopilot's heartbeat, and a ground station's routed by it (system 255)
    let gcs = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let gcs = encode(
        MavlinkVersion::V2,
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        },
        &gcs,
    );
    fake.send_to(&rover_heartbeat(RoverMode::Guided, 0), from)
        .unwrap();
    fake.send_to(&gcs, from).unwrap();
    ap.wait_heartbeat(Duration::from_secs(2)).unwrap();
    let t0 = Instant::now();
    while ap.ground_station() != lidarnav_autopilot::LinkStatus::Up {
        assert!(
            t0.elapsed() < Duration::from_secs(2),
            "the ground station was not seen"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(!ap.link_silent());
    // nothing more from either: the link is silent after 0.3 s, the ground station lost after 0.5 s
    let t0 = Instant::now();
    while !ap.link_silent() {
        assert!(t0.elapsed() < Duration::from_secs(2));
        std::thread::sleep(Duration::from_millis(10));
    }
    let silent_after = t0.elapsed().as_secs_f64();
    while ap.ground_station() != lidarnav_autopilot::LinkStatus::Lost {
        assert!(t0.elapsed() < Duration::from_secs(3));
        std::thread::sleep(Duration::from_millis(10));
    }
    let lost_after = t0.elapsed().as_secs_f64();
    assert!(silent_after < 0.45, "silent after {silent_after:.2} s");
    assert!(
        (0.3..0.8).contains(&lost_after),
        "lost after {lost_after:.2} s"
    );
    // the heartbeat time-out (2 s) has not passed: `may_drive` still allows; `lidarnav run`
    // holds on `link_silent()` first (Fault::AutopilotLink)
    assert!(ap.may_drive().is_ok());
}
