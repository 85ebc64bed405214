//! Clean record types for positions, baselines and time, their decoding from SBP payloads (with
//! the official `sbp` crate) and their encoding into frames.
use crate::frame::{build_frame, CRC_LEN, HEADER_LEN};
use lidarnav_core::FixMode;
use sbp::messages::navigation::{
    msg_baseline_ned, msg_baseline_ned_dep_a, msg_pos_llh, msg_pos_llh_dep_a, MsgBaselineNed,
    MsgBaselineNedDepA, MsgGpsTime, MsgGpsTimeDepA, MsgPosLlh, MsgPosLlhDepA, MsgUtcTime,
};
use sbp::messages::ConcreteMessage;
use sbp::Sbp;
use serde::{Deserialize, Serialize};

/// SBP message types this crate interprets.
pub mod msg_type {
    pub const GPS_TIME_DEP_A: u16 = 0x0100;
    pub const GPS_TIME: u16 = 0x0102;
    pub const UTC_TIME: u16 = 0x0103;
    pub const POS_LLH_DEP_A: u16 = 0x0201;
    pub const BASELINE_NED_DEP_A: u16 = 0x0203;
    pub const POS_LLH: u16 = 0x020A;
    pub const BASELINE_NED: u16 = 0x020C;
}

/// Seconds in a GPS week.
pub const SECONDS_PER_WEEK: f64 = 604_800.0;

/// GPS seconds (since the GPS epoch 1980-01-06, no leap seconds) of a week number and a time of
/// week in milliseconds.
pub fn gps_seconds(week: u16, tow_ms: u32) -> f64 {
    f64::from(week) * SECONDS_PER_WEEK + f64::from(tow_ms) * 1e-3
}

/// Which firmware generation's message a record came from (or is to be encoded as).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Generation {
    /// Current messages (libsbp ≥ 2.0, Piksi Multi / Duro).
    #[default]
    Current,
    /// The `*_DEP_A` messages of the original Piksi (2015–2016 firmware).
    DepA,
}

/// Why a record cannot be encoded.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    #[error("{what} = {value} does not fit the wire field {field}")]
    OutOfRange {
        what: &'static str,
        field: &'static str,
        value: f64,
    },
    #[error("fix mode {fix:?} has no code in {generation:?} {msg} flags")]
    FixNotEncodable {
        fix: FixMode,
        generation: Generation,
        msg: &'static str,
    },
    #[error("flags 0x{flags:02x} say fix mode {from_flags:?} but the record says {fix:?}")]
    InconsistentFix {
        flags: u8,
        from_flags: FixMode,
        fix: FixMode,
    },
    #[error("the sbp crate could not frame message type {msg_type}: {detail}")]
    Frame { msg_type: u16, detail: String },
}

/// Why a frame with a good CRC could not be interpreted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("message type {msg_type}: payload of {len} bytes, expected {expected}")]
pub struct PayloadError {
    pub msg_type: u16,
    pub len: usize,
    pub expected: usize,
}

/// A geodetic position solution (MSG_POS_LLH 0x020A or MSG_POS_LLH_DEP_A 0x0201).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PosLlh {
    pub generation: Generation,
    pub sender: u16,
    /// GPS time of week, milliseconds.
    pub tow_ms: u32,
    /// Latitude, degrees (WGS84).
    pub lat_deg: f64,
    /// Longitude, degrees (WGS84).
    pub lon_deg: f64,
    /// Height above the WGS84 ellipsoid, metres (DepA: ellipsoid or mean sea level, see
    /// flags bit 3).
    pub height_m: f64,
    /// Horizontal accuracy estimate, metres (wire: mm; 0 = not given).
    pub h_acc_m: f64,
    /// Vertical accuracy estimate, metres (wire: mm; 0 = not given).
    pub v_acc_m: f64,
    pub n_sats: u8,
    /// The raw flags byte (encoding writes it as is).
    pub flags: u8,
    /// The fix mode decoded from `flags` for this generation.
    pub fix: FixMode,
}

