//! RANSAC plane fit with an inclination limit: PCL 1.13's `SACSegmentation` with
//! `SACMODEL_PERPENDICULAR_PLANE` (or `SACMODEL_PLANE` when the angle limit is 0), reproduced
//! down to its random numbers, so the inlier set is identical.
//!
//! PCL's rules, as implemented here:
//! - sampler: `mt19937` seeded 12345, `rnd() = mt() >> 1`; a sample is three steps of a partial
//!   Fisher–Yates shuffle on a permutation of the indices that persists across draws; a sample
//!   whose cross product has (Eigen `stableNorm`) norm < 1e-5 is redrawn (≤ 1000 times);
//! - model: `n = (p1−p0)×(p2−p0) / |…|`, `d = −n·p0`; a model whose normal is more than
//!   `max_angle` from the axis (either direction) scores 0 inliers but uses up an iteration;
//! - inlier iff `|a·x + b·y + c·z + d| < threshold` in f32 (strict);
//! - adaptive stop: after each strictly better model `k = log(1−p)/log(1−w³)`; the loop runs
//!   while `iterations < k` and stops after `max_iterations + 1` scored models;
//! - refinement: least-squares plane of the inliers (f32 covariance shifted by the first inlier,
//!   `pcl::eigen33`), discarded if it breaks the angle limit; inliers re-selected with it.
//!
//! [`RansacMode::Fast`] draws the same samples and returns the same result, but rejects a
//! sample by its angle before building the model, counts inliers on a structure-of-arrays copy
//! (vectorised) and stops counting as soon as a candidate cannot beat the best one. It is
//! therefore several times faster and still identical to PCL.
use crate::error::{invalid, FilterError};
use rand_mt::Mt;
use serde::{Deserialize, Serialize};

/// Which implementation runs. Both give PCL's inlier set.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RansacMode {
    /// A straight transcription of PCL's loop (the reference).
    Pcl,
    /// Angle test before the model, vectorised early-exit counting.
    #[default]
    Fast,
}

/// Plane RANSAC parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneRansacParams {
    /// Inlier distance threshold in metres (PCL `setDistanceThreshold`).
    pub distance: f64,
    /// Largest angle between the plane normal and `axis`, radians; 0 = no limit (PCL
    /// `setEpsAngle`).
    #[serde(default)]
    pub max_angle: f64,
    /// Axis the normal must be close to (default +z: a near-horizontal plane).
    #[serde(default = "z_axis")]
    pub axis: [f32; 3],
    /// PCL `setMaxIterations` (SACSegmentation's default is 50).
    #[serde(default = "default_iterations")]
    pub max_iterations: usize,
    /// PCL `setProbability` (0.99).
    #[serde(default = "default_probability")]
    pub probability: f64,
    /// Refit the plane to its inliers (PCL `setOptimizeCoefficients`, default true).
    #[serde(default = "yes")]
    pub optimize: bool,
    #[serde(default)]
    pub mode: RansacMode,
}

fn z_axis() -> [f32; 3] {
    [0.0, 0.0, 1.0]
}
fn default_iterations() -> usize {
    50
}
fn default_probability() -> f64 {
    0.99
}
fn yes() -> bool {
    true
}

impl PlaneRansacParams {
    /// A near-horizontal plane within `max_angle` radians of level, `distance` metres thick.
    pub fn horizontal(distance: f64, max_angle: f64, max_iterations: usize) -> Self {
        PlaneRansacParams {
            distance,
            max_angle,
            axis: z_axis(),
            max_iterations,
            probability: default_probability(),
            optimize: true,
            mode: RansacMode::Fast,
        }
    }

    fn validate(&self) -> Result<(), FilterError> {
        const F: &str = "plane RANSAC";
        if !(self.distance.is_finite() && self.distance > 0.0) {
            return Err(invalid(
                F,
                "distance",
                self.distance,
                "must be finite and > 0",
            ));
        }
        if !self.max_angle.is_finite() {
            return Err(invalid(F, "max_angle", self.max_angle, "must be finite"));
        }
        if !(self.probability > 0.0 && self.probability < 1.0) {
            return Err(invalid(
                F,
                "probability",
                self.probability,
                "must be in (0, 1)",
            ));
        }
        let n2: f32 = self.axis.iter().map(|v| v * v).sum();
        if self.max_angle > 0.0 && !(n2.is_finite() && n2 > 0.0) {
            return Err(invalid(
                F,
                "axis",
                format!("{:?}", self.axis),
                "must be non-zero",
            ));
        }
        Ok(())
    }
}

