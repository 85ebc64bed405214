//! VLP-16 position packets (512-byte UDP payload, port 8308) and the NMEA `$GPRMC` sentence
//! they carry.
//!
//! Layout (VLP-16 user manual, ch. 9.3): bytes 198–201 timestamp u32 LE in µs past the top of
//! the hour, byte 202 PPS status, bytes 206–333 the NMEA sentence (NUL-padded); the rest is
//! unused by VLP-16 firmware (newer firmware puts temperatures at 187–205).
use crate::packet::{MICROS_PER_HOUR, POSITION_PACKET_SIZE};
use thiserror::Error;

pub(crate) const TOH_OFFSET: usize = 198;
pub(crate) const PPS_OFFSET: usize = 202;
pub(crate) const NMEA_OFFSET: usize = 206;
pub(crate) const NMEA_LEN: usize = 128;

/// PPS lock state reported by the sensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[repr(u8)]
pub enum PpsStatus {
    Absent = 0,
    Synchronizing = 1,
    Locked = 2,
    Error = 3,
}

impl PpsStatus {
    pub fn from_byte(b: u8) -> Option<Self> {
        match b {
            0 => Some(PpsStatus::Absent),
            1 => Some(PpsStatus::Synchronizing),
            2 => Some(PpsStatus::Locked),
            3 => Some(PpsStatus::Error),
            _ => None,
        }
    }
}

/// A decoded position packet.
#[derive(Clone, Debug, PartialEq)]
pub struct PositionPacket {
    pub toh_us: u32,
    pub pps: PpsStatus,
    /// The NMEA sentence without trailing CR/LF (may be empty when no GPS is connected).
    pub nmea: String,
}

impl PositionPacket {
    /// The `$GPRMC` sentence parsed, if the packet carries one.
    pub fn gprmc(&self) -> Result<Gprmc, NmeaError> {
        Gprmc::parse(&self.nmea)
    }
}

/// A position packet that cannot be decoded.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum PositionError {
    #[error("position packet has {len} bytes, expected {POSITION_PACKET_SIZE}")]
    BadLength { len: usize },
    #[error("PPS status byte {0} at offset 202 is not 0–3")]
    BadPps(u8),
    #[error("timestamp {0} µs past the hour is not below 3.6e9")]
    BadTimestamp(u32),
    #[error("NMEA field (offset 206) holds a non-ASCII byte at offset {offset}")]
    BadNmeaBytes { offset: usize },
}

impl PositionError {
    pub fn kind(&self) -> &'static str {
        match self {
            PositionError::BadLength { .. } => "bad_length",
            PositionError::BadPps(_) => "bad_pps_status",
            PositionError::BadTimestamp(_) => "bad_timestamp",
            PositionError::BadNmeaBytes { .. } => "bad_nmea_bytes",
        }
    }
}

/// Decodes a position packet.
pub fn decode_position_packet(payload: &[u8]) -> Result<PositionPacket, PositionError> {
    if payload.len() != POSITION_PACKET_SIZE {
        return Err(PositionError::BadLength { len: payload.len() });
    }
    let t = &payload[TOH_OFFSET..TOH_OFFSET + 4];
    let toh_us = u32::from_le_bytes([t[0], t[1], t[2], t[3]]);
    if toh_us >= MICROS_PER_HOUR {
        return Err(PositionError::BadTimestamp(toh_us));
    }
    let pps = PpsStatus::from_byte(payload[PPS_OFFSET])
        .ok_or(PositionError::BadPps(payload[PPS_OFFSET]))?;
    let field = &payload[NMEA_OFFSET..NMEA_OFFSET + NMEA_LEN];
    let end = field.iter().position(|&b| b == 0).unwrap_or(NMEA_LEN);
    if let Some(i) = field[..end].iter().position(|b| !b.is_ascii()) {
        return Err(PositionError::BadNmeaBytes {
            offset: NMEA_OFFSET + i,
        });
    }
    let nmea = String::from_utf8_lossy(&field[..end])
        .trim_end_matches(['\r', '\n'])
        .to_string();
    Ok(PositionPacket { toh_us, pps, nmea })
}

/// An NMEA sentence that cannot be used.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum NmeaError {
    #[error("not a $GPRMC sentence: {0:?}")]
    NotGprmc(String),
    #[error("NMEA checksum missing or malformed in {0:?}")]
    NoChecksum(String),
    #[error("NMEA checksum mismatch: sentence says {stated:02X}, computed {computed:02X}")]
    BadChecksum { stated: u8, computed: u8 },
    #[error("$GPRMC field {index} ({name}) is invalid: {value:?}")]
    BadField {
        index: usize,
        name: &'static str,
        value: String,
    },
}

