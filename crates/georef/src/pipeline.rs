//! The streaming georeferencer: records in, georeferenced points out.
use crate::config::{BaseConfig, GeorefConfig, OriginMode, TimeBase};
use crate::error::GeorefError;
use crate::interp::{lerp, Slerp};
use crate::misalign::{MisalignmentEstimate, MisalignmentEstimator};
use crate::records::{AttitudeSample, LidarPoint, RtkPosition, RtkSample};
use lidarnav_core::{
    geodesy::ned_to_enu, CloudPoint, DQuat, DVec3, EnuFrame, FixMode, HostTime, Llh, Mounts,
    SkipStats,
};
use lidarnav_sync::{ClockEvent, ClockReport, ClockSync, SyncConfig};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};

/// Everything the georeferencer needs to know about the rover.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Settings {
    pub mounts: Mounts,
    pub base: BaseConfig,
    pub sync: SyncConfig,
    pub georef: GeorefConfig,
}

impl Settings {
    pub fn validate(&self) -> Result<(), GeorefError> {
        self.sync.validate()?;
        self.base.validate()?;
        self.georef.validate()?;
        let m = &self.mounts;
        let finite = m.lidar.xyz.iter().chain(&m.lidar.rpy_deg).chain(&m.imu.xyz);
        if !finite
            .chain(&m.imu.rpy_deg)
            .chain(&m.antenna_xyz)
            .all(|v| v.is_finite())
        {
            return Err(GeorefError::config("mounts", "every value must be finite"));
        }
        Ok(())
    }
}

/// How the misalignment applied to the output was obtained.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MisalignmentReport {
    /// The value from the configuration, degrees.
    pub configured_deg: Option<f64>,
    /// The running estimate (also when a value is configured and `estimate` is off, as a check).
    pub estimate: Option<MisalignmentEstimate>,
    /// The value applied to the points, degrees (`None`: none yet, points were dropped).
    pub applied_deg: Option<f64>,
    /// `configured` or `estimated`.
    pub source: String,
    /// The configured value disagrees with a converged estimate by more than 3σ + 0.5°.
    pub disagrees: bool,
}

/// What was kept and dropped, and why.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GeorefSummary {
    pub lidar_packets: u64,
    pub points_in: u64,
    pub points_out: u64,
    /// Of `points_out`, those placed with an extrapolated RTK position
    /// (`georef.max_rtk_extrapolation_ms`).
    #[serde(default)]
    pub points_extrapolated: u64,
    /// Points still waiting for records (0 after [`Georeferencer::finish`]).
    pub points_pending: u64,
    /// Dropped points by reason. `points_in == points_out + dropped.total() + points_pending`.
    pub dropped: SkipStats,
    /// Refused IMU/RTK records and LiDAR packets by reason.
    pub records_skipped: SkipStats,
    pub imu_samples: u64,
    /// RTK records by fix mode (every record, used or not).
    pub rtk_by_mode: BTreeMap<String, u64>,
    pub clocks: Vec<ClockReport>,
    pub clock_events: Vec<ClockEvent>,
    pub misalignment: MisalignmentReport,
    /// Description of the output frame.
    pub frame: String,
    /// Output bounds (min, max), m.
    pub bounds: Option<([f64; 3], [f64; 3])>,
    /// First and last output point times (in the output time base), s.
    pub time_span: Option<(f64, f64)>,
}

#[derive(Clone, Copy, Debug)]
struct Imu {
    t: i64,
    /// Measured attitude of the body in ENU (before the misalignment correction).
    q_body: DQuat,
}

#[derive(Clone, Copy, Debug)]
struct Rtk {
    t: i64,
    p: DVec3,
    fix: FixMode,
}

#[derive(Clone, Copy, Debug)]
struct Pending {
    t: i64,
    /// In the body frame, minus the lever arm (so `p_enu = p_antenna + R_body · this`).
    v: DVec3,
    intensity: u8,
    ring: u8,
    return_type: lidarnav_core::ReturnType,
}

#[derive(Clone, Copy, Debug)]
struct ImuBracket {
    t0: i64,
    t1: i64,
    inv_dt: f64,
    slerp: Slerp,
}

#[derive(Clone, Copy, Debug)]
struct RtkBracket {
    t0: i64,
    t1: i64,
    inv_dt: f64,
    p0: DVec3,
    p1: DVec3,
    /// `t1` lies beyond the last position: the last two positions extended at constant
    /// velocity (valid until the next position arrives).
    extrapolated: bool,
}

/// How many recent RTK positions the extrapolation's line is fitted to.
const EXTRAPOLATION_FIXES: usize = 4;

