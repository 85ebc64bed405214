//! The VLP-16: 16 lasers at their real elevation angles and vertical offsets, spinning at
//! 5–20 Hz, firing every 55.296 µs (one laser every 2.304 µs), each firing cast from the sensor
//! pose at its own instant.
use crate::scenario::ReturnMode;
use crate::world::World;
use lidarnav_core::{DVec3, Pose3};
use rand::Rng;
use rand_distr::StandardNormal;

/// One firing sequence of 16 lasers, µs.
pub const FIRING_CYCLE_S: f64 = 55.296e-6;
/// Between two lasers of a sequence, µs.
pub const LASER_SPACING_S: f64 = 2.304e-6;
/// Range resolution of a data packet, m.
pub const RANGE_UNIT_M: f64 = 0.002;
/// Shortest range the sensor reports, m.
pub const MIN_RANGE_M: f64 = 0.3;

/// VLP-16 laser geometry by laser id (= channel within a firing sequence).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vlp16Calibration {
    pub elevation_deg: [f64; 16],
    /// Vertical offset of each laser's origin, m (the manual's "vertical correction").
    pub vert_offset_m: [f64; 16],
}

impl Default for Vlp16Calibration {
    /// The factory calibration of `lidarnav-velodyne` (the VLP-16 manual's table), the one its
    /// decoder uses by default.
    fn default() -> Self {
        Vlp16Calibration::from_velodyne(&lidarnav_velodyne::Calibration::vlp16_default())
    }
}

impl Vlp16Calibration {
    /// Elevations and vertical offsets of a `lidarnav-velodyne` calibration (its azimuth and
    /// distance corrections are not modelled: the VLP-16's are zero).
    pub fn from_velodyne(c: &lidarnav_velodyne::Calibration) -> Self {
        Vlp16Calibration {
            elevation_deg: std::array::from_fn(|i| c.lasers[i].vert_correction.to_degrees()),
            vert_offset_m: std::array::from_fn(|i| c.lasers[i].vert_offset_correction),
        }
    }
}

/// Unit direction and origin of laser `l` at azimuth `az` (rad, clockwise from +x) in the
/// sensor frame: the inverse of the decoder's `x = (r·cos ω − o·sin ω)·cos α`,
/// `y = −(r·cos ω − o·sin ω)·sin α`, `z = r·sin ω + o·cos ω`.
#[inline]
pub fn laser_ray(cos_el: f64, sin_el: f64, offset: f64, az: f64) -> (DVec3, DVec3) {
    let (sa, ca) = az.sin_cos();
    let u = DVec3::new(cos_el * ca, -cos_el * sa, sin_el);
    let n = DVec3::new(-sin_el * ca, sin_el * sa, cos_el);
    (n * offset, u)
}

/// One return of one laser firing.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Return {
    /// Distance in 2 mm units (0 = no return).
    pub raw: u16,
    pub intensity: u8,
    /// Object id of what was hit; `None` without a return.
    pub id: Option<u16>,
}

/// The model of the sensor's optics: noise, range limits, intensity, return selection.
#[derive(Clone, Debug)]
pub struct LidarModel {
    pub calib: Vlp16Calibration,
    pub mode: ReturnMode,
    pub sigma: f64,
    pub max_range: f64,
    cos_el: [f64; 16],
    sin_el: [f64; 16],
}

/// Half the beam divergence used to find a second echo at edges, rad (VLP-16: 3 mrad).
const HALF_DIVERGENCE: f64 = 0.0015;

impl LidarModel {
    pub fn new(calib: Vlp16Calibration, mode: ReturnMode, sigma: f64, max_range: f64) -> Self {
        let mut cos_el = [0.0; 16];
        let mut sin_el = [0.0; 16];
        for i in 0..16 {
            let (s, c) = calib.elevation_deg[i].to_radians().sin_cos();
            cos_el[i] = c;
            sin_el[i] = s;
        }
        LidarModel {
            calib,
            mode,
            sigma,
            max_range,
            cos_el,
            sin_el,
        }
    }

