//! Time synchronisation: sensor clocks onto the host clock.
//!
//! Every sensor stamps its data with its own clock (the VLP-16 with microseconds since the top of
//! the hour, the IMU and the RTK receiver with GPS time). lidarnav brings every stream onto the
//! host clock ([`HostTime`]) with one [`ClockSync`] per sensor clock:
//!
//! - **Initial window.** For every sample the *apparent offset* `d = host receive time − sensor
//!   time − static line delay` is formed. The transport can only delay a sample, never deliver it
//!   early, so the smallest `d` seen over the initial window (default 10 s) is the offset estimate
//!   (the minimum-delay estimator). During the window the running minimum is used and results are
//!   marked `settled == false`.
//! - **Tracking.** From the end of the initial window on, the offset follows the lower envelope
//!   of `d` as a line (offset and drift rate): every tenth of a window (1 s by default) the
//!   segment's lowest `d` is kept, and when a segment closes the line is refitted as the *lower
//!   support line* of the segment minima of the last three windows — the line below all of them
//!   that is closest to them on average (the edge of their lower convex hull over their mean
//!   time; without drift it is their minimum). Delayed samples never pull it up; its slope is
//!   the drift rate (reported in ppm, clamped to `max_drift_ppm`). A sample below the line
//!   lowers it at once (it is a hard bound). Because the line is refitted every segment, the
//!   conversion follows a drifting clock without steps (raising the offset once per window
//!   instead made a saw-tooth of drift × window: 0.3 ms at the 32 ppm of a VLP-16 against a
//!   host clock).
//! - **Jumps.** A sample whose `d` is more than `jump_threshold` off the prediction is *suspect*:
//!   it is rejected (never converted with a wrong offset). Only when suspect samples agree with each
//!   other (within `jitter_tolerance`) for at least `jump_confirm` of host time is a jump declared:
//!   a [`ClockEvent::Jump`] is reported, the offset moves to the new minimum and a new settling
//!   window starts. Suspect samples that do not persist (one late packet, a latency burst) are
//!   counted as outliers. A sensor restart that zeroes its clock is such a jump.
//! - **Wrap-around.** Clocks that count modulo a period (the VLP-16's top-of-hour microseconds)
//!   are unwrapped, including packets reordered across the wrap.
//!
//! The API is pure and streaming: no I/O, no wall clock, one sample in, one answer out.
use lidarnav_core::HostTime;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// The lower envelope is sampled by the minimum of each tenth of a window (1 s by default).
const SEGMENTS_PER_WINDOW: i64 = 10;
/// The envelope (offset and drift) is fitted over the last three windows.
const HISTORY_WINDOWS: i64 = 3;

/// Sensor times beyond this magnitude (s) are refused as corrupt (about 317 years).
pub const MAX_SENSOR_TIME_S: f64 = 1.0e10;

/// The `[sync]` section of the rover configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SyncConfig {
    /// Initial window over which the minimum apparent offset is taken, and the length of every
    /// later tracking window, s.
    pub window_s: f64,
    /// Static delay of the IMU serial line, µs: from an IMU sample's time stamp to the host
    /// being able to read the last byte of the packet carrying it when nothing else delays it
    /// (the packet's transmission at the line's baud rate included).
    pub imu_line_delay_us: f64,
    /// Static delay of the LiDAR UDP link, µs: from a data packet's stamp (its first firing)
    /// to the host receiving the datagram, without jitter.
    pub lidar_line_delay_us: f64,
    /// Period after which the LiDAR clock wraps, s (3600 for the VLP-16's top-of-hour stamps;
    /// 0 for a clock that does not wrap).
    pub lidar_clock_wrap_s: f64,
    /// A sample whose apparent offset is further than this from the tracked offset is suspect, ms.
    pub jump_threshold_ms: f64,
    /// Suspect samples must agree for at least this long (host time) before a jump is declared, ms.
    pub jump_confirm_ms: f64,
    /// How closely suspect samples must agree with each other to confirm a jump, ms.
    pub jitter_tolerance_ms: f64,
    /// Largest drift rate between a sensor clock and the host clock that is believed, ppm.
    pub max_drift_ppm: f64,
    /// RTK records are stamped in GPS time and converted with the IMU's GPS clock; a record that
    /// arrives earlier than its own stamp or later than this is refused as inconsistent, ms.
    pub rtk_max_latency_ms: f64,
}

