//! MIP data fields: decoding and encoding of the fields of the IMU (0x80) and estimation filter
//! (0x82) data sets and of the shared descriptors (0xD0–0xDF, valid in every data set).
//!
//! All multi-byte values are big-endian. Field lengths are checked exactly: a known descriptor
//! with the wrong data length is not decoded (the caller counts it as `"bad_field_length"`).
use crate::packet::{finish_packet, EncodeError, FieldRef, SYNC1, SYNC2};
use serde::{Deserialize, Serialize};

/// Descriptor sets.
pub mod set {
    /// Base commands (replies appear in data streams as ACK/NACK fields).
    pub const BASE_COMMAND: u8 = 0x01;
    /// 3DM commands.
    pub const COMMAND_3DM: u8 = 0x0C;
    /// IMU / sensor data ("AHRS data" on the 3DM-GX4-45).
    pub const IMU: u8 = 0x80;
    /// GNSS data.
    pub const GNSS: u8 = 0x81;
    /// Estimation filter data.
    pub const FILTER: u8 = 0x82;
    /// System data (newer units).
    pub const SYSTEM: u8 = 0xA0;

    /// Whether a descriptor set carries data (not commands or replies).
    pub fn is_data(s: u8) -> bool {
        s >= 0x80
    }
}

/// Field descriptors.
pub mod desc {
    // IMU data set 0x80
    pub const SCALED_ACCEL: u8 = 0x04;
    pub const SCALED_GYRO: u8 = 0x05;
    pub const SCALED_MAG: u8 = 0x06;
    pub const DELTA_THETA: u8 = 0x07;
    pub const DELTA_VELOCITY: u8 = 0x08;
    pub const COMP_EULER: u8 = 0x0C;
    pub const GPS_CORRELATION_TIMESTAMP: u8 = 0x12;
    // Filter data set 0x82
    pub const FILTER_QUATERNION: u8 = 0x03;
    pub const FILTER_EULER: u8 = 0x05;
    pub const FILTER_STATUS: u8 = 0x10;
    pub const FILTER_GPS_TIMESTAMP: u8 = 0x11;
    // Shared descriptors, any data set
    pub const SHARED_EVENT_SOURCE: u8 = 0xD1;
    pub const SHARED_TICKS: u8 = 0xD2;
    pub const SHARED_GPS_TIMESTAMP: u8 = 0xD3;
    pub const SHARED_DELTA_TIME: u8 = 0xD4;
    pub const SHARED_REFERENCE_TIME: u8 = 0xD5;
    pub const SHARED_REFERENCE_TIME_DELTA: u8 = 0xD6;
    pub const SHARED_EXTERNAL_TIME: u8 = 0xD7;
    pub const SHARED_EXTERNAL_TIME_DELTA: u8 = 0xD8;

    /// Whether `d` is a shared descriptor (0xD0–0xDF).
    pub fn is_shared(d: u8) -> bool {
        (0xD0..=0xDF).contains(&d)
    }
}

/// A GPS time stamp: time of week in seconds, week number and the sensor's valid flags.
///
/// Flags: for the IMU GPS correlation timestamp (0x80/0x12) bit 0 = PPS valid, bit 1 = GPS time
/// refresh toggle, bit 2 = GPS time initialised; for the filter (0x82/0x11) and shared (0xD3)
/// time stamps bit 0 = valid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GpsTimestamp {
    pub tow_s: f64,
    pub week: u16,
    pub flags: u16,
}

/// Seconds in a GPS week.
pub const SECONDS_PER_WEEK: f64 = 604_800.0;

/// GPS seconds (since the GPS epoch 1980-01-06, no leap seconds) of a week and a time of week.
pub fn gps_seconds(week: u16, tow_s: f64) -> f64 {
    f64::from(week) * SECONDS_PER_WEEK + tow_s
}

impl GpsTimestamp {
    /// GPS seconds since the GPS epoch.
    pub fn gps_seconds(&self) -> f64 {
        gps_seconds(self.week, self.tow_s)
    }
}

/// Roll, pitch, yaw in radians (the filter's also carries valid flags; bit 0 = valid).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Euler {
    pub roll: f32,
    pub pitch: f32,
    pub yaw: f32,
    pub valid: u16,
}

/// The estimation filter's status (0x82/0x10).
///
/// `filter_state` (3DM-GX4-45): 0 startup, 1 initialisation, 2 running (solution valid),
/// 3 running (solution error).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FilterStatus {
    pub filter_state: u16,
    pub dynamics_mode: u16,
    pub status_flags: u16,
}