/// A fitted plane `a·x + b·y + c·z + d = 0` with unit normal, and its inliers.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlaneFit {
    /// Final coefficients (refined unless refinement was off or broke the angle limit). The
    /// sign of the normal is whatever the eigen solver gives (as PCL).
    pub coefficients: [f32; 4],
    /// Coefficients of the best RANSAC sample.
    pub raw_coefficients: [f32; 4],
    /// The best sample's point indices.
    pub sample: [u32; 3],
    /// Inlier indices, ascending.
    pub inliers: Vec<u32>,
    /// Inliers of the raw model when it won.
    pub raw_inlier_count: usize,
    /// Models scored.
    pub iterations: usize,
}

struct Sampler {
    rng: Mt,
    shuffled: Vec<u32>,
}

impl Sampler {
    fn new(n: usize) -> Self {
        Sampler {
            rng: Mt::new(12345),
            shuffled: (0..n as u32).collect(),
        }
    }
    #[inline]
    fn rnd(&mut self) -> u32 {
        self.rng.next_u32() >> 1
    }
    fn draw(&mut self) -> [u32; 3] {
        let n = self.shuffled.len();
        for i in 0..3 {
            let j = i + (self.rnd() as usize) % (n - i);
            self.shuffled.swap(i, j);
        }
        [self.shuffled[0], self.shuffled[1], self.shuffled[2]]
    }
}

#[inline]
fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Eigen's `stableNorm` for a 3-vector: `scale·sqrt(Σ (v/scale)²)`, scale = max |v|.
#[inline]
fn stable_norm(v: [f32; 3]) -> f32 {
    let m = v[0].abs().max(v[1].abs()).max(v[2].abs());
    if m == 0.0 || !m.is_finite() {
        return if m.is_nan() { f32::NAN } else { m };
    }
    let inv = 1.0 / m;
    let (x, y, z) = (v[0] * inv, v[1] * inv, v[2] * inv);
    m * ((x * x + y * y) + z * z).sqrt()
}

/// The sample's plane, or None when PCL would call it degenerate.
#[inline]
fn model_from(p0: [f32; 3], p1: [f32; 3], p2: [f32; 3]) -> Option<[f32; 4]> {
    let c = cross(sub(p1, p0), sub(p2, p0));
    let nrm = stable_norm(c);
    if nrm < 1e-5 {
        return None;
    }
    let n = [c[0] / nrm, c[1] / nrm, c[2] / nrm];
    let d = -((n[0] * p0[0] + n[1] * p0[1]) + n[2] * p0[2]);
    Some([n[0], n[1], n[2], d])
}

/// PCL's point-to-plane value: Eigen's vectorised 4-dot `(a·x + c·z) + (b·y + d)`.
#[inline]
fn plane_value(m: &[f32; 4], p: [f32; 3]) -> f32 {
    (m[0] * p[0] + m[2] * p[2]) + (m[1] * p[1] + m[3])
}

/// PCL `isModelValid` for the perpendicular-plane model.
fn angle_ok(m: &[f32; 4], axis: [f32; 3], eps: f64) -> bool {
    if eps <= 0.0 {
        return true;
    }
    let n = normalize([m[0], m[1], m[2]]);
    let n = normalize(n);
    let ax = normalize(axis);
    let dot = (n[0] * ax[0] + n[2] * ax[2]) + n[1] * ax[1];
    let a = (dot as f64).clamp(-1.0, 1.0).acos();
    let a = a.min(std::f64::consts::PI - a);
    // PCL rejects iff angle > eps, so a NaN angle passes.
    a.partial_cmp(&eps) != Some(std::cmp::Ordering::Greater)
}

#[inline]
fn normalize(v: [f32; 3]) -> [f32; 3] {
    let s = ((v[0] * v[0] + v[2] * v[2]) + v[1] * v[1]).sqrt();
    if s > 0.0 {
        [v[0] / s, v[1] / s, v[2] / s]
    } else {
        v
    }
}