impl Default for SyncConfig {
    fn default() -> Self {
        SyncConfig {
            window_s: 10.0,
            imu_line_delay_us: 1409.0,
            lidar_line_delay_us: 3195.0,
            lidar_clock_wrap_s: 3600.0,
            jump_threshold_ms: 20.0,
            jump_confirm_ms: 200.0,
            jitter_tolerance_ms: 2.0,
            max_drift_ppm: 200.0,
            rtk_max_latency_ms: 1000.0,
        }
    }
}

impl SyncConfig {
    /// Checks that every value is finite and in range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let pos = [
            ("window_s", self.window_s),
            ("jump_threshold_ms", self.jump_threshold_ms),
            ("jump_confirm_ms", self.jump_confirm_ms),
            ("jitter_tolerance_ms", self.jitter_tolerance_ms),
            ("rtk_max_latency_ms", self.rtk_max_latency_ms),
        ];
        for (k, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::new(k, v, "must be a positive number"));
            }
        }
        let nonneg = [
            ("imu_line_delay_us", self.imu_line_delay_us),
            ("lidar_line_delay_us", self.lidar_line_delay_us),
            ("lidar_clock_wrap_s", self.lidar_clock_wrap_s),
            ("max_drift_ppm", self.max_drift_ppm),
        ];
        for (k, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError::new(k, v, "must be a non-negative number"));
            }
        }
        if self.jitter_tolerance_ms > self.jump_threshold_ms {
            return Err(ConfigError::new(
                "jitter_tolerance_ms",
                self.jitter_tolerance_ms,
                "must not exceed jump_threshold_ms",
            ));
        }
        Ok(())
    }

    fn clock(&self, line_delay_us: f64, wrap_s: f64) -> ClockConfig {
        ClockConfig {
            window_s: self.window_s,
            line_delay_s: line_delay_us * 1e-6,
            jump_threshold_s: self.jump_threshold_ms * 1e-3,
            jump_confirm_s: self.jump_confirm_ms * 1e-3,
            jitter_tolerance_s: self.jitter_tolerance_ms * 1e-3,
            max_drift_ppm: self.max_drift_ppm,
            wrap_period_s: if wrap_s > 0.0 { Some(wrap_s) } else { None },
        }
    }

    /// The clock of the IMU (GPS time; shared with the RTK receiver).
    pub fn imu_clock(&self) -> ClockConfig {
        self.clock(self.imu_line_delay_us, 0.0)
    }

    /// The LiDAR clock.
    pub fn lidar_clock(&self) -> ClockConfig {
        self.clock(self.lidar_line_delay_us, self.lidar_clock_wrap_s)
    }
}

/// A configuration value out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("[sync] {key} = {value}: {why}")]
pub struct ConfigError {
    pub key: &'static str,
    pub value: f64,
    pub why: &'static str,
}

impl ConfigError {
    fn new(key: &'static str, value: f64, why: &'static str) -> Self {
        ConfigError { key, value, why }
    }
}

/// Parameters of one sensor clock (see [`SyncConfig`] for their meaning).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockConfig {
    pub window_s: f64,
    pub line_delay_s: f64,
    pub jump_threshold_s: f64,
    pub jump_confirm_s: f64,
    pub jitter_tolerance_s: f64,
    pub max_drift_ppm: f64,
    pub wrap_period_s: Option<f64>,
}

impl Default for ClockConfig {
    fn default() -> Self {
        SyncConfig::default().imu_clock()
    }
}

/// Where a clock is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockState {
    /// No sample yet.
    Empty,
    /// Inside an initial (or post-jump) window: the offset is the running minimum.
    Settling,
    /// The window is complete; the offset is tracked.
    Locked,
}

/// Why a sample was not converted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Rejected {
    /// The sensor time is not a finite number of plausible size.
    #[error("sensor time is not finite or out of range")]
    BadTime,
    /// The sample disagrees with the tracked offset by more than the jump threshold and no jump
    /// has been confirmed (yet).
    #[error("sample disagrees with the tracked clock offset (possible clock jump)")]
    Suspect,
}

impl Rejected {
    /// A short stable identifier for skip statistics.
    pub fn kind(self) -> &'static str {
        match self {
            Rejected::BadTime => "bad_sensor_time",
            Rejected::Suspect => "clock_suspect",
        }
    }
}

