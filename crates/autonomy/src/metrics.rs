//! Run metrics: latencies with percentiles, counters, and the summary written to
//! `metrics.json`.
use serde::{Deserialize, Serialize};

/// A set of latency samples (seconds) with nearest-rank percentiles.
///
/// Exact while it holds at most [`EXACT_SAMPLES`] samples (every experiment and batch run);
/// beyond that — an onboard process that runs for hours — the samples move into a
/// logarithmic histogram (buckets 1 % wide from 1 µs to 10⁴ s, 16 kB), so memory stays
/// bounded: percentiles are then the upper edge of their bucket (within 1 %, never below the
/// true value, never above the maximum), the count, mean and maximum stay exact.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Latency {
    samples: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    hist: Option<Histogram>,
}

/// Samples kept exactly before the histogram takes over.
pub const EXACT_SAMPLES: usize = 100_000;

/// Relative width of a histogram bucket.
const BUCKET_RATIO: f64 = 1.01;
/// The smallest and largest resolved latencies, s (anything outside goes to the end
/// buckets).
const HIST_MIN_S: f64 = 1e-6;
const HIST_MAX_S: f64 = 1e4;

/// The bounded form of [`Latency`].
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct Histogram {
    counts: Vec<u64>,
    n: u64,
    sum: f64,
    max: f64,
}

