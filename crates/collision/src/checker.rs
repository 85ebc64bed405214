//! The vehicle box against the grid: at a pose, along a motion, and its clearance.
use crate::grid::{OccupancyGrid, UnknownSpace, VoxelIndex};
use lidarnav_core::geom::wrap_angle;
use lidarnav_core::Pose2;
use serde::{Deserialize, Serialize};

/// The vehicle as a box: full side lengths, centred on its pose, yaw about +z.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Vehicle {
    /// Along the body x axis (forward), metres.
    pub length: f64,
    /// Along the body y axis (left), metres.
    pub width: f64,
    /// Along z, metres.
    pub height: f64,
    /// Height of the box centre in the map frame, metres (the ground is at the map's z = 0 for
    /// the park scene, so a 0.6 m box standing on it has `z = 0.3`).
    pub z: f64,
    /// Safety margin added to every side of length and width (not height: the box stands on
    /// the ground), metres.
    pub margin: f64,
    /// Where the box centre lies in the frame of the checked poses (x forward, y left),
    /// metres: a pose is then the vehicle's reference point (e.g. the rear axle of a
    /// bicycle-model rover, whose box centre is ahead of it), not the box centre. Default 0.
    #[serde(default)]
    pub offset: [f64; 2],
}

impl Vehicle {
    /// The rover of the project: 0.4 × 0.3 × 0.6 m standing on z = 0.
    pub const ROVER: Vehicle = Vehicle {
        length: 0.4,
        width: 0.3,
        height: 0.6,
        z: 0.3,
        margin: 0.0,
        offset: [0.0, 0.0],
    };

    /// A box standing on `z = 0` with the given full sides.
    pub fn new(length: f64, width: f64, height: f64) -> Result<Self, VehicleError> {
        let v = Vehicle {
            length,
            width,
            height,
            z: height / 2.0,
            margin: 0.0,
            offset: [0.0, 0.0],
        };
        v.validate()?;
        Ok(v)
    }

    /// The collision box of the shared vehicle parameters (size, and centre height from
    /// `box_center_m[2]`). Poses checked with it are poses of the box centre.
    pub fn from_params(p: &lidarnav_core::rover::VehicleParams) -> Result<Self, VehicleError> {
        let [l, w, h] = p.box_size_m;
        let v = Vehicle::new(l, w, h)?.at_z(p.box_center_m[2]);
        v.validate()?;
        Ok(v)
    }

    /// The same vehicle with another centre height.
    pub fn at_z(self, z: f64) -> Self {
        Vehicle { z, ..self }
    }

    /// The same vehicle with a safety margin on length and width.
    pub fn with_margin(self, margin: f64) -> Self {
        Vehicle { margin, ..self }
    }

    /// The same vehicle checked at poses of a reference point the box centre is `offset`
    /// from (body frame, x forward, y left), metres.
    pub fn with_offset(self, offset: [f64; 2]) -> Self {
        Vehicle { offset, ..self }
    }

    /// The pose of the box centre for the vehicle at `pose`.
    #[inline]
    pub fn box_pose(&self, pose: Pose2) -> Pose2 {
        let [ox, oy] = self.offset;
        if ox == 0.0 && oy == 0.0 {
            return pose;
        }
        let (s, c) = pose.yaw.sin_cos();
        Pose2::new(pose.x + c * ox - s * oy, pose.y + s * ox + c * oy, pose.yaw)
    }

    /// The largest distance of a footprint point (margin included) from the pose's
    /// reference point: how far a point of the box moves per radian of yaw.
    pub fn reach(&self) -> f64 {
        self.circumradius() + self.offset[0].hypot(self.offset[1])
    }

    /// Checks that every dimension is finite and positive (margin ≥ 0, z finite).
    pub fn validate(&self) -> Result<(), VehicleError> {
        for (name, v) in [
            ("length", self.length),
            ("width", self.width),
            ("height", self.height),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(VehicleError::BadDimension { name, value: v });
            }
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(VehicleError::BadDimension {
                name: "margin",
                value: self.margin,
            });
        }
        if !self.z.is_finite() {
            return Err(VehicleError::BadDimension {
                name: "z",
                value: self.z,
            });
        }
        for v in self.offset {
            if !v.is_finite() {
                return Err(VehicleError::BadDimension {
                    name: "offset",
                    value: v,
                });
            }
        }
        Ok(())
    }

    /// Half length and half width including the margin.
    pub fn half_xy(&self) -> (f64, f64) {
        (
            self.length / 2.0 + self.margin,
            self.width / 2.0 + self.margin,
        )
    }

    /// Radius of the circle circumscribing the footprint (margin included), about the box
    /// centre.
    pub fn circumradius(&self) -> f64 {
        let (a, b) = self.half_xy();
        a.hypot(b)
    }
}

