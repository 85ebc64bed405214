//! VLP-16 data packets: layout constants, factory bytes, and the decoder into points.
//!
//! Layout of the 1206-byte UDP payload (VLP-16 user manual, ch. 9):
//! 12 blocks of 100 bytes — flag `FF EE`, azimuth u16 LE in 0.01°, 32 × (distance u16 LE in
//! 2 mm, reflectivity u8) = two firing sequences of 16 lasers — then the timestamp u32 LE in µs
//! past the top of the hour (offset 1200), the return-mode byte (1204) and the model byte (1205).
//!
//! # Azimuth interpolation rule
//! Only the first firing of each block carries an azimuth. A firing `t` µs after the block's
//! first firing is given `azimuth(block) + rate · t`, where `rate` is the *measured* rotation
//! rate: the mean of the azimuth steps between consecutive distinct blocks of this packet that
//! are plausible for a spinning VLP-16 (0 ≤ step ≤ [`MAX_PLAUSIBLE_STEP_CDEG`] per 110.592 µs;
//! steps are taken modulo 360°, so the 359.99° → 0° wrap is an ordinary step). Steps across a
//! field-of-view gap (the sensor skips firings outside its configured FOV, so consecutive blocks
//! jump) or backwards are excluded; when no step of the packet is plausible, the last measured
//! rate (from previous packets) is used, and before any, the nominal rate of 600 rpm.
//! velodyne-decoder instead divides the azimuth difference between the packet's first and last
//! block by their time difference, which includes any gap and so inflates the rate there.
use crate::calib::{Calibration, VLP16_LASERS};
use lidarnav_core::ReturnType;
use thiserror::Error;

/// Size of a data packet (UDP payload), bytes.
pub const DATA_PACKET_SIZE: usize = 1206;
/// Size of a position packet (UDP payload), bytes.
pub const POSITION_PACKET_SIZE: usize = 512;
/// Default UDP destination port of data packets.
pub const DATA_PORT: u16 = 2368;
/// Default UDP destination port of position packets.
pub const POSITION_PORT: u16 = 8308;
/// Blocks per data packet.
pub const BLOCKS: usize = 12;
/// Channels (distance/reflectivity pairs) per block: two firing sequences of 16 lasers.
pub const CHANNELS_PER_BLOCK: usize = 32;
/// Bytes per block.
pub const BLOCK_SIZE: usize = 100;
/// Block flag bytes `FF EE` (read as u16 LE: 0xEEFF).
pub const BLOCK_FLAG: [u8; 2] = [0xFF, 0xEE];
/// One firing sequence (16 firings + recharge), µs.
pub const FIRING_SEQUENCE_US: f64 = 55.296;
/// Time between two lasers of a firing sequence, µs.
pub const LASER_FIRING_US: f64 = 2.304;
/// Microseconds in an hour: timestamps are below this.
pub const MICROS_PER_HOUR: u32 = 3_600_000_000;
/// Largest plausible azimuth step between consecutive blocks (two firing sequences,
/// 110.592 µs), in 0.01°: 1200 rpm (the VLP-16's maximum) gives 79.6; 25 % margin.
pub const MAX_PLAUSIBLE_STEP_CDEG: f64 = 100.0;
/// Nominal rate used before any rate was measured: 600 rpm, in 0.01° per µs.
pub const NOMINAL_RATE_CDEG_PER_US: f64 = 36000.0 * 10.0 / 1e6;

/// The return-mode factory byte (offset 1204).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[repr(u8)]
pub enum ReturnMode {
    Strongest = 0x37,
    Last = 0x38,
    Dual = 0x39,
}

impl ReturnMode {
    pub fn from_byte(b: u8) -> Option<Self> {
        match b {
            0x37 => Some(ReturnMode::Strongest),
            0x38 => Some(ReturnMode::Last),
            0x39 => Some(ReturnMode::Dual),
            _ => None,
        }
    }
    pub fn byte(self) -> u8 {
        self as u8
    }
}

/// Model byte of a VLP-16 (offset 1205).
pub const MODEL_VLP16: u8 = 0x22;
/// Model byte of a VLP-16 Hi-Res (Puck Hi-Res): the same packet layout, other elevations.
pub const MODEL_PUCK_HIRES: u8 = 0x24;

