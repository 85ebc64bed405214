//! From "µs past the top of the hour" to absolute sensor time.
//!
//! A VLP-16 stamps every packet with the microseconds past the top of the hour of its clock
//! (GPS-disciplined when a GPS with PPS is connected). The hour itself is not sent; it is
//! resolved here:
//! - with a valid `$GPRMC` in a position packet, the hour comes from the GPS date and time:
//!   `hour_start = round((t_gprmc − toh)/3600 h)·3600 h`, and later packets extrapolate that
//!   anchor with the host clock elapsed since it was seen;
//! - without GPS, from the host clock: the top of the hour nearest to `host_time − toh`.
//!
//! Either way a packet's hour is the one that puts `hour_start + toh` nearest to the expected
//! time, so the top-of-hour wrap (the µs counter going back from ~3.6e9 to 0) needs no special
//! case as long as the expectation is within ±30 min of the truth.
use crate::position::PositionPacket;
use lidarnav_core::HostTime;

/// Where the hour of a packet came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum TimeSource {
    /// `$GPRMC` date and time from a position packet.
    Gps,
    /// The host receive time.
    Host,
    /// Neither: continuing from the previous packet's time.
    Continued,
}

#[derive(Clone, Copy, Debug)]
struct Anchor {
    /// Unix time of the sentence's sensor time (hour_start + toh of the position packet).
    sensor: f64,
    /// Host time when that position packet was received.
    host: Option<HostTime>,
}

/// Resolves the hour of packet timestamps. Feed it position packets as they come
/// ([`TimeResolver::observe_position`]) and ask for each data packet's hour start.
#[derive(Clone, Debug, Default)]
pub struct TimeResolver {
    anchor: Option<Anchor>,
    last: Option<(f64, Option<HostTime>)>,
}

const HOUR: f64 = 3600.0;

fn nearest_hour(expected: f64, toh_s: f64) -> f64 {
    ((expected - toh_s) / HOUR).round() * HOUR
}

impl TimeResolver {
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes the GPS time of a position packet as the anchor, when its `$GPRMC` is valid
    /// (status `A`, checksum right). Returns whether it did.
    pub fn observe_position(&mut self, pkt: &PositionPacket, host: Option<HostTime>) -> bool {
        let Ok(rmc) = pkt.gprmc() else {
            return false;
        };
        if !rmc.valid {
            return false;
        }
        let toh_s = pkt.toh_us as f64 * 1e-6;
        let hour = nearest_hour(rmc.utc.unix_seconds(), toh_s);
        self.anchor = Some(Anchor {
            sensor: hour + toh_s,
            host,
        });
        true
    }

    /// Whether a GPS anchor is known.
    pub fn has_gps(&self) -> bool {
        self.anchor.is_some()
    }

    /// The Unix time of the top of the hour of a packet stamped `toh_us`, received at `host`
    /// (pass `None` when unknown), and where it came from. Without any information at all
    /// (no GPS, no host time, no previous packet) the hour is 0 and times are seconds past the
    /// top of the hour.
    pub fn hour_start(&mut self, toh_us: u32, host: Option<HostTime>) -> (f64, TimeSource) {
        let toh_s = toh_us as f64 * 1e-6;
        let (expected, source) = match (self.anchor, host, self.last) {
            // GPS anchor extrapolated with the host clock
            (
                Some(Anchor {
                    sensor,
                    host: Some(ah),
                }),
                Some(h),
                _,
            ) => (sensor + h.secs_since(ah), TimeSource::Gps),
            // GPS anchor without a host clock: continue from the previous packet
            (Some(_), _, Some((t, _))) => (t, TimeSource::Gps),
            (Some(a), _, None) => (a.sensor, TimeSource::Gps),
            (None, Some(h), _) => (h.as_secs_f64(), TimeSource::Host),
            (None, None, Some((t, _))) => (t, TimeSource::Continued),
            (None, None, None) => (toh_s, TimeSource::Continued),
        };
        let hour = nearest_hour(expected, toh_s);
        self.last = Some((hour + toh_s, host));
        (hour, source)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn host_time_nearest_hour_and_wrap() {
        let mut r = TimeResolver::new();
        // host 10:59:59.9, packet 3599.8 s past the hour → hour 10:00
        let h0 = 36_000.0 * 10.0;
        let (h, s) = r.hour_start(3_599_800_000, Some(HostTime::from_secs_f64(h0 + 3599.9)));
        assert_eq!((h, s), (h0, TimeSource::Host));
        // host clock already 11:00:00.05, packet 0.01 s past the hour → 11:00
        let (h, _) = r.hour_start(10_000, Some(HostTime::from_secs_f64(h0 + 3600.05)));
        assert_eq!(h, h0 + 3600.0);
        // host clock still before the hour (lagging 0.2 s) while the sensor wrapped → 11:00
        let (h, _) = r.hour_start(50_000, Some(HostTime::from_secs_f64(h0 + 3599.85)));
        assert_eq!(h, h0 + 3600.0);
    }

    #[test]
    fn continued_without_host_wraps() {
        let mut r = TimeResolver::new();
        let _ = r.hour_start(3_599_990_000, None);
        let (h, s) = r.hour_start(5_000, None);
        assert_eq!(h, 3600.0);
        assert_eq!(s, TimeSource::Continued);
    }
}