/// A vehicle description that cannot be checked.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum VehicleError {
    #[error("vehicle {name} must be a positive finite number of metres, got {value}")]
    BadDimension { name: &'static str, value: f64 },
}

/// Distances below this are "touching" in the swept-volume test: an interval whose conservative
/// bound still overlaps an obstacle after shrinking below it counts as a collision (the box
/// comes within this distance of a voxel; metres).
pub const SWEEP_TOLERANCE: f64 = 1e-6;

/// 2-D bitmap of the columns that block the vehicle's height range, one bit per column.
#[derive(Clone, Debug)]
struct Footprint {
    min_i: i32,
    min_j: i32,
    nx: usize,
    ny: usize,
    words: usize,
    rows: Vec<u64>,
    /// Summary level: one bit per 8 × 8 block of columns, set when any of them blocks.
    coarse: Vec<u64>,
    cwords: usize,
    k0: i32,
    k1: i32,
}

/// Columns per side of a summary block.
const COARSE: usize = 8;

/// Checks one vehicle against one map.
///
/// Build it once per map and vehicle: it projects the layers that the box spans into a 2-D
/// bitmap. Every check is exact: a pose collides iff its closed box shares a point with a closed
/// blocked voxel (touching counts), as FCL's box–OcTree test decides.
#[derive(Clone, Debug)]
pub struct CollisionChecker {
    grid: OccupancyGrid,
    vehicle: Vehicle,
    unknown: UnknownSpace,
    fp: Footprint,
}

/// A straight motion between two poses, yaw along the shorter arc (FCL's `InterpMotion`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub from: Pose2,
    pub to: Pose2,
}

impl Segment {
    pub fn new(from: Pose2, to: Pose2) -> Self {
        Segment { from, to }
    }
    /// The signed yaw change along the shorter arc.
    pub fn dyaw(&self) -> f64 {
        wrap_angle(self.to.yaw - self.from.yaw)
    }
    /// The pose at `t ∈ [0, 1]`.
    pub fn at(&self, t: f64) -> Pose2 {
        Pose2::new(
            self.from.x + (self.to.x - self.from.x) * t,
            self.from.y + (self.to.y - self.from.y) * t,
            self.from.yaw + self.dyaw() * t,
        )
    }
}

/// An arc of a car-like motion: from `from` (the reference point, e.g. the rear axle), the
/// signed arc length `length` (metres, negative in reverse) at the signed curvature
/// `curvature` (1/m, positive to the left; 0 is straight). The heading turns by
/// `curvature · length`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Arc {
    pub from: Pose2,
    pub curvature: f64,
    pub length: f64,
}

impl Arc {
    pub fn new(from: Pose2, curvature: f64, length: f64) -> Self {
        Arc {
            from,
            curvature,
            length,
        }
    }
    /// The pose at `t ∈ [0, 1]` of the arc.
    pub fn at(&self, t: f64) -> Pose2 {
        arc_pose(self.from, self.curvature, self.length * t)
    }
    /// The end pose.
    pub fn end(&self) -> Pose2 {
        self.at(1.0)
    }
    /// Heading change over the whole arc, radians (signed).
    pub fn turn(&self) -> f64 {
        self.curvature * self.length
    }
}

/// The pose after the signed arc length `s` at signed curvature `k` from `p` (the exact
/// bicycle-model arc of the reference point): the chord `2 sin(ks/2)/k` along the mean
/// heading, which is exact for `k = 0` and loses no digits for small `k`.
pub fn arc_pose(p: Pose2, k: f64, s: f64) -> Pose2 {
    let half = 0.5 * k * s;
    let chord = if half.abs() < 1e-4 {
        s * (1.0 - half * half / 6.0)
    } else {
        2.0 * half.sin() / k
    };
    let mid = p.yaw + half;
    Pose2::new(
        p.x + chord * mid.cos(),
        p.y + chord * mid.sin(),
        p.yaw + k * s,
    )
}