/// Fits a plane to `points` with PCL's semantics (see the module docs).
///
/// Errors on fewer than 3 points or bad parameters; returns `Ok(None)` when no valid model was
/// found (PCL: empty inliers and coefficients).
pub fn fit_plane(
    points: &[[f32; 3]],
    params: &PlaneRansacParams,
) -> Result<Option<PlaneFit>, FilterError> {
    params.validate()?;
    if points.len() < 3 {
        return Err(FilterError::TooFewPoints {
            filter: "plane RANSAC",
            needed: 3,
            got: points.len(),
        });
    }
    match params.mode {
        RansacMode::Pcl => Ok(ransac_pcl(points, params)),
        RansacMode::Fast => Ok(ransac_fast(points, params)),
    }
}

/// The adaptive iteration bound after a better model.
fn bound(inliers: usize, n: usize, probability: f64) -> f64 {
    let w = inliers as f64 / n as f64;
    let p_no = (1.0 - w.powf(3.0)).clamp(f64::EPSILON, 1.0 - f64::EPSILON);
    (1.0 - probability).ln() / p_no.ln()
}

/// Draws a non-degenerate sample as PCL's `getSamples` does (≤ 1000 tries).
fn good_sample(s: &mut Sampler, points: &[[f32; 3]]) -> Option<([u32; 3], [f32; 4])> {
    for _ in 0..1000 {
        let idx = s.draw();
        let [a, b, c] = idx.map(|i| points[i as usize]);
        if let Some(m) = model_from(a, b, c) {
            return Some((idx, m));
        }
    }
    None
}

fn ransac_pcl(points: &[[f32; 3]], p: &PlaneRansacParams) -> Option<PlaneFit> {
    let n = points.len();
    let thr = p.distance;
    let mut s = Sampler::new(n);
    let mut k = f64::MAX;
    let mut iterations = 0usize;
    let mut best: Option<([u32; 3], [f32; 4], usize)> = None;
    let mut best_count = 0usize;
    while (iterations as f64) < k {
        let (idx, m) = good_sample(&mut s, points)?;
        let count = if angle_ok(&m, p.axis, p.max_angle) {
            points
                .iter()
                .filter(|&&q| ((plane_value(&m, q).abs()) as f64) < thr)
                .count()
        } else {
            0
        };
        if count > best_count {
            best_count = count;
            best = Some((idx, m, count));
            k = bound(count, n, p.probability);
        }
        iterations += 1;
        if iterations > p.max_iterations {
            break;
        }
    }
    let (sample, raw, raw_count) = best?;
    Some(finish(points, p, sample, raw, raw_count, iterations))
}

fn ransac_fast(points: &[[f32; 3]], p: &PlaneRansacParams) -> Option<PlaneFit> {
    let n = points.len();
    let thr = p.distance as f32;
    // `|v| < thr` in f64 equals `|v| < thr32` in f32 unless thr is not an f32; use the f32
    // just above when rounding went down so the strict test stays the same.
    let thr = if (thr as f64) < p.distance {
        f32::from_bits(thr.to_bits() + 1)
    } else {
        thr
    };
    let xs: Vec<f32> = points.iter().map(|q| q[0]).collect();
    let ys: Vec<f32> = points.iter().map(|q| q[1]).collect();
    let zs: Vec<f32> = points.iter().map(|q| q[2]).collect();
    let mut s = Sampler::new(n);
    let mut k = f64::MAX;
    let mut iterations = 0usize;
    let mut best: Option<([u32; 3], [f32; 4], usize)> = None;
    let mut best_count = 0usize;
    while (iterations as f64) < k {
        let (idx, m) = good_sample(&mut s, points)?;
        if angle_ok(&m, p.axis, p.max_angle) {
            if let Some(count) = count_at_least(&xs, &ys, &zs, &m, thr, best_count + 1) {
                best_count = count;
                best = Some((idx, m, count));
                k = bound(count, n, p.probability);
            }
        }
        iterations += 1;
        if iterations > p.max_iterations {
            break;
        }
    }
    let (sample, raw, raw_count) = best?;
    Some(finish(points, p, sample, raw, raw_count, iterations))
}

