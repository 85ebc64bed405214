//! Ground truth for the simulated runs: whether the true vehicle box touches a true obstacle.
//!
//! The map decides where the rover plans; the world decides whether it collided. The test is
//! exact for the simulator's primitives (yaw-only boxes, vertical cylinders, spheres) against
//! the vehicle's yaw-only box: separating axes in the plane plus the height interval for boxes,
//! the closest point of the rectangle for cylinders, and the closest point of the box for
//! spheres. Touching counts as a collision.
use lidarnav_core::{DVec3, Pose2};
use lidarnav_sim::world::Prim;

/// The vehicle's box in the world: centre (x, y, z of the box centre), half extents along the
/// vehicle's axes, yaw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrueBox {
    pub center: DVec3,
    pub half: DVec3,
    pub yaw: f64,
}

impl TrueBox {
    /// The box of a vehicle at a body pose whose ground height is `ground_z`: `size` full
    /// lengths, `center_body` the box centre in the body frame.
    pub fn at(pose: Pose2, ground_z: f64, size: [f64; 3], center_body: [f64; 3]) -> TrueBox {
        let (s, c) = pose.yaw.sin_cos();
        let [bx, by, bz] = center_body;
        TrueBox {
            center: DVec3::new(
                pose.x + c * bx - s * by,
                pose.y + s * bx + c * by,
                ground_z + bz,
            ),
            half: DVec3::new(size[0] / 2.0, size[1] / 2.0, size[2] / 2.0),
            yaw: pose.yaw,
        }
    }

    /// The point `q` in the box's own frame (centre at the origin, axes along the box).
    fn local(&self, q: DVec3) -> DVec3 {
        let (s, c) = self.yaw.sin_cos();
        let r = q - self.center;
        DVec3::new(c * r.x + s * r.y, -s * r.x + c * r.y, r.z)
    }

    /// Whether the box touches or overlaps the primitive.
    pub fn touches(&self, p: &Prim) -> bool {
        match *p {
            Prim::Box { c, half, cos, sin } => {
                if (self.center.z - c.z).abs() > self.half.z + half.z {
                    return false;
                }
                let a = rect(
                    self.center.x,
                    self.center.y,
                    self.half.x,
                    self.half.y,
                    self.yaw.cos(),
                    self.yaw.sin(),
                );
                let b = rect(c.x, c.y, half.x, half.y, cos, sin);
                rects_touch(&a, &b)
            }
            Prim::Cylinder { x, y, r, z0, z1 } => {
                let (lo, hi) = (self.center.z - self.half.z, self.center.z + self.half.z);
                if z1 < lo || z0 > hi {
                    return false;
                }
                let l = self.local(DVec3::new(x, y, self.center.z));
                let dx = (l.x.abs() - self.half.x).max(0.0);
                let dy = (l.y.abs() - self.half.y).max(0.0);
                dx * dx + dy * dy <= r * r
            }
            Prim::Sphere { c, r } => {
                let l = self.local(c);
                let d = (l.abs() - self.half).max(DVec3::ZERO);
                d.length_squared() <= r * r
            }
        }
    }
}

impl TrueBox {
    /// Distance between the box and the primitive, m (0 when they touch).
    pub fn distance(&self, p: &Prim) -> f64 {
        let (lo, hi) = (self.center.z - self.half.z, self.center.z + self.half.z);
        match *p {
            Prim::Box { c, half, cos, sin } => {
                let dz = ((self.center.z - c.z).abs() - self.half.z - half.z).max(0.0);
                let a = rect(
                    self.center.x,
                    self.center.y,
                    self.half.x,
                    self.half.y,
                    self.yaw.cos(),
                    self.yaw.sin(),
                );
                let b = rect(c.x, c.y, half.x, half.y, cos, sin);
                let dxy = if rects_touch(&a, &b) {
                    0.0
                } else {
                    rect_distance(&a, &b)
                };
                dxy.hypot(dz)
            }
            Prim::Cylinder { x, y, r, z0, z1 } => {
                let dz = (z0 - hi).max(lo - z1).max(0.0);
                let l = self.local(DVec3::new(x, y, self.center.z));
                let dx = (l.x.abs() - self.half.x).max(0.0);
                let dy = (l.y.abs() - self.half.y).max(0.0);
                let dxy = (dx.hypot(dy) - r).max(0.0);
                dxy.hypot(dz)
            }
            Prim::Sphere { c, r } => {
                let l = self.local(c);
                let d = (l.abs() - self.half).max(DVec3::ZERO);
                (d.length() - r).max(0.0)
            }
        }
    }
}