enum Locate<T> {
    Ready(T),
    Wait,
    Drop(&'static str),
}

/// The output frame and how RTK positions map into it.
#[derive(Clone, Debug)]
enum Frame {
    /// ENU at the base; `base` known or not.
    Base { base: Option<EnuFrame> },
    /// ENU at the first fix; `None` until the first fix.
    FirstFix {
        base: Option<EnuFrame>,
        origin: Option<FirstOrigin>,
    },
}

#[derive(Clone, Debug)]
enum FirstOrigin {
    /// A geodetic frame at the first fix.
    Geodetic(EnuFrame),
    /// No geodetic reference: axes of the base's ENU, origin at the first baseline.
    Offset(DVec3),
}

impl Frame {
    fn describe(&self) -> String {
        match self {
            Frame::Base { base: Some(b) } => format!(
                "ENU at the base station {:.8}° {:.8}° {:.3} m (WGS-84)",
                b.origin.lat_deg, b.origin.lon_deg, b.origin.height_m
            ),
            Frame::Base { base: None } => {
                "ENU at the base station (base position not configured: not georeferenced)".into()
            }
            Frame::FirstFix {
                origin: Some(FirstOrigin::Geodetic(f)),
                ..
            } => format!(
                "ENU at the first fix {:.8}° {:.8}° {:.3} m (WGS-84)",
                f.origin.lat_deg, f.origin.lon_deg, f.origin.height_m
            ),
            Frame::FirstFix {
                origin: Some(FirstOrigin::Offset(_)),
                ..
            } => "ENU axes of the base station, origin at the first fix (not georeferenced)".into(),
            Frame::FirstFix { origin: None, .. } => "ENU at the first fix (no fix yet)".into(),
        }
    }

    /// The geodetic origin of the output frame, when there is one.
    fn origin(&self) -> Option<Llh> {
        match self {
            Frame::Base { base: Some(b) } => Some(b.origin),
            Frame::FirstFix {
                origin: Some(FirstOrigin::Geodetic(f)),
                ..
            } => Some(f.origin),
            _ => None,
        }
    }

    /// The antenna position in the output frame, or why not.
    fn map(&mut self, pos: &RtkPosition) -> Result<DVec3, &'static str> {
        match self {
            Frame::Base { base } => match (pos, base) {
                (RtkPosition::BaselineNed(b), _) => Ok(DVec3::from_array(ned_to_enu(*b))),
                (RtkPosition::Llh(l), Some(f)) => Ok(DVec3::from_array(f.to_enu(l))),
                (RtkPosition::Llh(_), None) => Err("llh_without_base"),
            },
            Frame::FirstFix { base, origin } => {
                if origin.is_none() {
                    *origin = Some(match (pos, base.as_ref()) {
                        (RtkPosition::Llh(l), _) => FirstOrigin::Geodetic(EnuFrame::new(*l)),
                        (RtkPosition::BaselineNed(b), Some(f)) => {
                            FirstOrigin::Geodetic(EnuFrame::new(f.to_llh(ned_to_enu(*b))))
                        }
                        (RtkPosition::BaselineNed(b), None) => {
                            FirstOrigin::Offset(DVec3::from_array(ned_to_enu(*b)))
                        }
                    });
                }
                match (origin.as_ref(), pos, base.as_ref()) {
                    (Some(FirstOrigin::Geodetic(o)), RtkPosition::Llh(l), _) => {
                        Ok(DVec3::from_array(o.to_enu(l)))
                    }
                    (Some(FirstOrigin::Geodetic(o)), RtkPosition::BaselineNed(b), Some(f)) => {
                        Ok(DVec3::from_array(o.to_enu(&f.to_llh(ned_to_enu(*b)))))
                    }
                    (Some(FirstOrigin::Offset(o)), RtkPosition::BaselineNed(b), _) => {
                        Ok(DVec3::from_array(ned_to_enu(*b)) - *o)
                    }
                    _ => Err("mixed_position_kinds"),
                }
            }
        }
    }
}

fn fix_reason(f: FixMode) -> &'static str {
    match f {
        FixMode::FixedRtk => "fixed_rtk",
        FixMode::FloatRtk => "float_rtk",
        FixMode::Spp => "spp",
        FixMode::Dgnss => "dgnss",
        FixMode::Sbas => "sbas",
        FixMode::DeadReckoning => "dead_reckoning",
        FixMode::Invalid => "no_fix",
    }
}

/// How many recent LiDAR packet stamps are remembered to recognise duplicates.
const DUP_WINDOW: usize = 64;