/// Something a clock reports (drain with [`ClockSync::drain_events`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum ClockEvent {
    /// The initial window is complete.
    Locked {
        clock: String,
        at: HostTime,
        offset_s: f64,
    },
    /// The sensor clock jumped (or restarted) by `to_offset_s − from_offset_s`.
    Jump {
        clock: String,
        at: HostTime,
        from_offset_s: f64,
        to_offset_s: f64,
        /// Samples rejected while the jump was being confirmed.
        rejected: u64,
    },
    /// Suspect samples that did not persist.
    Outliers {
        clock: String,
        at: HostTime,
        count: u64,
    },
}

/// A sample brought onto the host clock.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Synced {
    /// The sample's sensor time on the host clock.
    pub host: HostTime,
    /// host − sensor, ns, as applied.
    pub offset_ns: i64,
    /// `false` inside a settling window (the offset is the running minimum so far).
    pub settled: bool,
    /// The sample's unwrapped sensor time, ns.
    sensor_ns: i64,
    wrap_ns: Option<i64>,
}

impl Synced {
    /// Converts another time of the same clock close to this sample (a LiDAR point of the packet
    /// whose stamp was pushed) with the same offset; unwraps it next to this sample's time.
    #[inline]
    pub fn host_of(&self, sensor_s: f64) -> HostTime {
        let mut s = round_ns(sensor_s * 1e9);
        if let Some(p) = self.wrap_ns {
            // (the division only for a time across the wrap from the sample)
            if (self.sensor_ns - s).abs() > p / 2 {
                let k = (self.sensor_ns - s + p / 2).div_euclid(p);
                s += k * p;
            }
        }
        HostTime(s + self.offset_ns)
    }
}

/// What a clock reports in summaries.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ClockReport {
    pub clock: String,
    pub samples: u64,
    pub state: String,
    /// Current offset host − sensor, s (excluding the static delay, which is already removed).
    pub offset_s: f64,
    /// Offset when the initial window closed, s.
    pub locked_offset_s: Option<f64>,
    /// How much the running minimum fell during the initial window after the first sample, µs
    /// (bounds the error of samples converted before the window closed).
    pub settle_correction_us: f64,
    /// Estimated rate of the sensor clock against the host clock, ppm (positive: the sensor clock
    /// runs fast).
    pub drift_ppm: f64,
    pub jumps: u64,
    /// Suspect samples that did not persist.
    pub outliers: u64,
    /// All rejected samples (suspect or bad).
    pub rejected: u64,
    pub wraps: i64,
}

/// One sensor clock being brought onto the host clock. See the crate documentation.
#[derive(Clone, Debug)]
pub struct ClockSync {
    name: String,
    window_ns: i64,
    delay_ns: i64,
    thr_ns: i64,
    confirm_ns: i64,
    tol_ns: i64,
    max_rate: f64,
    wrap_ns: Option<i64>,
    state: ClockState,
    settle_start: i64,
    base_offset: i64,
    base_time: i64,
    rate: f64,
    /// Length of a segment: the lower envelope is sampled by each segment's minimum.
    seg_ns: i64,
    /// How far back segment minima are kept for the envelope fit.
    history_ns: i64,
    seg_start: i64,
    /// The current segment's lowest sample (host time, apparent offset).
    seg_min: Option<(i64, i64)>,
    /// Minima of the closed segments, oldest first.
    minima: VecDeque<(i64, i64)>,
    candidates: Vec<(i64, i64)>,
    wraps: i64,
    last_sensor: Option<i64>,
    first_d: i64,
    locked_offset: Option<i64>,
    samples: u64,
    jumps: u64,
    outliers: u64,
    rejected: u64,
    events: Vec<ClockEvent>,
}

fn ns(s: f64) -> i64 {
    round_ns(s * 1e9)
}

/// Rounds to the nearest integer (halves away from zero), saturating, without a libm call
/// (`f64::round` is one on baseline x86-64; this is on the per-point path).
#[inline]
fn round_ns(x: f64) -> i64 {
    if x >= 0.0 {
        (x + 0.5) as i64
    } else {
        (x - 0.5) as i64
    }
}

