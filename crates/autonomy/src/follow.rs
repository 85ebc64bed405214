//! Path following: pure pursuit on the rear-axle reference point of a bicycle model, within
//! the vehicle's steering and speed limits, with a speed governor that slows near obstacles;
//! forward or, for a car-like plan's reverse stretches, in reverse ([`PurePursuit::step_gear`]).
use lidarnav_core::{geom::wrap_angle, Pose2, VehicleParams};
use serde::{Deserialize, Serialize};

/// A command to the vehicle: front-wheel steering angle (radians, positive turns left) and
/// speed (m/s, negative in reverse: the escape manoeuvres, and the reverse stretches of a
/// car-like plan).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DriveCommand {
    pub steer_rad: f64,
    pub speed_mps: f64,
}

impl DriveCommand {
    /// Wheels straight, zero speed.
    pub const STOP: DriveCommand = DriveCommand {
        steer_rad: 0.0,
        speed_mps: 0.0,
    };
}

/// Settings of the pure-pursuit follower.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FollowerConfig {
    /// Smallest look-ahead distance, m.
    pub lookahead_min_m: f64,
    /// Look-ahead added per m/s of speed, s.
    pub lookahead_gain_s: f64,
    /// Shortest look-ahead near obstacles (the look-ahead is at most twice the clearance,
    /// and never below this), m.
    #[serde(default = "default_lookahead_near_m")]
    pub lookahead_near_m: f64,
    /// Cruise speed, m/s (capped by the vehicle's top speed).
    pub cruise_speed_mps: f64,
    /// Clearance below which the rover creeps at `creep_speed_mps`, m.
    pub slow_clearance_m: f64,
    /// Clearance at which the rover is back at cruise speed, m.
    pub full_speed_clearance_m: f64,
    /// Slowest speed while moving, m/s.
    pub creep_speed_mps: f64,
    /// Distance to the end of the path at which it counts as reached, m.
    pub goal_tolerance_m: f64,
    /// Distance to a cusp of a car-like plan (where it changes between forward and reverse)
    /// at which the rover stops and changes direction, m.
    #[serde(default = "default_cusp_tolerance_m")]
    pub cusp_tolerance_m: f64,
    /// Top speed in reverse, m/s.
    #[serde(default = "default_reverse_speed_mps")]
    pub reverse_speed_mps: f64,
}

fn default_cusp_tolerance_m() -> f64 {
    0.1
}

fn default_reverse_speed_mps() -> f64 {
    0.5
}

fn default_lookahead_near_m() -> f64 {
    0.25
}

impl Default for FollowerConfig {
    fn default() -> Self {
        FollowerConfig {
            lookahead_min_m: 0.6,
            lookahead_gain_s: 0.4,
            lookahead_near_m: default_lookahead_near_m(),
            cruise_speed_mps: 1.0,
            slow_clearance_m: 0.15,
            full_speed_clearance_m: 0.8,
            creep_speed_mps: 0.3,
            goal_tolerance_m: 0.3,
            cusp_tolerance_m: default_cusp_tolerance_m(),
            reverse_speed_mps: default_reverse_speed_mps(),
        }
    }
}

/// What the follower decided for this step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FollowOutput {
    pub command: DriveCommand,
    /// Index of the path segment the rover is on (the projection of its position).
    pub segment: usize,
    /// The path's end is within the goal tolerance.
    pub reached: bool,
    /// Distance still to drive along the path, m.
    pub remaining_m: f64,
}

/// Pure-pursuit path follower.
#[derive(Clone, Debug)]
pub struct PurePursuit {
    pub config: FollowerConfig,
    pub vehicle: VehicleParams,
}

impl PurePursuit {
    pub fn new(config: FollowerConfig, vehicle: VehicleParams) -> Self {
        PurePursuit { config, vehicle }
    }

    /// The command that follows `path` (a polyline in the local frame) from `pose`, at a speed
    /// governed by `clearance_m` (distance from the vehicle box to the nearest obstacle;
    /// `f64::INFINITY` when unknown). `from_segment` is the segment found last step, so the
    /// projection never jumps back along a path that loops near itself.
    pub fn step(
        &self,
        pose: Pose2,
        path: &[[f64; 2]],
        from_segment: usize,
        speed_now: f64,
        clearance_m: f64,
    ) -> FollowOutput {
        let tol = self.config.goal_tolerance_m;
        self.step_gear(pose, path, from_segment, speed_now, clearance_m, false, tol)
    }

