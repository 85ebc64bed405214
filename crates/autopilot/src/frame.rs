//! MAVLink framing, both directions: a streaming reader that turns bytes from any link into
//! decoded messages (v1 and v2, ardupilotmega dialect) with every skipped byte counted, and
//! the encoder for what lidarnav sends.
use lidarnav_core::SkipStats;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
/// MAVLink 2 incompatibility flag: the frame carries a 13-byte signature.
const IFLAG_SIGNED: u8 = 0x01;
const SIGNATURE_LEN: usize = 13;
/// Largest frame: v2 header 10 + payload 255 + crc 2 + signature 13.
pub const MAX_FRAME_LEN: usize = 280;

/// One decoded frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub version: MavlinkVersion,
    pub header: MavHeader,
    pub msg: MavMessage,
    /// The frame carried a MAVLink 2 signature (kept, not verified: lidarnav does not sign).
    pub signed: bool,
}

/// Streaming MAVLink frame reader: `push` bytes as they arrive, then take frames with `next`.
///
/// Resync policy: a candidate whose CRC fails is given up at its start byte and the search
/// restarts at the next byte, so a corrupted length never swallows real frames. A frame of a
/// message id this dialect does not know cannot be checked (its CRC_EXTRA is unknown): it is
/// skipped whole (`unknown_message`), as a router would pass it on. A frame whose CRC passes
/// but whose payload does not decode (an enum value out of range) is `bad_payload`. Every
/// byte is either in a returned frame or counted.
#[derive(Debug, Default)]
pub struct FrameReader {
    buf: Vec<u8>,
    /// Bytes consumed before `buf[0]`, for skip positions.
    offset: u64,
    pub frames: u64,
    /// `finish` was called: an incomplete candidate is given up byte-wise.
    eof: bool,
    /// Bytes inside returned frames.
    pub frame_bytes: u64,
    /// Counted skips: `garbage_bytes` and `skipped_frame_bytes` count bytes, the other kinds
    /// count events.
    pub skips: SkipStats,
}

impl FrameReader {
    pub fn new() -> Self {
        FrameReader::default()
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    fn consume(&mut self, n: usize) {
        let n = n.min(self.buf.len());
        self.buf.drain(..n);
        self.offset += n as u64;
    }

    fn garbage(&mut self, n: usize) {
        if n > 0 {
            self.skips.add("garbage_bytes", n as u64);
            self.consume(n);
        }
    }

    /// The next complete frame, or `None` when more bytes are needed.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Option<Frame> {
        loop {
            let start = self.buf.iter().position(|&b| b == STX_V1 || b == STX_V2);
            match start {
                None => {
                    let n = self.buf.len();
                    self.garbage(n);
                    return None;
                }
                Some(i) => self.garbage(i),
            }
            match self.try_frame() {
                Candidate::NeedMore if self.eof => {
                    // end of stream: the candidate can never complete; a frame may start
                    // inside it
                    self.skips.record(
                        "truncated",
                        self.offset,
                        "incomplete frame at end of stream",
                    );
                    self.skips.add("garbage_bytes", 1);
                    self.consume(1);
                }
                Candidate::NeedMore => return None,
                Candidate::Frame(f, len) => {
                    self.consume(len);
                    self.frames += 1;
                    self.frame_bytes += len as u64;
                    return Some(*f);
                }
                Candidate::SkipWhole(kind, len, detail) => {
                    self.skips.record(kind, self.offset, detail);
                    self.skips.add("skipped_frame_bytes", len as u64);
                    self.consume(len);
                }
                Candidate::Resync(kind, detail) => {
                    self.skips.record(kind, self.offset, detail);
                    self.skips.add("garbage_bytes", 1);
                    self.consume(1);
                }
            }
        }
    }

    /// Marks the end of the stream: `next` then gives up an incomplete candidate byte by
    /// byte (`truncated`, its first byte in `garbage_bytes`) and still finds the frames that
    /// start inside it. A live link never ends: there a false start (a `FD`/`FE` inside other
    /// bytes) waits until its announced length has arrived, then fails its CRC.
    pub fn finish(&mut self) {
        self.eof = true;
    }

