//! Ground segmentation.
//!
//! Two methods:
//! - [`GroundMethod::Ransac`]: one plane for the whole cloud (PCL `SACSegmentation` with a
//!   perpendicular-plane model, see [`crate::ransac`]): the original system's method and the
//!   baseline. With the field values (0.3 m, 0.1 rad) every obstacle lower than 30 cm vanishes
//!   as "ground", and on rough ground the single plane misses the real ground.
//! - [`GroundMethod::Local`]: a local ground model in the manner of Patchwork++. The plane
//!   around the sensor is cut into concentric zones of rings × sectors; each bin gets its own
//!   plane fitted by iterated PCA to seed points, so the model follows rough (±10 cm) and
//!   sloped (≥ 10°) terrain with a thin ground band (5 cm by default), and 10 cm obstacles stay.
//!
//! Differences to Patchwork++ (and why): seeds are chosen by height above the *reference
//! plane* of the bin's inward neighbour instead of raw z, so on a slope the seed band follows
//! the slope instead of selecting only the downhill edge of a bin; a bin plane is accepted only
//! if it is upright (tilt ≤ `max_tilt`) and not higher than the inward reference plane by more
//! than `max_step` (a box top or a car roof filling a bin is not ground); bins that are rejected
//! or have too few points are classified against the inward reference plane instead of being
//! dropped wholesale as non-ground.
use crate::error::{invalid, FilterError};
use crate::ransac::{fit_plane, PlaneRansacParams};
use serde::{Deserialize, Serialize};

/// One concentric zone of the local ground model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Zone {
    /// Outer radius of the zone in metres (the inner one is the previous zone's outer radius).
    pub max_range: f32,
    /// Rings (radial subdivisions).
    pub rings: u32,
    /// Sectors (angular subdivisions).
    pub sectors: u32,
}

/// Parameters of the local ground model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalGroundParams {
    /// Sensor position in the cloud's frame; bins are centred on it.
    pub origin: [f32; 3],
    /// Height of the sensor above the ground below it, in metres (the first reference plane).
    pub sensor_height: f32,
    /// Zones from the inside out.
    pub zones: Vec<Zone>,
    /// Points per bin used for the lowest-point representative.
    pub num_lpr: usize,
    /// Seed band above the lowest-point representative, metres.
    pub seed_band: f32,
    /// Ground band above a bin's plane, metres: a point is ground iff its signed distance to
    /// the plane is below this.
    pub ground_band: f32,
    /// PCA refits per bin.
    pub iterations: u32,
    /// A bin with fewer points is classified against its inward reference plane.
    pub min_points: usize,
    /// Largest tilt of a ground plane from horizontal, radians.
    pub max_tilt: f32,
    /// Largest rise of a bin's plane above its inward reference plane, metres, plus
    /// `step_per_metre` for every metre between the two bins.
    pub max_step: f32,
    pub step_per_metre: f32,
    /// Radial spread (metres) of a bin's seeds below which only the height is fitted.
    pub min_spread: f32,
    /// Local step test (0 disables): a ground point whose height above its bin plane exceeds
    /// the lowest height within about 1.5 cells (`step_cell` metres) around it by more than
    /// `step_height` becomes an obstacle point. This catches low obstacles that stand where a
    /// bin plane lies a few centimetres above the local terrain.
    pub step_cell: f32,
    pub step_height: f32,
    /// Ring-neighbour test (0 disables): a bin plane higher than the planes of both its
    /// neighbours in the same ring (evaluated at its centroid) by more than this many metres
    /// is not accepted (the ring hit a box face or top across the whole bin).
    pub lateral_step: f32,
}

