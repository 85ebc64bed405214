//! Clean records for downstream stages: one [`ImuSample`] per IMU data packet (0x80), one
//! [`AttitudeSample`] per estimation filter packet (0x82), anything else as its field list.
use crate::field::{desc, encode_packet, set, Euler, FilterStatus, GpsTimestamp, MipField};
use crate::packet::{EncodeError, FieldLayoutError, FieldRef, PacketRef};
use lidarnav_core::SkipStats;
use serde::{Deserialize, Serialize};

/// Standard gravity, m/s² per g (the unit of MIP's scaled accelerometer).
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// The content of one IMU data packet (descriptor set 0x80).
///
/// Every quantity is optional: a device streams the fields it was configured to stream, often
/// at different rates in different packets (the real capture sends accel + gyro at 125 Hz with
/// a reference time, and magnetometer packets without a time stamp). Units are the sensor's:
/// accelerometer in **g** (see [`ImuSample::accel_mps2`]), gyro in rad/s, magnetometer in gauss,
/// all in the sensor frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ImuSample {
    /// 0xD5: device reference clock, ns.
    pub reference_time_ns: Option<u64>,
    /// 0xD6: ns since the previous packet of this set.
    pub reference_time_delta_ns: Option<u64>,
    /// 0xD3: shared GPS time stamp.
    pub shared_gps_time: Option<GpsTimestamp>,
    /// 0x12: GPS correlation time stamp (3DM-GX4-45).
    pub gps_time: Option<GpsTimestamp>,
    /// 0x04, g.
    pub accel_g: Option<[f32; 3]>,
    /// 0x05, rad/s.
    pub gyro_rad_s: Option<[f32; 3]>,
    /// 0x06, gauss.
    pub mag_gauss: Option<[f32; 3]>,
    /// 0x07, rad.
    pub delta_theta_rad: Option<[f32; 3]>,
    /// 0x08, g·s.
    pub delta_velocity_g_s: Option<[f32; 3]>,
    /// 0x0C, complementary filter roll, pitch, yaw, rad.
    pub comp_euler_rad: Option<[f32; 3]>,
    /// Any other fields, in packet order (raw or decoded shared fields without a slot, repeated
    /// fields).
    pub extra: Vec<MipField>,
}

impl ImuSample {
    /// Acceleration in m/s² (g × 9.80665).
    pub fn accel_mps2(&self) -> Option<[f64; 3]> {
        self.accel_g
            .map(|a| a.map(|x| f64::from(x) * STANDARD_GRAVITY))
    }

    /// The GPS time of the sample: the 0x12 correlation time stamp, else the shared 0xD3 one.
    pub fn gps(&self) -> Option<GpsTimestamp> {
        self.gps_time.or(self.shared_gps_time)
    }

    #[inline]
    fn take(&mut self, f: MipField) {
        macro_rules! slot {
            ($s:expr, $v:expr, $f:expr) => {
                if $s.is_none() {
                    $s = Some($v);
                } else {
                    self.extra.push($f);
                }
            };
        }
        match f {
            MipField::ReferenceTime(v) => slot!(self.reference_time_ns, v, f),
            MipField::ReferenceTimeDelta(v) => slot!(self.reference_time_delta_ns, v, f),
            MipField::SharedGpsTimestamp(v) => slot!(self.shared_gps_time, v, f),
            MipField::GpsCorrelationTimestamp(v) => slot!(self.gps_time, v, f),
            MipField::ScaledAccel(v) => slot!(self.accel_g, v, f),
            MipField::ScaledGyro(v) => slot!(self.gyro_rad_s, v, f),
            MipField::ScaledMag(v) => slot!(self.mag_gauss, v, f),
            MipField::DeltaTheta(v) => slot!(self.delta_theta_rad, v, f),
            MipField::DeltaVelocity(v) => slot!(self.delta_velocity_g_s, v, f),
            MipField::CompEuler(v) => slot!(self.comp_euler_rad, v, f),
            other => self.extra.push(other),
        }
    }