    fn try_frame(&self) -> Candidate {
        let b = &self.buf;
        let (version, hdr_len) = match b[0] {
            STX_V1 => (MavlinkVersion::V1, 6),
            _ => (MavlinkVersion::V2, 10),
        };
        if b.len() < hdr_len {
            return Candidate::NeedMore;
        }
        let plen = b[1] as usize;
        let (signed, seq, sys, comp, msgid) = match version {
            MavlinkVersion::V1 => (false, b[2], b[3], b[4], u32::from(b[5])),
            MavlinkVersion::V2 => {
                let incompat = b[2];
                if incompat & !IFLAG_SIGNED != 0 {
                    return Candidate::Resync(
                        "unsupported_flags",
                        format!("incompatibility flags {incompat:#04x}"),
                    );
                }
                let id = u32::from_le_bytes([b[7], b[8], b[9], 0]);
                (incompat & IFLAG_SIGNED != 0, b[4], b[5], b[6], id)
            }
        };
        let total = hdr_len + plen + 2 + if signed { SIGNATURE_LEN } else { 0 };
        if b.len() < total {
            return Candidate::NeedMore;
        }
        let Some(extra) = crc_extra(msgid) else {
            return Candidate::SkipWhole(
                "unknown_message",
                total,
                format!("message id {msgid} is not in the ardupilotmega dialect"),
            );
        };
        let crc_at = hdr_len + plen;
        let crc = u16::from_le_bytes([b[crc_at], b[crc_at + 1]]);
        if mavlink::calculate_crc(&b[1..crc_at], extra) != crc {
            return Candidate::Resync("bad_crc", format!("message id {msgid}"));
        }
        let payload = &b[hdr_len..crc_at];
        match MavMessage::parse(version, msgid, payload) {
            Ok(msg) => Candidate::Frame(
                Box::new(Frame {
                    version,
                    header: MavHeader {
                        system_id: u32::from(sys),
                        component_id: comp,
                        sequence: seq,
                    },
                    msg,
                    signed,
                }),
                total,
            ),
            Err(e) => {
                Candidate::SkipWhole("bad_payload", total, format!("message id {msgid}: {e}"))
            }
        }
    }
}

enum Candidate {
    NeedMore,
    Frame(Box<Frame>, usize),
    SkipWhole(&'static str, usize, String),
    Resync(&'static str, String),
}

/// The CRC_EXTRA byte of a message id of the dialect, `None` for an id it does not define.
pub fn crc_extra(msgid: u32) -> Option<u8> {
    MavMessage::default_message_from_id(msgid).map(|_| MavMessage::extra_crc(msgid))
}

/// Encodes one message as a finished frame.
pub fn encode(version: MavlinkVersion, header: MavHeader, msg: &MavMessage) -> Vec<u8> {
    let mut out = Vec::with_capacity(MAX_FRAME_LEN);
    // writing into a Vec cannot fail
    let _ = mavlink::write_versioned_msg(&mut out, version, header, msg);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{ATTITUDE_DATA, MISSION_ITEM_REACHED_DATA};
    use proptest::prelude::*;

    fn msg(k: u8, x: f32) -> MavMessage {
        match k % 2 {
            0 => MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: 1,
                roll: x,
                ..Default::default()
            }),
            _ => MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq: x as u16 }),
        }
    }

    proptest! {
        /// Frames between arbitrary bytes that hold no start byte, fed in arbitrary pieces:
        /// every frame comes out once, in order, and every byte is accounted for.
        #[test]
        fn frames_survive_garbage_and_splitting(
            items in proptest::collection::vec((any::<u8>(), -10.0f32..10.0, any::<bool>(),
                proptest::collection::vec(0u8..0xFD, 0..20)), 1..12),
            cut in 1usize..40,
        ) {
            let mut bytes = Vec::new();
            let mut want = Vec::new();
            for (i, (k, x, v2, junk)) in items.iter().enumerate() {
                bytes.extend_from_slice(junk);
                let version = if *v2 { MavlinkVersion::V2 } else { MavlinkVersion::V1 };
                let m = msg(*k, *x);
                let h = MavHeader { system_id: 1, component_id: 1, sequence: i as u8 };
                bytes.extend(encode(version, h, &m));
                want.push(m);
            }
            let mut r = FrameReader::new();
            let mut got = Vec::new();
            for piece in bytes.chunks(cut) {
                r.push(piece);
                while let Some(f) = r.next() {
                    got.push(f.msg);
                }
            }
            r.finish();
            while let Some(f) = r.next() {
                got.push(f.msg);
            }
            prop_assert_eq!(got, want);
            prop_assert_eq!(r.frame_bytes + r.skips.count("garbage_bytes"), bytes.len() as u64);
        }

        #[test]
        fn arbitrary_bytes_never_panic_and_are_accounted(b in proptest::collection::vec(any::<u8>(), 0..600)) {
            let mut r = FrameReader::new();
            r.push(&b);
            while r.next().is_some() {}
            r.finish();
            while r.next().is_some() {}
            prop_assert_eq!(
                r.frame_bytes + r.skips.count("garbage_bytes") + r.skips.count("skipped_frame_bytes"),
                b.len() as u64
            );
        }
    }
}