/// UTC calendar time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UtcDateTime {
    pub year: i32,
    pub month: u32,
    pub day: u32,
    pub hour: u32,
    pub minute: u32,
    /// Seconds with fraction, [0, 60].
    pub second: f64,
}

impl UtcDateTime {
    /// Seconds since the Unix epoch (no leap seconds, as Unix time).
    pub fn unix_seconds(&self) -> f64 {
        let days = days_from_civil(self.year, self.month, self.day);
        days as f64 * 86400.0 + (self.hour * 3600 + self.minute * 60) as f64 + self.second
    }

    /// The calendar time of a Unix time.
    /// Times outside ±10¹³ s (about ±300 000 years) are clamped to that range.
    pub fn from_unix_seconds(t: f64) -> Self {
        let t = if t.is_nan() {
            0.0
        } else {
            t.clamp(-1e13, 1e13)
        };
        let days = (t / 86400.0).floor();
        let mut sod = t - days * 86400.0;
        if sod >= 86400.0 {
            sod = 86400.0 - 1e-9;
        }
        let (year, month, day) = civil_from_days(days as i64);
        let hour = (sod / 3600.0).floor() as u32;
        let minute = ((sod - hour as f64 * 3600.0) / 60.0).floor() as u32;
        let second = sod - hour as f64 * 3600.0 - minute as f64 * 60.0;
        UtcDateTime {
            year,
            month,
            day,
            hour,
            minute,
            second,
        }
    }
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
fn days_from_civil(y: i32, m: u32, d: u32) -> i64 {
    let y = if m <= 2 { y as i64 - 1 } else { y as i64 };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = m as i64;
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + d as i64 - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146097 + doe - 719468
}

fn civil_from_days(z: i64) -> (i32, u32, u32) {
    let z = z + 719468;
    let era = z.div_euclid(146097);
    let doe = z - era * 146097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    ((if m <= 2 { y + 1 } else { y }) as i32, m, d)
}

/// A `$GPRMC` (recommended minimum) sentence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gprmc {
    pub utc: UtcDateTime,
    /// Status `A` (valid fix) or `V` (warning).
    pub valid: bool,
    /// Degrees, north positive.
    pub latitude_deg: f64,
    /// Degrees, east positive.
    pub longitude_deg: f64,
    pub speed_knots: f64,
    /// Track made good, degrees true.
    pub course_deg: f64,
}

/// XOR of the bytes between `$` and `*`.
pub fn nmea_checksum(body: &str) -> u8 {
    body.bytes().fold(0u8, |a, b| a ^ b)
}

