//! Sensor liveness while running: a sensor whose valid data stops for longer than the silence
//! threshold is reported (once, counted), and reported again when valid data is back; RTK
//! that drops from a fixed solution is reported the same way. [`Monitor`] puts the
//! [`crate::probe`]s in front of [`Liveness`] so the pipeline hands it raw messages.
use crate::inbox::Sensor;
use crate::probe::{ImuProbe, LidarExpect, LidarProbe, RtkProbe, Seen};
use lidarnav_core::{FixMode, HostTime};
use lidarnav_record::{RawMessage, Stream};
use std::collections::BTreeMap;
use std::fmt;

/// A change of a sensor's health.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct HealthEvent {
    /// Host time of the report, s since the epoch.
    pub t: f64,
    pub sensor: Sensor,
    pub kind: HealthKind,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum HealthKind {
    /// No valid data for `silent_s`.
    Silent { silent_s: f64 },
    /// Valid data again after `silent_s` without.
    Back { silent_s: f64 },
    /// The RTK solution dropped from fixed to `to`.
    RtkDegraded { to: FixMode },
    /// Fixed RTK again after `degraded_s`.
    RtkFixed { degraded_s: f64 },
}

impl fmt::Display for HealthEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.kind {
            HealthKind::Silent { silent_s } => {
                write!(
                    f,
                    "{} silent: no valid data for {silent_s:.2} s",
                    self.sensor
                )
            }
            HealthKind::Back { silent_s } => {
                write!(f, "{} back after {silent_s:.2} s of silence", self.sensor)
            }
            HealthKind::RtkDegraded { to } => {
                write!(f, "{}: fix dropped from fixed RTK to {to:?}", self.sensor)
            }
            HealthKind::RtkFixed { degraded_s } => write!(
                f,
                "{}: fixed RTK again after {degraded_s:.2} s",
                self.sensor
            ),
        }
    }
}

#[derive(Clone, Debug, Default)]
struct Track {
    last_valid: Option<HostTime>,
    silent_since: Option<HostTime>,
    silences: u64,
}

/// Per-sensor counts of the liveness monitor.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct LivenessCounts {
    /// Times the sensor went silent.
    pub silences: u64,
    /// Whether it is silent now.
    pub silent: bool,
    /// Host time of its last valid data, s.
    pub last_valid_s: Option<f64>,
}

/// The liveness state of every watched sensor (pure: times are given).
#[derive(Clone, Debug)]
pub struct Liveness {
    silence_s: f64,
    tracks: BTreeMap<Sensor, Track>,
    fix: Option<FixMode>,
    degraded_since: Option<HostTime>,
    rtk_degradations: u64,
}

impl Liveness {
    /// Reports a sensor silent after `silence_s` without valid data.
    pub fn new(silence_s: f64) -> Self {
        Liveness {
            silence_s,
            tracks: BTreeMap::new(),
            fix: None,
            degraded_since: None,
            rtk_degradations: 0,
        }
    }

    /// Watches `sensor` (silence is reported only after its first valid data).
    pub fn watch(&mut self, sensor: Sensor) {
        self.tracks.entry(sensor).or_default();
    }

    /// Valid data of `sensor` received at `t`.
    pub fn valid(&mut self, sensor: Sensor, t: HostTime) -> Option<HealthEvent> {
        let tr = self.tracks.entry(sensor).or_default();
        let back = tr.silent_since.take().map(|_| {
            let silent_s = tr.last_valid.map_or(0.0, |l| t.secs_since(l));
            HealthEvent {
                t: t.as_secs_f64(),
                sensor,
                kind: HealthKind::Back { silent_s },
            }
        });
        tr.last_valid = Some(tr.last_valid.map_or(t, |l| l.max(t)));
        back
    }

    /// An RTK solution of mode `fix` received at `t`.
    pub fn fix(&mut self, fix: FixMode, t: HostTime) -> Option<HealthEvent> {
        let was = self.fix.replace(fix);
        let ev = |kind| HealthEvent {
            t: t.as_secs_f64(),
            sensor: Sensor::Rtk,
            kind,
        };
        match (was, fix) {
            (Some(FixMode::FixedRtk), to) if to != FixMode::FixedRtk => {
                self.degraded_since = Some(t);
                self.rtk_degradations += 1;
                Some(ev(HealthKind::RtkDegraded { to }))
            }
            (Some(w), FixMode::FixedRtk) if w != FixMode::FixedRtk => {
                let degraded_s = self.degraded_since.take().map_or(0.0, |d| t.secs_since(d));
                Some(ev(HealthKind::RtkFixed { degraded_s }))
            }
            _ => None,
        }
    }