    /// The fields in the order they are encoded: shared time fields (0xD5, 0xD6, 0xD3), 0x12,
    /// 0x04, 0x05, 0x06, 0x07, 0x08, 0x0C, then `extra`.
    pub fn fields(&self) -> Vec<MipField> {
        let mut v = Vec::with_capacity(10 + self.extra.len());
        v.extend(self.reference_time_ns.map(MipField::ReferenceTime));
        v.extend(
            self.reference_time_delta_ns
                .map(MipField::ReferenceTimeDelta),
        );
        v.extend(self.shared_gps_time.map(MipField::SharedGpsTimestamp));
        v.extend(self.gps_time.map(MipField::GpsCorrelationTimestamp));
        v.extend(self.accel_g.map(MipField::ScaledAccel));
        v.extend(self.gyro_rad_s.map(MipField::ScaledGyro));
        v.extend(self.mag_gauss.map(MipField::ScaledMag));
        v.extend(self.delta_theta_rad.map(MipField::DeltaTheta));
        v.extend(self.delta_velocity_g_s.map(MipField::DeltaVelocity));
        v.extend(self.comp_euler_rad.map(MipField::CompEuler));
        v.extend(self.extra.iter().cloned());
        v
    }

    /// The finished IMU data packet (0x80) of this sample.
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        encode_packet(set::IMU, &self.fields())
    }
}

/// The content of one estimation filter packet (descriptor set 0x82).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AttitudeSample {
    /// 0xD5: device reference clock, ns.
    pub reference_time_ns: Option<u64>,
    /// 0xD6.
    pub reference_time_delta_ns: Option<u64>,
    /// 0xD3.
    pub shared_gps_time: Option<GpsTimestamp>,
    /// 0x11: filter GPS time stamp (bit 0 of its flags: valid).
    pub gps_time: Option<GpsTimestamp>,
    /// 0x10.
    pub status: Option<FilterStatus>,
    /// 0x05: roll, pitch, yaw in rad with valid flags (bit 0: valid).
    pub euler: Option<Euler>,
    /// 0x03: quaternion w x y z with valid flags.
    pub quaternion: Option<([f32; 4], u16)>,
    /// Any other fields, in packet order.
    pub extra: Vec<MipField>,
}

impl AttitudeSample {
    /// Roll, pitch, yaw (rad) if the packet has Euler angles and the filter flags them valid.
    pub fn valid_rpy(&self) -> Option<[f64; 3]> {
        self.euler
            .filter(|e| e.valid & 1 == 1)
            .map(|e| [f64::from(e.roll), f64::from(e.pitch), f64::from(e.yaw)])
    }

    /// The filter's GPS time stamp, else the shared one.
    pub fn gps(&self) -> Option<GpsTimestamp> {
        self.gps_time.or(self.shared_gps_time)
    }

    #[inline]
    fn take(&mut self, f: MipField) {
        macro_rules! slot {
            ($s:expr, $v:expr, $f:expr) => {
                if $s.is_none() {
                    $s = Some($v);
                } else {
                    self.extra.push($f);
                }
            };
        }
        match f {
            MipField::ReferenceTime(v) => slot!(self.reference_time_ns, v, f),
            MipField::ReferenceTimeDelta(v) => slot!(self.reference_time_delta_ns, v, f),
            MipField::SharedGpsTimestamp(v) => slot!(self.shared_gps_time, v, f),
            MipField::FilterGpsTimestamp(v) => slot!(self.gps_time, v, f),
            MipField::FilterStatus(v) => slot!(self.status, v, f),
            MipField::FilterEuler(v) => slot!(self.euler, v, f),
            MipField::FilterQuaternion { q, valid } => slot!(self.quaternion, (q, valid), f),
            other => self.extra.push(other),
        }
    }

    /// The fields in the order they are encoded: 0xD5, 0xD6, 0xD3, 0x11, 0x10, 0x05, 0x03,
    /// then `extra`.
    pub fn fields(&self) -> Vec<MipField> {
        let mut v = Vec::with_capacity(8 + self.extra.len());
        v.extend(self.reference_time_ns.map(MipField::ReferenceTime));
        v.extend(
            self.reference_time_delta_ns
                .map(MipField::ReferenceTimeDelta),
        );
        v.extend(self.shared_gps_time.map(MipField::SharedGpsTimestamp));
        v.extend(self.gps_time.map(MipField::FilterGpsTimestamp));
        v.extend(self.status.map(MipField::FilterStatus));
        v.extend(self.euler.map(MipField::FilterEuler));
        v.extend(
            self.quaternion
                .map(|(q, valid)| MipField::FilterQuaternion { q, valid }),
        );
        v.extend(self.extra.iter().cloned());
        v
    }

    /// The finished filter data packet (0x82) of this sample.
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        encode_packet(set::FILTER, &self.fields())
    }
}

