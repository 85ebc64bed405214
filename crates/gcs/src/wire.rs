//! The WebSocket frames (documented in ARCHITECTURE.md, crates/gcs).
//!
//! - Text frames: JSON objects with `"type": "snapshot"` (everything: sent first on every
//!   connection and after a client fell too far behind) or `"type": "delta"` (the current small
//!   state, the plan when it changed, the new events).
//! - Binary frames, little-endian, for the bulky parts:
//!   - voxels: `b'V'`, op (`0` = reset: the adds are the whole map, `1` = changes), 2 bytes
//!     zero, `u32` adds, `u32` removes, then `(i16 i, i16 j, i16 k)` per add, then per remove;
//!   - points: `b'P'`, 3 bytes zero, `u32` n, `f32` origin x, y, z, then `(i16, i16, i16)`
//!     per point in centimetres from the origin.
use serde::Serialize;

use crate::model::{AgentStateKind, Event, RoverPose, SensorStatus};
use crate::state::{Key16, Small, World};

/// Opcode of a voxel frame that replaces the whole map.
pub const VOXELS_RESET: u8 = 0;
/// Opcode of a voxel frame of changes.
pub const VOXELS_DELTA: u8 = 1;

/// The JSON frame.
#[derive(Serialize)]
pub(crate) struct StateFrame<'a> {
    #[serde(rename = "type")]
    pub kind: &'static str,
    pub t: f64,
    pub state: AgentStateKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<&'a str>,
    pub pose: Option<RoverPose>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heading_deg: Option<f64>,
    pub speed_mps: f64,
    pub command_speed_mps: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub true_pose: Option<RoverPose>,
    pub waypoints: &'a [[f64; 2]],
    pub current_waypoint: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<&'a [[f64; 2]]>,
    pub sensors: &'a [SensorStatus],
    pub events: Vec<&'a Event>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trail: Option<&'a [[f32; 2]]>,
    pub occupied: usize,
    /// Static parts, in the snapshot only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub config: Option<PageConfig>,
}

/// What the page needs to know once.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct PageConfig {
    pub voxel_size_m: f64,
    pub height_range_m: [f64; 2],
    pub area: [[f64; 2]; 2],
    pub max_waypoints: usize,
}

impl<'a> StateFrame<'a> {
    pub fn new(kind: &'static str, small: &'a Small, world: &'a World) -> Self {
        StateFrame {
            kind,
            t: small.t,
            state: small.agent.state,
            reason: small.agent.reason.as_deref(),
            pose: small.pose,
            heading_deg: small.pose.map(|p| p.heading_deg()),
            speed_mps: small.speed_mps,
            command_speed_mps: small.command_speed_mps,
            true_pose: small.true_pose,
            waypoints: &small.waypoints,
            current_waypoint: small.current_waypoint,
            plan: None,
            sensors: &small.sensors,
            events: Vec::new(),
            trail: None,
            occupied: world.voxels.len(),
            config: None,
        }
    }
}

/// Encodes a voxel frame.
pub(crate) fn voxel_frame(op: u8, added: &[Key16], removed: &[Key16]) -> Vec<u8> {
    let mut b = Vec::with_capacity(12 + 6 * (added.len() + removed.len()));
    b.extend_from_slice(&[b'V', op, 0, 0]);
    b.extend_from_slice(&(added.len() as u32).to_le_bytes());
    b.extend_from_slice(&(removed.len() as u32).to_le_bytes());
    for k in added.iter().chain(removed) {
        for c in k {
            b.extend_from_slice(&c.to_le_bytes());
        }
    }
    b
}

/// Encodes a points frame; points farther than ±327 m from the origin (the middle of the
/// points' bounds) are left out.
pub(crate) fn points_frame(points: &[[f32; 3]]) -> Vec<u8> {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points.iter().filter(|p| p.iter().all(|c| c.is_finite())) {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let origin: [f32; 3] = if lo[0].is_finite() {
        std::array::from_fn(|a| ((lo[a] + hi[a]) * 0.5).round())
    } else {
        [0.0; 3]
    };
    let mut body = Vec::with_capacity(6 * points.len());
    let mut n = 0u32;
    'points: for p in points {
        let mut q = [0i16; 3];
        for a in 0..3 {
            let cm = ((p[a] - origin[a]) * 100.0).round();
            if !cm.is_finite() || cm.abs() > f32::from(i16::MAX) {
                continue 'points;
            }
            q[a] = cm as i16;
        }
        for c in q {
            body.extend_from_slice(&c.to_le_bytes());
        }
        n += 1;
    }
    let mut b = Vec::with_capacity(20 + body.len());
    b.extend_from_slice(&[b'P', 0, 0, 0]);
    b.extend_from_slice(&n.to_le_bytes());
    for c in origin {
        b.extend_from_slice(&c.to_le_bytes());
    }
    b.extend_from_slice(&body);
    b
}

