//! JSON-encoded Foxglove schemas, so a recorded run replays in Foxglove: `foxglove.PointCloud`,
//! `foxglove.PoseInFrame`, `foxglove.PosesInFrame` and `foxglove.FrameTransform`, as JSON messages with their JSON
//! schemas (the field layout of Foxglove's published schemas; `bytes` fields are base64).
use crate::{RecordWriter, Result};
use base64::Engine as _;
use lidarnav_core::{CloudPoint, HostTime, Pose3};
use serde::Serialize;
use std::io::{Seek, Write};

/// Foxglove time stamp.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl From<HostTime> for Time {
    /// Times before 1970 or after 2106 saturate.
    fn from(t: HostTime) -> Self {
        let ns = t.as_nanos().max(0);
        let sec = (ns / 1_000_000_000).min(u32::MAX as i64) as u32;
        Time {
            sec,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

/// `foxglove.Pose`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

impl From<&Pose3> for Pose {
    fn from(p: &Pose3) -> Self {
        let (t, q) = (p.translation, p.rotation);
        Pose {
            position: Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            orientation: Quaternion {
                x: q.x,
                y: q.y,
                z: q.z,
                w: q.w,
            },
        }
    }
}

/// `foxglove.PoseInFrame`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PoseInFrame {
    pub timestamp: Time,
    pub frame_id: String,
    pub pose: Pose,
}

/// `foxglove.PosesInFrame`: a path (a plan) as poses in one frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PosesInFrame {
    pub timestamp: Time,
    pub frame_id: String,
    pub poses: Vec<Pose>,
}

/// `foxglove.FrameTransform`: the pose of `child_frame_id` in `parent_frame_id`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameTransform {
    pub timestamp: Time,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// `foxglove.PackedElementField`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct PackedElementField {
    pub name: String,
    pub offset: u32,
    /// `foxglove.NumericType`: 1 UINT8, 2 INT8, 3 UINT16, 4 INT16, 5 UINT32, 6 INT32,
    /// 7 FLOAT32, 8 FLOAT64.
    #[serde(rename = "type")]
    pub ty: u8,
}

/// `foxglove.PointCloud`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PointCloud {
    pub timestamp: Time,
    pub frame_id: String,
    pub pose: Pose,
    pub point_stride: u32,
    pub fields: Vec<PackedElementField>,
    /// base64 of the packed points.
    pub data: String,
}

/// Bytes per point of [`point_cloud`]: x y z intensity as FLOAT32, ring UINT16, return type
/// UINT8, one pad byte.
pub const POINT_STRIDE: u32 = 20;

/// Packs points as x y z intensity (FLOAT32), ring (UINT16), return_type (UINT8); the pose is
/// the cloud frame's origin in `frame_id` (identity for points already in `frame_id`).
pub fn point_cloud(
    time: HostTime,
    frame_id: &str,
    pose: &Pose3,
    points: &[CloudPoint],
) -> PointCloud {
    let mut data = Vec::with_capacity(points.len() * POINT_STRIDE as usize);
    for p in points {
        data.extend_from_slice(&p.x.to_le_bytes());
        data.extend_from_slice(&p.y.to_le_bytes());
        data.extend_from_slice(&p.z.to_le_bytes());
        data.extend_from_slice(&(p.intensity as f32).to_le_bytes());
        data.extend_from_slice(&(p.ring as u16).to_le_bytes());
        data.push(p.return_type.code());
        data.push(0);
    }
    let f = |name: &str, offset, ty| PackedElementField {
        name: name.into(),
        offset,
        ty,
    };
    PointCloud {
        timestamp: time.into(),
        frame_id: frame_id.into(),
        pose: pose.into(),
        point_stride: POINT_STRIDE,
        fields: vec![
            f("x", 0, 7),
            f("y", 4, 7),
            f("z", 8, 7),
            f("intensity", 12, 7),
            f("ring", 16, 3),
            f("return_type", 18, 1),
        ],
        data: base64::engine::general_purpose::STANDARD.encode(&data),
    }
}

const TIME: &str = r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}}"#;
const VEC3: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
const QUAT: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#;