    /// Fires laser `l` at azimuth `az` (rad) from `sensor` (sensor → world) at time `t`:
    /// returns (strongest, last).
    pub fn fire<R: Rng>(
        &self,
        world: &World,
        sensor: &Pose3,
        l: usize,
        az: f64,
        t: f64,
        rng: &mut R,
    ) -> (Return, Return) {
        let (o, u) = laser_ray(
            self.cos_el[l],
            self.sin_el[l],
            self.calib.vert_offset_m[l],
            az,
        );
        let ow = sensor.transform_point(o);
        let dw = sensor.transform_vector(u);
        let main = self.echo(world, ow, dw, t, rng);
        if self.mode == ReturnMode::Strongest {
            return (main, main);
        }
        // Two rays at the edge of the beam: a farther echo there is the "last" return.
        let mut last = main;
        for side in [-HALF_DIVERGENCE, HALF_DIVERGENCE] {
            let (o2, u2) = laser_ray(
                self.cos_el[l],
                self.sin_el[l],
                self.calib.vert_offset_m[l],
                az + side,
            );
            let e = self.echo(
                world,
                sensor.transform_point(o2),
                sensor.transform_vector(u2),
                t,
                rng,
            );
            // separable echoes only: the VLP-16 needs ≳ 1 m between them
            if e.raw > 0
                && (main.raw == 0
                    || e.raw as f64 * RANGE_UNIT_M > main.raw as f64 * RANGE_UNIT_M + 1.0)
                && e.raw > last.raw
            {
                last = Return {
                    intensity: e.intensity / 2,
                    ..e
                };
            }
        }
        (main, last)
    }

    fn echo<R: Rng>(&self, world: &World, o: DVec3, d: DVec3, t: f64, rng: &mut R) -> Return {
        let Some(hit) = world.raycast(o, d, self.max_range + 1.0, t) else {
            return Return::default();
        };
        let noise: f64 = rng.sample(StandardNormal);
        let r = hit.t + self.sigma * noise;
        if !(MIN_RANGE_M..=self.max_range).contains(&r) {
            return Return::default();
        }
        let cos_inc = (-hit.normal.dot(d)).clamp(0.0, 1.0);
        let refl = hit.reflectivity as f64;
        let inten = if refl > 100.0 {
            refl
        } else {
            refl * (0.35 + 0.65 * cos_inc) + rng.gen_range(-1.5..1.5)
        };
        Return {
            raw: (r / RANGE_UNIT_M).round().min(65_535.0) as u16,
            intensity: inten.round().clamp(0.0, 255.0) as u8,
            id: Some(hit.id),
        }
    }

    /// The sensor-frame point of a raw distance for laser `l` at azimuth `az` (rad).
    pub fn point(&self, l: usize, az: f64, raw: u16) -> DVec3 {
        let (o, u) = laser_ray(
            self.cos_el[l],
            self.sin_el[l],
            self.calib.vert_offset_m[l],
            az,
        );
        o + u * (raw as f64 * RANGE_UNIT_M)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The ray model inverts the decoder formula quoted in the docs (velodyne-decoder's).
        #[test]
        fn ray_inverts_decoder_formula(l in 0usize..16, az in 0.0f64..std::f64::consts::TAU, r in 0.5f64..100.0) {
            let c = Vlp16Calibration::default();
            let m = LidarModel::new(c, ReturnMode::Strongest, 0.0, 100.0);
            let p = m.point(l, az, (r / RANGE_UNIT_M) as u16);
            let rq = ((r / RANGE_UNIT_M) as u16) as f64 * RANGE_UNIT_M;
            let (so, co) = c.elevation_deg[l].to_radians().sin_cos();
            let o = c.vert_offset_m[l];
            let xy = rq * co - o * so;
            prop_assert!((p.x - xy * az.cos()).abs() < 1e-9);
            prop_assert!((p.y + xy * az.sin()).abs() < 1e-9);
            prop_assert!((p.z - (rq * so + o * co)).abs() < 1e-9);
        }
    }
}
