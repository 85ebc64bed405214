//! Range and box crop.
use crate::error::{invalid, FilterError};
use serde::{Deserialize, Serialize};

/// Keeps points whose horizontal-or-3D range from `origin` lies in `[min_range, max_range]` and
/// whose z lies in `[min_z, max_z]`. Non-finite points are always dropped.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CropParams {
    /// Closest kept range in metres (drops returns from the rover itself).
    #[serde(default)]
    pub min_range: f32,
    /// Farthest kept range in metres.
    #[serde(default = "inf")]
    pub max_range: f32,
    /// Lowest kept z in metres.
    #[serde(default = "neg_inf")]
    pub min_z: f32,
    /// Highest kept z in metres.
    #[serde(default = "inf")]
    pub max_z: f32,
    /// Measure the range in the x-y plane only (default: 3D).
    #[serde(default)]
    pub horizontal: bool,
    /// Where ranges are measured from (the sensor, in the cloud's frame).
    #[serde(default)]
    pub origin: [f32; 3],
}

fn inf() -> f32 {
    f32::INFINITY
}
fn neg_inf() -> f32 {
    f32::NEG_INFINITY
}

impl Default for CropParams {
    fn default() -> Self {
        CropParams {
            min_range: 0.0,
            max_range: f32::INFINITY,
            min_z: f32::NEG_INFINITY,
            max_z: f32::INFINITY,
            horizontal: false,
            origin: [0.0; 3],
        }
    }
}

impl CropParams {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), FilterError> {
        const F: &str = "crop";
        if self.min_range.is_nan() || self.min_range < 0.0 {
            return Err(invalid(F, "min_range", self.min_range, "must be ≥ 0"));
        }
        if self.max_range.is_nan() || self.max_range < self.min_range {
            return Err(invalid(
                F,
                "max_range",
                self.max_range,
                "must be ≥ min_range",
            ));
        }
        if self.min_z.is_nan() || self.max_z.is_nan() || self.max_z < self.min_z {
            return Err(invalid(F, "max_z", self.max_z, "must be ≥ min_z"));
        }
        if !self.origin.iter().all(|v| v.is_finite()) {
            return Err(invalid(
                F,
                "origin",
                format!("{:?}", self.origin),
                "must be finite",
            ));
        }
        Ok(())
    }

    /// Whether a point is kept.
    #[inline]
    pub fn keeps(&self, p: [f32; 3]) -> bool {
        if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
            return false;
        }
        let dx = p[0] - self.origin[0];
        let dy = p[1] - self.origin[1];
        let dz = if self.horizontal {
            0.0
        } else {
            p[2] - self.origin[2]
        };
        let r2 = dx * dx + dy * dy + dz * dz;
        r2 >= self.min_range * self.min_range
            && r2 <= self.max_range * self.max_range
            && p[2] >= self.min_z
            && p[2] <= self.max_z
    }

    /// Indices of the kept points, ascending, into `out` (cleared first).
    pub fn filter_indices(&self, points: &[[f32; 3]], out: &mut Vec<u32>) {
        out.clear();
        out.extend(
            points
                .iter()
                .enumerate()
                .filter(|(_, p)| self.keeps(**p))
                .map(|(i, _)| i as u32),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn kept_points_are_within_range(x in -50f32..50.0, y in -50f32..50.0, z in -5f32..5.0) {
            let c = CropParams { min_range: 1.0, max_range: 20.0, ..Default::default() };
            let r = (x * x + y * y + z * z).sqrt();
            if c.keeps([x, y, z]) {
                prop_assert!((0.999..=20.001).contains(&r));
            } else {
                prop_assert!(r <= 1.001 || r >= 19.999);
            }
        }
    }

    #[test]
    fn nan_is_dropped_and_bad_ranges_rejected() {
        let c = CropParams::default();
        assert!(!c.keeps([f32::NAN, 0.0, 0.0]));
        assert!(c.keeps([1.0, 2.0, 3.0]));
        let bad = CropParams {
            min_range: 5.0,
            max_range: 1.0,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
    }
}