/// The inlier count if it reaches `need`, else None (stops early once it cannot).
fn count_at_least(
    xs: &[f32],
    ys: &[f32],
    zs: &[f32],
    m: &[f32; 4],
    thr: f32,
    need: usize,
) -> Option<usize> {
    const CH: usize = 1024;
    let n = xs.len();
    let mut count = 0usize;
    let mut done = 0usize;
    for ((cx, cy), cz) in xs.chunks(CH).zip(ys.chunks(CH)).zip(zs.chunks(CH)) {
        let mut c = 0u32;
        for i in 0..cx.len() {
            let v = (m[0] * cx[i] + m[2] * cz[i]) + (m[1] * cy[i] + m[3]);
            c += (v.abs() < thr) as u32;
        }
        count += c as usize;
        done += cx.len();
        if count + (n - done) < need {
            return None;
        }
    }
    (count >= need).then_some(count)
}

fn select(points: &[[f32; 3]], m: &[f32; 4], thr: f64) -> Vec<u32> {
    points
        .iter()
        .enumerate()
        .filter(|(_, &q)| ((plane_value(m, q).abs()) as f64) < thr)
        .map(|(i, _)| i as u32)
        .collect()
}

fn finish(
    points: &[[f32; 3]],
    p: &PlaneRansacParams,
    sample: [u32; 3],
    raw: [f32; 4],
    raw_count: usize,
    iterations: usize,
) -> PlaneFit {
    let inliers = select(points, &raw, p.distance);
    let mut coefficients = raw;
    if p.optimize && inliers.len() > 3 {
        if let Some(r) = refit(points, &inliers) {
            if angle_ok(&r, p.axis, p.max_angle) {
                coefficients = r;
            }
        }
    }
    let inliers = if coefficients == raw {
        inliers
    } else {
        select(points, &coefficients, p.distance)
    };
    PlaneFit {
        coefficients,
        raw_coefficients: raw,
        sample,
        inliers,
        raw_inlier_count: raw_count,
        iterations,
    }
}

/// PCL `optimizeModelCoefficients`: least-squares plane through the inliers.
fn refit(points: &[[f32; 3]], idx: &[u32]) -> Option<[f32; 4]> {
    let (cov, c) = mean_and_covariance(points, idx)?;
    let n = crate::linalg::eigen33_smallest(&cov);
    let d = -((n[0] * c[0] + n[2] * c[2]) + (n[1] * c[1] + 0.0 * 1.0));
    Some([n[0], n[1], n[2], d])
}

/// PCL `computeMeanAndCovarianceMatrix` (f32, shifted by the first point).
pub(crate) fn mean_and_covariance(
    points: &[[f32; 3]],
    idx: &[u32],
) -> Option<([[f32; 3]; 3], [f32; 3])> {
    let k = points.get(*idx.first()? as usize)?;
    let mut acc = [0f32; 9];
    for &i in idx {
        let q = points[i as usize];
        let (x, y, z) = (q[0] - k[0], q[1] - k[1], q[2] - k[2]);
        acc[0] += x * x;
        acc[1] += x * y;
        acc[2] += x * z;
        acc[3] += y * y;
        acc[4] += y * z;
        acc[5] += z * z;
        acc[6] += x;
        acc[7] += y;
        acc[8] += z;
    }
    let nf = idx.len() as f32;
    for a in acc.iter_mut() {
        *a /= nf;
    }
    let c = [acc[6] + k[0], acc[7] + k[1], acc[8] + k[2]];
    let xx = acc[0] - acc[6] * acc[6];
    let xy = acc[1] - acc[6] * acc[7];
    let xz = acc[2] - acc[6] * acc[8];
    let yy = acc[3] - acc[7] * acc[7];
    let yz = acc[4] - acc[7] * acc[8];
    let zz = acc[5] - acc[8] * acc[8];
    Some(([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], c))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mt19937_matches_the_standard_sequence() {
        // The C++ standard requires the 10000th output of mt19937 seeded 5489 to be 4123659995.
        let mut mt = Mt::new(5489);
        let mut v = 0;
        for _ in 0..10000 {
            v = mt.next_u32();
        }
        assert_eq!(v, 4_123_659_995);
    }
}
