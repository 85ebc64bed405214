//! Velodyne VLP-16 wire format: data and position packets, calibration, pcap/pcapng, UDP.
//!
//! - [`Decoder::decode`]: one data packet (1206-byte UDP payload) → [`Point`]s appended to a
//!   reusable `Vec` (sensor frame x forward, y left, z up).
//! - [`RevolutionAssembler`]: streaming packets → complete [`Revolution`]s.
//! - [`decode_position_packet`], [`Gprmc`]: position packets and their NMEA sentence;
//!   [`TimeResolver`]: the hour of the µs-past-the-hour stamps (GPS, else host clock).
//! - [`encode_data_packet`], [`encode_position_packet`]: the bytes a sensor sends.
//! - [`Calibration`]: VLP-16 defaults and VeloView XML files.
//! - [`PcapReader`]: pcap/pcapng → UDP [`Datagram`]s; [`UdpSource`]: the live sockets.
//!
//! Bad input never panics and never yields a point: a packet is decoded whole or is an error
//! ([`PacketError`], with [`PacketError::kind`] for `SkipStats`).
pub mod calib;
pub mod encode;
pub mod packet;
pub mod pcap;
pub mod position;
pub mod scan;
pub mod time;
pub mod udp;

pub use calib::{Calibration, CalibrationError, LaserCalibration, VLP16_LASERS};
pub use encode::{
    encode_data_packet, encode_position_packet, EncodeBlock, EncodeChannel, EncodeError,
    MAX_ENCODABLE_RANGE_M,
};
/// Re-exported: the return type of every [`Point`].
pub use lidarnav_core::ReturnType;
pub use packet::{
    packet_toh_us, validate_packet, Decoder, DecoderConfig, NoReturn, PacketError, PacketInfo,
    Point, ReturnMode, DATA_PACKET_SIZE, DATA_PORT, MODEL_PUCK_HIRES, MODEL_VLP16,
    POSITION_PACKET_SIZE, POSITION_PORT,
};
pub use pcap::{Datagram, PcapError, PcapReader};
pub use position::{
    decode_position_packet, nmea_checksum, Gprmc, NmeaError, PositionError, PositionPacket,
    PpsStatus, UtcDateTime,
};
pub use scan::{Revolution, RevolutionAssembler};
pub use time::{TimeResolver, TimeSource};
pub use udp::{UdpConfig, UdpError, UdpSource};
