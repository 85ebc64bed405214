//! MicroStrain MIP wire format (3DM-GX4-45): framing, Fletcher-16, IMU and filter data sets.
//!
//! - [`packet`]: framing (`0x75 0x65`, descriptor set, payload length, fields, Fletcher-16) and
//!   the streaming [`Framer`] with **byte-wise resynchronisation** (after a bad checksum the
//!   search restarts at the byte after the failed `0x75`; see the module docs).
//! - [`field`]: the fields of the IMU (0x80) and estimation filter (0x82) data sets and the
//!   shared time stamps (0xD3, 0xD5, 0xD6, …) as [`MipField`]; anything else kept raw;
//!   [`encode_packet`] builds byte-exact packets from fields.
//! - [`record`]: clean per-packet records, [`ImuSample`] (accelerometer in **g**, gyro rad/s,
//!   magnetometer gauss, time stamps) and [`AttitudeSample`] (roll, pitch, yaw rad with valid
//!   flags, filter status, GPS time), with encoders.
//! - [`parser`]: [`MipParser`] (push bytes, take [`MipPacket`]s) and [`MipReader`] over any
//!   `std::io::Read`; `parser::serial::open` with the `serial` feature.
//!
//! ```
//! use lidarnav_mip::{ImuSample, MipParser, MipRecord};
//! let s = ImuSample { accel_g: Some([0.0, 0.0, -1.0]), reference_time_ns: Some(5), ..Default::default() };
//! let bytes = s.encode().unwrap();
//! let mut p = MipParser::new();
//! p.push(&[0x00, 0x75]);              // garbage, then a packet split across reads
//! p.push(&bytes);
//! let m = p.next_packet().unwrap();
//! assert_eq!(m.record, MipRecord::Imu(s));
//! assert_eq!(p.skips().count("garbage_bytes"), 2);
//! ```
pub mod field;
pub mod packet;
pub mod parser;
pub mod record;

pub use field::{
    encode_packet, gps_seconds, Euler, FilterStatus, GpsTimestamp, MipField, SECONDS_PER_WEEK,
};
pub use packet::{build_packet, fletcher16, EncodeError, FieldRef, Framer, PacketRef};
pub use parser::{MipParser, MipReader};
pub use record::{
    decode_fields, decode_packet, AttitudeSample, ImuSample, MipPacket, MipRecord, STANDARD_GRAVITY,
};