impl CollisionChecker {
    /// A checker for `vehicle` in `grid`, with unknown space treated as `unknown`.
    pub fn new(
        grid: OccupancyGrid,
        vehicle: Vehicle,
        unknown: UnknownSpace,
    ) -> Result<Self, VehicleError> {
        vehicle.validate()?;
        let fp = build_footprint(&grid, &vehicle, unknown);
        Ok(CollisionChecker {
            grid,
            vehicle,
            unknown,
            fp,
        })
    }

    pub fn grid(&self) -> &OccupancyGrid {
        &self.grid
    }
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }
    pub fn unknown(&self) -> UnknownSpace {
        self.unknown
    }

    /// Applies map changes (`None` = unknown) and keeps the projection current. Changes outside
    /// the grid are returned as errors after the others were applied.
    pub fn apply_changes(
        &mut self,
        changes: &[(VoxelIndex, Option<bool>)],
    ) -> Result<(), crate::grid::GridError> {
        let mut first_err = None;
        for &(v, s) in changes {
            match self.grid.set(v, s) {
                Ok(_) => self.refresh_column(v[0], v[1]),
                Err(e) => {
                    if first_err.is_none() {
                        first_err = Some(e);
                    }
                }
            }
        }
        first_err.map_or(Ok(()), Err)
    }

    fn refresh_column(&mut self, i: i32, j: i32) {
        let fp = &mut self.fp;
        let (di, dj) = (i - fp.min_i, j - fp.min_j);
        if di < 0 || dj < 0 || di as usize >= fp.nx || dj as usize >= fp.ny {
            return;
        }
        let blocked = self.grid.column_blocked(i, j, fp.k0, fp.k1, self.unknown);
        let w = dj as usize * fp.words + di as usize / 64;
        let b = 1u64 << (di as usize % 64);
        if blocked {
            fp.rows[w] |= b;
        } else {
            fp.rows[w] &= !b;
        }
        // summary bit of the 8 × 8 block
        let (ci, cj) = (di as usize / COARSE, dj as usize / COARSE);
        let mut any = false;
        for r in cj * COARSE..((cj + 1) * COARSE).min(fp.ny) {
            for c in ci * COARSE..((ci + 1) * COARSE).min(fp.nx) {
                any |= fp.rows[r * fp.words + c / 64] & (1u64 << (c % 64)) != 0;
            }
        }
        let cw = cj * fp.cwords + ci / 64;
        if any {
            fp.coarse[cw] |= 1u64 << (ci % 64);
        } else {
            fp.coarse[cw] &= !(1u64 << (ci % 64));
        }
    }

    /// Summary test: whether any blocking column may lie in `i0..=i1 × j0..=j1` (`true` also
    /// when the range leaves the grid and unknown space blocks).
    #[inline]
    fn coarse_any(&self, i0: i32, i1: i32, j0: i32, j1: i32) -> bool {
        let fp = &self.fp;
        let (mut a, mut b) = (i0 - fp.min_i, i1 - fp.min_i);
        let (mut c, mut d) = (j0 - fp.min_j, j1 - fp.min_j);
        let (nx, ny) = (fp.nx as i32, fp.ny as i32);
        if a < 0 || c < 0 || b >= nx || d >= ny {
            if self.unknown == UnknownSpace::Occupied {
                return true;
            }
            a = a.max(0);
            c = c.max(0);
            b = b.min(nx - 1);
            d = d.min(ny - 1);
            if a > b || c > d {
                return false;
            }
        }
        let (ca, cb) = (a as usize / COARSE, b as usize / COARSE);
        for cj in c as usize / COARSE..=d as usize / COARSE {
            let row = &fp.coarse[cj * fp.cwords..(cj + 1) * fp.cwords];
            for ci in ca..=cb {
                if row[ci / 64] & (1u64 << (ci % 64)) != 0 {
                    return true;
                }
            }
        }
        false
    }

    /// Whether the column `(i, j)` blocks the vehicle's height range.
    #[inline]
    pub fn column_blocks(&self, i: i32, j: i32) -> bool {
        self.fp_any(j, i, i)
    }

    #[inline]
    fn fp_any(&self, j: i32, i0: i32, i1: i32) -> bool {
        let fp = &self.fp;
        let outside = self.unknown == UnknownSpace::Occupied;
        let dj = j - fp.min_j;
        if dj < 0 || dj as usize >= fp.ny {
            return outside;
        }
        let mut a = i0 - fp.min_i;
        let mut b = i1 - fp.min_i;
        if a < 0 || b as usize >= fp.nx || b < 0 {
            if outside {
                return true;
            }
            a = a.max(0);
            b = b.min(fp.nx as i32 - 1);
            if a > b {
                return false;
            }
        }
        let (a, b) = (a as usize, b as usize);
        let row = &fp.rows[dj as usize * fp.words..(dj as usize + 1) * fp.words];
        let (wa, wb) = (a / 64, b / 64);
        if wa == wb {
            let mask = (u64::MAX << (a % 64)) & (u64::MAX >> (63 - b % 64));
            return row[wa] & mask != 0;
        }
        if row[wa] & (u64::MAX << (a % 64)) != 0 {
            return true;
        }
        if row[wa + 1..wb].iter().any(|&w| w != 0) {
            return true;
        }
        row[wb] & (u64::MAX >> (63 - b % 64)) != 0
    }

    /// Whether a closed convex polygon (vertices in order) touches a blocking column.
    fn polygon_hits(&self, poly: &[[f64; 2]]) -> bool {
        let res = self.grid.resolution();
        let (mut xmin, mut xmax) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in poly {
            xmin = xmin.min(p[0]);
            xmax = xmax.max(p[0]);
            ymin = ymin.min(p[1]);
            ymax = ymax.max(p[1]);
        }
        if !(ymin.is_finite() && ymax.is_finite() && xmin.is_finite() && xmax.is_finite()) {
            return true;
        }
        let j0 = cell_lo(ymin, res);
        let j1 = cell_hi(ymax, res);
        if !self.coarse_any(cell_lo(xmin, res), cell_hi(xmax, res), j0, j1) {
            return false;
        }
        for j in j0..=j1 {
            let ylo = f64::from(j) * res;
            let yhi = ylo + res;
            let Some((xlo, xhi)) = strip_x_range(poly, ylo, yhi) else {
                continue;
            };
            if self.fp_any(j, cell_lo(xlo, res), cell_hi(xhi, res)) {
                return true;
            }
        }
        false
    }

    /// Whether the vehicle at `pose` collides (touching counts).
    pub fn collides(&self, pose: Pose2) -> bool {
        let (hx, hy) = self.vehicle.half_xy();
        self.polygon_hits(&rect(self.vehicle.box_pose(pose), hx, hy))
    }

    /// Whether the same box at another centre height `z` collides (grid lookups instead of the
    /// projection; used for query files with varying z).
    pub fn collides_at_z(&self, pose: Pose2, z: f64) -> bool {
        let v = self.vehicle.at_z(z);
        let (k0, k1) = z_layers(&v, self.grid.resolution());
        let (hx, hy) = v.half_xy();
        let poly = rect(v.box_pose(pose), hx, hy);
        let res = self.grid.resolution();
        let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in &poly {
            ymin = ymin.min(p[1]);
            ymax = ymax.max(p[1]);
        }
        if !(ymin.is_finite() && ymax.is_finite()) {
            return true;
        }
        for j in cell_lo(ymin, res)..=cell_hi(ymax, res) {
            let ylo = f64::from(j) * res;
            let Some((xlo, xhi)) = strip_x_range(&poly, ylo, ylo + res) else {
                continue;
            };
            for i in cell_lo(xlo, res)..=cell_hi(xhi, res) {
                if self.grid.column_blocked(i, j, k0, k1, self.unknown) {
                    return true;
                }
            }
        }
        false
    }

    /// Whether the straight motion from `a` to `b` (position linear, yaw along the shorter arc)
    /// collides anywhere, ends included. Exact up to [`SWEEP_TOLERANCE`], on the safe side: it
    /// never misses a collision, however thin the obstacle or fast the motion.
    pub fn motion_collides(&self, a: Pose2, b: Pose2) -> bool {
        let s = Segment::new(a, b);
        let dyaw = s.dyaw();
        let speed = a.distance(&b);
        self.sweep_collides(|t| s.at(t), speed, dyaw.abs())
    }

    /// The earliest `t ∈ [0, 1]` at which the motion from `a` to `b` may touch an obstacle
    /// (a lower bound within [`SWEEP_TOLERANCE`] of travel), `None` if it is free.
    pub fn motion_first_contact(&self, a: Pose2, b: Pose2) -> Option<f64> {
        let s = Segment::new(a, b);
        let dyaw = s.dyaw();
        self.sweep_first_contact(|t| s.at(t), a.distance(&b), dyaw.abs())
    }

    /// Whether the box collides anywhere along the arc (ends included). Exact up to
    /// [`SWEEP_TOLERANCE`] on the safe side, like [`CollisionChecker::motion_collides`]: a
    /// point of the box at distance ρ from the reference point moves at most
    /// `|length| · (1 + |curvature| ρ)` per unit of the arc's parameter (its speed about the
    /// instantaneous centre), which bounds the swept volume of every subinterval.
    pub fn arc_collides(&self, arc: &Arc) -> bool {
        let (lin, ang) = (arc.length.abs(), arc.turn().abs());
        self.sweep_collides(|t| arc.at(t), lin, ang)
    }

    /// The earliest parameter `t ∈ [0, 1]` of the arc at which contact cannot be excluded,
    /// `None` if it is free.
    pub fn arc_first_contact(&self, arc: &Arc) -> Option<f64> {
        let (lin, ang) = (arc.length.abs(), arc.turn().abs());
        self.sweep_first_contact(|t| arc.at(t), lin, ang)
    }

    /// Swept-volume check of any motion `pose(t)`, `t ∈ [0, 1]`, whose centre moves at most
    /// `lin` metres and whose yaw turns at most `ang` radians per unit of `t` (Lipschitz bounds).
    /// Conservative bounds (the box at mid-interval grown by the largest displacement of any of
    /// its points) with adaptive subdivision down to exact tests; used for straight segments and
    /// for Dubins / Reeds–Shepp arcs.
    pub fn sweep_collides(&self, pose: impl Fn(f64) -> Pose2, lin: f64, ang: f64) -> bool {
        if self.collides(pose(0.0)) || self.collides(pose(1.0)) {
            return true;
        }
        let (hx, hy) = self.vehicle.half_xy();
        let rate = lin + ang * self.vehicle.reach();
        if !rate.is_finite() {
            return true;
        }
        let mut stack: Vec<(f64, f64)> = Vec::with_capacity(64);
        stack.push((0.0, 1.0));
        while let Some((t0, t1)) = stack.pop() {
            let tm = 0.5 * (t0 + t1);
            let delta = rate * 0.5 * (t1 - t0);
            let p = pose(tm);
            if !self.polygon_hits(&rect(self.vehicle.box_pose(p), hx + delta, hy + delta)) {
                continue;
            }
            if self.collides(p) || delta < SWEEP_TOLERANCE {
                return true;
            }
            stack.push((tm, t1));
            stack.push((t0, tm));
        }
        false
    }

    /// Like [`CollisionChecker::sweep_collides`] but returns the earliest parameter at which
    /// contact cannot be excluded.
    pub fn sweep_first_contact(
        &self,
        pose: impl Fn(f64) -> Pose2,
        lin: f64,
        ang: f64,
    ) -> Option<f64> {
        if self.collides(pose(0.0)) {
            return Some(0.0);
        }
        let (hx, hy) = self.vehicle.half_xy();
        let rate = lin + ang * self.vehicle.reach();
        if !rate.is_finite() {
            return Some(0.0);
        }
        let mut stack: Vec<(f64, f64)> = vec![(0.0, 1.0)];
        while let Some((t0, t1)) = stack.pop() {
            let tm = 0.5 * (t0 + t1);
            let delta = rate * 0.5 * (t1 - t0);
            if !self.polygon_hits(&rect(
                self.vehicle.box_pose(pose(tm)),
                hx + delta,
                hy + delta,
            )) {
                continue;
            }
            if delta < SWEEP_TOLERANCE {
                return Some(t0);
            }
            stack.push((tm, t1));
            stack.push((t0, tm));
        }
        if self.collides(pose(1.0)) {
            return Some(1.0);
        }
        None
    }

    /// Distance from the vehicle box at `pose` to the nearest blocked voxel (0 when they touch
    /// or overlap), capped at `max_range` metres. Exact: box–box distance in 3-D, found by a
    /// ring search over the columns around the footprint.
    pub fn clearance(&self, pose: Pose2, max_range: f64) -> f64 {
        let res = self.grid.resolution();
        let (hx, hy) = self.vehicle.half_xy();
        let pose = self.vehicle.box_pose(pose);
        let poly = rect(pose, hx, hy);
        let zlo = self.vehicle.z - self.vehicle.height / 2.0;
        let zhi = self.vehicle.z + self.vehicle.height / 2.0;
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for p in &poly {
            xmin = xmin.min(p[0]);
            xmax = xmax.max(p[0]);
            ymin = ymin.min(p[1]);
            ymax = ymax.max(p[1]);
        }
        if !(xmin.is_finite() && ymin.is_finite() && xmax.is_finite() && ymax.is_finite()) {
            return 0.0;
        }
        let (i0, i1) = ((xmin / res).floor() as i32, (xmax / res).floor() as i32);
        let (j0, j1) = ((ymin / res).floor() as i32, (ymax / res).floor() as i32);
        let max_range = if max_range.is_finite() {
            max_range.max(0.0)
        } else {
            1e3
        };
        let mut best = max_range;
        let rings = (max_range / res).ceil() as i32 + 2;
        let visit = |i: i32, j: i32, best: &mut f64| {
            if let Some(dz) = self.grid.column_min_dz(i, j, zlo, zhi, self.unknown) {
                if dz >= *best {
                    return;
                }
                let x0 = f64::from(i) * res;
                let y0 = f64::from(j) * res;
                let dxy = rect_square_distance(&poly, pose, hx, hy, x0, y0, res);
                let d = dxy.hypot(dz);
                if d < *best {
                    *best = d;
                }
            }
        };
        for n in 0..rings {
            if f64::from(n - 1) * res >= best {
                break;
            }
            if n == 0 {
                for j in j0..=j1 {
                    for i in i0..=i1 {
                        visit(i, j, &mut best);
                    }
                }
                continue;
            }
            let (a0, a1, b0, b1) = (i0 - n, i1 + n, j0 - n, j1 + n);
            for i in a0..=a1 {
                visit(i, b0, &mut best);
                visit(i, b1, &mut best);
            }
            for j in b0 + 1..b1 {
                visit(a0, j, &mut best);
                visit(a1, j, &mut best);
            }
        }
        best
    }

    /// The columns `(i, j)` that the swept footprint of the segment `a → b` may touch (a
    /// superset: union of the conservative bounds at a fixed subdivision), for indexing path
    /// segments by the map cells they depend on.
    pub fn segment_columns(&self, a: Pose2, b: Pose2) -> Vec<(i32, i32)> {
        let s = Segment::new(a, b);
        self.sweep_columns(|t| s.at(t), a.distance(&b), s.dyaw().abs())
    }

    /// The columns the swept footprint of an arc may touch (a superset, as
    /// [`CollisionChecker::segment_columns`]).
    pub fn arc_columns(&self, arc: &Arc) -> Vec<(i32, i32)> {
        self.sweep_columns(|t| arc.at(t), arc.length.abs(), arc.turn().abs())
    }

    /// The columns the swept footprint of `pose(t)` may touch, with the Lipschitz bounds of
    /// [`CollisionChecker::sweep_collides`].
    pub fn sweep_columns(
        &self,
        pose: impl Fn(f64) -> Pose2,
        lin: f64,
        ang: f64,
    ) -> Vec<(i32, i32)> {
        let (hx, hy) = self.vehicle.half_xy();
        let res = self.grid.resolution();
        let rate = lin + ang * self.vehicle.reach();
        // pieces short enough that the inflation is at most half a voxel
        let pieces = ((rate / (0.5 * res)).ceil() as usize).clamp(1, 100_000);
        let mut out = Vec::new();
        for p in 0..pieces {
            let t0 = p as f64 / pieces as f64;
            let t1 = (p + 1) as f64 / pieces as f64;
            let delta = rate * 0.5 * (t1 - t0);
            let poly = rect(
                self.vehicle.box_pose(pose(0.5 * (t0 + t1))),
                hx + delta,
                hy + delta,
            );
            covered_columns(&poly, res, &mut out);
        }
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Height layers `k0..=k1` that the vehicle box touches.
    pub fn layers(&self) -> (i32, i32) {
        (self.fp.k0, self.fp.k1)
    }
}

