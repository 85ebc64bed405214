//! The rover's geometry: sensor mounts, the RTK antenna lever arm, the vehicle's dimensions and
//! kinematic limits. These are sections of the rover configuration file (TOML), shared by the
//! simulator (which places the sensors) and georeferencing (which undoes it).
//!
//! The **body frame**: origin on the ground directly below the midpoint of the rear axle (the
//! reference point of the bicycle model), x forward, y left, z up.
use crate::geom::{rpy_to_quat, DVec3, Pose3};
use serde::{Deserialize, Serialize};

/// A mounting: where a sensor's frame sits in the body frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Extrinsic {
    /// Position of the sensor frame's origin in the body frame, m.
    pub xyz: [f64; 3],
    /// Orientation of the sensor frame in the body frame: roll, pitch, yaw in degrees
    /// (R = Rz(yaw)·Ry(pitch)·Rx(roll)).
    #[serde(default)]
    pub rpy_deg: [f64; 3],
}

impl Extrinsic {
    pub fn new(xyz: [f64; 3], rpy_deg: [f64; 3]) -> Self {
        Extrinsic { xyz, rpy_deg }
    }
    /// The pose mapping sensor-frame points into the body frame.
    pub fn pose(&self) -> Pose3 {
        let [r, p, y] = self.rpy_deg.map(f64::to_radians);
        Pose3::new(rpy_to_quat(r, p, y), DVec3::from_array(self.xyz))
    }
}

/// Where the sensors sit on the rover.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mounts {
    /// LiDAR frame (x forward, y left, z up as the decoder outputs) in the body frame.
    pub lidar: Extrinsic,
    /// IMU sensor frame in the body frame. The IMU reports the attitude of this frame.
    pub imu: Extrinsic,
    /// RTK antenna phase centre in the body frame, m (the lever arm).
    pub antenna_xyz: [f64; 3],
}

impl Default for Mounts {
    /// The reference rover: LiDAR 0.45 m above the ground, 0.22 m ahead of the rear axle; IMU
    /// fixed to the LiDAR just below it; RTK antenna 0.30 m above the LiDAR, 0.10 m behind and
    /// 0.05 m to the left.
    fn default() -> Self {
        Mounts {
            lidar: Extrinsic::new([0.22, 0.0, 0.45], [0.0, 0.0, 0.0]),
            imu: Extrinsic::new([0.22, 0.0, 0.40], [0.0, 0.0, 0.0]),
            antenna_xyz: [0.12, 0.05, 0.75],
        }
    }
}

/// Dimensions and kinematic limits of the vehicle (an Ackermann 1:8 RC car by default).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// Distance between the axles, m.
    pub wheelbase_m: f64,
    /// Largest steering angle of the front wheels, degrees.
    pub max_steer_deg: f64,
    /// Top speed, m/s.
    pub max_speed_mps: f64,
    /// Largest acceleration and braking, m/s².
    pub max_accel_mps2: f64,
    /// The collision box: full length (x), width (y), height (z), m.
    pub box_size_m: [f64; 3],
    /// Centre of the collision box in the body frame, m.
    pub box_center_m: [f64; 3],
}

impl Default for VehicleParams {
    fn default() -> Self {
        VehicleParams {
            wheelbase_m: 0.32,
            max_steer_deg: 30.0,
            max_speed_mps: 2.0,
            max_accel_mps2: 1.5,
            box_size_m: [0.4, 0.3, 0.6],
            box_center_m: [0.16, 0.0, 0.3],
        }
    }
}

impl VehicleParams {
    /// Smallest turning radius of the rear-axle midpoint, m.
    pub fn min_turn_radius(&self) -> f64 {
        self.wheelbase_m / self.max_steer_deg.to_radians().tan()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn extrinsic_pose_maps_origin_to_mount() {
        let e = Extrinsic::new([1.0, 2.0, 3.0], [0.0, 0.0, 90.0]);
        let p = e.pose();
        let o = p.transform_point(DVec3::ZERO);
        assert!((o - DVec3::new(1.0, 2.0, 3.0)).length() < 1e-12);
        let x = p.transform_point(DVec3::X) - o;
        assert!((x - DVec3::Y).length() < 1e-12);
    }

    #[test]
    fn toml_round_trip() {
        let m = Mounts::default();
        let s = toml::to_string(&m).unwrap();
        let back: Mounts = toml::from_str(&s).unwrap();
        assert_eq!(back, m);
        // unknown keys are refused, so a typo in a rover file is an error, not a silent default
        let bad = s.replace("antenna_xyz", "antena_xyz");
        assert!(toml::from_str::<Mounts>(&bad).is_err());
    }

    #[test]
    fn turning_radius_of_reference_rover() {
        let r = VehicleParams::default().min_turn_radius();
        assert!((r - 0.5543).abs() < 1e-3, "{r}");
    }
}