fn pose_schema() -> String {
    format!(r#"{{"type":"object","properties":{{"position":{VEC3},"orientation":{QUAT}}}}}"#)
}

/// JSON schema of `foxglove.PoseInFrame`.
pub fn pose_in_frame_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PoseInFrame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"pose":{}}}}}"#,
        pose_schema()
    )
}

/// JSON schema of `foxglove.PosesInFrame`.
pub fn poses_in_frame_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PosesInFrame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"poses":{{"type":"array","items":{}}}}}}}"#,
        pose_schema()
    )
}

/// JSON schema of `foxglove.FrameTransform`.
pub fn frame_transform_schema() -> String {
    format!(
        r#"{{"title":"foxglove.FrameTransform","type":"object","properties":{{"timestamp":{TIME},"parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},"translation":{VEC3},"rotation":{QUAT}}}}}"#
    )
}

/// JSON schema of `foxglove.PointCloud`.
pub fn point_cloud_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PointCloud","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"pose":{},"point_stride":{{"type":"integer","minimum":0}},"fields":{{"type":"array","items":{{"type":"object","properties":{{"name":{{"type":"string"}},"offset":{{"type":"integer","minimum":0}},"type":{{"type":"integer","enum":[0,1,2,3,4,5,6,7,8]}}}}}}}},"data":{{"type":"string","contentEncoding":"base64"}}}}}}"#,
        pose_schema()
    )
}

/// One message of a Foxglove schema, as run.mcap writes it and the live stream sends it
/// (JSON encoding, JSON schema): one type, so the two can never differ.
#[derive(Clone, Debug, PartialEq)]
pub enum FoxgloveMessage {
    Pose(PoseInFrame),
    Poses(PosesInFrame),
    Transform(FrameTransform),
    Cloud(PointCloud),
}

/// The Foxglove schemas lidarnav writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FoxgloveSchema {
    PoseInFrame,
    PosesInFrame,
    FrameTransform,
    PointCloud,
}

impl FoxgloveSchema {
    /// The schema's name (`foxglove.PoseInFrame`, …).
    pub fn name(self) -> &'static str {
        match self {
            FoxgloveSchema::PoseInFrame => "foxglove.PoseInFrame",
            FoxgloveSchema::PosesInFrame => "foxglove.PosesInFrame",
            FoxgloveSchema::FrameTransform => "foxglove.FrameTransform",
            FoxgloveSchema::PointCloud => "foxglove.PointCloud",
        }
    }

    /// The JSON schema (schema encoding `jsonschema`; messages are encoded `json`).
    pub fn schema(self) -> String {
        match self {
            FoxgloveSchema::PoseInFrame => pose_in_frame_schema(),
            FoxgloveSchema::PosesInFrame => poses_in_frame_schema(),
            FoxgloveSchema::FrameTransform => frame_transform_schema(),
            FoxgloveSchema::PointCloud => point_cloud_schema(),
        }
    }
}

impl FoxgloveMessage {
    /// A `foxglove.PoseInFrame`.
    pub fn pose(time: HostTime, frame_id: &str, pose: &Pose3) -> Self {
        FoxgloveMessage::Pose(PoseInFrame {
            timestamp: time.into(),
            frame_id: frame_id.into(),
            pose: pose.into(),
        })
    }

    /// A `foxglove.PosesInFrame` (a planned path).
    pub fn poses(time: HostTime, frame_id: &str, poses: &[Pose3]) -> Self {
        FoxgloveMessage::Poses(PosesInFrame {
            timestamp: time.into(),
            frame_id: frame_id.into(),
            poses: poses.iter().map(Pose::from).collect(),
        })
    }

    /// A `foxglove.FrameTransform`: `child` in `parent` (the [`Pose3`] mapping child to parent).
    pub fn transform(time: HostTime, parent: &str, child: &str, pose: &Pose3) -> Self {
        let p: Pose = pose.into();
        FoxgloveMessage::Transform(FrameTransform {
            timestamp: time.into(),
            parent_frame_id: parent.into(),
            child_frame_id: child.into(),
            translation: p.position,
            rotation: p.orientation,
        })
    }

