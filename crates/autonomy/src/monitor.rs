//! The collision monitor: a stop-and-slow guard on the newest raw LiDAR returns, independent
//! of the map and the planner (in the manner of nav2's `collision_monitor` and Autoware's
//! obstacle stop).
//!
//! Every georeferenced return of every LiDAR packet that lies above the local ground (and
//! below the top of the vehicle box) within reach of the rover is kept for one revolution
//! ([`MonitorConfig::window_s`]). Every command the agent sends is checked against them: the
//! vehicle box, grown by a lateral margin, swept along the arc of the command's own steering
//! in the command's direction (forward or reverse) gives each kept return the distance the
//! rover can still drive before its box reaches it. Two zones along that arc are sized from
//! the speed: the *stop zone* is the braking distance from the larger of the measured and the
//! commanded speed — reaction time × speed + speed² / (2 · braking) — plus a gap to keep; the
//! *slow zone* reaches one second of driving (at least half a metre) beyond it. A return in
//! the slow zone caps the speed at [`MonitorConfig::slow_speed_mps`], one in the stop zone
//! (at the capped speed) stops the rover; it drives on once the stop zone at the slow speed,
//! plus [`MonitorConfig::resume_gap_m`], has been clear for a revolution. No return for
//! [`MonitorConfig::source_timeout_s`] stops it too: the monitor is blind.
//!
//! Nothing here waits for a voxel: a person stepping out in front of the rover is acted on
//! at the first control tick after the packet that saw them.
use crate::follow::DriveCommand;
use lidarnav_core::{CloudPoint, Pose2, VehicleParams};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// The monitor's settings (`[safety.monitor]` of a rover's configuration).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MonitorConfig {
    /// The monitor checks every command (`false`: the map-based rules alone).
    pub enabled: bool,
    /// From a return to the vehicle braking: the packet batch, the control tick and the
    /// vehicle's command link, s.
    pub reaction_s: f64,
    /// Braking deceleration assumed, m/s² (0: the vehicle's `max_accel_mps2`).
    pub braking_mps2: f64,
    /// Distance kept from what the rover stops for, beyond the braking distance, m (the
    /// VLP-16 sees nothing within 0.3–0.5 m of itself, so a stop closer than that would lose
    /// sight of what it stopped for).
    pub stop_gap_m: f64,
    /// Added to each side of the vehicle box (not to its length), m.
    pub lateral_margin_m: f64,
    /// The slow zone reaches this many seconds of driving at the current speed beyond the
    /// stop zone, s …
    pub slow_time_s: f64,
    /// … and at least this far, m.
    pub slow_min_m: f64,
    /// Speed cap while something is in the slow zone, m/s.
    pub slow_speed_mps: f64,
    /// A return counts when it lies at least this high above its column's ground, m …
    pub min_height_m: f64,
    /// … plus this much per metre of horizontal range from the LiDAR (a roll or pitch error
    /// tilts the whole revolution: the agent's ground band grows at the same rate), m/m.
    pub height_per_m: f64,
    /// Returns are kept this long (one revolution of the LiDAR and a little more), s.
    pub window_s: f64,
    /// A stopped rover drives on when the stop zone at the slow speed plus this is clear, m.
    pub resume_gap_m: f64,
    /// A stop that lasts this long asks the planner for a way around, s (something standing
    /// in the way is then in the map; 0 = never).
    pub patience_s: f64,
    /// No return for this long: the monitor is blind and stops the rover, s.
    pub source_timeout_s: f64,
}

impl Default for MonitorConfig {
    fn default() -> Self {
        MonitorConfig {
            enabled: true,
            reaction_s: 0.15,
            braking_mps2: 0.0,
            stop_gap_m: 0.3,
            lateral_margin_m: 0.05,
            slow_time_s: 1.0,
            slow_min_m: 0.5,
            slow_speed_mps: 0.3,
            min_height_m: 0.1,
            height_per_m: 0.013,
            window_s: 0.12,
            resume_gap_m: 0.2,
            patience_s: 5.0,
            source_timeout_s: 0.25,
        }
    }
}