/// All columns whose closed square touches a closed convex polygon.
pub(crate) fn covered_columns(poly: &[[f64; 2]], res: f64, out: &mut Vec<(i32, i32)>) {
    let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in poly {
        ymin = ymin.min(p[1]);
        ymax = ymax.max(p[1]);
    }
    if !(ymin.is_finite() && ymax.is_finite()) {
        return;
    }
    for j in cell_lo(ymin, res)..=cell_hi(ymax, res) {
        let ylo = f64::from(j) * res;
        if let Some((xlo, xhi)) = strip_x_range(poly, ylo, ylo + res) {
            for i in cell_lo(xlo, res)..=cell_hi(xhi, res) {
                out.push((i, j));
            }
        }
    }
}

/// Lowest cell index `i` whose closed cell `[i·res, i·res + res]` reaches up to `v` (the first
/// cell an interval starting at `v` touches). Decided with the same products the cell bounds
/// are made of, so touching is exact.
#[inline]
fn cell_lo(v: f64, res: f64) -> i32 {
    let mut i = ((v / res).ceil() - 1.0).clamp(-2e9, 2e9) as i32;
    if f64::from(i - 1) * res + res >= v {
        i -= 1;
    } else if f64::from(i) * res + res < v {
        i += 1;
    }
    i
}