    /// [`PurePursuit::step`] for one stretch of a car-like plan, driven forward or in
    /// `reverse`, reached within `tolerance_m` of its end. In reverse the rover is followed as
    /// the mirror car (heading + π): the same pursuit law gives the mirror steering angle, and
    /// since the heading turns by `v tan δ / L` with `v < 0`, the command steers the opposite
    /// way at a negative speed (at most `reverse_speed_mps`).
    #[allow(clippy::too_many_arguments)]
    pub fn step_gear(
        &self,
        pose: Pose2,
        path: &[[f64; 2]],
        from_segment: usize,
        speed_now: f64,
        clearance_m: f64,
        reverse: bool,
        tolerance_m: f64,
    ) -> FollowOutput {
        let mut cfg = self.config;
        cfg.goal_tolerance_m = tolerance_m;
        if reverse {
            cfg.cruise_speed_mps = cfg.cruise_speed_mps.min(cfg.reverse_speed_mps);
        }
        let cfg = &cfg;
        let pose = if reverse {
            Pose2::new(pose.x, pose.y, wrap_angle(pose.yaw + std::f64::consts::PI))
        } else {
            pose
        };
        if path.len() < 2 {
            let reached = path
                .first()
                .is_some_and(|p| dist([pose.x, pose.y], *p) <= cfg.goal_tolerance_m);
            return FollowOutput {
                command: DriveCommand::STOP,
                segment: 0,
                reached,
                remaining_m: 0.0,
            };
        }
        let here = [pose.x, pose.y];
        // projection onto the path, searching forward from the last segment
        let start = from_segment.min(path.len() - 2);
        let (mut best_seg, mut best_t, mut best_d) = (start, 0.0, f64::INFINITY);
        for i in start..path.len() - 1 {
            let (t, d) = project(here, path[i], path[i + 1]);
            if d < best_d - 1e-9 {
                best_seg = i;
                best_t = t;
                best_d = d;
            }
            // stop searching once the path has moved far away from the rover
            if d > best_d + 3.0 {
                break;
            }
        }
        let end = path[path.len() - 1];
        let seg_len = dist(path[best_seg], path[best_seg + 1]);
        let mut remaining = seg_len * (1.0 - best_t);
        for i in best_seg + 1..path.len() - 1 {
            remaining += dist(path[i], path[i + 1]);
        }
        let to_end = dist(here, end);
        // reached: within the tolerance, or past the end along the last segment nearby (at
        // least 0.5 m: a rover that passes a cusp a little to the side must not circle
        // round its point at full lock)
        let passed_m = (2.0 * cfg.goal_tolerance_m).max(0.5);
        if to_end <= cfg.goal_tolerance_m
            || (best_seg == path.len() - 2 && best_t >= 1.0 && to_end < passed_m)
        {
            return FollowOutput {
                command: DriveCommand::STOP,
                segment: best_seg,
                reached: true,
                remaining_m: 0.0,
            };
        }
        // near obstacles the look-ahead shrinks with the clearance (to `lookahead_near_m`):
        // a long look-ahead starts a turn early and cuts the corner on its inside, which is
        // where the obstacle the plan turns around stands
        let lookahead = (cfg.lookahead_min_m + cfg.lookahead_gain_s * speed_now.max(0.0))
            .min(if clearance_m.is_finite() {
                (2.0 * clearance_m).max(cfg.lookahead_near_m)
            } else {
                f64::INFINITY
            })
            .max(0.05);
        let target = point_along(path, best_seg, best_t, lookahead);
        // curvature of the arc through the target, in the vehicle frame
        let (s, c) = pose.yaw.sin_cos();
        let dx = target[0] - pose.x;
        let dy = target[1] - pose.y;
        let lx = c * dx + s * dy;
        let ly = -s * dx + c * dy;
        let l2 = (lx * lx + ly * ly).max(1e-9);
        let curvature = 2.0 * ly / l2;
        let max_steer = self.vehicle.max_steer_deg.to_radians();
        let steer = if lx < 0.3 * l2.sqrt() {
            // the target is more than ≈ 73° off the heading (beside or behind): pure pursuit's
            // arc degenerates (straight on for a target dead behind), so turn as hard as
            // the steering allows towards the target's side
            if ly >= 0.0 {
                max_steer
            } else {
                -max_steer
            }
        } else {
            (curvature * self.vehicle.wheelbase_m)
                .atan()
                .clamp(-max_steer, max_steer)
        };
        // speed: cruise, slowed by clearance, by curvature, and to stop at the end
        let vmax = cfg.cruise_speed_mps.min(self.vehicle.max_speed_mps);
        let mut v = vmax * clearance_factor(clearance_m, cfg);
        let heading_err = wrap_angle(ly.atan2(lx)).abs();
        v *= (1.0 - 0.6 * (heading_err / std::f64::consts::FRAC_PI_2).min(1.0)).max(0.2);
        let brake = (2.0 * self.vehicle.max_accel_mps2 * remaining).sqrt();
        v = v.min(brake).max(cfg.creep_speed_mps.min(vmax));
        let (steer, v) = if reverse { (-steer, -v) } else { (steer, v) };
        FollowOutput {
            command: DriveCommand {
                steer_rad: steer,
                speed_mps: v,
            },
            segment: best_seg,
            reached: false,
            remaining_m: remaining,
        }
    }
}