/// A relative vector from the base station to the rover in the local North-East-Down frame
/// (MSG_BASELINE_NED 0x020C or MSG_BASELINE_NED_DEP_A 0x0203).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaselineNed {
    pub generation: Generation,
    pub sender: u16,
    /// GPS time of week, milliseconds.
    pub tow_ms: u32,
    /// North, metres (wire: i32 mm).
    pub n_m: f64,
    /// East, metres (wire: i32 mm).
    pub e_m: f64,
    /// Down, metres (wire: i32 mm).
    pub d_m: f64,
    /// Horizontal accuracy estimate, metres (wire: u16 mm).
    pub h_acc_m: f64,
    /// Vertical accuracy estimate, metres (wire: u16 mm).
    pub v_acc_m: f64,
    pub n_sats: u8,
    pub flags: u8,
    pub fix: FixMode,
}

/// GPS time (MSG_GPS_TIME 0x0102 or MSG_GPS_TIME_DEP_A 0x0100).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct GpsTime {
    pub generation: Generation,
    pub sender: u16,
    pub week: u16,
    pub tow_ms: u32,
    /// Nanosecond residual of the millisecond time of week, range ±500 000.
    pub ns_residual: i32,
    /// Raw flags (current: bits 0–2 time source, 0 = none; DepA: reserved).
    pub flags: u8,
}

impl GpsTime {
    /// Whether the receiver says the time is valid (current: time source ≠ none; DepA messages
    /// carry no validity, they are taken as valid).
    pub fn is_valid(&self) -> bool {
        match self.generation {
            Generation::Current => self.flags & 0x07 != 0,
            Generation::DepA => true,
        }
    }
    /// GPS seconds since the GPS epoch, residual included.
    pub fn gps_seconds(&self) -> f64 {
        gps_seconds(self.week, self.tow_ms) + f64::from(self.ns_residual) * 1e-9
    }
}

/// UTC time (MSG_UTC_TIME 0x0103). There is no `_DEP_A` form of this message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct UtcTime {
    pub sender: u16,
    /// Raw flags: bits 0–2 time source (0 = none), bits 3–4 UTC offset source.
    pub flags: u8,
    pub tow_ms: u32,
    pub year: u16,
    pub month: u8,
    pub day: u8,
    pub hours: u8,
    pub minutes: u8,
    pub seconds: u8,
    pub ns: u32,
}

impl UtcTime {
    /// Whether the time source is not "none".
    pub fn is_valid(&self) -> bool {
        self.flags & 0x07 != 0
    }
}

fn fix_from_pos_llh(f: Result<msg_pos_llh::FixMode, u8>) -> FixMode {
    use msg_pos_llh::FixMode as F;
    match f {
        Ok(F::Invalid) => FixMode::Invalid,
        Ok(F::SinglePointPosition) => FixMode::Spp,
        Ok(F::DifferentialGnss) => FixMode::Dgnss,
        Ok(F::FloatRtk) => FixMode::FloatRtk,
        Ok(F::FixedRtk) => FixMode::FixedRtk,
        Ok(F::DeadReckoning) => FixMode::DeadReckoning,
        Ok(F::SbasPosition) => FixMode::Sbas,
        // 7 is reserved: not a solution anyone may use.
        Err(_) => FixMode::Invalid,
    }
}

fn fix_from_pos_llh_dep_a(f: Result<msg_pos_llh_dep_a::FixMode, u8>) -> FixMode {
    use msg_pos_llh_dep_a::FixMode as F;
    match f {
        Ok(F::SinglePointPositioning) => FixMode::Spp,
        Ok(F::FixedRtk) => FixMode::FixedRtk,
        Ok(F::FloatRtk) => FixMode::FloatRtk,
        Err(_) => FixMode::Invalid,
    }
}

fn fix_from_baseline_ned(f: Result<msg_baseline_ned::FixMode, u8>) -> FixMode {
    use msg_baseline_ned::FixMode as F;
    match f {
        Ok(F::Invalid) => FixMode::Invalid,
        Ok(F::DifferentialGnss) => FixMode::Dgnss,
        Ok(F::FloatRtk) => FixMode::FloatRtk,
        Ok(F::FixedRtk) => FixMode::FixedRtk,
        // 1 is reserved, 5–7 undefined for baselines.
        Err(_) => FixMode::Invalid,
    }
}

