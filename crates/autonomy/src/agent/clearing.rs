//! Free-space evidence from laser firings without a return (the VLP-16's distance 0): a beam
//! that met nothing within the sensor's range crossed free space all along, so it clears the
//! map along its ray up to `MapConfig::no_return_clear_m` (and to `NO_RETURN_TOP_M` above the
//! LiDAR). A return's own ray clears only up to what it hit: in the open, where the beams at
//! and above the LiDAR's height meet nothing, nothing else ever clears what a walking person
//! left there (see ARCHITECTURE.md, "No ghosts in the map").
use super::Agent;
use lidarnav_core::{DVec3, HostTime};

/// A clearing ray ends this far above the LiDAR, m (above a standing person's head).
pub const NO_RETURN_TOP_M: f64 = 1.6;
/// One azimuth column in this many is used (the VLP-16 fires 12 per packet, 0.2° apart at
/// 10 Hz: every 4th is 0.8°, 14 cm apart at 10 m — finer than the map's voxels).
pub const NO_RETURN_EVERY: usize = 4;

impl Agent {
    /// The clearing rays of one packet's firings without a return, as end points (map frame)
    /// for the next map update. Beams pointing below the horizon are not used: one of them
    /// meets the ground within range unless something absorbs it, which is no evidence of
    /// free space.
    pub(super) fn collect_no_returns(&mut self, _host: HostTime, payload: &[u8]) {
        let range = self.cfg.map.no_return_clear_m;
        if range <= 0.0 {
            return;
        }
        let Some((_, pose)) = self.pose else {
            return;
        };
        self.no_return_dirs.clear();
        if self.no_return_ends.len() > 100_000 {
            // no map update for a long while (no pose, no points): old rays are stale anyway
            self.no_return_ends.clear();
        }
        if self
            .nr_decoder
            .no_returns(payload, NO_RETURN_EVERY, &mut self.no_return_dirs)
            .is_err()
        {
            return;
        }
        let n0 = self.no_return_ends.len();
        let lidar = self.cfg.settings.mounts.lidar.pose();
        let rot = pose.rotation * lidar.rotation;
        let o = pose.transform_point(lidar.translation);
        for r in &self.no_return_dirs {
            if r.elevation < 0.0 {
                continue;
            }
            let d = rot
                * DVec3::new(
                    f64::from(r.dir[0]),
                    f64::from(r.dir[1]),
                    f64::from(r.dir[2]),
                );
            let len = if d.z > 1e-6 {
                range.min(NO_RETURN_TOP_M / d.z)
            } else {
                range
            };
            let e = o + d * len;
            self.no_return_ends
                .push([e.x as f32, e.y as f32, e.z as f32]);
        }
        self.metrics.no_return_rays += (self.no_return_ends.len() - n0) as u64;
    }
}

impl Agent {
    /// Lowers (by the map's miss, or the weak miss of `MapConfig::no_return_miss_p` once
    /// confirmed) every voxel that the rays
    /// `kn` of firings without a return cross and that the map holds as occupied — unless a
    /// return of the same update hit it (`hits`, sorted) or it is a confirmed floor voxel
    /// (the floor rule of the returns' misses). Unknown and free voxels are left alone: no
    /// new nodes in the air, and the work is a merge of the rays' sorted keys with the
    /// occupied ones.
    pub(super) fn clear_along_no_returns(&mut self, kn: lidarnav_octree::ScanKeys, hits: &[u64]) {
        let mut keys = kn.free;
        keys.extend_from_slice(&kn.occupied);
        keys.sort_unstable();
        keys.dedup();
        let (Some(&lo), Some(&hi)) = (keys.first(), keys.last()) else {
            return;
        };
        let mut cand = Vec::new();
        let mut it = keys.iter().peekable();
        for &occ in self.occupied_keys.range(lo..=hi) {
            while it.next_if(|k| **k < occ).is_some() {}
            if it.peek() == Some(&&occ) && hits.binary_search(&occ).is_err() {
                cand.push(occ);
            }
        }
        self.protect_floor(&mut cand);
        let lo = |p: f64| {
            let p = p.clamp(1e-6, 1.0 - 1e-6);
            (p / (1.0 - p)).ln() as f32
        };
        let weak = lo(self.cfg.map.no_return_miss_p.min(0.5));
        let confirmed = lo(self.cfg.map.floor_confirmed_p);
        let miss = lo(self.cfg.map.prob_miss);
        for m in cand {
            let key = lidarnav_octree::OcTreeKey::from_morton(m);
            // seen once or twice: the map's own miss; confirmed: the weak one (a person who
            // stood still fades in a couple of seconds of such rays, a post they pass beside
            // gets its hit every revolution)
            let u = match self.tree.search(key) {
                Some(n) if n.log_odds >= confirmed => weak,
                _ => miss,
            };
            self.tree.update_node(key, u, false);
        }
    }

    /// Brings the set of occupied voxels up to date with the map's changes since the last
    /// reset of its change detection.
    pub(super) fn track_occupied(&mut self) {
        if self.cfg.map.no_return_clear_m <= 0.0 {
            return;
        }
        for (k, _) in self.tree.changed_keys() {
            let m = k.morton();
            if self.tree.is_occupied_key(k) == Some(true) {
                self.occupied_keys.insert(m);
            } else {
                self.occupied_keys.remove(&m);
            }
        }
    }
}
