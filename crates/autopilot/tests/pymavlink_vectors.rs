//! Frames encoded by pymavlink (test-data/mavlink/pymavlink_vectors.jsonl): every one decodes
//! to pymavlink's fields, and encoding the decoded message gives pymavlink's bytes.
#![allow(deprecated)] // SET_MODE is in the vectors
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_autopilot::frame::{crc_extra, encode, FrameReader};
use lidarnav_autopilot::mavlink::dialects::ardupilotmega::MavMessage;
use lidarnav_autopilot::mavlink::{MavHeader, MavlinkVersion, Message};
use serde_json::Value;

fn vectors() -> Vec<Value> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../test-data/mavlink/pymavlink_vectors.jsonl"
    );
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

/// The message's fields as (pymavlink name, value), numbers as f64 (exact for every field
/// type here: floats are f32, integers below 2^53).
fn fields(m: &MavMessage) -> Vec<(&'static str, Value)> {
    let n = |x: f64| Value::from(x);
    match m {
        MavMessage::HEARTBEAT(d) => vec![
            ("type", n(d.mavtype as u32 as f64)),
            ("autopilot", n(d.autopilot as u32 as f64)),
            ("base_mode", n(d.base_mode.bits() as f64)),
            ("custom_mode", n(d.custom_mode as f64)),
            ("system_status", n(d.system_status as u32 as f64)),
            ("mavlink_version", n(d.mavlink_version as f64)),
        ],
        MavMessage::GPS_RAW_INT(d) => vec![
            ("time_usec", n(d.time_usec as f64)),
            ("fix_type", n(d.fix_type as u32 as f64)),
            ("lat", n(d.lat as f64)),
            ("lon", n(d.lon as f64)),
            ("alt", n(d.alt as f64)),
            ("eph", n(d.eph as f64)),
            ("epv", n(d.epv as f64)),
            ("vel", n(d.vel as f64)),
            ("cog", n(d.cog as f64)),
            ("satellites_visible", n(d.satellites_visible as f64)),
            ("alt_ellipsoid", n(d.alt_ellipsoid as f64)),
            ("h_acc", n(d.h_acc as f64)),
            ("v_acc", n(d.v_acc as f64)),
            ("vel_acc", n(d.vel_acc as f64)),
            ("hdg_acc", n(d.hdg_acc as f64)),
            ("yaw", n(d.yaw as f64)),
        ],
        MavMessage::ATTITUDE(d) => vec![
            ("time_boot_ms", n(d.time_boot_ms as f64)),
            ("roll", n(d.roll as f64)),
            ("pitch", n(d.pitch as f64)),
            ("yaw", n(d.yaw as f64)),
            ("rollspeed", n(d.rollspeed as f64)),
            ("pitchspeed", n(d.pitchspeed as f64)),
            ("yawspeed", n(d.yawspeed as f64)),
        ],
        MavMessage::GLOBAL_POSITION_INT(d) => vec![
            ("time_boot_ms", n(d.time_boot_ms as f64)),
            ("lat", n(d.lat as f64)),
            ("lon", n(d.lon as f64)),
            ("alt", n(d.alt as f64)),
            ("relative_alt", n(d.relative_alt as f64)),
            ("vx", n(d.vx as f64)),
            ("vy", n(d.vy as f64)),
            ("vz", n(d.vz as f64)),
            ("hdg", n(d.hdg as f64)),
        ],
        MavMessage::RC_CHANNELS_OVERRIDE(d) => {
            let c = [
                d.chan1_raw,
                d.chan2_raw,
                d.chan3_raw,
                d.chan4_raw,
                d.chan5_raw,
                d.chan6_raw,
                d.chan7_raw,
                d.chan8_raw,
                d.chan9_raw,
                d.chan10_raw,
                d.chan11_raw,
                d.chan12_raw,
                d.chan13_raw,
                d.chan14_raw,
                d.chan15_raw,
                d.chan16_raw,
                d.chan17_raw,
                d.chan18_raw,
            ];
            const NAMES: [&str; 18] = [
                "chan1_raw",
                "chan2_raw",
                "chan3_raw",
                "chan4_raw",
                "chan5_raw",
                "chan6_raw",
                "chan7_raw",
                "chan8_raw",
                "chan9_raw",
                "chan10_raw",
                "chan11_raw",
                "chan12_raw",
                "chan13_raw",
                "chan14_raw",
                "chan15_raw",
                "chan16_raw",
                "chan17_raw",
                "chan18_raw",
            ];
            let mut v = vec![
                ("target_system", n(d.target_system as f64)),
                ("target_component", n(d.target_component as f64)),
            ];
            v.extend(NAMES.iter().zip(c).map(|(k, x)| (*k, n(x as f64))));
            v
        }
        MavMessage::MISSION_COUNT(d) => vec![
            ("target_system", n(d.target_system as f64)),
            ("target_component", n(d.target_component as f64)),
            ("count", n(d.count as f64)),
            ("mission_type", n(d.mission_type as u32 as f64)),
            ("opaque_id", n(d.opaque_id as f64)),
        ],
        MavMessage::MISSION_REQUEST_INT(d) => vec![
            ("target_system", n(d.target_system as f64)),
            ("target_component", n(d.target_component as f64)),
            ("seq", n(d.seq as f64)),
            ("mission_type", n(d.mission_type as u32 as f64)),
        ],
        MavMessage::MISSION_ITEM_INT(d) => vec![
            ("target_system", n(d.target_system as f64)),
            ("target_component", n(d.target_component as f64)),
            ("seq", n(d.seq as f64)),
            ("frame", n(d.frame as u32 as f64)),
            ("command", n(d.command as u32 as f64)),
            ("current", n(d.current as f64)),
            ("autocontinue", n(d.autocontinue as f64)),
            ("param1", n(d.param1 as f64)),
            ("param2", n(d.param2 as f64)),
            ("param3", n(d.param3 as f64)),
            ("param4", n(d.param4 as f64)),
            ("x", n(d.x as f64)),
            ("y", n(d.y as f64)),
            ("z", n(d.z as f64)),
            ("mission_type", n(d.mission_type as u32 as f64)),
        ],
        MavMessage::MISSION_ACK(d) => vec![
            ("target_system", n(d.target_system as f64)),
            ("target_component", n(d.target_component as f64)),
            ("type", n(d.mavtype as u32 as f64)),
            ("mission_type", n(d.mission_type as u32 as f64)),
            ("opaque_id", n(d.opaque_id as f64)),
        ],
        MavMessage::COMMAND_LONG(d) => vec![
            ("target_system", n(d.target_system as f64)),
            ("target_component", n(d.target_component as f64)),
            ("command", n(d.command as u32 as f64)),
            ("confirmation", n(d.confirmation as f64)),
            ("param1", n(d.param1 as f64)),
            ("param2", n(d.param2 as f64)),
            ("param3", n(d.param3 as f64)),
            ("param4", n(d.param4 as f64)),
            ("param5", n(d.param5 as f64)),
            ("param6", n(d.param6 as f64)),
            ("param7", n(d.param7 as f64)),
        ],
        MavMessage::COMMAND_ACK(d) => vec![
            ("command", n(d.command as u32 as f64)),
            ("result", n(d.result as u32 as f64)),
            ("progress", n(d.progress as f64)),
            ("result_param2", n(d.result_param2 as f64)),
            ("target_system", n(d.target_system as f64)),
            ("target_component", n(d.target_component as f64)),
        ],
        MavMessage::SET_MODE(d) => vec![
            ("target_system", n(d.target_system as f64)),
            ("base_mode", n(d.base_mode.bits() as f64)),
            ("custom_mode", n(d.custom_mode as f64)),
        ],
        MavMessage::SET_POSITION_TARGET_GLOBAL_INT(d) => vec![
            ("time_boot_ms", n(d.time_boot_ms as f64)),
            ("target_system", n(d.target_system as f64)),
            ("target_component", n(d.target_component as f64)),
            ("coordinate_frame", n(d.coordinate_frame as u32 as f64)),
            ("type_mask", n(d.type_mask.bits() as f64)),
            ("lat_int", n(d.lat_int as f64)),
            ("lon_int", n(d.lon_int as f64)),
            ("alt", n(d.alt as f64)),
            ("vx", n(d.vx as f64)),
            ("vy", n(d.vy as f64)),
            ("vz", n(d.vz as f64)),
            ("afx", n(d.afx as f64)),
            ("afy", n(d.afy as f64)),
            ("afz", n(d.afz as f64)),
            ("yaw", n(d.yaw as f64)),
            ("yaw_rate", n(d.yaw_rate as f64)),
        ],
        MavMessage::DISTANCE_SENSOR(d) => vec![
            ("time_boot_ms", n(d.time_boot_ms as f64)),
            ("min_distance", n(d.min_distance as f64)),
            ("max_distance", n(d.max_distance as f64)),
            ("current_distance", n(d.current_distance as f64)),
            ("type", n(d.mavtype as u32 as f64)),
            ("id", n(d.id as f64)),
            ("orientation", n(d.orientation as u32 as f64)),
            ("covariance", n(d.covariance as f64)),
            ("horizontal_fov", n(d.horizontal_fov as f64)),
            ("vertical_fov", n(d.vertical_fov as f64)),
            (
                "quaternion",
                Value::from(d.quaternion.iter().map(|q| *q as f64).collect::<Vec<_>>()),
            ),
            ("signal_quality", n(d.signal_quality as f64)),
        ],
        MavMessage::STATUSTEXT(d) => vec![
            ("severity", n(d.severity as u32 as f64)),
            ("text", Value::from(d.text.to_str().unwrap())),
            ("id", n(d.id as f64)),
            ("chunk_seq", n(d.chunk_seq as f64)),
        ],
        MavMessage::OBSTACLE_DISTANCE(d) => vec![
            ("time_usec", n(d.time_usec as f64)),
            ("sensor_type", n(d.sensor_type as u32 as f64)),
            (
                "distances",
                Value::from(d.distances.iter().map(|x| *x as f64).collect::<Vec<_>>()),
            ),
            ("increment", n(d.increment as f64)),
            ("min_distance", n(d.min_distance as f64)),
            ("max_distance", n(d.max_distance as f64)),
            ("increment_f", n(d.increment_f as f64)),
            ("angle_offset", n(d.angle_offset as f64)),
            ("frame", n(d.frame as u32 as f64)),
        ],
        other => panic!("no field list for {}", other.message_name()),
    }
}