/// 0 at or below `slow_clearance_m`, 1 from `full_speed_clearance_m`, linear in between.
fn clearance_factor(clearance: f64, cfg: &FollowerConfig) -> f64 {
    if !clearance.is_finite() {
        return 1.0;
    }
    let span = (cfg.full_speed_clearance_m - cfg.slow_clearance_m).max(1e-6);
    ((clearance - cfg.slow_clearance_m) / span).clamp(0.0, 1.0)
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// (parameter in [0, 1], distance) of the projection of `p` onto segment `a`–`b`.
fn project(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> (f64, f64) {
    let (vx, vy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = vx * vx + vy * vy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * vx + (p[1] - a[1]) * vy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = [a[0] + t * vx, a[1] + t * vy];
    (t, dist(p, q))
}

/// The point `ahead` metres along the path from parameter `t` of segment `seg`; the path's end
/// if it is shorter.
fn point_along(path: &[[f64; 2]], seg: usize, t: f64, ahead: f64) -> [f64; 2] {
    let mut left = ahead;
    let mut a = {
        let (p, q) = (path[seg], path[seg + 1]);
        [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]
    };
    for &b in &path[seg + 1..] {
        let d = dist(a, b);
        if d >= left && d > 0.0 {
            let u = left / d;
            return [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])];
        }
        left -= d;
        a = b;
    }
    path[path.len() - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Integrates the bicycle model (rear-axle reference) for `dt`.
    fn drive(p: Pose2, cmd: DriveCommand, wheelbase: f64, dt: f64) -> Pose2 {
        let yaw_rate = cmd.speed_mps * cmd.steer_rad.tan() / wheelbase;
        Pose2::new(
            p.x + cmd.speed_mps * p.yaw.cos() * dt,
            p.y + cmd.speed_mps * p.yaw.sin() * dt,
            wrap_angle(p.yaw + yaw_rate * dt),
        )
    }

    fn run(path: &[[f64; 2]], start: Pose2, clearance: f64) -> (bool, f64, Pose2, f64) {
        let f = PurePursuit::new(FollowerConfig::default(), VehicleParams::default());
        let (mut pose, mut seg, mut v) = (start, 0, 0.0);
        let mut max_dev: f64 = 0.0;
        for _ in 0..20_000 {
            let out = f.step(pose, path, seg, v, clearance);
            assert!(out.command.steer_rad.abs() <= 30f64.to_radians() + 1e-12);
            assert!(out.command.speed_mps <= 2.0 + 1e-12 && out.command.speed_mps >= 0.0);
            if out.reached {
                return (true, max_dev, pose, v);
            }
            seg = out.segment;
            v = out.command.speed_mps;
            pose = drive(pose, out.command, 0.32, 0.01);
            let dev = path
                .windows(2)
                .map(|w| project([pose.x, pose.y], w[0], w[1]).1)
                .fold(f64::INFINITY, f64::min);
            max_dev = max_dev.max(dev);
        }
        (false, max_dev, pose, v)
    }

    #[test]
    fn follows_a_straight_line_from_an_offset() {
        let (ok, dev, end, _) = run(&[[0.0, 0.0], [10.0, 0.0]], Pose2::new(0.0, 0.5, 0.0), 10.0);
        assert!(ok);
        assert!(dev < 0.6, "deviation {dev}");
        assert!((end.x - 10.0).abs() < 0.35 && end.y.abs() < 0.2, "{end:?}");
    }

    #[test]
    fn follows_a_right_angle_within_the_turning_radius() {
        let path = [[0.0, 0.0], [5.0, 0.0], [5.0, 5.0]];
        let (ok, dev, end, _) = run(&path, Pose2::new(0.0, 0.0, 0.0), 10.0);
        assert!(ok);
        // cutting the corner is bounded by the look-ahead
        assert!(dev < 0.8, "deviation {dev}");
        assert!(
            (end.x - 5.0).abs() < 0.35 && (end.y - 5.0).abs() < 0.35,
            "{end:?}"
        );
    }

    /// A path that starts behind the rover (it just reached a waypoint heading the other way):
    /// the rover turns round within a few turning radii instead of driving on.
    #[test]
    fn turns_round_for_a_path_behind() {
        let path = [[0.0, 0.0], [0.0, -6.0]];
        let start = Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let (ok, dev, end, _) = run(&path, start, 10.0);
        assert!(ok, "did not reach the end: {end:?}");
        // the turning radius is 0.32 / tan 30° = 0.55 m: the loop stays within ~2 m
        assert!(dev < 2.0, "deviation {dev}");
    }

    /// A reverse stretch: the rover backs along a path behind it, with a bend, and ends
    /// within the tolerance; every command is a reverse one within the limits.
    #[test]
    fn follows_a_path_in_reverse() {
        let f = PurePursuit::new(FollowerConfig::default(), VehicleParams::default());
        let path = [[0.0, 0.0], [-3.0, 0.0], [-5.0, 1.5]];
        let (mut pose, mut seg, mut v) = (Pose2::new(0.0, 0.1, 0.0), 0, 0.0);
        let mut max_dev: f64 = 0.0;
        let mut reached = false;
        for _ in 0..5_000 {
            let out = f.step_gear(pose, &path, seg, v, 10.0, true, 0.1);
            if out.reached {
                reached = true;
                break;
            }
            assert!(out.command.speed_mps < 0.0 && out.command.speed_mps >= -0.5 - 1e-12);
            assert!(out.command.steer_rad.abs() <= 30f64.to_radians() + 1e-12);
            seg = out.segment;
            v = out.command.speed_mps.abs();
            pose = drive(pose, out.command, 0.32, 0.01);
            let dev = path
                .windows(2)
                .map(|w| project([pose.x, pose.y], w[0], w[1]).1)
                .fold(f64::INFINITY, f64::min);
            max_dev = max_dev.max(dev);
        }
        assert!(reached, "{pose:?}");
        assert!(dist([pose.x, pose.y], [-5.0, 1.5]) <= 0.2, "{pose:?}");
        assert!(max_dev < 0.4, "deviation {max_dev}");
        // it backed: the heading still points roughly away from the travel
        assert!(pose.yaw.cos() > 0.3, "{pose:?}");
    }

    #[test]
    fn slows_near_obstacles() {
        let f = PurePursuit::new(FollowerConfig::default(), VehicleParams::default());
        let path = [[0.0, 0.0], [20.0, 0.0]];
        let p = Pose2::new(1.0, 0.0, 0.0);
        let far = f.step(p, &path, 0, 1.0, 5.0).command.speed_mps;
        let near = f.step(p, &path, 0, 1.0, 0.5).command.speed_mps;
        let touching = f.step(p, &path, 0, 1.0, 0.1).command.speed_mps;
        assert!(far > near && near > touching, "{far} {near} {touching}");
        assert!((touching - FollowerConfig::default().creep_speed_mps).abs() < 1e-12);
    }

    #[test]
    fn degenerate_paths_stop() {
        let f = PurePursuit::new(FollowerConfig::default(), VehicleParams::default());
        let out = f.step(Pose2::default(), &[], 0, 0.0, 1.0);
        assert_eq!(out.command, DriveCommand::STOP);
        assert!(!out.reached);
        let out = f.step(Pose2::default(), &[[0.1, 0.0]], 0, 0.0, 1.0);
        assert!(out.reached);
    }
}