/// A decoded voxel frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VoxelFrame {
    /// [`VOXELS_RESET`] or [`VOXELS_DELTA`].
    pub op: u8,
    pub added: Vec<[i16; 3]>,
    pub removed: Vec<[i16; 3]>,
}

/// Decodes a voxel frame (for tests and clients written in Rust).
pub fn decode_voxel_frame(b: &[u8]) -> Option<VoxelFrame> {
    if b.len() < 12 || b[0] != b'V' {
        return None;
    }
    let na = u32::from_le_bytes(b[4..8].try_into().ok()?) as usize;
    let nr = u32::from_le_bytes(b[8..12].try_into().ok()?) as usize;
    if b.len() != 12 + 6 * na.checked_add(nr)? {
        return None;
    }
    let key = |i: usize| -> [i16; 3] {
        let o = 12 + 6 * i;
        std::array::from_fn(|a| i16::from_le_bytes([b[o + 2 * a], b[o + 2 * a + 1]]))
    };
    Some(VoxelFrame {
        op: b[1],
        added: (0..na).map(key).collect(),
        removed: (na..na + nr).map(key).collect(),
    })
}

/// Decodes a points frame (for tests and clients written in Rust), in metres.
pub fn decode_points_frame(b: &[u8]) -> Option<Vec<[f32; 3]>> {
    if b.len() < 20 || b[0] != b'P' {
        return None;
    }
    let n = u32::from_le_bytes(b[4..8].try_into().ok()?) as usize;
    if b.len() != 20 + 6 * n {
        return None;
    }
    let f = |o: usize| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    let origin = [f(8), f(12), f(16)];
    Some(
        (0..n)
            .map(|i| {
                let o = 20 + 6 * i;
                std::array::from_fn(|a| {
                    origin[a]
                        + f32::from(i16::from_le_bytes([b[o + 2 * a], b[o + 2 * a + 1]])) / 100.0
                })
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn voxel_frames_round_trip(
            added in proptest::collection::vec(any::<[i16; 3]>(), 0..200),
            removed in proptest::collection::vec(any::<[i16; 3]>(), 0..200),
            op in 0u8..2,
        ) {
            let b = voxel_frame(op, &added, &removed);
            prop_assert_eq!(decode_voxel_frame(&b), Some(VoxelFrame { op, added, removed }));
        }

        #[test]
        fn points_frames_round_trip_to_a_centimetre(
            centre in proptest::array::uniform3(-5000.0f32..5000.0),
            offsets in proptest::collection::vec(proptest::array::uniform3(-150.0f32..150.0), 1..300),
        ) {
            let pts: Vec<[f32; 3]> = offsets
                .iter()
                .map(|o| [centre[0] + o[0], centre[1] + o[1], centre[2] + o[2]])
                .collect();
            let b = points_frame(&pts);
            let back = decode_points_frame(&b).unwrap();
            prop_assert_eq!(back.len(), pts.len());
            for (p, q) in pts.iter().zip(&back) {
                for a in 0..3 {
                    // half a centimetre of rounding plus f32 resolution at 5 km
                    prop_assert!((p[a] - q[a]).abs() < 0.006, "{:?} vs {:?}", p, q);
                }
            }
        }
    }

    #[test]
    fn far_and_non_finite_points_are_left_out() {
        let pts = [
            [0.0, 0.0, 0.0],
            [1000.0, 0.0, 0.0],
            [f32::NAN, 0.0, 0.0],
            [10.0, 0.0, 0.0],
        ];
        let back = decode_points_frame(&points_frame(&pts)).unwrap();
        // origin is the middle of [0, 1000]: 0 and 1000 are 500 m away, 10 m too
        assert!(back.is_empty(), "{back:?}");
        let back = decode_points_frame(&points_frame(&pts[..1])).unwrap();
        assert_eq!(back, vec![[0.0, 0.0, 0.0]]);
        assert!(decode_points_frame(&points_frame(&[])).unwrap().is_empty());
    }

    #[test]
    fn truncated_frames_are_refused() {
        let b = voxel_frame(VOXELS_DELTA, &[[1, 2, 3]], &[]);
        assert!(decode_voxel_frame(&b[..b.len() - 1]).is_none());
        let b = points_frame(&[[1.0, 2.0, 3.0]]);
        assert!(decode_points_frame(&b[..b.len() - 1]).is_none());
    }
}