/// What the monitor found for one command.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Zone {
    /// Nothing in either zone (or the command stands still).
    #[default]
    Clear,
    /// Something in the slow zone: the speed is capped.
    Slow,
    /// Something in the stop zone: the rover stops.
    Stop,
    /// No LiDAR returns for [`MonitorConfig::source_timeout_s`]: the rover stops.
    Blind,
}

/// The monitor's verdict on a command: the zone, the distance the rover could still drive
/// before its (grown) box meets the nearest kept return, and the zones' lengths.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Verdict {
    pub zone: Zone,
    /// Along the arc, m (`None`: nothing within the slow zone).
    pub distance_m: Option<f64>,
    /// Length of the stop zone along the arc, m.
    pub stop_zone_m: f64,
    /// Length of the stop and slow zones together, m.
    pub slow_zone_m: f64,
    /// The command reverses (the zones lie behind the rover).
    pub reverse: bool,
    /// Curvature of the zones' arc, 1/m.
    pub curvature: f64,
}

/// The vehicle box in the rear-axle frame: centre, half extents grown by the lateral
/// margin, and the bare half extents (returns inside the bare box are the rover's own).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxShape {
    pub center: [f64; 2],
    pub half: [f64; 2],
    pub bare_half: [f64; 2],
}

/// The collision monitor (see the module's documentation).
#[derive(Clone, Debug)]
pub struct CollisionMonitor {
    cfg: MonitorConfig,
    shape: BoxShape,
    wheelbase: f64,
    braking: f64,
    /// Highest return that counts, m above the ground (the top of the box plus a margin).
    top_m: f64,
    /// Horizontal reach around the LiDAR within which returns are kept at the top speed, m
    /// (at the last command's speed the reach is smaller: `keep_at`).
    keep_m: f64,
    /// Speed of the last command checked (and the rover's), m/s.
    last_speed: f64,
    /// Kept returns (host time s, map-frame point).
    points: VecDeque<(f64, [f32; 3])>,
    /// Host time of the last packet that produced georeferenced returns.
    last_source: Option<f64>,
    /// Whether the last command was stopped, and since when.
    stopped_since: Option<f64>,
    last: Verdict,
}

/// The shortest step of the search along an arc (`first_contact`), m.
const MIN_STEP_M: f64 = 0.005;

/// Kept returns at most (a bound on the work per command).
const MAX_KEPT: usize = 20_000;

impl CollisionMonitor {
    /// A monitor for `vehicle`, whose box bottom lies `clearance_m` above the ground.
    pub fn new(cfg: MonitorConfig, vehicle: &VehicleParams, clearance_m: f64) -> CollisionMonitor {
        let m = cfg.lateral_margin_m.max(0.0);
        let (hx, hy) = (vehicle.box_size_m[0] / 2.0, vehicle.box_size_m[1] / 2.0);
        let shape = BoxShape {
            center: [vehicle.box_center_m[0], vehicle.box_center_m[1]],
            half: [hx, hy + m],
            bare_half: [hx, hy],
        };
        let braking = if cfg.braking_mps2 > 0.0 {
            cfg.braking_mps2
        } else {
            vehicle.max_accel_mps2.max(0.1)
        };
        let mut mon = CollisionMonitor {
            cfg,
            shape,
            wheelbase: vehicle.wheelbase_m.max(1e-3),
            braking,
            top_m: clearance_m + vehicle.box_size_m[2] + 0.1,
            keep_m: 0.0,
            last_speed: 0.0,
            points: VecDeque::new(),
            last_source: None,
            stopped_since: None,
            last: Verdict::default(),
        };
        mon.keep_m = mon.keep_at(vehicle.max_speed_mps.max(cfg.slow_speed_mps));
        mon
    }

