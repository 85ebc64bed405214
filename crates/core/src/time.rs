//! Time on the host computer's clock.
use serde::{Deserialize, Serialize};
use std::fmt;

/// A time on the host computer's clock, in nanoseconds since the Unix epoch (UTC).
///
/// This is the one common time base of lidarnav: every sensor stream is brought onto it by the
/// synchronisation stage, and recordings store it as MCAP `log_time`.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct HostTime(pub i64);

impl HostTime {
    /// From seconds since the epoch (rounded to the nearest nanosecond).
    pub fn from_secs_f64(s: f64) -> Self {
        HostTime((s * 1e9).round() as i64)
    }
    /// Seconds since the epoch.
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }
    /// Nanoseconds since the epoch.
    pub fn as_nanos(self) -> i64 {
        self.0
    }
    /// `self - other` in seconds.
    pub fn secs_since(self, other: HostTime) -> f64 {
        (self.0 - other.0) as f64 * 1e-9
    }
    /// This time shifted by `s` seconds.
    pub fn add_secs(self, s: f64) -> Self {
        HostTime(self.0 + (s * 1e9).round() as i64)
    }
    /// The current time of the host clock.
    pub fn now() -> Self {
        let d = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        HostTime(d.as_nanos() as i64)
    }
}

impl fmt::Display for HostTime {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:.6} s", self.as_secs_f64())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn secs_round_trip() {
        let t = HostTime::from_secs_f64(1_700_000_000.123_456);
        assert!((t.as_secs_f64() - 1_700_000_000.123_456).abs() < 1e-6);
        assert_eq!(t.add_secs(1.5).secs_since(t), 1.5);
    }
}