/// One decoded field.
///
/// Serialised adjacently tagged, `{"field": "reference_time", "value": 123}`: an internally
/// tagged form cannot hold the variants whose value is a number or an array.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "field", content = "value", rename_all = "snake_case")]
pub enum MipField {
    /// 0x80/0x04, g (standard gravity 9.80665 m/s²).
    ScaledAccel([f32; 3]),
    /// 0x80/0x05, rad/s.
    ScaledGyro([f32; 3]),
    /// 0x80/0x06, gauss.
    ScaledMag([f32; 3]),
    /// 0x80/0x07, rad.
    DeltaTheta([f32; 3]),
    /// 0x80/0x08, g·s.
    DeltaVelocity([f32; 3]),
    /// 0x80/0x0C, complementary filter roll, pitch, yaw in rad (no valid flags).
    CompEuler([f32; 3]),
    /// 0x80/0x12.
    GpsCorrelationTimestamp(GpsTimestamp),
    /// 0x82/0x03, quaternion w x y z and valid flags.
    FilterQuaternion { q: [f32; 4], valid: u16 },
    /// 0x82/0x05.
    FilterEuler(Euler),
    /// 0x82/0x10.
    FilterStatus(FilterStatus),
    /// 0x82/0x11.
    FilterGpsTimestamp(GpsTimestamp),
    /// 0xD1: id of the event trigger that produced this packet.
    EventSource(u8),
    /// 0xD2: device ticks.
    Ticks(u32),
    /// 0xD3.
    SharedGpsTimestamp(GpsTimestamp),
    /// 0xD4: seconds since the previous packet of this set.
    DeltaTime(f64),
    /// 0xD5: nanoseconds on the device's reference clock.
    ReferenceTime(u64),
    /// 0xD6: nanoseconds since the previous packet of this set.
    ReferenceTimeDelta(u64),
    /// 0xD7: external time in nanoseconds and valid flags.
    ExternalTime { ns: u64, valid: u16 },
    /// 0xD8: external time delta in nanoseconds and valid flags.
    ExternalTimeDelta { dt_ns: u64, valid: u16 },
    /// Any other field, kept raw.
    Raw { descriptor: u8, data: Vec<u8> },
}

struct Be<'a>(&'a [u8]);
impl Be<'_> {
    fn u16(&self, i: usize) -> u16 {
        u16::from_be_bytes([self.0[i], self.0[i + 1]])
    }
    fn u32(&self, i: usize) -> u32 {
        let mut b = [0; 4];
        b.copy_from_slice(&self.0[i..i + 4]);
        u32::from_be_bytes(b)
    }
    fn u64(&self, i: usize) -> u64 {
        let mut b = [0; 8];
        b.copy_from_slice(&self.0[i..i + 8]);
        u64::from_be_bytes(b)
    }
    fn f32(&self, i: usize) -> f32 {
        f32::from_bits(self.u32(i))
    }
    fn f64(&self, i: usize) -> f64 {
        f64::from_bits(self.u64(i))
    }
    fn v3(&self) -> [f32; 3] {
        [self.f32(0), self.f32(4), self.f32(8)]
    }
    fn gps(&self) -> GpsTimestamp {
        GpsTimestamp {
            tow_s: self.f64(0),
            week: self.u16(8),
            flags: self.u16(10),
        }
    }
}

/// The data length a known field must have in `descriptor_set`, `None` for fields kept raw.
pub fn known_len(descriptor_set: u8, descriptor: u8) -> Option<usize> {
    use desc::*;
    if set::is_data(descriptor_set) && desc::is_shared(descriptor) {
        return match descriptor {
            SHARED_EVENT_SOURCE => Some(1),
            SHARED_TICKS => Some(4),
            SHARED_GPS_TIMESTAMP => Some(12),
            SHARED_DELTA_TIME | SHARED_REFERENCE_TIME | SHARED_REFERENCE_TIME_DELTA => Some(8),
            SHARED_EXTERNAL_TIME | SHARED_EXTERNAL_TIME_DELTA => Some(10),
            _ => None,
        };
    }
    match (descriptor_set, descriptor) {
        (
            set::IMU,
            SCALED_ACCEL | SCALED_GYRO | SCALED_MAG | DELTA_THETA | DELTA_VELOCITY | COMP_EULER,
        ) => Some(12),
        (set::IMU, GPS_CORRELATION_TIMESTAMP) => Some(12),
        (set::FILTER, FILTER_QUATERNION) => Some(18),
        (set::FILTER, FILTER_EULER) => Some(14),
        (set::FILTER, FILTER_STATUS) => Some(6),
        (set::FILTER, FILTER_GPS_TIMESTAMP) => Some(12),
        _ => None,
    }
}

/// A known field whose data length is wrong.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("field 0x{descriptor_set:02x}/0x{descriptor:02x}: {len} data bytes, expected {expected}")]
pub struct FieldLengthError {
    pub descriptor_set: u8,
    pub descriptor: u8,
    pub len: usize,
    pub expected: usize,
}

