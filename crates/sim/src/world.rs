//! The world a scenario describes, ready for ray casting: the terrain, static primitives in a
//! bounding-volume hierarchy, and moving objects.
use crate::scenario::{Mover, Scenario, Shape};
use crate::terrain::Terrain;
use lidarnav_core::DVec3;

/// Object id of the ground in every label.
pub const GROUND_ID: u16 = 0;

/// A solid the world is made of.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Prim {
    /// Oriented box: centre, half extents along its own axes, yaw about +z (cos, sin).
    Box {
        c: DVec3,
        half: DVec3,
        cos: f64,
        sin: f64,
    },
    /// Vertical cylinder from `z0` to `z1`.
    Cylinder {
        x: f64,
        y: f64,
        r: f64,
        z0: f64,
        z1: f64,
    },
    Sphere {
        c: DVec3,
        r: f64,
    },
}

/// A primitive with the object it belongs to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Part {
    pub prim: Prim,
    pub id: u16,
    pub reflectivity: u8,
}

/// What a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray, m.
    pub t: f64,
    /// Object id (0 = ground).
    pub id: u16,
    pub reflectivity: u8,
    /// Outward unit surface normal.
    pub normal: DVec3,
}

#[derive(Clone, Copy, Debug)]
struct Aabb {
    lo: DVec3,
    hi: DVec3,
}

impl Aabb {
    fn of(p: &Prim) -> Aabb {
        match *p {
            Prim::Box { c, half, cos, sin } => {
                let ex = half.x * cos.abs() + half.y * sin.abs();
                let ey = half.x * sin.abs() + half.y * cos.abs();
                let e = DVec3::new(ex, ey, half.z);
                Aabb {
                    lo: c - e,
                    hi: c + e,
                }
            }
            Prim::Cylinder { x, y, r, z0, z1 } => Aabb {
                lo: DVec3::new(x - r, y - r, z0),
                hi: DVec3::new(x + r, y + r, z1),
            },
            Prim::Sphere { c, r } => Aabb {
                lo: c - DVec3::splat(r),
                hi: c + DVec3::splat(r),
            },
        }
    }
    fn union(&self, o: &Aabb) -> Aabb {
        Aabb {
            lo: self.lo.min(o.lo),
            hi: self.hi.max(o.hi),
        }
    }
    /// Slab test: entry distance if the ray meets the box before `tmax`.
    #[inline]
    fn hit(&self, o: DVec3, inv: DVec3, tmax: f64) -> Option<f64> {
        let t1 = (self.lo - o) * inv;
        let t2 = (self.hi - o) * inv;
        let tn = t1.min(t2).max_element().max(0.0);
        let tf = t1.max(t2).min_element().min(tmax);
        (tn <= tf).then_some(tn)
    }
}

#[derive(Clone, Copy, Debug)]
struct Node {
    bb: Aabb,
    /// Leaf: first part index and count; inner: `count == 0`, children at `first`, `first + 1`.
    first: u32,
    count: u32,
}

/// A bounding-volume hierarchy over [`Part`]s (median split on the longest axis).
#[derive(Clone, Debug, Default)]
pub struct Bvh {
    parts: Vec<Part>,
    nodes: Vec<Node>,
}

const LEAF: usize = 4;

impl Bvh {
    pub fn new(mut parts: Vec<Part>) -> Bvh {
        let mut nodes = Vec::with_capacity(2 * parts.len() / LEAF + 1);
        if !parts.is_empty() {
            nodes.push(Node {
                bb: Aabb::of(&parts[0].prim),
                first: 0,
                count: 0,
            });
            let n = parts.len();
            build(&mut parts, &mut nodes, 0, 0, n);
        }
        Bvh { parts, nodes }
    }

    pub fn parts(&self) -> &[Part] {
        &self.parts
    }