/// A data packet that cannot be decoded. [`PacketError::kind`] names it for `SkipStats`.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum PacketError {
    #[error("data packet has {len} bytes, a VLP-16 data packet has {DATA_PACKET_SIZE}")]
    BadLength { len: usize },
    #[error("block {block} (offset {offset}): flag bytes {found:02X?}, expected FF EE")]
    BadBlockFlag {
        block: usize,
        offset: usize,
        found: [u8; 2],
    },
    #[error("block {block}: azimuth {azimuth} (0.01°) is not below 36000")]
    BadAzimuth { block: usize, azimuth: u16 },
    #[error("timestamp {toh_us} µs past the hour is not below 3.6e9")]
    BadTimestamp { toh_us: u32 },
    #[error("return-mode byte 0x{0:02X} at offset 1204 is none of 0x37/0x38/0x39")]
    BadReturnMode(u8),
    #[error(
        "model byte 0x{found:02X} at offset 1205, configured model byte is 0x{expected:02X} \
         (set DecoderConfig::allow_model_mismatch to decode anyway)"
    )]
    ModelMismatch { found: u8, expected: u8 },
    #[error("dual-return packet: blocks {even} and {} have azimuths {a} and {b}, they must be equal", even + 1)]
    DualAzimuthMismatch { even: usize, a: u16, b: u16 },
}

impl PacketError {
    /// Short stable identifier for [`lidarnav_core::SkipStats`].
    pub fn kind(&self) -> &'static str {
        match self {
            PacketError::BadLength { .. } => "bad_length",
            PacketError::BadBlockFlag { .. } => "bad_block_flag",
            PacketError::BadAzimuth { .. } => "bad_azimuth",
            PacketError::BadTimestamp { .. } => "bad_timestamp",
            PacketError::BadReturnMode(_) => "bad_return_mode",
            PacketError::ModelMismatch { .. } => "model_mismatch",
            PacketError::DualAzimuthMismatch { .. } => "dual_azimuth_mismatch",
        }
    }
}

/// One decoded return.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Point {
    /// Metres in the sensor frame: x forward, y left, z up.
    pub x: f32,
    pub y: f32,
    pub z: f32,
    /// Corrected range, metres.
    pub distance: f32,
    /// Azimuth of the firing in degrees, [0, 360), clockwise seen from above (the sensor's own
    /// convention; the point's direction is `−(azimuth − rot_correction)` about +z).
    pub azimuth: f32,
    /// Sensor time of the firing, seconds: `hour_start + (toh_µs + firing offset)·1e-6`, where
    /// `hour_start` is what the caller passed (0 gives seconds past the top of the hour).
    pub time: f64,
    /// Calibrated reflectivity.
    pub intensity: u8,
    /// Rank of the laser by elevation (0 = lowest).
    pub ring: u8,
    /// Laser id (0–15), the channel's position in the firing sequence.
    pub laser_id: u8,
    pub return_type: ReturnType,
}

impl Point {
    /// As the workspace's common point type (time as decoded: sensor time).
    pub fn to_cloud_point(&self) -> lidarnav_core::CloudPoint {
        lidarnav_core::CloudPoint {
            x: self.x,
            y: self.y,
            z: self.z,
            intensity: self.intensity,
            ring: self.ring,
            return_type: self.return_type,
            time: self.time,
        }
    }
}

/// What one packet held, besides its points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PacketInfo {
    /// Microseconds past the top of the hour (of the first firing).
    pub toh_us: u32,
    pub return_mode: ReturnMode,
    pub model: u8,
    /// Points appended to the output.
    pub points: usize,
    /// Firings without any echo (raw distance 0): counted, not errors.
    pub no_return: usize,
    /// Echoes outside `[min_range, max_range]`.
    pub out_of_range: usize,
    /// Rotation rate used for interpolation, degrees per second.
    pub rate_deg_per_s: f64,
    /// Whether the rate came from this packet's own block steps (false: carried over).
    pub rate_measured: bool,
}