    /// The reach within which returns are kept for zones at speed `v`: the zones at `v` plus
    /// half a metre per second of headroom, the box, and half a metre, m.
    fn keep_at(&self, v: f64) -> f64 {
        let sh = &self.shape;
        let body = sh.center[0].abs() + sh.half[0] + sh.center[1].abs() + sh.half[1];
        self.slow_len(v.abs() + 0.5) + body + 0.5
    }

    pub fn config(&self) -> &MonitorConfig {
        &self.cfg
    }

    /// The box the zones sweep.
    pub fn shape(&self) -> BoxShape {
        self.shape
    }

    /// The last verdict (for views and recordings).
    pub fn last(&self) -> Verdict {
        self.last
    }

    /// The returns kept now (map frame).
    pub fn kept(&self) -> impl Iterator<Item = [f32; 3]> + '_ {
        self.points.iter().map(|(_, p)| *p)
    }

    /// Forgets every return and the stop (a new drive).
    pub fn reset(&mut self) {
        self.points.clear();
        self.last_source = None;
        self.stopped_since = None;
        self.last = Verdict::default();
    }

    /// The braking distance at `v` plus the gap: the stop zone's length, m.
    pub fn stop_len(&self, v: f64) -> f64 {
        let v = v.abs();
        self.cfg.stop_gap_m + v * self.cfg.reaction_s + v * v / (2.0 * self.braking)
    }

    /// The stop and slow zones' length at `v`, m.
    pub fn slow_len(&self, v: f64) -> f64 {
        let v = v.abs();
        self.stop_len(v) + (v * self.cfg.slow_time_s).max(self.cfg.slow_min_m)
    }

    /// The newest returns (map frame) of one packet, received at host time `t` (s), with the
    /// LiDAR at `lidar` (map frame x, y): those above the ground within reach are kept.
    /// `ground(x, y)` is the ground height there.
    pub fn push(
        &mut self,
        t: f64,
        points: &[CloudPoint],
        lidar: [f64; 2],
        ground: &mut dyn FnMut(f64, f64) -> f64,
    ) {
        if points.is_empty() {
            return;
        }
        self.last_source = Some(t);
        let keep = self.keep_at(self.last_speed).min(self.keep_m);
        let r2max = keep * keep;
        for p in points {
            let (x, y) = (f64::from(p.x), f64::from(p.y));
            let (dx, dy) = (x - lidar[0], y - lidar[1]);
            let r2 = dx * dx + dy * dy;
            if r2.is_nan() || r2 > r2max {
                continue;
            }
            let r = r2.sqrt();
            let h = f64::from(p.z) - ground(x, y);
            let tilt = self.cfg.height_per_m * r;
            if h >= self.cfg.min_height_m + tilt && h <= self.top_m + tilt {
                self.points.push_back((t, [p.x, p.y, p.z]));
            }
        }
        while self.points.len() > MAX_KEPT {
            self.points.pop_front();
        }
        self.expire(t);
    }

    fn expire(&mut self, now: f64) {
        let from = now - self.cfg.window_s;
        while self.points.front().is_some_and(|(t, _)| *t < from) {
            self.points.pop_front();
        }
    }

    /// The distance the rover at `pose` can drive along the arc of curvature `k` (forward,
    /// or reverse when `reverse`) before its grown box reaches a kept return, searched up to
    /// `len`; `None` when nothing is reached.
    pub fn nearest(&self, pose: Pose2, k: f64, reverse: bool, len: f64) -> Option<f64> {
        let (s, c) = pose.yaw.sin_cos();
        let sh = &self.shape;
        let cx = if reverse { -sh.center[0] } else { sh.center[0] };
        let shape = BoxShape {
            center: [cx, sh.center[1]],
            ..*sh
        };
        // a body point is at most this far from the rear axle
        let body = (cx.abs() + sh.half[0]).hypot(sh.center[1].abs() + sh.half[1]);
        let reach = len + body;
        let mut best: Option<f64> = None;
        for (_, p) in &self.points {
            let (dx, dy) = (f64::from(p[0]) - pose.x, f64::from(p[1]) - pose.y);
            if dx.abs() > reach || dy.abs() > reach {
                continue;
            }
            let mut bx = c * dx + s * dy;
            let by = -s * dx + c * dy;
            if reverse {
                bx = -bx;
            }
            // returns inside the bare box are the rover's own body
            if (bx - cx).abs() <= sh.bare_half[0] && (by - sh.center[1]).abs() <= sh.bare_half[1] {
                continue;
            }
            let lim = best.map_or(len, |b| b.min(len));
            if let Some(d) = first_contact([bx, by], k, &shape, lim) {
                best = Some(best.map_or(d, |b: f64| b.min(d)));
            }
        }
        best
    }

    /// The monitor's verdict on `cmd` at host time `now` (s), for the rover at `pose` moving
    /// at `speed` (m/s, magnitude): the command to send (the same, speed-capped, or stopped
    /// with its steering kept) and what was found.
    pub fn check(
        &mut self,
        now: f64,
        pose: Pose2,
        speed: f64,
        cmd: DriveCommand,
    ) -> (DriveCommand, Verdict) {
        if !self.cfg.enabled || cmd.speed_mps == 0.0 || !cmd.speed_mps.is_finite() {
            self.last = Verdict::default();
            return (cmd, self.last);
        }
        self.expire(now);
        let reverse = cmd.speed_mps < 0.0;
        let k = cmd.steer_rad.tan() / self.wheelbase;
        let speed = if speed.is_finite() { speed.abs() } else { 0.0 };
        let stop_cmd = DriveCommand {
            steer_rad: cmd.steer_rad,
            speed_mps: 0.0,
        };
        let blind = self
            .last_source
            .is_none_or(|t| now - t > self.cfg.source_timeout_s);
        let v = speed.max(cmd.speed_mps.abs());
        self.last_speed = v;
        let slow_len = self.slow_len(v);
        let mut verdict = Verdict {
            zone: Zone::Clear,
            distance_m: None,
            stop_zone_m: self.stop_len(v),
            slow_zone_m: slow_len,
            reverse,
            curvature: k,
        };
        if blind {
            verdict.zone = Zone::Blind;
            self.stopped_since.get_or_insert(now);
            self.last = verdict;
            return (stop_cmd, verdict);
        }
        let d = self.nearest(pose, k, reverse, slow_len);
        verdict.distance_m = d;
        let mut out = cmd;
        if let Some(d) = d {
            let cap = self.cfg.slow_speed_mps.abs();
            if out.speed_mps.abs() > cap {
                out.speed_mps = cap * out.speed_mps.signum();
            }
            verdict.zone = Zone::Slow;
            // the stop zone at the speed the rover will have (it may still be faster)
            let v2 = speed.max(out.speed_mps.abs());
            let gap = if self.stopped_since.is_some() {
                self.cfg.resume_gap_m
            } else {
                0.0
            };
            verdict.stop_zone_m = self.stop_len(v2);
            if d <= verdict.stop_zone_m + gap {
                verdict.zone = Zone::Stop;
            }
        }
        if verdict.zone == Zone::Stop {
            self.stopped_since.get_or_insert(now);
            out = stop_cmd;
        } else {
            self.stopped_since = None;
        }
        self.last = verdict;
        (out, verdict)
    }

    /// Since when the monitor has stopped every command (host time, s).
    pub fn stopped_since(&self) -> Option<f64> {
        self.stopped_since
    }

    /// Restarts the patience clock of a stop that lasts.
    pub fn restart_patience(&mut self, now: f64) {
        if self.stopped_since.is_some() {
            self.stopped_since = Some(now);
        }
    }
}