    /// Nearest hit within `tmax`.
    pub fn raycast(&self, o: DVec3, d: DVec3, tmax: f64) -> Option<Hit> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = DVec3::ONE / d;
        let mut best: Option<Hit> = None;
        let mut tbest = tmax;
        let mut stack = [0u32; 64];
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            let node = &self.nodes[stack[sp] as usize];
            if node.bb.hit(o, inv, tbest).is_none() {
                continue;
            }
            if node.count > 0 {
                let s = node.first as usize;
                for part in &self.parts[s..s + node.count as usize] {
                    if let Some((t, n)) = prim_hit(&part.prim, o, d, tbest) {
                        tbest = t;
                        best = Some(Hit {
                            t,
                            id: part.id,
                            reflectivity: part.reflectivity,
                            normal: n,
                        });
                    }
                }
            } else if sp + 2 <= stack.len() {
                stack[sp] = node.first;
                stack[sp + 1] = node.first + 1;
                sp += 2;
            }
        }
        best
    }
}

fn build(parts: &mut [Part], nodes: &mut Vec<Node>, ni: usize, start: usize, end: usize) {
    let mut bb = Aabb::of(&parts[start].prim);
    let mut cl = bb.lo + bb.hi;
    let mut ch = cl;
    for p in &parts[start..end] {
        let b = Aabb::of(&p.prim);
        bb = bb.union(&b);
        let c = b.lo + b.hi;
        cl = cl.min(c);
        ch = ch.max(c);
    }
    nodes[ni].bb = bb;
    let n = end - start;
    if n <= LEAF {
        nodes[ni].first = start as u32;
        nodes[ni].count = n as u32;
        return;
    }
    let ext = ch - cl;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let key = |p: &Part| {
        let b = Aabb::of(&p.prim);
        (b.lo + b.hi)[axis]
    };
    let mid = start + n / 2;
    parts[start..end].select_nth_unstable_by(n / 2, |a, b| key(a).total_cmp(&key(b)));
    let left = nodes.len();
    let dummy = nodes[ni];
    nodes.push(dummy);
    nodes.push(dummy);
    nodes[ni].first = left as u32;
    nodes[ni].count = 0;
    build(parts, nodes, left, start, mid);
    build(parts, nodes, left + 1, mid, end);
}

/// Ray–primitive intersection: nearest entry distance in `(0, tmax]` and the normal there.
pub fn prim_hit(p: &Prim, o: DVec3, d: DVec3, tmax: f64) -> Option<(f64, DVec3)> {
    match *p {
        Prim::Box { c, half, cos, sin } => {
            // into the box frame: rotate by −yaw
            let rel = o - c;
            let lo = DVec3::new(cos * rel.x + sin * rel.y, -sin * rel.x + cos * rel.y, rel.z);
            let ld = DVec3::new(cos * d.x + sin * d.y, -sin * d.x + cos * d.y, d.z);
            let inv = DVec3::ONE / ld;
            let t1 = (-half - lo) * inv;
            let t2 = (half - lo) * inv;
            let tmin3 = t1.min(t2);
            let tn = tmin3.max_element();
            let tf = t1.max(t2).min_element();
            if tn > tf || tn <= 1e-9 || tn > tmax {
                return None;
            }
            let ax = if tn == tmin3.x {
                0
            } else if tn == tmin3.y {
                1
            } else {
                2
            };
            let mut nl = DVec3::ZERO;
            nl[ax] = -ld[ax].signum();
            let n = DVec3::new(cos * nl.x - sin * nl.y, sin * nl.x + cos * nl.y, nl.z);
            Some((tn, n))
        }
        Prim::Cylinder { x, y, r, z0, z1 } => {
            let mut best: Option<(f64, DVec3)> = None;
            // side
            let (ox, oy) = (o.x - x, o.y - y);
            let a = d.x * d.x + d.y * d.y;
            if a > 1e-12 {
                let b = ox * d.x + oy * d.y;
                let cc = ox * ox + oy * oy - r * r;
                let disc = b * b - a * cc;
                if disc >= 0.0 {
                    let t = (-b - disc.sqrt()) / a;
                    if t > 1e-9 && t <= tmax {
                        let z = o.z + t * d.z;
                        if z >= z0 && z <= z1 {
                            let n = DVec3::new(ox + t * d.x, oy + t * d.y, 0.0) / r;
                            best = Some((t, n));
                        }
                    }
                }
            }
            // caps
            if d.z.abs() > 1e-12 {
                for (zc, nz) in [(z1, 1.0), (z0, -1.0)] {
                    let t = (zc - o.z) / d.z;
                    if t > 1e-9 && t <= tmax && best.is_none_or(|(bt, _)| t < bt) {
                        let (px, py) = (ox + t * d.x, oy + t * d.y);
                        if px * px + py * py <= r * r && d.z * nz < 0.0 {
                            best = Some((t, DVec3::new(0.0, 0.0, nz)));
                        }
                    }
                }
            }
            best
        }
        Prim::Sphere { c, r } => {
            let oc = o - c;
            let b = oc.dot(d);
            let cc = oc.length_squared() - r * r;
            let disc = b * b - cc;
            if disc < 0.0 {
                return None;
            }
            let t = -b - disc.sqrt();
            if t <= 1e-9 || t > tmax {
                return None;
            }
            Some((t, (oc + d * t) / r))
        }
    }
}

