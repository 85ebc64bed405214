//! The rover: an Ackermann car as a kinematic bicycle model that follows the terrain, driven by
//! commands, by a pure-pursuit controller through waypoints, or along a file of timed poses.
use crate::error::{Result, SimError};
use crate::terrain::Terrain;
use lidarnav_core::geom::{rpy_to_quat, wrap_angle};
use lidarnav_core::{DVec3, Pose2, Pose3, VehicleParams};
use serde::{Deserialize, Serialize};

/// One drive command: front-wheel steering angle (rad, positive = left) and target speed (m/s).
/// Both are clamped to the vehicle's limits; the speed is reached at the vehicle's acceleration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DriveCommand {
    pub steer_rad: f64,
    pub speed_mps: f64,
}

/// The planar state of the bicycle model (reference point: rear-axle midpoint).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RoverState {
    pub pose: Pose2,
    pub speed_mps: f64,
    pub steer_rad: f64,
}

/// Track width used to place the wheels on the terrain, m.
pub const TRACK_M: f64 = 0.26;

impl RoverState {
    /// Advances by `dt` under `cmd` (exact arc integration of the bicycle model).
    pub fn step(&mut self, cmd: DriveCommand, v: &VehicleParams, dt: f64) {
        let max_steer = v.max_steer_deg.to_radians();
        self.steer_rad = cmd.steer_rad.clamp(-max_steer, max_steer);
        let target = cmd.speed_mps.clamp(-v.max_speed_mps, v.max_speed_mps);
        let dv = (target - self.speed_mps).clamp(-v.max_accel_mps2 * dt, v.max_accel_mps2 * dt);
        let v0 = self.speed_mps;
        self.speed_mps += dv;
        let ds = 0.5 * (v0 + self.speed_mps) * dt;
        let k = self.steer_rad.tan() / v.wheelbase_m;
        let p = &mut self.pose;
        let dyaw = k * ds;
        if dyaw.abs() < 1e-9 {
            p.x += ds * p.yaw.cos();
            p.y += ds * p.yaw.sin();
        } else {
            let r = 1.0 / k;
            p.x += r * ((p.yaw + dyaw).sin() - p.yaw.sin());
            p.y -= r * ((p.yaw + dyaw).cos() - p.yaw.cos());
        }
        p.yaw = wrap_angle(p.yaw + dyaw);
    }
}

/// The 3-D body pose of a planar pose standing on the terrain: z from the rear wheels, pitch
/// from front vs rear, roll from left vs right wheels.
pub fn body_pose(p: Pose2, terrain: &Terrain, v: &VehicleParams) -> Pose3 {
    let (s, c) = p.yaw.sin_cos();
    let at = |fx: f64, fy: f64| terrain.height(p.x + c * fx - s * fy, p.y + s * fx + c * fy);
    let hw = 0.5 * TRACK_M;
    let (rl, rr) = (at(0.0, hw), at(0.0, -hw));
    let (fl, fr) = (at(v.wheelbase_m, hw), at(v.wheelbase_m, -hw));
    let zr = 0.5 * (rl + rr);
    let zf = 0.5 * (fl + fr);
    let pitch = -(zf - zr).atan2(v.wheelbase_m);
    let roll = (0.5 * (rl + fl) - 0.5 * (rr + fr)).atan2(TRACK_M);
    Pose3::new(rpy_to_quat(roll, pitch, p.yaw), DVec3::new(p.x, p.y, zr))
}

/// A pure-pursuit controller through waypoints; stops at the last one.
#[derive(Clone, Debug)]
pub struct WaypointFollower {
    waypoints: Vec<[f64; 2]>,
    next: usize,
    speed: f64,
}

impl WaypointFollower {
    pub fn new(waypoints: Vec<[f64; 2]>, speed_mps: f64) -> Self {
        WaypointFollower {
            waypoints,
            next: 0,
            speed: speed_mps,
        }
    }

    /// Whether the last waypoint was reached.
    pub fn done(&self) -> bool {
        self.next >= self.waypoints.len()
    }

    /// Index of the waypoint being driven to.
    pub fn next_index(&self) -> usize {
        self.next
    }

    /// The command for the current state.
    pub fn command(&mut self, st: &RoverState, v: &VehicleParams) -> DriveCommand {
        let p = st.pose;
        while let Some(w) = self.waypoints.get(self.next) {
            let last = self.next + 1 == self.waypoints.len();
            let d = ((w[0] - p.x).powi(2) + (w[1] - p.y).powi(2)).sqrt();
            if d < if last { 0.25 } else { 0.6 } {
                self.next += 1;
            } else {
                break;
            }
        }
        let Some(w) = self.waypoints.get(self.next) else {
            return DriveCommand {
                steer_rad: 0.0,
                speed_mps: 0.0,
            };
        };
        let (dx, dy) = (w[0] - p.x, w[1] - p.y);
        let d = (dx * dx + dy * dy).sqrt();
        let alpha = wrap_angle(dy.atan2(dx) - p.yaw);
        let ld = d.clamp(0.3, 1.5);
        let steer = (2.0 * v.wheelbase_m * alpha.sin() / ld).atan();
        let last = self.next + 1 == self.waypoints.len();
        let mut speed = self.speed.min(v.max_speed_mps);
        if last {
            // brake to arrive: v² = 2·a·d
            speed = speed.min((2.0 * 0.5 * v.max_accel_mps2 * d).sqrt());
        }
        if alpha.abs() > 1.0 {
            speed = speed.min(0.5);
        }
        DriveCommand {
            steer_rad: steer,
            speed_mps: speed,
        }
    }
}