    /// A `foxglove.PointCloud` (see [`point_cloud`]).
    pub fn cloud(time: HostTime, frame_id: &str, pose: &Pose3, points: &[CloudPoint]) -> Self {
        FoxgloveMessage::Cloud(point_cloud(time, frame_id, pose, points))
    }

    pub fn schema(&self) -> FoxgloveSchema {
        match self {
            FoxgloveMessage::Pose(_) => FoxgloveSchema::PoseInFrame,
            FoxgloveMessage::Poses(_) => FoxgloveSchema::PosesInFrame,
            FoxgloveMessage::Transform(_) => FoxgloveSchema::FrameTransform,
            FoxgloveMessage::Cloud(_) => FoxgloveSchema::PointCloud,
        }
    }

    /// The message's JSON bytes (what run.mcap stores and the live stream sends).
    pub fn to_json(&self) -> serde_json::Result<Vec<u8>> {
        match self {
            FoxgloveMessage::Pose(m) => serde_json::to_vec(m),
            FoxgloveMessage::Poses(m) => serde_json::to_vec(m),
            FoxgloveMessage::Transform(m) => serde_json::to_vec(m),
            FoxgloveMessage::Cloud(m) => serde_json::to_vec(m),
        }
    }
}

impl<W: Write + Seek> RecordWriter<W> {
    /// Writes a Foxglove message on `topic` (JSON, with its JSON schema).
    pub fn write_foxglove(
        &mut self,
        topic: &str,
        log_time: HostTime,
        msg: &FoxgloveMessage,
    ) -> Result<()> {
        let s = msg.schema();
        match msg {
            FoxgloveMessage::Pose(m) => {
                self.write_json_with_schema(topic, s.name(), &s.schema(), log_time, m)
            }
            FoxgloveMessage::Poses(m) => {
                self.write_json_with_schema(topic, s.name(), &s.schema(), log_time, m)
            }
            FoxgloveMessage::Transform(m) => {
                self.write_json_with_schema(topic, s.name(), &s.schema(), log_time, m)
            }
            FoxgloveMessage::Cloud(m) => {
                self.write_json_with_schema(topic, s.name(), &s.schema(), log_time, m)
            }
        }
    }

    /// Writes a `foxglove.PointCloud` on `topic` (see [`point_cloud`]).
    pub fn write_point_cloud(
        &mut self,
        topic: &str,
        log_time: HostTime,
        frame_id: &str,
        pose: &Pose3,
        points: &[CloudPoint],
    ) -> Result<()> {
        let m = FoxgloveMessage::cloud(log_time, frame_id, pose, points);
        self.write_foxglove(topic, log_time, &m)
    }

    /// Writes a `foxglove.PoseInFrame` on `topic`.
    pub fn write_pose(
        &mut self,
        topic: &str,
        log_time: HostTime,
        frame_id: &str,
        pose: &Pose3,
    ) -> Result<()> {
        let m = FoxgloveMessage::pose(log_time, frame_id, pose);
        self.write_foxglove(topic, log_time, &m)
    }

    /// Writes a `foxglove.PosesInFrame` on `topic` (a planned path).
    pub fn write_poses(
        &mut self,
        topic: &str,
        log_time: HostTime,
        frame_id: &str,
        poses: &[Pose3],
    ) -> Result<()> {
        let m = FoxgloveMessage::poses(log_time, frame_id, poses);
        self.write_foxglove(topic, log_time, &m)
    }