/// Highest cell index `i` whose closed cell starts at or below `v`.
#[inline]
fn cell_hi(v: f64, res: f64) -> i32 {
    let mut i = (v / res).floor().clamp(-2e9, 2e9) as i32;
    if f64::from(i + 1) * res <= v {
        i += 1;
    } else if f64::from(i) * res > v {
        i -= 1;
    }
    i
}

/// Height layers a vehicle touches (closed intervals).
fn z_layers(v: &Vehicle, res: f64) -> (i32, i32) {
    let zlo = v.z - v.height / 2.0;
    let zhi = v.z + v.height / 2.0;
    (cell_lo(zlo, res), cell_hi(zhi, res))
}

fn build_footprint(grid: &OccupancyGrid, v: &Vehicle, unknown: UnknownSpace) -> Footprint {
    let (min, max) = grid.bounds();
    let nx = (max[0] - min[0] + 1) as usize;
    let ny = (max[1] - min[1] + 1) as usize;
    let words = nx.div_ceil(64);
    let (k0, k1) = z_layers(v, grid.resolution());
    let mut rows = vec![0u64; ny * words];
    for dj in 0..ny {
        for di in 0..nx {
            let (i, j) = (min[0] + di as i32, min[1] + dj as i32);
            if grid.column_blocked(i, j, k0, k1, unknown) {
                rows[dj * words + di / 64] |= 1u64 << (di % 64);
            }
        }
    }
    let cnx = nx.div_ceil(COARSE);
    let cny = ny.div_ceil(COARSE);
    let cwords = cnx.div_ceil(64);
    let mut coarse = vec![0u64; cny * cwords];
    for dj in 0..ny {
        for di in 0..nx {
            if rows[dj * words + di / 64] & (1u64 << (di % 64)) != 0 {
                let (ci, cj) = (di / COARSE, dj / COARSE);
                coarse[cj * cwords + ci / 64] |= 1u64 << (ci % 64);
            }
        }
    }
    Footprint {
        min_i: min[0],
        min_j: min[1],
        nx,
        ny,
        words,
        rows,
        coarse,
        cwords,
        k0,
        k1,
    }
}

