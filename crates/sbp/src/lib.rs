//! Swift Binary Protocol (Piksi) records: positions, baselines, GPS time, fix modes.
//!
//! - [`frame`]: the wire framing (preamble 0x55, little-endian header, CRC-16/XMODEM) and the
//!   streaming [`Framer`] with **byte-wise resynchronisation** (after a bad CRC the search
//!   restarts at the byte after the failed preamble; see the module docs).
//! - [`record`]: clean records ([`PosLlh`], [`BaselineNed`], [`GpsTime`], [`UtcTime`]) decoded
//!   with the official `sbp` crate's message types, in SI-ish units (degrees, metres,
//!   milliseconds of GPS week), each position and baseline mapped to a
//!   [`lidarnav_core::FixMode`]; and their encoders (byte-exact SBP frames).
//! - [`parser`]: [`SbpParser`] (push bytes, take [`SbpMessage`]s) and [`SbpReader`] over any
//!   `std::io::Read`; `parser::serial::open` with the `serial` feature.
//!
//! Both the current messages and the `*_DEP_A` ones of the original Piksi are understood; they
//! number fix modes differently (see [`record::pos_llh_fix`], [`record::baseline_ned_fix`]).
//!
//! ```
//! use lidarnav_sbp::{SbpParser, SbpRecord, PosLlh, Generation};
//! use lidarnav_core::FixMode;
//! let p = PosLlh::new(Generation::Current, 0x42, 1000, 37.4, -122.1, 10.0, 0.02, 0.05, 12,
//!                     FixMode::FixedRtk).unwrap();
//! let bytes = p.encode().unwrap();
//! let mut parser = SbpParser::new();
//! parser.push(&bytes[..5]);          // a frame split across two reads
//! assert!(parser.next_message().is_none());
//! parser.push(&bytes[5..]);
//! let m = parser.next_message().unwrap();
//! assert_eq!(m.record, SbpRecord::PosLlh(p));
//! ```
pub mod frame;
pub mod parser;
pub mod record;

pub use frame::{build_frame, crc16_xmodem, FrameRef, Framer, RawFrame};
pub use parser::{SbpMessage, SbpParser, SbpReader};
pub use record::{
    baseline_ned_fix, decode_payload, encode_raw, gps_seconds, pos_llh_fix, BaselineNed,
    EncodeError, Generation, GpsTime, PayloadError, PosLlh, SbpRecord, UtcTime,
};