impl Gprmc {
    /// Parses and checks a `$GPRMC` sentence (checksum required).
    pub fn parse(sentence: &str) -> Result<Self, NmeaError> {
        let s = sentence.trim_end_matches(['\r', '\n']);
        if !s.starts_with("$GPRMC,") && !s.starts_with("$GNRMC,") {
            return Err(NmeaError::NotGprmc(s.chars().take(40).collect()));
        }
        let star = s
            .rfind('*')
            .ok_or_else(|| NmeaError::NoChecksum(s.to_string()))?;
        let body = &s[1..star];
        let cs = &s[star + 1..];
        let stated = if cs.len() == 2 {
            u8::from_str_radix(cs, 16).map_err(|_| NmeaError::NoChecksum(s.to_string()))?
        } else {
            return Err(NmeaError::NoChecksum(s.to_string()));
        };
        let computed = nmea_checksum(body);
        if stated != computed {
            return Err(NmeaError::BadChecksum { stated, computed });
        }
        let f: Vec<&str> = body.split(',').collect();
        let get = |i: usize| f.get(i).copied().unwrap_or("");
        let bad = |i: usize, name: &'static str| NmeaError::BadField {
            index: i,
            name,
            value: get(i).to_string(),
        };
        let digits = |s: &str, a: usize, b: usize| -> Option<u32> {
            s.get(a..b)
                .filter(|x| x.bytes().all(|c| c.is_ascii_digit()))?
                .parse()
                .ok()
        };
        // 1: hhmmss.ss
        let t = get(1);
        let hour = digits(t, 0, 2)
            .filter(|&h| h < 24)
            .ok_or_else(|| bad(1, "time"))?;
        let minute = digits(t, 2, 4)
            .filter(|&m| m < 60)
            .ok_or_else(|| bad(1, "time"))?;
        let second: f64 = t
            .get(4..)
            .and_then(|x| x.parse().ok())
            .filter(|s: &f64| (0.0..61.0).contains(s))
            .ok_or_else(|| bad(1, "time"))?;
        let valid = match get(2) {
            "A" => true,
            "V" => false,
            _ => return Err(bad(2, "status")),
        };
        let angle =
            |i: usize, deg_digits: usize, pos: &str, neg: &str, name: &'static str, lim: f64| {
                let v = get(i);
                let deg = digits(v, 0, deg_digits).ok_or_else(|| bad(i, name))? as f64;
                let min: f64 = v
                    .get(deg_digits..)
                    .and_then(|x| x.parse().ok())
                    .filter(|m: &f64| (0.0..60.0).contains(m))
                    .ok_or_else(|| bad(i, name))?;
                let a = deg + min / 60.0;
                if a > lim {
                    return Err(bad(i, name));
                }
                match get(i + 1) {
                    x if x == pos => Ok(a),
                    x if x == neg => Ok(-a),
                    _ => Err(bad(i + 1, "hemisphere")),
                }
            };
        let latitude_deg = angle(3, 2, "N", "S", "latitude", 90.0)?;
        let longitude_deg = angle(5, 3, "E", "W", "longitude", 180.0)?;
        let num = |i: usize, name: &'static str| -> Result<f64, NmeaError> {
            let v = get(i);
            if v.is_empty() {
                return Ok(0.0);
            }
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && *x >= 0.0)
                .ok_or_else(|| bad(i, name))
        };
        let speed_knots = num(7, "speed")?;
        let course_deg = num(8, "course")?;
        let d = get(9);
        let day = digits(d, 0, 2)
            .filter(|&x| (1..=31).contains(&x))
            .ok_or_else(|| bad(9, "date"))?;
        let month = digits(d, 2, 4)
            .filter(|&x| (1..=12).contains(&x))
            .ok_or_else(|| bad(9, "date"))?;
        let yy = digits(d, 4, 6)
            .filter(|_| d.len() == 6)
            .ok_or_else(|| bad(9, "date"))?;
        // NMEA two-digit years: 80–99 → 19xx, else 20xx
        let year = if yy >= 80 { 1900 + yy } else { 2000 + yy } as i32;
        Ok(Gprmc {
            utc: UtcDateTime {
                year,
                month,
                day,
                hour,
                minute,
                second,
            },
            valid,
            latitude_deg,
            longitude_deg,
            speed_knots,
            course_deg,
        })
    }

    /// Formats the sentence as a VLP-16's GPS receiver would: time to 0.01 s, minutes of arc
    /// to 7 decimals, speed to 0.001 kn, course to 0.1°, mode `A`, with the checksum.
    pub fn to_sentence(&self) -> String {
        // carry rounding of seconds into minutes/hours/days through Unix time
        let t = (self.utc.unix_seconds() * 100.0).round() / 100.0;
        let u = UtcDateTime::from_unix_seconds(t);
        let sec = (u.second * 100.0).round() / 100.0;
        let fmt_angle = |a: f64, deg_w: usize, pos: char, neg: char| {
            let h = if a < 0.0 { neg } else { pos };
            let a = a.abs();
            let mut deg = a.floor();
            let mut min = ((a - deg) * 60.0 * 1e7).round() / 1e7;
            if min >= 60.0 {
                min -= 60.0;
                deg += 1.0;
            }
            format!("{:0dw$}{:010.7},{}", deg as u32, min, h, dw = deg_w)
        };
        let body = format!(
            "GPRMC,{:02}{:02}{:05.2},{},{},{},{:.3},{:.1},{:02}{:02}{:02},,,A",
            u.hour,
            u.minute,
            sec,
            if self.valid { 'A' } else { 'V' },
            fmt_angle(self.latitude_deg, 2, 'N', 'S'),
            fmt_angle(self.longitude_deg, 3, 'E', 'W'),
            self.speed_knots,
            self.course_deg,
            u.day,
            u.month,
            u.year.rem_euclid(100)
        );
        format!("${}*{:02X}", body, nmea_checksum(&body))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_round_trip() {
        for z in [-800_000i64, -1, 0, 1, 16_821, 20_000, 2_932_896] {
            let (y, m, d) = civil_from_days(z);
            assert_eq!(days_from_civil(y, m, d), z);
        }
        // 2016-01-21 is day 16821
        assert_eq!(days_from_civil(2016, 1, 21), 16821);
    }

    #[test]
    fn checksum_is_checked() {
        let good =
            "$GPRMC,081802.00,A,3649.7478558,N,00224.4542928,W,0.034,212.5,210116,0.0,E,A*2E";
        assert!(Gprmc::parse(good).is_ok());
        let bad = good.replace("*2E", "*2F");
        assert!(matches!(
            Gprmc::parse(&bad),
            Err(NmeaError::BadChecksum { .. })
        ));
    }
}
