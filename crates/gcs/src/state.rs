//! The server's side of the data: the publisher's slot (what the control loop hands over), the
//! world the server keeps, and each WebSocket client's pending changes.
//!
//! Back-pressure rule: nothing here is a queue of frames. The slot and each client's pending
//! set *merge* what arrives (the newest small state wins, voxel changes are merged per key,
//! the newest revolution of points replaces the previous one), so their size is bounded by the
//! map, never by how long a consumer was slow.
use std::collections::{HashMap, HashSet, VecDeque};

use crate::model::{
    AgentStatus, Event, MapSummary, RoverPose, SensorStatus, StateView, Update, VoxelKey,
};

/// Events kept for the state and for a (re)connecting page.
pub(crate) const EVENTS_KEPT: usize = 100;
/// Trail points kept (decimated by distance, then halved when full).
const TRAIL_MAX: usize = 4000;
/// Minimum spacing of trail points, m.
const TRAIL_STEP_M: f64 = 0.05;
/// A client whose pending voxel changes exceed this gets a fresh snapshot instead.
pub(crate) const CLIENT_PENDING_VOXELS_MAX: usize = 50_000;

/// A voxel key as streamed: 16-bit indices.
pub(crate) type Key16 = [i16; 3];

fn key16(k: VoxelKey) -> Option<Key16> {
    Some([
        i16::try_from(k[0]).ok()?,
        i16::try_from(k[1]).ok()?,
        i16::try_from(k[2]).ok()?,
    ])
}

/// The small, current-value part of an update.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Small {
    pub t: f64,
    pub pose: Option<RoverPose>,
    pub speed_mps: f64,
    pub command_speed_mps: f64,
    pub true_pose: Option<RoverPose>,
    pub agent: AgentStatus,
    pub waypoints: Vec<[f64; 2]>,
    pub current_waypoint: usize,
    pub sensors: Vec<SensorStatus>,
}

/// What the control loop published since the server last looked: merged, never queued.
#[derive(Debug, Default)]
pub(crate) struct Slot {
    pub small: Option<Small>,
    pub plan: Option<Vec<[f64; 2]>>,
    /// Voxel key → occupied (last change wins).
    pub voxels: HashMap<VoxelKey, bool>,
    pub points: Option<Vec<[f32; 3]>>,
    pub events: VecDeque<Event>,
    pub updates: u64,
}

impl Slot {
    /// Merges one update (the points already decimated).
    pub fn merge(&mut self, u: Update) {
        let sensors = if u.sensors.is_empty() {
            self.small
                .as_mut()
                .map(|s| std::mem::take(&mut s.sensors))
                .unwrap_or_default()
        } else {
            u.sensors
        };
        self.small = Some(Small {
            t: u.t,
            pose: u.pose,
            speed_mps: u.speed_mps,
            command_speed_mps: u.command_speed_mps,
            true_pose: u.true_pose,
            agent: u.agent,
            waypoints: u.waypoints,
            current_waypoint: u.current_waypoint,
            sensors,
        });
        if u.plan.is_some() {
            self.plan = u.plan;
        }
        for k in u.voxels_added {
            self.voxels.insert(k, true);
        }
        for k in u.voxels_removed {
            self.voxels.insert(k, false);
        }
        if u.points.is_some() {
            self.points = u.points;
        }
        for e in u.events {
            if self.events.len() == EVENTS_KEPT {
                self.events.pop_front();
            }
            self.events.push_back(e);
        }
        self.updates += 1;
    }
}

/// What changed in the world in one server step, to merge into every client's pending set.
#[derive(Debug, Default)]
pub(crate) struct Change {
    pub small: bool,
    pub plan: bool,
    pub voxels: Vec<(Key16, bool)>,
    pub points: bool,
    pub events: Vec<Event>,
}

impl Change {
    pub fn is_empty(&self) -> bool {
        !self.small
            && !self.plan
            && self.voxels.is_empty()
            && !self.points
            && self.events.is_empty()
    }
}

/// The server's copy of everything the page shows.
#[derive(Debug, Default)]
pub(crate) struct World {
    pub small: Small,
    pub plan: Vec<[f64; 2]>,
    pub voxels: HashSet<Key16>,
    pub dropped_voxels: u64,
    pub points: Vec<[f32; 3]>,
    pub events: VecDeque<Event>,
    pub trail: Vec<[f32; 2]>,
    pub updates: u64,
}