impl Default for LocalGroundParams {
    fn default() -> Self {
        LocalGroundParams {
            origin: [0.0; 3],
            sensor_height: 0.8,
            zones: vec![
                Zone {
                    max_range: 6.0,
                    rings: 4,
                    sectors: 32,
                },
                Zone {
                    max_range: 15.0,
                    rings: 6,
                    sectors: 64,
                },
                Zone {
                    max_range: 35.0,
                    rings: 5,
                    sectors: 64,
                },
                Zone {
                    max_range: 100.0,
                    rings: 4,
                    sectors: 32,
                },
            ],
            num_lpr: 10,
            seed_band: 0.08,
            ground_band: 0.05,
            iterations: 3,
            min_points: 6,
            max_tilt: 0.35,
            max_step: 0.15,
            step_per_metre: 0.05,
            min_spread: 0.6,
            step_cell: 0.4,
            step_height: 0.06,
            lateral_step: 0.1,
        }
    }
}

impl LocalGroundParams {
    /// A profile that favours low obstacles over ground recall: no extra rise allowed between a
    /// bin and its inward neighbour beyond 3 cm (the slope is already in the extrapolated
    /// inward plane), a 4 cm ground band and the local step test over 0.8 m cells (a 2.4 m
    /// window). On the simulator's rough / 5° / 10° scenes it keeps ≥ 95 % of the obstacles
    /// ≥ 10 cm at ≥ 98 % mean ground precision, but labels more rough ground as obstacle
    /// (ground recall ≈ 65 % vs ≈ 86 % with the defaults; BENCHMARKS.md, "Filters").
    pub fn keep_low_obstacles() -> Self {
        LocalGroundParams {
            max_step: 0.03,
            step_per_metre: 0.0,
            ground_band: 0.04,
            step_cell: 0.8,
            step_height: 0.06,
            lateral_step: 0.12,
            ..Default::default()
        }
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), FilterError> {
        const F: &str = "local ground";
        if self.zones.is_empty() {
            return Err(invalid(F, "zones", 0, "needs at least one zone"));
        }
        let mut prev = 0.0;
        for z in &self.zones {
            if !(z.max_range.is_finite() && z.max_range > prev) {
                return Err(invalid(F, "zones.max_range", z.max_range, "must increase"));
            }
            if z.rings == 0 || z.sectors == 0 || z.rings > 1024 || z.sectors > 4096 {
                return Err(invalid(
                    F,
                    "zones.rings/sectors",
                    z.rings,
                    "must be 1..1024 / 1..4096",
                ));
            }
            prev = z.max_range;
        }
        for (name, v) in [
            ("sensor_height", self.sensor_height),
            ("seed_band", self.seed_band),
            ("ground_band", self.ground_band),
            ("max_tilt", self.max_tilt),
            ("max_step", self.max_step),
            ("step_per_metre", self.step_per_metre),
            ("min_spread", self.min_spread),
            ("step_cell", self.step_cell),
            ("step_height", self.step_height),
            ("lateral_step", self.lateral_step),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(F, name, v, "must be finite and ≥ 0"));
            }
        }
        if self.max_tilt >= std::f32::consts::FRAC_PI_2 {
            return Err(invalid(F, "max_tilt", self.max_tilt, "must be < π/2"));
        }
        if !self.origin.iter().all(|v| v.is_finite()) {
            return Err(invalid(
                F,
                "origin",
                format!("{:?}", self.origin),
                "must be finite",
            ));
        }
        if self.num_lpr == 0 {
            return Err(invalid(F, "num_lpr", 0, "must be ≥ 1"));
        }
        Ok(())
    }
}

/// Which ground model.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GroundMethod {
    /// One RANSAC plane (the original system; the baseline).
    Ransac,
    /// Local per-bin planes (keeps low obstacles).
    #[default]
    Local,
}

/// Ground segmentation parameters: the method and the parameters of both methods.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundParams {
    #[serde(default)]
    pub method: GroundMethod,
    /// Single-plane parameters (default: the field values 0.3 m, 0.1 rad, 1000 iterations).
    #[serde(default = "default_ransac")]
    pub ransac: PlaneRansacParams,
    #[serde(default)]
    pub local: LocalGroundParams,
}

fn default_ransac() -> PlaneRansacParams {
    PlaneRansacParams::horizontal(0.3, 0.1, 1000)
}

impl Default for GroundParams {
    fn default() -> Self {
        GroundParams {
            method: GroundMethod::Local,
            ransac: default_ransac(),
            local: LocalGroundParams::default(),
        }
    }
}