fn fix_from_baseline_ned_dep_a(f: Result<msg_baseline_ned_dep_a::FixMode, u8>) -> FixMode {
    use msg_baseline_ned_dep_a::FixMode as F;
    match f {
        Ok(F::FloatRtk) => FixMode::FloatRtk,
        Ok(F::FixedRtk) => FixMode::FixedRtk,
        Err(_) => FixMode::Invalid,
    }
}

/// The fix mode that a PosLLH flags byte of `generation` means.
///
/// Current (`flags & 7`): 0 invalid, 1 SPP, 2 DGNSS, 3 float RTK, 4 fixed RTK, 5 dead
/// reckoning, 6 SBAS, 7 reserved (→ invalid). DepA: 0 SPP, 1 fixed RTK, 2 float RTK, others →
/// invalid.
pub fn pos_llh_fix(generation: Generation, flags: u8) -> FixMode {
    match generation {
        Generation::Current => fix_from_pos_llh(
            MsgPosLlh {
                sender_id: None,
                tow: 0,
                lat: 0.0,
                lon: 0.0,
                height: 0.0,
                h_accuracy: 0,
                v_accuracy: 0,
                n_sats: 0,
                flags,
            }
            .fix_mode(),
        ),
        Generation::DepA => fix_from_pos_llh_dep_a(
            MsgPosLlhDepA {
                sender_id: None,
                tow: 0,
                lat: 0.0,
                lon: 0.0,
                height: 0.0,
                h_accuracy: 0,
                v_accuracy: 0,
                n_sats: 0,
                flags,
            }
            .fix_mode(),
        ),
    }
}

/// The fix mode that a BaselineNED flags byte of `generation` means.
///
/// Current (`flags & 7`): 0 invalid, 2 DGNSS, 3 float RTK, 4 fixed RTK, others → invalid.
/// DepA (`flags & 7`): 0 float RTK, 1 fixed RTK, others → invalid.
pub fn baseline_ned_fix(generation: Generation, flags: u8) -> FixMode {
    let b = MsgBaselineNed {
        sender_id: None,
        tow: 0,
        n: 0,
        e: 0,
        d: 0,
        h_accuracy: 0,
        v_accuracy: 0,
        n_sats: 0,
        flags,
    };
    match generation {
        Generation::Current => fix_from_baseline_ned(b.fix_mode()),
        Generation::DepA => fix_from_baseline_ned_dep_a(
            MsgBaselineNedDepA {
                sender_id: None,
                tow: 0,
                n: 0,
                e: 0,
                d: 0,
                h_accuracy: 0,
                v_accuracy: 0,
                n_sats: 0,
                flags,
            }
            .fix_mode(),
        ),
    }
}

/// Flags bits 0–2 that encode `fix` in a PosLLH message of `generation`.
pub fn pos_llh_fix_code(generation: Generation, fix: FixMode) -> Option<u8> {
    // DepA has no code for "invalid": the search finds none.
    (0u8..8).find(|&c| pos_llh_fix(generation, c) == fix && (fix != FixMode::Invalid || c == 0))
}

/// Flags bits 0–2 that encode `fix` in a BaselineNED message of `generation`.
pub fn baseline_ned_fix_code(generation: Generation, fix: FixMode) -> Option<u8> {
    (0u8..8)
        .find(|&c| baseline_ned_fix(generation, c) == fix && (fix != FixMode::Invalid || c == 0))
}

/// One interpreted SBP message, or the identity of one passed through.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SbpRecord {
    PosLlh(PosLlh),
    BaselineNed(BaselineNed),
    GpsTime(GpsTime),
    UtcTime(UtcTime),
    /// A message type this crate does not interpret (counted by type, not an error).
    Other {
        msg_type: u16,
        sender: u16,
        len: u8,
    },
}