/// Corners (counter-clockwise) of the footprint rectangle at `pose` with half sides `hx`, `hy`.
#[inline]
pub fn rect(pose: Pose2, hx: f64, hy: f64) -> [[f64; 2]; 4] {
    let (s, c) = pose.yaw.sin_cos();
    let (ux, uy) = (c * hx, s * hx);
    let (vx, vy) = (-s * hy, c * hy);
    [
        [pose.x + ux + vx, pose.y + uy + vy],
        [pose.x - ux + vx, pose.y - uy + vy],
        [pose.x - ux - vx, pose.y - uy - vy],
        [pose.x + ux - vx, pose.y + uy - vy],
    ]
}

/// The x extent of a closed convex polygon within the closed strip `ylo ≤ y ≤ yhi`, `None` if
/// they do not meet.
#[inline]
fn strip_x_range(poly: &[[f64; 2]], ylo: f64, yhi: f64) -> Option<(f64, f64)> {
    let (mut xlo, mut xhi) = (f64::INFINITY, f64::NEG_INFINITY);
    let n = poly.len();
    for e in 0..n {
        let p = poly[e];
        let q = poly[(e + 1) % n];
        let dy = q[1] - p[1];
        if dy == 0.0 {
            if p[1] >= ylo && p[1] <= yhi {
                xlo = xlo.min(p[0].min(q[0]));
                xhi = xhi.max(p[0].max(q[0]));
            }
            continue;
        }
        // parameter range where the edge is inside the strip
        let ta = (ylo - p[1]) / dy;
        let tb = (yhi - p[1]) / dy;
        let (t0, t1) = if ta < tb { (ta, tb) } else { (tb, ta) };
        let t0 = t0.max(0.0);
        let t1 = t1.min(1.0);
        if t0 > t1 {
            continue;
        }
        let dx = q[0] - p[0];
        // endpoints exactly when the clip is inactive, to keep vertices bit-exact
        let xa = if t0 == 0.0 { p[0] } else { p[0] + dx * t0 };
        let xb = if t1 == 1.0 { q[0] } else { p[0] + dx * t1 };
        xlo = xlo.min(xa.min(xb));
        xhi = xhi.max(xa.max(xb));
    }
    (xlo <= xhi).then_some((xlo, xhi))
}

