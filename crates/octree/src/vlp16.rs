//! A synthetic VLP-16-like scan pattern in a simple scene, for benchmarks and tests:
//! 16 rings from −15° to +15° every 2°, 1800 azimuths per revolution (0.2°), 10 Hz, i.e.
//! 288 000 firings per second, ranges up to 100 m. The scene is a flat ground at z = 0, an
//! enclosing wall 5 m high around an 80 m × 50 m yard, and a row of 3 m boxes; the sensor
//! is 1.8 m above the ground and drives along x at 1 m/s.

/// One revolution: points in world coordinates and the sensor origin.
#[derive(Clone, Debug)]
pub struct Revolution {
    /// Returns (beams that hit nothing within 100 m give no point, as on the real sensor).
    pub points: Vec<[f32; 3]>,
    /// Sensor position.
    pub origin: [f32; 3],
}

const BOXES: [([f64; 3], [f64; 3]); 6] = [
    ([5.0, 4.0, 0.0], [7.0, 6.0, 3.0]),
    ([12.0, -8.0, 0.0], [15.0, -5.0, 3.0]),
    ([-10.0, 6.0, 0.0], [-8.0, 9.0, 2.0]),
    ([20.0, 10.0, 0.0], [22.0, 12.0, 3.0]),
    ([-20.0, -12.0, 0.0], [-16.0, -10.0, 1.5]),
    ([30.0, -2.0, 0.0], [31.0, 2.0, 4.0]),
];

/// Slab test: entry distance of a ray into an axis-aligned box, if any.
fn ray_box(o: [f64; 3], d: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> Option<f64> {
    let mut t0 = 0.0f64;
    let mut t1 = f64::MAX;
    for i in 0..3 {
        if d[i].abs() < 1e-12 {
            if o[i] < lo[i] || o[i] > hi[i] {
                return None;
            }
        } else {
            let a = (lo[i] - o[i]) / d[i];
            let b = (hi[i] - o[i]) / d[i];
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    (t0 <= t1 && t0 > 0.0).then_some(t0)
}

/// Revolution number `rev` (0-based) of the drive.
pub fn revolution(rev: usize) -> Revolution {
    let origin = [-20.0 + 0.1 * rev as f64, 0.0, 1.8];
    let mut points = Vec::with_capacity(16 * 1800);
    for az_i in 0..1800 {
        let az = (az_i as f64 * 0.2).to_radians();
        for ring in 0..16 {
            let el = (-15.0 + 2.0 * ring as f64).to_radians();
            let d = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
            let mut t = f64::MAX;
            if d[2] < 0.0 {
                t = t.min(-origin[2] / d[2]);
            }
            // enclosing wall (inside faces), 5 m high
            for (i, lim) in [(0usize, 40.0f64), (1, 25.0)] {
                if d[i].abs() > 1e-12 {
                    let tw = (lim.copysign(d[i]) - origin[i]) / d[i];
                    if tw > 0.0 && origin[2] + tw * d[2] <= 5.0 {
                        t = t.min(tw);
                    }
                }
            }
            for (lo, hi) in BOXES {
                if let Some(tb) = ray_box(origin, d, lo, hi) {
                    t = t.min(tb);
                }
            }
            if t < 100.0 {
                points.push([
                    (origin[0] + t * d[0]) as f32,
                    (origin[1] + t * d[1]) as f32,
                    (origin[2] + t * d[2]) as f32,
                ]);
            }
        }
    }
    Revolution {
        points,
        origin: [origin[0] as f32, origin[1] as f32, origin[2] as f32],
    }
}