fn parse_exact<M: ConcreteMessage>(
    msg_type: u16,
    sender: u16,
    payload: &[u8],
) -> Result<M, PayloadError> {
    let err = |expected| PayloadError {
        msg_type,
        len: payload.len(),
        expected,
    };
    let m = Sbp::from_parts(msg_type, sender, payload)
        .ok()
        .and_then(|s| M::try_from(s).ok())
        .ok_or(err(0))?;
    // `sbp` ignores trailing bytes; a payload of the wrong length is not this message.
    // (`encoded_len` counts the whole frame: 6 header and 2 CRC bytes around the payload.)
    let expected = m.encoded_len().saturating_sub(HEADER_LEN + CRC_LEN);
    if expected != payload.len() {
        return Err(err(expected));
    }
    Ok(m)
}

/// Interprets a payload whose frame's CRC checked.
///
/// Payloads of interpreted types must have exactly their message's length; anything else is a
/// [`PayloadError`]. Types not interpreted give [`SbpRecord::Other`].
pub fn decode_payload(mt: u16, sender: u16, payload: &[u8]) -> Result<SbpRecord, PayloadError> {
    let mm = |v: i32| f64::from(v) / 1000.0;
    let umm = |v: u16| f64::from(v) / 1000.0;
    Ok(match mt {
        msg_type::POS_LLH => {
            let m: MsgPosLlh = parse_exact(mt, sender, payload)?;
            SbpRecord::PosLlh(PosLlh {
                generation: Generation::Current,
                sender,
                tow_ms: m.tow,
                lat_deg: m.lat,
                lon_deg: m.lon,
                height_m: m.height,
                h_acc_m: umm(m.h_accuracy),
                v_acc_m: umm(m.v_accuracy),
                n_sats: m.n_sats,
                flags: m.flags,
                fix: fix_from_pos_llh(m.fix_mode()),
            })
        }
        msg_type::POS_LLH_DEP_A => {
            let m: MsgPosLlhDepA = parse_exact(mt, sender, payload)?;
            SbpRecord::PosLlh(PosLlh {
                generation: Generation::DepA,
                sender,
                tow_ms: m.tow,
                lat_deg: m.lat,
                lon_deg: m.lon,
                height_m: m.height,
                h_acc_m: umm(m.h_accuracy),
                v_acc_m: umm(m.v_accuracy),
                n_sats: m.n_sats,
                flags: m.flags,
                fix: fix_from_pos_llh_dep_a(m.fix_mode()),
            })
        }
        msg_type::BASELINE_NED => {
            let m: MsgBaselineNed = parse_exact(mt, sender, payload)?;
            SbpRecord::BaselineNed(BaselineNed {
                generation: Generation::Current,
                sender,
                tow_ms: m.tow,
                n_m: mm(m.n),
                e_m: mm(m.e),
                d_m: mm(m.d),
                h_acc_m: umm(m.h_accuracy),
                v_acc_m: umm(m.v_accuracy),
                n_sats: m.n_sats,
                flags: m.flags,
                fix: fix_from_baseline_ned(m.fix_mode()),
            })
        }
        msg_type::BASELINE_NED_DEP_A => {
            let m: MsgBaselineNedDepA = parse_exact(mt, sender, payload)?;
            SbpRecord::BaselineNed(BaselineNed {
                generation: Generation::DepA,
                sender,
                tow_ms: m.tow,
                n_m: mm(m.n),
                e_m: mm(m.e),
                d_m: mm(m.d),
                h_acc_m: umm(m.h_accuracy),
                v_acc_m: umm(m.v_accuracy),
                n_sats: m.n_sats,
                flags: m.flags,
                fix: fix_from_baseline_ned_dep_a(m.fix_mode()),
            })
        }
        msg_type::GPS_TIME => {
            let m: MsgGpsTime = parse_exact(mt, sender, payload)?;
            SbpRecord::GpsTime(GpsTime {
                generation: Generation::Current,
                sender,
                week: m.wn,
                tow_ms: m.tow,
                ns_residual: m.ns_residual,
                flags: m.flags,
            })
        }
        msg_type::GPS_TIME_DEP_A => {
            let m: MsgGpsTimeDepA = parse_exact(mt, sender, payload)?;
            SbpRecord::GpsTime(GpsTime {
                generation: Generation::DepA,
                sender,
                week: m.wn,
                tow_ms: m.tow,
                ns_residual: m.ns_residual,
                flags: m.flags,
            })
        }
        msg_type::UTC_TIME => {
            let m: MsgUtcTime = parse_exact(mt, sender, payload)?;
            SbpRecord::UtcTime(UtcTime {
                sender,
                flags: m.flags,
                tow_ms: m.tow,
                year: m.year,
                month: m.month,
                day: m.day,
                hours: m.hours,
                minutes: m.minutes,
                seconds: m.seconds,
                ns: m.ns,
            })
        }
        _ => SbpRecord::Other {
            msg_type: mt,
            sender,
            len: payload.len().min(255) as u8,
        },
    })
}