impl World {
    /// Applies what the loop published; returns what changed.
    pub fn apply(&mut self, slot: Slot) -> Change {
        let mut ch = Change::default();
        if let Some(small) = slot.small {
            if let Some(p) = small.pose {
                self.push_trail(p);
            }
            ch.small = small != self.small;
            self.small = small;
        }
        if let Some(plan) = slot.plan {
            ch.plan = plan != self.plan;
            self.plan = plan;
        }
        for (k, occ) in slot.voxels {
            let Some(k) = key16(k) else {
                self.dropped_voxels += 1;
                continue;
            };
            let changed = if occ {
                self.voxels.insert(k)
            } else {
                self.voxels.remove(&k)
            };
            if changed {
                ch.voxels.push((k, occ));
            }
        }
        if let Some(p) = slot.points {
            self.points = p;
            ch.points = true;
        }
        for e in slot.events {
            if self.events.len() == EVENTS_KEPT {
                self.events.pop_front();
            }
            self.events.push_back(e.clone());
            ch.events.push(e);
        }
        self.updates += slot.updates;
        ch
    }

    fn push_trail(&mut self, p: RoverPose) {
        let q = [p.x as f32, p.y as f32];
        if let Some(last) = self.trail.last() {
            let d = f64::from(last[0] - q[0]).hypot(f64::from(last[1] - q[1]));
            if d < TRAIL_STEP_M {
                return;
            }
        }
        if self.trail.len() >= TRAIL_MAX {
            // keep the whole history at half the density
            let halved: Vec<_> = self.trail.iter().step_by(2).copied().collect();
            self.trail = halved;
        }
        self.trail.push(q);
    }

    pub fn view(&self, voxel_size_m: f64, area: [[f64; 2]; 2], max_waypoints: usize) -> StateView {
        StateView {
            t: self.small.t,
            state: self.small.agent.state,
            reason: self.small.agent.reason.clone(),
            pose: self.small.pose,
            heading_deg: self.small.pose.map(|p| p.heading_deg()),
            speed_mps: self.small.speed_mps,
            command_speed_mps: self.small.command_speed_mps,
            true_pose: self.small.true_pose,
            waypoints: self.small.waypoints.clone(),
            current_waypoint: self.small.current_waypoint,
            plan: self.plan.clone(),
            sensors: self.small.sensors.clone(),
            events: self.events.iter().cloned().collect(),
            map: MapSummary {
                voxel_size_m,
                occupied: self.voxels.len(),
                dropped_voxels: self.dropped_voxels,
            },
            area,
            max_waypoints,
            updates: self.updates,
        }
    }
}

/// One WebSocket client's changes not sent yet: flags for the current-value parts (sent from
/// the world as it is when the client is ready: stale values are never sent) and the merged
/// voxel changes.
#[derive(Debug)]
pub(crate) struct ClientPending {
    pub snapshot: bool,
    pub small: bool,
    pub plan: bool,
    pub points: bool,
    pub voxels: HashMap<Key16, bool>,
    pub events: Vec<Event>,
    /// Frames merged into another because the client was not ready (for the stats).
    pub coalesced: u64,
}

impl Default for ClientPending {
    fn default() -> Self {
        ClientPending {
            snapshot: true,
            small: false,
            plan: false,
            points: false,
            voxels: HashMap::new(),
            events: Vec::new(),
            coalesced: 0,
        }
    }
}

impl ClientPending {
    pub fn is_empty(&self) -> bool {
        !self.snapshot
            && !self.small
            && !self.plan
            && !self.points
            && self.voxels.is_empty()
            && self.events.is_empty()
    }

    /// Merges a world change; a client too far behind is reset to a snapshot.
    pub fn merge(&mut self, ch: &Change) {
        if !self.is_empty() {
            self.coalesced += 1;
        }
        if self.snapshot {
            return; // the snapshot will carry everything
        }
        self.small |= ch.small;
        self.plan |= ch.plan;
        self.points |= ch.points;
        for &(k, occ) in &ch.voxels {
            self.voxels.insert(k, occ);
        }
        self.events.extend(ch.events.iter().cloned());
        if self.events.len() > EVENTS_KEPT {
            let drop = self.events.len() - EVENTS_KEPT;
            self.events.drain(..drop);
        }
        if self.voxels.len() > CLIENT_PENDING_VOXELS_MAX {
            self.reset_to_snapshot();
        }
    }

    pub fn reset_to_snapshot(&mut self) {
        let coalesced = self.coalesced;
        *self = ClientPending::default();
        self.coalesced = coalesced;
    }

    /// Takes everything pending, leaving the client up to date.
    pub fn take(&mut self) -> ClientPending {
        let coalesced = self.coalesced;
        let mut out = std::mem::replace(
            self,
            ClientPending {
                snapshot: false,
                coalesced,
                ..ClientPending::default()
            },
        );
        out.coalesced = coalesced;
        out
    }
}