/// The streaming georeferencer. Feed it records in arrival order (host receive times should be
/// non-decreasing per stream; small reordering and duplicates are handled); it emits every point
/// as soon as the IMU and RTK records that bracket it have arrived, and drops (and counts) the
/// points that cannot be placed correctly. Memory is bounded by the latency buffer.
#[derive(Clone, Debug)]
pub struct Georeferencer {
    cfg: GeorefConfig,
    lidar_clock: ClockSync,
    gps_clock: ClockSync,
    rtk_min_latency_ns: i64,
    rtk_max_latency_ns: i64,
    /// body ← lidar
    q_body_lidar: DQuat,
    t_body_lidar_minus_lever: DVec3,
    /// imu → body attitude correction: q_enu_body = q_enu_imu · q_imu_body
    q_imu_body: DQuat,
    lever: DVec3,
    min_range2: f32,
    max_imu_gap: i64,
    max_rtk_gap: i64,
    max_rtk_extrapolation: i64,
    max_latency: i64,
    frame: Frame,
    imu: VecDeque<Imu>,
    rtk: VecDeque<Rtk>,
    /// RTK records not yet given to the misalignment estimator.
    rtk_unfed: VecDeque<Rtk>,
    pending: VecDeque<Pending>,
    recent_stamps: VecDeque<i64>,
    watermark: i64,
    last_emitted: i64,
    imu_cache: Option<ImuBracket>,
    /// `imu_cache`'s slerp with `q_fix` applied, keyed by the bracket's times (reset when
    /// `q_fix` changes).
    fixed_cache: Option<(i64, i64, Slerp)>,
    rtk_cache: Option<RtkBracket>,
    /// Consecutive drops of one kind not yet added to the summary.
    drop_run: Option<(&'static str, u64)>,
    estimator: Option<MisalignmentEstimator>,
    /// The applied heading correction: R_true = q_fix · R_imu.
    q_fix: Option<DQuat>,
    applied_deg: Option<f64>,
    summary: GeorefSummary,
    bounds: Option<([f64; 3], [f64; 3])>,
    time_span: Option<(f64, f64)>,
}

impl Georeferencer {
    pub fn new(settings: &Settings) -> Result<Self, GeorefError> {
        settings.validate()?;
        let g = &settings.georef;
        let lidar_pose = settings.mounts.lidar.pose();
        let imu_pose = settings.mounts.imu.pose();
        let lever = DVec3::from_array(settings.mounts.antenna_xyz);
        let base = settings.base.llh.map(EnuFrame::new);
        let frame = match settings.base.origin {
            OriginMode::Base => Frame::Base { base },
            OriginMode::FirstFix => Frame::FirstFix { base, origin: None },
        };
        let configured = g.misalignment.heading_deg;
        // A configured value is applied unless estimation is asked for; the estimator always
        // runs (as a check on a configured value).
        let (q_fix, applied_deg) = match (g.misalignment.estimating(), configured) {
            (false, Some(h)) => (Some(DQuat::from_rotation_z(h.to_radians())), Some(h)),
            _ => (None, None),
        };
        let ms = |v: f64| (v * 1e6).round() as i64;
        let summary = GeorefSummary {
            frame: frame.describe(),
            misalignment: MisalignmentReport {
                configured_deg: configured,
                source: if q_fix.is_some() {
                    "configured".into()
                } else {
                    "estimated".into()
                },
                applied_deg,
                ..Default::default()
            },
            ..Default::default()
        };
        Ok(Georeferencer {
            cfg: g.clone(),
            lidar_clock: ClockSync::new("lidar", settings.sync.lidar_clock()),
            gps_clock: ClockSync::new("gps (imu)", settings.sync.imu_clock()),
            rtk_min_latency_ns: -ms(settings.sync.jitter_tolerance_ms),
            rtk_max_latency_ns: ms(settings.sync.rtk_max_latency_ms),
            q_body_lidar: lidar_pose.rotation,
            t_body_lidar_minus_lever: lidar_pose.translation - lever,
            q_imu_body: imu_pose.rotation.inverse(),
            lever,
            min_range2: (g.min_range_m * g.min_range_m) as f32,
            max_imu_gap: ms(g.max_imu_gap_ms),
            max_rtk_gap: ms(g.max_rtk_gap_ms),
            max_rtk_extrapolation: ms(g.max_rtk_extrapolation_ms),
            max_latency: ms(g.max_latency_ms),
            frame,
            imu: VecDeque::new(),
            rtk: VecDeque::new(),
            rtk_unfed: VecDeque::new(),
            pending: VecDeque::new(),
            recent_stamps: VecDeque::with_capacity(DUP_WINDOW),
            watermark: i64::MIN,
            last_emitted: i64::MIN,
            imu_cache: None,
            fixed_cache: None,
            rtk_cache: None,
            drop_run: None,
            estimator: Some(MisalignmentEstimator::new(g.misalignment.clone())),
            q_fix,
            applied_deg,
            summary,
            bounds: None,
            time_span: None,
        })
    }

    /// The geodetic origin of the output frame, when the output is georeferenced.
    pub fn origin(&self) -> Option<Llh> {
        self.frame.origin()
    }

    /// Sets the misalignment to apply (e.g. the estimate of a first pass over a recording) and
    /// stops estimating.
    pub fn set_misalignment_deg(&mut self, heading_deg: f64) {
        self.fixed_cache = None;
        self.q_fix = Some(DQuat::from_rotation_z(heading_deg.to_radians()));
        self.applied_deg = Some(heading_deg);
        self.summary.misalignment.source = "estimated (previous pass)".into();
        self.summary.misalignment.applied_deg = Some(heading_deg);
    }

    fn advance(&mut self, host: HostTime) {
        self.watermark = self.watermark.max(host.0);
    }