/// 2-D distance between the footprint rectangle and the closed square `[x0, x0+r]×[y0, y0+r]`.
fn rect_square_distance(
    poly: &[[f64; 2]; 4],
    pose: Pose2,
    hx: f64,
    hy: f64,
    x0: f64,
    y0: f64,
    r: f64,
) -> f64 {
    let (x1, y1) = (x0 + r, y0 + r);
    // overlap test (exact, closed): SAT on the square's axes and the rectangle's
    let (s, c) = pose.yaw.sin_cos();
    let sq = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
    let mut sep = false;
    {
        let (mut pxmin, mut pxmax, mut pymin, mut pymax) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for p in poly {
            pxmin = pxmin.min(p[0]);
            pxmax = pxmax.max(p[0]);
            pymin = pymin.min(p[1]);
            pymax = pymax.max(p[1]);
        }
        if pxmax < x0 || pxmin > x1 || pymax < y0 || pymin > y1 {
            sep = true;
        }
        if !sep {
            for (ax, ay, h) in [(c, s, hx), (-s, c, hy)] {
                let centre = pose.x * ax + pose.y * ay;
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for q in &sq {
                    let d = q[0] * ax + q[1] * ay;
                    lo = lo.min(d);
                    hi = hi.max(d);
                }
                if hi < centre - h || lo > centre + h {
                    sep = true;
                    break;
                }
            }
        }
    }
    if !sep {
        return 0.0;
    }
    let mut best = f64::INFINITY;
    for p in poly {
        let dx = (x0 - p[0]).max(p[0] - x1).max(0.0);
        let dy = (y0 - p[1]).max(p[1] - y1).max(0.0);
        best = best.min(dx.hypot(dy));
    }
    for q in &sq {
        let (rx, ry) = (q[0] - pose.x, q[1] - pose.y);
        let u = rx * c + ry * s;
        let v = -rx * s + ry * c;
        let du = (u.abs() - hx).max(0.0);
        let dv = (v.abs() - hy).max(0.0);
        best = best.min(du.hypot(dv));
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_voxel() -> CollisionChecker {
        let g = OccupancyGrid::from_occupied(0.2, [[0, 0, 0]], 5).unwrap();
        CollisionChecker::new(g, Vehicle::ROVER, UnknownSpace::Free).unwrap()
    }

    #[test]
    fn touching_counts() {
        let c = one_voxel();
        // box x half 0.2: centred at x = -0.2 its front face is at x = 0 = the voxel's face
        assert!(c.collides(Pose2::new(-0.2, 0.1, 0.0)));
        assert!(!c.collides(Pose2::new(-0.2 - 1e-9, 0.1, 0.0)));
        assert!(c.clearance(Pose2::new(-0.7, 0.1, 0.0), 5.0) > 0.49999);
        assert!((c.clearance(Pose2::new(-0.7, 0.1, 0.0), 5.0) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn motion_through_thin_obstacle() {
        let c = one_voxel();
        // both ends free, the middle passes through the voxel
        let a = Pose2::new(-3.0, 0.1, 0.0);
        let b = Pose2::new(3.0, 0.1, 0.0);
        assert!(!c.collides(a) && !c.collides(b));
        assert!(c.motion_collides(a, b));
        let t = c.motion_first_contact(a, b).unwrap();
        // front face reaches x = 0 at centre x = -0.2 → t = 2.8 / 6
        assert!((t - 2.8 / 6.0).abs() < 1e-6, "{t}");
        assert!(!c.motion_collides(Pose2::new(-3.0, 1.0, 0.0), Pose2::new(3.0, 1.0, 0.0)));
    }
}