/// The first arc length `s` in `[0, len]` at which the box `shape` (rear-axle frame), driven
/// forward from the origin along the arc of curvature `k`, contains the point `q` (given in
/// the start frame); `None` when it never does. Exact for a straight motion; along an arc the
/// box is stepped by the largest length it cannot reach `q` in (its distance to `q` over the
/// fastest speed of a box point per metre of arc), at least 5 mm, so the first containing
/// pose is at most 5 mm past the contact; 5 mm less is returned (the answer errs short by at
/// most 5 mm, never long). A point outside the annulus the box sweeps about the turn's
/// centre is never reached (most returns beside a curved zone end there).
pub fn first_contact(q: [f64; 2], k: f64, shape: &BoxShape, len: f64) -> Option<f64> {
    let [cx, cy] = shape.center;
    let [hx, hy] = shape.half;
    if len.is_nan() || len < 0.0 {
        return None;
    }
    if k.abs() < 1e-9 {
        if (q[1] - cy).abs() > hy {
            return None;
        }
        let enter = q[0] - cx - hx;
        let leave = q[0] - cx + hx;
        if leave < 0.0 || enter > len {
            return None;
        }
        return Some(enter.max(0.0));
    }
    // the annulus about the turn's centre (0, 1/k) that the box sweeps
    let r = 1.0 / k;
    let rho = q[0].hypot(q[1] - r);
    let corners = [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)];
    let far = corners
        .iter()
        .map(|(sx, sy)| (cx + sx * hx).hypot(cy + sy * hy - r))
        .fold(0.0f64, f64::max);
    let near = {
        let ox = ((0.0 - cx).abs() - hx).max(0.0);
        let oy = ((r - cy).abs() - hy).max(0.0);
        ox.hypot(oy)
    };
    if rho > far + 1e-9 || rho < near - 1e-9 {
        return None;
    }
    let rmax = (cx.abs() + hx).hypot(cy.abs() + hy);
    let rate = 1.0 + k.abs() * rmax;
    let mut s = 0.0;
    let mut prev = 0.0;
    loop {
        let pose = arc_pose(k, s);
        let (sn, cs) = pose[2].sin_cos();
        let (dx, dy) = (q[0] - pose[0], q[1] - pose[1]);
        let bx = cs * dx + sn * dy - cx;
        let by = -sn * dx + cs * dy - cy;
        let ox = (bx.abs() - hx).max(0.0);
        let oy = (by.abs() - hy).max(0.0);
        let dist = ox.hypot(oy);
        if dist == 0.0 {
            return Some((s - MIN_STEP_M).max(prev));
        }
        if s >= len {
            return None;
        }
        prev = s;
        s = (s + (dist / rate).max(MIN_STEP_M)).min(len);
        // a full circle of the turn brings nothing new
        if s * k.abs() > std::f64::consts::TAU + 1e-9 {
            return None;
        }
    }
}