/// Distance from a point to a primitive's surface (unsigned), m.
pub fn prim_surface_distance(p: &Prim, q: DVec3) -> f64 {
    match *p {
        Prim::Box { c, half, cos, sin } => {
            let rel = q - c;
            let l = DVec3::new(cos * rel.x + sin * rel.y, -sin * rel.x + cos * rel.y, rel.z);
            let dq = l.abs() - half;
            let outside = dq.max(DVec3::ZERO).length();
            let inside = dq.max_element().min(0.0);
            (outside + inside).abs()
        }
        Prim::Cylinder { x, y, r, z0, z1 } => {
            let rad = ((q.x - x).powi(2) + (q.y - y).powi(2)).sqrt() - r;
            let zc = 0.5 * (z0 + z1);
            let hz = (q.z - zc).abs() - 0.5 * (z1 - z0);
            let outside = (rad.max(0.0).powi(2) + hz.max(0.0).powi(2)).sqrt();
            let inside = rad.max(hz).min(0.0);
            (outside + inside).abs()
        }
        Prim::Sphere { c, r } => ((q - c).length() - r).abs(),
    }
}

/// The ray-castable world of a [`Scenario`].
#[derive(Clone, Debug)]
pub struct World {
    pub terrain: Terrain,
    ground_reflectivity: u8,
    bvh: Bvh,
    movers: Vec<Mover>,
    mover_base_id: u16,
    /// Parts of each static object id (index = id − 1), for distances and pictures.
    by_object: Vec<Vec<Prim>>,
}

impl World {
    /// Builds the world of a (validated) scenario.
    pub fn new(sc: &Scenario) -> World {
        let terrain = Terrain::new(&sc.terrain, sc.area);
        let mut parts = Vec::new();
        let mut by_object = Vec::with_capacity(sc.objects.len());
        for (i, o) in sc.objects.iter().enumerate() {
            let id = Scenario::object_id(i);
            let prims = shape_prims(&o.shape, &terrain);
            for p in &prims {
                parts.push(Part {
                    prim: *p,
                    id,
                    reflectivity: o.reflectivity,
                });
            }
            by_object.push(prims);
        }
        World {
            terrain,
            ground_reflectivity: sc.terrain.reflectivity,
            bvh: Bvh::new(parts),
            movers: sc.movers.clone(),
            mover_base_id: Scenario::object_id(sc.objects.len()),
            by_object,
        }
    }

    /// Primitives of static object `id` (empty for the ground, movers and unknown ids).
    pub fn object_prims(&self, id: u16) -> &[Prim] {
        match (id as usize).checked_sub(1) {
            Some(i) if i < self.by_object.len() => &self.by_object[i],
            _ => &[],
        }
    }

    /// Number of static objects.
    pub fn object_count(&self) -> usize {
        self.by_object.len()
    }

