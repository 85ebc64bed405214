//! The map update: georeferenced points → filter chain → ground map and ground band →
//! octree insert → collision-grid columns rebuilt → plan revalidation.
use super::{pose2_of, Agent};
use crate::terrain::GroundSource;
use lidarnav_collision::octomap::voxel_index;
use lidarnav_collision::VoxelIndex;
use lidarnav_core::{CloudPoint, DVec3, HostTime};
use lidarnav_octree::{OcTreeKey, ScanKeys, TREE_MAX_VAL};
use std::time::Instant;

/// Beyond this range an obstacle point with no ground near it is not marked (see
/// `update_map`), m.
const NO_GROUND_TRUST_M: f64 = 10.0;

impl Agent {
    pub(super) fn update_map(&mut self, now: HostTime) {
        if self.pending.is_empty() {
            return;
        }
        let Some((_, pose)) = self.pose else {
            return;
        };
        let t0 = Instant::now();
        let lidar = pose.transform_point(DVec3::from_array(self.cfg.settings.mounts.lidar.xyz));
        let o = [lidar.x as f32, lidar.y as f32, lidar.z as f32];
        let mut pts = std::mem::take(&mut self.pending);
        self.metrics.points_in += pts.len() as u64;
        // the oldest return of this update on the host clock (point times are GPS time)
        let oldest = match self.georef.core().gps_time_at(now) {
            Some(g) => {
                let gps = pts.iter().map(|p| p.time).fold(f64::INFINITY, f64::min);
                gps - (g - now.as_secs_f64())
            }
            None => self
                .update_first_packet
                .map_or(f64::NAN, HostTime::as_secs_f64),
        };
        self.update_first_packet = None;
        for p in &mut pts {
            p.x -= o[0];
            p.y -= o[1];
            p.z -= o[2];
        }
        self.kept.clear();
        self.ground.clear();
        if let Err(e) = self
            .chain
            .run_points(&pts, &mut self.kept, &mut self.ground)
        {
            tracing::warn!(error = %e, "filter chain failed on this update; points dropped");
            return;
        }
        let back = |p: &CloudPoint| [p.x + o[0], p.y + o[1], p.z + o[2]];
        let mut obstacles: Vec<[f32; 3]> = self.kept.iter().map(back).collect();
        let ground: Vec<[f32; 3]> = self.ground.iter().map(back).collect();
        self.metrics.points_obstacle += obstacles.len() as u64;
        self.metrics.points_ground += ground.len() as u64;
        for p in &mut pts {
            p.x += o[0];
            p.y += o[1];
            p.z += o[2];
        }
        self.emitted.extend_from_slice(&pts);

        // the ground under the columns first: the ground points, and the rover's own footprint
        // (which the LiDAR cannot see) while the pose is fresh
        let bias = self.ground_bias(&ground, o);
        let mut cols: Vec<(i32, i32)> = Vec::new();
        for p in &ground {
            if let Some(c) = self
                .ground_map
                .add(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
            {
                cols.push(c);
            }
        }
        if let Some((t, pose)) = self.pose {
            if now.secs_since(t) <= self.cfg.safety.max_pose_age_s {
                let p2 = pose2_of(&pose);
                let z = pose.translation.z;
                let foot = self.checker.segment_columns(p2, p2);
                let res = self.cfg.map.resolution_m;
                for (i, j) in foot {
                    let (x, y) = ((f64::from(i) + 0.5) * res, (f64::from(j) + 0.5) * res);
                    if let Some(c) = self.ground_map.add(x, y, z) {
                        cols.push(c);
                    }
                }
            }
        }
        // then the obstacle points that lie within the ground band of the local ground are
        // no obstacle after all (see `SafetyConfig::ground_band_m`): their rays clear the
        // space they cross, but they neither mark their end voxel (free or occupied) nor feed
        // the ground map, so the ground map cannot creep up an obstacle
        let n_obs = obstacles.len();
        let band = self.cfg.safety.ground_band_m;
        let band_low = self.cfg.safety.ground_band_low_m;
        let per_m = self.cfg.safety.ground_band_per_m;
        let mut demoted: Vec<[f32; 3]> = Vec::new();
        if band > 0.0 {
            let gm = &self.ground_map;
            obstacles.retain(|p| {
                let (i, j) = gm.column(f64::from(p[0]), f64::from(p[1]));
                let z = f64::from(p[2]);
                let r = f64::from(p[0] - o[0]).hypot(f64::from(p[1] - o[1]));
                let grow = (r * per_m - band).max(0.0);
                let z = z - bias;
                let is_ground = match gm.height(i, j) {
                    Some((h, GroundSource::Column | GroundSource::Neighbours)) => {
                        z - h < band + grow
                            && gm
                                .lowest_around(i, j, 1)
                                .is_some_and(|l| z - l < band_low + grow)
                    }
                    // far from every ground observation only the coarse mean is known: the
                    // guard of the lowest neighbour cannot apply
                    Some((h, GroundSource::Coarse)) => z - h < band + grow,
                    // no ground seen within ±2.4 m of it: beyond 10 m such a point cannot be
                    // told from a far ring of the ground placed high (its column is judged
                    // once the rover is near enough to see the ground there)
                    Some((_, GroundSource::Fallback)) | None => r > NO_GROUND_TRUST_M,
                };
                if is_ground {
                    demoted.push(*p);
                }
                !is_ground
            });
        }
        self.metrics.points_demoted += (n_obs - obstacles.len()) as u64;
        for p in &demoted {
            if let Some(c) = self.ground_map.mark_floor(f64::from(p[0]), f64::from(p[1])) {
                cols.push(c);
            }
        }

        self.last_obstacles.clone_from(&obstacles);
        self.last_ground.clone_from(&ground);
        self.last_ground.extend_from_slice(&demoted);
        let max_range = self.cfg.map.max_range_m;
        let ko = self.tree.compute_update(&obstacles, o, max_range, false, 1);
        let kg = self.tree.compute_update(&ground, o, max_range, false, 1);
        let kd = self.tree.compute_update(&demoted, o, max_range, false, 1);
        // firings without a return: their rays' voxels, end included (see `clearing.rs`)
        let kn = if self.no_return_ends.is_empty() {
            None
        } else {
            let ends = std::mem::take(&mut self.no_return_ends);
            let k = self.tree.compute_update(&ends, o, max_range, false, 1);
            self.no_return_ends = ends;
            self.no_return_ends.clear();
            Some(k)
        };
        let mut free = ko.free;
        free.extend_from_slice(&kg.free);
        free.extend_from_slice(&kg.occupied);
        // a demoted point withdraws its hit but does not clear its end voxel: where an
        // obstacle's low points are demoted, its higher points' hits still hold the voxel
        free.extend_from_slice(&kd.free);
        free.sort_unstable();
        free.dedup();
        self.protect_floor(&mut free);
        let occ = ko.occupied;
        let mut j = 0;
        free.retain(|&f| {
            while j < occ.len() && occ[j] < f {
                j += 1;
            }
            !(j < occ.len() && occ[j] == f)
        });
        self.tree.apply_scan_keys(
            &ScanKeys {
                free,
                occupied: occ.clone(),
                rays_out_of_bounds: 0,
            },
            false,
        );
        if let Some(kn) = kn {
            self.clear_along_no_returns(kn, &occ);
        }
        self.track_occupied();
        cols.extend(self.tree.changed_keys().into_iter().map(|(k, _)| {
            let v = voxel_index(k);
            (v[0], v[1])
        }));
        self.tree.reset_change_detection();
        // every column that got map changes or ground observations is rebuilt
        if !self.start_cleared {
            self.clear_start_zone(&mut cols);
        }
        let voxels = self.rebuild_columns(&mut cols);
        self.metrics.map_updates += 1;
        self.metrics.map_update.push(t0.elapsed().as_secs_f64());
        self.revalidate(now, &voxels, oldest);
    }

    /// The height offset of this update's ground against the ground map, m: the median of
    /// `z − column mean` over the update's ground points within 10 m whose column has its own
    /// mean, bounded by the ground band (0 with fewer than 20 such points). A revolution
    /// placed a few centimetres high (RTK height noise, a small tilt) moves the ground and
    /// the obstacle points alike; judged against the long-term column means, the ground
    /// points of such a scan just above the band became obstacles, and where the rover
    /// lingered they were confirmed as floor obstacles (19 false voxels beside the route of
    /// `square-through`).
    fn ground_bias(&self, ground: &[[f32; 3]], o: [f32; 3]) -> f64 {
        let gm = &self.ground_map;
        let mut d: Vec<f64> = ground
            .iter()
            .filter(|p| f64::from(p[0] - o[0]).hypot(f64::from(p[1] - o[1])) < 10.0)
            .filter_map(|p| {
                let (i, j) = gm.column(f64::from(p[0]), f64::from(p[1]));
                match gm.height(i, j) {
                    Some((h, GroundSource::Column)) => Some(f64::from(p[2]) - h),
                    _ => None,
                }
            })
            .collect();
        if d.len() < 20 {
            return 0.0;
        }
        let mid = d.len() / 2;
        let (_, m, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
        let band = self.cfg.safety.ground_band_m;
        m.clamp(-band, band)
    }

    /// Drops from `free` the voxels that misses must not lower (see
    /// [`MapConfig::floor_protect_m`]): those whose bottom lies less than the protected height
    /// above their column's ground (where no ground is known, the rover's own height).
    pub(super) fn protect_floor(&self, free: &mut Vec<u64>) {
        let protect = self.cfg.map.floor_protect_m;
        if protect <= 0.0 {
            return;
        }
        let res = self.cfg.map.resolution_m;
        let p = self.cfg.map.floor_confirmed_p.clamp(1e-6, 1.0 - 1e-6);
        let confirmed = (p / (1.0 - p)).ln();
        let fallback = self.pose.map_or(0.0, |(_, p)| p.translation.z);
        // one ground look-up per column: the keys of a column are not adjacent in Morton
        // order, so the last few columns are remembered
        let mut cache: [(i32, i32, f64); 4] = [(i32::MIN, i32::MIN, 0.0); 4];
        let mut next = 0usize;
        free.retain(|&m| {
            let v = voxel_index(OcTreeKey::from_morton(m));
            let h = match cache.iter().find(|c| c.0 == v[0] && c.1 == v[1]) {
                Some(c) => c.2,
                None => {
                    let h = self
                        .ground_map
                        .height(v[0], v[1])
                        .map_or(fallback, |(h, _)| h);
                    cache[next] = (v[0], v[1], h);
                    next = (next + 1) % cache.len();
                    h
                }
            };
            if f64::from(v[2]) * res >= h + protect {
                return true;
            }
            // a floor voxel: lowered unless it is a confirmed obstacle
            !self
                .tree
                .search(OcTreeKey::from_morton(m))
                .is_some_and(|n| f64::from(n.log_odds) >= confirmed)
        });
    }

    /// The occupancy of the map voxel `v` (`None` = unknown).
    fn tree_state(&self, v: VoxelIndex) -> Option<bool> {
        let mut k = [0u16; 3];
        for (d, &c) in v.iter().enumerate() {
            let u = c + TREE_MAX_VAL;
            if !(0..=i32::from(u16::MAX)).contains(&u) {
                return None;
            }
            k[d] = u as u16;
        }
        self.tree.is_occupied_key(OcTreeKey(k))
    }

    /// Rebuilds the collision grids' columns `cols` from the map, in layers counted from each
    /// column's ground layer; returns the grid voxels whose state changed.
    ///
    /// Per column: the planner's (optimistic) view takes the map's states as they are; the
    /// conservative view also takes unknown cells as free where the column's ground layer has
    /// been seen free (the LiDAR sees free space above the ground only along rays that hit
    /// something, so without this the open sky over every unseen patch would block the rover;
    /// an obstacle in those layers is seen by the near-horizontal lasers and then wins), and in
    /// the start zone (see [`super::SafetyConfig::clear_start_radius_m`]). The map itself is not changed.
    pub(super) fn rebuild_columns(&mut self, cols: &mut Vec<(i32, i32)>) -> Vec<VoxelIndex> {
        cols.sort_unstable();
        cols.dedup();
        let (k0, k1) = self.checker.layers();
        let fallback = self.pose.map_or(0.0, |(_, p)| p.translation.z);
        let mut ch_checker = Vec::new();
        let mut ch_planner = Vec::new();
        let mut changed = Vec::new();
        for &(i, j) in cols.iter() {
            if !self.checker.grid().contains([i, j, k0]) {
                continue;
            }
            let (kg, _) = self.ground_map.layer(i, j, fallback);
            // the floor is known when its voxel was seen free, or when a return at ground
            // level came from it (a demoted point does not clear its voxel)
            let floor_state = self.tree_state([i, j, kg]);
            let floor_free = floor_state == Some(false)
                || (floor_state.is_none() && self.ground_map.floor_seen(i, j));
            let start = self.start_clear.contains(&(i, j));
            for k in k0..=k1 {
                let v = [i, j, k];
                let st = self.tree_state([i, j, k + kg]);
                if self.planner.grid().get(v) != st {
                    ch_planner.push((v, st));
                    changed.push(v);
                }
                let sc = if st.is_none() && (floor_free || start) {
                    Some(false)
                } else {
                    st
                };
                if self.checker.grid().get(v) != sc {
                    ch_checker.push((v, sc));
                    changed.push(v);
                }
            }
        }
        if self.checker.apply_changes(&ch_checker).is_err() {
            self.metrics.grid_changes_outside += 1;
        }
        let _ = self.planner.apply_changes(&ch_planner);
        let _ = self.tight.apply_changes(&ch_planner);
        changed.sort_unstable();
        changed.dedup();
        changed
    }

    /// Marks the columns around the rover's first pose as the start zone and queues them for
    /// a rebuild (see [`super::SafetyConfig::clear_start_radius_m`]).
    fn clear_start_zone(&mut self, cols: &mut Vec<(i32, i32)>) {
        let Some(p) = self.pose2() else { return };
        let r = self.cfg.safety.clear_start_radius_m;
        let res = self.cfg.map.resolution_m;
        let n = (r / res).ceil() as i32;
        let (ci, cj) = ((p.x / res).floor() as i32, (p.y / res).floor() as i32);
        for di in -n..=n {
            for dj in -n..=n {
                let (x, y) = (
                    f64::from(ci + di) * res + res / 2.0,
                    f64::from(cj + dj) * res + res / 2.0,
                );
                if (x - p.x).hypot(y - p.y) <= r {
                    self.start_clear.insert((ci + di, cj + dj));
                    cols.push((ci + di, cj + dj));
                }
            }
        }
        self.start_cleared = true;
    }
}