impl ClockSync {
    /// A clock named `name` (used in reports and events).
    pub fn new(name: impl Into<String>, cfg: ClockConfig) -> Self {
        ClockSync {
            name: name.into(),
            window_ns: ns(cfg.window_s),
            delay_ns: ns(cfg.line_delay_s),
            thr_ns: ns(cfg.jump_threshold_s),
            confirm_ns: ns(cfg.jump_confirm_s),
            tol_ns: ns(cfg.jitter_tolerance_s),
            max_rate: cfg.max_drift_ppm * 1e-6,
            wrap_ns: cfg.wrap_period_s.map(ns).filter(|&p| p > 0),
            state: ClockState::Empty,
            settle_start: 0,
            base_offset: 0,
            base_time: 0,
            rate: 0.0,
            seg_ns: (ns(cfg.window_s) / SEGMENTS_PER_WINDOW).max(1),
            history_ns: ns(cfg.window_s) * HISTORY_WINDOWS,
            seg_start: 0,
            seg_min: None,
            minima: VecDeque::new(),
            candidates: Vec::new(),
            wraps: 0,
            last_sensor: None,
            first_d: 0,
            locked_offset: None,
            samples: 0,
            jumps: 0,
            outliers: 0,
            rejected: 0,
            events: Vec::new(),
        }
    }

