//! Interpolation between two bracketing records: quaternion slerp and linear position.
use lidarnav_core::{DQuat, DVec3};

/// Slerp between two attitudes with the per-pair work done once: each evaluation costs one
/// `sin_cos` and a quaternion product. The shorter arc is always taken, so a yaw crossing ±180°
/// interpolates through 180°, not through 0°.
#[derive(Clone, Copy, Debug)]
pub struct Slerp {
    q0: DQuat,
    axis: DVec3,
    half_angle: f64,
}

impl Slerp {
    pub fn new(q0: DQuat, q1: DQuat) -> Self {
        let mut d = q0.inverse() * q1;
        if d.w < 0.0 {
            d = -d;
        }
        let d = d.normalize();
        let v = DVec3::new(d.x, d.y, d.z);
        let s = v.length();
        let half_angle = s.atan2(d.w);
        let axis = if s > 1e-15 { v / s } else { DVec3::X };
        Slerp {
            q0,
            axis,
            half_angle,
        }
    }

    /// The same interpolation with `q` applied before it: `premultiplied(q).at(f) = q · at(f)`.
    pub fn premultiplied(&self, q: DQuat) -> Self {
        Slerp {
            q0: q * self.q0,
            ..*self
        }
    }

    /// The attitude a fraction `f` (0 at q0, 1 at q1) of the way.
    #[inline]
    pub fn at(&self, f: f64) -> DQuat {
        let (s, c) = sin_cos(f * self.half_angle);
        self.q0 * DQuat::from_xyzw(self.axis.x * s, self.axis.y * s, self.axis.z * s, c)
    }

    /// Total rotation between the two attitudes, rad.
    pub fn angle(&self) -> f64 {
        2.0 * self.half_angle
    }
}

/// `x.sin_cos()`, by its Taylor series for the small angles of consecutive IMU records
/// (|x| < 0.1 rad: a half-angle of 5.7°, 11° between records 10 ms apart = 1100°/s), where
/// the first omitted terms are below 0.1¹⁰/10! = 3·10⁻¹⁶ (a rounding error of `f64`), and by
/// the library otherwise. A libm `sincos` is about a hundred instructions; this is a dozen.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() < 0.1 {
        let x2 = x * x;
        let s = x * (1.0 - x2 / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0 * (1.0 - x2 / 72.0))));
        let c = 1.0 - x2 / 2.0 * (1.0 - x2 / 12.0 * (1.0 - x2 / 30.0 * (1.0 - x2 / 56.0)));
        (s, c)
    } else {
        x.sin_cos()
    }
}

/// Linear interpolation of positions.
#[inline]
pub fn lerp(p0: DVec3, p1: DVec3, f: f64) -> DVec3 {
    p0 + (p1 - p0) * f
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarnav_core::geom::{quat_to_rpy, rpy_to_quat, wrap_angle};
    use proptest::prelude::*;

    #[test]
    fn yaw_wraps_through_180() {
        let a = rpy_to_quat(0.0, 0.0, 170f64.to_radians());
        let b = rpy_to_quat(0.0, 0.0, -170f64.to_radians());
        let s = Slerp::new(a, b);
        let (_, _, y) = quat_to_rpy(s.at(0.5));
        assert!((y.abs() - std::f64::consts::PI).abs() < 1e-9, "{y}");
        assert!((s.angle() - 20f64.to_radians()).abs() < 1e-9);
        let (_, _, y) = quat_to_rpy(s.at(0.25));
        assert!((wrap_angle(y - 175f64.to_radians())).abs() < 1e-9, "{y}");
    }

    proptest! {
        /// Against glam's own slerp (an independent implementation) and the end points.
        #[test]
        fn matches_glam_slerp(r0 in -3.0f64..3.0, p0 in -1.4f64..1.4, y0 in -3.1f64..3.1,
                              r1 in -3.0f64..3.0, p1 in -1.4f64..1.4, y1 in -3.1f64..3.1,
                              f in 0.0f64..1.0) {
            let a = rpy_to_quat(r0, p0, y0);
            let b = rpy_to_quat(r1, p1, y1);
            let s = Slerp::new(a, b);
            prop_assert!(s.at(0.0).dot(a).abs() > 1.0 - 1e-12);
            prop_assert!(s.at(1.0).dot(b).abs() > 1.0 - 1e-9);
            let bb = if a.dot(b) < 0.0 { -b } else { b };
            let g = a.slerp(bb, f);
            prop_assert!(s.at(f).dot(g).abs() > 1.0 - 1e-9);
        }

        /// The series agrees with the library's `sin_cos` to rounding.
        #[test]
        fn sin_cos_series_is_exact(x in -0.2f64..0.2) {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            prop_assert!((s - s0).abs() <= 4e-17 + 1e-15 * s0.abs(), "{x}: {s} vs {s0}");
            prop_assert!((c - c0).abs() <= 2e-16, "{x}: {c} vs {c0}");
        }

        /// Folding a rotation in first is the same as applying it after.
        #[test]
        fn premultiplied_is_applied_first(r0 in -3.0f64..3.0, y0 in -3.1f64..3.1, y1 in -3.1f64..3.1,
                                          h in -3.1f64..3.1, f in 0.0f64..1.0) {
            let s = Slerp::new(rpy_to_quat(r0, 0.1, y0), rpy_to_quat(-r0, 0.2, y1));
            let q = DQuat::from_rotation_z(h);
            prop_assert!(s.premultiplied(q).at(f).dot(q * s.at(f)).abs() > 1.0 - 1e-12);
        }

        /// Constant-rate rotation about any axis is reproduced exactly.
        #[test]
        fn constant_rate_is_exact(ax in -1.0f64..1.0, ay in -1.0f64..1.0, az in 0.1f64..1.0,
                                  w in 0.0f64..3.0, f in 0.0f64..1.0) {
            let axis = DVec3::new(ax, ay, az).normalize();
            let q0 = rpy_to_quat(0.3, -0.2, 1.0);
            let q1 = DQuat::from_axis_angle(axis, w) * q0;
            let s = Slerp::new(q0, q1);
            let want = DQuat::from_axis_angle(axis, w * f) * q0;
            prop_assert!(s.at(f).dot(want).abs() > 1.0 - 1e-12);
        }
    }
}
