//! Encoders: the bytes a VLP-16 sends, for the simulator and for tests.
use crate::packet::{
    ReturnMode, BLOCKS, BLOCK_FLAG, BLOCK_SIZE, CHANNELS_PER_BLOCK, DATA_PACKET_SIZE,
    MICROS_PER_HOUR, POSITION_PACKET_SIZE,
};
use crate::position::{PpsStatus, NMEA_LEN, NMEA_OFFSET, PPS_OFFSET, TOH_OFFSET};
use thiserror::Error;

/// Largest range a data packet can carry, metres (65535 × 2 mm).
pub const MAX_ENCODABLE_RANGE_M: f64 = 65535.0 * 0.002;

/// One echo to encode: range in metres (0 = no return) and reflectivity.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EncodeChannel {
    pub distance_m: f64,
    pub reflectivity: u8,
}

/// One block to encode: its azimuth in degrees and 32 channels (two firing sequences of
/// lasers 0–15, as the sensor orders them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EncodeBlock {
    pub azimuth_deg: f64,
    pub channels: [EncodeChannel; CHANNELS_PER_BLOCK],
}

impl EncodeBlock {
    /// A block whose 32 channels all have the same range and reflectivity.
    pub fn uniform(azimuth_deg: f64, distance_m: f64, reflectivity: u8) -> Self {
        EncodeBlock {
            azimuth_deg,
            channels: [EncodeChannel {
                distance_m,
                reflectivity,
            }; CHANNELS_PER_BLOCK],
        }
    }
}

/// Input that cannot be encoded.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum EncodeError {
    #[error("block {block}: azimuth {azimuth_deg}° is not in [0, 360)")]
    BadAzimuth { block: usize, azimuth_deg: f64 },
    #[error("block {block} channel {channel}: range {distance_m} m is not in [0, {MAX_ENCODABLE_RANGE_M}]")]
    BadRange {
        block: usize,
        channel: usize,
        distance_m: f64,
    },
    #[error("timestamp {0} µs past the hour is not below 3.6e9")]
    BadTimestamp(u32),
    #[error(
        "NMEA sentence is {len} bytes, at most {NMEA_LEN} fit; or it holds a NUL/non-ASCII byte"
    )]
    BadNmea { len: usize },
}

/// Builds a data packet. Azimuths are rounded to 0.01° (359.996° rounds to 0°), ranges to 2 mm.
/// In dual mode pass the last echoes in the even blocks and the strongest in the odd ones,
/// with equal azimuths in each pair (as the sensor does).
pub fn encode_data_packet(
    blocks: &[EncodeBlock; BLOCKS],
    toh_us: u32,
    mode: ReturnMode,
    model: u8,
) -> Result<[u8; DATA_PACKET_SIZE], EncodeError> {
    if toh_us >= MICROS_PER_HOUR {
        return Err(EncodeError::BadTimestamp(toh_us));
    }
    let mut out = [0u8; DATA_PACKET_SIZE];
    for (b, blk) in blocks.iter().enumerate() {
        if !(blk.azimuth_deg >= 0.0 && blk.azimuth_deg < 360.0) {
            return Err(EncodeError::BadAzimuth {
                block: b,
                azimuth_deg: blk.azimuth_deg,
            });
        }
        let az = ((blk.azimuth_deg * 100.0).round() as u32 % 36000) as u16;
        let o = b * BLOCK_SIZE;
        out[o..o + 2].copy_from_slice(&BLOCK_FLAG);
        out[o + 2..o + 4].copy_from_slice(&az.to_le_bytes());
        for (c, ch) in blk.channels.iter().enumerate() {
            if !(ch.distance_m >= 0.0 && ch.distance_m <= MAX_ENCODABLE_RANGE_M) {
                return Err(EncodeError::BadRange {
                    block: b,
                    channel: c,
                    distance_m: ch.distance_m,
                });
            }
            let raw = (ch.distance_m / 0.002).round() as u16;
            let p = o + 4 + 3 * c;
            out[p..p + 2].copy_from_slice(&raw.to_le_bytes());
            out[p + 2] = ch.reflectivity;
        }
    }
    out[1200..1204].copy_from_slice(&toh_us.to_le_bytes());
    out[1204] = mode.byte();
    out[1205] = model;
    Ok(out)
}

/// Builds a position packet: timestamp, PPS status and an NMEA sentence (e.g. from
/// [`crate::Gprmc::to_sentence`]; `\r\n` is appended as the sensor does). Other bytes are 0.
pub fn encode_position_packet(
    toh_us: u32,
    pps: PpsStatus,
    nmea: &str,
) -> Result<[u8; POSITION_PACKET_SIZE], EncodeError> {
    if toh_us >= MICROS_PER_HOUR {
        return Err(EncodeError::BadTimestamp(toh_us));
    }
    let body = nmea.trim_end_matches(['\r', '\n']);
    let len = body.len() + 2;
    if len > NMEA_LEN || !body.bytes().all(|b| b.is_ascii() && b != 0) {
        return Err(EncodeError::BadNmea { len });
    }
    let mut out = [0u8; POSITION_PACKET_SIZE];
    out[TOH_OFFSET..TOH_OFFSET + 4].copy_from_slice(&toh_us.to_le_bytes());
    out[PPS_OFFSET] = pps as u8;
    out[NMEA_OFFSET..NMEA_OFFSET + body.len()].copy_from_slice(body.as_bytes());
    out[NMEA_OFFSET + body.len()] = b'\r';
    out[NMEA_OFFSET + body.len() + 1] = b'\n';
    Ok(out)
}
