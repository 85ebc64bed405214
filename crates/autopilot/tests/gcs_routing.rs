//! One telemetry link for both: the ground station reaches the autopilot through lidarnav
//! (`gcs_link`), lidarnav routes both ways and watches the ground station's heartbeat.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_autopilot::frame::{encode, FrameReader};
use lidarnav_autopilot::gcs::GcsEvent;
use lidarnav_autopilot::mavlink::dialects::ardupilotmega::*;
use lidarnav_autopilot::mavlink::{MavHeader, MavlinkVersion};
use lidarnav_autopilot::{Autopilot, AutopilotConfig, AutopilotEvent, LinkStatus, Severity};
use std::net::UdpSocket;
use std::time::{Duration, Instant};

fn frame(sys: u32, comp: u8, msg: &MavMessage) -> Vec<u8> {
    encode(
        MavlinkVersion::V2,
        MavHeader {
            system_id: sys,
            component_id: comp,
            sequence: 7,
        },
        msg,
    )
}

fn heartbeat(mavtype: MavType, autopilot: MavAutopilot) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 4,
        mavtype,
        autopilot,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// A received message with its sender (system, component).
type Received = (u32, u8, MavMessage);

/// Everything that arrives on `s` for `t`, decoded, and the datagrams as they came.
fn collect(s: &UdpSocket, t: Duration) -> (Vec<Received>, Vec<Vec<u8>>) {
    s.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    let mut r = FrameReader::new();
    let (mut msgs, mut raw) = (Vec::new(), Vec::new());
    let t0 = Instant::now();
    let mut buf = [0u8; 2048];
    while t0.elapsed() < t {
        if let Ok(n) = s.recv(&mut buf) {
            raw.push(buf[..n].to_vec());
            r.push(&buf[..n]);
            while let Some(f) = r.next() {
                msgs.push((f.header.system_id, f.header.component_id, f.msg));
            }
        }
    }
    (msgs, raw)
}

#[test]
fn the_ground_station_reaches_the_autopilot_through_lidarnav_and_its_loss_is_seen() {
    let autopilot = UdpSocket::bind("127.0.0.1:0").unwrap();
    let ap = Autopilot::open(AutopilotConfig {
        link: format!("udpout:{}", autopilot.local_addr().unwrap()),
        gcs_link: Some("udpin:127.0.0.1:0".into()),
        gcs_heartbeat_timeout_s: 0.5,
        stream_rate_hz: 0.0,
        read_mission: false,
        ..Default::default()
    })
    .unwrap();
    let gcs_addr = ap.gcs_local_addr().unwrap();
    assert_eq!(ap.gcs_status(), Some(LinkStatus::Waiting));
    // the autopilot learns lidarnav's address from its heartbeat
    let mut buf = [0u8; 512];
    let (_, lidarnav) = autopilot.recv_from(&mut buf).unwrap();
    let gcs = UdpSocket::bind("127.0.0.1:0").unwrap();
    let gcs_hb = frame(
        255,
        190,
        &heartbeat(MavType::MAV_TYPE_GCS, MavAutopilot::MAV_AUTOPILOT_INVALID),
    );
    gcs.send_to(&gcs_hb, gcs_addr).unwrap();
    let arm = frame(
        255,
        190,
        &MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.0,
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
    );
    gcs.send_to(&arm, gcs_addr).unwrap();
    // the autopilot speaks: to everyone, and an ACK for lidarnav only
    std::thread::sleep(Duration::from_millis(100));
    let rover = heartbeat(
        MavType::MAV_TYPE_GROUND_ROVER,
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
    );
    autopilot.send_to(&frame(1, 1, &rover), lidarnav).unwrap();
    let for_lidarnav = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        result: MavResult::MAV_RESULT_ACCEPTED,
        target_system: 1,
        target_component: 191,
        ..Default::default()
    });
    autopilot
        .send_to(&frame(1, 1, &for_lidarnav), lidarnav)
        .unwrap();
    ap.wait_heartbeat(Duration::from_secs(2)).unwrap();
    assert_eq!(ap.gcs_status(), Some(LinkStatus::Up));
    ap.status_text(Severity::Info, "lidarnav here");

    // the autopilot got the ground station's bytes unchanged
    let (_, raw) = collect(&autopilot, Duration::from_millis(300));
    assert!(
        raw.contains(&arm),
        "the COMMAND_LONG did not reach the autopilot unchanged"
    );
    assert!(raw.contains(&gcs_hb));
    // the ground station got the autopilot's heartbeat and lidarnav's own frames, not the ACK
    // (lidarnav heartbeats at 1 Hz: a full period)
    let (got, _) = collect(&gcs, Duration::from_millis(1100));
    assert!(got
        .iter()
        .any(|(s, c, m)| (*s, *c) == (1, 1) && *m == rover));
    assert!(got
        .iter()
        .any(|(s, c, m)| (*s, *c) == (1, 191) && matches!(m, MavMessage::HEARTBEAT(_))));
    assert!(got.iter().any(
        |(_, _, m)| matches!(m, MavMessage::STATUSTEXT(t) if t.text.to_str() == Ok("lidarnav here"))
    ));
    assert!(
        !got.iter()
            .any(|(_, _, m)| matches!(m, MavMessage::COMMAND_ACK(_))),
        "{got:?}"
    );

    // the ground station goes quiet: lost after the time-out
    let t0 = Instant::now();
    while ap.gcs_status() != Some(LinkStatus::Lost) {
        assert!(
            t0.elapsed() < Duration::from_secs(2),
            "ground-station loss not seen"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let ev = ap.events();
    assert!(ev.contains(&AutopilotEvent::Gcs(GcsEvent::Connected(255))));
    assert!(ev.contains(&AutopilotEvent::Gcs(GcsEvent::Lost)));
    gcs.send_to(&gcs_hb, gcs_addr).unwrap();
    let t0 = Instant::now();
    while ap.gcs_status() != Some(LinkStatus::Up) {
        assert!(
            t0.elapsed() < Duration::from_secs(2),
            "ground-station return not seen"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}