/// One packet, interpreted.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MipRecord {
    Imu(ImuSample),
    Attitude(AttitudeSample),
    /// Any other descriptor set (command replies, GNSS, system data, …): its fields, shared
    /// ones decoded in data sets, the rest raw.
    Other {
        descriptor_set: u8,
        fields: Vec<MipField>,
    },
}

impl MipRecord {
    /// The finished packet of this record.
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        match self {
            MipRecord::Imu(s) => s.encode(),
            MipRecord::Attitude(s) => s.encode(),
            MipRecord::Other {
                descriptor_set,
                fields,
            } => encode_packet(*descriptor_set, fields),
        }
    }
}

/// One packet with a good checksum, interpreted.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MipPacket {
    /// Byte offset of the packet's `0x75` in the stream.
    pub offset: u64,
    pub descriptor_set: u8,
    pub checksum: u16,
    pub record: MipRecord,
}

/// Decodes all fields of a packet in order. A layout error (fields that do not tile the
/// payload) fails the whole packet; a modelled field of the wrong length is left out and
/// counted in `skips` as `"bad_field_length"`.
pub fn decode_fields(
    p: &PacketRef<'_>,
    skips: &mut SkipStats,
) -> Result<Vec<MipField>, FieldLayoutError> {
    let mut v = Vec::new();
    for f in p.fields() {
        match MipField::decode(p.descriptor_set, f?) {
            Ok(x) => v.push(x),
            Err(e) => skips.record("bad_field_length", p.offset, e.to_string()),
        }
    }
    Ok(v)
}

#[inline]
fn decode_in(p: &PacketRef<'_>, f: FieldRef<'_>, skips: &mut SkipStats) -> Option<MipField> {
    match MipField::decode(p.descriptor_set, f) {
        Ok(x) => Some(x),
        Err(e) => {
            skips.record("bad_field_length", p.offset, e.to_string());
            None
        }
    }
}

/// Interprets a packet (see [`decode_fields`] for what is skipped). Fields not modelled are
/// kept raw ([`MipField::Raw`], in `extra` for IMU and filter packets), not an error.
pub fn decode_packet(
    p: &PacketRef<'_>,
    skips: &mut SkipStats,
) -> Result<MipPacket, FieldLayoutError> {
    let record = match p.descriptor_set {
        set::IMU => {
            let mut imu = ImuSample::default();
            for f in p.fields() {
                let f = f?;
                // Fast path: the common fields straight into their empty slots.
                let v3 = |d: &[u8]| {
                    let g = |i: usize| f32::from_be_bytes([d[i], d[i + 1], d[i + 2], d[i + 3]]);
                    [g(0), g(4), g(8)]
                };
                let u64be =
                    |d: &[u8]| u64::from_be_bytes([d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7]]);
                let slot = match (f.descriptor, f.data.len()) {
                    (desc::SCALED_ACCEL, 12) => &mut imu.accel_g,
                    (desc::SCALED_GYRO, 12) => &mut imu.gyro_rad_s,
                    (desc::SCALED_MAG, 12) => &mut imu.mag_gauss,
                    (desc::COMP_EULER, 12) => &mut imu.comp_euler_rad,
                    (desc::SHARED_REFERENCE_TIME, 8) if imu.reference_time_ns.is_none() => {
                        imu.reference_time_ns = Some(u64be(f.data));
                        continue;
                    }
                    (desc::SHARED_REFERENCE_TIME_DELTA, 8)
                        if imu.reference_time_delta_ns.is_none() =>
                    {
                        imu.reference_time_delta_ns = Some(u64be(f.data));
                        continue;
                    }
                    _ => {
                        if let Some(x) = decode_in(p, f, skips) {
                            imu.take(x);
                        }
                        continue;
                    }
                };
                if slot.is_none() {
                    *slot = Some(v3(f.data));
                } else if let Some(x) = decode_in(p, f, skips) {
                    imu.extra.push(x);
                }
            }
            MipRecord::Imu(imu)
        }
        set::FILTER => {
            let mut att = AttitudeSample::default();
            for f in p.fields() {
                if let Some(x) = decode_in(p, f?, skips) {
                    att.take(x);
                }
            }
            MipRecord::Attitude(att)
        }
        s => MipRecord::Other {
            descriptor_set: s,
            fields: decode_fields(p, skips)?,
        },
    };
    Ok(MipPacket {
        offset: p.offset,
        descriptor_set: p.descriptor_set,
        checksum: p.checksum,
        record,
    })
}
