//! Poses and frames.
//!
//! Conventions, used everywhere in lidarnav:
//! - body / sensor frames are x forward, y left, z up (ROS REP 103);
//! - the local world frame is East-North-Up (x east, y north, z up) at a reference point;
//! - a [`Pose3`] maps points from its child frame into its parent frame: `p_parent = R·p_child + t`;
//! - yaw is measured counter-clockwise from +x about +z, in radians.
pub use glam::{DQuat, DVec3, Vec3};
use serde::{Deserialize, Serialize};

/// A rigid transform (rotation then translation) from a child frame into a parent frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose3 {
    pub rotation: DQuat,
    pub translation: DVec3,
}

impl Default for Pose3 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose3 {
    pub const IDENTITY: Pose3 = Pose3 {
        rotation: DQuat::IDENTITY,
        translation: DVec3::ZERO,
    };

    pub fn new(rotation: DQuat, translation: DVec3) -> Self {
        Pose3 {
            rotation,
            translation,
        }
    }

    /// From roll, pitch, yaw (radians, applied as R = Rz(yaw)·Ry(pitch)·Rx(roll), the aerospace /
    /// ROS `rpy` convention) and a translation.
    pub fn from_rpy(roll: f64, pitch: f64, yaw: f64, translation: DVec3) -> Self {
        Pose3 {
            rotation: rpy_to_quat(roll, pitch, yaw),
            translation,
        }
    }

    /// Maps a point from the child frame into the parent frame.
    #[inline]
    pub fn transform_point(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    /// Rotates a vector (no translation).
    #[inline]
    pub fn transform_vector(&self, v: DVec3) -> DVec3 {
        self.rotation * v
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Pose3) -> Pose3 {
        Pose3 {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    pub fn inverse(&self) -> Pose3 {
        let r = self.rotation.inverse();
        Pose3 {
            rotation: r,
            translation: -(r * self.translation),
        }
    }

    /// Roll, pitch, yaw of the rotation (inverse of [`Pose3::from_rpy`]).
    pub fn rpy(&self) -> (f64, f64, f64) {
        quat_to_rpy(self.rotation)
    }
}

/// R = Rz(yaw)·Ry(pitch)·Rx(roll).
pub fn rpy_to_quat(roll: f64, pitch: f64, yaw: f64) -> DQuat {
    DQuat::from_rotation_z(yaw) * DQuat::from_rotation_y(pitch) * DQuat::from_rotation_x(roll)
}

/// Inverse of [`rpy_to_quat`]; yaw and roll in (−π, π], pitch in [−π/2, π/2].
pub fn quat_to_rpy(q: DQuat) -> (f64, f64, f64) {
    let (x, y, z, w) = (q.x, q.y, q.z, q.w);
    let sinr = 2.0 * (w * x + y * z);
    let cosr = 1.0 - 2.0 * (x * x + y * y);
    let roll = sinr.atan2(cosr);
    let sinp = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0);
    let pitch = sinp.asin();
    let siny = 2.0 * (w * z + x * y);
    let cosy = 1.0 - 2.0 * (y * y + z * z);
    let yaw = siny.atan2(cosy);
    (roll, pitch, yaw)
}

/// Wraps an angle into (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r <= -std::f64::consts::PI {
        r += two_pi;
    } else if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// A planar pose of the vehicle: position in the local frame and yaw about +z.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Pose2 {
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Pose2 { x, y, yaw }
    }
    /// Euclidean distance of the positions.
    pub fn distance(&self, other: &Pose2) -> f64 {
        ((self.x - other.x).powi(2) + (self.y - other.y).powi(2)).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn rpy_round_trip(r in -3.0f64..3.0, p in -1.5f64..1.5, y in -3.1f64..3.1) {
            let q = rpy_to_quat(r, p, y);
            let (r2, p2, y2) = quat_to_rpy(q);
            let q2 = rpy_to_quat(r2, p2, y2);
            // same rotation (q and -q are the same rotation)
            prop_assert!(q.dot(q2).abs() > 1.0 - 1e-9);
        }

        #[test]
        fn compose_inverse_is_identity(r in -3.0f64..3.0, p in -1.5f64..1.5, y in -3.1f64..3.1,
                                        tx in -10.0f64..10.0, ty in -10.0f64..10.0, tz in -10.0f64..10.0,
                                        px in -5.0f64..5.0, py in -5.0f64..5.0, pz in -5.0f64..5.0) {
            let a = Pose3::from_rpy(r, p, y, DVec3::new(tx, ty, tz));
            let pt = DVec3::new(px, py, pz);
            let back = a.inverse().transform_point(a.transform_point(pt));
            prop_assert!((back - pt).length() < 1e-9);
            let c = a.compose(&a.inverse());
            prop_assert!(c.transform_point(pt).distance(pt) < 1e-9);
        }

        #[test]
        fn wrap_stays_in_range(a in -100.0f64..100.0) {
            let w = wrap_angle(a);
            prop_assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI + 1e-12);
            prop_assert!(((w - a) / std::f64::consts::TAU - ((w - a) / std::f64::consts::TAU).round()).abs() < 1e-9);
        }
    }

    #[test]
    fn yaw_rotates_x_to_y() {
        let p = Pose3::from_rpy(0.0, 0.0, std::f64::consts::FRAC_PI_2, DVec3::ZERO);
        let v = p.transform_point(DVec3::X);
        assert!((v - DVec3::Y).length() < 1e-12);
    }
}
