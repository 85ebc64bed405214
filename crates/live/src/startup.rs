//! The start-up check (the original system's acquisition checker): wait, up to a timeout,
//! until every configured sensor sends valid data; otherwise fail with an error that names
//! each sensor that did not, its device or port, and what it sent instead.
use crate::inbox::{Inbox, Sensor};
use crate::liveness::Monitor;
use crate::probe::Seen;
use lidarnav_core::FixMode;
use lidarnav_record::RawMessage;
use std::fmt;
use std::time::{Duration, Instant};

/// Valid items each sensor must send before it counts as ready (10 VLP-16 packets ≈ 13 ms,
/// 3 attitude packets, 1 position solution).
pub const MIN_VALID: [(Sensor, u64); 3] = [(Sensor::Lidar, 10), (Sensor::Imu, 3), (Sensor::Rtk, 1)];

fn min_valid(s: Sensor) -> u64 {
    MIN_VALID
        .iter()
        .find(|(x, _)| *x == s)
        .map_or(1, |(_, n)| *n)
}

/// A sensor that did not become ready.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SensorFailure {
    pub sensor: Sensor,
    /// Its device or port, as configured.
    pub port: String,
    pub seen: Seen,
}

impl fmt::Display for SensorFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} on {}: {}", self.sensor, self.port, self.seen)
    }
}

/// Start-up failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StartupError {
    #[error("start-up check failed after {waited_s:.1} s: {}", list(.failures))]
    NotReady {
        waited_s: f64,
        failures: Vec<SensorFailure>,
    },
    #[error("start-up interrupted")]
    Interrupted,
}

fn list(f: &[SensorFailure]) -> String {
    f.iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("; ")
}

impl StartupError {
    /// The sensors that failed.
    pub fn failures(&self) -> &[SensorFailure] {
        match self {
            StartupError::NotReady { failures, .. } => failures,
            StartupError::Interrupted => &[],
        }
    }
}

/// What start-up found.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StartupReport {
    /// Seconds until every sensor was ready.
    pub waited_s: f64,
    /// The RTK fix mode at start-up (when an RTK receiver is configured).
    pub fix: Option<FixMode>,
    /// Messages received during the check.
    pub messages: u64,
}