    /// The silences that began by `now` (each reported once).
    pub fn check(&mut self, now: HostTime) -> Vec<HealthEvent> {
        let mut out = Vec::new();
        for (s, tr) in &mut self.tracks {
            let Some(last) = tr.last_valid else { continue };
            let silent_s = now.secs_since(last);
            if tr.silent_since.is_none() && silent_s > self.silence_s {
                tr.silent_since = Some(now);
                tr.silences += 1;
                out.push(HealthEvent {
                    t: now.as_secs_f64(),
                    sensor: *s,
                    kind: HealthKind::Silent { silent_s },
                });
            }
        }
        out
    }

    /// The counts of every watched sensor.
    pub fn counts(&self) -> BTreeMap<Sensor, LivenessCounts> {
        self.tracks
            .iter()
            .map(|(s, t)| {
                (
                    *s,
                    LivenessCounts {
                        silences: t.silences,
                        silent: t.silent_since.is_some(),
                        last_valid_s: t.last_valid.map(HostTime::as_secs_f64),
                    },
                )
            })
            .collect()
    }

    /// Times RTK dropped from fixed, and the current fix mode.
    pub fn rtk(&self) -> (u64, Option<FixMode>) {
        (self.rtk_degradations, self.fix)
    }

    /// Whether `sensor` is silent now.
    pub fn is_silent(&self, sensor: Sensor) -> bool {
        self.tracks
            .get(&sensor)
            .is_some_and(|t| t.silent_since.is_some())
    }
}

/// The probes of the configured sensors in front of a [`Liveness`].
#[derive(Debug)]
pub struct Monitor {
    pub lidar: Option<LidarProbe>,
    pub imu: Option<ImuProbe>,
    pub rtk: Option<RtkProbe>,
    pub liveness: Liveness,
}

impl Monitor {
    /// Watches the sensors that are given (`lidar`: the expected model and return mode).
    pub fn new(lidar: Option<LidarExpect>, imu: bool, rtk: bool, silence_s: f64) -> Self {
        let mut liveness = Liveness::new(silence_s);
        if lidar.is_some() {
            liveness.watch(Sensor::Lidar);
        }
        if imu {
            liveness.watch(Sensor::Imu);
        }
        if rtk {
            liveness.watch(Sensor::Rtk);
        }
        Monitor {
            lidar: lidar.map(LidarProbe::new),
            imu: imu.then(ImuProbe::new),
            rtk: rtk.then(RtkProbe::new),
            liveness,
        }
    }

    /// One raw message; returns the health changes it brings.
    pub fn push(&mut self, m: &RawMessage) -> Vec<HealthEvent> {
        let t = m.log_time;
        let mut out = Vec::new();
        match m.stream {
            Stream::VlpData => {
                if let Some(p) = self.lidar.as_mut() {
                    if p.push(&m.data) {
                        out.extend(self.liveness.valid(Sensor::Lidar, t));
                    }
                }
            }
            Stream::Mip => {
                if let Some(p) = self.imu.as_mut() {
                    if p.push(&m.data) > 0 {
                        out.extend(self.liveness.valid(Sensor::Imu, t));
                    }
                }
            }
            Stream::Sbp => {
                if let Some(p) = self.rtk.as_mut() {
                    let fixes = p.push(&m.data);
                    if !fixes.is_empty() {
                        out.extend(self.liveness.valid(Sensor::Rtk, t));
                    }
                    for f in fixes {
                        out.extend(self.liveness.fix(f, t));
                    }
                }
            }
            _ => {}
        }
        out
    }

    /// Valid items of `sensor` so far (`None`: not watched).
    pub fn valid(&self, sensor: Sensor) -> Option<u64> {
        match sensor {
            Sensor::Lidar => self.lidar.as_ref().map(LidarProbe::valid),
            Sensor::Imu => self.imu.as_ref().map(ImuProbe::valid),
            Sensor::Rtk => self.rtk.as_ref().map(RtkProbe::valid),
            Sensor::Autopilot => None,
        }
    }