    pub fn state(&self) -> ClockState {
        self.state
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// `true` while suspect samples are pending (the clock may have jumped).
    pub fn is_suspect(&self) -> bool {
        !self.candidates.is_empty()
    }

    #[inline]
    fn predicted(&self, host: i64) -> i64 {
        self.base_offset + round_ns(self.rate * (host - self.base_time) as f64)
    }

    /// Current offset host − sensor, ns, at host time `at`; `None` before the first sample.
    pub fn offset_ns_at(&self, at: HostTime) -> Option<i64> {
        (self.state != ClockState::Empty).then(|| self.predicted(at.0))
    }

    fn sensor_ns(&self, sensor_s: f64) -> Result<(i64, i64), Rejected> {
        if !sensor_s.is_finite() || sensor_s.abs() > MAX_SENSOR_TIME_S {
            return Err(Rejected::BadTime);
        }
        let raw = ns(sensor_s);
        let Some(p) = self.wrap_ns else {
            return Ok((raw, self.wraps));
        };
        let mut wraps = self.wraps;
        let mut s = raw + wraps * p;
        if let Some(last) = self.last_sensor {
            if s < last - p / 2 {
                wraps += 1;
                s += p;
            } else if s > last + p / 2 {
                // reordered from before the last wrap
                s -= p;
            }
        }
        Ok((s, wraps))
    }

    /// Pushes one sample: its host receive time and its sensor time (s). Returns the sensor time
    /// on the host clock, or why it cannot be trusted.
    pub fn push(&mut self, host: HostTime, sensor_s: f64) -> Result<Synced, Rejected> {
        let (s, wraps) = match self.sensor_ns(sensor_s) {
            Ok(v) => v,
            Err(e) => {
                self.rejected += 1;
                return Err(e);
            }
        };
        let t = host.0;
        let d = t - s - self.delay_ns;
        self.samples += 1;
        if self.state == ClockState::Empty {
            self.start_settling(t, d);
            self.first_d = d;
            self.accept_sensor(s, wraps);
            return Ok(self.synced(t, s));
        }
        let r = d - self.predicted(t);
        let settling = self.state == ClockState::Settling;
        // While settling, a lower offset is simply the new minimum.
        if r > self.thr_ns || (r < -self.thr_ns && !settling) {
            return self.suspect(t, d, s, wraps);
        }
        if !self.candidates.is_empty() {
            let n = self.candidates.len() as u64;
            self.outliers += n;
            self.events.push(ClockEvent::Outliers {
                clock: self.name.clone(),
                at: host,
                count: n,
            });
            self.candidates.clear();
        }
        self.accept_sensor(s, wraps);
        if r < 0 {
            // below the envelope: a hard bound, taken at once
            self.base_offset = d;
            self.base_time = t;
        }
        self.note_segment(t, d);
        if self.state == ClockState::Settling && t - self.settle_start >= self.window_ns {
            self.state = ClockState::Locked;
            self.close_segment();
            self.seg_start = t;
            self.fit_envelope();
            let off = self.predicted(t);
            if self.locked_offset.is_none() {
                self.locked_offset = Some(off);
            }
            self.events.push(ClockEvent::Locked {
                clock: self.name.clone(),
                at: host,
                offset_s: off as f64 * 1e-9,
            });
        }
        Ok(self.synced(t, s))
    }

    fn synced(&self, t: i64, s: i64) -> Synced {
        let off = self.predicted(t);
        Synced {
            host: HostTime(s + off),
            offset_ns: off,
            settled: self.state == ClockState::Locked,
            sensor_ns: s,
            wrap_ns: self.wrap_ns,
        }
    }

    fn accept_sensor(&mut self, s: i64, wraps: i64) {
        self.wraps = wraps;
        self.last_sensor = Some(self.last_sensor.map_or(s, |l| l.max(s)));
    }

    /// A new settling window from sample `(t, d)`. The drift rate is kept: a sensor restart
    /// zeroes its clock, not the rate of its oscillator.
    fn start_settling(&mut self, t: i64, d: i64) {
        self.state = ClockState::Settling;
        self.settle_start = t;
        self.base_offset = d;
        self.base_time = t;
        self.minima.clear();
        self.seg_start = t;
        self.seg_min = Some((t, d));
    }

    /// Adds an accepted sample to the current segment; closes the segment when it is complete
    /// (and, once locked, refits the envelope).
    fn note_segment(&mut self, t: i64, d: i64) {
        if t - self.seg_start >= self.seg_ns && self.seg_min.is_some() {
            self.close_segment();
            if self.state == ClockState::Locked {
                self.fit_envelope();
            }
            self.seg_start = t;
        }
        if self.seg_min.is_none_or(|(_, m)| d < m) {
            self.seg_min = Some((t, d));
        }
    }

    fn close_segment(&mut self) {
        if let Some(m) = self.seg_min.take() {
            self.minima.push_back(m);
        }
        let horizon = self.minima.back().map_or(0, |m| m.0) - self.history_ns;
        while self.minima.len() > 2 && self.minima.front().is_some_and(|m| m.0 < horizon) {
            self.minima.pop_front();
        }
    }

    /// Fits the lower support line of the segment minima: the line below every one of them
    /// that is closest to them on average (the minimum-delay estimator for a drifting clock;
    /// without drift it is their minimum). It is the edge of their lower convex hull over their
    /// mean time. Its slope is the drift rate, clamped to `max_drift_ppm`.
    fn fit_envelope(&mut self) {
        let Some(&(t0, d0)) = self.minima.front() else {
            return;
        };
        let pts: Vec<(f64, f64)> = self
            .minima
            .iter()
            .map(|&(t, d)| ((t - t0) as f64, (d - d0) as f64))
            .collect();
        let mean_t = pts.iter().map(|p| p.0).sum::<f64>() / pts.len() as f64;
        // lower convex hull (monotone chain); segment minima are in time order
        let mut hull: Vec<(f64, f64)> = Vec::with_capacity(pts.len());
        for &p in &pts {
            while hull.len() >= 2 {
                let (a, b) = (hull[hull.len() - 2], hull[hull.len() - 1]);
                if (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0) <= 0.0 {
                    hull.pop();
                } else {
                    break;
                }
            }
            hull.push(p);
        }
        let mut rate = self.rate;
        for w in hull.windows(2) {
            if w[0].0 <= mean_t && mean_t <= w[1].0 && w[1].0 > w[0].0 {
                rate = (w[1].1 - w[0].1) / (w[1].0 - w[0].0);
                break;
            }
        }
        let rate = rate.clamp(-self.max_rate, self.max_rate);
        // the line of that slope through the lowest point
        let Some(&(bt, bd)) = self.minima.iter().min_by(|a, b| {
            let ka = a.1 as f64 - rate * (a.0 - t0) as f64;
            let kb = b.1 as f64 - rate * (b.0 - t0) as f64;
            ka.total_cmp(&kb)
        }) else {
            return;
        };
        self.rate = rate;
        self.base_time = bt;
        self.base_offset = bd;
    }

    fn suspect(&mut self, t: i64, d: i64, s: i64, wraps: i64) -> Result<Synced, Rejected> {
        if let Some(&(_, d0)) = self.candidates.first() {
            if (d - d0).abs() > self.tol_ns {
                let n = self.candidates.len() as u64;
                self.outliers += n;
                self.events.push(ClockEvent::Outliers {
                    clock: self.name.clone(),
                    at: HostTime(t),
                    count: n,
                });
                self.candidates.clear();
            }
        }
        self.candidates.push((t, d));
        let span = t - self.candidates[0].0;
        if self.candidates.len() >= 3 && span >= self.confirm_ns {
            let new = self.candidates.iter().map(|c| c.1).min().unwrap_or(d);
            let from = self.predicted(t);
            let rejected = self.candidates.len() as u64 - 1;
            self.rejected += rejected;
            self.events.push(ClockEvent::Jump {
                clock: self.name.clone(),
                at: HostTime(t),
                from_offset_s: from as f64 * 1e-9,
                to_offset_s: new as f64 * 1e-9,
                rejected,
            });
            self.jumps += 1;
            self.candidates.clear();
            // The clock restarted: forget the old unwrapping.
            self.last_sensor = None;
            let (s2, w2) = match self.wrap_ns {
                Some(p) => (s - wraps * p, 0),
                None => (s, wraps),
            };
            let d2 = d + (s - s2);
            let new2 = new + (s - s2);
            self.start_settling(t, new2.min(d2));
            self.accept_sensor(s2, w2);
            return Ok(self.synced(t, s2));
        }
        self.rejected += 1;
        Err(Rejected::Suspect)
    }

    /// Converts a sensor time with the current offset, unwrapped next to the latest sample, or
    /// `None` if the clock has no sample yet or is suspect (a jump may be under way).
    pub fn convert(&self, sensor_s: f64, at: HostTime) -> Option<HostTime> {
        if self.state == ClockState::Empty || self.is_suspect() {
            return None;
        }
        if !sensor_s.is_finite() || sensor_s.abs() > MAX_SENSOR_TIME_S {
            return None;
        }
        let mut s = ns(sensor_s);
        if let (Some(p), Some(last)) = (self.wrap_ns, self.last_sensor) {
            let k = (last - s + p / 2).div_euclid(p);
            s += k * p;
        }
        Some(HostTime(s + self.predicted(at.0)))
    }

    /// The inverse of [`ClockSync::convert`] for a clock that does not wrap: the sensor time (s)
    /// of a host time, with the current offset.
    pub fn to_sensor(&self, host: HostTime) -> Option<f64> {
        (self.state != ClockState::Empty).then(|| (host.0 - self.predicted(host.0)) as f64 * 1e-9)
    }

    /// Events since the last call.
    pub fn drain_events(&mut self) -> Vec<ClockEvent> {
        std::mem::take(&mut self.events)
    }

    /// A summary of the clock.
    pub fn report(&self) -> ClockReport {
        let off = self.predicted(self.base_time);
        ClockReport {
            clock: self.name.clone(),
            samples: self.samples,
            state: match self.state {
                ClockState::Empty => "empty",
                ClockState::Settling => "settling",
                ClockState::Locked => "locked",
            }
            .to_string(),
            offset_s: if self.state == ClockState::Empty {
                0.0
            } else {
                off as f64 * 1e-9
            },
            locked_offset_s: self.locked_offset.map(|o| o as f64 * 1e-9),
            settle_correction_us: self
                .locked_offset
                .map_or(0.0, |o| (self.first_d - o) as f64 * 1e-3),
            drift_ppm: -self.rate * 1e6,
            jumps: self.jumps,
            outliers: self.outliers,
            rejected: self.rejected,
            wraps: self.wraps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_round_trip_and_unknown_keys() {
        let c = SyncConfig::default();
        let s = toml::to_string(&c).unwrap();
        assert_eq!(toml::from_str::<SyncConfig>(&s).unwrap(), c);
        assert!(toml::from_str::<SyncConfig>("window_sec = 3.0").is_err());
        let partial: SyncConfig = toml::from_str("window_s = 3.0").unwrap();
        assert_eq!(partial.window_s, 3.0);
        assert_eq!(partial.imu_line_delay_us, 1409.0);
        assert!(c.validate().is_ok());
        let bad = SyncConfig {
            window_s: -1.0,
            ..c
        };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn round_ns_is_round() {
        for x in [
            0.0, 0.4, 0.5, 0.6, 1.5, -0.4, -0.5, -0.6, -1.5, 1.7e18, -1.7e18, 123.456e9,
        ] {
            assert_eq!(round_ns(x), x.round() as i64, "{x}");
        }
        assert_eq!(round_ns(f64::MAX), i64::MAX);
        assert_eq!(round_ns(f64::NAN), 0);
    }

    #[test]
    fn bad_time_is_rejected() {
        let mut c = ClockSync::new("x", ClockConfig::default());
        assert_eq!(
            c.push(HostTime(0), f64::NAN).unwrap_err(),
            Rejected::BadTime
        );
        assert_eq!(c.push(HostTime(0), 1e300).unwrap_err(), Rejected::BadTime);
        assert_eq!(c.report().rejected, 2);
    }
}