/// What one segmentation found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GroundStats {
    pub input: usize,
    pub ground: usize,
    /// Local model: bins with an accepted plane / rejected (tilted or raised) / too sparse.
    pub bins_fitted: usize,
    pub bins_rejected: usize,
    pub bins_sparse: usize,
}

#[derive(Clone, Copy, Debug)]
struct Plane {
    n: [f32; 3],
    d: f32,
}

impl Plane {
    #[inline]
    fn dist(&self, p: [f32; 3]) -> f32 {
        self.n[0] * p[0] + self.n[1] * p[1] + self.n[2] * p[2] + self.d
    }
}

/// A reusable ground segmenter (keeps its bins and buffers between calls).
#[derive(Debug, Clone)]
pub struct GroundSegmenter {
    params: GroundParams,
    /// First bin index of each zone.
    zone_base: Vec<usize>,
    zone_min: Vec<f32>,
    n_bins: usize,
    bin_of: Vec<u32>,
    bin_start: Vec<u32>,
    order: Vec<u32>,
    scratch: Vec<(f32, u32)>,
    seeds: Vec<u32>,
    resid: Vec<f32>,
    cell_min: std::collections::HashMap<(i32, i32), f32>,
    dense_min: Vec<f32>,
    /// Tests: always use the hash map in the step test.
    force_sparse: bool,
}

const NO_BIN: u32 = u32::MAX;