    /// What `sensor` sent instead of valid data.
    pub fn seen(&self, sensor: Sensor) -> Seen {
        match sensor {
            Sensor::Lidar => self.lidar.as_ref().map(LidarProbe::seen),
            Sensor::Imu => self.imu.as_ref().map(ImuProbe::seen),
            Sensor::Rtk => self.rtk.as_ref().map(RtkProbe::seen),
            Sensor::Autopilot => None,
        }
        .unwrap_or(Seen::Nothing)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::probe::tests::{mip_attitude, sbp_pos, vlp_packet};
    use lidarnav_velodyne::{ReturnMode, MODEL_VLP16};

    fn ms(t: i64) -> HostTime {
        HostTime(1_700_000_000_000_000_000 + t * 1_000_000)
    }

    #[test]
    fn silence_is_reported_once_within_the_threshold_and_the_return_too() {
        let mut l = Liveness::new(0.25);
        l.watch(Sensor::Imu);
        // nothing reported before the first valid data
        assert!(l.check(ms(1000)).is_empty());
        for t in (0..=1000).step_by(10) {
            assert!(l.valid(Sensor::Imu, ms(t)).is_none());
            assert!(l.check(ms(t + 5)).is_empty());
        }
        // silent from 1000 ms: checked every 50 ms, first report at ≤ 1300 ms
        let mut reports = Vec::new();
        for t in (1050..=2000).step_by(50) {
            for e in l.check(ms(t)) {
                reports.push((t, e));
            }
        }
        assert_eq!(reports.len(), 1, "{reports:?}");
        let (t, e) = &reports[0];
        assert!(*t <= 1300 && *t > 1250, "reported at {t} ms");
        assert!(matches!(e.kind, HealthKind::Silent { silent_s } if silent_s > 0.25));
        assert!(l.is_silent(Sensor::Imu));
        let back = l.valid(Sensor::Imu, ms(3000)).expect("back");
        assert!(
            matches!(back.kind, HealthKind::Back { silent_s } if (silent_s - 2.0).abs() < 1e-9)
        );
        assert!(!l.is_silent(Sensor::Imu));
        assert_eq!(l.counts()[&Sensor::Imu].silences, 1);
    }

    #[test]
    fn rtk_dropping_to_float_and_back_is_reported() {
        let mut m = Monitor::new(None, false, true, 0.25);
        let msg = |t, data: Vec<u8>| RawMessage {
            stream: Stream::Sbp,
            log_time: ms(t),
            data,
        };
        assert!(m.push(&msg(0, sbp_pos(4))).is_empty());
        let e = m.push(&msg(100, sbp_pos(3)));
        assert_eq!(e.len(), 1);
        assert_eq!(
            e[0].kind,
            HealthKind::RtkDegraded {
                to: FixMode::FloatRtk
            }
        );
        assert!(m.push(&msg(200, sbp_pos(3))).is_empty());
        let e = m.push(&msg(600, sbp_pos(4)));
        assert!(
            matches!(e[0].kind, HealthKind::RtkFixed { degraded_s } if (degraded_s - 0.5).abs() < 1e-9)
        );
        assert_eq!(m.liveness.rtk(), (1, Some(FixMode::FixedRtk)));
    }

    #[test]
    fn only_valid_data_keeps_a_sensor_alive() {
        let expect = LidarExpect {
            model: MODEL_VLP16,
            return_mode: ReturnMode::Strongest,
        };
        let mut m = Monitor::new(Some(expect), true, false, 0.25);
        let good = RawMessage {
            stream: Stream::VlpData,
            log_time: ms(0),
            data: vlp_packet(ReturnMode::Strongest, MODEL_VLP16, 1),
        };
        m.push(&good);
        let imu = RawMessage {
            stream: Stream::Mip,
            log_time: ms(0),
            data: mip_attitude(2, true),
        };
        m.push(&imu);
        // the IMU keeps sending, but its filter stops running: silent all the same
        for t in (10..500).step_by(10) {
            m.push(&RawMessage {
                log_time: ms(t),
                data: mip_attitude(1, false),
                ..imu.clone()
            });
            m.push(&RawMessage {
                log_time: ms(t),
                ..good.clone()
            });
        }
        let e = m.liveness.check(ms(500));
        assert_eq!(e.len(), 1);
        assert_eq!(e[0].sensor, Sensor::Imu);
    }
}