/// The rear-axle pose (x, y, yaw) after the arc length `s` at curvature `k` from the origin.
fn arc_pose(k: f64, s: f64) -> [f64; 3] {
    let th = k * s;
    if k.abs() < 1e-9 {
        return [s, 0.0, 0.0];
    }
    [th.sin() / k, (1.0 - th.cos()) / k, th]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn shape() -> BoxShape {
        BoxShape {
            center: [0.16, 0.0],
            half: [0.2, 0.2],
            bare_half: [0.2, 0.15],
        }
    }

    /// Dense brute force: the first sampled `s` (1 mm) whose box contains `q`.
    fn brute(q: [f64; 2], k: f64, sh: &BoxShape, len: f64) -> Option<f64> {
        let n = (len / 0.001).ceil() as usize;
        (0..=n).map(|i| (i as f64 * 0.001).min(len)).find(|&s| {
            let p = arc_pose(k, s);
            let (sn, cs) = p[2].sin_cos();
            let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
            let bx = cs * dx + sn * dy - sh.center[0];
            let by = -sn * dx + cs * dy - sh.center[1];
            bx.abs() <= sh.half[0] && by.abs() <= sh.half[1]
        })
    }

    fn grown(sh: &BoxShape, d: f64) -> BoxShape {
        BoxShape {
            half: [sh.half[0] + d, sh.half[1] + d],
            ..*sh
        }
    }

    proptest! {
        /// The stepped search never misses a contact the box shrunk by 5 mm has, and never
        /// reports one the box grown by 5 mm does not have (nor a later one).
        #[test]
        fn first_contact_agrees_with_a_dense_search(
            qx in -1.0f64..3.0, qy in -1.5f64..1.5, k in -3.0f64..3.0, len in 0.0f64..2.5,
        ) {
            let sh = shape();
            let q = [qx, qy];
            let got = first_contact(q, k, &sh, len);
            if let Some(b) = brute(q, k, &grown(&sh, -0.005), len) {
                let g = got.unwrap_or(f64::INFINITY);
                prop_assert!(g <= b + 1e-9, "missed: {got:?} vs {b}");
            }
            if let Some(g) = got {
                let b = brute(q, k, &grown(&sh, 0.005), len + 0.01);
                prop_assert!(b.is_some(), "phantom contact at {g}");
                // errs short by at most 5 mm (and the dense search's 1 mm)
                prop_assert!(g >= b.unwrap_or(0.0) - 0.0061, "{g} long before {b:?}");
            }
        }
    }

    #[test]
    fn straight_contact_is_the_gap_to_the_box_front() {
        let sh = shape();
        // the box front is at 0.36 m: a point at 2.36 m ahead is 2 m away
        assert!((first_contact([2.36, 0.1], 0.0, &sh, 5.0).unwrap() - 2.0).abs() < 1e-12);
        assert_eq!(first_contact([2.36, 0.25], 0.0, &sh, 5.0), None);
        assert_eq!(first_contact([2.36, 0.0], 0.0, &sh, 1.0), None);
        assert_eq!(first_contact([-1.0, 0.0], 0.0, &sh, 5.0), None);
        // a turn left reaches a point on the left it would pass straight
        let k = 1.5;
        let p = arc_pose(k, 1.0);
        assert!(first_contact([p[0], p[1]], k, &sh, 2.0).is_some());
        assert_eq!(first_contact([p[0], p[1]], 0.0, &sh, 2.0), None);
    }

    fn monitor() -> CollisionMonitor {
        CollisionMonitor::new(MonitorConfig::default(), &VehicleParams::default(), 0.06)
    }

    fn person(x: f64, y: f64) -> Vec<CloudPoint> {
        (0..20)
            .map(|i| CloudPoint::xyz(x as f32, y as f32, 0.2 + 0.07 * i as f32))
            .collect()
    }

    fn cmd(v: f64) -> DriveCommand {
        DriveCommand {
            steer_rad: 0.0,
            speed_mps: v,
        }
    }

    #[test]
    fn zones_grow_with_speed() {
        let m = monitor();
        // 0.3 + 1.0·0.15 + 1/(2·1.5) at 1 m/s
        assert!((m.stop_len(1.0) - (0.3 + 0.15 + 1.0 / 3.0)).abs() < 1e-12);
        assert!((m.slow_len(1.0) - m.stop_len(1.0) - 1.0).abs() < 1e-12);
        assert!((m.slow_len(0.2) - m.stop_len(0.2) - 0.5).abs() < 1e-12);
        assert!(m.stop_len(2.0) > m.stop_len(1.0));
    }

    #[test]
    fn stops_slows_resumes_and_looks_the_way_it_drives() {
        let mut m = monitor();
        let at = Pose2::new(0.0, 0.0, 0.0);
        let mut flat = |_: f64, _: f64| 0.0;
        // the box front is at 0.36 m; a person 0.6 m ahead of it: in the stop zone at 1 m/s
        m.push(0.0, &person(0.96, 0.0), [0.22, 0.0], &mut flat);
        let (c, v) = m.check(0.01, at, 1.0, cmd(1.0));
        assert_eq!(v.zone, Zone::Stop, "{v:?}");
        assert_eq!(c.speed_mps, 0.0);
        assert!((v.distance_m.unwrap() - 0.6).abs() < 1e-6);
        // the same person behind a reversing rover is nothing; ahead of it, everything
        let (c, v) = m.check(0.02, at, 0.0, cmd(-0.3));
        assert_eq!((v.zone, c.speed_mps), (Zone::Clear, -0.3));
        // a revolution later without new returns the person is forgotten, but the monitor
        // is blind until a packet arrives
        let (_, v) = m.check(0.5, at, 0.0, cmd(1.0));
        assert_eq!(v.zone, Zone::Blind);
        m.push(0.5, &person(-0.35, 0.0), [0.22, 0.0], &mut flat);
        let (c, v) = m.check(0.51, at, 0.0, cmd(1.0));
        assert_eq!((v.zone, c.speed_mps), (Zone::Clear, 1.0));
        let (c, v) = m.check(0.52, at, 0.3, cmd(-0.3));
        assert_eq!((v.zone, c.speed_mps), (Zone::Stop, 0.0), "{v:?}");
        // a person 1.5 m ahead of a standing rover: drive on slowly
        m.push(1.0, &person(1.86, 0.0), [0.22, 0.0], &mut flat);
        let (c, v) = m.check(1.01, at, 0.0, cmd(1.0));
        assert_eq!(v.zone, Zone::Slow, "{v:?}");
        assert_eq!(c.speed_mps, 0.3);
        // beside the path, or on the ground, or above the box: nothing
        m.push(2.0, &person(1.0, 0.45), [0.22, 0.0], &mut flat);
        m.push(
            2.0,
            &[CloudPoint::xyz(1.0, 0.0, 0.05)],
            [0.22, 0.0],
            &mut flat,
        );
        m.push(
            2.0,
            &[CloudPoint::xyz(1.0, 0.0, 1.2)],
            [0.22, 0.0],
            &mut flat,
        );
        let (_, v) = m.check(2.01, at, 1.0, cmd(1.0));
        assert_eq!(v.zone, Zone::Clear, "{v:?}");
        // on a slope: the ground there is what counts
        let mut slope = |x: f64, _: f64| 0.1 * x;
        m.push(
            3.0,
            &[CloudPoint::xyz(1.0, 0.0, 0.15)],
            [0.22, 0.0],
            &mut slope,
        );
        assert_eq!(m.check(3.01, at, 1.0, cmd(1.0)).1.zone, Zone::Clear);
        m.push(
            3.1,
            &[CloudPoint::xyz(1.0, 0.0, 0.3)],
            [0.22, 0.0],
            &mut slope,
        );
        assert_eq!(m.check(3.11, at, 1.0, cmd(1.0)).1.zone, Zone::Stop);
    }

    #[test]
    fn a_stopped_rover_waits_for_the_resume_gap() {
        let mut m = monitor();
        let at = Pose2::new(0.0, 0.0, 0.0);
        let mut flat = |_: f64, _: f64| 0.0;
        m.push(0.0, &person(0.9, 0.0), [0.22, 0.0], &mut flat);
        assert_eq!(m.check(0.0, at, 1.0, cmd(1.0)).1.zone, Zone::Stop);
        // the person stands 0.54 m ahead: beyond the stop zone at the slow speed (0.375 m)
        // but within it plus the gap, so the stop holds
        m.push(0.1, &person(0.9, 0.0), [0.22, 0.0], &mut flat);
        assert_eq!(m.check(0.1, at, 0.0, cmd(1.0)).1.zone, Zone::Stop);
        assert_eq!(m.stopped_since(), Some(0.0));
        // they step back to 0.9 m: creep on
        m.push(0.3, &person(1.26, 0.0), [0.22, 0.0], &mut flat);
        let (c, v) = m.check(0.3, at, 0.0, cmd(1.0));
        assert_eq!((v.zone, c.speed_mps), (Zone::Slow, 0.3));
        assert_eq!(m.stopped_since(), None);
    }
}