fn same(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => x.as_f64() == y.as_f64(),
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same(p, q))
        }
        _ => a == b,
    }
}

#[test]
fn every_pymavlink_frame_decodes_to_its_fields_and_encodes_to_its_bytes() {
    let vs = vectors();
    assert_eq!(vs.len(), 31);
    for v in &vs {
        let name = v["name"].as_str().unwrap();
        let bytes = hex(v["frame_hex"].as_str().unwrap());
        let mut r = FrameReader::new();
        r.push(&bytes);
        let f = r
            .next()
            .unwrap_or_else(|| panic!("{name}: no frame ({:?})", r.skips));
        assert!(
            r.next().is_none() && r.skips.is_empty(),
            "{name}: {:?}",
            r.skips
        );
        let version = match v["mavlink"].as_str().unwrap() {
            "v1" => MavlinkVersion::V1,
            _ => MavlinkVersion::V2,
        };
        assert_eq!(f.version, version, "{name}");
        assert_eq!(f.msg.message_name(), name);
        assert_eq!(f.msg.message_id(), v["msgid"].as_u64().unwrap() as u32);
        assert_eq!(
            crc_extra(f.msg.message_id()),
            Some(v["crc_extra"].as_u64().unwrap() as u8)
        );
        assert_eq!(f.header.sequence as u64, v["seq"].as_u64().unwrap());
        assert_eq!(f.header.system_id as u64, v["sysid"].as_u64().unwrap());
        assert_eq!(f.header.component_id as u64, v["compid"].as_u64().unwrap());
        let ours = fields(&f.msg);
        let theirs = v["fields"].as_object().unwrap();
        for (k, want) in theirs {
            let got = ours
                .iter()
                .find(|(n, _)| n == k)
                .unwrap_or_else(|| panic!("{name}: pymavlink field {k} not compared"));
            assert!(
                same(&got.1, want),
                "{name}.{k}: ours {} pymavlink {want}",
                got.1
            );
        }
        // fields the vector does not list (MAVLink 2 extensions of a v1 frame, or ones
        // pymavlink left out) decode as zero
        for (k, val) in &ours {
            if !theirs.contains_key(*k) {
                let zero = match val {
                    Value::Array(a) => a.iter().all(|x| x.as_f64() == Some(0.0)),
                    x => x.as_f64() == Some(0.0),
                };
                assert!(zero, "{name}.{k} = {val} is not in the vector");
            }
        }
        let header = MavHeader {
            system_id: f.header.system_id,
            component_id: f.header.component_id,
            sequence: f.header.sequence,
        };
        assert_eq!(
            encode(version, header, &f.msg),
            bytes,
            "{name} ({version:?}): re-encoded bytes differ"
        );
    }
}

#[test]
fn corrupted_frames_are_counted_not_decoded() {
    for v in vectors() {
        let bytes = hex(v["frame_hex"].as_str().unwrap());
        // a flipped payload bit fails the CRC
        let mut bad = bytes.clone();
        let i = bad.len() - 3;
        bad[i] ^= 0x10;
        let mut r = FrameReader::new();
        r.push(&bad);
        r.push(&bytes);
        r.finish();
        let f = r.next().unwrap_or_else(|| {
            panic!(
                "{}: no good copy after the bad one: {:?}",
                v["name"], r.skips
            )
        });
        assert!(r.next().is_none());
        assert!(r.skips.count("bad_crc") >= 1, "{}", v["name"]);
        assert_eq!(f.header.sequence as u64, v["seq"].as_u64().unwrap());
        assert_eq!(
            r.frame_bytes + r.skips.count("garbage_bytes") + r.skips.count("skipped_frame_bytes"),
            (bad.len() + bytes.len()) as u64
        );
        // truncated: nothing until the rest arrives
        let mut r = FrameReader::new();
        r.push(&bytes[..bytes.len() - 1]);
        assert!(r.next().is_none());
        r.push(&bytes[bytes.len() - 1..]);
        assert!(r.next().is_some());
    }
}