    /// One LiDAR packet: its host receive time, its own stamp (s, LiDAR clock) and its points.
    /// Georeferenced points that became ready are appended to `out`.
    pub fn push_lidar(
        &mut self,
        host: HostTime,
        packet_time_s: f64,
        points: &[LidarPoint],
        out: &mut Vec<CloudPoint>,
    ) {
        self.advance(host);
        self.summary.lidar_packets += 1;
        let n = points.len() as u64;
        self.summary.points_in += n;
        let synced = match self.lidar_clock.push(host, packet_time_s) {
            Ok(s) => s,
            Err(e) => {
                self.summary.dropped.add(e.kind(), n);
                self.summary.records_skipped.record(
                    "lidar_packet_clock",
                    self.summary.lidar_packets - 1,
                    format!("packet stamp {packet_time_s} s: {e}"),
                );
                self.collect_events();
                self.process(out);
                return;
            }
        };
        self.collect_events();
        let stamp = synced.host.0;
        if self.recent_stamps.contains(&stamp) {
            self.summary.dropped.add("duplicate_packet", n);
            self.summary.records_skipped.record(
                "duplicate_packet",
                self.summary.lidar_packets - 1,
                format!("packet stamp {packet_time_s} s seen before"),
            );
            self.process(out);
            return;
        }
        if self.recent_stamps.len() == DUP_WINDOW {
            self.recent_stamps.pop_front();
        }
        self.recent_stamps.push_back(stamp);
        for p in points {
            let v = [p.xyz[0], p.xyz[1], p.xyz[2]];
            if !v.iter().all(|c| c.is_finite()) {
                self.summary.dropped.add("bad_point", 1);
                continue;
            }
            if v[0] * v[0] + v[1] * v[1] + v[2] * v[2] < self.min_range2 {
                self.summary.dropped.add("min_range", 1);
                continue;
            }
            if !p.time_s.is_finite() {
                self.summary.dropped.add("bad_sensor_time", 1);
                continue;
            }
            let t = synced.host_of(p.time_s).0;
            let body = self.q_body_lidar * DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
                + self.t_body_lidar_minus_lever;
            self.pending.push_back(Pending {
                t,
                v: body,
                intensity: p.intensity,
                ring: p.ring,
                return_type: p.return_type,
            });
        }
        self.process(out);
    }

    /// One attitude record of the IMU.
    pub fn push_attitude(&mut self, host: HostTime, a: &AttitudeSample, out: &mut Vec<CloudPoint>) {
        self.advance(host);
        let q = a.q_enu_imu;
        if !(q.is_finite() && (q.length() - 1.0).abs() < 1e-3) {
            self.summary.records_skipped.record(
                "bad_attitude",
                self.summary.imu_samples,
                "not a unit quaternion",
            );
            self.process(out);
            return;
        }
        let t = match self.gps_clock.push(host, a.gps_time_s) {
            Ok(s) => s.host.0,
            Err(e) => {
                self.summary.records_skipped.record(
                    e.kind(),
                    self.summary.imu_samples,
                    format!("attitude at GPS time {} s: {e}", a.gps_time_s),
                );
                self.collect_events();
                self.process(out);
                return;
            }
        };
        self.collect_events();
        self.summary.imu_samples += 1;
        let rec = Imu {
            t,
            q_body: (q.normalize() * self.q_imu_body).normalize(),
        };
        match self.imu.back() {
            Some(last) if last.t >= t => {
                let i = self.imu.partition_point(|s| s.t < t);
                if self.imu.get(i).is_some_and(|s| s.t == t) {
                    self.summary.records_skipped.record(
                        "duplicate_imu",
                        self.summary.imu_samples,
                        format!("GPS time {} s", a.gps_time_s),
                    );
                } else if t <= self.last_emitted {
                    self.summary.records_skipped.record(
                        "late_imu",
                        self.summary.imu_samples,
                        "arrived after points beyond it were emitted",
                    );
                } else {
                    self.imu.insert(i, rec);
                    self.imu_cache = None;
                }
            }
            _ => self.imu.push_back(rec),
        }
        self.process(out);
    }

    /// One RTK solution.
    pub fn push_rtk(&mut self, host: HostTime, r: &RtkSample, out: &mut Vec<CloudPoint>) {
        self.advance(host);
        *self
            .summary
            .rtk_by_mode
            .entry(fix_reason(r.fix).to_string())
            .or_insert(0) += 1;
        let n = self.summary.rtk_by_mode.values().sum::<u64>();
        let Some(HostTime(t)) = self.gps_clock.convert(r.gps_time_s, host) else {
            self.summary.records_skipped.record(
                "rtk_before_gps_clock",
                n,
                "no trusted GPS clock (from the IMU) yet",
            );
            self.process(out);
            return;
        };
        let latency = host.0 - t;
        if latency < self.rtk_min_latency_ns || latency > self.rtk_max_latency_ns {
            self.summary.records_skipped.record(
                "rtk_time_inconsistent",
                n,
                format!(
                    "GPS time {} s arrives {:.3} s after its stamp",
                    r.gps_time_s,
                    latency as f64 * 1e-9
                ),
            );
            self.process(out);
            return;
        }
        let valid = match r.position {
            RtkPosition::BaselineNed(b) => b.iter().all(|v| v.is_finite() && v.abs() < 1e7),
            RtkPosition::Llh(l) => {
                l.lat_deg.abs() <= 90.0 && l.lon_deg.abs() <= 180.0 && l.height_m.abs() < 1e5
            }
        };
        if !valid || r.fix == FixMode::Invalid {
            self.summary
                .records_skipped
                .record("rtk_no_position", n, "no valid position");
            self.process(out);
            return;
        }
        if !self.fix_allowed(r.fix) && self.frame.origin().is_none() {
            // do not let a float fix define the first-fix origin
            if matches!(self.frame, Frame::FirstFix { origin: None, .. }) {
                self.push_rtk_record(Rtk {
                    t,
                    p: DVec3::NAN,
                    fix: r.fix,
                });
                self.process(out);
                return;
            }
        }
        let p = match self.frame.map(&r.position) {
            Ok(p) => p,
            Err(kind) => {
                self.summary.records_skipped.record(
                    kind,
                    n,
                    "position cannot be placed in the output frame",
                );
                // keep the epoch, so the points it brackets are dropped rather than bridged
                self.push_rtk_record(Rtk {
                    t,
                    p: DVec3::NAN,
                    fix: r.fix,
                });
                self.process(out);
                return;
            }
        };
        self.summary.frame = self.frame.describe();
        self.push_rtk_record(Rtk { t, p, fix: r.fix });
        self.process(out);
    }

