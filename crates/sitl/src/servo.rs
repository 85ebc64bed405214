//! SITL → physics: the servo packet ArduPilot SITL sends each physics step (`--model JSON`).
//!
//! Little-endian `uint16 magic, uint16 frame_rate, uint32 frame_count, uint16 pwm[N]`:
//! magic 18458 with 16 channels (40 bytes), 29569 with 32 channels (72 bytes, when
//! SERVO_32_ENABLE = 1). PWM in µs; 0 means "no output on this channel".

/// Magic of the 16-channel packet.
pub const MAGIC_16: u16 = 18458;
/// Magic of the 32-channel packet.
pub const MAGIC_32: u16 = 29569;
/// Length of the 16-channel packet.
pub const LEN_16: usize = 8 + 2 * 16;
/// Length of the 32-channel packet.
pub const LEN_32: usize = 8 + 2 * 32;

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ServoError {
    #[error(
        "servo packet of {0} bytes: expected {LEN_16} (16 channels) or {LEN_32} (32 channels)"
    )]
    Length(usize),
    #[error("servo packet magic {0}: expected {MAGIC_16} or {MAGIC_32}")]
    Magic(u16),
    #[error("servo packet magic {magic} with {len} bytes")]
    MagicLength { magic: u16, len: usize },
}

/// One servo packet.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServoPacket {
    /// The physics rate SITL asks for, Hz (SIM_RATE_HZ).
    pub frame_rate: u16,
    /// Counts SITL's frames; it restarts from 0 when SITL restarts.
    pub frame_count: u32,
    /// 16 or 32 channels, µs.
    pub pwm: Vec<u16>,
}

impl ServoPacket {
    pub fn decode(b: &[u8]) -> Result<ServoPacket, ServoError> {
        if b.len() < 2 {
            return Err(ServoError::Length(b.len()));
        }
        let magic = u16::from_le_bytes([b[0], b[1]]);
        let channels = match (magic, b.len()) {
            (MAGIC_16, LEN_16) => 16,
            (MAGIC_32, LEN_32) => 32,
            (MAGIC_16 | MAGIC_32, len) => return Err(ServoError::MagicLength { magic, len }),
            (m, LEN_16 | LEN_32) => return Err(ServoError::Magic(m)),
            (_, len) => return Err(ServoError::Length(len)),
        };
        let frame_rate = u16::from_le_bytes([b[2], b[3]]);
        let frame_count = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
        let pwm = (0..channels)
            .map(|i| u16::from_le_bytes([b[8 + 2 * i], b[9 + 2 * i]]))
            .collect();
        Ok(ServoPacket {
            frame_rate,
            frame_count,
            pwm,
        })
    }

    /// Encodes with 16 channels (magic 18458) unless more than 16 are given; missing
    /// channels are 0.
    pub fn encode(&self) -> Vec<u8> {
        let (magic, n) = if self.pwm.len() > 16 {
            (MAGIC_32, 32)
        } else {
            (MAGIC_16, 16)
        };
        let mut out = Vec::with_capacity(8 + 2 * n);
        out.extend_from_slice(&magic.to_le_bytes());
        out.extend_from_slice(&self.frame_rate.to_le_bytes());
        out.extend_from_slice(&self.frame_count.to_le_bytes());
        for i in 0..n {
            out.extend_from_slice(&self.pwm.get(i).copied().unwrap_or(0).to_le_bytes());
        }
        out
    }

    /// A channel (0-based), `None` when absent or 0 (no output).
    pub fn channel(&self, i: usize) -> Option<u16> {
        self.pwm.get(i).copied().filter(|&p| p != 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn layout_is_little_endian_40_bytes() {
        let mut pwm = vec![1500u16; 16];
        pwm[0] = 1900;
        pwm[2] = 1100;
        let p = ServoPacket {
            frame_rate: 50,
            frame_count: 0x01020304,
            pwm,
        };
        let b = p.encode();
        assert_eq!(b.len(), 40);
        assert_eq!(&b[..8], &[0x1A, 0x48, 50, 0, 4, 3, 2, 1]);
        assert_eq!(&b[8..10], &1900u16.to_le_bytes());
        assert_eq!(&b[12..14], &1100u16.to_le_bytes());
        assert_eq!(ServoPacket::decode(&b).unwrap(), p);
    }

    #[test]
    fn wrong_magic_or_length_is_an_error() {
        let mut b = ServoPacket {
            frame_rate: 50,
            frame_count: 1,
            pwm: vec![1500; 16],
        }
        .encode();
        assert_eq!(
            ServoPacket::decode(&b[..39]),
            Err(ServoError::MagicLength {
                magic: MAGIC_16,
                len: 39
            })
        );
        b[0] = 0;
        assert!(matches!(ServoPacket::decode(&b), Err(ServoError::Magic(_))));
        assert!(ServoPacket::decode(&[]).is_err());
    }

    proptest! {
        #[test]
        fn round_trip(rate in any::<u16>(), count in any::<u32>(), wide in any::<bool>(),
                      pwm in proptest::collection::vec(any::<u16>(), 32)) {
            let n = if wide { 32 } else { 16 };
            let p = ServoPacket { frame_rate: rate, frame_count: count, pwm: pwm[..n].to_vec() };
            let b = p.encode();
            prop_assert_eq!(b.len(), if wide { LEN_32 } else { LEN_16 });
            prop_assert_eq!(ServoPacket::decode(&b).unwrap(), p);
        }

        #[test]
        fn arbitrary_bytes_never_panic(b in proptest::collection::vec(any::<u8>(), 0..100)) {
            let _ = ServoPacket::decode(&b);
        }
    }
}