impl MipField {
    /// Decodes a field of `descriptor_set`. Fields this crate does not model are
    /// [`MipField::Raw`]; a modelled field of the wrong length is an error.
    pub fn decode(descriptor_set: u8, f: FieldRef<'_>) -> Result<MipField, FieldLengthError> {
        use desc::*;
        let Some(expected) = known_len(descriptor_set, f.descriptor) else {
            return Ok(MipField::Raw {
                descriptor: f.descriptor,
                data: f.data.to_vec(),
            });
        };
        if f.data.len() != expected {
            return Err(FieldLengthError {
                descriptor_set,
                descriptor: f.descriptor,
                len: f.data.len(),
                expected,
            });
        }
        let b = Be(f.data);
        Ok(if desc::is_shared(f.descriptor) {
            match f.descriptor {
                SHARED_EVENT_SOURCE => MipField::EventSource(f.data[0]),
                SHARED_TICKS => MipField::Ticks(b.u32(0)),
                SHARED_GPS_TIMESTAMP => MipField::SharedGpsTimestamp(b.gps()),
                SHARED_DELTA_TIME => MipField::DeltaTime(b.f64(0)),
                SHARED_REFERENCE_TIME => MipField::ReferenceTime(b.u64(0)),
                SHARED_REFERENCE_TIME_DELTA => MipField::ReferenceTimeDelta(b.u64(0)),
                SHARED_EXTERNAL_TIME => MipField::ExternalTime {
                    ns: b.u64(0),
                    valid: b.u16(8),
                },
                _ => MipField::ExternalTimeDelta {
                    dt_ns: b.u64(0),
                    valid: b.u16(8),
                },
            }
        } else if descriptor_set == set::IMU {
            match f.descriptor {
                SCALED_ACCEL => MipField::ScaledAccel(b.v3()),
                SCALED_GYRO => MipField::ScaledGyro(b.v3()),
                SCALED_MAG => MipField::ScaledMag(b.v3()),
                DELTA_THETA => MipField::DeltaTheta(b.v3()),
                DELTA_VELOCITY => MipField::DeltaVelocity(b.v3()),
                COMP_EULER => MipField::CompEuler(b.v3()),
                _ => MipField::GpsCorrelationTimestamp(b.gps()),
            }
        } else {
            match f.descriptor {
                FILTER_QUATERNION => MipField::FilterQuaternion {
                    q: [b.f32(0), b.f32(4), b.f32(8), b.f32(12)],
                    valid: b.u16(16),
                },
                FILTER_EULER => MipField::FilterEuler(Euler {
                    roll: b.f32(0),
                    pitch: b.f32(4),
                    yaw: b.f32(8),
                    valid: b.u16(12),
                }),
                FILTER_STATUS => MipField::FilterStatus(FilterStatus {
                    filter_state: b.u16(0),
                    dynamics_mode: b.u16(2),
                    status_flags: b.u16(4),
                }),
                _ => MipField::FilterGpsTimestamp(b.gps()),
            }
        })
    }

    /// The field's descriptor.
    pub fn descriptor(&self) -> u8 {
        use desc::*;
        match self {
            MipField::ScaledAccel(_) => SCALED_ACCEL,
            MipField::ScaledGyro(_) => SCALED_GYRO,
            MipField::ScaledMag(_) => SCALED_MAG,
            MipField::DeltaTheta(_) => DELTA_THETA,
            MipField::DeltaVelocity(_) => DELTA_VELOCITY,
            MipField::CompEuler(_) => COMP_EULER,
            MipField::GpsCorrelationTimestamp(_) => GPS_CORRELATION_TIMESTAMP,
            MipField::FilterQuaternion { .. } => FILTER_QUATERNION,
            MipField::FilterEuler(_) => FILTER_EULER,
            MipField::FilterStatus(_) => FILTER_STATUS,
            MipField::FilterGpsTimestamp(_) => FILTER_GPS_TIMESTAMP,
            MipField::EventSource(_) => SHARED_EVENT_SOURCE,
            MipField::Ticks(_) => SHARED_TICKS,
            MipField::SharedGpsTimestamp(_) => SHARED_GPS_TIMESTAMP,
            MipField::DeltaTime(_) => SHARED_DELTA_TIME,
            MipField::ReferenceTime(_) => SHARED_REFERENCE_TIME,
            MipField::ReferenceTimeDelta(_) => SHARED_REFERENCE_TIME_DELTA,
            MipField::ExternalTime { .. } => SHARED_EXTERNAL_TIME,
            MipField::ExternalTimeDelta { .. } => SHARED_EXTERNAL_TIME_DELTA,
            MipField::Raw { descriptor, .. } => *descriptor,
        }
    }

