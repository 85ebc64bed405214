//! Property tests against brute force: every occupied voxel tested on its own with the
//! separating-axis theorem (independent of the row-scan of the checker), and motions against
//! dense sampling.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_collision::{
    arc_pose, Arc, CollisionChecker, OccupancyGrid, UnknownSpace, Vehicle, VoxelIndex,
};
use lidarnav_core::Pose2;
use proptest::prelude::*;

const RES: f64 = 0.2;

/// Closed box at `pose` (half sides hx, hy, z range) vs closed voxel: SAT on x, y, the box axes, z.
fn brute_overlap(v: &Vehicle, pose: Pose2, vox: VoxelIndex) -> bool {
    let (hx, hy) = (v.length / 2.0 + v.margin, v.width / 2.0 + v.margin);
    let (zlo, zhi) = (v.z - v.height / 2.0, v.z + v.height / 2.0);
    let (x0, y0, z0) = (
        vox[0] as f64 * RES,
        vox[1] as f64 * RES,
        vox[2] as f64 * RES,
    );
    let (x1, y1, z1) = (x0 + RES, y0 + RES, z0 + RES);
    if zhi < z0 || zlo > z1 {
        return false;
    }
    let (s, c) = pose.yaw.sin_cos();
    let corners: Vec<(f64, f64)> = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
        .iter()
        .map(|(a, b)| {
            (
                pose.x + c * hx * a - s * hy * b,
                pose.y + s * hx * a + c * hy * b,
            )
        })
        .collect();
    let sq = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)];
    let axes = [(1.0, 0.0), (0.0, 1.0), (c, s), (-s, c)];
    for (ax, ay) in axes {
        let proj = |p: &(f64, f64)| p.0 * ax + p.1 * ay;
        let (alo, ahi) = corners
            .iter()
            .map(proj)
            .fold((f64::MAX, f64::MIN), |(l, h), d| (l.min(d), h.max(d)));
        let (blo, bhi) = sq
            .iter()
            .map(proj)
            .fold((f64::MAX, f64::MIN), |(l, h), d| (l.min(d), h.max(d)));
        if ahi < blo || bhi < alo {
            return false;
        }
    }
    true
}

/// The box at a pose of the reference point `offset` behind (body frame) the box centre.
fn brute_collides(v: &Vehicle, vox: &[VoxelIndex], pose: Pose2) -> bool {
    let (s, c) = pose.yaw.sin_cos();
    let [ox, oy] = v.offset;
    let centre = Pose2::new(pose.x + ox * c - oy * s, pose.y + ox * s + oy * c, pose.yaw);
    vox.iter().any(|&q| brute_overlap(v, centre, q))
}

fn voxels() -> impl Strategy<Value = Vec<VoxelIndex>> {
    prop::collection::vec(
        (-12i32..12, -12i32..12, -1i32..6).prop_map(|(i, j, k)| [i, j, k]),
        1..40,
    )
}

fn vehicle() -> impl Strategy<Value = Vehicle> {
    (
        0.05f64..1.5,
        0.05f64..1.5,
        0.1f64..2.2,
        0.0f64..0.2,
        -0.2f64..0.8,
        prop_oneof![Just([0.0, 0.0]), [-0.6f64..0.6, -0.3f64..0.3]],
    )
        .prop_map(|(l, w, h, m, z, offset)| Vehicle {
            length: l,
            width: w,
            height: h,
            z,
            margin: m,
            offset,
        })
}