    /// Writes a `foxglove.FrameTransform` (`child` in `parent`, i.e. the [`Pose3`] mapping child
    /// to parent) on `topic` (Foxglove's convention is `/tf`).
    pub fn write_frame_transform(
        &mut self,
        topic: &str,
        log_time: HostTime,
        parent: &str,
        child: &str,
        pose: &Pose3,
    ) -> Result<()> {
        let m = FoxgloveMessage::transform(log_time, parent, child, pose);
        self.write_foxglove(topic, log_time, &m)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use lidarnav_core::DVec3;

    /// Every message's JSON has exactly the properties its schema lists (recursively for
    /// nested objects), and every schema is valid JSON titled with the Foxglove name.
    fn same_shape(schema: &serde_json::Value, msg: &serde_json::Value, at: &str) {
        let props = schema["properties"].as_object().unwrap();
        let obj = msg.as_object().unwrap();
        let mut a: Vec<_> = props.keys().collect();
        let mut b: Vec<_> = obj.keys().collect();
        a.sort();
        b.sort();
        assert_eq!(a, b, "{at}");
        for (k, s) in props {
            if s.get("properties").is_some() {
                same_shape(s, &obj[k], &format!("{at}.{k}"));
            }
            if let (Some(items), Some(arr)) = (s.get("items"), obj[k].as_array()) {
                if items.get("properties").is_some() {
                    for v in arr {
                        same_shape(items, v, &format!("{at}.{k}[]"));
                    }
                }
            }
        }
    }

    #[test]
    fn messages_match_their_schemas() {
        let p = Pose3::new(lidarnav_core::DQuat::IDENTITY, DVec3::new(1.0, 2.0, 3.0));
        let t = HostTime::from_secs_f64(1.5);
        let cases: Vec<(String, &str, serde_json::Value)> = vec![
            (
                pose_in_frame_schema(),
                "foxglove.PoseInFrame",
                serde_json::to_value(PoseInFrame {
                    timestamp: t.into(),
                    frame_id: "map".into(),
                    pose: (&p).into(),
                })
                .unwrap(),
            ),
            (
                poses_in_frame_schema(),
                "foxglove.PosesInFrame",
                serde_json::to_value(PosesInFrame {
                    timestamp: t.into(),
                    frame_id: "map".into(),
                    poses: vec![(&p).into(), (&p).into()],
                })
                .unwrap(),
            ),
            (
                point_cloud_schema(),
                "foxglove.PointCloud",
                serde_json::to_value(point_cloud(t, "map", &p, &[])).unwrap(),
            ),
        ];
        for (schema, title, msg) in cases {
            let s: serde_json::Value = serde_json::from_str(&schema).unwrap();
            assert_eq!(s["title"], title);
            same_shape(&s, &msg, title);
        }
    }

    /// What `write_foxglove` stores is `to_json`'s bytes, with the schema of `schema()`: the
    /// live stream (which sends `to_json`) and run.mcap cannot differ.
    #[test]
    fn recorded_bytes_are_the_live_bytes() {
        let p = Pose3::new(
            lidarnav_core::DQuat::from_rotation_z(0.3),
            DVec3::new(1.0, -2.0, 0.25),
        );
        let t = HostTime::from_secs_f64(1_700_000_000.25);
        let pts = [CloudPoint {
            x: 1.0,
            y: 2.0,
            z: 3.0,
            ..Default::default()
        }];
        let msgs = [
            FoxgloveMessage::pose(t, "map", &p),
            FoxgloveMessage::poses(t, "map", &[p, p]),
            FoxgloveMessage::transform(t, "map", "base_link", &p),
            FoxgloveMessage::cloud(t, "map", &p, &pts),
        ];
        let mut buf = std::io::Cursor::new(Vec::new());
        {
            let mut w = RecordWriter::new(&mut buf, crate::WriterOptions::default()).unwrap();
            for (i, m) in msgs.iter().enumerate() {
                w.write_foxglove(&format!("/t{i}"), t, m).unwrap();
            }
            w.finish().unwrap();
        }
        buf.set_position(0);
        let mut r = crate::McapReader::new(buf).unwrap();
        let mut n = 0;
        while let Some(rec) = r.next_message() {
            let rec = rec.unwrap();
            let i: usize = rec.channel.topic[2..].parse().unwrap();
            let m = &msgs[i];
            assert_eq!(rec.data, m.to_json().unwrap(), "{}", rec.channel.topic);
            assert_eq!(rec.log_time, t);
            let (name, enc, data) = rec.channel.schema.clone().unwrap();
            assert_eq!(name, m.schema().name());
            assert_eq!(enc, crate::JSON_SCHEMA_ENCODING);
            assert_eq!(data, m.schema().schema().into_bytes());
            assert_eq!(rec.channel.message_encoding, crate::JSON_ENCODING);
            n += 1;
        }
        assert_eq!(n, msgs.len());
    }
}