/// Keeps at most `max` points, evenly spread over the revolution.
pub(crate) fn decimate(points: Vec<[f32; 3]>, max: usize) -> Vec<[f32; 3]> {
    if points.len() <= max || max == 0 {
        return if max == 0 { Vec::new() } else { points };
    }
    let n = points.len();
    (0..max).map(|i| points[i * n / max]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn upd(added: Vec<VoxelKey>, removed: Vec<VoxelKey>) -> Update {
        Update {
            voxels_added: added,
            voxels_removed: removed,
            ..Update::default()
        }
    }

    #[test]
    fn slot_merges_voxel_changes_last_wins() {
        let mut s = Slot::default();
        s.merge(upd(vec![[1, 2, 3], [4, 5, 6]], vec![]));
        s.merge(upd(vec![], vec![[1, 2, 3]]));
        s.merge(upd(vec![[7, 8, 9]], vec![]));
        assert_eq!(s.voxels.len(), 3);
        assert!(!s.voxels[&[1, 2, 3]]);
        assert_eq!(s.updates, 3);
        let mut w = World::default();
        let ch = w.apply(s);
        // removing a voxel the world never had is no change
        assert_eq!(ch.voxels.len(), 2);
        assert_eq!(w.voxels.len(), 2);
        assert!(w.voxels.contains(&[4, 5, 6]) && w.voxels.contains(&[7, 8, 9]));
    }

    #[test]
    fn out_of_range_voxels_are_counted_not_wrapped() {
        let mut s = Slot::default();
        s.merge(upd(
            vec![[40_000, 0, 0], [0, -40_000, 1], [1, 1, 1]],
            vec![],
        ));
        let mut w = World::default();
        w.apply(s);
        assert_eq!(w.voxels.len(), 1);
        assert_eq!(w.dropped_voxels, 2);
    }

    #[test]
    fn slot_keeps_last_sensors_when_an_update_has_none() {
        let mut s = Slot::default();
        let mut u = Update::default();
        u.sensors.push(SensorStatus {
            sensor: crate::model::SensorKind::Imu,
            rate_hz: Some(100.0),
            sync_offset_ms: None,
            fix: None,
            last_error: None,
            ok: true,
        });
        s.merge(u);
        s.merge(Update::default());
        assert_eq!(s.small.as_ref().map(|s| s.sensors.len()), Some(1));
    }

    #[test]
    fn events_are_bounded() {
        let mut s = Slot::default();
        for i in 0..(EVENTS_KEPT + 50) {
            let mut u = Update::default();
            u.events.push(Event {
                t: i as f64,
                kind: crate::model::EventKind::Other,
                code: "x".into(),
                detail: String::new(),
            });
            s.merge(u);
        }
        assert_eq!(s.events.len(), EVENTS_KEPT);
        assert_eq!(s.events.front().map(|e| e.t), Some(50.0));
    }

    #[test]
    fn a_client_far_behind_gets_a_snapshot_instead() {
        let mut c = ClientPending::default();
        let _ = c.take();
        assert!(c.is_empty());
        let ch = Change {
            voxels: (0..(CLIENT_PENDING_VOXELS_MAX / 5 + 10) as i16)
                .flat_map(|i| (0..5).map(move |j| ([i, j, 0], true)))
                .collect(),
            ..Change::default()
        };
        c.merge(&ch);
        assert!(c.snapshot);
        assert!(c.voxels.is_empty());
    }

    #[test]
    fn trail_is_bounded_and_spaced() {
        let mut w = World::default();
        for i in 0..20_000 {
            let s = Slot {
                small: Some(Small {
                    pose: Some(RoverPose {
                        x: i as f64 * 0.01,
                        y: 0.0,
                        yaw: 0.0,
                    }),
                    ..Small::default()
                }),
                ..Slot::default()
            };
            w.apply(s);
        }
        assert!(w.trail.len() <= TRAIL_MAX);
        assert!(w.trail.len() > TRAIL_MAX / 4);
        let last = w.trail.last().copied().unwrap();
        assert!((last[0] - 199.99).abs() < 0.1, "{last:?}");
    }

    #[test]
    fn decimate_spreads_points() {
        let pts: Vec<[f32; 3]> = (0..1000).map(|i| [i as f32, 0.0, 0.0]).collect();
        let d = decimate(pts.clone(), 10);
        assert_eq!(d.len(), 10);
        assert_eq!(d[0][0], 0.0);
        assert_eq!(d[9][0], 900.0);
        assert_eq!(decimate(pts.clone(), 2000).len(), 1000);
        assert!(decimate(pts, 0).is_empty());
    }
}