/// A trajectory of timed planar poses (seconds from simulation start), linearly interpolated.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    pub samples: Vec<(f64, Pose2)>,
}

impl Trajectory {
    /// Parses lines `t x y yaw_deg` (whitespace or commas; `#` comments; times increasing).
    pub fn parse(text: &str) -> Result<Trajectory> {
        let mut samples: Vec<(f64, Pose2)> = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let vals: std::result::Result<Vec<f64>, _> = line
                .split(|c: char| c == ',' || c.is_whitespace())
                .filter(|s| !s.is_empty())
                .map(str::parse::<f64>)
                .collect();
            let err = |why: &str| SimError::Trajectory {
                line: i + 1,
                why: why.to_string(),
            };
            let vals = vals.map_err(|e| err(&e.to_string()))?;
            if vals.len() != 4 {
                return Err(err("expected 4 numbers: t x y yaw_deg"));
            }
            if vals.iter().any(|v| !v.is_finite()) {
                return Err(err("not a finite number"));
            }
            if let Some((tp, _)) = samples.last() {
                if vals[0] <= *tp {
                    return Err(err("times must increase"));
                }
            }
            samples.push((vals[0], Pose2::new(vals[1], vals[2], vals[3].to_radians())));
        }
        if samples.len() < 2 {
            return Err(SimError::Trajectory {
                line: 0,
                why: "need at least two poses".into(),
            });
        }
        Ok(Trajectory { samples })
    }

    /// Interpolated pose at `t` (clamped to the ends) and the speed there.
    pub fn at(&self, t: f64) -> (Pose2, f64) {
        let s = &self.samples;
        let i = s.partition_point(|(ts, _)| *ts <= t);
        if i == 0 {
            return (s[0].1, 0.0);
        }
        if i >= s.len() {
            return (s[s.len() - 1].1, 0.0);
        }
        let (t0, a) = s[i - 1];
        let (t1, b) = s[i];
        let f = (t - t0) / (t1 - t0);
        let yaw = wrap_angle(a.yaw + f * wrap_angle(b.yaw - a.yaw));
        let p = Pose2::new(a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), yaw);
        (p, a.distance(&b) / (t1 - t0))
    }

    /// Time of the last pose.
    pub fn end(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Constant steering drives a circle of radius L / tan(δ).
        #[test]
        fn constant_steer_is_a_circle(steer in 0.05f64..0.5, speed in 0.2f64..2.0) {
            let v = VehicleParams::default();
            let mut st = RoverState { speed_mps: speed, ..Default::default() };
            let r = v.wheelbase_m / steer.tan();
            for _ in 0..2000 {
                st.step(DriveCommand { steer_rad: steer, speed_mps: speed }, &v, 0.005);
                // centre of the circle is (0, r)
                let d = (st.pose.x.powi(2) + (st.pose.y - r).powi(2)).sqrt();
                prop_assert!((d - r).abs() < 1e-6 * r.max(1.0));
            }
        }
    }

    #[test]
    fn limits_are_respected() {
        let v = VehicleParams::default();
        let mut st = RoverState::default();
        st.step(
            DriveCommand {
                steer_rad: 2.0,
                speed_mps: 10.0,
            },
            &v,
            0.1,
        );
        assert!((st.steer_rad - v.max_steer_deg.to_radians()).abs() < 1e-12);
        assert!((st.speed_mps - v.max_accel_mps2 * 0.1).abs() < 1e-12);
    }

    #[test]
    fn trajectory_parse_and_errors() {
        let t = Trajectory::parse("# t x y yaw\n0 0 0 0\n1, 2, 0, 90\n").unwrap();
        let (p, v) = t.at(0.5);
        assert!((p.x - 1.0).abs() < 1e-12 && (v - 2.0).abs() < 1e-12);
        assert!((p.yaw - 45f64.to_radians()).abs() < 1e-12);
        assert!(matches!(
            Trajectory::parse("0 0 0 0\n0 1 1 1\n"),
            Err(SimError::Trajectory { line: 2, .. })
        ));
        assert!(Trajectory::parse("0 0 0\n").is_err());
        assert!(Trajectory::parse("0 0 0 nan\n1 0 0 0").is_err());
    }
}
