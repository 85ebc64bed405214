//! Run metrics: latencies with percentiles, counters, and the summary written to
//! `metrics.json`.
use serde::{Deserialize, Serialize};

/// A set of latency samples (seconds) with nearest-rank percentiles.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Latency {
    samples: Vec<f64>,
}

/// Percentile summary of a [`Latency`], milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencySummary {
    pub count: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    pub mean_ms: f64,
}

impl Latency {
    pub fn new() -> Self {
        Self::default()
    }
    /// Adds a sample in seconds (non-finite samples are ignored).
    pub fn push(&mut self, secs: f64) {
        if secs.is_finite() {
            self.samples.push(secs);
        }
    }
    pub fn len(&self) -> usize {
        self.samples.len()
    }
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }
    /// Merges another set of samples.
    pub fn extend(&mut self, other: &Latency) {
        self.samples.extend_from_slice(&other.samples);
    }
    /// Nearest-rank percentile `q` in [0, 1], seconds; `None` when empty.
    pub fn percentile(&self, q: f64) -> Option<f64> {
        if self.samples.is_empty() {
            return None;
        }
        let mut s = self.samples.clone();
        s.sort_by(f64::total_cmp);
        let rank = ((q.clamp(0.0, 1.0) * s.len() as f64).ceil() as usize).clamp(1, s.len());
        Some(s[rank - 1])
    }
    /// Samples longer than `secs`.
    pub fn count_over(&self, secs: f64) -> usize {
        self.samples.iter().filter(|&&s| s > secs).count()
    }
    pub fn summary(&self) -> LatencySummary {
        let ms = |v: Option<f64>| v.unwrap_or(0.0) * 1e3;
        let mean = if self.samples.is_empty() {
            0.0
        } else {
            self.samples.iter().sum::<f64>() / self.samples.len() as f64
        };
        LatencySummary {
            count: self.samples.len(),
            p50_ms: ms(self.percentile(0.5)),
            p99_ms: ms(self.percentile(0.99)),
            max_ms: ms(self.percentile(1.0)),
            mean_ms: mean * 1e3,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn nearest_rank_percentiles() {
        let mut l = Latency::new();
        for i in 1..=100 {
            l.push(i as f64 / 1000.0);
        }
        l.push(f64::NAN);
        assert_eq!(l.len(), 100);
        assert_eq!(l.percentile(0.5), Some(0.050));
        assert_eq!(l.percentile(0.99), Some(0.099));
        assert_eq!(l.percentile(1.0), Some(0.100));
        let s = l.summary();
        assert!((s.mean_ms - 50.5).abs() < 1e-9);
        assert!(Latency::new().percentile(0.5).is_none());
    }
}