    fn push_rtk_record(&mut self, rec: Rtk) {
        let t = rec.t;
        match self.rtk.back() {
            Some(last) if last.t >= t => {
                let i = self.rtk.partition_point(|s| s.t < t);
                if self.rtk.get(i).is_some_and(|s| s.t == t) {
                    self.summary.records_skipped.record(
                        "duplicate_rtk",
                        0,
                        "same GPS time seen before",
                    );
                    return;
                } else if t <= self.last_emitted {
                    self.summary.records_skipped.record(
                        "late_rtk",
                        0,
                        "arrived after points beyond it were emitted",
                    );
                    return;
                }
                self.rtk.insert(i, rec);
                self.rtk_cache = None;
            }
            _ => {
                self.rtk.push_back(rec);
                if self.rtk_cache.is_some_and(|c| c.extrapolated) {
                    self.rtk_cache = None;
                }
            }
        }
        if self.estimator.is_some() && rec.fix.is_fixed_rtk() {
            self.rtk_unfed.push_back(rec);
        }
    }

    fn fix_allowed(&self, f: FixMode) -> bool {
        match f {
            FixMode::FixedRtk => true,
            FixMode::FloatRtk => self.cfg.allow_float,
            FixMode::Invalid => false,
            _ => self.cfg.allow_non_rtk,
        }
    }

    fn collect_events(&mut self) {
        for c in [&mut self.lidar_clock, &mut self.gps_clock] {
            let ev = c.drain_events();
            if self.summary.clock_events.len() < 100 {
                self.summary.clock_events.extend(ev);
            }
        }
    }

    fn locate_imu(&self, t: i64) -> Locate<ImuBracket> {
        if let Some(c) = self.imu_cache {
            if t >= c.t0 && t <= c.t1 {
                return Locate::Ready(c);
            }
        }
        let i = self.imu.partition_point(|s| s.t <= t);
        if i == self.imu.len() {
            // no record after the point (yet)
            if self.watermark - t > self.max_latency {
                return Locate::Drop(if self.imu.is_empty() {
                    "no_imu"
                } else {
                    "imu_gap"
                });
            }
            return Locate::Wait;
        }
        if i == 0 {
            return Locate::Drop("no_imu");
        }
        let (a, b) = (self.imu[i - 1], self.imu[i]);
        if b.t - a.t > self.max_imu_gap {
            return Locate::Drop("imu_gap");
        }
        Locate::Ready(ImuBracket {
            t0: a.t,
            t1: b.t,
            inv_dt: 1.0 / (b.t - a.t) as f64,
            slerp: Slerp::new(a.q_body, b.q_body),
        })
    }

    fn locate_rtk(&self, t: i64) -> Locate<RtkBracket> {
        if let Some(c) = self.rtk_cache {
            if t >= c.t0 && t <= c.t1 {
                return Locate::Ready(c);
            }
        }
        let i = self.rtk.partition_point(|s| s.t <= t);
        if i == self.rtk.len() {
            if let Some(b) = self.extrapolation(t) {
                return Locate::Ready(b);
            }
            if self.watermark - t > self.max_latency {
                return Locate::Drop(if self.rtk.is_empty() {
                    "no_rtk"
                } else {
                    "rtk_gap"
                });
            }
            return Locate::Wait;
        }
        if i == 0 {
            return Locate::Drop("no_rtk");
        }
        let (a, b) = (self.rtk[i - 1], self.rtk[i]);
        if b.t - a.t > self.max_rtk_gap {
            return Locate::Drop("rtk_gap");
        }
        for s in [a, b] {
            if !self.fix_allowed(s.fix) {
                return Locate::Drop(fix_reason(s.fix));
            }
        }
        if !(a.p.is_finite() && b.p.is_finite()) {
            return Locate::Drop("rtk_unplaceable");
        }
        Locate::Ready(RtkBracket {
            t0: a.t,
            t1: b.t,
            inv_dt: 1.0 / (b.t - a.t) as f64,
            p0: a.p,
            p1: b.p,
            extrapolated: false,
        })
    }

