//! The plain records georeferencing consumes, independent of any wire format. The decoder
//! adapters (VLP-16, MIP, SBP) turn their messages into these.
use lidarnav_core::{geom::rpy_to_quat, DQuat, FixMode, Llh, ReturnType};

/// One LiDAR return in the sensor frame (x forward, y left, z up, m) with its firing time on the
/// LiDAR's own clock (s; for the VLP-16 seconds since the top of the hour).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LidarPoint {
    pub xyz: [f32; 3],
    pub intensity: u8,
    pub ring: u8,
    pub return_type: ReturnType,
    pub time_s: f64,
}

/// One attitude record of the IMU: the orientation of the IMU's sensor frame (x forward, y left,
/// z up) in East-North-Up, as the IMU measures it (its heading error included), stamped in GPS
/// time (s since the GPS epoch).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeSample {
    pub gps_time_s: f64,
    /// Maps IMU-frame vectors into ENU.
    pub q_enu_imu: DQuat,
}

/// NED → ENU as a rotation (swap x and y, negate z).
fn q_enu_ned() -> DQuat {
    DQuat::from_xyzw(
        std::f64::consts::FRAC_1_SQRT_2,
        std::f64::consts::FRAC_1_SQRT_2,
        0.0,
        0.0,
    )
}

/// FLU → FRD (a half turn about x).
fn q_frd_flu() -> DQuat {
    DQuat::from_xyzw(1.0, 0.0, 0.0, 0.0)
}

impl AttitudeSample {
    /// From the Euler angles a MicroStrain IMU reports: roll, pitch, yaw (rad) of its
    /// forward-right-down sensor frame relative to North-East-Down (yaw = heading, clockwise from
    /// north).
    pub fn from_ned_euler(gps_time_s: f64, roll: f64, pitch: f64, yaw: f64) -> Self {
        let q_ned_frd = rpy_to_quat(roll, pitch, yaw);
        AttitudeSample {
            gps_time_s,
            q_enu_imu: (q_enu_ned() * q_ned_frd * q_frd_flu()).normalize(),
        }
    }

    /// From a quaternion of the forward-right-down sensor frame relative to NED.
    pub fn from_ned_quat(gps_time_s: f64, q_ned_frd: DQuat) -> Self {
        AttitudeSample {
            gps_time_s,
            q_enu_imu: (q_enu_ned() * q_ned_frd * q_frd_flu()).normalize(),
        }
    }

    /// The MicroStrain Euler angles (roll, pitch, yaw in NED, rad) of this attitude.
    pub fn to_ned_euler(&self) -> (f64, f64, f64) {
        let q_ned_frd = q_enu_ned().inverse() * self.q_enu_imu * q_frd_flu().inverse();
        lidarnav_core::geom::quat_to_rpy(q_ned_frd)
    }
}

/// An RTK position of the rover's antenna.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RtkPosition {
    /// Rover antenna minus base antenna in the North-East-Down frame at the base, m.
    BaselineNed([f64; 3]),
    /// Absolute geodetic position of the rover antenna.
    Llh(Llh),
}

/// One RTK solution, stamped in GPS time (s since the GPS epoch).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RtkSample {
    pub gps_time_s: f64,
    pub position: RtkPosition,
    pub fix: FixMode,
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarnav_core::DVec3;
    use proptest::prelude::*;

    #[test]
    fn ned_heading_maps_to_enu_yaw() {
        // heading 30° east of north: the forward axis points to azimuth 30° → ENU (sin30, cos30)
        let a = AttitudeSample::from_ned_euler(0.0, 0.0, 0.0, 30f64.to_radians());
        let fwd = a.q_enu_imu * DVec3::X;
        assert!((fwd - DVec3::new(0.5, 0.75f64.sqrt(), 0.0)).length() < 1e-12);
        // y is left, z up
        let up = a.q_enu_imu * DVec3::Z;
        assert!((up - DVec3::Z).length() < 1e-12);
        let left = a.q_enu_imu * DVec3::Y;
        assert!((left - DVec3::new(-(0.75f64.sqrt()), 0.5, 0.0)).length() < 1e-12);
    }

    #[test]
    fn positive_ned_roll_lowers_the_left_side() {
        // NED roll right-wing-down: the left (y) axis of FLU goes up
        let a = AttitudeSample::from_ned_euler(0.0, 10f64.to_radians(), 0.0, 0.0);
        let left = a.q_enu_imu * DVec3::Y;
        assert!(left.z > 0.17 && left.z < 0.18, "{left}");
        // NED pitch nose-up: forward axis goes up
        let b = AttitudeSample::from_ned_euler(0.0, 0.0, 10f64.to_radians(), 0.0);
        assert!((b.q_enu_imu * DVec3::X).z > 0.17);
    }

    proptest! {
        #[test]
        fn euler_round_trip(r in -3.0f64..3.0, p in -1.5f64..1.5, y in -3.1f64..3.1) {
            let a = AttitudeSample::from_ned_euler(0.0, r, p, y);
            let (r2, p2, y2) = a.to_ned_euler();
            let b = AttitudeSample::from_ned_euler(0.0, r2, p2, y2);
            prop_assert!(a.q_enu_imu.dot(b.q_enu_imu).abs() > 1.0 - 1e-9);
        }
    }
}
