//! Statistical outlier removal with PCL 1.13's exact rules.
//!
//! For every point the mean distance `d_i` to its `k` nearest neighbours is computed
//! (PCL asks for `k + 1` and drops the first, the point itself or an identical duplicate:
//! squared distances in f32 `(dx²+dy²)+dz²`, square roots and their sum in f64, `d_i` stored as
//! f32). Over the finite points `mean` and the sample standard deviation (n − 1) of `d_i` are
//! taken in f64 (the squares `d_i²` in f32, as PCL). A point is removed iff
//! `d_i > mean + std_mul·σ` (one-sided, strict). Non-finite points are kept, as PCL's filter
//! does, and take no part in the statistics.
//!
//! The neighbour search is exact (a grid hierarchy processed cell by cell, with kiddo's k-d
//! tree for isolated points, see `knn.rs`); which of several equidistant k-th neighbours is
//! chosen never changes `d_i`.
use crate::error::{invalid, FilterError};
use serde::{Deserialize, Serialize};

/// Outlier-removal parameters (the thesis uses k = 50, std_mul = 0.55).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SorParams {
    /// Neighbours per point (PCL `setMeanK`).
    pub k: usize,
    /// Multiplier of the standard deviation (PCL `setStddevMulThresh`).
    pub std_mul: f64,
    /// Use all rayon threads for the neighbour search (default true). The result does not
    /// depend on it.
    #[serde(default = "yes")]
    pub parallel: bool,
}

fn yes() -> bool {
    true
}

impl SorParams {
    /// `k` neighbours, threshold `mean + std_mul·σ`, parallel.
    pub fn new(k: usize, std_mul: f64) -> Self {
        SorParams {
            k,
            std_mul,
            parallel: true,
        }
    }
}

/// What one outlier-removal run found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SorStats {
    pub input: usize,
    /// Non-finite points (kept, not in the statistics).
    pub non_finite: usize,
    pub removed: usize,
    /// Mean of the per-point mean neighbour distances.
    pub mean: f64,
    /// Their sample standard deviation.
    pub stddev: f64,
    /// `mean + std_mul·stddev`.
    pub threshold: f64,
}

/// A reusable outlier-removal filter (keeps its buffers between calls).
#[derive(Debug, Clone)]
pub struct OutlierRemoval {
    params: SorParams,
    finite: Vec<[f32; 3]>,
    finite_idx: Vec<u32>,
    dists: Vec<f32>,
}

impl OutlierRemoval {
    /// A filter with checked parameters.
    pub fn new(params: SorParams) -> Result<Self, FilterError> {
        if params.k == 0 {
            return Err(invalid("outlier removal", "k", params.k, "must be ≥ 1"));
        }
        if !params.std_mul.is_finite() {
            return Err(invalid(
                "outlier removal",
                "std_mul",
                params.std_mul,
                "must be finite",
            ));
        }
        Ok(OutlierRemoval {
            params,
            finite: Vec::new(),
            finite_idx: Vec::new(),
            dists: Vec::new(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &SorParams {
        &self.params
    }

    /// The per-point mean neighbour distances of the last run (0 for non-finite points).
    pub fn mean_distances(&self) -> &[f32] {
        &self.dists
    }

    /// Writes the indices of the kept points of `points` (ascending) to `kept`.
    ///
    /// Errors when fewer than `k + 1` finite points are given (PCL reads past its neighbour
    /// list then).
    pub fn filter_indices(
        &mut self,
        points: &[[f32; 3]],
        kept: &mut Vec<u32>,
    ) -> Result<SorStats, FilterError> {
        let k = self.params.k;
        self.finite.clear();
        self.finite_idx.clear();
        for (i, p) in points.iter().enumerate() {
            if p.iter().all(|v| v.is_finite()) {
                self.finite.push(*p);
                self.finite_idx.push(i as u32);
            }
        }
        let nf = self.finite.len();
        if nf < k + 1 {
            return Err(FilterError::TooFewPoints {
                filter: "outlier removal",
                needed: k + 1,
                got: nf,
            });
        }
        let mut fd = Vec::new();
        crate::knn::mean_knn_distances(&self.finite, k, self.params.parallel, &mut fd);
        self.dists.clear();
        self.dists.resize(points.len(), 0.0);
        for (&i, &d) in self.finite_idx.iter().zip(fd.iter()) {
            self.dists[i as usize] = d;
        }
        Ok(self.select(points.len(), nf, kept))
    }

    fn select(&self, n: usize, n_valid: usize, kept: &mut Vec<u32>) -> SorStats {
        // Statistics in input order, as PCL.
        let (mut sum, mut sq) = (0f64, 0f64);
        for &d in &self.dists {
            sum += d as f64;
            sq += (d * d) as f64;
        }
        let nv = n_valid as f64;
        let mean = sum / nv;
        let variance = (sq - sum * sum / nv) / (nv - 1.0);
        let stddev = variance.sqrt();
        let threshold = mean + self.params.std_mul * stddev;
        kept.clear();
        for (i, &d) in self.dists.iter().enumerate() {
            // PCL removes iff d > threshold, so a NaN threshold keeps everything.
            if (d as f64).partial_cmp(&threshold) != Some(std::cmp::Ordering::Greater) {
                kept.push(i as u32);
            }
        }
        SorStats {
            input: n,
            non_finite: n - n_valid,
            removed: n - kept.len(),
            mean,
            stddev,
            threshold,
        }
    }
}

/// One-shot convenience: the indices of the points PCL's `StatisticalOutlierRemoval` keeps.
pub fn statistical_outlier_removal(
    points: &[[f32; 3]],
    params: SorParams,
) -> Result<Vec<u32>, FilterError> {
    let mut f = OutlierRemoval::new(params)?;
    let mut kept = Vec::new();
    f.filter_indices(points, &mut kept)?;
    Ok(kept)
}