    /// The recent positions extended to `t` (after the last one) at constant velocity, when
    /// extrapolation is on and `t` is within its limit: a least-squares line through the last
    /// [`EXTRAPOLATION_FIXES`] usable positions (at least two, each within `max_rtk_gap` of the
    /// next), evaluated from the last one's time on. The line, not the last two positions alone:
    /// their difference doubles the receiver's white noise.
    fn extrapolation(&self, t: i64) -> Option<RtkBracket> {
        let b = *self.rtk.back()?;
        if self.max_rtk_extrapolation <= 0 || t < b.t || t - b.t > self.max_rtk_extrapolation {
            return None;
        }
        let usable = |r: &Rtk| self.fix_allowed(r.fix) && r.p.is_finite();
        let mut n = 0usize;
        let mut next = b;
        let (mut st, mut stt) = (0.0f64, 0.0f64);
        let (mut sp, mut stp) = (DVec3::ZERO, DVec3::ZERO);
        for r in self.rtk.iter().rev().take(EXTRAPOLATION_FIXES) {
            if !usable(r) || (n > 0 && (next.t - r.t > self.max_rtk_gap || r.t >= next.t)) {
                break;
            }
            let x = (r.t - b.t) as f64 * 1e-9;
            st += x;
            stt += x * x;
            sp += r.p;
            stp += r.p * x;
            n += 1;
            next = *r;
        }
        if n < 2 {
            return None;
        }
        let nf = n as f64;
        let den = nf * stt - st * st;
        if den <= 0.0 {
            return None;
        }
        let v = (stp * nf - sp * st) / den; // m/s
        let c = (sp - v * st) / nf; // the line at the last position's time
        Some(RtkBracket {
            t0: b.t,
            t1: b.t + self.max_rtk_extrapolation,
            inv_dt: 1e-9,
            p0: c,
            p1: c + v,
            extrapolated: true,
        })
    }

    fn feed_estimator(&mut self) {
        while let Some(r) = self.rtk_unfed.front().copied() {
            let located = self.locate_imu(r.t);
            match located {
                Locate::Wait => break,
                Locate::Drop(_) => {}
                Locate::Ready(b) => {
                    let f = (r.t - b.t0) as f64 * b.inv_dt;
                    let q = b.slerp.at(f);
                    let fwd = q * DVec3::X;
                    let yaw = fwd.y.atan2(fwd.x);
                    if let Some(e) = self.estimator.as_mut() {
                        e.push(r.t as f64 * 1e-9, r.p, yaw);
                    }
                }
            }
            self.rtk_unfed.pop_front();
        }
        let Some(e) = self.estimator.as_ref() else {
            return;
        };
        let est = e.estimate();
        self.summary.misalignment.estimate = est;
        if self.q_fix.is_none() {
            if let Some(c) = e.converged() {
                self.fixed_cache = None;
                self.q_fix = Some(DQuat::from_rotation_z(c.heading_deg.to_radians()));
                self.applied_deg = Some(c.heading_deg);
                self.summary.misalignment.applied_deg = Some(c.heading_deg);
            }
        }
        if let (Some(conf), Some(c)) = (self.summary.misalignment.configured_deg, e.converged()) {
            self.summary.misalignment.disagrees =
                (conf - c.heading_deg).abs() > 3.0 * c.sigma_deg + 0.5;
        }
    }

    fn process(&mut self, out: &mut Vec<CloudPoint>) {
        if self.estimator.is_some() {
            self.feed_estimator();
        }
        let gps_time = self.cfg.time == TimeBase::Gps;
        while let Some(p) = self.pending.front().copied() {
            // fast path: the point lies in the brackets of the one before
            let (q, antenna) = match (&self.imu_cache, &self.rtk_cache, &self.fixed_cache) {
                (Some(ib), Some(rb), Some((f0, f1, sl)))
                    if ib.t0 <= p.t
                        && p.t <= ib.t1
                        && rb.t0 <= p.t
                        && p.t <= rb.t1
                        && *f0 == ib.t0
                        && *f1 == ib.t1 =>
                {
                    (
                        sl.at((p.t - ib.t0) as f64 * ib.inv_dt),
                        lerp(rb.p0, rb.p1, (p.t - rb.t0) as f64 * rb.inv_dt),
                    )
                }
                _ => match self.locate_point(p.t) {
                    Locate::Ready(v) => v,
                    Locate::Wait => break,
                    Locate::Drop(k) => {
                        self.drop_front(k);
                        continue;
                    }
                },
            };
            let pos = antenna + q * p.v;
            let time = if gps_time {
                self.gps_clock
                    .to_sensor(HostTime(p.t))
                    .unwrap_or(p.t as f64 * 1e-9)
            } else {
                p.t as f64 * 1e-9
            };
            out.push(CloudPoint {
                x: pos.x as f32,
                y: pos.y as f32,
                z: pos.z as f32,
                intensity: p.intensity,
                ring: p.ring,
                return_type: p.return_type,
                time,
            });
            self.grow_bounds(pos, time);
            self.summary.points_out += 1;
            if self.rtk_cache.is_some_and(|c| c.extrapolated) {
                self.summary.points_extrapolated += 1;
            }
            self.last_emitted = self.last_emitted.max(p.t);
            self.pending.pop_front();
        }
        self.flush_drops();
        self.prune();
    }

    /// The slow path of [`Georeferencer::process`]: finds (and caches) the brackets of a point
    /// at `t`; its corrected attitude and the antenna position.
    fn locate_point(&mut self, t: i64) -> Locate<(DQuat, DVec3)> {
        let ib = match self.locate_imu(t) {
            Locate::Ready(b) => b,
            Locate::Wait => return Locate::Wait,
            Locate::Drop(k) => return Locate::Drop(k),
        };
        self.imu_cache = Some(ib);
        let rb = match self.locate_rtk(t) {
            Locate::Ready(b) => b,
            Locate::Wait => return Locate::Wait,
            Locate::Drop(k) => return Locate::Drop(k),
        };
        self.rtk_cache = Some(rb);
        let Some(q_fix) = self.q_fix else {
            // wait while the estimate may still converge within the latency buffer
            if self.watermark - t <= self.max_latency {
                return Locate::Wait;
            }
            return Locate::Drop("misalignment_unknown");
        };
        // the bracket's slerp with the misalignment correction folded in (one quaternion
        // product less per point)
        let sl = match self.fixed_cache {
            Some((t0, t1, sl)) if t0 == ib.t0 && t1 == ib.t1 => sl,
            _ => {
                let sl = ib.slerp.premultiplied(q_fix);
                self.fixed_cache = Some((ib.t0, ib.t1, sl));
                sl
            }
        };
        Locate::Ready((
            sl.at((t - ib.t0) as f64 * ib.inv_dt),
            lerp(rb.p0, rb.p1, (t - rb.t0) as f64 * rb.inv_dt),
        ))
    }