impl GroundSegmenter {
    /// A segmenter with checked parameters.
    pub fn new(params: GroundParams) -> Result<Self, FilterError> {
        params.local.validate()?;
        let mut zone_base = Vec::new();
        let mut zone_min = Vec::new();
        let mut n = 0usize;
        let mut prev = 0.0;
        for z in &params.local.zones {
            zone_base.push(n);
            zone_min.push(prev);
            n += (z.rings * z.sectors) as usize;
            prev = z.max_range;
        }
        Ok(GroundSegmenter {
            params,
            zone_base,
            zone_min,
            n_bins: n,
            bin_of: Vec::new(),
            bin_start: Vec::new(),
            order: Vec::new(),
            scratch: Vec::new(),
            seeds: Vec::new(),
            resid: Vec::new(),
            cell_min: std::collections::HashMap::new(),
            dense_min: Vec::new(),
            force_sparse: false,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &GroundParams {
        &self.params
    }

    /// Labels every point: `is_ground[i]` (cleared and resized). Non-finite points are never
    /// ground.
    pub fn segment(
        &mut self,
        points: &[[f32; 3]],
        is_ground: &mut Vec<bool>,
    ) -> Result<GroundStats, FilterError> {
        is_ground.clear();
        is_ground.resize(points.len(), false);
        let mut stats = GroundStats {
            input: points.len(),
            ..Default::default()
        };
        match self.params.method {
            GroundMethod::Ransac => {
                if points.len() >= 3 {
                    if let Some(fit) = fit_plane(points, &self.params.ransac)? {
                        for &i in &fit.inliers {
                            is_ground[i as usize] = true;
                        }
                    }
                }
            }
            GroundMethod::Local => self.local(points, is_ground, &mut stats),
        }
        stats.ground = is_ground.iter().filter(|&&g| g).count();
        Ok(stats)
    }

    /// (zone, ring, sector) → bin index, for a point at horizontal offset (dx, dy).
    fn bin_index(&self, dx: f32, dy: f32) -> u32 {
        let lp = &self.params.local;
        let r = (dx * dx + dy * dy).sqrt();
        let zi = match lp.zones.iter().position(|z| r < z.max_range) {
            Some(z) => z,
            None => return NO_BIN,
        };
        let z = lp.zones[zi];
        let rmin = self.zone_min[zi];
        let ring = (((r - rmin) / (z.max_range - rmin)) * z.rings as f32) as u32;
        let ring = ring.min(z.rings - 1);
        let sector = self.sector_of(zi, dy.atan2(dx));
        (self.zone_base[zi] + (ring * z.sectors + sector) as usize) as u32
    }

    fn sector_of(&self, zi: usize, az: f32) -> u32 {
        let z = self.params.local.zones[zi];
        let a = if az < 0.0 {
            az + std::f32::consts::TAU
        } else {
            az
        };
        ((a / std::f32::consts::TAU * z.sectors as f32) as u32).min(z.sectors - 1)
    }

    /// The inward neighbour of a bin (None for the innermost ring).
    fn inward(&self, bin: usize) -> Option<usize> {
        let lp = &self.params.local;
        let zi = self.zone_base.iter().rposition(|&b| b <= bin)?;
        let z = lp.zones[zi];
        let local = (bin - self.zone_base[zi]) as u32;
        let (ring, sector) = (local / z.sectors, local % z.sectors);
        if ring > 0 {
            return Some(self.zone_base[zi] + ((ring - 1) * z.sectors + sector) as usize);
        }
        if zi == 0 {
            return None;
        }
        let az = (sector as f32 + 0.5) / z.sectors as f32 * std::f32::consts::TAU;
        let pz = lp.zones[zi - 1];
        let ps = self.sector_of(zi - 1, az);
        Some(self.zone_base[zi - 1] + ((pz.rings - 1) * pz.sectors + ps) as usize)
    }

    fn local(&mut self, points: &[[f32; 3]], is_ground: &mut [bool], stats: &mut GroundStats) {
        let lp = self.params.local.clone();
        let o = lp.origin;
        // Bucket the points by bin (counting sort).
        self.bin_of.clear();
        self.bin_of.reserve(points.len());
        let mut counts = vec![0u32; self.n_bins + 1];
        for p in points {
            let b = if p.iter().all(|v| v.is_finite()) {
                self.bin_index(p[0] - o[0], p[1] - o[1])
            } else {
                NO_BIN
            };
            self.bin_of.push(b);
            if b != NO_BIN {
                counts[b as usize] += 1;
            }
        }
        self.resid.clear();
        self.resid.resize(points.len(), f32::INFINITY);
        self.bin_start.clear();
        let mut s = 0u32;
        for &c in &counts {
            self.bin_start.push(s);
            s += c;
        }
        self.order.clear();
        self.order.resize(s as usize, 0);
        let mut fill: Vec<u32> = self.bin_start.clone();
        for (i, &b) in self.bin_of.iter().enumerate() {
            if b != NO_BIN {
                self.order[fill[b as usize] as usize] = i as u32;
                fill[b as usize] += 1;
            }
        }
        let root = Plane {
            n: [0.0, 0.0, 1.0],
            d: -(o[2] - lp.sensor_height),
        };
        let cos_tilt = lp.max_tilt.cos();
        // Bins are numbered inside out, so a bin's inward neighbour is always done before it.
        let tan_tilt = lp.max_tilt.tan();
        // (plane, where it was fitted, whether it is the sensor-height root plane)
        let mut reference: Vec<(Plane, [f32; 3], bool)> = Vec::with_capacity(self.n_bins);
        // One ring of bins at a time (bins are numbered zone by zone, ring-major): fit every
        // bin, then compare each fitted plane with its two neighbours in the ring, then label.
        let mut cand: Vec<(Plane, [f32; 3], bool, bool)> = Vec::new();
        let mut ring_start = 0;
        while ring_start < self.n_bins {
            let zi = self
                .zone_base
                .iter()
                .rposition(|&b| b <= ring_start)
                .unwrap_or(0);
            let sectors = lp.zones[zi].sectors as usize;
            let ring_end = (ring_start + sectors).min(self.n_bins);
            cand.clear();
            for bin in ring_start..ring_end {
                let (refp, ref_c, is_root) =
                    self.inward(bin).map_or((root, o, true), |b| reference[b]);
                let (a, e) = (
                    self.bin_start[bin] as usize,
                    self.bin_start[bin + 1] as usize,
                );
                let members = &self.order[a..e];
                let mut chosen = (refp, ref_c, is_root, false);
                if members.len() < lp.min_points {
                    stats.bins_sparse += usize::from(!members.is_empty());
                } else if let Some(pl) = fit_bin(
                    points,
                    members,
                    &refp,
                    &lp,
                    &mut self.scratch,
                    &mut self.seeds,
                ) {
                    // Accept if upright and not raised above the reference.
                    let c = centroid(points, members);
                    let rise = height_at(&pl, c) - height_at(&refp, c);
                    let gap = ((c[0] - ref_c[0]).powi(2) + (c[1] - ref_c[1]).powi(2)).sqrt();
                    // The root plane is level: from it the ground may rise by the steepest slope.
                    let per_metre = if is_root { tan_tilt } else { lp.step_per_metre };
                    if pl.n[2] >= cos_tilt && rise <= lp.max_step + per_metre * gap {
                        chosen = (pl, c, false, true);
                        stats.bins_fitted += 1;
                    } else {
                        stats.bins_rejected += 1;
                    }
                } else {
                    stats.bins_rejected += 1;
                }
                cand.push(chosen);
            }
            // A fitted plane standing higher than both ring neighbours' planes (at its own
            // centroid) by more than `lateral_step` is a box face or top hit by this ring, not
            // ground: the bin falls back to its inward reference.
            let m = cand.len();
            if lp.lateral_step > 0.0 && m >= 3 {
                let heights: Vec<f32> = (0..m)
                    .map(|j| {
                        let c = cand[j].1;
                        let own = height_at(&cand[j].0, c);
                        let l = height_at(&cand[(j + m - 1) % m].0, c);
                        let r = height_at(&cand[(j + 1) % m].0, c);
                        own - l.max(r)
                    })
                    .collect();
                for (j, &h) in heights.iter().enumerate() {
                    if cand[j].3 && h > lp.lateral_step {
                        let bin = ring_start + j;
                        let (refp, ref_c, is_root) =
                            self.inward(bin).map_or((root, o, true), |b| reference[b]);
                        cand[j] = (refp, ref_c, is_root, false);
                        stats.bins_fitted -= 1;
                        stats.bins_rejected += 1;
                    }
                }
            }
            for (j, &(pl, c, is_root, _)) in cand.iter().enumerate() {
                let bin = ring_start + j;
                let (a, e) = (
                    self.bin_start[bin] as usize,
                    self.bin_start[bin + 1] as usize,
                );
                for &i in &self.order[a..e] {
                    let r = pl.dist(points[i as usize]);
                    self.resid[i as usize] = r;
                    is_ground[i as usize] = r < lp.ground_band;
                }
                reference.push((pl, c, is_root));
            }
            ring_start = ring_end;
        }
        if lp.step_cell > 0.0 && lp.step_height > 0.0 {
            self.step_test(points, is_ground);
        }
    }

    fn step_test(&mut self, points: &[[f32; 3]], is_ground: &mut [bool]) {
        let lp = &self.params.local;
        let inv = 1.0 / lp.step_cell;
        let cell = |p: [f32; 3]| ((p[0] * inv).floor() as i32, (p[1] * inv).floor() as i32);
        // The lowest residual per cell: a dense grid over the cells' bounding box (padded by
        // one cell for the neighbour lookups) when it is small, else a hash map.
        let (mut x0, mut y0, mut x1, mut y1) = (i32::MAX, i32::MAX, i32::MIN, i32::MIN);
        for (i, p) in points.iter().enumerate() {
            if self.bin_of[i] != NO_BIN {
                let (cx, cy) = cell(*p);
                (x0, y0, x1, y1) = (x0.min(cx), y0.min(cy), x1.max(cx), y1.max(cy));
            }
        }
        if x0 > x1 {
            return;
        }
        let (w, h) = (
            (x1 as i64 - x0 as i64 + 3) as u64,
            (y1 as i64 - y0 as i64 + 3) as u64,
        );
        let dense =
            !self.force_sparse && w.saturating_mul(h) <= (4 * points.len() as u64).max(1 << 16);
        let slot = |cx: i32, cy: i32| {
            ((cy as i64 - y0 as i64 + 1) as u64 * w + (cx as i64 - x0 as i64 + 1) as u64) as usize
        };
        self.cell_min.clear();
        self.dense_min.clear();
        if dense {
            self.dense_min.resize((w * h) as usize, f32::INFINITY);
        }
        for (i, p) in points.iter().enumerate() {
            if self.bin_of[i] == NO_BIN {
                continue;
            }
            let (cx, cy) = cell(*p);
            let e = if dense {
                &mut self.dense_min[slot(cx, cy)]
            } else {
                self.cell_min.entry((cx, cy)).or_insert(f32::INFINITY)
            };
            *e = e.min(self.resid[i]);
        }
        for (i, p) in points.iter().enumerate() {
            if !is_ground[i] {
                continue;
            }
            let (cx, cy) = cell(*p);
            let mut lo = f32::INFINITY;
            if dense {
                // Ground points have a bin, so the cell and its neighbours are inside the padded
                // grid.
                for dy in -1..=1 {
                    let s = slot(cx, cy + dy);
                    for v in &self.dense_min[s - 1..=s + 1] {
                        lo = lo.min(*v);
                    }
                }
            } else {
                for dx in -1..=1 {
                    for dy in -1..=1 {
                        if let Some(&m) = self
                            .cell_min
                            .get(&(cx.wrapping_add(dx), cy.wrapping_add(dy)))
                        {
                            lo = lo.min(m);
                        }
                    }
                }
            }
            if self.resid[i] - lo > lp.step_height {
                is_ground[i] = false;
            }
        }
    }
}

/// z of the plane at the (x, y) of `c`.
fn height_at(p: &Plane, c: [f32; 3]) -> f32 {
    if p.n[2].abs() < 1e-6 {
        return c[2];
    }
    -(p.n[0] * c[0] + p.n[1] * c[1] + p.d) / p.n[2]
}

fn centroid(points: &[[f32; 3]], idx: &[u32]) -> [f32; 3] {
    let mut s = [0f64; 3];
    for &i in idx {
        for a in 0..3 {
            s[a] += points[i as usize][a] as f64;
        }
    }
    let n = idx.len().max(1) as f64;
    [(s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32]
}

/// Seeds by height above the reference plane, then iterated PCA. A bin whose seeds span
/// less than `min_spread` metres across the sensor's line of sight (typically a single laser
/// ring crossing it: an arc, whose plane orientation is undetermined) keeps the reference
/// plane's orientation and fits only its height.
fn fit_bin(
    points: &[[f32; 3]],
    members: &[u32],
    refp: &Plane,
    lp: &LocalGroundParams,
    scratch: &mut Vec<(f32, u32)>,
    seeds: &mut Vec<u32>,
) -> Option<Plane> {
    scratch.clear();
    scratch.extend(members.iter().map(|&i| (refp.dist(points[i as usize]), i)));
    scratch.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let nl = lp.num_lpr.min(scratch.len());
    let lpr = scratch[..nl].iter().map(|s| s.0).sum::<f32>() / nl as f32;
    seeds.clear();
    seeds.extend(
        scratch
            .iter()
            .take_while(|s| s.0 < lpr + lp.seed_band)
            .map(|s| s.1),
    );
    let o = lp.origin;
    let band = lp.ground_band.max(0.02) * 1.5;
    let mut plane = None;
    for _ in 0..lp.iterations.max(1) {
        if seeds.len() < 3 {
            return plane;
        }
        let (mut rmin, mut rmax) = (f32::INFINITY, f32::NEG_INFINITY);
        for &i in seeds.iter() {
            let p = points[i as usize];
            let r = ((p[0] - o[0]).powi(2) + (p[1] - o[1]).powi(2)).sqrt();
            rmin = rmin.min(r);
            rmax = rmax.max(r);
        }
        let pl = if rmax - rmin >= lp.min_spread {
            pca_plane(points, seeds)?
        } else {
            let h = seeds
                .iter()
                .map(|&i| refp.dist(points[i as usize]))
                .sum::<f32>()
                / seeds.len() as f32;
            Plane {
                n: refp.n,
                d: refp.d - h,
            }
        };
        seeds.clear();
        seeds.extend(
            members
                .iter()
                .copied()
                .filter(|&i| pl.dist(points[i as usize]).abs() < band),
        );
        plane = Some(pl);
    }
    plane
}

/// Least-squares plane (normal pointing up).
fn pca_plane(points: &[[f32; 3]], idx: &[u32]) -> Option<Plane> {
    let (cov, c) = crate::ransac::mean_and_covariance(points, idx)?;
    let mut n = crate::linalg::eigen33_smallest(&cov);
    if !n.iter().all(|v| v.is_finite()) {
        return None;
    }
    if n[2] < 0.0 {
        n = [-n[0], -n[1], -n[2]];
    }
    Some(Plane {
        n,
        d: -(n[0] * c[0] + n[1] * c[1] + n[2] * c[2]),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{generate, SceneParams};

    /// The step test's dense grid and its hash-map fallback label every point alike.
    #[test]
    fn step_test_dense_grid_equals_hash_map() {
        for (seed, slope) in [(1, 0.0), (2, 5.0), (3, 10.0)] {
            let s = generate(&SceneParams {
                seed,
                slope_deg: slope,
                ..Default::default()
            });
            let mut gp = GroundParams {
                local: LocalGroundParams::keep_low_obstacles(),
                ..Default::default()
            };
            gp.local.origin = s.origin;
            let mut a = GroundSegmenter::new(gp.clone()).unwrap_or_else(|e| panic!("{e}"));
            let mut b = GroundSegmenter::new(gp).unwrap_or_else(|e| panic!("{e}"));
            b.force_sparse = true;
            let (mut la, mut lb) = (Vec::new(), Vec::new());
            let sa = a
                .segment(&s.points, &mut la)
                .unwrap_or_else(|e| panic!("{e}"));
            b.segment(&s.points, &mut lb)
                .unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(la, lb, "seed {seed}");
            assert!(sa.ground > 0 && sa.ground < s.points.len());
        }
    }

    /// A box top that fills a whole bin stands 14 cm above the flat ground of its ring
    /// neighbours: accepted as ground by the rise test alone (within `max_step`), rejected by
    /// the ring-neighbour test.
    #[test]
    fn ring_neighbour_test_rejects_a_bin_filled_by_a_box_top() {
        let mut pts = Vec::new();
        let mut on_box = Vec::new();
        for ri in 0..40 {
            let r = 1.0 + 0.3 * ri as f32;
            for ai in 0..720 {
                let a = (ai as f32 * 0.5).to_radians();
                let (x, y) = (r * a.cos(), r * a.sin());
                // zone 2 (6–15 m, 6 rings, 64 sectors): the bin of r 10.5–12 m, sector 3
                let boxed = (10.5..12.0).contains(&r)
                    && (3.0..4.0).contains(&(a / std::f32::consts::TAU * 64.0));
                pts.push([x, y, if boxed { 0.14 } else { 0.0 }]);
                on_box.push(boxed);
            }
        }
        assert!(on_box.iter().filter(|&&b| b).count() > 20);
        let run = |lateral_step: f32| {
            let mut gp = GroundParams::default();
            gp.local.origin = [0.0, 0.0, 0.8];
            gp.local.step_cell = 0.0;
            gp.local.lateral_step = lateral_step;
            let mut seg = GroundSegmenter::new(gp).unwrap_or_else(|e| panic!("{e}"));
            let mut lab = Vec::new();
            seg.segment(&pts, &mut lab)
                .unwrap_or_else(|e| panic!("{e}"));
            let boxed_ground = lab.iter().zip(&on_box).filter(|(&g, &b)| g && b).count();
            let ground_ground = lab.iter().zip(&on_box).filter(|(&g, &b)| g && !b).count();
            (boxed_ground, ground_ground)
        };
        let n_ground = on_box.iter().filter(|&&b| !b).count();
        let (without, g0) = run(0.0);
        let (with, g1) = run(0.1);
        assert!(without > 0, "the rise test alone accepts the box top");
        assert_eq!(with, 0, "the ring-neighbour test rejects it");
        assert_eq!(g0, n_ground);
        assert_eq!(g1, n_ground);
    }
}