    /// The moving objects at simulation time `t`: (id, primitive).
    pub fn movers_at(&self, t: f64) -> Vec<(u16, Prim, u8)> {
        self.movers
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let (x, y) = mover_xy(m, t);
                let z0 = self.terrain.height(x, y);
                (
                    self.mover_base_id + i as u16,
                    Prim::Cylinder {
                        x,
                        y,
                        r: m.radius,
                        z0,
                        z1: z0 + m.height,
                    },
                    m.reflectivity,
                )
            })
            .collect()
    }

    /// Nearest hit of the ray `o + t·d` (unit `d`) within `tmax` at simulation time `time`.
    pub fn raycast(&self, o: DVec3, d: DVec3, tmax: f64, time: f64) -> Option<Hit> {
        let mut best = self.bvh.raycast(o, d, tmax);
        let mut tb = best.map_or(tmax, |h| h.t);
        if let Some(t) = self.terrain.raycast(o, d, tb) {
            if t > 1e-9 {
                let p = o + d * t;
                tb = t;
                best = Some(Hit {
                    t,
                    id: GROUND_ID,
                    reflectivity: self.ground_reflectivity,
                    normal: self.terrain.normal(p.x, p.y),
                });
            }
        }
        if !self.movers.is_empty() {
            for (id, prim, refl) in self.movers_at(time) {
                if let Some((t, n)) = prim_hit(&prim, o, d, tb) {
                    tb = t;
                    best = Some(Hit {
                        t,
                        id,
                        reflectivity: refl,
                        normal: n,
                    });
                }
            }
        }
        best
    }

    /// Distance from `q` to the surface of object `id` (0 = ground: vertical distance to the
    /// terrain) at simulation time `time`; `None` for an unknown id.
    pub fn surface_distance(&self, id: u16, q: DVec3, time: f64) -> Option<f64> {
        if id == GROUND_ID {
            return Some((q.z - self.terrain.height(q.x, q.y)).abs());
        }
        let prims = self.object_prims(id);
        if !prims.is_empty() {
            return prims
                .iter()
                .map(|p| prim_surface_distance(p, q))
                .min_by(f64::total_cmp);
        }
        self.movers_at(time)
            .into_iter()
            .find(|(mid, _, _)| *mid == id)
            .map(|(_, p, _)| prim_surface_distance(&p, q))
    }
}