/// A laser firing without any echo (raw distance 0 in every return of the firing): the
/// sensor saw nothing along the beam within its range — evidence of free space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoReturn {
    /// Unit direction of the beam in the sensor frame (x forward, y left, z up).
    pub dir: [f32; 3],
    /// Laser id (0–15) and its rank by elevation.
    pub laser_id: u8,
    pub ring: u8,
    /// Elevation of the beam, radians.
    pub elevation: f32,
}

/// Decoder settings.
#[derive(Clone, Debug, PartialEq)]
pub struct DecoderConfig {
    pub calibration: Calibration,
    /// Model byte the packets must carry (default [`MODEL_VLP16`]).
    pub model: u8,
    /// Decode packets whose model byte disagrees with `model` (real firmware sometimes sends
    /// a wrong one); [`PacketInfo::model`] still reports the byte found.
    pub allow_model_mismatch: bool,
    /// Echoes nearer than this (metres) are dropped and counted in `out_of_range`.
    pub min_range: f32,
    /// Echoes farther than this (metres) are dropped and counted in `out_of_range`.
    pub max_range: f32,
}

impl Default for DecoderConfig {
    fn default() -> Self {
        DecoderConfig {
            calibration: Calibration::vlp16_default(),
            model: MODEL_VLP16,
            allow_model_mismatch: false,
            min_range: 0.1,
            max_range: 200.0,
        }
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct ChanTable {
    dcos: f32,
    dsin: f32,
    az_off_deg: f32,
    t_s: f64,
}

/// What all echoes of one firing share.
struct Firing {
    laser_id: usize,
    azimuth: f32,
    time: f64,
}

impl Firing {
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn point(
        &self,
        x: f32,
        y: f32,
        z: f32,
        distance: f32,
        intensity: u8,
        ring: u8,
        rt: ReturnType,
    ) -> Point {
        Point {
            x,
            y,
            z,
            distance,
            azimuth: self.azimuth,
            time: self.time,
            intensity,
            ring,
            laser_id: self.laser_id as u8,
            return_type: rt,
        }
    }
}

#[derive(Clone, Copy, Debug)]
struct LaserTable {
    cos_el: f32,
    sin_el: f32,
    vert_offset: f32,
    ring: u8,
}

/// Decodes VLP-16 data packets into points; keeps the last measured rotation rate.
///
/// ```
/// use lidarnav_velodyne::{Decoder, DecoderConfig, encode_data_packet, EncodeBlock, ReturnMode, MODEL_VLP16};
/// let blocks: [EncodeBlock; 12] = std::array::from_fn(|i| EncodeBlock::uniform(i as f64 * 0.4, 10.0, 50));
/// let bytes = encode_data_packet(&blocks, 1_000, ReturnMode::Strongest, MODEL_VLP16).unwrap();
/// let mut dec = Decoder::new(DecoderConfig::default());
/// let mut points = Vec::new();
/// let info = dec.decode(&bytes, 0.0, &mut points).unwrap();
/// assert_eq!(info.points, 384);
/// ```
#[derive(Clone, Debug)]
pub struct Decoder {
    config: DecoderConfig,
    lasers: [LaserTable; VLP16_LASERS],
    advanced: bool,
    /// Firing offsets within a block (µs), by channel 0..32.
    firing_us: [f64; CHANNELS_PER_BLOCK],
    last_rate_cdeg_per_us: Option<f64>,
}

impl Decoder {
    pub fn new(config: DecoderConfig) -> Self {
        let rings = config.calibration.rings();
        let lasers = std::array::from_fn(|i| {
            let l = &config.calibration.lasers[i];
            LaserTable {
                cos_el: l.vert_correction.cos() as f32,
                sin_el: l.vert_correction.sin() as f32,
                vert_offset: l.vert_offset_correction as f32,
                ring: rings[i],
            }
        });
        let firing_us = std::array::from_fn(|ch| {
            (ch / VLP16_LASERS) as f64 * FIRING_SEQUENCE_US
                + (ch % VLP16_LASERS) as f64 * LASER_FIRING_US
        });
        let advanced = config.calibration.is_advanced();
        Decoder {
            config,
            lasers,
            advanced,
            firing_us,
            last_rate_cdeg_per_us: None,
        }
    }

    pub fn config(&self) -> &DecoderConfig {
        &self.config
    }

    /// Forgets the measured rotation rate (e.g. at a new recording).
    pub fn reset(&mut self) {
        self.last_rate_cdeg_per_us = None;
    }

    /// Checks a packet without decoding points: length, block flags, azimuths, timestamp,
    /// factory bytes, and in dual mode equal azimuths of each block pair.
    pub fn validate(&self, payload: &[u8]) -> Result<(ReturnMode, u8, u32), PacketError> {
        validate_packet(payload, self.config.model, self.config.allow_model_mismatch)
    }

    /// Decodes one data packet (UDP payload), appending its points to `out` (which is never
    /// cleared; reuse it across packets). On error nothing is appended.
    ///
    /// `hour_start` (seconds) is added to every point's time: pass the Unix time of the top of
    /// the hour from [`crate::TimeResolver`], or 0.0 for seconds past the top of the hour.
    pub fn decode(
        &mut self,
        payload: &[u8],
        hour_start: f64,
        out: &mut Vec<Point>,
    ) -> Result<PacketInfo, PacketError> {
        let (mode, model, toh_us) = self.validate(payload)?;
        let dual = mode == ReturnMode::Dual;
        let az = |b: usize| {
            u16::from_le_bytes([payload[b * BLOCK_SIZE + 2], payload[b * BLOCK_SIZE + 3]])
        };
        // distinct azimuth columns: every block, or every block pair in dual mode
        let step_blocks = if dual { 2 } else { 1 };
        let mut sum = 0.0;
        let mut n = 0u32;
        let mut b = 0;
        while b + step_blocks < BLOCKS {
            let d = (az(b + step_blocks) as i32 - az(b) as i32).rem_euclid(36000) as f64;
            if d <= MAX_PLAUSIBLE_STEP_CDEG {
                sum += d;
                n += 1;
            }
            b += step_blocks;
        }
        let block_time_us = 2.0 * FIRING_SEQUENCE_US;
        let (rate, measured) = if n > 0 {
            let r = sum / n as f64 / block_time_us;
            self.last_rate_cdeg_per_us = Some(r);
            (r, true)
        } else {
            (
                self.last_rate_cdeg_per_us
                    .unwrap_or(NOMINAL_RATE_CDEG_PER_US),
                false,
            )
        };

        // per-channel azimuth offsets and their sin/cos, shared by all blocks of the packet
        let mut chan = [ChanTable::default(); CHANNELS_PER_BLOCK];
        for (ch, c) in chan.iter_mut().enumerate() {
            let laser = &self.config.calibration.lasers[ch % VLP16_LASERS];
            let off_cdeg = rate * self.firing_us[ch];
            // the beam direction angle is (azimuth − rot_correction)
            let (s, co) = ((off_cdeg * 0.01).to_radians() - laser.rot_correction).sin_cos();
            *c = ChanTable {
                dcos: co as f32,
                dsin: s as f32,
                az_off_deg: (off_cdeg * 0.01) as f32,
                t_s: self.firing_us[ch] * 1e-6,
            };
        }

        let start_len = out.len();
        out.reserve(BLOCKS * CHANNELS_PER_BLOCK);
        let mut no_return = 0usize;
        let mut out_of_range = 0usize;
        let base_time = hour_start + toh_us as f64 * 1e-6;
        let res = self.config.calibration.distance_resolution as f32;
        let (min_r, max_r) = (self.config.min_range, self.config.max_range);
        let single_type = if mode == ReturnMode::Last {
            ReturnType::Last
        } else {
            ReturnType::Strongest
        };

        if !dual && !self.advanced {
            // the common case, kept tight: single return, simple calibration
            for blk in 0..BLOCKS {
                let block_az = az(blk);
                let (sa, ca) = ((block_az as f64) * 0.01).to_radians().sin_cos();
                let (sa, ca) = (sa as f32, ca as f32);
                let az_deg = block_az as f32 * 0.01;
                let col_time = base_time + blk as f64 * block_time_us * 1e-6;
                let o = blk * BLOCK_SIZE + 4;
                let data = &payload[o..o + 3 * CHANNELS_PER_BLOCK];
                for (ch, (m, c)) in data.chunks_exact(3).zip(chan.iter()).enumerate() {
                    let raw = u16::from_le_bytes([m[0], m[1]]);
                    if raw == 0 {
                        no_return += 1;
                        continue;
                    }
                    let dist = raw as f32 * res;
                    if !(dist >= min_r && dist <= max_r) {
                        out_of_range += 1;
                        continue;
                    }
                    let laser_id = ch & (VLP16_LASERS - 1);
                    let l = &self.lasers[laser_id];
                    let cos_phi = ca * c.dcos - sa * c.dsin;
                    let sin_phi = sa * c.dcos + ca * c.dsin;
                    let mut azimuth = az_deg + c.az_off_deg;
                    if azimuth >= 360.0 {
                        azimuth -= 360.0;
                    }
                    let xy = dist * l.cos_el;
                    out.push(Point {
                        x: xy * cos_phi,
                        y: -xy * sin_phi,
                        z: dist * l.sin_el + l.vert_offset,
                        distance: dist,
                        azimuth,
                        time: col_time + c.t_s,
                        intensity: m[2],
                        ring: l.ring,
                        laser_id: laser_id as u8,
                        return_type: single_type,
                    });
                }
            }
            return Ok(PacketInfo {
                toh_us,
                return_mode: mode,
                model,
                points: out.len() - start_len,
                no_return,
                out_of_range,
                rate_deg_per_s: rate * 0.01 * 1e6,
                rate_measured: measured,
            });
        }

        let columns = if dual { BLOCKS / 2 } else { BLOCKS };
        for col in 0..columns {
            let blk = if dual { 2 * col } else { col };
            let block_az = az(blk);
            let (sa, ca) = ((block_az as f64) * 0.01).to_radians().sin_cos();
            let (sa, ca) = (sa as f32, ca as f32);
            let az_deg = block_az as f32 * 0.01;
            let col_time = base_time + col as f64 * block_time_us * 1e-6;
            let o = blk * BLOCK_SIZE + 4;
            let data = &payload[o..o + 3 * CHANNELS_PER_BLOCK];
            // the strongest block of a dual pair (block 2k+1); unused in single-return mode
            let other = if dual {
                &payload[o + BLOCK_SIZE..o + BLOCK_SIZE + 3 * CHANNELS_PER_BLOCK]
            } else {
                data
            };
            for (ch, ((m, m2), c)) in data
                .chunks_exact(3)
                .zip(other.chunks_exact(3))
                .zip(chan.iter())
                .enumerate()
            {
                let laser_id = ch & (VLP16_LASERS - 1);
                let raw_a = u16::from_le_bytes([m[0], m[1]]);
                let (raw_b, refl_b) = if dual {
                    (u16::from_le_bytes([m2[0], m2[1]]), m2[2])
                } else {
                    (0, 0)
                };
                if raw_a == 0 && raw_b == 0 {
                    no_return += 1;
                    continue;
                }
                let cos_phi = ca * c.dcos - sa * c.dsin;
                let sin_phi = sa * c.dcos + ca * c.dsin;
                let mut azimuth = az_deg + c.az_off_deg;
                if azimuth >= 360.0 {
                    azimuth -= 360.0;
                }
                let geo = Firing {
                    laser_id,
                    azimuth,
                    time: col_time + c.t_s,
                };
                // in dual mode, block 2k holds the last echo, block 2k+1 the strongest
                let (first, second) = if !dual {
                    ((raw_a, m[2], single_type), None)
                } else if raw_a == raw_b {
                    ((raw_b, refl_b, ReturnType::Both), None)
                } else if raw_a == 0 {
                    ((raw_b, refl_b, ReturnType::Strongest), None)
                } else if raw_b == 0 {
                    ((raw_a, m[2], ReturnType::Last), None)
                } else {
                    (
                        (raw_a, m[2], ReturnType::Last),
                        Some((raw_b, refl_b, ReturnType::Strongest)),
                    )
                };
                for (raw, refl, rt) in std::iter::once(first).chain(second) {
                    let dist = raw as f32 * res;
                    if self.advanced {
                        match self.advanced_point(laser_id, raw, dist, refl, cos_phi, sin_phi) {
                            Some((x, y, z, d, i)) => {
                                out.push(geo.point(x, y, z, d, i, self.lasers[laser_id].ring, rt))
                            }
                            None => out_of_range += 1,
                        }
                        continue;
                    }
                    if !(dist >= min_r && dist <= max_r) {
                        out_of_range += 1;
                        continue;
                    }
                    let l = &self.lasers[laser_id];
                    let xy = dist * l.cos_el;
                    out.push(geo.point(
                        xy * cos_phi,
                        -xy * sin_phi,
                        dist * l.sin_el + l.vert_offset,
                        dist,
                        refl,
                        l.ring,
                        rt,
                    ));
                }
            }
        }
        Ok(PacketInfo {
            toh_us,
            return_mode: mode,
            model,
            points: out.len() - start_len,
            no_return,
            out_of_range,
            rate_deg_per_s: rate * 0.01 * 1e6,
            rate_measured: measured,
        })
    }

    /// The firings of one data packet that saw no echo (see [`NoReturn`]), of every
    /// `every`-th azimuth column (1 = all), appended to `out`; returns how many. The beam's
    /// azimuth is its column's plus the firing's offset at the last rotation rate measured by
    /// [`Decoder::decode`] (nominal 10 Hz before any). On error nothing is appended.
    pub fn no_returns(
        &self,
        payload: &[u8],
        every: usize,
        out: &mut Vec<NoReturn>,
    ) -> Result<usize, PacketError> {
        let (mode, _, _) = self.validate(payload)?;
        let dual = mode == ReturnMode::Dual;
        let step = if dual { 2 } else { 1 };
        let rate = self
            .last_rate_cdeg_per_us
            .unwrap_or(NOMINAL_RATE_CDEG_PER_US);
        let start = out.len();
        let columns = BLOCKS / step;
        for col in (0..columns).step_by(every.max(1)) {
            let blk = col * step;
            let o = blk * BLOCK_SIZE;
            let block_az = u16::from_le_bytes([payload[o + 2], payload[o + 3]]);
            let data = &payload[o + 4..o + 4 + 3 * CHANNELS_PER_BLOCK];
            for (ch, m) in data.chunks_exact(3).enumerate() {
                if u16::from_le_bytes([m[0], m[1]]) != 0 {
                    continue;
                }
                if dual {
                    let m2 = &payload[o + BLOCK_SIZE + 4 + 3 * ch..o + BLOCK_SIZE + 6 + 3 * ch];
                    if u16::from_le_bytes([m2[0], m2[1]]) != 0 {
                        continue;
                    }
                }
                let laser_id = ch & (VLP16_LASERS - 1);
                let cal = &self.config.calibration.lasers[laser_id];
                let l = &self.lasers[laser_id];
                let az_deg = (f64::from(block_az) + rate * self.firing_us[ch]) * 0.01;
                let (s, c) = (az_deg.to_radians() - cal.rot_correction).sin_cos();
                out.push(NoReturn {
                    dir: [l.cos_el * c as f32, -l.cos_el * s as f32, l.sin_el],
                    laser_id: laser_id as u8,
                    ring: l.ring,
                    elevation: cal.vert_correction as f32,
                });
            }
        }
        Ok(out.len() - start)
    }

    /// [`Decoder::decode`] for pipelines: a bad packet is counted in `skips` under
    /// [`PacketError::kind`] at `position` (e.g. the packet index) and gives `None`.
    pub fn decode_or_skip(
        &mut self,
        payload: &[u8],
        hour_start: f64,
        out: &mut Vec<Point>,
        skips: &mut lidarnav_core::SkipStats,
        position: u64,
    ) -> Option<PacketInfo> {
        match self.decode(payload, hour_start, out) {
            Ok(info) => Some(info),
            Err(e) => {
                skips.record(e.kind(), position, e.to_string());
                None
            }
        }
    }

    /// VeloView / HDL-64E-manual formula with distance, two-point, offset and intensity
    /// corrections. Returns `None` when the corrected range is outside the configured limits.
    fn advanced_point(
        &self,
        laser_id: usize,
        raw: u16,
        dist: f32,
        refl: u8,
        cos_phi: f32,
        sin_phi: f32,
    ) -> Option<(f32, f32, f32, f32, u8)> {
        let c = &self.config.calibration.lasers[laser_id];
        let l = &self.lasers[laser_id];
        let dc = c.dist_correction as f32;
        let corrected = dist + dc;
        if !(corrected >= self.config.min_range && corrected <= self.config.max_range) {
            return None;
        }
        // two-point correction: linear between the near point (2.40 m, 1.93 m) and the far
        // point (25.04 m), as the HDL-64E S3 manual describes
        let (mut dcx, mut dcy, mut dcz) = (dc, dc, dc);
        let has_two_point = c.dist_correction_x != 0.0 || c.dist_correction_y != 0.0;
        const FAR: f32 = 25.04;
        if has_two_point && dist < FAR {
            let xy = corrected * l.cos_el;
            // in the manual's frame (x right, y forward): x = xy·sin φ, y = xy·cos φ
            let xx = (xy * sin_phi).abs();
            let yy = (xy * cos_phi).abs();
            let kx = (xx - 2.40) / (FAR - 2.40);
            let ky = (yy - 1.93) / (FAR - 1.93);
            dcx = kx * dc + (1.0 - kx) * c.dist_correction_x as f32;
            dcy = ky * dc + (1.0 - ky) * c.dist_correction_y as f32;
            dcz = (dcx + dcy) / 2.0;
        }
        let h = c.horiz_offset_correction as f32;
        // manual frame: x right, y forward, z up
        let mx = (dist + dcx) * l.cos_el * sin_phi - h * cos_phi;
        let my = (dist + dcy) * l.cos_el * cos_phi + h * sin_phi;
        let mz = (dist + dcz) * l.sin_el + l.vert_offset;
        let mut intensity = refl as f32;
        if c.focal_slope != 0.0 || c.focal_distance != 0.0 {
            let fd = (1.0 - c.focal_distance as f32 / 131.0).powi(2);
            let rd = (1.0 - raw as f32 / 65535.0).powi(2);
            intensity += 256.0 * c.focal_slope as f32 * (fd - rd).abs();
        }
        let intensity = intensity.clamp(c.min_intensity as f32, c.max_intensity as f32) as u8;
        // to x forward, y left
        Some((my, -mx, mz, corrected, intensity))
    }
}

/// Validates a data packet; returns (return mode, model byte, µs past the hour).
pub fn validate_packet(
    payload: &[u8],
    expected_model: u8,
    allow_model_mismatch: bool,
) -> Result<(ReturnMode, u8, u32), PacketError> {
    if payload.len() != DATA_PACKET_SIZE {
        return Err(PacketError::BadLength { len: payload.len() });
    }
    let mode_b = payload[1204];
    let model = payload[1205];
    let mode = ReturnMode::from_byte(mode_b).ok_or(PacketError::BadReturnMode(mode_b))?;
    if model != expected_model && !allow_model_mismatch {
        return Err(PacketError::ModelMismatch {
            found: model,
            expected: expected_model,
        });
    }
    let toh_us = u32::from_le_bytes([payload[1200], payload[1201], payload[1202], payload[1203]]);
    if toh_us >= MICROS_PER_HOUR {
        return Err(PacketError::BadTimestamp { toh_us });
    }
    for b in 0..BLOCKS {
        let o = b * BLOCK_SIZE;
        if payload[o..o + 2] != BLOCK_FLAG {
            return Err(PacketError::BadBlockFlag {
                block: b,
                offset: o,
                found: [payload[o], payload[o + 1]],
            });
        }
        let azimuth = u16::from_le_bytes([payload[o + 2], payload[o + 3]]);
        if azimuth >= 36000 {
            return Err(PacketError::BadAzimuth { block: b, azimuth });
        }
    }
    if mode == ReturnMode::Dual {
        for even in (0..BLOCKS).step_by(2) {
            let a = u16::from_le_bytes([payload[even * 100 + 2], payload[even * 100 + 3]]);
            let b = u16::from_le_bytes([payload[even * 100 + 102], payload[even * 100 + 103]]);
            if a != b {
                return Err(PacketError::DualAzimuthMismatch { even, a, b });
            }
        }
    }
    Ok((mode, model, toh_us))
}

/// Reads the timestamp (µs past the hour) of a data packet without validating it.
pub fn packet_toh_us(payload: &[u8]) -> Option<u32> {
    let b = payload.get(1200..1204)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}
