//! Wire-format adapters: VLP-16 UDP payloads, MIP serial bytes and SBP serial bytes straight
//! into a [`Georeferencer`]. This is the API the live pipeline and the autonomy loop call per
//! LiDAR packet and per serial read.
use crate::pipeline::{GeorefSummary, Georeferencer, Settings};
use crate::records::{AttitudeSample, LidarPoint, RtkPosition, RtkSample};
use crate::GeorefError;
use lidarnav_core::{CloudPoint, FixMode, HostTime, Llh, SkipStats};
use lidarnav_mip::{MipParser, MipRecord};
use lidarnav_sbp::{SbpParser, SbpRecord};
use lidarnav_velodyne::{Decoder, DecoderConfig};

/// Seconds in a GPS week.
const WEEK_S: f64 = 604_800.0;

/// A [`Georeferencer`] with the decoders of the rover's three streams in front of it.
pub struct WireGeoreferencer {
    core: Georeferencer,
    vlp: Decoder,
    vlp_points: Vec<lidarnav_velodyne::Point>,
    points: Vec<LidarPoint>,
    mip: MipParser,
    sbp: SbpParser,
    week: Option<u16>,
    decode_skips: SkipStats,
    packets: u64,
}

impl WireGeoreferencer {
    pub fn new(settings: &Settings) -> Result<Self, GeorefError> {
        Self::with_decoder(settings, DecoderConfig::default())
    }

    /// With a specific VLP-16 decoder configuration (calibration, range limits).
    pub fn with_decoder(settings: &Settings, dec: DecoderConfig) -> Result<Self, GeorefError> {
        Ok(WireGeoreferencer {
            core: Georeferencer::new(settings)?,
            vlp: Decoder::new(dec),
            vlp_points: Vec::with_capacity(384),
            points: Vec::with_capacity(384),
            mip: MipParser::new(),
            sbp: SbpParser::new(),
            week: None,
            decode_skips: SkipStats::new(),
            packets: 0,
        })
    }

    /// The georeferencer behind the decoders.
    pub fn core(&self) -> &Georeferencer {
        &self.core
    }

    pub fn core_mut(&mut self) -> &mut Georeferencer {
        &mut self.core
    }

    /// One VLP-16 data packet (UDP payload on port 2368) received at `host`.
    pub fn push_lidar_packet(&mut self, host: HostTime, payload: &[u8], out: &mut Vec<CloudPoint>) {
        self.packets += 1;
        self.vlp_points.clear();
        match self.vlp.decode(payload, 0.0, &mut self.vlp_points) {
            Ok(info) => {
                self.points.clear();
                self.points
                    .extend(self.vlp_points.iter().map(|p| LidarPoint {
                        xyz: [p.x, p.y, p.z],
                        intensity: p.intensity,
                        ring: p.ring,
                        return_type: p.return_type,
                        time_s: p.time,
                    }));
                let stamp = f64::from(info.toh_us) * 1e-6;
                self.core.push_lidar(host, stamp, &self.points, out);
            }
            Err(e) => {
                self.decode_skips
                    .record(e.kind(), self.packets - 1, format!("VLP-16 packet: {e}"));
            }
        }
    }

    /// Bytes read from the IMU's serial port at `host`.
    pub fn push_imu_bytes(&mut self, host: HostTime, bytes: &[u8], out: &mut Vec<CloudPoint>) {
        self.mip.push(bytes);
        while let Some(p) = self.mip.next_packet() {
            match &p.record {
                MipRecord::Imu(s) => {
                    if let Some(ts) = s.gps().filter(|t| t.flags != 0) {
                        self.core.push_imu_time(host, ts.gps_seconds(), out);
                    }
                }
                MipRecord::Attitude(a) => {
                    let (Some(ts), Some([r, pch, y])) = (a.gps(), a.valid_rpy()) else {
                        self.decode_skips.record(
                            "attitude_without_time_or_valid_euler",
                            p.offset,
                            "filter packet lacks a GPS time stamp or valid Euler angles",
                        );
                        continue;
                    };
                    let s = AttitudeSample::from_ned_euler(ts.gps_seconds(), r, pch, y);
                    self.core.push_attitude(host, &s, out);
                }
                MipRecord::Other { .. } => {}
            }
        }
    }

    fn gps_seconds(&self, host: HostTime, tow_ms: u32) -> Option<f64> {
        let tow = f64::from(tow_ms) * 1e-3;
        if let Some(w) = self.week {
            return Some(f64::from(w) * WEEK_S + tow);
        }
        // no GPS_TIME message yet: the week that puts the time nearest the IMU's GPS clock
        let now = self.core.gps_time_at(host)?;
        let w = ((now - tow) / WEEK_S).round();
        Some(w * WEEK_S + tow)
    }

    /// Bytes read from the RTK receiver's serial port at `host`. Baselines (cm-accurate,
    /// relative to the base) are used for fixed and float RTK; absolute positions only for the
    /// other fix modes (so the points they bracket are dropped, or used with `allow_non_rtk`).
    pub fn push_gnss_bytes(&mut self, host: HostTime, bytes: &[u8], out: &mut Vec<CloudPoint>) {
        self.sbp.push(bytes);
        while let Some(m) = self.sbp.next_message() {
            match m.record {
                SbpRecord::GpsTime(t) if t.is_valid() => self.week = Some(t.week),
                SbpRecord::BaselineNed(b) => {
                    let Some(gps) = self.gps_seconds(host, b.tow_ms) else {
                        self.core.record_skip(
                            "rtk_before_gps_clock",
                            m.offset,
                            "no GPS week known yet",
                        );
                        continue;
                    };
                    let r = RtkSample {
                        gps_time_s: gps,
                        position: RtkPosition::BaselineNed([b.n_m, b.e_m, b.d_m]),
                        fix: b.fix,
                    };
                    self.core.push_rtk(host, &r, out);
                }
                SbpRecord::PosLlh(p) => {
                    if matches!(p.fix, FixMode::FixedRtk | FixMode::FloatRtk) {
                        // the epoch's baseline carries it
                        continue;
                    }
                    let Some(gps) = self.gps_seconds(host, p.tow_ms) else {
                        continue;
                    };
                    let r = RtkSample {
                        gps_time_s: gps,
                        position: RtkPosition::Llh(Llh::new(p.lat_deg, p.lon_deg, p.height_m)),
                        fix: p.fix,
                    };
                    self.core.push_rtk(host, &r, out);
                }
                _ => {}
            }
        }
    }

    /// End of all streams: flushes the parsers and the georeferencer.
    pub fn finish(&mut self, out: &mut Vec<CloudPoint>) {
        self.core.finish(out);
    }

    /// The georeferencer's summary, with the decoders' skips added to `records_skipped`.
    pub fn summary(&self) -> GeorefSummary {
        let mut s = self.core.summary();
        s.records_skipped.merge(&self.decode_skips);
        let mut mip = self.mip.skips();
        mip.counts = mip
            .counts
            .into_iter()
            .map(|(k, v)| (format!("mip_{k}"), v))
            .collect();
        s.records_skipped.merge(&mip);
        let mut sbp = self.sbp.skips();
        sbp.counts = sbp
            .counts
            .into_iter()
            .map(|(k, v)| (format!("sbp_{k}"), v))
            .collect();
        s.records_skipped.merge(&sbp);
        s
    }
}