/// Waits until every sensor in `ports` (with its device or port, for the error) has sent
/// valid data, or `timeout` has passed, or `interrupted()` says so. Every message received
/// meanwhile is given to `each` (to be recorded and processed: nothing is lost) after the
/// monitor has seen it.
pub fn wait_for_sensors(
    inbox: &mut Inbox,
    monitor: &mut Monitor,
    ports: &[(Sensor, String)],
    timeout: Duration,
    mut interrupted: impl FnMut() -> bool,
    mut each: impl FnMut(&RawMessage),
) -> Result<StartupReport, StartupError> {
    let start = Instant::now();
    let mut messages = 0;
    let ready = |m: &Monitor| {
        ports
            .iter()
            .all(|(s, _)| m.valid(*s).is_some_and(|v| v >= min_valid(*s)))
    };
    while !ready(monitor) {
        if interrupted() {
            return Err(StartupError::Interrupted);
        }
        let left = timeout.saturating_sub(start.elapsed());
        if left.is_zero() {
            let failures = ports
                .iter()
                .filter(|(s, _)| monitor.valid(*s).is_none_or(|v| v < min_valid(*s)))
                .map(|(s, port)| SensorFailure {
                    sensor: *s,
                    port: port.clone(),
                    seen: monitor.seen(*s),
                })
                .collect();
            return Err(StartupError::NotReady {
                waited_s: start.elapsed().as_secs_f64(),
                failures,
            });
        }
        if let Some(m) = inbox.recv_timeout(left.min(Duration::from_millis(50))) {
            messages += 1;
            monitor.push(&m);
            each(&m);
        }
    }
    Ok(StartupReport {
        waited_s: start.elapsed().as_secs_f64(),
        fix: monitor.rtk.as_ref().and_then(|r| r.fix()),
        messages,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::probe::tests::{mip_attitude, mip_imu_only, sbp_gps_time, sbp_pos, vlp_packet};
    use crate::probe::LidarExpect;
    use lidarnav_core::HostTime;
    use lidarnav_record::Stream;
    use lidarnav_velodyne::{ReturnMode, MODEL_PUCK_HIRES, MODEL_VLP16};

    /// The three sensors, each sending `lidar`, `imu`, `rtk` (None: nothing) 20 times.
    fn check(
        lidar: Option<Vec<u8>>,
        imu: Option<Vec<u8>>,
        rtk: Option<Vec<u8>>,
    ) -> Result<StartupReport, StartupError> {
        let mut inbox = Inbox::new(1000);
        let feeds = [
            (inbox.feed(Stream::VlpData, "udp 0.0.0.0:2368"), lidar),
            (inbox.feed(Stream::Mip, "/dev/ttyIMU at 921600 Bd"), imu),
            (inbox.feed(Stream::Sbp, "/dev/ttyRTK at 115200 Bd"), rtk),
        ];
        for i in 0..20 {
            for (f, d) in &feeds {
                if let Some(d) = d {
                    f.push(HostTime(i), d.clone());
                }
            }
        }
        let expect = LidarExpect {
            model: MODEL_VLP16,
            return_mode: ReturnMode::Strongest,
        };
        let mut mon = Monitor::new(Some(expect), true, true, 0.25);
        let ports = vec![
            (Sensor::Lidar, "udp 0.0.0.0:2368".to_string()),
            (Sensor::Imu, "/dev/ttyIMU at 921600 Bd".to_string()),
            (Sensor::Rtk, "/dev/ttyRTK at 115200 Bd".to_string()),
        ];
        let mut seen = 0;
        let r = wait_for_sensors(
            &mut inbox,
            &mut mon,
            &ports,
            Duration::from_millis(200),
            || false,
            |_| seen += 1,
        );
        if let Ok(rep) = &r {
            assert_eq!(rep.messages, seen);
        }
        r
    }

    type Bytes = Option<Vec<u8>>;

    fn good() -> (Bytes, Bytes, Bytes) {
        (
            Some(vlp_packet(ReturnMode::Strongest, MODEL_VLP16, 10)),
            Some(mip_attitude(2, true)),
            Some(sbp_pos(4)),
        )
    }

    /// The one failure of a check, its message, and that the message names the port.
    fn only_failure(r: Result<StartupReport, StartupError>) -> (SensorFailure, String) {
        let e = r.unwrap_err();
        let text = e.to_string();
        let f = e.failures();
        assert_eq!(f.len(), 1, "{text}");
        assert!(text.contains(&f[0].port), "{text}");
        assert!(text.contains(&f[0].sensor.to_string()), "{text}");
        (f[0].clone(), text)
    }

    #[test]
    fn all_sensors_valid_passes_and_reports_the_fix() {
        let (l, i, r) = good();
        let rep = check(l, i, r).unwrap();
        assert_eq!(rep.fix, Some(FixMode::FixedRtk));
    }

    #[test]
    fn a_missing_lidar_is_named() {
        let (_, i, r) = good();
        let (f, text) = only_failure(check(None, i, r));
        assert_eq!(f.sensor, Sensor::Lidar);
        assert_eq!(f.seen, Seen::Nothing);
        assert!(
            text.contains("nothing received") && text.contains("2368"),
            "{text}"
        );
    }

    #[test]
    fn a_missing_imu_is_named() {
        let (l, _, r) = good();
        let (f, text) = only_failure(check(l, None, r));
        assert_eq!((f.sensor, f.seen), (Sensor::Imu, Seen::Nothing));
        assert!(text.contains("/dev/ttyIMU"), "{text}");
    }

    #[test]
    fn a_missing_rtk_is_named() {
        let (l, i, _) = good();
        let (f, _) = only_failure(check(l, i, None));
        assert_eq!((f.sensor, f.seen), (Sensor::Rtk, Seen::Nothing));
    }

    #[test]
    fn a_vlp16_of_the_wrong_model_fails() {
        let (_, i, r) = good();
        let l = Some(vlp_packet(ReturnMode::Strongest, MODEL_PUCK_HIRES, 10));
        let (f, text) = only_failure(check(l, i, r));
        assert_eq!(
            f.seen,
            Seen::WrongModel {
                found: MODEL_PUCK_HIRES,
                expected: MODEL_VLP16
            }
        );
        assert!(text.contains("wrong model"), "{text}");
    }

    #[test]
    fn a_vlp16_in_the_wrong_return_mode_fails() {
        let (_, i, r) = good();
        let l = Some(vlp_packet(ReturnMode::Dual, MODEL_VLP16, 10));
        let (f, text) = only_failure(check(l, i, r));
        assert!(matches!(
            f.seen,
            Seen::WrongReturnMode {
                found: ReturnMode::Dual,
                ..
            }
        ));
        assert!(text.contains("wrong return mode"), "{text}");
    }

    #[test]
    fn an_imu_whose_filter_is_not_running_fails() {
        let (l, _, r) = good();
        let (f, text) = only_failure(check(l, Some(mip_attitude(1, false)), r));
        assert_eq!(
            f.seen,
            Seen::FilterNotRunning {
                state: Some(1),
                attitude_packets: 20
            }
        );
        assert!(text.contains("filter not running") && text.contains("initialisation"));
        // raw IMU data only, no filter packets
        let (l, _, r) = good();
        let (f, _) = only_failure(check(l, Some(mip_imu_only()), r));
        assert_eq!(f.seen, Seen::NoAttitude { packets: 20 });
    }

    #[test]
    fn an_sbp_stream_without_a_position_fails() {
        let (l, i, _) = good();
        let (f, text) = only_failure(check(l, i, Some(sbp_gps_time())));
        assert_eq!(f.seen, Seen::NoPosition { frames: 20 });
        assert!(text.contains("no position"), "{text}");
    }

    #[test]
    fn garbage_bytes_are_said_to_be_garbage() {
        let (l, i, _) = good();
        let (f, text) = only_failure(check(l, i, Some(vec![0xAA; 64])));
        assert!(
            matches!(f.seen, Seen::Garbage { bytes: 1280, .. }),
            "{text}"
        );
    }
}