    fn grow_bounds(&mut self, p: DVec3, time: f64) {
        let a = p.to_array();
        match &mut self.bounds {
            None => self.bounds = Some((a, a)),
            Some((lo, hi)) => {
                for i in 0..3 {
                    lo[i] = lo[i].min(a[i]);
                    hi[i] = hi[i].max(a[i]);
                }
            }
        }
        match &mut self.time_span {
            None => self.time_span = Some((time, time)),
            Some((a, b)) => {
                *a = a.min(time);
                *b = b.max(time);
            }
        }
    }

    /// Drops the oldest pending point. Consecutive drops of one kind are counted together
    /// (a string-keyed count per point was 2 % of the offline run).
    fn drop_front(&mut self, kind: &'static str) {
        match &mut self.drop_run {
            Some((k, n)) if *k == kind => *n += 1,
            _ => {
                self.flush_drops();
                self.drop_run = Some((kind, 1));
            }
        }
        self.pending.pop_front();
    }

    fn flush_drops(&mut self) {
        if let Some((k, n)) = self.drop_run.take() {
            self.summary.dropped.add(k, n);
        }
    }

    /// Forgets records no pending or future point can need (keeps one latency buffer of history
    /// for reordered packets).
    fn prune(&mut self) {
        let oldest = self
            .pending
            .front()
            .map_or(self.watermark, |p| p.t)
            .min(self.watermark)
            .saturating_sub(self.max_latency);
        while self.imu.len() > 2 && self.imu[1].t < oldest {
            self.imu.pop_front();
        }
        while self.rtk.len() > 2 && self.rtk[1].t < oldest {
            self.rtk.pop_front();
        }
    }

    /// End of the streams: places what can be placed and drops the rest (counted).
    pub fn finish(&mut self, out: &mut Vec<CloudPoint>) {
        self.watermark = i64::MAX / 2;
        if let Some(e) = self.estimator.as_mut() {
            e.close();
        }
        self.process(out);
        while !self.pending.is_empty() {
            self.drop_front("end_of_data");
        }
        self.flush_drops();
    }

    /// GPS time (s) of a host time, from the IMU's GPS clock, once it has samples.
    pub fn gps_time_at(&self, host: HostTime) -> Option<f64> {
        self.gps_clock.to_sensor(host)
    }

    /// Feeds the GPS clock with a time-stamped IMU record that carries no attitude (MIP IMU
    /// packets at the full IMU rate sharpen the offset estimate).
    pub fn push_imu_time(&mut self, host: HostTime, gps_time_s: f64, out: &mut Vec<CloudPoint>) {
        self.advance(host);
        if let Err(e) = self.gps_clock.push(host, gps_time_s) {
            self.summary.records_skipped.record(
                e.kind(),
                self.summary.imu_samples,
                format!("IMU time stamp {gps_time_s} s: {e}"),
            );
        }
        self.collect_events();
        self.process(out);
    }

    /// Counts a skipped input record (for adapters).
    pub fn record_skip(&mut self, kind: &str, position: u64, detail: impl Into<String>) {
        self.summary.records_skipped.record(kind, position, detail);
    }

    /// Counts input points dropped before they reached the georeferencer (for adapters).
    pub fn count_dropped_points(&mut self, kind: &str, n: u64) {
        self.summary.points_in += n;
        self.summary.dropped.add(kind, n);
    }

    /// The lever arm in use (antenna in the body frame), m.
    pub fn lever_arm(&self) -> DVec3 {
        self.lever
    }

    /// The misalignment estimate so far.
    pub fn misalignment_estimate(&self) -> Option<MisalignmentEstimate> {
        let mut e = self.estimator.clone()?;
        e.close();
        e.estimate()
    }

    /// The summary so far.
    pub fn summary(&self) -> GeorefSummary {
        let mut s = self.summary.clone();
        if let Some((k, n)) = self.drop_run {
            s.dropped.add(k, n);
        }
        s.points_pending = self.pending.len() as u64;
        s.clocks = vec![self.lidar_clock.report(), self.gps_clock.report()];
        s.bounds = self.bounds;
        s.time_span = self.time_span;
        s.misalignment.applied_deg = self.applied_deg;
        if let Some(e) = self.misalignment_estimate() {
            s.misalignment.estimate = Some(e);
        }
        s
    }
}

/// Why there is no live pose (see [`Georeferencer::body_pose_or_gap`]): the sensor whose data
/// is missing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoseGap {
    /// The IMU heading misalignment is not known yet (still being estimated).
    MisalignmentUnknown,
    /// No IMU attitude recent enough (the IMU is silent, or its filter stopped reporting).
    ImuSilent,
    /// The IMU's records around this time are further apart than allowed (a dropout).
    ImuGap,
    /// The RTK solution is not usable: its newest fix mode (float or worse, when not allowed).
    RtkFix(FixMode),
    /// No usable RTK position recent enough (the receiver is silent).
    RtkSilent,
    /// The usable RTK positions around this time are further apart than allowed.
    RtkGap,
}