/// Position of a mover at time `t`: at its first point until `start_s`, then back and forth
/// along its path (or once, then at its end, when it does not `repeat`), standing
/// `waits_s[i]` at point `i` whenever it gets there.
pub fn mover_xy(m: &Mover, t: f64) -> (f64, f64) {
    let n = m.path.len();
    let at = |i: usize| (m.path[i][0], m.path[i][1]);
    if n < 2 || m.speed_mps <= 0.0 {
        return at(0);
    }
    let wait = |i: usize| m.waits_s.get(i).copied().unwrap_or(0.0).max(0.0);
    let walk = |i: usize| {
        let (a, b) = (m.path[i], m.path[i + 1]);
        (b[0] - a[0]).hypot(b[1] - a[1]) / m.speed_mps
    };
    // one pass out: walk segment i, then wait at point i + 1; the pass back mirrors it
    let out: f64 = (0..n - 1).map(|i| walk(i) + wait(i + 1)).sum();
    let back: f64 = (0..n - 1).map(|i| walk(i) + wait(i)).sum();
    if out + back <= 0.0 {
        return at(0);
    }
    let mut s = (t - m.start_s).max(0.0);
    if m.repeat {
        s %= out + back;
    } else if s >= out {
        return at(n - 1);
    }
    let lerp = |i: usize, j: usize, f: f64| {
        let (a, b) = (m.path[i], m.path[j]);
        (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
    };
    if s < out {
        for i in 0..n - 1 {
            let w = walk(i);
            if s < w {
                return lerp(i, i + 1, s / w);
            }
            s -= w;
            if s < wait(i + 1) {
                return at(i + 1);
            }
            s -= wait(i + 1);
        }
        return at(n - 1);
    }
    s -= out;
    for i in (0..n - 1).rev() {
        let w = walk(i);
        if s < w {
            return lerp(i + 1, i, s / w);
        }
        s -= w;
        if s < wait(i) {
            return at(i);
        }
        s -= wait(i);
    }
    at(0)
}

/// The primitives of a shape, standing on the terrain.
pub fn shape_prims(s: &Shape, terrain: &Terrain) -> Vec<Prim> {
    let ground = |c: [f64; 2]| terrain.height(c[0], c[1]);
    match *s {
        Shape::Box {
            center,
            size,
            yaw_deg,
            bottom,
        } => {
            let z0 = ground(center) + bottom;
            let (sin, cos) = yaw_deg.to_radians().sin_cos();
            vec![Prim::Box {
                c: DVec3::new(center[0], center[1], z0 + 0.5 * size[2]),
                half: DVec3::from_array(size) * 0.5,
                cos,
                sin,
            }]
        }
        Shape::Cylinder {
            center,
            radius,
            height,
            bottom,
        } => {
            let z0 = ground(center) + bottom;
            vec![Prim::Cylinder {
                x: center[0],
                y: center[1],
                r: radius,
                z0,
                z1: z0 + height,
            }]
        }
        Shape::Sphere {
            center,
            radius,
            bottom,
        } => {
            let z0 = ground(center) + bottom;
            vec![Prim::Sphere {
                c: DVec3::new(center[0], center[1], z0 + radius),
                r: radius,
            }]
        }
        Shape::Table {
            center,
            size,
            height,
            yaw_deg,
        } => {
            let z0 = ground(center);
            let (sin, cos) = yaw_deg.to_radians().sin_cos();
            let top = 0.04f64.min(0.5 * height);
            let leg = 0.05f64.min(0.25 * size[0].min(size[1]));
            let mut v = vec![Prim::Box {
                c: DVec3::new(center[0], center[1], z0 + height - 0.5 * top),
                half: DVec3::new(0.5 * size[0], 0.5 * size[1], 0.5 * top),
                cos,
                sin,
            }];
            let lz = height - top;
            for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                let lx = sx * (0.5 * size[0] - leg);
                let ly = sy * (0.5 * size[1] - leg);
                let (x, y) = (
                    center[0] + cos * lx - sin * ly,
                    center[1] + sin * lx + cos * ly,
                );
                v.push(Prim::Box {
                    c: DVec3::new(x, y, z0 + 0.5 * lz),
                    half: DVec3::new(0.5 * leg, 0.5 * leg, 0.5 * lz),
                    cos,
                    sin,
                });
            }
            v
        }
        Shape::Tree {
            center,
            trunk_radius,
            canopy_radius,
            canopy_bottom,
        } => {
            let z0 = ground(center);
            vec![
                Prim::Cylinder {
                    x: center[0],
                    y: center[1],
                    r: trunk_radius,
                    z0,
                    z1: z0 + canopy_bottom + canopy_radius,
                },
                Prim::Sphere {
                    c: DVec3::new(center[0], center[1], z0 + canopy_bottom + canopy_radius),
                    r: canopy_radius,
                },
            ]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    fn random_parts(n: usize, seed: u64) -> Vec<Part> {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|i| {
                let c = DVec3::new(
                    r.gen_range(-20.0..20.0),
                    r.gen_range(-20.0..20.0),
                    r.gen_range(0.0..3.0),
                );
                let prim = match i % 3 {
                    0 => {
                        let (s, co) = r.gen_range(-3.0f64..3.0).sin_cos();
                        Prim::Box {
                            c,
                            half: DVec3::new(
                                r.gen_range(0.1..1.0),
                                r.gen_range(0.1..1.0),
                                r.gen_range(0.1..1.0),
                            ),
                            cos: co,
                            sin: s,
                        }
                    }
                    1 => Prim::Cylinder {
                        x: c.x,
                        y: c.y,
                        r: r.gen_range(0.1..1.0),
                        z0: c.z,
                        z1: c.z + r.gen_range(0.1..2.0),
                    },
                    _ => Prim::Sphere {
                        c,
                        r: r.gen_range(0.1..1.0),
                    },
                };
                Part {
                    prim,
                    id: i as u16 + 1,
                    reflectivity: 10,
                }
            })
            .collect()
    }

    proptest! {
        /// The BVH finds exactly what testing every primitive finds.
        #[test]
        fn bvh_equals_brute_force(seed in 0u64..1000, az in 0.0f64..std::f64::consts::TAU, el in -0.5f64..0.5) {
            let parts = random_parts(60, seed);
            let bvh = Bvh::new(parts.clone());
            let o = DVec3::new(0.5, -0.3, 1.0);
            let d = DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let fast = bvh.raycast(o, d, 100.0).map(|h| (h.t, h.id));
            let mut slow: Option<(f64, u16)> = None;
            for p in &parts {
                if let Some((t, _)) = prim_hit(&p.prim, o, d, 100.0) {
                    if slow.is_none_or(|(bt, _)| t < bt) { slow = Some((t, p.id)); }
                }
            }
            match (fast, slow) {
                (None, None) => {}
                (Some(a), Some(b)) => { prop_assert!((a.0 - b.0).abs() < 1e-9); }
                _ => prop_assert!(false, "{fast:?} vs {slow:?}"),
            }
            if let Some((t, id)) = fast {
                let q = o + d * t;
                let part = parts.iter().find(|p| p.id == id).unwrap();
                prop_assert!(prim_surface_distance(&part.prim, q) < 1e-6);
            }
        }
    }

    #[test]
    fn yawed_box_hit_from_outside() {
        let (s, c) = 45f64.to_radians().sin_cos();
        let b = Prim::Box {
            c: DVec3::new(5.0, 0.0, 0.5),
            half: DVec3::splat(0.5),
            cos: c,
            sin: s,
        };
        let (t, n) = prim_hit(&b, DVec3::new(0.0, 0.0, 0.5), DVec3::X, 100.0).unwrap();
        // the corner of a 1 m box turned 45° points at the ray: at 5 − √2/2
        assert!((t - (5.0 - 0.5f64.sqrt())).abs() < 1e-9, "{t}");
        assert!(n.x < 0.0);
    }

    #[test]
    fn movers_wait_walk_and_stop_or_turn() {
        let mut m = Mover {
            name: "p".into(),
            path: vec![[0.0, 0.0], [2.0, 0.0]],
            speed_mps: 1.0,
            radius: 0.25,
            height: 1.75,
            reflectivity: 40,
            start_s: 3.0,
            repeat: true,
            waits_s: Vec::new(),
        };
        let x = |m: &Mover, t: f64| mover_xy(m, t).0;
        assert_eq!(x(&m, 0.0), 0.0);
        assert_eq!(x(&m, 3.0), 0.0);
        assert!((x(&m, 4.5) - 1.5).abs() < 1e-12);
        // back and forth: at the end after 2 s of walking, on the way back after 3 s
        assert!((x(&m, 6.0) - 1.0).abs() < 1e-12);
        m.repeat = false;
        assert!((x(&m, 4.5) - 1.5).abs() < 1e-12);
        assert_eq!(x(&m, 6.0), 2.0);
        assert_eq!(x(&m, 60.0), 2.0);
        // a stand of 1.5 s at the middle point, on the way out and back
        m.path = vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]];
        m.waits_s = vec![0.0, 1.5];
        assert_eq!(x(&m, 4.0), 1.0);
        assert_eq!(x(&m, 5.4), 1.0);
        assert!((x(&m, 6.0) - 1.5).abs() < 1e-12);
        m.repeat = true;
        // out: 1 + 1.5 + 1 s, back: 1 + 1.5 + 1 s
        assert!((x(&m, 3.0 + 3.5 + 0.5) - 1.5).abs() < 1e-12);
        assert_eq!(x(&m, 3.0 + 3.5 + 1.2), 1.0);
        assert!((x(&m, 3.0 + 3.5 + 2.5 + 0.25) - 0.75).abs() < 1e-12);
        assert_eq!(x(&m, 3.0 + 7.0), 0.0);
    }
}