fn checker(vox: &[VoxelIndex], v: Vehicle) -> CollisionChecker {
    let g = OccupancyGrid::from_occupied(RES, vox.iter().copied(), 2).unwrap();
    CollisionChecker::new(g, v, UnknownSpace::Free).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn discrete_equals_brute_force(vox in voxels(), v in vehicle(),
                                   x in -3.0f64..3.0, y in -3.0f64..3.0, yaw in -4.0f64..4.0) {
        let c = checker(&vox, v);
        let p = Pose2::new(x, y, yaw);
        let b = brute_collides(&v, &vox, p);
        prop_assert_eq!(c.collides(p), b);
        prop_assert_eq!(c.collides_at_z(p, v.z), b);
    }

    /// Poses on the voxel lattice with axis-aligned yaw are exact touching cases.
    #[test]
    fn touching_on_the_lattice(vox in voxels(), i in -14i32..14, j in -14i32..14,
                               l in 1i32..6, w in 1i32..6) {
        let v = Vehicle { length: l as f64 * RES, width: w as f64 * RES, height: 0.6, z: 0.3, margin: 0.0, offset: [0.0, 0.0] };
        let c = checker(&vox, v);
        let yaw = 0.0;
        // centre such that the faces lie on voxel faces
        let p = Pose2::new(i as f64 * RES + (l % 2) as f64 * RES / 2.0, j as f64 * RES + (w % 2) as f64 * RES / 2.0, yaw);
        prop_assert_eq!(c.collides(p), brute_collides(&v, &vox, p));
    }

    #[test]
    fn motion_never_misses_dense_sampling(vox in voxels(), v in vehicle(),
                                          x0 in -3.0f64..3.0, y0 in -3.0f64..3.0, a0 in -3.2f64..3.2,
                                          x1 in -3.0f64..3.0, y1 in -3.0f64..3.0, a1 in -3.2f64..3.2) {
        let c = checker(&vox, v);
        let a = Pose2::new(x0, y0, a0);
        let b = Pose2::new(x1, y1, a1);
        let ours = c.motion_collides(a, b);
        // dense reference: points of the box move at most 1 mm between samples
        let dyaw = lidarnav_core::geom::wrap_angle(a1 - a0);
        let travel = a.distance(&b) + dyaw.abs() * (v.circumradius() + v.offset[0].hypot(v.offset[1]));
        let n = ((travel / 0.001).ceil() as usize).max(1);
        let mut sampled = false;
        for s in 0..=n {
            let t = s as f64 / n as f64;
            let p = Pose2::new(x0 + (x1 - x0) * t, y0 + (y1 - y0) * t, a0 + dyaw * t);
            if brute_collides(&v, &vox, p) {
                sampled = true;
                break;
            }
        }
        if sampled {
            prop_assert!(ours, "sampling finds a collision the motion check misses");
        }
        if let Some(t) = c.motion_first_contact(a, b) {
            prop_assert!(ours);
            prop_assert!((0.0..=1.0).contains(&t));
        } else {
            prop_assert!(!ours);
        }
    }

    /// Car-like arcs, forward and reverse, at curvatures up to 4 /m and straight: the swept
    /// check never says free where sampling every millimetre of any box point's travel hits,
    /// the first contact is consistent with it, and every column a colliding sample touches
    /// is in the arc's column index.
    #[test]
    fn arc_never_misses_dense_sampling(vox in voxels(), v in vehicle(),
                                       x0 in -3.0f64..3.0, y0 in -3.0f64..3.0, a0 in -3.2f64..3.2,
                                       k in prop_oneof![Just(0.0), -4.0f64..4.0],
                                       len in -4.0f64..4.0) {
        let c = checker(&vox, v);
        let arc = Arc::new(Pose2::new(x0, y0, a0), k, len);
        let ours = c.arc_collides(&arc);
        let travel = len.abs() * (1.0 + k.abs() * (v.circumradius() + v.offset[0].hypot(v.offset[1])));
        let n = ((travel / 0.001).ceil() as usize).max(1);
        let mut hit = None;
        for s in 0..=n {
            let p = arc.at(s as f64 / n as f64);
            if brute_collides(&v, &vox, p) {
                hit = Some(p);
                break;
            }
        }
        if hit.is_some() {
            prop_assert!(ours, "sampling finds a collision the arc check misses");
        }
        match c.arc_first_contact(&arc) {
            Some(t) => {
                prop_assert!(ours);
                prop_assert!((0.0..=1.0).contains(&t));
                // nothing before the first contact
                let m = ((t * n as f64).floor() as usize).saturating_sub(1);
                for s in 0..m {
                    prop_assert!(!brute_collides(&v, &vox, arc.at(s as f64 / n as f64)));
                }
            }
            None => prop_assert!(!ours),
        }
        // the column index covers the colliding voxels of a sampled pose: a voxel that the
        // box at `p` overlaps lies in a column of the index
        if let Some(p) = hit {
            let cols = c.arc_columns(&arc);
            let touched = vox.iter().any(|q| brute_overlap(&v, v.box_pose(p), *q) && cols.contains(&(q[0], q[1])));
            prop_assert!(touched, "a colliding voxel's column is missing from the index");
        }
    }

    /// The closed-form arc agrees with integrating the bicycle model in small steps, and
    /// driving it back returns to the start.
    #[test]
    fn arc_pose_integrates_the_model(a0 in -3.2f64..3.2, k in -5.0f64..5.0, len in -6.0f64..6.0) {
        let p0 = Pose2::new(0.3, -0.2, a0);
        let n = 20_000;
        let h = len / n as f64;
        let (mut x, mut y, mut yaw) = (p0.x, p0.y, p0.yaw);
        for _ in 0..n {
            // midpoint rule
            let ym = yaw + 0.5 * k * h;
            x += h * ym.cos();
            y += h * ym.sin();
            yaw += k * h;
        }
        let e = arc_pose(p0, k, len);
        prop_assert!((e.x - x).abs() < 1e-6 && (e.y - y).abs() < 1e-6 && (e.yaw - yaw).abs() < 1e-9);
        let back = arc_pose(e, k, -len);
        prop_assert!(back.distance(&p0) < 1e-9);
    }

    #[test]
    fn clearance_matches_sampled_distance(vox in voxels(), v in vehicle(),
                                          x in -3.0f64..3.0, y in -3.0f64..3.0, yaw in -3.2f64..3.2) {
        let c = checker(&vox, v);
        let p = Pose2::new(x, y, yaw);
        let d = c.clearance(p, 10.0);
        if brute_collides(&v, &vox, p) {
            prop_assert_eq!(d, 0.0);
        } else {
            // sampled boundary of the footprint: an upper bound within half the step of the truth
            let (hx, hy) = (v.length / 2.0 + v.margin, v.width / 2.0 + v.margin);
            let (s, co) = yaw.sin_cos();
            // the box centre, `offset` ahead of the checked pose's reference point
            let [ox, oy] = v.offset;
            let (cx, cy) = (x + ox * co - oy * s, y + ox * s + oy * co);
            let centre = Pose2::new(cx, cy, yaw);
            let (zlo, zhi) = (v.z - v.height / 2.0, v.z + v.height / 2.0);
            let step = 0.0005;
            let mut pts = Vec::new();
            let (nu, nv) = (((2.0 * hx) / step).ceil() as usize, ((2.0 * hy) / step).ceil() as usize);
            for a in 0..=nu { let u = -hx + 2.0 * hx * a as f64 / nu as f64; pts.push((u, hy)); pts.push((u, -hy)); }
            for b in 0..=nv { let w = -hy + 2.0 * hy * b as f64 / nv as f64; pts.push((hx, w)); pts.push((-hx, w)); }
            let mut best = f64::INFINITY;
            for q in &vox {
                let (x0, y0, z0) = (q[0] as f64 * RES, q[1] as f64 * RES, q[2] as f64 * RES);
                let dz = (z0 - zhi).max(zlo - (z0 + RES)).max(0.0);
                // footprints overlapping in x–y: the distance is the vertical gap alone
                let flat = Vehicle { height: 1e6, z: z0, ..v };
                if brute_overlap(&flat, centre, *q) {
                    best = best.min(dz);
                    continue;
                }
                for &(u, w) in &pts {
                    let px = cx + co * u - s * w;
                    let py = cy + s * u + co * w;
                    let dx = (x0 - px).max(px - (x0 + RES)).max(0.0);
                    let dy = (y0 - py).max(py - (y0 + RES)).max(0.0);
                    best = best.min(dx.hypot(dy).hypot(dz));
                }
            }
            let best = best.min(10.0);
            prop_assert!(d <= best + 1e-9, "clearance {d} above a sampled distance {best}");
            prop_assert!(best <= d + step, "clearance {d} far below the sampled {best}");
            prop_assert!(d > 0.0);
        }
    }

    #[test]
    fn updates_equal_rebuild(vox in voxels(), extra in voxels(), v in vehicle(),
                             x in -3.0f64..3.0, y in -3.0f64..3.0, yaw in -3.2f64..3.2) {
        let g = OccupancyGrid::with_bounds(RES, [-14, -14, -3], [14, 14, 8]).unwrap();
        let mut c = CollisionChecker::new(g, v, UnknownSpace::Free).unwrap();
        let adds: Vec<_> = vox.iter().chain(extra.iter()).map(|&q| (q, Some(true))).collect();
        c.apply_changes(&adds).unwrap();
        let removes: Vec<_> = extra.iter().filter(|q| !vox.contains(q)).map(|&q| (q, Some(false))).collect();
        c.apply_changes(&removes).unwrap();
        let p = Pose2::new(x, y, yaw);
        prop_assert_eq!(c.collides(p), brute_collides(&v, &vox, p));
    }
}

#[test]
fn unknown_space_policy() {
    let v = Vehicle::ROVER;
    let mut g = OccupancyGrid::with_bounds(RES, [-10, -10, -1], [10, 10, 5]).unwrap();
    let free = CollisionChecker::new(g.clone(), v, UnknownSpace::Free).unwrap();
    let occ = CollisionChecker::new(g.clone(), v, UnknownSpace::Occupied).unwrap();
    let p = Pose2::new(0.0, 0.0, 0.3);
    assert!(!free.collides(p));
    assert!(occ.collides(p));
    // observe the neighbourhood as free: now it is free under both policies
    for i in -10..=10 {
        for j in -10..=10 {
            for k in -1..=5 {
                g.set([i, j, k], Some(false)).unwrap();
            }
        }
    }
    let occ = CollisionChecker::new(g, v, UnknownSpace::Occupied).unwrap();
    assert!(!occ.collides(p));
    // but outside the grid it is unknown, hence blocked
    assert!(occ.collides(Pose2::new(5.0, 0.0, 0.0)));
    assert!(occ.motion_collides(p, Pose2::new(5.0, 0.0, 0.0)));
    assert!(occ.clearance(p, 10.0) <= 1.9);
}