    /// The data set a modelled field belongs to; `None` for shared descriptors (any data set)
    /// and raw fields.
    pub fn data_set(&self) -> Option<u8> {
        match self {
            MipField::ScaledAccel(_)
            | MipField::ScaledGyro(_)
            | MipField::ScaledMag(_)
            | MipField::DeltaTheta(_)
            | MipField::DeltaVelocity(_)
            | MipField::CompEuler(_)
            | MipField::GpsCorrelationTimestamp(_) => Some(set::IMU),
            MipField::FilterQuaternion { .. }
            | MipField::FilterEuler(_)
            | MipField::FilterStatus(_)
            | MipField::FilterGpsTimestamp(_) => Some(set::FILTER),
            _ => None,
        }
    }

    /// Appends the field's data (big-endian, without the length and descriptor bytes).
    pub fn write_data(&self, out: &mut Vec<u8>) {
        let v3 = |out: &mut Vec<u8>, v: &[f32; 3]| {
            for x in v {
                out.extend_from_slice(&x.to_be_bytes());
            }
        };
        let gps = |out: &mut Vec<u8>, g: &GpsTimestamp| {
            out.extend_from_slice(&g.tow_s.to_be_bytes());
            out.extend_from_slice(&g.week.to_be_bytes());
            out.extend_from_slice(&g.flags.to_be_bytes());
        };
        match self {
            MipField::ScaledAccel(v)
            | MipField::ScaledGyro(v)
            | MipField::ScaledMag(v)
            | MipField::DeltaTheta(v)
            | MipField::DeltaVelocity(v)
            | MipField::CompEuler(v) => v3(out, v),
            MipField::GpsCorrelationTimestamp(g)
            | MipField::FilterGpsTimestamp(g)
            | MipField::SharedGpsTimestamp(g) => gps(out, g),
            MipField::FilterQuaternion { q, valid } => {
                for x in q {
                    out.extend_from_slice(&x.to_be_bytes());
                }
                out.extend_from_slice(&valid.to_be_bytes());
            }
            MipField::FilterEuler(e) => {
                v3(out, &[e.roll, e.pitch, e.yaw]);
                out.extend_from_slice(&e.valid.to_be_bytes());
            }
            MipField::FilterStatus(s) => {
                out.extend_from_slice(&s.filter_state.to_be_bytes());
                out.extend_from_slice(&s.dynamics_mode.to_be_bytes());
                out.extend_from_slice(&s.status_flags.to_be_bytes());
            }
            MipField::EventSource(x) => out.push(*x),
            MipField::Ticks(x) => out.extend_from_slice(&x.to_be_bytes()),
            MipField::DeltaTime(x) => out.extend_from_slice(&x.to_be_bytes()),
            MipField::ReferenceTime(x) | MipField::ReferenceTimeDelta(x) => {
                out.extend_from_slice(&x.to_be_bytes())
            }
            MipField::ExternalTime { ns: x, valid }
            | MipField::ExternalTimeDelta { dt_ns: x, valid } => {
                out.extend_from_slice(&x.to_be_bytes());
                out.extend_from_slice(&valid.to_be_bytes());
            }
            MipField::Raw { data, .. } => out.extend_from_slice(data),
        }
    }
}

/// Encodes a finished packet (checksum included) of `descriptor_set` holding `fields` in order.
///
/// A modelled field of another data set is an error; shared fields are only accepted in data
/// sets (≥ 0x80).
pub fn encode_packet(descriptor_set: u8, fields: &[MipField]) -> Result<Vec<u8>, EncodeError> {
    let mut v = Vec::with_capacity(6 + fields.len() * 16);
    v.extend_from_slice(&[SYNC1, SYNC2, descriptor_set, 0]);
    for f in fields {
        let d = f.descriptor();
        if let Some(s) = f.data_set() {
            if s != descriptor_set {
                return Err(EncodeError::WrongDescriptorSet {
                    descriptor: d,
                    field_set: s,
                    packet_set: descriptor_set,
                });
            }
        } else if !matches!(f, MipField::Raw { .. }) && !set::is_data(descriptor_set) {
            return Err(EncodeError::SharedOutsideDataSet {
                descriptor: d,
                packet_set: descriptor_set,
            });
        }
        let at = v.len();
        v.push(0);
        v.push(d);
        f.write_data(&mut v);
        let len = v.len() - at - 2;
        if len > crate::packet::MAX_FIELD_DATA_LEN {
            return Err(EncodeError::FieldTooLong { descriptor: d, len });
        }
        v[at] = (len + 2) as u8;
    }
    finish_packet(v)
}