fn to_mm_i32(what: &'static str, field: &'static str, m: f64) -> Result<i32, EncodeError> {
    let v = (m * 1e3).round();
    if v.is_finite() && v >= f64::from(i32::MIN) && v <= f64::from(i32::MAX) {
        Ok(v as i32)
    } else {
        Err(EncodeError::OutOfRange {
            what,
            field,
            value: m,
        })
    }
}

fn to_mm_u16(what: &'static str, field: &'static str, m: f64) -> Result<u16, EncodeError> {
    let v = (m * 1e3).round();
    if v.is_finite() && (0.0..=f64::from(u16::MAX)).contains(&v) {
        Ok(v as u16)
    } else {
        Err(EncodeError::OutOfRange {
            what,
            field,
            value: m,
        })
    }
}

fn frame_of<M: ConcreteMessage>(m: &M) -> Result<Vec<u8>, EncodeError> {
    sbp::to_vec(m).map_err(|e| EncodeError::Frame {
        msg_type: M::MESSAGE_TYPE,
        detail: e.to_string(),
    })
}

fn check_fix(flags: u8, from_flags: FixMode, fix: FixMode) -> Result<(), EncodeError> {
    if from_flags == fix {
        Ok(())
    } else {
        Err(EncodeError::InconsistentFix {
            flags,
            from_flags,
            fix,
        })
    }
}

impl PosLlh {
    /// A record whose flags encode `fix` (other flag bits zero).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        generation: Generation,
        sender: u16,
        tow_ms: u32,
        lat_deg: f64,
        lon_deg: f64,
        height_m: f64,
        h_acc_m: f64,
        v_acc_m: f64,
        n_sats: u8,
        fix: FixMode,
    ) -> Result<Self, EncodeError> {
        let flags = pos_llh_fix_code(generation, fix).ok_or(EncodeError::FixNotEncodable {
            fix,
            generation,
            msg: "PosLLH",
        })?;
        Ok(PosLlh {
            generation,
            sender,
            tow_ms,
            lat_deg,
            lon_deg,
            height_m,
            h_acc_m,
            v_acc_m,
            n_sats,
            flags,
            fix,
        })
    }

    /// The SBP frame of this record (MSG_POS_LLH or MSG_POS_LLH_DEP_A by `generation`).
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        check_fix(
            self.flags,
            pos_llh_fix(self.generation, self.flags),
            self.fix,
        )?;
        let h = to_mm_u16("h_acc_m", "h_accuracy", self.h_acc_m)?;
        let v = to_mm_u16("v_acc_m", "v_accuracy", self.v_acc_m)?;
        match self.generation {
            Generation::Current => frame_of(&MsgPosLlh {
                sender_id: Some(self.sender),
                tow: self.tow_ms,
                lat: self.lat_deg,
                lon: self.lon_deg,
                height: self.height_m,
                h_accuracy: h,
                v_accuracy: v,
                n_sats: self.n_sats,
                flags: self.flags,
            }),
            Generation::DepA => frame_of(&MsgPosLlhDepA {
                sender_id: Some(self.sender),
                tow: self.tow_ms,
                lat: self.lat_deg,
                lon: self.lon_deg,
                height: self.height_m,
                h_accuracy: h,
                v_accuracy: v,
                n_sats: self.n_sats,
                flags: self.flags,
            }),
        }
    }
}