impl Histogram {
    fn buckets() -> usize {
        ((HIST_MAX_S / HIST_MIN_S).ln() / BUCKET_RATIO.ln()).ceil() as usize + 1
    }
    fn index(secs: f64) -> usize {
        if secs <= HIST_MIN_S {
            return 0;
        }
        let i = ((secs / HIST_MIN_S).ln() / BUCKET_RATIO.ln()).ceil() as usize;
        i.min(Self::buckets() - 1)
    }
    /// The upper edge of bucket `i`, s.
    fn upper(i: usize) -> f64 {
        HIST_MIN_S * BUCKET_RATIO.powi(i as i32)
    }
    fn push(&mut self, secs: f64) {
        if self.counts.is_empty() {
            self.counts = vec![0; Self::buckets()];
        }
        self.counts[Self::index(secs)] += 1;
        self.n += 1;
        self.sum += secs;
        self.max = self.max.max(secs);
    }
    fn merge(&mut self, o: &Histogram) {
        if self.counts.is_empty() {
            self.counts = vec![0; Self::buckets()];
        }
        for (a, b) in self.counts.iter_mut().zip(&o.counts) {
            *a += b;
        }
        self.n += o.n;
        self.sum += o.sum;
        self.max = self.max.max(o.max);
    }
    fn percentile(&self, q: f64) -> Option<f64> {
        if self.n == 0 {
            return None;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.n as f64).ceil() as u64).clamp(1, self.n);
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return Some(Self::upper(i).min(self.max));
            }
        }
        Some(self.max)
    }
    fn count_over(&self, secs: f64) -> usize {
        // whole buckets above the threshold's bucket (its own bucket is not split)
        let i = Self::index(secs);
        self.counts.iter().skip(i + 1).sum::<u64>() as usize
    }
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
        if !secs.is_finite() {
            return;
        }
        match self.hist.as_mut() {
            Some(h) => h.push(secs),
            None => {
                self.samples.push(secs);
                if self.samples.len() > EXACT_SAMPLES {
                    self.spill_into_histogram();
                }
            }
        }
    }
    fn spill_into_histogram(&mut self) {
        let mut h = self.hist.take().unwrap_or_default();
        for &x in &self.samples {
            h.push(x);
        }
        self.samples = Vec::new();
        self.hist = Some(h);
    }
    pub fn len(&self) -> usize {
        self.samples.len() + self.hist.as_ref().map_or(0, |h| h.n as usize)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Merges another set of samples.
    pub fn extend(&mut self, other: &Latency) {
        if self.hist.is_none()
            && other.hist.is_none()
            && self.samples.len() + other.samples.len() <= EXACT_SAMPLES
        {
            self.samples.extend_from_slice(&other.samples);
            return;
        }
        self.spill_into_histogram();
        if let Some(h) = self.hist.as_mut() {
            for &x in &other.samples {
                h.push(x);
            }
            if let Some(o) = &other.hist {
                h.merge(o);
            }
        }
    }
    /// Nearest-rank percentile `q` in [0, 1], seconds; `None` when empty.
    pub fn percentile(&self, q: f64) -> Option<f64> {
        if let Some(h) = &self.hist {
            return h.percentile(q);
        }
        if self.samples.is_empty() {
            return None;
        }
        let mut s = self.samples.clone();
        s.sort_by(f64::total_cmp);
        let rank = ((q.clamp(0.0, 1.0) * s.len() as f64).ceil() as usize).clamp(1, s.len());
        Some(s[rank - 1])
    }
    /// Samples longer than `secs` (in the histogram: those in buckets wholly above it).
    pub fn count_over(&self, secs: f64) -> usize {
        match &self.hist {
            Some(h) => h.count_over(secs),
            None => self.samples.iter().filter(|&&s| s > secs).count(),
        }
    }
    pub fn summary(&self) -> LatencySummary {
        let ms = |v: Option<f64>| v.unwrap_or(0.0) * 1e3;
        let n = self.len();
        let sum = match &self.hist {
            Some(h) => h.sum,
            None => self.samples.iter().sum::<f64>(),
        };
        let mean = if n == 0 { 0.0 } else { sum / n as f64 };
        LatencySummary {
            count: n,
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

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(12))]
        /// Past EXACT_SAMPLES the percentiles stay within one bucket (1 %) above the exact
        /// ones, never below them; count, mean and maximum stay exact.
        #[test]
        fn the_bounded_form_keeps_percentiles_within_a_bucket(
            seed in 0u64..1000,
            extra in 1usize..5000,
        ) {
            // latencies spread log-uniformly over 10 µs … 10 s (xorshift: no RNG crate here)
            let mut r = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
            let mut uniform = || {
                r ^= r << 13;
                r ^= r >> 7;
                r ^= r << 17;
                (r >> 11) as f64 / (1u64 << 53) as f64
            };
            let n = EXACT_SAMPLES + extra;
            let xs: Vec<f64> = (0..n).map(|_| 10f64.powf(-5.0 + 6.0 * uniform())).collect();
            let mut l = Latency::new();
            for &x in &xs {
                l.push(x);
            }
            proptest::prop_assert!(l.hist.is_some() && l.samples.is_empty());
            let mut s = xs.clone();
            s.sort_by(f64::total_cmp);
            for q in [0.5, 0.9, 0.99, 1.0] {
                let rank = ((q * n as f64).ceil() as usize).clamp(1, n);
                let exact = s[rank - 1];
                let got = l.percentile(q).unwrap();
                proptest::prop_assert!(got >= exact * (1.0 - 1e-12), "q {q}: {got} < {exact}");
                proptest::prop_assert!(got <= exact * BUCKET_RATIO * (1.0 + 1e-12), "q {q}: {got} vs {exact}");
            }
            let sm = l.summary();
            proptest::prop_assert_eq!(sm.count, n);
            proptest::prop_assert!((sm.max_ms - s[n - 1] * 1e3).abs() < 1e-9);
            let mean = xs.iter().sum::<f64>() / n as f64;
            proptest::prop_assert!((sm.mean_ms - mean * 1e3).abs() < 1e-6 * mean * 1e3);
        }
    }

    #[test]
    fn merging_an_exact_and_a_bounded_set_counts_both() {
        let mut a = Latency::new();
        for i in 0..=EXACT_SAMPLES {
            a.push(1e-3 + i as f64 * 1e-9);
        }
        let mut b = Latency::new();
        b.push(2.0);
        b.extend(&a);
        assert_eq!(b.len(), EXACT_SAMPLES + 2);
        assert_eq!(b.percentile(1.0), Some(2.0));
        assert_eq!(b.count_over(1.0), 1);
    }
}