impl PoseGap {
    /// The stable snake_case name of the gap.
    pub fn kind(&self) -> &'static str {
        match self {
            PoseGap::MisalignmentUnknown => "misalignment_unknown",
            PoseGap::ImuSilent => "imu_silent",
            PoseGap::ImuGap => "imu_gap",
            PoseGap::RtkFix(_) => "rtk_fix",
            PoseGap::RtkSilent => "rtk_silent",
            PoseGap::RtkGap => "rtk_gap",
        }
    }
}

impl std::fmt::Display for PoseGap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PoseGap::MisalignmentUnknown => f.write_str("IMU heading misalignment not known yet"),
            PoseGap::ImuSilent => f.write_str("IMU attitude stopped"),
            PoseGap::ImuGap => f.write_str("IMU attitude has a gap"),
            PoseGap::RtkFix(m) => write!(f, "RTK fix is {}", m.name()),
            PoseGap::RtkSilent => f.write_str("RTK positions stopped"),
            PoseGap::RtkGap => f.write_str("RTK positions have a gap"),
        }
    }
}

/// The live pose estimate, for the autonomy loop.
impl Georeferencer {
    /// The body frame's pose in the output frame at host time `host`: attitude slerped between
    /// the IMU records around it (or the latest one), the body origin from the antenna position
    /// interpolated between the usable RTK records around it (or extrapolated at the velocity of
    /// the last two), minus the lever arm; the misalignment correction applied.
    ///
    /// `None` when there is no usable record within `max_extrapolation_s` of `host` (IMU or RTK
    /// silent, RTK not fixed — float only when allowed — or the misalignment still unknown):
    /// the caller must then stop, not guess.
    pub fn body_pose_at(
        &self,
        host: HostTime,
        max_extrapolation_s: f64,
    ) -> Option<lidarnav_core::Pose3> {
        self.body_pose_or_gap(host, max_extrapolation_s).ok()
    }

    /// [`Georeferencer::body_pose_at`], or why there is none: which sensor's data is missing.
    pub fn body_pose_or_gap(
        &self,
        host: HostTime,
        max_extrapolation_s: f64,
    ) -> Result<lidarnav_core::Pose3, PoseGap> {
        let t = host.0;
        let max_ns = (max_extrapolation_s * 1e9) as i64;
        let q_fix = self.q_fix.ok_or(PoseGap::MisalignmentUnknown)?;
        // attitude
        let i = self.imu.partition_point(|s| s.t <= t);
        let q = if i > 0 && i < self.imu.len() {
            let (a, b) = (self.imu[i - 1], self.imu[i]);
            if b.t - a.t > self.max_imu_gap {
                return Err(PoseGap::ImuGap);
            }
            let f = (t - a.t) as f64 / (b.t - a.t).max(1) as f64;
            Slerp::new(a.q_body, b.q_body).at(f)
        } else if i > 0 {
            let a = self.imu[i - 1];
            if t - a.t > max_ns {
                return Err(PoseGap::ImuSilent);
            }
            a.q_body
        } else {
            return Err(PoseGap::ImuSilent);
        };
        let q = q_fix * q;
        // antenna position from the usable fixes
        let usable: Vec<&Rtk> = self
            .rtk
            .iter()
            .rev()
            .filter(|r| self.fix_allowed(r.fix) && r.p.is_finite())
            .take(64)
            .collect();
        let newest_fix = self.rtk.back().map(|r| r.fix);
        let unusable = |fix: Option<FixMode>| match fix {
            Some(f) if !self.fix_allowed(f) => PoseGap::RtkFix(f),
            _ => PoseGap::RtkSilent,
        };
        let j = usable
            .iter()
            .position(|r| r.t <= t)
            .ok_or(unusable(newest_fix))?;
        let a = usable[j];
        let p = if j > 0 {
            let b = usable[j - 1];
            if b.t - a.t > self.max_rtk_gap {
                return Err(PoseGap::RtkGap);
            }
            lerp(a.p, b.p, (t - a.t) as f64 / (b.t - a.t).max(1) as f64)
        } else {
            if t - a.t > max_ns {
                return Err(unusable(newest_fix));
            }
            match usable.get(1) {
                Some(o) if a.t - o.t > 0 && a.t - o.t <= self.max_rtk_gap => {
                    let v = (a.p - o.p) / ((a.t - o.t) as f64 * 1e-9);
                    a.p + v * ((t - a.t) as f64 * 1e-9)
                }
                _ => a.p,
            }
        };
        // if the newest fix is not usable (float, lost), do not extrapolate across it
        if let Some(newest) = self.rtk.back() {
            if newest.t > a.t && newest.t <= t && !self.fix_allowed(newest.fix) {
                return Err(PoseGap::RtkFix(newest.fix));
            }
        }
        Ok(lidarnav_core::Pose3::new(q, p - q * self.lever))
    }
}