impl BaselineNed {
    /// A record whose flags encode `fix` (other flag bits zero).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        generation: Generation,
        sender: u16,
        tow_ms: u32,
        n_m: f64,
        e_m: f64,
        d_m: f64,
        h_acc_m: f64,
        v_acc_m: f64,
        n_sats: u8,
        fix: FixMode,
    ) -> Result<Self, EncodeError> {
        let flags = baseline_ned_fix_code(generation, fix).ok_or(EncodeError::FixNotEncodable {
            fix,
            generation,
            msg: "BaselineNED",
        })?;
        Ok(BaselineNed {
            generation,
            sender,
            tow_ms,
            n_m,
            e_m,
            d_m,
            h_acc_m,
            v_acc_m,
            n_sats,
            flags,
            fix,
        })
    }

    /// The SBP frame of this record; metres are rounded to the wire's millimetres.
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        check_fix(
            self.flags,
            baseline_ned_fix(self.generation, self.flags),
            self.fix,
        )?;
        let n = to_mm_i32("n_m", "n", self.n_m)?;
        let e = to_mm_i32("e_m", "e", self.e_m)?;
        let d = to_mm_i32("d_m", "d", self.d_m)?;
        let h = to_mm_u16("h_acc_m", "h_accuracy", self.h_acc_m)?;
        let v = to_mm_u16("v_acc_m", "v_accuracy", self.v_acc_m)?;
        match self.generation {
            Generation::Current => frame_of(&MsgBaselineNed {
                sender_id: Some(self.sender),
                tow: self.tow_ms,
                n,
                e,
                d,
                h_accuracy: h,
                v_accuracy: v,
                n_sats: self.n_sats,
                flags: self.flags,
            }),
            Generation::DepA => frame_of(&MsgBaselineNedDepA {
                sender_id: Some(self.sender),
                tow: self.tow_ms,
                n,
                e,
                d,
                h_accuracy: h,
                v_accuracy: v,
                n_sats: self.n_sats,
                flags: self.flags,
            }),
        }
    }
}

impl GpsTime {
    /// The SBP frame of this record (MSG_GPS_TIME or MSG_GPS_TIME_DEP_A by `generation`).
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        match self.generation {
            Generation::Current => frame_of(&MsgGpsTime {
                sender_id: Some(self.sender),
                wn: self.week,
                tow: self.tow_ms,
                ns_residual: self.ns_residual,
                flags: self.flags,
            }),
            Generation::DepA => frame_of(&MsgGpsTimeDepA {
                sender_id: Some(self.sender),
                wn: self.week,
                tow: self.tow_ms,
                ns_residual: self.ns_residual,
                flags: self.flags,
            }),
        }
    }
}

impl UtcTime {
    /// The SBP frame of this record (MSG_UTC_TIME).
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        frame_of(&MsgUtcTime {
            sender_id: Some(self.sender),
            flags: self.flags,
            tow: self.tow_ms,
            year: self.year,
            month: self.month,
            day: self.day,
            hours: self.hours,
            minutes: self.minutes,
            seconds: self.seconds,
            ns: self.ns,
        })
    }
}

impl SbpRecord {
    /// The frame of an interpreted record; `Other` cannot be encoded (it has no payload).
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        match self {
            SbpRecord::PosLlh(r) => r.encode(),
            SbpRecord::BaselineNed(r) => r.encode(),
            SbpRecord::GpsTime(r) => r.encode(),
            SbpRecord::UtcTime(r) => r.encode(),
            SbpRecord::Other { msg_type, .. } => Err(EncodeError::Frame {
                msg_type: *msg_type,
                detail: "a passed-through message has no payload to encode".into(),
            }),
        }
    }

    /// The fix mode of a position or baseline record.
    pub fn fix(&self) -> Option<FixMode> {
        match self {
            SbpRecord::PosLlh(r) => Some(r.fix),
            SbpRecord::BaselineNed(r) => Some(r.fix),
            _ => None,
        }
    }
}

/// Encodes an arbitrary payload as a frame (for message types this crate does not model).
pub fn encode_raw(msg_type: u16, sender: u16, payload: &[u8]) -> Result<Vec<u8>, EncodeError> {
    build_frame(msg_type, sender, payload).ok_or(EncodeError::Frame {
        msg_type,
        detail: format!("payload of {} bytes exceeds 255", payload.len()),
    })
}