/// Distance between two disjoint convex quadrilaterals: the closest vertex–edge pair.
fn rect_distance(a: &[[f64; 2]; 4], b: &[[f64; 2]; 4]) -> f64 {
    let mut best = f64::INFINITY;
    for (p, q) in [(a, b), (b, a)] {
        for v in p.iter() {
            for i in 0..4 {
                let (e0, e1) = (q[i], q[(i + 1) % 4]);
                best = best.min(point_segment(*v, e0, e1));
            }
        }
    }
    best
}

fn point_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (vx, vy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = vx * vx + vy * vy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * vx + (p[1] - a[1]) * vy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * vx).hypot(p[1] - a[1] - t * vy)
}

/// Corners of a rectangle centred at (x, y) with half sizes (hx, hy) along axes turned by
/// (cos, sin).
fn rect(x: f64, y: f64, hx: f64, hy: f64, c: f64, s: f64) -> [[f64; 2]; 4] {
    [(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy)]
        .map(|(dx, dy)| [x + c * dx - s * dy, y + s * dx + c * dy])
}

/// Separating-axis test of two convex quadrilaterals (closed: touching counts).
fn rects_touch(a: &[[f64; 2]; 4], b: &[[f64; 2]; 4]) -> bool {
    for poly in [a, b] {
        for i in 0..2 {
            let e = [poly[i + 1][0] - poly[i][0], poly[i + 1][1] - poly[i][1]];
            let n = [-e[1], e[0]];
            let proj = |q: &[[f64; 2]; 4]| {
                q.iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                        let d = n[0] * p[0] + n[1] * p[1];
                        (lo.min(d), hi.max(d))
                    })
            };
            let (alo, ahi) = proj(a);
            let (blo, bhi) = proj(b);
            let eps = 1e-12 * (n[0].abs() + n[1].abs()).max(1.0);
            if ahi < blo - eps || bhi < alo - eps {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn inside_prim(p: &Prim, q: DVec3) -> bool {
        match *p {
            Prim::Box { c, half, cos, sin } => {
                let r = q - c;
                let l = DVec3::new(cos * r.x + sin * r.y, -sin * r.x + cos * r.y, r.z);
                l.x.abs() <= half.x && l.y.abs() <= half.y && l.z.abs() <= half.z
            }
            Prim::Cylinder { x, y, r, z0, z1 } => {
                (q.x - x).powi(2) + (q.y - y).powi(2) <= r * r && q.z >= z0 && q.z <= z1
            }
            Prim::Sphere { c, r } => (q - c).length_squared() <= r * r,
        }
    }

    /// Brute force: a dense grid of points of the vehicle box, any inside the primitive.
    fn sampled_touch(b: &TrueBox, p: &Prim) -> bool {
        let n = 24;
        let (s, c) = b.yaw.sin_cos();
        for i in 0..=n {
            for j in 0..=n {
                for k in 0..=n {
                    let l = DVec3::new(
                        b.half.x * (2.0 * i as f64 / n as f64 - 1.0),
                        b.half.y * (2.0 * j as f64 / n as f64 - 1.0),
                        b.half.z * (2.0 * k as f64 / n as f64 - 1.0),
                    );
                    let q = b.center + DVec3::new(c * l.x - s * l.y, s * l.x + c * l.y, l.z);
                    if inside_prim(p, q) {
                        return true;
                    }
                }
            }
        }
        false
    }

    fn prim_strategy() -> impl Strategy<Value = Prim> {
        prop_oneof![
            (
                -1.5f64..1.5,
                -1.5f64..1.5,
                0.0f64..1.0,
                0.05f64..0.8,
                0.05f64..0.8,
                0.05f64..0.6,
                -3.2f64..3.2
            )
                .prop_map(|(x, y, z, hx, hy, hz, yaw)| Prim::Box {
                    c: DVec3::new(x, y, z),
                    half: DVec3::new(hx, hy, hz),
                    cos: yaw.cos(),
                    sin: yaw.sin()
                }),
            (
                -1.5f64..1.5,
                -1.5f64..1.5,
                0.05f64..0.6,
                -0.5f64..0.8,
                0.1f64..1.0
            )
                .prop_map(|(x, y, r, z0, h)| Prim::Cylinder {
                    x,
                    y,
                    r,
                    z0,
                    z1: z0 + h
                }),
            (-1.5f64..1.5, -1.5f64..1.5, -0.3f64..1.2, 0.05f64..0.6).prop_map(|(x, y, z, r)| {
                Prim::Sphere {
                    c: DVec3::new(x, y, z),
                    r,
                }
            }),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]
        /// Exact test agrees with dense sampling wherever sampling finds contact, and finds no
        /// contact where the shapes are clearly apart.
        #[test]
        fn exact_never_misses_a_sampled_contact(p in prim_strategy(), yaw in -3.2f64..3.2,
                                                 x in -0.5f64..0.5, y in -0.5f64..0.5) {
            let b = TrueBox::at(Pose2::new(x, y, yaw), 0.0, [0.4, 0.3, 0.6], [0.16, 0.0, 0.3]);
            if sampled_touch(&b, &p) {
                prop_assert!(b.touches(&p));
            }
            // grow the box by 3 cm: if the exact test says "touching", the grown box's samples
            // must find the contact (the sampling step is under 3 cm)
            if b.touches(&p) {
                let g = TrueBox { half: b.half + DVec3::splat(0.03), ..b };
                prop_assert!(sampled_touch(&g, &p));
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        /// Distance is zero exactly when the shapes touch, and growing the box by the distance
        /// (plus a hair) makes them touch.
        #[test]
        fn distance_agrees_with_touching(p in prim_strategy(), yaw in -3.2f64..3.2,
                                         x in -0.5f64..0.5, y in -0.5f64..0.5) {
            let b = TrueBox::at(Pose2::new(x, y, yaw), 0.0, [0.4, 0.3, 0.6], [0.16, 0.0, 0.3]);
            let d = b.distance(&p);
            prop_assert!(d >= 0.0);
            prop_assert_eq!(d == 0.0, b.touches(&p));
            if d > 0.0 {
                // a box grown by δ on every side holds the points within δ of it and none
                // farther than δ·√3: so growing by d/√3 (less a hair) cannot touch, by d must
                let inner = TrueBox { half: b.half + DVec3::splat(d / 3f64.sqrt() * 0.999), ..b };
                prop_assert!(!inner.touches(&p));
                let outer = TrueBox { half: b.half + DVec3::splat(d * 1.001 + 1e-9), ..b };
                prop_assert!(outer.touches(&p));
            }
        }
    }

    #[test]
    fn table_top_above_the_rover_is_no_collision() {
        let b = TrueBox::at(
            Pose2::new(0.0, 0.0, 0.0),
            0.0,
            [0.4, 0.3, 0.6],
            [0.16, 0.0, 0.3],
        );
        let top = Prim::Box {
            c: DVec3::new(0.0, 0.0, 0.75),
            half: DVec3::new(1.0, 0.5, 0.03),
            cos: 1.0,
            sin: 0.0,
        };
        assert!(!b.touches(&top));
        let low_brick = Prim::Box {
            c: DVec3::new(0.3, 0.0, 0.05),
            half: DVec3::new(0.1, 0.05, 0.05),
            cos: 1.0,
            sin: 0.0,
        };
        assert!(b.touches(&low_brick));
    }
}
